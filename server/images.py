"""Uploaded images in, encoded images out, for the HTTP service.

Formats are told by the bytes (magic numbers), never by a file name or a
Content-Type. Sizes are read from the header and checked against the pixel
limit before anything is decoded (decompression bombs), and decodes share a
budget of pixels (DecodeBudget), so that many small uploads of large pictures
cannot each hold a large picture's memory at once.
"""

from __future__ import annotations

import re
import tempfile
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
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
        "unsupported_media_type", f"{field}: not a PNG, TIFF, JPEG, EXR, WebP or PFM image"
    )


def _png_size(data: bytes) -> tuple[int, int] | None:
    """Width and height from a PNG's IHDR, read before any decoder sees the file."""
    if len(data) >= 24 and data[12:16] == b"IHDR":
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    return None


class DecodeBudget:
    """The pixels of the uploads being decoded at once, across requests.

    A PNG of 8000x8000 zeros is a megabyte on the wire and gigabytes once decoded; every
    queue place may be decoding one. A decode waits (in its worker thread) until its
    uploads' pixels fit in what the others leave; one larger than the whole budget
    waits for it to be whole.
    """

    def __init__(self, pixels: int) -> None:
        self.capacity = self.free = pixels
        self._changed = threading.Condition()

    @contextmanager
    def held(self, pixels: int, deadline: float | None = None) -> Iterator[None]:
        """Hold ``pixels`` of the budget for the block; 503 ``timeout`` where they are not
        free by ``deadline`` (``time.monotonic()``; None: no end)."""
        pixels = min(pixels, self.capacity)
        with self._changed:
            left = None if deadline is None else max(deadline - time.monotonic(), 0.0)
            if not self._changed.wait_for(lambda: self.free >= pixels, timeout=left):
                raise ServiceError(
                    "timeout", "the request's time ran out waiting to decode its images"
                )
            self.free -= pixels
        try:
            yield
        finally:
            with self._changed:
                self.free += pixels
                self._changed.notify_all()


def _stage(directory: Path, field: str, data: bytes, max_pixels: int) -> tuple[Path, int]:
    """The upload written to ``directory`` under its field's name, and its pixel count."""
    if not data:
        raise InputError(f"{field}: empty upload")
    extension = sniff(data, field)
    declared = _png_size(data) if extension == ".png" else None
    if declared is not None and declared[0] * declared[1] > max_pixels:
        raise ServiceError(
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
            "too_large", f"{field}: {width}x{height} exceeds the limit of {max_pixels} pixels"
        )
    return path, width * height


def decode_frame(
    files: dict[str, bytes],
    spec: DepthSpec,
    depth_channel: str | None,
    max_pixels: int,
    budget: DecodeBudget,
    packed_halves: PackedHalves = "squeezed",
    deadline: float | None = None,
) -> LoadedFrame:
    """Decode ``color`` + ``depth`` or ``packed`` uploads into a frame (messages name the
    field), within ``budget`` once their sizes are known, waiting for it until
    ``deadline`` at most."""
    with tempfile.TemporaryDirectory(prefix="lentimux-") as scratch:
        directory = Path(scratch)
        try:
            return _decode(
                directory, files, spec, depth_channel, max_pixels, budget, packed_halves, deadline
            )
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
    budget: DecodeBudget,
    packed_halves: PackedHalves,
    deadline: float | None,
) -> LoadedFrame:
    single = [name for name in ("packed", "declipse") if name in files]
    if single:
        if len(single) > 1 or "color" in files or "depth" in files:
            raise InputError("send one of packed, declipse, or color with depth")
        path, pixels = _stage(directory, single[0], files[single[0]], max_pixels)
        with budget.held(pixels, deadline):
            # As from the command line, including a WOWvx header on the top line.
            if single[0] == "packed":
                return load_frame(packed=path, spec=spec, packed_halves=packed_halves)
            return load_frame(declipse=path, spec=spec, packed_halves=packed_halves)
    if "color" in files and "depth" in files:
        color, color_pixels = _stage(directory, "color", files["color"], max_pixels)
        depth, depth_pixels = _stage(directory, "depth", files["depth"], max_pixels)
        with budget.held(color_pixels + depth_pixels, deadline):
            rgb = io.read_color(color)
            raw = io.read_depth(depth, depth_channel)
            raw = DepthImage(raw.values, raw.integer_max, _field_names(raw.source, directory))
            return frame_from_arrays(rgb, raw, spec, "color")
    elif "color" in files or "depth" in files:
        missing, given = ("depth", "color") if "color" in files else ("color", "depth")
        raise InputError(
            f"{missing}: missing (a {given} needs its {missing}; or send packed, or declipse)"
        )
    else:
        raise InputError("send the fields color and depth, or packed, or declipse")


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
