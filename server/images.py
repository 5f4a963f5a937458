"""Uploaded images in, encoded images out, for the HTTP service.

Formats are told by the bytes (magic numbers), never by a file name or a
Content-Type. Sizes are read from the header and checked against the pixel
limit before anything is decoded (decompression bombs).
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import numpy as np

from renderer import io
from renderer.depth import DepthImage, DepthSpec
from renderer.errors import InputError
from renderer.io import PackedHalves
from renderer.loading import LoadedFrame, frame_from_arrays, load_frame
from server.errors import ServiceError

_MAGIC = (
    (b"\x89PNG\r\n\x1a\n", ".png"),
    (b"II*\x00", ".tif"),
    (b"MM\x00*", ".tif"),
    (b"\xff\xd8\xff", ".jpg"),
    (b"v/1\x01", ".exr"),
)
_WEBP = (b"RIFF", b"WEBP")  # bytes 0-3 and 8-11
_PFM = (b"Pf", b"PF")  # then whitespace: grey and RGB float maps
MEDIA_TYPES = {"png": "image/png", "tiff": "image/tiff", "exr": "image/x-exr"}
EXTENSIONS = {"png": ".png", "tiff": ".tif", "exr": ".exr"}


def sniff(data: bytes, field: str) -> str:
    """The extension for ``data``'s format; 415 when it is none of PNG, TIFF, JPEG, EXR,
    WebP, PFM."""
    for magic, extension in _MAGIC:
        if data.startswith(magic):
            return extension
    if data[:4] == _WEBP[0] and data[8:12] == _WEBP[1]:
        return ".webp"
    if data[:2] in _PFM and data[2:3].isspace():
        return ".pfm"
    raise ServiceError(
        415, "unsupported_media_type", f"{field}: not a PNG, TIFF, JPEG, EXR, WebP or PFM image"
    )


def _png_size(data: bytes) -> tuple[int, int] | None:
    """Width and height from a PNG's IHDR, read before any decoder sees the file."""
    if len(data) >= 24 and data[12:16] == b"IHDR":
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    return None


def _stage(directory: Path, field: str, data: bytes, max_pixels: int) -> Path:
    if not data:
        raise InputError(f"{field}: empty upload")
    extension = sniff(data, field)
    declared = _png_size(data) if extension == ".png" else None
    if declared is not None and declared[0] * declared[1] > max_pixels:
        raise ServiceError(
            413,
            "too_large",
            f"{field}: {declared[0]}x{declared[1]} exceeds the limit of {max_pixels} pixels",
        )
    path = directory / f"{field}{extension}"
    path.write_bytes(data)
    try:
        width, height = io.image_size(path)
    except Exception as exc:  # an unreadable header is bad input, whatever raised it
        # Without the scratch file's name: the field names the upload.
        detail = str(exc).replace(f"{directory}/", "").removeprefix(f"{path.name}: ")
        raise InputError(f"{field}: cannot read image header ({detail})") from None
    if width * height > max_pixels:
        raise ServiceError(
            413, "too_large", f"{field}: {width}x{height} exceeds the limit of {max_pixels} pixels"
        )
    return path


def decode_frame(
    files: dict[str, bytes],
    spec: DepthSpec,
    depth_channel: str | None,
    max_pixels: int,
    packed_halves: PackedHalves = "squeezed",
) -> LoadedFrame:
    """Decode ``color`` + ``depth`` or ``packed`` uploads into a frame (messages name the field)."""
    with tempfile.TemporaryDirectory(prefix="lentimux-") as scratch:
        directory = Path(scratch)
        try:
            return _decode(directory, files, spec, depth_channel, max_pixels, packed_halves)
        except InputError as exc:  # name the form field, not the scratch file
            raise type(exc)(_field_names(str(exc), directory)) from None


def _field_names(message: str, directory: Path) -> str:
    """``<scratch>/color.png`` -> ``color``: the uploads are staged under their field's name."""
    return re.sub(rf"{re.escape(str(directory))}/(\w+)\.\w+", r"\1", message)


def _decode(
    directory: Path,
    files: dict[str, bytes],
    spec: DepthSpec,
    depth_channel: str | None,
    max_pixels: int,
    packed_halves: PackedHalves,
) -> LoadedFrame:
    single = [name for name in ("packed", "declipse") if name in files]
    if single:
        if len(single) > 1 or "color" in files or "depth" in files:
            raise InputError("send one of packed, declipse, or color with depth")
        path = _stage(directory, single[0], files[single[0]], max_pixels)
        # As from the command line, including a WOWvx header on the top line.
        if single[0] == "packed":
            return load_frame(packed=path, spec=spec, packed_halves=packed_halves)
        return load_frame(declipse=path, spec=spec, packed_halves=packed_halves)
    if "color" in files and "depth" in files:
        rgb = io.read_color(_stage(directory, "color", files["color"], max_pixels))
        raw = io.read_depth(_stage(directory, "depth", files["depth"], max_pixels), depth_channel)
    else:
        raise InputError("send the fields color and depth, or packed, or declipse")
    raw = DepthImage(raw.values, raw.integer_max, _field_names(raw.source, directory))
    return frame_from_arrays(rgb, raw, spec, "color")


def encode(
    image: np.ndarray, image_format: str, bit_depth: int | None, srgb: bool | None = None
) -> bytes:
    """``image`` as a file of ``image_format``; ``srgb``: the encoding of its colour
    values, written in the format's own (see ``io.write_image``)."""
    with tempfile.TemporaryDirectory(prefix="lentimux-") as scratch:
        path = Path(scratch) / f"output{EXTENSIONS[image_format]}"
        try:
            io.write_image(path, image, bit_depth, srgb=srgb)
        except InputError as exc:  # name the output, not the scratch file
            raise type(exc)(str(exc).replace(f"{scratch}/", "")) from None
        return path.read_bytes()
