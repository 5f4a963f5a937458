"""Depth kinds to nearness (README, Depth) and nearness resampling."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from renderer.depth import (
    DEPTH_KINDS,
    DepthImage,
    DepthSpec,
    Nearness,
    hole_mask,
    resample_nearness,
    to_nearness,
)
from renderer.errors import InputError


def image(values, integer_max=None, source="depth.exr") -> DepthImage:
    return DepthImage(np.asarray(values, dtype=np.float32), integer_max, source)


def convert(values, integer_max=None, **spec) -> Nearness:
    return to_nearness(image(values, integer_max), DepthSpec(**spec))


# --------------------------------------------------------------------------- kinds


def test_kinds_listed():
    assert DEPTH_KINDS == ("nearness", "farness", "metric", "disparity")


def test_nearness_integer_codes_divide_by_max():
    out = convert([[0, 51, 255]], integer_max=255)
    np.testing.assert_allclose(out.nearness, [[0.0, 0.2, 1.0]], rtol=0, atol=1e-7)
    assert out.nearness.dtype == np.float32
    assert out.max_disparity is None

    out16 = convert([[0, 65535, 13107]], integer_max=65535)
    np.testing.assert_allclose(out16.nearness, [[0.0, 1.0, 0.2]], atol=1e-7)


def test_nearness_float_clipped():
    # A filtered float map overshoots here and there: those few pixels are clipped.
    row = [-0.5, 0.25, 1.5] + [0.5] * 297
    out = convert([row])
    np.testing.assert_array_equal(out.nearness[0, :3], np.float32([0.0, 0.25, 1.0]))


@pytest.mark.parametrize("kind", ["nearness", "farness"])
def test_a_float_map_mostly_outside_0_1_is_not_nearness(kind: str) -> None:
    distances = [[1.5, 2.0, 87.0, 0.5]]  # metres, say
    with pytest.raises(InputError, match=rf"d\.exr: {kind} lies in 0..1, but 75 % .* 0.5..87"):
        to_nearness(DepthImage(np.float32(distances), None, "d.exr"), DepthSpec(kind=kind))


def test_farness_is_one_minus():
    out = convert([[0, 51, 255]], integer_max=255, kind="farness")
    np.testing.assert_allclose(out.nearness, [[1.0, 0.8, 0.0]], atol=1e-7)
    out = convert([[1.0, 0.75]], kind="farness")
    np.testing.assert_allclose(out.nearness, [[0.0, 0.25]], atol=1e-7)


def test_metric_inverse_depth_formula():
    near, far = 1.0, 10.0
    z = np.array([[1.0, 2.0, 4.0, 5.0, 10.0, 0.5, 20.0]])
    out = convert(z, kind="metric", near=near, far=far)
    expected = (1 / z - 1 / far) / (1 / near - 1 / far)
    np.testing.assert_allclose(out.nearness, np.clip(expected, 0, 1), atol=1e-6)
    # spot values: n(2) = (0.5 - 0.1) / 0.9, and outside the planes clipped
    assert out.nearness[0, 1] == pytest.approx(0.4 / 0.9, abs=1e-6)
    assert out.nearness[0, 0] == 1.0 and out.nearness[0, 4] == 0.0
    assert out.nearness[0, 5] == 1.0 and out.nearness[0, 6] == 0.0


def test_metric_is_linear_in_inverse_depth():
    # Equal steps in 1/z must give equal steps in nearness (disparity ~ 1/z).
    inv = np.linspace(1 / 8, 1 / 2, 7)
    out = convert([1 / inv], kind="metric", near=2.0, far=8.0)
    steps = np.diff(out.nearness[0].astype(np.float64))
    np.testing.assert_allclose(steps, steps[0], atol=1e-6)
    np.testing.assert_allclose(out.nearness[0, [0, -1]], [0.0, 1.0], atol=1e-6)


def test_metric_planes_default_to_data_range():
    z = [[2.0, 3.0, 6.0]]
    out = convert(z, kind="metric")
    expected = (1 / np.array(z) - 1 / 6) / (1 / 2 - 1 / 6)
    np.testing.assert_allclose(out.nearness, expected, atol=1e-6)
    # only one plane given: the other comes from the data
    out = convert(z, kind="metric", far=12.0)
    expected = (1 / np.array(z) - 1 / 12) / (1 / 2 - 1 / 12)
    np.testing.assert_allclose(out.nearness, expected, atol=1e-6)


def test_metric_integer_codes_are_plain_numbers():
    out = convert([[1000, 2000, 4000]], integer_max=65535, kind="metric")
    expected = (1 / np.array([1000, 2000, 4000]) - 1 / 4000) / (1 / 1000 - 1 / 4000)
    np.testing.assert_allclose(out.nearness[0], expected, atol=1e-6)


def test_metric_nonpositive_z_is_hole():
    out = convert([[0.0, -3.0, 2.0, 4.0]], kind="metric")
    assert np.isnan(out.nearness[0, :2]).all()
    np.testing.assert_allclose(out.nearness[0, 2:], [1.0, 0.0], atol=1e-6)


def test_disparity_normalised_by_largest_shift():
    d = np.array([[0.0, 4.0, 8.0, 16.0]])
    out = convert(d, kind="disparity")
    assert out.max_disparity == 16.0
    np.testing.assert_allclose(out.nearness, d / 16.0, atol=1e-7)
    # the renderer's shear at s=+1 with c=0 reproduces the disparity exactly
    np.testing.assert_allclose(out.max_disparity * out.nearness, d, atol=1e-5)


def test_disparity_scale_and_unknown_like_kitti():
    # KITTI: uint16 PNG, disparity = code / 256, 0 = no measurement.
    codes = np.array([[0, 256, 1024, 2560]])
    out = convert(codes, integer_max=65535, kind="disparity", disparity_scale=1 / 256, unknown=0)
    assert out.max_disparity == pytest.approx(10.0)
    assert np.isnan(out.nearness[0, 0])
    np.testing.assert_allclose(out.nearness[0, 1:], [0.1, 0.4, 1.0], atol=1e-6)


def test_disparity_signed_uses_largest_magnitude():
    out = convert([[-8.0, 2.0, 4.0]], kind="disparity")
    assert out.max_disparity == 8.0
    np.testing.assert_allclose(out.nearness, [[-1.0, 0.25, 0.5]], atol=1e-7)


@pytest.mark.parametrize("signed", [False, True])
def test_a_disparity_map_of_another_size_counts_the_pictures_pixels(signed: bool) -> None:
    """8 px of a half-width map are 16 px of the picture: every view shifts as the map says."""
    from renderer.loading import frame_from_arrays

    d = np.tile(np.array([0.0, 2.0, 4.0, 8.0], np.float32), (2, 2))  # 8x2
    if signed:
        d[0, 0] = -8.0
    color = np.zeros((4, 16, 3), np.uint8)
    half = frame_from_arrays(color, image(d), DepthSpec(kind="disparity"))
    full = frame_from_arrays(
        color, image(np.repeat(np.repeat(d, 2, axis=0), 2, axis=1) * 2), DepthSpec(kind="disparity")
    )
    assert full.max_disparity == (32.0 if signed else 16.0)
    assert half.max_disparity == full.max_disparity
    assert half.convergence == full.convergence


def test_disparity_all_zero_is_error():
    with pytest.raises(InputError, match=r"^depth\.exr: disparity map is all zero$"):
        convert([[0.0, 0.0], [np.nan, 0.0]], kind="disparity")


# --------------------------------------------------------------------------- holes


@pytest.mark.parametrize("kind", DEPTH_KINDS)
def test_nan_inf_and_unknown_are_holes_for_every_kind(kind):
    values = [[np.nan, -np.inf, 7.0, np.inf, 0.25, 0.5]]  # fits every kind, nearness too
    out = convert(values, kind=kind, unknown=7.0)
    assert np.isnan(out.nearness[0, :3]).all()
    assert np.isfinite(out.nearness[0, 4:]).all()
    # +inf is a hole, except as a distance: infinitely far, at the far plane.
    assert np.isnan(out.nearness[0, 3]) == (kind != "metric")


def test_an_infinite_distance_is_at_the_far_plane_not_a_hole():
    # A CG render's sky: z = +inf. The near plane is the nearest distance (2), the far
    # plane the sky's: n = (1/z - 0) / (1/2 - 0) = 2 / z, the sky at 0.
    out = convert([[2.0, 4.0, 8.0, np.inf]], kind="metric")
    np.testing.assert_allclose(out.nearness[0], [1.0, 0.5, 0.25, 0.0], atol=1e-6)
    # One plane before the sky is no constant map.
    wall = convert([[4.0, np.inf]], kind="metric")
    np.testing.assert_allclose(wall.nearness[0], [1.0, 0.0], atol=1e-6)
    # Planes given: the sky lies beyond the far plane, clipped to 0.
    given = convert([[2.0, np.inf]], kind="metric", near=1.0, far=100.0)
    np.testing.assert_allclose(given.nearness[0, 1], 0.0)
    # Without a single finite distance there is no near plane to take.
    with pytest.raises(
        InputError,
        match=r"infinitely far everywhere; give its near plane \(--near, near over HTTP, or the profile.s depth.near\)",
    ):
        convert([[np.inf, np.inf]], kind="metric")
    sky_only = convert([[np.inf, np.inf]], kind="metric", near=1.0)
    np.testing.assert_array_equal(sky_only.nearness, 0.0)


def test_unknown_compared_on_raw_values_before_scaling():
    # unknown=0 is a raw code; scaling by 1/256 must not change what is a hole
    out = convert(
        [[0, 128, 256]], integer_max=65535, kind="disparity", disparity_scale=1 / 256, unknown=128
    )
    assert np.isnan(out.nearness[0, 1])
    assert out.nearness[0, 0] == 0.0 and out.nearness[0, 2] == 1.0


def test_unknown_float_matches_float32_storage():
    out = convert([[0.1, 0.5]], unknown=0.1)  # 0.1 is stored as float32(0.1)
    assert np.isnan(out.nearness[0, 0]) and out.nearness[0, 1] == 0.5


def test_hole_mask_matches_nan_output():
    depth = image([[0.0, np.nan, 3.0, -1.0, 5.0]])
    spec = DepthSpec(kind="metric")
    np.testing.assert_array_equal(
        hole_mask(depth, spec), np.isnan(to_nearness(depth, spec).nearness)
    )


@pytest.mark.parametrize("kind", DEPTH_KINDS)
def test_all_holes_is_error(kind):
    with pytest.raises(
        InputError, match=r"^depth\.exr: depth map has no valid pixels \(all holes\)$"
    ):
        convert([[np.nan, -np.inf], [5.0, 5.0]], kind=kind, unknown=5.0)


def test_metric_all_nonpositive_is_all_holes():
    with pytest.raises(InputError, match="all holes"):
        convert([[0.0, -1.0]], kind="metric")


def test_holes_do_not_shift_the_data_range():
    # NaN/inf/unknown must not count as min/max for metric planes or D (+inf is no hole
    # of a metric map: a sky, test_an_infinite_distance_...).
    out = convert([[-np.inf, 2.0, 4.0, 1e9]], kind="metric", unknown=1e9)
    np.testing.assert_allclose(out.nearness[0, 1:3], [1.0, 0.0], atol=1e-6)
    out = convert([[np.inf, 2.0, 4.0, -100.0]], kind="disparity", unknown=-100.0)
    assert out.max_disparity == 4.0


# --------------------------------------------------------------------------- spec validation


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"kind": "metric", "near": 5.0, "far": 5.0}, "depth.near"),
        ({"kind": "metric", "near": 6.0, "far": 2.0}, "depth.near"),
        ({"kind": "metric", "near": 0.0}, "depth.near"),
        ({"kind": "metric", "near": -1.0}, "depth.near"),
        ({"kind": "metric", "far": float("inf")}, "depth.far"),
        ({"kind": "metric", "far": float("nan")}, "depth.far"),
        ({"kind": "metric", "near": "close"}, "depth.near"),
        ({"kind": "disparity", "disparity_scale": 0.0}, "depth.disparity_scale"),
        ({"kind": "disparity", "disparity_scale": -1.0}, "depth.disparity_scale"),
        ({"unknown": float("nan")}, "depth.unknown"),
        ({"kind": "inverse"}, "depth.kind"),
    ],
)
def test_spec_rejects_bad_fields(kwargs, field):
    with pytest.raises(InputError, match=rf"^{field}: "):
        DepthSpec(**kwargs)


def test_metric_given_near_beyond_data_far_is_error():
    with pytest.raises(
        InputError, match=r"^depth\.exr: metric near plane 10 is not closer than far plane 4"
    ):
        convert([[2.0, 4.0]], kind="metric", near=10.0)


def test_metric_constant_depth_needs_planes():
    with pytest.raises(InputError, match=r"^depth\.exr: metric depth is constant \(3\)"):
        convert([[3.0, 3.0]], kind="metric")
    out = convert([[3.0, 3.0]], kind="metric", near=1.0, far=9.0)
    np.testing.assert_allclose(out.nearness, (1 / 3 - 1 / 9) / (1 - 1 / 9), atol=1e-6)


def test_non_2d_values_rejected():
    with pytest.raises(
        InputError, match=r"^depth\.exr: depth values must be a non-empty 2-D array"
    ):
        to_nearness(image(np.zeros((2, 2, 3))), DepthSpec())


# --------------------------------------------------------------------------- properties

SHAPES = hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=6)
FINITE = {  # values each kind holds: its own range (a nearness map is refused outside 0..1)
    "nearness": st.floats(-0.00390625, 1.00390625, width=32),
    "farness": st.floats(-0.00390625, 1.00390625, width=32),
    "metric": st.floats(0.0009765625, 1048576.0, width=32),
    "disparity": st.floats(-8192.0, 8192.0, width=32),
}
HOLES = st.sampled_from([np.nan, np.inf, -np.inf])
METRIC_HOLES = st.sampled_from([np.nan, -np.inf, 0.0, -1.0])  # +inf: infinitely far, no hole


def depth_maps(kind: str) -> st.SearchStrategy[np.ndarray]:
    """Maps of ``kind``'s own values with holes mixed in (one element in four)."""
    finite = FINITE[kind]
    holes = st.one_of(METRIC_HOLES, st.just(np.inf)) if kind == "metric" else HOLES
    return hnp.arrays(np.float32, SHAPES, elements=st.one_of(finite, finite, finite, holes))


