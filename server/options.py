"""Render options shared by the command line and the HTTP API.

One model, so ``lentimux render --views 8`` and a ``views=8`` form field mean
the same thing and are validated the same way; it turns, with a profile and
the loaded frame, into the renderer's own settings.
"""

from __future__ import annotations

import re
from collections.abc import Collection, Mapping
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from renderer.atlas import AtlasLayout, layout_for
from renderer.depth import ASPECT_TOLERANCE, DepthSpec
from renderer.errors import InputError, describe_validation
from renderer.frame import Frame
from renderer.io import PackedHalves
from renderer.loading import (
    BACKGROUND_IN_FRONT_SHARE,
    LoadedFrame,
    background_in_front_share,
    map_disparity_problem,
)
from renderer.profiles import FractionFloat, Profile
from renderer.views import METHODS, PANEL_ONLY_METHODS, Method, SynthesisSettings, grid_nodes

BACKGROUND_LAYER_METHODS = ("raymarch", "direct", "mesh", "sweep")
"""The methods that fill holes from a Declipse background layer (with --holes background)."""


ONLY_WITH: dict[str, tuple[tuple[str, ...], str]] = {
    "grid": (("mesh", "mrt"), "method"),
    "view_size": (("mrt",), "method"),
    "views_per_pass": (("mrt",), "method"),
    "mesh_draw": (("mesh",), "method"),
    "prefilter": (("raymarch", "direct"), "method"),
    "holes": (BACKGROUND_LAYER_METHODS, "method"),
    "near": (("metric",), "depth kind"),
    "far": (("metric",), "depth kind"),
    "disparity_scale": (("disparity",), "depth kind"),
    "quilt": (tuple(m for m in METHODS if m not in PANEL_ONLY_METHODS), "method"),
}
"""Options read only by some methods or depth kinds: (those, which of the two it is)."""

INPUT_FIELDS = ("color", "depth", "packed", "declipse")
"""The inputs, as flags (``--packed``) and as the HTTP service's file fields."""


def flags_as_fields(message: str) -> str:
    """``--views-per-pass has no effect ...`` -> ``views_per_pass has no effect ...``: the
    renderer's and the options' messages name command-line flags; over HTTP an option
    is a form field."""

    def field(match: re.Match[str]) -> str:
        name = match.group(1).replace("-", "_")
        known = name in RenderOptions.model_fields or name in INPUT_FIELDS
        return name if known else match.group(0)

    return re.sub(r"(?<![\w-])--([a-z][a-z-]*)", field, message)


def background_in_front_note(loaded: LoadedFrame) -> str | None:
    """A note when the frame's background layer lies in front of its picture over much
    of it (:func:`renderer.loading.background_in_front_share`): a 2D+Z frame given as Declipse."""
    if background_in_front_share(loaded.frame) <= BACKGROUND_IN_FRONT_SHARE:
        return None
    return (
        f"the background layer lies in front of the picture over more than "
        f"{BACKGROUND_IN_FRONT_SHARE:.0%} of it, where a Declipse background lies behind: "
        "is this a 2D+Z frame of two halves (--packed)?"
    )


def lens_shows_note(profile: Profile, views: int, made: str) -> str | None:
    """A note when ``profile``'s lens shows fewer than ``views`` views anywhere on its
    panel (the others are ``made`` and never seen), else None."""
    from renderer.weave import LensGeometry, views_shown

    shown = views_shown(LensGeometry.from_profile(profile.with_views(views)))
    if shown >= views:
        return None
    return (
        f"profile {profile.name}'s lens shows {shown} of the {views} views on the panel "
        f"(pitch {profile.lens.pitch:.4g}, slant {profile.lens.tan_slant:.4g}): the other "
        f"{views - shown} are {made} and never seen there"
    )


def unshown_view_note(profile: Profile, views: int, view: int) -> str | None:
    """A note when ``profile``'s lens never shows ``view`` of ``views`` (a pattern that
    lights it alone is black), else None."""
    from renderer.weave import LensGeometry, shown_views

    shown = shown_views(LensGeometry.from_profile(profile.with_views(views)))
    if view >= views or shown[view]:
        return None
    return (
        f"profile {profile.name}'s lens never shows view {view} of {views}: the panel is "
        f"black (it shows {int(shown.sum())} views: {_listed_views(shown)})"
    )


def _listed_views(shown: np.ndarray) -> str:
    """``0, 3, 6, ...`` for the views a (N,) bool array marks (the first ten)."""
    indices = [int(i) for i in np.flatnonzero(shown)]
    return ", ".join(map(str, indices[:10])) + (", ..." if len(indices) > 10 else "")


