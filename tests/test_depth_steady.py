"""Depth steadied over time (renderer/temporal.py) and ``lentimux batch --depth-steady``.

The oracle is the ground-truth scene generator: a still scene whose depth is given
noise frame by frame, and the sample sequence's true parallax motion; for batch, the
numpy filter's depth written as a float EXR and rendered by ``lentimux render``.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_process import lentimux

from renderer import io
from renderer.frame import Frame
from renderer.loading import LoadedFrame, load_frame
from renderer.scenes import make_scene
from renderer.temporal import (
    COLOUR_TOLERANCE,
    SCENE_CUT,
    colour_histogram,
    scene_change,
    scene_window,
    steady_frame,
    steady_nearness,
)
from server.batch import synthetic_frame_arrays

SMALL_PROFILE = "[panel]\nwidth = 320\nheight = 180\n[views]\ncount = 4\n"


# -- the filter ---------------------------------------------------------------------------------


def test_a_neighbour_counts_by_how_far_its_colour_is() -> None:
    # One pixel, two frames: (n + w n') / (1 + w), w = exp(-d^2 / 2 tolerance^2), d the
    # largest of the colour's differences in R, G and B.
    own, other = np.array([[0.2]], np.float32), np.array([[0.8]], np.float32)
    for step in (0.0, 0.01, 0.03, 0.1):
        colours = [np.zeros((1, 1, 3), np.float32), np.full((1, 1, 3), step, np.float32)]
        weight = np.exp(-(step**2) / (2 * COLOUR_TOLERANCE**2))
        steadied = steady_nearness(colours, [own, other], 0)
        assert steadied[0, 0] == pytest.approx((0.2 + weight * 0.8) / (1 + weight), abs=1e-6)
    # The largest of the three channels' differences counts.
    colours = [np.zeros((1, 1, 3), np.float32), np.array([[[0.0, 0.04, 0.01]]], np.float32)]
    weight = np.exp(-(0.04**2) / (2 * COLOUR_TOLERANCE**2))
    assert steady_nearness(colours, [own, other], 0)[0, 0] == pytest.approx(
        (0.2 + weight * 0.8) / (1 + weight), abs=1e-6
    )
    # Integer colours count as code values over their largest code.
    weight = np.exp(-((8 / 255) ** 2) / (2 * COLOUR_TOLERANCE**2))
    pairs: list[list[np.ndarray]] = [
        [np.full((1, 1, 3), 9, np.uint8), np.full((1, 1, 3), 1, np.uint8)],
        [np.full((1, 1, 3), 1, np.uint8), np.full((1, 1, 3), 9, np.uint8)],  # unwrapped
        [np.zeros((1, 1, 3), np.uint16), np.full((1, 1, 3), 8 * 257, np.uint16)],
        [np.zeros((1, 1, 3), np.uint8), np.full((1, 1, 3), 8 * 257, np.uint16)],  # mixed
    ]
    for codes in pairs:
        assert steady_nearness(codes, [own, other], 0)[0, 0] == pytest.approx(
            (0.2 + weight * 0.8) / (1 + weight), abs=1e-6
        ), codes


def test_flickering_depth_of_a_still_scene_comes_back_near_the_truth() -> None:
    sample = make_scene("layers", 240, 135).view_sample(0.0, 24.0, 0.5)
    truth = sample.nearness
    rng = np.random.default_rng(7)
    noisy = [(truth + rng.normal(0.0, 0.02, truth.shape)).astype(np.float32) for _ in range(5)]
    steadied = steady_nearness([sample.color] * 5, noisy, 2)
    error_before = np.sqrt(np.nanmean((noisy[2] - truth) ** 2))
    error_after = np.sqrt(np.nanmean((steadied - truth) ** 2))
    # Five frames of independent noise: sqrt(5) = 2.24 times less.
    assert error_after < error_before / 2.1, (error_before, error_after)


def test_moving_content_keeps_its_own_depth() -> None:
    frames = list(synthetic_frame_arrays(9, 480, 270))  # true parallax: edges move
    colours, truths = [c for c, _ in frames], [n for _, n in frames]
    for centre in (2, 4, 6):
        window = slice(centre - 2, centre + 3)
        steadied = steady_nearness(colours[window], truths[window], 2)
        moved = np.abs(steadied - truths[centre])[np.isfinite(truths[centre])]
        # Measured: 0.01 % to 0.05 % of the pixels by more than 0.05.
        assert np.mean(moved > 0.05) < 0.002, centre
        # Without the colour's say, the moving edges' depth is dragged along.
        blind = steady_nearness(colours[window], truths[window], 2, tolerance=1e3)
        dragged = np.abs(blind - truths[centre])[np.isfinite(truths[centre])]
        assert np.mean(dragged > 0.05) > 10 * np.mean(moved > 0.05) + 0.005, centre


def test_holes_stay_holes_and_lend_nothing() -> None:
    colour = np.zeros((4, 4, 3), np.float32)
    own = np.full((4, 4), 0.5, np.float32)
    own[0, 0] = np.nan
    neighbour = np.full((4, 4), np.nan, np.float32)
    neighbour[1, 1] = 0.9
    steadied = steady_nearness([colour, colour, colour], [neighbour, own, neighbour], 1)
    assert np.isnan(steadied[0, 0])  # unknown in the frame: not made up from others
    assert steadied[1, 1] == pytest.approx((0.5 + 2 * 0.9) / 3)
    mask = np.ones((4, 4), bool)
    mask[0, 0] = mask[1, 1] = False
    assert np.all(steadied[mask] == 0.5)


def test_frames_of_another_size_are_refused() -> None:
    from renderer.errors import InputError

    small, large = np.zeros((2, 2, 3), np.float32), np.zeros((2, 3, 3), np.float32)
    with pytest.raises(InputError, match="a frame of 3x2 among frames of 2x2"):
        steady_nearness([small, large], [np.zeros((2, 2), np.float32)] * 2, 0)


def test_a_scene_cut_ends_the_window() -> None:
    moving = [colour_histogram(c) for c, _ in synthetic_frame_arrays(5, 240, 135)]
    assert max(scene_change(a, b) for a, b in zip(moving, moving[1:], strict=False)) < 0.1
    scenes = {
        name: colour_histogram(make_scene(name, 240, 135).view_sample(0.0, 24.0, 0.5).color)
        for name in ("layers", "smooth", "text")
    }
    for a in scenes:
        for b in scenes:
            if a != b:
                assert scene_change(scenes[a], scenes[b]) > SCENE_CUT, (a, b)
    cut = moving[:3] + [scenes["text"]] * 3
    assert scene_window(cut, 1) == (0, 3)
    assert scene_window(cut, 3) == (3, 6)
    assert scene_window(moving, 2) == (0, 5)


def _disparity_frame(colour: np.ndarray, shift: np.ndarray) -> LoadedFrame:
    """A frame as renderer.loading makes one of a disparity map of ``shift`` pixels."""
    largest = float(np.abs(shift).max())
    if shift.min() < 0:
        nearness, disparity, convergence = shift / (2 * largest) + 0.5, 2 * largest, 0.5
    else:
        nearness, disparity, convergence = shift / largest, largest, 0.0
    return LoadedFrame(Frame(colour, nearness.astype(np.float32)), disparity, convergence)


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_disparity_maps_are_steadied_in_pixels_of_shift(signed: bool) -> None:
    # Each map carries its own D: the shifts are averaged, and the frame gets the D of
    # the steadied shifts' largest.
    colour = np.zeros((2, 3, 3), np.float32)
    shifts = [np.array([[4.0, 2.0, 1.0]] * 2), np.array([[2.0, 2.0, 3.0]] * 2)]
    if signed:
        shifts = [shift - 2.5 for shift in shifts]
    window = [_disparity_frame(colour, shift) for shift in shifts]
    steadied = steady_frame(window, 0)
    assert steadied.max_disparity is not None and steadied.convergence is not None
    shift = steadied.max_disparity * (steadied.frame.nearness - steadied.convergence)
    np.testing.assert_allclose(shift, (shifts[0] + shifts[1]) / 2, atol=1e-5)
    assert steadied.frame.nearness.min() >= 0.0 and steadied.frame.nearness.max() <= 1.0
    assert steadied.convergence == (0.5 if signed else 0.0)


def test_a_background_layer_is_steadied_by_its_own_colours() -> None:
    still, moved = np.zeros((1, 2, 3), np.float32), np.ones((1, 2, 3), np.float32)
    depth = [np.array([[0.2, 0.2]], np.float32), np.array([[0.6, 0.6]], np.float32)]
    frames = [
        LoadedFrame(Frame(still, depth[0], moved, depth[0])),
        # The picture moved (other colours), its background layer held still.
        LoadedFrame(Frame(moved, depth[1], moved, depth[1])),
    ]
    steadied = steady_frame(frames, 0).frame
    np.testing.assert_allclose(steadied.nearness, depth[0], atol=1e-6)
    assert steadied.background_nearness is not None
    np.testing.assert_allclose(steadied.background_nearness, 0.4, atol=1e-6)


# -- lentimux batch --depth-steady ---------------------------------------------------------------


@pytest.fixture(scope="module")
def flicker(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The sample shot's colours with its depth flickering frame by frame (16-bit PNG)."""
    directory = tmp_path_factory.mktemp("flicker")
    done = lentimux("sample", "--frames", 6, "--size", "160x90", directory)
    assert done.returncode == 0, done.stderr
    rng = np.random.default_rng(3)
    for number in range(1, 7):
        path = directory / f"depth_{number:04d}.png"
        depth = io.read_depth(path).values.astype(np.float64)
        shaken = depth + rng.normal(0.0, 600.0) + rng.normal(0.0, 300.0, depth.shape)
        io.write_image(path, np.clip(np.round(shaken), 0, 65535).astype(np.uint16))
    (directory / "small.toml").write_text(SMALL_PROFILE)
    return directory


