"""Scripted experts: keyframes from privileged state (the oracle's and the recorder's source).

Pickup: pre-grasp 10 cm above the cube, grasp at its centre (top-down, yaw aligned with the cube's
faces modulo 90°, gripper closes there), lift by the goal height. `next_keyframe` picks the stage
from the state, so a closed loop recovers from a slip by starting over.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..keyframe import Keyframe
from .source import SimSource, SimState

PRE_GRASP_HEIGHT = 0.10


def _yaw(rotation: Rotation) -> float:
    x = rotation.apply([1.0, 0.0, 0.0])
    return float(np.arctan2(x[1], x[0]))


def grasp_rotation(state: SimState, down: Rotation) -> Rotation:
    """`down` (a top-down gripper orientation) turned about z onto the cube's nearest face pair."""
    cube_yaw = _yaw(Rotation.from_quat(state.object_quaternion))
    delta = (cube_yaw - _yaw(down) + np.pi / 4) % (np.pi / 2) - np.pi / 4
    return Rotation.from_euler("z", delta) * down


class PickupExpert:
    def __init__(self, source: SimSource):
        self.source = source
        s = source.state()
        self.down = Rotation.from_quat(s.eef_quaternion)  # robosuite's home pose points down
        self.rest_height = float(s.object_position[2])

    def plan(self) -> list[Keyframe]:
        s = self.source.state()
        rot = grasp_rotation(s, self.down).as_quat()
        cube = s.object_position
        return [
            Keyframe(cube + [0, 0, PRE_GRASP_HEIGHT], rot, True, False),
            Keyframe(cube, rot, False, False),
            Keyframe(cube + [0, 0, self.source.goal], rot, False, True),
        ]

    def holding(self, s: SimState) -> bool:
        return s.gripper_closed and np.linalg.norm(s.eef_position - s.object_position) < 0.03

    def next_keyframe(self) -> Keyframe:
        s = self.source.state()
        pre, grasp, lift = self.plan()
        if self.holding(s):
            return Keyframe([s.object_position[0], s.object_position[1], self.rest_height + self.source.goal],
                            lift.quaternion, False, True)
        if np.linalg.norm(s.eef_position - pre.position) < 0.02 and not s.gripper_closed:
            return grasp
        return pre

    def success(self, heights: list[float]) -> bool:
        """Cube raised within the task tolerance of the goal for all the given (held) steps."""
        tol = self.source.task.tolerance
        return bool(heights) and all(abs(h - self.rest_height - self.source.goal) <= tol for h in heights)


def make_expert(source: SimSource) -> PickupExpert:
    if source.task.name == "pickup":
        return PickupExpert(source)
    raise ValueError(f"no scripted expert for task {source.task.name!r}")
