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


def describe_validation(
    error: Any, whole: str, named: Callable[[str], str] | None = None, model: Any = None
) -> str:
    """``field: problem; ...`` for every problem of a pydantic ValidationError
    (``whole`` names a problem of the model as a whole, which has no field;
    ``named`` gives a field the name its caller knows it by, a flag say). With the
    ``model`` validated, a field it does not know is told with the nearest it does."""
    problems = []
    for item in error.errors():
        field = ".".join(str(part) for part in item["loc"])
        if field and named is not None:
            field = named(field)
        if item["type"] == "extra_forbidden" and model is not None:
            problems.append(f"{field}: {_unknown_field(model, item['loc'], named)}")
            continue
        problems.append(f"{field or whole}: {validation_message(item)}")
    return "; ".join(problems)


def _unknown_field(model: Any, loc: tuple[Any, ...], named: Callable[[str], str] | None) -> str:
    """``unknown setting (did you mean lens.offset?)`` for the field at ``loc`` that the
    model (or its sub-model there) does not know; the words of a job file's typo."""
    import difflib

    for part in loc[:-1]:  # down to the table the unknown key is in
        fields = getattr(model, "model_fields", {})
        model = fields[part].annotation if part in fields else None
    known = list(getattr(model, "model_fields", {}))
    close = difflib.get_close_matches(str(loc[-1]).replace("-", "_"), known, n=1)
    if not close:
        return "unknown setting"
    suggestion = ".".join([*map(str, loc[:-1]), close[0]])
    return f"unknown setting (did you mean {named(suggestion) if named else suggestion}?)"


def validation_message(item: Any) -> str:
    """One pydantic problem's message, without the "Value error, " that pydantic puts
    before the messages of the project's own validators."""
    return str(item["msg"]).removeprefix("Value error, ")
