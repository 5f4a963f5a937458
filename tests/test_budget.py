"""The depth budget (renderer/budget.py, ``lentimux budget``): its motions are those
of the views the renderer makes, and its suggestions keep the picture within one
lens a view."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from cli_process import lentimux
from hypothesis import given, settings
from hypothesis import strategies as st

from renderer import io
from renderer.atlas import split
from renderer.budget import FIT_PERCENTILES, depth_budget, step_per_nearness
from renderer.errors import InputError
from renderer.frame import Frame
from renderer.pipeline import Renderer
from renderer.profiles import parse_profile
from renderer.views import SynthesisSettings

PANEL = {"panel": {"width": 384, "height": 216}, "lens": {"pitch": 4.5}, "views": {"count": 9}}
BAR = (88, 104)  # the near bar's columns in the 192-pixel source
LINE = (36, 40)  # the far line's


def _bar_and_line() -> Frame:
    """A grey wall at nearness 0 with a dark line on it, and a white bar at nearness 1
    in front of it, 192x108."""
    color = np.full((108, 192, 3), 128, np.uint8)
    nearness = np.zeros((108, 192), np.float32)
    color[:, LINE[0] : LINE[1]] = 0
    color[:, BAR[0] : BAR[1]] = 255
    nearness[:, BAR[0] : BAR[1]] = 1.0
    return Frame(color=color, nearness=nearness)


def _centre(row_mean: np.ndarray, start: int, stop: int, bright: bool) -> float:
    """The centre of mass of a tile's row profile between two columns, weighing how
    far each column is from the wall's grey (brighter or darker)."""
    window = row_mean[start:stop] - 128.0
    weights = np.clip(window if bright else -window, 0.0, None)
    return start + float((weights * (np.arange(stop - start) + 0.5)).sum() / weights.sum())


def test_the_motions_are_those_of_the_rendered_views(gpu: Renderer) -> None:
    """Measured in the quilt raymarch renders, scaled to the panel: the bar and the
    line move between views by what the budget says, each its own way."""
    profile = parse_profile({"name": "budget", **PANEL}, "test")
    synthesis = SynthesisSettings(views=9, max_disparity=24.0, convergence=0.5)
    frame = _bar_and_line()
    budget = depth_budget(frame.nearness, synthesis, profile)
    result = gpu.render(frame, profile, synthesis, panel=False, atlas=True)
    layout = result.layout
    views = split(result.atlas, layout).astype(np.float64).mean(axis=(1, 3))  # (N, w) profiles
    to_panel = profile.panel.width / layout.tile_width
    to_tile = layout.tile_width / frame.width

    def moved(v: int, w: int, columns: tuple[int, int], bright: bool) -> float:
        start, stop = (int(c * to_tile) for c in columns)
        margin = int(np.ceil(budget.cone_front / to_panel)) + 2
        window = (max(start - margin, 0), min(stop + margin, layout.tile_width))
        return (_centre(views[w], *window, bright) - _centre(views[v], *window, bright)) * to_panel

    assert budget.front_step == pytest.approx(3.0 * 2)  # 2 D / (N - 1) |1 - c|, times 2
    # Near content moves left from view to view (later views are to the right), far right.
    assert -moved(0, 8, BAR, bright=True) == pytest.approx(budget.cone_front, abs=0.5)
    assert moved(0, 8, LINE, bright=False) == pytest.approx(budget.cone_behind, abs=0.5)
    assert -moved(4, 5, BAR, bright=True) == pytest.approx(budget.front_step, abs=0.25)
    assert moved(3, 4, LINE, bright=False) == pytest.approx(budget.behind_step, abs=0.25)
    # All of it lies at |n - c| = 1/2: 6 panel px a view, three source pixels of 2
    # (each wider than a lens of 1.5, so the frame has no finer detail to lose).
    assert budget.sharp_step == 2.0 and budget.lens == 1.5
    assert budget.beyond_share == 1.0 and budget.worst_ratio == pytest.approx(3.0)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    views=st.integers(2, 64),
    disparity=st.floats(0.5, 200.0),
    convergence=st.floats(0.0, 1.0),
    pitch=st.floats(1.5, 40.0),
    panel_width=st.integers(64, 4096),
)
def test_the_suggestions_move_the_fitted_range_one_lens_a_view(
    seed: int, views: int, disparity: float, convergence: float, pitch: float, panel_width: int
) -> None:
    rng = np.random.default_rng(seed)
    nearness = rng.beta(0.7, 0.7, size=(24, 40)).astype(np.float32)
    nearness[rng.random(nearness.shape) < 0.1] = np.nan  # holes are left out
    profile = parse_profile(
        {"name": "fit", "panel": {"width": panel_width}, "lens": {"pitch": pitch}}, "test"
    )
    synthesis = SynthesisSettings(views=views, max_disparity=disparity, convergence=convergence)
    budget = depth_budget(nearness, synthesis, profile)
    low, high = budget.fit_range
    assert budget.farthest <= low <= high <= budget.nearest
    assert budget.lens == pytest.approx(pitch / 3)
    assert budget.sharp_step == pytest.approx(max(pitch / 3, panel_width / 40))
    for d, c in (
        (budget.fitting_disparity, convergence),
        (budget.centred_disparity, budget.centred_convergence),
    ):
        assert d is not None
        refit = depth_budget(
            nearness, SynthesisSettings(views=views, max_disparity=d, convergence=c), profile
        )
        # The fitted range's far end moves exactly one lens a view; what lies beyond it
        # is at most the share the percentiles leave out.
        per_nearness = step_per_nearness(views, d, panel_width / 40, budget.view_gap)
        assert per_nearness * max(high - c, c - low) == pytest.approx(refit.sharp_step, rel=1e-6)
        known = np.isfinite(nearness).sum()
        assert refit.beyond_share <= 2 * FIT_PERCENTILES[0] / 100 + 2 / known
    # Centred on the range (to the 0.01 printed), the screen plane allows the most
    # disparity.
    half = (high - low) / 2
    assert budget.centred_disparity is not None and budget.fitting_disparity is not None
    rounding = half / (half + 0.005) * (1 - 1e-9)
    assert budget.centred_disparity >= budget.fitting_disparity * rounding
    # The largest motion is that of the nearest or the farthest content.
    assert budget.worst_ratio * budget.sharp_step == pytest.approx(
        max(budget.front_step, budget.behind_step), rel=1e-5, abs=1e-9
    )


