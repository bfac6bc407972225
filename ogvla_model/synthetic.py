"""Analytic RGB-D scenes of axis-aligned boxes, ray cast through pinhole cameras.

Ground truth for tests (a box's faces are known exactly) and material for demos without a
simulator. Vectorised slab test: one pass per box over all pixels.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .cloud import Workspace
from .frame import Frame, Observation


@dataclass(frozen=True)
class Box:
    center: tuple[float, float, float]
    size: tuple[float, float, float]
    color: tuple[int, int, int]


def look_at(eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0, 0, 1)) -> np.ndarray:
    """Camera-to-world pose (OpenCV axes) at `eye` looking at `target`."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight along `up`
        x = np.cross(z, [0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T


def intrinsics(width: int, height: int, fov_deg: float = 60.0) -> np.ndarray:
    f = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
    return np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]], dtype=np.float64)


def ray_cast(boxes: Sequence[Box], K: np.ndarray, T_world_cam: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) uint8 shaded colours and (H, W) float32 depth along the optical axis (0 = miss)."""
    h, w = shape
    uu, vv = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    rays_cam = np.stack([uu, vv, np.ones_like(uu)], -1).reshape(-1, 3) @ np.linalg.inv(K).T  # z = 1
    d = rays_cam @ T_world_cam[:3, :3].T
    o = T_world_cam[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
    depth = np.full(h * w, np.inf)
    rgb = np.zeros((h * w, 3), dtype=np.float64)
    for box in boxes:
        lo = np.asarray(box.center) - np.asarray(box.size) / 2
        hi = np.asarray(box.center) + np.asarray(box.size) / 2
        with np.errstate(invalid="ignore"):
            t0, t1 = (lo - o) * inv, (hi - o) * inv
        tmin, tmax = np.minimum(t0, t1), np.maximum(t0, t1)
        t_near, t_far = np.nanmax(tmin, axis=1), np.nanmin(tmax, axis=1)
        hit = (t_near <= t_far) & (t_near > 0) & (t_near < depth)
        depth[hit] = t_near[hit]
        # Lambert-ish shading from the hit face's normal so faces are told apart in the views.
        face = np.argmax(tmin[hit], axis=1)
        shade = np.array([0.75, 0.85, 1.0])[face]
        rgb[hit] = np.asarray(box.color) * shade[:, None]
    depth[~np.isfinite(depth)] = 0.0
    return rgb.reshape(h, w, 3).astype(np.uint8), depth.reshape(h, w).astype(np.float32)


CAMERA_EYES = {
    "front": (1.4, 0.0, 0.6),
    "left": (0.2, 1.2, 0.6),
    "right": (0.2, -1.2, 0.6),
    "overhead": (0.25, 0.0, 1.5),
    "agent": (-0.6, 0.0, 0.7),
}
TABLE_WORKSPACE = Workspace((-0.3, -0.5, -0.02, 0.7, 0.5, 0.58))


def tabletop_boxes(seed: int = 0, lift: float = 0.0) -> list[Box]:
    """A table top with three coloured cubes at seeded places; the first (red) one raised by `lift`."""
    rng = np.random.default_rng(seed)
    boxes = [Box((0.2, 0.0, -0.02), (1.0, 1.0, 0.04), (150, 120, 90))]
    palette = [(200, 40, 40), (40, 160, 60), (50, 80, 200)]
    for i, color in enumerate(palette):
        s = float(rng.uniform(0.04, 0.08))
        x, y = rng.uniform([-0.1, -0.3], [0.5, 0.3])
        boxes.append(Box((float(x), float(y), s / 2 + (lift if i == 0 else 0.0)), (s, s, s), color))
    return boxes


def tabletop_observation(
    seed: int = 0, resolution: int | tuple[int, int] = 128, instruction: str = "pick up the red cube",
    lift: float = 0.0, cameras: Sequence[str] | None = None, timestamp: float = 0.0,
) -> Observation:
    """Five cameras (front, left, right, overhead, agent) around `tabletop_boxes(seed, lift)`.
    `resolution` is an int or (height, width)."""
    boxes = tabletop_boxes(seed, lift)
    h, w = (resolution, resolution) if isinstance(resolution, int) else resolution
    K = intrinsics(w, h, 60.0)
    target = (0.2, 0.0, 0.05)
    eyes = CAMERA_EYES
    frames = []
    for name in cameras or list(eyes):
        T = look_at(eyes[name], target)
        rgb, depth = ray_cast(boxes, K, T, (h, w))
        frames.append(Frame(name, rgb, depth, K, T))
    return Observation(tuple(frames), instruction, timestamp)


def write_pickup_session(out: str | Path, seed: int = 0, num_frames: int = 12, resolution: int = 128, fps: float = 4.0) -> Path:
    """A synthetic "pick up the red cube" session: the cube rises over the last third of the frames,
    with an end-effector trajectory (approach, grasp, lift) and its three keyframes annotated."""
    from .keyframe import Keyframe
    from .session import AnnotatedKeyframe, SessionWriter, Trajectory

    red = tabletop_boxes(seed)[1]
    cube = np.asarray(red.center)
    down = Rotation.from_euler("xyz", [np.pi, 0.0, 0.0]).as_quat()  # gripper pointing down
    pre, grasp, lifted = cube + [0, 0, 0.15], cube.copy(), cube + [0, 0, 0.2]
    if num_frames < 4:
        raise ValueError(f"a pickup session needs at least 4 frames, got {num_frames}")
    a, b, last = num_frames // 3, 2 * num_frames // 3, num_frames - 1
    t = np.arange(num_frames)
    waypoints = np.stack([pre + [0, 0, 0.1], pre, grasp, lifted])
    pos = np.stack([np.interp(t, [0, a, b, last], waypoints[:, k]) for k in range(3)], axis=1)
    lift = np.where(t > b, pos[:, 2] - cube[2], 0.0)
    gripper_open = t < b
    writer = SessionWriter(out, list(CAMERA_EYES), TABLE_WORKSPACE, fps, "pick up the red cube",
                           source=f"synthetic:tabletop(seed={seed})")
    for i in range(num_frames):
        writer.append(tabletop_observation(seed, resolution, lift=float(lift[i]), timestamp=i / fps))
    writer.write_trajectory(Trajectory(pos, np.tile(down, (num_frames, 1)), gripper_open))
    writer.write_keyframes([
        AnnotatedKeyframe(a, Keyframe(pre, down, True)),
        AnnotatedKeyframe(b, Keyframe(grasp, down, False)),
        AnnotatedKeyframe(last, Keyframe(lifted, down, False)),
    ])
    return Path(out)
