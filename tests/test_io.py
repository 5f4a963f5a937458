"""Reading colour/depth/packed images and atomic writing (renderer.io)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import OpenEXR
import OpenImageIO as oiio
import pytest

from renderer import io
from renderer.errors import InputError

RNG = np.random.default_rng(1234)


def oiio_write(path: Path, pixels: np.ndarray, sample: str) -> Path:
    """Write with OIIO directly (not through renderer.io), for test inputs."""
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    out = oiio.ImageOutput.create(str(path))
    assert out is not None
    assert out.open(
        str(path), oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], sample)
    )
    assert out.write_image(np.ascontiguousarray(pixels))
    out.close()
    return path


def exr_write(path: Path, channels: dict[str, np.ndarray]) -> Path:
    """Write an EXR with the given channel names through the OpenEXR bindings."""
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    # The bindings ignore numpy strides: views such as rgb[..., 0] must be copied.
    contiguous = {name: np.ascontiguousarray(data) for name, data in channels.items()}
    OpenEXR.File(header, contiguous).write(str(path))
    return path


def rand_u8(*shape: int) -> np.ndarray:
    return RNG.integers(0, 256, size=shape, dtype=np.uint8)


def rand_u16(*shape: int) -> np.ndarray:
    return RNG.integers(0, 65536, size=shape, dtype=np.uint16)


# --------------------------------------------------------------------------- colour round trips


@pytest.mark.parametrize("ext", [".png", ".tif", ".tiff"])
@pytest.mark.parametrize("make", [rand_u8, rand_u16])
def test_integer_round_trip_is_exact(tmp_path, ext, make):
    img = make(7, 11, 3)
    path = io.write_image(tmp_path / f"c{ext}", img)
    assert path == tmp_path / f"c{ext}"
    back = io.read_color(path)
    assert back.dtype == img.dtype
    np.testing.assert_array_equal(back, img)


def test_exr_half_round_trip(tmp_path):
    img = (RNG.integers(0, 1025, size=(6, 5, 3)) / 1024).astype(np.float32)  # exact in half
    back = io.read_color(io.write_image(tmp_path / "c.exr", img))
    assert back.dtype == np.float32
    np.testing.assert_array_equal(back, img)


def test_pfm_rows_are_read_from_the_bottom_up_and_its_scale_applied(tmp_path, write_pfm):
    ramp = np.arange(12, dtype=np.float32).reshape(3, 4)
    ramp[0, 0] = np.inf  # Middlebury's unknown disparity
    little = io.read_depth(write_pfm(tmp_path / "disp0.pfm", ramp))
    np.testing.assert_array_equal(little.values, ramp)  # row 0 is the top, inf kept
    assert little.integer_max is None
    big = io.read_depth(write_pfm(tmp_path / "big.pfm", ramp, scale=2.0))
    np.testing.assert_array_equal(big.values, 2.0 * ramp)  # the samples times |scale|
    rgb = RNG.random((5, 7, 3), dtype=np.float32)
    np.testing.assert_array_equal(io.read_color(write_pfm(tmp_path / "c.pfm", rgb)), rgb)


def test_pfm_truncated_and_the_other_pnm_kinds_are_refused(tmp_path, write_pfm):
    whole = write_pfm(tmp_path / "whole.pfm", np.ones((6, 6), np.float32)).read_bytes()
    cut = tmp_path / "cut.pfm"
    cut.write_bytes(whole[: len(whole) // 2])
    with pytest.raises(InputError, match=r"cut\.pfm: cannot read image .*truncated"):
        io.read_depth(cut)
    grey = tmp_path / "grey.pgm"
    grey.write_bytes(b"P5\n2 2\n255\n\x01\x02\x03\x04")
    with pytest.raises(InputError, match=r"grey\.pgm: unsupported image format PPM/PGM/PBM"):
        io.read_depth(grey)


def test_exr_float_round_trip_keeps_out_of_range_values(tmp_path):
    img = (RNG.standard_normal((6, 5, 3)) * 10).astype(np.float32)
    back = io.read_color(io.write_image(tmp_path / "c.exr", img, bit_depth=32))
    np.testing.assert_array_equal(back, img)


def test_float_to_png_is_clipped_and_rounded(tmp_path):
    v = np.float32([0.0, 0.5, 1.0, 1.7, -0.2, 0.1, np.nan, 1 / 255 * 0.49])
    img = np.repeat(v[None, :, None], 3, axis=2)
    back8 = io.read_color(io.write_image(tmp_path / "f8.png", img, bit_depth=8))
    np.testing.assert_array_equal(back8[0, :, 0], [0, 128, 255, 255, 0, 26, 0, 0])
    back16 = io.read_color(io.write_image(tmp_path / "f16.png", img))  # default 16 for float
    assert back16.dtype == np.uint16
    np.testing.assert_array_equal(back16[0, :, 0], np.rint(np.clip(np.nan_to_num(v), 0, 1) * 65535))


def test_bit_depth_conversion_between_integers(tmp_path):
    img = np.uint8([[0, 1, 128, 255]])
    back = io.read_color(io.write_image(tmp_path / "up.png", img, bit_depth=16))
    np.testing.assert_array_equal(back[0, :, 0], np.uint16([0, 257, 128 * 257, 65535]))
    img16 = np.uint16([[0, 128, 129, 65535]])
    back = io.read_color(io.write_image(tmp_path / "down.tif", img16, bit_depth=8))
    np.testing.assert_array_equal(back[0, :, 0], [0, 0, 1, 255])


def test_jpeg_reads_as_uint8_rgb(tmp_path):
    img = np.zeros((16, 16, 3), np.uint8)
    img[..., 0], img[..., 1], img[..., 2] = 200, 100, 50  # flat: JPEG is near-exact
    back = io.read_color(io.write_image(tmp_path / "c.jpg", img))
    assert back.shape == (16, 16, 3) and back.dtype == np.uint8
    assert np.abs(back.astype(int) - img).max() <= 3


# --------------------------------------------------------------------------- channel handling


def test_grey_repeated_to_rgb(tmp_path):
    grey = rand_u8(5, 6)
    back = io.read_color(io.write_image(tmp_path / "g.png", grey))
    assert back.shape == (5, 6, 3)
    for c in range(3):
        np.testing.assert_array_equal(back[..., c], grey)


def test_grey_alpha_uses_grey(tmp_path):
    img = np.dstack([rand_u8(5, 6), np.full((5, 6), 7, np.uint8)])
    back = io.read_color(io.write_image(tmp_path / "ga.png", img))
    np.testing.assert_array_equal(back, np.repeat(img[..., :1], 3, axis=2))


@pytest.mark.parametrize(
    ("ext", "img"),
    [
        (".png", rand_u8(5, 6, 4)),
        (".tif", rand_u16(5, 6, 4)),
        (".exr", (RNG.integers(0, 1025, size=(5, 6, 4)) / 1024).astype(np.float32)),
    ],
)
def test_rgba_drops_alpha_and_keeps_colour(tmp_path, ext, img):
    # Low alpha: colour must come back as stored, not premultiplied or divided.
    img = img.copy()
    img[..., 3] = img[..., 3] // 8 if img.dtype != np.float32 else img[..., 3] / 8
    back = io.read_color(io.write_image(tmp_path / f"rgba{ext}", img))
    np.testing.assert_array_equal(back, img[..., :3])


def test_five_channels_is_error(tmp_path):
    path = oiio_write(tmp_path / "five.tif", rand_u8(4, 4, 5), "uint8")
    with pytest.raises(InputError, match=r"five\.tif: image has 5 channels"):
        io.read_color(path)


def test_uint32_becomes_16_bit_codes(tmp_path):
    """Integer codes stay codes (sRGB under auto), as 8- and 16-bit files' do."""
    img = np.uint32([[[0], [2**31], [2**32 - 1]]])
    path = oiio_write(tmp_path / "u32.tif", img, "uint")
    back = io.read_color(path)
    assert back.dtype == np.uint16 and back.shape == (1, 3, 3)
    np.testing.assert_array_equal(back[0, :, 0], [0, 32768, 65535])


