"""Display profiles: validated, frozen descriptions of a slanted-lenticular panel.

A profile is data (``configs/*.toml``). Every field has bounds and a unit;
loading turns any problem into a :class:`ProfileError` naming the file and
the field. ``pitch`` and ``tan_slant`` also accept exact fractions written as
strings (``tan_slant = "1/6"``), since panel specifications quote them so.
"""

from __future__ import annotations

import json
import os
import re
import tomllib
from fractions import Fraction
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from .errors import InputError, ProfileError, UnknownProfileError, describe_validation
from .resources import configs_dir


def parse_fraction(text: str) -> float:
    """A number or an exact fraction (``"9/2"``, ``"1/256"``); ValueError otherwise."""
    try:
        return float(Fraction(text.strip()))
    except (ValueError, ZeroDivisionError, OverflowError):
        raise ValueError(f"{text!r} is not a number or a fraction like '1/6'") from None


def _fraction(value: object) -> object:
    return parse_fraction(value) if isinstance(value, str) else value


FractionFloat = Annotated[float, BeforeValidator(_fraction)]

PROFILE_NAME = r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}"
"""Letters, digits, '.', '_', '-', not starting with '.': a safe file name, no paths
(and, by :func:`is_profile_name`, not ending in ``.toml``)."""
PROFILE_NAME_RULE = (
    "1-64 letters, digits, '.', '_', '-', the first a letter or digit; not ending in .toml"
)


def is_profile_name(text: str) -> bool:
    """A name a profile may have. One ending in ``.toml`` is refused: :func:`load_profile`
    reads such a name as a file, so over HTTP it would name a file on the server."""
    return re.fullmatch(PROFILE_NAME, text) is not None and not text.endswith(".toml")


class _Model(BaseModel):
    # Strict: `width = true` or `count = "9"` is a mistake in the file, not a 1 or a 9.
    # Finite: a bound alone lets `near = inf` through.
    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)


class Panel(_Model):
    width: int = Field(1920, ge=1, le=16384)
    """Panel width in pixels."""
    height: int = Field(1080, ge=1, le=16384)
    """Panel height in pixels."""
    subpixel_order: Literal["RGB", "BGR"] = "RGB"
    """Physical order of the colour subpixels, left to right."""
    mirror_x: bool = False
    """Show the picture mirrored left to right (every view sampled mirrored; the lens is unchanged)."""
    mirror_y: bool = False
    """Show the picture mirrored top to bottom."""


class Lens(_Model):
    pitch: FractionFloat = Field(4.5, gt=1.0, le=1000.0)
    """Lens pitch measured horizontally, in subpixel widths (van Berkel's X)."""
    tan_slant: FractionFloat = Field(1 / 6, ge=-2.0, le=2.0)
    """tan(alpha), the lens slant from vertical; positive: the lens moves right going
    down, by one subpixel every 1 / (3 tan) rows."""
    offset: float = Field(0.0, ge=-1000.0, le=1000.0)
    """Lens offset at row 0, in subpixel widths (k_off)."""
    invert_views: bool = False
    """True for a lens that maps left and right the other way: view position p -> N - p,
    so the subpixels that show view v on the plain lens show view N - 1 - v."""


class Views(_Model):
    count: int = Field(9, ge=1, le=128)
    """Number of views N."""
    blend: Literal["nearest", "linear"] = "nearest"
    """nearest: each subpixel shows one view; linear: blend the two closest views (never across the lens wrap)."""


class Atlas(_Model):
    columns: int | None = Field(None, ge=1, le=128)
    """Quilt columns; leave out (with rows) to choose them from the panel and view aspect."""
    rows: int | None = Field(None, ge=1, le=128)
    """Quilt rows."""

    @model_validator(mode="after")
    def _both_or_neither(self) -> Atlas:
        if (self.columns is None) != (self.rows is None):
            raise ValueError("give both columns and rows, or neither")
        return self


class DepthDefaults(_Model):
    kind: Literal["nearness", "farness", "metric", "disparity"] = "nearness"
    """How the depth input is coded (see the README's conventions)."""
    max_disparity: float = Field(24.0, ge=0.0, le=2048.0)
    """D: the largest shift, in source pixels, at the edge of the view cone."""
    convergence: float = Field(0.5, ge=0.0, le=1.0)
    """c: nearness of the zero-parallax (screen) plane."""
    near: float | None = Field(None, gt=0.0)
    """metric: distance that maps to nearness 1 (file units)."""
    far: float | None = Field(None, gt=0.0)
    """metric: distance that maps to nearness 0 (file units)."""

    @model_validator(mode="after")
    def _near_before_far(self) -> DepthDefaults:
        if self.near is not None and self.far is not None and self.near >= self.far:
            raise ValueError(f"near ({self.near}) must be less than far ({self.far})")
        return self


