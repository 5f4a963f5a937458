"""What one eye sees on a slanted-lenticular panel: a simple optical model.

An eye at fractional view position ``p`` (0..N, the same units as
:func:`renderer.weave.view_positions`: view v's centre is at v + 0.5) sees,
through every lens, the subpixels whose view position is close to ``p``.
:func:`simulate_view` weights each subpixel by that closeness and
reconstructs a full picture from the sparse samples:

1. Weights. ``nearest``: 1 for the subpixels whose view index is
   ``floor(p)`` (what a perfect lens with no crosstalk shows), 0 elsewhere.
   ``gaussian``: ``exp(-d^2 / (2 width^2))`` with ``d`` the distance between
   the subpixel's view position and ``p`` on the 0..N circle (views N-1 and 0
   are neighbours through the lens wrap: that is where an eye at the edge of
   the cone sees the pseudoscopic image), ``width`` in views: a crude
   crosstalk model.
2. Resampling by normalised convolution, per colour channel: blur the
   weighted samples and the weights with the same separable Gaussian, then
   divide. Each channel's samples sit at their physical subpixel centres,
   ``x + (p_c + 0.5)/3`` pixels for the subpixel position ``p_c`` of channel
   ``c``; the horizontal kernel is evaluated at those true offsets, so the
   result is the picture at the pixel centres ``x + 0.5``.

The blur's sigma follows the sample density (``0.5 / sqrt(density)``
pixels, density = mean weight): half the spacing of the samples, so the
reconstruction fills the gaps but keeps as much detail as the lens lets
through. Where no sample falls inside a kernel the sigma is doubled there.

Values are in the panel's units converted by :func:`renderer.metrics.to_float`
(uint8 / 255, ...). Light adds linearly: with ``srgb=True`` (what the command
line does for 8- and 16-bit panels) the codes are decoded first and the
picture encoded again.
"""

from __future__ import annotations

import math

import numpy as np

from .color import linear_to_srgb, srgb_to_linear
from .errors import InputError
from .metrics import to_float
from .weave import LensGeometry, nearest_views, subpixel_columns, view_positions

KERNELS = ("nearest", "gaussian")

# sigma = SIGMA_PER_SPACING * sample spacing. 0.5 measured best on both
# shipped profiles (smooth views, 480x270): 0.4 leaves lattice ripple
# (-2 to -3 dB), 0.6 and more blur (-1.5 dB at 0.6, -9 dB at 1.0).
SIGMA_PER_SPACING = 0.5
# Taps reach this many sigmas; the Gaussian is below 1.2e-4 beyond.
KERNEL_SIGMAS = 3.0
_MAX_WIDENINGS = 6


def cyclic_distance(positions: np.ndarray, position: float, views: int) -> np.ndarray:
    """|positions - position| on the circle of circumference ``views``, in [0, views/2]."""
    offset = np.mod(positions - position + 0.5 * views, views) - 0.5 * views
    return np.abs(offset)


MIN_WIDTH = 0.01
"""The narrowest Gaussian, in views: narrower, the weights of every subpixel but a
few underflow, and the picture would be reconstructed from almost nothing."""
DEFAULT_EYE_WIDTH = 0.5
"""The Gaussian eye's standard deviation, in views, where none is given."""


def view_weights(
    geometry: LensGeometry,
    position: float,
    kernel: str = "nearest",
    width: float = DEFAULT_EYE_WIDTH,
) -> np.ndarray:
    """(H, W, 3) float64 weight of every subpixel for an eye at view position ``position``."""
    if kernel not in KERNELS:
        raise InputError(f"simulate: kernel: expected one of {', '.join(KERNELS)}, got {kernel!r}")
    if not 0.0 <= position <= geometry.views:
        raise InputError(f"simulate: position: expected 0..{geometry.views}, got {position}")
    positions = view_positions(geometry)
    if kernel == "nearest":
        shown = min(int(np.floor(position)), geometry.views - 1)
        shown_by = nearest_views(positions, geometry.views, geometry.invert)
        return (shown_by == shown).astype(np.float64)
    if not MIN_WIDTH <= width < math.inf:  # an infinite width weighs every subpixel alike
        raise InputError(
            f"simulate: width: must be {MIN_WIDTH} views or more and finite, got {width} "
            "(narrower, an eye is the nearest kernel: --kernel nearest)"
        )
    distance = cyclic_distance(positions, position, geometry.views)
    return np.exp(-(distance * distance) / (2.0 * width * width))