def test_exr_colour_picks_rgb_by_name(tmp_path):
    rgb = RNG.random((4, 5, 3)).astype(np.float32)
    path = exr_write(
        tmp_path / "rgbz.exr",
        {"RGB": rgb, "A": np.ones((4, 5), np.float32), "Z": np.ones((4, 5), np.float32) * 9},
    )
    np.testing.assert_array_equal(io.read_color(path), rgb)


# --------------------------------------------------------------------------- depth


def test_depth_8bit_grey_png(tmp_path):
    codes = rand_u8(4, 6)
    depth = io.read_depth(io.write_image(tmp_path / "d.png", codes))
    assert depth.integer_max == 255 and depth.values.dtype == np.float32
    np.testing.assert_array_equal(depth.values, codes)
    assert depth.source == str(tmp_path / "d.png")


def test_depth_16bit_tiff_codes_exact(tmp_path):
    codes = rand_u16(4, 6)
    depth = io.read_depth(io.write_image(tmp_path / "d.tif", codes))
    assert depth.integer_max == 65535
    np.testing.assert_array_equal(depth.values, codes.astype(np.float32))


def test_depth_float_tiff_and_exr(tmp_path):
    z = (RNG.random((4, 6)) * 50).astype(np.float32)
    z[0, 0] = np.nan
    for name in ("d.tif", "d.exr"):
        depth = io.read_depth(io.write_image(tmp_path / name, z, bit_depth=32))
        assert depth.integer_max is None
        np.testing.assert_array_equal(depth.values, z)


