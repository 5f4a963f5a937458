"""Calibration test patterns (renderer.patterns)."""

from __future__ import annotations

import numpy as np
import pytest

from renderer.errors import InputError
from renderer.patterns import PATTERNS, line_width_for, pattern_views, view_colours


@pytest.mark.parametrize("kind", PATTERNS)
def test_shape_and_range(kind: str) -> None:
    views = pattern_views(kind, 9, 160, 90, view=4)
    assert views.shape == (9, 90, 160, 3) and views.dtype == np.float32
    assert views.min() >= 0.0 and views.max() <= 1.0


@pytest.mark.parametrize("count", [2, 8, 9, 45, 128])
def test_view_colours_are_distinct_and_saturated(count: int) -> None:
    colours = view_colours(count)
    codes = np.rint(colours * 255).astype(int)
    assert len({tuple(c) for c in codes}) == count  # distinct even at 8 bits
    assert np.all(colours.max(axis=1) == 1.0) and np.all(colours.min(axis=1) == 0.0)


def test_views_pattern_has_its_colour_and_a_number() -> None:
    views = pattern_views("views", 12, 200, 120)
    colours = view_colours(12)
    for v in range(12):
        np.testing.assert_array_equal(views[v, 0, 0], colours[v])  # the corners are the colour
        centre = views[v, 40:80, 60:140]
        ink = np.all(centre == 0.0, axis=-1)
        assert 0.05 < ink.mean() < 0.6, f"view {v}: no number drawn in the middle"
    # the numbers differ: 3 and 8 do not share their ink
    ink3 = np.all(views[3] == 0.0, axis=-1)
    ink8 = np.all(views[8] == 0.0, axis=-1)
    assert np.any(ink3 != ink8)
    # two-digit numbers are drawn too
    assert np.any(np.all(views[11] == 0.0, axis=-1))


def test_single_lights_exactly_one_view() -> None:
    views = pattern_views("single", 8, 64, 36, view=5)
    assert np.all(views[5] == 1.0)
    assert np.all(np.delete(views, 5, axis=0) == 0.0)


@pytest.mark.parametrize(
    ("view", "message"),
    [
        (None, r"single: give the view to light \(view 0..7\)"),
        (-1, "single: view must be 0..7"),
        (8, "single: view must be 0..7"),
    ],
)
def test_single_needs_a_valid_view(view: int | None, message: str) -> None:
    with pytest.raises(InputError, match=message):
        pattern_views("single", 8, 64, 36, view=view)


def test_sweep_lines_sit_at_the_view_fraction() -> None:
    width, height, count = 450, 270, 9
    views = pattern_views("sweep", count, width, height, line_width=1)
    for v in range(count):
        column = int(np.floor((v + 0.5) / count * width))
        row = int(np.floor((v + 0.5) / count * height))
        lit_columns = np.flatnonzero(np.all(views[v] == 1.0, axis=(0, 2)))
        lit_rows = np.flatnonzero(np.all(views[v] == 1.0, axis=(1, 2)))
        assert list(lit_columns) == [column]
        assert list(lit_rows) == [row]
        # nothing else is lit
        lit = np.any(views[v] > 0, axis=-1)
        assert lit.sum() == width + height - 1


def test_sweep_default_line_is_centred() -> None:
    width, height = 960, 540
    thickness = line_width_for(width, height)
    assert thickness == 4
    views = pattern_views("sweep", 5, width, height)
    for v in range(5):
        lit = np.flatnonzero(np.all(views[v] == 1.0, axis=(0, 2)))
        assert len(lit) == thickness
        assert lit.mean() + 0.5 == pytest.approx((v + 0.5) / 5 * width)


def test_ramp_is_a_grey_ramp() -> None:
    views = pattern_views("ramp", 5, 8, 4)
    for v in range(5):
        np.testing.assert_allclose(views[v], v / 4)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("stripes", 9, 10, 10), "unknown kind 'stripes'"),
        (("ramp", 0, 10, 10), "views: expected 1..128"),
        (("ramp", 9, 0, 10), "has no pixels"),
    ],
)
def test_bad_arguments(args: tuple, message: str) -> None:
    with pytest.raises(InputError, match=message):
        pattern_views(*args)
