"""``lentimux batch``: patterns and ranges (pure), and real batch processes: resume, errors, SIGKILL."""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_process import child_env, ctrl_c_delivered, lentimux

from renderer import io
from renderer.errors import InputError
from renderer.profiles import parse_profile
from server.sequences import (
    format_frame,
    format_ranges,
    frames_on_disk,
    has_placeholder,
    has_printf_placeholder,
    names_regex,
    parse_range,
    resolve,
)

REPO = Path(__file__).resolve().parents[1]
SMALL_PROFILE = "[panel]\nwidth = 320\nheight = 180\n[views]\ncount = 4\n"


# -- patterns and ranges --------------------------------------------------------------------------


def test_names_regex_matches_the_names_a_pattern_gives() -> None:
    for name, frame in (("panel_%04d.png", "panel_0012.png"), ("d.####.exr", "d.0003.exr")):
        assert re.fullmatch(names_regex(name), frame)
        assert not re.fullmatch(names_regex(name), frame.replace("0", "x"))
    assert names_regex("a+b_%d") == r"a\+b_\d+"


def test_patterns() -> None:
    assert format_frame("a/color_%04d.png", 7) == Path("a/color_0007.png")
    assert format_frame("depth_####.exr", 12) == Path("depth_0012.exr")
    assert format_frame("f%d.tif", 123) == Path("f123.tif")
    with pytest.raises(InputError, match="exactly one"):
        format_frame("no_number.png", 1)
    with pytest.raises(InputError, match="exactly one"):
        format_frame("%04d_%04d.png", 1)
    # Folders are names, placeholders or not: only the file name is numbered.
    assert format_frame("take#2/color_%04d.png", 7) == Path("take#2/color_0007.png")
    assert format_frame("take #2/c_####.png", 3) == Path("take #2/c_0003.png")
    assert format_frame("100%/c.%d.png", 3) == Path("100%/c.3.png")
    assert not has_placeholder("take#2/color.png") and has_placeholder("take#2/c_#.png")
    with pytest.raises(InputError, match="in its file name"):
        format_frame("shot_%04d/color.png", 1)
    with pytest.raises(InputError, match="must be in the file name, not the directory"):
        frames_on_disk("shot_%04d/color.png")


@pytest.mark.parametrize(
    ("text", "frames"),
    [
        ("1-5", [1, 2, 3, 4, 5]),
        ("1-9:4", [1, 5, 9]),
        ("7", [7]),
        ("1-3,10-11,2", [1, 2, 3, 10, 11]),
    ],
)
def test_ranges(text: str, frames: list[int]) -> None:
    assert parse_range(text) == frames


@pytest.mark.parametrize(
    "frames", [[1], [1, 2], [1, 2, 3, 7], [2, 4, 6, 8, 9, 13, 14, 15, 16], list(range(11, 241, 2))]
)
def test_frames_are_listed_as_the_ranges_frames_takes(frames: list[int]) -> None:
    assert parse_range(format_ranges(frames).replace(" ", "")) == sorted(frames)


def test_frame_ranges_are_short() -> None:
    assert format_ranges(list(range(11, 241, 2))) == "11-239:2"
    assert format_ranges([1, 2, 3, 7, 9]) == "1-3, 7, 9"


@pytest.mark.parametrize(
    ("text", "told"),
    [
        ("5-1", "frames: '5-1' ends before it begins (frames go forwards: 1-5)"),
        ("1-4:0", "frames: '1-4:0': the step must be 1 or more"),
        ("a-b", "frames: 'a-b' is not N, A-B or A-B:STEP"),
        ("", "frames: '' is not N, A-B or A-B:STEP"),
        ("1--3", "frames: '1--3' is not N, A-B or A-B:STEP"),
    ],
)
def test_bad_ranges(text: str, told: str) -> None:
    with pytest.raises(InputError) as raised:
        parse_range(text)
    assert str(raised.value) == told


def test_frames_on_disk_and_missing(tmp_path: Path) -> None:
    for number in (1, 2, 4):
        (tmp_path / f"c_{number:04d}.png").write_bytes(b"x")
    (tmp_path / "c_01.png").write_bytes(b"x")  # frame 1 under another width: not this pattern
    (tmp_path / "notes.txt").write_text("x")
    assert sorted(frames_on_disk(str(tmp_path / "c_%04d.png"))) == [1, 2, 4]
    with pytest.raises(InputError, match="frame 1 is both") as both:
        frames_on_disk(str(tmp_path))  # a directory: c_01.png and c_0001.png collide
    # Each file's own pattern, its number at its width: what to give instead.
    assert f"such as {tmp_path / 'c_%04d.png'} and {tmp_path / 'c_%02d.png'}" in str(both.value)
    takes = tmp_path / "takes"  # names with a '#' of their own: no pattern names them
    takes.mkdir()
    for take in (1, 2):
        (takes / f"take#{take}_0001.png").write_bytes(b"x")
    with pytest.raises(InputError, match=r"give a pattern each$"):
        frames_on_disk(str(takes))
    found, missing = resolve(str(tmp_path / "c_####.png"), [1, 2, 3, 4])
    assert sorted(found) == [1, 2, 4] and missing == [3]
    # Hidden files in a folder are no frames (macOS's ._ companions, temporaries).
    folder = tmp_path / "folder"
    folder.mkdir()
    for name in ("c_0001.png", "c_0002.png", "._c_0001.png", ".c_0003.1a2b3c4d5e6f.png"):
        (folder / name).write_bytes(b"x")
    assert {n: p.name for n, p in frames_on_disk(str(folder)).items()} == {
        1: "c_0001.png",
        2: "c_0002.png",
    }


# -- real batch runs ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def shot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("shot")
    done = lentimux("sample", "--frames", 6, "--size", "160x90", directory)
    assert done.returncode == 0, done.stderr
    (directory / "small.toml").write_text(SMALL_PROFILE)
    return directory


def test_sample_frames_all_move(shot: Path) -> None:
    # A sequence to try batch on: every frame another camera position, none repeated.
    frames = [io.read_color(shot / f"color_{number:04d}.png") for number in range(1, 7)]
    depths = [io.read_depth(shot / f"depth_{number:04d}.png").values for number in range(1, 7)]
    for a in range(6):
        for b in range(a + 1, 6):
            assert not np.array_equal(frames[a], frames[b]), (a + 1, b + 1)
            assert not np.array_equal(depths[a], depths[b]), (a + 1, b + 1)


def _batch(
    shot: Path, out: Path, *extra: object, panel: str = "panel_%04d.png"
) -> subprocess.CompletedProcess[str]:
    return lentimux(
        "batch",
        "--color",
        shot / "color_%04d.png",
        "--depth",
        shot / "depth_####.png",
        "-o",
        out / panel,
        "--profile",
        shot / "small.toml",
        *extra,
    )


def test_a_new_pixels_revision_is_another_job(
    shot: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Frames a renderer of other pixels made are rendered again, not mixed in.
    from renderer.profiles import load_profile
    from server import batch

    job = _image_job(shot, tmp_path / "p_%04d.png")
    profile = load_profile()
    before = batch._params_hash(job, profile, tmp_path)
    assert batch._params_hash(job, profile, tmp_path) == before
    monkeypatch.setattr(batch, "PIXELS_REVISION", batch.PIXELS_REVISION + 1)
    assert batch._params_hash(job, profile, tmp_path) != before


def test_a_job_files_named_profile_is_looked_up_as_told(shot: Path, tmp_path: Path) -> None:
    # Named profiles come from the profiles folder, not from beside the job: the error says so.
    folder = tmp_path / "job"
    (folder / "profiles").mkdir(parents=True)
    (folder / "out").mkdir()
    (folder / "profiles" / "tiny.toml").write_text(SMALL_PROFILE)
    job = folder / "job.toml"
    job.write_text(
        f'color = "{shot}/color_%04d.png"\ndepth = "{shot}/depth_%04d.png"\n'
        'output = "out/p_%04d.png"\nframes = "1"\nprofile = "tiny"\n'
    )
    elsewhere = lentimux("batch", job, cwd=tmp_path)
    assert elsewhere.returncode == 2
    assert "give the job a profiles_dir" in elsewhere.stderr, elsewhere.stderr
    # A profile found but broken is the file's fault, not the folder's: no hint then.
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "tiny.toml").write_text("[lens]\npitch = -1\n")
    broken = lentimux("batch", job, cwd=tmp_path)
    assert broken.returncode == 2 and "lens.pitch" in broken.stderr, broken.stderr
    assert "give the job a profiles_dir" not in broken.stderr
    job.write_text(job.read_text() + 'profiles_dir = "profiles"\n')
    beside = lentimux("batch", job, "--quiet", cwd=tmp_path)
    assert beside.returncode == 0, beside.stderr
    assert io.read_color(folder / "out/p_0001.png").shape == (180, 320, 3)


def test_the_manifest_records_what_made_the_frames(shot: Path, tmp_path: Path) -> None:
    import platform

    import av
    import OpenImageIO

    done = _batch(shot, tmp_path, "--frames", "1")
    assert done.returncode == 0, done.stderr
    path = tmp_path / "lentimux-manifest.json"
    manifest = json.loads(path.read_text())
    ((run),) = manifest["runs"]
    versions = run["versions"]
    assert versions["python"] == platform.python_version()
    assert versions["numpy"] == np.__version__ and versions["av"] == av.__version__
    assert versions["OpenImageIO"] == OpenImageIO.__version__
    info = lentimux("info")
    assert versions["gl_renderer"] and versions["gl_renderer"] in info.stdout, info.stdout
    assert manifest["frames"]["1"]["run"] == run["run"]
    # A later run on other versions that skips the frame keeps what made it.
    ours = versions["gl_renderer"]
    run["versions"]["gl_renderer"] = "another renderer"
    path.write_text(json.dumps(manifest))
    again = _batch(shot, tmp_path, "--frames", "1-2")
    assert again.returncode == 0 and _summary(again) == (1, 1, 0), again.stderr
    runs = json.loads(path.read_text())["runs"]
    assert [r["versions"]["gl_renderer"] for r in runs] == ["another renderer", ours]
    frames = json.loads(path.read_text())["frames"]
    assert (frames["1"]["run"], frames["2"]["run"]) == (runs[0]["run"], runs[1]["run"])
    # A damaged run number names no run, and costs that frame nothing but its record.
    damaged = json.loads(path.read_text())
    damaged["frames"]["1"]["run"] = [1]
    path.write_text(json.dumps(damaged))
    mended = _batch(shot, tmp_path, "--frames", "1-2")
    assert mended.returncode == 0 and "internal error" not in mended.stderr, mended.stderr
    # A run entry lost never lends its number to the next run.
    lost = json.loads(path.read_text())
    last = max(r["run"] for r in lost["runs"])
    lost["runs"] = [r for r in lost["runs"] if r["run"] != last]
    path.write_text(json.dumps(lost))
    assert _batch(shot, tmp_path, "--frames", "1-3").returncode == 0
    runs_now = json.loads(path.read_text())["runs"]
    assert max(r["run"] for r in runs_now) == last + 1
    # A manifest from before runs: its versions become run 0, for the frames it made.
    legacy = json.loads(path.read_text())
    legacy["versions"] = {"numpy": "1.0"}
    del legacy["runs"]
    for record in legacy["frames"].values():
        del record["run"]
    path.write_text(json.dumps(legacy))
    assert _batch(shot, tmp_path, "--frames", "1-3").returncode == 0
    converted = json.loads(path.read_text())
    assert converted["runs"][0] == {"run": 0, "versions": {"numpy": "1.0"}}
    assert {r["run"] for r in converted["frames"].values()} == {0}
    # Once no frame is of a run any more, the run goes too.
    redone = _batch(shot, tmp_path, "--frames", "1-3", "--views", 3)
    assert redone.returncode == 0, redone.stderr
    assert len(json.loads(path.read_text())["runs"]) == 1


