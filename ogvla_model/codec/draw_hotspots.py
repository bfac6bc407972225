"""Encoder: a keyframe drawn as hotspots on each canonical view (paper §3, Fig. 2).

Per view: a red Gaussian at the projected position; a rotation Gaussian (yellow/blue/green for the
view's axis) at `rotation_radius` from it, at angle theta = that Euler angle measured from the
image's horizontal-right axis, counter-clockwise (image rows grow downwards); a gripper disc in the
top-left corner. Border rule: where the rotation hotspot would leave the image (or enter the disc's
corner), it moves inward along the same ray as far as needed; the angle, which is all the
decoder reads, is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..cloud import Workspace
from ..keyframe import Keyframe
from ..ortho import OrthoCamera
from .spec import (
    GRIPPER_CLOSED_COLOUR,
    GRIPPER_OPEN_COLOUR,
    ROTATION_AXIS_OF_VIEW,
    ROTATION_COLOURS,
    TRANSLATION_COLOUR,
    CodecSpec,
)


@dataclass(frozen=True, eq=False)
class ActionImages:
    """images (V, H, W, 3) uint8 annotated views; heatmaps (V, 2, H, W) float32 in [0, 1]:
    channel 0 translation, channel 1 the view's rotation hotspot. Pixel positions (col, row)."""

    images: np.ndarray
    heatmaps: np.ndarray
    translation_px: np.ndarray  # (V, 2)
    rotation_px: np.ndarray  # (V, 2)


def gaussian_window(shape: tuple[int, int], centre: np.ndarray, sigma: float) -> tuple[tuple[slice, slice], np.ndarray]:
    """A Gaussian with peak 1 at continuous (col, row) `centre` (pixel centres at +0.5), cut at
    4 sigma (below 1/2 of a uint8 step): the window's slices and values."""
    h, w = shape
    rad = int(np.ceil(4 * sigma))
    c, r = int(np.floor(centre[0])), int(np.floor(centre[1]))
    c0, c1, r0, r1 = max(c - rad, 0), min(c + rad + 1, w), max(r - rad, 0), min(r + rad + 1, h)
    gx = np.exp(-((np.arange(c0, c1, dtype=np.float32) + 0.5 - centre[0]) ** 2) / (2 * sigma**2))
    gy = np.exp(-((np.arange(r0, r1, dtype=np.float32) + 0.5 - centre[1]) ** 2) / (2 * sigma**2))
    return (slice(r0, r1), slice(c0, c1)), np.outer(gy, gx).astype(np.float32)


def check_encodable(keyframe: Keyframe, cameras: Sequence[OrthoCamera], workspace: Workspace, spec: CodecSpec) -> np.ndarray:
    """(V, 2) translation pixels, or ValueError when the keyframe is outside the workspace or lands
    in a view's gripper-disc corner."""
    p = keyframe.position
    if not workspace.contains(p):
        raise ValueError(f"keyframe position {np.round(p, 4).tolist()} lies outside the workspace {list(workspace.bounds)}")
    uv = np.stack([cam.project(p[None])[0][0] for cam in cameras])
    for cam, (c, r) in zip(cameras, uv):
        corner = spec.reserved_corner(cam.width)
        if c < corner and r < corner:
            raise ValueError(
                f"keyframe position {np.round(p, 4).tolist()} projects into the gripper-disc corner of view "
                f"'{cam.name}' (pixel {c:.1f}, {r:.1f}); it cannot be drawn there"
            )
    return uv


def rotation_centre(t: np.ndarray, theta: float, shape: tuple[int, int], spec: CodecSpec) -> np.ndarray:
    """Where the rotation hotspot goes: on the ray at angle theta from t, as far out as the paper's
    radius allows while its peak pixel keeps a neighbour on every side (1 px from the border)
    and it stays out of the disc corner. Only a translation within a few pixels of the border
    with the angle pointing outwards gets a short radius; the decoder's rotation confidence
    (peak x radius / full radius) then says how far to trust that angle."""
    h, w = shape
    direction = np.array([np.cos(theta), -np.sin(theta)])
    radii = np.linspace(spec.rotation_radius(w), 0.0, 121)
    cand = t[None, :] + radii[:, None] * direction[None, :]
    corner = spec.reserved_corner(w)
    m = 1.0
    ok = (cand[:, 0] >= m) & (cand[:, 0] <= w - m) & (cand[:, 1] >= m) & (cand[:, 1] <= h - m)
    ok &= ~((cand[:, 0] < corner) & (cand[:, 1] < corner))
    return cand[np.argmax(ok)] if ok.any() else t


def encode(
    keyframe: Keyframe,
    cameras: Sequence[OrthoCamera],
    workspace: Workspace,
    spec: CodecSpec = CodecSpec(),
    views_rgb: np.ndarray | None = None,
) -> ActionImages:
    """Draw `keyframe` on every view. `views_rgb` (V, H, W, 3) uint8 is the scene behind the
    hotspots, required by the reconstruction and faded modes."""
    h, w = cameras[0].height, cameras[0].width
    n = len(cameras)
    if views_rgb is not None and len(views_rgb) != n:
        raise ValueError(f"got {len(views_rgb)} rendered views for {n} cameras")
    t_px = check_encodable(keyframe, cameras, workspace, spec)
    euler = keyframe.euler
    sigma = spec.sigma(w)
    images = spec.background_uint8(views_rgb, (n, h, w, 3))
    heatmaps = np.zeros((n, 2, h, w), dtype=np.float32)
    r_px = np.zeros((n, 2))
    disc = spec.disc_mask(w)
    corner = (slice(0, disc.shape[0]), slice(0, disc.shape[1]))
    gripper = np.round(spec.palette(GRIPPER_OPEN_COLOUR if keyframe.gripper_open else GRIPPER_CLOSED_COLOUR) * 255)
    for v, cam in enumerate(cameras):
        axis = ROTATION_AXIS_OF_VIEW[cam.name]
        r_px[v] = rotation_centre(t_px[v], float(euler[axis]), (h, w), spec)
        # rotation first, translation on top: where the two overlap (a short radius at the border)
        # the translation alpha stays exact and only the rotation one is dimmed
        for channel, centre, colour in ((1, r_px[v], ROTATION_COLOURS[axis]), (0, t_px[v], TRANSLATION_COLOUR)):
            win, g = gaussian_window((h, w), centre, sigma)
            heatmaps[v, channel][win] = g
            patch = images[v][win].astype(np.float32)
            patch += g[..., None] * (spec.palette(colour) * 255 - patch)
            images[v][win] = np.round(patch).astype(np.uint8)
        images[v][corner][disc] = gripper
    return ActionImages(images, heatmaps, t_px, r_px)
