"""Training samples from sessions: each keyframe, seen from the frame where the previous one was
reached (the PerAct/RVT keyframe setup), optionally also from frames in the first fifth of the
motion towards it (the paper's real-robot recipe), each with N SE(3) augmentations. A sample is
the rendered views and the codec's annotated target images for the moved keyframe."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np
from tqdm import tqdm

from ..cloud import fuse
from ..codec import CodecSpec, augment, encode
from ..ortho import canonical_views
from ..render import render_views
from ..session import Session


@dataclass
class Samples:
    views: np.ndarray  # (S, V, H, W, 3) uint8
    targets: np.ndarray  # (S, V, H, W, 3) uint8
    instructions: list[str]
    steps: list[int]  # keyframe index within its episode (the response's "timestep")

    def __len__(self) -> int:
        return len(self.views)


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
