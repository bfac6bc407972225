"""Recordings: scripted demonstrations written as sessions, every frame at the control rate.

Each session holds the frames (all cameras), the end-effector trajectory (kinesthetic-style) and
the expert's keyframes, annotated at the frame where each keyframe was reached.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from ..session import AnnotatedKeyframe, SessionWriter, Trajectory
from .executor import execute, hold
from .expert import make_expert
from .source import SimSource


def record_episode(source: SimSource, out: str | Path, seed: int, split: str = "train",
                   depth_scale_m: float | None = 0.0005, progress: Callable[[int], None] | None = None) -> Path:
    """Reset, run the expert with the executor, write every control step. Returns the session path."""
    source.reset(seed, split)
    expert = make_expert(source)
    writer = SessionWriter(out, source.cameras, source.workspace, source.control_freq, source.instruction,
                           source=f"robosuite:{source.task.env_name}(task={source.task.name}, split={split}, seed={seed})",
                           depth_scale_m=depth_scale_m, extra={"task": source.task.name, "split": split, "seed": seed,
                                                               "goal_m": source.goal})
    poses: list[tuple[np.ndarray, np.ndarray, bool]] = []

    def capture(src: SimSource) -> None:
        writer.append(src.observation())
        s = src.state()
        poses.append((s.eef_position, s.eef_quaternion, not s.gripper_closed))
        if progress:
            progress(len(poses))

    capture(source)
    keyframes = []
    for _ in range(source.task.keyframes):
        kf = expert.next_keyframe()
        execute(source, kf, on_step=capture)
        keyframes.append(AnnotatedKeyframe(len(poses) - 1, kf))
    hold(source, source.task.hold_steps, on_step=capture)
    writer.write_trajectory(Trajectory(np.array([p[0] for p in poses]), np.array([p[1] for p in poses]),
                                       np.array([p[2] for p in poses])))
    writer.write_keyframes(keyframes)
    return Path(out)
