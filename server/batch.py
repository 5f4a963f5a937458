"""``lentimux batch``: render whole V+D sequences, pipelined, resumable.

Reader threads decode frames ahead of the GPU, the GPU (this thread, which
owns the renderer) renders them in order, writer threads encode behind it;
every queue between them is bounded, so memory stays flat on long shots.

Resume: every output is written atomically (temporary file, then rename) and
a manifest beside the outputs records, per frame, the hash of everything
that decides its pixels (the render options that have an effect, the profile
but for its name and description, input and output names; and the same per
output, without the other's name) and the size and mtime of its input and
output files, in each folder it writes into. Each finished frame's record is
appended to a journal beside it at once (see :class:`Manifest`), so a run
killed at any moment leaves only frames that were in flight to redo. A rerun
skips frames recorded as done with the same hash, or each output's own,
whose inputs and outputs are as they were (times to the second where one is
whole), and renders the rest.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shlex
import shutil
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field, replace
from fractions import Fraction
from pathlib import Path
from stat import S_ISREG
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from renderer import PIXELS_REVISION, __version__, io
from renderer.atlas import AtlasLayout
from renderer.color import recoded
from renderer.errors import InputError, LentimuxError
from renderer.io import LOSSLESS_EXTENSIONS
from renderer.loading import LoadedFrame, load_frame, packed_from_image
from renderer.pipeline import Renderer, RenderResult
from renderer.profiles import FractionFloat, Profile, load_profile
from renderer.temporal import colour_histogram, scene_window, steady_frame
from renderer.views import PANEL_ONLY_METHODS
from server.options import (
    RenderOptions,
    background_in_front_note,
    depth_size_note,
    panel_aspect_note,
)
from server.sequences import (
    canonical_pattern,
    format_frame,
    format_ranges,
    has_placeholder,
    has_printf_placeholder,
    is_video,
    names_regex,
    padding_hint,
    resolve,
    unread_files_hint,
)
from server.video import DEFAULT_RATE, LosslessVideoWriter, PackedVideoReader

MANIFEST_NAME = "lentimux-manifest.json"
MANIFEST_FORMAT = 1
"""Raised when a manifest's fields change meaning: a lentimux refuses a manifest of a
format after its own (it would drop what it does not know, and redo every frame)."""
JOURNAL_NAME = "lentimux-manifest.journal"
"""Each frame's record, a JSON line appended as it is made: rewriting a shot's whole
manifest for every frame costs more than rendering it by the ten-thousandth."""
JOURNAL_FOLD_MIN = 1000  # records a journal takes before it is folded in, at least
NS_PER_S = 1_000_000_000
ENCODED = "encoded"
"""A frame's status once it is in a video being written, until the video is in place."""
MISSING_SHOWN = 5  # missing frames named one per line; the rest as ranges
INPUTS_SHOWN = 3  # changed inputs named in a note; the rest counted
RANGE_TYPO_MISSING = 1000
"""Frames of a --frames range that may be missing before the range is taken for a typo
(when, too, more are missing than found)."""
LOCK_NAME = ".lentimux-batch.lock"
DEEP_COLOR_KINDS = {np.dtype(np.uint16): "16-bit", np.dtype(np.float32): "float"}
"""Colour of more than 8 bits a channel, by name: a video output holds 16 bits for it."""
MIN_FPS = 1 / 86400  # a frame a day: the slowest time-lapse a rate is given for
MAX_FPS = 1000.0
MAX_DEPTH_STEADY = 12  # frames either side: half a second of 24 frames/s
FPS_DENOMINATOR = 100_000  # --fps as a fraction: 30000/1001 given as 29.97002997 comes back


@dataclass(frozen=True)
class BatchJob:
    """One shot: where frames come from, where they go, how they are rendered."""

    color: str | None = None
    depth: str | None = None
    packed: str | None = None
    declipse: str | None = None
    panel: str | None = None
    atlas: str | None = None
    frames: list[int] | None = None
    options: RenderOptions = field(default_factory=RenderOptions)
    profiles_dir: Path | None = None
    on_error: Literal["stop", "skip"] = "stop"
    device: int | None = None
    readers: int = 2
    writers: int = 2
    queue: int = 4
    fps: float | None = None
    """Frame rate of a video output; None: the input video's, else DEFAULT_RATE."""
    force: bool = False
    """Replace existing output files that this folder's manifest does not record as
    written (by a batch there) as they are now; otherwise such files refuse the job."""
    depth_steady: int = 0
    """Frames on either side of each frame whose depth steadies its own
    (:mod:`renderer.temporal`); 0: none, each frame's depth as its file holds it."""


class JobSettings(BaseModel):
    """The settings of a batch job that are not render options: job-file keys and flags."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    color: str | None = None
    depth: str | None = None
    packed: str | None = None
    declipse: str | None = None
    output: str | None = None
    atlas: str | None = None
    frames: str | int | None = None
    on_error: Literal["stop", "skip"] = "stop"
    profiles_dir: str | None = None
    device: int | None = Field(None, ge=0)
    readers: int = Field(2, ge=1, le=64)
    writers: int = Field(2, ge=1, le=64)
    fps: FractionFloat | None = None
    quiet: bool = False
    depth_steady: int = 0

    @field_validator("frames", mode="before")
    @classmethod
    def _a_range_or_a_frame(cls, frames: object) -> object:
        # Said once, in the key's own terms, not as each member of the union refused it.
        if frames is not None and (isinstance(frames, bool) or not isinstance(frames, str | int)):
            shown = json.dumps(frames, default=str)  # as TOML writes it: true, not True
            raise ValueError(
                f'{shown} is no frames: give a range string such as "1-48" or "1-240:2", '
                "or a frame number"
            )
        return frames

    @field_validator("depth_steady")
    @classmethod
    def _a_reach(cls, reach: int) -> int:
        if (problem := _reach_problem(reach)) is not None:
            raise ValueError(problem)
        return reach

    @field_validator("fps")
    @classmethod
    def _a_frame_rate(cls, fps: float | None) -> float | None:
        if fps is not None and not MIN_FPS <= fps <= MAX_FPS:
            raise ValueError(
                f"{fps:g} frames/s is not a rate from a frame a day (1/86400) to {MAX_FPS:g}"
            )
        return fps


def _reach_problem(reach: int) -> str | None:
    """Why ``reach`` is no ``--depth-steady``, if it is not."""
    if type(reach) is int and 0 <= reach <= MAX_DEPTH_STEADY:  # not True, not 2.5
        return None
    return f"{reach} is not a number of frames either side from 0 (off) to {MAX_DEPTH_STEADY}"


JOB_PATH_KEYS = ("color", "depth", "packed", "declipse", "output", "atlas", "profiles_dir")
"""Job-file keys that hold paths: relative ones are relative to the job file."""


@dataclass
class BatchSummary:
    done: list[int] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)
    failed: dict[int, str] = field(default_factory=dict)
    seconds: float = 0.0
    interrupted: bool = False
    stopped: str | None = None
    """Why the run stopped early under ``--on-error stop``."""
    whole_video: bool = False
    """The job writes a video: rendered whole every run (a container cannot be resumed)."""

    @property
    def fps(self) -> float:
        return len(self.done) / self.seconds if self.seconds > 0 else 0.0


class StopBatch(Exception):
    """A frame failed under ``--on-error stop``."""


# -- inputs and outputs ------------------------------------------------------------------------


Signature = dict[str, list[int] | None]
"""A frame's inputs by role, each as [size, mtime in ns] (None: no file there)."""


@dataclass(frozen=True)
class FrameInputs:
    frame: int
    paths: dict[str, Path]
    neighbours: tuple[FrameInputs, ...] = ()
    """With ``--depth-steady``: the frames of the shot whose depth steadies this one's."""

    def signature(self, known: dict[Path, list[int] | None] | None = None) -> Signature:
        """Size and mtime of each input: a changed file is rendered again. A steadied
        frame's neighbours are inputs too (``depth of frame 12``): a neighbour changed
        is its depth changed. ``known``: signatures already taken, by file, and where
        this one's go (each file is a neighbour of 2N frames: looked at once a run)."""
        return _signatures(self.files(), known)

    def own_signature(self) -> Signature:
        """:meth:`signature` of the frame's own files alone."""
        return _signatures(self.paths)

    def files(self) -> dict[str, Path]:
        """The files of :meth:`signature`, by its keys."""
        files = dict(self.paths)
        for neighbour in self.neighbours:
            for role, path in neighbour.paths.items():
                files[neighbour_key(role, neighbour.frame)] = path
        return files


def neighbour_key(role: str, frame: int) -> str:
    """How a frame's signature names a neighbour's input: ``depth of frame 12``."""
    return f"{role} of frame {frame}"


def _signatures(
    files: dict[str, Path], known: dict[Path, list[int] | None] | None = None
) -> Signature:
    if known is None:
        return {key: _file_signature(path) for key, path in files.items()}
    for path in files.values():
        if path not in known:
            known[path] = _file_signature(path)
    return {key: known[path] for key, path in files.items()}


def _file_signature(path: Path) -> list[int] | None:
    """[size, mtime in ns] of a file, None where there is none (or something else is)."""
    try:
        stat = path.stat()
    except OSError:
        return None
    return [stat.st_size, stat.st_mtime_ns] if S_ISREG(stat.st_mode) else None


def _same_file(recorded: object, now: list[int] | None) -> bool:
    """Whether a file's signature now is the one recorded: the same size and mtime, or
    the same size and mtimes that agree to the second where one of them is a whole
    second. tar (and copies that keep seconds only) do so: a shot restored so is
    still the shot its records describe, and its outputs still this batch's."""
    if now is None or not isinstance(recorded, list) or len(recorded) != 2:
        return False
    if not all(type(value) is int for value in recorded):  # a damaged record: no match
        return False
    if recorded == now:
        return True
    (size, mtime), (size_now, mtime_now) = recorded, now
    whole = mtime % NS_PER_S == 0 or mtime_now % NS_PER_S == 0
    return size == size_now and whole and mtime // NS_PER_S == mtime_now // NS_PER_S


def _same_inputs(recorded: object, now: Signature) -> bool:
    """:func:`_same_file` for every input of a frame, by role."""
    return (
        isinstance(recorded, dict)
        and recorded.keys() == now.keys()
        and not _inputs_changed(recorded, now)
    )


