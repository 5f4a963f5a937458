"""Method ``mrt`` (the seed's multiple-render-target algorithm): pass plan and quality.

The pass plan is pure Python (renderer.mrt) and checked without a GPU. The
quality floors sit a little under what was measured here against the
ground-truth scenes (384x216, 9 views, D = 24 px, c = 0.5, llvmpipe), at 1,
2 and 4 views per pass: PSNR over the pixels a source can know (worst side
view, mean of the side views) and over all pixels (mean). The seed's
observation (thesis §3.1) that artifacts grow with the views per pass is
asserted as a strict fall of the mean from one setting to the next.
"""

from __future__ import annotations

import functools
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from cli_process import lentimux

from renderer import io, mrt
from renderer.errors import InputError
from renderer.frame import Frame
from renderer.loading import load_frame
from renderer.metrics import psnr
from renderer.pipeline import Renderer
from renderer.profiles import load_profile
from renderer.scenes import Scene, camera_positions, make_scene
from renderer.views import SynthesisSettings

WIDTH, HEIGHT, VIEWS, DISPARITY, CONVERGENCE = 384, 216, 9, 24.0, 0.5

# (scene, views per pass) -> (worst side view visible, mean visible, mean all pixels),
# measured minus a margin. At 1 view per pass mrt is the brute force (= mesh).
FLOORS = {
    ("layers", 1): (35.5, 37.2, 26.3),
    ("layers", 2): (33.4, 35.5, 25.1),
    ("layers", 4): (26.0, 31.5, 23.9),
    ("smooth", 1): (64.1, 64.4, 54.5),
    ("smooth", 2): (61.3, 63.5, 54.2),
    ("smooth", 4): (54.5, 60.5, 53.0),
    ("text", 1): (17.3, 22.8, 18.8),
    ("text", 2): (17.2, 22.4, 18.2),
    ("text", 4): (16.4, 21.8, 17.7),
}


@functools.cache
def _scene(name: str) -> tuple[Frame, Scene, tuple[tuple[np.ndarray, np.ndarray], ...]]:
    scene = make_scene(name, WIDTH, HEIGHT)
    color, nearness = scene.frame()
    exact = tuple(scene.view(float(s), DISPARITY, CONVERGENCE) for s in camera_positions(VIEWS))
    return Frame(color, nearness), scene, exact


def _settings(**options: object) -> SynthesisSettings:
    base: dict[str, object] = {
        "views": VIEWS,
        "method": "mrt",
        "max_disparity": DISPARITY,
        "convergence": CONVERGENCE,
    }
    return SynthesisSettings(**{**base, **options})  # type: ignore[arg-type]


def _scores(views: np.ndarray, exact: tuple) -> tuple[list[float], list[float]]:
    centre = VIEWS // 2
    visible = [psnr(views[v], *exact[v]) for v in range(VIEWS) if v != centre]
    whole = [psnr(views[v], exact[v][0]) for v in range(VIEWS) if v != centre]
    return visible, whole


# -- the pass plan (no GPU) -----------------------------------------------


@pytest.mark.parametrize("views", [1, 2, 3, 8, 9, 24, 25, 45, 128])
@pytest.mark.parametrize("per_pass", range(1, 9))
def test_the_plan_renders_every_side_view_once_in_the_seeds_pass_count(
    views: int, per_pass: int
) -> None:
    plan = mrt.pass_plan(views, per_pass)
    half = views // 2
    assert len(plan) == 2 * math.ceil(half / per_pass)  # ceil((N / 2) / max_draw_buffers) a side
    rendered = sorted(v for p in plan for v in p.views)
    centre = mrt.centre_view(views)
    assert rendered == [v for v in range(views) if v != centre]
    for side, ordered in zip(("left", "right"), mrt.side_views(views), strict=True):
        passes = [p for p in plan if p.side == side]
        sizes = [len(p.views) for p in passes]
        assert all(size <= per_pass for size in sizes)
        assert not sizes or max(sizes) - min(sizes) <= 1  # as even as the pass count allows
        # Layers count from the centre outward, consecutively; each pass starts where the last ended.
        assert [v for p in passes for v in p.views] == list(ordered)
        assert [layer for p in passes for layer in p.layers] == list(range(len(ordered)))
        for p in passes:
            assert p.base_view == p.views[0]  # the innermost view is the exact one


