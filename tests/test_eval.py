"""``lentimux eval`` and renderer.evaluate, against independent oracles.

Scores are checked against renderer.metrics applied to Renderer.render_views
directly (the renderer's own views at its own camera positions); the visible
mask against the ground-truth scenes' visibility; the stereo-pair mapping
against a pair made from a scene.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from cli_process import lentimux

from renderer import io
from renderer.depth import DepthSpec
from renderer.errors import InputError
from renderer.evaluate import (
    error_image,
    parse_view_spec,
    settings_at,
    visible_mask,
)
from renderer.frame import Frame
from renderer.loading import load_frame
from renderer.metrics import psnr, ssim
from renderer.pipeline import Renderer
from renderer.scenes import camera_positions, make_scene
from renderer.views import SynthesisSettings
from server.cli import main

SIZE = (192, 108)
# Views of the 9-view sample scored in the tests: (index, camera position).
SCORED = ((8, 1.0), (0, -1.0), (6, 0.5))


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("eval-sample")
    assert main(["sample", str(directory), "--size", f"{SIZE[0]}x{SIZE[1]}"]) == 0
    return directory


def _eval_json(capsys: pytest.CaptureFixture[str], *args: object) -> dict:
    capsys.readouterr()
    assert main(["eval", *map(str, args), "--json"]) == 0, capsys.readouterr().err
    return json.loads(capsys.readouterr().out)


def _view_args(sample: Path) -> list[str]:
    args = ["--color", str(sample / "color_0001.png"), "--depth", str(sample / "depth_0001.png")]
    for index, s in SCORED:
        args += ["--view", f"{sample / f'view_0001_{index:02d}.png'}@{s}"]
    return args


def test_scores_equal_metrics_of_the_renderers_own_views(
    sample: Path, gpu: Renderer, capsys: pytest.CaptureFixture[str]
) -> None:
    meta = json.loads((sample / "sample.json").read_text())
    report = _eval_json(capsys, *_view_args(sample))
    assert report["mode"] == "views" and report["gl_renderer"] == gpu.gl_renderer
    assert report["settings"]["max_disparity"] == meta["max_disparity"]

    loaded = load_frame(sample / "color_0001.png", sample / "depth_0001.png")
    settings = SynthesisSettings(
        views=meta["views"],
        max_disparity=meta["max_disparity"],
        convergence=meta["convergence"],
    )
    views = gpu.render_views(loaded.frame, settings)
    positions = camera_positions(meta["views"])
    for row, (index, s) in zip(report["views"], SCORED, strict=True):
        assert positions[index] == s and row["s"] == s
        real = io.read_color(sample / meta["exact_views"][index])
        visible = visible_mask(loaded.frame.nearness, s, meta["max_disparity"], meta["convergence"])
        # eval renders each position as its own view (same s * D, another tile
        # of another quilt): texture coordinates differ in the last float bits.
        assert row["psnr_all"] == pytest.approx(psnr(views[index], real), abs=1e-3)
        assert row["ssim_all"] == pytest.approx(ssim(views[index], real), abs=1e-5)
        assert row["psnr_visible"] == pytest.approx(psnr(views[index], real, visible), abs=1e-3)
        assert row["ssim_visible"] == pytest.approx(ssim(views[index], real, visible), abs=1e-5)
        assert row["visible_fraction"] == pytest.approx(visible.mean())
        # The pixels the source can show are rendered far better than the rest.
        assert row["psnr_visible"] > row["psnr_all"] + 3.0
    side = report["views"]
    assert report["mean"]["psnr_all"] == pytest.approx(np.mean([r["psnr_all"] for r in side]))


def test_a_view_at_any_position_is_the_renderers_view_there(gpu: Renderer) -> None:
    scene = make_scene("layers", *SIZE)
    frame = Frame(*scene.frame())
    settings = SynthesisSettings(views=9, max_disparity=20.0, convergence=0.4, method="mesh")
    views = gpu.render_views(frame, settings)
    for index, s in enumerate(camera_positions(9)):
        at, view = settings_at(settings, float(s))
        assert at.method == "mesh" and at.convergence == 0.4
        again = gpu.render_views(frame, at)[view]
        assert psnr(again, views[index]) > 90.0, (index, s)


@pytest.mark.parametrize("changes", [{"prefilter": True}, {"method": "mrt", "views_per_pass": 4}])
def test_views_that_depend_on_n_are_those_of_an_n_view_render(gpu: Renderer, changes: dict) -> None:
    # The prefilter's width and mrt's passes depend on the view count: a position
    # of one of the N views is that view of an N-view render, exactly.
    frame = Frame(*make_scene("layers", 96, 54).frame())
    settings = SynthesisSettings(views=9, max_disparity=20.0, convergence=0.4, **changes)
    views = gpu.render_views(frame, settings)
    for index, s in ((8, 1.0), (6, 0.5), (1, -0.75)):
        at, view = settings_at(settings, s)
        np.testing.assert_array_equal(gpu.render_views(frame, at)[view], views[index])


def test_n_views_too_large_for_a_texture_fall_back_to_two(
    gpu: Renderer, monkeypatch: pytest.MonkeyPatch
) -> None:
    from renderer.evaluate import synthesize_at

    frame = Frame(*make_scene("layers", 96, 54).frame())
    settings = SynthesisSettings(views=9, max_disparity=20.0, method="mrt")
    two = gpu.render_views(frame, replace(settings, views=2, max_disparity=10.0))[1]
    # 9 views of 96x54 make a 288x162 quilt: over a limit of 200, two views are drawn.
    monkeypatch.setitem(gpu.info, "max_texture_size", 200)
    np.testing.assert_array_equal(synthesize_at(gpu, frame, settings, 0.5), two)


def test_scene_mode_scores_against_the_exact_views(
    gpu: Renderer, capsys: pytest.CaptureFixture[str]
) -> None:
    report = _eval_json(capsys, "--scene", "layers", "--size", "96x54", "--views", "3")
    assert report["mode"] == "scene" and report["source"] == {"scene": "layers", "size": [96, 54]}
    scene = make_scene("layers", 96, 54)
    settings = SynthesisSettings(views=3, max_disparity=24.0, convergence=0.5)
    views = gpu.render_views(Frame(*scene.frame()), settings)
    assert [row["s"] for row in report["views"]] == [-1.0, 0.0, 1.0]
    for index, row in enumerate(report["views"]):
        exact, visible = scene.view(row["s"], 24.0, 0.5)
        assert row["psnr_all"] == pytest.approx(psnr(views[index], exact), abs=1e-6)
        assert row["psnr_visible"] == pytest.approx(psnr(views[index], exact, visible), abs=1e-6)
        assert row["visible_fraction"] == pytest.approx(visible.mean())
    # The mean leaves out s = 0, the source itself.
    assert report["mean"]["psnr_visible"] == pytest.approx(
        np.mean([report["views"][0]["psnr_visible"], report["views"][2]["psnr_visible"]])
    )


@pytest.mark.parametrize(
    ("scene_name", "least_agreement"), [("layers", 0.96), ("smooth", 0.99), ("text", 0.92)]
)
def test_visible_mask_agrees_with_the_scenes_own(scene_name: str, least_agreement: float) -> None:
    # Measured at 384x216, D = 24, c = 0.5, side views of 9: agreement at least
    # 0.970 (layers), 0.997 (smooth), 0.938 (text); the mask is conservative,
    # marking visible at most 1 % of pixels the scene calls hidden, and almost
    # none of those disoccluded.
    scene = make_scene(scene_name, 384, 216)
    _, nearness = scene.frame()
    for s in (-1.0, -0.5, 0.25, 1.0):
        truth = scene.view_sample(s, 24.0, 0.5)
        _, visible = scene.view(s, 24.0, 0.5)
        mine = visible_mask(nearness, s, 24.0, 0.5)
        assert (mine == visible).mean() >= least_agreement, s
        assert (mine & ~visible).mean() <= 0.015, s
        assert (mine & truth.disoccluded).mean() <= 0.003, s


def test_visible_mask_at_the_source_position_and_with_holes() -> None:
    nearness = np.random.default_rng(5).random((20, 30), dtype=np.float32)
    mask = visible_mask(nearness, 0.0, 24.0, 0.5)
    assert mask[:, 1:-2].all() and not mask[:, 0].any() and not mask[:, -1].any()
    # A near right half: at s = -1, D = 8, c = 0.5 the far part moves 2 px left
    # and the near part 3 px right, opening view columns 12..17; source pixels
    # within two columns of the edge (12..16, segments 12..16) blend surfaces.
    step = np.full((20, 30), 0.25, dtype=np.float32)
    step[:, 15:] = 0.875
    step[3, 4] = np.nan  # a hole, filled from the farther side as the renderer does
    mask = visible_mask(step, -1.0, 8.0, 0.5)
    assert not mask[:, 10:20].any()
    assert mask[:, 20:].all()
    # The hole's two segments (columns 3-4 and 4-5, moved 2 px left) land on view
    # pixels 1 and 2 of its row: what they show there comes from the fill, not from
    # the depth, so they are not visible; everything else left of the edge is.
    hole_free = np.ones((20, 10), dtype=bool)
    hole_free[3, 1:3] = False
    np.testing.assert_array_equal(mask[:, :10], hole_free)


def _stereo_pair(directory: Path, disparity: float) -> tuple[Path, Path, Path, np.ndarray]:
    """A rectified pair from a scene: left = source, right = the view at s = +1 with c = 0."""
    scene = make_scene("layers", *SIZE)
    color, nearness = scene.frame()
    right, visible = scene.view(1.0, disparity, 0.0)
    left_path = io.write_image(directory / "left.png", color, 8)
    right_path = io.write_image(directory / "right.png", right, 8)
    # KITTI-style 16-bit disparity: d * 256, 0 = unknown.
    codes = np.round(nearness * disparity * 256.0).astype(np.uint16)
    disparity_path = io.write_image(directory / "disparity.png", codes, 16)
    return left_path, right_path, disparity_path, visible


def test_stereo_pair_mode_synthesises_the_right_image(
    tmp_path: Path, gpu: Renderer, capsys: pytest.CaptureFixture[str]
) -> None:
    left, right, disparity, visible = _stereo_pair(tmp_path, 16.0)
    flags = ["--disparity-scale", 1 / 256, "--depth-unknown", 0]
    report = _eval_json(
        capsys, "--left", left, "--right", right, "--disparity-map", disparity, *flags
    )
    assert report["mode"] == "stereo" and report["settings"]["convergence"] == 0.0
    (row,) = report["views"]
    assert row["s"] == 1.0

    spec = DepthSpec(kind="disparity", disparity_scale=1 / 256, unknown=0)
    loaded = load_frame(left, disparity, spec=spec)
    assert loaded.max_disparity == pytest.approx(report["settings"]["max_disparity"])
    pair = SynthesisSettings(
        views=2, max_disparity=loaded.max_disparity, convergence=loaded.convergence
    )
    to_right, to_left = gpu.render_views(loaded.frame, pair)[[1, 0]]
    real = io.read_color(right)
    assert row["psnr_all"] == pytest.approx(psnr(to_right, real), abs=1e-6)
    # x_R = x_L - d is the view at s = +1: the scene's exact right view is met
    # where it is knowable, and far better than by the other direction.
    assert psnr(to_right, real, visible) > 30.0
    assert psnr(to_right, real) > psnr(to_left, real) + 5.0


def test_human_output_and_error_images_from_a_real_process(sample: Path, tmp_path: Path) -> None:
    done = lentimux("eval", *_view_args(sample), "--error-image", tmp_path / "err.png")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert " on " in lines[0] and "raymarch" in lines[0]
    assert lines[1].split()[:3] == ["view", "s", "PSNR"]
    assert len(lines) == 2 + len(SCORED) + 1 + len(SCORED)
    assert lines[2 + len(SCORED)].startswith("mean")
    loaded = load_frame(sample / "color_0001.png", sample / "depth_0001.png")
    for number, (_, s) in enumerate(SCORED):
        path = tmp_path / f"err_{number:02d}.png"
        image = io.read_color(path)
        assert image.shape == (SIZE[1], SIZE[0], 3) and image.dtype == np.uint8
        hidden = ~visible_mask(loaded.frame.nearness, s, 24.0, 0.5)
        # Disocclusions carry the error; the blue tint marks them.
        assert image[..., 0][hidden].mean() > 4 * image[..., 0][~hidden].mean()
        assert (image[..., 2][hidden] >= 76).all()
        assert str(path) in done.stdout


def test_an_error_image_never_lands_on_an_input(sample: Path, tmp_path: Path) -> None:
    view = tmp_path / "view.png"
    shutil.copyfile(sample / "view_0001_00.png", view)
    before = view.read_bytes()
    args = ["--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png"]
    done = lentimux("eval", *args, "--view", f"{view}@-1", "--error-image", view)
    assert done.returncode == 2
    assert f"--error-image {view}: would overwrite the input" in done.stderr
    assert view.read_bytes() == before


def test_error_image_is_the_amplified_difference() -> None:
    real = np.full((4, 5, 3), 0.5, dtype=np.float32)
    synth = real.copy()
    synth[1, 2] = (0.5 + 1 / 32, 0.5, 0.0)
    visible = np.ones((4, 5), dtype=bool)
    visible[0, 0] = False
    image = error_image(synth, real, visible, gain=8.0)
    assert tuple(image[1, 2]) == (64, 0, 255)
    assert tuple(image[0, 0]) == (0, 0, 76) and tuple(image[3, 4]) == (0, 0, 0)


def test_view_spec_syntax() -> None:
    spec = parse_view_spec("shots/cam@2.png@-0.25")
    assert spec.path == Path("shots/cam@2.png") and spec.s == -0.25
    for bad in ("right.png", "right.png@", "@1.0", "right.png@one", "right.png@1.5", "a@nan"):
        with pytest.raises(InputError, match="--view"):
            parse_view_spec(bad)


def _write_small(path: Path) -> Path:
    return io.write_image(path, np.zeros((10, 12, 3), dtype=np.uint8), 8)


@pytest.mark.parametrize(
    ("make_args", "message"),
    [
        (lambda d, t: ["--color", d / "color_0001.png", "--depth", d / "depth_0001.png"], "--view"),
        (lambda d, t: ["--view", d / "view_0001_08.png@1"], "--color"),
        (
            lambda d, t: [*_frame_args(d), "--view", t / "missing.png@1"],
            "missing.png: no such file",
        ),
        (lambda d, t: [*_frame_args(d), "--view", d / "view_0001_08.png"], "expected IMAGE@S"),
        (lambda d, t: [*_frame_args(d), "--view", d / "view_0001_08.png@x"], "not a number"),
        (lambda d, t: [*_frame_args(d), "--view", d / "view_0001_08.png@1.5"], "outside [-1, 1]"),
        (
            lambda d, t: [*_frame_args(d), "--view", f"{_write_small(t / 'small.png')}@1"],
            "small.png: image is 12x10, the colour image",
        ),
        (
            lambda d, t: [*_frame_args(d), "--view", d / "view_0001_08.png@1", "--disparity", -1],
            "disparity",
        ),
        (
            lambda d, t: [
                *_frame_args(d),
                "--view",
                d / "view_0001_08.png@1",
                "--error-image",
                t / "e.jpg",
            ],
            "--error-image",
        ),
        (
            lambda d, t: ["--left", d / "color_0001.png", "--right", d / "view_0001_08.png"],
            "--disparity-map",
        ),
        (
            lambda d, t: [*_pair_args(d), "--depth-kind", "nearness"],
            "--depth-kind nearness",
        ),
        (lambda d, t: [*_pair_args(d), "--convergence", 0.5], "--convergence"),
        (lambda d, t: [*_pair_args(d), "--view", d / "view_0001_08.png@1"], "--view"),
        (lambda d, t: ["--scene", "layers", *_frame_args(d)], "--scene"),
        (lambda d, t: ["--scene", "cubes"], "scene: 'cubes'"),
        (lambda d, t: ["--scene", "layers", "--error-gain", 0], "--error-gain"),
    ],
)
def test_wrong_input_names_the_flag_or_file_and_exits_2(
    sample: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    make_args: object,
    message: str,
) -> None:
    args = [str(arg) for arg in make_args(sample, tmp_path)]  # type: ignore[operator]
    capsys.readouterr()
    assert main(["eval", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err


def _frame_args(directory: Path) -> list[object]:
    return ["--color", directory / "color_0001.png", "--depth", directory / "depth_0001.png"]


def _pair_args(directory: Path) -> list[object]:
    return [
        "--left",
        directory / "color_0001.png",
        "--right",
        directory / "view_0001_08.png",
        "--disparity-map",
        directory / "depth_0001.png",
    ]


def test_json_is_strict_when_a_score_is_undefined(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Three columns: every one is a border column, so no pixel is visible and
    # the visible scores are undefined: null, never NaN (which is not JSON).
    color = io.write_image(tmp_path / "c.png", np.full((2, 3, 3), 128, dtype=np.uint8), 8)
    depth = io.write_image(tmp_path / "d.png", np.full((2, 3), 0.5, dtype=np.float32), 16)
    capsys.readouterr()
    assert (
        main(
            ["eval", "--color", str(color), "--depth", str(depth), "--view", f"{color}@1", "--json"]
        )
        == 0
    )
    out = capsys.readouterr().out

    def refuse(constant: str) -> None:
        raise AssertionError(f"{constant} in JSON output")

    (row,) = json.loads(out, parse_constant=refuse)["views"]
    assert row["visible_fraction"] == 0.0
    assert row["psnr_visible"] is None and row["ssim_visible"] is None
    assert row["ssim_all"] == pytest.approx(1.0)


def test_scene_mode_blurs_depth_and_lends_a_background_layer(
    gpu: Renderer, capsys: pytest.CaptureFixture[str]
) -> None:
    def mean(*extra: object) -> dict:
        report = _eval_json(capsys, "--scene", "layers", "--size", "192x108", *extra)
        return report["mean"]

    sharp = mean()
    blurred = mean("--blur-depth", "1.5")
    aligned = mean("--blur-depth", "1.5", "--depth-edges", "align")
    layered = mean("--with-background")
    assert blurred["psnr_visible"] < sharp["psnr_visible"] - 2.0
    assert aligned["psnr_visible"] > blurred["psnr_visible"] + 1.0
    assert layered["psnr_all"] > sharp["psnr_all"] + 0.5
    assert layered["psnr_visible"] == pytest.approx(sharp["psnr_visible"], abs=0.05)


def test_scene_options_need_a_scene(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert (
        main(
            [
                "eval",
                "--color",
                "c.png",
                "--depth",
                "d.png",
                "--view",
                "v.png@1",
                "--blur-depth",
                "1.5",
            ]
        )
        == 2
    )
    assert "--blur-depth changes a ground-truth --scene" in capsys.readouterr().err
    frame = ["eval", "--color", "c.png", "--depth", "d.png", "--view", "v.png@1"]
    assert main([*frame, "--size", "64x36"]) == 2
    assert "--size changes a ground-truth --scene" in capsys.readouterr().err


def test_eval_options_without_effect_are_noted(sample: Path, tmp_path: Path) -> None:
    frame = ["--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png"]
    view = ["--view", f"{sample / 'view_0001_00.png'}@-1"]
    done = lentimux("eval", *frame, *view, "--views", 5, "--error-gain", 4, "--quilt", "3x3")
    assert done.returncode == 0, done.stderr
    for said in (
        "note: --views has no effect here",
        "note: --error-gain has no effect without --error-image",
        "note: --quilt has no effect in eval",
    ):
        assert said in done.stderr
    layered = lentimux("eval", "--scene", "layers", "--with-background", "--method", "mrt")
    assert "note: the background layer is not used by method mrt" in layered.stderr
    plain = lentimux("eval", *frame, *view)
    assert "note:" not in plain.stderr


def test_a_declipse_frame_is_scored_like_its_layers(
    sample: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A Declipse frame whose background layer repeats the foreground scores as 2D+Z does
    (halves at full size: --packed-halves full)."""
    color = io.read_color(sample / "color_0001.png")
    grey = np.round(io.read_depth(sample / "depth_0001.png").values / 257.0).astype(np.uint8)
    half = np.concatenate([color, np.dstack([grey] * 3)], axis=1)
    declipse = io.write_image(tmp_path / "declipse.png", np.concatenate([half, half], axis=0))
    packed = io.write_image(tmp_path / "packed.png", half)
    view = f"{sample / 'view_0001_08.png'}@1"
    full = ("--packed-halves", "full")
    from_declipse = _eval_json(capsys, "--declipse", declipse, "--view", view, *full)
    from_packed = _eval_json(capsys, "--packed", packed, "--view", view, *full)
    assert from_declipse["mode"] == "views" and from_declipse["source"]["declipse"] == str(declipse)
    assert from_declipse["views"][0]["psnr_visible"] == pytest.approx(
        from_packed["views"][0]["psnr_visible"], abs=0.5
    )


