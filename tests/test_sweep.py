"""Method ``sweep`` (shaders/sweep.comp) against raymarch, the method it must agree with.

Ground truth, hole fill and view order are in test_synthesis.py and
test_holes.py, parametrized over every quilt method.
"""

from __future__ import annotations

import numpy as np
import pytest

from renderer import Frame, Renderer, SynthesisSettings
from renderer.metrics import psnr
from renderer.profiles import load_profile
from renderer.scenes import make_scene


def _settings(method: str, views: int = 9, **options: object) -> SynthesisSettings:
    return SynthesisSettings(
        views=views, method=method, max_disparity=24.0, convergence=0.5, **options
    )


def test_sweep_and_raymarch_agree_without_disocclusions(gpu: Renderer) -> None:
    frame = Frame(*make_scene("smooth", 384, 216).frame())
    sweep = gpu.render_views(frame, _settings("sweep"))
    raymarch = gpu.render_views(frame, _settings("raymarch"))
    interior = np.s_[:, 2:-2]  # the outermost columns are the clamped border in both
    agreement = [psnr(sweep[v][interior], raymarch[v][interior]) for v in range(9)]
    assert min(agreement) >= 55.0, [round(a, 1) for a in agreement]


@pytest.mark.parametrize("holes", ["background", "stretch"])
def test_a_panel_sized_quilt_steps_at_the_tile_resolution(gpu: Renderer, holes: str) -> None:
    """25 views of 384x216 from a 1920x1080 frame: one step every 5 source pixels."""
    profile = load_profile("default")
    profile = profile.model_copy(update={"views": profile.views.model_copy(update={"count": 25})})
    color, nearness = make_scene("layers", 1920, 1080).frame()
    frame = Frame(np.round(color * 255).astype(np.uint8), nearness)
    quilts = {
        method: gpu.render(
            frame, profile, _settings(method, 25, holes=holes), panel=False, atlas=True
        ).atlas
        for method in ("sweep", "raymarch")
    }
    agreement = psnr(quilts["sweep"] / 255.0, quilts["raymarch"] / 255.0)
    assert agreement >= 38.0, agreement  # measured 39.7 (background) and 38.9 (stretch)


@pytest.mark.parametrize(("dtype", "bits"), [(np.uint16, 16), (np.float32, 32)])
def test_the_atlas_keeps_the_bit_depth(gpu: Renderer, dtype: type, bits: int) -> None:
    profile = load_profile("default")
    color, nearness = make_scene("layers", 192, 108).frame()
    scale = 65535 if dtype == np.uint16 else 1
    deep = Frame(np.round(color * 65535).astype(dtype) if bits == 16 else color, nearness)
    eight = Frame(np.round(color * 255).astype(np.uint8), nearness)
    settings = _settings("sweep")
    wide = gpu.render(deep, profile, settings, panel=False, atlas=True).atlas
    narrow = gpu.render(eight, profile, settings, panel=False, atlas=True).atlas
    assert wide is not None and narrow is not None
    assert wide.dtype == dtype and bits in (16, 32)
    # The same views, finer: within the 8-bit rounding (and 8-bit filter weights).
    difference = np.abs(wide / scale - narrow / 255.0)
    assert difference.max() < 2.0 / 255.0 and difference.mean() < 0.5 / 255.0


def test_its_compute_program_is_released_on_close() -> None:
    renderer = Renderer()
    frame = Frame(*make_scene("smooth", 64, 36).frame())
    renderer.render_views(frame, _settings("sweep", 4))
    assert renderer._computes
    renderer.close()
    assert not renderer._computes and not renderer._textures and not renderer._programs


@pytest.mark.parametrize("layer", [False, True])
def test_the_far_side_edge_pixel_draws_no_halo(gpu: Renderer, layer: bool) -> None:
    """The first far pixel beside a depth step mixes both surfaces in real frames
    (anti-aliasing): sweep fills the hole and goes on from the pixel past it, so that
    pixel's colour (blue here, on a green background) reaches no side view, not even
    through the colour's bilinear filter (raymarch lets a quarter of it through here)."""
    width, height = 96, 48
    color = np.zeros((height, width, 3), np.float32)
    color[:] = (0.0, 0.8, 0.2)
    nearness = np.zeros((height, width), np.float32)
    color[12:36, 36:60] = (1.0, 0.0, 0.0)  # a red card in front
    nearness[12:36, 36:60] = 1.0
    color[12:36, 35] = color[12:36, 60] = (0.0, 0.0, 1.0)  # its edge pixels, far
    background = (np.broadcast_to(color[0, 0], color.shape).copy(), np.zeros_like(nearness))
    frame = Frame(color, nearness, *background) if layer else Frame(color, nearness)
    # Shifts of 5.125 and 10.25 px: view pixels fall between source pixels.
    settings = SynthesisSettings(views=5, max_disparity=20.5, convergence=0.5, method="sweep")
    views = gpu.render_views(frame, settings)
    assert views[2][..., 2].max() == pytest.approx(1.0)  # the source view shows the edge
    for side in (0, 1, 3, 4):
        assert views[side][..., 2].max() < 0.21, side


def test_a_nearer_surface_keeps_its_first_pixel_after_a_fold(gpu: Renderer) -> None:
    """A 5-pixel band in front (n = 1) of a plane at the screen (n = c): views 0 and 8
    show it 8 px right and left, all 5 pixels. The view pixel on the band's first point
    after the fold (where the walk meets the nearer surface) is the band's."""
    width, height = 160, 90
    color = np.zeros((height, width, 3), np.float32)
    color[:, 78:83] = 1.0
    nearness = np.full((height, width), 0.5, np.float32)
    nearness[:, 78:83] = 1.0
    settings = SynthesisSettings(views=9, max_disparity=16.0, convergence=0.5, method="sweep")
    views = gpu.render_views(Frame(color, nearness), settings)
    for view, shift in ((0, 8), (8, -8)):
        lit = np.flatnonzero(views[view][45, :, 0] > 0.5)
        np.testing.assert_array_equal(lit, np.arange(78, 83) + shift)


@pytest.mark.parametrize("method", ["sweep", "raymarch"])
def test_a_panel_sized_quilt_keeps_a_surface_to_its_edges(gpu: Renderer, method: str) -> None:
    """The band of the fold test at five times the size, into views a fifth of the
    source's width (one walk step every 5 source pixels): its depth steps fall between
    the steps, and the walk visits every pixel there, so the band keeps all 5 pixels."""
    from renderer.atlas import AtlasLayout, split

    width, height = 800, 9
    color = np.zeros((height, width, 3), np.float32)
    color[:, 390:415] = 1.0
    nearness = np.full((height, width), 0.5, np.float32)
    nearness[:, 390:415] = 1.0
    layout = AtlasLayout(3, 3, 160, 9, 9, 160 / 9)
    profile = load_profile()
    settings = SynthesisSettings(views=9, max_disparity=80.0, convergence=0.5, method=method)
    atlas = gpu.render(
        Frame(color, nearness), profile, settings, panel=False, atlas=True, layout=layout
    ).atlas
    assert atlas is not None
    views = split(atlas, layout)
    for view, shift in ((0, 8), (8, -8)):
        lit = np.flatnonzero(views[view][4, :, 0] > 0.5)
        np.testing.assert_array_equal(lit, np.arange(78, 83) + shift, err_msg=f"view {view}")
