"""Method ``direct``: each panel subpixel synthesized at its own view position.

Oracles: the lens formula (renderer.weave.view_positions) with a frame whose
every view is known in closed form, and the numpy weave of the exact views
of a ground-truth scene. Levels sit just under what was measured here
(480x270 panel and source, 9 views, D = 24 px, c = 0.5, llvmpipe).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from cli_process import lentimux

from renderer import io
from renderer.errors import InputError
from renderer.frame import Frame
from renderer.metrics import psnr
from renderer.pipeline import Renderer
from renderer.profiles import Profile, load_profile
from renderer.scenes import camera_positions, make_scene
from renderer.views import SynthesisSettings
from renderer.weave import LensGeometry, subpixel_columns, view_positions, weave

WIDTH, HEIGHT = 480, 270


def _profile(blend: str = "nearest", **lens: object) -> Profile:
    profile = load_profile("default")
    return profile.model_copy(
        update={
            "panel": profile.panel.model_copy(update={"width": WIDTH, "height": HEIGHT}),
            "lens": profile.lens.model_copy(update=lens),
            "views": profile.views.model_copy(update={"blend": blend}),
        }
    )


def _settings(method: str = "direct") -> SynthesisSettings:
    return SynthesisSettings(views=9, max_disparity=24.0, convergence=0.5, method=method)  # type: ignore[arg-type]


@pytest.mark.parametrize("blend", ["nearest", "linear"])
def test_each_subpixel_sees_its_own_camera(gpu: Renderer, blend: str) -> None:
    # A plane at n = 1 carrying a horizontal ramp: the view at s shows the
    # source shifted by s D (n - c) = 12 s pixels, so a subpixel at source
    # column x (its centre, in pixels) shows the ramp's value at x + 12 s.
    ramp = ((np.arange(WIDTH) + 0.5) / WIDTH).astype(np.float32)
    color = np.repeat(np.broadcast_to(ramp, (HEIGHT, WIDTH))[..., None], 3, axis=2).copy()
    frame = Frame(color, np.ones((HEIGHT, WIDTH), np.float32))
    profile = _profile(blend, pitch=5.3, tan_slant=0.1372, offset=1.25)
    panel = gpu.render(frame, profile, _settings(), bit_depth=32).panel
    geometry = LensGeometry.from_profile(profile)
    positions = view_positions(geometry)
    if blend == "nearest":
        s = camera_positions(9)[np.clip(np.floor(positions).astype(int), 0, 8)]
    else:  # continuous, held at the end views
        s = np.clip(2.0 * (positions - 0.5) / 8.0 - 1.0, -1.0, 1.0)
    x = (subpixel_columns(geometry)[None] + 0.5) / 3.0 + 12.0 * s
    inside = (x > 1.0) & (x < WIDTH - 1.0)
    np.testing.assert_allclose(panel[inside], (x / WIDTH)[inside], atol=2e-4)
    assert inside.mean() > 0.9


def test_the_panel_is_close_to_one_woven_from_exact_views(gpu: Renderer) -> None:
    scene = make_scene("layers", WIDTH, HEIGHT)
    frame = Frame(*scene.frame())
    profile = _profile()
    geometry = LensGeometry.from_profile(profile)
    exact = np.stack([scene.view(float(s), 24.0, 0.5)[0] for s in camera_positions(9)])
    reference = weave(exact, geometry)
    direct = gpu.render(frame, profile, _settings(), bit_depth=32).panel
    quilted = gpu.render(frame, profile, _settings(method="raymarch"), bit_depth=32).panel
    # Measured: direct 29.7 dB; raymarch through a panel-sized quilt of 160x90 views 20.3 dB.
    assert psnr(direct, reference) >= 29.0
    assert psnr(direct, reference) - psnr(quilted, reference) >= 8.0


def test_direct_has_no_atlas_and_no_views(gpu: Renderer) -> None:
    scene = make_scene("smooth", 96, 54)
    frame = Frame(*scene.frame())
    with pytest.raises(InputError, match="no atlas"):
        gpu.render(frame, _profile(), _settings(), atlas=True)
    with pytest.raises(InputError, match="without views"):
        gpu.render_views(frame, _settings())


def test_render_direct_from_the_command_line(tmp_path: Path) -> None:
    color, nearness = make_scene("layers", 192, 108).frame()
    io.write_image(tmp_path / "color.png", np.round(color * 255).astype(np.uint8))
    io.write_image(tmp_path / "depth.png", np.round(nearness * 65535).astype(np.uint16))

    def run(*args: object):  # noqa: ANN202
        inputs = ("--color", tmp_path / "color.png", "--depth", tmp_path / "depth.png")
        return lentimux("render", *inputs, "--method", "direct", *args)

    done = run("-o", tmp_path / "panel.png")
    assert done.returncode == 0, done.stderr
    assert io.read_color(tmp_path / "panel.png").shape == (1080, 1920, 3)
    refused = run("--atlas", tmp_path / "quilt.png")
    assert refused.returncode == 2
    assert "no atlas" in refused.stderr