@pytest.mark.parametrize("name", ["Z", "depth.Z"])
def test_depth_exr_channel_found_by_name(tmp_path, name):
    z = (RNG.random((3, 4)) * 10 + 1).astype(np.float32)
    rgb = RNG.random((3, 4, 3)).astype(np.float32)
    path = exr_write(
        tmp_path / "render.exr", {"R": rgb[..., 0], "G": rgb[..., 1], "B": rgb[..., 2], name: z}
    )
    np.testing.assert_array_equal(io.read_depth(path).values, z)
    np.testing.assert_array_equal(io.read_depth(path, channel=name).values, z)
    np.testing.assert_array_equal(io.read_depth(path, channel="G").values, rgb[..., 1])


def test_depth_exr_prefers_z_over_layered_and_y(tmp_path):
    ones = np.ones((2, 2), np.float32)
    path = exr_write(tmp_path / "m.exr", {"Y": ones, "left.Z": ones * 2, "Z": ones * 3})
    assert io.read_depth(path).values[0, 0] == 3
    path = exr_write(tmp_path / "y.exr", {"Y": ones * 4, "R": ones * 5})
    assert io.read_depth(path).values[0, 0] == 4


def test_depth_exr_ambiguous_or_unknown_channels(tmp_path):
    ones = np.ones((2, 2), np.float32)
    path = exr_write(tmp_path / "two.exr", {"left.Z": ones, "right.Z": ones})
    with pytest.raises(
        InputError,
        match=r"two\.exr: several depth channels \(left\.Z, right\.Z\); name one with --depth-channel",
    ):
        io.read_depth(path)
    path = exr_write(tmp_path / "odd.exr", {"foo": ones, "bar": ones})
    with pytest.raises(
        InputError, match=r"odd\.exr: no depth channel .*channels present: bar, foo"
    ):
        io.read_depth(path)


def test_depth_unknown_channel_lists_present(tmp_path):
    path = exr_write(tmp_path / "z.exr", {"Z": np.ones((2, 2), np.float32)})
    with pytest.raises(InputError, match=r"z\.exr: no channel 'depth\.Z'; channels present: Z$"):
        io.read_depth(path, channel="depth.Z")


def test_depth_grey_stored_as_rgb_accepted(tmp_path):
    grey = rand_u8(4, 5)
    path = io.write_image(
        tmp_path / "rgb.png", np.dstack([grey, grey, grey, np.full_like(grey, 255)])
    )
    np.testing.assert_array_equal(io.read_depth(path).values, grey)


def test_depth_differing_rgb_is_error(tmp_path):
    img = rand_u8(4, 5, 3)
    img[0, 0] = (1, 2, 3)
    path = io.write_image(tmp_path / "colour.png", img)
    with pytest.raises(
        InputError,
        match=r"colour\.png: depth has 3 differing channels; expected a grey image"
        r", or name a channel with --depth-channel$",
    ):
        io.read_depth(path)
    np.testing.assert_array_equal(io.read_depth(path, channel="B").values, img[..., 2])


