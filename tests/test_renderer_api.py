"""The Python API under misuse: typed errors, and a Renderer that stays usable after one."""

from __future__ import annotations

import dataclasses
import re
import threading

import moderngl
import numpy as np
import pytest

from renderer import AtlasLayout, Frame, GPUError, InputError, Renderer, SynthesisSettings
from renderer.atlas import panel_layout
from renderer.errors import RenderInterrupted
from renderer.pipeline import KEPT_GRIDS, TRIANGLES_PER_DRAW
from renderer.profiles import load_profile
from renderer.scenes import make_scene

SETTINGS = SynthesisSettings(views=4, max_disparity=8.0, convergence=0.5)


@pytest.fixture(scope="module")
def small_profile():  # noqa: ANN201 - Profile
    profile = load_profile("default")
    return profile.model_copy(
        update={
            "panel": profile.panel.model_copy(update={"width": 64, "height": 36}),
            "views": profile.views.model_copy(update={"count": 4}),
        }
    )


@pytest.fixture(scope="module")
def frame() -> Frame:
    return Frame(*make_scene("layers", 64, 36).frame())


def test_a_refused_frame_leaves_the_renderer_as_it_was(
    gpu: Renderer, frame: Frame, small_profile
) -> None:
    before = gpu.render(frame, small_profile, SETTINGS).panel
    limit = gpu.info["max_texture_size"]
    too_wide = Frame(np.zeros((1, limit + 1, 3), np.float32), np.zeros((1, limit + 1), np.float32))
    with pytest.raises(InputError, match="exceeds the GL texture limit"):
        gpu.render(too_wide, small_profile, SETTINGS)
    after = gpu.render(frame, small_profile, SETTINGS).panel
    np.testing.assert_array_equal(after, before)


def test_a_driver_failure_in_a_stage_is_typed_and_does_not_linger(gpu: Renderer) -> None:
    texture = gpu.ctx.texture((1, 1), 4)
    try:
        with pytest.raises(GPUError, match="synthesis: refused"), gpu._stage(None, "synthesis"):
            texture.use(location=100000)  # GL_INVALID_ENUM, left for whoever asks next
            raise moderngl.Error("refused")
    finally:
        texture.release()
    assert gpu.ctx.error == "GL_NO_ERROR"


@pytest.mark.parametrize(
    ("nearness", "message"),
    [
        (np.full((36, 64), np.nan, np.float32), "no valid pixels"),
        (np.full((36, 64), -np.inf, np.float32), "no valid pixels"),
        (np.linspace(5, 10, 36 * 64, dtype=np.float32).reshape(36, 64), "lies in 0..1"),
    ],
)
def test_nearness_that_is_no_nearness_is_refused(
    gpu: Renderer, small_profile, nearness: np.ndarray, message: str
) -> None:
    color = np.zeros((36, 64, 3), np.float32)
    with pytest.raises(InputError, match=message):
        gpu.render(Frame(color, nearness), small_profile, SETTINGS)


def test_colour_that_is_not_finite_is_refused() -> None:
    color = np.zeros((4, 4, 3), np.float32)
    color[1, 1, 0] = np.nan
    with pytest.raises(InputError, match="colour: holds NaN"):
        Frame(color, np.zeros((4, 4), np.float32))
    with pytest.raises(InputError, match="colour: expected a numpy array, got list"):
        Frame([[0.0]], np.zeros((1, 1), np.float32))  # type: ignore[arg-type]


@pytest.mark.parametrize("size", [(1, 1), (2, 1), (1, 5)])
@pytest.mark.parametrize("method", ["mesh", "mrt"])
def test_a_frame_too_small_for_a_grid_is_told(
    gpu: Renderer, small_profile, size: tuple[int, int], method: str
) -> None:
    width, height = size
    frame = Frame(np.zeros((height, width, 3), np.float32), np.zeros((height, width), np.float32))
    settings = SynthesisSettings(views=4, method=method)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="make no cell"):
        gpu.render(frame, small_profile, settings)