def _inputs_changed(recorded: object, now: Signature) -> list[str]:
    """The inputs (by role, ``depth of frame 12`` for a neighbour) that are not as
    recorded: changed, gone, or new."""
    if not isinstance(recorded, dict):
        return sorted(now)
    return sorted(
        role
        for role in recorded.keys() | now.keys()
        if role not in recorded
        or role not in now
        or not (
            (recorded[role] is None and now[role] is None) or _same_file(recorded[role], now[role])
        )
    )


def _check_job(job: BatchJob) -> None:
    single = [
        flag for flag, value in (("--packed", job.packed), ("--declipse", job.declipse)) if value
    ]
    if not single and (job.color is None) != (job.depth is None):
        given, lacking = ("--color", "--depth") if job.depth is None else ("--depth", "--color")
        raise InputError(
            f"input: {given} is given, but no {lacking} pattern (in a job file: "
            f"{lacking.removeprefix('--')} = ...)"
        )
    if not single and (job.color is None or job.depth is None):
        raise InputError(
            "input: give --color and --depth patterns, --packed or --declipse "
            "(in a job file, lentimux batch JOB.toml: color = ... and depth = ..., "
            "or packed = ...)"
        )
    if len(single) > 1 or (single and (job.color is not None or job.depth is not None)):
        raise InputError("input: give --packed or --declipse alone, or --color with --depth")
    if job.declipse is not None and is_video(job.declipse):
        raise InputError(
            f"--declipse {job.declipse}: Declipse frames are read as images, not from video"
        )
    if job.panel is None and job.atlas is None:
        raise InputError("output: give -o PANEL_PATTERN and/or --atlas ATLAS_PATTERN")
    if (problem := _reach_problem(job.depth_steady)) is not None:  # a job built in Python
        raise InputError(f"depth_steady: {problem}")
    if job.atlas is not None and job.options.method in PANEL_ONLY_METHODS:
        raise InputError(
            f"--atlas {job.atlas}: method {job.options.method} makes the panel image only, no atlas"
        )
    for name, pattern in (("-o", job.panel), ("--atlas", job.atlas)):
        if pattern is None:
            continue
        if is_video(pattern):
            if Path(pattern).suffix.lower() != ".mkv":
                raise InputError(f"{name} {pattern}: video output is lossless FFV1 in .mkv only")
            if has_printf_placeholder(pattern):  # (a '#' may well be part of its name)
                raise InputError(
                    f"{name} {pattern}: a video is one file, its frames unnumbered; "
                    "for numbered frames give an image extension (.png, .tif, .exr)"
                )
            if not Path(pattern).parent.exists():
                raise InputError(
                    f"{name} {pattern}: directory {Path(pattern).parent} does not exist"
                )
            if Path(pattern).is_dir():  # told now, not after every frame is rendered
                raise InputError(f"{name} {pattern}: is a folder; a video output is a file")
            continue
        if not has_placeholder(pattern):
            raise InputError(
                f"{name} {pattern}: an output pattern needs a %04d or #### placeholder "
                "(or, for one video file, a name ending in .mkv)"
            )
        if not Path(pattern).suffix:
            raise InputError(
                f"{name} {pattern}: no file extension; give one of "
                f"{', '.join(LOSSLESS_EXTENSIONS)}, or .mkv for a video"
            )
        if Path(pattern).suffix.lower() not in LOSSLESS_EXTENSIONS:
            raise InputError(
                f"{name} {pattern}: outputs must be lossless ({', '.join(LOSSLESS_EXTENSIONS)}); "
                "lossy coding destroys the subpixel pattern"
            )
        if not Path(pattern).parent.exists():
            raise InputError(f"{name} {pattern}: directory {Path(pattern).parent} does not exist")


def _targets(pattern: str, frames: list[FrameInputs]) -> list[Path]:
    """The files an output pattern names for these frames (a video: the video itself), resolved."""
    if is_video(pattern):
        return [Path(pattern).resolve()]
    folder = Path(pattern).parent.resolve()  # once: the placeholder is in the file name
    return [folder / format_frame(pattern, inputs.frame).name for inputs in frames]


def _check_outputs(job: BatchJob, frames: list[FrameInputs]) -> None:
    """Refuse a job that would write any output over any of its inputs or over another
    of its outputs, or into a folder it reads as an input (its numbered outputs would
    be taken for frames next run)."""
    # By what each name reaches and by the name itself in its folder: an output
    # renamed over a link to an input replaces the link, the shot's frame there.
    input_at = {
        place: path
        for inputs in frames
        for path in inputs.paths.values()
        for place in (path.resolve(), path.parent.resolve() / path.name)
    }
    folders = {
        Path(source).resolve(): (role, source)
        for role, source in _inputs(job).items()
        if source is not None and Path(source).is_dir()
    }
    for flag, pattern in (("-o", job.panel), ("--atlas", job.atlas)):
        if pattern is None:
            continue
        read = folders.get(Path(pattern).parent.resolve())
        if read is not None:
            raise InputError(
                f"{flag} {pattern}: writes into {read[1]}, which --{read[0]} reads frames from; "
                "give the outputs another folder"
            )
        try:
            targets = _targets(pattern, frames)
        except InputError as exc:  # a pattern format_frame cannot fill: named by its flag
            raise InputError(f"{flag} {exc}") from None
        for target in targets:
            source = input_at.get(target) or input_at.get(target.resolve())
            if source is not None:
                raise InputError(f"{flag} {pattern}: would overwrite the input {source}")
        if targets:  # told now, not after each frame is rendered
            longest = max(targets, key=lambda target: len(os.fsencode(target.name)))
            try:
                io.check_name_fits(longest)
            except InputError as exc:
                raise InputError(f"{flag} {pattern}: {exc}") from None
    if job.panel is not None and job.atlas is not None:
        # Over every frame: p_%04d and p_%d part at frame 1 and meet at 1000.
        panels = set(_targets(job.panel, frames))
        for target in _targets(job.atlas, frames):
            if target in panels:
                raise InputError(
                    f"--atlas {job.atlas}: names {target}, as -o {job.panel} does; "
                    "one would overwrite the other"
                )


def _check_range(job: BatchJob, present: list[int], missing: int) -> None:
    """A --frames range most of whose frames, and more than RANGE_TYPO_MISSING, have no
    input is a typo (1-5000000 for 1-500): told before anything else, where each frame
    would otherwise be reported, and recorded, as missing."""
    if job.frames is None or missing <= max(RANGE_TYPO_MISSING, len(present)):
        return
    found = format_ranges(present) or "none"
    raise InputError(
        f"--frames {format_ranges(job.frames)}: {missing} of its {len(job.frames)} "
        f"frames have no input (the inputs have frames {found}); give the frames to render"
    )


def gather_inputs(
    job: BatchJob, log: Callable[[str], None] | None = None
) -> tuple[list[FrameInputs], dict[int, str]]:
    """The frames to consider, and those that are missing (frame -> reason); a range
    that names far more frames than the inputs have is refused (see _check_range).
    ``log`` is told of a video that holds far fewer frames than its container says."""
    if job.packed is not None and is_video(job.packed):
        video = Path(job.packed)
        if video.is_dir():
            raise InputError(f"{video}: is a folder, not a video file")
        if not video.is_file():
            raise InputError(f"{video}: no such file")
        reader = PackedVideoReader(video)
        try:
            count, declared = reader.count(), reader.declared_frames()
            turned = reader.display_rotation() if log is not None else 0
            shortest, longest = reader.frame_spacing()
            streams, stream_read, rate = reader.streams, reader.stream_read(), reader.rate
            hdr = reader.hdr_transfer()
        finally:
            reader.close()
        if hdr is not None and log is not None:
            log(
                f"batch: note: {video} is coded with the {hdr} HDR curve; its codes are read "
                "as sRGB codes, so its colours come out flat (convert it to SDR first)"
            )
        if streams > 1 and log is not None:
            log(f"batch: note: {video} has {streams} video streams: reading {stream_read}")
        if log is not None and _video_outputs(job) and shortest > 0 and longest > 1.25 * shortest:
            # Frames are written at one rate: their times in the source are not kept.
            log(
                f"batch: note: {video} has a variable frame rate (frames {shortest:.3g} to "
                f"{longest:.3g} s apart); a video output has a constant {float(rate):g} "
                "frames/s, so its frames' times differ from the source's"
            )
        if turned and log is not None:
            log(
                f"batch: note: {video}: a player shows its pictures turned {turned} degrees "
                "(its display matrix); lentimux reads them as stored, not turned"
            )
        if count == 0:
            raise InputError(f"{video}: holds no frame (cut short, or not a video?)")
        if log is not None and declared is not None and count < 0.9 * declared - 1:
            log(
                f"batch: note: {video}: its container says {declared} frames, its stream "
                f"holds {count}: cut short? (the {count} are its frames here)"
            )
        # In order, however --frames lists them: a video is read forwards.
        wanted = sorted(job.frames) if job.frames is not None else list(range(1, count + 1))
        present = [FrameInputs(n, {"packed": video}) for n in wanted if 1 <= n <= count]
        _check_range(job, [inputs.frame for inputs in present], len(wanted) - len(present))
        near = _near_frames(job, present, count) if job.depth_steady else set()
        shot = [FrameInputs(n, {"packed": video}) for n in sorted(near)]
        return _with_neighbours(job, present, shot), {
            n: f"{video} has no frame {n} (its frames are 1 to {count})"
            for n in wanted
            if not 1 <= n <= count
        }
    roles: dict[str, str | None] = {"color": job.color, "depth": job.depth}
    if job.packed:
        roles = {"packed": job.packed}
    elif job.declipse:
        roles = {"declipse": job.declipse}
    found: dict[str, dict[int, Path]] = {}
    missing: dict[int, str] = {}
    asked_for: set[int] = set()  # frames of --frames that some input lacks
    for role, source in roles.items():
        assert source is not None
        folder = Path(source).parent
        if not Path(source).is_dir() and not folder.is_dir():
            raise InputError(f"--{role} {source}: directory {folder} does not exist")
        files, absent = resolve(source, job.frames)
        if not files:
            asked = f" for --frames {format_ranges(job.frames)}" if job.frames else ""
            hints = padding_hint(source) + unread_files_hint(source)
            raise InputError(f"--{role} {source}: no file matches{asked}{hints}")
        found[role] = files
        asked_for.update(absent)
    numbers = sorted(set().union(*(files.keys() for files in found.values())) | asked_for)
    if not numbers:
        raise InputError(f"input: no frames found for {', '.join(str(s) for s in roles.values())}")
    complete = [n for n in numbers if all(n in files for files in found.values())]
    _check_range(job, complete, len(numbers) - len(complete))
    frames = []
    for number in numbers:
        paths = {role: files[number] for role, files in found.items() if number in files}
        if len(paths) < len(roles):
            lacking = [
                f"{role} file {_expected(str(roles[role]), number)}"
                for role in roles
                if role not in paths
            ]
            missing[number] = f"missing {' and '.join(lacking)}"
            continue
        frames.append(FrameInputs(number, paths))
    if job.depth_steady and frames:
        # A frame's neighbours are the shot's, whatever --frames takes: frames 1-100
        # and then 101-200 are the frames of one run of 1-200.
        whole = replace(job, frames=None, depth_steady=0)
        shot = frames if job.frames is None else gather_inputs(whole)[0]
        frames = _with_neighbours(job, frames, shot)
    return frames, missing