def test_depth_colour_exr_refused_grey_exr_accepted(tmp_path):
    """An EXR's R is its depth only where G and B repeat it, as for a PNG or TIFF."""
    rgb = RNG.random((4, 5, 3)).astype(np.float32)
    path = exr_write(tmp_path / "beauty.exr", {c: rgb[..., i] for i, c in enumerate("RGB")})
    with pytest.raises(InputError, match=r"beauty\.exr: depth has 3 differing channels"):
        io.read_depth(path)
    np.testing.assert_array_equal(io.read_depth(path, channel="G").values, rgb[..., 1])
    grey = rgb[..., 0]
    path = exr_write(tmp_path / "grey.exr", {c: grey for c in "RGB"})
    np.testing.assert_array_equal(io.read_depth(path).values, grey)
    path = exr_write(tmp_path / "rg.exr", {"R": grey, "G": grey})
    with pytest.raises(InputError, match=r"rg\.exr: no depth channel \(Z, \*\.Z or Y\)"):
        io.read_depth(path)


def exr_parts_write(path: Path, parts: list[tuple[str, dict[str, np.ndarray]]]) -> Path:
    """A multi-part EXR (OIIO: one subimage a part), each part float channels by name."""
    specs = []
    for name, channels in parts:
        height, width = next(iter(channels.values())).shape
        spec = oiio.ImageSpec(width, height, len(channels), "float")
        spec.channelnames = tuple(channels)
        spec.attribute("name", name)
        specs.append(spec)
    out = oiio.ImageOutput.create(str(path))
    assert out is not None and out.open(str(path), tuple(specs))
    for index, (_, channels) in enumerate(parts):
        if index:
            assert out.open(str(path), specs[index], "AppendSubimage")
        assert out.write_image(np.ascontiguousarray(np.dstack(list(channels.values()))))
    out.close()
    return path


def test_depth_from_the_part_of_a_multipart_exr_that_holds_it(tmp_path):
    colour = RNG.random((4, 5)).astype(np.float32)
    depth = RNG.random((4, 5)).astype(np.float32)
    path = exr_parts_write(
        tmp_path / "mp.exr",
        [("rgba", {"R": colour, "G": colour, "B": colour}), ("depth", {"Z": depth})],
    )
    np.testing.assert_array_equal(io.read_depth(path).values, depth)
    np.testing.assert_array_equal(io.read_depth(path, channel="Z").values, depth)
    np.testing.assert_array_equal(io.read_color(path)[..., 0], colour)  # the first part
    with pytest.raises(
        InputError, match=r"no channel 'depth\.Z'; channels present: part 0: R, G, B; part 1: Z$"
    ):
        io.read_depth(path, channel="depth.Z")
    # The first part is the colour: never its R for depth, even grey.
    path = exr_parts_write(
        tmp_path / "two.exr",
        [("rgba", {"R": colour, "G": colour, "B": colour}), ("normals", {"N": depth})],
    )
    with pytest.raises(
        InputError,
        match=r"two\.exr: no depth channel \(Z or \*\.Z\) in any of its 2 parts "
        r"\(part 0: R, G, B; part 1: N\); name one with --depth-channel",
    ):
        io.read_depth(path)


def exr_windowed(path: Path, pixels: np.ndarray, data: tuple[int, int], display: tuple) -> Path:
    """An EXR of ``pixels`` (H, W, C) at data window origin ``data`` (x, y) inside the
    display window ``display`` (x, y, width, height)."""
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], "float")
    spec.x, spec.y = data
    spec.full_x, spec.full_y, spec.full_width, spec.full_height = display
    out = oiio.ImageOutput.create(str(path))
    assert out is not None and out.open(str(path), spec)
    assert out.write_image(np.ascontiguousarray(pixels))
    out.close()
    return path


def test_exr_cropped_data_window_refused(tmp_path):
    """A compositor's bounding box read alone would put its pixels elsewhere in the frame."""
    box = RNG.random((18, 32, 3)).astype(np.float32)
    path = exr_windowed(tmp_path / "bbox.exr", box, (16, 9), (0, 0, 64, 36))
    message = (
        r"bbox\.exr: its data window \(32x18 at 16,9\) leaves out part of its display "
        r"window, the picture \(64x36 at 0,0\)"
    )
    for reader in (io.read_color, io.read_depth, io.image_size):
        with pytest.raises(InputError, match=message):
            reader(path)


def test_exr_overscan_is_cut_to_the_display_window(tmp_path):
    data = RNG.random((40, 70, 1)).astype(np.float32)
    path = exr_windowed(tmp_path / "over.exr", data, (-3, -2), (0, 0, 64, 36))
    picture = data[2:38, 3:67, 0]
    assert io.image_size(path) == (64, 36)
    np.testing.assert_array_equal(io.read_depth(path).values, picture)
    np.testing.assert_array_equal(io.read_color(path)[..., 1], picture)