def test_a_view_in_another_encoding_is_scored_in_the_colour_images(
    sample: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from renderer.color import srgb_to_linear
    from renderer.metrics import to_float

    view = sample / "view_0001_08.png"
    linear = io.write_image(
        tmp_path / "view.exr", srgb_to_linear(to_float(io.read_color(view))).astype(np.float32), 32
    )
    frame = ["--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png"]
    as_png = _eval_json(capsys, *frame, "--view", f"{view}@1")["views"][0]
    capsys.readouterr()
    assert main(["eval", *map(str, frame), "--view", f"{linear}@1", "--json"]) == 0
    captured = capsys.readouterr()
    as_exr = json.loads(captured.out)["views"][0]
    assert "is linear; scored in sRGB codes" in captured.err
    # The same picture: the same scores, but for the float EXR's finer codes.
    assert as_exr["psnr_all"] == pytest.approx(as_png["psnr_all"], abs=0.05)
    assert as_exr["psnr_visible"] == pytest.approx(as_png["psnr_visible"], abs=0.05)
    # An encoding given holds for the views too: nothing is converted.
    capsys.readouterr()
    told = ["--view", f"{view}@1", "--color-encoding", "linear", "--json"]
    assert main(["eval", *map(str, frame), *told]) == 0
    captured = capsys.readouterr()
    assert "scored in" not in captured.err
    assert json.loads(captured.out)["views"][0]["psnr_all"] == pytest.approx(as_png["psnr_all"])
    # ... but only for files of the colour's kind: the EXR is still linear light, converted
    # as under `auto` when the encoding given is the one `auto` picks for the PNG colour.
    capsys.readouterr()
    told = ["--view", f"{linear}@1", "--color-encoding", "srgb", "--json"]
    assert main(["eval", *map(str, frame), *told]) == 0
    captured = capsys.readouterr()
    assert "is linear; scored in sRGB codes" in captured.err
    assert json.loads(captured.out)["views"][0]["psnr_all"] == pytest.approx(as_exr["psnr_all"])


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_view_holding_nan_or_inf_is_refused(
    sample: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], bad: float
) -> None:
    from renderer.color import srgb_to_linear
    from renderer.metrics import to_float

    view = srgb_to_linear(to_float(io.read_color(sample / "view_0001_08.png"))).astype(np.float32)
    view[10, 20, 1] = bad
    path = io.write_image(tmp_path / "view.exr", view, 32)
    frame = ["--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png"]
    capsys.readouterr()
    assert main(["eval", *map(str, frame), "--view", f"{path}@1"]) == 2
    assert f"{path}: holds NaN or infinite values" in capsys.readouterr().err
    with pytest.raises(InputError, match="NaN or infinite"):
        psnr(view, np.zeros_like(view))


