"""``lentimux eval``: synthesized views scored against real ones.

Three inputs (:func:`_eval_mode`): a frame with real views at their camera
positions, a rectified stereo pair, or a ground-truth scene. The views are
made by the same options and loading as ``render`` (server.cli), scored by
renderer.evaluate and renderer.metrics, and printed as a table or JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

from renderer.errors import InputError
from server.cli import (
    EXIT_OK,
    _add_render_options,
    _check_outputs_apart,
    _frame_size,
    _note_unused,
    _options,
)


def _eval_mode(args: argparse.Namespace) -> str:
    """Which of the three inputs ``eval`` was given; InputError naming the flags when it is unclear."""
    pair = {"--left": args.left, "--right": args.right, "--disparity-map": args.disparity_map}
    frame = {
        "--color": args.color,
        "--depth": args.depth,
        "--packed": args.packed,
        "--declipse": args.declipse,
    }
    given_pair = [flag for flag, value in pair.items() if value is not None]
    given_frame = [flag for flag, value in frame.items() if value is not None]
    if args.scene is not None:
        extra = given_pair + given_frame + (["--view"] if args.view else [])
        if extra:
            raise InputError(
                f"eval: --scene makes its own frame and views; drop {', '.join(extra)}"
            )
        return "scene"
    for flag, value in (
        ("--size", args.size),
        ("--blur-depth", args.blur_depth),
        ("--with-background", args.with_background),
    ):
        if value:
            raise InputError(f"eval: {flag} changes a ground-truth --scene; give --scene NAME")
    if given_pair:
        missing = [flag for flag, value in pair.items() if value is None]
        if missing:
            raise InputError(
                f"eval: a stereo pair needs --left, --right and --disparity-map; missing {', '.join(missing)}"
            )
        extra = given_frame + (["--view"] if args.view else [])
        if extra:
            raise InputError(
                f"eval: --left is the colour and --right the view of a stereo pair; drop {', '.join(extra)}"
            )
        if args.depth_kind not in (None, "disparity"):
            raise InputError(
                f"--depth-kind {args.depth_kind}: --disparity-map holds disparities in pixels"
            )
        for flag, value in (("--disparity", args.disparity), ("--convergence", args.convergence)):
            if value is not None:
                raise InputError(
                    f"{flag}: the disparity map fixes D and c of a stereo pair; drop {flag}"
                )
        return "stereo"
    if not args.view:
        raise InputError(
            "eval: give --view IMAGE@S with --color and --depth (or --packed, --declipse), "
            "--left/--right/--disparity-map for a stereo pair, or --scene NAME"
        )
    return "views"


def _image_suffixes() -> frozenset[str]:
    """Every extension OpenImageIO knows for an image (``.webp``, ``.bmp``, ...): such a
    name is an image file; any other is a directory (``results.v2`` too)."""
    import OpenImageIO as oiio

    listed = oiio.get_string_attribute("extension_list")  # "tiff:tif,tiff;jpeg:jpg,..."
    return frozenset(
        f".{extension}"
        for entry in listed.split(";")
        for extension in entry.partition(":")[2].split(",")
        if extension
    ) | {".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr", ".webp", ".pfm"}


def _error_image_paths(path: Path | None, count: int) -> list[Path | None]:
    """Where each view's error image goes: a .png file (PATH_NN.png for several views) or a
    directory (error_NN.png), checked before anything renders; cmd_eval makes the
    directory once the views are scored, so that a run that fails leaves none."""
    if path is None:
        return [None] * count
    suffix = path.suffix.lower()
    if suffix != ".png" and suffix in _image_suffixes() and not path.is_dir():
        raise InputError(
            f"--error-image {path}: error images are PNG; give a .png file or a directory"
        )
    if suffix == ".png" and not path.is_dir():
        if not path.parent.is_dir():
            raise InputError(f"--error-image {path}: directory {path.parent} does not exist")
        if count == 1:
            return [path]
        return [path.with_name(f"{path.stem}_{index:02d}.png") for index in range(count)]
    if path.exists() and not path.is_dir():
        raise InputError(f"--error-image {path}: exists and is not a directory")
    if not path.parent.is_dir():
        raise InputError(f"--error-image {path}: directory {path.parent} does not exist")
    return [path / f"error_{index:02d}.png" for index in range(count)]


def _json_number(value: float) -> float | None:
    # JSON has no inf or NaN: null means identical images (PSNR) or no visible pixel.
    return value if math.isfinite(value) else None


def cmd_eval(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    import numpy as np

    from renderer import io
    from renderer.color import is_srgb, linear_to_srgb, srgb_to_linear
    from renderer.evaluate import (
        STEREO_RIGHT_POSITION,
        ViewScore,
        ViewSpec,
        error_image,
        parse_view_spec,
        score_view,
        synthesize_at,
        visible_mask,
    )
    from renderer.frame import Frame
    from renderer.loading import LoadedFrame, load_frame
    from renderer.metrics import to_float
    from renderer.pipeline import Renderer
    from renderer.profiles import load_profile
    from renderer.scenes import blurred_depth, make_scene
    from renderer.views import camera_positions

    mode = _eval_mode(args)
    gain = EVAL_ERROR_GAIN if args.error_gain is None else args.error_gain
    if not (math.isfinite(gain) and gain > 0.0):
        raise InputError(f"--error-gain: {gain} must be a positive number")
    notes = _eval_notes(args, mode)  # of what was given, before the defaults below
    args.size, args.error_gain = args.size or EVAL_SIZE, gain
    if mode == "stereo":
        args.depth_kind = "disparity"
    # The same options, profile defaults and loading as `render`: whatever
    # decides the pixels there decides them here.
    options = _options(args)
    for note in notes:  # told once the options are known to be valid
        print(f"lentimux: note: {note}", file=sys.stderr)
    profile = load_profile(options.profile, args.profiles_dir)
    _note_unused(options, profile)
    spec, channel = options.depth_spec(profile), options.depth_channel
    scene = None
    views: list[ViewSpec] = []
    if mode == "scene":
        width, height = args.size
        scene = make_scene(args.scene, width, height)
        color, nearness = scene.frame()
        behind = scene.behind_top_layer().frame() if args.with_background else (None, None)
        if args.blur_depth is not None:
            nearness = blurred_depth(nearness, args.blur_depth)
        loaded = LoadedFrame(Frame(color, nearness, *behind))
        source: dict[str, object] = {"scene": args.scene, "size": [width, height]}
        if args.blur_depth is not None:
            source["blur_depth"] = args.blur_depth
        if args.with_background:
            source["background_layer"] = True
    elif mode == "stereo":
        views = [ViewSpec(args.right, STEREO_RIGHT_POSITION)]
        loaded = load_frame(args.left, args.disparity_map, None, spec, channel)
        source = {
            "left": str(args.left),
            "right": str(args.right),
            "disparity_map": str(args.disparity_map),
        }
    else:
        views = [parse_view_spec(text) for text in args.view]
        loaded = load_frame(
            args.color,
            args.depth,
            args.packed,
            spec,
            channel,
            declipse=args.declipse,
            packed_halves=options.packed_halves,
        )
        inputs = (
            ("color", args.color),
            ("depth", args.depth),
            ("packed", args.packed),
            ("declipse", args.declipse),
        )
        source = {key: str(value) for key, value in inputs if value is not None}
    for note in options.frame_notes(loaded):
        print(f"lentimux: note: {note}", file=sys.stderr)
    settings = options.synthesis(profile, loaded)
    if scene is not None and settings.color_encoding == "auto":
        # The scene's colours are sRGB codes (`sample` writes them to PNG as they are):
        # scored as the files are, not as the linear light a float array means.
        settings = replace(settings, color_encoding="srgb")
    frame = loaded.frame
    frame_srgb = is_srgb(settings.color_encoding, frame.color.dtype)
    unknown_fraction = float(np.mean(~np.isfinite(frame.nearness)))
    if unknown_fraction > 0.0:
        print(
            f"lentimux: note: {loaded.depth_source}: {100.0 * unknown_fraction:.1f} % of the pixels have "
            "no depth; what the views show of them is filled, and left out of the visible scores",
            file=sys.stderr,
        )

    # Every real image is read and checked before the GPU starts.
    targets: list[tuple[str, float, np.ndarray, np.ndarray | None]] = []
    if scene is not None:
        for index, s in enumerate(camera_positions(settings.views)):
            exact, visible = scene.view(float(s), settings.max_disparity, settings.convergence)
            targets.append((f"view {index}", float(s), exact, visible))
    for view in views:
        real = io.read_color(view.path)
        if real.shape[:2] != (frame.height, frame.width):
            raise InputError(
                f"{view.path}: image is {real.shape[1]}x{real.shape[0]}, the colour image "
                f"{args.left or args.color or args.packed or args.declipse} is "
                f"{frame.width}x{frame.height}"
            )
        if real.dtype == np.float32 and not np.isfinite(real).all():
            raise InputError(f"{view.path}: holds NaN or infinite values")
        # A view of the colour's kind (float or integer samples) is coded as the colour
        # is, --color-encoding included; one of the other kind as `auto` reads it.
        same_kind = (real.dtype == np.float32) == (frame.color.dtype == np.float32)
        view_srgb = frame_srgb if same_kind else is_srgb("auto", real.dtype)
        if view_srgb != frame_srgb:
            # Scored in the colour image's encoding: a linear EXR of the view an sRGB
            # PNG shows is the same picture, not an error of 20 dB.
            encoded = "sRGB" if frame_srgb else "linear"
            print(
                f"lentimux: note: {view.path} is {'linear' if frame_srgb else 'sRGB'}; "
                f"scored in {encoded} codes, as the colour image holds them",
                file=sys.stderr,
            )
            values = to_float(real)
            real = linear_to_srgb(values) if frame_srgb else srgb_to_linear(values)
        targets.append((str(view.path), view.s, real, None))
    error_paths = _error_image_paths(args.error_image, len(targets))
    read = [args.color, args.depth, args.packed, args.declipse, args.left, args.right]
    read += [args.disparity_map, *(view.path for view in views)]
    for error_path in error_paths:
        _check_outputs_apart({"--error-image": error_path}, read)

    with Renderer(args.device) as renderer:
        if scene is not None:
            synthesized = list(renderer.render_views(frame, settings))
        else:
            synthesized = [synthesize_at(renderer, frame, settings, s) for _, s, _, _ in targets]
        gl = renderer.gl_renderer

    if args.error_image is not None and error_paths[0] is not None:
        error_paths[0].parent.mkdir(exist_ok=True)  # a directory given: made now, nothing failed
    scores: list[tuple[str, ViewScore, Path | None]] = []
    for (name, s, real, known), synth, error_path in zip(
        targets, synthesized, error_paths, strict=True
    ):
        visible = (
            known
            if known is not None
            else visible_mask(frame.nearness, s, settings.max_disparity, settings.convergence)
        )
        written = None
        if error_path is not None:
            written = io.write_image(error_path, error_image(synth, real, visible, args.error_gain))
        scores.append((name, score_view(synth, real, visible, s), written))
    metrics = ("psnr_all", "psnr_visible", "ssim_all", "ssim_visible", "visible_fraction")
    # The view at s = 0 is the colour image itself and scores near-perfectly
    # whatever the depth: the mean is over the other views when there are any.
    side = [score for _, score, _ in scores if score.s != 0.0] or [score for _, score, _ in scores]
    # A view with no visible pixel has no visible score (NaN): the mean is over the
    # views that have one.
    mean = {key: _mean_known([getattr(score, key) for score in side]) for key in metrics}

    if args.json:
        rows = []
        for name, score, written in scores:
            row: dict[str, object] = {"name": name, "s": score.s}
            row.update({key: _json_number(getattr(score, key)) for key in metrics})
            if written is not None:
                row["error_image"] = str(written)
            rows.append(row)
        report = {
            "mode": mode,
            "source": source,
            "gl_renderer": gl,
            "settings": asdict(settings),
            "options": options.model_dump(mode="json"),
            "views": rows,
            "mean": {key: _json_number(value) for key, value in mean.items()},
            "depth_unknown_fraction": unknown_fraction,
        }
        print(json.dumps(report, indent=2))
        return EXIT_OK
    print(
        f"eval ({mode}): {len(scores)} view(s) synthesized by {settings.method}, "
        f"D = {settings.max_disparity:g} px, c = {settings.convergence:g}, on {gl}"
    )
    mean_label = "mean" if len(side) == len(scores) else "mean, s != 0"
    width = max(len(mean_label), *(len(name) for name, _, _ in scores))
    print(
        f"{'view':<{width}}  {'s':>6}  {'PSNR all':>9}  {'PSNR vis':>9}  "
        f"{'SSIM all':>8}  {'SSIM vis':>8}  {'visible':>7}"
    )
    lines = [
        (name, f"{score.s:+.3f}", *(getattr(score, key) for key in metrics))
        for name, score, _ in scores
    ]
    lines.append((mean_label, "", *(mean[key] for key in metrics)))
    for name, s_text, psnr_all, psnr_vis, ssim_all, ssim_vis, fraction in lines:
        print(
            f"{name:<{width}}  {s_text:>6}  {_db(psnr_all)}  {_db(psnr_vis)}  "
            f"{_ssim(ssim_all)}  {_ssim(ssim_vis)}  {100.0 * fraction:>6.1f}%"
        )
    for name, _, written in scores:
        if written is not None:
            print(f"error image, {name}: {written}")
    return EXIT_OK


def _mean_known(values: list[float]) -> float:
    """The mean of the values that are not NaN (NaN when none is)."""
    known = [value for value in values if not math.isnan(value)]
    return sum(known) / len(known) if known else math.nan


def _ssim(value: float) -> str:
    """An SSIM as 8 characters, or '-' (no pixels)."""
    return f"{'-':>8}" if math.isnan(value) else f"{value:>8.4f}"


def _db(value: float) -> str:
    """A PSNR as 9 characters: ' 31.20 dB', '   inf dB' (identical images), or '-' (no pixels)."""
    if math.isnan(value):
        return f"{'-':>9}"
    return f"{value:6.2f} dB" if math.isfinite(value) else f"{'inf':>6} dB"


EVAL_SIZE = (384, 216)
EVAL_ERROR_GAIN = 8.0


def _eval_notes(args: argparse.Namespace, mode: str) -> list[str]:
    """What eval was given that changes nothing in this mode: a line each."""
    notes = []
    # (--size, --blur-depth and --with-background are refused without --scene.)
    n_matters = args.prefilter or args.method == "mrt"  # the views depend on N
    if mode != "scene" and args.views is not None and not n_matters:
        notes.append(
            "--views has no effect here: the views scored are at their own positions "
            "(it matters for --scene, --prefilter and --method mrt)"
        )
    if args.error_gain is not None and args.error_image is None:
        notes.append("--error-gain has no effect without --error-image")
    if args.quilt is not None:
        notes.append("--quilt has no effect in eval: views are scored, no quilt is made")
    return notes


def add_eval_command(commands: argparse._SubParsersAction) -> None:
    evaluate = commands.add_parser(
        "eval",
        help="score synthesized views against real ones (PSNR, SSIM): judge a depth map or a setting",
        description="Synthesise the views of real images from colour + depth with the renderer and "
        "score them (PSNR, SSIM; over all pixels and over the pixels the source shows). Inputs: "
        "--color/--depth (or --packed) with one or more --view IMAGE@S; a rectified stereo pair "
        "--left/--right/--disparity-map; or a ground-truth --scene. Camera position S in [-1, 1]: "
        "-1 the leftmost camera of the view cone, +1 the rightmost, 0 the colour image itself; "
        "a point of nearness n moves by -S*D*(n - c) pixels. Render options mean what they mean "
        "in `render` (--quilt is not used).",
    )
    _add_render_options(evaluate)
    real = evaluate.add_argument_group("real views")
    real.add_argument(
        "--view",
        action="append",
        default=[],
        metavar="IMAGE@S",
        help="a real image and its camera position S in [-1, 1], e.g. right.png@1.0 (repeatable)",
    )
    pair = evaluate.add_argument_group(
        "stereo pair (rectified; the right image is the view at S = +1)"
    )
    pair.add_argument("--left", type=Path, help="left image: the colour source")
    pair.add_argument("--right", type=Path, help="right image: scored against the synthesized view")
    pair.add_argument(
        "--disparity-map",
        type=Path,
        help="disparity d of the left image in pixels (x_right = x_left - d, larger = nearer); "
        "--disparity-scale and --depth-unknown apply (e.g. 1/256 and 0 for KITTI)",
    )
    ground = evaluate.add_argument_group("ground-truth scene")
    ground.add_argument(
        "--scene", help="built-in scene (layers, smooth, text): every view is scored"
    )
    ground.add_argument("--size", type=_frame_size, help="scene WIDTHxHEIGHT (default 384x216)")
    ground.add_argument(
        "--blur-depth",
        type=float,
        metavar="SIGMA",
        help="blur the scene's depth by a Gaussian of SIGMA px first (soft, estimator-like edges)",
    )
    ground.add_argument(
        "--with-background",
        action="store_true",
        help="give the frame the scene's exact background layer (as a Declipse frame carries)",
    )
    out = evaluate.add_argument_group("output")
    out.add_argument(
        "--error-image",
        type=Path,
        help="|synth - real| x gain as PNG (blue tint: not visible in the source): a .png file "
        "(NAME_NN.png with several views) or a directory (error_NN.png)",
    )
    out.add_argument(
        "--error-gain",
        type=float,
        help="error image amplification (default 8: 8 codes of 255 show as 25%% grey)",
    )
    out.add_argument("--json", action="store_true", help="print the scores as JSON")
    evaluate.set_defaults(run=cmd_eval)