def test_views_the_lens_never_shows_are_no_neighbours() -> None:
    """25 views on the default lens, which shows 9 of them (up to 3 rendered views
    apart): the views an eye sees move as 9 views do, and the same D fits."""
    profile = parse_profile({"name": "default"}, "test")
    nearness = np.linspace(0.0, 1.0, 64 * 36, dtype=np.float32).reshape(36, 64)
    nine, many = (
        depth_budget(nearness, SynthesisSettings(views=views), profile) for views in (9, 25)
    )
    assert nine.view_gap == 1 and many.view_gap == 3
    assert many.front_step == pytest.approx(nine.front_step * 3 * 8 / 24)
    assert many.cone_front == pytest.approx(nine.cone_front)  # the cone is the same
    assert many.fitting_disparity == pytest.approx(nine.fitting_disparity)


def test_one_view_and_a_frame_of_holes() -> None:
    profile = parse_profile({"name": "one"}, "test")
    flat = np.full((8, 8), 0.7, np.float32)
    one = depth_budget(flat, SynthesisSettings(views=1), profile)
    assert one.front_step == one.behind_step == one.beyond_share == 0.0
    assert one.fitting_disparity is None and one.centred_disparity is None
    with pytest.raises(InputError, match="no known depth"):
        depth_budget(np.full((8, 8), np.nan, np.float32), SynthesisSettings(), profile)