def _steady_batch(shot: Path, out: Path, *extra: object) -> tuple[int, str]:
    done = lentimux(
        "batch",
        "--color",
        shot / "color_%04d.png",
        "--depth",
        shot / "depth_%04d.png",
        "-o",
        out / "panel_%04d.png",
        "--profile",
        shot / "small.toml",
        *extra,
    )
    return done.returncode, done.stderr


def _job(shot: Path, out: Path, **fields: Any) -> Any:
    """A batch job, in Python, of a shot (its small profile) into panels in ``out``."""
    from server import batch

    out.mkdir(exist_ok=True)
    return batch.BatchJob(
        color=str(shot / "color_%04d.png"),
        depth=str(shot / "depth_%04d.png"),
        panel=str(out / "p_%04d.png"),
        options=batch.RenderOptions(profile=str(shot / "small.toml")),
        **fields,
    )


def _summary(stderr: str) -> str:
    return next(line for line in stderr.splitlines() if " done, " in line)


def _rendered_steadied(shot: Path, window: list[int], frame: int, out: Path) -> bytes:
    """The oracle: frame ``frame`` steadied by the numpy filter over the frames
    ``window`` (numbers, in order), its depth written as a float EXR and rendered by
    ``lentimux render``: the panel's bytes."""
    loaded = [load_frame(shot / f"color_{n:04d}.png", shot / f"depth_{n:04d}.png") for n in window]
    steadied = steady_frame(loaded, window.index(frame))
    exr = out / f"steady_{frame}.exr"
    io.write_image(exr, steadied.frame.nearness, 32)
    alone = lentimux(
        "render",
        "--color",
        shot / f"color_{frame:04d}.png",
        "--depth",
        exr,
        "--profile",
        shot / "small.toml",
        "-o",
        out / f"alone_{frame}.png",
    )
    assert alone.returncode == 0, alone.stderr
    return (out / f"alone_{frame}.png").read_bytes()


