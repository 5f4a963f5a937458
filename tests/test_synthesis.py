"""View synthesis on the GPU against the ground-truth scenes (renderer.scenes).

Thresholds sit just under what each method measured here (384x216, 9 views,
D = 24 px, c = 0.5, llvmpipe): PSNR over the pixels a source can know
(``Scene.view``'s visibility rule) and over every pixel, per view and averaged
over the views.
"""

from __future__ import annotations

import numpy as np
import pytest

from renderer import pipeline
from renderer.atlas import split, tile_layout
from renderer.depth import DepthImage, DepthSpec
from renderer.errors import GPUError, InputError
from renderer.frame import Frame
from renderer.loading import frame_from_arrays
from renderer.metrics import psnr
from renderer.pipeline import Renderer
from renderer.profiles import load_profile
from renderer.scenes import camera_positions, make_scene
from renderer.views import SynthesisSettings

WIDTH, HEIGHT, VIEWS, DISPARITY, CONVERGENCE = 384, 216, 9, 24.0, 0.5

# (scene, method) -> (lowest side view, mean over the side views), measured minus a margin.
# "text" is the stress case: 1-px strokes lose contrast in any resampling.
FLOORS = {
    ("layers", "raymarch"): (35.5, 37.2),
    ("layers", "mesh"): (35.5, 37.2),
    ("smooth", "raymarch"): (64.0, 64.5),
    ("smooth", "mesh"): (64.1, 64.4),
    ("text", "raymarch"): (18.2, 23.8),  # measured 18.8 / 24.3
    ("text", "mesh"): (18.3, 23.9),  # measured 18.8 / 24.4
    ("layers", "sweep"): (35.5, 37.2),
    ("smooth", "sweep"): (64.1, 64.4),
    ("text", "sweep"): (18.2, 23.8),
}


# The same over every pixel (disocclusions and content entering through the border
# included, which no method can know, so the hole fill decides most of the gap).
ALL_PIXEL_FLOORS = {
    ("layers", "raymarch"): (24.6, 28.3),
    ("layers", "mesh"): (24.6, 27.7),
    ("layers", "sweep"): (24.6, 27.9),
    ("smooth", "raymarch"): (40.0, 54.6),
    ("smooth", "mesh"): (39.8, 54.5),
    ("smooth", "sweep"): (40.0, 54.7),
    ("text", "raymarch"): (18.7, 22.9),
    ("text", "mesh"): (17.9, 21.2),
    ("text", "sweep"): (18.3, 21.6),
}


def _frame(scene_name: str) -> tuple[Frame, object]:
    scene = make_scene(scene_name, WIDTH, HEIGHT)
    color, nearness = scene.frame()
    return Frame(color, nearness), scene


def _views(gpu: Renderer, frame: Frame, method: str, **options: object) -> np.ndarray:
    settings = SynthesisSettings(
        views=VIEWS, method=method, max_disparity=DISPARITY, convergence=CONVERGENCE, **options
    )
    return gpu.render_views(frame, settings)


@pytest.mark.parametrize(("scene_name", "method"), sorted(FLOORS))
def test_views_match_ground_truth(gpu: Renderer, scene_name: str, method: str) -> None:
    frame, scene = _frame(scene_name)
    views = _views(gpu, frame, method)
    scores, every_pixel = [], []
    for view, s in enumerate(camera_positions(VIEWS)):
        exact, visible = scene.view(float(s), DISPARITY, CONVERGENCE)
        assert visible.mean() > 0.75
        if s == 0.0:  # the source view itself: exact up to quantisation, inside the border
            assert psnr(views[view][2:-2, 2:-2], exact[2:-2, 2:-2]) > 60.0
            continue
        scores.append(psnr(views[view], exact, visible))
        every_pixel.append(psnr(views[view], exact))
    lowest, mean = FLOORS[(scene_name, method)]
    assert min(scores) >= lowest, [round(x, 2) for x in scores]
    assert np.mean(scores) >= mean, [round(x, 2) for x in scores]
    lowest, mean = ALL_PIXEL_FLOORS[(scene_name, method)]
    assert min(every_pixel) >= lowest, [round(x, 2) for x in every_pixel]
    assert np.mean(every_pixel) >= mean, [round(x, 2) for x in every_pixel]


