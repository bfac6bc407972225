"""Training samples from sessions: each keyframe, seen from the frame where the previous one was
reached (the PerAct/RVT keyframe setup), optionally also from frames in the first fifth of the
motion towards it (the paper's real-robot recipe), each with N SE(3) augmentations. A sample is
the rendered views and the codec's annotated target images for the moved keyframe."""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np
from tqdm import tqdm

from .. import atomic
from ..cloud import fuse
from ..codec import CodecSpec, augment, encode
from ..ortho import canonical_views
from ..render import render_views
from ..session import Session


SAMPLES_FILE, DATASET_FILE = "samples.npz", "dataset.json"


@dataclass
class Samples:
    views: np.ndarray  # (S, V, H, W, 3) uint8
    targets: np.ndarray  # (S, V, H, W, 3) uint8
    instructions: list[str]
    steps: list[int]  # keyframe index within its episode (the response's "timestep")

    def __len__(self) -> int:
        return len(self.views)

    def save(self, folder: str | Path, info: dict | None = None) -> None:
        """folder/samples.npz (arrays) + folder/dataset.json (instructions, steps, how it was built)."""
        folder = Path(folder)
        atomic.write_npz(folder / SAMPLES_FILE, {"views": self.views, "targets": self.targets,
                                                  "steps": np.asarray(self.steps, np.int64)})
        atomic.write_json(folder / DATASET_FILE, {"format": "ogvla-samples", "version": 1, "samples": len(self),
                                                  "instructions": self.instructions, **(info or {})})

    @classmethod
    def load(cls, folder: str | Path) -> "Samples":
        folder = Path(folder)
        try:
            meta = json.loads((folder / DATASET_FILE).read_text())
            with np.load(folder / SAMPLES_FILE, allow_pickle=False) as z:
                views, targets, steps = z["views"], z["targets"], z["steps"]
        except (OSError, ValueError, KeyError, zipfile.BadZipFile) as e:
            raise ValueError(f"{folder}: not a readable training dataset ({type(e).__name__}: {e})") from None
        ins = meta.get("instructions")
        if not isinstance(ins, list) or not (len(ins) == len(views) == len(targets) == len(steps)):
            raise ValueError(f"{folder / DATASET_FILE}: field 'instructions' must list one instruction per sample")
        if views.shape != targets.shape or views.ndim != 5 or views.dtype != np.uint8:
            raise ValueError(f"{folder / SAMPLES_FILE}: 'views' and 'targets' must be matching (S, V, H, W, 3) uint8 arrays")
        return cls(views, targets, [str(i) for i in ins], steps.tolist())

    @classmethod
    def concatenate(cls, parts: list["Samples"]) -> "Samples":
        return cls(np.concatenate([p.views for p in parts]), np.concatenate([p.targets for p in parts]),
                   [i for p in parts for i in p.instructions], [s for p in parts for s in p.steps])


def is_samples(folder: str | Path) -> bool:
    return (Path(folder) / SAMPLES_FILE).exists()


def sample_frames(keyframe_frames: list[int], extra_fraction: float = 0.0) -> list[tuple[int, int]]:
    """(observation frame, keyframe index) pairs: the previous keyframe's frame (0 for the first),
    plus frames in the first `extra_fraction` of the way to the keyframe."""
    pairs, prev = [], 0
    for k, f in enumerate(keyframe_frames):
        pairs.append((prev, k))
        if extra_fraction > 0:
            last = prev + int((f - prev) * extra_fraction)
            pairs += [(g, k) for g in range(prev + 1, last + 1)]
        prev = f
    return pairs


def build(sessions: Iterable[str | Path], image_size: int, mode: str = "reconstruction", augmentations: int = 10,
          extra_fraction: float = 0.0, seed: int = 0, views=("front", "top", "left", "right"), progress: bool = True) -> Samples:
    rng = np.random.default_rng(seed)
    spec = CodecSpec(mode=mode)
    out_v, out_t, ins, steps = [], [], [], []
    jobs = []
    for path in sessions:
        s = Session(path)
        kfs = s.keyframes()
        if not kfs:
            raise ValueError(f"{path}: the session has no keyframes to train on")
        jobs += [(s, f, k, kfs[k]) for f, k in sample_frames([k.frame for k in kfs], extra_fraction)]
    for s, frame, k_index, kf in tqdm(jobs, desc="building samples", disable=not progress):
        obs = s.observation(frame)
        cams = canonical_views(s.workspace, views, image_size)
        cloud = fuse(obs.frames, s.workspace, frame)
        variants = [(cloud, kf.keyframe)] + [augment(cloud, kf.keyframe, s.workspace, rng, cams, spec)[:2]
                                             for _ in range(augmentations)]
        for c, k in variants:
            rendered = render_views(c, cams)
            out_v.append(rendered.rgb)
            out_t.append(encode(k, cams, s.workspace, spec, rendered.rgb).images)
            ins.append(kf.instruction or s.instruction)
            steps.append(k_index + 1)
    return Samples(np.stack(out_v), np.stack(out_t), ins, steps)
