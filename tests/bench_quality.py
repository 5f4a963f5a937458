"""View quality on the ground-truth scenes, per method and hole mode: the README's table.

    python tests/bench_quality.py [--size 384x216] [--scenes layers,text,smooth]

For each scene and each depth map (sharp; blurred by a Gaussian of 1.5 px,
as estimators and codecs make it; blurred, then aligned with --depth-edges
align) it synthesizes the views with every method and prints, averaged over
the side views (s != 0): PSNR over every pixel whose source point lies in
the frame ("all"), PSNR over the pixels the source can know ("visible",
Scene.view's rule), SSIM over all pixels; and the PSNR of the woven panel
(default lens, panel of the scene's size, panel-sized quilt) against the
panel woven from the exact views by the numpy oracle. ``direct`` makes no
views, only the panel. Exact views, panels and metrics come from
renderer.scenes, renderer.weave and renderer.metrics.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from renderer.edges import align_depth_edges  # noqa: E402
from renderer.frame import Frame  # noqa: E402
from renderer.metrics import psnr, ssim  # noqa: E402
from renderer.pipeline import Renderer  # noqa: E402
from renderer.profiles import load_profile  # noqa: E402
from renderer.scenes import blurred_depth, camera_positions, make_scene  # noqa: E402
from renderer.views import SynthesisSettings  # noqa: E402
from renderer.weave import LensGeometry, weave  # noqa: E402

VIEWS, DISPARITY, CONVERGENCE = 9, 24.0, 0.5
VARIANTS = [  # (label, settings)
    ("raymarch, background", {"method": "raymarch", "holes": "background"}),
    ("raymarch, stretch", {"method": "raymarch", "holes": "stretch"}),
    ("mesh, background", {"method": "mesh", "holes": "background"}),
    ("mesh, stretch", {"method": "mesh", "holes": "stretch"}),
    ("mrt (4 per pass)", {"method": "mrt", "views_per_pass": 4}),
    ("direct, background", {"method": "direct", "holes": "background"}),
    ("sweep, background", {"method": "sweep", "holes": "background"}),
    ("sweep, stretch", {"method": "sweep", "holes": "stretch"}),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="384x216")
    parser.add_argument("--scenes", default="layers,text,smooth")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    profile = load_profile("default").with_panel_size(width, height)
    geometry = LensGeometry.from_profile(profile)
    positions = [(v, float(s)) for v, s in enumerate(camera_positions(VIEWS)) if s != 0.0]
    with Renderer() as renderer:
        print(
            f"GL renderer: {renderer.gl_renderer}; {width}x{height}, {VIEWS} views, "
            f"D = {DISPARITY} px, c = {CONVERGENCE}"
        )
        print("| scene | depth | method, holes | PSNR all | PSNR visible | SSIM all | panel PSNR |")
        print("|---|---|---|---|---|---|---|")
        for name in args.scenes.split(","):
            scene = make_scene(name, width, height)
            color, sharp = scene.frame()
            samples = {v: scene.view_sample(s, DISPARITY, CONVERGENCE) for v, s in positions}
            exact = np.stack(
                [scene.view(float(s), DISPARITY, CONVERGENCE)[0] for s in camera_positions(VIEWS)]
            )
            reference_panel = weave(exact, geometry)
            blurred = blurred_depth(sharp, 1.5)
            depths = [
                ("sharp", sharp),
                ("blurred", blurred),
                ("blurred, aligned", align_depth_edges(blurred, color)),
            ]
            for depth_label, nearness in depths:
                frame = Frame(color, nearness)
                for label, options in VARIANTS:
                    settings = SynthesisSettings(
                        views=VIEWS, max_disparity=DISPARITY, convergence=CONVERGENCE, **options
                    )  # type: ignore[arg-type]
                    panel = renderer.render(frame, profile, settings, bit_depth=32).panel
                    cells = ["", "", ""]
                    if options["method"] != "direct":
                        views = renderer.render_views(frame, settings)
                        every = [
                            psnr(views[v], samples[v].color, samples[v].in_frame)
                            for v, _ in positions
                        ]
                        visible = [
                            psnr(
                                views[v], samples[v].color, samples[v].visible & samples[v].in_frame
                            )
                            for v, _ in positions
                        ]
                        structure = [ssim(views[v], samples[v].color) for v, _ in positions]
                        cells = [
                            f"{np.mean(every):.2f}",
                            f"{np.mean(visible):.2f}",
                            f"{np.mean(structure):.4f}",
                        ]
                    print(
                        f"| {name} | {depth_label} | {label} | "
                        + " | ".join(cells)
                        + f" | {psnr(panel, reference_panel):.2f} |",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