def test_weave_and_read_check_what_they_are_given(
    gpu: Renderer, frame: Frame, small_profile
) -> None:
    gpu.render(frame, small_profile, SETTINGS)
    wrong = AtlasLayout(4, 1, 7, 36, 4, 1.0)
    with pytest.raises(InputError, match="the layout is 28x36 pixels, the atlas 64x36"):
        gpu.weave(small_profile, wrong)
    with pytest.raises(InputError, match="'bogus' is not atlas or panel"):
        gpu.read("bogus")
    with Renderer() as fresh:
        with pytest.raises(GPUError, match="no atlas yet"):
            fresh.weave(small_profile, panel_layout(small_profile, 4, 16 / 9))
        with pytest.raises(GPUError, match="no panel rendered yet"):
            fresh.read("panel")


@pytest.mark.parametrize(
    "args", [(-3, -3, 10, 10, 9, 1.0), (0, 0, 10, 10, 0, 1.0), (2, 2, 10, 10, 0, 1.0)]
)
def test_layouts_without_tiles_or_views_are_refused(args: tuple) -> None:
    with pytest.raises(InputError, match="at least 1"):
        AtlasLayout(*args)


@pytest.mark.parametrize(
    ("atlas", "message"),
    [
        (np.zeros((36, 64), np.uint8), r"expected an \(H, W, 3\) image"),
        (np.zeros((36, 64, 4), np.uint8), r"expected an \(H, W, 3\) image"),
        (np.zeros((36, 64, 3), np.int32), "dtype int32"),
    ],
)
def test_load_atlas_checks_the_image(
    gpu: Renderer, small_profile, atlas: np.ndarray, message: str
) -> None:
    with pytest.raises(InputError, match=message):
        gpu.load_atlas(atlas, panel_layout(small_profile, 4, 16 / 9))


def test_mesh_grids_of_many_sizes_are_not_all_kept(gpu: Renderer, small_profile) -> None:
    settings = SynthesisSettings(views=4, method="mesh")
    for width in range(16, 16 + 2 * (KEPT_GRIDS + 2), 2):
        frame = Frame(*make_scene("layers", width, 9).frame())
        gpu.render(frame, small_profile, settings)
    assert len(gpu._grid_indices) <= KEPT_GRIDS
    assert {key[:2] for key in gpu._grids} <= set(gpu._grid_indices)


def test_a_renderer_dropped_open_warns() -> None:
    renderer = Renderer()
    try:
        with pytest.warns(ResourceWarning, match="Renderer was not closed"):
            renderer.__del__()
    finally:
        renderer.close()
    renderer.__del__()  # closed: silent


def test_a_bit_depth_of_zero_is_refused(gpu: Renderer, frame: Frame, small_profile) -> None:
    with pytest.raises(InputError, match="bit depth: 0"):
        gpu.render(frame, small_profile, SETTINGS, bit_depth=0)


@pytest.mark.parametrize(
    ("fields", "expect"),
    [
        ({"views": "9"}, "views: '9' is not a whole number"),
        ({"views": 9.5}, "views: 9.5 is not a whole number"),
        ({"views": True}, "views: True is not a whole number"),
        ({"max_disparity": None}, "max_disparity: None is not a number"),
        ({"max_disparity": "24"}, "max_disparity: '24' is not a number"),
        ({"grid": 5}, "grid: 5 is not a pair of whole numbers"),
        ({"grid": (5,)}, r"grid: \(5,\) is not a pair of whole numbers"),
        ({"prefilter": "yes"}, "prefilter: 'yes' is not true or false"),
    ],
)
def test_settings_of_the_wrong_type_name_the_field(fields: dict, expect: str) -> None:
    with pytest.raises(InputError, match=f"^{expect}"):
        SynthesisSettings(**fields)