def test_the_plan_for_the_seeds_25_views() -> None:
    plan = mrt.pass_plan(25, 4)
    assert [(p.side, p.views) for p in plan] == [
        ("left", (11, 10, 9, 8)),
        ("left", (7, 6, 5, 4)),
        ("left", (3, 2, 1, 0)),
        ("right", (13, 14, 15, 16)),
        ("right", (17, 18, 19, 20)),
        ("right", (21, 22, 23, 24)),
    ]
    assert [len(p.views) for p in mrt.pass_plan(25, 8)] == [6, 6, 6, 6]  # not 8 + 4
    assert [len(p.views) for p in mrt.pass_plan(25, 5)] == [4, 4, 4, 4, 4, 4]
    assert mrt.pass_plan(1, 4) == []  # the single view is the source


@pytest.mark.parametrize("views", range(1, 41))
def test_layer_table_is_the_combiners_closed_form(views: int) -> None:
    # shaders/combine.frag finds layers by formula; the plan must put every view there.
    table = mrt.layer_table(views, mrt.pass_plan(views, 3))
    half = views // 2
    for view in range(views):
        if view < half:
            assert tuple(table[view]) == (0, half - 1 - view)
        elif view >= views - half:
            assert tuple(table[view]) == (1, view - (views - half))
        else:
            assert tuple(table[view]) == (-1, 0) and view == mrt.centre_view(views)


@pytest.mark.parametrize("views", [2, 5, 9, 25])
def test_the_pull_is_the_camera_step_of_the_disparity_model(views: int) -> None:
    # View k steps out from a base view sees x_src + (s_k - s_b) D (n - c): in texture u,
    # k * pull * (n - c) with the side's sign.
    pull = mrt.pull_per_view(views, DISPARITY, WIDTH)
    s = camera_positions(views)
    for p in mrt.pass_plan(views, 4):
        for k, view in enumerate(p.views):
            expected = (s[view] - s[p.base_view]) * DISPARITY / WIDTH
            assert k * mrt.side_sign(p.side) * pull == pytest.approx(expected, abs=1e-12)
    assert mrt.pull_per_view(1, DISPARITY, WIDTH) == 0.0


def test_views_per_pass_is_capped_by_the_gl_limit() -> None:
    assert mrt.effective_views_per_pass(8, 4) == 4
    assert mrt.effective_views_per_pass(2, 8) == 2
    with pytest.raises(InputError, match="views_per_pass"):
        mrt.effective_views_per_pass(0, 8)


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"views_per_pass": 0}, "views_per_pass"),
        ({"views_per_pass": 9}, "views_per_pass"),
        ({"view_size": (0, 216)}, "view_size"),
        ({"view_size": (20000, 216)}, "view_size"),
    ],
)
def test_bad_mrt_settings_name_their_field(options: dict[str, object], field: str) -> None:
    with pytest.raises(InputError, match=f"^{field}: "):
        _settings(**options)


# -- against ground truth (GPU) ---------------------------------------------


@pytest.mark.parametrize(("scene_name", "per_pass"), sorted(FLOORS))
def test_views_match_ground_truth(gpu: Renderer, scene_name: str, per_pass: int) -> None:
    frame, _, exact = _scene(scene_name)
    views = gpu.render_views(frame, _settings(views_per_pass=per_pass))
    centre = VIEWS // 2  # copied from the source by the combiner
    assert psnr(views[centre][2:-2, 2:-2], exact[centre][0][2:-2, 2:-2]) > 60.0
    visible, whole = _scores(views, exact)
    lowest, mean, mean_all = FLOORS[(scene_name, per_pass)]
    assert min(visible) >= lowest, [round(x, 2) for x in visible]
    assert np.mean(visible) >= mean, [round(x, 2) for x in visible]
    assert np.mean(whole) >= mean_all, [round(x, 2) for x in whole]


