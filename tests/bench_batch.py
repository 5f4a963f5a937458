"""Batch throughput against the codec floor, measured in one run.

    python tests/bench_batch.py [--frames 24] [--size 1920x1080] [--json]

The floor is what the same job costs with no rendering at all: decode every
colour and depth PNG and encode one panel-sized PNG per frame, with the same
threads as ``lentimux batch`` (2 readers, 2 writers) and the same PNG
settings. ``lentimux batch`` is then timed as a user runs it (a process,
PNG in, PNG panel out, default profile). ratio = batch fps / floor fps.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from renderer import io  # noqa: E402
from renderer.context import create_context  # noqa: E402


def codec_floor(source: Path, frames: int, panel_shape: tuple[int, int, int]) -> float:
    """Seconds to decode all inputs and encode one panel-sized output per frame."""
    import numpy as np

    panel = io.read_color(source / "color_0001.png")
    panel = np.resize(panel, panel_shape).astype(np.uint8)  # realistic content, the panel's size
    out = Path(tempfile.mkdtemp(prefix="lentimux-floor-"))

    def decode(number: int) -> None:
        io.read_color(source / f"color_{number:04d}.png")
        io.read_depth(source / f"depth_{number:04d}.png")

    def encode(number: int) -> None:
        io.write_image(out / f"panel_{number:04d}.png", panel)

    start = time.perf_counter()
    with ThreadPoolExecutor(2) as readers, ThreadPoolExecutor(2) as writers:
        decoded = [readers.submit(decode, n) for n in range(1, frames + 1)]
        encoded = []
        for number, future in enumerate(decoded, 1):
            future.result()
            encoded.append(writers.submit(encode, number))
        for future in encoded:
            future.result()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--size", default="1920x1080")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))
    ctx = create_context()
    renderer = ctx.info["GL_RENDERER"]
    ctx.release()
    with tempfile.TemporaryDirectory(prefix="lentimux-bench-") as scratch:
        source, out = Path(scratch) / "src", Path(scratch) / "out"
        out.mkdir()
        cli = [sys.executable, "-m", "server.cli"]
        subprocess.run(
            [*cli, "sample", "--frames", str(args.frames), "--size", args.size, str(source)],
            cwd=REPO,
            check=True,
            capture_output=True,
        )
        floor = codec_floor(source, args.frames, (1080, 1920, 3))
        start = time.perf_counter()
        subprocess.run(
            [
                *cli,
                "batch",
                "--color",
                str(source / "color_%04d.png"),
                "--depth",
                str(source / "depth_%04d.png"),
                "-o",
                str(out / "panel_%04d.png"),
                "--quiet",
            ],
            cwd=REPO,
            check=True,
            capture_output=True,
        )
        batch = time.perf_counter() - start
    report = {
        "gl_renderer": renderer,
        "frames": args.frames,
        "size": args.size,
        "floor_fps": round(args.frames / floor, 2),
        "batch_fps": round(args.frames / batch, 2),
        "ratio": round(floor / batch, 3),
        "note": "batch time includes process start-up and the GL context",
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"GL renderer: {renderer}")
        print(f"{args.frames} frames {args.size} PNG in -> 1920x1080 PNG panel out")
        print(
            f"codec floor: {report['floor_fps']} frames/s; lentimux batch: {report['batch_fps']} frames/s; "
            f"ratio {report['ratio']:.0%}"
        )


if __name__ == "__main__":
    main()
