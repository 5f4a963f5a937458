"""The ``lentimux`` command end to end, as a user runs it (real processes)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cli_process import REPO, child_env, ctrl_c_delivered, lentimux

from renderer import io


def test_sample_writes_a_frame_and_its_exact_views(sample: Path) -> None:
    meta = json.loads((sample / "sample.json").read_text())
    assert meta["views"] == 9 and len(meta["exact_views"]) == 9
    color = io.read_color(sample / "color_0001.png")
    depth = io.read_depth(sample / "depth_0001.png")
    assert color.shape == (180, 320, 3) and color.dtype == np.uint8
    assert depth.values.shape == (180, 320) and depth.integer_max == 65535
    centre = io.read_color(sample / meta["exact_views"][4])  # s = 0 is the source view
    assert np.abs(centre.astype(int) - color.astype(int)).max() <= 1


def test_sample_keeps_what_is_there_unless_forced(tmp_path: Path) -> None:
    assert lentimux("sample", tmp_path, "--size", "64x36").returncode == 0
    before = (tmp_path / "color_0001.png").read_bytes()
    again = lentimux("sample", tmp_path, "--size", "96x54", "--scene", "text")
    assert again.returncode == 2 and "already holds" in again.stderr and "--force" in again.stderr
    assert (tmp_path / "color_0001.png").read_bytes() == before
    forced = lentimux("sample", tmp_path, "--size", "96x54", "--force", "--views", 3)
    assert forced.returncode == 0, forced.stderr
    assert io.read_color(tmp_path / "color_0001.png").shape == (54, 96, 3)
    # The 9-view sample's other views are gone, not left beside the 3-view one.
    assert sorted(p.name for p in tmp_path.glob("view_*")) == [
        f"view_0001_{v:02d}.png" for v in range(3)
    ]
    (tmp_path / "notes.txt").write_text("mine")
    shot = lentimux("sample", tmp_path, "--frames", 2, "--size", "64x36", "--force")
    assert shot.returncode == 0, shot.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "color_0001.png",
        "color_0002.png",
        "depth_0001.png",
        "depth_0002.png",
        "notes.txt",
    ]


def test_sample_view_names_sort_in_view_order(tmp_path: Path) -> None:
    done = lentimux("sample", tmp_path, "--size", "64x36", "--views", 101)
    assert done.returncode == 0, done.stderr
    names = json.loads((tmp_path / "sample.json").read_text())["exact_views"]
    assert names[0] == "view_0001_000.png" and names[-1] == "view_0001_100.png"
    assert sorted(names) == names == sorted(p.name for p in tmp_path.glob("view_*.png"))


def test_sample_checks_everything_before_it_writes(tmp_path: Path) -> None:
    for options, message in (
        (("--views", 0), "--views: 0 is out of range 1..128"),
        (("--views", 200), "--views: 200 is out of range 1..128"),  # as render says
        (("--size", "10x10"), "; lower the disparity (--disparity), or make the frame larger"),
        # A sequence's disparity is fixed: only the size is named.
        (("--size", "10x10", "--frames", 3), "keeps it whole); make the frame larger (--size)"),
    ):
        done = lentimux("sample", tmp_path / "new", "--size", "64x36", *options)
        assert done.returncode == 2 and message in done.stderr, done.stderr
        assert not (tmp_path / "new").exists()
    lentimux("sample", tmp_path / "old", "--size", "64x36")
    before = (tmp_path / "old" / "color_0001.png").read_bytes()
    refused = lentimux("sample", tmp_path / "old", "--force", "--views", 0)
    assert refused.returncode == 2  # and the sample there is kept whole
    assert (tmp_path / "old" / "color_0001.png").read_bytes() == before
    assert len(list((tmp_path / "old").glob("view_0001_*.png"))) == 9
    (tmp_path / "file").write_text("x")
    inside_a_file = lentimux("sample", tmp_path / "file" / "sub")
    assert inside_a_file.returncode == 2
    assert f"{tmp_path}/file/sub: cannot make the folder: {tmp_path}/file is a file" in (
        inside_a_file.stderr
    )
    noted = lentimux("sample", tmp_path / "seq", "--frames", 2, "--size", "64x36", "--views", 3)
    assert noted.returncode == 0 and "note: --views has no effect with --frames" in noted.stderr
    # A sequence of another scene: that scene's frames, not the default's.
    text = lentimux(
        "sample", tmp_path / "text", "--frames", 2, "--size", "64x36", "--scene", "text"
    )
    assert text.returncode == 0 and "note" not in text.stderr, text.stderr
    from renderer.scenes import make_scene

    first = make_scene("text", 64, 36).view_sample(-0.6, 24.0, 0.5).color
    written = io.read_color(tmp_path / "text" / "color_0001.png")
    assert np.abs(written.astype(np.float32) / 255 - first).max() <= 0.5 / 255 + 1e-6
    layers = io.read_color(tmp_path / "seq" / "color_0001.png")
    assert not np.array_equal(written, layers)


def test_render_writes_panel_and_named_quilt(sample: Path, tmp_path: Path) -> None:
    done = lentimux(
        "render",
        "--color",
        sample / "color_0001.png",
        "--depth",
        sample / "depth_0001.png",
        "-o",
        tmp_path / "panel.png",
        "--atlas",
        tmp_path / "quilt.png",
    )
    assert done.returncode == 0, done.stderr
    renderer = json.loads(lentimux("info", "--json").stdout)["renderer"]
    assert f" on {renderer}" in done.stdout  # the GL renderer named beside the timing
    panel = io.read_color(tmp_path / "panel.png")
    assert panel.shape == (1080, 1920, 3)
    quilts = list(tmp_path.glob("quilt_qs3x3a*.png"))
    assert len(quilts) == 1, list(tmp_path.iterdir())
    assert io.read_color(quilts[0]).shape == (1080, 1920, 3)
    assert "note:" not in done.stderr
    # A name for another layout is renamed to this one's, and told.
    frame = ["--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png"]
    other = lentimux("render", *frame, "--atlas", tmp_path / "q_qs5x5a1.7778.png")
    assert other.returncode == 0, other.stderr
    assert (tmp_path / "q_qs3x3a1.7778.png").is_file()
    assert not (tmp_path / "q_qs5x5a1.7778.png").exists()
    told = "the quilt is 3x3 of 640x360 (_qs3x3a1.7778), so it is written as q_qs3x3a1.7778.png"
    assert told in other.stderr


def test_render_packed_frame_with_options(sample: Path, tmp_path: Path) -> None:
    color = io.read_color(sample / "color_0001.png")
    depth = io.read_color(sample / "depth_0001.png")  # 16-bit grey as RGB
    packed = np.concatenate([color.astype(np.uint16) * 257, depth], axis=1)
    io.write_image(tmp_path / "packed.png", packed, 16)
    options = ["--views", 8, "--profile", "alioscopy-8view", "--method", "mesh"]
    options += ["--disparity", 12, "--convergence", 0.4, "--quilt", "4x2"]
    halves = ["--packed-halves", "full"]  # each half the picture at its own size
    packed_args = ["--packed", tmp_path / "packed.png", *halves]
    done = lentimux("render", *packed_args, *options, "--atlas", tmp_path / "q.tif")
    assert done.returncode == 0, done.stderr
    quilt = io.read_color(next(tmp_path.glob("q_qs4x2a*.tif")))
    assert quilt.dtype == np.uint16 and quilt.shape == (1080, 1920, 3)  # 16-bit in, 16-bit out
    # The same frame as two files, the same options: the same quilt; and the options
    # count (the profile's D and c give another one).
    io.write_image(tmp_path / "c16.png", color.astype(np.uint16) * 257, 16)
    apart = ["--color", tmp_path / "c16.png", "--depth", sample / "depth_0001.png"]
    assert lentimux("render", *apart, *options, "--atlas", tmp_path / "s.tif").returncode == 0
    np.testing.assert_array_equal(io.read_color(next(tmp_path.glob("s_qs4x2a*.tif"))), quilt)
    plain = [*options[:6], "--quilt", "4x2"]
    assert lentimux("render", *apart, *plain, "--atlas", tmp_path / "d.tif").returncode == 0
    assert not np.array_equal(io.read_color(next(tmp_path.glob("d_qs4x2a*.tif"))), quilt)


def test_info_names_the_renderer(tmp_path: Path) -> None:
    done = lentimux("info", "--json")
    assert done.returncode == 0, done.stderr
    info = json.loads(done.stdout)
    assert info["version_code"] >= 430 and info["renderer"]
    assert info["max_draw_buffers"] >= 1
    # In words: the device as EGL picks it, and where your own profiles are looked for.
    mine = tmp_path / "mine"
    told = lentimux("info", env={"LENTIMUX_PROFILES_DIR": str(mine)})
    assert told.returncode == 0, told.stderr
    assert re.search(r"^ +device: EGL's default$", told.stdout, re.M), told.stdout
    assert f"user_profiles: {mine} (none yet)" in told.stdout, told.stdout
    mine.mkdir()
    there = lentimux("info", "--json", env={"LENTIMUX_PROFILES_DIR": str(mine)})
    assert json.loads(there.stdout)["user_profiles"] == str(mine.resolve())


def test_a_gpu_required_refuses_a_software_renderer(tmp_path: Path, sample: Path) -> None:
    """LENTIMUX_REQUIRE_GPU=1: no silent fallback to llvmpipe. render and serve stop with
    the GPU exit code and say why; info still tells what renders, and that it is refused."""
    software = json.loads(lentimux("info", "--json").stdout)["software"]
    required = {"LENTIMUX_REQUIRE_GPU": "1"}
    done = lentimux(*_sample_render(sample, tmp_path / "p.png"), env=required)
    served = lentimux("serve", "--port", "0", env=required, timeout=60) if software else None
    told = lentimux("info", env=required)
    assert told.returncode == 0, told.stderr
    if not software:  # a GPU renders: nothing is refused
        assert done.returncode == 0 and (tmp_path / "p.png").exists(), done.stderr
        return
    for refused in (done, served):
        assert refused is not None and refused.returncode == 3, refused
        assert "a software rasteriser, and LENTIMUX_REQUIRE_GPU=1 asks for a GPU" in (
            refused.stderr
        ), refused.stderr
    assert not (tmp_path / "p.png").exists()
    assert "LENTIMUX_REQUIRE_GPU=1: every command that renders refuses it" in told.stdout
    wrong = lentimux(*_sample_render(sample, tmp_path / "p.png"), env={"LENTIMUX_REQUIRE_GPU": "2"})
    assert wrong.returncode == 2 and "LENTIMUX_REQUIRE_GPU='2': give 1" in wrong.stderr


def test_profiles_list_and_show() -> None:
    listed = lentimux("profiles")
    assert (
        listed.returncode == 0 and "default" in listed.stdout and "alioscopy-8view" in listed.stdout
    )
    shown = lentimux("profiles", "default")
    assert shown.returncode == 0 and "[lens]" in shown.stdout and "pitch = 4.5" in shown.stdout


def test_profiles_list_keeps_its_columns_for_long_names(tmp_path: Path) -> None:
    long_name = "a-profile-name-longer-than-the-others-by-far"
    panel = "[panel]\nwidth = 320\nheight = 180\n[views]\ncount = 45\n"  # 45 under 8 and 9
    (tmp_path / f"{long_name}.toml").write_text(panel)
    (tmp_path / "broken.toml").write_text("[lens]\npitch = -3\n")
    listed = lentimux("profiles", "--profiles-dir", tmp_path)
    assert listed.returncode == 0, listed.stderr
    lines = {line.split()[0]: line for line in listed.stdout.splitlines()}
    assert set(lines) == {long_name, "broken", "default", "alioscopy-8view"}
    # Every column starts where the longest name's row has it, the broken file's reason too.
    size_at = len(long_name) + 2
    assert all(line[size_at - 1] == " " != line[size_at] for line in lines.values())
    for column in ("views", "pitch"):
        starts = {line.index(column) for name, line in lines.items() if name != "broken"}
        assert len(starts) == 1, (column, listed.stdout)
    assert lines["broken"].index("(does not load") == size_at
    assert all(line == line.rstrip() for line in lines.values())


def test_help_everywhere() -> None:
    for command in ([], ["render"], ["sample"], ["info"], ["profiles"], ["bench"]):
        done = lentimux(*command, "--help")
        assert done.returncode == 0 and "usage: lentimux" in done.stdout


def test_bench_finds_a_users_profile_as_every_command_does(tmp_path: Path) -> None:
    (tmp_path / "mine.toml").write_text("[lens]\npitch = 6.0\n[views]\ncount = 4\n")
    args = ["bench", "--frames", 1, "--size", "96x54", "--methods", "raymarch", "--json"]
    done = lentimux(*args, "--profile", "mine", "--profiles-dir", tmp_path)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["methods"]["raymarch"]["frames"] == 1


def test_bench_json_names_the_renderer_and_stages() -> None:
    done = lentimux("bench", "--frames", 1, "--size", "192x108", "--views", 4, "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["gl_renderer"]
    stages = report["methods"]["raymarch"]["stages_ms"]
    assert {"upload", "synthesis", "weave", "readback_panel", "readback_atlas"} <= set(stages)
    assert "synthesis_as_quilt" in stages  # the atlas asked for: the views drawn as the quilt
    assert set(report["methods"]) == {
        "raymarch",
        "sweep",
        "mesh-passes",
        "mesh-instanced",
        "mesh-full-grid",
        "direct",
    }
    # direct weaves nothing: its chain is prepare, upload, synthesis of the panel, readback.
    direct = report["methods"]["direct"]["stages_ms"]
    assert "weave" not in direct and "readback_atlas" not in direct
    assert report["methods"]["direct"]["chain_ms"] == pytest.approx(
        sum(direct[stage] for stage in ("prepare", "upload", "synthesis", "readback_panel")),
        abs=0.05,
    )
    methods = report["methods"]
    # The quilt rate: every view drawn as the quilt (what a caller asking for the atlas gets).
    as_quilt = {
        name: methods[name]["stages_ms"]["synthesis_as_quilt"]
        for name in methods
        if name != "direct"
    }
    # The JSON's milliseconds are rounded to 0.01: allow for that on sub-millisecond stages.
    for name, ms in as_quilt.items():
        assert methods[name]["atlas_fps"] == pytest.approx(1000.0 / ms, rel=0.01 + 0.006 / ms)
    for method in ("raymarch", "sweep"):
        ratio = report[f"{method}_over_mesh_passes"]["atlas_fps"]
        expected = as_quilt["mesh-passes"] / as_quilt[method]
        assert ratio == pytest.approx(expected, rel=0.01 + 0.006 / as_quilt[method])
    assert "text" not in report  # the figures only
    table = lentimux("bench", "--frames", 1, "--size", "192x108", "--views", 4)
    assert "raymarch / mesh-passes:" in table.stdout
    direct_row = next(line for line in table.stdout.splitlines() if line.startswith("direct "))
    parts = direct_row.split()  # method, prepare, upload, synthesis, weave, panel read, ...
    assert parts[4] == "-" and parts[6] == "-" and parts[7] == "-", direct_row
    assert "mesh-passes: one render pass per view" in table.stdout
    assert "direct: no quilt" in table.stdout
    # The footer explains the methods that ran, and no other.
    alone = lentimux("bench", "--frames", 1, "--size", "96x54", "--methods", "raymarch")
    assert alone.returncode == 0, alone.stderr
    assert "mesh-passes" not in alone.stdout and "direct:" not in alone.stdout
    assert "quilt fps: 1000 / as quilt" in alone.stdout


# -- bad input: one line naming the problem, exit 2, nothing written ------------------------------


def _bad(
    tmp_path: Path, *args: object, expect: str, env: dict[str, str] | None = None, code: int = 2
) -> None:
    before = set(tmp_path.rglob("*"))
    done = lentimux(*args, env=env)
    assert done.returncode == code, (done.returncode, done.stdout, done.stderr)
    # Only lentimux's own line counts: libpng writes its own complaint straight to stderr.
    lines = [line for line in done.stderr.strip().splitlines() if not line.startswith("libpng ")]
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith("lentimux: ")
    assert expect in lines[0], lines[0]
    assert set(tmp_path.rglob("*")) == before, "a failed run must write nothing"


def _render(color: Path, depth: Path, output: Path, *options: object) -> list[object]:
    return ["render", "--color", color, "--depth", depth, "-o", output, *options]


def test_missing_file(tmp_path: Path, sample: Path) -> None:
    args = _render(tmp_path / "nope.png", sample / "depth_0001.png", tmp_path / "p.png")
    _bad(tmp_path, *args, expect="nope.png: no such file")


def test_corrupt_and_truncated_files(tmp_path: Path, sample: Path) -> None:
    data = (sample / "color_0001.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    (tmp_path / "junk.png").write_bytes(os.urandom(2000))
    (tmp_path / "empty.png").write_bytes(b"")
    for name in ("cut.png", "junk.png", "empty.png"):
        args = _render(tmp_path / name, sample / "depth_0001.png", tmp_path / "p.png")
        _bad(tmp_path, *args, expect=name)


def test_mismatched_aspect(tmp_path: Path, sample: Path) -> None:
    io.write_image(tmp_path / "square.png", np.zeros((100, 100), np.uint8))
    args = _render(sample / "color_0001.png", tmp_path / "square.png", tmp_path / "p.png")
    # Either file may be the stray one: both are named.
    expect = f"square.png (for colour {sample / 'color_0001.png'}): depth is 100x100, aspect 1 "
    _bad(tmp_path, *args, expect=expect)


def test_all_hole_depth(tmp_path: Path, sample: Path) -> None:
    io.write_image(tmp_path / "holes.exr", np.full((180, 320), np.nan, np.float32), 32)
    args = _render(sample / "color_0001.png", tmp_path / "holes.exr", tmp_path / "p.png")
    _bad(tmp_path, *args, expect="no valid pixels")


def test_wrong_channel_count(tmp_path: Path, sample: Path) -> None:
    color = io.read_color(sample / "color_0001.png")
    io.write_image(tmp_path / "rgb_depth.png", color)  # colour where grey depth is expected
    args = _render(sample / "color_0001.png", tmp_path / "rgb_depth.png", tmp_path / "p.png")
    _bad(tmp_path, *args, expect="channels")


def _sample_render(sample: Path, output: Path, *options: object) -> list[object]:
    return _render(sample / "color_0001.png", sample / "depth_0001.png", output, *options)


@pytest.mark.parametrize("views", [0, 129])
def test_views_out_of_range(tmp_path: Path, sample: Path, views: int) -> None:
    _bad(
        tmp_path, *_sample_render(sample, tmp_path / "p.png", "--views", views), expect="--views: "
    )


def test_unknown_profile(tmp_path: Path, sample: Path) -> None:
    args = _sample_render(sample, tmp_path / "p.png", "--profile", "nonesuch")
    _bad(tmp_path, *args, expect="unknown profile 'nonesuch'")


def test_invalid_profile_values(tmp_path: Path, sample: Path) -> None:
    profiles = tmp_path / "profiles"
    profiles.mkdir()
    (profiles / "bad.toml").write_text("[lens]\npitch = -3\n")
    args = _sample_render(sample, tmp_path / "p.png", "--profile", profiles / "bad.toml")
    _bad(tmp_path, *args, expect="lens.pitch")


def test_lossy_panel_output_is_refused(tmp_path: Path, sample: Path) -> None:
    _bad(tmp_path, *_sample_render(sample, tmp_path / "p.jpg"), expect="must be lossless")


def test_gpu_failure_has_its_own_exit_code(tmp_path: Path, sample: Path) -> None:
    # No EGL vendor library to load: the driver, not the input, is at fault.
    args = _sample_render(sample, tmp_path / "p.png")
    no_driver = {"__EGL_VENDOR_LIBRARY_FILENAMES": str(tmp_path / "none.json")}
    _bad(tmp_path, *args, env=no_driver, code=3, expect="install libegl1")


@pytest.mark.parametrize("env", [{"LENTIMUX_DEVICE": "99"}, {"LENTIMUX_DEVICE": "-1"}])
def test_a_device_index_that_does_not_exist_is_bad_input(
    tmp_path: Path, sample: Path, env: dict[str, str]
) -> None:
    _bad(tmp_path, *_sample_render(sample, tmp_path / "p.png"), env=env, code=2, expect="device")


def test_glcontexts_own_device_variable_is_refused_where_it_would_override(
    tmp_path: Path, sample: Path
) -> None:
    # glcontext takes GLCONTEXT_DEVICE_INDEX over the index it is given: told, not obeyed.
    env = {"LENTIMUX_DEVICE": "0", "GLCONTEXT_DEVICE_INDEX": "1"}
    args = _sample_render(sample, tmp_path / "p.png")
    _bad(tmp_path, *args, env=env, code=2, expect="GLCONTEXT_DEVICE_INDEX=1 is set")


def test_existing_output_survives_a_failed_run(tmp_path: Path, sample: Path) -> None:
    keep = tmp_path / "p.png"
    keep.write_bytes(b"precious")
    done = lentimux(*_sample_render(sample, keep, "--views", 0))
    assert done.returncode == 2 and keep.read_bytes() == b"precious"
    # One output that cannot be written after the render: none of them is.
    (tmp_path / "q_qs3x3a1.7778.png").mkdir()  # where the quilt would go
    two_dz = tmp_path / "f.png"
    two_dz.write_bytes(b"precious too")
    args = (*_sample_render(sample, keep), "--atlas", tmp_path / "q.png", "--2dz", two_dz)
    failed = lentimux(*args)
    assert failed.returncode == 2 and "q_qs3x3a1.7778.png: is a directory" in failed.stderr
    assert keep.read_bytes() == b"precious" and two_dz.read_bytes() == b"precious too"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png", "p.png", "q_qs3x3a1.7778.png"]


def test_outputs_that_are_no_image_file_are_told_apart(tmp_path: Path, sample: Path) -> None:
    folder = tmp_path / "renders"
    folder.mkdir()
    _bad(tmp_path, *_sample_render(sample, folder), expect="is a directory")
    _bad(tmp_path, *_sample_render(sample, tmp_path / "panel"), expect="no file extension")
    _bad(tmp_path, *_sample_render(sample, tmp_path / "p.jpg"), expect="must be lossless")


def test_a_quilt_to_weave_takes_no_frame(tmp_path: Path, sample: Path) -> None:
    made = lentimux(*_sample_render(sample, tmp_path / "p.png", "--atlas", tmp_path / "q.png"))
    assert made.returncode == 0, made.stderr
    quilt = next(tmp_path.glob("q_qs*.png"))
    args = ["render", "--from-quilt", quilt, "--color", sample / "color_0001.png"]
    _bad(tmp_path, *args, "-o", tmp_path / "w.png", expect="drop --color")
    unnamed = tmp_path / "frames" / "quilt_0001.png"  # as batch --atlas names its quilts
    unnamed.parent.mkdir()
    unnamed.write_bytes(quilt.read_bytes())
    _bad(
        unnamed.parent,
        "render",
        "--from-quilt",
        unnamed,
        "-o",
        tmp_path / "w.png",
        expect="(--quilt CxR)",
    )


def test_quilt_flag_says_columns_and_rows(tmp_path: Path, sample: Path) -> None:
    done = lentimux(*_sample_render(sample, tmp_path / "p.png", "--quilt", "abc"))
    assert done.returncode == 2 and "COLUMNSxROWS, e.g. 5x5" in done.stderr
    small = lentimux(*_sample_render(sample, tmp_path / "p.png", "--quilt", "2x2"))
    assert small.returncode == 2 and "--quilt: 2x2 tiles cannot hold 9 views" in small.stderr


def test_a_truncated_png_is_one_line_of_ours(tmp_path: Path, sample: Path) -> None:
    data = (sample / "color_0001.png").read_bytes()
    cut = tmp_path / "cut.png"
    cut.write_bytes(data[: len(data) // 2])  # a download cut short
    done = lentimux(*_render(cut, sample / "depth_0001.png", tmp_path / "p.png"))
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        f"lentimux: error: {cut}: cannot read image (not a PNG/TIFF/JPEG/EXR/WebP/PFM file or truncated): "
        "truncated (no IEND chunk)"
    ]


def test_outputs_never_land_on_inputs_or_on_each_other(tmp_path: Path, sample: Path) -> None:
    color = tmp_path / "color.png"
    color.write_bytes((sample / "color_0001.png").read_bytes())
    depth = sample / "depth_0001.png"
    _bad(tmp_path, *_render(color, depth, color), expect="would overwrite the input")
    _bad(
        tmp_path,
        *_render(color, depth, tmp_path / "x.png", "--2dz", tmp_path / "x.png"),
        expect="names the same file as -o",
    )
    # The quilt's real name carries the layout suffix: that is the name compared.
    panel = tmp_path / "a_qs3x3a1.7778.png"
    _bad(
        tmp_path,
        *_render(color, depth, panel, "--atlas", tmp_path / "a.png"),
        expect="names the same file as -o",
    )
    assert color.read_bytes() == (sample / "color_0001.png").read_bytes()
    # ... and one whose suffix sets it apart from -o is no clash.
    same_stem = lentimux(*_render(color, depth, tmp_path / "e.png", "--atlas", tmp_path / "e.png"))
    assert same_stem.returncode == 0, same_stem.stderr
    assert (tmp_path / "e.png").is_file() and (tmp_path / "e_qs3x3a1.7778.png").is_file()


@pytest.mark.parametrize(
    ("args", "expect"),
    [
        (["bench", "--frames", "0"], "argument --frames: '0': at least 1"),
        (["bench", "--views", "0"], "argument --views: '0': at least 1"),
        (["bench", "--size", "20000x20000"], "a side over 16384 pixels"),
        (["sample", "DIR", "--size", "20000x100"], "a side over 16384 pixels"),
        (["eval", "--scene", "layers", "--blur-depth", "1e9"], "is over 256 px"),
    ],
)
def test_sizes_and_counts_are_checked_before_any_work(
    tmp_path: Path, args: list[str], expect: str
) -> None:
    done = lentimux(*[str(tmp_path / "d") if a == "DIR" else a for a in args], timeout=60)
    assert done.returncode == 2, done.stderr
    assert expect in done.stderr
    assert "internal error" not in done.stderr


def test_disparity_scale_takes_a_fraction(tmp_path: Path, sample: Path) -> None:
    grey = io.read_depth(sample / "depth_0001.png").values  # 16-bit codes
    disparity = io.write_image(
        tmp_path / "disp.png", np.round(grey / 65535 * 24 * 256).astype(np.uint16)
    )
    args = ["--color", sample / "color_0001.png", "--depth", disparity, "--depth-kind", "disparity"]
    by_fraction = lentimux("render", *args, "--disparity-scale", "1/256", "-o", tmp_path / "a.png")
    by_number = lentimux("render", *args, "--disparity-scale", 0.00390625, "-o", tmp_path / "b.png")
    assert by_fraction.returncode == 0 and by_number.returncode == 0, by_fraction.stderr
    np.testing.assert_array_equal(
        io.read_color(tmp_path / "a.png"), io.read_color(tmp_path / "b.png")
    )


def test_options_without_effect_are_noted(tmp_path: Path, sample: Path) -> None:
    done = lentimux(*_sample_render(sample, tmp_path / "p.png", "--grid", "64x36", "--near", 2))
    assert done.returncode == 0, done.stderr
    assert "note: --grid has no effect with method raymarch" in done.stderr
    assert "note: --near has no effect with depth kind nearness" in done.stderr
    quiet = lentimux(
        *_sample_render(sample, tmp_path / "q.png", "--method", "mesh", "--grid", "64x36")
    )
    assert quiet.returncode == 0 and "note:" not in quiet.stderr
    direct = lentimux(
        *_sample_render(sample, tmp_path / "d.png", "--method", "direct", "--quilt", "3x3")
    )
    assert direct.returncode == 0 and "note: --quilt has no effect with method direct" in (
        direct.stderr
    )
    # No effect, so no error either: 1x1 tiles could not hold the views of a quilt.
    tiny = lentimux(
        *_sample_render(sample, tmp_path / "t.png", "--method", "direct", "--quilt", "1x1")
    )
    assert tiny.returncode == 0, tiny.stderr


def test_simulate_writes_float_exr(tmp_path: Path, sample: Path) -> None:
    assert lentimux(*_sample_render(sample, tmp_path / "p.png")).returncode == 0
    done = lentimux("simulate", tmp_path / "p.png", "--view", 4, "-o", tmp_path / "seen.exr")
    assert done.returncode == 0, done.stderr
    seen = io.read_color(tmp_path / "seen.exr")
    assert seen.dtype == np.float32 and seen.shape == (1080, 1920, 3)


def test_a_misspelt_flag_gets_its_commands_usage_and_a_suggestion(tmp_path: Path) -> None:
    done = lentimux("render", "--color", tmp_path / "c.png", "--veiws", 5)
    assert done.returncode == 2
    # Two lines: where the usage is, and the error (the whole usage hid it).
    assert done.stderr.splitlines() == [
        "usage: lentimux render [options] (`lentimux render --help` says more)",
        "lentimux render: error: unrecognized arguments: --veiws 5 (did you mean --views?)",
    ]
    # A flag of other commands is told as theirs, not as the nearest of this one's.
    other = lentimux("budget", "--color", tmp_path / "c.png", "--method", "mesh")
    assert other.returncode == 2 and other.stderr.splitlines()[-1].endswith(
        "unrecognized arguments: --method mesh (--method is a flag of render, batch and "
        "eval, not of budget)"
    ), other.stderr
    short = lentimux("budget", "--color", tmp_path / "c.png", "-o", tmp_path / "p.png")
    assert "(-o is a flag of render, pattern, simulate and batch, not of budget)" in short.stderr
    misspelt = lentimux("budget", "--color", tmp_path / "c.png", "--meth", "mesh")
    assert "(did you mean --method? it is a flag of render, batch and eval" in misspelt.stderr
    # No abbreviations: --view (simulate's) is not taken for budget's --views.
    view = lentimux("budget", "--color", tmp_path / "c.png", "--view", 3)
    assert view.returncode == 2 and "--view is a flag of pattern, simulate and eval" in (
        view.stderr
    )
    # A command's positionals are in its short usage.
    bare = lentimux("pattern")
    assert bare.stderr.startswith("usage: lentimux pattern [options] kind ("), bare.stderr
    job = lentimux("batch", "--veiws", 3)  # its value would be taken for the job file
    assert job.returncode == 2 and "lentimux batch: error: unrecognized arguments: --veiws" in (
        job.stderr
    )


def test_a_missing_or_misspelt_command_is_named_with_the_commands() -> None:
    bare = lentimux()
    assert bare.returncode == 2
    for command in ("render", "batch", "serve", "eval"):
        assert command in bare.stderr.splitlines()[-1]
    typo = lentimux("rendr", "--help")
    assert typo.returncode == 2
    assert typo.stderr.splitlines()[-1] == (
        "lentimux: error: unknown command 'rendr' (did you mean render?)"
    )
    far = lentimux("xyzzy")
    assert far.returncode == 2 and "unknown command 'xyzzy' (one of render, " in far.stderr
    flag = lentimux("--versoin")  # a misspelt flag before any command: the flag is told
    assert flag.returncode == 2
    assert flag.stderr.splitlines()[-1] == (
        "lentimux: error: unrecognized arguments: --versoin (did you mean --version?)"
    )


def test_ctrl_c_stops_a_command_with_130_and_leaves_no_temporary(tmp_path: Path) -> None:
    # A command other than batch (which has its own handling): sample, CPU-bound, so
    # the signal lands mid-run on any machine. Signalled once its first frame is there.
    env = child_env()
    command = [
        sys.executable,
        "-m",
        "server.cli",
        "sample",
        "--frames",
        "1000",
        "--size",
        "320x180",
    ]
    running = subprocess.Popen(
        [*command, str(tmp_path / "s")],
        cwd=REPO,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=ctrl_c_delivered,
    )
    try:
        deadline = time.monotonic() + 60
        while not (tmp_path / "s" / "depth_0002.png").exists():
            assert running.poll() is None and time.monotonic() < deadline, "sample never got going"
            time.sleep(0.05)
        running.send_signal(signal.SIGINT)
        _, stderr = running.communicate(timeout=60)
    finally:
        running.kill()
    assert running.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1] == "lentimux: interrupted"
    left = sorted(path.name for path in (tmp_path / "s").iterdir())
    assert left and not [name for name in left if name.startswith(".") or "tmp" in name], left


def test_simulate_never_writes_over_its_panel(tmp_path: Path, sample: Path) -> None:
    panel = tmp_path / "p.png"
    assert lentimux(*_sample_render(sample, panel)).returncode == 0
    before = panel.read_bytes()
    done = lentimux("simulate", panel, "--view", 4, "-o", panel)
    assert done.returncode == 2 and f"-o {panel}: would overwrite the input" in done.stderr
    assert panel.read_bytes() == before


def test_simulate_names_the_flag_of_a_view_or_width_out_of_range(
    tmp_path: Path, sample: Path
) -> None:
    panel = tmp_path / "p.png"
    assert lentimux(*_sample_render(sample, panel)).returncode == 0
    for flags, told in (
        (("--view", 9.5), "--view: 9.5 is outside 0..9"),
        (
            ("--view", 4, "--kernel", "gaussian", "--width", -1),
            "--width: -1 views; give a finite width of 0.01",
        ),
    ):
        done = lentimux("simulate", panel, *flags, "-o", tmp_path / "s.png")
        assert done.returncode == 2 and told in done.stderr, done.stderr
    assert not (tmp_path / "s.png").exists()
    visual = tmp_path / "visual.json"
    imported = lentimux("profiles", "import", visual, "--views", 200, "--profiles-dir", tmp_path)
    assert imported.returncode == 2 and "--views: 200 is out of range 1..128" in imported.stderr


def test_a_reader_that_goes_away_is_no_error() -> None:
    """`lentimux profiles | head -1`: the pipe closed before lentimux writes."""
    import subprocess
    import sys

    env = child_env()
    process = subprocess.Popen(
        [sys.executable, "-m", "server.cli", "profiles", "default"],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert process.stdout is not None
    process.stdout.close()
    _, errors = process.communicate(timeout=60)
    assert process.returncode == 0 and "error" not in errors, errors


def test_view_size_sets_mrts_render_targets(tmp_path: Path, sample: Path) -> None:
    # The seed's input_size from the command line: the same quilt as the Python API's.
    from renderer.frame import Frame
    from renderer.pipeline import Renderer
    from renderer.profiles import load_profile
    from renderer.views import SynthesisSettings

    atlas = tmp_path / "q.png"
    args = ("--method", "mrt", "--views", 5, "--view-size", "96x54", "--atlas", atlas)
    done = lentimux(*_sample_render(sample, tmp_path / "p.png", *args))
    assert done.returncode == 0, done.stderr
    written = io.read_color(next(tmp_path.glob("q_qs*.png")))
    color = io.read_color(sample / "color_0001.png")
    depth = io.read_color(sample / "depth_0001.png")[..., 0].astype(np.float32) / 65535.0
    profile = load_profile()
    settings = SynthesisSettings(
        views=5,
        method="mrt",
        view_size=(96, 54),
        max_disparity=profile.depth.max_disparity,
        convergence=profile.depth.convergence,
    )
    with Renderer() as renderer:
        result = renderer.render(Frame(color, depth), profile, settings, atlas=True)
    np.testing.assert_array_equal(written, result.atlas)
    noted = lentimux(*_sample_render(sample, tmp_path / "r.png", "--view-size", "96x54"))
    assert "note: --view-size has no effect with method raymarch" in noted.stderr


def test_every_render_option_is_a_batch_flag() -> None:
    """The README says every render option works in batch the same way."""
    from server.cli import build_parser
    from server.options import RenderOptions

    parser = build_parser()
    commands = next(a for a in parser._actions if a.dest == "command")
    batch = commands.choices["batch"]  # type: ignore[union-attr]
    flags = {option for action in batch._actions for option in action.option_strings}
    for name in RenderOptions.model_fields:
        assert "--" + name.replace("_", "-") in flags, name


def test_packed_halves_without_a_packed_frame_is_noted(tmp_path: Path, sample: Path) -> None:
    done = lentimux(*_sample_render(sample, tmp_path / "p.png", "--packed-halves", "full"))
    assert done.returncode == 0, done.stderr
    assert "note: --packed-halves has no effect without --packed or --declipse" in done.stderr


def test_a_depth_map_of_another_size_is_noted(tmp_path: Path, sample: Path) -> None:
    depth = io.read_depth(sample / "depth_0001.png").values
    half = io.write_image(tmp_path / "half.png", depth[::2, ::2].copy(), 16)
    color = io.read_color(sample / "color_0001.png")
    frame = ["--color", sample / "color_0001.png"]
    done = lentimux("render", *frame, "--depth", half, "-o", tmp_path / "p.png")
    assert done.returncode == 0, done.stderr
    size = f"{color.shape[1]}x{color.shape[0]}"
    said = f"the depth map is {depth.shape[1] // 2}x{depth.shape[0] // 2}, resampled to the colour's {size}"
    assert f"note: {half} (for colour" in done.stderr and said in done.stderr
    assert "disparities" not in done.stderr
    # A disparity map's shifts scale with it, and the note says by how much.
    spread = ["--depth-kind", "disparity", "--disparity-scale", "1/4096"]
    done = lentimux("render", *frame, "--depth", half, *spread, "-o", tmp_path / "d.png")
    assert done.returncode == 0, done.stderr
    assert (
        "resampled to the colour's" in done.stderr and "its disparities scaled by 2" in done.stderr
    )
    same = lentimux(
        "render", *frame, "--depth", sample / "depth_0001.png", "-o", tmp_path / "s.png"
    )
    assert "resampled" not in same.stderr


def test_a_frame_of_another_aspect_than_the_panel_is_noted(tmp_path: Path, sample: Path) -> None:
    """The weave fills the panel with every view: a square frame on a 16:9 panel is
    stretched, and render, batch and the service say so for a panel (not for a quilt,
    whose name carries the frame's aspect, nor for a frame of the panel's aspect)."""
    from fastapi.testclient import TestClient

    from server.app import create_app
    from server.settings import ServerSettings

    colour = io.read_color(sample / "color_0001.png")[:, :180].copy()
    depth = io.read_depth(sample / "depth_0001.png").values[:, :180].copy()
    shot = tmp_path / "shot"
    shot.mkdir()
    for number in (1, 2):
        io.write_image(shot / f"color_{number:04d}.png", colour)
        io.write_image(shot / f"depth_{number:04d}.png", depth, 16)
    frame = ["--color", shot / "color_0001.png", "--depth", shot / "depth_0001.png"]
    said = "the frame's aspect, 180x180 (1.000), is not the panel's, 1920x1080 (1.778)"
    panel = lentimux("render", *frame, "-o", tmp_path / "p.png")
    assert panel.returncode == 0 and f"note: {said}" in panel.stderr, panel.stderr
    quilt = lentimux("render", *frame, "--atlas", tmp_path / "q.png")
    assert quilt.returncode == 0 and "aspect" not in quilt.stderr, quilt.stderr
    (written,) = tmp_path.glob("q_qs*a1.png")  # the name carries the frame's aspect
    woven = lentimux("render", "--from-quilt", written, "-o", tmp_path / "w9.png")
    assert woven.returncode == 0, woven.stderr
    assert re.search(
        r"note: the quilt's views' aspect, _qs\w+ \(1\.000\), is not the panel's", woven.stderr
    ), woven.stderr
    wide = lentimux(*_sample_render(sample, tmp_path / "w.png"))
    assert wide.returncode == 0 and "aspect" not in wide.stderr, wide.stderr
    out = tmp_path / "out"
    out.mkdir()
    batch = lentimux(
        "batch", "--color", shot / "color_%04d.png", "--depth", shot / "depth_%04d.png",
        "-o", out / "panel_%04d.png",
    )  # fmt: skip
    assert batch.returncode == 0, batch.stderr
    assert (batch.stdout + batch.stderr).count(said) == 1, "once for the shot"
    files = {
        "color": ("c.png", (shot / "color_0001.png").read_bytes()),
        "depth": ("d.png", (shot / "depth_0001.png").read_bytes()),
    }
    with TestClient(create_app(ServerSettings(profiles_dir=tmp_path / "profiles"))) as client:
        answer = client.post("/v1/render", files=files)
        assert answer.status_code == 200 and said in answer.headers["x-lentimux-notes"]
        atlas = client.post("/v1/render", files=files, data={"output": "atlas"})
        assert atlas.status_code == 200 and "aspect" not in atlas.headers.get(
            "x-lentimux-notes", ""
        )


def test_notes_on_views_the_panel_never_shows_and_quilts_left_empty(
    sample: Path, tmp_path: Path
) -> None:
    frame = ["--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png"]
    # The default lens has nine phases: of 25 views rendered for its panel, 16 go unseen.
    panel = lentimux("render", *frame, "-o", tmp_path / "p.png", "--views", 25)
    assert panel.returncode == 0, panel.stderr
    assert "lens shows 9 of the 25 views" in panel.stderr
    # A quilt alone shows every view; nine views fill the nine phases.
    quilt = lentimux("render", *frame, "--atlas", tmp_path / "q.png", "--views", 25)
    assert quilt.returncode == 0 and "lens shows" not in quilt.stderr, quilt.stderr
    nine = lentimux("render", *frame, "-o", tmp_path / "n.png")
    assert nine.returncode == 0 and "note" not in nine.stderr, nine.stderr
    # A profile's own quilt: set aside when too small for the views, kept when far too large.
    tiled = tmp_path / "tiled.toml"
    tiled.write_text("[panel]\nwidth = 320\nheight = 180\n[atlas]\ncolumns = 5\nrows = 9\n")
    kept = lentimux("render", *frame, "-o", tmp_path / "k.png", "--profile", tiled, "--views", 9)
    assert kept.returncode == 0 and "5x9 quilt is kept for 9 views, so 36" in kept.stderr
    small = lentimux("render", *frame, "-o", tmp_path / "s.png", "--profile", tiled, "--views", 48)
    assert small.returncode == 0 and "holds fewer than 48 views" in small.stderr, small.stderr
    chosen = lentimux(
        "render",
        *frame,
        "-o",
        tmp_path / "c.png",
        "--profile",
        tiled,
        "--views",
        9,
        "--quilt",
        "3x3",
    )
    assert chosen.returncode == 0 and "quilt is kept" not in chosen.stderr
    # Where no quilt is made (eval's views at the frame's size, a 2D+Z image alone), no note.
    scored = lentimux(
        "eval", "--scene", "text", "--size", "96x54", "--profile", tiled, "--views", 9
    )
    assert scored.returncode == 0 and "quilt" not in scored.stderr, scored.stderr
    alone = lentimux(
        "render", *frame, "--2dz", tmp_path / "z.png", "--profile", tiled, "--views", 9
    )
    assert alone.returncode == 0 and "note" not in alone.stderr, alone.stderr


def test_a_panel_too_small_for_its_views_is_the_profiles_to_fix(
    sample: Path, tmp_path: Path
) -> None:
    tiny = tmp_path / "tiny.toml"
    tiny.write_text("[panel]\nwidth = 1\nheight = 1\n")
    frame = ["--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png"]
    done = lentimux("render", *frame, "-o", tmp_path / "t.png", "--profile", tiny)
    assert done.returncode == 2 and "profile tiny: panel 1x1:" in done.stderr, done.stderr
    assert not (tmp_path / "t.png").exists()


def test_depth_settings_are_named_as_they_were_given(sample: Path, tmp_path: Path) -> None:
    frame = ["--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png"]
    metric = ["--depth-kind", "metric"]
    flags = lentimux("render", *frame, "-o", tmp_path / "a.png", *metric, "--near", 10, "--far", 1)
    assert flags.returncode == 2 and "--near: must be less than far" in flags.stderr, flags.stderr
    profile = tmp_path / "metric.toml"
    profile.write_text('[depth]\nkind = "metric"\nnear = 10.0\n')
    mixed = lentimux("render", *frame, "-o", tmp_path / "b.png", "--profile", profile, "--far", 1)
    assert mixed.returncode == 2, mixed.stderr
    assert "profile metric's depth.near: must be less than far" in mixed.stderr


def test_a_bug_prints_its_traceback_and_exits_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import server.cli

    def broken(_args: object) -> int:
        raise ZeroDivisionError("division by zero in the sampler")

    monkeypatch.setattr(server.cli, "cmd_sample", broken)
    assert server.cli.main(["sample", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "in broken" in err
    assert (
        err.rstrip()
        .splitlines()[-1]
        .startswith("lentimux: internal error: ZeroDivisionError: division by zero in the sampler")
    )
    assert not (tmp_path / "out").exists()


def test_each_output_is_written_in_its_formats_encoding(tmp_path: Path) -> None:
    """PNG, TIFF and FFV1 hold sRGB codes, EXR linear light: a linear EXR frame into a
    PNG is written as sRGB, an sRGB PNG frame into an EXR as linear (the oracle: the
    curves of IEC 61966-2-1). A flat frame at the screen plane makes every view, and
    so the panel, its own colour."""
    from renderer.color import linear_to_srgb, srgb_to_linear
    from server.video import read_video_frames

    (tmp_path / "small.toml").write_text("[panel]\nwidth = 320\nheight = 180\n[views]\ncount = 4\n")
    linear_value, srgb_code = 0.2, 128
    io.write_image(tmp_path / "linear_0001.exr", np.full((36, 64, 3), linear_value, np.float32), 32)
    io.write_image(tmp_path / "srgb.png", np.full((36, 64, 3), srgb_code, np.uint8))
    io.write_image(tmp_path / "depth_0001.png", np.full((36, 64), 0.5, np.float32), 16)
    common = ("--depth", tmp_path / "depth_0001.png", "--profile", "small")
    common += ("--profiles-dir", tmp_path)

    from_linear = lentimux(
        "render",
        "--color",
        tmp_path / "linear_0001.exr",
        *common,
        "-o",
        tmp_path / "p.png",
        "--atlas",
        tmp_path / "q.exr",
    )
    assert from_linear.returncode == 0, from_linear.stderr
    panel = io.read_color(tmp_path / "p.png")
    assert panel.dtype == np.uint16
    expected_code = round(float(linear_to_srgb(linear_value)) * 65535)
    assert np.abs(panel.astype(int) - expected_code).max() <= 1
    quilt = io.read_color(next(tmp_path.glob("q_qs*.exr")))  # linear stays linear
    assert np.abs(quilt - linear_value).max() < 1e-3

    from_srgb = lentimux(
        "render",
        "--color",
        tmp_path / "srgb.png",
        *common,
        "-o",
        tmp_path / "p.exr",
        "--atlas",
        tmp_path / "q.png",
    )
    assert from_srgb.returncode == 0, from_srgb.stderr
    linear = io.read_color(tmp_path / "p.exr")
    assert linear.dtype == np.float32
    assert np.abs(linear - float(srgb_to_linear(srgb_code / 255))).max() < 1e-3
    assert np.all(io.read_color(next(tmp_path.glob("q_qs*.png"))) == srgb_code)  # untouched

    shot = lentimux(
        "batch",
        "--color",
        tmp_path / "linear_%04d.exr",
        "--depth",
        tmp_path / "depth_%04d.png",
        *common[2:],
        "-o",
        tmp_path / "shot.mkv",
        "--atlas",
        tmp_path / "atlas_%04d.png",
        "--frames",
        "1",
        "--quiet",
    )
    assert shot.returncode == 0, shot.stderr
    (video_frame,) = read_video_frames(tmp_path / "shot.mkv")  # float frames: a 16-bit video
    assert video_frame.dtype == np.uint16
    assert np.abs(video_frame.astype(int) - expected_code).max() <= 1
    atlas = io.read_color(tmp_path / "atlas_0001.png")
    assert np.abs(atlas.astype(int) - expected_code).max() <= 1


def test_serve_help_lists_every_setting_with_what_it_does() -> None:
    from server.settings import ServerSettings

    shown = lentimux("serve", "--help")
    assert shown.returncode == 0, shown.stderr
    text = " ".join(shown.stdout.split())
    for name, field in ServerSettings.model_fields.items():
        assert f"LENTIMUX_{name.upper()} (" in text, name
        assert field.description, f"{name} has no description to show"
        assert " ".join(field.description.split()) in text, name


def test_a_frame_wider_than_the_gl_textures_is_refused_naming_its_file(tmp_path: Path) -> None:
    color = io.write_image(tmp_path / "wide.png", np.zeros((2, 20000, 3), np.uint8))
    depth = io.write_image(tmp_path / "wide_d.png", np.zeros((2, 20000), np.uint16), 16)
    done = lentimux("render", "--color", color, "--depth", depth, "-o", tmp_path / "p.png")
    assert done.returncode == 2
    assert f"{color}: image of 20000x2 exceeds the GL texture limit of " in done.stderr
    assert not (tmp_path / "p.png").exists()
