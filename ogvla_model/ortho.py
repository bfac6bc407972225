"""The canonical orthographic cameras (paper §3.2; the GUIDE's table pins their axes).

Every view renders the cube of side `workspace.side` centred on the workspace, so all views share
one metres-per-pixel scale. The robot stands at -x facing +x:

| view  | looks along | image right | image up |
|-------|-------------|-------------|----------|
| front | -x          | +y          | +z       |
| top   | -z          | -y          | +x       |
| left  | -y          | -x          | +z       |
| right | +y          | +x          | +z       |
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .cloud import Workspace

# name -> (forward, right, up) unit vectors in the world frame
VIEW_AXES: dict[str, tuple[tuple[int, int, int], tuple[int, int, int], tuple[int, int, int]]] = {
    "front": ((-1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "top": ((0, 0, -1), (0, -1, 0), (1, 0, 0)),
    "left": ((0, -1, 0), (-1, 0, 0), (0, 0, 1)),
    "right": ((0, 1, 0), (1, 0, 0), (0, 0, 1)),
}
DEFAULT_VIEWS = ("front", "top", "left", "right")


@dataclass(frozen=True, eq=False)
class OrthoCamera:
    """An orthographic camera framing a cube of side `side` centred at `center`.

    Pixel coordinates are continuous (col, row); pixel (r, c) covers [c, c+1) x [r, r+1).
    Depth is the distance from the cube's near face along `forward`, in [0, side].
    """

    name: str
    center: np.ndarray
    side: float
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    height: int
    width: int

    @property
    def metres_per_pixel(self) -> float:
        return self.side / self.width

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world points -> (N, 2) pixel coords (col, row) and (N,) depth."""
        d = np.asarray(points, dtype=np.float64) - self.center
        col = (d @ self.right / self.side + 0.5) * self.width
        row = (0.5 - d @ self.up / self.side) * self.height
        depth = d @ self.forward + self.side / 2
        return np.stack([col, row], axis=-1), depth

    def unproject(self, pixels: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """(N, 2) pixel coords (col, row) and (N,) depth -> (N, 3) world points."""
        pixels = np.asarray(pixels, dtype=np.float64)
        depth = np.asarray(depth, dtype=np.float64)
        a = (pixels[..., 0] / self.width - 0.5) * self.side
        b = (0.5 - pixels[..., 1] / self.height) * self.side
        c = depth - self.side / 2
        return self.center + a[..., None] * self.right + b[..., None] * self.up + c[..., None] * self.forward

    @property
    def T_world_cam(self) -> np.ndarray:
        """Pose in OpenCV axes (x right, y down, z forward) at the centre of the cube's near face."""
        T = np.eye(4)
        T[:3, :3] = np.stack([self.right, -self.up, self.forward], axis=1)
        T[:3, 3] = self.center - self.forward * self.side / 2
        return T


def canonical_views(
    workspace: Workspace, names: Sequence[str] = DEFAULT_VIEWS, resolution: int | tuple[int, int] = 224
) -> tuple[OrthoCamera, ...]:
    """The named canonical cameras for `workspace` at `resolution` (int or (height, width))."""
    height, width = (resolution, resolution) if isinstance(resolution, int) else resolution
    if height <= 0 or width <= 0:
        raise ValueError(f"view resolution must be positive, got {resolution}")
    unknown = [n for n in names if n not in VIEW_AXES]
    if unknown:
        raise ValueError(f"unknown view names {unknown}; valid: {sorted(VIEW_AXES)}")
    if len(set(names)) != len(names) or not names:
        raise ValueError(f"view names must be distinct and non-empty, got {list(names)}")
    cams = []
    for n in names:
        f, r, u = (np.asarray(v, dtype=np.float64) for v in VIEW_AXES[n])
        cams.append(OrthoCamera(n, workspace.center, workspace.side, f, r, u, int(height), int(width)))
    return tuple(cams)
