"""Tests of renderer.scenes: exact ground-truth frames and views of analytic scenes."""

from __future__ import annotations

import numpy as np
import pytest

from renderer.errors import InputError
from renderer.scenes import (
    CELL_WIDTH,
    SCENES,
    BumpedPlane,
    Checker,
    Disc,
    Everywhere,
    Layer,
    Plane,
    Rect,
    Scene,
    Solid,
    TextMask,
    TextPaint,
    camera_positions,
    flat,
    make_scene,
    text_bitmap,
)

WIDTH, HEIGHT = 256, 144
BLACK, WHITE = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)


def _rect_scene(near: Plane, rect: Rect, supersample: int = 3, background: float = 0.1) -> Scene:
    """White rectangle with nearness ``near`` over a black background of nearness ``background``."""
    return Scene(
        "rect",
        WIDTH,
        HEIGHT,
        (
            Layer(flat(background), Everywhere(), Solid(BLACK), "background"),
            Layer(near, rect, Solid(WHITE), "rectangle"),
        ),
        supersample=supersample,
    )


def _left_edge(row: np.ndarray) -> float:
    """Sub-pixel position of the first dark-to-white edge in a row of coverages in [0, 1]."""
    first = int(np.flatnonzero(row > 0)[0])
    return first + 1.0 - float(row[first])


def _right_edge(row: np.ndarray) -> float:
    """Sub-pixel position of the last white-to-dark edge in a row of coverages in [0, 1]."""
    last = int(np.flatnonzero(row > 0)[-1])
    return last + float(row[last])


def _dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    """Chebyshev dilation of a bool image by ``radius`` pixels (clipped at the border)."""
    out = mask.copy()
    height, width = mask.shape
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            shifted = np.zeros_like(mask)
            shifted[max(dy, 0) : height + min(dy, 0), max(dx, 0) : width + min(dx, 0)] = mask[
                max(-dy, 0) : height + min(-dy, 0), max(-dx, 0) : width + min(-dx, 0)
            ]
            out |= shifted
    return out


def _depth_jumps(nearness: np.ndarray, threshold: float = 0.05) -> np.ndarray:
    """Pixels next to a nearness jump larger than ``threshold`` (both sides marked)."""
    jumps = np.zeros(nearness.shape, dtype=bool)
    horizontal = np.abs(np.diff(nearness, axis=1)) > threshold
    vertical = np.abs(np.diff(nearness, axis=0)) > threshold
    jumps[:, 1:] |= horizontal
    jumps[:, :-1] |= horizontal
    jumps[1:] |= vertical
    jumps[:-1] |= vertical
    return jumps


# -- the source frame --------------------------------------------------------


@pytest.mark.parametrize("name", sorted(SCENES))
def test_frame_has_documented_shapes_types_and_ranges(name: str) -> None:
    color, nearness = make_scene(name, WIDTH, HEIGHT).frame()
    assert color.shape == (HEIGHT, WIDTH, 3) and color.dtype == np.float32
    assert nearness.shape == (HEIGHT, WIDTH) and nearness.dtype == np.float32
    assert color.min() >= 0.0 and color.max() <= 1.0
    assert nearness.min() >= 0.0 and nearness.max() <= 1.0
    assert color.std() > 0.05  # textured, not blank


@pytest.mark.parametrize("name", sorted(SCENES))
@pytest.mark.parametrize("size", [(97, 61), (8, 8), (1, 1), (640, 360)])
def test_scenes_build_at_any_size(name: str, size: tuple[int, int]) -> None:
    color, nearness = make_scene(name, *size).frame()
    assert color.shape == (size[1], size[0], 3)
    assert np.isfinite(color).all() and np.isfinite(nearness).all()


