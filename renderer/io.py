"""Reading colour and depth images, packed 2D+Z frames; writing images atomically.

All pixel I/O goes through OpenImageIO (PNG, TIFF, JPEG, EXR; WebP and PFM read). EXR channel
names (``Z``, ``depth.Z``, ...) come from OIIO's ``spec.channelnames``, which
lists the channels of one part (subimage): colour is read from an EXR's first
part, depth from the part that holds it. An EXR's picture is its display
window; arrays have row 0 at the top.

Every problem with a user's file raises ``InputError`` whose one-line message
starts with the path; no OIIO or numpy exception escapes for bad input.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import OpenImageIO as oiio

from .color import recoded
from .depth import DepthImage
from .errors import InputError

# Extensions the project reads and writes. Reading detects the format from
# the file's content (OIIO), so a misnamed file still reads; a file in any
# other format OIIO knows (BMP, GIF, ...) is refused.
READ_EXTENSIONS: tuple[str, ...] = (
    ".png",
    ".tif",
    ".tiff",
    ".jpg",
    ".jpeg",
    ".exr",
    ".webp",
    ".pfm",
)
PNG_COMPRESSION_LEVEL = 1
PNG_FILTER_UP = 0x20
"""libpng's PNG_FILTER_UP bit, for OIIO's ``png:filter``."""
LOSSLESS_EXTENSIONS: tuple[str, ...] = (".png", ".tif", ".tiff", ".exr")
"""What woven images may be written as: lossy coding destroys the subpixel pattern."""
WRITE_EXTENSIONS: tuple[str, ...] = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".exr")

# OIIO format names accepted on read. WebP: Looking Glass's quilts; "pnm" for its
# float member PFM alone (Middlebury's disparity maps), not PPM/PGM.
_READ_FORMATS = ("png", "tiff", "jpeg", "openexr", "webp", "pnm")

_CORRUPT = "cannot read image (not a PNG/TIFF/JPEG/EXR/WebP/PFM file or truncated)"


# --------------------------------------------------------------------------- reading


def _error_text(source: object) -> str:
    """``source.geterror()`` (OIIO module, ImageInput or ImageOutput), never raising.

    A damaged file can leave bytes in OIIO's message that are not UTF-8, and
    the binding then raises UnicodeDecodeError instead of returning it.
    """
    try:
        return str(source.geterror())  # type: ignore[attr-defined]
    except UnicodeDecodeError:
        return "unreadable data (OIIO's message is not text)"


def _first_line(message: str) -> str:
    return message.strip().splitlines()[0] if message.strip() else ""


def _corrupt(path: str | os.PathLike[str], detail: str = "") -> InputError:
    detail = _first_line(detail)
    return InputError(f"{path}: {_CORRUPT}" + (f": {detail}" if detail else ""))


def _open(path: str | os.PathLike[str]) -> oiio.ImageInput:
    """Open ``path`` for reading; InputError if missing, empty, unreadable or not an image.

    Only PNG, TIFF, JPEG, EXR, WebP and PFM are accepted (detected from the content).
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"{path}: no such file")
    if p.is_dir():
        raise InputError(f"{path}: is a directory, not an image file")
    try:
        size = p.stat().st_size
    except OSError as exc:
        raise InputError(f"{path}: cannot access file ({exc.strerror})") from None
    if size == 0:
        raise InputError(f"{path}: file is empty (0 bytes)")
    if not os.access(p, os.R_OK):
        raise InputError(f"{path}: permission denied")
    _error_text(oiio)  # clear stale global errors so the message below is ours
    # Keep PNG/TIFF colour as stored: by default OIIO premultiplies by alpha
    # on read, which would darken the colour of a (partly) transparent pixel.
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    # PFM stores its bottom row first (netpbm's and Debevec's descriptions, and
    # Middlebury's maps): turned upright, as row 0 is the top everywhere here.
    # Named, not left to OIIO's default, which differs with and without a config.
    config.attribute("pnm:pfmflip", 1)
    inp = oiio.ImageInput.open(str(p), config)
    if inp is None:
        raise _corrupt(path, _error_text(oiio))
    fmt = inp.format_name()
    spec = inp.spec()
    problem = None
    if fmt not in _READ_FORMATS or (fmt == "pnm" and spec.format != oiio.FLOAT):
        kind = "PPM/PGM/PBM" if fmt == "pnm" else repr(fmt)
        problem = f"unsupported image format {kind} (expected PNG, TIFF, JPEG, EXR, WebP or PFM)"
    elif spec.deep:
        problem = "deep EXR images are not supported"
    elif spec.width <= 0 or spec.height <= 0 or spec.nchannels <= 0:
        problem = f"image has zero size ({spec.width}x{spec.height}, {spec.nchannels} channels)"
    elif fmt == "openexr":
        problem = _window_problem(spec)
    if problem:
        inp.close()
        raise InputError(f"{path}: {problem}")
    return inp


