"""`export --format training`: the keyframe samples `train --data` reads (rendered views and the
codec's target images, instructions, keyframe steps), built from annotated sessions."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

from ogvla_model.network.dataset import build
from ogvla_model.session import Session


def export_training(sessions: Sequence[str | Path], out: str | Path, image_size: int = 64, mode: str = "reconstruction",
                    augmentations: int = 10, extra_fraction: float = 0.0, seed: int = 0, progress: bool = True) -> dict:
    for p in sessions:
        if not Session(p).keyframes():
            raise ValueError(f"{p}: no annotated keyframes to export (annotate it first: ogvla-studio annotate {p})")
    samples = build(sessions, image_size, mode, augmentations, extra_fraction, seed, progress=progress)
    info = {"sessions": [str(Path(p).resolve()) for p in sessions], "image_size": image_size, "codec_mode": mode,
            "augmentations": augmentations, "extra_fraction": extra_fraction, "seed": seed}
    samples.save(out, info)
    return {"out": str(out), "samples": len(samples), **info}
