"""SE(3) augmentation (paper §3.4): one rigid motion applied to the cloud and the keyframe together.

Translation uniform within ±max_translation per axis; rotation about the world z axis through the
workspace centre, uniform within ±max_yaw_deg. A sample that would move the keyframe out of the
workspace (or into a view's gripper-disc corner) is drawn again, never clipped.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..cloud import PointCloud, Workspace
from ..keyframe import Keyframe
from ..ortho import OrthoCamera
from .draw_hotspots import check_encodable
from .spec import CodecSpec


def sample_transform(rng: np.random.Generator, centre: np.ndarray, max_translation=(0.1, 0.1, 0.1), max_yaw_deg: float = 90.0) -> np.ndarray:
    yaw = np.radians(rng.uniform(-max_yaw_deg, max_yaw_deg))
    t = rng.uniform(-np.asarray(max_translation), np.asarray(max_translation))
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    T[:3, 3] = centre - T[:3, :3] @ centre + t
    return T


def augment(
    cloud: PointCloud,
    keyframe: Keyframe,
    workspace: Workspace,
    rng: np.random.Generator,
    cameras: Sequence[OrthoCamera] | None = None,
    spec: CodecSpec = CodecSpec(),
    max_translation: Sequence[float] = (0.1, 0.1, 0.1),
    max_yaw_deg: float = 90.0,
    max_tries: int = 100,
) -> tuple[PointCloud, Keyframe, np.ndarray]:
    """(moved cloud, moved keyframe, the 4x4 transform). With `cameras`, the keyframe also stays
    drawable on them. Raises ValueError after `max_tries` rejected samples."""
    for _ in range(max_tries):
        T = sample_transform(rng, workspace.center, max_translation, max_yaw_deg)
        R = Rotation.from_matrix(T[:3, :3])
        moved = Keyframe(T[:3, :3] @ keyframe.position + T[:3, 3], (R * keyframe.rotation).as_quat(),
                         keyframe.gripper_open, keyframe.ignore_collisions)
        if not workspace.contains(moved.position):
            continue
        if cameras is not None:
            try:
                check_encodable(moved, cameras, workspace, spec)
            except ValueError:
                continue
        return cloud.transformed(T), moved, T
    raise ValueError(f"no augmentation within {max_tries} tries keeps keyframe {np.round(keyframe.position, 3).tolist()} inside the workspace")
