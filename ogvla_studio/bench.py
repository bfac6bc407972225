"""Benchmarks of the studio side (`ogvla-studio bench rerun|studio`): JSON-ready dicts."""

from __future__ import annotations

import time

import numpy as np



def bench_rerun(repeats: int = 10) -> dict[str, float | int]:
    """Wall time of the same oracle eval (pickup, novel pose) without and with Rerun logging,
    alternating so that both see the same machine state; `repeats` episodes each."""
    import tempfile
    from pathlib import Path

    from ogvla_model.eval import evaluate
    from ogvla_model.policy import OraclePolicy

    from .rerun_log import RerunLogger

    def make(source, expert):
        return OraclePolicy(expert.next_keyframe, source.workspace)

    evaluate("pickup", "novel_pose", make, 1, progress=False)  # warm up (imports, first simulator)
    plain, logged = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(2):
            t0 = time.perf_counter()
            evaluate("pickup", "novel_pose", make, repeats, seed=i, progress=False)
            plain.append(time.perf_counter() - t0)
            logger = RerunLogger(Path(tmp) / f"run{i}.rrd")
            t0 = time.perf_counter()
            evaluate("pickup", "novel_pose", make, repeats, seed=i, logger=logger, progress=False)
            logger.close()
            logged.append(time.perf_counter() - t0)
            size = (Path(tmp) / f"run{i}.rrd").stat().st_size
    p, l_ = float(np.median(plain)), float(np.median(logged))
    return {"eval_s": p, "eval_with_rerun_s": l_, "rerun_overhead": (l_ - p) / p, "episodes": repeats, "rrd_mb": size / 1e6}


def bench_studio(repeats: int = 30) -> dict[str, float | int]:
    """Time from choosing a frame to its cloud and four views being sent (5 cameras of 128² from the
    bundled recording), and sequential scrubbing speed."""
    import socket
    from pathlib import Path

    from .studio.app import Studio

    root = Path(__file__).resolve().parents[1] / "sessions"  # the repository's bundled sessions
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    studio = Studio(root, root / "sample-pickup", port=port)
    try:
        n = len(studio.session)
        order = np.random.default_rng(0).permutation(n)[: min(n, repeats)]
        times = []
        for i in order:
            t0 = time.perf_counter()
            studio.show_frame(int(i))
            times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for i in range(n):
            studio.show_frame(i)
        scrub = n / (time.perf_counter() - t0)
        studio.show_frame(0)
        pred_t = time.perf_counter()
        studio.request_predict().result()
        predict_ms = (time.perf_counter() - pred_t) * 1000
    finally:
        studio.close()
    return {"frame_update_ms": float(np.median(times) * 1000), "scrub_fps": float(scrub), "frames": n,
            "oracle_predict_ms": predict_ms, "points": len(studio.cloud)}