def test_batch_renders_the_filters_depth(flicker: Path, tmp_path: Path) -> None:
    code, stderr = _steady_batch(flicker, tmp_path, "--depth-steady", 2)
    assert code == 0, stderr
    for frame, window in ((1, [1, 2, 3]), (4, [2, 3, 4, 5, 6])):
        batch_panel = (tmp_path / f"panel_{frame:04d}.png").read_bytes()
        assert batch_panel == _rendered_steadied(flicker, window, frame, tmp_path), frame
    # The depth was steadied: not the panel of the frame's own flickering depth.
    plain = tmp_path / "plain"
    plain.mkdir()
    code, stderr = _steady_batch(flicker, plain, "--frames", 4)
    assert code == 0, stderr
    assert (plain / "panel_0004.png").read_bytes() != (tmp_path / "panel_0004.png").read_bytes()


def test_neighbours_are_the_frames_before_and_after_in_the_shot(
    flicker: Path, tmp_path: Path
) -> None:
    # Numbered in tens, or with a frame missing: the frames next in the shot.
    shot = tmp_path / "shot"
    shot.mkdir()
    for number in range(1, 7):
        for kind in ("color", "depth"):
            shutil.copyfile(
                flicker / f"{kind}_{number:04d}.png", shot / f"{kind}_{10 * number:04d}.png"
            )
    (shot / "depth_0030.png").unlink()  # frame 30 lacks its depth: no neighbour
    shutil.copyfile(flicker / "small.toml", shot / "small.toml")
    code, stderr = _steady_batch(shot, shot, "--depth-steady", 1, "--frames", "20,40")
    assert code == 0, stderr
    assert (
        _rendered_steadied(shot, [10, 20, 40], 20, tmp_path)
        == (shot / "panel_0020.png").read_bytes()
    )
    assert (
        _rendered_steadied(shot, [20, 40, 50], 40, tmp_path)
        == (shot / "panel_0040.png").read_bytes()
    )