def _near_frames(job: BatchJob, frames: list[FrameInputs], count: int) -> set[int]:
    """The numbers, from 1 to ``count``, within ``--depth-steady`` of one of ``frames``."""
    reach = job.depth_steady
    return {
        number
        for inputs in frames
        for number in range(max(1, inputs.frame - reach), min(count, inputs.frame + reach) + 1)
    }


def _with_neighbours(
    job: BatchJob, frames: list[FrameInputs], shot: list[FrameInputs]
) -> list[FrameInputs]:
    """``frames``, each with the ``--depth-steady`` frames of ``shot`` (its frames in
    order) on either side of it: by place, not by number, so that a shot numbered in
    tens, or with a frame missing, still has its neighbours."""
    reach = job.depth_steady
    if not reach:
        return frames
    place = {inputs.frame: index for index, inputs in enumerate(shot)}

    def around(frame: int) -> tuple[FrameInputs, ...]:
        if frame not in place:  # a file that came between two listings: none this run
            return ()
        index = place[frame]
        window = shot[max(0, index - reach) : index + reach + 1]
        return tuple(neighbour for neighbour in window if neighbour.frame != frame)

    return [replace(inputs, neighbours=around(inputs.frame)) for inputs in frames]


def _expected(source: str, frame: int) -> str:
    """Where frame ``frame`` of the input ``source`` (a pattern or a folder) was looked for."""
    return (
        f"frame {frame} in {source}" if Path(source).is_dir() else str(format_frame(source, frame))
    )


def _inputs(job: BatchJob) -> dict[str, str | None]:
    inputs = {"color": job.color, "depth": job.depth, "packed": job.packed}
    if job.declipse is not None:  # absent otherwise, so that earlier manifests still match
        inputs["declipse"] = job.declipse
    return inputs


def _canonical_options(job: BatchJob, profile: Profile) -> dict[str, Any]:
    """The job's options as they decide pixels: one given at the value it takes when
    left out is left out (``--disparity 24`` with a profile of D = 24 is the same job).

    D and c count only where nothing but the profile sets them: a packed frame's
    WOWvx header can set both, a disparity map its own D and c = 0.
    """
    options = job.options.model_dump(mode="json")
    depth = profile.depth
    unset_means = {
        "views": profile.views.count,
        "depth_kind": depth.kind,
        "near": depth.near,
        "far": depth.far,
    }
    kind = job.options.depth_kind or depth.kind
    if kind != "disparity" and job.packed is None and job.declipse is None:
        unset_means |= {"disparity": depth.max_disparity, "convergence": depth.convergence}
    for name, value in unset_means.items():
        if options[name] is not None and options[name] == value:
            options[name] = None
    for name in job.options.without_effect(profile):  # whatever it says, it decides nothing
        options.pop(name, None)
    return options


def _params_hash(job: BatchJob, profile: Profile, output_dir: Path) -> str:
    """What decides the pixels of a frame (:func:`_decided_by`), hashed."""
    return _hash_of(_decided_by(job, profile, output_dir))


def _hash_of(decided_by: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(decided_by, sort_keys=True).encode()).hexdigest()[:16]


def _decided_by(job: BatchJob, profile: Profile, output_dir: Path) -> dict[str, Any]:
    """What decides the pixels of a frame. Paths count relative to the output folder
    (where the manifest lives), so that the same job run from another folder, or typed
    with absolute paths, or moved with its files, is the same job, and patterns by the
    names they give (``####`` is ``%04d``); the profile by its contents, not by how it
    was named."""

    home = os.path.realpath(output_dir)

    def where(path: str | None) -> str | None:
        if path is None:
            return None
        real = os.path.realpath(canonical_pattern(path))  # links resolved: one file, one name
        try:
            return os.path.relpath(real, home)
        except ValueError:  # another drive (Windows): no relative path
            return real

    options = _canonical_options(job, profile)
    del options["profile"]
    if job.packed is None and job.declipse is None:
        del options["packed_halves"]  # read by packed frames alone
    # The profile by what it holds: its name and description decide no pixel.
    lens_and_panel = profile.model_dump(mode="json", exclude={"name", "description"})
    decided_by = {
        "pixels_revision": PIXELS_REVISION,
        "options": options,
        "profile": lens_and_panel,
        "outputs": {"panel": where(job.panel), "atlas": where(job.atlas)},
        "inputs": {role: where(path) for role, path in _inputs(job).items()},
    }
    if job.depth_steady:  # only then: the jobs of before are the same jobs as they were
        decided_by["depth_steady"] = job.depth_steady
    return decided_by


def _role_hashes(job: BatchJob, profile: Profile) -> dict[str, str]:
    """Per output role (``panel``, ``atlas``) the job's hash as if it wrote that one
    alone, its paths counted from that output's own folder (a panel-only job counts
    from the panels' folder, a quilt-only one from the quilts')."""
    hashes = {}
    for role, pattern in (("panel", job.panel), ("atlas", job.atlas)):
        if pattern is not None:
            decided_by = _decided_by(job, profile, Path(pattern).parent)
            hashes[role] = _hash_of({**decided_by, "outputs": {role: decided_by["outputs"][role]}})
    return hashes


def _note_other_settings(
    manifest: Manifest,
    todo: list[FrameInputs],
    decided_by: dict[str, Any],
    log: Callable[[str], None],
    known: dict[Path, list[int] | None] | None = None,
) -> None:
    """Say why frames to render were done before: from inputs changed since (which), or
    by a job of other settings (which, from what decided each frame's run, where the
    manifest kept it)."""
    changes: set[str] = set()
    unknown = again = 0
    reread: dict[str, None] = {}  # input files changed since frames were done, in order
    refreshed = 0
    for inputs in todo:
        record = manifest.done_record(inputs.frame)
        if record is None:
            continue
        if manifest.made_by_this_job(record, _outputs(manifest.job, inputs.frame)):
            # The same job: its inputs changed (told here), or its outputs (there to see).
            if changed := _inputs_changed(record.get("inputs"), inputs.signature(known)):
                refreshed += 1
                files = inputs.files()
                # By file: one video holds every frame; a neighbour no more one, by role.
                reread.update((str(files.get(role, role)), None) for role in changed)
            continue
        again += 1
        number = _run_number(record)
        made_by = manifest.runs.get(number, {}).get("decided_by") if number is not None else None
        if isinstance(made_by, dict):
            changes.update(_changed(made_by, decided_by))
        else:
            unknown += 1
    if refreshed:
        names = list(reread)
        shown = ", ".join(names[:INPUTS_SHOWN]) + (
            f" and {len(names) - INPUTS_SHOWN} more" if len(names) > INPUTS_SHOWN else ""
        )
        were, they = ("was", "it is") if refreshed == 1 else ("were", "they are")
        log(
            f"batch: note: {_frames_count(refreshed)} of this run {were} done from inputs "
            f"that changed since ({shown}): {they} rendered again"
        )
    if not again:
        return
    told = [f"changed: {', '.join(sorted(changes))}"] if changes else []
    if unknown:
        told.append("or made by a lentimux that kept no record of its settings")
    were, they = ("was", "it is") if again == 1 else ("were", "they are")
    log(
        f"batch: note: {_frames_count(again)} of this run {were} done by another job "
        f"({'; '.join(told)}): {they} rendered again"
    )


def _frames_count(count: int) -> str:
    return f"{count} frame{'' if count == 1 else 's'}"


def _changed(before: Any, now: Any, prefix: str = "") -> list[str]:
    """The keys (dotted) at which two of _decided_by's answers differ."""
    if isinstance(before, dict) and isinstance(now, dict):
        return [
            change
            for key in sorted(before.keys() | now.keys())
            for change in _changed(before.get(key), now.get(key), f"{prefix}{key}.")
        ]
    return [] if before == now else [prefix.rstrip(".")]


# -- the manifest -------------------------------------------------------------------------------


