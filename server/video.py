"""2D+Z video in and lossless video out for ``lentimux batch`` (PyAV / FFmpeg).

Input: one stream whose frames hold the image on the left and the depth
(grey, white = near) on the right, as ``--packed`` image frames do. Frames
are numbered from 1 in presentation order (as a player shows them), matched
to the decoder's pictures by their times, and read sequentially; a frame far
ahead of the decoding is reached by seeking to the key frame it is decoded
from (a resumed run, or ``--frames 5000-5100``, decodes nothing before it).

Output: FFV1 in Matroska, lossless RGB, 8 bits a channel or 16 (as its first
frame is), written as archives of FFV1 are (RFC 9043): version 3, every frame
a key frame (one damaged frame spoils no other) and a CRC on every slice (a
decoder names a damaged one). A video is written whole to a temporary file
and renamed when complete: a killed run leaves no partial video behind, and
a rerun renders it again from the start (a container cannot be appended to
frame by frame the way a numbered sequence can).
"""

from __future__ import annotations

import bisect
import contextlib
import functools
import itertools
import os
from collections.abc import Generator, Iterator
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from renderer import io
from renderer.errors import InputError

DEFAULT_RATE = Fraction(24, 1)
# FFmpeg's colour tags (libavutil/pixfmt.h), those of the sRGB codes lentimux writes.
SRGB_PRIMARIES, SRGB_TRANSFER, RGB_MATRIX, FULL_RANGE = 1, 13, 0, 2
HDR_TRANSFERS = {16: "PQ (SMPTE 2084)", 18: "HLG (ARIB STD-B67)"}
FFV1_OPTIONS = {"level": "3", "slicecrc": "1", "g": "1"}
"""Version 3 (slices, each with its CRC), and a key frame every frame."""
SEEK_PAST_FRAMES = 24
"""A reader seeks when the key frame a frame is decoded from lies more than this many
frames past the decoding: decoding that many frames (a second at 24 frames/s) costs
more than a seek and the check of where it landed, and a short step (``--frames
1-240:2``) decodes on."""
SEEK_TRIES = 3
"""Key frames tried, back from the one a frame needs, before reading from the start."""
SEEK_MISSES = 3
"""Seeks that end in reading from the start before a reader stops seeking in the file."""


def holds_deep_color(video_format: Any) -> bool:
    """Whether a PyAV video format holds more than 8 bits in a component (10-bit
    video and up), read as 16-bit RGB so that nothing is rounded away."""
    return max((component.bits for component in video_format.components), default=8) > 8