def _display_window(spec: oiio.ImageSpec) -> tuple[slice, slice] | None:
    """The rows and columns of an EXR's data window that its display window (the
    picture) covers, or None where the two are one. A data window may be larger
    (overscan: cut to the picture) but not smaller (see _window_problem)."""
    if spec.full_width <= 0 or spec.full_height <= 0:
        return None  # no display window recorded: the data is the picture
    data = (spec.x, spec.y, spec.width, spec.height)
    if data == (spec.full_x, spec.full_y, spec.full_width, spec.full_height):
        return None
    top, left = spec.full_y - spec.y, spec.full_x - spec.x
    return slice(top, top + spec.full_height), slice(left, left + spec.full_width)


def _window_problem(spec: oiio.ImageSpec) -> str | None:
    """Why an EXR's pixels cannot be its picture: a data window (a compositor's
    bounding box) that leaves part of the display window out. Reading the box
    alone would place it, and its depth, at another place of the frame."""
    window = _display_window(spec)
    if window is None:
        return None
    rows, columns = window
    if (
        rows.start >= 0
        and columns.start >= 0
        and rows.stop <= spec.height
        and (columns.stop <= spec.width)
    ):
        return None
    return (
        f"its data window ({spec.width}x{spec.height} at {spec.x},{spec.y}) leaves out part "
        f"of its display window, the picture ({spec.full_width}x{spec.full_height} at "
        f"{spec.full_x},{spec.full_y}); write it with the data window covering the picture"
    )


def _exr_parts(inp: oiio.ImageInput) -> list[list[str]]:
    """The channel names of every part (subimage) of an open EXR, in order."""
    parts: list[list[str]] = []
    while inp.seek_subimage(len(parts), 0):
        parts.append(list(inp.spec().channelnames))
    inp.seek_subimage(0, 0)
    return parts


def _png_has_end(path: Path) -> bool:
    """Whether a PNG holds its IEND chunk near its end: a truncated file (a download cut
    short) is refused before libpng decodes it and prints its own complaint."""
    size = path.stat().st_size
    tail = min(size, 64 * 1024)  # readers accept trailing bytes after IEND; allow some
    with open(path, "rb") as handle:
        handle.seek(size - tail)
        return b"IEND\xaeB`\x82" in handle.read(tail)


def _read_channels(
    inp: oiio.ImageInput,
    path: str | os.PathLike[str],
    chbegin: int,
    chend: int,
    subimage: int = 0,
) -> np.ndarray:
    """Decode channels [chbegin, chend) of a subimage (an EXR's part) as (H, W, C),
    native dtype, cut to the display window.

    OIIO can return a partially decoded image for a truncated file; it then
    reports an error, so any error counts as a corrupt file.
    """
    if subimage and not inp.seek_subimage(subimage, 0):
        raise _corrupt(path, f"no part {subimage}")
    spec = inp.spec()
    problem = _window_problem(spec) if inp.format_name() == "openexr" else None
    if problem:  # a later part's windows: the first part's were checked on opening
        raise InputError(f"{path}: part {subimage}: {problem}")
    if inp.format_name() == "png" and not _png_has_end(Path(path)):
        raise _corrupt(path, "truncated (no IEND chunk)")
    try:
        pixels = inp.read_image(subimage, 0, chbegin, chend, oiio.UNKNOWN)
    except Exception as exc:  # OIIO raises assorted types from its bindings
        raise _corrupt(path, str(exc)) from None
    error = _error_text(inp)
    if pixels is None or error:
        raise _corrupt(path, error or _error_text(oiio))
    pixels = np.asarray(pixels).reshape(spec.height, spec.width, chend - chbegin)
    window = _display_window(spec) if inp.format_name() == "openexr" else None
    if window is not None:  # overscan: the picture is the display window
        pixels = np.ascontiguousarray(pixels[window])
    return _upright(pixels, _orientation(spec))


def _orientation(spec: oiio.ImageSpec) -> int:
    """The file's EXIF/TIFF orientation, 1 (as stored) to 8; 1 where none or nonsense."""
    value = spec.get_int_attribute("Orientation", 1)
    return value if 1 <= value <= 8 else 1


