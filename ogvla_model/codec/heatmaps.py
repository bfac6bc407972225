"""From annotated images back to per-view heatmaps, and sub-pixel 2D peaks.

An annotated pixel is the scene B blended towards the rotation colour R by b and then the
translation colour T by a: I - B = a(T - B) + b'(R - B) with b' = b(1 - a). Solving that 3x2 least
squares per pixel unmixes the two hotspots even where they overlap or the scene is bright; where
the scene's colour equals a hotspot colour the system is singular and the pixel reads 0.
"""

from __future__ import annotations

import functools
from typing import Sequence

import numpy as np
from scipy import ndimage

from ..ortho import OrthoCamera
from .spec import GRIPPER_CLOSED_COLOUR, GRIPPER_OPEN_COLOUR, ROTATION_AXIS_OF_VIEW, ROTATION_COLOURS, TRANSLATION_COLOUR, CodecSpec


TRUNCATE = 2.5  # Gaussian filters stop at 2.5 sigma
WINDOW = np.arange(-2, 3)  # samples of a sub-pixel fit


def check_images(images: np.ndarray, cameras: Sequence[OrthoCamera]) -> np.ndarray:
    images = np.asarray(images)
    n, h, w = len(cameras), cameras[0].height, cameras[0].width
    if images.shape != (n, h, w, 3):
        raise ValueError(
            f"annotated images have shape {images.shape}, expected ({n}, {h}, {w}, 3) for views {[c.name for c in cameras]}"
        )
    if images.dtype != np.uint8:
        raise ValueError(f"annotated images must be uint8, got {images.dtype}")
    return images