def test_frame_nearness_is_point_sampled_at_pixel_centres() -> None:
    # Rectangle edge at x = 100.4: pixel 100 (centre 100.5) is inside, pixel 99 is not.
    scene = _rect_scene(flat(0.7), Rect(100.4, 40.0, 140.0, 100.0))
    color, nearness = scene.frame()
    assert nearness[50, 99] == pytest.approx(0.1) and nearness[50, 100] == pytest.approx(0.7)
    # ...while colour is the box-filtered coverage of pixel 100 ([100, 101)): 2 of 3 sample columns.
    assert color[50, 100, 0] == pytest.approx(2.0 / 3.0)


def test_fine_text_is_drawn_pixel_exact_at_scale_one() -> None:
    text = "LENTIMUX 0123456789"
    paper = Solid(WHITE)
    scene = Scene(
        "text",
        WIDTH,
        HEIGHT,
        (Layer(flat(0.2), Everywhere(), TextPaint(text, 10.0, 20.0, 1.0, BLACK, paper)),),
    )
    color, _ = scene.frame()
    bitmap = text_bitmap(text)
    drawn = color[20 : 20 + bitmap.shape[0], 10 : 10 + bitmap.shape[1], 0]
    assert np.array_equal(drawn, np.where(bitmap, 0.0, 1.0).astype(np.float32))
    assert color[:20].min() == 1.0 and color[:, :10].min() == 1.0


def test_text_bitmap_layout_and_unknown_characters() -> None:
    bitmap = text_bitmap("L1")
    assert bitmap.shape == (8, 2 * CELL_WIDTH)
    assert bitmap[:7, 0].all() and bitmap[6, :5].all()  # "L": stem and foot
    assert not bitmap[7].any() and not bitmap[:, 5].any()  # blank spacing row and column
    assert text_bitmap("a\nb").shape == (
        16,
        CELL_WIDTH,
    )  # lower case is drawn upper case; two lines
    with pytest.raises(InputError):
        text_bitmap("LENTIMUX!")


def test_text_mask_is_a_support() -> None:
    mask = TextMask("I", 10.0, 10.0, 2.0)
    # "I": the stem is font column 2, i.e. x in [14, 16); rows 1..5 of the glyph.
    assert mask.contains(np.array([15.0]), np.array([15.0]))[0]
    assert not mask.contains(np.array([12.5]), np.array([15.0]))[0]
    assert not mask.contains(np.array([15.0]), np.array([30.0]))[0]


# -- view at s = 0 ------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(SCENES))
def test_view_at_zero_is_the_frame(name: str) -> None:
    scene = make_scene(name, WIDTH, HEIGHT)
    frame_color, nearness = scene.frame()
    sample = scene.view_sample(0.0, 30.0, 0.5)
    assert np.array_equal(sample.color, frame_color)
    assert np.array_equal(sample.nearness, nearness)
    assert not sample.disoccluded.any()
    # Not visible only near a depth edge, and visible everywhere away from one.
    jumps = _depth_jumps(nearness)
    assert not (~sample.visible & ~_dilate(jumps, 2)).any()
    assert sample.visible[~_dilate(jumps, 3)].all()
    if name == "smooth":
        assert sample.visible.all()


def test_view_returns_colour_and_visibility() -> None:
    scene = make_scene("layers", WIDTH, HEIGHT)
    color, visible = scene.view(0.5, 20.0, 0.5)
    assert color.shape == (HEIGHT, WIDTH, 3) and color.dtype == np.float32
    assert visible.shape == (HEIGHT, WIDTH) and visible.dtype == np.bool_
    sample = scene.view_sample(0.5, 20.0, 0.5)
    assert np.array_equal(color, sample.color)
    # view() adds rule 4: what came in through the side borders was never in the source.
    inside = (sample.source_x >= 1.0) & (sample.source_x <= WIDTH - 1.0)
    assert np.array_equal(visible, sample.visible & inside)
    assert not inside.all(), "a side view does bring content in through a border"


# -- the shear law ------------------------------------------------------------


