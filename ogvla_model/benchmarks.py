"""Benchmarks behind `ogvla-studio bench ...`: median wall-clock milliseconds, returned as dicts."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np


def median_ms(fn: Callable[[], object], repeats: int = 30, warmup: int = 3) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1000)


def bench_geometry(repeats: int = 30) -> dict[str, float | int]:
    """Fuse + render 4 views at 224² for 5 cameras of 128² (the RLBench/ARNOLD setup) and for one
    640x480 camera, on the synthetic tabletop."""
    from .cloud import fuse
    from .ortho import canonical_views
    from .render import render_views
    from .synthetic import TABLE_WORKSPACE, tabletop_observation

    ws = TABLE_WORKSPACE
    cams = canonical_views(ws, resolution=224)
    five = tabletop_observation(0, 128).frames
    one = tabletop_observation(0, (480, 640), cameras=["front"]).frames
    out: dict[str, float | int] = {}
    for key, frames in (("5x128", five), ("640x480", one)):
        out[f"fuse_render_{key}_ms"] = median_ms(lambda: render_views(fuse(frames, ws), cams), repeats)
        out[f"fuse_{key}_ms"] = median_ms(lambda: fuse(frames, ws), repeats)
        out[f"points_{key}"] = len(fuse(frames, ws))
    return out
