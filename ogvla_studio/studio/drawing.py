"""Pure drawing helpers for the studio: overlays on view images, the gripper mesh, workspace edges."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import trimesh

from ogvla_model.cloud import Workspace

def wxyz(rotation) -> np.ndarray:
    """A scipy Rotation as viser's (w, x, y, z) quaternion."""
    x, y, z, w = rotation.as_quat()
    return np.array([w, x, y, z])


REPROJECTION_COLOUR = (0, 140, 255)  # the paper's blue dot
PEAK_COLOUR = (255, 255, 255)
ROTATION_PEAK_COLOUR = (255, 0, 255)


def disc(img: np.ndarray, centre: Sequence[float], radius: float, colour, ring: bool = False) -> None:
    """Draw a filled disc (or a 1.5 px ring) at continuous (col, row) `centre`, in place."""
    h, w = img.shape[:2]
    c, r = float(centre[0]), float(centre[1])
    if not (np.isfinite(c) and np.isfinite(r)):
        return
    c0, c1 = max(int(c - radius - 2), 0), min(int(c + radius + 3), w)
    r0, r1 = max(int(r - radius - 2), 0), min(int(r + radius + 3), h)
    if c0 >= c1 or r0 >= r1:
        return
    yy, xx = np.mgrid[r0:r1, c0:c1] + 0.5
    d = np.hypot(xx - c, yy - r)
    mask = (np.abs(d - radius) <= 0.75) if ring else (d <= radius)
    img[r0:r1, c0:c1][mask] = colour


def heat_image(heatmaps: np.ndarray) -> np.ndarray:
    """(2, H, W) translation/rotation heatmaps -> an RGB picture: translation red, rotation green."""
    t, r = (np.clip(h / max(float(h.max()), 1e-6), 0, 1) for h in heatmaps)
    return (np.stack([t, r, np.zeros_like(t)], -1) * 255).astype(np.uint8)


def annotate(image: np.ndarray, view_diag, scale: float = 1.0) -> np.ndarray:
    """A copy of `image` with the decoded point's reprojection (blue), the view's own peak (white
    ring) and the rotation peak (magenta ring)."""
    out = image.copy()
    r = max(2.0, 3.0 * scale)
    disc(out, view_diag.translation_peak, r + 2, PEAK_COLOUR, ring=True)
    disc(out, view_diag.rotation_peak, r + 2, ROTATION_PEAK_COLOUR, ring=True)
    disc(out, view_diag.reprojection, r, REPROJECTION_COLOUR)
    return out


def grid(images: Sequence[np.ndarray], columns: int = 2, pad: int = 2) -> np.ndarray:
    """Tile equally sized images (H, W, 3) into a grid with a grey border."""
    h, w = images[0].shape[:2]
    rows = -(-len(images) // columns)
    out = np.full((rows * (h + pad) + pad, columns * (w + pad) + pad, 3), 90, np.uint8)
    for i, im in enumerate(images):
        r, c = divmod(i, columns)
        out[pad + r * (h + pad) : pad + r * (h + pad) + h, pad + c * (w + pad) : pad + c * (w + pad) + w] = im
    return out


def gripper_mesh(open_: bool, colour=(60, 200, 90)) -> trimesh.Trimesh:
    """A parallel-jaw gripper in the end-effector frame: fingertips at the origin, fingers along
    +z (the approach direction), jaws opening along y, the palm behind them."""
    gap = 0.04 if open_ else 0.012
    parts = [trimesh.creation.box((0.02, 0.1, 0.02), trimesh.transformations.translation_matrix((0, 0, -0.06)))]
    for side in (-1, 1):
        parts.append(trimesh.creation.box((0.018, 0.01, 0.05), trimesh.transformations.translation_matrix((0, side * (gap + 0.005), -0.025))))
    parts.append(trimesh.creation.cylinder(0.008, 0.05, transform=trimesh.transformations.translation_matrix((0, 0, -0.095))))
    mesh = trimesh.util.concatenate(parts)
    mesh.visual.face_colors = np.array([*colour, 255], dtype=np.uint8)
    return mesh


def box_edges(workspace: Workspace) -> np.ndarray:
    """(12, 2, 3) line segments of the workspace box."""
    lo, hi = workspace.lo, workspace.hi
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    pairs = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    return np.stack([corners[[a, b]] for a, b in pairs])


def timeline(speed: np.ndarray, gripper_open: np.ndarray, valid: np.ndarray, suggestions: Sequence[int],
             keyframes: Sequence[int], current: int, selected: int | None = None, width: int = 640,
             height: int = 72) -> np.ndarray:
    """A recording's timeline as an RGB strip: the arm's speed (grey curve), the gripper (green band
    open, red closed), unusable frames (dark red), suggestions (yellow ticks), keyframes (cyan; the
    selected one white) and the current frame (a white cursor)."""
    n = len(speed)
    img = np.full((height, width, 3), 30, np.uint8)
    col = np.minimum((np.arange(width) * n) // width, n - 1)  # the frame under each pixel column
    band = height - 10
    img[band:] = np.where(gripper_open[col][:, None], (40, 160, 70), (170, 50, 50))[None]
    img[:band, ~valid[col]] = (90, 20, 20)
    s = np.nan_to_num(speed / max(float(np.nanmax(speed)) if np.isfinite(speed).any() else 1.0, 1e-9))
    rows = np.clip(((1 - s[col]) * (band - 4)).astype(int) + 2, 0, band - 1)
    img[rows, np.arange(width)] = (170, 170, 170)
    x = lambda f: int((f + 0.5) * width / n)
    for f in suggestions:
        img[: band // 3, max(x(f) - 1, 0) : x(f) + 2] = (240, 200, 0)
    for f in keyframes:
        img[band // 3 : band, max(x(f) - 1, 0) : x(f) + 2] = (255, 255, 255) if f == selected else (0, 200, 255)
    img[:, max(x(current) - 1, 0) : x(current) + 1] = (255, 255, 255)
    return img
