"""Display formats from the command line and over HTTP: Looking Glass import, quilts in,
WOWvx 2D+Z out and in, calibration patterns, the simulated viewer."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from cli_process import lentimux
from fastapi.testclient import TestClient

from renderer import io
from renderer.depth import DepthImage
from renderer.errors import InputError
from renderer.loading import LoadedFrame, frame_from_arrays
from renderer.patterns import view_colours
from renderer.profiles import load_profile
from renderer.wowvx import Header, pack_2dz, read_header, write_header
from server.app import create_app
from server.options import RenderOptions
from server.settings import ServerSettings

VISUAL_JSON = {
    "configVersion": "1.0",
    "serial": "LKG-TEST1",
    "pitch": {"value": 50.0693473815918},
    "slope": {"value": -7.521984100341797},
    "center": {"value": 0.07635253667831421},
    "fringe": {"value": 0.0},
    "viewCone": {"value": 40.0},
    "invView": {"value": 1.0},
    "verticalAngle": {"value": 0.0},
    "DPI": {"value": 283.0},
    "screenW": {"value": 480.0},
    "screenH": {"value": 270.0},
    "flipImageX": {"value": 0.0},
    "flipImageY": {"value": 0.0},
    "flipSubp": {"value": 0.0},
}


def test_import_a_looking_glass_calibration(tmp_path: Path) -> None:
    (tmp_path / "visual.json").write_text(json.dumps(VISUAL_JSON))
    done = lentimux(
        "profiles", "import", tmp_path / "visual.json", "--profiles-dir", tmp_path / "p"
    )
    assert done.returncode == 0, done.stderr
    profile = load_profile("lkg-test1", tmp_path / "p")
    assert (profile.panel.width, profile.views.count, profile.atlas.columns) == (480, 45, 5)
    assert profile.lens.invert_views
    # Its 5x9 quilt holds its 45 views exactly: kept, as Looking Glass software expects.
    from renderer.atlas import panel_layout

    assert profile.with_views(45).atlas == profile.atlas
    layout = panel_layout(profile, 45, profile.panel.width / profile.panel.height)
    assert (layout.columns, layout.rows) == (5, 9)
    assert profile.with_views(46).atlas.columns is None  # one view more: set aside
    broken = dict(VISUAL_JSON)
    del broken["DPI"]
    (tmp_path / "broken.json").write_text(json.dumps(broken))
    refused = lentimux(
        "profiles", "import", tmp_path / "broken.json", "--profiles-dir", tmp_path / "p"
    )
    assert refused.returncode == 2 and "DPI" in refused.stderr
    # A name that differs only in case would be the same file on a case-insensitive disk.
    twin = lentimux(
        "profiles",
        "import",
        tmp_path / "visual.json",
        "--profiles-dir",
        tmp_path / "p",
        "--name",
        "LKG-Test1",
    )
    assert twin.returncode == 2 and "profile 'lkg-test1' exists" in twin.stderr, twin.stderr
    word = lentimux(
        "profiles", "import", tmp_path / "visual.json", "--profiles-dir", tmp_path / "p",
        "--name", "import",
    )  # fmt: skip
    assert word.returncode == 2 and "`lentimux profiles import`" in word.stderr, word.stderr
    assert not (tmp_path / "p" / "import.toml").exists()
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == ["lkg-test1.toml"]


def test_patterns_simulate_back_to_their_view(tmp_path: Path) -> None:
    done = lentimux(
        "pattern", "views", "--profile", "alioscopy-8view", "-o", tmp_path / "views.png"
    )
    assert done.returncode == 0, done.stderr
    colours = view_colours(8)
    for view in (0, 5):
        seen = lentimux(
            "simulate",
            tmp_path / "views.png",
            "--profile",
            "alioscopy-8view",
            "--view",
            view + 0.5,
            "-o",
            tmp_path / f"seen{view}.png",
        )
        assert seen.returncode == 0, seen.stderr
        image = io.read_color(tmp_path / f"seen{view}.png").astype(np.float64) / 255.0
        corner = image[20:80, 20:200].reshape(-1, 3)  # away from the view number
        np.testing.assert_allclose(np.median(corner, axis=0), colours[view], atol=2 / 255)
    single = lentimux("pattern", "single", "--view", 3, "-o", tmp_path / "single.png")
    assert single.returncode == 0
    # Lit exactly at the subpixels whose lens shows view 3 (the numpy weave's formula).
    from renderer.profiles import load_profile
    from renderer.weave import LensGeometry, nearest_views, view_positions

    geometry = LensGeometry.from_profile(load_profile("default"))
    shown = nearest_views(view_positions(geometry), geometry.views, geometry.invert)
    lit = io.read_color(tmp_path / "single.png")
    np.testing.assert_array_equal(lit, np.where(shown == 3, 255, 0).astype(np.uint8))
    bad = lentimux("pattern", "single", "--view", 99, "-o", tmp_path / "x.png")
    assert bad.returncode == 2
    ignored = lentimux("pattern", "ramp", "--view", 3, "-o", tmp_path / "ramp.png")
    assert (
        ignored.returncode == 0 and "note: --view has no effect with pattern ramp" in ignored.stderr
    )
    nearest = (
        "simulate",
        tmp_path / "views.png",
        "--view",
        1,
        "--width",
        2,
        "-o",
        tmp_path / "s.png",
    )
    told = lentimux(*nearest)
    assert (
        told.returncode == 0 and "note: --width has no effect with --kernel nearest" in told.stderr
    )


def test_pattern_and_simulate_take_the_view_count_of_the_panel(tmp_path: Path) -> None:
    """A panel woven for 5 views (render --views 5) is patterned and simulated with
    --views 5: each view of the 5-view pattern comes back as its colour."""
    done = lentimux(
        "pattern", "views", "--views", 5, "--profile", "alioscopy-8view", "-o", tmp_path / "v5.png"
    )
    assert done.returncode == 0, done.stderr
    assert "note:" not in done.stderr  # the 8-phase lens shows all 5
    colours = view_colours(5)
    for view in (0, 4):
        simulated = ("simulate", tmp_path / "v5.png", "--profile", "alioscopy-8view")
        seen = lentimux(*simulated, "--views", 5, "--view", view + 0.5, "-o", tmp_path / "s.png")
        assert seen.returncode == 0, seen.stderr
        image = io.read_color(tmp_path / "s.png").astype(np.float64) / 255.0
        corner = image[20:80, 20:200].reshape(-1, 3)
        np.testing.assert_allclose(np.median(corner, axis=0), colours[view], atol=2 / 255)
    # A view the lens never shows: said for the pattern, refused for simulate.
    black = lentimux("pattern", "single", "--views", 25, "--view", 0, "-o", tmp_path / "b.png")
    assert black.returncode == 0, black.stderr
    assert "note: profile default's lens shows 9 of the 25 views" in black.stderr
    assert (
        "note: profile default's lens never shows view 0 of 25: the panel is black" in black.stderr
    )
    assert not io.read_color(tmp_path / "b.png").any()
    refused = lentimux(
        "simulate", tmp_path / "b.png", "--views", 25, "--view", 0.5, "-o", tmp_path / "n.png"
    )
    assert refused.returncode == 2 and not (tmp_path / "n.png").exists()
    assert "--view 0.5: profile default's lens never shows view 0 of 25" in refused.stderr
    # It says which it shows, and the closest of them, as a --view that simulate takes.
    listed = re.search(r"it shows views ([0-9, ]+) \(--view ([0-9.]+), the centre", refused.stderr)
    assert listed, refused.stderr
    shown = [int(view) for view in listed[1].split(", ")]
    assert len(shown) == 9 and 0 not in shown and float(listed[2]) - 0.5 in shown, shown
    taken = lentimux(
        "simulate", tmp_path / "b.png", "--views", 25, "--view", listed[2], "-o", tmp_path / "n.png"
    )
    assert taken.returncode == 0, taken.stderr
    # On a linearly blended lens a view may only be weighed, never the nearest of any
    # subpixel: the nearest kernel has nothing of it to show.
    linear = tmp_path / "lin.toml"
    linear.write_text('[views]\nblend = "linear"\n')
    weighed = lentimux("pattern", "single", "--profile", linear, "--views", 25, "--view", 3,
                       "-o", tmp_path / "l3.png")  # fmt: skip
    assert weighed.returncode == 0 and io.read_color(tmp_path / "l3.png").any()
    nearest = lentimux("simulate", tmp_path / "l3.png", "--profile", linear, "--views", 25,
                       "--view", 3.5, "-o", tmp_path / "ls.png")  # fmt: skip
    assert nearest.returncode == 2 and "never shows view 3 of 25" in nearest.stderr
    wrong = lentimux("pattern", "views", "--views", 0, "-o", tmp_path / "w.png")
    assert wrong.returncode == 2 and "--views: 0 is out of range 1..128" in wrong.stderr


def test_quilt_in_and_2dz_out(tmp_path: Path) -> None:
    assert lentimux("sample", tmp_path, "--size", "320x180").returncode == 0
    done = lentimux(
        "render",
        "--color",
        tmp_path / "color_0001.png",
        "--depth",
        tmp_path / "depth_0001.png",
        "--atlas",
        tmp_path / "q.png",
        "--2dz",
        tmp_path / "f2dz.png",
        "-o",
        tmp_path / "rendered.png",
    )
    assert done.returncode == 0, done.stderr
    quilt = next(tmp_path.glob("q_qs3x3a*.png"))
    woven = lentimux("render", "--from-quilt", quilt, "-o", tmp_path / "panel.png")
    assert woven.returncode == 0, woven.stderr
    assert "note:" not in woven.stderr
    # The quilt woven again is the panel the render wove from it, pixel for pixel (a
    # quilt read upside down, or its views in another order, would not be).
    np.testing.assert_array_equal(
        io.read_color(tmp_path / "panel.png"), io.read_color(tmp_path / "rendered.png")
    )
    # Options that make views change nothing with a quilt, and a mismatch is said.
    told = lentimux(
        "render",
        "--from-quilt",
        quilt,
        "-o",
        tmp_path / "p5.png",
        "--views",
        5,
        "--profile",
        "alioscopy-8view",
        "--disparity",
        50,
        "--method",
        "mesh",
    )
    assert told.returncode == 0, told.stderr
    for note in (
        "--disparity has no effect with --from-quilt",
        "--method has no effect with --from-quilt",
        "5 of the quilt's 9 tiles are woven (tiles 5..8 are left out)",
        "profile alioscopy-8view is for 8 views; the quilt's 5 are woven",
    ):
        assert f"note: {note}" in told.stderr, told.stderr
    # 8 views in 3x3 leave the last tile black: woven again, 8 views, the same panel.
    eight = ["--color", tmp_path / "color_0001.png", "--depth", tmp_path / "depth_0001.png"]
    eight += ["--profile", "alioscopy-8view", "--atlas", tmp_path / "q8.png"]
    done = lentimux("render", *eight, "-o", tmp_path / "rendered8.png")
    assert done.returncode == 0, done.stderr
    quilt8 = next(tmp_path.glob("q8_qs3x3a*.png"))
    woven = lentimux(
        "render", "--from-quilt", quilt8, "--profile", "alioscopy-8view", "-o", tmp_path / "p8.png"
    )
    assert woven.returncode == 0, woven.stderr
    assert "8 of the quilt's 9 tiles are woven (tile 8 is empty)" in woven.stderr
    assert "is for 8 views" not in woven.stderr
    np.testing.assert_array_equal(
        io.read_color(tmp_path / "p8.png"), io.read_color(tmp_path / "rendered8.png")
    )
    # 1920x1080 is no multiple of 7x7: read as Looking Glass reads it, and said.
    sevens = tmp_path / "q_qs7x7a1.png"
    sevens.write_bytes(quilt.read_bytes())
    told = lentimux("render", "--from-quilt", sevens, "-o", tmp_path / "p2.png")
    assert told.returncode == 0, told.stderr
    leftover = "7x7 tiles of 274x154 leave 2 columns at the right and 2 rows at the top unused"
    assert leftover in told.stderr
    assert "leave" not in woven.stderr  # an exact quilt: nothing to say
    lied = lentimux("render", "--from-quilt", sevens, "--quilt", "3x3", "-o", tmp_path / "p3.png")
    assert lied.returncode == 2 and "lies about its layout" in lied.stderr
    frame = io.read_color(tmp_path / "f2dz.png")
    assert frame.shape == (1080, 1920, 3)
    found = read_header(frame)
    assert found is not None and found.crc_ok
    again = lentimux("render", "--packed", tmp_path / "f2dz.png", "-o", tmp_path / "from2dz.png")
    assert again.returncode == 0, again.stderr


def _loaded_with_header(header: Header, corrupt: bool = False) -> LoadedFrame:
    color = np.zeros((8, 320, 3), np.uint8)
    image = write_header(color.copy(), header)
    if corrupt:
        image[0, 16 * 2 + 2, 2] ^= 255  # flip one bit of the factor byte
    loaded = frame_from_arrays(
        color,
        DepthImage(np.zeros((8, 320), np.float32), 255, "d"),
        RenderOptions().depth_spec(load_profile()),
    )
    return LoadedFrame(loaded.frame, None, None, read_header(image))


def test_wowvx_header_sets_gain_and_screen_plane_unless_overridden() -> None:
    profile = load_profile()
    claimed = Header(
        content_type=2, factor=128, offset_cc=51, factor_select=True, offset_select=True
    )
    settings = RenderOptions().synthesis(profile, _loaded_with_header(claimed))
    assert settings.max_disparity == pytest.approx(2 * profile.depth.max_disparity)
    assert settings.convergence == pytest.approx(51 / 255)
    overridden = RenderOptions(disparity=5.0, convergence=0.7).synthesis(
        profile, _loaded_with_header(claimed)
    )
    assert (overridden.max_disparity, overridden.convergence) == (5.0, 0.7)
    not_claimed = RenderOptions().synthesis(profile, _loaded_with_header(Header(factor=128)))
    assert not_claimed.max_disparity == profile.depth.max_disparity
    # The screen plane is a grey code: a nearness as the depth kind reads grey codes.
    farness = RenderOptions(depth_kind="farness")
    assert farness.synthesis(profile, _loaded_with_header(claimed)).convergence == pytest.approx(
        1 - 51 / 255
    )
    metric = RenderOptions(depth_kind="metric", near=1.0, far=10.0)
    loaded = _loaded_with_header(claimed)
    assert metric.synthesis(profile, loaded).convergence == profile.depth.convergence
    note = metric.header_note(loaded, metric.synthesis(profile, loaded), profile)
    assert note == (
        "its WOWvx header's screen plane, a code of its grey depth, is ignored for "
        "--depth-kind metric; it sets depth gain 200% (D = 48 px)"
    )
    bad_crc = RenderOptions().synthesis(profile, _loaded_with_header(claimed, corrupt=True))
    assert bad_crc.max_disparity == profile.depth.max_disparity, (
        "a header whose CRC fails is ignored"
    )


def test_bad_crc_is_reported_and_ignored(tmp_path: Path) -> None:
    color = np.full((180, 320, 3), 90, np.uint8)
    frame = pack_2dz(color, np.full((180, 320), 0.5), Header(factor=128, factor_select=True))
    frame[0, 16 * 6 + 2, 2] ^= 255  # a CRC bit
    io.write_image(tmp_path / "bad.png", frame)
    done = lentimux("render", "--packed", tmp_path / "bad.png", "-o", tmp_path / "p.png")
    assert done.returncode == 0, done.stderr
    assert "CRC does not match: its settings are ignored" in done.stderr
    good = pack_2dz(color, np.full((180, 320), 0.5), Header(factor=128, factor_select=True))
    io.write_image(tmp_path / "good.png", good)
    told = lentimux("render", "--packed", tmp_path / "good.png", "-o", tmp_path / "q.png")
    assert told.returncode == 0, told.stderr
    assert "its WOWvx header sets depth gain 200% (D = 48 px)" in told.stderr
    flags = ("--disparity", 10, "--convergence", 0.5)
    overridden = lentimux(
        "render", "--packed", tmp_path / "good.png", *flags, "-o", tmp_path / "r.png"
    )
    assert overridden.returncode == 0 and "header sets" not in overridden.stderr


def test_http_import_and_patterns(tmp_path: Path) -> None:
    with TestClient(create_app(ServerSettings(profiles_dir=tmp_path))) as client:
        created = client.post("/v1/profiles/lkg/from-visual-json", json=VISUAL_JSON)
        assert created.status_code == 201, created.text
        assert created.json()["views"]["count"] == 45
        # The file as it is, sent as curl --data-binary sends it (a form content type).
        raw = json.dumps(VISUAL_JSON).encode()
        form = {"content-type": "application/x-www-form-urlencoded"}
        again = client.post("/v1/profiles/lkg/from-visual-json", content=raw, headers=form)
        assert again.status_code == 409 and again.json()["error"] == "profile_exists"
        replaced = client.post(
            "/v1/profiles/lkg/from-visual-json",
            params={"replace": "true"},
            content=raw,
            headers=form,
        )
        assert replaced.status_code == 200, replaced.text  # as a PUT that replaces
        as_form = client.post(
            "/v1/profiles/lkg3/from-visual-json",
            files={"file": ("visual.json", raw, "application/json")},
        )
        assert as_form.status_code == 422 and "--data-binary" in as_form.json()["detail"]
        broken = {k: v for k, v in VISUAL_JSON.items() if k != "pitch"}
        refused = client.post("/v1/profiles/lkg2/from-visual-json", json=broken)
        assert refused.status_code == 422 and "pitch" in refused.json()["detail"]
        pattern = client.get("/v1/patterns/single", params={"profile": "lkg", "view": 7})
        assert pattern.status_code == 200 and pattern.headers["content-type"] == "image/png"
        (tmp_path / "pattern.png").write_bytes(pattern.content)
        assert io.read_color(tmp_path / "pattern.png").shape == (270, 480, 3)
        assert client.get("/v1/patterns/nope").status_code == 404
        assert client.get("/v1/patterns/single", params={"view": 99}).status_code == 422


def test_an_imported_profile_is_found_where_import_put_it(tmp_path: Path) -> None:
    """`profiles import` writes ./profiles; every command looks there unless told otherwise."""
    (tmp_path / "visual.json").write_text(json.dumps(VISUAL_JSON))
    done = lentimux("profiles", "import", tmp_path / "visual.json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "profiles" / "lkg-test1.toml").is_file()
    listed = lentimux("profiles", cwd=tmp_path)
    assert listed.returncode == 0 and "lkg-test1" in listed.stdout
    shown = lentimux("profiles", "lkg-test1", cwd=tmp_path)
    assert shown.returncode == 0 and '# name = "lkg-test1"' in shown.stdout
    # What it shows, saved under another name, is that profile: the same lens.
    (tmp_path / "profiles" / "copy.toml").write_text(shown.stdout)
    copied = lentimux("profiles", "copy", cwd=tmp_path)
    assert copied.returncode == 0, copied.stderr
    assert copied.stdout.split("\n", 2)[2] == shown.stdout.split("\n", 2)[2]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    moved = lentimux(
        "profiles", "lkg-test1", cwd=elsewhere, env={"LENTIMUX_PROFILES_DIR": "../profiles"}
    )
    assert moved.returncode == 0, moved.stderr


def test_profiles_dir_problems_are_told(tmp_path: Path) -> None:
    missing = lentimux("profiles", "--profiles-dir", tmp_path / "nope")
    assert (
        missing.returncode == 2
        and "--profiles-dir" in missing.stderr
        and "no such" in missing.stderr
    )
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "default.toml").write_text("[views]\ncount = 3\n")
    (folder / "bad.toml").write_text("[lens]\npitch = -1\n")
    listed = lentimux("profiles", "--profiles-dir", folder)
    assert listed.returncode == 0, listed.stderr
    assert "lentimux: note: " in listed.stderr
    assert "is not used: default is a shipped profile" in listed.stderr
    from renderer.resources import configs_dir

    shipped = lentimux("profiles", "--profiles-dir", configs_dir())  # the shipped files themselves
    assert shipped.returncode == 0 and "note:" not in shipped.stderr, shipped.stderr
    assert (
        "bad" in listed.stdout
        and "does not load" in listed.stdout
        and "lens.pitch" in listed.stdout
    )


def test_an_empty_profiles_variable_is_no_folder_named(monkeypatch: pytest.MonkeyPatch) -> None:
    # As the CLI reads it: ./profiles, not the current folder.
    monkeypatch.setenv("LENTIMUX_PROFILES_DIR", "")
    assert ServerSettings().profiles_dir == Path("profiles")


def test_a_profiles_folder_that_is_not_one_is_told(tmp_path: Path) -> None:
    (tmp_path / "visual.json").write_text(json.dumps(VISUAL_JSON))
    a_file = tmp_path / "afile"
    a_file.write_text("x")
    into_file = lentimux("profiles", "import", tmp_path / "visual.json", "--profiles-dir", a_file)
    assert into_file.returncode == 2 and "is a file, not a folder" in into_file.stderr
    assert a_file.read_text() == "x"
    # The variable is held to what the flag is: named, never silently passed over.
    for value, told in ((a_file, "is a file"), (tmp_path / "nowhere", "no such directory")):
        listed = lentimux("profiles", env={"LENTIMUX_PROFILES_DIR": str(value)})
        assert listed.returncode == 2, listed.stderr
        assert "$LENTIMUX_PROFILES_DIR" in listed.stderr and told in listed.stderr
    # Except where the command makes it: import creates the folder it names.
    made = lentimux(
        "profiles",
        "import",
        tmp_path / "visual.json",
        env={"LENTIMUX_PROFILES_DIR": str(tmp_path / "new")},
    )
    assert made.returncode == 0 and (tmp_path / "new" / "lkg-test1.toml").is_file(), made.stderr


def test_import_checks_views_and_a_name_made_from_the_serial(tmp_path: Path) -> None:
    (tmp_path / "visual.json").write_text(json.dumps(VISUAL_JSON))
    args = ["profiles", "import", tmp_path / "visual.json", "--profiles-dir", tmp_path / "p"]
    zero = lentimux(*args, "--views", 0)
    assert zero.returncode == 2 and "views" in zero.stderr
    odd = dict(VISUAL_JSON, serial="LKG 2/b")
    (tmp_path / "odd.json").write_text(json.dumps(odd))
    named = lentimux("profiles", "import", tmp_path / "odd.json", "--profiles-dir", tmp_path / "p")
    assert (
        named.returncode == 2
        and "made from the serial" in named.stderr
        and "--name" in named.stderr
    )
    assert lentimux(*args).returncode == 0
    target = tmp_path / "p" / "lkg-test1.toml"
    target.write_text(target.read_text() + "# edited by hand\n")
    again = lentimux(*args)
    assert again.returncode == 2 and "exists" in again.stderr and "--force" in again.stderr
    assert target.read_text().endswith("# edited by hand\n"), "the profile there is kept"
    forced = lentimux(*args, "--force")
    assert forced.returncode == 0 and "(replaced)" in forced.stdout
    assert "edited by hand" not in target.read_text()


def test_2dz_carries_disparity_and_convergence_in_its_header(tmp_path: Path) -> None:
    sample = tmp_path / "s"
    assert lentimux("sample", sample, "--size", "320x180").returncode == 0
    frame = ["--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png"]
    # D counts the frame's pixels: 8 of the 320-wide frame are 48 of the 1920-wide 2D+Z frame.
    done = lentimux(
        "render", *frame, "--2dz", tmp_path / "f.png", "--disparity", 8, "--convergence", 0.25
    )
    assert done.returncode == 0, done.stderr
    over = lentimux("render", *frame, "--2dz", tmp_path / "over.png", "--disparity", 48)
    assert over.returncode == 2 and not (tmp_path / "over.png").exists()
    assert (
        "--2dz: --disparity 48, 288 px of the 1920-wide 2D+Z frame, is 12.00 times the profile's 24 px"
        in over.stderr
    )
    # Unasked, the profile's D of a small frame is more than a header holds: the most it
    # holds is written, and said.
    most = lentimux("render", *frame, "--2dz", tmp_path / "most.png")
    assert most.returncode == 0 and "shows less depth" in most.stderr, most.stderr
    capped = read_header(io.read_color(tmp_path / "most.png"))
    assert capped is not None and (capped.header.factor, capped.header.factor_select) == (255, True)
    assert not capped.header.offset_select  # the profile's screen plane: nothing to say
    for refused in ("f.exr", "f.jpg"):  # 8-bit and lossless: PNG or TIFF alone is offered
        told = lentimux("render", *frame, "--2dz", tmp_path / refused)
        assert told.returncode == 2 and "2D+Z is an 8-bit image" in told.stderr, told.stderr
        assert told.stderr.rstrip().endswith("bits): give .png or .tif"), told.stderr
    odd = tmp_path / "odd.toml"
    odd.write_text("[panel]\nwidth = 321\nheight = 181\n")
    told = lentimux("render", *frame, "--profile", odd, "--2dz", tmp_path / "o.png")
    assert told.returncode == 2, told.stderr
    assert "--2dz: panel 321x181 of profile 'odd' has an odd width" in told.stderr
    header = read_header(io.read_color(tmp_path / "f.png"))
    assert header is not None and header.crc_ok
    assert (header.header.factor, header.header.factor_select) == (128, True)  # 48 px = 2 x 24
    assert (header.header.offset_cc, header.header.offset_select) == (64, True)
    # The header's depth settings are what --packed renders with: as the flags would
    # (the screen plane as the header holds it, in 1/255 steps).
    by_header = lentimux("render", "--packed", tmp_path / "f.png", "-o", tmp_path / "h.png")
    by_flags = lentimux(
        "render",
        "--packed",
        tmp_path / "f.png",
        "-o",
        tmp_path / "g.png",
        "--disparity",
        48,
        "--convergence",
        64 / 255,
    )
    assert by_header.returncode == 0 and by_flags.returncode == 0
    np.testing.assert_array_equal(
        io.read_color(tmp_path / "h.png"), io.read_color(tmp_path / "g.png")
    )


def test_a_2dz_frame_renders_back_as_its_source(tmp_path: Path) -> None:
    """--2dz writes each half squeezed to half width (WOWvx); --packed widens them back, so
    the frame renders at its own size and aspect, with the same disparity: the quilt of
    the halves each widened pixel for pixel, given as --color and --depth."""
    from renderer.resources import configs_dir

    text = (configs_dir() / "default.toml").read_text()
    text = text.replace("width = 1920", "width = 320").replace("height = 1080", "height = 180")
    profile = tmp_path / "small.toml"
    profile.write_text(text.replace('name = "default"', 'name = "small"'))
    assert lentimux("sample", tmp_path, "--size", "320x180").returncode == 0
    source = ("--color", tmp_path / "color_0001.png", "--depth", tmp_path / "depth_0001.png")
    packed = tmp_path / "z.png"
    done = lentimux("render", *source, "--profile", profile, "--2dz", packed)
    assert done.returncode == 0, done.stderr
    again = lentimux(
        "render", "--packed", packed, "--profile", profile, "--atlas", tmp_path / "b.png"
    )
    assert again.returncode == 0, again.stderr
    # The oracle: the halves widened by hand (the header's top row replaced by the next).
    image = io.read_color(packed)
    image[0] = image[1]
    color, depth = np.repeat(image[:, :160], 2, axis=1), np.repeat(image[:, 160:], 2, axis=1)
    io.write_image(tmp_path / "c.png", color)
    io.write_image(tmp_path / "d.png", depth[..., 0])
    by_hand = ("--color", tmp_path / "c.png", "--depth", tmp_path / "d.png")
    oracle = lentimux("render", *by_hand, "--profile", profile, "--atlas", tmp_path / "o.png")
    assert oracle.returncode == 0, oracle.stderr
    (got,), (expected,) = tmp_path.glob("b_qs*.png"), tmp_path.glob("o_qs*.png")
    assert got.name == "b_qs3x3a1.7778.png" and expected.name == "o_qs3x3a1.7778.png"
    np.testing.assert_array_equal(io.read_color(got), io.read_color(expected))
    # Read as full-size halves instead, the frame is half as wide: another layout.
    full = ("--packed-halves", "full", "--atlas", tmp_path / "f.png")
    done = lentimux("render", "--packed", packed, "--profile", profile, *full)
    assert done.returncode == 0, done.stderr
    assert next(tmp_path.glob("f_qs*.png")).name == "f_qs5x2a0.8889.png"


def test_2dz_refuses_what_it_cannot_write(tmp_path: Path) -> None:
    sample = tmp_path / "s"
    assert lentimux("sample", sample, "--size", "320x180").returncode == 0
    frame = ["--color", sample / "color_0001.png", "--depth", sample / "depth_0001.png"]

    def profile(name: str, text: str) -> Path:
        path = tmp_path / f"{name}.toml"
        path.write_text(text)
        return path

    # A flat profile (D = 0): --disparity 0 is a gain of 0, anything more has no gain to be.
    flat = profile("flat", "[panel]\nwidth = 320\nheight = 180\n[depth]\nmax_disparity = 0.0\n")
    done = lentimux(
        "render", *frame, "--profile", flat, "--2dz", tmp_path / "f0.png", "--disparity", 0
    )
    assert done.returncode == 0, done.stderr
    header = read_header(io.read_color(tmp_path / "f0.png"))
    assert header is not None and (header.header.factor, header.header.factor_select) == (0, True)
    refused = lentimux(
        "render", *frame, "--profile", flat, "--2dz", tmp_path / "f1.png", "--disparity", 10
    )
    assert (
        refused.returncode == 2 and "max_disparity" in refused.stderr and "'flat'" in refused.stderr
    )
    # A D of the frame's own (a disparity map's) on it: said, and the depth left to the display.
    spread = ["--depth-kind", "disparity", "--disparity-scale", "1/4096"]
    own = lentimux("render", *frame, *spread, "--profile", flat, "--2dz", tmp_path / "f2.png")
    assert own.returncode == 0 and "cannot be written" in own.stderr, own.stderr
    left = read_header(io.read_color(tmp_path / "f2.png"))
    assert left is not None and not left.header.factor_select
    # A panel of another aspect: named as the panel's, not blamed on the depth map.
    square = profile("square", "[panel]\nwidth = 320\nheight = 320\n")
    other = lentimux("render", *frame, "--profile", square, "--2dz", tmp_path / "sq.png")
    assert other.returncode == 2, other.stderr
    assert "panel 320x320 of profile 'square'" in other.stderr and "depth is" not in other.stderr
    # A panel too narrow for the header in its colour half.
    narrow = profile("narrow", "[panel]\nwidth = 200\nheight = 112\n")
    thin = lentimux("render", *frame, "--profile", narrow, "--2dz", tmp_path / "n.png")
    assert thin.returncode == 2 and "too narrow" in thin.stderr, thin.stderr
    for name in ("f1.png", "sq.png", "n.png"):
        assert not (tmp_path / name).exists()


def test_pack_2dz_keeps_the_header_out_of_the_depth_half() -> None:
    with pytest.raises(InputError, match="header needs a colour half of 160"):
        pack_2dz(np.zeros((4, 200, 3), np.uint8), np.zeros((4, 200)), Header())
    assert pack_2dz(np.zeros((4, 200, 3), np.uint8), np.zeros((4, 200)), None).shape == (4, 200, 3)


def test_http_profiles_that_could_never_render_here_are_refused(tmp_path: Path) -> None:
    settings = ServerSettings(profiles_dir=tmp_path, max_panel_pixels=320 * 180)
    with TestClient(create_app(settings)) as client:
        huge = {"panel": {"width": 1920, "height": 1080}}
        put = client.put("/v1/profiles/huge", json=huge)
        assert put.status_code == 413 and "1920x1080" in put.json()["detail"], put.text
        imported = client.post("/v1/profiles/lkg/from-visual-json", json=VISUAL_JSON)
        assert imported.status_code == 413, imported.text
        assert not list(tmp_path.iterdir()), "nothing stored"
        # An unknown name lists the others; with broken ones among them, it points to the
        # listing the client can read (not to the CLI).
        plain = client.get("/v1/profiles/nope")
        assert plain.status_code == 404 and "available: alioscopy-8view, default" in plain.text
        (tmp_path / "bad.toml").write_text("[lens]\npitch = -1\n")
        unknown = client.get("/v1/profiles/nope")
        assert unknown.status_code == 404, unknown.text
        assert "GET /v1/profiles" in unknown.json()["detail"]
        assert "lentimux profiles" not in unknown.json()["detail"]


def test_import_names_the_calibrations_own_fields(tmp_path: Path) -> None:
    steep = {**VISUAL_JSON, "slope": {"value": 0.1}}
    (tmp_path / "steep.json").write_text(json.dumps(steep))
    told = lentimux("profiles", "import", tmp_path / "steep.json", "--profiles-dir", tmp_path / "p")
    assert told.returncode == 2 and "slope: 0.1" in told.stderr and "tan_slant" not in told.stderr
    wide = {**VISUAL_JSON, "pitch": {"value": 0.1}}
    (tmp_path / "wide.json").write_text(json.dumps(wide))
    told = lentimux("profiles", "import", tmp_path / "wide.json", "--profiles-dir", tmp_path / "p")
    assert told.returncode == 2 and "pitch: 0.1" in told.stderr and "offset" not in told.stderr
    (tmp_path / "v.json").write_text(json.dumps({**VISUAL_JSON, "serial": None}))
    args = ["profiles", "import", tmp_path / "v.json", "--profiles-dir", tmp_path / "p"]
    unnamed = lentimux(*args)
    assert unnamed.returncode == 0 and "profile lkg-v:" in unnamed.stdout, unnamed.stdout
    assert "None" not in (tmp_path / "p" / "lkg-v.toml").read_text()
    hidden = lentimux(*args, "--name", ".hidden")
    assert hidden.returncode == 2 and "--name '.hidden'" in hidden.stderr, hidden.stderr


def test_an_empty_profile_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "empty.toml").write_text("# to be written\n")
    shown = lentimux("profiles", "empty", "--profiles-dir", tmp_path)
    assert shown.returncode == 2 and "holds no settings" in shown.stderr, shown.stderr
    listed = lentimux("profiles", "--profiles-dir", tmp_path)
    assert listed.returncode == 0 and "does not load" in listed.stdout
    # Nor is one of empty tables or a description alone: a template never filled in.
    (tmp_path / "tables.toml").write_text('description = ""\n[panel]\n[lens]\n')
    tables = lentimux("profiles", "tables", "--profiles-dir", tmp_path)
    assert tables.returncode == 2 and "tables.toml: holds no settings" in tables.stderr
    (tmp_path / "one.toml").write_text("[panel]\n[lens]\npitch = 5.0\n")
    assert lentimux("profiles", "one", "--profiles-dir", tmp_path).returncode == 0


def test_profiles_listing_keeps_one_line_each_and_notes_import_flags(tmp_path: Path) -> None:
    (tmp_path / "two.toml").write_text('description = "two\\nlines"\n[views]\ncount = 3\n')
    listed = lentimux("profiles", "--profiles-dir", tmp_path)
    assert listed.returncode == 0, listed.stderr
    lines = listed.stdout.splitlines()
    assert len(lines) == 3 and lines[-1].startswith("two ") and lines[-1].endswith("two lines")
    shown = lentimux("profiles", "default", "--views", 5, "--force")
    assert shown.returncode == 0 and 'name = "default"' in shown.stdout
    assert "--views and --force only matter to `profiles import`" in shown.stderr
    alone = lentimux("profiles", "default", "--force")
    assert "--force only matters to `profiles import`" in alone.stderr


def test_2dz_from_a_linear_frame_holds_srgb_codes(tmp_path: Path) -> None:
    # A 2D+Z frame goes to a display, which takes sRGB codes: a linear EXR's colour is
    # coded so (IEC 61966-2-1), not stored as its linear values.
    from renderer.color import linear_to_srgb
    from renderer.resources import configs_dir
    from renderer.wowvx import unpack_2dz

    text = (configs_dir() / "default.toml").read_text()
    text = text.replace("width = 1920", "width = 640").replace("height = 1080", "height = 360")
    profile = tmp_path / "small.toml"
    profile.write_text(text.replace('name = "default"', 'name = "small"'))
    io.write_image(tmp_path / "c.exr", np.full((36, 64, 3), 0.2, np.float32), 32)
    io.write_image(tmp_path / "d.png", np.full((36, 64), 0.5, np.float32), 16)
    frame = ("--color", tmp_path / "c.exr", "--depth", tmp_path / "d.png")
    done = lentimux("render", *frame, "--profile", profile, "--2dz", tmp_path / "z.png")
    assert done.returncode == 0, done.stderr
    color, _, _ = unpack_2dz(io.read_color(tmp_path / "z.png"), full_width=False)
    below_header = color[1:]
    assert np.all(below_header == round(float(linear_to_srgb(0.2)) * 255))
