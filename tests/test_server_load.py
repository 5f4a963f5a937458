"""A real ``lentimux serve`` process under concurrent load.

8 clients x 25 requests, twice, against a server with a render queue of 4.
Every request sends its own frame: a solid colour that encodes the request's
id, with constant nearness at the convergence plane, so every view (and so
the woven panel image) is that colour. The test checks that each answer is
200 or 503 (with Retry-After), that some are 200, that every 200 carries the
colour of its own request (no answers mixed up between concurrent requests),
that the server logged no traceback, and that its resident memory does not
keep growing from the first round to the second.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx2 as httpx  # the HTTP client of the dev extra (as TestClient uses)
import numpy as np
import psutil
import pytest

from renderer import io as rio

pytestmark = pytest.mark.gpu

REPO = Path(__file__).resolve().parents[1]
CLIENTS, PER_CLIENT = 8, 25
QUEUE_SIZE = 4
W, H = 96, 54
SMALL_PROFILE = {"panel": {"width": 320, "height": 180}, "views": {"count": 4}}
CONVERGENCE = 0.5  # the small profile's default; also sent explicitly
READY_TIMEOUT_S = 60.0
REQUEST_TIMEOUT = httpx.Timeout(30.0, connect=5.0)
ROUND_BUDGET_S = 40.0  # bounds the wait for a round (it takes a few seconds on 2 cores)
RSS_SLACK_BYTES = 30 * 1024 * 1024
RSS_SLACK_RATIO = 0.20


@dataclass
class Server:
    process: subprocess.Popen[bytes]
    url: str
    log: Path

    def log_text(self) -> str:
        return self.log.read_text(errors="replace")


def stop(process: subprocess.Popen[bytes]) -> None:
    """SIGTERM (uvicorn shuts down gracefully, the lifespan stops the worker), then kill."""
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=10)


@pytest.fixture
def server(tmp_path: Path) -> Iterator[Server]:
    with running_server(tmp_path) as started:
        yield started


@contextmanager
def running_server(tmp_path: Path, **settings: str) -> Iterator[Server]:
    """A ``lentimux serve`` process, ready; ``settings`` are LENTIMUX_* variables. On a
    port of the system's choosing, read from its log: a port chosen here and then
    bound by the server could be taken in between, by another server the test would
    then talk to."""
    log = tmp_path / "server.log"
    env = {
        **os.environ,
        "LENTIMUX_QUEUE_SIZE": str(QUEUE_SIZE),
        **{f"LENTIMUX_{name.upper()}": value for name, value in settings.items()},
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
    }
    command = [sys.executable, "-m", "server.cli", "serve", "--host", "127.0.0.1"]
    command += ["--port", "0", "--profiles-dir", str(tmp_path / "profiles")]
    with log.open("wb") as sink:
        process = subprocess.Popen(
            command, cwd=REPO, env=env, stdout=sink, stderr=subprocess.STDOUT
        )
    try:
        deadline = time.monotonic() + READY_TIMEOUT_S
        url = bound_url(process, log, deadline)
        wait_ready(process, url, log, deadline)
        yield Server(process, url, log)
    finally:
        stop(process)


def bound_url(process: subprocess.Popen[bytes], log: Path, deadline: float) -> str:
    """The address the server listens on, once uvicorn has logged it."""
    while time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail(f"server exited with {process.returncode}:\n{log.read_text()}")
        bound = re.search(r"Uvicorn running on (http://127\.0\.0\.1:\d+)", log.read_text())
        if bound:
            return bound.group(1)
        time.sleep(0.1)
    pytest.fail(f"server not listening after {READY_TIMEOUT_S:.0f} s:\n{log.read_text()}")


def wait_ready(process: subprocess.Popen[bytes], url: str, log: Path, deadline: float) -> None:
    with httpx.Client(base_url=url, timeout=2.0) as client:
        while time.monotonic() < deadline:
            if process.poll() is not None:
                pytest.fail(f"server exited with {process.returncode}:\n{log.read_text()}")
            try:
                if client.get("/readyz").status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.2)
    pytest.fail(f"server not ready after {READY_TIMEOUT_S:.0f} s:\n{log.read_text()}")


# --------------------------------------------------------------------------- frames


def colour_of(request_id: int) -> tuple[int, int, int]:
    """A distinct 8-bit colour per request id (0..511): 8 levels 36 apart per channel."""
    assert 0 <= request_id < 512
    return 36 * (request_id % 8), 36 * (request_id // 8 % 8), 36 * (request_id // 64)


def encode_png(directory: Path, name: str, array: np.ndarray, bits: int) -> bytes:
    return rio.write_image(directory / name, array, bits).read_bytes()


def make_frames(ids: range) -> tuple[dict[int, bytes], bytes]:
    """Colour PNG per id, and the one depth PNG they share (nearness = convergence)."""
    with tempfile.TemporaryDirectory(prefix="lentimux-load-") as scratch:
        directory = Path(scratch)
        colours = {
            i: encode_png(directory, f"c{i}.png", np.full((H, W, 3), colour_of(i), np.uint8), 8)
            for i in ids
        }
        depth = encode_png(directory, "d.png", np.full((H, W), CONVERGENCE, np.float32), 16)
    return colours, depth


def blocker_and_small_frames() -> tuple[bytes, bytes, bytes, bytes]:
    """PNG colour and depth of a 960x540 frame (a mesh of many views of it keeps the
    worker busy for seconds on llvmpipe) and of a small one that queues behind it."""
    with tempfile.TemporaryDirectory(prefix="lentimux-load-") as scratch:
        directory = Path(scratch)
        big = encode_png(directory, "big.png", np.full((540, 960, 3), 120, np.uint8), 8)
        depth_big = encode_png(directory, "db.png", np.full((540, 960), 0.5, np.float32), 16)
        small = encode_png(directory, "small.png", np.full((H, W, 3), 60, np.uint8), 8)
        depth_small = encode_png(directory, "ds.png", np.full((H, W), 0.5, np.float32), 16)
    return big, depth_big, small, depth_small


_FIRST_PART = b'--XYZ\r\nContent-Disposition: form-data; name="color"; filename="c.png"\r\n\r\n'
HALF_UPLOAD = (
    "POST /v1/render HTTP/1.1\r\nHost: 127.0.0.1\r\n"
    "Content-Type: multipart/form-data; boundary=XYZ\r\n"
    f"Content-Length: {len(_FIRST_PART) + 10_000}\r\n\r\n"
).encode() + _FIRST_PART
"""A render request's head and the start of its body, 10 000 bytes short of the length
it declares: what a client that stops mid-upload has sent."""


def decode_png(data: bytes) -> np.ndarray:
    with tempfile.TemporaryDirectory(prefix="lentimux-load-") as scratch:
        path = Path(scratch) / "answer.png"
        path.write_bytes(data)
        return rio.read_color(path)


# --------------------------------------------------------------------------- load


@dataclass
class Outcome:
    request_id: int
    status: int
    problem: str | None = None  # set when the answer breaks a rule


def check(request_id: int, response: httpx.Response) -> Outcome:
    status = response.status_code
    if status == 503:
        retry = response.headers.get("retry-after", "")
        body = response.json()
        if not retry.isdigit() or not body.get("error") or not body.get("detail"):
            return Outcome(request_id, status, f"503 without Retry-After/JSON: {response.text}")
        if body["error"] != "queue_full":  # the load's only 503: others are faults
            return Outcome(request_id, status, f"503 not for a full queue: {response.text}")
        return Outcome(request_id, status)
    if status != 200:
        return Outcome(request_id, status, f"unexpected {status}: {response.text[:300]}")
    if response.headers.get("x-lentimux-profile") != "small":
        return Outcome(request_id, status, f"wrong profile header {response.headers}")
    image = decode_png(response.content)
    if image.shape != (180, 320, 3):
        return Outcome(request_id, status, f"image of shape {image.shape}")
    expected = colour_of(request_id)
    worst = int(np.abs(image.astype(np.int16) - np.array(expected, np.int16)).max())
    if worst > 1:  # colours of different ids are 36 apart
        got = tuple(int(v) for v in image[90, 160])
        return Outcome(request_id, status, f"colour {got} != {expected} (mixed up?)")
    return Outcome(request_id, status)


def run_round(server: Server, ids: range, colours: dict[int, bytes], depth: bytes):
    """CLIENTS threads, each with its own connection, sending PER_CLIENT requests in turn."""
    chunks = [ids[k::CLIENTS] for k in range(CLIENTS)]
    start = threading.Barrier(CLIENTS)

    def client_loop(my_ids: range) -> list[Outcome]:
        outcomes = []
        with httpx.Client(base_url=server.url, timeout=REQUEST_TIMEOUT) as client:
            start.wait(timeout=30)
            for request_id in my_ids:
                files = {
                    "color": (f"c{request_id}.png", colours[request_id], "image/png"),
                    "depth": ("d.png", depth, "image/png"),
                }
                fields = {"profile": "small", "convergence": str(CONVERGENCE)}
                response = client.post("/v1/render", files=files, data=fields)
                outcomes.append(check(request_id, response))
        return outcomes

    began = time.monotonic()
    with ThreadPoolExecutor(CLIENTS) as pool:
        futures = [pool.submit(client_loop, chunk) for chunk in chunks]
        outcomes = [o for f in futures for o in f.result(timeout=ROUND_BUDGET_S * 2)]
    return outcomes, time.monotonic() - began


def test_concurrent_clients_get_their_own_frames_and_memory_stays_flat(server: Server) -> None:
    with httpx.Client(base_url=server.url, timeout=REQUEST_TIMEOUT) as client:
        created = client.put("/v1/profiles/small", json=SMALL_PROFILE)
        assert created.status_code in (200, 201), created.text
    total = CLIENTS * PER_CLIENT
    colours, depth = make_frames(range(2 * total))
    process = psutil.Process(server.process.pid)

    rss: list[int] = []
    statuses: list[Counter[int]] = []
    for round_index in range(2):
        ids = range(round_index * total, (round_index + 1) * total)
        outcomes, _ = run_round(server, ids, colours, depth)
        assert len(outcomes) == total
        problems = [f"#{o.request_id}: {o.problem}" for o in outcomes if o.problem]
        assert not problems, "\n".join(problems[:20])
        statuses.append(Counter(o.status for o in outcomes))
        assert statuses[-1][200] > 0, statuses
        rss.append(process.memory_info().rss)

    assert server.process.poll() is None, server.log_text()
    with httpx.Client(base_url=server.url, timeout=REQUEST_TIMEOUT) as client:
        assert client.get("/readyz").status_code == 200
        metrics = client.get("/metrics").text
    # Every job the worker took rendered, and every 503 the clients saw was counted.
    assert 'lentimux_render_jobs_total{outcome="failed"} 0.0' in metrics, metrics
    counted = [
        float(line.rsplit(" ", 1)[1])
        for line in metrics.splitlines()
        if line.startswith("lentimux_http_requests_total{")
        and 'route="/v1/render"' in line
        and 'status="503"' in line
    ]
    refused = sum(round_statuses[503] for round_statuses in statuses)
    assert sum(counted) == refused, metrics
    grown = rss[1] - rss[0]
    # Shown with -s or on failure: the load the test really made.
    print(f"statuses per round {statuses}; RSS {[f'{r / 2**20:.0f} MiB' for r in rss]}")
    allowed = max(RSS_SLACK_BYTES, int(RSS_SLACK_RATIO * rss[0]))
    assert grown <= allowed, (
        f"RSS grew by {grown / 2**20:.1f} MiB from round 1 ({rss[0] / 2**20:.0f} MiB) "
        f"to round 2 ({rss[1] / 2**20:.0f} MiB); allowed {allowed / 2**20:.0f} MiB; {statuses}"
    )
    assert "Traceback" not in server.log_text(), server.log_text()[-3000:]


def wait_busy(client: httpx.Client, deadline: float) -> None:
    """Until the render worker runs a job (``lentimux_render_busy``)."""
    while "lentimux_render_busy 1.0" not in client.get("/metrics").text:
        assert time.monotonic() < deadline, "the render worker never began the job"
        time.sleep(0.05)


def render_request(files: dict[str, tuple[str, bytes]], fields: dict[str, str]) -> bytes:
    """A whole ``POST /v1/render`` as bytes, for a client that goes away at a moment
    of the test's choosing."""
    parts = [
        f'--XYZ\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n{value}\r\n'.encode()
        for name, value in fields.items()
    ]
    for name, (filename, data) in files.items():
        head = f'--XYZ\r\nContent-Disposition: form-data; name="{name}"; filename="{filename}"'
        parts.append(f"{head}\r\n\r\n".encode() + data + b"\r\n")
    body = b"".join(parts) + b"--XYZ--\r\n"
    return (
        "POST /v1/render HTTP/1.1\r\nHost: 127.0.0.1\r\n"
        "Content-Type: multipart/form-data; boundary=XYZ\r\n"
        f"Content-Length: {len(body)}\r\n\r\n"
    ).encode() + body


