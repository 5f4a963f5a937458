"""Frame sequences: numbered file patterns, directories and frame ranges (pure functions).

A pattern names frame ``n`` with one placeholder in its file name: printf style
(``color_%04d.png``, ``%d``) or hashes (``depth_####.exr``: zero-padded to as
many digits as hashes). Folders are taken as they are: ``take#2/color_%04d.png``
is frame n of ``take#2``.
A directory stands for the image files in it that carry a frame number (the
last group of digits in the name). Ranges: ``1-240``, ``1-240:2`` (every
second frame), ``7``, and lists of those (``1-10,20-30``).
"""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

from renderer.errors import InputError
from renderer.io import READ_EXTENSIONS

_PRINTF = re.compile(r"%(0?)(\d*)d")
_HASHES = re.compile(r"#+")
_PLACEHOLDER = re.compile(r"(%0?\d*d|#+)")  # either kind, one group: split keeps it
_LAST_NUMBER = re.compile(r"(\d+)(?!.*\d)")
VIDEO_EXTENSIONS = (
    *(".mp4", ".m4v", ".mkv", ".mov", ".avi", ".webm"),
    *(".mxf", ".ts", ".m2ts", ".mts", ".mpg", ".mpeg"),  # broadcast and camera files
)
MAX_FRAMES = 10_000_000
"""More frames than one job should hold (a day at 100 fps): a typo, not a shot."""


def has_placeholder(pattern: str) -> bool:
    """Whether the file name of ``pattern`` holds a frame placeholder."""
    name = Path(pattern).name
    return bool(_PRINTF.search(name) or _HASHES.search(name))


def has_printf_placeholder(pattern: str) -> bool:
    """Whether the file name of ``pattern`` holds a ``%d``-style placeholder (a ``#``
    alone may be part of a name: ``take#2.mkv``)."""
    return bool(_PRINTF.search(Path(pattern).name))


def names_regex(name: str) -> str:
    """A regular expression for the names that ``name`` (a pattern's file name) gives its
    frames: each placeholder as digits, the rest as it is."""
    return "".join(
        r"\d+" if _PLACEHOLDER.fullmatch(part) else re.escape(part)
        for part in _PLACEHOLDER.split(name)
    )


def canonical_pattern(pattern: str) -> str:
    """``pattern`` with its placeholder written one way for the names it gives:
    ``####`` as ``%04d``, ``%01d`` and ``#`` as ``%d`` (other paths as they are)."""
    path = Path(pattern)
    name = path.name
    if is_video(pattern) or path.is_dir() or len(_PLACEHOLDER.findall(name)) != 1:
        return pattern  # a video or a folder is a name: `take#2` is no placeholder

    def printf(match: re.Match[str]) -> str:
        text = match.group(0)
        width = len(text) if text.startswith("#") else int(text[1:-1] or 0)
        return f"%0{width}d" if width > 1 else "%d"

    return str(path.with_name(_PLACEHOLDER.sub(printf, name)))


def padding_hint(pattern: str) -> str:
    """Where ``pattern`` names no file but its folder holds names of its shape with other
    zero padding (``color_%d.png`` beside ``color_0001.png``): `` (the folder has
    color_0001.png: give color_%04d.png)``, else ``""``."""
    path = Path(pattern)
    parts = _PLACEHOLDER.split(path.name)  # [prefix, placeholder, suffix]
    if len(parts) != 3 or is_video(pattern) or path.is_dir() or not path.parent.is_dir():
        return ""
    prefix, _, suffix = parts
    shaped = re.compile(re.escape(prefix) + r"(\d+)" + re.escape(suffix))
    for item in _listing(pattern, path.parent):
        match = shaped.fullmatch(item.name)
        if match and format_frame(pattern, int(match.group(1))) == item:
            return ""  # the pattern names the files there: the frames asked for are not
        if match:
            digits = len(match.group(1))
            padded = canonical_pattern(str(path.with_name(f"{prefix}%0{digits}d{suffix}")))
            if padded == canonical_pattern(pattern):
                return ""  # the padding is right: the frames asked for are not there
            return f" (the folder has {item.name}: give {padded})"
    return ""


def unread_files_hint(folder: str) -> str:
    """Where a folder given for frames has none lentimux reads, what it holds instead:
    `` (it holds 24 .dpx files; frames are read from .png, .tif, ...)``, else ``""``."""
    path = Path(folder)
    if not path.is_dir():
        return ""
    others = Counter(
        item.suffix.lower()
        for item in _listing(folder, path)
        if item.is_file() and not item.name.startswith(".") and item.suffix
    )
    if not others:
        return ""
    suffix, count = others.most_common(1)[0]
    return (
        f" (it holds {count} {suffix} file{'s' if count != 1 else ''}; frames are read from "
        f"{', '.join(READ_EXTENSIONS)})"
    )


def format_frame(pattern: str, frame: int) -> Path:
    """The path of ``frame`` under ``pattern`` (exactly one placeholder, in the file name)."""
    path = Path(pattern)
    name = path.name
    printf, hashes = _PRINTF.findall(name), _HASHES.findall(name)
    if len(printf) + len(hashes) != 1:
        raise InputError(
            f"{pattern}: a frame pattern needs exactly one %d / %04d / #### placeholder "
            "in its file name"
        )
    if printf:
        return path.with_name(_PRINTF.sub(lambda m: f"{frame:0{m.group(2) or 0}d}", name))
    return path.with_name(_HASHES.sub(lambda m: f"{frame:0{len(m.group(0))}d}", name))


