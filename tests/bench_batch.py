"""Batch throughput against the codec floor, measured in one run.

    python tests/bench_batch.py [--frames 24] [--size 1920x1080] [--repeat 1] [--method M]
                                [--depth-steady N] [--json]

The floor is what the same job costs with no rendering at all: decode every
colour and depth PNG and encode one panel PNG per frame, with the same
threads as ``lentimux batch`` (2 readers, 2 writers) and the same PNG
settings (``io.write_image``). The panel it encodes is a real woven panel of
the sequence (made once by ``lentimux render`` before the clock starts): a
woven panel costs about twice as much to encode as a photo of the same
size, so encoding the colour image instead would flatter the floor.
``lentimux batch`` is then timed as a user runs it (a process, PNG in, PNG
panel out, default profile). ratio = batch fps / floor fps, with the batch
timed from process start (``batch_fps``) and by its own summary, which leaves
out interpreter start-up (``batch_fps_own``). ``--repeat`` measures floor and
batch alternately that many times and reports every run and the spread.
``--depth-steady N`` times the batch with steadied depth (and, in the same
rounds, without it: ``plain_fps``), to give what steadying costs.
"""

from __future__ import annotations

import argparse
import json
import re
import resource
import statistics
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


def codec_floor(source: Path, frames: int, panel_path: Path, out: Path) -> float:
    """Seconds to decode all inputs and encode one panel (``panel_path``'s pixels) per frame."""
    panel = io.read_color(panel_path)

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


def _cpu(who: int) -> float:
    usage = resource.getrusage(who)
    return usage.ru_utime + usage.ru_stime


def run_batch(
    cli: list[str], source: Path, out: Path, method: str = "raymarch", *extra: str
) -> tuple[float, float, float]:
    """Process seconds, the batch's own seconds (its summary) and CPU seconds of one batch."""
    cpu = _cpu(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(
        [
            *cli,
            "batch",
            "--color",
            str(source / "color_%04d.png"),
            "--depth",
            str(source / "depth_%04d.png"),
            "-o",
            str(out / "panel_%04d.png"),
            "--method",
            method,
            *extra,
        ],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    )
    seconds = time.perf_counter() - start
    own = re.search(r"done, .* in ([0-9.]+) s \(", done.stderr)
    return seconds, float(own.group(1)) if own else seconds, _cpu(resource.RUSAGE_CHILDREN) - cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--size", default="1920x1080")
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--method", default="raymarch", help="the batch's --method")
    parser.add_argument("--depth-steady", type=int, default=0, help="the batch's --depth-steady")
    args = parser.parse_args()
    ctx = create_context()
    renderer = ctx.info["GL_RENDERER"]
    ctx.release()
    runs = []
    with tempfile.TemporaryDirectory(prefix="lentimux-bench-") as scratch:
        source, out, floor_out = (Path(scratch) / name for name in ("src", "out", "floor"))
        out.mkdir()
        floor_out.mkdir()
        cli = [sys.executable, "-m", "server.cli"]
        subprocess.run(
            [*cli, "sample", "--frames", str(args.frames), "--size", args.size, str(source)],
            cwd=REPO,
            check=True,
            capture_output=True,
        )
        panel = Path(scratch) / "panel.png"
        subprocess.run(
            [
                *cli,
                "render",
                "--color",
                str(source / "color_0001.png"),
                "--depth",
                str(source / "depth_0001.png"),
                "-o",
                str(panel),
            ],
            cwd=REPO,
            check=True,
            capture_output=True,
        )
        for _ in range(args.repeat):
            floor_cpu = _cpu(resource.RUSAGE_SELF)
            floor = codec_floor(source, args.frames, panel, floor_out)
            floor_cpu = _cpu(resource.RUSAGE_SELF) - floor_cpu
            steady = ("--depth-steady", str(args.depth_steady)) if args.depth_steady else ()
            plain: dict[str, float] = {}
            if steady:  # the same job without it, in the same round
                for leftover in out.iterdir():
                    leftover.unlink()
                seconds, _, cpu = run_batch(cli, source, out, args.method)
                plain = {
                    "plain_fps": round(args.frames / seconds, 2),
                    "plain_cpu_ms": round(1000 * cpu / args.frames),
                }
            for leftover in out.iterdir():  # a rerun over finished outputs would skip them all
                leftover.unlink()
            batch, own, batch_cpu = run_batch(cli, source, out, args.method, *steady)
            runs.append(
                {
                    **plain,
                    "floor_fps": round(args.frames / floor, 2),
                    "batch_fps": round(args.frames / batch, 2),
                    "batch_fps_own": round(args.frames / own, 2),
                    "ratio": round(floor / batch, 3),
                    "ratio_own": round(floor / own, 3),
                    # CPU per frame, all threads: on a machine whose cores are all
                    # busy (llvmpipe), fps follows cores / CPU per frame.
                    "floor_cpu_ms": round(1000 * floor_cpu / args.frames),
                    "batch_cpu_ms": round(1000 * batch_cpu / args.frames),
                    "floor_cores_busy": round(floor_cpu / floor, 2),
                    "batch_cores_busy": round(batch_cpu / batch, 2),
                }
            )
    ratios = [run["ratio"] for run in runs]
    report = {
        "gl_renderer": renderer,
        "frames": args.frames,
        "size": args.size,
        "runs": runs,
        "ratio_median": round(statistics.median(ratios), 3),
        "ratio_range": [min(ratios), max(ratios)],
        "note": "batch_fps includes process start-up; batch_fps_own is the batch's own summary",
        "method": args.method,
        "depth_steady": args.depth_steady,
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"GL renderer: {renderer}")
        steadied = f", --depth-steady {args.depth_steady}" if args.depth_steady else ""
        print(
            f"{args.frames} frames {args.size} PNG in -> PNG panel out, --method {args.method}"
            + steadied
        )
        for run in runs:
            if "plain_fps" in run:
                print(
                    f"without --depth-steady: {run['plain_fps']} frames/s, CPU per frame "
                    f"{run['plain_cpu_ms']} ms"
                )
            print(
                f"codec floor: {run['floor_fps']} frames/s; lentimux batch: {run['batch_fps']} "
                f"frames/s ({run['batch_fps_own']} by its own summary); ratio {run['ratio']:.0%} "
                f"({run['ratio_own']:.0%}); CPU per frame {run['floor_cpu_ms']} ms floor, "
                f"{run['batch_cpu_ms']} ms batch; cores busy {run['floor_cores_busy']} floor, "
                f"{run['batch_cores_busy']} batch"
            )
        if len(runs) > 1:
            print(
                f"ratio median {report['ratio_median']:.0%}, "
                f"range {min(ratios):.0%}-{max(ratios):.0%}"
            )


if __name__ == "__main__":
    main()