def needs_seconds_long_renders(url: str) -> None:
    """Skip where no render lasts long enough to queue behind, leave or time out: a GPU
    draws the blocking meshes of these tests in a blink (they last seconds on llvmpipe,
    which CI runs)."""
    with httpx.Client(base_url=url, timeout=10.0) as client:
        if "llvmpipe" not in client.get("/readyz").json()["gl_renderer"]:
            pytest.skip("the blocking render lasts seconds on llvmpipe only")


def test_a_client_that_gives_up_leaves_no_work_behind(server: Server, tmp_path: Path) -> None:
    """A request whose client leaves while it waits in the queue is dropped, not rendered."""
    needs_seconds_long_renders(server.url)
    big, depth_big, small, depth_small = blocker_and_small_frames()
    # The blocker keeps the one render worker busy for seconds: 16 views, each a mesh of
    # 4 million triangles (the grid at twice the frame), ~5 s on llvmpipe.
    blocker_fields = {"method": "mesh", "views": "16", "grid": "1920x1080"}
    outcome: dict[str, int] = {}

    def block() -> None:
        with httpx.Client(base_url=server.url, timeout=httpx.Timeout(120.0)) as client:
            files = {"color": ("b.png", big), "depth": ("d.png", depth_big)}
            outcome["blocker"] = client.post(
                "/v1/render", files=files, data=blocker_fields
            ).status_code

    thread = threading.Thread(target=block)
    thread.start()
    port = int(server.url.rsplit(":", 1)[1])
    request = render_request({"color": ("s.png", small), "depth": ("d.png", depth_small)}, {})
    with httpx.Client(base_url=server.url, timeout=10.0) as client:
        deadline = time.monotonic() + 30
        wait_busy(client, deadline)  # the blocker is rendering: the next job waits behind it
        with socket.create_connection(("127.0.0.1", port), timeout=15) as connection:
            connection.sendall(request)
            # Gone once its job waits in the queue behind the blocker.
            while "lentimux_queue_depth 1.0" not in client.get("/metrics").text:
                assert time.monotonic() < deadline, "the second request never queued"
                time.sleep(0.05)
    thread.join(120)
    assert outcome.get("blocker") == 200
    # The worker's own count of what it did: the blocker ran, the abandoned job did not.
    skipped = 'lentimux_render_jobs_total{outcome="skipped"} 1.0'
    with httpx.Client(base_url=server.url, timeout=10.0) as client:
        deadline = time.monotonic() + 10
        while skipped not in (metrics := client.get("/metrics").text):
            assert time.monotonic() < deadline, metrics
            time.sleep(0.1)
        assert client.get("/readyz").status_code == 200
    assert 'lentimux_render_jobs_total{outcome="done"} 1.0' in metrics, "only the blocker ran"
    assert 'status="499"' in metrics, "the abandoned request was answered as client-gone"


