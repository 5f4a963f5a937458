"""The ``lentimux`` command line.

Exit codes: 0 done; 2 bad input (a file, a parameter, a profile); 3 GPU or
driver failure; 1 anything unexpected. Errors print one line to stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import re
import shlex
import sys
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, NoReturn

from renderer import __version__
from renderer.errors import (
    GPUError,
    InputError,
    LentimuxError,
    describe_validation,
    did_you_mean,
    nearest_name,
)

EXIT_OK, EXIT_UNEXPECTED, EXIT_INPUT, EXIT_GPU = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a command Ctrl-C stopped


def _size(text: str, form: str = "WIDTHxHEIGHT, e.g. 1920x1080") -> tuple[int, int]:
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {form}") from None
    if width < 1 or height < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be positive")
    return width, height


def _quilt(text: str) -> tuple[int, int]:
    return _size(text, "COLUMNSxROWS, e.g. 5x5")


MAX_FRAME_SIDE = 16384
"""The largest side of a generated frame (the GL texture limit of most drivers)."""


def _frame_size(text: str) -> tuple[int, int]:
    """WIDTHxHEIGHT of a frame this tool makes itself: checked before any pixel is."""
    width, height = _size(text)
    if max(width, height) > MAX_FRAME_SIDE:
        raise argparse.ArgumentTypeError(f"{text!r}: a side over {MAX_FRAME_SIDE} pixels")
    return width, height


def _fraction(text: str) -> float:
    """A number or an exact fraction (``1/256``, as disparity scales are quoted)."""
    from renderer.profiles import parse_fraction

    try:
        return parse_fraction(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a number or a fraction like 1/256"
        ) from None


def _at_least_one(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: at least 1")
    return value


def _add_frame_options(parser: argparse.ArgumentParser) -> None:
    """The V+D frame and how its depth is read: render's and budget's."""
    source = parser.add_argument_group("input (V+D frame)")
    source.add_argument(
        "--color", type=Path, help="colour image (PNG, TIFF, JPEG, EXR, WebP; 8/16-bit or float)"
    )
    source.add_argument(
        "--depth", type=Path, help="depth map (8/16-bit grey PNG/TIFF, float EXR/TIFF/PFM)"
    )
    source.add_argument(
        "--packed", type=Path, help="2D+Z side-by-side image: colour left, depth right"
    )
    source.add_argument(
        "--color-encoding",
        choices=("auto", "srgb", "linear"),
        help="how colour values are coded: srgb (decoded so that blended views mix in "
        "linear light) or linear (EXR); default auto: linear for float images",
    )
    source.add_argument(
        "--declipse",
        type=Path,
        help="Declipse image: colour | depth over background colour | background depth",
    )
    source.add_argument(
        "--packed-halves",
        choices=("squeezed", "full"),
        help="--packed, --declipse: squeezed (default; as WOWvx defines them): each 2D+Z "
        "half is the picture at half width, each Declipse quadrant at half width and height, "
        "scaled back on reading; full: each half or quadrant is the picture at its own size",
    )
    depth = parser.add_argument_group("depth")
    depth.add_argument(
        "--depth-kind",
        choices=("nearness", "farness", "metric", "disparity"),
        help="how depth is coded (default: the profile's, usually nearness = white near)",
    )
    depth.add_argument(
        "--depth-channel",
        help="EXR/TIFF channel holding depth (default: in an EXR Z, *.Z, Y, R; a TIFF grey)",
    )
    depth.add_argument(
        "--near", type=float, help="metric: distance of the nearest plane (nearness 1)"
    )
    depth.add_argument(
        "--far", type=float, help="metric: distance of the farthest plane (nearness 0)"
    )
    depth.add_argument("--depth-unknown", type=float, help="raw depth value that marks a hole")
    depth.add_argument(
        "--depth-edges",
        choices=("keep", "align"),
        help="align: snap soft depth edges (estimated or encoded depth) to the colour edges "
        "before synthesis; keep (default): use the depth as it is",
    )
    depth.add_argument(
        "--disparity-scale",
        type=_fraction,
        help="disparity: pixels per stored unit, a number or a fraction like 1/256 (default 1)",
    )


def _add_profile_and_views(views: argparse._ArgumentGroup) -> None:
    """The profile, and the view count that overrides it."""
    views.add_argument(
        "--profile", default="default", help="display profile name or .toml file (default default)"
    )
    views.add_argument(
        "--profiles-dir",
        type=Path,
        help=PROFILES_DIR_HELP,
    )
    views.add_argument(
        "--views", type=int, help="number of views N, 1..128 (default: the profile's)"
    )


def _add_depth_range(views: argparse._ArgumentGroup) -> None:
    """D and c, which override the profile's (and a frame's own)."""
    views.add_argument(
        "--disparity", type=float, help="max disparity D in source pixels (default: the profile's)"
    )
    views.add_argument("--convergence", type=float, help="nearness of the screen plane c, 0..1")


def _add_render_options(parser: argparse.ArgumentParser) -> None:
    _add_frame_options(parser)
    views = parser.add_argument_group("views")
    _add_profile_and_views(views)
    views.add_argument(
        "--method",
        choices=("raymarch", "mesh", "mrt", "direct", "sweep"),
        help="view synthesis method (default raymarch; direct: each panel subpixel "
        "synthesized at its own view position, no atlas)",
    )
    views.add_argument(
        "--holes",
        choices=("background", "stretch"),
        help="what views show behind foreground edges: the background continued "
        "(default; the frame's background layer where it has one) or the edge stretched",
    )
    views.add_argument(
        "--prefilter",
        action="store_true",
        default=None,
        help="raymarch, direct: blur content along x where it moves more than a pixel "
        "between neighbouring views (anti-aliasing between views; off by default)",
    )
    _add_depth_range(views)
    views.add_argument(
        "--grid", type=_size, help="mesh, mrt: grid nodes COLSxROWS (default: one per source pixel)"
    )
    views.add_argument(
        "--views-per-pass",
        type=int,
        help="mrt: views per pass through multiple render targets, 1..8 (default 4)",
    )
    views.add_argument(
        "--view-size",
        type=_size,
        help="mrt: render-target size WIDTHxHEIGHT, the seed's input_size (default: the quilt "
        "tile; other sizes are resampled into it)",
    )
    views.add_argument(
        "--mesh-draw",
        choices=("instanced", "passes"),
        help="mesh: the views as instances of one draw (default), or one render pass per view "
        "as the seed ran it (same views, for comparison)",
    )
    views.add_argument(
        "--quilt", type=_quilt, metavar="COLSxROWS", help="atlas columns x rows (default: fitted)"
    )
    views.add_argument(
        "--device", type=int, help="EGL device index (default: $LENTIMUX_DEVICE or the first)"
    )


PROFILES_DIR_HELP = "folder of your own profiles (default $LENTIMUX_PROFILES_DIR, else ./profiles)"


def _options(args: argparse.Namespace):  # noqa: ANN202 - RenderOptions, imported late
    from server.options import OptionsError, RenderOptions, parse_options

    names = RenderOptions.model_fields
    try:
        return parse_options(
            {name: getattr(args, name) for name in names if getattr(args, name, None) is not None}
        )
    except OptionsError as exc:
        raise OptionsError(_as_flags(str(exc))) from None


def _as_flags(message: str) -> str:
    """An options error as the command line says it: ``grid (width): ...`` ->
    ``--grid (width): ...``."""
    from server.options import RenderOptions

    flagged = []
    for problem in message.split("; "):
        field, colon, rest = problem.partition(":")
        base, space, part = field.partition(" ")  # grid (width): a part of a pair
        known = base in RenderOptions.model_fields
        flagged.append(
            f"--{base.replace('_', '-')}{space}{part}{colon}{rest}" if known else problem
        )
    return "; ".join(flagged)


def _checked_views(views: int) -> int:
    """``--views`` of pattern, simulate, sample and profiles import, checked as render
    checks it."""
    from renderer.views import MAX_VIEWS

    if not 1 <= views <= MAX_VIEWS:
        raise InputError(f"--views: {views} is out of range 1..{MAX_VIEWS}")
    return views


def _views_for(views: int | None, profile) -> int:  # noqa: ANN001 - Profile
    """``--views`` checked, or the profile's count without it."""
    return profile.views.count if views is None else _checked_views(views)


def _count(number: int, noun: str) -> str:
    """``1 view``, ``9 views``."""
    return f"{number} {noun}{'' if number == 1 else 's'}"


def _note_unused(options, profile) -> None:  # noqa: ANN001 - RenderOptions, Profile
    for note in options.unused(profile):
        print(f"lentimux: note: {note}", file=sys.stderr)


TWO_DZ_EXTENSIONS = (".png", ".tif", ".tiff")
"""What a 2D+Z image written by ``render --2dz`` may be: 8-bit and lossless."""


