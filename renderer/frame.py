"""The V+D frame: what every synthesis method takes as input."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError


def bit_depth_of(image: np.ndarray) -> int:
    """Bits per channel an image's dtype carries: 8, 16, or 32 for float."""
    return {np.dtype(np.uint8): 8, np.dtype(np.uint16): 16}.get(image.dtype, 32)


@dataclass(frozen=True)
class Frame:
    """A colour image and its nearness map, both with row 0 at the top.

    ``color`` is (H, W, 3) uint8, uint16 or float32 (float nominally in [0, 1],
    as encoded in the source file: sRGB for integer files (PNG, JPEG, 8/16-bit TIFF),
    linear for float files (EXR, float TIFF),
    whose highlights may exceed 1: kept through the views, clipped only where
    an image is written as integers).
    ``nearness`` is (H, W) float32 in [0, 1], 1 = nearest; NaN marks a hole
    (unknown depth).

    ``background_color`` and ``background_nearness``, when given, are a
    second layer of the same size and types: what lies behind the foreground
    (Declipse's background quadrants). Views that look behind a depth edge
    show it instead of an extrapolated background.
    """

    color: np.ndarray
    nearness: np.ndarray
    background_color: np.ndarray | None = None
    background_nearness: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name, array in (
            ("colour", self.color),
            ("depth", self.nearness),
            ("background colour", self.background_color),
            ("background depth", self.background_nearness),
        ):
            if not isinstance(array, np.ndarray) and (
                array is not None or name in ("colour", "depth")
            ):
                raise InputError(f"{name}: expected a numpy array, got {type(array).__name__}")
        if self.color.ndim != 3 or self.color.shape[2] != 3:
            raise InputError(f"colour: expected an (H, W, 3) array, got shape {self.color.shape}")
        if self.color.dtype not in (np.uint8, np.uint16, np.float32):
            raise InputError(f"colour: dtype {self.color.dtype} is not uint8, uint16 or float32")
        if self.nearness.shape != self.color.shape[:2]:
            raise InputError(
                f"depth: shape {self.nearness.shape} does not match colour {self.color.shape[:2]}"
            )
        if self.nearness.dtype != np.float32:
            raise InputError(f"depth: dtype {self.nearness.dtype} is not float32")
        if self.color.shape[0] == 0 or self.color.shape[1] == 0:
            raise InputError("colour: image has zero size")
        for name, color in (("colour", self.color), ("background colour", self.background_color)):
            # NaN or inf would travel through every view into the panel, unseen.
            if color is not None and color.dtype == np.float32 and not np.isfinite(color).all():
                raise InputError(f"{name}: holds NaN or infinite values")
        if (self.background_color is None) != (self.background_nearness is None):
            raise InputError("background layer: needs both a colour and a depth image")
        if self.background_color is not None and self.background_nearness is not None:
            if self.background_color.shape != self.color.shape:
                raise InputError(
                    f"background colour: shape {self.background_color.shape} does not match "
                    f"colour {self.color.shape}"
                )
            if self.background_color.dtype != self.color.dtype:
                raise InputError(
                    f"background colour: dtype {self.background_color.dtype} does not match "
                    f"colour {self.color.dtype}"
                )
            if self.background_nearness.shape != self.nearness.shape:
                raise InputError(
                    f"background depth: shape {self.background_nearness.shape} does not match "
                    f"depth {self.nearness.shape}"
                )
            if self.background_nearness.dtype != np.float32:
                raise InputError(
                    f"background depth: dtype {self.background_nearness.dtype} is not float32"
                )

    @property
    def has_background(self) -> bool:
        return self.background_color is not None

    @property
    def width(self) -> int:
        return int(self.color.shape[1])

    @property
    def height(self) -> int:
        return int(self.color.shape[0])

    @property
    def bit_depth(self) -> int:
        """Bits per channel of the colour source: 8, 16 or 32 (float)."""
        return bit_depth_of(self.color)
