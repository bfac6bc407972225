"""Keyframe executor: drive the end effector to a keyframe pose along a straight line.

Absolute OSC targets (world frame) advance along the segment from the current pose at a bounded
speed (orientation by slerp), hold at the goal until within tolerance, then switch the gripper to
the keyframe's state and let it settle. A step budget bounds the whole move.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..keyframe import Keyframe
from .source import SimSource, SimState


@dataclass(frozen=True)
class ExecutionResult:
    reached: bool
    steps: int
    position_error: float  # metres, at the end
    rotation_error_deg: float

    @property
    def reason(self) -> str:
        return "reached" if self.reached else f"not reached ({self.position_error * 100:.1f} cm, {self.rotation_error_deg:.1f}° off)"


def _errors(source: SimSource, kf: Keyframe) -> tuple[float, float]:
    s = source.state()
    pos = float(np.linalg.norm(s.eef_position - kf.position))
    rot = float(np.degrees((Rotation.from_quat(s.eef_quaternion).inv() * kf.rotation).magnitude()))
    return pos, rot


def execute(
    source: SimSource,
    keyframe: Keyframe,
    max_steps: int = 200,
    speed: float = 0.02,
    angular_speed: float = 0.15,
    position_tolerance: float = 0.01,
    rotation_tolerance_deg: float = 6.0,
    gripper_steps: int = 15,
    on_step: Callable[[SimSource], None] | None = None,
) -> ExecutionResult:
    """Move to `keyframe` (gripper unchanged on the way), then set the gripper. `on_step` is called
    after every control step (the recorder renders there)."""
    start = source.state()
    close = source.gripper_closed
    distance = float(np.linalg.norm(keyframe.position - start.eef_position))
    r0 = Rotation.from_quat(start.eef_quaternion)
    angle = float((r0.inv() * keyframe.rotation).magnitude())
    n_path = max(1, int(np.ceil(max(distance / speed, angle / angular_speed))))
    slerp = Slerp([0.0, 1.0], Rotation.concatenate([r0, keyframe.rotation]))
    steps = 0

    def step(position, rotation, grip):
        nonlocal steps
        source.step_towards(position, rotation, grip)
        steps += 1
        if on_step is not None:
            on_step(source)

    for i in range(1, n_path + 1):
        if steps >= max_steps:
            break
        u = i / n_path
        step(start.eef_position + u * (keyframe.position - start.eef_position), slerp(u), close)
    while steps < max_steps:
        pos_err, rot_err = _errors(source, keyframe)
        if pos_err <= position_tolerance and rot_err <= rotation_tolerance_deg:
            break
        step(keyframe.position, keyframe.rotation, close)
    pos_err, rot_err = _errors(source, keyframe)
    reached = pos_err <= position_tolerance and rot_err <= rotation_tolerance_deg
    want_closed = not keyframe.gripper_open
    if want_closed != close:
        for _ in range(gripper_steps):
            step(keyframe.position, keyframe.rotation, want_closed)
    return ExecutionResult(reached, steps, pos_err, rot_err)


def hold(source: SimSource, steps: int, on_step: Callable[[SimSource], None] | None = None) -> list[SimState]:
    """Keep the current target for `steps` steps; returns the states meanwhile."""
    s = source.state()
    target, rotation = s.eef_position, Rotation.from_quat(s.eef_quaternion)
    out = []
    for _ in range(steps):
        source.step_towards(target, rotation, source.gripper_closed)
        if on_step is not None:
            on_step(source)
        out.append(source.state())
    return out
