"""Point renderer: a fused cloud -> per-view RGB and depth images with a z-buffer.

Nearest point wins per pixel; a splat of radius r lets a point cover every pixel within r
(digital disc dx² + dy² <= r(r+1)). The splat is computed on the radius-0 z-buffer with shifted
minima, which is exactly "nearest point among those whose footprint covers the pixel" and costs
O(pixels · footprint) instead of O(points · footprint).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .cloud import PointCloud
from .ortho import OrthoCamera


@dataclass(frozen=True, eq=False)
class OrthoViews:
    """Rendered canonical views. rgb (V, H, W, 3) uint8; depth (V, H, W) float32 metres from the
    near face, 0 where no point landed."""

    cameras: tuple[OrthoCamera, ...]
    rgb: np.ndarray
    depth: np.ndarray

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.cameras]

    @property
    def coverage(self) -> dict[str, float]:
        """Fraction of each view's pixels that show a point."""
        return {c.name: float(np.mean(d > 0)) for c, d in zip(self.cameras, self.depth)}

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no view '{name}' (views: {self.names})") from None


def _splat_offsets(radius: int) -> list[tuple[int, int]]:
    r = int(radius)
    return [(dy, dx) for dy in range(-r, r + 1) for dx in range(-r, r + 1) if dx * dx + dy * dy <= r * (r + 1)]


def _project_all(cloud: PointCloud, cameras: Sequence[OrthoCamera]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project every point into every view with one matmul: (V, N) int col, int row, float depth."""
    rows, offsets = [], []
    for c in cameras:
        A = np.stack([c.right * c.width / c.side, -c.up * c.height / c.side, c.forward])
        rows.append(A)
        offsets.append(np.array([c.width / 2, c.height / 2, c.side / 2]) - A @ c.center)
    A = np.concatenate(rows).astype(np.float32)  # (3V, 3)
    proj = (A @ cloud.points.T + np.concatenate(offsets).astype(np.float32)[:, None]).reshape(len(cameras), 3, -1)
    return np.floor(proj[:, 0]).astype(np.int64), np.floor(proj[:, 1]).astype(np.int64), proj[:, 2]


_EMPTY = np.iinfo(np.int64).max


def render_views(
    cloud: PointCloud,
    cameras: Sequence[OrthoCamera],
    splat_radius: int = 1,
    background: Sequence[int] = (0, 0, 0),
) -> OrthoViews:
    """Render `cloud` from every camera (the canonical set from `ortho.canonical_views`).

    All views must share one resolution. Each pixel shows the nearest point whose splat covers it.
    """
    if len(background) != 3 or any(not 0 <= int(v) <= 255 for v in background):
        raise ValueError(f"background must be three values in 0..255, got {background}")
    if splat_radius < 0:
        raise ValueError(f"splat_radius must be >= 0, got {splat_radius}")
    if len({(c.height, c.width) for c in cameras}) != 1:
        raise ValueError("all views must share one resolution")
    if len(cloud) >= 2**31:
        raise ValueError(f"point cloud too large to render ({len(cloud)} points)")
    n_views, h, w = len(cameras), cameras[0].height, cameras[0].width
    col, row, depth = _project_all(cloud, cameras)
    sides = np.asarray([c.side for c in cameras], dtype=np.float32)[:, None]
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h) & (depth >= 0) & (depth <= sides)
    # One int64 key per (point, view): non-negative float32 depth bits (order-preserving as
    # integers) in the high word, the point index in the low word. The min key is the nearest
    # point *and* names it, so the z-buffer and the splat are plain minima. The buffer carries an
    # r-pixel empty border so that the splat's shifted views need no padding copy.
    r = int(splat_radius)
    hp, wp = h + 2 * r, w + 2 * r
    view_offset = (np.arange(n_views, dtype=np.int64) * (hp * wp))[:, None]
    lin = (view_offset + (row + r) * wp + (col + r))[inside]
    point = np.broadcast_to(np.arange(len(cloud), dtype=np.int64), inside.shape)[inside]
    keys = (depth[inside].view(np.int32).astype(np.int64) << 32) | point
    padded = np.full(n_views * hp * wp, _EMPTY, dtype=np.int64)
    np.minimum.at(padded, lin, keys)
    padded = padded.reshape(n_views, hp, wp)
    best = padded[:, r : r + h, r : r + w].copy()
    for dy, dx in _splat_offsets(r):
        if dy or dx:
            np.minimum(best, padded[:, r + dy : r + dy + h, r + dx : r + dx + w], out=best)

    # Empty pixels hold index 0xFFFFFFFF, which mode="clip" maps to the appended background.
    palette = np.concatenate([cloud.colors, np.asarray(background, dtype=np.uint8)[None]])
    rgb = np.take(palette, best & 0xFFFFFFFF, axis=0, mode="clip")
    depth_img = (best >> 32).astype(np.int32).view(np.float32)
    depth_img[best == _EMPTY] = 0.0
    return OrthoViews(tuple(cameras), rgb, depth_img)