def test_a_client_gone_mid_upload_is_counted_as_gone(tmp_path: Path) -> None:
    """Half a body, then the connection closed: counted 499 (client gone), not 500."""
    # One place in the queue: a request being read holds it, so /readyz tells when the
    # app is reading the body (and when it has let the request go).
    with (
        running_server(tmp_path, queue_size="1") as server,
        httpx.Client(base_url=server.url, timeout=10.0) as client,
    ):
        port = int(server.url.rsplit(":", 1)[1])
        deadline = time.monotonic() + 60
        for gone in range(1, 4):
            with socket.create_connection(("127.0.0.1", port), timeout=5) as connection:
                connection.sendall(HALF_UPLOAD)
                while client.get("/readyz").status_code != 503:
                    assert time.monotonic() < deadline, "the upload never took its place"
                    time.sleep(0.05)
            while f'status="499"}} {float(gone)}' not in (metrics := client.get("/metrics").text):
                assert time.monotonic() < deadline, metrics
                time.sleep(0.05)
        assert client.get("/readyz").status_code == 200
    counted = [line for line in metrics.splitlines() if 'route="/v1/render"' in line]
    assert any('status="499"' in line and line.endswith(" 3.0") for line in counted), counted
    assert not any('status="500"' in line for line in counted), counted
    left = "POST /v1/render: the client left before its answer (499)"
    assert server.log_text().count(left) == 3, server.log_text()[-3000:]
    assert "rendering on " in server.log_text()  # the GL renderer, named at startup