def _upright(pixels: np.ndarray, orientation: int) -> np.ndarray:
    """``pixels`` (H, W, C) as a viewer shows them, for an EXIF orientation: a phone's
    picture stored sideways is rendered upright, as every viewer shows it."""
    if orientation == 1:
        return pixels
    turned = {
        2: lambda p: p[:, ::-1],  # mirrored left to right
        3: lambda p: p[::-1, ::-1],  # upside down
        4: lambda p: p[::-1],  # mirrored top to bottom
        5: lambda p: p.transpose(1, 0, 2),  # rows stored as columns
        6: lambda p: np.rot90(p, -1),  # stored a quarter turn anticlockwise
        7: lambda p: p[::-1, ::-1].transpose(1, 0, 2),
        8: lambda p: np.rot90(p, 1),  # stored a quarter turn clockwise
    }[orientation](pixels)
    return np.ascontiguousarray(turned)


def _normalise_dtype(pixels: np.ndarray, path: str | os.PathLike[str]) -> np.ndarray:
    """Keep uint8/uint16; half/double -> float32; other integers -> uint16 codes.

    Other integers are scaled by their type's maximum (OIIO's convention),
    negative values of signed types clipped to 0, and kept as integer codes:
    an integer file holds sRGB codes, as every integer image does here
    (renderer.color), where a float would be taken for linear light.
    """
    if pixels.dtype in (np.uint8, np.uint16, np.float32):
        return pixels
    if np.issubdtype(pixels.dtype, np.floating):
        return pixels.astype(np.float32)
    if np.issubdtype(pixels.dtype, np.integer):
        scaled = pixels.astype(np.float64) * (65535.0 / np.iinfo(pixels.dtype).max)
        return np.rint(np.clip(scaled, 0.0, 65535.0)).astype(np.uint16)
    raise InputError(f"{path}: unsupported sample type {pixels.dtype}")


def _rgb_indices(path: str | os.PathLike[str], fmt: str, names: list[str]) -> list[int]:
    """Channel indices that make an RGB image from a file's channels.

    1 channel -> repeated; 2 (grey + alpha) -> grey repeated; 3 -> as is;
    4 -> alpha dropped. EXR channels carry meaning by name, so an EXR with R, G
    and B channels uses those and ignores the rest (e.g. a Z channel).
    """
    if fmt == "openexr" and all(c in names for c in "RGB"):
        return [names.index(c) for c in "RGB"]
    if fmt == "openexr" and ("RY" in names or "BY" in names):
        raise InputError(
            f"{path}: a luminance/chroma EXR ({', '.join(names)}) is not read as colour; "
            "write it as R, G, B"
        )
    if fmt == "openexr" and all(name == "Z" or name.endswith(".Z") for name in names):
        raise InputError(
            f"{path}: holds depth only ({', '.join(names)}), no colour; give it as --depth"
        )
    count = len(names)
    if count in (1, 2):
        return [0, 0, 0]
    if count in (3, 4):
        return [0, 1, 2]
    raise InputError(
        f"{path}: image has {count} channels; expected 1 (grey), 2 (grey + alpha),"
        " 3 (RGB) or 4 (RGBA)"
    )


def _read_rgb(path: str | os.PathLike[str]) -> tuple[np.ndarray, oiio.ImageSpec]:
    """The whole image as (H, W, 3) in read_color's dtypes, plus its spec."""
    inp = _open(path)
    try:
        spec = inp.spec()
        names = list(spec.channelnames)
        indices = _rgb_indices(path, inp.format_name(), names)
        end = max(indices) + 1
        pixels = _read_channels(inp, path, 0, end)
    finally:
        inp.close()
    if indices == [0, 1, 2] and pixels.shape[2] == 3:
        rgb = pixels  # already RGB: a fancy-indexed copy of 1080p costs ~10 ms for nothing
    else:
        rgb = np.ascontiguousarray(pixels[:, :, indices])
    return _normalise_dtype(rgb, path), spec