class InvalidProfile(ProfileError):
    """A profile's fields that do not validate; ``detail`` names them, its message
    names them as fields of ``Profile``."""

    def __init__(self, detail: str) -> None:
        super().__init__(detail)  # args hold the detail alone: a copy or pickle is the same
        self.detail = detail

    def __str__(self) -> str:
        return f"Profile: {self.detail}"


class Profile(_Model):
    name: str
    """Profile name: letters, digits, '.', '_', '-' (:func:`is_profile_name`)."""
    description: str = ""
    panel: Panel = Panel()
    lens: Lens = Lens()
    views: Views = Views()
    atlas: Atlas = Atlas()
    depth: DepthDefaults = DepthDefaults()

    def __init__(self, **data: Any) -> None:
        """Built from Python (``Profile(name=..., panel={...})``), refused as a file is:
        a ProfileError naming the field, not pydantic's own error. (Pydantic validates
        through this too: parse_profile names the file in its place.)"""
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise InvalidProfile(describe_validation(exc, "profile", model=type(self))) from None

    def with_views(self, count: int) -> Profile:
        """This profile for ``count`` views (a render's own view count wins over the
        profile's); a quilt grid of the profile's too small for them is set aside, as
        :func:`renderer.atlas.panel_layout` sets it aside."""
        data = self.model_dump()
        data["views"]["count"] = count
        columns, rows = self.atlas.columns, self.atlas.rows
        if columns is not None and rows is not None and columns * rows < count:
            data["atlas"].update(columns=None, rows=None)
        return self._validated(data)

    def with_panel_size(self, width: int, height: int) -> Profile:
        """This profile's lens on a panel of another size (benchmarks, small test panels)."""
        data = self.model_dump()
        data["panel"].update(width=width, height=height)
        return self._validated(data)

    def _validated(self, data: dict[str, Any]) -> Profile:
        """``data`` as a profile, validated as a file's would be (``model_copy``
        validates nothing: ``with_views(0)`` would fail far from here)."""
        return parse_profile(data, f"profile {self.name}")

    @field_validator("name")
    @classmethod
    def _is_a_name(cls, name: str) -> str:
        if not is_profile_name(name):
            raise ValueError(f"{name!r} is not a profile name ({PROFILE_NAME_RULE})")
        return name

    @model_validator(mode="after")
    def _atlas_holds_views(self) -> Profile:
        columns, rows = self.atlas.columns, self.atlas.rows
        if columns is not None and rows is not None and columns * rows < self.views.count:
            raise ValueError(
                f"atlas {columns}x{rows} holds fewer tiles than views.count={self.views.count}"
            )
        return self


def parse_profile(data: dict[str, object], source: str) -> Profile:
    """Validate a profile from a mapping (TOML, JSON body); ``source`` names it in errors."""
    try:
        return Profile.model_validate(data)
    except InvalidProfile as exc:
        raise ProfileError(f"{source}: {exc.detail}") from None
    except ValidationError as exc:  # not a mapping at all: refused before Profile.__init__
        raise ProfileError(
            f"{source}: {describe_validation(exc, 'profile', model=Profile)}"
        ) from None