def test_raymarch_and_mesh_agree_without_disocclusions(gpu: Renderer) -> None:
    frame, _ = _frame("smooth")
    raymarch, mesh = _views(gpu, frame, "raymarch"), _views(gpu, frame, "mesh")
    # Every pixel, the border columns too: both stretch the border pixel (measured 74.3).
    agreement = [psnr(raymarch[v], mesh[v]) for v in range(VIEWS)]
    assert min(agreement) >= 73.0, agreement


def test_a_coarser_mesh_grid_costs_quality(gpu: Renderer) -> None:
    frame, scene = _frame("layers")
    exact, visible = scene.view(1.0, DISPARITY, CONVERGENCE)
    full = _views(gpu, frame, "mesh")[-1]
    coarse = _views(gpu, frame, "mesh", grid=(WIDTH // 4, HEIGHT // 4))[-1]
    assert psnr(full, exact, visible) > psnr(coarse, exact, visible) + 3.0


def _square_frame(near: float = 1.0, far: float = 0.0) -> Frame:
    color = np.zeros((64, 96, 3), np.float32)
    nearness = np.full((64, 96), far, np.float32)
    color[24:40, 40:56] = (1.0, 0.0, 0.0)
    nearness[24:40, 40:56] = near
    return Frame(color, nearness)


def _red_columns(image: np.ndarray) -> np.ndarray:
    red = (image[..., 0] > 0.5) & (image[..., 1] < 0.5)
    return np.nonzero(red)[1]


def _leading_edge(image: np.ndarray, s: float) -> float:
    """Where the red square's edge that moves over the background is (pixel boundary).

    The trailing edge is followed by the stretched fill of the disocclusion
    and says nothing about the shift; the leading edge is exact.
    """
    columns = _red_columns(image)
    return float(columns.max() + 1) if s < 0 else float(columns.min())


def _expected_edge(s: float, shift_per_s: float) -> float:
    return (56.0 if s < 0 else 40.0) - shift_per_s * s


@pytest.mark.parametrize("method", ["raymarch", "mesh", "sweep"])
def test_left_views_see_near_things_shifted_right(gpu: Renderer, method: str) -> None:
    settings = SynthesisSettings(views=5, method=method, max_disparity=20.0, convergence=0.5)
    views = gpu.render_views(_square_frame(), settings)
    # x_v = x - s D (n - c): n = 1, c = 0.5, D = 20 -> shift of -10 s pixels. The
    # edge pixel itself may go either way (bilinear depth at a 0-to-1 step).
    for view, s in zip(views, camera_positions(5), strict=True):
        assert _leading_edge(view, s) == pytest.approx(_expected_edge(s, 10.0), abs=1.0)


def test_quilt_tiles_hold_views_in_seed_order(gpu: Renderer) -> None:
    profile = load_profile("default").model_copy()
    settings = SynthesisSettings(views=9, max_disparity=20.0, convergence=0.5)
    result = gpu.render(_square_frame(), profile, settings, panel=False, atlas=True, bit_depth=8)
    tiles = split(result.atlas.astype(np.float32) / 255.0, result.layout)
    scale = result.layout.tile_width / 96  # tile pixels per source pixel
    for tile, s in zip(tiles, camera_positions(9), strict=True):
        # View v at tile v shows the shift of camera s_v (view 0, the leftmost, bottom-left).
        assert _leading_edge(tile, s) == pytest.approx(
            _expected_edge(s, 10.0) * scale, abs=1.5 * scale
        )
    bottom_left = result.atlas[-result.layout.tile_height :, : result.layout.tile_width]
    assert np.array_equal(bottom_left, (tiles[0] * 255).round().astype(np.uint8))


def test_disparity_maps_are_reproduced_at_s_plus_one(gpu: Renderer) -> None:
    disparity = np.zeros((64, 96), np.float32)
    disparity[24:40, 40:56] = 6.0  # the square moves 6 px left in the right view
    color = _square_frame().color
    loaded = frame_from_arrays(
        color, DepthImage(disparity, None, "d.exr"), DepthSpec(kind="disparity")
    )
    assert loaded.max_disparity == 6.0 and loaded.convergence == 0.0
    settings = SynthesisSettings(
        views=3, max_disparity=loaded.max_disparity, convergence=loaded.convergence
    )
    views = gpu.render_views(loaded.frame, settings)
    assert _leading_edge(views[2], 1.0) == pytest.approx(40.0 - 6.0, abs=0.3)
    assert _leading_edge(views[1], 0.0) == pytest.approx(40.0, abs=0.3)


def test_signed_disparity_is_remapped_exactly(gpu: Renderer) -> None:
    disparity = np.full((64, 96), -2.0, np.float32)
    disparity[24:40, 40:56] = 6.0
    loaded = frame_from_arrays(
        _square_frame().color, DepthImage(disparity, None, "d.exr"), DepthSpec(kind="disparity")
    )
    assert (loaded.max_disparity, loaded.convergence) == (12.0, 0.5)
    assert loaded.frame.nearness.min() >= 0.0 and loaded.frame.nearness.max() <= 1.0
    views = gpu.render_views(
        loaded.frame, SynthesisSettings(views=3, max_disparity=12.0, convergence=0.5)
    )
    assert _leading_edge(views[2], 1.0) == pytest.approx(40.0 - 6.0, abs=0.3)


def test_holes_render_as_background(gpu: Renderer) -> None:
    frame = _square_frame(near=1.0, far=0.2)
    nearness = frame.nearness.copy()
    nearness[24:40, 56:62] = np.nan  # unknown depth right of the near square
    views = gpu.render_views(
        Frame(frame.color, nearness), SynthesisSettings(views=3, max_disparity=20.0)
    )
    assert np.isfinite(views).all()
    # Filled from the background side, the hole does not drag the square along.
    assert _leading_edge(views[0], -1.0) == pytest.approx(56.0 + 10.0, abs=1.0)


def test_output_bit_depths(gpu: Renderer) -> None:
    frame, _ = _frame("smooth")
    profile = load_profile("default")
    settings = SynthesisSettings(views=9)
    eight = gpu.render(frame, profile, settings, bit_depth=8, atlas=True)
    sixteen = gpu.render(frame, profile, settings, bit_depth=16, atlas=True)
    assert eight.panel.dtype == np.uint8 and sixteen.panel.dtype == np.uint16
    difference = np.abs(sixteen.panel / 65535.0 - eight.panel / 255.0)
    assert difference.mean() < 0.5 / 255 and np.quantile(difference, 0.999) < 2.5 / 255
    assert eight.panel.shape == (1080, 1920, 3) and eight.atlas.shape == (1080, 1920, 3)


def test_textures_are_reused_between_frames(gpu: Renderer) -> None:
    frame, _ = _frame("smooth")
    profile, settings = load_profile("default"), SynthesisSettings(views=9)
    gpu.render(frame, profile, settings)
    before = {name: texture.glo for name, texture in gpu._textures.items()}
    gpu.render(frame, profile, settings)
    assert {name: texture.glo for name, texture in gpu._textures.items()} == before


def test_layout_and_settings_must_agree(gpu: Renderer) -> None:
    frame, _ = _frame("smooth")
    gpu.upload(frame)
    result_layout = gpu.render(frame, load_profile(), SynthesisSettings(views=9)).layout
    with pytest.raises(InputError, match="layout holds 9 views"):
        gpu.synthesize(SynthesisSettings(views=4), result_layout)


def test_close_is_idempotent_and_final() -> None:
    renderer = Renderer()
    frame, _ = _frame("smooth")
    renderer.render(frame, load_profile(), SynthesisSettings(views=4, method="mesh", grid=(32, 18)))
    renderer.close()
    renderer.close()
    assert not renderer._textures and not renderer._programs and not renderer._framebuffers
    assert not renderer._texel_samplers


@pytest.mark.parametrize("method", ["raymarch", "direct"])
def test_texel_samplers_are_unbound_after_the_draw(gpu: Renderer, method: str) -> None:
    # synthesis.glsl reads whole texels through NEAREST samplers on units 6
    # and 7; left bound, they would override the filter of whatever texture a
    # later draw puts there. After a render, a LINEAR texture on those units
    # must read as LINEAR: halfway between a black and a white texel, grey.
    import moderngl

    frame, _ = _frame("layers")
    gpu.render(frame, load_profile(), SynthesisSettings(views=VIEWS, method=method))
    ctx = gpu.ctx
    texture = ctx.texture((2, 1), 1, np.array([0, 255], np.uint8).tobytes())
    texture.filter = (moderngl.LINEAR, moderngl.LINEAR)
    program = ctx.program(
        vertex_shader="#version 330\nvoid main() { gl_Position = vec4(vec2[](vec2(-1, -1),"
        " vec2(3, -1), vec2(-1, 3))[gl_VertexID], 0, 1); }",
        fragment_shader="#version 330\nuniform sampler2D t; out vec4 f;\n"
        "void main() { f = vec4(texture(t, vec2(0.5, 0.5)).r); }",
    )
    target = ctx.texture((1, 1), 4)
    framebuffer = ctx.framebuffer([target])
    array = ctx.vertex_array(program, [])
    try:
        for unit in (6, 7):
            program["t"] = unit
            texture.use(unit)
            framebuffer.use()
            array.render(moderngl.TRIANGLES, vertices=3)
            assert 120 <= framebuffer.read(components=1)[0] <= 135, unit
    finally:
        for thing in (array, framebuffer, target, program, texture):
            thing.release()


def test_default_search_is_as_good_as_a_fine_one_where_it_matters(gpu: Renderer) -> None:
    # The default search (a coarse step per two view pixels, two bisections and a
    # secant step) against a 16x finer one: equal where the source can know the
    # answer; they differ only inside disocclusions, where both stretch.
    frame, scene = _frame("layers")
    default = _views(gpu, frame, "raymarch")
    fine = _views(gpu, frame, "raymarch", steps_per_pixel=4.0, refine_steps=8)
    for view, s in enumerate(camera_positions(VIEWS)):
        _, visible = scene.view(float(s), DISPARITY, CONVERGENCE)
        assert psnr(default[view], fine[view], visible) >= 60.0


@pytest.mark.parametrize(
    "options",
    [{}, {"holes": "stretch"}, {"refine_steps": 0}, {"background": True}],
    ids=["default", "stretch", "no bisection", "background layer"],
)
def test_a_short_search_without_branches_finds_what_the_loop_finds(
    gpu: Renderer, monkeypatch: pytest.MonkeyPatch, options: dict
) -> None:
    # Views a third of the source's width: few coarse steps, which every search
    # then takes without a branch (COARSE_STEPS). The loop that stops at each
    # search's own count gives the same views, bit for bit.
    options = dict(options)
    scene = make_scene("layers", WIDTH, HEIGHT)
    layers = [*scene.frame()]
    if options.pop("background", False):
        layers += [*scene.behind_top_layer().frame()]
    frame = Frame(*layers)
    settings = SynthesisSettings(
        views=VIEWS, max_disparity=DISPARITY, convergence=CONVERGENCE, **options
    )
    layout = tile_layout(VIEWS, WIDTH // 3, HEIGHT // 3)
    shapes: list[tuple[bool, int]] = []
    search_shape = pipeline._search_shape

    def recorded(*args: object) -> tuple[bool, int]:
        shapes.append(search_shape(*args))  # type: ignore[arg-type]
        return shapes[-1]

    monkeypatch.setattr(pipeline, "_search_shape", recorded)
    gpu.upload(frame)
    gpu.synthesize(settings, layout, 32, as_quilt=True)
    branchless = gpu.read("atlas")
    assert shapes == [(False, 4)]  # 24 px x 1/3 x 0.5 steps per pixel, over nearness 0..1
    monkeypatch.setattr(pipeline, "_search_shape", lambda *args: (False, 0))
    gpu.synthesize(settings, layout, 32, as_quilt=True)
    np.testing.assert_array_equal(gpu.read("atlas"), branchless)


@pytest.mark.parametrize(
    ("method", "options"),
    [
        ("raymarch", {}),
        ("raymarch", {"holes": "stretch"}),
        ("raymarch", {"background": True}),
        ("raymarch", {"max_disparity": 0.0}),
        ("sweep", {}),
    ],
    ids=["raymarch", "stretch", "background layer", "no disparity", "sweep"],
)
def test_the_centre_camera_sees_the_source_itself(
    gpu: Renderer, method: str, options: dict
) -> None:
    # s = 0 shifts nothing: the search meets each pixel's own surface, so the
    # view is the source colour (with no disparity, every view is): exactly,
    # in 8-bit codes (the texture filter at a pixel's centre leaves ~1e-6).
    options = dict(options)
    scene = make_scene("layers", WIDTH, HEIGHT)
    color, nearness = scene.frame()
    codes = np.round(color * 255).astype(np.uint8)
    layers = [codes, nearness]
    if options.pop("background", False):
        behind_color, behind_nearness = scene.behind_top_layer().frame()
        layers += [np.round(behind_color * 255).astype(np.uint8), behind_nearness]
    frame = Frame(*layers)
    options.setdefault("max_disparity", DISPARITY)
    settings = SynthesisSettings(views=VIEWS, method=method, **options)  # type: ignore[arg-type]
    views = gpu.render_views(frame, settings)
    centre = [VIEWS // 2] if settings.max_disparity else range(VIEWS)
    for view in centre:
        np.testing.assert_array_equal(np.round(views[view] * 255).astype(np.uint8), codes)


def test_two_renderers_on_one_thread_keep_their_own_contexts(gpu: Renderer) -> None:
    frame, _ = _frame("smooth")
    settings = SynthesisSettings(views=3)
    expected = gpu.render_views(frame, settings)
    with Renderer() as other:  # takes the thread's current context
        np.testing.assert_array_equal(gpu.render_views(frame, settings), expected)
        np.testing.assert_array_equal(other.render_views(frame, settings), expected)
    np.testing.assert_array_equal(gpu.render_views(frame, settings), expected)
    with pytest.raises(GPUError, match="closed"):
        other.upload(frame)


def test_a_mesh_grid_far_finer_than_the_frame_is_refused(gpu: Renderer) -> None:
    frame, _ = _frame("smooth")
    with pytest.raises(InputError, match="grid: 16384x16384 nodes for a 384x216 frame"):
        gpu.render_views(frame, SynthesisSettings(views=3, method="mesh", grid=(16384, 16384)))


def test_the_local_nearness_ranges_match_their_numpy_reference(
    gpu: Renderer, rng: np.random.Generator
) -> None:
    from renderer.depth import nearness_blocks
    from renderer.pipeline import NEARNESS_BLOCK

    nearness = rng.random((7, 100)).astype(np.float32)  # 100 = 6 blocks of 16 and 4 pixels
    gpu.upload(Frame(np.zeros((7, 100, 3), np.float32), nearness))
    gpu._reduce_blocks("")  # made on demand, by the first search that reads them
    texture = gpu._textures["nearness_blocks"]
    assert texture.size == (7, 7)
    ranges = np.frombuffer(texture.read(), np.float32).reshape(7, 7, 2)
    np.testing.assert_array_equal(ranges, nearness_blocks(nearness, NEARNESS_BLOCK))


def test_reading_depth_at_row_centres_changes_nothing_on_llvmpipe(gpu: Renderer) -> None:
    """EXACT_ROWS (on GPUs) reads depth where llvmpipe's NEAREST already does: the row
    the search counted. Here both must render the same pixels, views falling on row
    boundaries (a 360-row source under a 180-row panel) and between them alike."""
    if not gpu.info["software"]:  # a GPU rounds texel coordinates: off, rows may differ
        pytest.skip("a claim about llvmpipe's NEAREST reads; a GPU renders with EXACT_ROWS")
    scene = make_scene("layers", 640, 360)
    color, nearness = scene.frame()
    behind = scene.behind_top_layer().frame()
    frames = [Frame(color, nearness), Frame(color, nearness, *behind)]
    profile = load_profile("default").with_panel_size(320, 180)
    before = gpu.exact_rows
    try:
        for frame in frames:
            for method in ("raymarch", "direct"):
                for holes in ("background", "stretch"):
                    settings = SynthesisSettings(views=9, method=method, holes=holes)
                    results = []
                    for exact in (False, True):
                        gpu.exact_rows = exact
                        result = gpu.render(frame, profile, settings, atlas=method != "direct")
                        results.append(result)
                    np.testing.assert_array_equal(results[0].panel, results[1].panel)
                    if method != "direct":
                        np.testing.assert_array_equal(results[0].atlas, results[1].atlas)
    finally:
        gpu.exact_rows = before