def _check_output(path: Path, what: str, why_lossless: str = "the subpixel pattern") -> None:
    from renderer.io import LOSSLESS_EXTENSIONS

    if path.is_dir():
        raise InputError(f"{path}: is a directory; name the file for {what}")
    if not path.suffix:
        raise InputError(
            f"{path}: no file extension; {what} needs one of {', '.join(LOSSLESS_EXTENSIONS)}"
        )
    if path.suffix.lower() not in LOSSLESS_EXTENSIONS:
        raise InputError(
            f"{path}: {what} must be lossless ({', '.join(LOSSLESS_EXTENSIONS)}); "
            f"lossy coding destroys {why_lossless}"
        )
    if not path.parent.exists():
        raise InputError(f"{path}: directory {path.parent} does not exist")
    from renderer.io import check_name_fits

    check_name_fits(path)


def _check_outputs_apart(outputs: dict[str, Path | None], inputs: list[Path | None]) -> None:
    """Refuse outputs that name an input, or the same file twice (one would be lost)."""
    sources = {path.resolve(): path for path in inputs if path is not None}
    seen: dict[Path, str] = {}
    for flag, path in outputs.items():
        if path is None:
            continue
        target = path.resolve()
        if target in sources:
            raise InputError(f"{flag} {path}: would overwrite the input {sources[target]}")
        if target in seen:
            raise InputError(f"{flag} {path}: names the same file as {seen[target]}")
        seen[target] = flag


def _load_frame(args: argparse.Namespace, options, profile):  # noqa: ANN001, ANN202 - RenderOptions, Profile -> LoadedFrame, SynthesisSettings
    """The V+D frame the flags name, and the settings it is rendered with, with the
    notes on both."""
    from renderer.loading import load_frame

    for note in options.input_notes(args.packed is not None or args.declipse is not None):
        print(f"lentimux: note: {note}", file=sys.stderr)
    loaded = load_frame(
        args.color,
        args.depth,
        args.packed,
        options.depth_spec(profile),
        options.depth_channel,
        declipse=args.declipse,
        packed_halves=options.packed_halves,
    )
    settings = options.synthesis(profile, loaded)
    for note in options.frame_notes(loaded):
        print(f"lentimux: note: {note}", file=sys.stderr)
    return loaded, settings


def _print_header_note(args: argparse.Namespace, options, loaded, settings, profile) -> None:  # noqa: ANN001 - RenderOptions, LoadedFrame, SynthesisSettings, Profile
    """What a WOWvx header did to the settings: a note, or a warning where its CRC
    failed and it was ignored."""
    header_note = options.header_note(loaded, settings, profile)
    if header_note is not None:
        level = "note" if loaded.header is not None and loaded.header.crc_ok else "warning"
        print(f"lentimux: {level}: {args.packed or args.declipse}: {header_note}", file=sys.stderr)


def cmd_render(args: argparse.Namespace) -> int:
    from renderer import io
    from renderer.atlas import panel_layout, parse_quilt_name, quilt_path
    from renderer.pipeline import Renderer
    from renderer.profiles import load_profile
    from server.options import check_texture_limit, panel_aspect_note

    if args.output is None and args.atlas is None and args.two_dz is None:
        raise InputError("output: give -o PANEL, --atlas QUILT and/or --2dz FRAME")
    if args.two_dz is not None and args.two_dz.suffix.lower() not in TWO_DZ_EXTENSIONS:
        # Before the lossless check, which would offer .exr: 8 bits only.
        raise InputError(
            f"{args.two_dz}: 2D+Z is an 8-bit image, lossless (its header lives in the "
            f"blue channel's bits): give {' or '.join(TWO_DZ_EXTENSIONS[:2])}"
        )
    for path, what, why in (
        (args.output, "the panel image", "the subpixel pattern"),
        (args.atlas, "the atlas", "the views' detail"),
        (args.two_dz, "2D+Z", "the depth half and the header"),
    ):
        if path is not None:
            _check_output(path, what, why)
    # The atlas is checked once its name is known (the quilt's suffix comes from its layout).
    _check_outputs_apart(
        {"-o": args.output, "--2dz": args.two_dz},
        [args.color, args.depth, args.packed, args.declipse, args.from_quilt],
    )
    if args.from_quilt is not None:
        return _weave_quilt(args)
    options = _options(args)
    profile = load_profile(options.profile, args.profiles_dir)
    _note_unused(options, profile)
    if args.output is not None or args.atlas is not None:  # a quilt is made (not --2dz alone)
        for note in options.layout_notes(profile, panel=args.output is not None):
            print(f"lentimux: note: {note}", file=sys.stderr)
    loaded, settings = _load_frame(args, options, profile)
    frame = loaded.frame
    # Made first: a frame --2dz refuses is refused before any note on the panel.
    two_dz = _two_dz(frame, profile, options, settings) if args.two_dz is not None else None
    if two_dz is not None and args.output is None and args.atlas is None:
        print(f"2D+Z: {io.write_image(args.two_dz, two_dz)}")  # only it: nothing to render
        return EXIT_OK
    layout = options.layout(profile, settings, frame) or panel_layout(
        profile, settings.views, frame.width / frame.height
    )
    atlas_path = quilt_path(args.atlas, layout) if args.atlas is not None else None
    given = parse_quilt_name(args.atlas) if args.atlas is not None else None
    if atlas_path is not None and given is not None and atlas_path.name != args.atlas.name:
        # A _qs name for another layout (or this one's aspect spelt otherwise): the
        # quilt is written under the name of the layout it has.
        print(
            f"lentimux: note: --atlas {args.atlas}: the quilt is {layout.columns}x{layout.rows} "
            f"of {layout.tile_width}x{layout.tile_height} ({layout.suffix}), so it is written "
            f"as {atlas_path.name}",
            file=sys.stderr,
        )
    if atlas_path is not None:  # the name the quilt really gets, checked before the render
        io.check_name_fits(atlas_path)
        _check_outputs_apart(
            {"-o": args.output, "--2dz": args.two_dz, "--atlas": atlas_path},
            [args.color, args.depth, args.packed, args.declipse],
        )
    with Renderer(args.device) as renderer:
        picture = args.color or args.packed or args.declipse
        check_texture_limit(frame, renderer.info["max_texture_size"], str(picture))
        result = renderer.render(
            frame,
            profile,
            settings,
            panel=args.output is not None,
            atlas=args.atlas is not None,
            layout=layout,
        )
        gl = renderer.gl_renderer
    # (what, where, image, its encoding: the render's, so that each file is written in
    # its format's own, PNG sRGB, EXR linear; None for 2D+Z, coded as a display takes it)
    outputs: list[tuple[str, Path, Any, bool | None]] = []
    if args.two_dz is not None:
        outputs.append(("2D+Z", args.two_dz, two_dz, None))
    if result.panel is not None:
        outputs.append(("panel", args.output, result.panel, result.srgb))
    if result.atlas is not None and atlas_path is not None:
        outputs.append(("atlas", atlas_path, result.atlas, result.srgb))
    if args.output is not None and (aspect_note := panel_aspect_note(frame, profile)):
        print(f"lentimux: note: {aspect_note}", file=sys.stderr)  # of the panel rendered
    # All or none, once the render has succeeded: a failed run writes nothing.
    written = io.write_images([(path, image, None, srgb) for _, path, image, srgb in outputs])
    _print_header_note(args, options, loaded, settings, profile)
    for (what, _, _, _), path in zip(outputs, written, strict=True):
        print(f"{what}: {path}")
    total = sum(result.timings_ms.values())
    from renderer.views import PANEL_ONLY_METHODS

    quilt = (
        "no quilt: every subpixel at its own view"
        if settings.method in PANEL_ONLY_METHODS
        else f"quilt {result.layout.columns}x{result.layout.rows} "
        f"of {result.layout.tile_width}x{result.layout.tile_height}"
    )
    print(
        f"{_count(settings.views, 'view')} ({settings.method}), {quilt}, profile {profile.name}, "
        f"{total:.0f} ms on {gl}"
    )
    return EXIT_OK


def cmd_budget(args: argparse.Namespace) -> int:
    from renderer.budget import describe_budget, frame_budget
    from renderer.profiles import load_profile

    options = _options(args)
    profile = load_profile(options.profile, args.profiles_dir)
    _note_unused(options, profile)
    lens_note = options.lens_note(profile)  # the views an eye sees are those it shows
    if lens_note is not None:
        print(f"lentimux: note: {lens_note}", file=sys.stderr)
    loaded, settings = _load_frame(args, options, profile)
    frame = loaded.frame
    budget = frame_budget(frame, settings, profile)
    picture = args.color or args.packed or args.declipse
    _print_header_note(args, options, loaded, settings, profile)  # whose D and c these are
    if args.json:
        print(json.dumps({"frame": str(picture), "profile": profile.name, **budget.as_dict()}))
        return EXIT_OK
    print(
        f"{picture}: {frame.width}x{frame.height}, profile {profile.name} "
        f"({profile.panel.width}x{profile.panel.height})"
    )
    for line in describe_budget(budget):
        print(line)
    return EXIT_OK