def parse_range(text: str) -> list[int]:
    """Frame numbers of ``1-240``, ``1-240:2``, ``7`` or comma lists of those, in order, unique."""
    frames: list[int] = []
    for part in text.replace(" ", "").split(","):
        match = re.fullmatch(r"(\d+)(?:-(\d+))?(?::(\d+))?", part)
        if not match:
            raise InputError(f"frames: {part!r} is not N, A-B or A-B:STEP")
        first = int(match.group(1))
        last = int(match.group(2)) if match.group(2) else first
        step = int(match.group(3)) if match.group(3) else 1
        if step < 1:
            raise InputError(f"frames: {part!r}: the step must be 1 or more")
        if last < first:
            raise InputError(
                f"frames: {part!r} ends before it begins (frames go forwards: {last}-{first})"
            )
        if (last - first) // step + 1 > MAX_FRAMES:
            raise InputError(f"frames: {part!r} spans more than {MAX_FRAMES} frames")
        frames.extend(range(first, last + 1, step))
        if len(frames) > MAX_FRAMES:
            raise InputError(f"frames: {text!r} lists more than {MAX_FRAMES} frames")
    return list(dict.fromkeys(frames))


def format_ranges(frames: list[int]) -> str:
    """``1, 3-7, 9-15:2``: sorted frame numbers as ranges, the way --frames takes them
    (a run of three or more at one step is a range)."""
    numbers = sorted(set(frames))
    parts: list[str] = []
    i = 0
    while i < len(numbers):
        j = i
        if i + 1 < len(numbers):
            step = numbers[i + 1] - numbers[i]
            while j + 1 < len(numbers) and numbers[j + 1] - numbers[j] == step:
                j += 1
        if j - i >= 2:
            parts.append(f"{numbers[i]}-{numbers[j]}" + (f":{step}" if step > 1 else ""))
            i = j + 1
        else:
            parts.append(str(numbers[i]))
            i += 1
    return ", ".join(parts)


def _listing(source: str, directory: Path) -> list[Path]:
    """The entries of ``directory``, sorted, or an InputError naming ``source``."""
    try:
        return sorted(directory.iterdir())
    except OSError as exc:
        raise InputError(f"{source}: cannot list {directory}: {exc.strerror}") from None


def _pattern_of(frame: Path) -> str | None:
    """The pattern of a frame file's sequence, its last number as the placeholder at its
    width (``shot/color_0001.png`` -> ``shot/color_%04d.png``); None when that pattern
    would not name the file (a ``#`` or ``%`` of its own in the name)."""
    number = _LAST_NUMBER.search(frame.stem)
    if number is None:
        return None
    digits = number.group(1)
    stem = f"{frame.stem[: number.start()]}{'#' * len(digits)}{frame.stem[number.end() :]}"
    pattern = canonical_pattern(str(frame.with_name(stem + frame.suffix)))
    try:
        named = format_frame(pattern, int(digits))
    except InputError:
        return None
    return pattern if named == frame else None


def frames_on_disk(source: str) -> dict[int, Path]:
    """Frame number -> file for a pattern (every number that exists) or a directory."""
    path = Path(source)
    if path.is_dir():
        found: dict[int, Path] = {}
        for item in _listing(source, path):
            match = _LAST_NUMBER.search(item.stem)
            # Hidden files are no frames: macOS's ._ companions on a copied drive,
            # another writer's temporaries (.name.<random>.png).
            hidden = item.name.startswith(".")
            if not hidden and item.is_file() and item.suffix.lower() in READ_EXTENSIONS and match:
                number = int(match.group(1))
                if number in found:
                    first, second = found[number], item
                    patterns = [_pattern_of(first), _pattern_of(second)]
                    such_as = f", such as {patterns[0]} and {patterns[1]}" if all(patterns) else ""
                    raise InputError(
                        f"{source}: frame {number} is both {first.name} and {second.name}; "
                        "a folder holds one sequence: for two in one folder give a pattern "
                        f"each{such_as}"
                    )
                found[number] = item
        return found
    directory = Path(source).parent
    name = Path(source).name
    marker = _PRINTF.search(name) or _HASHES.search(name)
    if marker is None:
        if _PRINTF.search(str(directory)):
            raise InputError(
                f"{source}: the frame number must be in the file name, not the directory"
            )
        raise InputError(f"{source}: neither a directory nor a pattern with %04d or ####")
    prefix, suffix = name[: marker.start()], name[marker.end() :]
    numbered = re.compile(re.escape(prefix) + r"(\d+)" + re.escape(suffix) + r"$")
    found = {}
    if directory.is_dir():
        for item in _listing(source, directory):
            match = numbered.match(item.name)
            if match and format_frame(source, int(match.group(1))) == item:
                found[int(match.group(1))] = item
    return found


def resolve(source: str, frames: list[int] | None) -> tuple[dict[int, Path], list[int]]:
    """(frame -> existing file, frames asked for but missing) for a source and an optional range."""
    if frames is None:
        return frames_on_disk(source), []
    if Path(source).is_dir():
        on_disk = frames_on_disk(source)
        return {f: on_disk[f] for f in frames if f in on_disk}, [
            f for f in frames if f not in on_disk
        ]
    format_frame(source, frames[0] if frames else 1)  # a pattern with one placeholder
    # One listing of the folder, not a look-up per frame: a range may be long.
    on_disk = frames_on_disk(source)
    return {f: on_disk[f] for f in frames if f in on_disk}, [f for f in frames if f not in on_disk]


def is_video(source: str | Path) -> bool:
    return Path(source).suffix.lower() in VIDEO_EXTENSIONS
