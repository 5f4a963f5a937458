"""2D+Z video in and lossless video out for ``lentimux batch`` (PyAV / FFmpeg).

Input: one stream whose frames hold the image on the left and the depth
(grey, white = near) on the right, as ``--packed`` image frames do. Frames
are numbered from 1 in presentation order (as a player shows them) and read
sequentially.

Output: FFV1 in Matroska, lossless RGB, 8 bits a channel or 16 (as its first
frame is), written as archives of FFV1 are (RFC 9043): version 3, every frame
a key frame (one damaged frame spoils no other) and a CRC on every slice (a
decoder names a damaged one). A video is written whole to a temporary file
and renamed when complete: a killed run leaves no partial video behind, and
a rerun renders it again from the start (a container cannot be appended to
frame by frame the way a numbered sequence can).
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from renderer.errors import InputError

DEFAULT_RATE = Fraction(24, 1)
FFV1_OPTIONS = {"level": "3", "slicecrc": "1", "g": "1"}
"""Version 3 (slices, each with its CRC), and a key frame every frame."""


def holds_deep_color(video_format: Any) -> bool:
    """Whether a PyAV video format holds more than 8 bits in a component (10-bit
    video and up), read as 16-bit RGB so that nothing is rounded away."""
    return max((component.bits for component in video_format.components), default=8) > 8


class PackedVideoReader:
    """Sequential access to the frames of a 2D+Z video: ask for increasing frame numbers."""

    def __init__(self, path: Path) -> None:
        import av

        self.path = path
        try:
            self._container = av.open(str(path))
        except (av.FFmpegError, OSError) as exc:
            raise InputError(f"{path}: cannot read video ({exc})") from None
        if not self._container.streams.video:
            self._container.close()
            raise InputError(f"{path}: cannot read video (it holds no video stream)")
        self._stream = self._container.streams.video[0]
        video_format = self._stream.codec_context.format
        self._rgb = "rgb48le" if video_format and holds_deep_color(video_format) else "rgb24"
        self.rate = self._stream.average_rate or DEFAULT_RATE
        self._frames = self._container.decode(self._stream)
        self._position = 0
        # After a frame that did not decode, the frames that depend on it (every one
        # up to the next key frame) decode without an error, but wrong.
        self._damaged = False

    def count(self) -> int:
        """Number of frames (from the container, or by counting packets when it does not say)."""
        import av

        if self._stream.frames:
            return int(self._stream.frames)
        with av.open(str(self.path)) as probe:
            return sum(1 for packet in probe.demux(probe.streams.video[0]) if packet.size)

    def read(self, frame: int) -> np.ndarray:
        """The RGB image of frame ``frame`` (1-based); frames must be asked in order.
        8-bit, or 16-bit for a video of more than 8 bits a component.

        A frame that does not decode, or whose checksums fail (FFV1's slice
        CRCs: the decoder conceals the damage and only logs it), raises
        InputError, and reading goes on with the next (a frame skipped on the
        way that does not decode is passed over: only the frames asked for
        count). The frames after it that are predicted from it, up to the next
        key frame, raise InputError too: decoded, they would be wrong without
        a word.
        """
        import av

        if frame <= self._position:
            raise InputError(f"{self.path}: frame {frame} asked after frame {self._position}")
        picture = None
        while self._position < frame:
            try:
                with _decoder_errors() as errors:
                    picture = next(self._frames)
                damage = next((message for message in errors if "CRC mismatch" in message), None)
                if damage is not None:
                    self._damaged = True
                    if self._position + 1 == frame:
                        self._position = frame
                        raise InputError(
                            f"{self.path}: frame {frame} is damaged ({damage.strip()})"
                        )
            except StopIteration:
                raise InputError(f"{self.path}: has no frame {frame}") from None
            except av.FFmpegError as exc:
                # The decoder gave up on one packet, one frame; a new decode
                # goes on from the packet after it.
                self._frames = self._container.decode(self._stream)
                self._damaged = True
                picture = None
                if self._position + 1 == frame:
                    self._position = frame
                    raise InputError(
                        f"{self.path}: frame {frame} does not decode ({exc})"
                    ) from None
            self._position += 1
            if picture is not None and picture.key_frame:
                self._damaged = False
        assert picture is not None
        if self._damaged:
            raise InputError(
                f"{self.path}: frame {frame} follows a frame that does not decode, and is "
                "predicted from it (the video has no key frame between them)"
            )
        return np.asarray(picture.to_ndarray(format=self._rgb))

    def close(self) -> None:
        self._container.close()


@contextlib.contextmanager
def _decoder_errors() -> Iterator[list[str]]:
    """The messages FFmpeg logs at error level meanwhile: PyAV passes its log on only
    when asked (the level is global: it is put back after)."""
    import av.logging

    level = av.logging.get_level()
    av.logging.set_level(av.logging.ERROR)
    messages: list[str] = []
    try:
        with av.logging.Capture(local=False) as logs:
            yield messages
    finally:
        av.logging.set_level(level)
        messages.extend(message for _, _, message in logs)


class LosslessVideoWriter:
    """Appends RGB frames to an FFV1/Matroska file, renamed into place by :meth:`finish`.

    The first frame sets the video's depth: 8 bits a channel for an 8-bit frame,
    16 for a 16-bit or float one (a stream has one pixel format throughout), as a
    PNG of it would hold.
    Later frames are converted to it: exactly from 8 bits into 16, rounded from
    more into 8.
    """

    def __init__(self, path: Path, rate: Fraction = DEFAULT_RATE) -> None:
        import av

        self.path = path
        self._temporary = path.with_name(f".{path.stem}.{secrets.token_hex(6)}{path.suffix}")
        try:
            self._container = av.open(str(self._temporary), "w", format="matroska")
        except (av.FFmpegError, OSError) as exc:  # nothing is on disk before the first packet
            raise InputError(f"{path}: cannot write video ({exc})") from None
        try:
            self._stream = self._container.add_stream("ffv1", rate=rate, options=FFV1_OPTIONS)
        except (av.FFmpegError, ValueError) as exc:
            self.abandon()
            raise InputError(f"{path}: cannot write video ({exc})") from None
        self.bits: int | None = None  # 8 or 16, from the first frame
        self.frames = 0
        self._last: np.ndarray | None = None  # the picture last written, for hold()
        self._owed = 0  # places held before any picture came

    def hold(self) -> None:
        """Keep the place of a frame that failed: the picture before it again (or, at the
        start, the first that comes), so that the video keeps its length and timing."""
        if self._last is None:
            self._owed += 1
        else:
            self.write(self._last)

    def write(self, image: np.ndarray) -> None:
        from renderer.io import integer_codes

        if self.bits is None:
            self.bits = 8 if image.dtype == np.uint8 else 16
        image = integer_codes(image, self.bits)  # as a PNG of that depth holds it
        for _ in range(self._owed + 1):
            self._encode(image)
        self._owed = 0
        self._last = image

    def _encode(self, image: np.ndarray) -> None:
        import av

        deep = image.dtype == np.uint16
        if not self.frames:
            self._stream.width, self._stream.height = image.shape[1], image.shape[0]
            self._stream.pix_fmt = "gbrp16le" if deep else "bgr0"
        picture = av.VideoFrame.from_ndarray(
            np.ascontiguousarray(image), format="rgb48le" if deep else "rgb24"
        )
        try:  # the file itself is opened by the first packet
            for packet in self._stream.encode(picture):
                self._container.mux(packet)
        except (av.FFmpegError, OSError) as exc:
            raise InputError(f"{self.path}: cannot write video ({exc})") from None
        self.frames += 1

    def finish(self) -> Path:
        import av

        try:
            for packet in self._stream.encode():
                self._container.mux(packet)
            self._container.close()
            os.replace(self._temporary, self.path)
        except (av.FFmpegError, OSError) as exc:
            self.abandon()
            raise InputError(f"{self.path}: cannot write video ({exc})") from None
        return self.path

    def abandon(self) -> None:
        import av

        with contextlib.suppress(av.FFmpegError, OSError):  # the error that led here matters more
            self._container.close()
        with contextlib.suppress(OSError):
            self._temporary.unlink(missing_ok=True)


def read_video_frames(path: Path) -> list[np.ndarray]:
    """Every frame of a video as RGB arrays, 16-bit where the video holds more than 8
    bits (for tests and checks)."""
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        deep = holds_deep_color(stream.codec_context.format)
        rgb = "rgb48le" if deep else "rgb24"
        return [frame.to_ndarray(format=rgb) for frame in container.decode(stream)]