class Manifest:
    """Per-frame status beside the outputs.

    Every record is appended (and fsync'ed) to the journal beside the manifest as
    it is made; the journal is folded into the manifest, rewritten atomically,
    when it has grown as long as the manifest (so each record is rewritten a
    bounded number of times), on :meth:`save` and at the end of the run. A
    killed run's journal is read back, and folded in, by the next.
    """

    def __init__(
        self,
        path: Path,
        params_hash: str,
        profile: Profile,
        job: BatchJob,
        decided_by: dict[str, Any] | None = None,
        writable: bool = True,
        role_hashes: dict[str, str] | None = None,
    ) -> None:
        self.path, self.params_hash, self.job = path, params_hash, job
        # Each output's own hash, with the other output's name left out: a frame whose
        # panel this job's settings made is done for a job of that panel alone (the
        # same shot, --atlas dropped), and the reverse (see _role_hashes).
        self.role_hashes = role_hashes or {}
        self.journal_path = path.with_name(JOURNAL_NAME)
        self._journal: Any = None  # the open journal, appended to
        self._journaled = 0  # records in the journal, not yet in the manifest
        self.frames: dict[str, dict[str, Any]] = {}
        self._encoded: dict[str, dict[str, Any]] = {}  # frames in a video being written
        # The runs that made the frames, by number (each frame record names its run):
        # what made a frame stays known when later runs, on other versions, skip it.
        self.runs: dict[int, dict[str, Any]] = {}
        # Every file a run wrote here (frames' files and videos), by name, as [size,
        # mtime] when written: what vouches for a file a later job may replace (frame
        # records are replaced by other jobs into the same folder; the files stay theirs).
        self.files: dict[str, Any] = {}
        # Names a run is about to write, not yet recorded as written (see claim).
        self.claims: set[str] = set()
        self._journal_cut = False  # a journal write failed: the next line starts afresh
        self.damaged: str | None = None
        """Why the manifest there could not be read whole, if it could not: copied aside
        as ``<name>.damaged`` at the first save (see save)."""
        self._kept_aside = False
        if path.exists() and not path.is_file():
            raise InputError(f"{path}: is not a file; the batch manifest is kept there")
        if path.exists():
            try:
                body = json.loads(path.read_text(encoding="utf-8"))
                _check_format(path, body)
                frames, runs = body["frames"], body.get("runs", [])
                legacy = body.get("versions")  # before runs: one set for the whole manifest
                self._add_files(body.get("files"))
                self._add_claims(body.get("claims"))
                if "format" not in body:
                    # Before files were vouched for: the video a run of then wrote here.
                    outputs = body.get("outputs")
                    named = outputs.values() if isinstance(outputs, dict) else []
                    self._add_claims(
                        [Path(n).name for n in named if isinstance(n, str) and is_video(n)]
                    )
            except (ValueError, KeyError, TypeError, AttributeError) as exc:
                frames, runs, legacy = {}, [], None
                if isinstance(exc, json.JSONDecodeError):
                    self.damaged = f"not JSON from line {exc.lineno}, cut short or overwritten"
                elif isinstance(exc, UnicodeDecodeError):
                    self.damaged = "not UTF-8 text"
                else:
                    self.damaged = "not a lentimux manifest"
            # A damaged manifest (or damaged entries) costs re-rendering, never a wrong skip.
            if isinstance(frames, dict):
                self.frames = {
                    number: record
                    for number, record in frames.items()
                    if number.isdigit() and isinstance(record, dict)
                }
                if len(self.frames) < len(frames):
                    dropped = len(frames) - len(self.frames)
                    self.damaged = f"{dropped} of its {len(frames)} frame records unreadable"
            elif self.damaged is None:
                self.damaged = "its frames are not a table"
            for run in runs if isinstance(runs, list) else []:
                self._add_run(run)
            if isinstance(legacy, dict) and not self.runs:
                # What little a manifest of before kept: run 0, for the frames it made.
                self.runs[0] = {"run": 0, "versions": legacy}
                for record in self.frames.values():
                    record.setdefault("run", 0)
        replayed = self._replay_journal()
        # What a run killed while writing claimed: its files, as they are now, are its own
        # (in place or not: a file there before was one its run was free to replace).
        for name in sorted(self.claims):
            signature = _file_signature(self.path.parent / name)
            if signature is not None:
                self.files[name] = signature
        self.claims.clear()
        # A file gone or changed since it was written is vouched for no more.
        self.files = {
            name: signature
            for name, signature in self.files.items()
            if _same_file(signature, _file_signature(self.path.parent / name))
        }
        self.run: dict[str, Any] = {
            # Past every run known or named: a lost entry never lends its number twice.
            "run": max(self.runs.keys() | self._runs_named(), default=0) + 1,
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "versions": _versions(),  # the GL renderer's joins once it is open
            # What decided its frames: a later run of other settings says what changed.
            "decided_by": decided_by,
        }
        self.runs[self.run["run"]] = self.run
        self._run_journaled = False
        self.header: dict[str, Any] = {
            "format": MANIFEST_FORMAT,
            "lentimux": __version__,
            "params_hash": params_hash,
            "profile": profile.model_dump(mode="json"),
            "options": job.options.model_dump(mode="json"),
            "inputs": _inputs(job),
            "outputs": {"panel": job.panel, "atlas": job.atlas},
        }
        # A killed run's records: into the manifest, the journal started afresh (on
        # storage that cannot be written, read only: the run writes nothing there).
        if replayed and writable:
            self.save()

    def _replay_journal(self) -> bool:
        """Apply a journal left by a run that did not end; whether there was one."""
        if self.journal_path.is_dir():
            raise InputError(f"{self.journal_path}: is not a file; the batch journal is kept there")
        try:
            lines = self.journal_path.read_bytes().splitlines()
        except FileNotFoundError:
            return False
        except OSError as exc:
            raise InputError(f"{self.journal_path}: cannot read: {exc.strerror}") from None
        for line in lines:
            try:
                entry = json.loads(line)
                if "run" in entry:  # the killed run's own line: what made its frames
                    self._add_run(entry["run"])
                    continue
                if "claim" in entry:  # files it was about to write
                    self._add_claims(entry["claim"])
                    continue
                if "unclaim" in entry:  # ... and then did not (none of them changed)
                    if isinstance(entry["unclaim"], list):
                        self.claims.difference_update(entry["unclaim"])
                    continue
                if "frame" not in entry:  # files written beside a video (see record)
                    self._add_files(entry["files"])
                    if isinstance(entry["files"], dict):
                        self.claims.difference_update(entry["files"])
                    continue
                number, record = entry["frame"], entry["record"]
            except (ValueError, KeyError, TypeError):
                continue  # a line cut short by the kill: that frame is rendered again
            if isinstance(number, str) and number.isdigit() and isinstance(record, dict):
                self.frames[number] = record
                self._add_files(entry.get("files"))
        return True

    def _add_claims(self, names: object) -> None:
        if isinstance(names, list):
            self.claims.update(name for name in names if isinstance(name, str))

    def _add_files(self, files: object) -> None:
        """Take in a manifest's or a journal line's files (name -> [size, mtime])."""
        if isinstance(files, dict):
            for name, signature in files.items():
                if isinstance(name, str) and isinstance(signature, list):
                    self.files[name] = signature

    def _add_run(self, run: object) -> None:
        number = _run_number(run)
        if isinstance(run, dict) and number is not None:
            self.runs[number] = run

    def _runs_named(self) -> set[int]:
        """The run numbers some frame record (or the record a failure kept) names."""
        named = set()
        for record in self.frames.values():
            for made in (record, record.get("done_before")):
                number = _run_number(made)
                if number is not None:
                    named.add(number)
        return named

    def _runs_in_use(self) -> list[dict[str, Any]]:
        """The runs some frame names, in order."""
        named = self._runs_named()
        return [self.runs[number] for number in sorted(self.runs) if number in named]

    def done_record(self, frame: int) -> dict[str, Any] | None:
        """The record of the run that made frame ``frame``'s outputs, if one did: its own,
        or the one a later run that failed without writing kept (``done_before``)."""
        record = self.frames.get(str(frame))
        if isinstance(record, dict) and record.get("status") != "done":
            record = record.get("done_before")
        return record if isinstance(record, dict) and record.get("status") == "done" else None

    def made_by_this_job(self, record: dict[str, Any], outputs: dict[str, Path]) -> bool:
        """Whether this job's settings made ``record``'s outputs of these roles: its whole
        hash, or each role's own (see role_hashes)."""
        if record.get("params") == self.params_hash:
            return True
        roles = record.get("roles")
        return (
            isinstance(roles, dict)
            and all(role in self.role_hashes for role in outputs)
            and all(roles.get(role) == self.role_hashes[role] for role in outputs)
        )

    def is_done(
        self, inputs: FrameInputs, outputs: dict[str, Path], inputs_now: Signature | None = None
    ) -> bool:
        """Done with this job's hash, from these inputs (``inputs_now``: their signature,
        if taken), its outputs (by role) as written: one cut short or replaced since is
        made again."""
        record = self.done_record(inputs.frame)
        if record is None:
            return False
        if inputs_now is None:
            inputs_now = inputs.signature()
        written = record.get("written", {})
        outputs_now = {role: _file_signature(path) for role, path in outputs.items()}
        return (
            self.made_by_this_job(record, outputs)
            and _same_inputs(record.get("inputs"), inputs_now)
            and isinstance(written, dict)
            # Each output there (a signature at all), and as written where recorded.
            and all(
                sig is not None and (role not in written or _same_file(written[role], sig))
                for role, sig in outputs_now.items()
            )
        )

    def wrote(self, path: Path, frame: int | None = None, role: str | None = None) -> bool:
        """Whether the file at ``path`` is, as it is now, one a run recorded here wrote:
        by its name in this folder, or (``frame``, ``role``) as that frame's record has
        it (a manifest of before the files were kept)."""
        now = _file_signature(path)
        if now is None:
            return False
        here = path.parent.resolve() == self.path.parent.resolve()
        if here and _same_file(self.files.get(path.name), now):
            return True
        record = self.frames.get(str(frame)) if frame is not None else None
        for made in (record, record.get("done_before") if isinstance(record, dict) else None):
            written = made.get("written") if isinstance(made, dict) else None
            if isinstance(written, dict) and _same_file(written.get(role), now):
                return True
        return False

    def wrote_video(self, path: Path) -> None:
        """The video at ``path`` is finished: vouch for it as it is now."""
        self.files[path.name] = _file_signature(path)
        self.claims.discard(path.name)

    def claim(self, names: list[str]) -> None:
        """Files of these names are about to be written here: journaled first, so that a
        run killed once they are in place, before its record of them, leaves files the
        next run knows for its own."""
        self.claims.update(names)
        self._write_journal({"claim": names})

    def unclaim(self, names: list[str]) -> None:
        """The files of these names were not written after all (none of them changed)."""
        claimed = [name for name in names if name in self.claims]
        if claimed:
            self.claims.difference_update(claimed)
            self._write_journal({"unclaim": claimed})

    def claim_videos(self, names: list[str]) -> None:
        """The videos of these names are about to be put in place (see claim)."""
        if names:
            self.claims.update(names)
            self.save()

    def record(self, frame: int, status: str, *, journal: bool = True, **details: Any) -> None:
        """Record a frame: appended to the journal at once (``journal=False``: kept for
        the next :meth:`save`, for many records made at once). The files of its
        ``written`` signatures (by role) that lie in this manifest's folder are vouched
        for by name (see wrote)."""
        record = {"status": status, "params": self.params_hash, "run": self.run["run"], **details}
        if self.role_hashes:
            record["roles"] = self.role_hashes
        folder = self.path.parent.resolve()
        written = details.get("written") or {}
        here = {
            path.name: written[role]
            for role, path in _outputs(self.job, frame).items()
            if written.get(role) is not None and path.parent.resolve() == folder
        }
        self.files.update(here)
        self.claims.difference_update(here)
        if status == ENCODED:
            # Into a video not yet written: the records of the video there stand until
            # this one replaces it (a run interrupted or stopped writes none). The
            # frame's numbered files beside it (-o shot.mkv --atlas q_%04d.png) are in
            # place, and vouched for at once.
            self._encoded[str(frame)] = record
            if journal and here:
                self._write_journal({"files": here})
            return
        self.frames[str(frame)] = record
        if not journal:
            return
        # Folded in once it holds as many records as the manifest does: the manifest
        # doubles between rewrites, so each record is rewritten a few times, not once
        # a frame.
        if self._journaled >= max(JOURNAL_FOLD_MIN, len(self.frames) - self._journaled):
            self.save()  # this record with them
            return
        entry: dict[str, Any] = {"frame": str(frame), "record": record}
        if here:
            entry["files"] = here
        self._write_journal(entry)
        self._journaled += 1

    def _write_journal(self, entry: dict[str, Any]) -> None:
        """Append ``entry`` to the journal as one JSON line, on disk before this returns."""
        try:
            if self._journal is None:
                # Unbuffered: a write that fails (a full disk) leaves nothing behind to
                # be written again, out of place, when the journal is closed.
                self._journal = open(self.journal_path, "ab", buffering=0)  # noqa: SIM115
            line = json.dumps(entry) + "\n"
            if not self._run_journaled:  # ahead of its first record: a kill keeps both
                line = json.dumps({"run": self.run}) + "\n" + line
            if self._journal_cut:  # after a line a failed write cut short: a line of its own
                line = "\n" + line
            self._journal_cut = True
            data = memoryview(line.encode())
            while data:  # an unbuffered write may take only part of it
                data = data[self._journal.write(data) :]
            os.fsync(self._journal.fileno())
            self._journal_cut = False
            self._run_journaled = True  # written: a write that failed writes it again
        except OSError as exc:
            raise InputError(f"{self.journal_path}: cannot write: {exc.strerror}") from None

    def mark_done(self, status: str) -> None:
        """Every frame recorded as ``status`` is done (the video they went into is written)."""
        for record in self.frames.values():
            if record.get("status") == status:  # from a run before such records were held
                record["status"] = "done"
        for frame, record in self._encoded.items():
            self.frames[frame] = {**record, "status": "done"}
        self._encoded.clear()
        self.save()

    def record_failure(
        self,
        frame: int,
        reason: str,
        outputs_untouched: bool,
        journal: bool = True,
        written: dict[str, Any] | None = None,
    ) -> None:
        """A failed frame. When it failed before anything was written, its outputs are
        still those of the last run that made them: that run's record is kept with it
        (``done_before``), so that a run that fails (a mistyped pattern, a corrupt
        input) costs nothing when the job that made them is run again. ``written``:
        the signatures of the outputs there after a failure part-way through writing."""
        previous = self.frames.get(str(frame))
        details: dict[str, Any] = {"error": reason}
        if written is not None:
            details["written"] = written
        if outputs_untouched and previous is not None:
            done = previous if previous.get("status") == "done" else previous.get("done_before")
            if isinstance(done, dict) and done.get("status") == "done":
                details["done_before"] = done
        self.record(frame, "failed", journal=journal, **details)

    def save(self) -> None:
        """Rewrite the manifest with every record, then drop the journal it now holds."""
        body = {
            **self.header,
            "files": dict(sorted(self.files.items())),
            "claims": sorted(self.claims),
            "runs": self._runs_in_use(),
            "frames": dict(sorted(self.frames.items(), key=lambda kv: int(kv[0]))),
        }
        if self.damaged is not None and not self._kept_aside and self.path.is_file():
            # What little it may still tell of the outputs there is not thrown away;
            # copied, so that a kill now leaves it in place as well.
            try:
                shutil.copyfile(self.path, self.path.with_name(self.path.name + ".damaged"))
            except OSError as exc:
                raise InputError(f"{self.path}: cannot keep aside: {exc.strerror}") from None
            self._kept_aside = True
        io.write_text(self.path, json.dumps(body, indent=1))
        # After the manifest is in place: killed in between, the journal is read back
        # over the manifest that already holds it, which changes nothing.
        self.close()
        try:
            self.journal_path.unlink(missing_ok=True)
        except OSError as exc:
            raise InputError(f"{self.journal_path}: cannot remove: {exc.strerror}") from None
        self._journaled = 0
        self._run_journaled = False  # a new journal starts with the run again

    def close(self) -> None:
        """Close the journal (kept on disk until :meth:`save` folds it in)."""
        if self._journal is not None:
            with contextlib.suppress(OSError):  # unbuffered: nothing is left to write
                self._journal.close()
            self._journal = None


