"""The numpy weave (the oracle) against the closed forms of the integer panels (README, Weave)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from renderer.errors import InputError
from renderer.profiles import load_profile
from renderer.weave import (
    LensGeometry,
    blend_pair,
    nearest_views,
    subpixel_columns,
    view_positions,
    views_shown,
    weave,
)


def _geometry(name: str, **changes: object) -> LensGeometry:
    geometry = LensGeometry.from_profile(load_profile(name))
    return LensGeometry(**{**geometry.__dict__, **changes})


def test_nine_view_panel_is_2k_minus_y_mod_9() -> None:
    geometry = _geometry("default")
    views = nearest_views(view_positions(geometry), geometry.views)
    k = subpixel_columns(geometry)[None, :, :]
    y = np.arange(geometry.height)[:, None, None]
    np.testing.assert_array_equal(views, (2 * k - y) % 9)


def test_views_shown_counts_the_lens_phases() -> None:
    # (2k - y) mod 9: nine phases, whatever the number of views rendered for them.
    assert views_shown(_geometry("default")) == 9
    assert views_shown(_geometry("default", views=25)) == 9
    assert views_shown(_geometry("default", views=5)) == 5
    assert views_shown(_geometry("alioscopy-8view", views=45)) == 8
    # An unslanted lens of 3 subpixels: three phases (the RGB of one pixel each).
    assert views_shown(_geometry("default", pitch=3.0, tan_slant=0.0)) == 3
    # Blended, each phase lies between two view centres and weights both (with 24
    # views none falls on a centre: positions (24 j + 12) / 9).
    assert views_shown(_geometry("default", views=24, blend="linear")) == 18
    # A slant of no small period (a Looking Glass lens) reaches every view.
    assert views_shown(_geometry("default", views=45, tan_slant=0.1329, pitch=7.3)) == 45
    # A slight slant takes the panel's whole height to pass through every phase.
    assert views_shown(_geometry("default", views=45, tan_slant=1 / 6000)) == 45
    # The count is the panel's own, as view_positions gives it subpixel by subpixel.
    for changes in ({"views": 7, "invert": True, "offset": 0.3}, {"pitch": 9.0, "views": 45}):
        geometry = _geometry("default", **changes)
        positions = view_positions(geometry)
        every = np.unique(nearest_views(positions, geometry.views, geometry.invert)).size
        assert views_shown(geometry) == every


def test_eight_view_panel_is_k_minus_y_mod_8() -> None:
    geometry = _geometry("alioscopy-8view")
    views = nearest_views(view_positions(geometry), geometry.views)
    k = subpixel_columns(geometry)[None, :, :]
    y = np.arange(geometry.height)[:, None, None]
    np.testing.assert_array_equal(views, (k - y) % 8)


def test_bgr_panel_swaps_the_red_and_blue_columns() -> None:
    rgb = view_positions(_geometry("default", width=64, height=8))
    bgr = view_positions(_geometry("default", width=64, height=8, bgr=True))
    np.testing.assert_array_equal(bgr[..., 0], rgb[..., 2])
    np.testing.assert_array_equal(bgr[..., 2], rgb[..., 0])
    np.testing.assert_array_equal(bgr[..., 1], rgb[..., 1])


@pytest.mark.parametrize("name", ["default", "alioscopy-8view"])
@pytest.mark.parametrize("offset", [0.0, 0.25, 0.5])
def test_inverted_lens_mirrors_the_view_order(name: str, offset: float) -> None:
    """View for view, also where subpixels sit on view boundaries (alioscopy-8view at
    offset 0 and default at 0.25: every position a whole number)."""
    plain = _geometry(name, width=64, height=8, offset=offset)
    views = plain.views
    normal = nearest_views(view_positions(plain), views)
    inverted_geometry = _geometry(name, width=64, height=8, offset=offset, invert=True)
    inverted = nearest_views(view_positions(inverted_geometry), views, invert=True)
    np.testing.assert_array_equal(inverted, views - 1 - normal)
    assert set(np.unique(inverted)) == set(range(views))


def test_offset_of_one_pitch_changes_nothing() -> None:
    base = view_positions(_geometry("default", width=32, height=6))
    shifted = view_positions(_geometry("default", width=32, height=6, offset=4.5))
    np.testing.assert_allclose(base, shifted, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    pitch=st.floats(1.5, 40.0),
    tan_slant=st.floats(-0.5, 0.5),
    offset=st.floats(-20.0, 20.0),
    views=st.integers(1, 64),
)
def test_blend_pairs_stay_inside_the_cone(
    pitch: float, tan_slant: float, offset: float, views: int
) -> None:
    geometry = LensGeometry(24, 6, views, pitch, tan_slant, offset, False, False, "linear")
    positions = view_positions(geometry)
    assert positions.min() >= 0.0 and positions.max() <= views
    v0, v1, weight = blend_pair(positions, views)
    assert ((v1 == v0) | (v1 == v0 + 1)).all(), "a blend never jumps across the lens wrap"
    assert (weight >= 0).all() and (weight < 1).all()
    assert (v0 >= 0).all() and (v1 <= views - 1).all()


def test_blend_is_continuous_between_view_centres() -> None:
    positions = np.array([0.2, 0.5, 1.0, 1.5, 8.7])
    v0, v1, weight = blend_pair(positions, 9)
    shown = v0 * (1 - weight) + v1 * weight  # which "view number" each subpixel shows
    np.testing.assert_allclose(shown, [0.0, 0.0, 0.5, 1.0, 8.0])


@pytest.mark.parametrize("blend", ["nearest", "linear"])
def test_weave_of_identical_views_is_that_view(blend: str, rng: np.random.Generator) -> None:
    geometry = _geometry("default", width=48, height=12, blend=blend)
    image = rng.random((12, 48, 3))
    panel = weave(np.repeat(image[None], 9, axis=0), geometry)
    # Subpixels sample at their own centres, so compare with the same sampling of one view.
    lone = weave(image[None], LensGeometry(**{**geometry.__dict__, "views": 1}))
    np.testing.assert_allclose(panel, lone, atol=1e-12)


def test_weave_of_another_number_of_views_is_an_input_error() -> None:
    geometry = _geometry("default", width=48, height=12)
    with pytest.raises(InputError, match="8 views given, the geometry has 9"):
        weave(np.zeros((8, 12, 48, 3)), geometry)


@pytest.mark.parametrize("blend", ["nearest", "linear"])
def test_integer_views_weave_as_their_values_not_their_codes(
    blend: str, rng: np.random.Generator
) -> None:
    """8- and 16-bit views are code / max, as the GPU reads them: the panel is in [0, 1]."""
    geometry = _geometry("default", width=48, height=12, blend=blend)
    codes = rng.integers(0, 256, (9, 12, 48, 3), dtype=np.uint8)
    expected = weave(codes.astype(np.float64) / 255.0, geometry, srgb=True)
    np.testing.assert_allclose(weave(codes, geometry, srgb=True), expected, atol=1e-12)
    deep = codes.astype(np.uint16) * 257
    np.testing.assert_allclose(weave(deep, geometry, srgb=True), expected, atol=1e-12)
