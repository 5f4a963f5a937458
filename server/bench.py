"""``lentimux bench``: per-stage milliseconds and frames/s, per method.

Each stage ends with ``glFinish`` so its time is its own. Figures are the
median over the timed frames, after one warm-up frame that compiles shaders
and allocates textures. The GL renderer is part of every report: numbers
from llvmpipe and from a GPU are not comparable.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Any, cast

from renderer.views import PANEL_ONLY_METHODS, SIDE_BY_SIDE_METHODS, MeshDraw, Method

CHAIN = ("prepare", "upload", "synthesis", "weave", "readback_panel")
SEED_STYLE_MESHES = ("mesh-passes", "mesh-instanced")
"""The meshes at the seed's grid, drawn as the seed drew them (holes stretched)."""


def run_bench(
    views: int = 25,
    frames: int = 10,
    size: tuple[int, int] = (1920, 1080),
    methods: list[str] | None = None,
    profile_name: str = "default",
    device: int | None = None,
    profiles_dir: Path | None = None,
) -> dict[str, Any]:
    import numpy as np

    from renderer.atlas import panel_layout
    from renderer.frame import Frame
    from renderer.pipeline import Renderer
    from renderer.profiles import load_profile
    from renderer.scenes import DEFAULT_SCENE, make_scene
    from renderer.views import SynthesisSettings

    width, height = size
    profile = load_profile(profile_name, profiles_dir).with_panel_size(width, height)
    color, nearness = make_scene(DEFAULT_SCENE, width, height).frame()
    frame = Frame(np.round(color * 255).astype(np.uint8), nearness.astype(np.float32))
    layout = panel_layout(profile, views, width / height)
    report: dict[str, Any] = {
        "views": views,
        "size": f"{width}x{height}",
        "frames": frames,
        "quilt": f"{layout.columns}x{layout.rows} of {layout.tile_width}x{layout.tile_height}",
        "methods": {},
    }
    with Renderer(device) as renderer:
        renderer.triangles_per_draw = None  # nothing else runs: an instanced draw is one call
        report["gl_renderer"] = renderer.gl_renderer
        for method in methods or ["raymarch", "sweep", "mesh", "direct"]:
            # The seed benchmarks its grids at the view size, and ran its brute
            # force as one pass per view: mesh is measured both ways there, and
            # with one node per source pixel on fewer frames (slow on CPUs).
            variants: list[tuple[str, tuple[int, int] | None, MeshDraw]] = [
                (method, None, "instanced")
            ]
            if method == "mesh":
                tile = (layout.tile_width, layout.tile_height)
                variants = [
                    ("mesh-passes", tile, "passes"),
                    ("mesh-instanced", tile, "instanced"),
                    ("mesh-full-grid", (width, height), "instanced"),
                ]
            for label, grid, draw in variants:
                settings = SynthesisSettings(
                    views=views,
                    method=cast(Method, method),
                    grid=grid,
                    mesh_draw=draw,
                    # The seed-style meshes as the seed drew them: stretched across
                    # holes, no tear and fill pass; the others with their defaults.
                    holes="stretch" if label in SEED_STYLE_MESHES else "background",
                    max_disparity=profile.depth.max_disparity,
                    convergence=profile.depth.convergence,
                )
                count = frames if label != "mesh-full-grid" else max(1, min(frames, 2))
                runs = []
                # direct has no quilt: its synthesis is the panel, and nothing is woven.
                quilt = method not in PANEL_ONLY_METHODS
                for index in range(count + 1):
                    if quilt and method in SIDE_BY_SIDE_METHODS:
                        # The chain as a caller asking for the panel runs it (the views
                        # side by side for the weave); the quilt as one asking for the
                        # atlas gets it (the views drawn as the quilt).
                        result = renderer.render(frame, profile, settings, layout=layout)
                        atlas = renderer.render(
                            frame, profile, settings, panel=False, atlas=True, layout=layout
                        )
                        result.timings_ms["readback_atlas"] = atlas.timings_ms["readback_atlas"]
                        result.timings_ms["synthesis_as_quilt"] = atlas.timings_ms["synthesis"]
                    else:  # one storage either way: one render gives every figure
                        result = renderer.render(
                            frame, profile, settings, atlas=quilt, layout=layout
                        )
                        if quilt:
                            result.timings_ms["synthesis_as_quilt"] = result.timings_ms["synthesis"]
                    if index:
                        runs.append(result.timings_ms)
                stages = {stage: statistics.median(run[stage] for run in runs) for stage in runs[0]}
                chain = sum(stages.get(stage, 0.0) for stage in CHAIN)
                # The same chain without a wait after each stage: what a caller gets.
                walls = []
                for _ in range(count):
                    start = time.perf_counter()
                    renderer.render(frame, profile, settings, layout=layout, timed=False)
                    walls.append((time.perf_counter() - start) * 1000.0)
                overlapped = statistics.median(walls)
                report["methods"][label] = {
                    "grid": f"{grid[0]}x{grid[1]}" if grid else None,
                    "stages_ms": {k: round(v, 2) for k, v in stages.items()},
                    # The quilt rate: all views drawn as the quilt (direct: the panel).
                    "atlas_fps": round(
                        1000.0 / stages.get("synthesis_as_quilt", stages["synthesis"]), 1
                    ),
                    "chain_ms": round(chain, 2),
                    "chain_fps": round(1000.0 / chain, 1),
                    "overlapped_chain_ms": round(overlapped, 2),
                    "overlapped_chain_fps": round(1000.0 / overlapped, 1),
                    "frames": count,
                }
    figures = report["methods"]
    for method in ("raymarch", "sweep"):
        if method in figures and "mesh-passes" in figures:
            # The speed target: a method against the seed-style per-pass mesh, same
            # quilt. From the milliseconds: the fps figures are rounded to 0.1.
            passes, ours = figures["mesh-passes"], figures[method]
            report[f"{method}_over_mesh_passes"] = {
                "atlas_fps": round(
                    passes["stages_ms"]["synthesis_as_quilt"]
                    / ours["stages_ms"]["synthesis_as_quilt"],
                    2,
                ),
                "chain_fps": round(passes["chain_ms"] / ours["chain_ms"], 2),
                "overlapped_chain_fps": round(
                    passes["overlapped_chain_ms"] / ours["overlapped_chain_ms"], 2
                ),
            }
    report["text"] = format_report(report)
    return report


