"""Method "mesh": the seed's one pass per view against the instanced draw of every view.

The two draws evaluate the same shear in a different order of float
operations (a matrix on the CPU, a formula in the shader) and place a view by
viewport or by mapping into the atlas, so they agree to rounding, not to
the bit: 2e-3 of a float atlas, measured up to 3.1e-4 here (llvmpipe). At
the benchmarks' size (25 views of a 1080p frame at the seed's grid) the
rounding moves a stretched sheet's few pixels further: up to 5.6e-3 from a
float frame, one code of the 8-bit quilt the benchmark renders.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from test_synthesis import CONVERGENCE, DISPARITY, FLOORS, HEIGHT, VIEWS, WIDTH

from renderer.atlas import AtlasLayout, layout_for, split
from renderer.errors import InputError
from renderer.frame import Frame
from renderer.meshpass import column_major, mesh_passes
from renderer.metrics import psnr
from renderer.pipeline import TRIANGLES_PER_DRAW, Renderer
from renderer.profiles import load_profile
from renderer.scenes import make_scene
from renderer.views import (
    SynthesisSettings,
    camera_positions,
    orthographic_matrix,
    seed_view_matrix,
    shear_matrix,
)

ROUNDING = 2e-3

# -- the pass list, without a GPU ----------------------------------------------


@pytest.mark.parametrize(("views", "columns", "rows"), [(9, 3, 3), (9, 5, 2), (8, 3, 3), (1, 1, 1)])
def test_one_pass_per_view_into_its_tile(views: int, columns: int, rows: int) -> None:
    layout = layout_for(views, 500, 300, 16 / 9, columns, rows)
    settings = SynthesisSettings(views=views, method="mesh", max_disparity=30.0, convergence=0.4)
    array, program, framebuffer = object(), object(), object()
    layers = (("color", "nearness"),)
    passes = mesh_passes(
        settings, layout, 320, array, program, framebuffer, (0.0, 0.0, 0.0, 1.0), layers
    )
    assert [step.view for step in passes] == list(range(views))
    tile_w, tile_h = layout.tile_width, layout.tile_height
    for step, s in zip(passes, camera_positions(views), strict=True):
        x, y, w, h = step.viewport
        assert (w, h) == (tile_w, tile_h)
        assert (x, y) == layout.tile_origin(step.view)
        assert step.vertex_array is array and step.program is program
        assert step.framebuffer is framebuffer and step.layers == layers
        np.testing.assert_array_equal(step.uniforms["u_shear"], shear_matrix(s, 30.0, 0.4, 320))
        assert step.uniforms["u_stretch_scale"] == pytest.approx(s * 30.0)
        assert step.uniforms["u_edge_extend"] == pytest.approx(
            2.0 * abs(s) * 30.0 / 320 + 4.0 / tile_w
        )
    # The tiles are disjoint and inside the atlas: no pass draws over another.
    covered = np.zeros((layout.height, layout.width), int)
    for step in passes:
        x, y, w, h = step.viewport
        covered[y : y + h, x : x + w] += 1
    assert covered.max() == 1 and covered.sum() == views * tile_w * tile_h


def test_seed_matrix_is_an_orthographic_projection_times_the_shear() -> None:
    projection = orthographic_matrix(-1.0, 1.0, -1.0, 1.0, -1.0, 0.0)
    # Nearness 1 (nearest) to z = -1, nearness 0 (farthest) to z = +1; x and y kept.
    assert projection @ np.array([0.3, -0.2, 1.0, 1.0]) == pytest.approx([0.3, -0.2, -1.0, 1.0])
    assert projection @ np.array([0.3, -0.2, 0.0, 1.0]) == pytest.approx([0.3, -0.2, 1.0, 1.0])
    wide = orthographic_matrix(0.0, 4.0, 0.0, 2.0, -1.0, 1.0)
    assert wide @ np.array([4.0, 0.0, 0.0, 1.0]) == pytest.approx([1.0, -1.0, 0.0, 1.0])
    for s in (-1.0, -0.25, 0.0, 0.75):
        matrix = seed_view_matrix(s, 24.0, 0.5, 384)
        np.testing.assert_array_equal(matrix, shear_matrix(s, 24.0, 0.5, 384))
        # A point at the convergence plane stays put; nearness 1 moves by -s D (1 - c) px.
        assert (matrix @ [0.1, 0.0, 0.5, 1.0])[0] == pytest.approx(0.1)
        moved = (matrix @ [0.1, 0.0, 1.0, 1.0])[0] - 0.1
        assert moved * 384 / 2 == pytest.approx(-s * 24.0 * 0.5)


def test_matrices_reach_glsl_column_major() -> None:
    matrix = np.arange(16, dtype=float).reshape(4, 4)
    values = np.frombuffer(column_major(matrix), dtype="f4")
    assert values[:4].tolist() == [0.0, 4.0, 8.0, 12.0]  # the first column


def test_mesh_draw_is_validated() -> None:
    with pytest.raises(InputError, match="mesh_draw: 'loop' is not one of instanced, passes"):
        SynthesisSettings(method="mesh", mesh_draw="loop")  # type: ignore[arg-type]


# -- the two draws on the GPU --------------------------------------------------


def _atlas(gpu: Renderer, frame: Frame, layout: AtlasLayout, **options: object) -> np.ndarray:
    settings = SynthesisSettings(
        method="mesh", max_disparity=DISPARITY, convergence=CONVERGENCE, **options
    )
    result = gpu.render(
        frame, load_profile(), settings, panel=False, atlas=True, layout=layout, bit_depth=32
    )
    return result.atlas


def test_at_the_benchmarks_size_the_draws_differ_by_a_code_at_most(gpu: Renderer) -> None:
    """The seed table's brute force against its instanced column: 25 views of an 8-bit
    1080p frame into 5x5 tiles of 384x216, at a grid of the tile, holes stretched."""
    color, nearness = make_scene("layers", 1920, 1080).frame()
    frame = Frame(np.round(color * 255).astype(np.uint8), nearness)
    layout = layout_for(25, 1920, 1080, 16 / 9, 5, 5)
    quilts = [
        gpu.render(
            frame,
            load_profile(),
            SynthesisSettings(
                views=25, method="mesh", grid=(384, 216), holes="stretch", mesh_draw=draw
            ),
            panel=False,
            atlas=True,
            layout=layout,
        ).atlas
        for draw in ("passes", "instanced")
    ]
    difference = np.abs(quilts[0].astype(int) - quilts[1].astype(int))
    assert difference.max() <= 1
    assert np.mean(difference.any(axis=2)) < 1e-3  # measured: 554 of 2 million pixels


@pytest.mark.parametrize("holes", ["background", "stretch"])
@pytest.mark.parametrize(
    ("views", "columns", "rows", "grid"),
    [(9, 3, 3, None), (9, 5, 2, None), (8, 3, 3, None), (8, 5, 2, (48, 27))],
)
def test_passes_and_instanced_give_the_same_quilt(
    gpu: Renderer, holes: str, views: int, columns: int, rows: int, grid: tuple[int, int] | None
) -> None:
    frame = Frame(*make_scene("layers", WIDTH, HEIGHT).frame())
    layout = layout_for(views, 600, 360, WIDTH / HEIGHT, columns, rows)
    quilts = {
        draw: _atlas(gpu, frame, layout, views=views, holes=holes, grid=grid, mesh_draw=draw)
        for draw in ("passes", "instanced")
    }
    difference = np.abs(quilts["passes"] - quilts["instanced"])
    assert difference.max() < ROUNDING, difference.max()
    # Not trivially equal: the views differ from each other and are not empty.
    tiles = split(quilts["instanced"], layout)
    assert tiles.mean() > 0.05 and np.abs(tiles[0] - tiles[-1]).max() > 0.5


@pytest.mark.parametrize("draw", ["passes", "instanced"])
def test_no_view_bleeds_into_a_neighbouring_tile(gpu: Renderer, draw: str) -> None:
    # Red left half, blue right half, all of it near: every view shifts the
    # whole frame, and its pushed-out edge columns reach past the tile. Kept
    # in the tile, each view starts red and ends blue; bled, the next view's
    # red left edge would cover this one's blue right edge, or the last view
    # would spill into the empty tile.
    color = np.zeros((54, 96, 3), np.float32)
    color[:, :48, 0] = 1.0
    color[:, 48:, 2] = 1.0
    frame = Frame(color, np.ones((54, 96), np.float32))
    layout = layout_for(9, 480, 108, 96 / 54, 5, 2)  # tile 9 of 10 is empty
    settings = SynthesisSettings(
        views=9, method="mesh", mesh_draw=draw, max_disparity=40.0, convergence=0.5
    )
    atlas = gpu.render(
        frame, load_profile(), settings, panel=False, atlas=True, layout=layout, bit_depth=32
    ).atlas
    for view in range(9):
        x0, y0 = layout.tile_origin(view)
        tile = atlas[y0 : y0 + layout.tile_height, x0 : x0 + layout.tile_width]
        assert (tile[:, :2, 0] > 0.99).all() and (tile[:, :2, 2] < 0.01).all(), view
        assert (tile[:, -2:, 2] > 0.99).all() and (tile[:, -2:, 0] < 0.01).all(), view
    x0, y0 = layout.tile_origin(9)
    assert (atlas[y0 : y0 + layout.tile_height, x0 : x0 + layout.tile_width] == 0.0).all()


@pytest.mark.parametrize(("scene_name", "method"), [k for k in sorted(FLOORS) if k[1] == "mesh"])
def test_passes_meet_the_ground_truth_floors(gpu: Renderer, scene_name: str, method: str) -> None:
    scene = make_scene(scene_name, WIDTH, HEIGHT)
    frame = Frame(*scene.frame())
    settings = SynthesisSettings(
        views=VIEWS,
        method="mesh",
        mesh_draw="passes",
        max_disparity=DISPARITY,
        convergence=CONVERGENCE,
    )
    views = gpu.render_views(frame, settings)
    instanced = gpu.render_views(frame, replace(settings, mesh_draw="instanced"))
    assert np.abs(views - instanced).max() < ROUNDING
    scores = []
    for view, s in enumerate(camera_positions(VIEWS)):
        if s == 0.0:
            continue
        exact, visible = scene.view(float(s), DISPARITY, CONVERGENCE)
        scores.append(psnr(views[view], exact, visible))
    lowest, mean = FLOORS[(scene_name, method)]
    assert min(scores) >= lowest and np.mean(scores) >= mean, scores


# -- selection from the command line and the HTTP form fields -------------------


def test_mesh_draw_flag_reaches_the_settings() -> None:
    from server.cli import _options, build_parser
    from server.options import OptionsError, parse_options

    parser = build_parser()
    render = parser.parse_args(
        ["render", "--color", "c.png", "--depth", "d.png", "-o", "p.png", "--mesh-draw", "passes"]
    )
    assert _options(render).mesh_draw == "passes"
    batch = parser.parse_args(["batch", "--mesh-draw", "passes"])
    assert _options(batch).mesh_draw == "passes"
    assert parser.parse_args(["batch"]).mesh_draw is None  # unset: the job file's value
    assert parse_options({}).mesh_draw == "instanced"
    with pytest.raises(OptionsError, match="mesh_draw"):
        parse_options({"mesh_draw": "loop"})
    with pytest.raises(SystemExit):
        parser.parse_args(["render", "--mesh-draw", "loop"])


def test_instanced_views_split_over_draws_give_the_same_quilt(
    gpu: Renderer, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A fine grid is drawn a few views per call (Renderer.triangles_per_draw), the
    quilt the same; without a bound, every view in one call."""
    import moderngl

    instances: list[int] = []
    render = moderngl.VertexArray.render

    def counted(self: moderngl.VertexArray, *args: object, **kwargs: object) -> None:
        if "instances" in kwargs:
            instances.append(int(kwargs["instances"]))  # type: ignore[call-overload]
        render(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(moderngl.VertexArray, "render", counted)
    frame = Frame(*make_scene("layers", WIDTH, HEIGHT).frame())
    layout = layout_for(9, 600, 360, WIDTH / HEIGHT, 5, 2)
    triangles_per_view = 2 * (WIDTH - 1) * (HEIGHT - 1)
    try:
        gpu.triangles_per_draw = None
        whole = _atlas(gpu, frame, layout, views=9, mesh_draw="instanced")
        assert instances == [9], instances
        instances.clear()
        gpu.triangles_per_draw = 2 * triangles_per_view
        split_up = _atlas(gpu, frame, layout, views=9, mesh_draw="instanced")
        assert instances == [2, 2, 2, 2, 1], instances
    finally:
        gpu.triangles_per_draw = TRIANGLES_PER_DRAW
    np.testing.assert_array_equal(split_up, whole)
