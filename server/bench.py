"""``lentimux bench``: per-stage milliseconds and frames/s, per method.

Each stage ends with ``glFinish`` so its time is its own. Figures are the
median over the timed frames, after one warm-up frame that compiles shaders
and allocates textures. The GL renderer is part of every report: numbers
from llvmpipe and from a GPU are not comparable.
"""

from __future__ import annotations

import statistics
import time
from typing import Any, cast

from renderer.views import Method

CHAIN = ("prepare", "upload", "synthesis", "weave", "readback_panel")


def run_bench(
    views: int = 25,
    frames: int = 10,
    size: tuple[int, int] = (1920, 1080),
    methods: list[str] | None = None,
    profile_name: str = "default",
    device: int | None = None,
) -> dict[str, Any]:
    import numpy as np

    from renderer.frame import Frame
    from renderer.pipeline import Renderer, panel_layout
    from renderer.profiles import load_profile
    from renderer.scenes import make_scene
    from renderer.views import SynthesisSettings

    width, height = size
    profile = load_profile(profile_name)
    profile = profile.model_copy(
        update={"panel": profile.panel.model_copy(update={"width": width, "height": height})}
    )
    color, nearness = make_scene("layers", width, height).frame()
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
        report["gl_renderer"] = renderer.gl_renderer
        for method in methods or ["raymarch", "mesh"]:
            # The seed benchmarks its grids at the view size; one node per
            # source pixel is also measured for mesh, on fewer frames (it is slow on CPUs).
            variants: list[tuple[str, tuple[int, int] | None]] = [(method, None)]
            if method == "mesh":
                variants = [
                    ("mesh", (layout.tile_width, layout.tile_height)),
                    ("mesh-full-grid", (width, height)),
                ]
            for label, grid in variants:
                settings = SynthesisSettings(
                    views=views,
                    method=cast(Method, method),
                    grid=grid,
                    max_disparity=profile.depth.max_disparity,
                    convergence=profile.depth.convergence,
                )
                count = frames if label != "mesh-full-grid" else max(1, min(frames, 2))
                runs = []
                for index in range(count + 1):
                    result = renderer.render(frame, profile, settings, atlas=True, layout=layout)
                    if index:
                        runs.append(result.timings_ms)
                stages = {stage: statistics.median(run[stage] for run in runs) for stage in runs[0]}
                chain = sum(stages[stage] for stage in CHAIN)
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
                    "atlas_fps": round(1000.0 / stages["synthesis"], 1),
                    "chain_ms": round(chain, 2),
                    "chain_fps": round(1000.0 / chain, 1),
                    "overlapped_chain_ms": round(overlapped, 2),
                    "overlapped_chain_fps": round(1000.0 / overlapped, 1),
                    "frames": count,
                }
    report["text"] = _format(report)
    return report


def _format(report: dict[str, Any]) -> str:
    lines = [
        f"lentimux bench: {report['views']} views, {report['size']} frame/atlas/panel, quilt {report['quilt']}",
        f"GL renderer: {report['gl_renderer']}",
        "",
    ]
    stages = ["prepare", "upload", "synthesis", "weave", "readback_panel", "readback_atlas"]
    header = (
        f"{'method':<16}"
        + "".join(f"{s:>15}" for s in stages)
        + f"{'atlas fps':>11}{'chain fps':>11}{'overlapped':>12}"
    )
    lines.append(header)
    for label, figures in report["methods"].items():
        row = f"{label:<16}" + "".join(
            f"{figures['stages_ms'].get(s, 0.0):>13.1f}ms" for s in stages
        )
        lines.append(
            row + f"{figures['atlas_fps']:>11.1f}{figures['chain_fps']:>11.1f}"
            f"{figures['overlapped_chain_fps']:>12.1f}"
        )
    lines.append("")
    lines.append(
        "atlas fps: synthesis of all views into the quilt on the GPU; chain fps: frame in memory ->"
    )
    lines.append(
        "panel image in memory (prepare + upload + synthesis + weave + panel readback), each stage"
    )
    lines.append(
        "waited for; overlapped: the same chain timed whole, without the waits between stages."
    )
    return "\n".join(lines)