def test_lentimux_budget_prints_the_figures_and_its_suggestion_fits(
    sample: Path, tmp_path: Path
) -> None:
    frame = ("--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png")
    told = lentimux("budget", *frame)
    assert told.returncode == 0, told.stderr
    assert "beyond the depth of field" in told.stdout, told.stdout
    figures = json.loads(lentimux("budget", *frame, "--json").stdout)
    assert figures["beyond_share"] > 0.1 and figures["panel_per_source"] == 6.0  # 1920 / 320
    suggested = re.search(r"^--disparity ([0-9.]+) would keep", told.stdout, re.MULTILINE)
    assert suggested, told.stdout
    assert float(suggested[1]) == pytest.approx(figures["fitting_disparity"], abs=0.1)
    # The suggestion as printed, taken: the picture within the depth of field but for
    # its outliers, and no suggestion of another D.
    fitted = lentimux("budget", *frame, "--disparity", suggested[1])
    refit = json.loads(lentimux("budget", *frame, "--disparity", suggested[1], "--json").stdout)
    assert refit["beyond_share"] <= 0.02 and refit["worst_ratio"] <= 1.0, refit
    assert "any --disparity up to" in fitted.stdout, fitted.stdout
    # The centred suggestion, taken as printed, fits and is not made again.
    off_centre = lentimux("budget", *frame, "--convergence", 0.2, "--disparity", 2).stdout
    centred = re.search(r"; (--convergence [0-9.]+) (--disparity [0-9.]+) puts", off_centre)
    assert centred, off_centre
    taken = lentimux("budget", *frame, *centred[1].split(), *centred[2].split())
    assert "within the depth of field" in taken.stdout and "; --convergence" not in taken.stdout
    one = lentimux("budget", *frame, "--views", 1)
    assert one.returncode == 0 and "one view: nothing moves" in one.stdout
    wide = tmp_path / "wide.toml"
    wide.write_text("[lens]\npitch = 1000\n")  # a lens far wider than any motion
    told = lentimux("budget", *frame, "--profile", wide, "--views", 64)
    assert "any --disparity up to 2048 (the most lentimux takes)" in told.stdout, told.stdout
    many = lentimux("budget", *frame, "--views", 25)
    assert "lens shows 9 of the 25 views" in many.stderr, many.stderr
    assert "up to 3 rendered views apart" in many.stdout


def test_lentimux_budget_errors_name_what_is_wrong(sample: Path, tmp_path: Path) -> None:
    color = sample / "color_0001.png"
    missing = lentimux("budget", "--color", color, "--depth", tmp_path / "nope.png")
    assert missing.returncode == 2 and "nope.png" in missing.stderr, missing.stderr
    bad = lentimux("budget", "--color", color, "--depth", sample / "depth_0001.png",
                   "--convergence", 2)  # fmt: skip
    assert bad.returncode == 2 and "--convergence" in bad.stderr, bad.stderr
    holes = io.write_image(tmp_path / "holes.exr", np.full((180, 320), np.nan, np.float32))
    empty = lentimux("budget", "--color", color, "--depth", holes, "--depth-kind", "metric",
                     "--near", 1, "--far", 10)  # fmt: skip
    assert empty.returncode == 2 and "holes.exr: depth map has no valid" in empty.stderr
    unknown = lentimux("budget", "--color", color, "--depth", sample / "depth_0001.png",
                       "--method", "mesh")  # fmt: skip
    assert unknown.returncode == 2 and "--method" in unknown.stderr