def test_requests_open_when_the_shutdown_grace_ends_are_answered_503(tmp_path: Path) -> None:
    """SIGTERM with a long render running and a request queued behind it: when the grace
    (LENTIMUX_SHUTDOWN_GRACE_S) ends, both clients get a JSON 503 with Retry-After, not
    uvicorn's bare 500, and the server exits once the render on the GL thread has
    stopped at its next pass."""
    big, depth_big, small, depth_small = blocker_and_small_frames()
    answers: dict[str, httpx.Response] = {}

    def post(name: str, files: dict[str, tuple[str, bytes]], fields: dict[str, str]) -> None:
        with httpx.Client(base_url=server.url, timeout=httpx.Timeout(120.0)) as client:
            answers[name] = client.post("/v1/render", files=files, data=fields)

    with running_server(tmp_path, shutdown_grace_s="1") as server:
        with httpx.Client(base_url=server.url, timeout=10.0) as client:
            gl_renderer = client.get("/readyz").json()["gl_renderer"]
        # The blocker would keep the one render worker busy for seconds: 48 views, each a
        # mesh of 4 million triangles (the grid at twice the frame), ~15 s on llvmpipe; at
        # the frame's own grid it could end within the grace on a quiet machine.
        blocker = threading.Thread(
            target=post,
            args=("blocker", {"color": ("b.png", big), "depth": ("d.png", depth_big)}),
            kwargs={"fields": {"method": "mesh", "views": "48", "grid": "1920x1080"}},
        )
        blocker.start()
        with httpx.Client(base_url=server.url, timeout=10.0) as client:
            wait_busy(client, time.monotonic() + 30)  # the blocker is rendering
        queued = threading.Thread(
            target=post,
            args=("queued", {"color": ("s.png", small), "depth": ("d.png", depth_small)}, {}),
        )
        queued.start()
        # Queued behind the blocker before the signal: a request whose upload the server
        # had not begun to read (the render keeps the process busy) would only be closed.
        deadline = time.monotonic() + 30
        with httpx.Client(base_url=server.url, timeout=10.0) as client:
            while "lentimux_queue_depth 1.0" not in client.get("/metrics").text:
                assert time.monotonic() < deadline, "the second request never queued"
                time.sleep(0.05)
        server.process.send_signal(signal.SIGTERM)
        blocker.join(120)
        queued.join(120)
        server.process.wait(timeout=120)
        log = server.log_text()
    if "llvmpipe" not in gl_renderer and answers["blocker"].status_code == 200:
        # A fast GPU can finish the blocker within the grace: nothing to check there.
        pytest.skip("the GPU finished the blocking job within the shutdown grace")
    for name in ("blocker", "queued"):
        response = answers[name]
        assert response.status_code == 503, (name, response.status_code, response.text)
        assert response.json() == {
            "error": "shutting_down",
            "detail": "the server is shutting down",
        }, name
        assert response.headers["retry-after"] == "5", name
    # uvicorn ends by raising the signal it was stopped with again: killed by SIGTERM.
    assert server.process.returncode in (0, -signal.SIGTERM), log[-3000:]
    assert "Traceback" not in log and "Application shutdown complete" in log, log[-3000:]
    # The blocker, not run to its end; and the queued job too, where the worker took it
    # up between the blocker's end and its own request's cancellation (it stops at its
    # first stage, before anything is drawn).
    assert log.count(STOPPED) in (1, 2), log[-3000:]