def _check_format(path: Path, body: Any) -> None:
    """Refuse a manifest that a later lentimux wrote in a format of its own."""
    form = body.get("format", 1) if isinstance(body, dict) else 1
    if isinstance(form, int) and not isinstance(form, bool) and form > MANIFEST_FORMAT:
        raise InputError(
            f"{path}: written by lentimux {body.get('lentimux', '?')} in manifest format {form}; "
            f"this lentimux ({__version__}) knows format {MANIFEST_FORMAT}: run that version, "
            "or give another folder"
        )


def _run_number(entry: object) -> int | None:
    """The run an entry (a run, a frame record) names, if it is one; a damaged one names none."""
    number = entry.get("run") if isinstance(entry, dict) else None
    return number if isinstance(number, int) and not isinstance(number, bool) else None


def _versions() -> dict[str, str]:
    """What makes this run's frames, for the record (not hashed: a library update that
    changed pixels comes with a raised PIXELS_REVISION). The modules' own versions, so
    that a build from source is named as well as a wheel."""
    import platform

    import av
    import moderngl
    import OpenImageIO

    return {
        "lentimux": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "moderngl": moderngl.__version__,  # type: ignore[attr-defined]
        "OpenImageIO": OpenImageIO.__version__,
        "av": av.__version__,
    }


class Manifests:
    """The manifests of every folder a job writes into (panels and quilts may go to two).

    A frame is done only where each of them says so, and each records what this
    job did: a job that writes into another job's folder leaves that job's
    record of its frames there replaced, so the other job, run again, renders
    them again rather than skip files it no longer made.
    """

    def __init__(self, manifests: list[Manifest]) -> None:
        self.manifests = manifests

    def is_done(
        self, inputs: FrameInputs, outputs: dict[str, Path], inputs_now: Signature | None = None
    ) -> bool:
        inputs_now = inputs_now if inputs_now is not None else inputs.signature()
        return all(manifest.is_done(inputs, outputs, inputs_now) for manifest in self.manifests)

    def record(self, frame: int, status: str, **details: Any) -> None:
        for manifest in self.manifests:
            manifest.record(frame, status, **details)

    def mark_done(self, status: str) -> None:
        for manifest in self.manifests:
            manifest.mark_done(status)

    def wrote(self, path: Path, frame: int | None = None, role: str | None = None) -> bool:
        return any(manifest.wrote(path, frame, role) for manifest in self.manifests)

    def wrote_video(self, path: Path) -> None:
        for manifest in self._of_folder(path):
            manifest.wrote_video(path)

    def _of_folder(self, path: Path) -> list[Manifest]:
        folder = path.parent.resolve()
        return [manifest for manifest in self.manifests if manifest.path.parent.resolve() == folder]

    def unclaim(self, paths: list[Path]) -> None:
        for path in paths:
            for manifest in self._of_folder(path):
                manifest.unclaim([path.name])

    def claim(self, paths: list[Path]) -> None:
        """Claim each file in the manifest of its folder (see Manifest.claim)."""
        for manifest in self.manifests:
            folder = manifest.path.parent.resolve()
            names = [path.name for path in paths if path.parent.resolve() == folder]
            if names:
                manifest.claim(names)

    def claim_videos(self, paths: list[Path]) -> None:
        for manifest in self.manifests:
            folder = manifest.path.parent.resolve()
            manifest.claim_videos([p.name for p in paths if p.parent.resolve() == folder])

    def record_failure(
        self,
        frame: int,
        reason: str,
        outputs_untouched: bool,
        journal: bool = True,
        written: dict[str, Any] | None = None,
    ) -> None:
        for manifest in self.manifests:
            manifest.record_failure(frame, reason, outputs_untouched, journal, written)

    def save(self) -> None:
        for manifest in self.manifests:
            manifest.save()

    def note_renderer(self, gl_renderer: str) -> None:
        """The GL renderer this run renders on, for the record."""
        for manifest in self.manifests:
            manifest.run["versions"]["gl_renderer"] = gl_renderer

    def close(self) -> None:
        for manifest in self.manifests:
            manifest.close()


# -- progress -----------------------------------------------------------------------------------


class Progress:
    """A tqdm bar on a terminal, a log line every few seconds otherwise, nothing when quiet."""

    def __init__(
        self,
        total: int,
        quiet: bool,
        stream: Any = None,
        label: str = "batch",
        missing: int = 0,
    ) -> None:
        self.total, self.quiet, self.count, self.label = total, quiet, 0, label
        # Frames of the range with no input: failed before the run, and told beside
        # the count, so that the bar's total and the summary's add up.
        self.missing = f" ({missing} missing)" if missing else ""
        self.stream = stream or sys.stderr
        self.started = self.last_line = time.monotonic()
        self.bar = None
        # Reader threads log notes too (--depth-steady): a line and the bar's redraws
        # take turns, or one lands inside the other.
        self._turn = threading.Lock()
        if not quiet and total and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="frame", file=self.stream, dynamic_ncols=True)
            if missing:
                self.bar.set_postfix_str(self.missing.strip(" ()"))

    def advance(self) -> None:
        self.count += 1
        if self.bar is not None:
            with self._turn:
                self.bar.update(1)
            return
        now = time.monotonic()
        if not self.quiet and (now - self.last_line >= 2.0 or self.count == self.total):
            self.last_line = now
            elapsed = now - self.started
            fps = self.count / elapsed if elapsed > 0 else 0.0
            eta = (self.total - self.count) / fps if fps > 0 else float("inf")
            print(
                f"{self.label}: {self.count}/{self.total} frames{self.missing}, "
                f"{fps:.2f} frames/s, ETA {eta:.0f} s",
                file=self.stream,
                flush=True,
            )

    def around(self, log: Callable[[str], None]) -> Callable[[str], None]:
        """``log`` for while the bar is shown: the bar cleared for the line, then redrawn
        below it (a line written over a bar's would run on from it)."""
        if self.bar is None:
            return log

        def logged(message: str) -> None:
            assert self.bar is not None
            with self._turn:
                self.bar.clear()
                log(message)
                self.bar.refresh()

        return logged

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# -- the run ------------------------------------------------------------------------------------


