"""Depth that holds still from frame to frame: a shot's depth maps steadied over time.

Depth estimated one frame at a time (monocular estimators, a codec at a low rate)
flickers: a surface that does not move comes out a little nearer in one frame and
a little farther in the next, and on a multiview panel the picture breathes in
and out of the screen. :func:`steady_nearness` averages each pixel's depth over
the frames around it, each frame weighted by how well its colour at that pixel
agrees with the frame's own. Where the picture holds still the colours agree and
the depth is averaged; where something moves, the colour at a pixel changes and
the frame keeps its own depth there, so a moving edge does not drag its depth
behind it. There is no motion search: a pan changes every pixel's colour, and
its frames keep their own depth, neither steadied nor smeared.

A scene cut ends the window (:func:`scene_change`): no frame takes depth from
another shot, however alike two pixels' colours are across the cut.

Pure numpy, no GPU.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from .errors import InputError
from .loading import LoadedFrame

COLOUR_TOLERANCE = 0.03
"""The colour difference (the largest of R, G and B, as code values in [0, 1]) at
which a neighbouring frame's depth counts e^-1/2 (0.61) as much as the frame's own:
about 8 of 255 codes. Grain and compression noise (1-3 codes) barely lower a weight; a
moving edge (tens of codes) takes it to nothing."""

HISTOGRAM_LEVELS = 4
"""Levels per channel of the colour histogram that tells scenes apart (64 bins)."""
SCENE_CUT = 0.4
"""Share of the picture's colours that must change between two neighbouring frames
for a cut between them: half the L1 distance of their histograms, 0 for the same
colours, 1 for none in common. Motion within a shot moves a few per cent of them."""
HISTOGRAM_STEP = 4
"""Every 4th pixel of every 4th row counts in the histogram: plenty for a share."""


def unit_colour(color: np.ndarray) -> np.ndarray:
    """Code values in [0, 1] as float32: integers over their largest code, float as is."""
    if color.dtype == np.uint8:
        return color.astype(np.float32) * np.float32(1.0 / 255.0)
    if color.dtype == np.uint16:
        return color.astype(np.float32) * np.float32(1.0 / 65535.0)
    return color.astype(np.float32, copy=False)


def colour_histogram(color: np.ndarray) -> np.ndarray:
    """The share of the picture in each of ``HISTOGRAM_LEVELS``^3 colour bins."""
    sample = unit_colour(color[::HISTOGRAM_STEP, ::HISTOGRAM_STEP])
    levels = np.clip((sample * HISTOGRAM_LEVELS).astype(np.int32), 0, HISTOGRAM_LEVELS - 1)
    bins = (levels[..., 0] * HISTOGRAM_LEVELS + levels[..., 1]) * HISTOGRAM_LEVELS + levels[..., 2]
    counts = np.bincount(bins.reshape(-1), minlength=HISTOGRAM_LEVELS**3)
    return counts / counts.sum()


def scene_change(before: np.ndarray, after: np.ndarray) -> float:
    """The share of colours two frames' histograms (:func:`colour_histogram`) do not
    have in common, from 0 to 1; over ``SCENE_CUT``, a cut lies between them."""
    return float(0.5 * np.abs(before - after).sum())


def scene_window(histograms: Sequence[np.ndarray], centre: int) -> tuple[int, int]:
    """The frames ``[start, stop)`` of ``histograms`` (neighbouring frames in time order)
    around ``centre`` that no scene cut separates from it."""
    start = centre
    while start > 0 and scene_change(histograms[start - 1], histograms[start]) <= SCENE_CUT:
        start -= 1
    stop = centre + 1
    while (
        stop < len(histograms) and scene_change(histograms[stop - 1], histograms[stop]) <= SCENE_CUT
    ):
        stop += 1
    return start, stop


def steady_nearness(
    colours: Sequence[np.ndarray],
    nearnesses: Sequence[np.ndarray],
    centre: int,
    tolerance: float = COLOUR_TOLERANCE,
) -> np.ndarray:
    """Frame ``centre``'s depth averaged with its neighbours', pixel by pixel.

    ``colours`` and ``nearnesses`` are frames of one scene in time order, all of one
    size. A neighbour's depth at a pixel counts ``exp(-d^2 / (2 tolerance^2))``, ``d``
    the largest of the R, G and B differences of its colour there from the centre
    frame's (code values in [0, 1]), and not at all where its depth is a hole; the
    frame's own counts 1. A hole of the centre frame
    stays a hole: what is unknown in a frame is not made up from others.
    """
    if not 0 <= centre < len(colours) or len(colours) != len(nearnesses):
        raise InputError(f"steady depth: no frame {centre} among {len(colours)} colours")
    if not tolerance > 0:
        raise InputError(f"steady depth: the colour tolerance must be > 0, got {tolerance!r}")
    own = nearnesses[centre]
    for colour, nearness in zip(colours, nearnesses, strict=True):
        if colour.shape[:2] != own.shape or nearness.shape != own.shape:
            raise InputError(
                f"steady depth: a frame of {colour.shape[1]}x{colour.shape[0]} among frames "
                f"of {own.shape[1]}x{own.shape[0]}"
            )
    # Channel by channel, each plane contiguous, and 8-bit colours in their own codes
    # with the weights from a table: about twice as fast as float pixels on 1080p.
    eight_bit = all(colour.dtype == np.uint8 for colour in colours)
    table = _weights(np.arange(256, dtype=np.float32) / np.float32(255.0), tolerance)

    def planes(colour: np.ndarray) -> np.ndarray:  # one frame's at a time: memory stays low
        planar = np.ascontiguousarray(np.moveaxis(colour, 2, 0))
        # 16 bits, float, or frames of both: code values in [0, 1].
        return planar if eight_bit else unit_colour(planar)

    here = planes(colours[centre])
    holes = np.isnan(own)
    total = np.where(holes, np.float32(0.0), own).astype(np.float32)
    weights = np.ones(own.shape, np.float32)
    for index, (colour, nearness) in enumerate(zip(colours, nearnesses, strict=True)):
        if index == centre:
            continue
        difference = _largest_difference(here, planes(colour))
        weight = table[difference] if eight_bit else _weights(difference, tolerance)
        unknown = np.isnan(nearness)
        if unknown.any():
            weight[unknown] = 0.0
            nearness = np.where(unknown, np.float32(0.0), nearness)
        total += weight * nearness
        weights += weight
    steadied = total / weights
    steadied[holes] = np.nan
    return steadied.astype(np.float32, copy=False)


def _largest_difference(here: np.ndarray, there: np.ndarray) -> np.ndarray:
    """Per pixel, the largest of the R, G and B differences of two (3, H, W) colours
    (in their own codes: 8-bit ones stay 8-bit)."""
    largest: np.ndarray | None = None
    for channel, other in zip(here, there, strict=True):
        difference = np.maximum(channel, other)
        difference -= np.minimum(channel, other)  # |a - b|, unsigned codes unwrapped
        largest = difference if largest is None else np.maximum(largest, difference, out=largest)
    assert largest is not None
    return largest


def _weights(difference: np.ndarray, tolerance: float) -> np.ndarray:
    """``exp(-d^2 / (2 tolerance^2))`` for colour differences ``d`` in [0, 1]."""
    weight = np.square(difference, dtype=np.float32)
    np.multiply(weight, np.float32(-0.5 / tolerance**2), out=weight)
    return np.exp(weight, out=weight)


def _shift(loaded: LoadedFrame, nearness: np.ndarray) -> np.ndarray:
    """A disparity map's shift in its own pixels, ``D (n - c)``: nearness of frames with
    their own D and c made comparable."""
    assert loaded.max_disparity is not None
    return loaded.max_disparity * (nearness - np.float32(loaded.convergence or 0.0))


def _scale_of(shift: np.ndarray) -> tuple[float, float]:
    """D and c of a shift map in pixels, as renderer.loading normalises a disparity map:
    ``n = d / D`` with c = 0; with negative shifts ``n = d / 2D + 1/2``, D twice the
    largest and c = 1/2 (so that nearness stays in [0, 1])."""
    largest = float(np.nanmax(np.abs(shift)))
    if np.nanmin(shift) < 0.0:
        return 2.0 * largest, 0.5
    return largest, 0.0


def steady_frame(
    window: Sequence[LoadedFrame], centre: int, tolerance: float = COLOUR_TOLERANCE
) -> LoadedFrame:
    """``window[centre]`` with its depth steadied by :func:`steady_nearness` over the
    frames of ``window`` (one scene, time order): both layers of a Declipse frame, each
    by its own colours. A disparity map's frames each carry their own D: their shifts
    in pixels are averaged, and the result gets the D (and c) of its own largest."""
    if len(window) == 1:
        return window[centre]
    frames = [loaded.frame for loaded in window]
    disparity = window[centre].max_disparity is not None
    if disparity and any(loaded.max_disparity is None for loaded in window):
        raise InputError("steady depth: frames of disparity maps mixed with frames of other depth")

    def steadied(colours: list[np.ndarray], nearnesses: list[np.ndarray]) -> np.ndarray:
        if disparity:
            nearnesses = [
                _shift(loaded, near) for loaded, near in zip(window, nearnesses, strict=True)
            ]
        return steady_nearness(colours, nearnesses, centre, tolerance)

    own = window[centre]
    nearness = steadied([f.color for f in frames], [f.nearness for f in frames])
    background: np.ndarray | None = None
    if own.frame.background_nearness is not None:
        if any(f.background_nearness is None or f.background_color is None for f in frames):
            raise InputError(
                "steady depth: frames with a background layer mixed with frames without"
            )
        background = steadied(
            [f.background_color for f in frames],  # type: ignore[misc]
            [f.background_nearness for f in frames],  # type: ignore[misc]
        )
    if not disparity:
        return replace(
            own, frame=replace(own.frame, nearness=nearness, background_nearness=background)
        )
    # One D and c for both layers: the largest shift of either.
    both = nearness if background is None else np.concatenate([nearness, background])
    largest, convergence = _scale_of(both)
    if largest == 0.0:
        raise InputError(f"{own.depth_source}: disparity map is all zero once steadied")

    def normalised(shift: np.ndarray) -> np.ndarray:
        return (shift / largest + np.float32(convergence)).astype(np.float32)

    return replace(
        own,
        frame=replace(
            own.frame,
            nearness=normalised(nearness),
            background_nearness=None if background is None else normalised(background),
        ),
        max_disparity=largest,
        convergence=convergence,
    )
