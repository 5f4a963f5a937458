"""Depth edges aligned with colour edges (pure numpy).

Depth maps from estimators and video encoders are softer than their colour
images: a step from background to foreground becomes a ramp a few pixels
wide, and the ramp's pixels carry colour of one side but depth of neither.
Synthesized views then tear those pixels apart into a halo of background
colour stuck to the foreground (or foreground colour smeared over the
background).

:func:`align_depth_edges` snaps every pixel of such a ramp to one side. Where
the nearness in a window around a pixel spans more than ``step`` and is
steepest near the pixel (a soft depth edge), a pixel on the ramp takes the
window's largest nearness (the foreground) if its colour is closer to the
colour found there, else the window's smallest (the background). Away from
edges nothing changes, so smooth surfaces and slopes keep their depth
exactly. The window is square, ``2 radius + 1`` pixels wide,
and is evaluated as two passes (rows, then columns) that carry the position
of the extreme along with it; colours are compared on the ramp pixels only.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError


def _span(axis: int, start: int | None, stop: int | None) -> tuple[slice, slice]:
    index = [slice(None), slice(None)]
    index[axis] = slice(start, stop)
    return index[0], index[1]


def _extreme_along(
    values: np.ndarray, index: np.ndarray, radius: int, axis: int, largest: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(extreme of ``values`` within ``radius`` along ``axis``, ``index`` where it is)."""
    best = values.copy()
    best_index = index.copy()
    for offset in range(1, min(radius, values.shape[axis] - 1) + 1):
        # Compare each pixel with the one `offset` after it, then before it.
        for source, target in (
            (_span(axis, offset, None), _span(axis, None, -offset)),
            (_span(axis, None, -offset), _span(axis, offset, None)),
        ):
            candidate = values[source]
            better = candidate > best[target] if largest else candidate < best[target]
            np.copyto(best[target], candidate, where=better)
            np.copyto(best_index[target], index[source], where=better)
    return best, best_index


def _window_extreme(
    values: np.ndarray, radius: int, largest: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(extreme of ``values`` in each pixel's square window, flat index of the pixel holding it)."""
    flat = np.arange(values.size, dtype=np.int32).reshape(values.shape)
    rows, rows_index = _extreme_along(values, flat, radius, 1, largest)
    return _extreme_along(rows, rows_index, radius, 0, largest)


def align_depth_edges(
    nearness: np.ndarray, color: np.ndarray, radius: int = 6, step: float = 0.1
) -> np.ndarray:
    """``nearness`` (H, W) with each depth ramp snapped to the side its colour belongs to.

    ``color``: (H, W, 3) of any dtype (compared as float). ``radius``: the
    widest ramp half-width to remove, in pixels. ``step``: nearness span in a
    ``2 radius + 1`` window that makes it a depth edge (slopes span less).
    NaN (holes) stay NaN and take part in no comparison.
    """
    if nearness.shape != color.shape[:2]:
        raise InputError(
            f"depth edges: depth {nearness.shape} and colour {color.shape[:2]} differ in size"
        )
    if not 1 <= radius <= 64:
        raise InputError(f"depth edges: radius {radius} is out of range 1..64")
    if not 0.0 < step <= 1.0:
        raise InputError(f"depth edges: step {step} is out of range (0, 1]")
    holes = np.isnan(nearness)
    if holes.all():
        return nearness
    values = nearness.astype(np.float32)
    low = np.where(holes, np.inf, values).astype(np.float32)
    high = np.where(holes, -np.inf, values).astype(np.float32)
    near, near_at = _window_extreme(high, radius, True)
    far, far_at = _window_extreme(low, radius, False)
    span = near - far
    # On a ramp: in an edge's window, and neither at its near nor at its far
    # level (pixels of either plateau keep their depth, whatever their texture)...
    margin = 0.1 * span
    ramp = (span > step) & (values > far + margin) & (values < near - margin) & ~holes
    # ... and locally a ramp: a nearer and a farther neighbour. A flat layer
    # between two others (a card in front of a wall, behind a ball) is not.
    local_near = _window_extreme(high, 1, True)[0]
    local_far = _window_extreme(low, 1, False)[0]
    ramp &= (local_near > values + 1e-4) & (local_far < values - 1e-4)
    # ... and steeper here than on average over the window: a slope is as
    # steep everywhere (ratio 1), a blurred step several times steeper in
    # its middle than across the whole window.
    ramp &= (local_near - local_far) > 1.2 * span / radius
    rows, columns = np.nonzero(ramp)
    if rows.size:
        rgb = color.reshape(-1, 3).astype(np.float32)
        here = rgb[rows * color.shape[1] + columns]
        to_near = np.sum((here - rgb[near_at[rows, columns]]) ** 2, axis=1)
        to_far = np.sum((here - rgb[far_at[rows, columns]]) ** 2, axis=1)
        values[rows, columns] = np.where(to_near <= to_far, near[rows, columns], far[rows, columns])
    return np.where(holes, nearness, values).astype(np.float32)
