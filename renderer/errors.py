"""Typed errors raised by the renderer.

Front ends map these to exit codes (CLI) and HTTP statuses (server) in one
place each; nothing below them formats messages for a particular front end.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


class LentimuxError(Exception):
    """Base of every error the renderer raises on purpose."""


class InputError(LentimuxError):
    """Something the user gave is wrong: a file, a parameter, a profile field.

    The message names the file or field and the problem in one line.
    """


class ProfileError(InputError):
    """A display profile is missing or holds invalid values."""


class UnknownProfileError(ProfileError):
    """No profile of that name exists."""


class GPUError(LentimuxError):
    """The GL context could not be created or a GL operation failed."""


class ShaderError(GPUError):
    """A shader failed to compile or link; the message names file and line."""


def describe_validation(error: Any, whole: str, named: Callable[[str], str] | None = None) -> str:
    """``field: problem; ...`` for every problem of a pydantic ValidationError
    (``whole`` names a problem of the model as a whole, which has no field;
    ``named`` gives a field the name its caller knows it by, a flag say)."""
    problems = []
    for item in error.errors():
        field = ".".join(str(part) for part in item["loc"])
        if field and named is not None:
            field = named(field)
        problems.append(f"{field or whole}: {validation_message(item)}")
    return "; ".join(problems)


def validation_message(item: Any) -> str:
    """One pydantic problem's message, without the "Value error, " that pydantic puts
    before the messages of the project's own validators."""
    return str(item["msg"]).removeprefix("Value error, ")
