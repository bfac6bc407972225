"""What the action images look like: colours, hotspot size, the gripper disc and the image modes.

Sizes are given at 224 px (the paper's resolution) and scale linearly with the view width, so a
64 px tiny model draws the same picture, smaller.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

ImageMode = Literal["black", "reconstruction", "faded"]
IMAGE_MODES: tuple[str, ...] = ("black", "reconstruction", "faded")

TRANSLATION_COLOUR = (255, 0, 0)  # red
ROTATION_COLOURS = {0: (255, 255, 0), 2: (0, 0, 255), 1: (0, 255, 0)}  # about x yellow, z blue, y green
# Rotation about x is drawn on the front view, about z on top, about y on left and right (paper §3).
ROTATION_AXIS_OF_VIEW = {"front": 0, "top": 2, "left": 1, "right": 1}
# The gripper disc: white when open, magenta when closed. Neither is a hotspot colour, and they
# differ by a full channel (green), so noise cannot swap them.
GRIPPER_OPEN_COLOUR = (255, 255, 255)
GRIPPER_CLOSED_COLOUR = (255, 0, 255)


@dataclass(frozen=True)
class CodecSpec:
    """How a keyframe is drawn. Radii and sigma are in pixels at 224 px wide views."""

    mode: ImageMode = "reconstruction"
    rotation_radius_224: float = 30.0  # paper: 30 px
    sigma_224: float = 5.0
    disc_radius_224: float = 7.0
    disc_margin_224: float = 3.0
    eps: float = 1e-3  # paper eq. 2: lets three agreeing views outvote a fourth (see docs/CODEC.md)
    combine: Literal["product", "mean"] = "product"

    def __post_init__(self) -> None:
        if self.mode not in IMAGE_MODES:
            raise ValueError(f"codec mode must be one of {IMAGE_MODES}, got {self.mode!r}")
        if self.combine not in ("product", "mean"):
            raise ValueError(f"codec combine must be 'product' or 'mean', got {self.combine!r}")
        for name in ("rotation_radius_224", "sigma_224", "disc_radius_224"):
            if not getattr(self, name) > 0:
                raise ValueError(f"codec {name} must be positive, got {getattr(self, name)}")
        if not self.eps >= 0:
            raise ValueError(f"codec eps must be >= 0, got {self.eps}")

    def scale(self, width: int) -> float:
        return width / 224.0

    def sigma(self, width: int) -> float:
        return self.sigma_224 * self.scale(width)

    def rotation_radius(self, width: int) -> float:
        return self.rotation_radius_224 * self.scale(width)

    def disc(self, width: int) -> tuple[float, float]:
        """(centre, radius) of the gripper disc; the centre is at (c, c) in (col, row)."""
        r = self.disc_radius_224 * self.scale(width)
        return r + self.disc_margin_224 * self.scale(width), r

    def disc_mask(self, width: int, shrink: float = 1.0) -> np.ndarray:
        """Boolean mask of the gripper disc (radius x `shrink`) over the top-left square that holds it."""
        c, r = self.disc(width)
        size = int(np.ceil(c + r))
        yy, xx = np.mgrid[0:size, 0:size] + 0.5
        return (xx - c) ** 2 + (yy - c) ** 2 <= (shrink * r) ** 2

    def reserved_corner(self, width: int) -> float:
        """Side of the top-left square that belongs to the gripper disc; hotspots keep out of it."""
        c, r = self.disc(width)
        return c + r + 2.0 * self.sigma(width)

    def palette(self, colour: tuple[int, int, int]) -> np.ndarray:
        """An annotation colour as drawn in this mode, float in [0, 1]; faded puts it in (128, 255]."""
        c = np.asarray(colour, dtype=np.float32) / 255.0
        return (128.0 + 127.0 * c) / 255.0 if self.mode == "faded" else c

    def background_uint8(self, rgb: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
        """The scene behind the annotations as a fresh uint8 array (what the encoder draws on)."""
        if self.mode == "black":
            return np.zeros(shape, dtype=np.uint8)
        if rgb is None:
            raise ValueError(f"codec mode '{self.mode}' needs the rendered views (the scene behind the hotspots)")
        if rgb.shape != tuple(shape):
            raise ValueError(f"rendered views have shape {rgb.shape}, expected {tuple(shape)}")
        return (rgb.astype(np.uint16) * 127 // 255).astype(np.uint8) if self.mode == "faded" else rgb.copy()