def test_the_pipeline_overlaps_its_stages_within_bounded_queues(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Frames are decoded while earlier ones are encoded, but never more than the queues
    hold: with a slow encoder, reading runs ahead by the queue's length and no further."""
    import threading

    from server import batch

    frames, queue = 12, 2
    source = tmp_path / "src"
    assert lentimux("sample", "--frames", frames, "--size", "160x90", source).returncode == 0
    (tmp_path / "out").mkdir()
    lock = threading.Lock()
    held: set[int] = set()  # frames read and not yet written
    most = [0]
    read_during_a_write = [False]
    writing = [0]
    real_read, real_write = batch._Reader.__call__, batch._Writer.__call__
    # The encoder stalls until reading has run ahead as far as the queues let it, however
    # long that takes on a loaded machine; then a moment more, for a read past the bound
    # to show, before it goes on.
    ahead = threading.Event()

    def read(self: batch._Reader, inputs: batch.FrameInputs) -> object:
        with lock:
            held.add(inputs.frame)
            most[0] = max(most[0], len(held))
            read_during_a_write[0] |= writing[0] > 0
            if most[0] >= 2 * queue:
                ahead.set()
        return real_read(self, inputs)

    def write(self: batch._Writer, frame: int, result: object) -> list[str]:
        with lock:
            writing[0] += 1
        if not ahead.is_set():
            assert ahead.wait(60), f"reading never ran {2 * queue} frames ahead of writing"
            time.sleep(0.2)
        try:
            return real_write(self, frame, result)
        finally:
            with lock:
                writing[0] -= 1
                held.discard(frame)

    monkeypatch.setattr(batch._Reader, "__call__", read)
    monkeypatch.setattr(batch._Writer, "__call__", write)
    job = _image_job(source, tmp_path / "out" / "p_%04d.png", queue=queue)
    summary = batch.run_batch(job, quiet=True, log=lambda message: None)
    assert len(summary.done) == frames and not summary.failed
    assert read_during_a_write[0], "decoding overlaps encoding"
    # Read ahead while the encoder lags, up to the bound: a queue of frames decoded or
    # waiting for the GPU, and a queue being written.
    assert most[0] == 2 * queue, most[0]


def test_outputs_png_at_fast_settings_tiff_and_exr(shot: Path, tmp_path: Path) -> None:
    import struct
    import zlib

    for suffix in ("png", "tif", "exr"):
        done = _batch(shot, tmp_path, "--frames", "1", "-o", tmp_path / f"p_%04d.{suffix}")
        assert done.returncode == 0, done.stderr
    data = (tmp_path / "p_0001.png").read_bytes()
    chunks, at = {}, 8
    while at < len(data):
        (length,) = struct.unpack(">I", data[at : at + 4])
        kind = data[at + 4 : at + 8].decode()
        chunks[kind] = chunks.get(kind, b"") + data[at + 8 : at + 8 + length]
        at += 12 + length
    width, height, bits, colour = struct.unpack(">IIBB", chunks["IHDR"][:10])
    assert (width, height, bits, colour) == (320, 180, 8, 2)  # 8-bit RGB
    assert chunks["IDAT"][:2] == b"\x78\x01", "zlib at its fastest level"
    rows = zlib.decompress(chunks["IDAT"])
    stride = 1 + 3 * width
    assert {rows[row * stride] for row in range(height)} == {2}, "every row the Up filter"
    png = io.read_color(tmp_path / "p_0001.png")
    np.testing.assert_array_equal(io.read_color(tmp_path / "p_0001.tif"), png)
    exr = io.read_color(tmp_path / "p_0001.exr")
    assert exr.dtype == np.float32
    # EXR holds linear light: the sRGB codes decoded (IEC 61966-2-1), in half floats.
    from renderer.color import srgb_to_linear

    np.testing.assert_allclose(exr, srgb_to_linear(png / 255.0), atol=1e-3)


def _on_a_terminal(args: list[object]) -> tuple[int, str]:
    """Run ``lentimux`` with its stderr a terminal 100 columns wide: (exit code, what it showed)."""
    import fcntl
    import pty
    import struct
    import termios

    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    process = subprocess.Popen(
        [sys.executable, "-m", "server.cli", *map(str, args)],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=follower,
        env=child_env(),
    )
    os.close(follower)
    seen = b""
    try:
        while True:
            try:
                chunk = os.read(leader, 4096)
            except OSError:  # the terminal's other end closed: the process is done
                break
            if not chunk:
                break
            seen += chunk
    finally:
        os.close(leader)
        process.wait(120)
    return process.returncode, seen.decode(errors="replace")


def test_progress_lines_a_bar_on_a_terminal_and_quiet(shot: Path, tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    logged = _batch(shot, tmp_path / "a")
    assert logged.returncode == 0, logged.stderr
    assert re.search(r"batch: 6/6 frames, [\d.]+ frames/s, ETA 0 s", logged.stderr), logged.stderr
    # Frames of the range with no input are told beside the count: the two add up.
    (tmp_path / "m").mkdir()
    holes = _batch(shot, tmp_path / "m", "--frames", "5-8", "--on-error", "skip")
    assert re.search(r"batch: 2/2 frames \(2 missing\), [\d.]+ frames/s", holes.stderr), (
        holes.stderr
    )
    (tmp_path / "q").mkdir()
    quiet = _batch(shot, tmp_path / "q", "--quiet")
    assert quiet.returncode == 0 and quiet.stderr == "", quiet.stderr
    # On a terminal: tqdm's bar, and no log lines.
    (tmp_path / "t").mkdir()
    args = ["batch", "--color", shot / "color_%04d.png", "--depth", shot / "depth_####.png"]
    args += ["-o", tmp_path / "t" / "panel_%04d.png", "--profile", shot / "small.toml"]
    returncode, text = _on_a_terminal(args)
    assert returncode == 0, text
    assert "100%" in text and "6/6" in text and "frame/s" in text, text
    assert "frames/s, ETA" not in text, "a bar, not log lines"
    # A frame that fails: its line on a line of its own, not run on from the bar's, and
    # the bar still ends full.
    broken = tmp_path / "broken"
    shutil.copytree(shot, broken)
    (broken / "color_0003.png").write_bytes(b"not a png")
    (tmp_path / "f").mkdir()
    args = ["batch", "--color", broken / "color_%04d.png", "--depth", broken / "depth_####.png"]
    args += ["-o", tmp_path / "f" / "panel_%04d.png", "--profile", shot / "small.toml"]
    returncode, text = _on_a_terminal([*args, "--on-error", "skip"])
    assert returncode == 2, text
    assert re.search(r"(^|[\r\n])batch: frame 3 failed: ", text), text
    assert "6/6" in text, text


def test_a_profile_from_profiles_dir(shot: Path, tmp_path: Path) -> None:
    mine = tmp_path / "my profiles"
    mine.mkdir()
    (mine / "tiny.toml").write_text(SMALL_PROFILE.replace("320", "192").replace("180", "108"))
    (tmp_path / "out").mkdir()
    done = _batch(
        shot, tmp_path / "out", "--frames", "1-2", "--profiles-dir", mine, "--profile", "tiny"
    )
    assert done.returncode == 0, done.stderr
    assert io.read_color(tmp_path / "out/panel_0002.png").shape == (108, 192, 3)
    job = tmp_path / "job.toml"
    job.write_text(f'profiles_dir = "{mine}"\nprofile = "nope"\n')
    refused = lentimux(
        "batch",
        job,
        "--color",
        shot / "color_%04d.png",
        "--depth",
        shot / "depth_%04d.png",
        "-o",
        tmp_path / "out/panel_%04d.png",
    )
    assert refused.returncode == 2 and "nope" in refused.stderr


def _image_job(shot: Path, panel: Path, **fields: Any) -> Any:
    """A batch job of a shot's colour and depth sequences into the panels ``panel`` names."""
    from server import batch

    color, depth = str(shot / "color_%04d.png"), str(shot / "depth_%04d.png")
    return batch.BatchJob(color=color, depth=depth, panel=str(panel), **fields)


def _set_format(stream: Any, width: int, height: int, pix_fmt: str) -> None:
    """A video stream's size and pixel format, set on its codec context (PyAV 19
    deprecates the stream's own attributes)."""
    context = stream.codec_context
    context.width, context.height, context.pix_fmt = width, height, pix_fmt


def _signal_once_recorded(
    args: list[object],
    journal: Path,
    stop: signal.Signals,
    records: int = 2,
    progressed: Callable[[], bool] | None = None,
) -> tuple[int, str]:
    """Run ``lentimux ARGS``, send it ``stop`` once its journal holds ``records`` frame
    records (part-way), or once ``progressed()`` says so, and return its exit code and
    stderr."""
    process = subprocess.Popen(
        [sys.executable, "-m", "server.cli", *map(str, args)],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=ctrl_c_delivered,
    )
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and process.poll() is None:
            # Frames recorded written (into a video: encoded), not only claimed.
            made = journal.read_bytes().count(b'"status": "done"') if journal.exists() else 0
            if journal.exists():
                made += journal.read_bytes().count(b'"status": "encoded"')
            if progressed() if progressed is not None else made >= records:
                break
            time.sleep(0.02)
        assert process.poll() is None, "the job ended before it could be interrupted"
        process.send_signal(stop)
        _, errors = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    return process.returncode, errors


def _summary(done: subprocess.CompletedProcess[str]) -> tuple[int, int, int]:
    line = next(line for line in done.stderr.splitlines() if " done, " in line)
    numbers = [int(word) for word in line.replace(",", "").split() if word.isdigit()]
    return numbers[0], numbers[1], numbers[2]


def test_a_shot_restored_with_whole_second_times_is_still_done(shot: Path, tmp_path: Path) -> None:
    source, out = tmp_path / "shot", tmp_path / "out"
    shutil.copytree(shot, source, copy_function=shutil.copy2)
    out.mkdir()
    assert _summary(_batch(source, out)) == (6, 0, 0)

    def as_tar_restores(path: Path) -> None:  # whole seconds: tar, zip, many copies
        stat = path.stat()
        whole = stat.st_mtime_ns // 1_000_000_000 * 1_000_000_000
        os.utime(path, ns=(stat.st_atime_ns, whole))

    for path in [*source.glob("*_000?.png"), *out.glob("panel_*.png")]:
        as_tar_restores(path)
    assert _summary(_batch(source, out)) == (0, 6, 0)
    # Another second, the same size: another file.
    stat = (source / "color_0003.png").stat()
    os.utime(source / "color_0003.png", ns=(stat.st_atime_ns, stat.st_mtime_ns + 2_000_000_000))
    assert _summary(_batch(source, out)) == (1, 5, 0)


def test_batch_renders_skips_and_redoes(shot: Path, tmp_path: Path) -> None:
    first = _batch(shot, tmp_path)
    assert first.returncode == 0, first.stderr
    assert _summary(first) == (6, 0, 0)
    panels = sorted(tmp_path.glob("panel_*.png"))
    assert len(panels) == 6 and io.read_color(panels[0]).shape == (180, 320, 3)
    manifest = json.loads((tmp_path / "lentimux-manifest.json").read_text())
    assert manifest["profile"]["views"]["count"] == 4
    assert {record["status"] for record in manifest["frames"].values()} == {"done"}
    assert _summary(_batch(shot, tmp_path)) == (0, 6, 0), "same job: nothing to do"
    small = parse_profile({"name": "small", **tomllib.loads(SMALL_PROFILE)}, "small.toml")
    spelt_out = (
        *("--views", 4, "--disparity", small.depth.max_disparity),
        *("--convergence", small.depth.convergence, "--depth-kind", "nearness"),
    )
    assert _summary(_batch(shot, tmp_path, *spelt_out)) == (0, 6, 0), "the profile's own values"
    panels[2].unlink()
    assert _summary(_batch(shot, tmp_path)) == (1, 5, 0), "a lost output is redone"
    panels[3].write_bytes(panels[3].read_bytes()[:100])
    # Not as written: someone's (cut short here, or graded), replaced only when told.
    refused = _batch(shot, tmp_path)
    assert refused.returncode == 2 and "would replace a file that no batch" in refused.stderr
    assert f"({panels[3]}); move them" in refused.stderr and len(panels[3].read_bytes()) == 100
    assert _summary(_batch(shot, tmp_path, "--force")) == (1, 5, 0), "redone when told"
    assert io.read_color(panels[3]).shape == (180, 320, 3)
    changed = _batch(shot, tmp_path, "--disparity", 8)
    assert _summary(changed) == (6, 0, 0), "changed parameters redo every frame"
    assert (
        json.loads((tmp_path / "lentimux-manifest.json").read_text())["options"]["disparity"] == 8.0
    )


def test_a_failed_run_costs_the_job_before_it_nothing(shot: Path, tmp_path: Path) -> None:
    """A frame that fails before anything is written (here a corrupt input, put back
    as it was after) keeps its outputs and the record of the run that made them."""
    own = tmp_path / "shot"
    shutil.copytree(shot, own)
    out = tmp_path / "out"
    out.mkdir()
    assert _summary(_batch(own, out)) == (6, 0, 0)
    frame = own / "color_0003.png"
    original, stat = frame.read_bytes(), frame.stat()
    frame.write_bytes(b"not a png")
    broken = _batch(own, out, "--on-error", "skip")
    assert broken.returncode == 2 and _summary(broken) == (0, 5, 1)
    record = json.loads((out / "lentimux-manifest.json").read_text())["frames"]["3"]
    assert record["status"] == "failed" and record["done_before"]["status"] == "done"
    frame.write_bytes(original)
    os.utime(frame, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    assert _summary(_batch(own, out)) == (0, 6, 0)


def test_the_same_job_from_another_folder_resumes(shot: Path, tmp_path: Path) -> None:
    """Paths count relative to the outputs' folder: run from elsewhere, or with relative
    paths instead of absolute ones, the job is the same one."""

    def run_from(folder: Path) -> subprocess.CompletedProcess[str]:
        def there(path: Path) -> str:
            return os.path.relpath(path, folder)

        return lentimux(
            "batch",
            "--color",
            there(shot / "color_%04d.png"),
            "--depth",
            there(shot / "depth_####.png"),
            "-o",
            there(tmp_path / "panel_%04d.png"),
            "--profile",
            there(shot / "small.toml"),
            "--frames",
            "1-3",
            cwd=folder,
        )

    assert _summary(run_from(tmp_path)) == (3, 0, 0)
    assert _summary(run_from(tmp_path.parent)) == (0, 3, 0)
    assert _summary(_batch(shot, tmp_path, "--frames", "1-3")) == (0, 3, 0)  # absolute paths


def test_batch_output_is_lentimux_render_output_byte_for_byte(shot: Path, tmp_path: Path) -> None:
    batch = _batch(shot, tmp_path, "--frames", "2-3", "--atlas", tmp_path / "atlas_%04d.png")
    assert batch.returncode == 0, batch.stderr
    for frame in (2, 3):
        single = tmp_path / f"single_{frame}"
        single.mkdir()
        done = lentimux(
            "render",
            "--color",
            shot / f"color_{frame:04d}.png",
            "--depth",
            shot / f"depth_{frame:04d}.png",
            "--profile",
            shot / "small.toml",
            "-o",
            single / "panel.png",
            "--atlas",
            single / "atlas.png",
        )
        assert done.returncode == 0, done.stderr
        (atlas,) = single.glob("atlas*.png")  # render names the quilt's layout in a suffix
        for kind, alone in (("panel", single / "panel.png"), ("atlas", atlas)):
            pipelined = (tmp_path / f"{kind}_{frame:04d}.png").read_bytes()
            assert pipelined == alone.read_bytes(), f"{kind} {frame}"
        # The quilt frames keep the pattern's names: their layout, render's suffix, is
        # in their records and told once, with the way to weave one.
        suffix = atlas.stem.removeprefix("atlas")
        manifest = json.loads((tmp_path / "lentimux-manifest.json").read_text())
        assert manifest["frames"][str(frame)]["quilt"] == suffix
    # The command told, run as told (FILE one of the quilts), weaves the batch's panel.
    (told,) = [line for line in batch.stderr.splitlines() if "--from-quilt FILE" in line]
    assert batch.stderr.count("--from-quilt FILE") == 1 and f"({suffix})" in told
    command = shlex.split(told.partition("weave one with ")[2])
    assert command[:2] == ["lentimux", "render"]
    arguments = [str(tmp_path / "atlas_0002.png") if word == "FILE" else word for word in command]
    woven = lentimux(*arguments[1:], "-o", tmp_path / "woven.png")
    assert woven.returncode == 0, woven.stderr
    assert (tmp_path / "woven.png").read_bytes() == (tmp_path / "panel_0002.png").read_bytes()


@pytest.mark.parametrize(
    "options",
    [
        ("--method", "sweep"),
        ("--method", "mesh", "--grid", "80x45"),
        ("--method", "mrt", "--views-per-pass", 2),
        ("--holes", "stretch", "--prefilter", "--depth-edges", "align"),
        ("--views", 5, "--quilt", "5x1", "--depth-kind", "farness", "--disparity", 6),
    ],
    ids=lambda options: " ".join(map(str, options)),
)
def test_batch_renders_every_option_as_render_does(
    shot: Path, tmp_path: Path, options: tuple[object, ...]
) -> None:
    batch = _batch(
        shot, tmp_path, "--frames", "2", "--atlas", tmp_path / "atlas_%04d.png", *options
    )
    assert batch.returncode == 0, batch.stderr
    frame = ["--color", shot / "color_0002.png", "--depth", shot / "depth_0002.png"]
    alone = lentimux(
        "render",
        *frame,
        "--profile",
        shot / "small.toml",
        *options,
        "-o",
        tmp_path / "panel.png",
        "--atlas",
        tmp_path / "atlas.png",
    )
    assert alone.returncode == 0, alone.stderr
    assert (tmp_path / "panel_0002.png").read_bytes() == (tmp_path / "panel.png").read_bytes()
    (atlas,) = tmp_path.glob("atlas_qs*.png")
    assert (tmp_path / "atlas_0002.png").read_bytes() == atlas.read_bytes()
    # Not the default's pixels: the options took effect in both.
    default = lentimux("render", *frame, "--profile", shot / "small.toml", "-o", tmp_path / "d.png")
    assert default.returncode == 0, default.stderr
    assert (tmp_path / "d.png").read_bytes() != (tmp_path / "panel.png").read_bytes()


def test_a_pattern_that_matches_nothing_is_one_error(shot: Path, tmp_path: Path) -> None:
    typo = lentimux(
        "batch",
        "--color",
        shot / "colour_%04d.png",
        "--depth",
        shot / "depth_####.png",
        "-o",
        tmp_path / "panel_%04d.png",
    )
    assert typo.returncode == 2
    assert typo.stderr.strip().splitlines() == [
        f"lentimux: error: --color {shot / 'colour_%04d.png'}: no file matches"
    ]
    assert not list(tmp_path.iterdir()), "nothing written"
    # Names of the pattern's shape with other zero padding: the pattern that names them.
    padding = lentimux(
        "batch",
        "--color",
        shot / "color_%d.png",
        "--depth",
        shot / "depth_####.png",
        "-o",
        tmp_path / "panel_%04d.png",
    )
    assert padding.returncode == 2 and padding.stderr.strip() == (
        f"lentimux: error: --color {shot / 'color_%d.png'}: no file matches "
        f"(the folder has color_0001.png: give {shot / 'color_%04d.png'})"
    )
    # A folder of frames in a format lentimux does not read: said so.
    scans = tmp_path / "scans"
    scans.mkdir()
    for number in (1, 2, 3):
        (scans / f"plate_{number:04d}.dpx").write_bytes(b"SDPX")
    dpx = lentimux("batch", "--color", scans, "--depth", scans, "-o", tmp_path / "p_%04d.png")
    assert dpx.returncode == 2
    assert (
        f"--color {scans}: no file matches (it holds 3 .dpx files; frames are read from .png"
        in (dpx.stderr)
    )
    beyond = _batch(shot, tmp_path, "--frames", "100-101")  # padding right, frames not there
    assert beyond.returncode == 2 and "(the folder has" not in beyond.stderr, beyond.stderr
    # %d names color_0001.png's neighbours of five digits too: no hint where it names them.
    wide = tmp_path / "wide"
    wide.mkdir()
    shutil.copy(shot / "color_0001.png", wide / "color_12345.png")
    named = lentimux(
        "batch",
        "--color",
        wide / "color_%d.png",
        "--depth",
        shot / "depth_####.png",
        "-o",
        tmp_path / "panel_%04d.png",
        "--frames",
        "1-2",
    )
    assert named.returncode == 2 and "(the folder has" not in named.stderr, named.stderr


def test_many_missing_frames_are_summed_up(shot: Path, tmp_path: Path) -> None:
    done = _batch(shot, tmp_path, "--frames", "1-40", "--on-error", "skip")
    assert done.returncode == 2 and _summary(done) == (6, 0, 34)
    named = [line for line in done.stderr.splitlines() if "missing color file" in line]
    assert len(named) == 5 and "batch: 29 more frames missing: 12-40" in done.stderr
    assert "failed frames: 7-40" in done.stderr


def test_ranges_and_missing_frames(shot: Path, tmp_path: Path) -> None:
    done = _batch(shot, tmp_path, "--frames", "2-8:2", "--on-error", "skip")
    assert done.returncode == 2, "a missing frame is a failure, not silence"
    assert _summary(done) == (3, 0, 1)
    missing = f"frame 8: missing color file {shot / 'color_0008.png'} and depth file"
    assert missing in done.stderr and "failed frames: 8" in done.stderr
    assert sorted(p.name for p in tmp_path.glob("panel_*.png")) == [
        f"panel_{n:04d}.png" for n in (2, 4, 6)
    ]
    (tmp_path / "stop").mkdir()
    stopped = _batch(shot, tmp_path / "stop", "--frames", "5-9")
    assert stopped.returncode == 2 and "missing" in stopped.stderr
    # Told before anything is rendered: frames 5 and 6 exist, and are not written.
    assert not list((tmp_path / "stop").glob("panel_*"))


def test_a_frame_missing_from_one_input_names_the_file(shot: Path, tmp_path: Path) -> None:
    frames = tmp_path / "shot"
    shutil.copytree(shot, frames)
    (frames / "depth_0004.png").unlink()
    (tmp_path / "out").mkdir()
    done = _batch(frames, tmp_path / "out", "--on-error", "skip")
    assert done.returncode == 2 and _summary(done) == (5, 0, 1)
    assert f"frame 4: missing depth file {frames / 'depth_0004.png'}" in done.stderr


@pytest.mark.parametrize("stray", [1, 3])
def test_a_frame_of_another_size_is_a_bad_frame(shot: Path, tmp_path: Path, stray: int) -> None:
    """A stray file, most likely: named with both sizes, whichever frame it is (the shot's
    size is that of most of its first, middle and last frames)."""
    frames = tmp_path / "shot"
    shutil.copytree(shot, frames)
    for name in (f"color_{stray:04d}.png", f"depth_{stray:04d}.png"):
        image = io.read_color(frames / name) if name.startswith("color") else None
        if image is not None:
            io.write_image(frames / name, image[:, : image.shape[1] // 2].copy())
        else:
            depth = io.read_depth(frames / name).values
            io.write_image(frames / name, depth[:, : depth.shape[1] // 2].astype(np.uint16), 16)
    (tmp_path / "out").mkdir()
    done = _batch(frames, tmp_path / "out", "--frames", "1-6", "--on-error", "skip")
    assert done.returncode == 2 and _summary(done) == (5, 0, 1), done.stderr
    example = "color_0004.png" if stray == 1 else "color_0001.png"  # the middle, or the first
    assert (
        f"batch: frame {stray} failed: {frames / f'color_{stray:04d}.png'}: is 80x90, "
        f"the shot's frames 160x90 (as {example} is)"
    ) in done.stderr
    stopped = _batch(frames, tmp_path / "out", "--frames", "1-6")
    assert stopped.returncode == 2 and "is 80x90" in stopped.stderr


def test_bad_frames_stop_or_skip(shot: Path, tmp_path: Path) -> None:
    broken = tmp_path / "in"
    broken.mkdir()
    for name in os.listdir(shot):
        if name.startswith(("color_", "depth_")):
            (broken / name).write_bytes((shot / name).read_bytes())
    (broken / "color_0003.png").write_bytes(b"not an image")
    out = tmp_path / "out"
    out.mkdir()
    args = (
        "batch",
        "--color",
        broken / "color_%04d.png",
        "--depth",
        broken / "depth_%04d.png",
        "-o",
        out / "p_%04d.png",
        "--profile",
        shot / "small.toml",
        "--readers",
        1,
    )
    stopped = lentimux(*args)
    assert stopped.returncode == 2 and "color_0003.png" in stopped.stderr
    assert not (out / "p_0003.png").exists()
    skipped = lentimux(*args, "--on-error", "skip")
    assert skipped.returncode == 2
    assert "failed frames: 3" in skipped.stderr
    assert sorted(p.name for p in out.glob("p_*.png")) == [
        f"p_{n:04d}.png" for n in (1, 2, 4, 5, 6)
    ]


def test_job_file(shot: Path, tmp_path: Path) -> None:
    job = tmp_path / "shot.toml"
    job.write_text(
        f'color = "{shot}/color_%04d.png"\ndepth = "{shot}/depth_%04d.png"\n'
        f'output = "{tmp_path}/panel_%04d.png"\nprofile = "{shot}/small.toml"\nframes = "1-3"\nviews = 3\n'
    )
    done = lentimux("batch", job)
    assert done.returncode == 0, done.stderr
    assert _summary(done) == (3, 0, 0)
    assert json.loads((tmp_path / "lentimux-manifest.json").read_text())["options"]["views"] == 3
    # Another kind of input on the command line replaces the job file's inputs.
    packed = tmp_path / "packed"
    packed.mkdir()
    for number in (1, 2, 3):
        color = io.read_color(shot / f"color_{number:04d}.png")
        depth = np.round(io.read_color(shot / f"depth_{number:04d}.png") / 257.0)
        side_by_side = np.concatenate([color, depth.astype(np.uint8)], axis=1)
        io.write_image(packed / f"sbs_{number:04d}.png", side_by_side)
    (tmp_path / "from_packed").mkdir()
    instead = lentimux("batch", job, "--packed", packed, "-o", tmp_path / "from_packed/p_%04d.png")
    assert instead.returncode == 0, instead.stderr
    assert len(list((tmp_path / "from_packed").glob("p_*.png"))) == 3
    half = lentimux("batch", job, "--color", shot / "color_####.png")
    assert (
        half.returncode == 2
        and (f"{job}: --color replaces the job file's inputs (color, depth); give --depth too")
        in half.stderr
    )
    frame = lentimux("batch", shot / "color_0001.png")
    assert (
        frame.returncode == 2 and "color_0001.png: is a frame, not a TOML job file" in frame.stderr
    )
    (tmp_path / "bad.toml").write_text('colour = "x"\n[lens]\npitch = 3\n')
    refused = lentimux("batch", tmp_path / "bad.toml")
    assert refused.returncode == 2, refused.stderr
    assert "unknown setting(s) colour (did you mean color?), lens (a profile setting" in (
        refused.stderr
    )
    (tmp_path / "forced.toml").write_text('color = "c_%04d.png"\nforce = true\n')
    forced = lentimux("batch", tmp_path / "forced.toml")
    assert forced.returncode == 2
    assert "force (a command-line flag only, --force, never a job key" in forced.stderr


def test_lossy_or_unnumbered_outputs_are_refused(shot: Path, tmp_path: Path) -> None:
    lossy = lentimux("batch", "--packed", shot, "-o", tmp_path / "p_%04d.jpg")
    assert lossy.returncode == 2 and "lossless" in lossy.stderr
    flat = lentimux("batch", "--packed", shot, "-o", tmp_path / "p.png")
    assert flat.returncode == 2 and "placeholder" in flat.stderr and ".mkv" in flat.stderr
    nothing = lentimux("batch")
    assert nothing.returncode == 2 and "lentimux batch JOB.toml: color = ..." in nothing.stderr
    numbered_video = lentimux("batch", "--packed", shot, "-o", tmp_path / "p_%04d.mkv")
    assert numbered_video.returncode == 2 and "a video is one file" in numbered_video.stderr
    (tmp_path / "dir.mkv").mkdir()
    folder = lentimux("batch", "--packed", shot, "-o", tmp_path / "dir.mkv")
    assert folder.returncode == 2 and "dir.mkv: is a folder; a video output is a file" in (
        folder.stderr
    )
    (tmp_path / "dir.mkv").rmdir()
    assert list(tmp_path.iterdir()) == []
    assert has_placeholder("take#2.mkv") and not has_printf_placeholder("take#2.mkv")


def _manifest(folder: Path) -> object:
    from server.batch import BatchJob, Manifest

    profile = parse_profile({"name": "small", **tomllib.loads(SMALL_PROFILE)}, "small.toml")
    return Manifest(
        folder / "lentimux-manifest.json", "hash", profile, BatchJob(panel="p_%04d.png")
    )


def test_the_journal_is_folded_in_before_it_outgrows_the_manifest(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from server import batch

    monkeypatch.setattr(batch, "JOURNAL_FOLD_MIN", 8)
    manifest = _manifest(tmp_path)
    journal = tmp_path / "lentimux-manifest.journal"
    lengths = []
    try:
        for frame in range(1, 201):
            manifest.record(frame, "done")  # type: ignore[attr-defined]
            lengths.append(journal.read_bytes().count(b'"record"') if journal.exists() else 0)
    finally:
        manifest.close()  # type: ignore[attr-defined]
    # Folded in whenever it holds as many records as the manifest (8 at least): the
    # manifest doubles between rewrites, so each record is rewritten a few times.
    folds = [frame for frame, length in enumerate(lengths, 1) if length == 0]
    assert 4 <= len(folds) <= 6, folds
    assert all(length <= max(8, frame // 2 + 1) for frame, length in enumerate(lengths, 1))
    again = _manifest(tmp_path)  # as a killed run's successor reads it back
    assert sorted(map(int, again.frames)) == list(range(1, 201))  # type: ignore[attr-defined]
    assert not journal.exists(), "read back and folded in"


def test_a_journal_line_cut_short_by_a_kill_is_passed_over(tmp_path: Path) -> None:
    record = {"status": "done", "params": "hash"}
    journal = tmp_path / "lentimux-manifest.journal"
    whole = json.dumps({"frame": "4", "record": record})
    journal.write_text(whole + "\n" + whole.replace('"4"', '"5"')[:-9])
    manifest = _manifest(tmp_path)
    assert manifest.frames == {"4": record}  # type: ignore[attr-defined]
    assert json.loads((tmp_path / "lentimux-manifest.json").read_text())["frames"] == {"4": record}
    assert not journal.exists()


def test_a_journal_replayed_gives_back_a_claim_its_run_took_back(tmp_path: Path) -> None:
    # A killed run's journal: it claimed p_0003.png and p_0004.png, wrote neither and
    # gave p_0003.png back. A file put there since is the user's; p_0004.png stays claimed.
    journal = tmp_path / "lentimux-manifest.journal"
    lines = [{"claim": ["p_0003.png", "p_0004.png"]}, {"unclaim": ["p_0003.png"]}]
    journal.write_text("".join(json.dumps(line) + "\n" for line in lines))
    for frame in (3, 4):
        (tmp_path / f"p_{frame:04d}.png").write_bytes(b"put there since")
    manifest = _manifest(tmp_path)
    assert not manifest.wrote(tmp_path / "p_0003.png", 3, "panel")  # type: ignore[attr-defined]
    assert manifest.wrote(tmp_path / "p_0004.png", 4, "panel")  # type: ignore[attr-defined]


def test_a_journal_write_that_fails_is_an_input_error_and_spoils_no_later_record(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A full disk while a record is journaled: named as such, the journal closes without
    a second error, and the record after it, written once there is room, is read back."""
    import errno

    manifest = _manifest(tmp_path)
    manifest.record(1, "done")  # type: ignore[attr-defined]
    journal = manifest._journal  # type: ignore[attr-defined]
    real_write = journal.write

    def half_then_full(data: bytes) -> int:
        real_write(data[: len(data) // 2])  # what reached the disk before it filled
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(manifest, "_journal", _Wrapped(journal, half_then_full))
    with pytest.raises(InputError, match=r"lentimux-manifest\.journal: cannot write: No space"):
        manifest.record(2, "done")  # type: ignore[attr-defined]
    monkeypatch.setattr(manifest, "_journal", journal)
    manifest.record(3, "done")  # type: ignore[attr-defined]
    manifest.close()  # type: ignore[attr-defined]
    again = _manifest(tmp_path)  # as the next run reads it back
    assert sorted(again.frames) == ["1", "3"]  # type: ignore[attr-defined]


class _Wrapped:
    """A file whose write is replaced; every other attribute is the file's."""

    def __init__(self, file: object, write: object) -> None:
        self._file, self.write = file, write

    def __getattr__(self, name: str) -> object:
        return getattr(self._file, name)


def test_resume_after_sigkill_loses_nothing(tmp_path: Path) -> None:
    frames = 16
    source = tmp_path / "src"
    assert lentimux("sample", "--frames", frames, "--size", "480x270", source).returncode == 0
    clean, resumed = tmp_path / "clean", tmp_path / "resumed"
    clean.mkdir()
    resumed.mkdir()

    def args(out: Path) -> list[object]:
        return [
            sys.executable,
            "-m",
            "server.cli",
            "batch",
            "--color",
            source / "color_%04d.png",
            "--depth",
            source / "depth_%04d.png",
            "-o",
            out / "panel_%04d.png",
            "--quiet",
        ]

    assert subprocess.run(args(clean), cwd=REPO, capture_output=True, timeout=300).returncode == 0
    process = subprocess.Popen(
        args(resumed), cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    journal = resumed / "lentimux-manifest.journal"  # a record a line, as each frame is done
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and process.poll() is None:
            if journal.exists() and journal.read_bytes().count(b'"status": "done"') >= 3:
                break
            time.sleep(0.02)
        process.send_signal(signal.SIGKILL)
    finally:
        process.wait(30)
    raw_lines = journal.read_bytes().splitlines()
    if raw_lines and not journal.read_bytes().endswith(b"\n"):
        raw_lines = raw_lines[:-1]  # the kill may cut the last record short (README)
    lines = [json.loads(line) for line in raw_lines]
    assert "run" in lines[0], "the run's own line first"
    records = [line for line in lines if "record" in line]
    recorded_done = {int(r["frame"]) for r in records if r["record"]["status"] == "done"}
    assert 3 <= len(recorded_done) < frames, "killed part-way"
    rerun = subprocess.run(
        args(resumed)[:-1], cwd=REPO, capture_output=True, text=True, timeout=300
    )
    assert rerun.returncode == 0, rerun.stderr
    # What the killed run left half-written is gone (the lock file stays, unlocked).
    leftovers = [p.name for p in resumed.iterdir() if p.name.startswith(".")]
    assert leftovers in ([], [".lentimux-batch.lock"]), leftovers
    assert _summary(rerun) == (frames - len(recorded_done), len(recorded_done), 0), (
        "only unrecorded frames are redone"
    )
    assert not journal.exists(), "folded into the manifest"
    manifest = json.loads((resumed / "lentimux-manifest.json").read_text())
    assert {r["status"] for r in manifest["frames"].values()} == {"done"}
    assert len(manifest["frames"]) == frames
    # The killed run is known from its journal: its frames still name what made them.
    runs = {run["run"] for run in manifest["runs"]}
    assert runs == {1, 2} and {r["run"] for r in manifest["frames"].values()} == runs
    for number in range(1, frames + 1):
        name = f"panel_{number:04d}.png"
        np.testing.assert_array_equal(
            io.read_color(resumed / name), io.read_color(clean / name), err_msg=name
        )


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_an_interrupted_image_job_stops_cleanly_and_resumes(
    tmp_path: Path, stop: signal.Signals
) -> None:
    frames = 12
    source = tmp_path / "src"
    assert lentimux("sample", "--frames", frames, "--size", "480x270", source).returncode == 0
    out = tmp_path / "out"
    out.mkdir()
    args = ["batch", "--color", source / "color_%04d.png", "--depth", source / "depth_%04d.png"]
    args += ["-o", out / "panel_%04d.png"]
    journal = out / "lentimux-manifest.journal"
    returncode, errors = _signal_once_recorded(args, journal, stop)
    assert returncode == 130, errors
    assert "interrupted; rerun the same command to continue" in errors
    # Stopped cleanly: the manifest saved, every frame it calls done whole, nothing
    # half-written left behind.
    records = json.loads((out / "lentimux-manifest.json").read_text())["frames"]
    done = sorted(int(number) for number, record in records.items() if record["status"] == "done")
    assert 2 <= len(done) < frames, done
    assert not journal.exists(), "folded into the manifest on the way out"
    on_disk = {int(p.stem.split("_")[1]) for p in out.glob("panel_*.png")}
    # Every frame recorded is there; one the signal caught between its write and its
    # record may be there unrecorded (it is rendered again: a frame in flight).
    assert set(done) <= on_disk and len(on_disk - set(done)) <= 2, (done, on_disk)
    for number in on_disk:
        assert io.read_color(out / f"panel_{number:04d}.png").shape == (1080, 1920, 3)
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] in (
        [],
        [".lentimux-batch.lock"],
    )
    rerun = lentimux(*args, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert _summary(rerun) == (frames - len(done), len(done), 0), "nothing recorded is redone"


def test_float_and_16_bit_frames_into_a_video(shot: Path, tmp_path: Path) -> None:
    """EXR (float) and 16-bit frames into FFV1: a 16-bit video, each frame its 16-bit PNG."""
    from renderer.metrics import to_float
    from server.video import read_video_frames

    for number in (1, 2):
        color = to_float(io.read_color(shot / f"color_{number:04d}.png"))
        io.write_image(tmp_path / f"c_{number:04d}.exr", color, 32)
        io.write_image(tmp_path / f"c16_{number:04d}.png", color, 16)
    runs = {"exr": "c_%04d.exr", "16": "c16_%04d.png"}
    for label, colour in runs.items():
        common = ["--color", tmp_path / colour, "--depth", shot / "depth_%04d.png"]
        common += ["--profile", shot / "small.toml", "--frames", "1-2", "--color-encoding", "srgb"]
        (tmp_path / label).mkdir()
        video = lentimux("batch", *common, "-o", tmp_path / label / "panel.mkv")
        assert video.returncode == 0, video.stderr
        assert "rounded to 8 bits" not in video.stderr
        images = lentimux("batch", *common, "-o", tmp_path / label / "p_%04d.png")
        assert images.returncode == 0, images.stderr
        frames = read_video_frames(tmp_path / label / "panel.mkv")
        for index, number in enumerate((1, 2)):
            png = io.read_color(tmp_path / label / f"p_{number:04d}.png")
            assert png.dtype == np.uint16
            np.testing.assert_array_equal(frames[index], png)


def test_a_video_keeps_its_first_frames_depth(shot: Path, tmp_path: Path) -> None:
    """An 8-bit first frame makes an 8-bit video: a 16-bit frame after it is rounded, with
    a note; a 16-bit first frame makes a 16-bit video, an 8-bit frame in it exact."""
    from server.video import read_video_frames

    def mixed(deep_frame: int) -> Path:
        folder = tmp_path / f"deep{deep_frame}"
        folder.mkdir()
        for number in (1, 2):
            color = io.read_color(shot / f"color_{number:04d}.png")
            io.write_image(folder / f"c_{number:04d}.png", color, 16 if number == deep_frame else 8)
        return folder

    for deep_frame in (1, 2):
        folder = mixed(deep_frame)
        common = ["--color", folder / "c_%04d.png", "--depth", shot / "depth_%04d.png"]
        common += ["--profile", shot / "small.toml", "--frames", "1-2"]
        video = lentimux("batch", *common, "-o", folder / "panel.mkv")
        assert video.returncode == 0, video.stderr
        images = lentimux("batch", *common, "-o", folder / "p_%04d.png")
        pngs = [io.read_color(folder / f"p_{n:04d}.png") for n in (1, 2)]
        frames = read_video_frames(folder / "panel.mkv")
        if deep_frame == 2:
            assert (
                "frame 2 is 16-bit, the video 8 bits a channel as its first frame 1 is: "
                "rounded to 8 bits" in video.stderr
            ), video.stderr
            assert frames[0].dtype == np.uint8
            np.testing.assert_array_equal(frames[0], pngs[0])
            np.testing.assert_array_equal(frames[1], np.rint(pngs[1] / 257.0).astype(np.uint8))
        else:
            assert "rounded" not in video.stderr and images.returncode == 0
            assert frames[0].dtype == np.uint16
            np.testing.assert_array_equal(frames[0], pngs[0])
            np.testing.assert_array_equal(frames[1], pngs[1].astype(np.uint16) * 257)


def test_a_shot_recoded_from_linear_light_makes_a_16_bit_video(shot: Path, tmp_path: Path) -> None:
    """8-bit codes taken as linear light are recoded to sRGB in float, and written at 16
    bits: the video as its PNGs, with no rounding told (every frame is recoded alike)."""
    from server.video import read_video_frames

    common = ["--color", shot / "color_%04d.png", "--depth", shot / "depth_%04d.png"]
    common += ["--profile", shot / "small.toml", "--frames", "1-2", "--color-encoding", "linear"]
    video = lentimux("batch", *common, "-o", tmp_path / "panel.mkv")
    assert video.returncode == 0 and "rounded" not in video.stderr, video.stderr
    images = lentimux("batch", *common, "-o", tmp_path / "p_%04d.png")
    assert images.returncode == 0, images.stderr
    frames = read_video_frames(tmp_path / "panel.mkv")
    for index, number in enumerate((1, 2)):
        png = io.read_color(tmp_path / f"p_{number:04d}.png")
        assert frames[index].dtype == png.dtype == np.uint16
        np.testing.assert_array_equal(frames[index], png)


def test_a_damaged_frame_of_a_video_output_is_named_and_spoils_no_other(tmp_path: Path) -> None:
    """FFV1 as archives keep it: a CRC on every slice, so the decoder names the damage, and
    every frame a key frame, so the frames after a damaged one decode as they were."""
    import av
    import av.logging

    from server.video import LosslessVideoWriter, read_video_frames

    rng = np.random.default_rng(3)
    pictures = [rng.integers(0, 256, (64, 128, 3), dtype=np.uint8) for _ in range(4)]
    writer = LosslessVideoWriter(tmp_path / "v.mkv")
    for picture in pictures:
        writer.write(picture)
    writer.finish()
    with av.open(str(tmp_path / "v.mkv")) as container:
        packets = [(p.pos, p.size) for p in container.demux(video=0) if p.size]
    assert len(packets) == 4
    data = bytearray((tmp_path / "v.mkv").read_bytes())
    position, size = packets[1]
    data[position + size // 2] ^= 0x5A  # inside frame 2's slices
    (tmp_path / "v.mkv").write_bytes(bytes(data))
    level = av.logging.get_level()
    av.logging.set_level(av.logging.ERROR)  # PyAV passes FFmpeg's log on only when asked
    try:
        with av.logging.Capture() as logs:
            frames = read_video_frames(tmp_path / "v.mkv")
    finally:
        av.logging.set_level(level)
    assert any("CRC mismatch" in message for _, _, message in logs), logs
    assert len(frames) == 4
    for index in (0, 2, 3):
        np.testing.assert_array_equal(frames[index], pictures[index])
    assert not np.array_equal(frames[1], pictures[1])


def test_a_2dz_video_frame_whose_crc_fails_is_reported(shot: Path, tmp_path: Path) -> None:
    """FFV1 conceals a damaged slice and only logs it: the reader refuses that frame,
    naming the damage, and goes on (every frame a key frame, the next ones are whole)."""
    from server.video import LosslessVideoWriter

    video = tmp_path / "in.mkv"
    writer = LosslessVideoWriter(video)
    for number in range(1, 5):
        color = io.read_color(shot / f"color_{number:04d}.png")
        depth = np.round(io.read_color(shot / f"depth_{number:04d}.png") / 257.0)
        writer.write(np.concatenate([color, depth.astype(np.uint8)], axis=1))
    writer.finish()
    import av

    with av.open(str(video)) as container:
        packets = [(p.pos, p.size) for p in container.demux(video=0) if p.size]
    data = bytearray(video.read_bytes())
    position, size = packets[1]
    data[position + size // 2] ^= 0x5A  # inside frame 2's slices
    video.write_bytes(bytes(data))
    common = ("batch", "--packed", video, "--profile", shot / "small.toml", "--quiet")
    skipped = lentimux(*common, "-o", tmp_path / "p_%04d.png", "--on-error", "skip")
    assert skipped.returncode == 2, skipped.stderr
    assert f"{video}: frame 2 is damaged (slice CRC mismatch" in skipped.stderr
    assert "failed frames: 2" in skipped.stderr
    assert sorted(p.name for p in tmp_path.glob("p_*.png")) == [
        "p_0001.png",
        "p_0003.png",
        "p_0004.png",
    ]
    # Into a video, of no frame that renders: none written, and said so.
    only_damaged = lentimux(*common, "-o", tmp_path / "v.mkv", "--frames", 2, "--on-error", "skip")
    assert only_damaged.returncode == 2
    assert "every frame failed; no video was written" in only_damaged.stderr
    assert not (tmp_path / "v.mkv").exists()


def test_a_damage_logged_twice_alike_is_told_each_time(tmp_path: Path) -> None:
    """Two frames damaged alike make H.264's decoder log the same message twice, and a
    second reader of the file in the same process logs it again: each time the frame
    and those predicted from it fail (FFmpeg's log drops a message that repeats the
    one before unless told not to: they came back as good, and wrong)."""
    import av
    import av.logging

    from server.video import PackedVideoReader

    clean = tmp_path / "clean.mp4"
    options = {"g": "12", "bf": "0", "qp": "10", "keyint_min": "1", "sc_threshold": "0"}
    picture = np.random.default_rng(0).integers(0, 255, (32, 64, 3), dtype=np.uint8)
    with av.open(str(clean), "w") as container:
        stream = container.add_stream("libx264", rate=24, options=options)
        _set_format(stream, 64, 32, "yuv420p")
        for number in range(48):
            moved = np.roll(picture, number % 12, axis=1)
            container.mux(stream.encode(av.VideoFrame.from_ndarray(moved, format="rgb24")))
        container.mux(stream.encode())
    with av.open(str(clean)) as container:
        packets = [(p.pos, p.size) for p in container.demux(video=0) if p.size]
    video = tmp_path / "damaged.mp4"

    def damaged_at(offset: int) -> list[str]:
        """Damage packets 3 and 15 (frames 4 and 16) alike; what decoding them logs."""
        data = bytearray(clean.read_bytes())
        for packet in (3, 15):
            position = packets[packet][0] + offset
            data[position : position + 2] = b"\x00\x00"
        video.write_bytes(bytes(data))
        level, skip = av.logging.get_level(), av.logging.get_skip_repeated()
        av.logging.set_level(av.logging.ERROR)
        av.logging.set_skip_repeated(False)
        try:
            with av.logging.Capture(local=False) as logs, av.open(str(video)) as container:
                for _ in container.decode(video=0):
                    pass
        finally:
            av.logging.set_level(level)
            av.logging.set_skip_repeated(skip)
        return [message for _, _, message in logs]

    offset = next(
        offset
        for offset in range(10, packets[3][1] - 4, 7)
        # One message each, the same: the second repeats the one just before it.
        if len(found := damaged_at(offset)) == 2
        and found[0] == found[1]
        and "error while decoding" in found[0]
    )
    damaged_at(offset)
    for _ in range(2):
        reader = PackedVideoReader(video)
        failed = []
        for number in range(1, 20):
            try:
                reader.read(number)
            except InputError:
                failed.append(number)
        reader.close()
        assert failed == [*range(4, 13), *range(16, 20)]  # each to its next key frame


def test_a_16_bit_2dz_video_is_read_at_16_bits(shot: Path, tmp_path: Path) -> None:
    """A 2D+Z video of 16 bits a channel renders as its frames as 16-bit images do."""
    from server.video import LosslessVideoWriter

    (tmp_path / "images").mkdir()
    writer = LosslessVideoWriter(tmp_path / "shot16.mkv")
    for number in (1, 2):
        color = io.read_color(shot / f"color_{number:04d}.png").astype(np.uint16) * 257
        depth = io.read_color(shot / f"depth_{number:04d}.png")  # 16-bit grey, three channels
        packed = np.concatenate([color, depth], axis=1)
        writer.write(packed)
        io.write_image(tmp_path / f"images/sbs_{number:04d}.png", packed)
    writer.finish()
    small = ("--profile", shot / "small.toml", "--quiet")
    for source, out in ((tmp_path / "shot16.mkv", "v"), (tmp_path / "images/sbs_%04d.png", "i")):
        (tmp_path / out).mkdir()
        done = lentimux("batch", "--packed", source, "-o", tmp_path / out / "p_%04d.png", *small)
        assert done.returncode == 0, done.stderr
    for number in (1, 2):
        from_video = io.read_color(tmp_path / f"v/p_{number:04d}.png")
        assert from_video.dtype == np.uint16
        np.testing.assert_array_equal(from_video, io.read_color(tmp_path / f"i/p_{number:04d}.png"))


def _flat_depth_video(shot: Path, video: Path, frames: int) -> Path:
    """An FFV1 2D+Z video of the shot's colour frames (in turn) beside a flat mid-grey depth."""
    from server.video import LosslessVideoWriter

    writer = LosslessVideoWriter(video)
    for number in range(1, frames + 1):
        color = io.read_color(shot / f"color_{(number - 1) % 6 + 1:04d}.png")
        writer.write(np.concatenate([color, np.full_like(color, 128)], axis=1))
    writer.finish()
    return video


def test_a_video_cut_short_is_noted_and_one_with_no_frame_refused(
    shot: Path, tmp_path: Path
) -> None:
    whole = _flat_depth_video(shot, tmp_path / "whole.mkv", 12).read_bytes()
    (tmp_path / "half.mkv").write_bytes(whole[: len(whole) // 2])  # a copy stopped half-way
    (tmp_path / "out").mkdir()
    small = ("--profile", shot / "small.toml")
    half = lentimux(
        "batch", "--packed", tmp_path / "half.mkv", "-o", tmp_path / "out/p_%04d.png", *small
    )
    assert half.returncode == 0, half.stderr
    kept = len(list((tmp_path / "out").glob("p_*.png")))
    assert 0 < kept < 12
    assert f"its container says 12 frames, its stream holds {kept}: cut short?" in half.stderr
    intact = lentimux(
        "batch", "--packed", tmp_path / "whole.mkv", "-o", tmp_path / "w_%04d.png", *small
    )
    assert intact.returncode == 0 and "cut short" not in intact.stderr, intact.stderr
    (tmp_path / "head.mkv").write_bytes(whole[:600])  # its header, and no frame
    empty = lentimux(
        "batch", "--packed", tmp_path / "head.mkv", "-o", tmp_path / "e_%04d.png", *small
    )
    assert empty.returncode == 2
    assert "head.mkv: holds no frame (cut short, or not a video?)" in empty.stderr
    folder = tmp_path / "take.mp4"
    folder.mkdir()
    named = lentimux("batch", "--packed", folder, "-o", tmp_path / "f_%04d.png", *small)
    assert named.returncode == 2 and "take.mp4: is a folder, not a video file" in named.stderr


def test_a_video_a_player_shows_turned_is_noted(shot: Path, tmp_path: Path) -> None:
    import av

    video = tmp_path / "portrait.mp4"
    with av.open(str(video), "w") as container:
        stream = container.add_stream("libx264", rate=24, options={"qp": "0"})
        _set_format(stream, 64, 32, "yuv444p")
        stream.set_display_rotation(90)  # as a phone stores portrait video
        packed = np.full((32, 64, 3), 128, np.uint8)
        for _ in range(2):
            container.mux(stream.encode(av.VideoFrame.from_ndarray(packed, format="rgb24")))
        container.mux(stream.encode())
    done = lentimux("batch", "--packed", video, "-o", tmp_path / "p_%04d.png", "--views", 4)
    assert done.returncode == 0, done.stderr
    assert "a player shows its pictures turned 90 degrees" in done.stderr
    assert "lentimux reads them as stored, not turned" in done.stderr


def test_a_video_of_two_streams_reads_the_larger_and_a_variable_rate_is_noted(
    tmp_path: Path,
) -> None:
    import av

    video = tmp_path / "two.mkv"
    with av.open(str(video), "w") as container:
        proxy = container.add_stream("ffv1", rate=24)  # a small preview first, as editors add
        _set_format(proxy, 32, 16, "bgr0")
        main = container.add_stream("ffv1", rate=24)
        _set_format(main, 64, 32, "bgr0")
        for _ in range(2):
            for stream, grey in ((proxy, 50), (main, 200)):
                packed = np.full(
                    (stream.codec_context.height, stream.codec_context.width, 3), 128, np.uint8
                )
                packed[:, : stream.codec_context.width // 2] = grey
                picture = av.VideoFrame.from_ndarray(packed, format="rgb24")
                container.mux(stream.encode(picture))
        for stream in (proxy, main):
            container.mux(stream.encode())
    done = lentimux("batch", "--packed", video, "-o", tmp_path / "p_%04d.png", "--views", 4)
    assert done.returncode == 0, done.stderr
    assert f"note: {video} has 2 video streams: reading #1 64x32" in done.stderr
    assert io.image_size(tmp_path / "p_0001.png") == (1920, 1080)
    # A phone's variable rate: 10 frames 1/30 s apart, then 10 at 1/15 s.
    phone = tmp_path / "phone.mp4"
    with av.open(str(phone), "w") as container:
        stream = container.add_stream("libx264", rate=30, options={"qp": "0"})
        _set_format(stream, 64, 32, "yuv444p")
        stream.codec_context.time_base = Fraction(1, 90000)
        time = 0
        for number in range(20):
            picture = av.VideoFrame.from_ndarray(np.full((32, 64, 3), 128, np.uint8), "rgb24")
            picture.pts, picture.time_base = time, Fraction(1, 90000)
            time += 3000 if number < 10 else 6000
            container.mux(stream.encode(picture))
        container.mux(stream.encode())
    varied = lentimux("batch", "--packed", phone, "-o", tmp_path / "v.mkv", "--views", 4)
    assert varied.returncode == 0, varied.stderr
    assert "has a variable frame rate (frames 0.0333 to 0.0667 s apart)" in varied.stderr
    images = lentimux("batch", "--packed", phone, "-o", tmp_path / "i_%04d.png", "--views", 4)
    assert images.returncode == 0 and "variable frame rate" not in images.stderr  # no times


@pytest.mark.parametrize(("suffix", "container_format"), [(".ts", "mpegts"), (".m4v", "mp4")])
def test_broadcast_and_camera_containers_are_videos(
    tmp_path: Path, suffix: str, container_format: str
) -> None:
    import av

    video = tmp_path / f"clip{suffix}"
    with av.open(str(video), "w", format=container_format) as container:
        stream = container.add_stream("libx264", rate=25, options={"qp": "0"})
        _set_format(stream, 320, 180, "yuv420p")
        for number in range(1, 4):
            packed = np.full((180, 320, 3), 128, np.uint8)
            packed[:, :160] = 60 * number
            container.mux(stream.encode(av.VideoFrame.from_ndarray(packed, format="rgb24")))
        container.mux(stream.encode())
    done = lentimux("batch", "--packed", video, "-o", tmp_path / "p_%04d.png", "--views", 4)
    assert done.returncode == 0, done.stderr
    assert sorted(path.name for path in tmp_path.glob("p_*.png")) == [
        "p_0001.png",
        "p_0002.png",
        "p_0003.png",
    ]


def test_an_hdr_video_is_noted(tmp_path: Path) -> None:
    import av

    video = tmp_path / "hlg.mp4"
    with av.open(str(video), "w") as container:
        stream = container.add_stream("libx264", rate=24, options={"qp": "0"})
        _set_format(stream, 320, 180, "yuv420p")
        stream.codec_context.color_trc = 18  # HLG, as phones record by default
        for _ in range(2):
            picture = av.VideoFrame.from_ndarray(np.full((180, 320, 3), 128, np.uint8), "rgb24")
            picture.color_trc = 18
            container.mux(stream.encode(picture))
        container.mux(stream.encode())
    done = lentimux("batch", "--packed", video, "-o", tmp_path / "p_%04d.png", "--views", 4)
    assert done.returncode == 0, done.stderr
    assert "is coded with the HLG (ARIB STD-B67) HDR curve; its codes are read as sRGB" in (
        done.stderr
    )


def test_a_video_that_changes_its_size_fails_the_frames_of_the_other_size(
    shot: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Two takes spliced into one stream: the frames of the second size are bad frames.
    from server import batch
    from server.video import PackedVideoReader

    _flat_depth_video(shot, tmp_path / "v.mkv", 4)
    real_read = PackedVideoReader.read

    def spliced(self: PackedVideoReader, frame: int) -> np.ndarray:
        image = real_read(self, frame)
        return image[: image.shape[0] // 2] if frame >= 3 else image  # the second take

    monkeypatch.setattr(PackedVideoReader, "read", spliced)
    job = batch.BatchJob(
        packed=str(tmp_path / "v.mkv"),
        panel=str(tmp_path / "p_%04d.png"),
        options=batch.RenderOptions(profile=str(shot / "small.toml")),
        on_error="skip",
    )
    summary = batch.run_batch(job, quiet=True, log=lambda message: None)
    assert summary.done == [1, 2] and sorted(summary.failed) == [3, 4]
    width, height = 2 * 160, 90  # the shot's colour beside its depth
    told = summary.failed[3]
    assert told.endswith(
        f"v.mkv#3: {width}x{height // 2}, the video's first frame read is {width}x{height}"
    )


def test_a_videos_frame_rate_and_a_quiet_job(shot: Path, tmp_path: Path) -> None:
    import av

    common = ["--color", shot / "color_%04d.png", "--depth", shot / "depth_%04d.png"]
    common += ["--profile", shot / "small.toml", "--frames", "1-2"]
    made = lentimux("batch", *common, "-o", tmp_path / "v.mkv", "--fps", "30000/1001", "--quiet")
    assert made.returncode == 0 and made.stderr == "", made.stderr
    again = lentimux("batch", *common, "-o", tmp_path / "w.mkv", "--fps", "30000/1001", "--quiet")
    assert again.returncode == 0, again.stderr
    # The same frames make the same file: no date or random id in it.
    assert (tmp_path / "w.mkv").read_bytes() == (tmp_path / "v.mkv").read_bytes()
    with av.open(str(tmp_path / "v.mkv")) as container:  # tagged as what it holds: sRGB codes
        tags = container.streams.video[0].codec_context
        # BT.709 primaries, the sRGB curve (IEC 61966-2-1), RGB, full range (pixfmt.h)
        assert (tags.color_primaries, tags.color_trc, tags.colorspace, tags.color_range) == (
            1,
            13,
            0,
            2,
        )
    with av.open(str(tmp_path / "v.mkv")) as container:
        assert container.streams.video[0].average_rate == Fraction(30000, 1001)
    lapse = lentimux("batch", *common, "-o", tmp_path / "l.mkv", "--fps", "1/3600", "--quiet")
    assert lapse.returncode == 0, lapse.stderr
    with av.open(str(tmp_path / "l.mkv")) as container:
        assert container.streams.video[0].average_rate == Fraction(1, 3600)
    too_slow = lentimux("batch", *common, "-o", tmp_path / "s.mkv", "--fps", 1e-6)
    assert too_slow.returncode == 2 and "a frame a day" in too_slow.stderr
    images = lentimux("batch", *common, "-o", tmp_path / "p_%04d.png", "--fps", 30)
    assert images.returncode == 0 and "fps has no effect" in images.stderr
    bad = lentimux("batch", *common, "-o", tmp_path / "w.mkv", "--fps", 0)
    assert bad.returncode == 2 and "fps" in bad.stderr
    # quiet is a job key like the others: nothing but errors.
    job = tmp_path / "job.toml"
    job.write_text(f'quiet = true\nfps = 12\noutput = "{tmp_path}/j.mkv"\n')
    quiet = lentimux("batch", job, *common)
    assert quiet.returncode == 0 and quiet.stderr == "", quiet.stderr
    with av.open(str(tmp_path / "j.mkv")) as container:
        assert container.streams.video[0].average_rate == 12
    # Unless told: an image sequence becomes 24 frames/s, a video keeps its input's rate.
    plain = lentimux("batch", *common, "-o", tmp_path / "plain.mkv", "--quiet")
    assert plain.returncode == 0, plain.stderr
    with av.open(str(tmp_path / "plain.mkv")) as container:
        assert container.streams.video[0].average_rate == 24
    from server.video import LosslessVideoWriter

    source = LosslessVideoWriter(tmp_path / "sbs.mkv", Fraction(30000, 1001))
    colour = io.read_color(shot / "color_0001.png")
    grey = np.repeat(np.round(io.read_depth(shot / "depth_0001.png").values / 257)[..., None], 3, 2)
    for _ in range(2):
        source.write(np.concatenate([colour, grey.astype(np.uint8)], axis=1))
    source.finish()
    kept = lentimux(
        "batch",
        "--packed",
        tmp_path / "sbs.mkv",
        "--profile",
        shot / "small.toml",
        "-o",
        tmp_path / "kept.mkv",
        "--quiet",
    )
    assert kept.returncode == 0, kept.stderr
    with av.open(str(tmp_path / "kept.mkv")) as container:
        assert container.streams.video[0].average_rate == Fraction(30000, 1001)


def test_an_h264_mp4_2dz_video_renders_as_its_decoded_frames(shot: Path, tmp_path: Path) -> None:
    """The README's `shot_2dz.mp4`: a lossy H.264 stream renders exactly as the frames
    it decodes to would, written out as images."""
    import av

    from server.video import read_video_frames

    video = tmp_path / "shot_2dz.mp4"
    with av.open(str(video), "w") as container:
        stream = container.add_stream("libx264", rate=24)
        _set_format(stream, 320, 90, "yuv420p")
        for number in range(1, 5):
            color = io.read_color(shot / f"color_{number:04d}.png")
            depth = io.read_color(shot / f"depth_{number:04d}.png")
            depth8 = np.round(depth.astype(np.float64) / 257.0).astype(np.uint8)
            packed = np.ascontiguousarray(np.concatenate([color, depth8], axis=1))
            picture = av.VideoFrame.from_ndarray(packed, format="rgb24")
            for packet in stream.encode(picture):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    decoded = read_video_frames(video)
    assert len(decoded) == 4
    for number, picture in enumerate(decoded, 1):
        io.write_image(tmp_path / f"sbs_{number:04d}.png", picture)
    small = ["--profile", shot / "small.toml"]
    (tmp_path / "v").mkdir()
    (tmp_path / "i").mkdir()
    from_video = lentimux("batch", "--packed", video, "-o", tmp_path / "v/p_%04d.png", *small)
    assert from_video.returncode == 0, from_video.stderr
    from_images = lentimux(
        "batch", "--packed", tmp_path / "sbs_%04d.png", "-o", tmp_path / "i/p_%04d.png", *small
    )
    assert from_images.returncode == 0, from_images.stderr
    for number in range(1, 5):
        np.testing.assert_array_equal(
            io.read_color(tmp_path / f"v/p_{number:04d}.png"),
            io.read_color(tmp_path / f"i/p_{number:04d}.png"),
        )


def test_video_round_trip(shot: Path, tmp_path: Path) -> None:
    """2D+Z video in (FFV1, so exact), FFV1 video out: the same pixels as a numbered sequence,
    the frames' WOWvx header read (and its row blanked) alike."""
    from renderer.wowvx import Header, write_header
    from server.video import LosslessVideoWriter, read_video_frames

    packed_dir = tmp_path / "packed"
    packed_dir.mkdir()
    writer = LosslessVideoWriter(tmp_path / "shot.mkv")
    for number in range(1, 7):
        color = io.read_color(shot / f"color_{number:04d}.png")
        depth = io.read_color(shot / f"depth_{number:04d}.png")
        depth8 = np.round(depth.astype(np.float64) / 257.0).astype(np.uint8)
        packed = np.concatenate([color, depth8], axis=1)
        packed = write_header(
            packed, Header(factor=128, factor_select=True)
        )  # D twice the profile's
        writer.write(packed)
        io.write_image(packed_dir / f"sbs_{number:04d}.png", packed)
    writer.finish()
    small = shot / "small.toml"
    from_video = lentimux(
        "batch",
        "--packed",
        tmp_path / "shot.mkv",
        "-o",
        tmp_path / "panel.mkv",
        "--profile",
        small,
        "--frames",
        "2-5",
    )
    assert from_video.returncode == 0, from_video.stderr
    # A frame into a video is done once the video is written.
    records = json.loads((tmp_path / "lentimux-manifest.json").read_text())["frames"]
    assert {number: record["status"] for number, record in records.items()} == {
        str(n): "done" for n in range(2, 6)
    }
    from_images = lentimux(
        "batch",
        "--packed",
        packed_dir / "sbs_%04d.png",
        "-o",
        tmp_path / "p_%04d.png",
        "--profile",
        small,
        "--frames",
        "2-5",
    )
    assert from_images.returncode == 0, from_images.stderr
    for done in (from_video, from_images):
        assert done.stderr.count("its WOWvx header sets depth gain 200%") == 1, done.stderr

    frames = read_video_frames(tmp_path / "panel.mkv")
    assert len(frames) == 4
    for index, number in enumerate(range(2, 6)):
        np.testing.assert_array_equal(
            frames[index], io.read_color(tmp_path / f"p_{number:04d}.png")
        )
    lossy = lentimux(
        "batch", "--packed", tmp_path / "shot.mkv", "-o", tmp_path / "panel.mp4", "--profile", small
    )
    assert lossy.returncode == 2 and "lossless FFV1" in lossy.stderr
    beyond = lentimux(
        "batch",
        "--packed",
        tmp_path / "shot.mkv",
        "-o",
        tmp_path / "again.mkv",
        "--profile",
        small,
        "--frames",
        "5-9",
        "--on-error",
        "skip",
    )
    assert beyond.returncode == 2 and "has no frame 7" in beyond.stderr


# -- what a job must not do to files already there -------------------------------------------------


def _digests(directory: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(directory.iterdir()) if path.is_file()}


@pytest.mark.parametrize("output", ["color_%04d.png", "./depth_####.png", "../shot/color_%04d.png"])
def test_an_output_over_an_input_is_refused(tmp_path: Path, output: str) -> None:
    shot = tmp_path / "shot"
    assert lentimux("sample", "--frames", 3, "--size", "64x36", shot).returncode == 0
    before = _digests(shot)
    done = lentimux(
        "batch",
        "--color",
        shot / "color_%04d.png",
        "--depth",
        shot / "depth_%04d.png",
        "-o",
        f"{shot}/{output}",
    )
    assert done.returncode == 2 and "would overwrite the input" in done.stderr, done.stderr
    assert _digests(shot) == before


def test_an_output_over_a_link_to_an_input_is_refused_even_with_force(tmp_path: Path) -> None:
    shot, links = tmp_path / "shot", tmp_path / "links"
    assert lentimux("sample", "--frames", 2, "--size", "64x36", shot).returncode == 0
    links.mkdir()
    for path in shot.glob("*_000?.png"):
        (links / path.name).symlink_to(path)
    before = {path.name: os.readlink(path) for path in links.iterdir()}
    pattern = ["--color", links / "color_%04d.png", "--depth", links / "depth_%04d.png"]
    done = lentimux("batch", *pattern, "-o", links / "color_%04d.png", "--force")
    assert done.returncode == 2, done.stderr
    assert f"would overwrite the input {links / 'color_0001.png'}" in done.stderr, done.stderr
    assert {path.name: os.readlink(path) for path in links.iterdir()} == before


def test_an_input_replaced_during_the_run_is_rendered_again_next_run(
    shot: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from server import batch

    source = tmp_path / "source"
    shutil.copytree(shot, source)
    real_read = batch._Reader.__call__

    def read_then_replace(self: batch._Reader, inputs: batch.FrameInputs) -> object:
        loaded = real_read(self, inputs)
        if inputs.frame == 2:  # re-exported while the run goes on, after its read
            replacement = source / "new.png"
            shutil.copyfile(source / "color_0005.png", replacement)
            os.replace(replacement, source / "color_0002.png")
        return loaded

    monkeypatch.setattr(batch._Reader, "__call__", read_then_replace)
    job = _image_job(source, tmp_path / "out" / "p_%04d.png", frames=[1, 2, 3])
    (tmp_path / "out").mkdir()
    first = batch.run_batch(job, quiet=True, log=lambda message: None)
    assert sorted(first.done) == [1, 2, 3]
    monkeypatch.setattr(batch._Reader, "__call__", real_read)
    again = batch.run_batch(job, quiet=True, log=lambda message: None)
    assert again.done == [2] and sorted(again.skipped) == [1, 3]


def test_outputs_never_go_into_a_folder_read_for_frames(shot: Path, tmp_path: Path) -> None:
    colours = tmp_path / "colours"
    colours.mkdir()
    for path in sorted(shot.glob("color_*.png"))[:2]:
        shutil.copyfile(path, colours / path.name)
    before = _digests(colours)
    done = lentimux(
        "batch", "--color", colours, "--depth", shot / "depth_%04d.png", "-o", colours / "p_%d.png"
    )
    assert done.returncode == 2
    assert f"writes into {colours}, which --color reads frames from" in done.stderr
    assert _digests(colours) == before


def test_a_write_that_fails_under_stop_loses_no_record(
    shot: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Frame 2's output cannot be written (a folder has its name). Frame 1's write is
    # held until frame 2's has failed, so that it lands while the run drains: it is
    # still recorded, and the stop still reported, so what is on disk is what the
    # manifest and the summary say.
    import threading

    from server import batch

    (tmp_path / "panel_0002.png").mkdir()
    real_write = batch._Writer.__call__
    failed = threading.Event()

    def write(self: batch._Writer, frame: int, result: object) -> list[str]:
        if frame == 1:
            assert failed.wait(60), "frame 2's write never failed"
            return real_write(self, frame, result)
        try:
            return real_write(self, frame, result)
        finally:
            failed.set()

    monkeypatch.setattr(batch._Writer, "__call__", write)
    job = batch.BatchJob(
        color=str(shot / "color_%04d.png"),
        depth=str(shot / "depth_####.png"),
        panel=str(tmp_path / "panel_%04d.png"),
        options=batch.RenderOptions(profile=str(shot / "small.toml")),
        frames=[1, 2],
        writers=2,
    )
    summary = batch.run_batch(job, quiet=True, log=lambda message: None)
    assert summary.stopped is not None and summary.stopped.startswith("frame 2: ")
    assert summary.done == [1] and list(summary.failed) == [2]
    on_disk = {int(p.stem[-4:]) for p in tmp_path.glob("panel_*.png") if p.is_file()}
    records = json.loads((tmp_path / "lentimux-manifest.json").read_text())["frames"]
    recorded = {int(n) for n, record in records.items() if record["status"] == "done"}
    assert on_disk == recorded == {1}


def test_direct_with_an_atlas_is_refused_before_anything_starts(shot: Path, tmp_path: Path) -> None:
    done = _batch(shot, tmp_path, "--method", "direct", "--atlas", tmp_path / "q_%04d.png")
    assert done.returncode == 2
    assert "makes the panel image only, no atlas" in done.stderr and "frame 1" not in done.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_gap_in_the_frames_found_is_noted(shot: Path, tmp_path: Path) -> None:
    gappy = tmp_path / "gappy"
    gappy.mkdir()
    for number in (1, 2, 5, 6):
        for role in ("color", "depth"):
            shutil.copyfile(shot / f"{role}_{number:04d}.png", gappy / f"{role}_{number:04d}.png")
    (tmp_path / "out").mkdir()
    done = _batch(gappy, tmp_path / "out", "--profile", shot / "small.toml")
    assert done.returncode == 0, done.stderr
    assert "note: no frame 3-4 between 1 and 6; --frames 1-6 makes such gaps failures" in (
        done.stderr
    )
    # A stray file with a date for a number: one gap, told as one range.
    for role in ("color", "depth"):
        shutil.copyfile(shot / f"{role}_0001.png", gappy / f"{role}_20240101.png")
    stray = _batch(gappy, tmp_path / "out", "--profile", shot / "small.toml", "--quiet")
    assert "note: no frame 3-4, 7-20240100 between 1 and 20240101" in stray.stderr


def test_dropping_or_adding_back_the_atlas_keeps_the_frames_done(
    shot: Path, tmp_path: Path
) -> None:
    atlas = ("--atlas", tmp_path / "q_%04d.png")
    assert _summary(_batch(shot, tmp_path, *atlas, "--frames", "1-3")) == (3, 0, 0)
    panels = {path.name: path.read_bytes() for path in tmp_path.glob("panel_*.png")}
    assert _summary(_batch(shot, tmp_path, "--frames", "1-3")) == (0, 3, 0)  # panels alone
    assert _summary(_batch(shot, tmp_path, *atlas, "--frames", "1-3")) == (0, 3, 0)
    assert {path.name: path.read_bytes() for path in tmp_path.glob("panel_*.png")} == panels
    # A quilt of another name is another output: those frames are made again.
    other = ("--atlas", tmp_path / "quilt_%04d.png")
    assert _summary(_batch(shot, tmp_path, *other, "--frames", "1-3")) == (3, 0, 0)
    # Quilts in a folder of their own: a job of the quilts alone counts its paths from
    # there, as the job of both did for them.
    panels, quilts = tmp_path / "panels", tmp_path / "quilts"
    panels.mkdir(), quilts.mkdir()
    both = ("--atlas", quilts / "q_%04d.png", "--frames", "1-2")
    assert _summary(_batch(shot, panels, *both)) == (2, 0, 0)
    quilts_alone = lentimux(
        "batch",
        "--color",
        shot / "color_%04d.png",
        "--depth",
        shot / "depth_####.png",
        "--atlas",
        quilts / "q_%04d.png",
        "--profile",
        shot / "small.toml",
        "--frames",
        "1-2",
    )
    assert _summary(quilts_alone) == (0, 2, 0), quilts_alone.stderr


def test_panel_and_atlas_cannot_share_files(shot: Path, tmp_path: Path) -> None:
    done = _batch(shot, tmp_path, "--atlas", tmp_path / "panel_####.png")
    assert done.returncode == 2
    assert f"names {tmp_path.resolve()}/panel_0001.png, as -o" in done.stderr
    assert not list(tmp_path.glob("panel_*"))
    # Patterns that name other files at frame 1 and the same ones from frame 1000.
    late = tmp_path / "late"
    late.mkdir()
    for role in ("color", "depth"):
        for number in (1, 2):
            shutil.copyfile(shot / f"{role}_{number:04d}.png", late / f"{role}_{999 + number}.png")
    (tmp_path / "out").mkdir()
    atlas = tmp_path / "out/panel_%d.png"  # beside _batch's panel_%04d.png
    late_done = _batch(late, tmp_path / "out", "--atlas", atlas, "--profile", shot / "small.toml")
    assert late_done.returncode == 2
    assert f"--atlas {atlas}: names {tmp_path.resolve()}/out/panel_1000.png" in late_done.stderr
    assert not list((tmp_path / "out").glob("panel_*"))


def test_a_damaged_manifest_is_kept_aside_and_its_frames_rendered_again(
    shot: Path, tmp_path: Path
) -> None:
    manifest = tmp_path / "lentimux-manifest.json"
    bodies = {
        '{"frames": {"1": "done"}}': "1 of its 1 frame records unreadable",
        '{"frames": {"x": {"status": "done"}}}': "1 of its 1 frame records unreadable",
        "[1]": "not a lentimux manifest",
        '{"frames": [1]}': "its frames are not a table",
        '{"frames": {"1": {"status": "do': "not JSON from line 1, cut short or overwritten",
    }
    for body, why in bodies.items():
        for panel in tmp_path.glob("panel_*.png"):
            panel.unlink()
        manifest.write_text(body)
        done = _batch(shot, tmp_path, "--frames", "1-2")
        assert done.returncode == 0, done.stderr
        assert _summary(done) == (2, 0, 0), f"{body}: both frames rendered again, none skipped"
        assert f"lentimux-manifest.json: damaged ({why}); kept as " in done.stderr, done.stderr
        assert (tmp_path / "lentimux-manifest.json.damaged").read_text() == body
    # A killed run's journal beside the damaged manifest: folded in, and still told.
    for panel in tmp_path.glob("panel_*.png"):
        panel.unlink()
    manifest.write_text("[1]")
    record = {"status": "failed", "params": "x", "error": "e"}
    journal = tmp_path / "lentimux-manifest.journal"
    journal.write_text(json.dumps({"frame": "9", "record": record}) + "\n")
    done = _batch(shot, tmp_path, "--frames", "1-2")
    assert done.returncode == 0 and "damaged (not a lentimux manifest)" in done.stderr, done.stderr
    assert not journal.exists()
    # With outputs there that nothing now vouches for: refused, saying why, unless told.
    manifest.write_text("[1]")
    before = {panel: panel.read_bytes() for panel in tmp_path.glob("panel_*.png")}
    refused = _batch(shot, tmp_path, "--frames", "1-2")
    assert refused.returncode == 2
    assert (
        "would replace 2 files" in refused.stderr
        and "is damaged (not a lentimux manifest)" in refused.stderr
    )
    assert {panel: panel.read_bytes() for panel in before} == before
    assert manifest.read_text() == "[1]", "the damaged manifest stays until a run replaces it"
    assert _summary(_batch(shot, tmp_path, "--frames", "1-2", "--force")) == (2, 0, 0)
    manifest.unlink()
    manifest.mkdir()
    refused = _batch(shot, tmp_path / "", "--frames", "1")
    assert refused.returncode == 2 and "lentimux-manifest.json: is not a file" in refused.stderr


def test_a_killed_runs_claims_vouch_for_its_own_files_only(tmp_path: Path) -> None:
    """Claimed, then killed before the record: the next run knows the claimed files, as
    they are then, for its own; not a file of that frame another job names, and not one
    changed after."""
    manifest = _manifest(tmp_path)
    panel = tmp_path / "p_0002.png"
    manifest.claim(["p_0002.png"])  # type: ignore[attr-defined]
    panel.write_bytes(b"rendered")  # renamed into place, then the kill
    manifest.close()  # type: ignore[attr-defined]
    other = tmp_path / "q_0002.png"
    other.write_bytes(b"someone's")
    after = _manifest(tmp_path)
    assert after.wrote(panel, 2, "panel")  # type: ignore[attr-defined]
    assert not after.wrote(other, 2, "panel"), "another name of the same frame"  # type: ignore[attr-defined]
    after.save()  # type: ignore[attr-defined]
    saved = json.loads((tmp_path / "lentimux-manifest.json").read_text())
    assert "p_0002.png" in saved["files"] and saved["claims"] == []
    os.utime(panel, ns=(1, 1))  # changed since (graded, say)
    assert not _manifest(tmp_path).wrote(panel, 2, "panel")  # type: ignore[attr-defined]


def test_frame_zero_and_videos_in_one_folder_are_their_own(shot: Path, tmp_path: Path) -> None:
    """A sequence numbered from 0 is rerun with other settings; two videos in one folder
    take turns; neither is taken for someone else's files."""
    zero = tmp_path / "zero"
    zero.mkdir()
    for number in (0, 1):
        for kind in ("color", "depth"):
            shutil.copy(shot / f"{kind}_{number + 1:04d}.png", zero / f"{kind}_{number:04d}.png")
    shutil.copy(shot / "small.toml", zero / "small.toml")
    assert _summary(_batch(zero, tmp_path, "--frames", "0-1")) == (2, 0, 0)
    again = _batch(zero, tmp_path, "--frames", "0-1", "--disparity", 3)
    assert again.returncode == 0 and _summary(again) == (2, 0, 0), again.stderr
    videos = tmp_path / "videos"
    videos.mkdir()
    for name in ("a.mkv", "b.mkv", "a.mkv"):
        made = _batch(shot, videos, "--frames", "1-2", panel=name)
        assert made.returncode == 0, (name, made.stderr)


def test_a_write_that_failed_claims_nothing_and_videos_of_one_name_keep_to_their_folders(
    shot: Path, tmp_path: Path
) -> None:
    # A folder in the way of frame 3: its write fails, changing nothing. A file of the
    # user's put there afterwards is the user's, not the claim's.
    (tmp_path / "panel_0003.png").mkdir()
    failed = _batch(shot, tmp_path, "--frames", "1-4", "--on-error", "skip")
    assert failed.returncode == 2 and _summary(failed) == (3, 0, 1), failed.stderr
    (tmp_path / "panel_0003.png").rmdir()
    (tmp_path / "panel_0003.png").write_bytes(b"mine")
    refused = _batch(shot, tmp_path, "--frames", "1-4")
    assert refused.returncode == 2 and "would replace a file" in refused.stderr
    assert (tmp_path / "panel_0003.png").read_bytes() == b"mine"
    # Panels and quilts as videos of one name in two folders: each folder's own.
    panels, quilts = tmp_path / "o", tmp_path / "b"
    panels.mkdir()
    quilts.mkdir()
    two = ("--frames", "1-2", "--atlas", quilts / "shot.mkv")
    videos = _batch(shot, panels, *two, panel="shot.mkv")
    assert videos.returncode == 0, videos.stderr
    # A video's frames are no files to weave: its layout, without a command.
    assert f", each frame of {quilts / 'shot.mkv'}" in videos.stderr
    assert "--from-quilt" not in videos.stderr
    again = _batch(shot, panels, *two, "--disparity", 3, panel="shot.mkv")
    assert again.returncode == 0, again.stderr


def test_a_manifest_of_a_later_format_is_refused(shot: Path, tmp_path: Path) -> None:
    assert _summary(_batch(shot, tmp_path, "--frames", "1")) == (1, 0, 0)
    manifest = tmp_path / "lentimux-manifest.json"
    body = json.loads(manifest.read_text())
    assert body["format"] == 1
    body.update({"format": 2, "lentimux": "9.0"})
    manifest.write_text(json.dumps(body))
    refused = _batch(shot, tmp_path, "--frames", "1")
    assert refused.returncode == 2
    assert "written by lentimux 9.0 in manifest format 2; this lentimux" in refused.stderr
    assert json.loads(manifest.read_text()) == body


def test_files_no_batch_wrote_are_not_replaced_unless_told(shot: Path, tmp_path: Path) -> None:
    """Another program's files at the outputs' names, or ours changed since (a graded
    copy), refuse the job before anything is rendered or recorded; --force replaces them."""
    for number in (1, 2, 3, 4):
        (tmp_path / f"panel_{number:04d}.png").write_bytes(b"precious %d" % number)
    refused = _batch(shot, tmp_path, "--frames", "1-6")
    assert refused.returncode == 2
    assert "would replace 4 files that no batch into this folder wrote" in refused.stderr
    assert f"({tmp_path / 'panel_0001.png'}, " in refused.stderr and "and 1 more)" in refused.stderr
    assert [(tmp_path / f"panel_{n:04d}.png").read_bytes() for n in (1, 2, 3, 4)] == [
        b"precious %d" % n for n in (1, 2, 3, 4)
    ]
    assert not (tmp_path / "lentimux-manifest.json").exists(), "nothing recorded"
    assert not (tmp_path / "panel_0005.png").exists(), "nothing rendered"
    forced = _batch(shot, tmp_path, "--frames", "1-6", "--force")
    assert forced.returncode == 0 and _summary(forced) == (6, 0, 0), forced.stderr
    # Ours now: a rerun of other settings replaces them without being told.
    assert _summary(_batch(shot, tmp_path, "--frames", "1-6", "--disparity", 3)) == (6, 0, 0)
    # One graded since: the job refuses to render over it; the others' frames are done.
    graded = tmp_path / "panel_0002.png"
    io.write_image(graded, np.zeros((4, 4, 3), np.uint8))
    refused = _batch(shot, tmp_path, "--frames", "1-6", "--disparity", 3)
    assert refused.returncode == 2 and "would replace a file that no batch" in refused.stderr
    assert io.read_color(graded).shape == (4, 4, 3)
    # A video at the output's name, not one a batch wrote: the same.
    video = tmp_path / "v"
    video.mkdir()
    (video / "panel.mkv").write_bytes(b"someone's video")
    into_video = _batch(shot, video, "--frames", "1-2", panel="panel.mkv")
    assert into_video.returncode == 2 and "would replace a file" in into_video.stderr
    assert (video / "panel.mkv").read_bytes() == b"someone's video"
    (video / "panel.mkv").unlink()
    assert _batch(shot, video, "--frames", "1-2", panel="panel.mkv").returncode == 0
    again = _batch(shot, video, "--frames", "1-2", "--disparity", 3, panel="panel.mkv")
    assert again.returncode == 0, "a video the batch wrote is its own to replace"


def test_a_second_run_into_the_same_folder_is_refused(shot: Path, tmp_path: Path) -> None:
    import fcntl

    with open(tmp_path / ".lentimux-batch.lock", "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running batch holds it
        done = _batch(shot, tmp_path)
    assert done.returncode == 2 and "another lentimux batch is writing there" in done.stderr
    assert not list(tmp_path.glob("panel_*"))


def test_quilts_in_a_folder_of_their_own_are_held_and_tracked_there(
    shot: Path, tmp_path: Path
) -> None:
    import fcntl

    panels, quilts = tmp_path / "panels", tmp_path / "quilts"
    panels.mkdir()
    quilts.mkdir()
    both = ("--atlas", quilts / "q_%04d.png", "--frames", "1-3")
    with open(quilts / ".lentimux-batch.lock", "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # a job writing quilts there
        refused = _batch(shot, panels, *both)
    assert refused.returncode == 2 and f"{quilts}: another lentimux batch" in refused.stderr
    assert not list(panels.glob("panel_*"))
    # A quilt-only job, then one that also writes panels elsewhere and quilts over its
    # quilts: run again, the first renders its quilts again rather than keep the others'.
    quilts_only = ["batch", "--color", shot / "color_%04d.png", "--depth", shot / "depth_####.png"]
    quilts_only += ["--profile", shot / "small.toml", *both]
    assert _summary(lentimux(*quilts_only)) == (3, 0, 0)
    mine = (quilts / "q_0001.png").read_bytes()
    assert _summary(_batch(shot, panels, *both, "--disparity", 11)) == (3, 0, 0)
    assert (quilts / "q_0001.png").read_bytes() != mine
    assert _summary(lentimux(*quilts_only)) == (3, 0, 0)
    assert (quilts / "q_0001.png").read_bytes() == mine
    assert _summary(lentimux(*quilts_only)) == (0, 3, 0)


def test_what_decides_no_pixel_renders_nothing_again(shot: Path, tmp_path: Path) -> None:
    assert _summary(_batch(shot, tmp_path, "--frames", "1-2")) == (2, 0, 0)
    # The profile renamed and described anew, the same lens: the same job.
    renamed = tmp_path / "other.toml"
    renamed.write_text('name = "other"\ndescription = "a new text"\n' + SMALL_PROFILE)
    same = ["--frames", "1-2", "--views-per-pass", 2, "--mesh-draw", "passes"]
    done = _batch(shot, tmp_path, "--profile", renamed, *same)  # the last --profile counts
    assert _summary(done) == (0, 2, 0), done.stderr
    # ... read indeed: the same file with another lens is another job.
    renamed.write_text(renamed.read_text() + "[lens]\npitch = 6.0\n")
    assert _summary(_batch(shot, tmp_path, "--profile", renamed, *same)) == (2, 0, 0)


def test_only_this_jobs_leftovers_are_removed(shot: Path, tmp_path: Path) -> None:
    mine = tmp_path / ".panel_0003.0123456789ab.png"  # what a killed run of this job leaves
    theirs = tmp_path / ".panel_mine.0123456789ab.png"  # not a name this job writes
    other = tmp_path / ".quilt_0003.0123456789ab.png"
    for path in (mine, theirs, other):
        path.write_bytes(b"x")
    assert _batch(shot, tmp_path, "--frames", "1").returncode == 0
    assert not mine.exists() and theirs.exists() and other.exists()


@pytest.mark.parametrize(
    ("setting", "expect"),
    [
        ("readers = 0", "readers: Input should be greater than or equal to 1"),
        ('readers = "two"', "readers: Input should be a valid integer"),
        ("views = true", "views: Input should be a valid integer"),
        ('prefilter = "yes"', "prefilter: Input should be a valid boolean"),
        ("output = true", "output: Input should be a valid string"),
        ("device = -1", "device: Input should be greater than or equal to 0"),
        ("depth_unknown = 1e39", "depth_unknown: Input should be less than or equal to 3.4e+38"),
        ("frames = true", 'frames: true is no frames: give a range string such as "1-48"'),
        ('frames = "1-99999999999"', "spans more than"),
        ('frames = "5-2"', "frames: '5-2' ends before it begins (frames go forwards: 2-5)"),
        ('profile = "nope"', "profile: unknown profile 'nope'"),
        ("quilt = [0, 3]", "quilt (columns): Input should be greater than or equal to 1"),
    ],
)
def test_job_file_values_are_checked_strictly(
    shot: Path, tmp_path: Path, setting: str, expect: str
) -> None:
    lines = {
        "color": f'"{shot}/color_%04d.png"',
        "depth": f'"{shot}/depth_%04d.png"',
        "output": f'"{tmp_path}/panel_%04d.png"',
    }
    key, value = (part.strip() for part in setting.split("=", 1))
    lines[key] = value
    job = tmp_path / "job.toml"
    job.write_text("".join(f"{k} = {v}\n" for k, v in lines.items()))
    done = lentimux("batch", job)
    assert done.returncode == 2, done.stderr
    assert expect in done.stderr
    assert f"{job}: " in done.stderr, "the error names the job file"
    assert not list(tmp_path.glob("panel_*"))


def test_job_file_paths_are_relative_to_the_file(shot: Path, tmp_path: Path) -> None:
    (tmp_path / "renders").mkdir()
    job = tmp_path / "job.toml"
    job.write_text(
        f'color = "{shot}/color_%04d.png"\ndepth = "{shot}/depth_%04d.png"\n'
        'output = "renders/panel_%04d.png"\nprofile = "small.toml"\nframes = "1"\n'
    )
    (tmp_path / "small.toml").write_text(SMALL_PROFILE)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    done = lentimux("batch", job, cwd=elsewhere)
    assert done.returncode == 0, done.stderr
    assert io.read_color(tmp_path / "renders" / "panel_0001.png").shape == (180, 320, 3)


def test_a_job_file_that_is_not_utf8_is_named(tmp_path: Path) -> None:
    job = tmp_path / "job.toml"
    job.write_bytes(b'color = "caf\xe9"\n')
    done = lentimux("batch", job)
    assert done.returncode == 2 and f"{job}: not UTF-8 text" in done.stderr


def test_a_file_without_a_video_stream_is_named(tmp_path: Path) -> None:
    import av

    sound = tmp_path / "sound.mkv"
    with av.open(str(sound), "w", format="matroska") as container:
        stream = container.add_stream("pcm_s16le", rate=8000)
        stream.codec_context.layout = "mono"
        silence = av.AudioFrame.from_ndarray(
            np.zeros((1, 800), np.int16), format="s16", layout="mono"
        )
        silence.sample_rate = 8000
        for packet in [*stream.encode(silence), *stream.encode()]:
            container.mux(packet)
    (tmp_path / "out").mkdir()
    done = lentimux("batch", "--packed", sound, "-o", tmp_path / "out/p_%04d.png")
    assert done.returncode == 2
    assert f"{sound}: cannot read video (it holds no video stream)" in done.stderr


def test_a_frame_that_does_not_decode_fails_alone(tmp_path: Path) -> None:
    import av

    # PNG pictures in a MOV: each frame one packet, so damaging the third
    # one's bytes makes the decoder refuse that frame alone.
    video = tmp_path / "damaged.mov"
    with av.open(str(video), "w", format="mov") as container:
        stream = container.add_stream("png", rate=24)
        _set_format(stream, 64, 18, "rgb24")
        for number in range(1, 6):
            packed = np.zeros((18, 64, 3), np.uint8)
            packed[:, :32] = 40 * number
            packed[:, 32:] = 128
            picture = av.VideoFrame.from_ndarray(packed, format="rgb24")
            for packet in stream.encode(picture):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    data = bytearray(video.read_bytes())
    third = [m.start() for m in re.finditer(re.escape(b"\x89PNG"), bytes(data))][2]
    data[third + 20 : third + 60] = bytes(b ^ 0x5A for b in data[third + 20 : third + 60])
    video.write_bytes(bytes(data))
    (tmp_path / "out").mkdir()
    common = ("batch", "--packed", video, "--profile", "default", "--views", "2", "--quiet")
    skipped = lentimux(*common, "-o", tmp_path / "out/p_%04d.png", "--on-error", "skip")
    assert skipped.returncode == 2, skipped.stderr
    assert "internal error" not in skipped.stderr
    assert f"{video}: frame 3 does not decode" in skipped.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir() if p.suffix == ".png") == [
        f"p_{n:04d}.png" for n in (1, 2, 4, 5)
    ]
    (tmp_path / "stop").mkdir()
    stopped = lentimux(*common, "-o", tmp_path / "stop/p_%04d.png", "--on-error", "stop")
    assert stopped.returncode == 2 and f"{video}: frame 3 does not decode" in stopped.stderr
    assert not (tmp_path / "stop/p_0004.png").exists()
    # Into a video the failed frame keeps its place, showing the frame before it:
    # the video keeps its length, and every frame its time.
    from server.video import read_video_frames

    unwritten = lentimux(*common, "-o", tmp_path / "stopped.mkv", "--on-error", "stop")
    assert unwritten.returncode == 2 and "stopped; no video was written" in unwritten.stderr
    assert not (tmp_path / "stopped.mkv").exists()
    held = lentimux(*common, "-o", tmp_path / "held.mkv", "--on-error", "skip")
    assert held.returncode == 2, held.stderr
    frames = read_video_frames(tmp_path / "held.mkv")
    panels = [io.read_color(tmp_path / f"out/p_{n:04d}.png") for n in (1, 2, 4, 5)]
    expected = [panels[0], panels[1], panels[1], panels[2], panels[3]]
    for got, want in zip(frames, expected, strict=True):
        np.testing.assert_array_equal(got, want)


def test_video_frames_listed_out_of_order_are_read_in_order(tmp_path: Path) -> None:
    from server.video import LosslessVideoWriter

    video = tmp_path / "in.mkv"
    writer = LosslessVideoWriter(video)
    for number in range(1, 5):
        packed = np.zeros((18, 64, 3), np.uint8)
        packed[:, :32] = 50 * number  # each frame its own colour
        packed[:, 32:] = 128
        writer.write(packed)
    writer.finish()
    for name, frames in (("listed", "4,1-2"), ("sorted", "1-2,4")):
        (tmp_path / name).mkdir()
        done = lentimux(
            "batch", "--packed", video, "-o", tmp_path / name / "p_%04d.png", "--frames", frames
        )
        assert done.returncode == 0, done.stderr
    for number in (1, 2, 4):
        listed = io.read_color(tmp_path / "listed" / f"p_{number:04d}.png")
        np.testing.assert_array_equal(
            listed, io.read_color(tmp_path / "sorted" / f"p_{number:04d}.png")
        )
        assert listed[0, 0, 0] == 50 * number


def test_frames_predicted_from_an_undecodable_one_are_refused_too(tmp_path: Path) -> None:
    import av

    from server.video import PackedVideoReader

    # FFV1 as FFmpeg writes it by default: key frames 1 and 13, the others predicted.
    video = tmp_path / "in.mkv"
    texture = np.random.default_rng(0).integers(0, 20, (18, 32, 1), dtype=np.uint8)
    with av.open(str(video), "w", format="matroska") as container:
        stream = container.add_stream("ffv1", rate=24)
        _set_format(stream, 64, 18, "bgr0")
        for number in range(1, 15):
            packed = np.full((18, 64, 3), 128, np.uint8)
            packed[:, :32] = 15 * number + texture
            container.mux(stream.encode(av.VideoFrame.from_ndarray(packed, format="rgb24")))
        container.mux(stream.encode())
    with av.open(str(video)) as container:
        packets = [(p.pos, p.size, p.is_keyframe) for p in container.demux(video=0) if p.size]
    assert [number + 1 for number, p in enumerate(packets) if p[2]] == [1, 13]
    data = bytearray(video.read_bytes())
    position, size, _ = packets[2]  # frame 3, damaged past decoding
    data[position + size // 4 : position + size] = bytes(
        b ^ 0xA5 for b in data[position + size // 4 : position + size]
    )
    video.write_bytes(bytes(data))
    reader = PackedVideoReader(video)
    outcome = []
    for number in range(1, 15):
        try:
            image = reader.read(number)
            outcome.append("ok" if image[0, 0, 0] == 15 * number + texture[0, 0, 0] else "wrong")
        except InputError as exc:
            outcome.append(
                "predicted" if "predicted from a damaged one" in str(exc) else "does not decode"
            )
    reader.close()
    assert outcome == ["ok", "ok", "does not decode", *["predicted"] * 9, "ok", "ok"]


def _numbered_h264(video: Path, key_every: int) -> Path:
    """24 frames of H.264 as libx264 writes it (up to 3 B-frames, a key frame every
    ``key_every``), 64x32 2D+Z, each frame's number in its colour half as grey 10 n."""
    import av

    options = {"g": str(key_every), "bf": "3", "keyint_min": "1", "sc_threshold": "0", "qp": "10"}
    with av.open(str(video), "w") as container:
        stream = container.add_stream("libx264", rate=24, options=options)
        _set_format(stream, 64, 32, "yuv420p")
        for number in range(1, 25):
            packed = np.full((32, 64, 3), 128, np.uint8)
            packed[:, :32] = 10 * number
            container.mux(stream.encode(av.VideoFrame.from_ndarray(packed, format="rgb24")))
        container.mux(stream.encode())
    return video


def test_a_lost_packet_of_a_video_with_b_frames_fails_its_own_frames(tmp_path: Path) -> None:
    """H.264 as libx264 writes it (B-frames: pictures come back from the decoder some
    packets after their own): a packet that does not decode fails its own frame and
    the frames predicted from it, and every other frame keeps its number."""
    import av

    from server.video import PackedVideoReader

    video = _numbered_h264(tmp_path / "in.mp4", key_every=6)
    with av.open(str(video)) as container:
        packets = [p for p in container.demux(video=0) if p.size]
        times = sorted(p.pts for p in packets)
        # Each packet's frame and whether it is a key frame, in the file's (decoding) order.
        order = [(times.index(p.pts) + 1, p.is_keyframe) for p in packets]
        positions = [p.pos for p in packets]
    # The packet to lose: one whose next packet is a frame shown before it (a B-frame
    # decoded after the frame it is predicted from).
    at = next(k for k in range(len(order) - 1) if order[k + 1][0] < order[k][0])
    lost = order[at][0]
    predicted = []  # decoded after it, up to the next key frame: predicted from it
    for frame, key in order[at + 1 :]:
        if key:
            break
        predicted.append(frame)
    assert predicted and min(predicted) < lost  # a frame shown before it among them
    data = bytearray(video.read_bytes())
    data[positions[at] : positions[at] + 4] = (0x7FFFFFFF).to_bytes(4, "big")  # NAL past the end
    video.write_bytes(bytes(data))
    reader = PackedVideoReader(video)
    outcome = {}
    for number in range(1, 25):
        try:
            grey = float(reader.read(number)[4:28, 4:28].mean())
            outcome[number] = "ok" if abs(grey - 10 * number) < 3 else f"frame {grey / 10:.1f}"
        except InputError as exc:
            told = str(exc)
            outcome[number] = "predicted" if "predicted from a damaged one" in told else told
    reader.close()
    assert outcome.pop(lost).startswith(f"{video}: frame {lost} does not decode ("), outcome
    expected = {n: "predicted" if n in predicted else "ok" for n in range(1, 25) if n != lost}
    assert outcome == expected


def _long_h264(video: Path, frames: int, key_every: int, open_gop: bool = False) -> Path:
    """``frames`` frames of H.264 with B-frames (as _numbered_h264), 64x32 2D+Z, each
    frame's number n in its colour half: grey 10 (n % 25) on the left, 10 (n // 25)
    on the right (read back by _frame_number). ``open_gop``: key frames whose leading
    B-frames, shown before them and decoded after them, refer across them."""
    import av

    options = {"g": str(key_every), "bf": "3", "keyint_min": "1", "sc_threshold": "0", "qp": "10"}
    if open_gop:
        options["x264-params"] = "open-gop=1"
    with av.open(str(video), "w") as container:
        stream = container.add_stream("libx264", rate=24, options=options)
        _set_format(stream, 64, 32, "yuv420p")
        for number in range(1, frames + 1):
            packed = np.full((32, 64, 3), 128, np.uint8)
            packed[:, :16] = 10 * (number % 25)
            packed[:, 16:32] = 10 * (number // 25)
            container.mux(stream.encode(av.VideoFrame.from_ndarray(packed, format="rgb24")))
        container.mux(stream.encode())
    return video


def _frame_number(packed: np.ndarray) -> int:
    units, tens = (round(float(packed[4:28, a : a + 12].mean()) / 10) for a in (2, 18))
    return units + 25 * tens


def _read_frames(video: Path, asked: list[int]) -> tuple[list[np.ndarray], int]:
    """The pictures of the frames asked, read in order by one reader, and the packets
    it decoded for them."""
    from server.video import PackedVideoReader

    reader = PackedVideoReader(video)
    try:
        return [reader.read(number) for number in asked], reader.packets_decoded
    finally:
        reader.close()


def _outcomes(video: Path, asked: list[int]) -> tuple[dict[int, str], int]:
    """How each frame asked of a _long_h264 video reads, in order by one reader: "ok",
    "frame N" (another frame's picture), "predicted" (from a damaged one) or the
    error; and the packets the reader decoded."""
    from server.video import PackedVideoReader

    reader = PackedVideoReader(video)
    told = {}
    for number in asked:
        try:
            got = _frame_number(reader.read(number))
            told[number] = "ok" if got == number else f"frame {got}"
        except InputError as exc:
            told[number] = "predicted" if "predicted from a damaged one" in str(exc) else str(exc)
    reader.close()
    return told, reader.packets_decoded


@pytest.mark.parametrize("name", ["in.mp4", "in.mkv", "in.ts"])
def test_a_frame_far_into_a_video_is_reached_by_seeking_to_its_key_frame(
    tmp_path: Path, name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A resumed run, or --frames 90-120, decodes from the key frame before its first
    frame, not from the start, and gets the pictures that a reading from the start
    gets; MPEG-TS, which lands past the key frame it seeks, included. A container
    whose seeks all land wrong is read from its start."""
    import server.video

    video = _long_h264(tmp_path / name, 120, key_every=12)
    asked = [3, 50, 51, 90, 118, 120]

    sought, sought_packets = _read_frames(video, asked)
    with monkeypatch.context() as never:
        never.setattr(server.video, "SEEK_PAST_FRAMES", 10**9)
        whole, whole_packets = _read_frames(video, asked)
    with monkeypatch.context() as missing:
        missing.setattr(server.video, "SEEK_TRIES", 0)  # as if every seek landed past
        again, again_packets = _read_frames(video, asked)
    assert [_frame_number(picture) for picture in whole] == asked
    for reading in (sought, again):
        for got, want in zip(reading, whole, strict=True):
            np.testing.assert_array_equal(got, want)
    assert whole_packets == 120
    assert sought_packets < 60  # three key frames' stretches, and 3's
    assert again_packets > 120  # the start again, after frame 3's


def test_seeking_stops_after_three_misses(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A file whose seeks all land wrong is read again from its start after each of
    three misses, then decoded on without seeking: the frames are right either way."""
    import server.video

    video = _long_h264(tmp_path / "in.mp4", 240, key_every=12)
    asked = [3, 60, 110, 160, 210]
    whole, _ = _outcomes(video, asked)
    monkeypatch.setattr(server.video, "SEEK_TRIES", 0)  # every seek a miss
    missed, packets = _outcomes(video, asked)
    assert missed == whole == dict.fromkeys(asked, "ok")
    # Rereads to 60, 110 and 160 (about 63 + 113 + 163 packets), then on to 210 (about
    # 50 more); a fourth reread would have taken over 200.
    assert 300 < packets < 480, packets


def test_damage_past_a_seek_fails_its_frames_and_damage_passed_over_none(tmp_path: Path) -> None:
    """After a seek, a lost packet fails its frame and those predicted from it, as
    from the start; a lost packet the seek passed over fails nothing."""
    import av

    video = _long_h264(tmp_path / "in.mp4", 120, key_every=12)
    with av.open(str(video)) as container:
        packets = [p for p in container.demux(video=0) if p.size]
        times = sorted(p.pts for p in packets)
        order = [(times.index(p.pts) + 1, p.is_keyframe) for p in packets]
        positions = [p.pos for p in packets]
    keys = sorted(frame for frame, key in order if key)
    target = max(key for key in keys if key < 100)  # the key frame frame 100 is decoded from
    # Lost: a packet of the frame before the stretch read (passed over), and one after
    # the target key frame whose next packet is shown before it (as in the B-frame test).
    passed_over = next(k for k, (frame, _) in enumerate(order) if frame == 30)
    at = next(
        k
        for k in range(len(order) - 1)
        if order[k][0] > target and not order[k][1] and order[k + 1][0] < order[k][0]
    )
    lost = order[at][0]
    predicted = []
    for frame, key in order[at + 1 :]:
        if key:
            break
        predicted.append(frame)
    assert predicted and min(predicted) < lost
    data = bytearray(video.read_bytes())
    for k in (passed_over, at):
        data[positions[k] : positions[k] + 4] = (0x7FFFFFFF).to_bytes(4, "big")
    video.write_bytes(bytes(data))
    outcome, packets = _outcomes(video, [3, *range(target, 121)])
    assert packets < 60  # it did seek
    assert outcome.pop(lost).startswith(f"{video}: frame {lost} does not decode ("), outcome
    expected = {n: "predicted" if n in predicted else "ok" for n in outcome}
    assert outcome == expected


def test_a_damaged_leading_picture_of_an_open_gop_fails_alike_seeking_or_not(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A leading B-frame of an open GOP (shown before its key frame, decoded after it)
    that does not decode fails, and so do the frames decoded after it up to the next
    key frame (H.264 lets them refer to it); read from the start or after a seek, even
    one that passes over the lost frame, the same frames fail."""
    import av

    import server.video

    video = _long_h264(tmp_path / "in.mp4", 120, key_every=12, open_gop=True)
    with av.open(str(video)) as container:
        packets = [p for p in container.demux(video=0) if p.size]
        times = sorted(p.pts for p in packets)
        order = [(times.index(p.pts) + 1, p.is_keyframe) for p in packets]
        positions = [p.pos for p in packets]
    # A key frame past frame 60 and the first leading picture decoded after it.
    at_key = next(k for k, (frame, key) in enumerate(order) if key and frame > 60)
    key = order[at_key][0]
    at = at_key + 1
    lost = order[at][0]
    assert lost < key and not order[at][1], order[at_key : at_key + 4]
    # Predicted from it: the frames decoded after it up to the next key frame, and
    # that key frame's own leading pictures (shown before it, they refer back).
    after = next(k for k in range(at + 1, len(order)) if order[k][1])
    leading = [frame for frame, _ in order[after + 1 : after + 4] if frame < order[after][0]]
    predicted = [frame for frame, _ in order[at + 1 : after]] + leading
    assert leading, order[after : after + 4]
    data = bytearray(video.read_bytes())
    data[positions[at] : positions[at] + 4] = (0x7FFFFFFF).to_bytes(4, "big")
    video.write_bytes(bytes(data))

    def outcome(first: int) -> dict[int, str]:
        return _outcomes(video, [3, *range(first, 121)])[0]

    sought, sought_past = outcome(lost), outcome(key)  # the second passes the lost frame over
    monkeypatch.setattr(server.video, "SEEK_PAST_FRAMES", 10**9)
    assert outcome(lost) == sought and outcome(key) == sought_past
    assert sought.pop(lost).startswith(f"{video}: frame {lost} does not decode ("), sought
    assert sought == {n: "predicted" if n in predicted else "ok" for n in sought}
    assert sought_past == {n: sought[n] for n in sought_past}


def test_a_video_cut_mid_gop_seeks_past_its_first_key_frame(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """MPEG-TS cut mid-GOP, as a stream copy cuts it (pictures before its first key
    frame, which do not decode): the frames after that key frame are those a reading
    from the start gives, and a frame far beyond is reached by seeking."""
    import av

    import server.video

    whole = _long_h264(tmp_path / "whole.ts", 240, key_every=60)
    cut = tmp_path / "cut.ts"
    with av.open(str(whole)) as reading, av.open(str(cut), "w", format="mpegts") as writing:
        stream = reading.streams.video[0]
        copy = writing.add_stream_from_template(stream)
        for index, packet in enumerate(p for p in reading.demux(stream) if p.size):
            if index >= 30:  # from the middle of the first GOP
                packet.stream = copy
                writing.mux(packet)

    with av.open(str(cut)) as container:
        packets = [p for p in container.demux(video=0) if p.size]
        times = sorted(p.pts for p in packets)
        key = min(times.index(p.pts) + 1 for p in packets if p.is_keyframe)
    assert key > 25  # far enough ahead for a seek to be tried
    asked = [key + 1, key + 170]

    sought, sought_packets = _read_frames(cut, asked)
    monkeypatch.setattr(server.video, "SEEK_PAST_FRAMES", 10**9)
    whole, whole_packets = _read_frames(cut, asked)
    for got, want in zip(sought, whole, strict=True):
        np.testing.assert_array_equal(got, want)
    assert _frame_number(whole[1]) - _frame_number(whole[0]) == 169
    assert whole_packets > 200 and sought_packets < 110  # one GOP's stretch, then a seek


def test_a_run_from_far_into_a_video_renders_what_a_whole_run_does(
    shot: Path, tmp_path: Path
) -> None:
    video = _long_h264(tmp_path / "in.mp4", 72, key_every=12)
    for folder, frames in (("part", "60-72"), ("whole", "1-72")):
        (tmp_path / folder).mkdir()
        done = lentimux(
            "batch",
            "--packed",
            video,
            "-o",
            tmp_path / folder / "p_%04d.png",
            "--profile",
            shot / "small.toml",
            "--frames",
            frames,
            "--quiet",
        )
        assert done.returncode == 0, done.stderr
    for number in range(60, 73):
        name = f"p_{number:04d}.png"
        np.testing.assert_array_equal(
            io.read_color(tmp_path / "part" / name), io.read_color(tmp_path / "whole" / name)
        )
    assert not np.array_equal(
        io.read_color(tmp_path / "part/p_0060.png"), io.read_color(tmp_path / "part/p_0061.png")
    )


def test_videos_without_times_or_cut_by_stream_copy_keep_their_frames_in_order(
    tmp_path: Path,
) -> None:
    """H.264 with B-frames remuxed into AVI (which keeps no presentation times), and
    cut as `ffmpeg -ss T -c copy` cuts it (from the key frame before the cut, an edit
    list hiding the pictures before it): frame n is the n-th picture a player shows."""
    import av

    from server.video import PackedVideoReader

    source = _numbered_h264(tmp_path / "source.mp4", key_every=8)

    def remuxed(name: str, first: int, cut: int) -> Path:
        """The source's packets from frame ``first`` on, its times moved so that frame
        ``cut`` is shown at 0."""
        with av.open(str(source)) as reading, av.open(str(tmp_path / name), "w") as writing:
            stream = reading.streams.video[0]
            copy = writing.add_stream_from_template(stream)
            step = int(1 / (24 * stream.time_base))
            started = False
            for packet in reading.demux(stream):
                if not packet.size:
                    continue
                started = started or (packet.is_keyframe and packet.pts == (first - 1) * step)
                if started:
                    packet.pts -= (cut - 1) * step
                    packet.dts -= (cut - 1) * step
                    packet.stream = copy
                    writing.mux(packet)
        return tmp_path / name

    def greys(video: Path) -> list[int]:
        reader = PackedVideoReader(video)
        try:
            return [
                round(float(reader.read(n)[4:28, 4:28].mean()) / 10)
                for n in range(1, reader.count() + 1)
            ]
        finally:
            reader.close()

    assert greys(_numbered_h264(tmp_path / "whole.avi", key_every=8)) == list(range(1, 25))
    cut = remuxed("cut.mp4", 9, 11)
    assert greys(cut) == list(range(11, 25))  # key frame 9, cut at 11
    reader = PackedVideoReader(cut)  # the hidden pictures make it no copy cut short
    assert reader.declared_frames() == reader.count() == 14
    reader.close()
    # A second reader of the file (a batch counts, then reads) does not index it again.
    from server.video import _packet_times

    hits = _packet_times.cache_info().hits
    PackedVideoReader(cut).close()
    assert _packet_times.cache_info().hits == hits + 1


def test_frames_missing_from_a_range_keep_their_places_in_a_video(
    shot: Path, tmp_path: Path
) -> None:
    from server.video import read_video_frames

    holey = tmp_path / "holey"
    holey.mkdir()
    shutil.copyfile(shot / "small.toml", holey / "small.toml")
    for number in (2, 4):  # 1 and 3 missing: one before any frame, one between
        for role in ("color", "depth"):
            name = f"{role}_{number:04d}.png"
            shutil.copyfile(shot / name, holey / name)
    (tmp_path / "images").mkdir()
    for out in (tmp_path / "v.mkv", tmp_path / "images/p_%04d.png"):
        done = _batch(holey, tmp_path, "-o", out, "--frames", "1-4", "--on-error", "skip")
        assert done.returncode == 2 and "failed frames: 1, 3" in done.stderr, done.stderr
    two, four = (io.read_color(tmp_path / f"images/p_{n:04d}.png") for n in (2, 4))
    frames = read_video_frames(tmp_path / "v.mkv")
    assert len(frames) == 4
    for got, want in zip(frames, [two, two, two, four], strict=True):
        np.testing.assert_array_equal(got, want)


def test_a_video_that_cannot_be_opened_for_writing_is_named(tmp_path: Path) -> None:
    from server.video import LosslessVideoWriter

    (tmp_path / "file").write_text("not a folder")
    writer = LosslessVideoWriter(tmp_path / "file" / "out.mkv")
    with pytest.raises(InputError, match=re.escape(f"{tmp_path}/file/out.mkv: cannot write video")):
        writer.write(np.zeros((18, 64, 3), np.uint8))  # the file is opened by the first frame
    writer.abandon()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_a_video_with_no_frame_rendered_is_not_written(shot: Path, tmp_path: Path) -> None:
    from server.video import LosslessVideoWriter

    video = tmp_path / "in.mkv"
    writer = LosslessVideoWriter(video)
    writer.write(np.zeros((18, 64, 3), np.uint8))
    writer.finish()
    keep = tmp_path / "keep.mkv"
    keep.write_bytes(b"precious")
    done = lentimux(
        "batch", "--packed", video, "-o", keep, "--frames", "100-101", "--on-error", "skip"
    )
    assert done.returncode == 2, done.stderr
    assert "internal error" not in done.stderr and "has no frame 100" in done.stderr
    assert keep.read_bytes() == b"precious"


def test_an_input_folder_that_does_not_exist_is_named(shot: Path, tmp_path: Path) -> None:
    done = lentimux(
        "batch",
        "--color",
        tmp_path / "nope" / "color_%04d.png",
        "--depth",
        shot / "depth_%04d.png",
        "-o",
        tmp_path / "panel_%04d.png",
    )
    assert done.returncode == 2
    assert f"--color {tmp_path}/nope/color_%04d.png: directory {tmp_path}/nope does not exist" in (
        done.stderr
    )


def test_an_interrupted_video_job_claims_no_frame(tmp_path: Path) -> None:
    """Ctrl-C part-way into a video: no video, no frame recorded as done, and a message
    that says the rerun starts again (a container cannot be resumed)."""
    from server.video import LosslessVideoWriter

    video = tmp_path / "in.mkv"
    writer = LosslessVideoWriter(video)
    gradient = np.linspace(0, 255, 640).astype(np.uint8)
    for number in range(40):
        frame = np.zeros((360, 1280, 3), np.uint8)
        frame[:, :640] = np.roll(gradient, 8 * number)[None, :, None]
        frame[:, 640:] = gradient[None, :, None]
        writer.write(frame)
    writer.finish()
    out = tmp_path / "out.mkv"
    manifest = tmp_path / "lentimux-manifest.json"
    journal = tmp_path / "lentimux-manifest.journal"
    args = ["batch", "--packed", video, "-o", out, "--quiet"]

    def encoding() -> bool:  # frames in the video being written
        return any(part.stat().st_size > 200_000 for part in tmp_path.glob(".out.*.mkv"))

    returncode, errors = _signal_once_recorded(args, journal, signal.SIGINT, progressed=encoding)
    assert returncode == 130, errors
    assert "no video was written" in errors and not out.exists()
    assert re.search(r"batch: \d+ rendered, not kept, 0 skipped", errors), errors
    assert json.loads(manifest.read_text())["frames"] == {}, "no frame recorded"
    # Over a video written whole, an interrupted run leaves it and its records as they were.
    first = lentimux(*args)
    assert first.returncode == 0, first.stderr
    video_bytes, records = out.read_bytes(), json.loads(manifest.read_text())["frames"]
    assert len(records) == 40 and {r["status"] for r in records.values()} == {"done"}
    returncode, errors = _signal_once_recorded(args, journal, signal.SIGINT, progressed=encoding)
    assert returncode == 130, errors
    assert out.read_bytes() == video_bytes
    assert json.loads(manifest.read_text())["frames"] == records


def test_a_range_far_past_the_inputs_is_refused_at_once(shot: Path, tmp_path: Path) -> None:
    # 1-5000000 for a shot of 6 frames: a typo, told before anything is done, not five
    # million frames reported, and recorded, as missing.
    done = _batch(shot, tmp_path, "--frames", "1-5000000", "--on-error", "skip")
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == (
        "lentimux: error: --frames 1-5000000: 4999994 of its 5000000 frames have no input "
        "(the inputs have frames 1-6); give the frames to render"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "nothing recorded or written"
    # A range a little past the shot's end is a shot's missing frames, as before.
    past = _batch(shot, tmp_path, "--frames", "1-10", "--on-error", "skip")
    assert past.returncode == 2 and _summary(past) == (6, 0, 4)


def test_an_output_name_too_long_for_the_file_system_is_told_before_rendering(
    shot: Path, tmp_path: Path
) -> None:
    # Legal as a final name (254 bytes) but not its temporary one (14 more).
    stem = "b" * 241
    done = _batch(shot, tmp_path, panel=f"{stem}_%04d.png")
    assert done.returncode == 2, done.stderr
    assert "the file name is 250 bytes; this file system takes 255" in done.stderr
    assert "give a name of at most 241 bytes" in done.stderr
    assert not list(tmp_path.iterdir()), "nothing rendered, nothing written"
    render = lentimux(
        "render",
        "--color",
        shot / "color_0001.png",
        "--depth",
        shot / "depth_0001.png",
        "-o",
        tmp_path / ("c" * 250 + ".png"),
        "--profile",
        shot / "small.toml",
    )
    assert render.returncode == 2 and "the file name is 254 bytes" in render.stderr


def test_a_frame_whose_files_failed_to_write_keeps_the_record_of_what_is_there(
    shot: Path, tmp_path: Path
) -> None:
    # Another job's frame 2 cannot be written (a folder is in its way) and changes no
    # file: the panel frame 2 of the first job is still the one that job wrote, and
    # that job, run again, skips it (the other frames' records are the other job's).
    first = _batch(shot, tmp_path)
    assert first.returncode == 0, first.stderr
    (tmp_path / "other_0002.png").mkdir()
    other = _batch(shot, tmp_path, "--on-error", "skip", panel="other_%04d.png")
    assert other.returncode == 2 and _summary(other) == (5, 0, 1), other.stderr
    again = _batch(shot, tmp_path)
    assert again.returncode == 0, again.stderr
    assert _summary(again) == (5, 1, 0)


def test_metric_depth_without_planes_is_noted_for_a_shot(shot: Path, tmp_path: Path) -> None:
    # Each frame's own range as its planes: the depth of a shot would pump. Said once.
    for frame in (1, 2):
        z = np.full((36, 64), 4.0, np.float32)
        z[:, 20:40] = 2.0 if frame == 1 else 0.5  # something comes near in frame 2
        io.write_image(tmp_path / f"z_{frame:04d}.exr", z, 32)
    (tmp_path / "out").mkdir()
    common = ["--color", shot / "color_%04d.png", "--depth", tmp_path / "z_%04d.exr"]
    common += ["--depth-kind", "metric", "--profile", shot / "small.toml", "--frames", "1-2"]
    loose = lentimux("batch", *common, "-o", tmp_path / "out" / "p_%04d.png")
    assert loose.returncode == 0, loose.stderr
    assert loose.stderr.count("metric depth without both --near and --far") == 1
    planes = lentimux(
        "batch", *common, "--near", "0.5", "--far", "4", "-o", tmp_path / "out" / "q_%04d.png"
    )
    assert planes.returncode == 0 and "--near and --far" not in planes.stderr, planes.stderr


def test_frames_rendered_again_for_other_settings_say_which(shot: Path, tmp_path: Path) -> None:
    first = _batch(shot, tmp_path)
    assert first.returncode == 0 and "rendered again" not in first.stderr, first.stderr
    other = _batch(shot, tmp_path, "--disparity", "10")
    assert other.returncode == 0 and _summary(other) == (6, 0, 0), other.stderr
    assert (
        "batch: note: 6 frames of this run were done by another job "
        "(changed: options.disparity): they are rendered again"
    ) in other.stderr
    # The same names spelled another way are the same job: #### is %04d.
    spelled = lentimux(
        "batch",
        "--color",
        shot / "color_####.png",
        "--depth",
        shot / "depth_%04d.png",
        "-o",
        tmp_path / "panel_####.png",
        "--profile",
        shot / "small.toml",
        "--disparity",
        "10",
    )
    assert spelled.returncode == 0 and _summary(spelled) == (0, 6, 0), spelled.stderr
    assert "rendered again" not in spelled.stderr
    # Counted over the frames this run renders, each against the run that made it.
    back = _batch(shot, tmp_path, "--frames", "1-2")
    assert _summary(back) == (2, 0, 0), back.stderr
    assert "batch: note: 2 frames of this run were done by another job" in back.stderr
    assert "(changed: options.disparity)" in back.stderr


def test_a_folder_named_with_a_hash_is_no_pattern(tmp_path: Path) -> None:
    from server.sequences import canonical_pattern

    (tmp_path / "take#2").mkdir()
    assert canonical_pattern(str(tmp_path / "take#2")) == str(tmp_path / "take#2")


def test_a_pattern_is_written_one_way_for_the_names_it_gives() -> None:
    from server.sequences import canonical_pattern

    for pattern, canonical in [
        ("out/p_####.png", "out/p_%04d.png"),
        ("out/p_%04d.png", "out/p_%04d.png"),
        ("out/p_%4d.png", "out/p_%04d.png"),
        ("out/p_#.png", "out/p_%d.png"),
        ("out/p_%01d.png", "out/p_%d.png"),
        ("take#2/p_##.png", "take#2/p_%02d.png"),
    ]:
        assert canonical_pattern(pattern) == canonical, pattern
        for frame in (1, 42, 12345):  # the same names, frame for frame
            assert format_frame(canonical, frame) == format_frame(pattern, frame)
    assert canonical_pattern("out/plain.mkv") == "out/plain.mkv"  # a video: as it is
    assert canonical_pattern("out/take#2.mkv") == "out/take#2.mkv"  # its # is a name


def test_job_files_and_flags_are_told_in_their_own_terms(shot: Path, tmp_path: Path) -> None:
    inputs = ["--color", shot / "color_%04d.png", "--depth", shot / "depth_%04d.png"]
    out = ["-o", tmp_path / "p_%04d.png", "--profile", shot / "small.toml"]
    for flag, told in (
        (["--fps", "0"], "lentimux: error: --fps: 0 frames/s is not a rate"),
        (["--readers", "0"], "lentimux: error: --readers: Input should be greater"),
    ):
        done = lentimux("batch", *inputs, *out, *flag)
        assert done.returncode == 2 and done.stderr.startswith(told), done.stderr
    bare = lentimux("batch", *inputs, "-o", tmp_path / "p_%04d")
    assert bare.returncode == 2 and "-o" in bare.stderr and "no file extension" in bare.stderr
    job = tmp_path / "job.toml"
    job.write_text(f'color = "{shot}/color_%04d.png"\noutput = "p_%04d.png"\ndisparty = 3\n')
    typo = lentimux("batch", job)
    assert typo.stderr.strip() == (
        f"lentimux: error: {job}: unknown setting(s) disparty (did you mean disparity?)"
    )
    job.write_text(f'color = "{shot}/color_%04d.png"\noutput = "p_%04d.png"\n')
    half = lentimux("batch", job)
    assert half.returncode == 2 and "--color is given, but no --depth pattern" in half.stderr
    job.write_text("views = 3\nviews = 4\n")
    twice = lentimux("batch", job)
    assert twice.returncode == 2 and twice.stderr.strip().endswith(": 'views = 4'"), twice.stderr
    assert not list(tmp_path.glob("p_*"))


def test_a_frame_whose_files_fail_keeps_its_place_in_the_video(shot: Path, tmp_path: Path) -> None:
    # -o a video and --atlas numbered quilts: quilt 2 cannot be written (a folder is in
    # its way), so frame 2 fails; the video still holds 3 frames, the second repeating
    # the first, so frame 3 keeps its time.
    from server.video import read_video_frames

    (tmp_path / "a_0002.png").mkdir()
    common = ["--color", shot / "color_%04d.png", "--depth", shot / "depth_%04d.png"]
    common += ["--profile", shot / "small.toml", "--frames", "1-3", "--on-error", "skip"]
    done = lentimux(
        "batch", *common, "-o", tmp_path / "shot.mkv", "--atlas", tmp_path / "a_%04d.png"
    )
    assert done.returncode == 2 and _summary(done) == (2, 0, 1), done.stderr
    frames = read_video_frames(tmp_path / "shot.mkv")
    assert len(frames) == 3
    np.testing.assert_array_equal(frames[1], frames[0])
    assert not np.array_equal(frames[2], frames[1])


def test_a_pattern_of_two_placeholders_and_a_lock_folder_are_named(
    shot: Path, tmp_path: Path
) -> None:
    twice = _batch(shot, tmp_path, panel="p_%04d_%04d.png")
    assert twice.returncode == 2
    assert f"-o {tmp_path}/p_%04d_%04d.png: a frame pattern needs exactly one" in twice.stderr
    (tmp_path / ".lentimux-batch.lock").mkdir()
    locked = _batch(shot, tmp_path)
    assert locked.returncode == 2
    assert f"{tmp_path}/.lentimux-batch.lock: is a folder" in locked.stderr, locked.stderr


def test_a_done_shot_on_read_only_storage_is_checked_and_nothing_written(
    shot: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import builtins
    import errno

    from server import batch
    from server.options import RenderOptions

    job = _image_job(
        shot,
        tmp_path / "p_%04d.png",
        frames=[1, 2],
        options=RenderOptions(profile=str(shot / "small.toml")),
    )
    assert batch.run_batch(job, quiet=True, log=lambda message: None).done == [1, 2]
    (tmp_path / batch.LOCK_NAME).unlink()
    before = _digests(tmp_path)

    def read_only(path: object, *args: object, **kwargs: object) -> object:
        if str(path).endswith(batch.LOCK_NAME):  # the first write a run tries
            raise OSError(errno.EROFS, "Read-only file system", str(path))
        return builtins.open(path, *args, **kwargs)  # type: ignore[call-overload]

    monkeypatch.setattr(batch, "open", read_only, raising=False)
    told: list[str] = []
    checked = batch.run_batch(job, quiet=True, log=told.append)
    assert checked.skipped == [1, 2] and not checked.done and not checked.failed
    assert told == [
        f"batch: note: {tmp_path}: cannot write there (Read-only file system); every frame is done"
    ]
    assert _digests(tmp_path) == before
    # A killed run's journal there is read, not folded into the manifest: nothing is
    # written, and the frames it records count as done.
    manifest = tmp_path / batch.MANIFEST_NAME
    records = json.loads(manifest.read_text())["frames"]
    journal = tmp_path / batch.JOURNAL_NAME
    journal.write_text(json.dumps({"frame": "2", "record": records["2"]}) + "\n")
    del records["2"]
    body = json.loads(manifest.read_text())
    body["frames"] = records
    manifest.write_text(json.dumps(body))
    before = _digests(tmp_path)

    def no_write(path: object, *args: object, **kwargs: object) -> None:
        raise OSError(errno.EROFS, "Read-only file system", str(path))

    monkeypatch.setattr(batch.io, "write_text", no_write)
    replayed = batch.run_batch(job, quiet=True, log=lambda message: None)
    assert replayed.skipped == [1, 2] and not replayed.done
    assert _digests(tmp_path) == before
    (tmp_path / "p_0002.png").unlink()
    with pytest.raises(
        InputError,
        match=r"cannot write there: Read-only file system \(1 of 2 frames are not done\)",
    ):
        batch.run_batch(job, quiet=True, log=lambda message: None)


def test_quilt_files_beside_a_video_are_vouched_for_as_written(shot: Path, tmp_path: Path) -> None:
    args = ["--frames", "1-2", "--atlas", tmp_path / "q_%04d.png"]
    assert _batch(shot, tmp_path, *args, panel="shot.mkv").returncode == 0
    quilt = tmp_path / "q_0001.png"
    graded = quilt.read_bytes() + b"graded"  # changed since: another program's file now
    quilt.write_bytes(graded)
    again = _batch(shot, tmp_path, *args, panel="shot.mkv")
    assert again.returncode == 2 and "that no batch into this folder wrote" in again.stderr
    assert quilt.read_bytes() == graded


def test_a_damaged_signature_is_no_match() -> None:
    from server import batch

    assert not batch._same_file([5, "12"], [5, 12])
    assert not batch._same_file([5, 12.0], [5, 12])
    assert batch._same_file([5, 12_000_000_000], [5, 12_345_678_901])  # a whole second
    assert not batch._same_file([5, 12_100_000_000], [5, 12_345_678_901])


def test_a_panel_lost_from_a_panel_and_quilt_job_is_not_told_as_another_job(
    shot: Path, tmp_path: Path
) -> None:
    atlas = ("--atlas", tmp_path / "q_%04d.png")
    assert _summary(_batch(shot, tmp_path, *atlas, "--frames", "1-2")) == (2, 0, 0)
    (tmp_path / "panel_0001.png").unlink()
    alone = _batch(shot, tmp_path, "--frames", "1-2")
    assert _summary(alone) == (1, 1, 0)
    assert "another job" not in alone.stderr, alone.stderr