def read_color(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a colour image as (H, W, 3), row 0 = top.

    dtype: uint8 for 8-bit files, uint16 for 16-bit files, float32 for half and
    float files (EXR, float TIFF; values as stored, linear for EXR). Other
    integer sample types (e.g. uint32 TIFF) become uint16 codes.
    Channels: grey is repeated to RGB, grey + alpha gives the grey repeated,
    RGBA drops alpha; an EXR's R, G, B channels are picked by name.
    """
    rgb, _ = _read_rgb(path)
    return rgb


def _depth_image(path: str | os.PathLike[str], values: np.ndarray) -> DepthImage:
    """Wrap raw depth samples (H, W) of the file's dtype as a DepthImage."""
    if values.dtype == np.uint8:
        integer_max: int | None = 255
    elif values.dtype == np.uint16:
        integer_max = 65535
    elif np.issubdtype(values.dtype, np.floating):
        integer_max = None
    else:
        # Codes of other integer types have no agreed meaning (and lose
        # precision in float32): refuse rather than guess.
        raise InputError(
            f"{path}: depth samples are {values.dtype};"
            " expected 8/16-bit unsigned integers or floats"
        )
    return DepthImage(
        values=np.ascontiguousarray(values, dtype=np.float32),
        integer_max=integer_max,
        source=str(path),
    )


def _named_depth_channel(path: str | os.PathLike[str], names: list[str]) -> int | None:
    """The channel of an EXR part named as depth: ``Z``, else the one ending in ``.Z``."""
    if "Z" in names:
        return names.index("Z")
    layered = [i for i, name in enumerate(names) if name.endswith(".Z")]
    if len(layered) > 1:
        listed = ", ".join(names[i] for i in layered)
        raise InputError(
            f"{path}: several depth channels ({listed}); name one with --depth-channel"
        )
    return layered[0] if layered else None


def _default_depth_channel(path: str | os.PathLike[str], names: list[str]) -> int | None:
    """EXR channel to read as depth when none is named: Z, then *.Z, then Y, then R.

    None means "no obvious choice" (the caller then raises).
    """
    if len(names) == 1:
        return 0
    named = _named_depth_channel(path, names)
    if named is not None:
        return named
    for name in ("Y", "R"):
        if name in names:
            return names.index(name)
    return None


def _listed_parts(parts: list[list[str]]) -> str:
    """``R, G, B`` for one part; ``part 0: R, G, B; part 1: Z`` for several."""
    if len(parts) == 1:
        return ", ".join(parts[0])
    return "; ".join(f"part {i}: {', '.join(names)}" for i, names in enumerate(parts))


def _grey_of(path: str | os.PathLike[str], rgb: np.ndarray) -> np.ndarray:
    """The one channel of a depth map stored as RGB; InputError when R, G and B differ
    (a colour image given as depth)."""
    if not (
        np.array_equal(rgb[:, :, 0], rgb[:, :, 1]) and np.array_equal(rgb[:, :, 0], rgb[:, :, 2])
    ):
        raise InputError(
            f"{path}: depth has 3 differing channels;"
            " expected a grey image, or name a channel with --depth-channel"
        )
    return rgb[:, :, 0]


def read_depth(path: str | os.PathLike[str], channel: str | None = None) -> DepthImage:
    """Read a depth map's raw values (see DepthImage), row 0 = top.

    Accepts 1-channel grey 8/16-bit PNG/TIFF, float EXR/TIFF/PFM, and multichannel
    files:
    - ``channel`` given: that channel by name (e.g. ``"Z"``, ``"depth.Z"``,
      ``"R"``; PNG/TIFF channels are named R, G, B, A, or Y for grey), in an
      EXR of several parts from the first part that has it.
    - EXR, no ``channel``: a channel named ``Z``, else one ending in ``.Z``,
      else ``Y``, else ``R`` (and then only where G and B, if there, equal it).
      In an EXR of several parts, only ``Z`` or ``*.Z``, from the first part
      that holds one: its first part is most likely the colour.
    - PNG/TIFF/JPEG with 3 or 4 channels: accepted only when R, G and B are
      identical (grey stored as RGB); 2 channels: grey + alpha, grey is used.
    Integer samples other than 8/16-bit unsigned raise InputError.
    """
    inp = _open(path)
    try:
        fmt = inp.format_name()
        parts = _exr_parts(inp) if fmt == "openexr" else [list(inp.spec().channelnames)]
        names = parts[0]
        if channel is not None:
            holders = [i for i, part in enumerate(parts) if channel in part]
            if not holders:
                raise InputError(
                    f"{path}: no channel {channel!r}; channels present: {_listed_parts(parts)}"
                )
            index = parts[holders[0]].index(channel)
            values = _read_channels(inp, path, index, index + 1, holders[0])[:, :, 0]
        elif fmt == "openexr" and len(parts) > 1:
            named = [(i, _named_depth_channel(path, part)) for i, part in enumerate(parts)]
            found = [(i, index) for i, index in named if index is not None]
            if not found:
                raise InputError(
                    f"{path}: no depth channel (Z or *.Z) in any of its {len(parts)} parts "
                    f"({_listed_parts(parts)}); name one with --depth-channel"
                )
            part, index = found[0]
            values = _read_channels(inp, path, index, index + 1, part)[:, :, 0]
        elif fmt == "openexr":
            index_or_none = _default_depth_channel(path, names)
            if index_or_none is None:
                raise InputError(
                    f"{path}: no depth channel (Z, *.Z, Y or R); channels present:"
                    f" {', '.join(names)}; name one with --depth-channel"
                )
            if names[index_or_none] == "R" and ("G" in names or "B" in names):
                if not all(c in names for c in "GB"):
                    raise InputError(
                        f"{path}: no depth channel (Z, *.Z or Y); channels present: "
                        f"{', '.join(names)}; name one with --depth-channel"
                    )
                picked = [names.index(c) for c in "RGB"]
                first, last = min(picked), max(picked)
                span = _read_channels(inp, path, first, last + 1)  # one decode
                rgb = span[:, :, [i - first for i in picked]]
                values = _grey_of(path, rgb)
            else:
                values = _read_channels(inp, path, index_or_none, index_or_none + 1)[:, :, 0]
        elif len(names) in (1, 2):
            values = _read_channels(inp, path, 0, 1)[:, :, 0]
        elif len(names) in (3, 4):
            values = _grey_of(path, _read_channels(inp, path, 0, 3))
        else:
            raise InputError(
                f"{path}: depth has {len(names)} channels; expected a grey image, or name a "
                "channel with --depth-channel"
            )
    finally:
        inp.close()
    return _depth_image(path, values)


PackedHalves = Literal["squeezed", "full"]
PACKED_HALVES: tuple[str, ...] = ("squeezed", "full")


def read_packed(
    path: str | os.PathLike[str], halves: PackedHalves = "squeezed"
) -> tuple[np.ndarray, DepthImage]:
    """Split a side-by-side 2D+Z frame (Philips WOWvx layout) into colour and depth.

    The left half is the colour (as read_color returns it), the right half the
    depth (grey, white = near). The depth is the mean of the right half's R, G
    and B: video coding leaves them slightly unequal, and the mean is the best
    estimate of the grey that was encoded. The file's width must be even. For
    integer files the depth keeps code units (``integer_max`` 255 or 65535),
    though the mean may be fractional. ``halves``: see :func:`split_packed`.
    """
    rgb, _ = _read_rgb(path)
    return split_packed(rgb, str(path), halves)


def split_packed(
    rgb: np.ndarray, source: str, halves: PackedHalves = "squeezed", declipse: bool = False
) -> tuple[np.ndarray, DepthImage]:
    """The colour (left half) and depth (right half) of a decoded 2D+Z frame; see read_packed.
    ``declipse``: ``rgb`` is a row of a Declipse frame's quadrants (named so in errors).

    ``halves``: ``squeezed`` (2D+Z as WOWvx defines it: each half
    the whole picture at half its width) widens both back to the frame's width,
    so that pixels are square and disparities count pixels of the picture shown:
    each pixel twice, so that a colour edge stays on its depth edge, a depth edge
    stays a step, a hole a hole, and a frame that :func:`renderer.wowvx.pack_2dz`
    made of pair-constant content comes back exactly; ``full``: each half is the
    picture at its own size, taken as it is.
    """
    if halves not in PACKED_HALVES:
        raise InputError(f"packed halves: expected squeezed or full, got {halves!r}")
    width = rgb.shape[1]
    if width % 2:
        raise InputError(
            f"{source}: packed 2D+Z frame has odd width {width}; expected two halves of equal width"
        )
    half = width // 2
    color = np.ascontiguousarray(rgb[:, :half])
    right = rgb[:, half:]
    check_grey_depth(right, source, declipse)
    # Mean in float64 so 16-bit codes average exactly before the float32 cast.
    grey = right.astype(np.float64).mean(axis=2).astype(np.float32)
    if halves == "squeezed":
        color, grey = np.repeat(color, 2, axis=1), np.repeat(grey, 2, axis=1)
    integer_max = {np.dtype(np.uint8): 255, np.dtype(np.uint16): 65535}.get(rgb.dtype)
    depth = DepthImage(values=grey, integer_max=integer_max, source=source)
    return color, depth


def check_grey_depth(depth: np.ndarray, source: str, declipse: bool = False) -> None:
    """Refuse a depth half in colour: most likely a side-by-side stereo pair, not 2D+Z
    (``declipse``: a Declipse frame's depth quadrants, perhaps four views of something else).

    Lossy coding tints grey slightly (chroma noise, bleeding at the seam), so
    only a clear spread between channels on more than 5 % of the pixels counts.
    """
    full_scale = float(np.iinfo(depth.dtype).max) if depth.dtype.kind in "ui" else 1.0
    with np.errstate(invalid="ignore"):  # inf - inf: a hole, not a colour (NaN counts as grey)
        spread = depth.max(axis=2).astype(np.float32) - depth.min(axis=2).astype(np.float32)
    if np.count_nonzero(spread > 0.1 * full_scale) > 0.05 * spread.size:
        if declipse:
            raise InputError(
                f"{source}: a depth quadrant (right) is in colour, not grey: a Declipse frame "
                "is the image | its depth over the background image | its depth"
            )
        raise InputError(
            f"{source}: the depth half (right) is in colour, not grey: 2D+Z is the image "
            "on the left and its depth map on the right, not a stereo pair"
        )


def image_size(path: str | os.PathLike[str]) -> tuple[int, int]:
    """(width, height) in pixels from the file's header, without decoding pixels."""
    inp = _open(path)
    try:
        spec = inp.spec()
        if inp.format_name() == "openexr" and _display_window(spec) is not None:
            return int(spec.full_width), int(spec.full_height)
        if _orientation(spec) >= 5:  # shown a quarter turn from how it is stored
            return int(spec.height), int(spec.width)
        return int(spec.width), int(spec.height)
    finally:
        inp.close()


# --------------------------------------------------------------------------- writing


def _target(path: Path, ext: str, image: np.ndarray, bit_depth: int | None) -> str:
    """OIIO sample type to store ``image`` as in a file with extension ``ext``."""
    if ext in (".png", ".tif", ".tiff"):
        if bit_depth is None:
            bit_depth = 8 if image.dtype == np.uint8 else 16
        allowed = {8: "uint8", 16: "uint16"}
        if ext != ".png":
            allowed[32] = "float"  # float TIFF, e.g. for metric depth
    elif ext in (".jpg", ".jpeg"):
        bit_depth = 8 if bit_depth is None else bit_depth
        allowed = {8: "uint8"}
    else:  # .exr
        bit_depth = 16 if bit_depth is None else bit_depth
        allowed = {16: "half", 32: "float"}
    if bit_depth not in allowed:
        raise InputError(
            f"{path}: bit depth {bit_depth} is not supported for {ext} files"
            f" (expected {' or '.join(str(b) for b in allowed)})"
        )
    return allowed[bit_depth]


def integer_codes(image: np.ndarray, bits: int) -> np.ndarray:
    """``image`` as the 8- or 16-bit codes :func:`write_image` stores at that depth."""
    return _convert(image, "uint8" if bits == 8 else "uint16")


def _convert(image: np.ndarray, sample: str) -> np.ndarray:
    """``image`` in the dtype that matches OIIO sample type ``sample``.

    Integers are rescaled exactly (8 -> 16 bit: x257; 16 -> 8 bit: rounded /257);
    float input is clipped to [0, 1] (NaN -> 0) and rounded: round(v * 255) or
    round(v * 65535). Float output ("half"/"float") takes integers as code / max.
    """
    if sample in ("half", "float"):
        if image.dtype == np.float32:
            return image
        return (image.astype(np.float64) / np.iinfo(image.dtype).max).astype(np.float32)
    target, scale = (np.uint8, 255) if sample == "uint8" else (np.uint16, 65535)
    if image.dtype == target:
        return image
    if image.dtype == np.uint8:  # -> uint16
        return image.astype(np.uint16) * np.uint16(257)
    if image.dtype == np.uint16:  # -> uint8
        return np.rint(image / 257.0).astype(np.uint8)
    clipped = np.clip(np.nan_to_num(image, nan=0.0), 0.0, 1.0)
    return np.rint(clipped.astype(np.float64) * scale).astype(target)


def _check_image(path: Path, image: np.ndarray) -> np.ndarray:
    """``image`` as (H, W, C) with C in 1..4 and a supported dtype, else InputError."""
    if not isinstance(image, np.ndarray):
        raise InputError(f"{path}: image must be a numpy array, got {type(image).__name__}")
    if image.ndim == 2:
        image = image[:, :, None]
    if image.ndim != 3 or not 1 <= image.shape[2] <= 4:
        raise InputError(f"{path}: image shape {image.shape} is not (H, W) or (H, W, 1..4)")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise InputError(f"{path}: image has zero size {image.shape}")
    if image.dtype not in (np.uint8, np.uint16, np.float32):
        raise InputError(f"{path}: image dtype {image.dtype} is not uint8, uint16 or float32")
    return image


def _oiio_write(tmp: Path, final: Path, pixels: np.ndarray, sample: str) -> None:
    """Write ``pixels`` to ``tmp`` with OIIO; InputError (naming ``final``) on failure."""
    _error_text(oiio)
    out = oiio.ImageOutput.create(str(tmp))
    if out is None:
        raise InputError(
            f"{final}: no image writer for this extension ({_first_line(_error_text(oiio))})"
        )
    height, width, channels = pixels.shape
    spec = oiio.ImageSpec(width, height, channels, sample)
    # The data is straight (unassociated) alpha: without this OIIO divides the
    # colour by alpha when writing PNG.
    spec.attribute("oiio:UnassociatedAlpha", 1)
    if tmp.suffix.lower() == ".exr":
        spec.attribute("compression", "zip")
    if tmp.suffix.lower() == ".png":
        # zlib level 1: a 1080p panel image encodes in ~115 ms instead of ~310 ms
        # at the default level, for files about a quarter larger. Still lossless.
        spec.attribute("png:compressionLevel", PNG_COMPRESSION_LEVEL)
        # The Up filter alone: libpng's default tries all five filters on every
        # row, which was half of the encode, and on a woven panel (each row is
        # the row above shifted by one view) it picks Up anyway. 1080p panel:
        # ~63 ms instead of ~115 ms, the same size; photos: half the time, ~3 %
        # larger. Filters only change the bytes, never a pixel.
        spec.attribute("png:filter", PNG_FILTER_UP)
    try:
        opened = out.open(str(tmp), spec)
        written = opened and out.write_image(np.ascontiguousarray(pixels))
        error = _error_text(out)
    finally:  # closed whatever happens, so that the temporary can be removed
        closed = out.close()
    if not (opened and written and closed) or error:
        detail = _first_line(error or _error_text(out) or _error_text(oiio)) or "unknown OIIO error"
        raise InputError(f"{final}: cannot write image ({detail})")


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(directory: Path) -> None:
    """Make the rename durable; best effort (not every platform can open a directory)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_image(
    path: str | os.PathLike[str],
    image: np.ndarray,
    bit_depth: int | None = None,
    *,
    srgb: bool | None = None,
) -> Path:
    """Write ``image`` atomically; the format follows the extension.

    ``image``: (H, W) or (H, W, C), C in 1..4, uint8, uint16 or float32 (float
    colour in [0, 1]); row 0 = top.
    ``bit_depth``: PNG/TIFF 8 or 16 (TIFF also 32 = float); default 8 for
    uint8 input, else 16. Float input is clipped to [0, 1] and rounded,
    ``round(v * 255)`` / ``round(v * 65535)``. JPEG: 8 only, 1 or 3 channels.
    EXR: half float unless ``bit_depth=32`` (float); integer input is written
    as code / max.
    ``srgb``: the encoding of ``image``'s colour values (True: sRGB codes, False:
    linear light), to store them in the one the format holds (:func:`stores_srgb`):
    a linear float image into a PNG is written as sRGB, an sRGB one into an EXR as
    linear. None: the values as they are (depth, data).

    The image is written to a hidden temporary file in the same directory
    (``.<name>.<random><ext>``, so OIIO sees the extension), fsynced, then
    renamed over ``path`` with ``os.replace``. On any failure the temporary
    file is removed, an existing file at ``path`` is left untouched, and
    InputError names ``path``. Returns ``Path(path)``.
    """
    return write_images([(path, image, bit_depth, srgb)])[0]


TEMPORARY_HEX_DIGITS = 12
TEMPORARY_NAME_EXTRA = 2 + TEMPORARY_HEX_DIGITS
"""Bytes a temporary file's name adds to its final one: ``.<stem>.<12 hex><suffix>``."""


