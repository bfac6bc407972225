"""Image corruption that stands in for a generator's imperfection (tests, benchmarks, the studio's
oracle noise switch)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def corrupt(images: np.ndarray, rng: np.random.Generator, noise: float = 10 / 255, blur: int = 3) -> np.ndarray:
    """What a generator's imperfection looks like to the decoder: a box blur and Gaussian pixel noise."""
    x = ndimage.uniform_filter(images.astype(np.float32) / 255, (0, blur, blur, 0), mode="nearest")
    x += rng.normal(0.0, noise, x.shape).astype(np.float32)
    return np.clip(np.round(x * 255), 0, 255).astype(np.uint8)