class PackedVideoReader:
    """Sequential access to the frames of a 2D+Z video: ask for increasing frame numbers.

    Frame n is the n-th picture a player shows: the n-th presentation time of the
    stream's packets. Pictures are matched to their frames by their times, not by
    counting what the decoder gives back, since a decoder of B-frames gives pictures
    back some packets after their own (and gives none for a packet it refused): a
    count would shift every frame after a lost one onto its neighbour. AVI, which
    keeps no presentation times, is the exception: there pictures are counted.
    """

    def __init__(self, path: Path) -> None:
        import av

        self.path = path
        try:
            self._container = av.open(str(path))
        except (av.FFmpegError, OSError) as exc:
            raise InputError(f"{path}: cannot read video ({exc})") from None
        streams = [
            stream
            for stream in self._container.streams.video
            if not stream.disposition & av.stream.Disposition.attached_pic  # cover art
        ]
        if not streams:
            self._container.close()
            raise InputError(f"{path}: cannot read video (it holds no video stream)")
        # As players and ffmpeg choose: the default stream, else the largest picture.
        self._stream = max(
            streams,
            key=lambda stream: (
                bool(stream.disposition & av.stream.Disposition.default),
                (stream.codec_context.width or 0) * (stream.codec_context.height or 0),
            ),
        )
        self.streams = len(streams)
        video_format = self._stream.codec_context.format
        self._rgb = "rgb48le" if video_format and holds_deep_color(video_format) else "rgb24"
        self.rate = self._stream.average_rate or DEFAULT_RATE
        # AVI keeps no presentation times (its demuxer makes them up in decoding
        # order): its pictures are numbered by counting what the decoder gives back,
        # which it gives in the order they are shown.
        self._counted = "avi" in self._container.format.name.split(",")
        self._output_count = 0
        try:
            self._frame_of = self._index()
        except av.FFmpegError as exc:
            self._container.close()
            raise InputError(f"{path}: cannot read video ({exc})") from None
        except InputError:
            self._container.close()
            raise
        self._spoiled: dict[int, str] = {}  # frame number -> why its picture is wrong
        self._times = sorted(self._frame_of)  # frame n's presentation time: [n - 1]
        self.packets_decoded = 0  # packets sent to the decoder (a reader that seeks sends fewer)
        self._fed_key: int | None = None  # time of the last key packet sent to the decoder
        self._fed_latest: int | None = None  # the latest time sent to the decoder
        self._seek_misses = 0  # seeks that ended in reading from the start
        self._broken: str | None = None  # why no frame can be read any more
        self._pictures = self._decoded(self._container.demux(self._stream))
        self._position = 0
        self._ahead: tuple[int, Any, str | None] | None = None  # a picture past the one asked

    def _index(self) -> dict[int, int]:
        """Presentation time -> frame number (1-based), from the stream's packets."""
        stat = self.path.stat()  # the file as it is now: a changed file is indexed anew
        shown, self._hidden, keys, self._open_keys = _packet_times(
            str(self.path), stat.st_size, stat.st_mtime_ns, self._stream.index
        )
        self._key_times = sorted(keys)
        self._indexed = (stat.st_size, stat.st_mtime_ns)
        times = list(shown)
        if self._counted:  # by their order (see __init__)
            times = list(range(len(times)))
        if None in times:
            raise InputError(
                f"{self.path}: its packets carry no times to order its frames by; "
                "remux it (ffmpeg -i IN -c copy OUT.mkv)"
            )
        known = sorted({time for time in times if time is not None})
        return {time: number for number, time in enumerate(known, start=1)}

    def count(self) -> int:
        """Number of frames: the pictures the stream's packets hold."""
        return len(self._frame_of)

    def hdr_transfer(self) -> str | None:
        """The HDR transfer curve the stream says it is coded with (PQ, HLG), or None."""
        return HDR_TRANSFERS.get(int(self._stream.codec_context.color_trc or 0))

    def stream_read(self) -> str:
        """Which stream is read: ``#1 640x360``."""
        context = self._stream.codec_context
        return f"#{self._stream.index} {context.width}x{context.height}"

    def frame_spacing(self) -> tuple[float, float]:
        """The shortest and the longest time between two frames, in seconds (0, 0 for
        a single frame)."""
        times = sorted(self._frame_of)  # the frames' times, in the order they are shown
        steps = [later - earlier for earlier, later in zip(times, times[1:], strict=False)]
        if not steps or not self._stream.time_base:
            return 0.0, 0.0
        base = float(self._stream.time_base)
        return min(steps) * base, max(steps) * base

    def display_rotation(self) -> int:
        """Degrees a player turns the pictures by (the stream's display matrix, as
        phones store portrait video), 0 when it turns nothing."""
        import av

        with av.open(str(self.path)) as probe, contextlib.suppress(av.FFmpegError):
            for picture in probe.decode(probe.streams[self._stream.index]):
                return int(getattr(picture, "rotation", 0) or 0)
        return 0

    def declared_frames(self) -> int | None:
        """The frames the container's header gives the stream: its count, or its
        length at its rate (None when it says neither). More than :meth:`count` in a
        file cut short."""
        if self._stream.frames:  # counting the pictures an edit list hides
            return int(self._stream.frames) - self._hidden
        if self._stream.duration and self._stream.time_base:
            seconds = float(self._stream.duration * self._stream.time_base)
        elif self._container.duration:
            seconds = self._container.duration / 1_000_000  # AV_TIME_BASE
        else:
            return None
        return round(seconds * float(self.rate))

    def _decoded(
        self, packets: Iterator[Any]
    ) -> Generator[tuple[int, Any, str | None], None, None]:
        """(frame number, picture, why it is wrong or None), in the decoder's order.

        A packet the decoder refuses, or one it logs damage for (FFV1's slice CRCs,
        H.264's concealed macroblocks: the picture comes back, concealed), spoils its
        picture and every picture decoded after it up to the next key packet, as they
        are predicted from it; and the pictures shown before that key frame but
        decoded after it (an open GOP's leading pictures). A damaged leading picture
        spoils the pictures decoded after it too: HEVC forbids the pictures after a
        key frame to refer to its leading pictures, H.264 does not. A picture is
        judged by its own packet, whenever the decoder gives it back.
        """
        import av

        damage: str | None = None  # what spoils the packets decoded from now on
        damage_before_key: str | None = None  # for a key frame's leading pictures
        key_time: int | None = None
        decoded = 0  # packets sent, for a stream numbered by counting
        for packet in packets:
            if not packet.size:
                continue  # the demuxer's end marker: flushed below
            time = _time_of(packet)
            decoded += 0 if packet.is_discard else 1
            self.packets_decoded += 1
            if packet.is_keyframe:
                damage_before_key, damage, key_time = damage, None, time
                self._fed_key = time
            if time is not None and (self._fed_latest is None or time > self._fed_latest):
                self._fed_latest = time
            with _decoder_errors() as errors:
                try:
                    pictures = list(self._stream.decode(packet))
                    refused = None
                except av.FFmpegError as exc:
                    pictures, refused = [], exc
            told = [message for message in errors if _is_damage(message)]
            frame = decoded if self._counted else self._frame_of.get(time)  # type: ignore[arg-type]
            if refused is not None and self._counted:
                self._output_count += 1  # its place, as it gives back no picture
            why = None
            if refused is not None:
                why = f"frame {frame} does not decode ({refused})"
            elif told:
                why = f"frame {frame} is damaged ({told[0].strip()})"
            damage = why or damage
            leading = key_time is not None and time is not None and time < key_time
            own = (why or damage_before_key or damage) if leading else damage
            if own is not None and frame is not None and not packet.is_discard:
                self._spoiled[frame] = own
            yield from self._numbered(pictures)
        with contextlib.suppress(av.FFmpegError):
            yield from self._numbered(self._stream.decode(None))  # the pictures held back

    def _numbered(self, pictures: Any) -> Iterator[tuple[int, Any, str | None]]:
        """Each picture with its frame number and what spoils it (see _decoded)."""
        for picture in pictures:
            if self._counted:
                self._output_count += 1
                number: int | None = self._output_count
            else:
                time = _time_of(picture)
                number = self._frame_of.get(time) if time is not None else None
            if number is None:
                continue  # a picture of no packet's time: none of the frames counted
            damage = self._spoiled.pop(number, None)
            if damage is None and picture.is_corrupt:
                damage = f"frame {number} is damaged (the decoder marks it corrupt)"
            yield number, picture, damage

    def read(self, frame: int) -> np.ndarray:
        """The RGB image of frame ``frame`` (1-based); frames must be asked in order.
        8-bit, or 16-bit for a video of more than 8 bits a component.

        A frame that does not decode, or whose decoder logs damage, raises
        InputError, and reading goes on with the next; so do the frames predicted
        from it, up to the next key frame: decoded, they would be wrong without a
        word.
        """
        if self._broken is not None:
            raise InputError(self._broken)
        if frame <= self._position:
            raise InputError(f"{self.path}: frame {frame} asked after frame {self._position}")
        self._position = frame
        if frame > len(self._frame_of):
            raise InputError(f"{self.path}: has no frame {frame}")
        self._seek_towards(frame)
        while True:
            found = self._ahead if self._ahead is not None else next(self._pictures, None)
            self._ahead = None
            if found is None or found[0] > frame:  # shown in order: this one never came
                self._ahead = found
                why = self._spoiled.pop(frame, None)
                why = why or (
                    f"frame {frame} does not decode: the decoder gives back no picture for it "
                    "(as for a picture that refers to pictures before a cut: a clip cut at an "
                    "open GOP's key frame begins with some)"
                )
                raise InputError(f"{self.path}: {why}")
            number, picture, damage = found
            if number < frame:
                continue  # a frame not asked for
            if damage is not None and damage.startswith(f"frame {frame} "):
                raise InputError(f"{self.path}: {damage}")
            if damage is not None:
                raise InputError(
                    f"{self.path}: frame {frame} is predicted from a damaged one ({damage}; "
                    "the video has no key frame between them)"
                )
            return np.asarray(picture.to_ndarray(format=self._rgb))

    def _seek_towards(self, frame: int) -> None:
        """Seek to the key frame that ``frame`` is decoded from, when decoding has not
        reached it and it lies more than SEEK_PAST_FRAMES frames ahead; else decode on.

        Where a seek lands is checked (the first key packet from there must be at or
        before the frame): a container that keeps landing past it, or cannot seek,
        is read again from its start, as a reader that never seeks reads it, and
        after SEEK_MISSES such misses is not sought in again.
        """
        if self._counted or self._seek_misses >= SEEK_MISSES:
            return  # AVI counts frames from the start (see __init__); or seeks keep missing
        wanted = self._times[frame - 1]
        at = bisect.bisect_right(self._key_times, wanted) - 1
        if at < 0:
            return  # no key frame before it: decoding on is the only way there
        if at > 0 and self._key_times[at] in self._open_keys:
            # Its leading pictures refer to the pictures before it: decoded from the
            # key frame before, they are judged by their own packets as a reading
            # from the start judges them (the landing key frame's own leading
            # pictures, which may not decode, are shown before anything asked).
            at -= 1
        key = self._key_times[at]
        if self._fed_key is not None and key <= self._fed_key:
            return  # the decoder is past that key frame already
        if self._fed_key is None and at == 0:
            return  # the first key frame: decoding on from here reaches it anyway
        # Frame numbers: the key frame's, and that of the latest picture sent to decode.
        decoding = (
            0 if self._fed_latest is None else bisect.bisect_right(self._times, self._fed_latest)
        )
        if bisect.bisect_right(self._times, key) - decoding <= SEEK_PAST_FRAMES:
            return
        import av

        self._pictures.close()
        self._spoiled.clear()
        self._ahead = None
        # A container may land off its target (MPEG-TS, which has no index, lands a
        # few packets past a key frame's): packets up to the first key frame are
        # passed over, and a key frame past the frame asked for is a miss, tried
        # again from the key frame before.
        for target in reversed(self._key_times[max(0, at - SEEK_TRIES + 1) : at + 1]):
            try:
                self._container.seek(target, stream=self._stream, backward=True)
                packets = self._container.demux(self._stream)
                first = next(
                    (packet for packet in packets if packet.size and packet.is_keyframe), None
                )
            except av.FFmpegError:
                break
            landed = _time_of(first) if first is not None else None
            if first is not None and landed is not None and landed <= wanted:
                self._fed_key = self._fed_latest = None
                self._pictures = self._decoded(itertools.chain([first], packets))
                return
        self._seek_misses += 1
        index = self._stream.index
        self._container.close()
        try:
            stat = self.path.stat()
            if (stat.st_size, stat.st_mtime_ns) != self._indexed:
                # Its frames and key frames are those of the file as it was.
                self._broken = f"{self.path}: changed while it was read; run again"
                raise InputError(self._broken)
            self._container = av.open(str(self.path))
        except (av.FFmpegError, OSError) as exc:
            raise InputError(f"{self.path}: cannot read video ({exc})") from None
        self._stream = next(s for s in self._container.streams.video if s.index == index)
        self._fed_key = self._fed_latest = None
        self._pictures = self._decoded(self._container.demux(self._stream))

    def close(self) -> None:
        self._container.close()


