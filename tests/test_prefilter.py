"""Anti-aliasing between views: content low-passed along x by as much as it moves
from one view to the next (2 / (N - 1) D |n - c| pixels), nothing where that is
under a pixel. Measured effect on the ground-truth scenes is in the README."""

from __future__ import annotations

import numpy as np

from renderer.frame import Frame
from renderer.pipeline import Renderer
from renderer.views import SynthesisSettings
from server.options import parse_options


def _edge_frame(nearness: float) -> Frame:
    """A plane at ``nearness``: black left of column 48, white from it on."""
    color = np.zeros((16, 96, 3), np.float32)
    color[:, 48:] = 1.0
    return Frame(color, np.full((16, 96), nearness, np.float32))


def _views(gpu: Renderer, frame: Frame, views: int, prefilter: bool) -> np.ndarray:
    settings = SynthesisSettings(
        views=views, max_disparity=24.0, convergence=0.5, prefilter=prefilter
    )
    return gpu.render_views(frame, settings)


def test_content_that_jumps_between_views_is_blurred_by_its_jump(gpu: Renderer) -> None:
    # n = 1, 9 views: 2/8 * 24 * 0.5 = 3 pixels from one view to the next.
    sharp = _views(gpu, _edge_frame(1.0), 9, False)
    soft = _views(gpu, _edge_frame(1.0), 9, True)
    for view in (0, 4, 8):  # 4 is the source view: filtered like the others
        row_sharp, row_soft = sharp[view][8, :, 0], soft[view][8, :, 0]
        ramp_sharp = np.sum((row_sharp > 0.02) & (row_sharp < 0.98))
        ramp_soft = np.sum((row_soft > 0.02) & (row_soft < 0.98))
        assert ramp_sharp <= 1 and 2 <= ramp_soft <= 4, (view, ramp_sharp, ramp_soft)
        # A box filter moves no light: the edge stays where it was.
        assert abs(row_soft[20:76].sum() - row_sharp[20:76].sum()) < 0.05


def test_content_that_moves_less_than_a_pixel_is_untouched(gpu: Renderer) -> None:
    # At the screen plane nothing moves; with 49 views, n = 1 moves 0.5 px per view.
    for frame, views in ((_edge_frame(0.5), 9), (_edge_frame(1.0), 49)):
        np.testing.assert_array_equal(
            _views(gpu, frame, views, True), _views(gpu, frame, views, False)
        )


def test_prefilter_is_an_option_of_render_and_http() -> None:
    assert parse_options({"prefilter": "true"}).prefilter is True
    assert parse_options({}).prefilter is False


def test_the_prefilter_averages_light(gpu: Renderer) -> None:
    # A grating of 2 white and 2 black pixels at n = 1 with D = 64 moves 8 px per
    # view step: the source view's four taps, 3 and 1 px either side of each
    # pixel centre, land on pixel centres, two white and two black: half the
    # light, sRGB code 0.735 for sRGB-coded colour, 0.5 for linear colour.
    color = np.zeros((8, 96, 3), np.float32)
    color[:, (np.arange(96) % 4) < 2] = 1.0
    frame = Frame(color, np.ones((8, 96), np.float32))
    for encoding, expected in (("srgb", 0.7354), ("linear", 0.5)):
        settings = SynthesisSettings(
            views=9, max_disparity=64.0, convergence=0.5, prefilter=True, color_encoding=encoding
        )
        view = gpu.render_views(frame, settings)[4]
        np.testing.assert_allclose(view[4, 20:76], expected, atol=2e-3, err_msg=encoding)