def _outputs(job: BatchJob, frame: int) -> dict[str, Path]:
    """Per-frame output files (video outputs are one file for the whole run, not listed)."""
    result = {}
    if job.panel and not is_video(job.panel):
        result["panel"] = format_frame(job.panel, frame)
    if job.atlas and not is_video(job.atlas):
        result["atlas"] = format_frame(job.atlas, frame)
    return result


def _video_outputs(job: BatchJob) -> dict[str, Path]:
    return {
        role: Path(p)
        for role, p in (("panel", job.panel), ("atlas", job.atlas))
        if p and is_video(p)
    }


def run_batch(
    job: BatchJob, quiet: bool = False, log: Callable[[str], None] | None = None
) -> BatchSummary:
    """Render every frame of ``job`` that is not done yet; see the module docstring."""
    log = log or (lambda message: print(message, file=sys.stderr, flush=True))
    _check_job(job)
    profile = load_profile(job.options.profile, job.profiles_dir)
    packed = job.packed is not None or job.declipse is not None
    if job.fps is not None and not _video_outputs(job):
        log("batch: note: fps has no effect without a video output (-o or --atlas NAME.mkv)")
    notes = [*job.options.unused(profile), *job.options.input_notes(packed)]
    for note in notes + job.options.layout_notes(profile, panel=job.panel is not None):
        log(f"batch: note: {note}")
    spec = job.options.depth_spec(profile)
    if spec.kind == "metric" and (spec.near is None or spec.far is None):
        # One frame's planes are its own data's range: across a shot they move.
        log(
            "batch: note: metric depth without both --near and --far: each frame takes "
            "its own nearest and farthest distance as the planes, so the depth of the "
            "whole picture shifts when something comes near; give --near and --far "
            "(or the profile's depth.near and depth.far) for a shot"
        )
    layer_note = job.options.background_layer_note()
    if job.declipse is not None and layer_note:
        log(f"batch: note: {layer_note}")
    frames, missing = gather_inputs(job, log)
    _check_outputs(job, frames)
    if job.frames is None and not (job.packed is not None and is_video(job.packed)):
        # Every frame found is the job; a hole in the shot may still be a mistake.
        # (Frames missing one input are failures already, and named as such.)
        numbers = sorted({inputs.frame for inputs in frames} | missing.keys())
        gaps = [  # from neighbours: a stray frame 20240101 costs nothing
            f"{a + 1}" if b == a + 2 else f"{a + 1}-{b - 1}"
            for a, b in zip(numbers, numbers[1:], strict=False)
            if b > a + 1
        ]
        if gaps:
            shown = ", ".join(gaps[:MISSING_SHOWN]) + (
                f" and {len(gaps) - MISSING_SHOWN} more gaps" if len(gaps) > MISSING_SHOWN else ""
            )
            log(
                f"batch: note: no frame {shown} between {numbers[0]} and {numbers[-1]}; "
                f"--frames {numbers[0]}-{numbers[-1]} makes such gaps failures"
            )
    folders = _output_folders(job)
    with contextlib.ExitStack() as held:
        unwritable: dict[Path, OSError] = {}
        for folder in folders:  # every folder written into: no other job writes there meanwhile
            reason = held.enter_context(_output_lock(folder))
            if reason is not None:
                unwritable[folder] = reason
        return _run_locked(job, profile, frames, missing, folders, quiet, log, unwritable)


def _output_folders(job: BatchJob) -> list[Path]:
    """The folders the job writes into, the panels' first: each holds a manifest."""
    folders: list[Path] = []
    for pattern in (job.panel, job.atlas):
        if pattern is not None:
            folder = Path(pattern).parent
            if all(folder.resolve() != seen.resolve() for seen in folders):  # links resolved
                folders.append(folder)
    return folders or [Path(".")]


@contextlib.contextmanager
def _output_lock(directory: Path) -> Iterator[OSError | None]:
    """Hold the output folder for this run: two runs there would share one manifest
    and take each other's half-written files for a killed run's leftovers.

    Yields None, or why the folder cannot be written (read-only, not permitted): a
    run with nothing to write there may still check that its frames are done."""
    import errno
    import fcntl

    unwritable: OSError | None = None
    try:
        handle = open(directory / LOCK_NAME, "a")  # noqa: SIM115 - held for the run
    except IsADirectoryError:
        raise InputError(
            f"{directory / LOCK_NAME}: is a folder, where lentimux batch keeps its lock file"
        ) from None
    except OSError as exc:
        # Read-only storage, or a folder this user may not write: a finished shot
        # there is still checked. A lock file alone that refuses (another user's)
        # is no such folder: a run of theirs may be writing there.
        read_only = exc.errno == errno.EROFS or not os.access(directory, os.W_OK)
        if exc.errno not in (errno.EROFS, errno.EACCES, errno.EPERM) or not read_only:
            raise InputError(f"{directory / LOCK_NAME}: cannot open: {exc.strerror}") from None
        unwritable = exc
    if unwritable is not None:  # out of the except: the run's errors chain to nothing
        yield unwritable
        return
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(
                f"{directory}: another lentimux batch is writing there; "
                "wait for it, or give this job another output folder"
            ) from None
        yield None


def _run_locked(
    job: BatchJob,
    profile: Profile,
    frames: list[FrameInputs],
    missing: dict[int, str],
    folders: list[Path],
    quiet: bool,
    log: Callable[[str], None],
    unwritable: dict[Path, OSError] | None = None,
) -> BatchSummary:
    decided_by = _decided_by(job, profile, folders[0])
    params_hash = _hash_of(decided_by)
    unwritable = unwritable or {}
    role_hashes = _role_hashes(job, profile)
    manifests = Manifests(
        [
            Manifest(
                folder / MANIFEST_NAME,
                params_hash,
                profile,
                job,
                decided_by,
                writable=folder not in unwritable,
                role_hashes=role_hashes,
            )
            for folder in folders
        ]
    )
    todo = []
    whole_video = bool(_video_outputs(job))  # a video is rewritten whole: nothing to skip
    known: dict[Path, list[int] | None] = {}  # input files' signatures, each taken once
    for inputs in frames:
        if not whole_video and manifests.is_done(
            inputs, _outputs(job, inputs.frame), inputs.signature(known)
        ):
            continue
        todo.append(inputs)
    if unwritable:
        # A finished shot on read-only storage is checked, and nothing written; one
        # with frames to render or to record is refused before anything is.
        folder, refusal = next(iter(unwritable.items()))
        if todo or missing:
            undone = len(todo) + len(missing)
            raise InputError(
                f"{folder}: cannot write there: {refusal.strerror} "
                f"({undone} of {len(frames) + len(missing)} frames are not done)"
            )
        log(f"batch: note: {folder}: cannot write there ({refusal.strerror}); every frame is done")
        return BatchSummary(skipped=[inputs.frame for inputs in frames])
    if todo and not job.force:  # before anything is recorded or written
        _check_foreign_outputs(job, todo, manifests)
    for folder_manifest in manifests.manifests:
        if folder_manifest.damaged is not None:
            log(
                f"batch: note: {folder_manifest.path}: damaged ({folder_manifest.damaged}); "
                f"kept as {folder_manifest.path.name}.damaged, and the frames it lost are "
                "rendered again"
            )
    summary = BatchSummary()
    for index, (frame, reason) in enumerate(sorted(missing.items())):
        summary.failed[frame] = reason
        if index < MISSING_SHOWN:  # then one line for the rest
            log(f"batch: frame {frame}: {reason}")
        manifests.record_failure(frame, reason, outputs_untouched=True, journal=False)
    if missing:
        manifests.save()  # all at once: a range typed too long may miss a million frames
    if len(missing) > MISSING_SHOWN:
        rest = sorted(missing)[MISSING_SHOWN:]
        log(f"batch: {len(rest)} more frames missing: {format_ranges(rest)}")
    if missing and job.on_error == "stop":
        summary.stopped = f"frame {min(missing)}: {missing[min(missing)]}"
        return summary
    _remove_stale_temporaries(job)
    summary.whole_video = whole_video
    pending = {inputs.frame for inputs in todo}
    summary.skipped = [inputs.frame for inputs in frames if inputs.frame not in pending]
    if not whole_video:  # a video is rendered whole each run anyway
        _note_other_settings(manifests.manifests[0], todo, decided_by, log, known)
    progress = Progress(len(todo), quiet, missing=len(missing))
    log = progress.around(log)
    started = time.monotonic()
    try:
        shot_size = _shot_size(frames)
        run_frames = {inputs.frame for inputs in frames} | missing.keys()
        _pipeline(job, profile, todo, manifests, summary, progress, log, shot_size, run_frames)
    except StopBatch as stop:
        summary.stopped = str(stop)
    except KeyboardInterrupt:
        summary.interrupted = True
    finally:
        progress.close()
        summary.seconds = time.monotonic() - started
        manifests.close()  # on an error as well: its journal is kept for the next run
    manifests.save()  # the journal folded into each manifest
    return summary


FOREIGN_SHOWN = 3  # existing files named when a job refuses to replace them


def _check_foreign_outputs(job: BatchJob, todo: list[FrameInputs], manifest: Manifests) -> None:
    """Refuse to write over files that no run recorded in the output folders' manifests
    wrote as they are now: another program's, or one of ours changed since (a graded
    copy). Nothing there is lost unless the user says so (``--force``)."""
    foreign: dict[str, list[Path]] = {}
    for inputs in todo:
        for role, path in _outputs(job, inputs.frame).items():
            if _is_file(path) and not manifest.wrote(path, inputs.frame, role):
                foreign.setdefault(role, []).append(path)
    for role, path in _video_outputs(job).items():
        if _is_file(path) and not manifest.wrote(path):
            foreign.setdefault(role, []).append(path)
    for role, paths in foreign.items():
        flag, pattern = ("-o", job.panel) if role == "panel" else ("--atlas", job.atlas)
        shown = ", ".join(str(path) for path in paths[:FOREIGN_SHOWN])
        more = f" and {len(paths) - FOREIGN_SHOWN} more" if len(paths) > FOREIGN_SHOWN else ""
        files = "a file" if len(paths) == 1 else f"{len(paths)} files"
        damaged = [m for m in manifest.manifests if m.damaged is not None]
        why = "".join(
            f"; the manifest {m.path} is damaged ({m.damaged}), so what it recorded is not known"
            for m in damaged
        )
        raise InputError(
            f"{flag} {pattern}: would replace {files} that no batch into this folder wrote, "
            f"or that changed since ({shown}{more}){why}; move them, give another folder, or "
            "--force to replace them"
        )