def refused_because(values: np.ndarray, kind: str) -> str | None:
    """Why a map cannot be converted, by the README's rules, from the values alone:
    every pixel a hole; a metric map with no finite distance, or one distance only (and
    no sky at infinity to be the far plane); a disparity map all zero. None: it converts."""
    valid = ~hole_mask(image(values), DepthSpec(kind=kind))
    if not valid.any():
        return "no valid pixels"
    kept = values[valid].astype(np.float64)
    finite = kept[np.isfinite(kept)]
    if kind == "metric" and finite.size == 0:
        return "infinitely far everywhere"
    if kind == "metric" and finite.size == kept.size and finite.min() == finite.max():
        return "metric depth is constant"
    if kind == "disparity" and not kept.any():
        return "all zero"
    return None


@settings(max_examples=150, deadline=None)
@given(data=st.data(), kind=st.sampled_from(["nearness", "farness", "metric"]))
def test_property_output_in_unit_range_or_nan(data, kind):
    values = data.draw(depth_maps(kind))
    depth = image(values)
    spec = DepthSpec(kind=kind)
    reason = refused_because(values, kind)
    if reason is not None:  # refused, never garbage
        with pytest.raises(InputError, match=reason):
            to_nearness(depth, spec)
        event("refused")
        return
    out = to_nearness(depth, spec).nearness
    event("converted")
    assert out.shape == values.shape and out.dtype == np.float32
    finite = ~np.isnan(out)
    assert ((out[finite] >= 0) & (out[finite] <= 1)).all()
    np.testing.assert_array_equal(finite, ~hole_mask(depth, spec))


