"""Recordings: scripted demonstrations written as sessions, every frame at the control rate.

Each session holds the frames (all cameras), the end-effector trajectory (kinesthetic-style) and
the expert's keyframes, annotated at the frame where each keyframe was reached.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from ..session import AnnotatedKeyframe, SessionWriter, Trajectory
from .executor import execute
from .expert import make_expert
from .source import SimSource


def settle(source: SimSource, kf, on_step: Callable[[SimSource], None], min_steps: int = 4, max_steps: int = 60,
           speed: float = 0.008, angular_speed: float = 0.04) -> None:
    """Keep commanding `kf`'s pose until the arm has moved slower than `speed` (m/s) and
    `angular_speed` (rad/s) for `min_steps` consecutive steps (the compliant arm still drifts
    after the executor's tolerance is met)."""
    calm, prev = 0, source.state()
    for _ in range(max_steps):
        source.step_towards(kf.position, kf.rotation, source.gripper_closed)
        on_step(source)
        s = source.state()
        v = np.linalg.norm(s.eef_position - prev.eef_position) * source.control_freq
        w = (Rotation.from_quat(s.eef_quaternion).inv() * Rotation.from_quat(prev.eef_quaternion)).magnitude() * source.control_freq
        calm, prev = (calm + 1 if v < speed and w < angular_speed else 0), s
        if calm >= min_steps:
            return


def record_episode(source: SimSource, out: str | Path, seed: int, split: str = "train",
                   depth_scale_m: float | None = 0.0005, progress: Callable[[int], None] | None = None,
                   rest_steps: int = 4) -> Path:
    """Reset, run the expert with the executor, write every control step. Returns the session path.

    Like a kinesthetic demonstrator, the arm comes to rest at each keyframe (`settle`; at least the
    task's hold after the last one); the keyframe's frame is the rest's last frame, where PerAct's
    heuristic (and the annotator's suggestions) put it."""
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
    for k in range(source.task.keyframes):
        kf = expert.next_keyframe()
        execute(source, kf, on_step=capture)
        settle(source, kf, capture, min_steps=source.task.hold_steps if k == source.task.keyframes - 1 else rest_steps)
        keyframes.append(AnnotatedKeyframe(len(poses) - 1, kf))
    writer.write_trajectory(Trajectory(np.array([p[0] for p in poses]), np.array([p[1] for p in poses]),
                                       np.array([p[2] for p in poses])))
    writer.write_keyframes(keyframes)
    return Path(out)
