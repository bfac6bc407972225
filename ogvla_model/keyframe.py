"""`Keyframe`: the 6-DoF end-effector target a policy predicts (position, rotation, gripper)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass(frozen=True, eq=False)
class Keyframe:
    """position (3,) world metres; quaternion (4,) scipy order x, y, z, w (normalised on creation)."""

    position: np.ndarray
    quaternion: np.ndarray
    gripper_open: bool
    ignore_collisions: bool | None = None

    def __post_init__(self) -> None:
        p = np.asarray(self.position, dtype=np.float64)
        q = np.asarray(self.quaternion, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"keyframe position must be 3 finite numbers, got {self.position!r}")
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-8:
            raise ValueError(f"keyframe quaternion must be 4 finite numbers (x, y, z, w), got {self.quaternion!r}")
        object.__setattr__(self, "position", p)
        object.__setattr__(self, "quaternion", q / np.linalg.norm(q))
        object.__setattr__(self, "gripper_open", bool(self.gripper_open))

    @classmethod
    def from_euler(cls, position, euler_xyz, gripper_open: bool, ignore_collisions: bool | None = None) -> "Keyframe":
        return cls(position, Rotation.from_euler("xyz", euler_xyz).as_quat(), gripper_open, ignore_collisions)

    @property
    def rotation(self) -> Rotation:
        return Rotation.from_quat(self.quaternion)

    @property
    def euler(self) -> np.ndarray:
        """Euler angles (radians), scipy's extrinsic "xyz": x in [-pi, pi], y in [-pi/2, pi/2], z in [-pi, pi].
        At gimbal lock (y = ±pi/2) scipy picks z = 0 (and would warn): the rotation is still exact."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return self.rotation.as_euler("xyz")

    @property
    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.rotation.as_matrix()
        T[:3, 3] = self.position
        return T

    def rotation_error_deg(self, other: "Keyframe") -> float:
        """Geodesic angle between the two rotations, in degrees."""
        return float(np.degrees((self.rotation.inv() * other.rotation).magnitude()))

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "position": [float(v) for v in self.position],
            "quaternion": [float(v) for v in self.quaternion],
            "gripper_open": self.gripper_open,
        }
        if self.ignore_collisions is not None:
            d["ignore_collisions"] = bool(self.ignore_collisions)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str = "keyframe") -> "Keyframe":
        missing = [k for k in ("position", "quaternion", "gripper_open") if k not in d]
        if missing:
            raise ValueError(f"{where}: missing field(s) {missing}")
        try:
            return cls(d["position"], d["quaternion"], d["gripper_open"], d.get("ignore_collisions"))
        except ValueError as e:
            raise ValueError(f"{where}: {e}") from None