def format_report(report: dict[str, Any]) -> str:
    """The table ``lentimux bench`` prints, from its figures (as ``--json`` gives them)."""
    lines = [
        f"lentimux bench: {report['views']} views, {report['size']} frame/atlas/panel, quilt {report['quilt']}",
        f"GL renderer: {report['gl_renderer']}",
        "",
    ]
    # The JSON's stage names, and the columns that show them.
    columns = {
        "prepare": "prepare",
        "upload": "upload",
        "synthesis": "synthesis",
        "weave": "weave",
        "readback_panel": "panel read",
        "synthesis_as_quilt": "as quilt",
        "readback_atlas": "atlas read",
    }
    stages = list(columns)
    header = (
        f"{'method':<16}"
        + "".join(f"{title:>12}" for title in columns.values())
        + f"{'quilt fps':>11}{'chain fps':>11}{'overlapped':>12}"
    )
    lines.append(header)
    for label, figures in report["methods"].items():
        # A stage a method does not have (direct: no weave, no quilt to read) shows "-".
        row = f"{label:<16}" + "".join(
            f"{figures['stages_ms'][s]:>10.1f}ms" if s in figures["stages_ms"] else f"{'-':>12}"
            for s in stages
        )
        lines.append(
            row + f"{figures['atlas_fps']:>11.1f}{figures['chain_fps']:>11.1f}"
            f"{figures['overlapped_chain_fps']:>12.1f}"
        )
    for method in ("raymarch", "sweep"):
        ratio = report.get(f"{method}_over_mesh_passes")
        if ratio:
            lines.append(
                f"{method} / mesh-passes: {ratio['atlas_fps']:.2f}x quilt fps, "
                f"{ratio['chain_fps']:.2f}x chain fps, "
                f"{ratio['overlapped_chain_fps']:.2f}x overlapped"
            )
    lines.append("")
    run = set(report["methods"])
    # Each method's line only where it ran; what every row's columns mean always.
    if run & {"mesh-passes", "mesh-instanced", "mesh-full-grid"}:
        lines += [
            "mesh-passes: one render pass per view, as the seed's brute force; mesh-instanced: the",
            "views as instances of one draw (the default); both at a grid of the tile's size, holes",
            "stretched as the seed drew them (mesh-full-grid: the default grid, one node per",
            "source pixel, with the default hole fill).",
        ]
    if "direct" in run:
        lines.append(
            "direct: no quilt; its synthesis is the whole panel (so its quilt fps is panel synthesis)."
        )
    lines += [
        "quilt fps: 1000 / as quilt, all views drawn as the quilt on the GPU; chain fps: frame in",
        "memory -> panel image in memory (prepare + upload + synthesis + weave + panel readback),",
        "each stage waited for; overlapped: the same chain timed whole, without the waits.",
        "as quilt, atlas read: synthesis and readback of a render asking for the atlas; for a",
        "panel alone (synthesis), raymarch and sweep keep the views side by side per pixel.",
    ]
    return "\n".join(lines)