# raymarch as the README's mrt table has it, stretched across holes as the seed
# fills: (worst side view visible, mean visible, mean all pixels), measured
# 36.0 / 37.7 / 26.8, 64.2 / 64.7 / 54.9 and 17.7 / 23.3 / 19.5, minus a margin.
RAYMARCH_STRETCHED_FLOORS = {
    "layers": (35.5, 37.2, 26.3),
    "smooth": (63.7, 64.2, 54.4),
    "text": (17.2, 22.8, 19.0),
}


@pytest.mark.parametrize("scene_name", sorted(RAYMARCH_STRETCHED_FLOORS))
def test_raymarch_stretched_as_the_seed_fills(gpu: Renderer, scene_name: str) -> None:
    frame, _, exact = _scene(scene_name)
    views = gpu.render_views(frame, _settings(method="raymarch", holes="stretch"))
    visible, whole = _scores(views, exact)
    lowest, mean, mean_all = RAYMARCH_STRETCHED_FLOORS[scene_name]
    assert min(visible) >= lowest, [round(x, 2) for x in visible]
    assert np.mean(visible) >= mean, [round(x, 2) for x in visible]
    assert np.mean(whole) >= mean_all, [round(x, 2) for x in whole]


@pytest.mark.parametrize("scene_name", ["layers", "smooth", "text"])
def test_artifacts_grow_with_views_per_pass(gpu: Renderer, scene_name: str) -> None:
    frame, _, exact = _scene(scene_name)
    means = []
    for per_pass in (1, 2, 4):
        visible, _ = _scores(gpu.render_views(frame, _settings(views_per_pass=per_pass)), exact)
        means.append(float(np.mean(visible)))
    assert means[0] > means[1] + 0.25 and means[1] > means[2] + 0.25, means


