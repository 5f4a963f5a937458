"""What ``lentimux batch --depth-steady`` does to flickering depth: the README's tables.

    python tests/bench_steady.py [--frames 48] [--size 480x270]

Depth: the sample sequence (true parallax motion, ``lentimux sample``'s frames) with
its depth given a flicker, each frame offset by a normal draw of 0.02 nearness and
each pixel by one of 0.01; per reach N, averaged over the frames: the RMS error
against the true depth, the mean change from one frame to the next where the true
depth holds still, and the share of pixels more than 0.1 off the truth.

Panel: a still frame of the ``layers`` scene (960x540) with the same flicker, ten
frames rendered with the default profile (1920x1080, 9 views) by the real renderer:
the mean change of the panel from one frame to the next (8-bit codes, every one of
them flicker) and the share of subpixels changing by more than 8 codes, and the
mean difference from the panel of the true depth.

The ground truth comes from renderer.scenes, the filter from renderer.temporal.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from renderer.frame import Frame  # noqa: E402
from renderer.loading import LoadedFrame  # noqa: E402
from renderer.pipeline import Renderer  # noqa: E402
from renderer.profiles import load_profile  # noqa: E402
from renderer.scenes import make_scene  # noqa: E402
from renderer.temporal import steady_frame  # noqa: E402
from renderer.views import SynthesisSettings  # noqa: E402
from server.batch import synthetic_frame_arrays  # noqa: E402

REACHES = (0, 1, 2, 4)
FRAME_OFFSET, PIXEL_NOISE = 0.02, 0.01  # the flicker: nearness, standard deviations
PANEL_FRAMES = 10


def flickered(truths: list[np.ndarray], rng: np.random.Generator) -> list[np.ndarray]:
    return [
        (truth + rng.normal(0.0, FRAME_OFFSET) + rng.normal(0.0, PIXEL_NOISE, truth.shape))
        .clip(0.0, 1.0)
        .astype(np.float32)
        for truth in truths
    ]


def steadied(colours: list[np.ndarray], depths: list[np.ndarray], reach: int) -> list[np.ndarray]:
    """Each frame's depth as ``batch --depth-steady reach`` makes it (one scene)."""
    frames = [LoadedFrame(Frame(c, d)) for c, d in zip(colours, depths, strict=True)]
    return [
        steady_frame(
            frames[max(0, i - reach) : i + reach + 1], i - max(0, i - reach)
        ).frame.nearness
        for i in range(len(frames))
    ]


def to_codes(color: np.ndarray) -> np.ndarray:
    return (np.clip(color, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def depth_table(count: int, width: int, height: int) -> None:
    arrays = list(synthetic_frame_arrays(count, width, height))
    colours = [to_codes(color) for color, _ in arrays]
    truths = [nearness for _, nearness in arrays]
    noisy = flickered(truths, np.random.default_rng(5))
    print(f"Depth: the sample sequence, {count} frames of {width}x{height}, flickering depth")
    print("| --depth-steady | RMS error | frame-to-frame change where still | > 0.1 off |")
    print("|---|---|---|---|")
    for reach in REACHES:
        depths = steadied(colours, noisy, reach) if reach else noisy
        error = np.mean(
            [np.sqrt(np.nanmean((d - t) ** 2)) for d, t in zip(depths, truths, strict=True)]
        )
        changes = []
        for i in range(1, count):
            still = np.abs(truths[i] - truths[i - 1]) < 1e-4
            changes.append(np.nanmean(np.abs(depths[i] - depths[i - 1])[still]))
        off = np.mean(
            [
                np.mean(np.abs(d - t)[np.isfinite(t)] > 0.1)
                for d, t in zip(depths, truths, strict=True)
            ]
        )
        print(f"| {reach} | {error:.4f} | {np.mean(changes):.4f} | {100 * off:.3f} % |")


def panel_table() -> None:
    sample = make_scene("layers", 960, 540).view_sample(0.0, 24.0, 0.5)
    colour = to_codes(sample.color)
    noisy = flickered(
        [sample.nearness.astype(np.float32)] * PANEL_FRAMES, np.random.default_rng(11)
    )
    profile = load_profile("default")
    settings = SynthesisSettings(
        views=profile.views.count,
        max_disparity=profile.depth.max_disparity,
        convergence=profile.depth.convergence,
    )
    with Renderer() as renderer:

        def panel(depth: np.ndarray) -> np.ndarray:
            result = renderer.render(Frame(colour, depth), profile, settings)
            assert result.panel is not None
            return result.panel.astype(np.int16)

        print(
            f"\nPanel: a still 960x540 frame, {PANEL_FRAMES} frames of flickering depth, "
            f"default profile; GL renderer: {renderer.gl_renderer}"
        )
        print(
            "| --depth-steady | mean change, codes | subpixels changing > 8 codes | off the true depth's panel, codes |"
        )
        print("|---|---|---|---|")
        truth = panel(sample.nearness.astype(np.float32))
        for reach in REACHES:
            depths = steadied([colour] * PANEL_FRAMES, noisy, reach) if reach else noisy
            panels = [panel(depth) for depth in depths]
            pairs = list(zip(panels, panels[1:], strict=False))
            change = np.mean([np.mean(np.abs(a - b)) for a, b in pairs])
            large = np.mean([np.mean(np.abs(a - b) > 8) for a, b in pairs])
            off = np.mean([np.mean(np.abs(p - truth)) for p in panels])
            print(f"| {reach} | {change:.2f} | {100 * large:.1f} % | {off:.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=48)
    parser.add_argument("--size", default="480x270")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    depth_table(args.frames, width, height)
    panel_table()


if __name__ == "__main__":
    main()
