"""The 3D argmax (paper eq. 2): p = argmax_p prod_c (H_c[project_c(p)] + eps), or RVT's mean.

The canonical views are axis-aligned and share one scale, so the voxel (i, j, k) of the N^3 grid
over the rendered cube projects onto pixel centres, where bilinear sampling is exact, and each
view's heatmap is a 2D function of two world axes: the score factorises into a product of 2D maps.

Search: branch and bound. Block maxima of each map bound the score of every voxel of an 8^3 cell
from above; cells are refined in order of their bound until no remaining bound beats the best
voxel found, which makes the answer the dense argmax (ties aside) at a fraction of the cost.
A log-quadratic fit along each axis through the best voxel then gives the sub-voxel position
(exact for Gaussian hotspots, whose log-product is quadratic).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

from ..ortho import OrthoCamera
from .heatmaps import WINDOW, log_quadratic_vertex

Combine = Literal["product", "mean"]
CELL = 8


@dataclass(frozen=True, eq=False)
class VoxelGrid:
    """The N^3 voxel grid over the cube that every view renders."""

    origin: np.ndarray  # world position of the cube's minimum corner
    voxel: float  # metres per voxel (= metres per pixel)
    n: int

    def centre(self, index: np.ndarray) -> np.ndarray:
        return self.origin + (np.asarray(index, dtype=np.float64) + 0.5) * self.voxel


@dataclass(frozen=True, eq=False)
class AxisMaps:
    """Each view's heatmap re-indexed by world axes: maps[v][i_a, i_b] with axes[v] = (a, b), a < b."""

    maps: tuple[np.ndarray, ...]
    axes: tuple[tuple[int, int], ...]
    grid: VoxelGrid


def _axis_and_sign(vec: np.ndarray, cam: str) -> tuple[int, int]:
    a = int(np.argmax(np.abs(vec)))
    if not np.isclose(abs(vec[a]), 1.0):
        raise ValueError(f"view '{cam}' is not axis-aligned; the factorised 3D argmax needs canonical views")
    return a, int(np.sign(vec[a]))


def axis_maps(heatmaps: np.ndarray, cameras: Sequence[OrthoCamera]) -> AxisMaps:
    """(V, H, W) heatmaps -> per-view maps indexed by voxel indices of two world axes."""
    n = cameras[0].width
    if any(c.width != n or c.height != n for c in cameras):
        raise ValueError("the 3D argmax needs square views of one resolution")
    maps, axes = [], []
    for heat, cam in zip(heatmaps, cameras):
        a, sa = _axis_and_sign(cam.right, cam.name)
        b, sb = _axis_and_sign(cam.up, cam.name)
        m = heat.T  # [col, row]
        if sa < 0:
            m = m[::-1, :]
        if sb > 0:  # rows grow downwards, so "up = +axis" means row = N-1-index
            m = m[:, ::-1]
        if a > b:
            m, (a, b) = m.T, (b, a)
        maps.append(np.ascontiguousarray(m, dtype=np.float32))
        axes.append((a, b))
    cam = cameras[0]
    grid = VoxelGrid(cam.center - cam.side / 2, cam.side / n, n)
    return AxisMaps(tuple(maps), tuple(axes), grid)


def _block_scores(am: AxisMaps, lo: np.ndarray, size: int, combine: Combine, eps: float) -> np.ndarray:
    """Scores of the voxels lo + [0, size)^3 (clipped to the grid) as a 3D array.

    Views that see the same pair of axes (left and right) are combined in 2D first, so the 3D
    broadcast costs two operations over the block, not one per view."""
    by_pair: dict[tuple[int, int], np.ndarray] = {}
    for m, (a, b) in zip(am.maps, am.axes):
        block = m[lo[a] : lo[a] + size, lo[b] : lo[b] + size]
        term = block + eps if combine == "product" else block
        prev = by_pair.get((a, b))
        by_pair[(a, b)] = term if prev is None else (prev * term if combine == "product" else prev + term)
    out = None
    for (a, b), term in by_pair.items():
        t = np.expand_dims(term, ({0, 1, 2} - {a, b}).pop())
        out = t if out is None else (out * t if combine == "product" else out + t)
    return out if combine == "product" else out / len(am.maps)


