"""Writes CHECKPOINT/results.json for the model card: the closed-loop eval (eval.json from
`ogvla-studio eval --json`) and the open-loop errors on the bundled sample recording (each
keyframe predicted from the frame the previous one was reached at). tests/test_demo.py checks the
sample figures.  Usage: python scripts/demo_results.py CHECKPOINT EVAL_JSON [EVAL_JSON...]"""

import json
import sys
from pathlib import Path

import numpy as np

from ogvla_model import atomic
from ogvla_model.network.dataset import sample_frames
from ogvla_model.session import Session
from ogvla_studio.policies import learned_policy

checkpoint, evals = Path(sys.argv[1]), [Path(p) for p in sys.argv[2:]]
s = Session(Path(__file__).resolve().parents[1] / "sessions/sample-pickup")
policy = learned_policy(str(checkpoint), workspace=s.workspace)
kfs = s.keyframes()
sample = []
for frame, k in sample_frames([x.frame for x in kfs]):
    pred, truth = policy.predict(s.observation(frame)), kfs[k].keyframe
    sample.append({"frame": frame, "keyframe": k, "position_error_m": float(np.linalg.norm(pred.keyframe.position - truth.position)),
                   "rotation_error_deg": pred.keyframe.rotation_error_deg(truth),
                   "gripper_ok": pred.keyframe.gripper_open == truth.gripper_open})
results = {"sample": sample, "eval": [r for p in evals for r in json.loads(p.read_text())["results"]]}
atomic.write_json(checkpoint / "results.json", results)
print(json.dumps(sample, indent=2))