def _two_dz(frame, profile, options, settings):  # noqa: ANN001, ANN202 - Frame, Profile, RenderOptions, SynthesisSettings -> image
    """The frame as a WOWvx 2D+Z image at the panel's resolution, with a valid header.

    The header carries what a reader of this profile needs to render the frame as
    this render did: the depth gain (64 = the profile's D) and the screen-plane code,
    each with its select bit, where they differ from the profile's. D counts source
    pixels, and the 2D+Z frame is the panel's width: a frame of another width has its
    D scaled by the ratio (a 640-wide frame's 24 px are 72 of a 1920-wide 2D+Z frame).
    """
    import numpy as np

    from renderer.color import is_srgb, linear_to_srgb
    from renderer.depth import ASPECT_TOLERANCE, resample_nearness
    from renderer.holes import fill_holes
    from renderer.metrics import to_float
    from renderer.wowvx import DEFAULT_HEADER, HEADER_PIXELS, MAX_FACTOR, pack_2dz

    # The panel and the frame before the header: no note on a gain for a frame refused.
    width, height = profile.panel.width, profile.panel.height
    if width % 2:
        raise InputError(
            f"--2dz: panel {width}x{height} of profile {profile.name!r} has an odd width; a "
            "2D+Z image is made at the panel's size, of two halves of equal width"
        )
    if width < 2 * HEADER_PIXELS:  # the header would run on into the depth half
        raise InputError(
            f"--2dz: panel {width}x{height} of profile {profile.name!r} is too narrow for a "
            f"2D+Z image: its header needs a colour half of {HEADER_PIXELS} pixels, a panel "
            f"{2 * HEADER_PIXELS} wide"
        )
    frame_aspect, panel_aspect = frame.width / frame.height, width / height
    if abs(frame_aspect - panel_aspect) / panel_aspect > ASPECT_TOLERANCE:
        raise InputError(
            f"--2dz: the frame is {frame.width}x{frame.height} (aspect {frame_aspect:.4g}) and "
            f"panel {width}x{height} of profile {profile.name!r} has aspect {panel_aspect:.4g}; "
            "a 2D+Z image is made at the panel's size, from a frame of its aspect"
        )
    header = DEFAULT_HEADER
    base = profile.depth.max_disparity
    written = settings.max_disparity * profile.panel.width / frame.width  # in the 2D+Z's pixels
    factor = round(64 * written / base) if base > 0 else (0 if written == 0 else MAX_FACTOR + 1)
    if base <= 0 < written and options.disparity is None:
        # No gain of a D of 0 is any other D: the display is left its own depth setting.
        print(
            f"lentimux: note: --2dz: profile {profile.name!r} has a max_disparity of 0, of "
            f"which a WOWvx header's depth gain is a multiple: this render's D ({written:g} px) "
            "cannot be written, and the header leaves the depth to the display",
            file=sys.stderr,
        )
        factor = 64
    elif factor > MAX_FACTOR and options.disparity is None:
        print(
            f"lentimux: note: --2dz: this render's D, {written:g} px of the {profile.panel.width}-"
            f"wide 2D+Z frame, is more than a WOWvx header holds ({MAX_FACTOR / 64:.2f} times the "
            f"profile's {base:g} px): the frame is written with that gain, and shows less depth",
            file=sys.stderr,
        )
        factor = MAX_FACTOR
    if factor > MAX_FACTOR:
        if base <= 0:
            raise InputError(
                f"--2dz: the header's depth gain is a multiple of the profile's max_disparity, "
                f"which is 0 in profile {profile.name!r}: --disparity {options.disparity:g} "
                "cannot be written"
            )
        across = (
            f", {written:g} px of the {profile.panel.width}-wide 2D+Z frame,"
            if written != settings.max_disparity
            else ""
        )
        raise InputError(
            f"--2dz: --disparity {options.disparity:g}{across} is {written / base:.2f} times the "
            f"profile's {base:g} px; a WOWvx header holds 0 to {MAX_FACTOR / 64:.2f} times"
        )
    if factor != 64:
        header = replace(header, factor=factor, factor_select=True)
    offset = round(255 * settings.convergence)
    if options.convergence is not None or offset != round(255 * profile.depth.convergence):
        header = replace(header, offset_cc=offset, offset_select=True)

    color = to_float(frame.color)
    encoding = options.color_encoding if options is not None else "auto"
    if not is_srgb(encoding or "auto", frame.color.dtype):  # a display takes sRGB codes
        color = linear_to_srgb(color).astype(np.float32)
    nearness = fill_holes(frame.nearness)
    if (frame.height, frame.width) != (height, width):
        color = np.stack(
            [resample_nearness(color[..., c], height, width, "colour") for c in range(3)], -1
        )
        nearness = resample_nearness(nearness, height, width, "depth")
    return pack_2dz(color, nearness, header)


def _weave_quilt(args: argparse.Namespace) -> int:
    """``render --from-quilt``: weave an existing quilt for a profile, no V+D needed."""
    from renderer import io
    from renderer.lookingglass import quilt_leftover, read_quilt
    from renderer.pipeline import Renderer
    from renderer.profiles import load_profile

    if args.output is None or args.atlas is not None or args.two_dz is not None:
        raise InputError("--from-quilt: give -o PANEL only (the quilt is the atlas)")
    given = [
        flag
        for flag, value in (
            ("--color", args.color),
            ("--depth", args.depth),
            ("--packed", args.packed),
            ("--declipse", args.declipse),
        )
        if value is not None
    ]
    if given:
        raise InputError(f"--from-quilt: the quilt is the input; drop {' and '.join(given)}")
    columns, rows = args.quilt if args.quilt else (None, None)
    atlas, layout = read_quilt(args.from_quilt, columns, rows, args.views)
    right, top = quilt_leftover(*io.image_size(args.from_quilt), layout)
    if right or top:
        print(
            f"lentimux: note: {args.from_quilt}: {layout.columns}x{layout.rows} tiles of "
            f"{layout.tile_width}x{layout.tile_height} leave {_count(right, 'column')} at the "
            f"right and {_count(top, 'row')} at the top unused (as Looking Glass reads such a "
            "quilt)",
            file=sys.stderr,
        )
    profile = load_profile(args.profile, args.profiles_dir)
    # The quilt's views are made: what would make them changes nothing here.
    weave_options = {"profile", "views", "quilt", "color_encoding"}
    for name in sorted(_options(args).model_fields_set - weave_options):
        flag = "--" + name.replace("_", "-")
        print(f"lentimux: note: {flag} has no effect with --from-quilt", file=sys.stderr)
    tiles = layout.columns * layout.rows
    if layout.views < tiles:
        why = "left out" if args.views is not None else "empty"
        rest = (
            f"tile {layout.views} is"
            if layout.views == tiles - 1
            else f"tiles {layout.views}..{tiles - 1} are"
        )
        print(
            f"lentimux: note: {layout.views} of the quilt's {tiles} tiles are woven ({rest} {why})",
            file=sys.stderr,
        )
    if profile.views.count != layout.views:
        print(
            f"lentimux: note: profile {profile.name} is for {profile.views.count} views; "
            f"the quilt's {layout.views} are woven",
            file=sys.stderr,
        )
    profile = profile.with_views(layout.views)
    from server.options import stretched_note

    stretched = stretched_note(
        layout.aspect, f"the quilt's views' aspect, {layout.suffix}", profile
    )
    if stretched is not None:
        print(f"lentimux: note: {stretched}", file=sys.stderr)
    from renderer.color import is_srgb
    from renderer.frame import bit_depth_of

    bits = bit_depth_of(atlas)  # a float (EXR) quilt is woven in float, not squeezed to 8 bits
    srgb = is_srgb(args.color_encoding or "auto", atlas.dtype)
    with Renderer(args.device) as renderer:
        renderer.load_atlas(atlas, layout)
        renderer.weave(profile, layout, bits, srgb=srgb)
        panel = renderer.read("panel")
    print(f"panel: {io.write_image(args.output, panel, srgb=srgb)}")
    print(
        f"{_count(layout.views, 'view')} from quilt {layout.columns}x{layout.rows}, "
        f"profile {profile.name}"
    )
    return EXIT_OK


def cmd_pattern(args: argparse.Namespace) -> int:
    from renderer import io
    from renderer.atlas import compose, panel_layout
    from renderer.patterns import pattern_views
    from renderer.pipeline import Renderer
    from renderer.profiles import load_profile

    _check_output(args.output, "the pattern")
    if args.view is not None and args.kind != "single":
        print(f"lentimux: note: --view has no effect with pattern {args.kind}", file=sys.stderr)
    from server.options import lens_shows_note, unshown_view_note

    profile = load_profile(args.profile, args.profiles_dir)
    views = _views_for(args.views, profile)
    layout = panel_layout(profile, views, profile.panel.width / profile.panel.height)
    tiles = pattern_views(args.kind, views, layout.tile_width, layout.tile_height, args.view)
    notes = [lens_shows_note(profile, views, "drawn")]
    if args.kind == "single" and args.view is not None:
        notes.append(unshown_view_note(profile, views, args.view))
    for note in notes:
        if note is not None:
            print(f"lentimux: note: {note}", file=sys.stderr)
    profile = profile.with_views(views)
    with Renderer(args.device) as renderer:
        renderer.load_atlas(compose(tiles, layout), layout)
        renderer.weave(profile, layout, 8)
        panel = renderer.read("panel")
    print(f"{args.kind} pattern for {profile.name}: {io.write_image(args.output, panel)}")
    return EXIT_OK


