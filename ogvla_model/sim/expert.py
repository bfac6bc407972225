"""Scripted experts: keyframes from privileged state (the oracle's and the recorder's source).

Pickup: pre-grasp 10 cm above the cube, grasp at its centre (top-down, yaw aligned with the cube's
faces modulo 90°, gripper closes there), lift by the goal height. Open door: in front of the
handle, grasp its lever, turn it to unlatch, pull along the hinge arc. `next_keyframe` picks the
stage from the state (it is idempotent), so a closed loop recovers from a slip by starting over.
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

    def holding(self, s: SimState) -> bool:
        return s.gripper_closed and np.linalg.norm(s.eef_position - s.object_position) < 0.03

    def next_keyframe(self) -> Keyframe:
        s = self.source.state()
        rot = grasp_rotation(s, self.down).as_quat()
        cube = s.object_position
        if self.holding(s):  # lift: the goal height above where the cube rested
            return Keyframe([cube[0], cube[1], self.rest_height + self.source.goal], rot, False, True)
        pre = Keyframe(cube + [0, 0, PRE_GRASP_HEIGHT], rot, True, False)
        if np.linalg.norm(s.eef_position - pre.position) < 0.02 and not s.gripper_closed:
            return Keyframe(cube, rot, False, False)  # grasp
        return pre

    def success(self, states: list[SimState]) -> bool:
        """Cube raised within the task tolerance of the goal on every given (held) step."""
        tol = self.source.task.tolerance
        return bool(states) and all(abs(s.object_position[2] - self.rest_height - self.source.goal) <= tol for s in states)

    def describe(self, states: list[SimState]) -> str:
        return f"object raised {(states[-1].object_position[2] - self.rest_height) * 100:.1f} cm for a {self.source.goal * 100:.0f} cm goal"


class DoorExpert:
    """Open the latched door: approach the handle's lever from the front (a top-down grasp would
    put the hand into the panel), grasp it with the jaws closing vertically, turn the lever about
    the latch axis to unlatch, then pull along the hinge's arc to the goal angle."""

    APPROACH = 0.10
    LEVER_IN = 0.06
    TURN = 1.3  # radians of handle turn; the latch clears at about 1 rad
    UNLATCHED = 0.9
    OVERSHOOT = 0.03  # the compliant arm lags the hinge target

    def __init__(self, source: SimSource):
        self.source = source
        self.hinge_p, self.hinge_a = source.joint_frame("hinge")
        self.latch_p, self.normal = source.joint_frame("latch_joint")

    def _grasp_rotation(self) -> Rotation:
        n = self.normal / np.linalg.norm(self.normal)
        x = np.array([0.0, 0.0, -1.0])  # jaws close vertically across the lever
        return Rotation.from_matrix(np.stack([x, np.cross(n, x), n], axis=1))  # approach along n

    def holding(self, s: SimState) -> bool:
        return s.gripper_closed and np.linalg.norm(s.eef_position - s.object_position) < 0.06

    def next_keyframe(self) -> Keyframe:
        s = self.source.state()
        if self.holding(s) and (abs(s.handle_angle) >= self.UNLATCHED or s.articulation > 0.05):
            R = Rotation.from_rotvec((self.source.goal + self.OVERSHOOT - s.articulation) * self.hinge_a)
            return Keyframe(self.hinge_p + R.apply(s.eef_position - self.hinge_p),
                            (R * Rotation.from_quat(s.eef_quaternion)).as_quat(), False, True)
        if self.holding(s):
            R = Rotation.from_rotvec(self.TURN * self.normal / np.linalg.norm(self.normal))
            return Keyframe(self.latch_p + R.apply(s.eef_position - self.latch_p),
                            (R * Rotation.from_quat(s.eef_quaternion)).as_quat(), False, True)
        # the lever's tip (its grasp site): nearer the latch the pull turns the hand into the frame
        point, rot = s.object_position, self._grasp_rotation()
        pre = point - self.normal / np.linalg.norm(self.normal) * self.APPROACH
        if np.linalg.norm(s.eef_position - pre) < 0.02 and not s.gripper_closed:
            return Keyframe(point, rot.as_quat(), False, False)
        return Keyframe(pre, rot.as_quat(), True, False)

    def success(self, states: list[SimState]) -> bool:
        """The hinge within the task tolerance of the goal angle on every given (held) step."""
        tol = self.source.task.tolerance
        return bool(states) and all(abs(s.articulation - self.source.goal) <= tol for s in states)

    def describe(self, states: list[SimState]) -> str:
        return f"door opened {states[-1].articulation:.3f} rad for a {self.source.goal:.2f} rad goal"


def make_expert(source: SimSource):
    if source.task.name == "pickup":
        return PickupExpert(source)
    if source.task.name == "open_door":
        return DoorExpert(source)
    raise ValueError(f"no scripted expert for task {source.task.name!r}")
