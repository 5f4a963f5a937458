"""The eye simulation (renderer.simulate) against the views that were woven."""

from __future__ import annotations

import numpy as np
import pytest

from renderer.color import linear_to_srgb
from renderer.errors import InputError
from renderer.metrics import psnr
from renderer.patterns import view_colours
from renderer.profiles import load_profile
from renderer.simulate import cyclic_distance, simulate_view, view_weights
from renderer.weave import LensGeometry, view_positions, weave

WIDTH, HEIGHT = 480, 270

# Worst view's PSNR (dB) of the nearest-kernel round trip, measured 50.2
# (default, mean 51.4) and 52.7 (alioscopy-8view, mean 52.8); pinned a
# little below.
ROUND_TRIP_PSNR = {"default": 49.5, "alioscopy-8view": 52.0}


def _geometry(name: str, width: int = WIDTH, height: int = HEIGHT) -> LensGeometry:
    profile = load_profile(name)
    panel = profile.panel.model_copy(update={"width": width, "height": height})
    return LensGeometry.from_profile(profile.model_copy(update={"panel": panel}))


def _smooth_views(count: int, width: int, height: int) -> np.ndarray:
    """(N, h, w, 3) smooth colour fields, a different phase in every view.

    Wavelengths of 70-130 pixels stay well inside what the ~3-pixel sample
    lattice of one view can carry; the per-view phase makes any leak from a
    neighbouring view show in the PSNR.
    """
    y, x = np.mgrid[0:height, 0:width] + 0.5
    views = []
    for v in range(count):
        phase = 2 * np.pi * v / count
        red = 0.5 + 0.35 * np.sin(2 * np.pi * x / 97 + phase) * np.cos(2 * np.pi * y / 71)
        green = 0.5 + 0.35 * np.cos(2 * np.pi * (x + y) / 113 - phase)
        blue = 0.5 + 0.35 * np.sin(2 * np.pi * (x - 0.5 * y) / 131 + 2 * phase)
        views.append(np.stack([red, green, blue], axis=-1))
    return np.stack(views).astype(np.float32)


@pytest.mark.parametrize("name", sorted(ROUND_TRIP_PSNR))
def test_round_trip_recovers_every_view(name: str) -> None:
    geometry = _geometry(name)
    views = _smooth_views(geometry.views, WIDTH, HEIGHT)
    panel = weave(views, geometry)
    scores = [
        psnr(simulate_view(panel, geometry, v + 0.5), views[v].astype(np.float64))
        for v in range(geometry.views)
    ]
    assert min(scores) > ROUND_TRIP_PSNR[name], [round(s, 2) for s in scores]


def _solid_panel(geometry: LensGeometry) -> tuple[np.ndarray, np.ndarray]:
    colours = view_colours(geometry.views).astype(np.float64)
    views = np.broadcast_to(colours[:, None, None, :], (geometry.views, 8, 8, 3)).astype(np.float32)
    return weave(views, geometry), colours


@pytest.mark.parametrize("name", ["default", "alioscopy-8view"])
@pytest.mark.parametrize("offset", [0.5, 0.01, 0.99])
def test_a_solid_colour_per_view_shows_only_that_colour(name: str, offset: float) -> None:
    geometry = _geometry(name, 192, 108)
    panel, colours = _solid_panel(geometry)
    for v in range(geometry.views):
        seen = simulate_view(panel, geometry, v + offset)
        np.testing.assert_allclose(seen, np.broadcast_to(colours[v], seen.shape), atol=1e-12)


def test_a_bgr_inverted_offset_lens_too() -> None:
    base = _geometry("alioscopy-8view", 160, 90)
    geometry = LensGeometry(**{**base.__dict__, "bgr": True, "invert": True, "offset": 2.7})
    panel, colours = _solid_panel(geometry)
    for v in (0, 3, 7):
        seen = simulate_view(panel, geometry, v + 0.5)
        np.testing.assert_allclose(seen, np.broadcast_to(colours[v], seen.shape), atol=1e-12)


def test_the_end_of_the_cone_is_the_last_view() -> None:
    geometry = _geometry("default", 96, 54)
    panel, colours = _solid_panel(geometry)
    seen = simulate_view(panel, geometry, float(geometry.views))
    np.testing.assert_allclose(seen[10, 10], colours[-1], atol=1e-12)