def temporary_path(final: Path) -> Path:
    """Where a file that will be ``final`` is written first, beside it: hidden, its name
    ``.<stem>.<12 hex digits><suffix>`` (temporary_name_pattern finds such leftovers)."""
    token = secrets.token_hex(TEMPORARY_HEX_DIGITS // 2)
    return final.with_name(f".{final.stem}.{token}{final.suffix}")


def temporary_name_pattern(stem_regex: str, suffix: str) -> re.Pattern[str]:
    """The names temporary_path gives for final names of ``stem_regex`` and ``suffix``."""
    return re.compile(rf"\.{stem_regex}\.[0-9a-f]{{{TEMPORARY_HEX_DIGITS}}}{re.escape(suffix)}")


def check_name_fits(path: str | os.PathLike[str]) -> None:
    """Refuse, before any work, an output name too long for its file system, counting
    the temporary name it is first written under (longer by TEMPORARY_NAME_EXTRA)."""
    final = Path(path)
    try:
        limit = os.pathconf(final.parent if str(final.parent) else ".", "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255  # the folder is checked elsewhere; most file systems allow this
    length = len(os.fsencode(final.name))
    if length + TEMPORARY_NAME_EXTRA > limit:
        raise InputError(
            f"{final}: the file name is {length} bytes; this file system takes {limit}, and "
            f"it is first written under a temporary name {TEMPORARY_NAME_EXTRA} bytes "
            f"longer: give a name of at most {limit - TEMPORARY_NAME_EXTRA} bytes"
        )


def stores_srgb(path: str | os.PathLike[str], bit_depth: int | None = None) -> bool:
    """Whether a colour image written to ``path`` holds sRGB codes (PNG, JPEG, integer
    TIFF) or linear light (EXR, 32-bit float TIFF), as readers of each take it."""
    ext = Path(path).suffix.lower()
    return not (ext == ".exr" or (ext in (".tif", ".tiff") and bit_depth == 32))


def write_images(
    images: Sequence[tuple[str | os.PathLike[str], np.ndarray, int | None, bool | None]],
) -> list[Path]:
    """Write several images (path, image, bit depth, srgb, as :func:`write_image` takes
    them) all or none: each to its temporary file first, and only when every one is
    written are they all renamed into place. A failure to write any of them leaves
    every path as it was; a rename that fails (after its file was written: a
    vanished folder, say) leaves those renamed before it in place."""
    temporaries: list[tuple[Path, Path]] = []
    try:
        for path, image, bit_depth, srgb in images:
            if srgb is not None:
                image = recoded(image, srgb, stores_srgb(path, bit_depth))
            temporaries.append(_write_temporary(Path(path), image, bit_depth))
        for temporary, final in temporaries:
            try:
                os.replace(temporary, final)
            except OSError as exc:
                raise InputError(f"{final}: cannot write image ({exc.strerror or exc})") from None
    finally:
        for temporary, _ in temporaries:  # gone when renamed; what is left failed
            _remove_quietly(temporary)
    for directory in {final.parent for _, final in temporaries}:
        _fsync_dir(directory)
    return [final for _, final in temporaries]


def _write_temporary(final: Path, image: np.ndarray, bit_depth: int | None) -> tuple[Path, Path]:
    """``image`` checked, converted and written, fsynced, to a temporary file beside
    ``final``: (the temporary, final). Nothing is left behind on failure."""
    ext = final.suffix.lower()
    if ext not in WRITE_EXTENSIONS:
        raise InputError(
            f"{final}: unknown image extension {final.suffix or '(none)'!r};"
            f" expected one of {', '.join(WRITE_EXTENSIONS)}"
        )
    pixels = _check_image(final, image)
    sample = _target(final, ext, pixels, bit_depth)
    if ext in (".jpg", ".jpeg") and pixels.shape[2] not in (1, 3):
        raise InputError(f"{final}: JPEG stores 1 or 3 channels, got {pixels.shape[2]}")
    pixels = _convert(pixels, sample)

    directory = final.parent
    if not directory.is_dir():
        raise InputError(f"{final}: directory {directory} does not exist")
    if final.is_dir():
        raise InputError(f"{final}: is a directory")
    tmp = temporary_path(final)
    try:
        _oiio_write(tmp, final, pixels, sample)
        _fsync(tmp)
    except OSError as exc:
        _remove_quietly(tmp)
        raise InputError(f"{final}: cannot write image ({exc.strerror or exc})") from None
    except BaseException:
        _remove_quietly(tmp)
        raise
    return tmp, final


def _remove_quietly(path: Path) -> None:
    # Gone already, or nothing more we can do: the original error matters more.
    with contextlib.suppress(OSError):
        path.unlink()


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write a small text file (a profile, a manifest) atomically: temporary file, fsync, rename."""
    final = Path(path)
    temporary = final.with_name(f".{final.name}.{secrets.token_hex(6)}.tmp")
    try:
        with open(temporary, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, final)
    except OSError as exc:
        temporary.unlink(missing_ok=True)
        raise InputError(f"{final}: cannot write: {exc.strerror}") from None
    except BaseException:  # Ctrl-C in the middle: no temporary left behind
        temporary.unlink(missing_ok=True)
        raise
    return final
