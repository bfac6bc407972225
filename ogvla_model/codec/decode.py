"""Decoder: annotated images (+ the input views) -> `Keyframe` and diagnostics.

1. unmix each image into translation and rotation heatmaps (heatmaps.py) and smooth them;
2. translation: the 3D argmax over views (argmax3d.py);
3. rotation: per view, atan2 of the rotation peak relative to the decoded point's reprojection;
   x from front, z from top, y from left and right combined (a confidence-weighted circular mean);
4. gripper: the corner disc's colour, a confidence-weighted vote over views.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..keyframe import Keyframe
from ..ortho import OrthoCamera
from .argmax3d import VoxelGrid, argmax_point, score_volume
from .heatmaps import bilinear, extract_heatmaps, gripper_votes, local_peaks, matched_filter, peaks_2d
from .spec import ROTATION_AXIS_OF_VIEW, CodecSpec


@dataclass(frozen=True)
class ViewDiagnostics:
    name: str
    translation_peak: tuple[float, float]  # (col, row) of this view's own 2D peak
    translation_peak_value: float
    reprojection: tuple[float, float]  # the decoded 3D point seen in this view (the paper's blue dot)
    reprojection_error_px: float  # distance between the two
    score_at_point: float  # this view's heatmap at the reprojection
    rotation_axis: str
    rotation_peak: tuple[float, float]
    rotation_deg: float
    rotation_confidence: float
    gripper_open: bool
    consistent: bool  # False: this view disagrees with the others (or shows no hotspot)


@dataclass(frozen=True, eq=False)
class Decoded:
    keyframe: Keyframe
    confidence: float  # geometric mean of the views' heatmaps at the decoded point; ~0 = meaningless
    rotation_confidence: float
    gripper_confidence: float
    views: tuple[ViewDiagnostics, ...]
    heatmaps: np.ndarray  # (V, 2, H, W) as extracted (before smoothing)
    voxel_index: np.ndarray
    score_volume: np.ndarray | None = None
    score_grid: VoxelGrid | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def odd_views(self) -> list[str]:
        return [v.name for v in self.views if not v.consistent]


def _circular_mean(angles: np.ndarray, weights: np.ndarray) -> float:
    w = np.maximum(weights, 1e-9)
    return float(np.arctan2((w * np.sin(angles)).sum(), (w * np.cos(angles)).sum()))


def decode(
    images: np.ndarray,
    cameras: Sequence[OrthoCamera],
    spec: CodecSpec = CodecSpec(),
    views_rgb: np.ndarray | None = None,
    with_volume: bool = False,
    search: str = "branch_and_bound",
) -> Decoded:
    """Decode (V, H, W, 3) uint8 annotated images drawn per `spec` on `cameras`."""
    heat = extract_heatmaps(images, cameras, spec, views_rgb)
    return decode_heatmaps(heat, cameras, spec, with_volume, search, gripper_votes(np.asarray(images), spec))


def decode_heatmaps(
    heatmaps: np.ndarray, cameras: Sequence[OrthoCamera], spec: CodecSpec = CodecSpec(), with_volume: bool = False,
    search: str = "branch_and_bound", gripper: tuple[np.ndarray, np.ndarray] | None = None,
) -> Decoded:
    """(V, 2, H, W) heatmaps -> Decoded. `gripper`: per-view (is open, how sure) read from the
    images' discs; without it the gripper decodes as open with confidence 0."""
    n, h, w = len(cameras), cameras[0].height, cameras[0].width
    if heatmaps.shape != (n, 2, h, w):
        raise ValueError(f"heatmaps have shape {heatmaps.shape}, expected ({n}, 2, {h}, {w})")
    sigma = spec.sigma(w)
    trans = matched_filter(heatmaps[:, 0], sigma)
    point, voxel = argmax_point(trans, cameras, spec.combine, spec.eps, search)

    reproj = np.stack([cam.project(point[None])[0][0] for cam in cameras])
    at_point = bilinear(trans, reproj[:, None, :])[:, 0]
    confidence = float(np.exp(np.mean(np.log(np.maximum(at_point, 1e-12))))) if spec.combine == "product" else float(at_point.mean())
    t_peaks, t_vals = peaks_2d(trans)
    r_peaks, r_vals = local_peaks(heatmaps[:, 1], sigma)
    offset = r_peaks - reproj
    dist = np.linalg.norm(offset, axis=1)
    theta = np.arctan2(-offset[:, 1], offset[:, 0])
    r_conf = np.clip(r_vals, 0, 1) * np.clip(dist / spec.rotation_radius(w), 0, 1)  # precision grows with radius

    euler = np.zeros(3)
    axis_conf = np.zeros(3)
    notes = []
    for axis, label in enumerate("xyz"):
        sel = [i for i, c in enumerate(cameras) if ROTATION_AXIS_OF_VIEW[c.name] == axis]
        if not sel:
            notes.append(f"no view draws rotation about {label}; it decodes as 0")
            continue
        # inverse-variance weights: an angle's error shrinks with radius (and peak height)
        euler[axis] = _circular_mean(theta[sel], r_conf[sel] ** 2)
        axis_conf[axis] = float(np.max(r_conf[sel]))
    euler[1] = np.clip(euler[1], -np.pi / 2, np.pi / 2)  # scipy's "xyz" range for the middle angle
    is_open, sure = gripper if gripper is not None else (np.ones(n, bool), np.zeros(n))
    votes = np.where(is_open, sure, -sure)
    kf = Keyframe.from_euler(point, euler, bool(votes.sum() >= 0))

    err = np.linalg.norm(t_peaks - reproj, axis=1)
    tol = max(2.0, sigma)
    views = tuple(
        ViewDiagnostics(
            name=cam.name,
            translation_peak=(float(t_peaks[i, 0]), float(t_peaks[i, 1])),
            translation_peak_value=float(t_vals[i]),
            reprojection=(float(reproj[i, 0]), float(reproj[i, 1])),
            reprojection_error_px=float(err[i]),
            score_at_point=float(at_point[i]),
            rotation_axis="xyz"[ROTATION_AXIS_OF_VIEW[cam.name]],
            rotation_peak=(float(r_peaks[i, 0]), float(r_peaks[i, 1])),
            rotation_deg=float(np.degrees(theta[i])),
            rotation_confidence=float(r_conf[i]),
            gripper_open=bool(is_open[i]),
            consistent=bool(err[i] <= tol and t_vals[i] >= 0.2),
        )
        for i, cam in enumerate(cameras)
    )
    volume, grid = score_volume(trans, cameras, _volume_resolution(w), spec.combine, spec.eps) if with_volume else (None, None)
    present = [a for a in range(3) if any(ROTATION_AXIS_OF_VIEW[c.name] == a for c in cameras)]
    return Decoded(kf, confidence, float(min(axis_conf[present])) if present else 0.0, float(abs(votes.mean())), views,
                   heatmaps, voxel, volume, grid, notes)


def _volume_resolution(width: int) -> int:
    for r in (56, 64, 32, 28, 16):
        if width % r == 0 and r <= width:
            return r
    return width