def cmd_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from renderer import io
    from renderer.frame import bit_depth_of
    from renderer.profiles import load_profile
    from renderer.simulate import DEFAULT_EYE_WIDTH, MIN_WIDTH, simulate_view
    from renderer.weave import LensGeometry

    _check_output(args.output, "the simulated view")
    _check_outputs_apart({"-o": args.output}, [args.panel])
    from renderer.weave import shown_views

    profile = load_profile(args.profile, args.profiles_dir)
    profile = profile.with_views(_views_for(args.views, profile))
    geometry = LensGeometry.from_profile(profile)
    if not 0.0 <= args.view <= geometry.views:
        raise InputError(f"--view: {args.view:g} is outside 0..{geometry.views}")
    # The nearest kernel takes the subpixels whose nearest view it is: views a linear
    # blend only weighs are not among them.
    shown = shown_views(dataclasses.replace(geometry, blend="nearest"))
    seen_view = min(int(args.view), geometry.views - 1)
    if args.kernel == "nearest" and not shown[seen_view]:
        shown_list = [int(view) for view in np.flatnonzero(shown)]
        closest = min(shown_list, key=lambda view: abs(view - seen_view))
        listed = ", ".join(str(view) for view in shown_list[:24])
        raise InputError(
            f"--view {args.view:g}: profile {profile.name}'s lens never shows view {seen_view} "
            f"of {geometry.views}; it shows views {listed}{', ...' if len(shown_list) > 24 else ''}"
            f" (--view {closest + 0.5:g}, the centre of the closest), or give --views as the "
            "panel was rendered"
        )
    from renderer.color import is_srgb

    if args.width is not None and args.kernel != "gaussian":
        print("lentimux: note: --width has no effect with --kernel nearest", file=sys.stderr)
    width = args.width if args.width is not None else DEFAULT_EYE_WIDTH
    if args.kernel == "gaussian" and not MIN_WIDTH <= width < math.inf:  # before any read
        raise InputError(
            f"--width: {width:g} views; give a finite width of {MIN_WIDTH} views or more (an "
            "eye narrower than that sees what --kernel nearest shows)"
        )
    panel = io.read_color(args.panel)
    srgb = is_srgb(args.color_encoding, panel.dtype)
    try:
        seen = simulate_view(panel, geometry, args.view, args.kernel, width, srgb=srgb)
    except InputError as exc:
        raise InputError(f"{args.panel}: {exc}") from None
    # The panel's own depth, as render keeps its input's: 8-bit in, 8-bit out; EXR in or
    # out, float (a simulated view is an average, finer than the panel's codes).
    bits = 32 if args.output.suffix.lower() == ".exr" else bit_depth_of(panel)
    if bits == 32 and args.output.suffix.lower() != ".exr":
        bits = 16
    seen_path = io.write_image(args.output, seen.astype("float32"), bits, srgb=srgb)
    print(f"view {args.view:g} of {args.panel}: {seen_path}")
    return EXIT_OK


def cmd_sample(args: argparse.Namespace) -> int:
    from renderer import io
    from renderer.profiles import load_profile
    from renderer.scenes import camera_positions, make_scene

    profile = load_profile(args.profile, args.profiles_dir)
    width, height = args.size
    disparity = args.disparity if args.disparity is not None else profile.depth.max_disparity
    convergence = args.convergence if args.convergence is not None else profile.depth.convergence
    if args.frames < 1:
        raise InputError(f"frames: {args.frames} must be at least 1")
    if args.directory.exists() and not args.directory.is_dir():
        raise InputError(f"{args.directory}: is a file; sample writes into a directory")
    # A folder that could never be made is told now, before a 1080p scene is computed.
    ancestor = args.directory.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise InputError(f"{args.directory}: cannot make the folder: {ancestor} is a file")
    # What a sample writes; with --force, an earlier sample's files go first, so
    # that none of a longer or larger one is left beside the new one.
    written = re.compile(r"(color|depth)_\d{4,}\.png|view_0001_\d{2,}\.png|sample\.json")
    there = (
        sorted(p for p in args.directory.iterdir() if written.fullmatch(p.name))
        if args.directory.is_dir()
        else []
    )
    if there and not args.force:
        raise InputError(
            f"{args.directory}: already holds {there[0].name}"
            + (f" and {len(there) - 1} more sample files" if len(there) > 1 else "")
            + "; give another directory, or --force to replace them"
        )

    def make_room() -> None:
        """Called once everything is computed: a refused option removes nothing."""
        for old in there:
            old.unlink()
        try:
            args.directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{args.directory}: cannot make the folder: {exc.strerror}") from None

    if args.frames > 1:
        from server.batch import Progress, synthetic_frame_arrays

        for flag, value in (
            ("--views", args.views),
            ("--disparity", args.disparity),
            ("--convergence", args.convergence),
        ):
            if value is not None:  # a sequence has no exact views, and its own camera
                print(f"lentimux: note: {flag} has no effect with --frames", file=sys.stderr)
        sequence = synthetic_frame_arrays(args.frames, width, height, args.scene)
        first = next(sequence)  # a size the scene refuses is refused before anything goes
        make_room()
        progress = Progress(args.frames, quiet=False, label="sample")
        for number, (color, nearness) in enumerate(itertools.chain([first], sequence), 1):
            io.write_image(args.directory / f"color_{number:04d}.png", color, 8)
            io.write_image(args.directory / f"depth_{number:04d}.png", nearness, 16)
            progress.advance()
        progress.close()
        where = args.directory
        print(f"{args.frames} frames: {where}/color_%04d.png and {where}/depth_%04d.png")
        color_pattern, depth_pattern = (
            shlex.quote(f"{where}/{n}_%04d.png") for n in ("color", "depth")
        )
        print(
            f"try: mkdir -p out && lentimux batch --color {color_pattern} "
            f"--depth {depth_pattern} -o out/panel_%04d.png"
        )
        return EXIT_OK
    views = _views_for(args.views, profile)  # 1..128, as every command takes it
    scene = make_scene(args.scene, width, height)
    color, nearness = scene.frame()
    positions = camera_positions(views)  # a view count it refuses is refused before any file
    views_seen = [scene.view(float(s), disparity, convergence)[0] for s in positions]
    make_room()
    color_path = io.write_image(args.directory / "color_0001.png", color, 8)
    depth_path = io.write_image(args.directory / "depth_0001.png", nearness, 16)
    digits = max(2, len(str(views - 1)))
    exact = [
        # Two digits, or as many as the last view needs: the names sort in view order.
        str(io.write_image(args.directory / f"view_0001_{view:0{digits}d}.png", image, 8).name)
        for view, image in enumerate(views_seen)
    ]
    meta = {
        "scene": args.scene,
        "width": width,
        "height": height,
        "views": views,
        "max_disparity": disparity,
        "convergence": convergence,
        "depth_kind": "nearness",
        "camera_positions": [float(s) for s in positions],
        "exact_views": exact,
    }
    (args.directory / "sample.json").write_text(json.dumps(meta, indent=2) + "\n")
    print(
        f"colour: {color_path}\ndepth:  {depth_path}\nexact views: {len(exact)} x view_0001_NN.png"
    )
    print(
        f"try: lentimux render --color {shlex.quote(str(color_path))} "
        f"--depth {shlex.quote(str(depth_path))} "
        f"-o {shlex.quote(str(args.directory / 'panel.png'))} "
        f"--atlas {shlex.quote(str(args.directory / 'quilt.png'))}"
    )
    return EXIT_OK


def cmd_info(args: argparse.Namespace) -> int:
    from renderer.context import (
        REQUIRE_GPU_ENV,
        create_context,
        device_from_env,
        gl_info,
        gpu_required_from_env,
    )
    from renderer.resources import configs_dir, shaders_dir

    refused = gpu_required_from_env()
    ctx = create_context(args.device, require_gpu=False)  # told, whatever renders
    try:
        info = gl_info(ctx)
    finally:
        ctx.release()
    try:  # told, even where there is none yet; a folder that is no folder, as its problem
        user_profiles: Path | None = default_profiles_dir(creates=True)
    except InputError as exc:
        user_profiles, problem = None, str(exc)
    info.update(
        lentimux=__version__,
        device=device_from_env(args.device),
        shaders=str(shaders_dir()),
        profiles=str(configs_dir()),
        user_profiles=str(user_profiles.resolve()) if user_profiles is not None else problem,
        gpu_required=refused,
    )
    if args.json:
        print(json.dumps(info, indent=2))
        return EXIT_OK
    shown = {**info, "device": "EGL's default" if info["device"] is None else info["device"]}
    if user_profiles is not None and not user_profiles.is_dir():
        shown["user_profiles"] = f"{info['user_profiles']} (none yet)"
    for key, value in shown.items():
        print(f"{key:>24}: {value}")
    if info["software"]:
        print(f"{'note':>24}: software rasteriser (no GPU driver in use)")
        if refused:
            print(f"{'note':>24}: {REQUIRE_GPU_ENV}=1: every command that renders refuses it")
    return EXIT_OK


