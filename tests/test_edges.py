"""Depth edges aligned with colour edges: the numpy function, and its effect on
views when a ground-truth scene's depth is blurred on purpose.

Gains sit just under what was measured here (384x216, 9 views, D = 24 px,
c = 0.5, depth blurred by a Gaussian of sigma 1.5 px, window radius 6, llvmpipe): mean PSNR of
the side views over in-frame and over visible pixels, aligned against blurred.
"""

from __future__ import annotations

import numpy as np
import pytest

from renderer.edges import align_depth_edges
from renderer.errors import InputError
from renderer.evaluate import side_view_psnr
from renderer.frame import Frame
from renderer.pipeline import Renderer
from renderer.scenes import blurred_depth, make_scene
from renderer.views import SynthesisSettings

WIDTH, HEIGHT, VIEWS, DISPARITY, CONVERGENCE = 384, 216, 9, 24.0, 0.5


def _blur(image: np.ndarray, sigma: float) -> np.ndarray:
    return blurred_depth(image, sigma)


def _step(colour_edge: int, width: int = 48, height: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A far grey wall left of ``colour_edge``, a near red card from it on."""
    color = np.full((height, width, 3), 0.3, np.float32)
    color[:, colour_edge:] = (0.9, 0.1, 0.1)
    sharp = np.full((height, width), 0.2, np.float32)
    sharp[:, colour_edge:] = 0.8
    return color, sharp


@pytest.mark.parametrize("colour_edge", [24, 22, 26])
def test_a_soft_edge_snaps_to_the_colour_edge(colour_edge: int) -> None:
    color, _ = _step(colour_edge)
    _, depth_step = _step(24)  # the depth step at 24, blurred: off by up to 2 px from the colour
    soft = _blur(depth_step, 1.5)
    aligned = align_depth_edges(soft, color)
    _, expected = _step(colour_edge)
    # Every pixel ends within a tenth of the step of the right side (the plateaus' own
    # shoulders, within that tenth, keep their value); the soft map was far off.
    assert np.abs(aligned - expected).max() <= 0.06 + 1e-6
    assert np.abs(soft - expected).max() > 0.2


def test_slopes_and_flat_layers_keep_their_depth() -> None:
    scene = make_scene("smooth", 192, 108)
    color, nearness = scene.frame()
    np.testing.assert_array_equal(align_depth_edges(nearness, color), nearness)
    # A card between a wall and a ball: flat, so not a ramp, though its depth
    # lies between the two in the window.
    color = np.zeros((8, 30, 3), np.float32)
    nearness = np.full((8, 30), 0.1, np.float32)
    nearness[:, 10:20] = 0.5
    nearness[:, 20:] = 0.9
    color[:, 10:20] = 0.5
    color[:, 20:] = 1.0
    np.testing.assert_array_equal(align_depth_edges(nearness, color), nearness)


def test_holes_stay_holes() -> None:
    color, sharp = _step(24)
    soft = _blur(sharp, 1.5)
    soft[2, 20:28] = np.nan
    aligned = align_depth_edges(soft, color)
    assert np.isnan(aligned[2, 20:28]).all()
    assert not np.isnan(aligned[3]).any()


def test_bad_arguments_are_named() -> None:
    color, sharp = _step(24)
    with pytest.raises(InputError, match="differ in size"):
        align_depth_edges(sharp[:, :10], color)
    with pytest.raises(InputError, match="radius"):
        align_depth_edges(sharp, color, radius=0)
    with pytest.raises(InputError, match="step"):
        align_depth_edges(sharp, color, step=0.0)
    with pytest.raises(InputError, match="depth_edges"):
        SynthesisSettings(depth_edges="sharpen")  # type: ignore[arg-type]


def _scores(gpu: Renderer, scene_name: str, nearness_of, **options: object) -> tuple[float, float]:  # noqa: ANN001
    scene = make_scene(scene_name, WIDTH, HEIGHT)
    color, nearness = scene.frame()
    settings = SynthesisSettings(
        views=VIEWS, max_disparity=DISPARITY, convergence=CONVERGENCE, **options
    )
    views = gpu.render_views(Frame(color, nearness_of(nearness)), settings)
    return side_view_psnr(views, scene, settings)


# scene -> (dB gained over all in-frame pixels, over visible pixels) on blurred depth.
GAINS = {"layers": (2.5, 2.4), "text": (2.5, 2.6)}  # measured: (2.8, 2.7), (2.8, 3.0)


@pytest.mark.parametrize("scene_name", sorted(GAINS))
def test_aligning_blurred_depth_recovers_quality(gpu: Renderer, scene_name: str) -> None:
    blurred = _scores(gpu, scene_name, lambda n: _blur(n, 1.5))
    aligned = _scores(gpu, scene_name, lambda n: _blur(n, 1.5), depth_edges="align")
    gain_all, gain_visible = GAINS[scene_name]
    assert aligned[0] - blurred[0] >= gain_all, (aligned, blurred)
    assert aligned[1] - blurred[1] >= gain_visible, (aligned, blurred)


def test_aligning_sharp_depth_costs_next_to_nothing(gpu: Renderer) -> None:
    sharp = _scores(gpu, "layers", lambda n: n)
    aligned = _scores(gpu, "layers", lambda n: n, depth_edges="align")
    # Measured: 0.2 dB over all pixels, 0.2 dB over visible ones.
    assert aligned[0] >= sharp[0] - 0.3 and aligned[1] >= sharp[1] - 0.3, (aligned, sharp)
