"""Typed errors raised by the renderer.

Front ends map these to exit codes (CLI) and HTTP statuses (server) in one
place each; nothing below them formats messages for a particular front end.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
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


class RenderInterrupted(LentimuxError):
    """A render stopped before its end because its caller no longer wanted it
    (``Renderer.interruptible``); the renderer stays usable."""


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
            problems.append(f"{field}: {_unknown_setting(model, item['loc'], named)}")
            continue
        problems.append(f"{field or whole}: {validation_message(item)}")
    return "; ".join(problems)


_BOUNDS = {
    "greater_than": "greater than",
    "greater_than_equal": "greater than or equal to",
    "less_than": "less than",
    "less_than_equal": "less than or equal to",
}


def validation_message(item: Any) -> str:
    """One pydantic problem's message, without the "Value error, " that pydantic puts
    before the messages of the project's own validators, and a float bound written as
    a number is (3.4e+38, where pydantic writes out all 39 digits)."""
    limits = item.get("ctx") or {}
    if item["type"] in _BOUNDS and len(limits) == 1:
        (value,) = limits.values()
        if isinstance(value, float):
            return f"Input should be {_BOUNDS[item['type']]} {value:g}"
    return str(item["msg"]).removeprefix("Value error, ")


def nearest_name(word: str, choices: Iterable[str]) -> str | None:
    """The choice nearest a misspelt ``word`` (``-`` read as ``_``), or None when none is near."""
    import difflib

    names = list(choices)
    close = difflib.get_close_matches(word, names, n=1) or difflib.get_close_matches(
        word.replace("-", "_"), names, n=1
    )
    return close[0] if close else None


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean NAME?)`` for the choice nearest a misspelt ``word``, or "" when none
    is near: the one wording of every front end's typo."""
    found = nearest_name(word, choices)
    return f" (did you mean {found}?)" if found else ""


def _sub_model(annotation: Any) -> Any:
    """The pydantic model a field holds (behind ``X | None`` too), or None."""
    import typing

    for kind in (annotation, *typing.get_args(annotation)):
        if isinstance(kind, type) and hasattr(kind, "model_fields"):
            return kind
    return None


def _qualified_fields(model: Any, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    """Every field of ``model`` and of its sub-models, as paths (``("panel", "width")``)."""
    paths = []
    for name, info in getattr(model, "model_fields", {}).items():
        paths.append((*prefix, name))
        sub = _sub_model(info.annotation)
        if sub is not None:
            paths.extend(_qualified_fields(sub, (*prefix, name)))
    return paths


def _unknown_setting(model: Any, loc: tuple[Any, ...], named: Callable[[str], str] | None) -> str:
    """``unknown setting (did you mean lens.offset?)`` for the field at ``loc`` that the
    model does not know. A key in the wrong table is sent to the table that has it
    (``width`` at the top: ``panel.width``); else the nearest name in its own table,
    else the nearest anywhere."""
    every = _qualified_fields(model)
    tables = {path[:-1] for path in every}
    paths = [path for path in every if path not in tables]  # settings, not their tables
    key, table = str(loc[-1]).replace("-", "_"), tuple(map(str, loc[:-1]))
    elsewhere = [path for path in paths if path[-1] == key and path[:-1] != table]
    if (key,) in tables and table != (key,):  # `lens = ...` under [panel]
        return f"unknown setting ({key} is a table of its own: [{key}])"
    if elsewhere:
        suggestion = ".".join(elsewhere[0])
    else:
        # By the key alone: a dotted path shares its table's name with every setting of
        # that table, which made `views.views` "views.blend".
        # Its own table's settings and sub-tables first (`[panle]` is `[panel]`).
        here = {path[-1]: path for path in every if path[:-1] == table}
        anywhere = {path[-1]: path for path in paths}
        nearest = nearest_name(key, here)
        found = here[nearest] if nearest else None
        if found is None:
            nearest = nearest_name(key, anywhere)
            found = anywhere[nearest] if nearest else None
        if found is None:
            return "unknown setting"
        suggestion = ".".join(found)
    return f"unknown setting (did you mean {named(suggestion) if named else suggestion}?)"
