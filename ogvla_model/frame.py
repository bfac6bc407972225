"""Typed inputs of the pipeline: one camera's posed RGB-D `Frame`, and an `Observation`.

Conventions (docs/CONVENTIONS.md): world right-handed, z up, metres; `T_world_cam` is
camera-to-world with OpenCV camera axes (x right, y down, z forward); pixel (r, c) covers
[c, c+1) x [r, r+1). Depth is float32 metres; 0, negative or non-finite means "no measurement".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _check_K(K: np.ndarray, where: str) -> np.ndarray:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"{where}: K must be 3x3, got shape {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ValueError(f"{where}: K has non-finite entries")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"{where}: K focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
    if not np.allclose(K[2], [0.0, 0.0, 1.0]):
        raise ValueError(f"{where}: K's last row must be [0, 0, 1], got {K[2].tolist()}")
    return K


def check_rigid(T: np.ndarray, where: str) -> np.ndarray:
    """Return T as float64 4x4 or raise naming `where` if it is not a finite rigid transform."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"{where}: T_world_cam must be 4x4, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{where}: T_world_cam has non-finite entries")
    R = T[:3, :3]
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        raise ValueError(f"{where}: T_world_cam's last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise ValueError(f"{where}: T_world_cam is not rigid (rotation part is not orthonormal with det +1)")
    return T


def depth_from_units(depth: np.ndarray, metres_per_unit: float | None, where: str = "depth") -> np.ndarray:
    """Integer depth (e.g. uint16 millimetres) to float32 metres; the scale must be declared."""
    depth = np.asarray(depth)
    if np.issubdtype(depth.dtype, np.floating):
        return depth.astype(np.float32, copy=False)
    if metres_per_unit is None:
        raise ValueError(
            f"{where}: depth is {depth.dtype} without a declared scale; pass metres_per_unit "
            "(e.g. 0.001 for millimetres, 0.0002 for TUM's 5000 units per metre)"
        )
    if not (np.isfinite(metres_per_unit) and metres_per_unit > 0):
        raise ValueError(f"{where}: metres_per_unit must be positive, got {metres_per_unit}")
    return depth.astype(np.float32) * np.float32(metres_per_unit)


@dataclass(frozen=True, eq=False)
class Frame:
    """One posed RGB-D image. rgb (H, W, 3) uint8, depth (H, W) float32 metres."""

    name: str
    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_world_cam: np.ndarray

    def __post_init__(self) -> None:
        where = f"camera '{self.name}'"
        rgb = np.asarray(self.rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"{where}: rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
        depth = np.asarray(self.depth)
        if not np.issubdtype(depth.dtype, np.floating):
            raise ValueError(
                f"{where}: depth is {depth.dtype}; integer depth needs a declared scale "
                "(convert with ogvla_model.frame.depth_from_units)"
            )
        if depth.shape != rgb.shape[:2]:
            raise ValueError(f"{where}: depth shape {depth.shape} does not match rgb shape {rgb.shape[:2]}")
        object.__setattr__(self, "rgb", rgb)
        object.__setattr__(self, "depth", depth.astype(np.float32, copy=False))
        object.__setattr__(self, "K", _check_K(self.K, where))
        object.__setattr__(self, "T_world_cam", check_rigid(self.T_world_cam, where))

    @property
    def shape(self) -> tuple[int, int]:
        return self.rgb.shape[:2]

    @property
    def valid(self) -> np.ndarray:
        """Mask of pixels with a depth measurement (NaN, inf and <= 0 are missing)."""
        d = self.depth
        return np.isfinite(d) & (d > 0)


@dataclass(frozen=True, eq=False)
class Observation:
    """What a policy sees at one step: frames from any number of cameras plus the instruction.

    `robot_state` is optional proprioception, e.g. {"ee_position": (3,), "ee_quaternion": (4,) xyzw,
    "gripper_open": ()}.
    """

    frames: tuple[Frame, ...]
    instruction: str = ""
    timestamp: float = 0.0
    robot_state: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        frames = tuple(self.frames)
        if not frames:
            raise ValueError("observation has no frames")
        names = [f.name for f in frames]
        if len(set(names)) != len(names):
            raise ValueError(f"observation has duplicate camera names: {names}")
        object.__setattr__(self, "frames", frames)

    @property
    def camera_names(self) -> list[str]:
        return [f.name for f in self.frames]

    def frame(self, name: str) -> Frame:
        for f in self.frames:
            if f.name == name:
                return f
        raise KeyError(f"no camera '{name}' in observation (cameras: {self.camera_names})")
