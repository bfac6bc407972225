"""Camera fusion: unproject posed RGB-D frames to one coloured point cloud, crop to the workspace."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from .frame import Frame


@dataclass(frozen=True, eq=False)
class Workspace:
    """Axis-aligned bounds [xmin, ymin, zmin, xmax, ymax, zmax] in metres (world frame)."""

    bounds: tuple[float, float, float, float, float, float]

    def __post_init__(self) -> None:
        b = np.asarray(self.bounds, dtype=np.float64)
        if b.shape != (6,) or not np.all(np.isfinite(b)):
            raise ValueError(f"workspace bounds must be 6 finite numbers [xmin,ymin,zmin,xmax,ymax,zmax], got {self.bounds}")
        if np.any(b[3:] <= b[:3]):
            raise ValueError(f"workspace bounds need min < max on every axis, got {b.tolist()}")
        object.__setattr__(self, "bounds", tuple(float(v) for v in b))

    @property
    def lo(self) -> np.ndarray:
        return np.asarray(self.bounds[:3])

    @property
    def hi(self) -> np.ndarray:
        return np.asarray(self.bounds[3:])

    @property
    def center(self) -> np.ndarray:
        return (self.lo + self.hi) / 2

    @property
    def side(self) -> float:
        """Side of the cube the views render: the largest extent, so all views share one scale."""
        return float(np.max(self.hi - self.lo))

    def contains(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points)
        return np.all((p >= self.lo) & (p <= self.hi), axis=-1)


@dataclass(frozen=True, eq=False)
class PointCloud:
    """points (N, 3) float32 world metres, colors (N, 3) uint8."""

    points: np.ndarray
    colors: np.ndarray

    def __post_init__(self) -> None:
        p, c = np.asarray(self.points), np.asarray(self.colors)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"point cloud points must be (N, 3), got {p.shape}")
        if c.shape != p.shape or c.dtype != np.uint8:
            raise ValueError(f"point cloud colors must be (N, 3) uint8 like points {p.shape}, got {c.shape} {c.dtype}")
        object.__setattr__(self, "points", p.astype(np.float32, copy=False))

    def __len__(self) -> int:
        return len(self.points)

    def select(self, mask: np.ndarray) -> "PointCloud":
        return PointCloud(self.points[mask], self.colors[mask])

    def transformed(self, T: np.ndarray) -> "PointCloud":
        """The cloud moved by the 4x4 rigid transform T (world to world)."""
        T = np.asarray(T, dtype=np.float32)
        return PointCloud(self.points @ T[:3, :3].T + T[:3, 3], self.colors)


@functools.lru_cache(maxsize=32)
def _cached_rays(K_bytes: bytes, h: int, w: int) -> np.ndarray:
    rays = _pixel_rays(np.frombuffer(K_bytes).reshape(3, 3), (h, w))
    rays.flags.writeable = False
    return rays


def _pixel_rays(K: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) camera-frame rays with z = 1 through each pixel centre (c + 0.5, r + 0.5)."""
    h, w = shape
    u = np.arange(w, dtype=np.float64) + 0.5
    v = np.arange(h, dtype=np.float64) + 0.5
    uu, vv = np.meshgrid(u, v)
    pix = np.stack([uu, vv, np.ones_like(uu)], axis=-1)
    return (pix @ np.linalg.inv(K).T).astype(np.float32)


def unproject(frame: Frame) -> PointCloud:
    """Every valid depth pixel of `frame` as a world point with its colour (depth is along the optical axis)."""
    valid = frame.valid
    # Rays are cached per (K, shape): a live camera re-uses them every step.
    rays = _cached_rays(np.ascontiguousarray(frame.K, dtype=np.float64).tobytes(), *frame.shape)[valid]
    T = frame.T_world_cam.astype(np.float32)
    # world = R (ray * z) + t, with R folded into the rays first (one (N,3)x(3,3) product).
    world = (rays @ T[:3, :3].T) * frame.depth[valid][:, None] + T[:3, 3]
    return PointCloud(world, frame.rgb[valid])


def project(points: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points -> (N, 2) continuous pixel coords (col, row) and (N,) depth along the optical axis."""
    T_cam_world = np.linalg.inv(T_world_cam)
    cam = np.asarray(points, dtype=np.float64) @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    z = cam[:, 2]
    pix = cam @ np.asarray(K, dtype=np.float64).T
    return pix[:, :2] / z[:, None], z


def fuse(frames: Iterable[Frame], workspace: Workspace | None = None, frame_index: int | None = None) -> PointCloud:
    """Union of the frames' clouds, cropped to `workspace` when given.

    Raises ValueError naming the camera (and frame index, when given) for a camera with no valid
    depth, and naming the bounds when every point falls outside the workspace.
    """
    at = f"frame {frame_index}, " if frame_index is not None else ""
    clouds = []
    for frame in frames:
        cloud = unproject(frame)
        if len(cloud) == 0:
            raise ValueError(f"{at}camera '{frame.name}': no valid depth pixels (all zero, negative or non-finite)")
        clouds.append(cloud)
    if not clouds:
        raise ValueError(f"{at}no frames to fuse")
    fused = PointCloud(np.concatenate([c.points for c in clouds]), np.concatenate([c.colors for c in clouds]))
    if workspace is None:
        return fused
    cropped = crop(fused, workspace)
    if len(cropped) == 0:
        raise ValueError(f"{at}all {len(fused)} points lie outside the workspace {list(workspace.bounds)}")
    return cropped


def crop(cloud: PointCloud, workspace: Workspace) -> PointCloud:
    """Points inside the workspace bounds (inclusive)."""
    return cloud.select(workspace.contains(cloud.points))

