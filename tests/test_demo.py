"""The shipped demo checkpoint: small, loadable, and as good on the sample as its card says."""

import json

import numpy as np

from conftest import REPO
from ogvla_model.network.dataset import sample_frames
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
    policy = learned_policy("demo", workspace=s.workspace)
    kfs = s.keyframes()
    for (frame, k), reported in zip(sample_frames([x.frame for x in kfs]), card):
        pred = policy.predict(s.observation(frame))
        truth = kfs[k].keyframe
        error = float(np.linalg.norm(pred.keyframe.position - truth.position))
        assert reported["frame"] == frame and error <= reported["position_error_m"] + 0.002, (frame, error, reported)
        assert pred.keyframe.gripper_open == truth.gripper_open