def test_arguments_of_the_wrong_kind_say_what_to_pass(
    gpu: Renderer, frame: Frame, small_profile
) -> None:
    from renderer.loading import LoadedFrame, load_frame

    wrong = [
        ((frame.color, small_profile, SETTINGS), "frame: expected a Frame"),
        ((LoadedFrame(frame), small_profile, SETTINGS), "pass its .frame"),
        ((frame, "default", SETTINGS), r"profile: expected a Profile \(load_profile"),
        ((frame, small_profile, {"views": 4}), "settings: expected a SynthesisSettings, got dict"),
    ]
    for args, expect in wrong:
        with pytest.raises(InputError, match=expect):
            gpu.render(*args)
    with pytest.raises(InputError, match="settings: expected a SynthesisSettings, got Profile"):
        gpu.render_views(frame, small_profile)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="bit depth: '8' is not"):
        gpu.render(frame, small_profile, SETTINGS, bit_depth="8")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="background colour: expected a numpy array, got list"):
        Frame(frame.color, frame.nearness, [1], [2])  # type: ignore[arg-type]
    with pytest.raises(InputError, match="color: expected a file path, got ndarray"):
        load_frame(color=frame.color, depth="depth.png")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="profile: expected a name or a .toml path"):
        load_profile(None)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="device: '0' is not an EGL device index"):
        Renderer(device="0")  # type: ignore[arg-type]


def test_a_refused_synthesis_leaves_no_views_to_weave(
    gpu: Renderer, frame: Frame, small_profile
) -> None:
    layout = panel_layout(small_profile, 4, frame.width / frame.height)
    before = gpu.render(frame, small_profile, SETTINGS, layout=layout).panel
    too_fine = SynthesisSettings(views=4, method="mesh", grid=(1000, 1000))
    with pytest.raises(InputError, match="grid: 1000x1000 nodes"):
        gpu.synthesize(too_fine, layout)
    with pytest.raises(GPUError, match="no atlas yet"):
        gpu.weave(small_profile, layout)
    with pytest.raises(GPUError, match="no atlas rendered yet"):
        gpu.read("atlas")
    # ... and the next frame renders as ever.
    after = gpu.render(frame, small_profile, SETTINGS, layout=layout).panel
    assert before is not None and after is not None
    np.testing.assert_array_equal(after, before)