@functools.lru_cache(maxsize=4)
def _packet_times(
    path: str, size: int, mtime_ns: int, stream_index: int
) -> tuple[tuple[int | None, ...], int, tuple[int, ...], frozenset[int]]:
    """The times of the pictures a stream's packets hold, in file order; how many
    packets an edit list hides (a cut's, decoded and not shown); the times of its key
    frames, to seek to; and those of the key frames with leading pictures (an open
    GOP's B-frames, decoded after the key frame and shown before it). One read of the
    whole file, kept for the next reader of the file as it is (its size and
    modification time are part of the key): a batch counts the frames, then reads
    them."""
    import av

    with av.open(path) as probe:
        sized = [packet for packet in probe.demux(probe.streams[stream_index]) if packet.size]
    shown = [packet for packet in sized if not packet.is_discard]
    times = tuple(_time_of(packet) for packet in shown)
    keys: list[int] = []
    open_keys: set[int] = set()
    key: int | None = None
    for packet, time in zip(shown, times, strict=True):
        if packet.is_keyframe and time is not None:
            key = time
            keys.append(time)
        elif key is not None and time is not None and time < key:
            open_keys.add(key)
    return times, len(sized) - len(shown), tuple(keys), frozenset(open_keys)


def _time_of(item: Any) -> int | None:
    """A packet's or picture's presentation time (its decoding time where it has none)."""
    time = item.pts if item.pts is not None else item.dts
    return int(time) if time is not None else None


