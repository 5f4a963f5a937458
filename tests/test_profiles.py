"""Display profiles: shipped files, validation with field names, round trips."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from renderer.errors import InputError, ProfileError
from renderer.profiles import (
    available_profiles,
    load_profile,
    load_profile_file,
    parse_profile,
    profile_to_toml,
)


def test_shipped_profiles_load() -> None:
    names = available_profiles()
    assert {"default", "alioscopy-8view"} <= set(names)
    default = load_profile()
    assert (default.panel.width, default.panel.height, default.views.count) == (1920, 1080, 9)
    assert default.lens.pitch == 4.5 and default.lens.tan_slant == pytest.approx(1 / 6, abs=1e-15)


def test_fractions_are_exact() -> None:
    profile = parse_profile({"name": "f", "lens": {"pitch": "9/2", "tan_slant": "-1/3"}}, "inline")
    assert profile.lens.pitch == 4.5 and profile.lens.tan_slant == -1 / 3


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"lens": {"pitch": 0.5}}, "lens.pitch"),
        ({"views": {"count": 0}}, "views.count"),
        ({"views": {"count": 129}}, "views.count"),
        ({"panel": {"subpixel_order": "GRB"}}, "panel.subpixel_order"),
        ({"panel": {"width": 0}}, "panel.width"),
        ({"lens": {"tan_slant": "one sixth"}}, "lens.tan_slant"),
        ({"lens": {"pich": 4.5}}, "lens.pich"),
        ({"atlas": {"columns": 3}}, "atlas"),
        ({"depth": {"convergence": 1.5}}, "depth.convergence"),
        ({"name": "../evil"}, "name"),
        ({"lens": {"pitch": "1e400"}}, "lens.pitch"),
        ({"panel": {"width": True}}, "panel.width"),
        ({"views": {"count": "9"}}, "views.count"),
        ({"panel": {"mirror_x": 1}}, "panel.mirror_x"),
        ({"depth": {"near": float("inf")}}, "depth.near"),
        ({"depth": {"near": 5.0, "far": 5.0}}, "near (5.0) must be less than far (5.0)"),
    ],
)
def test_invalid_values_name_the_field(data: dict, field: str) -> None:
    with pytest.raises(ProfileError) as error:
        parse_profile({"name": "p", **data}, "panel.toml")
    assert str(error.value).startswith("panel.toml: ")
    assert field in str(error.value)


@pytest.mark.parametrize(
    ("table", "key", "accepted", "refused"),
    [  # each bound as the README's profile example gives it, on both sides
        ("panel", "width", [1, 16384], [0, 16385]),
        ("panel", "height", [1, 16384], [0, 16385]),
        ("lens", "pitch", [1.0001, 1000.0], [1.0, 1000.5]),
        ("lens", "tan_slant", [-2.0, 2.0], [-2.0001, 2.0001]),
        ("lens", "offset", [-1000.0, 1000.0], [-1000.5, 1000.5]),
        ("views", "count", [1, 128], [0, 129]),
        ("depth", "max_disparity", [0.0, 2048.0], [-0.5, 2048.5]),
        ("depth", "convergence", [0.0, 1.0], [-0.01, 1.01]),
    ],
)
def test_every_bound_holds_at_its_limit(
    table: str, key: str, accepted: list[float], refused: list[float]
) -> None:
    for value in accepted:
        profile = parse_profile({"name": "p", table: {key: value}}, "panel.toml")
        assert getattr(getattr(profile, table), key) == value
    for value in refused:
        with pytest.raises(ProfileError, match=rf"panel.toml: {table}\.{key}: "):
            parse_profile({"name": "p", table: {key: value}}, "panel.toml")


def test_a_misspelt_key_is_told_with_the_nearest_field() -> None:
    with pytest.raises(ProfileError) as error:
        parse_profile({"name": "p", "lens": {"ofset": 0.0}, "nmae": "q", "zzz": 1}, "panel.toml")
    told = str(error.value)
    assert "lens.ofset: unknown setting (did you mean lens.offset?)" in told
    assert "nmae: unknown setting (did you mean name?)" in told
    assert "zzz: unknown setting" in told and "zzz: unknown setting (" not in told
    # A key in the wrong table is sent to the table that has it.
    for data, meant in [
        ({"width": 640}, "width: unknown setting (did you mean panel.width?)"),
        # By the key, not the dotted path (which shares its table's name with all of it).
        ({"views": {"views": 9}}, "views.views: unknown setting"),
        ({"depth": {"counts": 9}}, "depth.counts: unknown setting (did you mean views.count?)"),
        (
            {"panel": {"lens": 1}},
            "panel.lens: unknown setting (lens is a table of its own: [lens])",
        ),
        # A misspelt table: the table meant.
        ({"panle": {"width": 5}}, "panle: unknown setting (did you mean panel?)"),
        ({"lense": {"pitch": 5}}, "lense: unknown setting (did you mean lens?)"),
        ({"view": {"count": 5}}, "view: unknown setting (did you mean views?)"),
        ({"views": {"invert_views": True}}, "(did you mean lens.invert_views?)"),
        ({"panel": {"count": 4}}, "panel.count: unknown setting (did you mean views.count?)"),
    ]:
        with pytest.raises(ProfileError, match=re.escape(meant)):
            parse_profile({"name": "p", **data}, "panel.toml")
    with pytest.raises(ProfileError) as bare:
        parse_profile({"name": "p", "views": {"views": 9}}, "panel.toml")
    assert "did you mean" not in str(bare.value)


def test_atlas_must_hold_the_views() -> None:
    with pytest.raises(ProfileError, match="fewer tiles than views.count=9"):
        parse_profile({"name": "p", "atlas": {"columns": 2, "rows": 2}}, "x")


def test_unknown_profile_lists_the_known_ones(tmp_path: Path) -> None:
    with pytest.raises(ProfileError, match=r"unknown profile 'nope' \(available: .*default"):
        load_profile("nope")
    (tmp_path / "mine.toml").write_text('name = "mine"\n[views]\ncount = 5\n')
    (tmp_path / "broken.toml").write_text("[panel\n")
    with pytest.raises(ProfileError) as refused:
        load_profile("nope", tmp_path)
    message = str(refused.value)
    assert "mine" in message and "broken" not in message
    assert "1 more do not load (see `lentimux profiles`)" in message
    # A folder given for a profile is told as a folder; a server's names never are.
    with pytest.raises(ProfileError, match=r": is a directory, not a profile; .*--profiles-dir"):
        load_profile(tmp_path, tmp_path)
    with pytest.raises(ProfileError) as named:
        load_profile(str(tmp_path), tmp_path, names_only=True)
    assert "unknown profile" in str(named.value) and "directory" not in str(named.value)


@pytest.mark.parametrize(
    "text",
    ["[lens\npitch = 4\n", "a = " + "[" * 5000 + "]" * 5000 + "\n", f"a = {'9' * 5000}\n"],
    ids=["syntax", "nested too deeply", "an integer of 5000 digits"],
)
def test_bad_toml_names_the_file(tmp_path: Path, text: str) -> None:
    path = tmp_path / "broken.toml"
    path.write_text(text)
    with pytest.raises(ProfileError, match="broken.toml: not valid TOML"):
        load_profile(path)
    # Listed with its error, and the other profiles still load around it.
    listed = available_profiles(tmp_path)
    assert "broken" in listed and load_profile("default", tmp_path).views.count == 9


def test_user_directory_adds_profiles_but_cannot_shadow_shipped_ones(tmp_path: Path) -> None:
    (tmp_path / "mine.toml").write_text("[views]\ncount = 5\n")
    (tmp_path / "default.toml").write_text("[views]\ncount = 2\n")
    assert load_profile("mine", tmp_path).views.count == 5
    assert load_profile("mine", str(tmp_path)).views.count == 5  # a folder as text too
    assert load_profile("default", tmp_path).views.count == 9


@given(st.text(max_size=40))
def test_any_description_survives_toml(description: str) -> None:
    # Newlines, tabs, quotes, backslashes, control characters: a profile saved
    # (PUT, profiles import) must load again.
    profile = load_profile("default").model_copy(update={"description": description})
    again = parse_profile(tomllib.loads(profile_to_toml(profile)), "again.toml")
    assert again.description == description


def test_toml_round_trip(tmp_path: Path) -> None:
    for name in available_profiles():
        profile = load_profile(name)
        path = tmp_path / f"{name}.toml"
        path.write_text(profile_to_toml(profile))
        assert load_profile_file(path) == profile
    # Written as it would be by hand: exact fractions as fractions, no empty sections.
    text = profile_to_toml(load_profile("default"))
    assert 'tan_slant = "1/6"' in text and "pitch = 4.5" in text and "[atlas]" not in text
    odd = load_profile("default").model_copy(
        update={"lens": load_profile("default").lens.model_copy(update={"tan_slant": 0.1329})}
    )
    assert "tan_slant = 0.1329" in profile_to_toml(odd)


def test_a_file_that_is_not_utf8_is_named(tmp_path: Path) -> None:
    path = tmp_path / "latin.toml"
    path.write_bytes(b'description = "caf\xe9"\n')
    with pytest.raises(ProfileError, match=r"latin.toml: not UTF-8 text"):
        load_profile_file(path)


def test_the_name_inside_must_be_the_file_name(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text('name = "alioscopy-8view"\n')
    with pytest.raises(ProfileError, match=r"mine.toml: name: 'alioscopy-8view' differs"):
        load_profile("mine", tmp_path)


def test_a_toml_error_shows_its_line_as_tomllib_counts_lines(tmp_path: Path) -> None:
    # The line tomllib names, counted at newlines only (a U+2028 in a comment is no
    # line break to it), is the one shown: the key given twice.
    from renderer.profiles import read_toml

    path = tmp_path / "job.toml"
    path.write_text("# a note\u2028with a line separator\nviews = 3\nviews = 4\n", encoding="utf-8")
    with pytest.raises(InputError) as raised:
        read_toml(path, "job file")
    assert str(raised.value).endswith("(at line 3, column 10): 'views = 4'"), raised.value