@pytest.mark.parametrize(
    ("s", "disparity", "convergence", "n"),
    [(0.35, 20.0, 0.5, 0.7), (-1.0, 12.0, 0.5, 0.9), (1.0, 30.0, 0.0, 0.25), (0.5, 16.0, 1.0, 0.1)],
)
def test_fronto_parallel_edges_shift_by_s_d_n_minus_c(
    s: float, disparity: float, convergence: float, n: float
) -> None:
    # supersample 10: coverage resolves an edge to 0.1 px, exact for these shifts.
    scene = _rect_scene(flat(n), Rect(100.0, 40.0, 140.0, 100.0), supersample=10, background=0.0)
    color, _ = scene.view(s, disparity, convergence)
    shift = -s * disparity * (n - convergence)
    for y in (45, 70, 95):
        row = color[y, :, 1]
        assert _left_edge(row) == pytest.approx(100.0 + shift, abs=1e-4)
        assert _right_edge(row) == pytest.approx(140.0 + shift, abs=1e-4)
    assert color[39, :, 1].max() == 0.0 and color[100, :, 1].max() == 0.0  # y does not change


def test_slanted_layer_edges_follow_their_own_nearness() -> None:
    # n = 0.3 at x = 60 rising to 0.8 at x = 160; plus a tilt in y.
    b, e = 0.005, 0.001
    plane = Plane(a=0.3 - 60.0 * b - 70.0 * e, b=b, e=e)
    scene = _rect_scene(plane, Rect(60.0, 40.0, 160.0, 100.0), supersample=10, background=0.0)
    s, disparity, convergence = 1.0, 20.0, 0.5
    color, _ = scene.view(s, disparity, convergence)
    for y in (45, 70, 95):
        row = color[y, :, 1]
        n_left = plane.a + b * 60.0 + e * (y + 0.5)
        n_right = plane.a + b * 160.0 + e * (y + 0.5)
        assert _left_edge(row) == pytest.approx(
            60.0 - s * disparity * (n_left - convergence), abs=0.05
        )
        assert _right_edge(row) == pytest.approx(
            160.0 - s * disparity * (n_right - convergence), abs=0.05
        )


def test_slanted_layer_that_would_fold_is_rejected() -> None:
    scene = _rect_scene(Plane(a=0.0, b=0.05), Rect(0.0, 0.0, 20.0, 20.0))
    scene.view(0.5, 30.0, 0.5)  # |s D b| = 0.75: fine
    with pytest.raises(InputError):
        scene.view(1.0, 30.0, 0.5)  # |s D b| = 1.5: the layer would fold over


@pytest.mark.parametrize("name", sorted(SCENES))
@pytest.mark.parametrize("s", [-1.0, -0.3, 0.8])
def test_source_x_inverts_the_disparity_model(name: str, s: float) -> None:
    scene = make_scene(name, WIDTH, HEIGHT)
    disparity, convergence = 30.0, 0.5
    sample = scene.view_sample(s, disparity, convergence)
    x_view = np.arange(WIDTH)[None, :] + 0.5
    y = np.arange(HEIGHT)[:, None] + 0.5
    for index, layer in enumerate(scene.layers):
        seen = sample.layer == index
        if not seen.any():
            continue
        x_src = sample.source_x[seen]
        n = np.broadcast_to(layer.nearness.at(sample.source_x, y), seen.shape)[seen]
        landed = x_src - s * disparity * (n - convergence)
        assert np.abs(landed - np.broadcast_to(x_view, seen.shape)[seen]).max() < 1e-6


def test_textures_move_with_their_surface() -> None:
    # D = 10, c = 0.5, s = 0.5: background (0.1) moves +2 px, card (0.5) stays, disc (0.9) -2 px,
    # so visible pixels of those layers are exact copies of source pixels.
    scene = make_scene("layers", WIDTH, HEIGHT)
    frame_color, _ = scene.frame()
    sample = scene.view_sample(0.5, 10.0, 0.5)
    x_centre = np.arange(WIDTH)[None, :] + 0.5
    shift = x_centre - sample.source_x  # x_v - x_src
    fronto = np.isin(sample.layer, [0, 2, 3])
    check = sample.visible & fronto
    assert check.sum() > 0.7 * WIDTH * HEIGHT
    assert np.allclose(shift[check], np.round(shift[check]), atol=1e-9)
    ys, xs = np.nonzero(check)
    source_columns = xs - np.round(shift[check]).astype(int)
    inside = (source_columns >= 0) & (source_columns < WIDTH)
    expected = frame_color[ys[inside], source_columns[inside]]
    assert np.abs(sample.color[ys[inside], xs[inside]] - expected).max() < 1e-5