@pytest.mark.parametrize("orientation", range(1, 9))
def test_a_picture_stored_turned_is_read_upright(tmp_path, orientation):
    """EXIF/TIFF orientation, as every viewer applies it (the tag's own definitions)."""
    upright = rand_u8(4, 6, 3)  # as a viewer shows it
    stored = {  # how a camera stores that picture for each orientation
        1: upright,
        2: upright[:, ::-1],
        3: upright[::-1, ::-1],
        4: upright[::-1],
        5: upright.transpose(1, 0, 2),
        6: np.rot90(upright, 1),
        7: upright[::-1, ::-1].transpose(1, 0, 2),
        8: np.rot90(upright, -1),
    }[orientation]
    path = tmp_path / "turned.tif"
    spec = oiio.ImageSpec(stored.shape[1], stored.shape[0], 3, "uint8")
    spec.attribute("Orientation", orientation)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(np.ascontiguousarray(stored))
    out.close()
    np.testing.assert_array_equal(io.read_color(path), upright)
    assert io.image_size(path) == (6, 4)


def test_exr_colour_that_is_not_rgb_is_refused(tmp_path):
    half = np.full((2, 3), 0.5, np.float32)
    chroma = exr_write(tmp_path / "yc.exr", {"Y": half, "RY": half * 0, "BY": half * 0})
    with pytest.raises(InputError, match=r"yc\.exr: a luminance/chroma EXR \(Y, BY, RY\)"):
        io.read_color(chroma)
    depth = exr_write(tmp_path / "z.exr", {"Z": half})
    with pytest.raises(InputError, match=r"z\.exr: holds depth only \(Z\), no colour"):
        io.read_color(depth)
    assert io.read_depth(depth).values[0, 0] == 0.5
    grey = exr_write(tmp_path / "y.exr", {"Y": half})
    np.testing.assert_array_equal(io.read_color(grey), np.full((2, 3, 3), 0.5, np.float32))


def test_depth_uint32_refused(tmp_path):
    path = oiio_write(tmp_path / "d32.tif", np.uint32([[1, 2]]), "uint")
    with pytest.raises(InputError, match=r"d32\.tif: depth samples are uint32"):
        io.read_depth(path)


# --------------------------------------------------------------------------- packed 2D+Z


def test_packed_split(tmp_path):
    colour = rand_u8(6, 8, 3)
    # Grey with channels a few codes apart, as after lossy coding.
    tint = np.random.default_rng(3).integers(-6, 7, (6, 8, 3))
    depth = np.clip(np.dstack([rand_u8(6, 8)] * 3).astype(int) + tint, 0, 255).astype(np.uint8)
    path = io.write_image(tmp_path / "packed.png", np.concatenate([colour, depth], axis=1))
    got_colour, got_depth = io.read_packed(path, "full")
    np.testing.assert_array_equal(got_colour, colour)
    assert got_colour.flags.c_contiguous
    assert got_depth.integer_max == 255
    np.testing.assert_allclose(got_depth.values, depth.astype(np.float64).mean(axis=2), atol=1e-5)


def test_packed_16bit_grey_depth_exact(tmp_path):
    colour = rand_u16(4, 4, 3)
    grey = rand_u16(4, 4)
    frame = np.concatenate([colour, np.dstack([grey] * 3)], axis=1)
    got_colour, got_depth = io.read_packed(io.write_image(tmp_path / "p16.tif", frame), "full")
    np.testing.assert_array_equal(got_colour, colour)
    assert got_depth.integer_max == 65535
    np.testing.assert_array_equal(got_depth.values, grey.astype(np.float32))


def test_squeezed_halves_are_widened_back(tmp_path):
    """2D+Z as WOWvx defines it (the default): each half the picture at half its width,
    widened back to the frame's full width pixel for pixel (a colour edge stays on its
    depth edge), in the file's own bit depth."""
    colour = np.array([[[0, 100, 200], [200, 40, 0]]], np.uint16).repeat(3, axis=0)
    grey = np.array([[1000, 3000]], np.uint16).repeat(3, axis=0)
    frame = np.concatenate([colour, np.dstack([grey] * 3)], axis=1)
    wide, depth = io.read_packed(io.write_image(tmp_path / "z.tif", frame))
    assert wide.shape == (3, 4, 3) and wide.dtype == np.uint16
    np.testing.assert_array_equal(wide[1], colour[1, [0, 0, 1, 1]])
    np.testing.assert_array_equal(depth.values[1], [1000, 1000, 3000, 3000])
    assert depth.integer_max == 65535