def read_toml(path: Path, what: str, error: type[InputError] = InputError) -> dict[str, Any]:
    """The TOML file ``path`` (a ``what``: profile, job file) as a mapping, or ``error``
    naming the file for anything that is not readable UTF-8 TOML."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{path}: cannot read {what}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text (byte {exc.start})") from None
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise error(f"{path}: not valid TOML: nested too deeply") from None
    except ValueError as exc:  # TOMLDecodeError, or an integer of thousands of digits
        # tomllib names the place, not the key ("Cannot overwrite a value (at line 5,
        # column 9)"): the line itself says which.
        where = re.search(r"at line (\d+)", str(exc))
        lines = text.split("\n")  # as tomllib counts lines: not at U+2028 and the like
        shown = ""
        if where and 1 <= int(where.group(1)) <= len(lines):
            line = lines[int(where.group(1)) - 1].strip()
            shown = f": {line[:80]!r}" if line else ""
        raise error(f"{path}: not valid TOML: {exc}{shown}") from None


def loads_json(text: str | bytes) -> Any:
    """JSON as strictly as :func:`read_toml` reads TOML: a key given twice in one object
    (``json.loads`` keeps the last) and a string holding a lone surrogate (``"\\ud800"``
    is valid JSON but no Unicode text: it could be stored nowhere) raise ValueError
    naming the key. Other errors as ``json.loads`` raises them."""

    def unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        found: dict[str, Any] = {}
        for key, value in pairs:
            if key in found:
                raise ValueError(f"{key}: given twice")
            found[key] = value
        return found

    data = json.loads(text, object_pairs_hook=unique)
    where = _lone_surrogate(data)
    if where is not None:
        raise ValueError(f"{where or 'the document'}: holds a lone surrogate, no Unicode text")
    return data


def _lone_surrogate(value: Any, where: str = "") -> str | None:
    """The dotted place of the first string (or key) in ``value`` that holds a lone
    surrogate, or None."""
    if isinstance(value, str):
        return None if value.isascii() or _is_text(value) else where
    items: Any = ()
    if isinstance(value, dict):
        for key in value:
            if not _is_text(key):
                return f"{where}.{key!r}" if where else repr(key)
        items = value.items()
    elif isinstance(value, list):
        items = enumerate(value)
    for key, item in items:
        found = _lone_surrogate(item, f"{where}.{key}" if where else str(key))
        if found is not None:
            return found
    return None


def _is_text(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def check_sets_something(data: dict[str, Any], source: str) -> None:
    """ProfileError naming ``source`` unless ``data`` sets something beyond its name and
    description: an empty file, or one of empty tables, is a profile saved before it was
    written (or a template never filled in), most likely, not a wish for the defaults."""

    def sets(value: object) -> bool:
        return not isinstance(value, dict) or any(sets(item) for item in value.values())

    if not any(sets(value) for key, value in data.items() if key not in ("name", "description")):
        raise ProfileError(f"{source}: holds no settings (a profile sets at least one)")


def load_profile_file(path: Path) -> Profile:
    data = read_toml(path, "profile", ProfileError)
    # A profile is known by its file's name: one that says otherwise inside
    # would be listed under one name and render (and report itself) as another.
    name = data.setdefault("name", path.stem)
    if name != path.stem:
        raise ProfileError(f"{path}: name: {name!r} differs from the file name {path.stem!r}")
    check_sets_something(data, str(path))
    return parse_profile(data, str(path))


def profile_dirs(user_dir: str | Path | None = None) -> list[Path]:
    """Directories searched for profiles, user directory first so it can add panels."""
    return [Path(d) for d in (user_dir, configs_dir()) if d is not None]


def available_profiles(user_dir: str | Path | None = None) -> dict[str, Path]:
    """Profile name -> file; a shipped profile's name cannot be shadowed by a user file."""
    found: dict[str, Path] = {}
    for directory in reversed(profile_dirs(user_dir)):  # shipped first: they win
        if directory.is_dir():
            for path in sorted(p for p in directory.glob("*.toml") if p.is_file()):
                found.setdefault(path.stem, path)
    return dict(sorted(found.items()))


def shadowing_files(user_dir: str | Path | None) -> list[Path]:
    """The files of ``user_dir`` named as a shipped profile: never used (the shipped one
    wins). None where ``user_dir`` is the shipped folder itself."""
    if user_dir is None or not Path(user_dir).is_dir():
        return []
    folder = Path(user_dir)
    if folder.resolve() == configs_dir().resolve():
        return []
    return [
        path for path in sorted(folder.glob("*.toml")) if is_shipped(path.stem) and path.is_file()
    ]


def case_twin(name: str, user_dir: str | Path | None = None) -> str | None:
    """Another profile whose name differs from ``name`` only in case (``Mine`` for
    ``mine``), or None: on a case-insensitive disk (macOS, Windows) the two would be
    one file, so a new profile of that name would replace the other's (or shadow a
    shipped one). None, too, where a user file of exactly that name is there already:
    replacing it is no new name (listed, not looked up: a case-insensitive disk would
    find ``Mine.toml`` for ``mine.toml``)."""
    folder = Path(user_dir) if user_dir is not None else None
    if folder is not None and folder.is_dir() and f"{name}.toml" in os.listdir(folder):
        return None
    for other in available_profiles(user_dir):
        if other != name and other.casefold() == name.casefold():
            return other
    return None