# -- occlusion order ----------------------------------------------------------


def test_near_layer_hides_far_layer_in_every_view_whatever_the_list_order() -> None:
    near, far = 0.8, 0.4
    scene = Scene(
        "order",
        WIDTH,
        HEIGHT,
        (
            Layer(flat(0.1), Everywhere(), Solid(BLACK), "background"),
            Layer(
                flat(near),
                Rect(100.0, 40.0, 140.0, 100.0),
                Solid((0.0, 1.0, 0.0)),
                "near, listed first",
            ),
            Layer(
                flat(far),
                Rect(60.0, 20.0, 200.0, 120.0),
                Solid((1.0, 0.0, 0.0)),
                "far, listed last",
            ),
        ),
    )
    disparity, convergence = 20.0, 0.5
    for s in camera_positions(9):
        sample = scene.view_sample(float(s), disparity, convergence)
        shift = -s * disparity * (near - convergence)
        columns = slice(int(np.ceil(100 + shift)), int(np.floor(140 + shift)))
        assert (sample.layer[40:100, columns] == 1).all()
        assert np.array_equal(
            sample.color[40:100, columns],
            np.broadcast_to((0.0, 1.0, 0.0), (60, columns.stop - columns.start, 3)),
        )


@pytest.mark.parametrize("s", [1.0, 0.5, -1.0, -0.25])
@pytest.mark.parametrize("convergence", [0.5, 0.0, 1.0])
def test_disocclusions_appear_only_on_the_side_the_near_object_leaves(
    s: float, convergence: float
) -> None:
    # x_v = x_src - s D (n - c): the near rectangle moves by -s D (n_near - c), the background by
    # -s D (n_far - c). For s > 0 the near one moves further left (n_near > n_far), so background
    # it covered in the source appears just right of it: view x in
    # [x1 - s D (n_near - c), x1 - s D (n_far - c)); for s < 0 mirrored at its left edge x0.
    n_near, n_far, disparity = 0.9, 0.1, 20.0
    x0, x1 = 100.0, 140.0
    background = Layer(flat(n_far), Everywhere(), Checker(4.0, (0.2, 0.2, 0.2), (0.6, 0.6, 0.6)))
    near = Layer(flat(n_near), Rect(x0, 40.0, x1, 100.0), Solid(WHITE))
    scene = Scene("band", WIDTH, HEIGHT, (background, near))
    sample = scene.view_sample(s, disparity, convergence)
    near_shift = -s * disparity * (n_near - convergence)
    far_shift = -s * disparity * (n_far - convergence)
    edge = x1 if s > 0 else x0
    band_lo, band_hi = sorted((edge + near_shift, edge + far_shift))
    centres = np.arange(WIDTH) + 0.5
    expected_band = (centres >= band_lo) & (centres < band_hi)
    assert expected_band.sum() == pytest.approx(abs(s) * disparity * (n_near - n_far), abs=1)
    for y in range(40, 100):
        assert np.array_equal(sample.disoccluded[y], expected_band)
    assert not sample.disoccluded[:40].any() and not sample.disoccluded[100:].any()
    assert not sample.visible[sample.disoccluded].any()
    # What fills the band is background, never the near layer.
    assert (sample.layer[40:100][:, expected_band] == 0).all()


