"""Benchmark of the HTTP service against the same pipeline called in-process.

    python tests/bench_server.py [--frames N] [--json]

Starts ``lentimux serve`` on a free loopback port, makes a 1920x1080 frame of
the ``layers`` scene (8-bit PNG colour, 16-bit PNG depth) and times
``POST /v1/render`` -> PNG panel image (default profile) with 1 and with 4
concurrent clients: latency p50/p95, throughput, and the server's own split
from the ``X-Lentimux-{Upload,Decode,Queue,Render,Encode}-Ms`` headers (upload and decode
taken together). Then it runs
the same steps in this process (``io.read_color`` + ``io.read_depth`` +
``frame_from_arrays``, ``Renderer.render``, ``io.write_image`` to PNG),
alternating frame by frame with the 1-client HTTP run so both see the same
background load, and gives the overhead of the service as a ratio. Figures from llvmpipe and
from a GPU are not comparable: the GL renderer string is printed with them.

A script, not a test: pytest does not collect it (no ``test_`` prefix).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import httpx2 as httpx  # noqa: E402  (the dev extra's HTTP client)

from renderer import io as rio  # noqa: E402

WIDTH, HEIGHT = 1920, 1080
STAGES = ("decode", "queue", "render", "encode")
READY_TIMEOUT_S = 120.0
REQUEST_TIMEOUT = httpx.Timeout(300.0, connect=10.0)


# --------------------------------------------------------------------------- helpers


def percentile(values: list[float], q: float) -> float:
    """Linear-interpolated percentile ``q`` (0..100) of ``values``."""
    ordered = sorted(values)
    if not ordered:
        return float("nan")
    position = (len(ordered) - 1) * q / 100.0
    low = int(position)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (position - low)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def make_inputs(directory: Path) -> tuple[Path, Path]:
    from renderer.scenes import make_scene

    color, nearness = make_scene("layers", WIDTH, HEIGHT).frame()
    color_path = rio.write_image(directory / "color.png", color, 8)
    depth_path = rio.write_image(directory / "depth.png", nearness, 16)
    return color_path, depth_path


class Server:
    """``lentimux serve`` in a child process, stopped with SIGTERM (then kill)."""

    def __init__(self, directory: Path) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log_path = directory / "server.log"
        env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
        }
        command = [sys.executable, "-m", "server.cli", "serve", "--host", "127.0.0.1"]
        command += ["--port", str(self.port), "--profiles-dir", str(directory / "profiles")]
        with self.log_path.open("wb") as sink:
            self.process = subprocess.Popen(
                command, cwd=REPO, env=env, stdout=sink, stderr=subprocess.STDOUT
            )

    def wait_ready(self) -> dict[str, Any]:
        deadline = time.monotonic() + READY_TIMEOUT_S
        with httpx.Client(base_url=self.url, timeout=2.0) as client:
            while time.monotonic() < deadline:
                if self.process.poll() is not None:
                    raise RuntimeError(f"server exited:\n{self.log_path.read_text()}")
                try:
                    ready = client.get("/readyz")
                    if ready.status_code == 200:
                        return dict(ready.json())
                except httpx.TransportError:
                    pass
                time.sleep(0.2)
        raise RuntimeError(f"server not ready after {READY_TIMEOUT_S:.0f} s")

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=10)


# --------------------------------------------------------------------------- the service


def post_frame(
    client: httpx.Client, color: bytes, depth: bytes
) -> tuple[float, dict[str, float], int]:
    """One render, retried on 503; (seconds of the successful attempt, server stage ms, 503s)."""
    rejected = 0
    while True:
        files = {
            "color": ("color.png", color, "image/png"),
            "depth": ("depth.png", depth, "image/png"),
        }
        began = time.perf_counter()
        response = client.post("/v1/render", files=files, data={"output": "panel", "format": "png"})
        seconds = time.perf_counter() - began
        if response.status_code == 503:
            rejected += 1
            time.sleep(min(float(response.headers.get("retry-after", "1")), 1.0) / 10)
            continue
        if response.status_code != 200:
            raise RuntimeError(f"render failed: {response.status_code} {response.text[:300]}")
        if not response.content.startswith(b"\x89PNG"):
            raise RuntimeError("the answer is not a PNG")
        stages = {s: float(response.headers[f"x-lentimux-{s}-ms"]) for s in STAGES}
        # The body's reading counted with its decoding, as the in-process column has it.
        stages["decode"] += float(response.headers["x-lentimux-upload-ms"])
        return seconds, stages, rejected


def bench_service(
    url: str, color: bytes, depth: bytes, clients: int, frames: int
) -> dict[str, Any]:
    per_client = [frames] * clients  # every client sends ``frames`` frames
    barrier = threading.Barrier(clients + 1)  # the clients and the clock

    def worker(count: int) -> list[tuple[float, dict[str, float], int]]:
        with httpx.Client(base_url=url, timeout=REQUEST_TIMEOUT) as client:
            post_frame(client, color, depth)  # warm-up: connection, first-use allocations
            barrier.wait()
            return [post_frame(client, color, depth) for _ in range(count)]

    with ThreadPoolExecutor(clients) as pool:
        futures = [pool.submit(worker, count) for count in per_client]
        barrier.wait(timeout=READY_TIMEOUT_S)  # every client has had its warm-up frame
        began = time.perf_counter()
        results = [item for future in futures for item in future.result()]
        wall = time.perf_counter() - began
    latencies = [seconds * 1000 for seconds, _, _ in results]
    return {
        "clients": clients,
        "frames": len(results),
        "p50_ms": percentile(latencies, 50),
        "p95_ms": percentile(latencies, 95),
        "throughput_fps": len(results) / wall,
        "rejected_503": sum(rejected for _, _, rejected in results),
        "server_ms": {
            stage: statistics.median(stages[stage] for _, stages, _ in results) for stage in STAGES
        },
    }


# --------------------------------------------------------------------------- in-process


class InProcess:
    """The service's steps without the service: read the files, render, write a PNG."""

    def __init__(self, color_path: Path, depth_path: Path) -> None:
        from renderer.pipeline import Renderer
        from renderer.profiles import load_profile
        from server.options import parse_options

        self.color_path, self.depth_path = color_path, depth_path
        self.options = parse_options({})  # what a request without option fields gets
        self.profile = load_profile(self.options.profile)
        self.spec = self.options.depth_spec(self.profile)
        self.renderer = Renderer()
        self.scratch = tempfile.TemporaryDirectory(prefix="lentimux-bench-")
        self.views = 0

    def frame(self) -> dict[str, float]:
        from renderer.loading import frame_from_arrays

        t0 = time.perf_counter()
        color, depth = rio.read_color(self.color_path), rio.read_depth(self.depth_path)
        loaded = frame_from_arrays(color, depth, self.spec)
        synthesis = self.options.synthesis(self.profile, loaded)
        t1 = time.perf_counter()
        result = self.renderer.render(
            loaded.frame, self.profile, synthesis, panel=True, timed=False
        )
        t2 = time.perf_counter()
        assert result.panel is not None
        out = Path(self.scratch.name) / "panel.png"
        rio.write_image(out, result.panel, None)
        out.read_bytes()
        t3 = time.perf_counter()
        self.views = synthesis.views
        seconds = {"decode": t1 - t0, "render": t2 - t1, "encode": t3 - t2, "total": t3 - t0}
        return {name: value * 1000 for name, value in seconds.items()}

    def close(self) -> None:
        self.renderer.close()
        self.scratch.cleanup()