def test_a_stereo_pair_is_not_taken_for_2dz(tmp_path):
    left, right = rand_u8(6, 8, 3), rand_u8(6, 8, 3)  # side-by-side stereo: colour both sides
    path = io.write_image(tmp_path / "sbs.png", np.concatenate([left, right], axis=1))
    with pytest.raises(InputError, match=r"sbs\.png: the depth half \(right\) is in colour"):
        io.read_packed(path)


def test_packed_odd_width_is_error(tmp_path):
    path = io.write_image(tmp_path / "odd.png", rand_u8(4, 7, 3))
    with pytest.raises(InputError, match=r"odd\.png: packed 2D\+Z frame has odd width 7"):
        io.read_packed(path)


# --------------------------------------------------------------------------- bad inputs

READERS = [io.read_color, io.read_depth, io.read_packed, io.image_size]


def truncated_png(tmp_path: Path) -> Path:
    good = io.write_image(tmp_path / "good.png", rand_u8(64, 64, 3))
    data = good.read_bytes()
    bad = tmp_path / "truncated.png"
    bad.write_bytes(data[: len(data) // 2])  # header intact, pixel data cut
    return bad


@pytest.mark.parametrize("reader", READERS)
def test_missing_file(tmp_path, reader):
    with pytest.raises(InputError, match=r"nope\.png: no such file$"):
        reader(tmp_path / "nope.png")


@pytest.mark.parametrize("reader", READERS)
def test_random_bytes(tmp_path, reader):
    path = tmp_path / "noise.png"
    path.write_bytes(np.random.default_rng(5).bytes(2000))
    with pytest.raises(
        InputError,
        match=r"noise\.png: cannot read image \(not a PNG/TIFF/JPEG/EXR/WebP/PFM file or truncated\)",
    ):
        reader(path)


@pytest.mark.parametrize("reader", READERS)
def test_zero_byte_file(tmp_path, reader):
    path = tmp_path / "empty.exr"
    path.write_bytes(b"")
    with pytest.raises(InputError, match=r"empty\.exr: file is empty \(0 bytes\)"):
        reader(path)


@pytest.mark.parametrize("reader", [io.read_color, io.read_depth, io.read_packed])
def test_truncated_png(tmp_path, reader):
    path = truncated_png(tmp_path)
    with pytest.raises(InputError, match=r"truncated\.png: cannot read image"):
        reader(path)


def test_truncated_exr(tmp_path):
    good = io.write_image(tmp_path / "good.exr", RNG.random((64, 64, 3)).astype(np.float32))
    bad = tmp_path / "cut.exr"
    bad.write_bytes(good.read_bytes()[:-200])
    with pytest.raises(InputError, match=r"cut\.exr: cannot read image"):
        io.read_color(bad)


def test_directory_is_not_an_image(tmp_path):
    with pytest.raises(InputError, match=r"is a directory"):
        io.read_color(tmp_path)


def test_other_formats_refused(tmp_path):
    path = oiio_write(tmp_path / "c.bmp", rand_u8(4, 4, 3), "uint8")
    with pytest.raises(InputError, match=r"c\.bmp: unsupported image format 'bmp'"):
        io.read_color(path)


def test_format_detected_from_content(tmp_path):
    img = rand_u8(3, 4, 3)
    path = io.write_image(tmp_path / "c.png", img).rename(tmp_path / "c.dat")
    np.testing.assert_array_equal(io.read_color(path), img)


def test_image_size_reads_header_only(tmp_path):
    assert io.image_size(io.write_image(tmp_path / "s.exr", np.zeros((3, 5), np.float32))) == (5, 3)
    # the pixel data of a truncated PNG is unreadable, its header is not
    assert io.image_size(truncated_png(tmp_path)) == (64, 64)


# --------------------------------------------------------------------------- writing


def test_write_leaves_no_temp_file(tmp_path):
    io.write_image(tmp_path / "out.png", rand_u8(4, 4, 3))
    io.write_image(tmp_path / "out.png", rand_u8(4, 4, 3))  # overwrite
    assert sorted(os.listdir(tmp_path)) == ["out.png"]


@pytest.mark.parametrize(
    ("name", "kwargs", "message"),
    [
        ("out.bmp", {}, r"unknown image extension '\.bmp'"),
        ("out", {}, r"unknown image extension '\(none\)'"),
        ("out.png", {"bit_depth": 32}, r"bit depth 32 is not supported for \.png files"),
        ("out.exr", {"bit_depth": 8}, r"bit depth 8 is not supported for \.exr files"),
        ("out.jpg", {"bit_depth": 16}, r"bit depth 16 is not supported"),
    ],
)
def test_write_rejects_bad_arguments(tmp_path, name, kwargs, message):
    with pytest.raises(InputError, match=rf"^{tmp_path / name}: {message}"):
        io.write_image(tmp_path / name, rand_u8(4, 4, 3), **kwargs)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.zeros((4, 4, 3), np.float64), "dtype float64"),
        (np.zeros((4, 4, 5), np.uint8), r"shape \(4, 4, 5\)"),
        (np.zeros((0, 4, 3), np.uint8), "zero size"),
        (np.zeros(4, np.uint8), r"shape \(4,\)"),
    ],
)
def test_write_rejects_bad_images(tmp_path, image, message):
    with pytest.raises(InputError, match=message):
        io.write_image(tmp_path / "out.png", image)
    assert os.listdir(tmp_path) == []