def _taps(sigma: float, shift: float) -> tuple[np.ndarray, np.ndarray]:
    """(offsets, weights) of a 1-D Gaussian centred ``shift`` pixels off the integer taps."""
    radius = max(1, int(np.ceil(KERNEL_SIGMAS * sigma + abs(shift))))
    offsets = np.arange(-radius, radius + 1)
    distance = offsets + shift
    return offsets, np.exp(-(distance * distance) / (2.0 * sigma * sigma))


def _blur_axis(image: np.ndarray, axis: int, sigma: float, shift: float) -> np.ndarray:
    """Correlate ``image`` along ``axis`` with a Gaussian, zero outside the image.

    out[i] = sum_t g(t + shift) * image[i + t]: a sample at i + t that sits
    ``shift`` pixels to the right of its index lies t + shift from i.
    """
    offsets, weights = _taps(sigma, shift)
    radius = int(offsets[-1])
    pad = [(0, 0)] * image.ndim
    pad[axis] = (radius, radius)
    padded = np.pad(image, pad)
    size = image.shape[axis]
    out = np.zeros(image.shape, dtype=np.float64)
    for offset, weight in zip(offsets, weights, strict=True):
        start = radius + int(offset)
        out += weight * np.take(padded, np.arange(start, start + size), axis=axis)
    return out


def _blur(image: np.ndarray, sigma: float, shift_x: float) -> np.ndarray:
    return _blur_axis(_blur_axis(image, 0, sigma, 0.0), 1, sigma, shift_x)


def _channel_shifts(geometry: LensGeometry) -> np.ndarray:
    """(3,) horizontal offset, in pixels, of each channel's subpixel centre from the pixel centre."""
    positions = subpixel_columns(geometry)[0]  # k of pixel 0 = the subpixel position p_c
    return (positions + 0.5) / 3.0 - 0.5


def _resample(values: np.ndarray, weights: np.ndarray, sigma: float, shift: float) -> np.ndarray:
    """Normalised convolution of one channel; widens the kernel where no sample is in reach."""
    result = np.zeros(values.shape)
    todo = np.ones(values.shape, dtype=bool)
    for _ in range(_MAX_WIDENINGS):
        numerator = _blur(values * weights, sigma, shift)
        denominator = _blur(weights, sigma, shift)
        # A weight sum this small means only the Gaussian's far tail reached a sample.
        found = todo & (denominator > 1e-6)
        result[found] = numerator[found] / denominator[found]
        todo &= ~found
        if not todo.any():
            break
        sigma *= 2.0
    return result


def simulate_view(
    panel: np.ndarray,
    geometry: LensGeometry,
    position: float,
    kernel: str = "nearest",
    width: float = DEFAULT_EYE_WIDTH,
    sigma: float | None = None,
    srgb: bool = False,
) -> np.ndarray:
    """(H, W, 3) float64 picture an eye at view position ``position`` (0..N) sees.

    ``panel``: the woven (H, W, 3) panel image. ``kernel``: ``nearest`` or
    ``gaussian`` (``width`` its standard deviation in views). ``sigma``: the
    reconstruction blur in pixels (default from the sample density). Pixels
    no subpixel reaches at all (zero weight everywhere) come out 0.
    ``srgb``: the panel holds sRGB codes; they are decoded so that subpixels
    add up as light, and the picture is encoded again.
    """
    if panel.shape != (geometry.height, geometry.width, 3):
        size = f"{panel.shape[1]}x{panel.shape[0]}" if panel.ndim >= 2 else str(panel.shape)
        raise InputError(
            f"simulate: the panel image is {size}, the profile's panel is"
            f" {geometry.width}x{geometry.height} (RGB); simulate the profile it was woven for"
        )
    image = to_float(panel).astype(np.float64)
    if srgb:
        image = srgb_to_linear(image)
    weights = view_weights(geometry, position, kernel, width)
    shifts = _channel_shifts(geometry)
    out = np.zeros(image.shape)
    for channel in range(3):
        w = weights[:, :, channel]
        density = float(w.mean())
        if density == 0.0:
            continue
        blur = sigma if sigma is not None else SIGMA_PER_SPACING / np.sqrt(density)
        out[:, :, channel] = _resample(image[:, :, channel], w, blur, float(shifts[channel]))
    return linear_to_srgb(out) if srgb else out
