"""Writes CHECKPOINT/results.json for the model card: the closed-loop eval (eval.json from
`ogvla-studio eval --json`) and the open-loop errors on the bundled sample recording (each
keyframe predicted from the frame the previous one was reached at). tests/test_demo.py checks the
sample figures.  Usage: python scripts/demo_results.py CHECKPOINT EVAL_JSON [EVAL_JSON...]"""

import json
import sys
from pathlib import Path

from ogvla_model import atomic
from ogvla_model.eval import open_loop
from ogvla_model.session import Session
from ogvla_studio.policies import learned_policy

checkpoint, evals = Path(sys.argv[1]), [Path(p) for p in sys.argv[2:]]
s = Session(Path(__file__).resolve().parents[1] / "sessions/sample-pickup")
sample = open_loop(learned_policy(str(checkpoint), workspace=s.workspace), s)
results = {"sample": sample, "eval": [r for p in evals for r in json.loads(p.read_text())["results"]]}
atomic.write_json(checkpoint / "results.json", results)
print(json.dumps(sample, indent=2))
