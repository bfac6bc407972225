"""The OG-VLA network: built from configs (no hub), the paper's sizes, and a tiny one that learns."""

import numpy as np
import pytest
import torch

from ogvla_model.network.config import OGVLAConfig, paper, preset, tiny
from ogvla_model.network.model import OGVLA
from ogvla_model.network.tokenizer import IMAGE_TOKENS, VIEW, load_tokenizer, train_tokenizer


@pytest.fixture(scope="module")
def tokenizer():
    return train_tokenizer()


def test_paper_preset_has_the_published_sizes_on_the_meta_device():
    from diffusers import AutoencoderKL, UNet2DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPVisionConfig, CLIPVisionModel, LlamaConfig, LlamaForCausalLM

    c = paper()
    with torch.device("meta"):  # no memory is allocated
        counts = {
            "llm": LlamaForCausalLM(LlamaConfig(**c.llm)),
            "unet": UNet2DConditionModel(in_channels=2 * c.latent_channels, out_channels=c.latent_channels, **c.unet),
            "vision": CLIPVisionModel(CLIPVisionConfig(**c.vision)),
            "text": CLIPTextModel(CLIPTextConfig(**c.text)),
            "vae": AutoencoderKL(**c.vae),
        }
        counts = {k: sum(p.numel() for p in m.parameters()) for k, m in counts.items()}
    assert counts["llm"] == pytest.approx(6.74e9, rel=0.01)  # Vicuna-7B
    assert counts["unet"] == pytest.approx(860e6, rel=0.01)  # SD 1.5
    assert counts["vision"] == pytest.approx(303e6, rel=0.01)  # CLIP ViT-L/14
    assert counts["text"] == pytest.approx(123e6, rel=0.01)
    assert counts["vae"] == pytest.approx(83.7e6, rel=0.01)
    assert (c.vision["image_size"] // c.vision["patch_size"]) ** 2 == 256  # the paper's 256 patches


def test_config_validation_names_the_field(tmp_path):
    with pytest.raises(ValueError, match="'image_size' must be a positive multiple of 8"):
        OGVLAConfig(**{**tiny().to_json(), "image_size": 30})
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['colour'\]"):
        OGVLAConfig.from_json({**tiny().to_json(), "colour": 1})
    with pytest.raises(ValueError, match="unknown preset 'huge'"):
        preset("huge")
    (tmp_path / "c.json").write_text("{nope")
    with pytest.raises(ValueError, match="c.json: not valid JSON"):
        OGVLAConfig.load(tmp_path / "c.json")
    assert OGVLAConfig.from_json(tiny().to_json()).to_json() == tiny().to_json()


def test_tokenizer_is_offline_and_complete(tokenizer, tmp_path):
    for t in (VIEW, *IMAGE_TOKENS):
        assert tokenizer.token_to_id(t) is not None
    assert tokenizer.decode(tokenizer.encode("open the door 75 percent").ids) == "open the door 75 percent"
    tokenizer.save(str(tmp_path / "tokenizer.json"))
    assert load_tokenizer(tmp_path / "tokenizer.json").get_vocab_size() == tokenizer.get_vocab_size()
    with pytest.raises(ValueError, match="tokenizer file missing"):
        load_tokenizer(tmp_path / "nope.json")


def _batch(model, n=2, seed=0):
    rng = np.random.default_rng(seed)
    views = rng.integers(0, 255, (n, 4, 64, 64, 3), dtype=np.uint8)
    targets = views.copy()
    targets[:, :, 28:36, 28:36] = (255, 0, 0)
    return model.make_batch(views, ["raise the cube 30 cm above the table"] * n, targets)


def test_tiny_model_learns_a_fixed_batch_and_lora_keeps_the_base(tokenizer):
    torch.manual_seed(0)
    model = OGVLA(tiny(), tokenizer)
    base = {n: p.detach().clone() for n, p in model.llm.model.named_parameters() if "base_layer" in n}
    assert base, "LoRA wraps the attention projections"
    frozen_vision = [p.detach().clone() for p in model.vision.parameters()]
    batch = _batch(model)
    trainable = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(trainable, lr=2e-3)
    losses = []
    for _ in range(15):
        out = model(batch, generator=torch.Generator().manual_seed(1))  # same noise: a deterministic objective
        opt.zero_grad()
        out["loss"].backward()
        opt.step()
        losses.append((float(out["diffusion"]), float(out["lm"])))
    (d0, l0), (d1, l1) = losses[0], losses[-1]
    assert d1 < 0.8 * d0 and l1 < 0.95 * l0, losses  # measured: -44 % and -9 % in 15 steps
    for n, p in model.llm.model.named_parameters():
        if n in base:
            assert torch.equal(p, base[n]), f"{n}: LoRA must leave the base LLM weights untouched"
    assert all(torch.equal(a, b) for a, b in zip(frozen_vision, model.vision.parameters()))
    counts = model.parameter_counts()
    assert counts["trainable"] < sum(v for k, v in counts.items() if k != "trainable")


def test_generation_has_the_right_shape_and_is_seeded(tokenizer):
    torch.manual_seed(0)
    model = OGVLA(tiny(), tokenizer).eval()
    batch = _batch(model, n=1)
    a = model.generate(batch, steps=2, guidance=2.0, seed=3)
    b = model.generate(batch, steps=2, guidance=2.0, seed=3)
    assert a.shape == (1, 4, 64, 64, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)


def test_tiling_ablation_builds_and_generates(tokenizer):
    torch.manual_seed(0)
    model = OGVLA(OGVLAConfig(**{**tiny().to_json(), "tiling": True}), tokenizer).eval()
    batch = _batch(model, n=1)
    assert torch.isfinite(model(batch)["loss"])
    assert model.generate(batch, steps=1, guidance=1.0).shape == (1, 4, 64, 64, 3)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A few real training steps on samples built from the bundled recording, checkpointed."""
    from conftest import REPO
    from ogvla_model.network.dataset import build
    from ogvla_model.network.train import TrainOptions, train

    samples = build([REPO / "sessions/sample-pickup"], 64, augmentations=1, progress=False)
    out = tmp_path_factory.mktemp("ckpt")
    result = train(samples, out, tiny(), TrainOptions(steps=4, save_every=2), progress=False)
    return out, samples, result


def test_samples_pair_views_with_drawn_targets(trained):
    from ogvla_model.network.dataset import sample_frames

    _, samples, _ = trained
    assert sample_frames([12, 49, 60]) == [(0, 0), (12, 1), (49, 2)]
    assert sample_frames([10, 20], 0.2) == [(0, 0), (1, 0), (2, 0), (10, 1), (11, 1), (12, 1)]
    assert len(samples) == 3 * 2 and samples.views.shape == (6, 4, 64, 64, 3)
    red = (samples.targets[..., 0] > 200) & (samples.targets[..., 1] < 80) & (samples.targets[..., 2] < 80)
    assert red.any(axis=(2, 3)).all()  # every target view carries a translation hotspot
    assert samples.steps[:2] == [1, 1] and "cm above the table" in samples.instructions[0]


def test_checkpoint_round_trip_predicts_identically(trained):
    from ogvla_model.network import checkpoint
    from ogvla_model.network.model import OGVLA

    out, samples, result = trained
    assert {"config.json", "tokenizer.json", "model.safetensors", "optimizer.safetensors", "trainer.json"} <= {
        p.name for p in out.iterdir()}
    assert result["history"][-1]["step"] == 3
    a, b = checkpoint.load(out), checkpoint.load(out)
    batch = a.make_batch(samples.views[:1], samples.instructions[:1])
    np.testing.assert_array_equal(a.generate(batch, steps=3, seed=5), b.generate(batch, steps=3, seed=5))
    as_json = lambda c: __import__("json").loads(__import__("json").dumps(c.to_json()))  # tuples become lists
    assert isinstance(a, OGVLA) and as_json(a.cfg) == as_json(tiny())


def test_resume_continues_from_the_saved_step(trained, tmp_path):
    import shutil

    from ogvla_model.network.train import TrainOptions, train

    out, samples, first = trained
    copy = tmp_path / "c"
    shutil.copytree(out, copy)
    result = train(samples, copy, options=TrainOptions(steps=6, save_every=2), resume=True, progress=False)
    steps = [h["step"] for h in result["history"]]
    assert steps[-1] == 5 and result["history"][: len(first["history"])] == first["history"]  # history carried on


def test_bad_checkpoints_give_clear_errors(trained, tmp_path):
    import shutil

    from ogvla_model.network import checkpoint

    out, _, _ = trained
    with pytest.raises(checkpoint.CheckpointError, match="not a checkpoint folder"):
        checkpoint.load(tmp_path / "nowhere")
    bad = tmp_path / "b"
    shutil.copytree(out, bad)
    (bad / "tokenizer.json").unlink()
    with pytest.raises(checkpoint.CheckpointError, match="tokenizer file missing"):
        checkpoint.load(bad)
    shutil.rmtree(bad)
    shutil.copytree(out, bad)
    cfg = __import__("json").loads((bad / "config.json").read_text())
    cfg["llm"]["hidden_size"] = 96
    (bad / "config.json").write_text(__import__("json").dumps(cfg))
    with pytest.raises(checkpoint.CheckpointError, match="does not match .*config.json: .* of the wrong shape"):
        checkpoint.load(bad)
    (bad / "config.json").write_text('{"format": "something-else"}')
    with pytest.raises(checkpoint.CheckpointError, match="field 'format' must be 'ogvla-checkpoint'"):
        checkpoint.load(bad)
    (bad / "config.json").write_text(__import__("json").dumps({**cfg, "version": 9}))
    with pytest.raises(checkpoint.CheckpointError, match="'version' is 9"):
        checkpoint.load(bad)


def test_ogvla_policy_predicts_a_decodable_prediction(trained):
    from conftest import REPO
    from ogvla_model.policy import OGVLAPolicy
    from ogvla_model.session import Session

    out, _, _ = trained
    s = Session(REPO / "sessions/sample-pickup")
    p = OGVLAPolicy(out, steps=2, workspace=s.workspace)
    pred = p.predict(s[0])
    assert pred.images.shape == (4, 64, 64, 3) and pred.views.rgb.shape == (4, 64, 64, 3)
    assert np.all(np.isfinite(pred.keyframe.position)) and len(pred.decoded.views) == 4
    assert p.predict(s[0]).keyframe.position.tolist() == pred.keyframe.position.tolist()  # seeded
    assert isinstance(pred.text, str)


def test_the_llm_learns_the_response_text(tokenizer):
    """After fitting one sample, greedy decoding after the image tokens gives the appendix sentence."""
    from ogvla_model.network.prompt import response

    torch.manual_seed(0)
    model = OGVLA(tiny(), tokenizer)
    batch = _batch(model, n=1)
    params = [p for n, p in model.named_parameters() if p.requires_grad and not n.startswith("generator")]
    opt = torch.optim.AdamW(params, lr=3e-3)
    for _ in range(120):
        _, _, _, _, lm = model.encode(batch)
        opt.zero_grad()
        lm.backward()
        opt.step()
    model.eval()
    assert model.respond(batch) == response("raise the cube 30 cm above the table", 1)