def test_visible_pixels_are_away_from_edges_and_disocclusions() -> None:
    scene = _rect_scene(flat(0.9), Rect(100.0, 40.0, 140.0, 100.0))
    sample = scene.view_sample(1.0, 20.0, 0.5)  # rectangle at [92, 132), band [132, 148)
    row = sample.visible[70]
    assert row[:90].all() and row[94:130].all() and row[150:].all()
    assert not row[92] and not row[131] and not row[132:148].any()
    # Rows near the top and bottom edges of the rectangle are not visible across its span either.
    assert not sample.visible[40, 92:132].any() and not sample.visible[99, 92:132].any()
    assert sample.visible[42, 94:130].all() and sample.visible[37, :].all()
    # The background moves right by 8 px: the first 8 columns show what lies left of the frame.
    assert not sample.in_frame[:, :8].any() and sample.in_frame[:, 8:].all()


# -- the smooth scene ---------------------------------------------------------


def test_smooth_scene_is_never_disoccluded() -> None:
    scene = make_scene("smooth", WIDTH, HEIGHT)
    frame_color, nearness = scene.frame()
    assert nearness.max() - nearness.min() > 0.3
    for s in camera_positions(9):
        sample = scene.view_sample(float(s), 30.0, 0.5)
        color = sample.color
        assert sample.visible.all() and not sample.disoccluded.any()
        if s != 0.0:
            assert np.abs(color - frame_color).max() > 0.05  # the view did change


def test_smooth_scene_nearness_is_not_affine_and_does_not_fold() -> None:
    layer = make_scene("smooth", WIDTH, HEIGHT).layers[0]
    assert isinstance(layer.nearness, BumpedPlane)
    assert 30.0 * layer.nearness.max_abs_slope_x < 1.0
    x = np.linspace(0.0, WIDTH, 7)
    n = layer.nearness.at(x, np.full_like(x, HEIGHT / 2))
    assert np.abs(np.diff(n, 2)).max() > 1e-3  # curved along x


def test_bumped_plane_solves_the_shear_to_1e_6_px() -> None:
    nearness = BumpedPlane(
        Plane(a=0.2, b=0.001, e=0.0005), amplitude=0.4, cx=120.0, cy=70.0, radius=30.0
    )
    x_view = np.linspace(-40.0, 300.0, 1001)[None, :]
    y = np.linspace(0.0, 144.0, 9)[:, None]
    for shear in (-30.0, 12.5, 30.0):
        x_src = nearness.source_x(x_view, y, shear, 0.5)
        residual = x_src - shear * (nearness.at(x_src, y) - 0.5) - x_view
        assert np.abs(residual).max() < 1e-6


# -- API odds and ends -----------------------------------------------------


def test_camera_positions() -> None:
    assert camera_positions(1).tolist() == [0.0]
    assert camera_positions(2).tolist() == [-1.0, 1.0]
    assert np.allclose(camera_positions(9), np.linspace(-1.0, 1.0, 9))
    assert camera_positions(5).tolist() == [-1.0, -0.5, 0.0, 0.5, 1.0]
    with pytest.raises(InputError):
        camera_positions(0)


def test_make_scene_names_and_errors() -> None:
    assert set(SCENES) >= {"layers", "smooth", "text"}
    scene = make_scene("layers", 320, 180)
    assert (scene.name, scene.width, scene.height) == ("layers", 320, 180)
    with pytest.raises(InputError, match="nope"):
        make_scene("nope", WIDTH, HEIGHT)
    with pytest.raises(InputError):
        make_scene("layers", 0, HEIGHT)


def test_scene_requires_a_background_layer() -> None:
    with pytest.raises(ValueError):
        Scene("bad", 10, 10, (Layer(flat(0.5), Disc(5.0, 5.0, 3.0), Solid(WHITE)),))


def test_layers_scene_has_the_promised_depths() -> None:
    scene = make_scene("layers", WIDTH, HEIGHT)
    _, nearness = scene.frame()
    levels = np.unique(nearness)
    for depth in (0.1, 0.5, 0.9):
        assert np.isclose(levels, depth, atol=1e-6).any()
    assert len(levels) > 10  # the slanted plane contributes a ramp
    sample = scene.view_sample(1.0, 20.0, 0.5)
    assert sample.disoccluded.mean() > 0.02  # side views uncover background