def test_neighbours_are_the_shots_and_a_changed_one_redoes_its_window(
    flicker: Path, tmp_path: Path
) -> None:
    shot = tmp_path / "shot"
    shutil.copytree(flicker, shot)
    whole, part = tmp_path / "whole", tmp_path / "part"
    for out, extra in ((whole, ()), (part, ("--frames", "3-4"))):
        out.mkdir()
        code, stderr = _steady_batch(shot, out, "--depth-steady", 2, *extra)
        assert code == 0, stderr
    for frame in (3, 4):  # frames outside --frames steady them as in the whole shot
        name = f"panel_{frame:04d}.png"
        assert (part / name).read_bytes() == (whole / name).read_bytes(), frame
    manifest = (whole / "lentimux-manifest.json").read_text()
    assert '"depth of frame 6"' in manifest
    # Frame 6's depth re-exported: the frames it steadies, 4 to 6, are done again.
    depth = shot / "depth_0006.png"
    depth.write_bytes(depth.read_bytes())
    code, stderr = _steady_batch(shot, whole, "--depth-steady", 2)
    assert code == 0, stderr
    assert _summary(stderr).startswith("batch: 3 done, 3 skipped, 0 failed")
    told = f"3 frames of this run were done from inputs that changed since ({depth})"
    assert told in stderr, stderr
    # Another reach is another job, said so.
    code, stderr = _steady_batch(shot, whole, "--depth-steady", 1)
    assert code == 0, stderr
    assert "changed: depth_steady" in stderr and "batch: 6 done" in _summary(stderr)
    code, stderr = _steady_batch(shot, whole)
    assert code == 0, stderr
    assert "changed: depth_steady" in stderr and "batch: 6 done" in _summary(stderr)
    # Without steadying, a frame's own inputs: named as well.
    for name in ("depth_0002.png", "color_0005.png"):
        (shot / name).write_bytes((shot / name).read_bytes())
    code, stderr = _steady_batch(shot, whole)
    assert code == 0 and _summary(stderr).startswith("batch: 2 done, 4 skipped"), stderr
    told = "2 frames of this run were done from inputs that changed since "
    assert told + f"({shot}/depth_0002.png, {shot}/color_0005.png): they are rendered" in stderr


def test_no_depth_crosses_a_scene_cut(tmp_path: Path) -> None:
    shot, text_only = tmp_path / "shot", tmp_path / "text"
    shot.mkdir()
    text_only.mkdir()
    positions = [("layers", -0.2), ("layers", -0.1), ("layers", 0.0), ("text", 0.0), ("text", 0.1)]
    for number, (name, s) in enumerate(positions, start=1):
        sample = make_scene(name, 160, 90).view_sample(s, 24.0, 0.5)
        nearness = np.nan_to_num(sample.nearness) + 0.01 * (-1) ** number  # a flicker
        for folder in (shot, text_only) if name == "text" else (shot,):
            io.write_image(folder / f"color_{number:04d}.png", sample.color, 8, srgb=True)
            io.write_image(folder / f"depth_{number:04d}.png", np.clip(nearness, 0, 1), 16)
    for folder in (shot, text_only):
        (folder / "small.toml").write_text(SMALL_PROFILE)
        code, stderr = _steady_batch(folder, folder, "--depth-steady", 2)
        assert code == 0, stderr
        if folder == shot:
            cut = "batch: note: a scene cut between frames 3 and 4: depth is steadied"
            assert stderr.count(cut) == 1, stderr
    for frame in (4, 5):  # as in the shot of the second scene alone
        name = f"panel_{frame:04d}.png"
        assert (shot / name).read_bytes() == (text_only / name).read_bytes(), frame