def cmd_profiles(args: argparse.Namespace) -> int:
    from renderer.errors import ProfileError
    from renderer.profiles import available_profiles, load_profile, profile_to_toml, shadowing_files

    if args.name == "import":
        return _import_visual_json(args)
    if args.file is not None:
        raise InputError(
            f"profiles: unexpected argument {args.file} (did you mean `profiles import FILE`?)"
        )
    import_only = [
        flag
        for flag, given in (
            ("--views", args.views),
            ("--name", args.name_as),
            ("--force", args.force),
        )
        if given
    ]
    if import_only:
        print(
            f"lentimux: note: {' and '.join(import_only)} only "
            f"matter{'s' if len(import_only) == 1 else ''} to `profiles import`",
            file=sys.stderr,
        )
    if args.name:
        shown = profile_to_toml(load_profile(args.name, args.profiles_dir))
        # Its name as a comment: a file's name is its profile's, so that this, saved as
        # profiles/mine.toml, is profile mine (a name line would have to be edited first).
        first, rest = shown.split("\n", 1)
        print(f"# {first}: a profile is named by its file (profiles/NAME.toml)\n{rest}", end="")
        return EXIT_OK
    rows: list[tuple[str, ...]] = []
    for name, path in available_profiles(args.profiles_dir).items():
        try:
            profile = load_profile(path)
        except ProfileError as exc:  # listed, so that one bad file hides nothing else
            rows.append((name, f"(does not load: {exc})"))
            continue
        panel = profile.panel
        rows.append(
            (
                name,
                f"{panel.width}x{panel.height} {panel.subpixel_order}",
                f"{profile.views.count} views",
                f"pitch {profile.lens.pitch:g} slant {profile.lens.tan_slant:.4g}",
                # One line a profile, whatever its description holds.
                " ".join(profile.description.split()),
            )
        )
    # Columns as wide as their widest entry, so that a long name shifts them all alike.
    # The view counts are right-aligned, as numbers are.
    widths = [max((len(row[i]) for row in rows if len(row) > i + 1), default=0) for i in range(4)]
    for row in rows:
        cells = [
            cell.rjust(width) if column == 2 else cell.ljust(width)
            for column, (cell, width) in enumerate(zip(row[:-1], widths, strict=False))
        ]
        print("  ".join([*cells, row[-1]]).rstrip())
    for path in shadowing_files(args.profiles_dir):
        print(
            f"lentimux: note: {path} is not used: {path.stem} is a shipped profile "
            "(rename the file to use it)",
            file=sys.stderr,
        )
    return EXIT_OK


def _import_visual_json(args: argparse.Namespace) -> int:
    from renderer.lookingglass import load_visual_json, profile_from_calibration
    from renderer.profiles import (
        Profile,
        case_twin_problem,
        command_word_problem,
        is_shipped,
        profile_to_toml,
    )

    if args.file is None:
        raise InputError("profiles import: give the visual.json file")
    from renderer.profiles import PROFILE_NAME_RULE, is_profile_name

    if args.views is not None:
        _checked_views(args.views)  # named as the flag, before the file is read
    calibration = load_visual_json(args.file)
    serial = (calibration.serial or args.file.stem).lower()
    name = args.name_as or (serial if serial.startswith("lkg") else f"lkg-{serial}")
    if args.name_as is None and not is_profile_name(name):
        raise InputError(
            f"profiles import: the name made from the serial, {name!r}, is not a profile name "
            f"({PROFILE_NAME_RULE}); give one with --name"
        )
    if not is_profile_name(name):
        raise InputError(f"--name {name!r}: not a profile name ({PROFILE_NAME_RULE})")
    profile: Profile = profile_from_calibration(calibration, name, args.views)
    directory = args.profiles_dir or Path("profiles")
    target = directory / f"{profile.name}.toml"
    if is_shipped(profile.name):
        raise InputError(f"profiles import: {profile.name!r} is a shipped profile; choose --name")
    problem = command_word_problem(profile.name) or case_twin_problem(profile.name, directory)
    if problem is not None:
        raise InputError(f"profiles import: {problem}; choose --name")
    directory.mkdir(parents=True, exist_ok=True)
    from renderer import io

    replaced = target.exists()
    if replaced and not args.force:
        raise InputError(
            f"profiles import: {target} exists; choose another --name, or --force to replace it"
        )
    io.write_text(target, profile_to_toml(profile))
    lens = profile.lens
    print(
        f"profile {profile.name}{' (replaced)' if replaced else ''}: {target} "
        f"({profile.panel.width}x{profile.panel.height}, "
        f"{profile.views.count} views, pitch {lens.pitch:.4f}, slant {lens.tan_slant:.4f}, offset {lens.offset:.4f})"
    )
    return EXIT_OK


def cmd_bench(args: argparse.Namespace) -> int:
    from server.bench import run_bench, run_seed_table

    if args.seed_table:
        report = run_seed_table(
            frames=args.frames, size=args.size, views=args.views, device=args.device
        )
        print(_bench_json(report) if args.json else report["text"])
        return EXIT_OK
    report = run_bench(
        views=args.views,
        frames=args.frames,
        size=args.size,
        methods=args.methods,
        profile_name=args.profile,
        device=args.device,
        profiles_dir=args.profiles_dir,
    )
    print(_bench_json(report) if args.json else report["text"])
    return EXIT_OK


def _bench_json(report: dict[str, Any]) -> str:
    """The figures alone (the printed table is made from them)."""
    return json.dumps({key: value for key, value in report.items() if key != "text"}, indent=2)


BATCH_INPUT_KEYS = ("color", "depth", "packed", "declipse")
"""One kind of input a job: given as flags, they replace all of a job file's."""


def cmd_batch(args: argparse.Namespace) -> int:
    import signal

    from server.batch import BatchJob, JobSettings, run_batch
    from server.options import RenderOptions, parse_options
    from server.sequences import parse_range

    settings = _read_job_file(args.job) if args.job is not None else {}
    # Paths as the job file holds them, as text (argparse gives --profiles-dir a Path).
    flags = {
        key: str(value) if isinstance(value, Path) else value
        for key, value in vars(args).items()
        if value is not None
    }
    if any(key in flags for key in BATCH_INPUT_KEYS):  # other inputs: the job file's go
        dropped = [key for key in BATCH_INPUT_KEYS if key in settings]
        given = [key for key in ("color", "depth") if key in flags]
        if dropped and len(given) == 1:  # told here: the pair's other half was the file's
            other = "depth" if given == ["color"] else "color"
            raise InputError(
                f"{args.job}: --{given[0]} replaces the job file's inputs "
                f"({', '.join(dropped)}); give --{other} too"
            )
        settings = {key: value for key, value in settings.items() if key not in BATCH_INPUT_KEYS}
    merged = {**settings, **flags}  # flags override the job file
    options = parse_options(
        {key: merged[key] for key in RenderOptions.model_fields if key in merged}
    )
    # The job file's own values were checked as it was read: what fails here is a flag's.
    keys = _validated(
        JobSettings,
        {key: merged[key] for key in JobSettings.model_fields if key in merged},
        "",
        named=_batch_flag,
    )
    if keys.profiles_dir is not None and not Path(keys.profiles_dir).is_dir():
        raise InputError(f"profiles_dir: {keys.profiles_dir} is no directory")
    job = BatchJob(
        color=keys.color,
        depth=keys.depth,
        packed=keys.packed,
        declipse=keys.declipse,
        panel=keys.output,
        atlas=keys.atlas,
        frames=parse_range(str(keys.frames)) if keys.frames is not None else None,
        options=options,
        profiles_dir=(
            Path(keys.profiles_dir) if keys.profiles_dir is not None else default_profiles_dir()
        ),
        on_error=keys.on_error,
        device=keys.device,
        readers=keys.readers,
        writers=keys.writers,
        fps=keys.fps,
        depth_steady=keys.depth_steady,
        # A flag only: a job file that always replaced files would take, from every
        # later run, the refusal that keeps other files there.
        force=bool(args.force),
    )
    quiet = keys.quiet
    if "profile" in settings and args.profile is None:  # the job file's: errors name it
        from renderer.profiles import load_profile

        try:
            load_profile(options.profile, job.profiles_dir)
        except InputError as exc:
            from renderer.errors import UnknownProfileError

            hint = ""
            if (
                isinstance(exc, UnknownProfileError)
                and not options.profile.endswith(".toml")  # a path: relative to the job already
                and job.profiles_dir is not None
                and "profiles_dir" not in settings
                and not args.profiles_dir
            ):
                # Not relative to the job file, as its paths are: a profile is a name.
                hint = (
                    f" (named profiles are looked up in {job.profiles_dir.resolve()}; give the "
                    "job a profiles_dir, relative to it, to keep its profiles beside it)"
                )
            raise type(exc)(f"{args.job}: profile: {exc}{hint}") from None
    # SIGTERM stops like Ctrl-C: finish the frames being written, save the manifest.
    signal.signal(signal.SIGTERM, _interrupt)
    summary = run_batch(job, quiet=quiet)
    if not quiet or summary.failed or summary.interrupted:
        # Into a video that was then not written, no frame is done: they went nowhere.
        unkept = summary.whole_video and bool(summary.interrupted or summary.stopped)
        done = f"{len(summary.done)} rendered, not kept" if unkept else f"{len(summary.done)} done"
        print(
            f"batch: {done}, {len(summary.skipped)} skipped, {len(summary.failed)} failed "
            f"in {summary.seconds:.1f} s"
            + (f" ({summary.fps:.2f} frames/s)" if summary.done else ""),
            file=sys.stderr,
        )
    if summary.failed:
        from server.sequences import format_ranges

        print(f"batch: failed frames: {format_ranges(list(summary.failed))}", file=sys.stderr)
    if summary.interrupted:
        if summary.whole_video:
            print(
                "batch: interrupted; no video was written (a rerun renders it from its first "
                "frame: a video cannot be resumed)",
                file=sys.stderr,
            )
        else:
            print("batch: interrupted; rerun the same command to continue", file=sys.stderr)
        return EXIT_INTERRUPTED
    if summary.stopped:
        if summary.whole_video:
            print(
                "batch: stopped; no video was written (--on-error skip writes it with the "
                "failed frames held; a rerun renders it from its first frame)",
                file=sys.stderr,
            )
        print(f"lentimux: error: {summary.stopped}", file=sys.stderr)
        return EXIT_INPUT
    if summary.whole_video and summary.failed and not summary.done:
        # Nothing to write: what was at the video's name is left as it was.
        print("batch: every frame failed; no video was written", file=sys.stderr)
    return EXIT_INPUT if summary.failed else EXIT_OK


