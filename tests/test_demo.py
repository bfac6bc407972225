"""The shipped demo checkpoint: small, loadable, and as good on the sample as its card says."""

import json

from conftest import REPO
from ogvla_model.eval import open_loop
from ogvla_model.session import Session
from ogvla_studio.policies import DEMO_CHECKPOINT, learned_policy


def test_the_shipped_checkpoint_is_small_safetensors_and_loads():
    files = {p.name: p.stat().st_size for p in DEMO_CHECKPOINT.iterdir()}
    assert "model.safetensors" in files and not any(n.endswith((".pt", ".pth", ".bin", ".pkl")) for n in files)
    assert sum(files.values()) <= 25 * 1024 * 1024
    policy = learned_policy("demo")
    assert policy.cfg.preset == "tiny"


def test_the_demo_predicts_the_sample_within_its_reported_error():
    """Each annotated keyframe of the bundled recording, predicted from the frame the previous one
    was reached at (as in training), decodes within the error the model card reports."""
    card = json.loads((DEMO_CHECKPOINT / "results.json").read_text())["sample"]
    s = Session(REPO / "sessions/sample-pickup")
    measured = open_loop(learned_policy("demo", workspace=s.workspace), s)
    assert [m["frame"] for m in measured] == [c["frame"] for c in card] == [0] + [k.frame for k in s.keyframes()][:-1]
    for m, reported in zip(measured, card):
        assert m["position_error_m"] <= reported["position_error_m"] + 0.002, (m, reported)
        assert m["position_error_m"] < 0.02 and m["gripper_ok"]