def test_pixels_of_unknown_depth_are_not_scored_as_visible(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    left, right, disparity, _ = _stereo_pair(tmp_path, 16.0)
    codes = io.read_depth(disparity).values.astype(np.uint16)
    codes[20:80, 40:120] = 0  # a block the depth map does not know
    holed = io.write_image(tmp_path / "holed.png", codes, 16)
    flags = ["--disparity-scale", 1 / 256, "--depth-unknown", 0]
    pair = ["--left", left, "--right", right]
    whole = _eval_json(capsys, *pair, "--disparity-map", disparity, *flags)
    capsys.readouterr()
    assert (
        main(["eval", *map(str, pair), "--disparity-map", str(holed), *map(str, flags), "--json"])
        == 0
    )
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    share = 60 * 80 / (SIZE[0] * SIZE[1])
    assert report["depth_unknown_fraction"] == pytest.approx(share)
    assert whole["depth_unknown_fraction"] == 0.0
    assert f"{holed}: {100 * share:.1f} % of the pixels have no depth" in captured.err
    (row,), (whole_row,) = report["views"], whole["views"]
    # The block's view pixels leave the visible set: every view pixel of its rows
    # whose source lies in it (d in 0..16 px: x_L = x_R + d in 40..119 for x_R in 40..103) ...
    spec = DepthSpec(kind="disparity", disparity_scale=1 / 256, unknown=0)
    loaded = load_frame(left, holed, spec=spec)
    mask = visible_mask(loaded.frame.nearness, 1.0, loaded.max_disparity, 0.0)
    assert not mask[20:80, 40:104].any() and mask[20:80].any()
    assert row["visible_fraction"] == pytest.approx(mask.mean())
    assert row["visible_fraction"] < whole_row["visible_fraction"] - 0.5 * share
    # ... and what stays visible is judged on known depth: within a dB of the whole map.
    assert row["psnr_visible"] > whole_row["psnr_visible"] - 1.0
    assert row["psnr_all"] < whole_row["psnr_all"] - 3.0  # the fill itself is far off


def test_a_middlebury_pfm_disparity_map_scores_as_the_same_map_in_exr(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], write_pfm: Callable[..., Path]
) -> None:
    left, right, disparity, _ = _stereo_pair(tmp_path, 16.0)
    pixels = io.read_depth(disparity).values.astype(np.float32) / 256.0
    pixels[30:50, 60:90] = np.inf  # Middlebury's unknown
    pair = ["--left", left, "--right", right]
    exr = _eval_json(
        capsys, *pair, "--disparity-map", io.write_image(tmp_path / "d.exr", pixels, 32)
    )
    pfm = _eval_json(capsys, *pair, "--disparity-map", write_pfm(tmp_path / "disp0.pfm", pixels))
    assert pfm["views"] == exr["views"]
    assert pfm["depth_unknown_fraction"] == pytest.approx(20 * 30 / (SIZE[0] * SIZE[1]))
    # Upside down, the same map would score far worse.
    flipped = write_pfm(tmp_path / "flipped.pfm", np.ascontiguousarray(pixels[::-1]))
    upside_down = _eval_json(capsys, *pair, "--disparity-map", flipped)
    assert upside_down["views"][0]["psnr_visible"] < pfm["views"][0]["psnr_visible"] - 3.0