def _interrupt(*_: object) -> None:
    """SIGTERM's handler: stop as Ctrl-C stops."""
    raise KeyboardInterrupt


def _read_job_file(path: Path) -> dict[str, object]:
    """A batch job file's settings, checked on their own (so errors name the file), with
    relative paths made relative to the file, the way a shot's job lives beside its frames."""
    from renderer.io import READ_EXTENSIONS
    from renderer.profiles import read_toml
    from server.batch import JOB_PATH_KEYS, JobSettings
    from server.options import PAIR_PARTS, RenderOptions, option_named
    from server.sequences import is_video

    if path.suffix.lower() in READ_EXTENSIONS or is_video(str(path)):
        raise InputError(
            f"{path}: is a frame, not a TOML job file; give frames with --color and --depth, "
            "or --packed"
        )
    settings: dict[str, object] = read_toml(path, "job file")
    unknown = sorted(
        set(settings) - set(RenderOptions.model_fields) - set(JobSettings.model_fields)
    )
    if unknown:
        from renderer.profiles import Profile

        known = [*RenderOptions.model_fields, *JobSettings.model_fields]
        told = [
            # --force stays on the command line: a job file cannot replace foreign files.
            "force (a command-line flag only, --force, never a job key: a job file "
            "cannot vouch for files no batch wrote)"
            if key == "force"
            # A profile's table or field: it belongs in the profile the job names.
            else f'{key} (a profile setting: put it in a profile file, profile = "my.toml")'
            if key in Profile.model_fields and key not in known
            else key + did_you_mean(key, known)
            for key in unknown
        ]
        raise InputError(f"{path}: unknown setting(s) {', '.join(told)}")
    for key in PAIR_PARTS:  # the options that are pairs: "5x9" or [5, 9] in a file
        value = settings.get(key)
        if isinstance(value, str):
            try:
                settings[key] = _quilt(value) if key == "quilt" else _size(value)
            except argparse.ArgumentTypeError as exc:
                raise InputError(f"{path}: {key}: {exc}") from None
        elif isinstance(value, list):
            settings[key] = tuple(value)
    # Strict: in a file, `views = true` or `readers = "two"` is a mistake, not a value.
    render = {key: settings[key] for key in RenderOptions.model_fields if key in settings}
    _validated(RenderOptions, render, f"{path}: ", strict=True, named=option_named)
    job = {key: settings[key] for key in JobSettings.model_fields if key in settings}
    _validated(JobSettings, job, f"{path}: ", strict=True)
    if "frames" in settings:
        from server.sequences import parse_range

        try:
            parse_range(str(settings["frames"]))
        except InputError as exc:
            raise InputError(f"{path}: {exc}") from None
    base = path.parent
    for key in (*JOB_PATH_KEYS, "profile"):
        value = settings.get(key)
        if key == "profile" and not str(value).endswith(".toml"):
            continue  # a profile name, not a file
        if isinstance(value, str) and not Path(value).is_absolute():
            settings[key] = str(base / value)
    return settings


def _validated(
    model: Any,
    values: dict[str, object],
    source: str,
    strict: bool = False,
    named: Callable[[str], str] | None = None,
) -> Any:
    """``model`` validated from ``values``; an InputError naming ``source`` and every bad
    field (``named``: as the caller knows it)."""
    from pydantic import ValidationError

    try:
        return model.model_validate(values, strict=strict)
    except ValidationError as exc:
        raise InputError(source + describe_validation(exc, "settings", named)) from None


def _batch_flag(key: str) -> str:
    """A job key as the flag of ``lentimux batch`` that sets it."""
    return "-o" if key == "output" else f"--{key.replace('_', '-')}"


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn
    from pydantic import ValidationError

    from renderer.errors import validation_message
    from server.app import create_app
    from server.settings import ServerSettings

    overrides = {
        key: value
        for key, value in (
            ("host", args.host),
            ("port", args.port),
            ("profiles_dir", args.profiles_dir),
            ("device", args.device),
        )
        if value is not None
    }
    if args.allow_open_bind:
        overrides["allow_open_bind"] = True
    try:
        settings = ServerSettings(**overrides)
    except ValidationError as exc:
        problems = []
        for item in exc.errors():
            if not item["loc"]:  # a rule across settings: its message names them
                problems.append(validation_message(item))
                continue
            name = str(item["loc"][0])
            where = (
                f"--{name.replace('_', '-')}" if name in overrides else f"LENTIMUX_{name.upper()}"
            )
            problems.append(f"{where}: {validation_message(item)}")
        raise InputError("; ".join(problems)) from None
    if not settings.bind_is_loopback() and settings.token is None and not settings.allow_open_bind:
        raise InputError(
            f"refusing to serve on {settings.host} without a token: set LENTIMUX_TOKEN, "
            "or pass --allow-open-bind to accept anyone on the network"
        )
    _check_can_listen(settings.host, settings.port)
    app = create_app(settings)
    # The GL context first: a device that is not there is one line (exit 3), not the
    # traceback of a failed startup. The app's startup then finds the worker running.
    app.state.worker.start()
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.port,
        log_level="info",
        timeout_graceful_shutdown=settings.shutdown_grace_s,
    )
    return EXIT_OK


def _check_can_listen(host: str, port: int) -> None:
    """Bind once before the GL context starts, so a port in use is one clear line (exit 2)."""
    import socket

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise InputError(f"--host {host}: cannot resolve it ({exc.strerror})") from None
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds
        try:
            probe.bind(address)
        except OSError as exc:
            raise InputError(
                f"--port {port}: cannot listen on {host}:{port}: {exc.strerror}"
            ) from None