def bench_paired(
    url: str, color: bytes, depth: bytes, local: InProcess, frames: int
) -> tuple[dict[str, Any], dict[str, Any], float]:
    """One client, each HTTP frame followed by the same frame in-process.

    Alternating keeps both paths under the same background load (shared
    machines drift); the overhead is the median of the per-frame ratios.
    """
    http: list[tuple[float, dict[str, float], int]] = []
    mine: list[dict[str, float]] = []
    with httpx.Client(base_url=url, timeout=REQUEST_TIMEOUT) as client:
        for index in range(frames + 1):  # frame 0 warms both up (shaders, textures, sockets)
            answer, timings = post_frame(client, color, depth), local.frame()
            if index:
                http.append(answer)
                mine.append(timings)
    latencies = [seconds * 1000 for seconds, _, _ in http]
    totals = [timings["total"] for timings in mine]
    service = {
        "clients": 1,
        "frames": frames,
        "p50_ms": percentile(latencies, 50),
        "p95_ms": percentile(latencies, 95),
        "throughput_fps": 1000.0 / statistics.mean(latencies),
        "rejected_503": sum(rejected for _, _, rejected in http),
        "server_ms": {
            stage: statistics.median(stages[stage] for _, stages, _ in http) for stage in STAGES
        },
    }
    in_process = {
        "frames": frames,
        "gl_renderer": local.renderer.gl_renderer,
        "views": local.views,
        "profile": local.profile.name,
        "ms": {name: statistics.median(t[name] for t in mine) for name in mine[0]},
        "p95_total_ms": percentile(totals, 95),
        "throughput_fps": 1000.0 / statistics.mean(totals),
    }
    ratio = statistics.median(a / b for a, b in zip(latencies, totals, strict=True))
    return service, in_process, ratio