def test_a_bad_neighbour_fails_alone_and_steadies_nothing(flicker: Path, tmp_path: Path) -> None:
    shot = tmp_path / "shot"
    shutil.copytree(flicker, shot)
    good = (shot / "depth_0003.png").read_bytes()
    (shot / "depth_0003.png").write_bytes(b"not a png")
    for run in range(2):  # and a rerun: the same files, the same frames done
        code, stderr = _steady_batch(shot, shot, "--depth-steady", 1, "--on-error", "skip")
        assert code != 0 and "failed frames: 3" in stderr, stderr
        assert "changed since" not in stderr, stderr
        done = "batch: 5 done, 0 skipped, 1 failed" if run == 0 else "batch: 0 done, 5 skipped"
        assert _summary(stderr).startswith(done), stderr
    for frame, window in ((2, [1, 2]), (4, [4, 5])):  # steadied by their other neighbour
        panel = (shot / f"panel_{frame:04d}.png").read_bytes()
        assert panel == _rendered_steadied(shot, window, frame, tmp_path), frame
    # Outside the run, a neighbour unread is told of (it fails no frame).
    outside = tmp_path / "outside"
    outside.mkdir()
    code, stderr = _steady_batch(shot, outside, "--depth-steady", 2, "--frames", "1-2,4")
    assert code == 0, stderr
    told = f"frame 3, outside this run, cannot be read ({shot}/depth_0003.png: "
    assert stderr.count(told) == 1 and "the frames near it are steadied without it" in stderr
    # Mended, it steadies its neighbours: they are rendered again, and it named.
    (shot / "depth_0003.png").write_bytes(good)
    code, stderr = _steady_batch(shot, shot, "--depth-steady", 1)
    assert code == 0 and _summary(stderr).startswith("batch: 3 done, 3 skipped"), stderr
    assert f"were done from inputs that changed since ({shot}/depth_0003.png)" in stderr


def test_a_2dz_video_is_steadied_as_its_frames_are(flicker: Path, tmp_path: Path) -> None:
    from server.video import LosslessVideoWriter

    images, video = tmp_path / "packed", tmp_path / "in.mkv"
    images.mkdir()
    writer = LosslessVideoWriter(video)
    for number in range(1, 6):
        color = io.read_color(flicker / f"color_{number:04d}.png")
        depth = np.round(io.read_color(flicker / f"depth_{number:04d}.png") / 257.0)
        packed = np.concatenate([color, depth.astype(np.uint8)], axis=1)
        writer.write(packed)
        io.write_image(images / f"packed_{number:04d}.png", packed)
    writer.finish()
    runs = {}
    for label, source in (("from_images", images / "packed_%04d.png"), ("from_video", video)):
        out = tmp_path / label
        out.mkdir()
        done = lentimux(
            "batch",
            "--packed",
            source,
            "--packed-halves",
            "full",
            "-o",
            out / "panel_%04d.png",
            "--profile",
            flicker / "small.toml",
            "--depth-steady",
            2,
            "--frames",
            "2-4",
            "--quiet",
        )
        assert done.returncode == 0, done.stderr
        runs[label] = [(out / f"panel_{n:04d}.png").read_bytes() for n in (2, 3, 4)]
    assert runs["from_video"] == runs["from_images"]