STOPPED = "a render no one waited for any more was stopped before its end"


def test_a_render_whose_client_left_or_whose_time_ran_out_stops_at_its_next_pass(
    tmp_path: Path,
) -> None:
    """A client that leaves while its render runs, and a render that outlasts
    LENTIMUX_REQUEST_TIMEOUT_S, free the worker at their next pass: each is counted
    interrupted, and the next request is rendered."""
    big, depth_big, small, depth_small = blocker_and_small_frames()
    # 32 views of a mesh of 4 million triangles: ~10 s on llvmpipe if it ran to its end.
    blocker_files = {"color": ("b.png", big), "depth": ("d.png", depth_big)}
    blocker_fields = {"method": "mesh", "views": "32", "grid": "1920x1080"}
    interrupted = 'lentimux_render_jobs_total{outcome="interrupted"}'

    def wait_interrupted(client: httpx.Client, count: int, deadline: float) -> str:
        while f"{interrupted} {float(count)}" not in (metrics := client.get("/metrics").text):
            assert time.monotonic() < deadline, metrics
            time.sleep(0.05)
        return metrics

    # The client leaves well within its 4 s (the server looks every 0.2 s).
    with running_server(tmp_path, request_timeout_s="4") as server:
        needs_seconds_long_renders(server.url)
        port = int(server.url.rsplit(":", 1)[1])
        with httpx.Client(base_url=server.url, timeout=10.0) as client:
            deadline = time.monotonic() + 30
            with socket.create_connection(("127.0.0.1", port), timeout=15) as connection:
                connection.sendall(render_request(blocker_files, blocker_fields))
                wait_busy(client, deadline)  # rendering: the client goes now
            metrics = wait_interrupted(client, 1, deadline)
            assert 'status="499"' in metrics and 'status="503"' not in metrics, metrics
            # The same render with its client waiting: its time runs out.
            answer = client.post(
                "/v1/render", files=blocker_files, data=blocker_fields, timeout=30.0
            )
            assert answer.status_code == 503 and answer.json()["error"] == "timeout", answer.text
            metrics = wait_interrupted(client, 2, time.monotonic() + 30)
            assert 'lentimux_render_jobs_total{outcome="done"} 0.0' in metrics, metrics
            files = {"color": ("s.png", small), "depth": ("d.png", depth_small)}
            assert client.post("/v1/render", files=files).status_code == 200
        log = server.log_text()
    assert log.count(STOPPED) == 2 and "Traceback" not in log, log[-3000:]


