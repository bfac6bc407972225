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


def bench_codec(repeats: int = 30, trials: int = 20) -> dict[str, float | int]:
    """Encode one keyframe into 4x224² images and decode them (branch and bound, and the dense
    224³ reference in the same run), on the synthetic tabletop in reconstruction mode."""
    from .cloud import fuse
    from .codec import CodecSpec, decode, encode
    from .codec.noise import corrupt
    from .codec.argmax3d import argmax_point
    from .codec.heatmaps import extract_heatmaps, matched_filter
    from .keyframe import Keyframe
    from .ortho import canonical_views
    from .render import render_views
    from .synthetic import TABLE_WORKSPACE, tabletop_observation

    ws = TABLE_WORKSPACE
    cams = canonical_views(ws, resolution=224)
    views = render_views(fuse(tabletop_observation(0, 128).frames, ws), cams)
    spec = CodecSpec(mode="reconstruction")
    rng = np.random.default_rng(0)
    kf = Keyframe.from_euler([0.25, 0.1, 0.2], [0.4, -0.3, 1.2], True)
    drawn = encode(kf, cams, ws, spec, views.rgb).images
    noisy = corrupt(drawn, rng)
    # the 3D argmax alone, on the same smoothed heatmaps: branch and bound vs every voxel scored
    trans = matched_filter(extract_heatmaps(drawn, cams, spec, views.rgb)[:, 0], spec.sigma(224))
    few = max(3, repeats // 5)
    out: dict[str, float | int] = {
        "encode_ms": median_ms(lambda: encode(kf, cams, ws, spec, views.rgb), repeats),
        "decode_ms": median_ms(lambda: decode(drawn, cams, spec, views.rgb), repeats),
        "decode_noisy_ms": median_ms(lambda: decode(noisy, cams, spec, views.rgb), repeats),
        "argmax_ms": median_ms(lambda: argmax_point(trans, cams, spec.combine, spec.eps), repeats),
        "dense_reference_ms": median_ms(lambda: argmax_point(trans, cams, spec.combine, spec.eps, "dense"), few, 1),
        "decode_with_dense_ms": median_ms(lambda: decode(drawn, cams, spec, views.rgb, search="dense"), few, 1),
    }
    out["argmax_speedup"] = out["dense_reference_ms"] / out["argmax_ms"]
    out["decode_speedup"] = out["decode_with_dense_ms"] / out["decode_ms"]
    # agreement: the voxel each search picks, over random keyframes, clean and noisy
    worst, done = 0, 0
    while done < trials:
        p = rng.uniform(ws.lo, ws.hi)
        k = Keyframe.from_euler(p, rng.uniform(-1.5, 1.5, 3), bool(rng.integers(2)))
        try:
            img = encode(k, cams, ws, spec, views.rgb).images
        except ValueError:
            continue
        for im in (img, corrupt(img, rng)):
            fast = decode(im, cams, spec, views.rgb).voxel_index
            dense = decode(im, cams, spec, views.rgb, search="dense").voxel_index
            worst = max(worst, int(np.max(np.abs(fast - dense))))
        done += 1
    out["agreement_voxels"] = worst
    out["agreement_trials"] = 2 * trials
    return out


def bench_model(repeats: int = 5) -> dict[str, float | int]:
    """Tiny preset on this CPU: a training step (batch 4 x 4 views), one prediction at 20 and 100
    DDIM steps (guidance 7, fuse + render + generate + decode), peak memory."""
    import resource

    from .codec import CodecSpec, decode
    from .network.config import tiny
    from .network.train import new_model
    from .policy import observe
    from .synthetic import TABLE_WORKSPACE, tabletop_observation

    import torch

    cfg = tiny()
    obs = tabletop_observation(0, 128)
    model = new_model(cfg, [obs.instruction])
    _, views = observe(obs, TABLE_WORKSPACE, cfg.image_size)
    batch4 = model.make_batch(np.repeat(views.rgb[None], 4, 0), [obs.instruction] * 4, np.repeat(views.rgb[None], 4, 0))
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4)

    def step():
        out = model(batch4)
        opt.zero_grad()
        out["loss"].backward()
        opt.step()

    model.train()
    train_ms = median_ms(step, repeats, 1)
    model.eval()

    def predict(steps):
        _, v = observe(obs, TABLE_WORKSPACE, cfg.image_size)
        images = model.generate(model.make_batch(v.rgb[None], [obs.instruction]), steps, 7.0)[0]
        decode(images, v.cameras, CodecSpec(mode=cfg.codec_mode), v.rgb)

    return {
        "train_step_s": train_ms / 1000,
        "predict_20_steps_s": median_ms(lambda: predict(20), repeats, 1) / 1000,
        "predict_100_steps_s": median_ms(lambda: predict(100), max(2, repeats // 2), 0) / 1000,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "parameters": sum(p.numel() for p in model.parameters()),
        "trainable_parameters": sum(p.numel() for p in model.parameters() if p.requires_grad),
    }