@settings(max_examples=100, deadline=None)
@given(values=depth_maps("disparity"))
def test_property_disparity_within_unit_magnitude(values):
    reason = refused_because(values, "disparity")
    if reason is not None:
        with pytest.raises(InputError, match=reason):
            to_nearness(image(values), DepthSpec(kind="disparity"))
        event("refused")
        return
    out = to_nearness(image(values), DepthSpec(kind="disparity"))
    event("converted")
    finite = out.nearness[~np.isnan(out.nearness)]
    assert np.abs(finite).max() == pytest.approx(1.0)
    assert out.max_disparity is not None and out.max_disparity > 0


# --------------------------------------------------------------------------- resampling


def reference_resample(src: np.ndarray, height: int, width: int) -> np.ndarray:
    """Per-pixel loop of the documented method: the oracle for the vectorised one."""
    h, w = src.shape
    out = np.empty((height, width), np.float32)
    for j in range(height):
        sy = min(max((j + 0.5) * h / height - 0.5, 0.0), h - 1)
        y0 = int(np.floor(sy))
        y1 = min(y0 + 1, h - 1)
        fy = sy - y0
        for i in range(width):
            sx = min(max((i + 0.5) * w / width - 0.5, 0.0), w - 1)
            x0 = int(np.floor(sx))
            x1 = min(x0 + 1, w - 1)
            fx = sx - x0
            taps = [src[y0, x0], src[y0, x1], src[y1, x0], src[y1, x1]]
            if any(np.isnan(t) for t in taps):
                out[j, i] = src[y1 if fy >= 0.5 else y0, x1 if fx >= 0.5 else x0]
            else:
                top = taps[0] * (1 - fx) + taps[1] * fx
                bottom = taps[2] * (1 - fx) + taps[3] * fx
                out[j, i] = top * (1 - fy) + bottom * fy
    return out