def _is_file(path: Path) -> bool:
    """A file, or a link (to anything): what a write would replace. (A folder there
    is no file's place: the write of that frame fails, naming it.)"""
    return path.is_symlink() or path.is_file()


def _remove_stale_temporaries(job: BatchJob) -> None:
    """Delete what a killed run left half-written: ``.<output name>.<random><ext>`` files."""
    for pattern in (job.panel, job.atlas):
        if pattern is None:
            continue
        # io.temporary_path's names (images and videos alike), of names this pattern
        # makes only: nothing else in the folder.
        path = Path(pattern)
        suffix = path.suffix
        stem = path.name[: -len(suffix)] if suffix else path.name
        stem_pattern = re.escape(stem) if is_video(pattern) else names_regex(stem)
        temporary = io.temporary_name_pattern(stem_pattern, suffix)
        for leftover in path.parent.glob(f".*{suffix}"):
            if temporary.fullmatch(leftover.name):
                leftover.unlink(missing_ok=True)
    for folder in _output_folders(job):
        for leftover in folder.glob(".lentimux-manifest.*"):
            leftover.unlink(missing_ok=True)


@dataclass(frozen=True)
class ShotSize:
    """The size of a shot's image files: a frame of another size is a bad frame (a
    stray file, most likely), named with both sizes."""

    width: int
    height: int
    example: Path  # a frame of that size, to name

    def check(self, inputs: FrameInputs) -> None:
        path = _picture_file(inputs)
        if path is None:
            return
        width, height = io.image_size(path)
        if (width, height) != (self.width, self.height):
            raise InputError(
                f"{path}: is {width}x{height}, the shot's frames {self.width}x{self.height} "
                f"(as {self.example.name} is)"
            )


def _picture_file(inputs: FrameInputs) -> Path | None:
    """The file that holds a frame's picture (a depth map may be of another size)."""
    for role in ("color", "packed", "declipse"):
        if role in inputs.paths:  # a video's frames are all of its size
            return None if is_video(inputs.paths[role]) else inputs.paths[role]
    return None