def depth_size_note(loaded: LoadedFrame, named: bool = True) -> str | None:
    """A note when the depth map was of another size than the colour (resampled to it;
    a disparity map's shifts scaled with it), else None; ``named``: the map's file
    first (a batch says it once for the shot, of no one frame's file)."""
    if loaded.depth_size is None:
        return None
    width, height = loaded.depth_size
    frame = loaded.frame
    scaled = (
        f"; its disparities scaled by {frame.width / width:g}"
        if loaded.max_disparity is not None and width != frame.width
        else ""
    )
    said = f"the depth map is {width}x{height}, resampled to the colour's {frame.width}x{frame.height}{scaled}"
    return f"{loaded.depth_source}: {said}" if named and loaded.depth_source else said


def panel_aspect_note(frame: Frame, profile: Profile) -> str | None:
    """A note when the frame's aspect is not the panel's (beyond ASPECT_TOLERANCE): the
    weave fills the panel with every view, so the picture is stretched, else None."""
    return stretched_note(
        frame.width / frame.height, f"the frame's aspect, {frame.width}x{frame.height}", profile
    )


def stretched_note(aspect: float, whose: str, profile: Profile) -> str | None:
    """:func:`panel_aspect_note` for any picture: ``whose`` names it and its size."""
    panel_aspect = profile.panel.width / profile.panel.height
    if abs(aspect - panel_aspect) / panel_aspect <= ASPECT_TOLERANCE:
        return None
    return (
        f"{whose} ({aspect:.3f}), is not the panel's, {profile.panel.width}x"
        f"{profile.panel.height} ({panel_aspect:.3f}), of profile {profile.name}: the panel "
        "image stretches the picture to fill it (crop or pad the picture to the panel's "
        "aspect to keep its shapes)"
    )


SCREEN_PLANE_KINDS = ("nearness", "farness")
"""Depth kinds for which a WOWvx header's screen-plane code (a grey level) is a nearness."""


def check_texture_limit(frame: Frame, limit: int | None, source: str) -> None:
    """Refuse a frame larger than the GL's textures, naming its ``source`` (a file, a
    form field): told before any render, where the renderer could name neither."""
    if limit and max(frame.width, frame.height) > limit:
        raise InputError(
            f"{source}: image of {frame.width}x{frame.height} exceeds the GL texture limit "
            f"of {limit} pixels"
        )


class OptionsError(InputError):
    """A render option is missing, unknown or out of range; the message names it."""


_DEPTH_OPTIONS = {
    "depth.disparity_scale": "disparity_scale",
    "depth.unknown": "depth_unknown",
    "depth.kind": "depth_kind",
    "depth.near": "near",
    "depth.far": "far",
}
"""DepthSpec's field names in its errors, and the options that set them."""