def test_depth_steady_bounds_and_the_job_file(flicker: Path, tmp_path: Path) -> None:
    for reach in (-1, 13):
        code, stderr = _steady_batch(flicker, tmp_path, "--depth-steady", reach)
        told = f"--depth-steady: {reach} is not a number of frames either side from 0 (off) to 12"
        assert code == 2 and told in stderr, stderr
    job = tmp_path / "job.toml"
    job.write_text(
        f'color = "{flicker}/color_%04d.png"\ndepth = "{flicker}/depth_%04d.png"\n'
        f'output = "{tmp_path}/panel_%04d.png"\nprofile = "{flicker}/small.toml"\n'
        "depth_steady = 1\nquiet = true\n"
    )
    done = lentimux("batch", job)
    assert done.returncode == 0, done.stderr
    code, stderr = _steady_batch(flicker, tmp_path, "--depth-steady", 1)
    assert code == 0 and _summary(stderr).startswith("batch: 0 done, 6 skipped"), stderr
    job.write_text(job.read_text().replace("depth_steady = 1", 'depth_steady = "1"'))
    refused = lentimux("batch", job)
    assert refused.returncode == 2 and "depth_steady" in refused.stderr, refused.stderr
    from renderer.errors import InputError
    from server import batch

    for odd in (2.5, True):  # a job built in Python is checked as a job file is
        unchecked = _job(flicker, tmp_path, depth_steady=odd)
        with pytest.raises(InputError, match=f"depth_steady: {odd} is not a number of frames"):
            batch.run_batch(unchecked, quiet=True, log=lambda message: None)
    render = lentimux("render", "--depth-steady", 1)
    assert (
        render.returncode == 2
        and "--depth-steady is a flag of batch, not of render" in render.stderr
    ), render.stderr


def test_a_file_replaced_during_the_run_renders_every_frame_it_steadied_again(
    flicker: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Frame 4 is read once, as frame 2's neighbour, and its pixels steady frames 2 to
    # 6. Re-exported after frame 2's read, each of those is recorded with the file it
    # was rendered from, not the one there when its own turn came: the next run
    # renders all of them again, and the shot ends as a fresh run of it.
    from server import batch

    source = tmp_path / "source"
    shutil.copytree(flicker, source)
    real_read = batch._Reader.__call__

    def read_then_replace(self: batch._Reader, inputs: batch.FrameInputs) -> object:
        loaded = real_read(self, inputs)
        if inputs.frame == 2:
            replacement = source / "new.png"
            shutil.copyfile(source / "color_0001.png", replacement)
            os.replace(replacement, source / "color_0004.png")
        return loaded

    def job(out: Path) -> batch.BatchJob:
        out.mkdir(exist_ok=True)
        return _job(source, out, depth_steady=2, readers=1)

    monkeypatch.setattr(batch._Reader, "__call__", read_then_replace)
    first = batch.run_batch(job(tmp_path / "out"), quiet=True, log=lambda message: None)
    assert sorted(first.done) == [1, 2, 3, 4, 5, 6]
    monkeypatch.setattr(batch._Reader, "__call__", real_read)
    again = batch.run_batch(job(tmp_path / "out"), quiet=True, log=lambda message: None)
    assert sorted(again.done) == [2, 3, 4, 5, 6] and again.skipped == [1]
    fresh = batch.run_batch(job(tmp_path / "fresh"), quiet=True, log=lambda message: None)
    assert sorted(fresh.done) == [1, 2, 3, 4, 5, 6]
    for frame in range(1, 7):
        name = f"p_{frame:04d}.png"
        assert (tmp_path / "out" / name).read_bytes() == (tmp_path / "fresh" / name).read_bytes()


def test_a_rerun_looks_at_each_input_file_once(
    flicker: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Each file is a neighbour of 2N frames: deciding what is done looks at it once,
    # not once for each frame it steadies (a long shot on network storage).
    from collections import Counter

    from server import batch

    job = _job(flicker, tmp_path, depth_steady=3)
    assert sorted(batch.run_batch(job, quiet=True, log=lambda message: None).done) == [*range(1, 7)]
    looked: Counter[Path] = Counter()
    real_signature = batch._file_signature

    def counted(path: Path) -> list[int] | None:
        looked[Path(path)] += 1
        return real_signature(path)

    monkeypatch.setattr(batch, "_file_signature", counted)
    again = batch.run_batch(job, quiet=True, log=lambda message: None)
    assert sorted(again.skipped) == [*range(1, 7)] and not again.done, again
    inputs = {path: count for path, count in looked.items() if path.parent == flicker}
    assert len(inputs) == 12 and set(inputs.values()) == {1}, inputs