def unmix(pixels: np.ndarray, background: np.ndarray, t_col: np.ndarray, r_col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares alphas (a, b) of I - B = a (T - B) + b (R - B) per pixel.

    pixels, background: (3, ...) float planes in [0, 1]; t_col, r_col broadcast against them.
    Singular pixels (the scene has the hotspot's colour) read 0."""
    d, u, v = pixels - background, t_col - background, r_col - background

    def dot(p, q):
        return p[0] * q[0] + p[1] * q[1] + p[2] * q[2]

    uu, vv, uv, ud, vd = dot(u, u), dot(v, v), dot(u, v), dot(u, d), dot(v, d)
    det = uu * vv - uv * uv
    inv = np.where(det > 1e-3, 1.0 / np.maximum(det, 1e-3), 0.0).astype(np.float32)
    return np.clip((vv * ud - uv * vd) * inv, 0.0, 1.0), np.clip((uu * vd - uv * ud) * inv, 0.0, 1.0)


def extract_heatmaps(
    images: np.ndarray, cameras: Sequence[OrthoCamera], spec: CodecSpec, views_rgb: np.ndarray | None = None
) -> np.ndarray:
    """(V, H, W, 3) uint8 annotated images -> (V, 2, H, W) float32 heatmaps (translation, rotation).

    Pixels identical to the background carry no annotation (both alphas are exactly 0), so when
    most pixels are untouched (drawn images, as opposed to generated ones) only the touched ones
    are unmixed: the same result, a fraction of the work."""
    images = check_images(images, cameras)
    n, h, w = images.shape[:3]
    bg = spec.background_uint8(views_rgb, images.shape)
    t_col = spec.palette(TRANSLATION_COLOUR)
    r_col = np.stack([spec.palette(ROTATION_COLOURS[ROTATION_AXIS_OF_VIEW[c.name]]) for c in cameras])  # (V, 3)
    scale = np.float32(1 / 255)
    heat = np.zeros((n, 2, h, w), dtype=np.float32)
    touched = np.flatnonzero((images[..., 0] != bg[..., 0]) | (images[..., 1] != bg[..., 1]) | (images[..., 2] != bg[..., 2]))
    if len(touched) < images[..., 0].size // 4:
        px, bgp = images.reshape(-1, 3)[touched].T * scale, bg.reshape(-1, 3)[touched].T * scale
        a, b = unmix(px, bgp, t_col[:, None], r_col[touched // (h * w)].T)
        for channel, alpha in ((0, a), (1, b)):
            flat = np.zeros(n * h * w, dtype=np.float32)
            flat[touched] = alpha
            heat[:, channel] = flat.reshape(n, h, w)
    else:
        def planes(x: np.ndarray) -> np.ndarray:  # contiguous (3, V, H, W): strided planes are slow
            return np.ascontiguousarray(np.moveaxis(x, -1, 0)).astype(np.float32) * scale

        heat[:, 0], heat[:, 1] = unmix(planes(images), planes(bg), t_col.reshape(3, 1, 1, 1), r_col.T[:, :, None, None])
    corner = spec.disc_mask(w).shape[0] + 1  # +1: blur spreads the disc by a pixel
    heat[:, :, :corner, :corner] = 0.0  # the gripper disc is not a hotspot
    return heat


@functools.lru_cache(maxsize=16)
def _template_energy(h: int, w: int, sigma: float) -> np.ndarray:
    """Per pixel: sqrt of the in-image energy of a Gaussian template centred there, times the
    filter's response to a whole unit hotspot."""
    ones = np.ones((h, w), np.float32)
    e = ndimage.gaussian_filter(ones, sigma / np.sqrt(2), truncate=TRUNCATE * np.sqrt(2), mode="constant")
    e = np.sqrt(e / e.max())
    # scale so that a whole unit hotspot reads 1 at its centre (for a normalised kernel it reads ~1/2)
    probe = np.zeros((h, w), np.float32)
    probe[h // 2, w // 2] = 1.0
    g = ndimage.gaussian_filter(probe, sigma, truncate=TRUNCATE, mode="constant")
    unit = ndimage.gaussian_filter(g / g.max(), sigma, truncate=TRUNCATE, mode="constant").max()
    e = (e * unit).astype(np.float32)
    e.flags.writeable = False
    return e


def matched_filter(heatmaps: np.ndarray, sigma_px: float) -> np.ndarray:
    """Correlate the last two axes with the hotspot's own Gaussian, divided by the template's
    energy inside the image (<d, g_x> / |g_x|).

    By Cauchy-Schwarz this peaks exactly where a Gaussian hotspot is centred, also when it is cut
    by the border (plain smoothing drifts such a peak inwards), and it is the least-squares
    optimal filter against pixel noise. The result is a smooth, Gaussian-shaped map, so a
    log-quadratic fit refines its peak."""
    if sigma_px <= 0:
        return heatmaps
    s = [0.0] * (heatmaps.ndim - 2) + [sigma_px, sigma_px]
    out = ndimage.gaussian_filter(heatmaps.astype(np.float32, copy=False), s, truncate=TRUNCATE, mode="constant")
    return out / _template_energy(*heatmaps.shape[-2:], float(sigma_px))


def local_peaks(maps: np.ndarray, sigma_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Peaks of (K, H, W) raw maps: the raw argmax (noise cannot outshine a hotspot), then the
    matched filter on a window around it only, refined like `peaks_2d`."""
    k, h, w = maps.shape
    kr = int(np.ceil(TRUNCATE * sigma_px))
    inner = 4  # the filtered peak lies within this many pixels of the raw argmax
    crop = kr + inner + 2  # +2 for the 5-pixel fit window
    energy = _template_energy(h, w, float(sigma_px))
    peaks, values = np.zeros((k, 2)), np.zeros(k)
    flat = maps.reshape(k, -1).argmax(1)
    for i, (r, c) in enumerate(zip(*np.divmod(flat, w))):
        r0, r1, c0, c1 = max(r - crop, 0), min(r + crop + 1, h), max(c - crop, 0), min(c + crop + 1, w)
        win = ndimage.gaussian_filter(maps[i, r0:r1, c0:c1], sigma_px, truncate=TRUNCATE, mode="constant")
        win /= energy[r0:r1, c0:c1]
        # the crop's own edges are artificial: search only where the filter saw the whole kernel
        keep = np.zeros_like(win)
        sl = (slice(max(r - r0 - inner, 0), r - r0 + inner + 1), slice(max(c - c0 - inner, 0), c - c0 + inner + 1))
        keep[sl] = win[sl]
        p, v = peaks_2d(keep[None])
        peaks[i] = p[0] + [c0, r0]
        values[i] = v[0]
    return peaks, values


def log_quadratic_vertex(values: np.ndarray, valid: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Sub-sample peak offset from samples at integer `offsets` around a maximum.

    values, valid: (K, M) samples and which exist (a window cut by the border keeps the rest);
    fits log(value) = c0 + c1 x + c2 x^2 by least squares (exact for a Gaussian, also at the
    border) and returns -c1 / (2 c2), clipped to [-1, 1]; 0 where the fit has no maximum.
    """
    x = offsets.astype(np.float64)[None, :]
    y = np.log(np.maximum(values, 1e-12))
    w = valid.astype(np.float64)
    X = np.stack([np.ones_like(x) * w, x * w, x * x * w], axis=-1)  # (K, M, 3)
    A = np.einsum("kmi,kmj->kij", X, X)
    bvec = np.einsum("kmi,km->ki", X, y * w)
    ok = np.abs(np.linalg.det(A)) > 1e-9
    coef = np.zeros_like(bvec)
    coef[ok] = np.linalg.solve(A[ok], bvec[ok][..., None])[..., 0]
    c1, c2 = coef[:, 1], coef[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        off = np.where(c2 < -1e-9, -c1 / (2 * c2), 0.0)
    return np.clip(off, -1.0, 1.0)


def peaks_2d(maps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, H, W) maps -> (K, 2) sub-pixel (col, row) peaks and (K,) peak values: the argmax,
    refined by a log-quadratic fit over a 5-pixel window along each axis."""
    k, h, w = maps.shape
    flat = maps.reshape(k, -1).argmax(1)
    r, c = np.divmod(flat, w)
    idx = np.arange(k)[:, None]
    cols, rows = c[:, None] + WINDOW, r[:, None] + WINDOW
    vc, vr = (cols >= 0) & (cols < w), (rows >= 0) & (rows < h)
    along_c = maps[idx, r[:, None], np.clip(cols, 0, w - 1)]
    along_r = maps[idx, np.clip(rows, 0, h - 1), c[:, None]]
    off_c = log_quadratic_vertex(along_c, vc, WINDOW)
    off_r = log_quadratic_vertex(along_r, vr, WINDOW)
    return np.stack([c + 0.5 + off_c, r + 0.5 + off_r], axis=1), maps[np.arange(k), r, c]


def bilinear(maps: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Sample (V, H, W) maps at (V, N, 2) continuous (col, row) coords; zero outside the image."""
    v_, h, w = maps.shape
    x = uv[..., 0] - 0.5
    y = uv[..., 1] - 0.5
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = x - x0, y - y0
    out = np.zeros(uv.shape[:-1], dtype=np.float64)
    views = np.arange(v_)[:, None]
    for dy, wy in ((0, 1 - fy), (1, fy)):
        for dx, wx in ((0, 1 - fx), (1, fx)):
            xi, yi = x0 + dx, y0 + dy
            ok = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
            out += np.where(ok, maps[views, np.clip(yi, 0, h - 1), np.clip(xi, 0, w - 1)], 0.0) * wx * wy
    return out


def gripper_votes(images: np.ndarray, spec: CodecSpec) -> tuple[np.ndarray, np.ndarray]:
    """Per view: is the corner disc the 'open' colour, and how sure (0 = halfway, 1 = exact colour)."""
    inner = spec.disc_mask(images.shape[2], shrink=0.7)  # away from the disc's anti-aliased rim
    size = inner.shape[0]
    mean = images[:, :size, :size][:, inner].astype(np.float32).mean(1) / 255.0  # (V, 3)
    d_open = np.linalg.norm(mean - spec.palette(GRIPPER_OPEN_COLOUR), axis=1)
    d_closed = np.linalg.norm(mean - spec.palette(GRIPPER_CLOSED_COLOUR), axis=1)
    gap = np.linalg.norm(spec.palette(GRIPPER_OPEN_COLOUR) - spec.palette(GRIPPER_CLOSED_COLOUR))
    return d_open < d_closed, np.clip(np.abs(d_closed - d_open) / gap, 0.0, 1.0)