# --------------------------------------------------------------------------- report


def run(frames: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="lentimux-bench-") as scratch:
        directory = Path(scratch)
        color_path, depth_path = make_inputs(directory)
        color, depth = color_path.read_bytes(), depth_path.read_bytes()
        server = Server(directory)
        local = InProcess(color_path, depth_path)
        try:
            ready = server.wait_ready()
            single, in_process, ratio = bench_paired(server.url, color, depth, local, frames)
            four = bench_service(server.url, color, depth, 4, frames)
        finally:
            server.stop()
            local.close()
    return {
        "size": f"{WIDTH}x{HEIGHT}",
        "upload_bytes": {"color": len(color), "depth": len(depth)},
        "gl_renderer_server": ready.get("gl_renderer", ""),
        "gl_renderer_in_process": in_process["gl_renderer"],
        "cpu_count": os.cpu_count(),
        "load_average": os.getloadavg(),
        "service": [single, four],
        "in_process": in_process,
        "overhead_ratio": ratio,
        "throughput_ratio_4_clients": four["throughput_fps"] / in_process["throughput_fps"],
    }


def print_table(report: dict[str, Any]) -> None:
    local = report["in_process"]
    print(f"lentimux service benchmark: {report['size']} layers frame -> PNG panel")
    print(f"  profile {local['profile']}, {local['views']} views, {report['cpu_count']} CPUs")
    print(f"  GL renderer (server):     {report['gl_renderer_server']}")
    print(f"  GL renderer (in-process): {report['gl_renderer_in_process']}")
    up = report["upload_bytes"]
    print(f"  upload: colour {up['color'] / 1e6:.2f} MB, depth {up['depth'] / 1e6:.2f} MB")
    print()
    header = (
        f"{'path':<16}{'frames':>7}{'p50 ms':>9}{'p95 ms':>9}{'frames/s':>10}"
        f"{'decode':>9}{'queue':>8}{'render':>9}{'encode':>9}{'503s':>6}"
    )
    print(header)
    print("-" * len(header))
    for row in report["service"]:
        ms = row["server_ms"]
        print(
            f"{'HTTP, ' + str(row['clients']) + ' client' + ('s' if row['clients'] > 1 else ''):<16}"
            f"{row['frames']:>7}{row['p50_ms']:>9.1f}{row['p95_ms']:>9.1f}"
            f"{row['throughput_fps']:>10.2f}{ms['decode']:>9.1f}{ms['queue']:>8.1f}"
            f"{ms['render']:>9.1f}{ms['encode']:>9.1f}{row['rejected_503']:>6}"
        )
    ms = local["ms"]
    print(
        f"{'in-process':<16}{local['frames']:>7}{ms['total']:>9.1f}{local['p95_total_ms']:>9.1f}"
        f"{local['throughput_fps']:>10.2f}{ms['decode']:>9.1f}{'-':>8}{ms['render']:>9.1f}"
        f"{ms['encode']:>9.1f}{'-':>6}"
    )
    print()
    print("stage columns: medians; for HTTP as the server reports them (X-Lentimux-*-Ms).")
    print(
        f"service overhead, 1 client: latency / in-process = {report['overhead_ratio']:.2f}x"
        " (median of per-frame ratios, frames alternating);"
        f" 4-client throughput / in-process = {report['throughput_ratio_4_clients']:.2f}x"
    )
    load = ", ".join(f"{value:.2f}" for value in report["load_average"])
    print(f"load average at the end: {load} (figures from a busy machine are noisy)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--frames",
        type=int,
        default=20,
        help="timed frames per client, and in-process (default 20, as the README's table)",
    )
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    args = parser.parse_args(argv)
    if args.frames < 1:
        parser.error("--frames must be at least 1")
    report = run(args.frames)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print_table(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