def _shot_size(frames: list[FrameInputs]) -> ShotSize | None:
    """The size most of the shot's first, middle and last frames have (the first's where
    they all differ); None for a video, or where none can be read (each then fails on
    its own)."""
    middle = frames[len(frames) // 2 : len(frames) // 2 + 1]
    picks = {inputs.frame: inputs for inputs in frames[:1] + middle + frames[-1:]}
    found: list[ShotSize] = []
    for inputs in picks.values():
        path = _picture_file(inputs)
        if path is None:
            return None
        try:
            found.append(ShotSize(*io.image_size(path), path))
        except InputError:
            continue
    if not found:
        return None
    sizes = [(size.width, size.height) for size in found]
    return max(found, key=lambda size: sizes.count((size.width, size.height)))


@dataclass(frozen=True)
class _Decoded:
    """A frame as a steadying reader read it: its files' signatures from before the read,
    and its pixels and colour histogram, or why it could not be read."""

    signature: Signature
    loaded: LoadedFrame | None = None
    histogram: np.ndarray | None = None
    error: InputError | None = None


class _Reader:
    """Decodes one frame: from image files, or in order from a 2D+Z video; with
    ``--depth-steady``, its neighbours too, and steadies its depth by theirs."""

    def __init__(
        self,
        job: BatchJob,
        profile: Profile,
        shot_size: ShotSize | None = None,
        log: Callable[[str], None] | None = None,
        run_frames: set[int] | None = None,
    ) -> None:
        self.job, self.spec = job, job.options.depth_spec(profile)
        video = job.packed is not None and is_video(job.packed)
        self.video = PackedVideoReader(Path(str(job.packed))) if video else None
        self.video_size: tuple[int, int] | None = None  # of the first video frame read
        self.shot_size = shot_size
        self.log = log or (lambda message: None)
        # Each frame's inputs as they were before it was read, for its record: a file
        # replaced while the run goes on (a re-export) then differs from its record,
        # and the next run renders the frame again instead of keeping the old render.
        self.signatures: dict[int, Signature] = {}
        # Steadying: every frame is read once for the 2R + 1 frames it is a neighbour
        # of. Those a thread is reading or has read, the latest last: a window and
        # the frames read ahead of it fit.
        self._steady_lock = threading.Lock()
        self._decoded: dict[int, Future[_Decoded]] = {}
        self._kept = 2 * job.depth_steady + 1 + job.readers + job.queue
        self._told: set[object] = set()  # scene cuts and unread neighbours, told once each
        # The frames of the run: a neighbour among them that cannot be read fails as a
        # frame of its own; one outside it is told of here.
        self.run_frames = run_frames or set()

    def __call__(self, inputs: FrameInputs) -> LoadedFrame:
        if not self.job.depth_steady:
            self.signatures[inputs.frame] = inputs.signature()
            return self._load(inputs)
        # In time order, as a video is read best.
        members = sorted((inputs, *inputs.neighbours), key=lambda member: member.frame)
        decoded = [(member.frame, self._decode(member)) for member in members]
        # Each file as it was before the read that gave its pixels (which may be an
        # earlier frame's): a file replaced since is not taken for the one rendered.
        signature: Signature = {}
        for frame, read in decoded:
            for role, file in read.signature.items():
                signature[role if frame == inputs.frame else neighbour_key(role, frame)] = file
        self.signatures[inputs.frame] = signature
        window: list[tuple[int, LoadedFrame, np.ndarray]] = []
        for frame, read in decoded:
            if read.loaded is not None and read.histogram is not None:
                window.append((frame, read.loaded, read.histogram))
            elif frame == inputs.frame:
                assert read.error is not None
                raise read.error
            elif frame not in self.run_frames:  # in the run, it fails as a frame of its own
                reason = str(read.error).splitlines()[0]
                self._tell(
                    frame,
                    f"batch: note: frame {frame}, outside this run, cannot be read "
                    f"({reason}): the frames near it are steadied without it",
                )
        shape = next(loaded.frame.color.shape for n, loaded, _ in window if n == inputs.frame)
        window = [member for member in window if member[1].frame.color.shape == shape]
        centre = next(index for index, (frame, _, _) in enumerate(window) if frame == inputs.frame)
        start, stop = scene_window([histogram for _, _, histogram in window], centre)
        for before, after in ((start - 1, start), (stop - 1, stop)):
            if before >= 0 and after < len(window):
                frames = window[before][0], window[after][0]
                self._tell(
                    frames,
                    f"batch: note: a scene cut between frames {frames[0]} and {frames[1]}: "
                    "depth is steadied on either side of it, not across",
                )
        return steady_frame([loaded for _, loaded, _ in window[start:stop]], centre - start)

    def _decode(self, inputs: FrameInputs) -> _Decoded:
        """One frame as read, read once while it is kept (by whichever thread asks first)."""
        with self._steady_lock:
            decoded = self._decoded.get(inputs.frame)
            ours = decoded is None
            if decoded is None:
                decoded = self._decoded[inputs.frame] = Future()
                while len(self._decoded) > max(self._kept, 1):  # the earliest read go first
                    del self._decoded[next(iter(self._decoded))]
        if ours:
            signature = inputs.own_signature()  # before the read: see __call__
            try:
                loaded = self._load(inputs)
                histogram = colour_histogram(loaded.frame.color)
                decoded.set_result(_Decoded(signature, loaded, histogram))
            except InputError as exc:  # a bad frame, told where it is the frame rendered
                decoded.set_result(_Decoded(signature, error=exc))
            except BaseException as exc:
                decoded.set_exception(exc)
        return decoded.result()

    def _tell(self, what: object, note: str) -> None:
        """Log ``note`` the first time it is about ``what`` (reader threads race to it)."""
        with self._steady_lock:
            if what in self._told:
                return
            self._told.add(what)
        self.log(note)

    def _load(self, inputs: FrameInputs) -> LoadedFrame:
        if self.shot_size is not None:
            self.shot_size.check(inputs)
        if self.video is not None:
            # Split as a --packed image is, its WOWvx header read and its row blanked.
            image = self.video.read(inputs.frame)
            source = f"{self.video.path}#{inputs.frame}"
            # A stream may change its size mid-way (two takes spliced): a bad frame,
            # as a stray file of another size is in a numbered shot.
            size = (image.shape[1], image.shape[0])
            self.video_size = self.video_size or size
            if size != self.video_size:
                width, height = self.video_size
                raise InputError(
                    f"{source}: {size[0]}x{size[1]}, the video's first frame read is "
                    f"{width}x{height}"
                )
            return packed_from_image(image, self.spec, source, self.job.options.packed_halves)
        paths = inputs.paths
        return load_frame(
            paths.get("color"),
            paths.get("depth"),
            paths.get("packed"),
            self.spec,
            self.job.options.depth_channel,
            declipse=paths.get("declipse"),
            packed_halves=self.job.options.packed_halves,
        )

    def close(self) -> None:
        if self.video is not None:
            self.video.close()


class OutputsUnwritten(InputError):
    """A frame's files could not be written, and none of them changed: the outputs there
    are still those of the run that made them."""


class _Writer:
    """Writes one frame's outputs: numbered files (atomically), or appended to videos."""

    def __init__(self, job: BatchJob, rate: Any) -> None:
        self.job = job
        self.videos: dict[str, LosslessVideoWriter] = {}
        try:
            for role, path in _video_outputs(job).items():
                self.videos[role] = LosslessVideoWriter(path, rate or DEFAULT_RATE)
        except BaseException:  # a second that cannot open: the first leaves no temporary
            self.close(complete=False)
            raise

    def __call__(self, frame: int, result: RenderResult) -> list[str]:
        files = []
        for role, path in _outputs(self.job, frame).items():
            image = result.panel if role == "panel" else result.atlas
            assert image is not None
            files.append((path, image, None, result.srgb))
        try:  # all or none, and before any video takes the frame
            written = [str(path) for path in io.write_images(files)]
        except InputError as exc:
            self.hold(frame)  # the frame failed: each video keeps its place all the same
            raise OutputsUnwritten(str(exc)) from None
        for role, video in self.videos.items():
            image = result.panel if role == "panel" else result.atlas
            assert image is not None
            video.write(recoded(image, result.srgb, True))  # FFV1 RGB holds sRGB codes
            written.append(f"{video.path}#{frame}")
        return written

    def hold(self, frame: int) -> None:
        """Frame ``frame`` failed: each video keeps its place (see LosslessVideoWriter.hold)."""
        for video in self.videos.values():
            video.hold()

    def close(self, complete: bool) -> None:
        for video in self.videos.values():
            # A video with no frame is no video: whatever was at its path stays.
            if complete and video.frames:
                video.finish()
            else:
                video.abandon()


def quilt_layout_line(layout: AtlasLayout, job: BatchJob) -> str:
    """What a shot's quilt frames are, and the command that weaves one (its profile
    named): told once their layout is known. A video's frames are no files to weave."""
    columns_rows = f"{layout.columns}x{layout.rows}"
    line = f"quilt {columns_rows} of {layout.tile_width}x{layout.tile_height} ({layout.suffix})"
    if job.atlas is not None and is_video(job.atlas):
        return f"{line}, each frame of {job.atlas}"
    profile = job.options.profile
    named = f" --profile {shlex.quote(str(profile))}" if profile not in (None, "default") else ""
    return f"{line}; weave one with lentimux render --from-quilt FILE --quilt {columns_rows}{named}"


def _pipeline(
    job: BatchJob,
    profile: Profile,
    todo: list[FrameInputs],
    manifest: Manifests,
    summary: BatchSummary,
    progress: Progress,
    log: Callable[[str], None],
    shot_size: ShotSize | None = None,
    run_frames: set[int] | None = None,
) -> None:
    def fail(frame: int, error: BaseException, wrote: bool = False) -> None:
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        summary.failed[frame] = reason
        if not wrote:  # none of its files changed: what it claimed it did not write
            manifest.unclaim(list(_outputs(job, frame).values()))
        # Some of its files may be new: those there are this run's, or were vouched for.
        written = (
            {role: _file_signature(path) for role, path in _outputs(job, frame).items()}
            if wrote
            else None
        )
        manifest.record_failure(frame, reason, outputs_untouched=not wrote, written=written)
        log(f"batch: frame {frame} failed: {reason}")
        progress.advance()  # a frame dealt with: the bar ends full either way
        if job.on_error == "stop":
            raise StopBatch(f"frame {frame}: {reason}")

    if run_frames is None:
        run_frames = {inputs.frame for inputs in todo}
    read = _Reader(job, profile, shot_size, log, run_frames)
    rate = read.video.rate if read.video is not None else None
    if job.fps is not None:  # as a rational, as containers keep rates: 30000/1001 exactly
        rate = Fraction(job.fps).limit_denominator(FPS_DENOMINATOR)
    try:
        write = _Writer(job, rate)
    except BaseException:
        read.close()
        raise
    sequential = read.video is not None or bool(write.videos)
    try:
        _run(job, profile, todo, manifest, summary, progress, fail, read, write, sequential, log)
    except BaseException:
        write.close(complete=False)
        raise
    else:
        complete = not summary.failed or job.on_error == "skip"
        if complete:
            manifest.claim_videos([video.path for video in write.videos.values() if video.frames])
        write.close(complete=complete)
        if complete and write.videos:
            for video in write.videos.values():
                if video.frames:  # written: a video of no frame left what was there
                    manifest.wrote_video(video.path)
            manifest.mark_done(ENCODED)
    finally:
        read.close()


def _run(
    job: BatchJob,
    profile: Profile,
    todo: list[FrameInputs],
    manifest: Manifests,
    summary: BatchSummary,
    progress: Progress,
    fail: Callable[..., None],
    read: _Reader,
    write: _Writer,
    sequential: bool,
    log: Callable[[str], None],
) -> None:
    pending: Iterator[FrameInputs] = iter(todo)
    reads: deque[tuple[FrameInputs, Future[LoadedFrame]]] = deque()
    writes: dict[Future[list[str]], FrameInputs] = {}
    said: set[str] = set()  # frame notes already logged (once each, not once a frame)
    # A video's depth is its first frame's (LosslessVideoWriter): the first frame that
    # renders, as frames are written in order. Frames deeper than it are told, once.
    video_depth: tuple[int, bool] | None = None  # (first frame, holds more than 8 bits)
    noted_rounding = False
    # Quilt frames keep the pattern's names: their layout goes in their records (and is
    # told once), for `render --from-quilt F --quilt CxR` to weave one later.
    quilt_suffixes: dict[int, str] = {}

    def note_video_depth(frame: int, color: np.dtype, result: RenderResult) -> None:
        nonlocal video_depth, noted_rounding
        # As the writer takes it: deeper than 8 bits, or recoded from linear light in
        # float (and so written at 16 bits, as a PNG of it is).
        image = result.panel if result.panel is not None else result.atlas
        deep = image is not None and (image.dtype != np.uint8 or not result.srgb)
        if video_depth is None:
            video_depth = (frame, deep)
        elif deep and not video_depth[1] and not noted_rounding:
            kind = DEEP_COLOR_KINDS.get(color, "recoded from linear light")
            noted_rounding = True
            log(
                f"batch: note: frame {frame} is {kind}, the video 8 bits a channel as its "
                f"first frame {video_depth[0]} is: rounded to 8 bits (write images to keep more)"
            )

    def finish(done: set[Future[list[str]]]) -> None:
        """Record these finished writes, every one of them (in frame order), even when one
        failed under --on-error stop: that stop is raised once all are recorded."""
        stop: StopBatch | None = None
        for future in sorted(done, key=lambda future: writes[future].frame):
            inputs = writes.pop(future)
            try:
                outputs = future.result()
            except Exception as exc:
                try:
                    # Unless none changed, some outputs may be new.
                    fail(inputs.frame, exc, wrote=not isinstance(exc, OutputsUnwritten))
                except StopBatch as raised:
                    stop = stop or raised
                continue
            # Into a video, a frame is done once the video is (see _pipeline).
            status = ENCODED if write.videos else "done"
            # By role, not by name: the names are relative to where the job was run from.
            files = _outputs(job, inputs.frame).items()
            written = {role: _file_signature(path) for role, path in files}
            read_as = read.signatures.pop(inputs.frame, None)
            details: dict[str, Any] = {"outputs": outputs, "inputs": read_as or inputs.signature()}
            if inputs.frame in quilt_suffixes:  # quilt frames: their layout
                details["quilt"] = quilt_suffixes.pop(inputs.frame)
            manifest.record(inputs.frame, status, written=written, **details)
            summary.done.append(inputs.frame)
            progress.advance()
        if stop is not None:
            raise stop

    def drain(stopping: bool) -> None:
        """Stop reading ahead; let frames already being written land (atomically)."""
        for _, future in reads:
            future.cancel()
        if writes:
            done, _ = wait(list(writes))
            with contextlib.suppress(StopBatch) if stopping else contextlib.nullcontext():
                finish(done)

    # A video is decoded and encoded in order: one thread each.
    reader_threads, writer_threads = (1, 1) if sequential else (job.readers, job.writers)
    # Frames of the range missing before the run: a video keeps their places too.
    missing_places = sorted(summary.failed) if write.videos else []
    with (
        Renderer(job.device) as renderer,
        ThreadPoolExecutor(reader_threads, thread_name_prefix="lentimux-read") as readers,
        ThreadPoolExecutor(writer_threads, thread_name_prefix="lentimux-write") as writers,
    ):
        manifest.note_renderer(renderer.gl_renderer)
        try:
            while True:
                while len(reads) < job.queue and (inputs := next(pending, None)) is not None:
                    reads.append((inputs, readers.submit(read, inputs)))
                if not reads:
                    break
                inputs, future = reads.popleft()
                while missing_places and missing_places[0] < inputs.frame:
                    writers.submit(write.hold, missing_places.pop(0))
                try:
                    loaded = future.result()
                    settings = job.options.synthesis(profile, loaded)
                    frame_notes = (
                        job.options.header_note(loaded, settings, profile),
                        background_in_front_note(loaded),
                        depth_size_note(loaded, named=False),
                        panel_aspect_note(loaded.frame, profile) if job.panel else None,
                    )
                    for note in frame_notes:
                        if note is not None and note not in said:
                            said.add(note)
                            log(f"batch: note: frame {inputs.frame}: {note}")
                    layout = job.options.layout(profile, settings, loaded.frame)
                    result = renderer.render(
                        loaded.frame,
                        profile,
                        settings,
                        panel=job.panel is not None,
                        atlas=job.atlas is not None,
                        layout=layout,
                        timed=False,
                    )
                    if write.videos:
                        note_video_depth(inputs.frame, loaded.frame.color.dtype, result)
                    if job.atlas is not None:
                        quilt_suffixes[inputs.frame] = result.layout.suffix
                        told = quilt_layout_line(result.layout, job)
                        if told not in said:
                            said.add(told)
                            log(f"batch: frame {inputs.frame}: {told}")
                except LentimuxError as exc:
                    fail(inputs.frame, exc)
                    if write.videos:  # in order, on the one writer thread a video has
                        writers.submit(write.hold, inputs.frame)
                    continue
                while len(writes) >= job.queue:
                    done, _ = wait(writes, return_when=FIRST_COMPLETED)
                    finish(done)
                if files := list(_outputs(job, inputs.frame).values()):
                    manifest.claim(files)
                writes[writers.submit(write, inputs.frame, result)] = inputs
                finish({f for f in writes if f.done()})
            for frame in missing_places:  # after the last frame found
                writers.submit(write.hold, frame)
        except BaseException:
            drain(stopping=True)
            raise
        else:
            drain(stopping=False)  # a write that fails here still stops the run


SAMPLE_CAMERA_REACH = 0.6  # the sample sequence's camera moves from s = -0.6 to +0.6


def synthetic_frame_arrays(
    count: int, width: int, height: int, scene_name: str | None = None
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """A generated V+D sequence with motion: a scene (default ``layers``) seen by a
    moving camera.

    Frame t of T is the exact view at camera position -SAMPLE_CAMERA_REACH cos(pi t / (T - 1)):
    its colour and nearness, so the sequence has true parallax motion. The camera
    eases from one end to the other, so no two frames are alike (a sway there and
    back would show every position twice).
    """
    from renderer.scenes import DEFAULT_SCENE, check_shear, make_scene

    scene = make_scene(scene_name or DEFAULT_SCENE, width, height)
    for layer in scene.layers:  # the widest shear, at either end: refused now, not frames later
        # The sequence's disparity is fixed: only a larger frame makes its slopes whole.
        check_shear(layer.nearness, SAMPLE_CAMERA_REACH * 24.0, "make the frame larger (--size)")
    for index in range(count):
        s = -SAMPLE_CAMERA_REACH * float(np.cos(np.pi * index / max(count - 1, 1)))
        sample = scene.view_sample(s, 24.0, 0.5)
        yield sample.color, sample.nearness
