#!/usr/bin/env bash
# Regenerates the demo checkpoint from scratch: record scripted pickup demos, train the tiny
# preset on them (fixed seed), evaluate on held-out episodes. CPU only; run from the repo root.
set -euo pipefail
OUT=${OUT:-out/demo}
EPISODES=${EPISODES:-20}
STEPS=${STEPS:-3000}
BIN=.venv/bin
mkdir -p "$OUT"
[ -d "$OUT/data" ] || $BIN/ogvla-studio record --task pickup --split train --episodes "$EPISODES" --seed 0 --out "$OUT/data"
$BIN/ogvla-studio train --data "$OUT/data" --preset tiny --steps "$STEPS" --batch-size 8 --lr 5e-4 --augmentations 10 \
    --save-every 250 --seed 0 --out "$OUT/checkpoint" ${RESUME:+--resume}
$BIN/ogvla-studio eval --task pickup --split novel_pose novel_state --policy "$OUT/checkpoint" --episodes 20 --seed 0 \
    --json "$OUT/eval.json"
