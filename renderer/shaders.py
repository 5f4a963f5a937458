"""GLSL source loading: ``#include`` resolution, ``#define`` injection, ``#line`` markers.

Shaders are files in ``shaders/``. The first line of a program's entry file
must be ``#version``. ``#include "name.glsl"`` pastes another file of the
same directory (nested includes allowed up to ``MAX_INCLUDE_DEPTH``); every
pasted piece is framed by ``#line`` markers so the driver's messages count
lines in the real files. GLSL ``#line`` takes a number, not a name, for the
source string, so each file gets an index; and because Mesa reports many
semantic errors under source string 0 whatever ``#line`` said, the index is
also carried in the line number itself: line ``n`` of file ``k`` is numbered
``k * LINE_BLOCK + n``. :func:`explain_compile_error` turns ``0:100012(5):
error`` back into ``synthesis.glsl:12``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from .errors import ShaderError
from .resources import shaders_dir

MAX_INCLUDE_DEPTH = 8
LINE_BLOCK = 100_000
"""Line numbers per file in the assembled source: file k's line n is k * LINE_BLOCK + n."""
_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$')
# Mesa: "0:12(5): error: ..."; NVIDIA: "0(12) : error C1008: ..."
_LOCATION = re.compile(r"^\s*(\d+)(?::(\d+)\(\d+\)|\((\d+)\))")


@dataclass
class ShaderSource:
    """One preprocessed shader stage and the files its source came from."""

    text: str
    files: list[str] = field(default_factory=list)  # index = GLSL source-string number

    def location(self, file_index: int, line: int) -> str:
        name = self.files[file_index] if 0 <= file_index < len(self.files) else f"<{file_index}>"
        return f"{name}:{line}"


def _marker(line: int, file_index: int) -> str:
    """``#line`` for line ``line`` of file ``file_index`` (see the module docstring)."""
    return f"#line {file_index * LINE_BLOCK + line} {file_index}"


def load(
    name: str, defines: dict[str, object] | None = None, directory: Path | None = None
) -> ShaderSource:
    """Read shader ``name`` with its includes resolved and ``defines`` injected after ``#version``."""
    directory = directory or shaders_dir()
    source = ShaderSource(text="")
    lines = _read(directory, name).splitlines()
    if not lines or not lines[0].startswith("#version"):
        raise ShaderError(f"{name}:1: the first line must be #version")
    out = [lines[0]]
    for key, value in (defines or {}).items():
        out.append(f"#define {key} {_glsl_literal(value)}")
    source.files.append(name)
    out.append(_marker(2, 0))
    out.extend(_expand(directory, name, lines[1:], 2, 0, source, depth=0))
    source.text = "\n".join(out) + "\n"
    return source


def _glsl_literal(value: object) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value) if "e" not in repr(value) else f"{value:.9f}"
    return str(value)


def _read(directory: Path, name: str) -> str:
    path = directory / name
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ShaderError(f"{name}: cannot read shader file {path}: {exc.strerror}") from exc


def _expand(
    directory: Path,
    name: str,
    lines: list[str],
    first_line: int,
    file_index: int,
    source: ShaderSource,
    depth: int,
) -> list[str]:
    out: list[str] = []
    for offset, line in enumerate(lines):
        match = _INCLUDE.match(line)
        if not match:
            out.append(line)
            continue
        line_number = first_line + offset
        included = match.group(1)
        if depth + 1 > MAX_INCLUDE_DEPTH:
            raise ShaderError(
                f"{name}:{line_number}: includes nested deeper than {MAX_INCLUDE_DEPTH}"
            )
        if "/" in included or "\\" in included or included.startswith("."):
            raise ShaderError(
                f"{name}:{line_number}: include {included!r} must name a file in shaders/"
            )
        index = len(source.files)
        source.files.append(included)
        out.append(_marker(1, index))
        out.extend(
            _expand(
                directory,
                included,
                _read(directory, included).splitlines(),
                1,
                index,
                source,
                depth + 1,
            )
        )
        out.append(_marker(line_number + 1, file_index))
    return out


def explain_compile_error(stage: ShaderSource, log: str, directory: Path | None = None) -> str:
    """Rewrite a driver log so each message names the file and line, with the lines around it."""
    directory = directory or shaders_dir()
    explained: list[str] = []
    for message in log.strip().splitlines():
        match = _LOCATION.match(message)
        if not match:
            explained.append(message)
            continue
        # The file is told by the line number's block, not the reported source string.
        file_index, line = divmod(int(match.group(2) or match.group(3)), LINE_BLOCK)
        where = stage.location(file_index, line)
        explained.append(f"{where}: {message[match.end() :].lstrip(' :')}")
        if 0 <= file_index < len(stage.files):
            file_lines = _read(directory, stage.files[file_index]).splitlines()
            for number in range(max(1, line - 2), min(len(file_lines), line + 2) + 1):
                marker = ">" if number == line else " "
                explained.append(f"  {marker}{number:4d} | {file_lines[number - 1]}")
    return "\n".join(explained)
