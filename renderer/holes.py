"""Hole handling in nearness maps (pure numpy).

Holes (NaN: unknown depth) are filled before the map reaches the GPU. Each
hole takes the *farther* of the nearest known values to its left and right
in the same row: a hole beside a foreground edge is almost always background
that the depth sensor or estimator could not see, and filling it from the
background side keeps the foreground from growing into it.
"""

from __future__ import annotations

import numpy as np


def fill_holes(nearness: np.ndarray) -> np.ndarray:
    """``nearness`` with every NaN replaced as described above (float32): a new array,
    or ``nearness`` itself where it has no hole."""
    holes = np.isnan(nearness)
    if not holes.any():
        return nearness
    height, width = nearness.shape
    columns = np.broadcast_to(np.arange(width), (height, width))
    known_left = np.maximum.accumulate(np.where(holes, -1, columns), axis=1)
    known_right = np.minimum.accumulate(np.where(holes, width, columns)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(height)[:, None]
    far = np.nanmin(nearness) if not holes.all() else 0.0
    left = np.where(known_left >= 0, nearness[rows, np.clip(known_left, 0, width - 1)], np.inf)
    right = np.where(
        known_right < width, nearness[rows, np.clip(known_right, 0, width - 1)], np.inf
    )
    fill = np.minimum(left, right)
    fill = np.where(np.isinf(fill), far, fill)  # rows with no known value at all
    return np.where(holes, fill, nearness).astype(np.float32)