class _Parser(argparse.ArgumentParser):
    """Refuses arguments it does not know itself, with the flag closest to a misspelt
    one, or the commands a flag of another command belongs to. (argparse leaves them
    to the top-level parser, whose usage says nothing of the command's flags.) Its
    error is two lines, a short usage that says where the long one is, and the error:
    a command's whole usage, 18 lines for render, hid the line that mattered."""

    siblings: dict[str, argparse.ArgumentParser] = {}  # noqa: RUF012 - set per parser

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        # No abbreviations: `budget --view 3` was taken for --views (simulate's --view).
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        self._given = list(sys.argv[1:] if args is None else args)
        parsed, unknown = super().parse_known_args(args, namespace)
        if unknown:
            flags = [flag for action in self._actions for flag in action.option_strings]
            message = f"unrecognized arguments: {' '.join(unknown)}"
            for word in unknown:
                flag = word.split("=")[0]
                hint = self._hint(flag, flags) if word.startswith("-") else ""
                if hint:
                    message += hint
                    break
            self.error(message)
        return parsed, unknown

    def _hint(self, flag: str, flags: list[str]) -> str:
        """The flag meant: one of this command's nearest a misspelt one, or the commands
        whose flag it is (`` (--method is a flag of render, batch and eval, not of
        budget)``), for it as given or as the nearest of theirs."""
        import difflib

        def likeness(name: str | None) -> float:
            return 0.0 if name is None else difflib.SequenceMatcher(None, flag, name).ratio()

        theirs: dict[str, list[str]] = {}
        for name, parser in self.siblings.items():
            if parser is not self:
                for action in parser._actions:
                    for option in action.option_strings:
                        theirs.setdefault(option, []).append(name)
        if flag not in flags and flag in theirs:
            return f" ({flag} is {self._whose(theirs[flag])})"
        own = nearest_name(flag, flags)
        # Another command's flag only where it is close, and nearer than this one's nearest.
        others = difflib.get_close_matches(flag, [f for f in theirs if f not in flags], 1, 0.75)
        if others and likeness(others[0]) > likeness(own):
            return f" (did you mean {others[0]}? it is {self._whose(theirs[others[0]])})"
        return f" (did you mean {own}?)" if own else ""

    def _whose(self, owners: list[str]) -> str:
        named = owners[0] if len(owners) == 1 else f"{', '.join(owners[:-1])} and {owners[-1]}"
        return f"a flag of {named}, not of {self.prog.split()[-1]}"

    def error(self, message: str) -> NoReturn:
        # The top level's own words for a missing or misspelt command name no command
        # to use: list them, and suggest the nearest.
        commands = next(
            (list(action.choices or ()) for action in self._actions if action.dest == "command"),
            [],
        )
        flags = [flag for action in self._actions for flag in action.option_strings]
        strays = [word for word in getattr(self, "_given", []) if word.startswith("-")]
        if commands and message.endswith("required: COMMAND") and strays:
            # `lentimux --versoin`: the flag, not a command, is what went wrong.
            stray = next((word for word in strays if word.split("=")[0] not in flags), strays[0])
            message = f"unrecognized arguments: {stray}{did_you_mean(stray.split('=')[0], flags)}"
        elif commands and message.endswith("required: COMMAND"):
            message += f" (one of {', '.join(commands)}; lentimux COMMAND --help for each)"
        elif commands and (typed := re.search(r"invalid choice: (['\"])(.*?)\1 \(", message)):
            word = typed.group(2)
            hint = did_you_mean(word, commands) or f" (one of {', '.join(commands)})"
            message = f"unknown command {word!r}{hint}"
        positionals = [
            f"[{action.metavar or action.dest}]"
            if action.nargs in ("?", "*")
            else str(action.metavar or action.dest)
            for action in self._actions
            if not action.option_strings and action.dest != "command"
        ]
        what = "COMMAND" if commands else " ".join(["[options]", *map(str, positionals)])
        self.exit(
            2,
            f"usage: {self.prog} {what} (`{self.prog} --help` says more)\n"
            f"{self.prog}: error: {message}\n",
        )