# -- ``lentimux bench --seed-table``: the seed thesis's §3.2 table ------------

# What the thesis text keeps of its graphs 1-5 is their value axes, not the
# bars: printed as ranges, never as figures. Keys: (grid, view) as fractions
# of the 1920x1080 frame (1/5 = 384x216, 1/2 = 960x540).
SEED_MRT_RANGES: dict[tuple[int, int], tuple[str, float, float]] = {
    (5, 5): ("graph 1", 32.0, 40.0),
    (5, 2): ("graph 2", 13.0, 16.0),
    (2, 5): ("graph 3", 0.0, 45.0),
    (2, 2): ("graph 4", 7.0, 8.4),
}
SEED_BRUTE_FORCE_RANGE = ("graph 5", 0.0, 60.0)
SEED_VIEWS_PER_PASS = (1, 2, 4)
# Methods shown beside the seed's, at the same output: every view into the
# quilt (raymarch), or the panel those views weave into, each subpixel
# synthesized at its own view (direct: its row is the whole panel).
SEED_TABLE_OTHER_METHODS: tuple[str, ...] = ("raymarch", "sweep", "direct")


def _synthesis_fps(
    renderer: Any, settings: Any, layout: Any, frames: int, profile: Any = None
) -> float:
    """Median frames/s of synthesis alone (all views into the quilt), after one warm-up.

    ``direct`` has no quilt: its synthesis is the whole panel for ``profile``.
    """
    from renderer.views import PANEL_ONLY_METHODS

    runs = []
    for index in range(frames + 1):
        timings: dict[str, float] = {}
        if settings.method in PANEL_ONLY_METHODS:
            renderer.synthesize_panel(profile, settings, 8, timings)
        else:
            renderer.synthesize(settings, layout, 8, timings, as_quilt=True)
        if index:
            runs.append(timings["synthesis"])
    return round(1000.0 / statistics.median(runs), 2)