def case_twin_problem(name: str, user_dir: str | Path | None = None) -> str | None:
    """Why ``name`` cannot be a new profile (:func:`case_twin`), or None."""
    twin = case_twin(name, user_dir)
    if twin is None:
        return None
    kind = "the shipped profile" if is_shipped(twin) else "profile"
    return (
        f"{kind} {twin!r} exists, a name that differs only in case "
        "(one file on a case-insensitive disk)"
    )


COMMAND_WORDS = ("import",)
"""Names that ``lentimux profiles NAME`` takes as a command: a profile of one could be
loaded, but never shown, so none is made (an existing file still loads)."""


def command_word_problem(name: str) -> str | None:
    """Why ``name`` cannot be a new profile (:data:`COMMAND_WORDS`), or None."""
    if name in COMMAND_WORDS:
        return f"{name!r} is the word of `lentimux profiles {name}`: it could never be shown"
    return None


DEFAULT_PROFILE = "default"


def is_shipped(name: str) -> bool:
    """A profile shipped in ``configs/``: user files can neither replace nor delete it."""
    return (configs_dir() / f"{name}.toml").is_file()


def load_profile(
    name_or_path: str | Path = DEFAULT_PROFILE,
    user_dir: str | Path | None = None,
    *,
    names_only: bool = False,
) -> Profile:
    """Load a profile by name (shipped or in ``user_dir``) or from a ``.toml`` path;
    ``names_only`` for a caller whose names are never paths (a server's client: no
    folder of the server's is told of)."""
    if not isinstance(name_or_path, (str, Path)):
        raise ProfileError(
            f"profile: expected a name or a .toml path, got {type(name_or_path).__name__}"
        )
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml":
        if not candidate.is_file():
            raise UnknownProfileError(f"{candidate}: no such profile file")
        return load_profile_file(candidate)
    profiles = available_profiles(user_dir)
    if str(name_or_path) not in profiles:
        usable, broken = [], 0
        for name, path in profiles.items():
            try:
                load_profile_file(path)
                usable.append(name)
            except ProfileError:
                broken += 1
        names = ", ".join(usable) or "none"
        also = f"; {broken} more do not load (see `lentimux profiles`)" if broken else ""
        if not names_only and candidate.is_dir():
            raise UnknownProfileError(
                f"{candidate}: is a directory, not a profile; give a profile's name or its "
                f".toml file (a folder of profiles is --profiles-dir; available: {names}{also})"
            )
        raise UnknownProfileError(
            f"unknown profile {str(name_or_path)!r} (available: {names}{also})"
        )
    return load_profile_file(profiles[str(name_or_path)])


def profile_to_toml(profile: Profile) -> str:
    """Serialise a profile as TOML (the format of ``configs/``)."""
    lines = [
        f"name = {_toml_value(profile.name)}",
        f"description = {_toml_value(profile.description)}",
    ]
    for section in ("panel", "lens", "views", "atlas", "depth"):
        model = getattr(profile, section)
        values = {key: value for key, value in model.model_dump().items() if value is not None}
        if not values:
            continue  # e.g. [atlas] with nothing set: the defaults apply
        lines.append("")
        lines.append(f"[{section}]")
        for key, value in values.items():
            fraction = _as_fraction(value) if _takes_fraction(model, key) else None
            lines.append(f"{key} = {_toml_value(fraction or value)}")
    return "\n".join(lines) + "\n"


def _takes_fraction(model: BaseModel, key: str) -> bool:
    return any(
        isinstance(meta, BeforeValidator) and meta.func is _fraction
        for meta in type(model).model_fields[key].metadata
    )


def _as_fraction(value: object) -> str | None:
    """``"1/6"`` for a float that is exactly the double nearest 1/6 (a small fraction, as
    written in a profile), None for any other value (written as the number it is)."""
    if not isinstance(value, float) or value.is_integer():
        return None
    fraction = Fraction(value).limit_denominator(1000)
    exact = fraction.denominator > 1 and float(fraction) == value
    return (
        f"{fraction.numerator}/{fraction.denominator}"
        if exact and value != round(value, 4)
        else None
    )


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        # A TOML basic string: backslash, quote and every control character escaped
        # (a raw newline or tab in a description would make the file unreadable).
        escaped = "".join(
            "\\\\"
            if char == "\\"
            else '\\"'
            if char == '"'
            else f"\\u{ord(char):04X}"
            if ord(char) < 0x20 or ord(char) == 0x7F
            else char
            for char in value
        )
        return f'"{escaped}"'
    return repr(value)