def test_programs_are_kept_within_their_bound_and_render_as_before(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A renderer that meets many defines keeps KEPT_PROGRAMS programs (least recently
    used dropped, with their vertex arrays); what it renders is what a fresh one does."""
    from renderer import pipeline

    monkeypatch.setattr(pipeline, "KEPT_PROGRAMS", 3)
    color, nearness = make_scene("layers", 96, 54).frame()
    frame = Frame(color, nearness)
    profile = load_profile("default").with_panel_size(96, 54)
    variants = [
        SynthesisSettings(views=4, method=method, holes=holes, prefilter=prefilter)
        for method in ("raymarch", "mesh", "sweep", "direct", "mrt")
        for holes in ("background", "stretch")
        for prefilter in (False, True)
        if not (prefilter and method not in ("raymarch", "direct"))
    ]
    with Renderer() as reference:
        expected = [reference.render(frame, profile, s).panel for s in variants]
    with Renderer() as renderer:
        for _ in range(2):  # the second round finds none of its programs kept
            for settings, panel in zip(variants, expected, strict=True):
                got = renderer.render(frame, profile, settings).panel
                np.testing.assert_array_equal(got, panel, err_msg=str(settings))
                assert len(renderer._programs) <= 3 and len(renderer._computes) <= 3
        live = {program.glo for program in renderer._programs.values()}
        assert set(renderer._arrays) <= live
        assert {key[2] for key in renderer._grids} <= live


def test_a_refused_upload_leaves_the_frame_before_it() -> None:
    # All-NaN background depth is refused after the frame's own depth was read: the
    # renderer keeps the previous frame whole, its nearness range too.
    color, nearness = make_scene("layers", 160, 90).frame()
    frame = Frame(color, nearness)
    other = (nearness * 0.2).astype(np.float32)  # another nearness range
    refused = Frame(color, other, color, np.full_like(other, np.nan))
    settings = SynthesisSettings(views=5, max_disparity=40.0)
    layout = panel_layout(load_profile("default").with_panel_size(160, 90), 5, 160 / 90)
    with Renderer() as renderer:
        renderer.upload(frame)
        renderer.synthesize(settings, layout, 8, as_quilt=True)
        before = renderer.read("atlas").copy()
        with pytest.raises(InputError, match="background depth"):
            renderer.upload(refused)
        renderer.synthesize(settings, layout, 8, as_quilt=True)
        np.testing.assert_array_equal(renderer.read("atlas"), before)
        # Refused by the texture limit, once its depth was read: the same.
        wide = renderer.info["max_texture_size"] + 1
        too_wide = Frame(np.zeros((1, wide, 3), np.float32), np.full((1, wide), 0.05, np.float32))
        with pytest.raises(InputError, match="exceeds the GL texture limit"):
            renderer.upload(too_wide)
        renderer.synthesize(settings, layout, 8, as_quilt=True)
        np.testing.assert_array_equal(renderer.read("atlas"), before)


def test_a_renderer_refuses_other_threads_and_goes_on_in_its_own(
    gpu: Renderer, frame: Frame, small_profile
) -> None:
    """On another thread its context is not current: every draw would go nowhere, a
    black panel without an error, were it not refused."""
    import threading

    before = gpu.render(frame, small_profile, SETTINGS).panel
    raised: list[BaseException] = []

    def elsewhere() -> None:
        try:
            gpu.render(frame, small_profile, SETTINGS)
        except BaseException as exc:  # noqa: BLE001 - handed to the test's thread
            raised.append(exc)

    thread = threading.Thread(target=elsewhere)
    thread.start()
    thread.join()
    assert len(raised) == 1 and isinstance(raised[0], GPUError), raised
    assert "a thread other than the one that created it" in str(raised[0])
    np.testing.assert_array_equal(gpu.render(frame, small_profile, SETTINGS).panel, before)


def test_the_stages_never_hand_out_an_earlier_frames_views_or_panel(
    gpu: Renderer, frame: Frame, small_profile
) -> None:
    layout = panel_layout(small_profile, 4, frame.width / frame.height)
    gpu.render(frame, small_profile, SETTINGS, atlas=True, layout=layout)
    other = Frame(np.zeros_like(frame.color), frame.nearness)
    gpu.upload(other)  # a new frame: the last one's views and panel are gone
    with pytest.raises(GPUError, match="no atlas yet"):
        gpu.weave(small_profile, layout)
    for name in ("atlas", "panel"):
        with pytest.raises(GPUError, match=f"no {name} rendered yet"):
            gpu.read(name)
    direct = SynthesisSettings(views=4, method="direct", max_disparity=8.0)
    gpu.render(frame, small_profile, SETTINGS, atlas=True, layout=layout)
    result = gpu.render(other, small_profile, direct)  # makes a panel and no views
    with pytest.raises(GPUError, match="no atlas rendered yet"):
        gpu.read("atlas")
    assert result.panel is not None and result.panel.max() == 0.0  # the black frame's panel
    result.panel[0, 0] = 1.0  # the caller's own array: writable
    gpu.load_atlas(np.zeros((layout.height, layout.width, 3), np.float32), layout)
    with pytest.raises(GPUError, match="no panel rendered yet"):
        gpu.read("panel")


def test_python_arguments_of_the_wrong_kind_are_named(
    gpu: Renderer, frame: Frame, small_profile, tmp_path
) -> None:
    from renderer import io
    from renderer.loading import load_frame
    from renderer.profiles import Profile, ProfileError

    with pytest.raises(InputError, match=r"layout: expected an AtlasLayout .* got tuple"):
        gpu.render(frame, small_profile, SETTINGS, layout=(3, 3))  # type: ignore[arg-type]
    with pytest.raises(InputError, match="spec: expected a DepthSpec"):
        load_frame("c.png", "d.png", spec="metric")  # type: ignore[arg-type]
    layout = panel_layout(small_profile, 4, frame.width / frame.height)
    quilt = np.full((layout.height, layout.width, 3), np.nan, np.float32)
    with pytest.raises(InputError, match="atlas: holds NaN"):
        gpu.load_atlas(quilt, layout)
    with pytest.raises(ProfileError, match=r"panel\.width: Input should be greater"):
        Profile(name="mine", panel={"width": 0})
    with pytest.raises(ProfileError, match=r"profile default: views\.count"):
        small_profile.with_views(0)
    with pytest.raises(ProfileError, match=r"panel\.height: Input should be greater"):
        small_profile.with_panel_size(64, 0)
    color = np.full((36, 64, 3), 0.5, np.float32)
    color[3, 4, 1] = np.nan
    io.write_image(tmp_path / "c.exr", color, 32)
    io.write_image(tmp_path / "d.png", frame.nearness, 16)
    with pytest.raises(InputError, match=rf"{tmp_path}/c\.exr: colour holds NaN"):
        load_frame(tmp_path / "c.exr", tmp_path / "d.png")


def test_render_views_fits_its_quilt_to_the_texture_limit(frame: Frame) -> None:
    """9 views of 64x36 are a 3x3 quilt, 192 wide: under a limit of 190, 2 columns of 5
    rows, the same views; under 150 no quilt of them fits, and that is said."""
    settings = SynthesisSettings(views=9, max_disparity=8.0)
    with Renderer() as renderer:
        expected = renderer.render_views(frame, settings)
        renderer.info["max_texture_size"] = 190
        np.testing.assert_array_equal(renderer.render_views(frame, settings), expected)
        renderer.info["max_texture_size"] = 150
        with pytest.raises(InputError, match="views: 9 views of 64x36 do not fit one texture"):
            renderer.render_views(frame, settings)


def test_each_stage_names_an_argument_of_the_wrong_kind(
    gpu: Renderer, frame: Frame, small_profile
) -> None:
    layout = panel_layout(small_profile, 4, frame.width / frame.height)
    quilt = np.zeros((layout.height, layout.width, 3), np.uint8)
    calls = [
        (lambda: gpu.upload(frame.color), "frame: expected a Frame"),
        (lambda: gpu.synthesize({"views": 4}, layout), "settings: expected a SynthesisSettings"),
        (lambda: gpu.synthesize(SETTINGS, (2, 2)), "layout: expected an AtlasLayout"),
        (lambda: gpu.synthesize_panel("default", SETTINGS), "profile: expected a Profile"),
        (lambda: gpu.load_atlas(quilt, None), "layout: expected an AtlasLayout"),
        (lambda: gpu.weave(small_profile, "3x3"), "layout: expected an AtlasLayout"),
    ]
    for call, message in calls:
        with pytest.raises(InputError, match=re.escape(message)):
            call()


class _SetAfter(threading.Event):
    """An event that reads as set from its ``checks + 1``-th look on: a render's
    interruption at a point of the test's choosing, with no thread racing it."""

    def __init__(self, checks: int) -> None:
        super().__init__()
        self.looks = 0
        self.checks = checks

    def is_set(self) -> bool:
        self.looks += 1
        return self.looks > self.checks


@pytest.mark.parametrize(
    "method",
    [
        {"method": "mesh", "mesh_draw": "passes"},
        {"method": "mesh", "mesh_draw": "instanced"},
        {"method": "mrt", "views_per_pass": 1},
    ],
    ids=["mesh-passes", "mesh-instanced", "mrt"],
)
def test_an_interrupted_render_stops_at_a_pass_and_the_renderer_goes_on(
    gpu: Renderer, frame: Frame, small_profile, method: dict[str, object]
) -> None:
    """A seed-style render looks at its event before every stage and pass: set, it ends
    there, leaves no views behind, and the next render is as if none had stopped."""
    settings = dataclasses.replace(SETTINGS, **method)
    never = _SetAfter(checks=10**9)
    try:
        gpu.triangles_per_draw = 2 * 63 * 35  # instanced: one view a draw, as passes
        with gpu.interruptible(never):
            before = gpu.render(frame, small_profile, settings, atlas=True)
        # The stages (prepare, upload, synthesis, weave, two readbacks), and a look a pass.
        passes = never.looks - 6
        assert passes == settings.views, never.looks
        # Stopped before its second pass: after prepare, upload, synthesis and one pass.
        stop = _SetAfter(checks=4)
        with gpu.interruptible(stop), pytest.raises(RenderInterrupted, match="stopped"):
            gpu.render(frame, small_profile, settings, atlas=True)
        assert stop.looks == 5, "it stopped at the first look that saw the event set"
        with pytest.raises(GPUError, match="no atlas rendered"):
            gpu.read("atlas")  # the views it stopped making are not handed out
        after = gpu.render(frame, small_profile, settings, atlas=True)  # not interruptible
    finally:
        gpu.triangles_per_draw = TRIANGLES_PER_DRAW
    np.testing.assert_array_equal(after.atlas, before.atlas)
    np.testing.assert_array_equal(after.panel, before.panel)