def test_one_view_per_pass_is_the_brute_force(gpu: Renderer) -> None:
    # Every view drawn through its own shear: the pixels of mesh as the seed ran it
    # (stretched, no hole fill; side views;
    # the centre one mrt copies from the source instead of drawing it).
    frame, _, _ = _scene("layers")
    mesh = gpu.render_views(frame, _settings(method="mesh", holes="stretch"))
    single = gpu.render_views(frame, _settings(views_per_pass=1))
    four = gpu.render_views(frame, _settings(views_per_pass=4))
    side = [v for v in range(VIEWS) if v != VIEWS // 2]
    np.testing.assert_allclose(single[side], mesh[side], atol=1e-3)
    # At 4 per pass only each pass's base view (3 and 5) is drawn through its shear.
    bases = [p.base_view for p in mrt.pass_plan(VIEWS, 4)]
    assert bases == [3, 5]
    np.testing.assert_allclose(four[bases], mesh[bases], atol=1e-3)
    for view in set(side) - set(bases):
        assert np.abs(four[view] - mesh[view]).max() > 0.1


def test_even_view_counts_and_the_largest_pass(gpu: Renderer) -> None:
    frame, scene, _ = _scene("layers")
    for per_pass in (1, 8):  # 8 is GL_MAX_DRAW_BUFFERS on llvmpipe: clamped where lower
        views = gpu.render_views(frame, _settings(views=8, views_per_pass=per_pass))
        scores = [
            psnr(views[v], *scene.view(float(s), DISPARITY, CONVERGENCE))
            for v, s in enumerate(camera_positions(8))
        ]
        # Measured 35.95 (worst) at 1 per pass; 25.8 at 8 per pass (one pass a side, 3 pulls).
        assert min(scores) >= (35.5 if per_pass == 1 else 25.3), scores


def test_render_targets_larger_than_the_tile_are_down_sampled(gpu: Renderer) -> None:
    frame, _, exact = _scene("smooth")
    views = gpu.render_views(frame, _settings(views_per_pass=1, view_size=(2 * WIDTH, 2 * HEIGHT)))
    visible, _ = _scores(views, exact)
    # Measured 52.1: drawn at twice the source size, then halved (two resamplings).
    assert min(visible) >= 51.5, visible
    assert gpu._texture_arrays["mrt_left"].size == (2 * WIDTH, 2 * HEIGHT, VIEWS // 2)
    back = gpu.render_views(frame, _settings(views_per_pass=1))
    assert gpu._texture_arrays["mrt_left"].size == (WIDTH, HEIGHT, VIEWS // 2)
    assert min(_scores(back, exact)[0]) >= FLOORS[("smooth", 1)][0]


def test_a_grid_far_finer_than_the_frame_is_refused(gpu: Renderer) -> None:
    frame, _, _ = _scene("smooth")
    with pytest.raises(InputError, match="^grid: "):
        gpu.render_views(frame, _settings(grid=(16384, 16384)))


def test_every_mrt_object_is_released_on_close() -> None:
    renderer = Renderer()
    frame, _, _ = _scene("smooth")
    renderer.render_views(frame, _settings(views_per_pass=2, grid=(64, 36)))
    assert renderer._texture_arrays and renderer._renderbuffers
    assert any(key.startswith("mrt-") for key in renderer._framebuffers)
    renderer.close()
    assert not renderer._texture_arrays and not renderer._renderbuffers
    assert not renderer._framebuffers and not renderer._arrays and not renderer._programs


# -- the command line -------------------------------------------------------


def test_cli_render_with_mrt_matches_the_library(tmp_path: Path) -> None:
    scene = make_scene("layers", 192, 108)
    color, nearness = scene.frame()
    color8 = np.round(color * 255).astype(np.uint8)
    io.write_image(tmp_path / "c.png", color8, 8)
    io.write_image(tmp_path / "d.png", np.round(nearness * 65535).astype(np.uint16), 16)
    atlases = {}
    for per_pass in (1, 4):
        done = lentimux(
            "render",
            "--color",
            tmp_path / "c.png",
            "--depth",
            tmp_path / "d.png",
            "--method",
            "mrt",
            "--views-per-pass",
            per_pass,
            "--views",
            9,
            "--atlas",
            tmp_path / f"q{per_pass}.png",
        )
        assert done.returncode == 0, done.stderr
        atlases[per_pass] = io.read_color(next(tmp_path.glob(f"q{per_pass}_qs3x3a*.png")))
    loaded = load_frame(color=tmp_path / "c.png", depth=tmp_path / "d.png")
    profile = load_profile("default")
    with Renderer() as gpu:
        for per_pass, atlas in atlases.items():
            settings = SynthesisSettings(
                views=9,
                method="mrt",
                views_per_pass=per_pass,
                max_disparity=profile.depth.max_disparity,
                convergence=profile.depth.convergence,
            )
            expected = gpu.render(loaded.frame, profile, settings, panel=False, atlas=True)
            np.testing.assert_array_equal(atlas, expected.atlas)
    assert not np.array_equal(atlases[1], atlases[4])


def test_cli_refuses_views_per_pass_out_of_range(tmp_path: Path) -> None:
    done = lentimux(
        "render",
        "--packed",
        tmp_path / "none.png",
        "-o",
        tmp_path / "panel.png",
        "--method",
        "mrt",
        "--views-per-pass",
        9,
    )
    assert done.returncode == 2 and "--views-per-pass: " in done.stderr, done.stderr
    assert not (tmp_path / "panel.png").exists()


def test_cli_bench_seed_table_runs_and_prints_the_thesis_ranges() -> None:
    done = lentimux("bench", "--seed-table", "--frames", 1, "--size", "320x180", "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["gl_renderer"] and report["views"] == 25
    assert [(row["grid"], row["view"]) for row in report["rows"]] == [
        ("64x36", "64x36"),
        ("64x36", "160x90"),
        ("160x90", "64x36"),
        ("160x90", "160x90"),
    ]
    assert [row["thesis_mrt_fps_range"] for row in report["rows"]] == [
        [32.0, 40.0],
        [13.0, 16.0],
        [0.0, 45.0],
        [7.0, 8.4],
    ]
    for row in report["rows"]:
        assert sorted(row["mrt_fps"]) == ["1", "2", "4"]
        assert all(fps > 0 for fps in row["mrt_fps"].values())
        # The brute force (mesh passes) and mesh instanced draw at the tile size
        # (64x36 here): only that row has them.
        for key in ("mesh_passes_fps", "mesh_instanced_fps"):
            assert (row[key] is not None) == (row["view"] == "64x36"), key
    # Our methods beside the seed's, at the same output: the quilt makers and direct's panel.
    assert sorted(report["other_methods_fps"]) == ["direct", "raymarch", "sweep"]
    assert all(fps > 0 for fps in report["other_methods_fps"].values())
    from server.bench import _format_seed_table

    assert "text" not in report  # --json: the figures only; the table is made from them
    text = _format_seed_table(report)
    assert f"GL renderer: {report['gl_renderer']}" in text
    assert "32-40 (graph 1)" in text and "7-8.4 (graph 4)" in text and "0-60 (graph 5)" in text
    for method in ("raymarch", "sweep", "direct"):
        assert re.search(rf"^{method} +[\d.]+ fps", text, re.MULTILINE), method


def test_the_seed_table_draws_its_brute_force_as_the_seed_did(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The seed filled no holes: its brute force (and mrt) stretch across them, so
    # the table times mesh with holes stretched, not with the tear and fill pass.
    from server import bench

    timed: list[SynthesisSettings] = []
    real = bench._synthesis_fps

    def recorded(renderer: object, settings: SynthesisSettings, *rest: object) -> float:
        timed.append(settings)
        return real(renderer, settings, *rest)  # type: ignore[arg-type]

    monkeypatch.setattr(bench, "_synthesis_fps", recorded)
    bench.run_seed_table(frames=1, size=(160, 90), views=5)
    meshes = [settings for settings in timed if settings.method == "mesh"]
    assert {settings.mesh_draw for settings in meshes} == {"passes", "instanced"}
    assert all(settings.holes == "stretch" for settings in meshes)


def test_a_view_size_the_gl_cannot_draw_into_is_refused_and_the_next_render_works(
    gpu: Renderer, monkeypatch: pytest.MonkeyPatch
) -> None:
    from renderer.errors import GPUError

    real_attach = mrt.attach_layers

    def incomplete_at_that_size(framebuffer, *args, **kwargs):  # noqa: ANN001, ANN202
        real_attach(framebuffer, *args, **kwargs)  # bound, as the real one leaves it
        if framebuffer.size == (32, 20):  # what a GL short of memory says of it
            raise GPUError("mrt: pass framebuffer incomplete (GL_FRAMEBUFFER_INCOMPLETE)")

    monkeypatch.setattr(mrt, "attach_layers", incomplete_at_that_size)
    rng = np.random.default_rng(3)
    frame = Frame(
        (rng.random((40, 64, 3)) * 255).astype(np.uint8), rng.random((40, 64), np.float32)
    )
    profile = load_profile("default").with_panel_size(160, 90)
    too_large = SynthesisSettings(views=9, method="mrt", views_per_pass=2, view_size=(32, 20))
    with pytest.raises(InputError, match=r"view_size: 32x20 render targets could not be made"):
        gpu.render(frame, profile, too_large, atlas=True)
    # The framebuffer refused was the bound one: released after parking, so the next
    # render binds nothing released.
    fine = SynthesisSettings(views=9, method="mrt", views_per_pass=2)
    assert gpu.render(frame, profile, fine, atlas=True).atlas is not None
