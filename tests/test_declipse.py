"""Declipse input: four quadrants (image, depth / background image, background depth),
read from files, the command line and HTTP, and used to fill disocclusions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from cli_process import lentimux
from fastapi.testclient import TestClient

from renderer import io
from renderer.errors import InputError
from renderer.loading import load_frame
from server.app import create_app
from server.settings import ServerSettings


def _declipse(path: Path, height: int = 24, width: int = 32) -> dict[str, np.ndarray]:
    """Write a Declipse PNG with distinct quadrants; return what each quadrant holds."""
    rng = np.random.default_rng(7)
    layers = {
        "color": rng.integers(0, 256, (height, width, 3), dtype=np.uint8),
        "depth": rng.integers(0, 256, (height, width), dtype=np.uint8),
        "background_color": rng.integers(0, 256, (height, width, 3), dtype=np.uint8),
        "background_depth": rng.integers(0, 256, (height, width), dtype=np.uint8),
    }
    # The background is what lies behind the picture: never nearer than its surface.
    layers["background_depth"] = np.minimum(layers["background_depth"], layers["depth"])
    grey = {
        name: np.repeat(layers[name][..., None], 3, axis=2)
        for name in ("depth", "background_depth")
    }
    top = np.concatenate([layers["color"], grey["depth"]], axis=1)
    bottom = np.concatenate([layers["background_color"], grey["background_depth"]], axis=1)
    io.write_image(path, np.concatenate([top, bottom], axis=0))
    return layers


def test_quadrants_are_read_in_the_specified_order(tmp_path: Path) -> None:
    expected = _declipse(tmp_path / "frame.png")
    frame = load_frame(declipse=tmp_path / "frame.png", packed_halves="full").frame
    assert frame.has_background
    np.testing.assert_array_equal(frame.color, expected["color"])
    np.testing.assert_array_equal(frame.background_color, expected["background_color"])
    # Nearness (the default kind): the 8-bit code over 255, white = near.
    np.testing.assert_allclose(frame.nearness, expected["depth"] / 255.0, atol=1e-6)
    np.testing.assert_allclose(
        frame.background_nearness, expected["background_depth"] / 255.0, atol=1e-6
    )
    # Squeezed (the default): each quadrant is the whole picture at half its width
    # and half its height, scaled back to the frame's size pixel for pixel.
    whole = load_frame(declipse=tmp_path / "frame.png").frame
    assert whole.color.shape == (48, 64, 3) and whole.background_nearness is not None
    for rows in (slice(0, None, 2), slice(1, None, 2)):
        for columns in (slice(0, None, 2), slice(1, None, 2)):
            np.testing.assert_array_equal(whole.color[rows, columns], frame.color)
            np.testing.assert_allclose(
                whole.background_nearness[rows, columns], frame.background_nearness
            )


def test_a_declipse_frame_with_odd_height_is_refused(tmp_path: Path) -> None:
    io.write_image(tmp_path / "odd.png", np.zeros((25, 64, 3), np.uint8))
    with pytest.raises(InputError, match="odd.png: Declipse frame has odd height 25"):
        load_frame(declipse=tmp_path / "odd.png")


def test_a_declipse_frame_in_colour_is_told_as_declipse(tmp_path: Path) -> None:
    colourful = np.random.default_rng(1).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    io.write_image(tmp_path / "views.png", colourful)
    with pytest.raises(
        InputError, match="a depth quadrant .right. is in colour, not grey: a Declipse"
    ):
        load_frame(declipse=tmp_path / "views.png")
    with pytest.raises(InputError, match="the depth half .right. is in colour, not grey: 2D.Z"):
        load_frame(packed=tmp_path / "views.png")


def test_declipse_goes_alone(tmp_path: Path) -> None:
    _declipse(tmp_path / "frame.png")
    with pytest.raises(InputError, match="--declipse alone"):
        load_frame(packed=tmp_path / "frame.png", declipse=tmp_path / "frame.png")


def test_render_a_declipse_frame_from_the_command_line(tmp_path: Path) -> None:
    _declipse(tmp_path / "frame.png")
    done = lentimux(
        "render",
        "--declipse",
        tmp_path / "frame.png",
        "--views",
        4,
        "--atlas",
        tmp_path / "quilt.png",
    )
    assert done.returncode == 0, done.stderr
    written = list(tmp_path.glob("quilt_qs*.png"))
    assert len(written) == 1
    assert io.read_color(written[0]).std() > 0
    # The 64x48 frame is a 64x48 picture: its views keep that aspect (4:3).
    assert written[0].name.endswith("a1.3333.png"), written[0].name


def test_http_takes_a_declipse_field(tmp_path: Path) -> None:
    _declipse(tmp_path / "frame.png")
    data = (tmp_path / "frame.png").read_bytes()
    with TestClient(create_app(ServerSettings(profiles_dir=tmp_path / "profiles"))) as client:
        answer = client.post(
            "/v1/render",
            files={"declipse": ("f.png", data)},
            data={"output": "atlas", "views": "4"},
        )
        assert answer.status_code == 200, answer.text
        both = client.post(
            "/v1/render", files={"declipse": ("f.png", data), "packed": ("f.png", data)}
        )
        assert both.status_code == 400
        assert "one of packed, declipse" in both.json()["detail"]


def test_batch_converts_a_declipse_sequence(tmp_path: Path) -> None:
    for frame in (1, 2):
        _declipse(tmp_path / f"frame_{frame:04d}.png")
    (tmp_path / "out").mkdir()

    done = lentimux(
        "batch",
        "--declipse",
        tmp_path / "frame_%04d.png",
        "-o",
        tmp_path / "out/panel_%04d.png",
        "--views",
        4,
        "--quiet",
    )
    assert done.returncode == 0, done.stderr
    alone = lentimux(
        "render", "--declipse", tmp_path / "frame_0002.png", "--views", 4, "-o", tmp_path / "p.png"
    )
    assert alone.returncode == 0, alone.stderr
    assert (tmp_path / "out/panel_0002.png").read_bytes() == (tmp_path / "p.png").read_bytes()
    both = lentimux(
        "batch",
        "--declipse",
        tmp_path / "frame_%04d.png",
        "--packed",
        tmp_path / "x_%04d.png",
        "-o",
        tmp_path / "o_%04d.png",
    )
    assert both.returncode == 2
    assert "--packed or --declipse alone" in both.stderr


def test_a_method_that_reads_no_background_layer_says_so(tmp_path: Path) -> None:
    image = tmp_path / "frame.png"
    _declipse(image)
    done = lentimux("render", "--declipse", image, "--method", "mrt", "-o", tmp_path / "p.png")
    assert done.returncode == 0, done.stderr
    assert "note: the background layer is not used by method mrt" in done.stderr
    used = lentimux("render", "--declipse", image, "-o", tmp_path / "q.png")
    assert used.returncode == 0 and "background layer" not in used.stderr, used.stderr


def test_a_plain_2dz_frame_given_as_declipse_is_noted(tmp_path: Path) -> None:
    # A 2D+Z frame of a floor coming nearer down the picture: read as Declipse, its
    # bottom half is taken for the background, nearer than the top half it stands behind.
    height, width = 48, 32
    rng = np.random.default_rng(3)
    color = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    floor = np.repeat(np.linspace(0, 255, height).astype(np.uint8)[:, None], width, axis=1)
    image = tmp_path / "plain_2dz.png"
    io.write_image(image, np.concatenate([color, np.repeat(floor[..., None], 3, 2)], axis=1))
    note = "the background layer lies in front of the picture over more than 25% of it"

    done = lentimux("render", "--declipse", image, "--views", 4, "-o", tmp_path / "p.png")
    assert done.returncode == 0, done.stderr
    assert f"note: {note}" in done.stderr and "(--packed)?" in done.stderr
    as_packed = lentimux("render", "--packed", image, "--views", 4, "-o", tmp_path / "q.png")
    assert as_packed.returncode == 0 and "background layer" not in as_packed.stderr
    with TestClient(create_app(ServerSettings(profiles_dir=tmp_path / "profiles"))) as client:
        answer = client.post(
            "/v1/render", files={"declipse": ("f.png", image.read_bytes())}, data={"views": "4"}
        )
        assert answer.status_code == 200, answer.text
        assert note in answer.headers["x-lentimux-notes"]
        assert "(packed)?" in answer.headers["x-lentimux-notes"]
    for frame in (1, 2, 3):
        (tmp_path / f"f_{frame:04d}.png").write_bytes(image.read_bytes())
    batch = lentimux(
        "batch",
        "--declipse",
        tmp_path / "f_%04d.png",
        "-o",
        tmp_path / "o_%04d.png",
        "--views",
        4,
        "--quiet",
    )
    assert batch.returncode == 0, batch.stderr
    # Told once, for the first frame that shows it, not once a frame.
    assert batch.stderr.count(note) == 1 and f"frame 1: {note}" in batch.stderr


@pytest.mark.parametrize("scene_name", ["layers", "text"])
def test_a_real_declipse_frame_has_its_background_behind(tmp_path: Path, scene_name: str) -> None:
    # The scene's own background layer, as a Declipse frame: no pixel of it in front.
    from renderer.loading import background_in_front_share
    from renderer.scenes import make_scene

    scene = make_scene(scene_name, 64, 36)
    color, nearness = scene.frame()
    behind_color, behind_nearness = scene.behind_top_layer().frame()
    grey = [np.repeat(n[..., None], 3, axis=2) for n in (nearness, behind_nearness)]
    top = np.concatenate([color, grey[0]], axis=1)
    bottom = np.concatenate([behind_color, grey[1]], axis=1)
    io.write_image(tmp_path / "frame.png", np.concatenate([top, bottom], axis=0), 16)
    frame = load_frame(declipse=tmp_path / "frame.png", packed_halves="full").frame
    assert background_in_front_share(frame) == 0.0
    done = lentimux(
        "render", "--declipse", tmp_path / "frame.png", "--views", 4, "-o", tmp_path / "p.png"
    )
    assert done.returncode == 0 and "note:" not in done.stderr, done.stderr


def test_a_background_in_front_counts_past_its_margin_and_its_share() -> None:
    from renderer.frame import Frame
    from renderer.loading import BACKGROUND_IN_FRONT_MARGIN, LoadedFrame, background_in_front_share
    from server.options import background_in_front_note

    color = np.zeros((10, 10, 3), np.float32)
    nearness = np.full((10, 10), 0.5, np.float32)

    def share(ahead: np.ndarray) -> float:
        frame = Frame(color, nearness, color, (nearness + ahead).astype(np.float32))
        return background_in_front_share(frame)

    # Within the margin (rounding, noise): not in front, however much of the picture.
    assert share(np.full((10, 10), 0.9 * BACKGROUND_IN_FRONT_MARGIN)) == 0.0
    ahead = np.zeros((10, 10))
    ahead.flat[:24] = 0.2
    assert share(ahead) == pytest.approx(0.24)
    ahead.flat[:26] = 0.2
    assert share(ahead) == pytest.approx(0.26)
    # The note from a quarter on: 24 % is told nothing, 26 % is.
    for count, told in ((24, False), (26, True)):
        ahead = np.zeros((10, 10))
        ahead.flat[:count] = 0.2
        frame = Frame(color, nearness, color, (nearness + ahead).astype(np.float32))
        assert (background_in_front_note(LoadedFrame(frame)) is not None) == told
