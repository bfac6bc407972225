#!/usr/bin/env bash
# Regenerates the demo checkpoint from scratch (docs/MODEL_CARD.md): record scripted pickup demos
# in robosuite, train the tiny preset on them with a fixed seed, evaluate on held-out episodes,
# and copy the weights (no optimizer state) to checkpoints/demo. CPU only; run from the repo root.
#   bash scripts/train_demo.sh                      # the documented recipe
#   OUT=out/demo STEPS=7000 RESUME=1 bash scripts/train_demo.sh   # continue an interrupted run
set -euo pipefail
OUT=${OUT:-out/demo}
EPISODES=${EPISODES:-40}
STEPS=${STEPS:-7000}
DEST=${DEST:-checkpoints/demo}
BIN=.venv/bin
export MUJOCO_GL=${MUJOCO_GL:-osmesa}
mkdir -p "$OUT"
[ -d "$OUT/data" ] || $BIN/ogvla-studio record --task pickup --split train --episodes "$EPISODES" --seed 0 --out "$OUT/data"
$BIN/ogvla-studio train --data "$OUT/data" --preset tiny --steps "$STEPS" --batch-size 8 --lr 5e-4 --augmentations 10 \
    --save-every 250 --seed 0 --out "$OUT/checkpoint" ${RESUME:+--resume}
$BIN/ogvla-studio eval --task pickup --split novel_pose novel_state --policy "$OUT/checkpoint" --episodes 20 --seed 0 \
    --json "$OUT/eval.json"
mkdir -p "$DEST"
cp "$OUT/checkpoint"/{config.json,tokenizer.json,model.safetensors,trainer.json} "$DEST/"
$BIN/python scripts/demo_results.py "$DEST" "$OUT/eval.json"
echo "wrote $DEST ($(du -sh "$DEST" | cut -f1))"
