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