def test_gaussian_kernel_mixes_neighbours_and_wraps() -> None:
    geometry = _geometry("default", 192, 108)
    panel, colours = _solid_panel(geometry)
    # A narrow Gaussian is the nearest view.
    narrow = simulate_view(panel, geometry, 4.5, kernel="gaussian", width=0.05)
    np.testing.assert_allclose(
        narrow[20:-20, 20:-20], np.broadcast_to(colours[4], (68, 152, 3)), atol=1e-6
    )
    # A wide one at view 0 also sees view N-1 across the lens wrap (the red
    # of view 0 is mixed with the magenta of view 8), not only view 1.
    weights = view_weights(geometry, 0.5, "gaussian", 1.0)
    positions = view_positions(geometry)  # view centres v + 0.5 on this integer panel
    np.testing.assert_allclose(weights[np.isclose(positions, 1.5)], np.exp(-0.5))
    np.testing.assert_allclose(weights[np.isclose(positions, 8.5)], np.exp(-0.5))
    wide = simulate_view(panel, geometry, 0.5, kernel="gaussian", width=1.0)
    blue = wide[20:-20, 20:-20, 2].mean()
    assert 0.1 < blue < 0.9  # view 0 alone has no blue


def test_cyclic_distance() -> None:
    distance = cyclic_distance(np.array([0.1, 8.9, 4.5, 9.0]), 0.5, 9)
    np.testing.assert_allclose(distance, [0.4, 0.6, 4.0, 0.5])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"position": -0.1}, "position: expected 0..9"),
        ({"position": 9.5}, "position: expected 0..9"),
        ({"position": 1.0, "kernel": "box"}, "kernel: expected one of nearest, gaussian"),
        ({"position": 1.0, "kernel": "gaussian", "width": 0.0}, "width: must be 0.01 views or"),
        ({"position": 1.0, "kernel": "gaussian", "width": 0.003}, "--kernel nearest"),
        ({"position": 1.0, "kernel": "gaussian", "width": np.inf}, "width: .* and finite, got inf"),
        ({"position": 1.0, "kernel": "gaussian", "width": np.nan}, "width: .* and finite, got nan"),
    ],
)
def test_bad_arguments(kwargs: dict, message: str) -> None:
    geometry = _geometry("default", 32, 18)
    with pytest.raises(InputError, match=message):
        simulate_view(np.zeros((18, 32, 3)), geometry, **kwargs)


def test_the_panel_must_match_the_geometry() -> None:
    with pytest.raises(InputError, match="the panel image is .* the profile.s panel is"):
        simulate_view(np.zeros((10, 10, 3)), _geometry("default", 32, 18), 1.0)


def test_crosstalk_mixes_light_not_codes() -> None:
    # Views alternate black and white; an eye between two views with a wide
    # crosstalk kernel sees a mix of both. Black and white are the same in
    # light and in codes, so mixed as light the picture is the codes' mix
    # passed through the sRGB curve: brighter.
    geometry = _geometry("default", 96, 54)
    views = np.stack([np.full((54, 96, 3), float(v % 2)) for v in range(geometry.views)])
    panel = weave(views, geometry)
    codes = simulate_view(panel, geometry, 4.0, kernel="gaussian", width=0.6)
    light = simulate_view(panel, geometry, 4.0, kernel="gaussian", width=0.6, srgb=True)
    inside = np.s_[10:-10, 10:-10]
    assert 0.2 < codes[inside].mean() < 0.8
    np.testing.assert_allclose(light[inside], linear_to_srgb(codes[inside]), atol=1e-9)
    assert light[inside].mean() > codes[inside].mean() + 0.05


def test_the_narrowest_gaussian_still_sees_the_view() -> None:
    """At the narrowest width allowed, the few subpixels nearest the eye still make the
    picture (narrower, the weights underflowed: a black picture, or a blur too wide)."""
    geometry = _geometry("default", 192, 108)
    panel, colours = _solid_panel(geometry)
    seen = simulate_view(panel, geometry, 3.5, "gaussian", 0.01)
    np.testing.assert_allclose(seen, np.broadcast_to(colours[3], seen.shape), atol=1e-6)