def run_seed_table(
    frames: int = 5,
    size: tuple[int, int] = (1920, 1080),
    views: int = 25,
    device: int | None = None,
) -> dict[str, Any]:
    """The seed's performance table (thesis §3.2): 25 views, grid x view x views per pass.

    The frame, quilt and panel are ``size`` (1920x1080 as in the seed); grid
    and render-target sizes are 1/5 and 1/2 of it (384x216 and 960x540), so a
    smaller ``size`` keeps the table's shape. Only synthesis is timed: the
    seed's figures are view rendering into the atlas.
    """
    import numpy as np

    from renderer.atlas import panel_layout
    from renderer.frame import Frame
    from renderer.pipeline import Renderer
    from renderer.profiles import load_profile
    from renderer.scenes import DEFAULT_SCENE, make_scene
    from renderer.views import SynthesisSettings

    width, height = size
    profile = load_profile("default").with_panel_size(width, height)
    color, nearness = make_scene(DEFAULT_SCENE, width, height).frame()
    frame = Frame(np.round(color * 255).astype(np.uint8), nearness.astype(np.float32))
    layout = panel_layout(profile, views, width / height)
    depth = {"max_disparity": profile.depth.max_disparity, "convergence": profile.depth.convergence}
    rows: list[dict[str, Any]] = []
    others: dict[str, float] = {}
    with Renderer(device) as renderer:
        renderer.triangles_per_draw = None  # nothing else runs: an instanced draw is one call
        renderer.upload(frame)
        gl = renderer.gl_renderer
        # First: on llvmpipe raymarch measured up to 45 % slower after the
        # large mrt render targets had been allocated in the same process.
        woven = profile.with_views(views)
        for method in SEED_TABLE_OTHER_METHODS:
            others[method] = _synthesis_fps(
                renderer,
                SynthesisSettings(views=views, method=method, **depth),  # type: ignore[arg-type]
                layout,
                frames,
                woven,
            )
        for grid_part in (5, 2):
            grid = (width // grid_part, height // grid_part)
            # The seed's brute force is one render pass per view through its own
            # shear: mesh drawn as passes, at the quilt's tile size, stretched
            # across holes as the seed drew it (no tear, no fill pass); beside
            # it the same views in one instanced draw call.
            mesh = {
                draw: _synthesis_fps(
                    renderer,
                    SynthesisSettings(
                        views=views,
                        method="mesh",
                        grid=grid,
                        mesh_draw=draw,
                        holes="stretch",
                        **depth,  # type: ignore[arg-type]
                    ),
                    layout,
                    frames,
                )
                for draw in ("passes", "instanced")
            }
            for view_part in (5, 2):
                view = (width // view_part, height // view_part)
                fps = {
                    per_pass: _synthesis_fps(
                        renderer,
                        SynthesisSettings(
                            views=views,
                            method="mrt",
                            grid=grid,
                            view_size=view,
                            views_per_pass=per_pass,
                            **depth,  # type: ignore[arg-type]
                        ),
                        layout,
                        frames,
                    )
                    for per_pass in SEED_VIEWS_PER_PASS
                }
                graph, low, high = SEED_MRT_RANGES[(grid_part, view_part)]
                tile = (layout.tile_width, layout.tile_height)
                rows.append(
                    {
                        "grid": f"{grid[0]}x{grid[1]}",
                        "view": f"{view[0]}x{view[1]}",
                        "mrt_fps": {str(k): v for k, v in fps.items()},
                        # mesh draws straight into the tiles: only comparable where view = tile.
                        "mesh_passes_fps": mesh["passes"] if view == tile else None,
                        "mesh_instanced_fps": mesh["instanced"] if view == tile else None,
                        "thesis_mrt_fps_range": [low, high],
                        "thesis_graph": graph,
                    }
                )
    report: dict[str, Any] = {
        "views": views,
        "size": f"{width}x{height}",
        "quilt": f"{layout.columns}x{layout.rows} of {layout.tile_width}x{layout.tile_height}",
        "frames": frames,
        "gl_renderer": gl,
        "rows": rows,
        "other_methods_fps": others,
        "thesis_brute_force_fps_range": [SEED_BRUTE_FORCE_RANGE[1], SEED_BRUTE_FORCE_RANGE[2]],
    }
    report["text"] = _format_seed_table(report)
    return report


def _format_seed_table(report: dict[str, Any]) -> str:
    low, high = report["thesis_brute_force_fps_range"]
    lines = [
        f"lentimux bench --seed-table: {report['views']} views of a {report['size']} frame into a "
        f"{report['size']} quilt ({report['quilt']}), synthesis only, median of {report['frames']} frame(s)",
        f"GL renderer: {report['gl_renderer']}",
        "thesis: its own GPU (target: GeForce 8800 GT); its text keeps only the value-axis range",
        "of each graph, so those are printed as ranges, not as measured figures.",
        "",
        f"{'grid':<11}{'view':<11}{'mrt 1/pass':>11}{'mrt 2/pass':>11}{'mrt 4/pass':>11}"
        f"{'thesis mrt':>18}{'mesh passes':>13}{'thesis brute':>16}{'mesh inst.':>12}",
    ]
    for row in report["rows"]:
        fps = row["mrt_fps"]
        thesis_low, thesis_high = row["thesis_mrt_fps_range"]
        passes = row["mesh_passes_fps"]
        instanced = row["mesh_instanced_fps"]
        mesh = f"{passes:.2f}" if passes is not None else "n/a"
        inst = f"{instanced:.2f}" if instanced is not None else "n/a"
        thesis = f"{thesis_low:g}-{thesis_high:g} ({row['thesis_graph']})"
        brute = f"{low:g}-{high:g} (graph 5)"
        lines.append(
            f"{row['grid']:<11}{row['view']:<11}"
            + "".join(f"{fps[str(k)]:>11.2f}" for k in SEED_VIEWS_PER_PASS)
            + f"{thesis:>18}{mesh:>13}{brute:>16}{inst:>12}"
        )
    lines.append("")
    notes = {
        "raymarch": "every view at the tile size; no grid, no render targets",
        "sweep": "every view row warped forward at the tile size; no search",
        "direct": "no quilt: the whole panel, every subpixel at its own view",
    }
    for method, fps in report["other_methods_fps"].items():
        lines.append(f"{method:<22}{fps:>11.2f} fps ({notes.get(method, '')})")
    lines.append("")
    lines.append(
        "fps: 1000 / median synthesis ms (every view into the quilt, glFinish). mesh passes: the"
    )
    lines.append(
        "seed's brute force, one render pass per view at the tile size; mesh inst.: the same views"
    )
    lines.append(
        "in one instanced draw call; n/a where the seed's view size is not the tile (mesh has no"
    )
    lines.append("render targets of its own).")
    return "\n".join(lines)