def _pooled(am: AxisMaps, factor: int) -> AxisMaps:
    """Block maxima of every map over factor x factor blocks (zero-padded to whole blocks): each
    coarse voxel's score bounds the scores of the fine voxels inside it from above."""
    pooled = []
    for m in am.maps:
        nb = -(-m.shape[0] // factor)
        pad = np.zeros((nb * factor, nb * factor), dtype=np.float32)
        pad[: m.shape[0], : m.shape[1]] = m
        # rows first (contiguous, on the big array), then columns on the small one
        pooled.append(pad.reshape(nb, factor, nb * factor).max(axis=1).reshape(nb, nb, factor).max(axis=2))
    return AxisMaps(tuple(pooled), am.axes, VoxelGrid(am.grid.origin, am.grid.voxel * factor, -(-am.grid.n // factor)))


def _by_bound(bound: np.ndarray, head: int):
    """Cell indices in order of decreasing bound; only the best `head` are sorted up front, the
    rest lazily (one or two cells usually settle the search)."""
    top = min(len(bound), head)
    first = np.argpartition(-bound, top - 1)[:top]
    yield from first[np.argsort(-bound[first], kind="stable")]
    if top < len(bound):
        rest = np.setdiff1d(np.arange(len(bound)), first)
        yield from rest[np.argsort(-bound[rest], kind="stable")]


def dense_scores(am: AxisMaps, combine: Combine = "product", eps: float = 1e-3) -> np.ndarray:
    """Every voxel of the N^3 grid scored: the reference the fast search must agree with."""
    return _block_scores(am, np.zeros(3, dtype=np.int64), am.grid.n, combine, eps)


def argmax_dense(am: AxisMaps, combine: Combine = "product", eps: float = 1e-3) -> np.ndarray:
    s = dense_scores(am, combine, eps)
    return np.asarray(np.unravel_index(int(np.argmax(s)), s.shape))


def argmax_voxel(am: AxisMaps, combine: Combine = "product", eps: float = 1e-3, head: int = 32) -> tuple[np.ndarray, float]:
    """Branch and bound over 8^3 cells: (best voxel index (3,), its score)."""
    coarse = _pooled(am, CELL)
    nc = coarse.grid.n
    bound = _block_scores(coarse, np.zeros(3, dtype=np.int64), nc, combine, eps).ravel()
    best_score, best_index = -np.inf, np.zeros(3, dtype=np.int64)
    for cell in _by_bound(bound, head):
        if bound[cell] <= best_score:
            break
        lo = np.asarray(np.unravel_index(int(cell), (nc, nc, nc))) * CELL
        s = _block_scores(am, lo, CELL, combine, eps)
        k = int(np.argmax(s))
        if s.flat[k] > best_score:
            best_score = float(s.flat[k])
            best_index = lo + np.asarray(np.unravel_index(k, s.shape))
    return best_index, best_score


def refine_subvoxel(am: AxisMaps, index: np.ndarray, combine: Combine = "product", eps: float = 1e-3) -> np.ndarray:
    """Continuous voxel coordinates (3,) of the peak near `index`: a log-quadratic fit of the
    score along each axis through `index` (5 voxels, cut at the grid's edge)."""
    n = am.grid.n
    values, valid = [], []
    for axis in range(3):
        line = index[None, :].repeat(len(WINDOW), 0)
        line[:, axis] += WINDOW
        ok = (line[:, axis] >= 0) & (line[:, axis] < n)
        line = np.clip(line, 0, n - 1)
        terms = [m[line[:, a], line[:, b]] for m, (a, b) in zip(am.maps, am.axes)]
        values.append(np.prod([t + eps for t in terms], axis=0) if combine == "product" else np.mean(terms, axis=0))
        valid.append(ok)
    return index + log_quadratic_vertex(np.stack(values), np.stack(valid), WINDOW)


def argmax_point(
    heatmaps: np.ndarray, cameras: Sequence[OrthoCamera], combine: Combine = "product", eps: float = 1e-3,
    search: Literal["branch_and_bound", "dense"] = "branch_and_bound",
) -> tuple[np.ndarray, np.ndarray]:
    """(V, H, W) translation heatmaps -> (world point (3,), integer voxel index (3,)).
    `search="dense"` scores all N^3 voxels instead (the reference; ~10-50x slower)."""
    am = axis_maps(heatmaps, cameras)
    index = argmax_voxel(am, combine, eps)[0] if search == "branch_and_bound" else argmax_dense(am, combine, eps)
    return am.grid.origin + (refine_subvoxel(am, index, combine, eps) + 0.5) * am.grid.voxel, index


def score_volume(
    heatmaps: np.ndarray, cameras: Sequence[OrthoCamera], resolution: int = 56, combine: Combine = "product", eps: float = 1e-3
) -> tuple[np.ndarray, VoxelGrid]:
    """A coarse (R, R, R) score volume normalised to max 1 (block maxima), for showing where the
    views agree; R must divide the view width."""
    am = axis_maps(heatmaps, cameras)
    n = am.grid.n
    if n % resolution:
        raise ValueError(f"score volume resolution {resolution} must divide the view width {n}")
    coarse = _pooled(am, n // resolution)
    s = dense_scores(coarse, combine, eps)
    return (s / max(float(s.max()), 1e-30)).astype(np.float32), coarse.grid