def test_an_upload_that_stops_arriving_is_answered_408_and_let_go(tmp_path: Path) -> None:
    """Half a body, then nothing (the client still connected): after
    LENTIMUX_UPLOAD_IDLE_TIMEOUT_S the server answers 408 and closes the connection,
    instead of holding it for ever; it stays ready for the next client."""
    with running_server(tmp_path, upload_idle_timeout_s="1") as server:
        port = int(server.url.rsplit(":", 1)[1])
        with socket.create_connection(("127.0.0.1", port), timeout=15) as connection:
            connection.sendall(HALF_UPLOAD)
            answer = b""
            while chunk := connection.recv(65536):  # to the end: the server closes it
                answer += chunk
        status_line, _, rest = answer.partition(b"\r\n")
        assert status_line == b"HTTP/1.1 408 Request Timeout", answer[:300]
        assert b"connection: close" in rest.lower(), rest[:300]  # let go at once
        assert rest.endswith(
            b'{"error":"upload_stalled","detail":"no part of the request body came for 1 s"}'
        ), rest[-300:]
        with httpx.Client(base_url=server.url, timeout=10.0) as client:
            assert client.get("/readyz").status_code == 200
            metrics = client.get("/metrics").text
        assert 'route="/v1/render",status="408"} 1.0' in metrics, metrics
        assert "Traceback" not in server.log_text(), server.log_text()[-3000:]