def test_the_service_answers_a_budget_as_the_command_does(sample: Path, tmp_path: Path) -> None:
    """POST /v1/budget: the figures of `lentimux budget --json` for the same frame and
    options, its notes in X-Lentimux-Notes; a render's form is taken, its drawing
    options checked and told, nothing rendered."""
    from fastapi.testclient import TestClient

    from server.app import create_app
    from server.settings import ServerSettings

    color, depth = sample / "color_0001.png", sample / "depth_0001.png"
    command = lentimux(
        "budget", "--color", color, "--depth", depth, "--views", 25, "--convergence", 0.4,
        "--json",
    )  # fmt: skip
    assert command.returncode == 0, command.stderr
    expected = {k: v for k, v in json.loads(command.stdout).items() if k != "frame"}
    files = {"color": ("c.png", color.read_bytes()), "depth": ("d.png", depth.read_bytes())}
    with TestClient(create_app(ServerSettings(profiles_dir=tmp_path))) as client:
        answer = client.post("/v1/budget", files=files, data={"views": "25", "convergence": "0.4"})
        assert answer.status_code == 200, answer.text
        assert answer.json() == expected
        assert "lens shows 9 of the 25 views" in answer.headers["x-lentimux-notes"]
        # The OpenAPI document describes the answer as it comes: every key, of its type.
        described = client.get("/openapi.json").json()["paths"]["/v1/budget"]["post"]
        schema = described["responses"]["200"]["content"]["application/json"]["schema"]
        assert set(schema["properties"]) == set(expected) == set(schema["required"])
        kinds = {"integer": int, "number": (int, float), "string": str, "array": list}
        for key, value in expected.items():
            field = schema["properties"][key]
            allowed = [kind["type"] for kind in field.get("anyOf", [field])]
            assert any(
                (kind == "null" and value is None)
                or (kind != "null" and isinstance(value, kinds[kind]))
                for kind in allowed
            ), (key, value, field)
        form = {"method": "mesh", "grid": "40x20", "output": "atlas", "near": "1"}
        told = client.post("/v1/budget", files=files, data=form)
        assert told.status_code == 200, told.text
        assert told.json()["views"] == 9 and told.json()["beyond_share"] > 0.1
        notes = told.headers["x-lentimux-notes"].split("; ")
        assert "method has no effect on a depth budget" in notes, notes
        assert "output has no effect on a depth budget" in notes, notes
        assert any(note.startswith("near has no effect with depth kind") for note in notes)
        metrics = client.get("/metrics").text  # each a job of the render worker's
        assert 'lentimux_render_jobs_total{outcome="done"} 2.0' in metrics, metrics

        def refused(data: dict[str, str], status: int, code: str, **kwargs: object) -> str:
            sent = kwargs.get("files", files)
            answer = client.post("/v1/budget", files=sent, data=data, params=kwargs.get("params"))
            assert answer.status_code == status, answer.text
            assert answer.json()["error"] == code, answer.text
            return answer.json()["detail"]

        assert "grid" in refused({"grid": "40"}, 422, "invalid_option")
        assert "output" in refused({"output": "bogus"}, 422, "invalid_option")
        assert "lossy" in refused({"format": "jpeg"}, 400, "lossy_format")
        assert "did you mean method" in refused({"metod": "mesh"}, 422, "invalid_option")
        assert "convergence" in refused({"convergence": "2"}, 422, "invalid_option")
        assert "nope" in refused({"profile": "nope"}, 404, "profile_not_found")
        assert "depth" in refused({}, 400, "bad_input", files={"color": files["color"]})
        assert "views" in refused({}, 422, "invalid_option", params={"views": "5"})


def test_the_command_and_the_service_take_the_same_options() -> None:
    import argparse

    from server.cli import build_parser
    from server.options import BUDGET_OPTIONS, RenderOptions

    (commands,) = (
        action
        for action in build_parser()._actions
        if isinstance(action, argparse._SubParsersAction)
    )
    flags = {action.dest for action in commands.choices["budget"]._actions}
    assert flags & set(RenderOptions.model_fields) == set(BUDGET_OPTIONS)


def test_a_budget_needs_the_token_when_renders_do(sample: Path, tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    from server.app import create_app
    from server.settings import ServerSettings

    files = {
        "color": ("c.png", (sample / "color_0001.png").read_bytes()),
        "depth": ("d.png", (sample / "depth_0001.png").read_bytes()),
    }
    guarded = ServerSettings(profiles_dir=tmp_path, token="s3cret", token_for_render=True)
    with TestClient(create_app(guarded)) as client:
        assert client.post("/v1/budget", files=files).status_code == 401
        allowed = client.post("/v1/budget", files=files, headers={"Authorization": "Bearer s3cret"})
        assert allowed.status_code == 200 and allowed.json()["views"] == 9, allowed.text
    with TestClient(create_app(ServerSettings(profiles_dir=tmp_path, token="s3cret"))) as client:
        assert client.post("/v1/budget", files=files).status_code == 200  # writes only


def test_a_budget_keeps_to_the_request_time_limit(sample: Path, tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    from server.app import create_app
    from server.settings import ServerSettings

    files = {
        "color": ("c.png", (sample / "color_0001.png").read_bytes()),
        "depth": ("d.png", (sample / "depth_0001.png").read_bytes()),
    }
    hasty = ServerSettings(profiles_dir=tmp_path, request_timeout_s=0.001)
    with TestClient(create_app(hasty)) as client:
        answer = client.post("/v1/budget", files=files)
        assert answer.status_code == 503 and answer.json()["error"] == "timeout", answer.text
        assert answer.headers["retry-after"] == "1"