DAMAGE_MESSAGES = (
    "CRC mismatch",  # FFV1's slice checksums
    "error while decoding",  # H.264 / HEVC: a macroblock or slice that failed
    "concealing",  # ... and the decoder's cover-up of it
    "Invalid NAL unit",
    "corrupt",
)
"""What decoders log, at error level, when the picture they give back is not the one coded."""


def _is_damage(message: str) -> bool:
    return any(words in message for words in DAMAGE_MESSAGES)


@contextlib.contextmanager
def _decoder_errors() -> Iterator[list[str]]:
    """The messages FFmpeg logs at error level meanwhile: PyAV passes its log on only
    when asked, and by default drops a message the same as the one before it, across
    the process (a second damaged frame, or the same frame read by a second reader,
    would go untold): both are set here and put back after, being global."""
    import av.logging

    level = av.logging.get_level()
    skip_repeated = av.logging.get_skip_repeated()
    av.logging.set_level(av.logging.ERROR)
    av.logging.set_skip_repeated(False)
    messages: list[str] = []
    try:
        with av.logging.Capture(local=False) as logs:
            yield messages
    finally:
        av.logging.set_level(level)
        av.logging.set_skip_repeated(skip_repeated)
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
        self._temporary = io.temporary_path(path)
        try:
            # Bit-exact: no date or random segment id, so that the same frames make the
            # same file, run after run (an archive's checksums, a rerun that confirms one).
            self._container = av.open(
                str(self._temporary), "w", format="matroska", options={"fflags": "+bitexact"}
            )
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
            # On the codec context: PyAV 19 deprecates the stream's own attributes.
            context = self._stream.codec_context
            context.width, context.height = image.shape[1], image.shape[0]
            context.pix_fmt = "gbrp16le" if deep else "bgr0"
            # Said in the file, so that players and editors do not guess: sRGB codes
            # (BT.709 primaries, the sRGB curve), RGB, full range.
            context.color_primaries, context.color_trc = SRGB_PRIMARIES, SRGB_TRANSFER
            context.colorspace, context.color_range = RGB_MATRIX, FULL_RANGE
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