def test_an_upload_that_trickles_is_answered_408_when_its_time_is_up(tmp_path: Path) -> None:
    """A body sent a few bytes at a time, never idle for long: after
    LENTIMUX_UPLOAD_TIMEOUT_S the server answers 408 upload_too_slow and closes the
    connection, and the queue place it held is free."""
    with running_server(tmp_path, upload_timeout_s="1.5", queue_size="1") as server:
        port = int(server.url.rsplit(":", 1)[1])
        with socket.create_connection(("127.0.0.1", port), timeout=15) as connection:
            connection.sendall(HALF_UPLOAD)
            connection.settimeout(0.2)
            answer = b""
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                try:
                    chunk = connection.recv(65536)
                except TimeoutError:  # nothing yet: a few more bytes, well inside the idle limit
                    connection.sendall(b"x" * 16)
                    continue
                if not chunk:
                    break  # the server closed it
                answer += chunk
        status_line, _, rest = answer.partition(b"\r\n")
        assert status_line == b"HTTP/1.1 408 Request Timeout", answer[:300]
        assert b"connection: close" in rest.lower(), rest[:300]
        assert rest.endswith(
            b'{"error":"upload_too_slow","detail":"the request body was not whole after 1.5 s"}'
        ), rest[-300:]
        with httpx.Client(base_url=server.url, timeout=10.0) as client:
            assert client.get("/readyz").status_code == 200  # its place given back
        assert "Traceback" not in server.log_text(), server.log_text()[-3000:]


def test_an_upload_being_read_holds_its_place_and_every_answer_is_counted(
    tmp_path: Path,
) -> None:
    """With a queue of one, a request still sending its body holds the place: another is
    refused at once, before its upload is read (a burst is refused before it is in
    memory); once the first is gone, the place is free. A body declared over the limit,
    refused before any route sees it, is counted under the route it asked for."""
    with running_server(tmp_path, queue_size="1") as server:
        port = int(server.url.rsplit(":", 1)[1])
        with httpx.Client(base_url=server.url, timeout=10.0) as client:
            with socket.create_connection(("127.0.0.1", port), timeout=15) as connection:
                connection.sendall(HALF_UPLOAD)  # and then nothing, for now
                deadline = time.monotonic() + 10
                while (ready := client.get("/readyz")).status_code != 503:
                    assert time.monotonic() < deadline, ready.text
                    time.sleep(0.05)

                # Clients that send their whole body before reading (httpx does) get the
                # answer, not a reset: the server reads and drops what they send.
                def refused_upload(_: int) -> httpx.Response:
                    with httpx.Client(base_url=server.url, timeout=10.0) as own:
                        return own.post(
                            "/v1/render",
                            files={"packed": ("p.png", b"x" * 4_000_000)},
                            data={"profile": "default"},
                        )

                with ThreadPoolExecutor(4) as pool:
                    answers = list(pool.map(refused_upload, range(4)))
                for refused in answers:
                    assert refused.status_code == 503, refused.text
                    assert refused.json()["error"] == "queue_full"
                    assert refused.headers["retry-after"]
                # One that waits to be told to send (curl) is told no, not to go ahead.
                with socket.create_connection(("127.0.0.1", port), timeout=15) as waiting:
                    waiting.sendall(
                        b"POST /v1/render HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                        b"Content-Type: multipart/form-data; boundary=XYZ\r\n"
                        b"Expect: 100-continue\r\nContent-Length: 4000000\r\n\r\n"
                    )
                    answer = waiting.recv(65536)
                    assert answer.startswith(b"HTTP/1.1 503 "), answer[:200]
            deadline = time.monotonic() + 10  # the first client gone: its place given back
            while client.get("/readyz").status_code != 200:
                assert time.monotonic() < deadline
                time.sleep(0.05)
            with socket.create_connection(("127.0.0.1", port), timeout=15) as connection:
                connection.sendall(
                    b"POST /v1/render HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                    b"Content-Type: multipart/form-data; boundary=XYZ\r\n"
                    b"Content-Length: 999999999999\r\n\r\n"
                )
                assert connection.recv(65536).startswith(b"HTTP/1.1 413 ")
            metrics = client.get("/metrics").text
        assert 'route="/v1/render",status="503"} 5.0' in metrics, metrics
        assert 'route="/v1/render",status="413"} 1.0' in metrics, metrics
        assert "Traceback" not in server.log_text(), server.log_text()[-3000:]