def build_parser() -> argparse.ArgumentParser:
    from server.settings import ServerSettings  # pydantic only, for serve's list of settings

    parser = _Parser(
        prog="lentimux",
        description="Lenticular multiplexing: V+D frames to N views, a quilt atlas and a woven panel image.",
    )
    parser.add_argument("--version", action="version", version=f"lentimux {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    render = commands.add_parser(
        "render",
        help="render one V+D frame to a panel image and/or atlas",
        description="Render one V+D frame into a woven panel image and/or a quilt atlas.",
    )
    _add_render_options(render)
    render.add_argument("-o", "--output", type=Path, help="woven panel image (PNG/TIFF/EXR)")
    render.add_argument(
        "--atlas", type=Path, help="quilt atlas; the _qsCxRaA suffix is added to the name"
    )
    render.add_argument(
        "--2dz",
        dest="two_dz",
        type=Path,
        metavar="FRAME",
        help="also write the frame as WOWvx 2D+Z (image | depth at panel size, with header)",
    )
    render.add_argument(
        "--from-quilt",
        type=Path,
        help="weave this quilt image (layout from its _qs name or --quilt) instead of a V+D frame",
    )
    render.set_defaults(run=cmd_render)

    sample = commands.add_parser(
        "sample",
        help="write a generated V+D frame and its exact views",
        description="Write a generated V+D frame (color_0001.png, depth_0001.png) "
        "and the exact view for every camera position.",
    )
    sample.add_argument("directory", type=Path, help="where the files go (created if missing)")
    sample.add_argument(
        "--scene",
        default="layers",  # renderer.scenes.DEFAULT_SCENE; literal, as --help imports no numpy
        choices=("layers", "smooth", "text"),
        help="ground-truth scene (default layers)",
    )
    sample.add_argument(
        "--size", type=_frame_size, default=(1920, 1080), help="WIDTHxHEIGHT (default 1920x1080)"
    )
    sample.add_argument(
        "--profile", default="default", help="profile giving views, disparity, convergence"
    )
    sample.add_argument("--profiles-dir", type=Path, help=PROFILES_DIR_HELP)
    sample.add_argument("--views", type=int, help="exact views to write (default: the profile's)")
    sample.add_argument(
        "--disparity", type=float, help="D of the exact views, px (default: the profile's)"
    )
    sample.add_argument(
        "--convergence", type=float, help="c of the exact views (default: the profile's)"
    )
    sample.add_argument(
        "--force",
        action="store_true",
        help="replace a sample already in the directory (its files are removed first)",
    )
    sample.add_argument(
        "--frames",
        type=int,
        default=1,
        help="write a sequence of N frames with motion (color_%%04d.png, depth_%%04d.png)",
    )
    sample.set_defaults(run=cmd_sample)

    pattern = commands.add_parser(
        "pattern",
        help="write a woven calibration pattern for a profile",
        description="Woven test patterns for dialling in a panel: views (a colour and number per "
        "view), single (one view white), sweep (a line moving across the views), ramp (grey ramp).",
    )
    pattern.add_argument("kind", choices=("views", "single", "sweep", "ramp"))
    pattern.add_argument("--view", type=int, help="single: the view shown white")
    pattern.add_argument(
        "--views",
        type=int,
        help="number of views N the pattern is woven for (default: the profile's)",
    )
    pattern.add_argument(
        "--profile", default="default", help="profile name or .toml file (default default)"
    )
    pattern.add_argument("--profiles-dir", type=Path, help=PROFILES_DIR_HELP)
    pattern.add_argument("--device", type=int, help="EGL device index")
    pattern.add_argument(
        "-o", "--output", type=Path, required=True, help="the woven pattern (PNG, TIFF or EXR)"
    )
    pattern.set_defaults(run=cmd_pattern)

    budget = commands.add_parser(
        "budget",
        help="how far a frame's content moves between views, against the panel's depth of field",
        description="The depth budget of a V+D frame on a profile's panel: how far its content "
        "moves between neighbouring views, how much of it moves more than the panel's depth "
        "of field allows (one lens, or one of the frame's pixels where those are wider on the "
        "panel; beyond it detail shows coarser, or flickers between views), and the "
        "--disparity and --convergence that keep it within.",
    )
    _add_frame_options(budget)
    budget_views = budget.add_argument_group("views")
    _add_profile_and_views(budget_views)
    _add_depth_range(budget_views)
    budget.add_argument("--json", action="store_true", help="print the figures as JSON")
    budget.set_defaults(run=cmd_budget)

    simulate = commands.add_parser(
        "simulate",
        help="what one eye at a view position sees on a woven panel image",
        description="Reconstruct the picture an eye at fractional view position V (0..N) sees on a panel.",
    )
    simulate.add_argument("panel", type=Path, help="a woven panel image for the profile")
    simulate.add_argument(
        "--view", type=float, required=True, help="view position, 0..N (v + 0.5 = centre of view v)"
    )
    simulate.add_argument(
        "--kernel",
        choices=("nearest", "gaussian"),
        default="nearest",
        help="nearest (default): the subpixels of the view at the position; gaussian: every "
        "subpixel weighted by its distance in views (crosstalk)",
    )
    simulate.add_argument(
        "--width", type=float, help="gaussian: crosstalk width in views (default 0.5)"
    )
    simulate.add_argument(
        "--views",
        type=int,
        help="number of views N the panel was woven for, as render's --views (default: the "
        "profile's)",
    )
    simulate.add_argument(
        "--color-encoding",
        choices=("auto", "srgb", "linear"),
        default="auto",
        help="how the panel's values are coded (auto: float images linear, others sRGB); "
        "subpixels are mixed as light",
    )
    simulate.add_argument(
        "--profile",
        default="default",
        help="the profile the panel was woven for: name or .toml file (default default)",
    )
    simulate.add_argument("--profiles-dir", type=Path, help=PROFILES_DIR_HELP)
    simulate.add_argument(
        "-o",
        "--output",
        type=Path,
        required=True,
        help="the picture the eye sees (PNG, TIFF or EXR)",
    )
    simulate.set_defaults(run=cmd_simulate)

    info = commands.add_parser(
        "info",
        help="print the GL vendor, renderer, version and limits",
        description="Print the GL vendor, renderer, version and the limits lentimux uses.",
    )
    info.add_argument("--device", type=int, help="EGL device index")
    info.add_argument("--json", action="store_true", help="print them as JSON")
    info.set_defaults(run=cmd_info)

    profiles = commands.add_parser(
        "profiles",
        help="list display profiles, or show one as TOML",
        description="List the display profiles (shipped and your own), show one as TOML, or "
        "import a Looking Glass visual.json as a profile (`profiles import FILE`).",
    )
    profiles.add_argument(
        "name", nargs="?", help="profile to show, or `import` to import a Looking Glass visual.json"
    )
    profiles.add_argument(
        "file", nargs="?", type=Path, help="import: the visual.json calibration file"
    )
    profiles.add_argument(
        "--name",
        dest="name_as",
        metavar="NAME",
        help="import: name of the new profile (default lkg-<serial>)",
    )
    profiles.add_argument(
        "--views",
        type=int,
        help="import: number of views (default: the device's quilt, from its serial: 45 for most)",
    )
    profiles.add_argument(
        "--force", action="store_true", help="import: replace a profile of that name"
    )
    profiles.add_argument(
        "--profiles-dir",
        type=Path,
        help=PROFILES_DIR_HELP,
    )
    profiles.set_defaults(run=cmd_profiles)

    batch = commands.add_parser(
        "batch",
        help="render a V+D sequence (patterns or directories), resumable",
        description="Render every frame of a V+D sequence. Patterns: color_%04d.png or depth_####.exr, "
        "or a directory. A TOML job file can hold the same settings (keys as the long flags, with "
        "underscores; relative paths are relative to the file); flags override it. Rerunning skips "
        "frames already done with the same settings.",
    )
    batch.add_argument("job", nargs="?", type=Path, help="TOML job file")
    for flag in ("--color", "--depth", "--packed", "--declipse"):
        batch.add_argument(flag, help=f"{flag[2:]} frames: pattern or directory")
    batch.add_argument(
        "-o", "--output", help="woven panel frames: pattern, e.g. out/panel_%%04d.png"
    )
    batch.add_argument("--atlas", help="quilt frames: pattern, e.g. out/quilt_%%04d.png")
    batch.add_argument("--frames", help="frame range: 1-240, 1-240:2, 7, or lists 1-10,20-30")
    batch.add_argument(
        "--on-error", choices=("stop", "skip"), help="on a bad frame: stop (default) or skip it"
    )
    batch.add_argument("--quiet", action="store_true", default=None, help="no progress output")
    batch.add_argument(
        "--fps",
        help="frame rate of a video output, a number or a fraction such as 30000/1001 "
        "(default: the input video's, else 24)",
    )
    batch.add_argument(
        "--force",
        action="store_true",
        default=None,
        help="replace existing output files that no batch into their folder wrote (or that "
        "changed since); without it such files refuse the job",
    )
    batch.add_argument("--readers", type=int, help="decoding threads (default 2)")
    batch.add_argument("--writers", type=int, help="encoding threads (default 2)")
    batch.add_argument(
        "--depth-steady",
        type=int,
        metavar="N",
        help="steady each frame's depth by the N frames on either side of it, where the "
        "picture holds still (flickering estimated depth; a scene cut ends it; 0 to 12, "
        "default 0: off)",
    )
    for option in (
        "--profile",
        "--profiles-dir",
        "--views",
        "--method",
        "--holes",
        "--depth-kind",
        "--depth-channel",
        "--near",
        "--far",
        "--depth-unknown",
        "--depth-edges",
        "--color-encoding",
        "--packed-halves",
        "--disparity-scale",
        "--disparity",
        "--convergence",
        "--grid",
        "--views-per-pass",
        "--view-size",
        "--mesh-draw",
        "--quilt",
        "--device",
    ):
        # Same meaning as in `render`, but no default: unset flags leave the job file's value.
        template = next(a for a in render._actions if option in a.option_strings)
        batch.add_argument(
            option,
            type=template.type or str,
            choices=template.choices,
            metavar=template.metavar,
            help=template.help,
            default=None,
        )
    batch.add_argument(
        "--prefilter",
        action="store_true",
        default=None,
        help=next(a for a in render._actions if "--prefilter" in a.option_strings).help,
    )
    batch.set_defaults(run=cmd_batch)

    serve = commands.add_parser(
        "serve",
        help="run the HTTP service (POST /v1/render, /v1/profiles, /metrics)",
        description="Run the HTTP service. Every setting also reads LENTIMUX_<NAME> from the "
        "environment; a flag given wins.",
        epilog="settings (environment):\n" + ServerSettings.described(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    serve.add_argument("--host", help="address to bind (default 127.0.0.1)")
    serve.add_argument("--port", type=int, help="port (default 8000)")
    serve.add_argument("--profiles-dir", type=Path, help=PROFILES_DIR_HELP)
    serve.add_argument("--device", type=int, help="EGL device index of the render worker")
    serve.add_argument(
        "--allow-open-bind",
        action="store_true",
        help="allow a non-loopback address without LENTIMUX_TOKEN",
    )
    serve.set_defaults(run=cmd_serve)

    bench = commands.add_parser(
        "bench",
        help="per-stage timings and frames/s of the pipeline",
        description="Time upload, synthesis, weave and readback for each method.",
    )
    bench.add_argument("--views", type=_at_least_one, default=25, help="views N (default 25)")
    bench.add_argument(
        "--frames",
        type=_at_least_one,
        default=10,
        help="timed frames per method, after one warm-up (default 10)",
    )
    bench.add_argument(
        "--size",
        type=_frame_size,
        default=(1920, 1080),
        help="frame, atlas and panel size (default 1920x1080)",
    )
    bench.add_argument(
        "--methods",
        nargs="+",
        default=["raymarch", "sweep", "mesh", "direct"],
        choices=("raymarch", "mesh", "mrt", "direct", "sweep"),
        help="methods to time (default raymarch sweep mesh direct; mesh at one node per "
        "source pixel takes a few seconds a frame on llvmpipe: the whole run a minute or two)",
    )
    bench.add_argument("--profile", default="default", help="lens profile (default default)")
    bench.add_argument("--profiles-dir", type=Path, help=PROFILES_DIR_HELP)
    bench.add_argument("--device", type=int, help="EGL device index")
    bench.add_argument("--json", action="store_true", help="print the figures as JSON")
    bench.add_argument(
        "--seed-table",
        action="store_true",
        help="the seed thesis's table: mrt at grid x view x views per pass, beside its figures",
    )
    bench.set_defaults(run=cmd_bench)

    from server.eval_command import add_eval_command  # after this module: it uses its helpers

    add_eval_command(commands)
    for command in commands.choices.values():  # a flag of one told when given to another
        if isinstance(command, _Parser):
            command.siblings = dict(commands.choices)
    return parser


def _guarded(run: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    try:
        return run(args)
    except GPUError as exc:
        print(f"lentimux: GPU error: {exc}", file=sys.stderr)
        return EXIT_GPU
    except InputError as exc:
        from server.options import OptionsError

        # An option's field name, as a flag (the HTTP API says the field).
        message = _as_flags(str(exc)) if isinstance(exc, OptionsError) else str(exc)
        print(f"lentimux: error: {message}", file=sys.stderr)
        return EXIT_INPUT
    except LentimuxError as exc:
        print(f"lentimux: error: {exc}", file=sys.stderr)
        return EXIT_UNEXPECTED
    except KeyboardInterrupt:
        print("lentimux: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader went away (`lentimux eval --json | head`): what it read was the
        # output, the rest has no one to go to. Point stdout at nothing so that the
        # interpreter's own flush at exit does not fail a second time.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except Exception as exc:  # a bug: its traceback, for the report, and its own exit code
        import traceback

        traceback.print_exc(file=sys.stderr)
        print(
            f"lentimux: internal error: {type(exc).__name__}: {exc} "
            "(a bug in lentimux: the traceback above says where)",
            file=sys.stderr,
        )
        return EXIT_UNEXPECTED


PROFILES_DIR_ENV = "LENTIMUX_PROFILES_DIR"


def default_profiles_dir(creates: bool = False) -> Path:
    """Where user profiles live unless told: ``$LENTIMUX_PROFILES_DIR``, else ``./profiles``
    (where `lentimux serve` keeps them and `lentimux profiles import` writes them).

    A folder the variable names must exist, unless the command ``creates`` it; a
    file in its place, or in place of ``./profiles``, is refused either way.
    """
    import os

    named = os.environ.get(PROFILES_DIR_ENV, "").strip()
    path = Path(named or "profiles")
    _check_profiles_dir(path, f"${PROFILES_DIR_ENV} " if named else "", creates or not named)
    return path


def _check_profiles_dir(path: Path, given_by: str, may_be_missing: bool) -> None:
    """``given_by``: the flag or variable that named ``path``, and a space; or ""."""
    if path.exists() and not path.is_dir():
        raise InputError(f"{given_by}{path}: is a file, not a folder of profiles")
    if not may_be_missing and not path.exists():
        raise InputError(f"{given_by}{path}: no such directory")


def _with_profiles_dir(run: Callable[[argparse.Namespace], int]) -> Callable[..., int]:
    """``run`` with ``args.profiles_dir`` settled: a folder given must exist (the commands
    that create it aside); none given is the default folder, used when it is there."""

    def settled(args: argparse.Namespace) -> int:
        if not hasattr(args, "profiles_dir") or run in (cmd_serve, cmd_batch):
            return run(args)  # serve: its settings; batch: its job file may name one
        creates = run is cmd_profiles and args.name == "import"
        if args.profiles_dir is None:
            args.profiles_dir = default_profiles_dir(creates)
        else:
            _check_profiles_dir(args.profiles_dir, "--profiles-dir ", creates)
        return run(args)

    return settled


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return _guarded(_with_profiles_dir(args.run), args)


if __name__ == "__main__":
    sys.exit(main())