def linear(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    return 0.1 + 0.02 * xs[None, :] + 0.03 * ys[:, None]


def centre_coords(src: int, dst: int) -> np.ndarray:
    return np.clip((np.arange(dst) + 0.5) * src / dst - 0.5, 0, src - 1)


@pytest.mark.parametrize(
    ("h", "w", "height", "width"), [(9, 16, 27, 48), (18, 32, 9, 16), (10, 10, 13, 13)]
)
def test_resample_reproduces_linear_ramp(h, w, height, width):
    src = linear(np.arange(w, dtype=float), np.arange(h, dtype=float)).astype(np.float32)
    out = resample_nearness(src, height, width, "depth.png")
    assert out.shape == (height, width) and out.dtype == np.float32
    # Bilinear reproduces a linear function; at the borders the coordinate is
    # clamped, so the expected value is the ramp at the clamped coordinate.
    expected = linear(centre_coords(w, width), centre_coords(h, height))
    np.testing.assert_allclose(out, expected, atol=1e-5)


def test_resample_interior_of_2x_upsample_is_midpoints():
    src = np.float32([[0, 1, 2, 3]] * 2)
    out = resample_nearness(src, 4, 8, "depth.png")
    # source x of the output centres: -0.25 (clamped to 0), 0.25, 0.75, ..., 3.25 (clamped to 3)
    np.testing.assert_allclose(out[0], [0, 0.25, 0.75, 1.25, 1.75, 2.25, 2.75, 3], atol=1e-6)


def test_resample_same_size_is_a_copy():
    src = np.random.default_rng(1).random((5, 7)).astype(np.float32)
    src[2, 3] = np.nan
    out = resample_nearness(src, 5, 7, "depth.png")
    np.testing.assert_array_equal(out, src)
    assert out is not src


def test_resample_hole_takes_nearest_tap():
    src = np.float32(
        [[0.0, 0.2, 0.4, 0.6], [0.1, np.nan, 0.5, 0.7], [0.2, 0.4, 0.6, 0.8], [0.3, 0.5, 0.7, 0.9]]
    )
    out = resample_nearness(src, 8, 8, "depth.png")
    # out (2, 2) maps to source (0.75, 0.75): taps (0,0),(0,1),(1,0),(1,1) include
    # the hole and the nearest tap is the hole itself -> NaN
    assert np.isnan(out[2, 2])
    # out (1, 1) maps to (0.25, 0.25): nearest tap is (0, 0) = 0.0
    assert out[1, 1] == 0.0
    # out (1, 4) maps to (x 1.75, y 0.25): taps include the hole at (1,1), nearest is (0, 2)
    assert out[1, 4] == np.float32(0.4)
    # far from the hole: plain bilinear, no NaN, matches the oracle everywhere
    assert not np.isnan(out[5:, 5:]).any()
    np.testing.assert_array_equal(np.isnan(out), np.isnan(reference_resample(src, 8, 8)))
    np.testing.assert_allclose(out, reference_resample(src, 8, 8), atol=1e-6)


@pytest.mark.parametrize("seed", range(4))
def test_resample_matches_reference_with_random_holes(seed):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(3, 12, size=2)
    scale = rng.choice([0.5, 1.5, 2.0, 3.0])
    height, width = max(1, int(round(h * scale))), max(1, int(round(w * scale)))
    if abs(w / h - width / height) / (width / height) > 0.01:
        height, width = int(h * 2), int(w * 2)
    src = rng.random((h, w)).astype(np.float32)
    src[rng.random((h, w)) < 0.2] = np.nan
    out = resample_nearness(src, height, width, "depth.png")
    expected = reference_resample(src, height, width)
    np.testing.assert_array_equal(np.isnan(out), np.isnan(expected))
    np.testing.assert_allclose(out, expected, atol=1e-6)


def test_resample_aspect_mismatch_is_error():
    with pytest.raises(
        InputError,
        match=r"^depth\.png: depth is 640x480, aspect 1\.333 differs from colour 1920x1080",
    ):
        resample_nearness(np.zeros((480, 640), np.float32), 1080, 1920, "depth.png")


def test_resample_tolerates_rounding_of_aspect():
    # 640x361 vs 1920x1080: 0.3% off, typical of estimators that round sizes
    out = resample_nearness(np.zeros((361, 640), np.float32), 1080, 1920, "depth.png")
    assert out.shape == (1080, 1920)


@pytest.mark.parametrize("kind", DEPTH_KINDS)
def test_map_without_holes_converts_like_the_masked_path(kind: str) -> None:
    # A map without holes takes a path with no masked gather and scatter; one
    # hole at a pixel that is neither the nearest nor the farthest leaves the
    # data's range, and so every other pixel's value, as it was.
    rng = np.random.default_rng(7)
    codes = rng.integers(1, 65535, size=(48, 64)).astype(np.float32)
    codes[0, 0], codes[0, 1] = 1.0, 65534.0  # the extremes, kept valid
    whole = convert(codes, 65535, kind=kind)
    holed = codes.copy()
    holed[20, 30] = np.nan
    masked = convert(holed, 65535, kind=kind)
    assert np.isnan(masked.nearness[20, 30]) and not np.isnan(whole.nearness).any()
    keep = ~np.isnan(masked.nearness)
    assert whole.nearness.dtype == np.float32 and whole.nearness.shape == codes.shape
    assert whole.nearness[keep].tobytes() == masked.nearness[keep].tobytes()
    assert whole.max_disparity == masked.max_disparity


def test_a_depth_map_of_another_size_is_resampled_onto_the_colour(tmp_path) -> None:  # noqa: ANN001
    # load_frame end to end: a half-size depth PNG comes out as resample_nearness makes
    # it of the same map, row 0 still the top (an asymmetric ramp shows a flip).
    from renderer import io
    from renderer.depth import DepthSpec, resample_nearness
    from renderer.loading import load_frame

    small = np.add.outer(np.linspace(0.1, 0.4, 18), np.linspace(0.0, 0.5, 32)).astype(np.float32)
    io.write_image(tmp_path / "d.png", small, 16)
    io.write_image(tmp_path / "c.png", np.zeros((36, 64, 3), np.uint8))
    loaded = load_frame(tmp_path / "c.png", tmp_path / "d.png", spec=DepthSpec())
    codes = io.read_depth(tmp_path / "d.png").values.astype(np.float32) / 65535
    expected = resample_nearness(codes, 36, 64, "depth")
    assert loaded.frame.nearness.shape == (36, 64)
    np.testing.assert_allclose(loaded.frame.nearness, expected, atol=1e-6)
    assert loaded.frame.nearness[0, 0] < loaded.frame.nearness[-1, 0]  # top row is the top
    assert loaded.frame.nearness[0, 0] < loaded.frame.nearness[0, -1]