def test_write_jpeg_alpha_refused(tmp_path):
    with pytest.raises(InputError, match="JPEG stores 1 or 3 channels, got 4"):
        io.write_image(tmp_path / "out.jpg", rand_u8(4, 4, 4))


def test_write_missing_directory(tmp_path):
    target = tmp_path / "missing" / "out.png"
    with pytest.raises(InputError, match=rf"^{target}: directory .*missing does not exist"):
        io.write_image(target, rand_u8(4, 4, 3))
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("failing", ["replace", "fsync"])
def test_failure_keeps_existing_file_and_removes_temp(tmp_path, monkeypatch, failing):
    original = rand_u8(4, 4, 3)
    target = io.write_image(tmp_path / "out.png", original)
    before = target.read_bytes()

    def boom(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(io.os, failing, boom)
    with pytest.raises(
        InputError, match=rf"^{target}: cannot write image \(No space left on device\)"
    ):
        io.write_image(target, rand_u8(4, 4, 3))
    monkeypatch.undo()
    assert sorted(os.listdir(tmp_path)) == ["out.png"]
    assert target.read_bytes() == before


def test_oiio_write_failure_is_input_error(tmp_path, monkeypatch):
    target = tmp_path / "out.exr"
    real_create = oiio.ImageOutput.create

    class FailingOutput:
        """Opens the file, then fails mid-write like a full disk would."""

        def __init__(self, path):
            self.inner = real_create(path)

        def open(self, path, spec):
            return self.inner.open(path, spec)

        def write_image(self, pixels):
            return False

        def geterror(self):
            return "simulated write failure"

        def close(self):
            return self.inner.close()

    monkeypatch.setattr(io.oiio.ImageOutput, "create", FailingOutput)
    with pytest.raises(
        InputError, match=rf"^{target}: cannot write image \(simulated write failure\)$"
    ):
        io.write_image(target, np.zeros((2, 2), np.float32))
    monkeypatch.undo()
    assert os.listdir(tmp_path) == []


def test_constants():
    assert set(io.READ_EXTENSIONS) >= {".png", ".tif", ".tiff", ".jpg", ".jpeg", ".exr"}
    assert set(io.WRITE_EXTENSIONS) == {".png", ".tif", ".tiff", ".jpg", ".jpeg", ".exr"}


def test_a_packed_float_frame_with_infinite_depth_is_no_colour_half(tmp_path):
    depth = np.full((4, 6), 0.5, np.float32)
    depth[::2] = np.inf  # holes, as EXR writers mark them
    frame = np.concatenate([np.full((4, 6, 3), 0.25, np.float32), np.dstack([depth] * 3)], axis=1)
    path = io.write_image(tmp_path / "inf.exr", frame, 32)
    colour, got = io.read_packed(path)  # no warning (the suite turns warnings into errors)
    assert colour.shape == (4, 12, 3) and np.isinf(got.values[::2]).all()
    assert np.isfinite(got.values[1::2]).all()