class RenderOptions(BaseModel):
    """Everything about a render that is not the frame itself; unset = the profile's default."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    profile: str = "default"
    views: int | None = Field(None, ge=1, le=128)
    method: Method = "raymarch"
    holes: Literal["background", "stretch"] = "background"
    depth_edges: Literal["keep", "align"] = "keep"
    prefilter: bool = False
    color_encoding: Literal["auto", "srgb", "linear"] = "auto"
    depth_kind: Literal["nearness", "farness", "metric", "disparity"] | None = None
    depth_channel: str | None = Field(None, max_length=64)
    packed_halves: PackedHalves = "squeezed"  # renderer.io.split_packed
    near: float | None = Field(None, gt=0.0, allow_inf_nan=False)
    far: float | None = Field(None, gt=0.0, allow_inf_nan=False)
    depth_unknown: float | None = Field(None, ge=-3.4e38, le=3.4e38, allow_inf_nan=False)
    # A number or an exact fraction ("1/256"), as the CLI flag takes it.
    disparity_scale: FractionFloat = Field(1.0, gt=0.0, allow_inf_nan=False)
    disparity: float | None = Field(None, ge=0.0, le=2048.0, allow_inf_nan=False)
    convergence: float | None = Field(None, ge=0.0, le=1.0, allow_inf_nan=False)
    grid: (
        tuple[Annotated[int, Field(ge=2, le=16384)], Annotated[int, Field(ge=2, le=16384)]] | None
    ) = None
    quilt: (
        tuple[Annotated[int, Field(ge=1, le=128)], Annotated[int, Field(ge=1, le=128)]] | None
    ) = None
    # mrt: the render targets' size (the seed's input_size); None = the quilt tile
    view_size: (
        tuple[Annotated[int, Field(ge=1, le=16384)], Annotated[int, Field(ge=1, le=16384)]] | None
    ) = None
    views_per_pass: int = Field(4, ge=1, le=8)  # mrt: views per pass (capped by the GL)
    mesh_draw: Literal["instanced", "passes"] = "instanced"  # mesh: one draw, or a pass per view

    def without_effect(self, profile: Profile) -> dict[str, str]:
        """The options that change nothing for this method and depth kind, each with
        why (given or not: a default changes nothing either)."""
        kind = self.depth_kind or profile.depth.kind
        found = {}
        for name, (where, what) in ONLY_WITH.items():
            current = self.method if what == "method" else kind
            if current not in where:
                found[name] = f"with {what} {current} (only with {', '.join(where)})"
        return found

    def unused(self, profile: Profile, told: Collection[str] = ()) -> list[str]:
        """Options given that change nothing for this method and depth kind, to be told
        (a `--grid` with raymarch is a misunderstanding worth a line, not an error),
        but those ``told`` already."""
        return [
            f"--{name.replace('_', '-')} has no effect {why}"
            for name, why in self.without_effect(profile).items()
            if name in self.model_fields_set and name not in told
        ]

    def layout_notes(self, profile: Profile, panel: bool) -> list[str]:
        """Notes on what a render into the profile's quilt makes of its views: the
        quilt the profile names, and (for a ``panel``) views its lens never shows."""
        notes = [self.profile_quilt_note(profile), self.lens_note(profile) if panel else None]
        return [note for note in notes if note]

    def profile_quilt_note(self, profile: Profile) -> str | None:
        """What a view count of its own does to the quilt the profile names: a quilt
        too small is set aside, one much too large is kept with its small tiles."""
        columns, rows = profile.atlas.columns, profile.atlas.rows
        views = self.views
        if views is None or columns is None or rows is None or self.quilt is not None:
            return None
        if "quilt" in self.without_effect(profile):
            return None
        tiles = columns * rows
        if tiles < views:
            return (
                f"profile {profile.name}'s {columns}x{rows} quilt holds fewer than {views} "
                "views: the quilt is chosen for the panel instead (--quilt to choose one)"
            )
        if 2 * views <= tiles:
            return (
                f"profile {profile.name}'s {columns}x{rows} quilt is kept for {views} views, "
                f"so {tiles - views} of its tiles stay empty and the views small "
                "(--quilt to choose another)"
            )
        return None

    def lens_note(self, profile: Profile) -> str | None:
        """A note when the panel's lens shows fewer views than are rendered for it
        (the rest are made and never seen); None for direct, which renders none."""
        if self.method in PANEL_ONLY_METHODS:
            return None
        return lens_shows_note(profile, self.views or profile.views.count, "rendered")

    def frame_notes(self, loaded: LoadedFrame) -> list[str]:
        """Notes on the frame as read: a depth map resampled to the colour's size; a
        background layer that this render will not read, or that lies in front of the
        picture (a 2D+Z frame given as Declipse)."""
        notes = [depth_size_note(loaded)]
        if loaded.frame.has_background:
            notes += [self.background_layer_note(), background_in_front_note(loaded)]
        return [note for note in notes if note is not None]

    def background_layer_note(self) -> str | None:
        """Why a background layer would go unread with these options (None: it is read)."""
        if self.holes == "stretch":
            return "the background layer is not used with --holes stretch"
        if self.method not in BACKGROUND_LAYER_METHODS:
            return f"the background layer is not used by method {self.method}"
        return None

    def input_notes(self, packed: bool) -> list[str]:
        """A note for an input option that the kind of input given does not read."""
        if "packed_halves" in self.model_fields_set and not packed:
            return ["--packed-halves has no effect without --packed or --declipse"]
        return []

    def header_note(
        self, loaded: LoadedFrame, settings: SynthesisSettings, profile: Profile
    ) -> str | None:
        """What a packed frame's WOWvx header did to this render, when it did anything:
        its depth gain and screen plane where no option overrode them, or that it was
        ignored for a bad CRC."""
        if loaded.header is None:
            return None
        if not loaded.header.crc_ok:
            return (
                "its WOWvx header's CRC does not match: its settings are ignored (its row, "
                "header bits, is still no picture)"
            )
        claimed = loaded.header.header
        said = []
        if claimed.factor_select and self.disparity is None:
            said.append(f"depth gain {claimed.factor / 64:.0%} (D = {settings.max_disparity:g} px)")
        kind = self.depth_kind or profile.depth.kind
        if claimed.offset_select and self.convergence is None:
            if kind not in SCREEN_PLANE_KINDS:
                ignored = (
                    "its WOWvx header's screen plane, a code of its grey depth, is ignored "
                    f"for --depth-kind {kind}"
                )
                return ignored + ("; it sets " + " and ".join(said) if said else "")
            said.append(f"screen plane at {claimed.offset_cc} (c = {settings.convergence:.3g})")
        return "its WOWvx header sets " + " and ".join(said) if said else None

    def depth_spec(self, profile: Profile) -> DepthSpec:
        defaults = profile.depth
        try:
            return DepthSpec(
                kind=self.depth_kind or defaults.kind,
                near=self.near if self.near is not None else defaults.near,
                far=self.far if self.far is not None else defaults.far,
                unknown=self.depth_unknown,
                disparity_scale=self.disparity_scale,
            )
        except InputError as exc:  # named as the caller gave it: an option, or the profile's
            message = str(exc)
            for key, option in _DEPTH_OPTIONS.items():
                given = getattr(self, option) is not None
                told = option if given else f"profile {profile.name}'s {key}"
                message = message.replace(key, told)
            raise OptionsError(message) from None

    def synthesis(self, profile: Profile, loaded: LoadedFrame) -> SynthesisSettings:
        # Defaults, weakest first: the profile; a WOWvx header whose select bits
        # claim them (depth gain, 64 = 100 %, and the code at the screen plane);
        # a disparity map's own D and c. Options given explicitly win over all.
        disparity = profile.depth.max_disparity
        convergence = profile.depth.convergence
        header = loaded.header
        if header is not None and header.crc_ok:
            if header.header.factor_select:
                disparity = profile.depth.max_disparity * header.header.factor / 64.0
            kind = self.depth_kind or profile.depth.kind
            if header.header.offset_select and kind in SCREEN_PLANE_KINDS:
                # The code of the screen plane in the grey depth: its nearness is the code's
                # read as this kind reads codes.
                code = header.header.offset_cc / 255.0
                convergence = code if kind == "nearness" else 1.0 - code
        if loaded.max_disparity is not None:
            disparity = loaded.max_disparity
            problem = map_disparity_problem(loaded)
            if problem is not None and self.disparity is None:
                raise InputError(problem)
        if loaded.convergence is not None:
            convergence = loaded.convergence
        return SynthesisSettings(
            views=self.views if self.views is not None else profile.views.count,
            max_disparity=self.disparity if self.disparity is not None else disparity,
            convergence=self.convergence if self.convergence is not None else convergence,
            method=self.method,
            grid=self.grid,
            view_size=self.view_size,
            holes=self.holes,
            depth_edges=self.depth_edges,
            prefilter=self.prefilter,
            color_encoding=self.color_encoding,
            views_per_pass=self.views_per_pass,
            mesh_draw=self.mesh_draw,
        )

    def check_render(self, settings: SynthesisSettings, frame: Frame, atlas: bool) -> None:
        """Refuse, before any render is queued, what the renderer would refuse of these
        settings for this frame: an atlas from a method that makes none, a grid finer
        than the frame (OptionsError, naming the option)."""
        if atlas and settings.method in PANEL_ONLY_METHODS:
            raise OptionsError(
                f"output: method {settings.method} makes the panel image only, no atlas"
            )
        if settings.method in ("mesh", "mrt"):
            try:
                grid_nodes(settings, frame.width, frame.height)
            except InputError as exc:
                raise OptionsError(str(exc)) from None

    def layout(
        self, profile: Profile, settings: SynthesisSettings, frame: Frame
    ) -> AtlasLayout | None:
        """An explicit quilt layout when one was asked for (None: the panel's default,
        and where --quilt changes nothing, for a method that makes no quilt)."""
        if self.quilt is None or "quilt" in self.without_effect(profile):
            return None
        width, height = profile.panel.width, profile.panel.height
        try:
            return layout_for(
                settings.views, width, height, frame.width / frame.height, *self.quilt
            )
        except InputError as exc:  # the quilt was asked for: name the option
            raise OptionsError(str(exc).replace("atlas:", "quilt:", 1)) from None


DRAWING_OPTIONS = (
    "method",
    "grid",
    "holes",
    "mesh_draw",
    "prefilter",
    "quilt",
    "view_size",
    "views_per_pass",
)
"""The render options of how views are drawn and stored, not of what they show: a
depth budget reads none of them (``lentimux budget``, ``POST /v1/budget``)."""
BUDGET_OPTIONS = tuple(name for name in RenderOptions.model_fields if name not in DRAWING_OPTIONS)
"""The render options a depth budget takes: the frame's, the profile, views and depth."""

PAIR_PARTS = {"quilt": ("columns", "rows"), "grid": ("width", "height")}
PAIR_PARTS["view_size"] = PAIR_PARTS["grid"]


def option_named(field: str) -> str:
    """A field as a user knows it: ``quilt.0`` is ``quilt (columns)``."""
    name, _, part = field.partition(".")
    if name in PAIR_PARTS and part in ("0", "1"):
        return f"{name} ({PAIR_PARTS[name][int(part)]})"
    return field


def parse_options(values: Mapping[str, object]) -> RenderOptions:
    """Validate options from flags or form fields; errors name every bad field."""
    try:
        return RenderOptions.model_validate(dict(values))
    except ValidationError as exc:
        raise OptionsError(
            describe_validation(exc, "options", option_named, model=RenderOptions)
        ) from None