def test_a_disparity_map_stored_scaled_names_the_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    left, right, disparity, _ = _stereo_pair(tmp_path, 16.0)
    capsys.readouterr()
    pair = ["--left", left, "--right", right, "--disparity-map", disparity]
    assert main(["eval", *map(str, pair)]) == 2
    err = capsys.readouterr().err
    largest = int(io.read_depth(disparity).values.max())  # raw codes, 256 a pixel
    assert largest > 2048
    assert f"{disparity}: its largest disparity is {largest} pixels" in err
    assert "--disparity-scale" in err and err.count("\n") == 1


def test_error_image_directories(
    sample: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frame = ["--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png"]
    view = ["--view", f"{sample / 'view_0001_08.png'}@1"]
    dotted = tmp_path / "results.v2"  # a dot in a directory's name
    capsys.readouterr()
    assert main(["eval", *map(str, frame), *view, "--error-image", str(dotted)]) == 0
    assert (dotted / "error_00.png").is_file()
    # A directory is made only once the views are scored: a failed run leaves none.
    never = tmp_path / "never"
    wrong = ["--view", f"{tmp_path / 'missing.png'}@1"]
    assert main(["eval", *map(str, frame), *wrong, "--error-image", str(never)]) == 2
    assert not never.exists()
    # An image name of another kind is refused before anything renders.
    for other in ("e.jpg", "e.webp", "e.bmp"):
        capsys.readouterr()
        assert main(["eval", *map(str, frame), *view, "--error-image", str(tmp_path / other)]) == 2
        assert "error images are PNG" in capsys.readouterr().err
        assert not (tmp_path / other).exists()


def test_minus_zero_is_the_source_position(
    sample: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    frame = ["--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png"]
    report = _eval_json(capsys, *frame, "--view", f"{sample / 'color_0001.png'}@-0")
    (row,) = report["views"]
    assert row["s"] == 0.0 and str(row["s"]) == "0.0"


def test_scene_colours_are_scored_as_the_srgb_files_sample_writes(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # Only the prefilter reads the encoding: in linear light its average differs.
    scene = ["--scene", "text", "--size", "192x108", "--prefilter"]
    auto = _eval_json(capsys, *scene)["mean"]
    srgb = _eval_json(capsys, *scene, "--color-encoding", "srgb")["mean"]
    linear = _eval_json(capsys, *scene, "--color-encoding", "linear")["mean"]
    assert auto == srgb and auto["psnr_all"] != pytest.approx(linear["psnr_all"], abs=1e-3)


def test_views_without_visible_pixels_are_left_out_of_the_visible_mean(
    capsys: pytest.CaptureFixture[str],
) -> None:
    report = _eval_json(capsys, "--scene", "text", "--size", "8x8")
    rows = [row for row in report["views"] if row["s"] != 0.0]
    known = [row["psnr_visible"] for row in rows if row["psnr_visible"] is not None]
    assert 0 < len(known) < len(rows), "some side views see nothing, some do"
    assert report["mean"]["psnr_visible"] == pytest.approx(sum(known) / len(known))
    capsys.readouterr()
    assert main(["eval", "--scene", "text", "--size", "8x8"]) == 0
    table = capsys.readouterr().out
    assert "nan" not in table
    unseen = [line for line in table.splitlines() if line.startswith("view 8")]
    parts = unseen[0].split()  # view, 8, s, PSNR all, dB, PSNR vis, SSIM all, SSIM vis, visible
    assert (parts[5], parts[7]) == ("-", "-"), unseen
