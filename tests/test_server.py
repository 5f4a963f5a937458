"""The HTTP service through the real app and the real renderer (TestClient runs the lifespan)."""

from __future__ import annotations

import gc
import json
import re
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from cli_process import lentimux
from fastapi.testclient import TestClient
from pydantic import ValidationError

from renderer import io
from renderer.errors import GPUError, LentimuxError
from renderer.scenes import make_scene
from server.app import create_app
from server.errors import ServiceError
from server.images import DecodeBudget
from server.settings import ServerSettings
from server.worker import RenderWorker

SMALL = {"panel": {"width": 320, "height": 180}, "views": {"count": 4}}


@pytest.fixture(scope="module")
def frame_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    directory = tmp_path_factory.mktemp("frame")
    color, nearness = make_scene("layers", 160, 90).frame()
    # 2D+Z as WOWvx packs it: each half the picture at half its width (a 160x90 frame).
    packed = np.concatenate(
        [
            np.round(color[:, ::2] * 255).astype(np.uint8),
            np.repeat(np.round(nearness[:, ::2] * 255).astype(np.uint8)[..., None], 3, 2),
        ],
        axis=1,
    )
    return {
        "color": io.write_image(directory / "c.png", color, 8).read_bytes(),
        "depth": io.write_image(directory / "d.png", nearness, 16).read_bytes(),
        "depth_exr": io.write_image(directory / "d.exr", nearness, 32).read_bytes(),
        "packed": io.write_image(directory / "p.png", packed).read_bytes(),
    }


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(ServerSettings(profiles_dir=tmp_path / "profiles"))) as test_client:
        assert test_client.put("/v1/profiles/small", json=SMALL).status_code == 201
        yield test_client


def _decode(body: bytes, suffix: str, tmp_path: Path) -> np.ndarray:
    path = tmp_path / f"response{suffix}"
    path.write_bytes(body)
    return io.read_color(path)


def _render(client: TestClient, files: dict[str, bytes], **fields: object):  # noqa: ANN202
    upload = {name: (f"{name}.bin", data) for name, data in files.items()}
    data = {"profile": "small", **{key: str(value) for key, value in fields.items()}}
    return client.post("/v1/render", files=upload, data=data)


@contextmanager
def _worker_held(worker: RenderWorker) -> Iterator[None]:
    """The render worker busy with a job of the test's own for the block: requests queue
    behind it."""
    running, release = threading.Event(), threading.Event()

    def hold(_renderer: object) -> None:
        running.set()
        release.wait(30)

    held = worker.submit(hold)
    assert running.wait(10), "the holding job never started"
    try:
        yield
    finally:
        release.set()
        held.result(10)


def _job_counts(metrics: str) -> dict[str, int]:
    """The render worker's jobs by outcome, from /metrics."""
    found = re.findall(r'^lentimux_render_jobs_total\{outcome="(\w+)"\} (\S+)$', metrics, re.M)
    return {outcome: int(float(value)) for outcome, value in found}


def _error(response, status: int, code: str) -> str:  # noqa: ANN001
    assert response.status_code == status, response.text
    body = response.json()
    assert body["error"] == code and body["detail"]
    return body["detail"]


def test_render_panel_png(
    client: TestClient, frame_files: dict[str, bytes], tmp_path: Path
) -> None:
    response = _render(client, {"color": frame_files["color"], "depth": frame_files["depth"]})
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "image/png"
    assert response.headers["x-lentimux-profile"] == "small"
    assert response.headers["x-lentimux-views"] == "4"
    assert response.headers["x-lentimux-quilt"] == "2x2"
    assert response.headers["content-disposition"] == 'inline; filename="panel.png"'
    assert "x-lentimux-gl-renderer" in response.headers
    for stage in ("upload", "decode", "render", "encode"):
        assert float(response.headers[f"x-lentimux-{stage}-ms"]) >= 0.0
    panel = _decode(response.content, ".png", tmp_path)
    assert panel.shape == (180, 320, 3) and panel.dtype == np.uint8
    # direct draws no quilt: no quilt to describe.
    direct = _render(
        client, {"color": frame_files["color"], "depth": frame_files["depth"]}, method="direct"
    )
    assert direct.status_code == 200 and direct.headers["x-lentimux-method"] == "direct"
    assert not {"x-lentimux-quilt", "x-lentimux-tile", "x-lentimux-quilt-suffix"} & set(
        direct.headers
    )


def _library_render(
    frame_files: dict[str, bytes], tmp_path: Path, **settings: object
) -> dict[str, np.ndarray]:
    """What the library renders of the colour + 16-bit depth upload: panel and atlas."""
    from renderer.loading import load_frame
    from renderer.pipeline import Renderer
    from renderer.profiles import parse_profile
    from renderer.views import SynthesisSettings

    (tmp_path / "c.png").write_bytes(frame_files["color"])
    (tmp_path / "d.png").write_bytes(frame_files["depth"])
    loaded = load_frame(tmp_path / "c.png", tmp_path / "d.png")
    profile = parse_profile({"name": "small", **SMALL}, "x")
    with Renderer() as gpu:
        result = gpu.render(
            loaded.frame,
            profile,
            SynthesisSettings(views=4, **settings),
            atlas=True,  # type: ignore[arg-type]
        )
    assert result.panel is not None and result.atlas is not None
    return {"panel": result.panel, "atlas": result.atlas}


def test_the_service_renders_what_the_library_renders(
    client: TestClient, frame_files: dict[str, bytes], tmp_path: Path
) -> None:
    expected = _library_render(frame_files, tmp_path)
    response = _render(client, {"color": frame_files["color"], "depth": frame_files["depth"]})
    np.testing.assert_array_equal(_decode(response.content, ".png", tmp_path), expected["panel"])
    # The depth fields decide the pixels as they do in the library, and are no default.
    files = {"color": frame_files["color"], "depth": frame_files["depth"]}
    moved = _render(client, files, disparity=10, convergence=0.3)
    panel = _decode(moved.content, ".png", tmp_path)
    shifted = _library_render(frame_files, tmp_path, max_disparity=10.0, convergence=0.3)
    np.testing.assert_array_equal(panel, shifted["panel"])
    assert np.abs(panel.astype(int) - expected["panel"]).max() > 0


@pytest.mark.parametrize(
    ("image_format", "suffix", "media"),
    [("tiff", ".tif", "image/tiff"), ("exr", ".exr", "image/x-exr")],
)
def test_atlas_in_other_formats(
    client: TestClient,
    frame_files: dict[str, bytes],
    tmp_path: Path,
    image_format: str,
    suffix: str,
    media: str,
) -> None:
    response = _render(
        client, {"packed": frame_files["packed"]}, output="atlas", format=image_format, bit_depth=16
    )
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == media
    # Named as `render --atlas` names the file: the quilt's suffix (2x2 tiles for 4 views).
    quilt_suffix = response.headers["x-lentimux-quilt-suffix"]
    assert quilt_suffix.startswith("_qs2x2a")
    disposition = f'inline; filename="atlas{quilt_suffix}{suffix}"'
    assert response.headers["content-disposition"] == disposition
    atlas = _decode(response.content, suffix, tmp_path)
    assert atlas.shape == (180, 320, 3)
    # 16 bits asked for and kept: from 16-bit colour, TIFF's codes and EXR's half floats
    # lie between the 8-bit codes (half a code off them, on average), not on them.
    color, _ = make_scene("layers", 160, 90).frame()
    deep = io.write_image(tmp_path / "c16.png", color, 16).read_bytes()
    files = {"color": deep, "depth": frame_files["depth"]}
    fine = _render(client, files, output="atlas", format=image_format, bit_depth=16)
    views = _decode(fine.content, suffix, tmp_path)
    assert views.dtype == (np.uint16 if image_format == "tiff" else np.float32)
    codes = views / (65535.0 if image_format == "tiff" else 1.0) * 255.0
    assert (np.abs(codes - np.round(codes)) > 0.25).mean() > 0.3


def test_packed_halves_are_a_field(client: TestClient, frame_files: dict[str, bytes]) -> None:
    """The packed upload holds two 80x90 halves: squeezed (the default) they are a picture
    twice as wide, 160x90; full, each half is the picture."""
    upload = {"packed": frame_files["packed"]}
    squeezed = _render(client, upload, output="atlas")
    full = _render(client, upload, output="atlas", packed_halves="full")
    assert squeezed.status_code == full.status_code == 200, (squeezed.text, full.text)
    assert squeezed.headers["x-lentimux-quilt-suffix"].endswith("a1.7778")
    assert full.headers["x-lentimux-quilt-suffix"].endswith("a0.8889")
    _error(_render(client, upload, packed_halves="half"), 422, "invalid_option")


def test_errors_name_form_fields_not_flags(
    client: TestClient, frame_files: dict[str, bytes], tmp_path: Path
) -> None:
    colourful = np.random.default_rng(5).integers(0, 256, (90, 160, 3), dtype=np.uint8)
    depth = io.write_image(tmp_path / "d.png", colourful).read_bytes()
    response = _render(client, {"color": frame_files["color"], "depth": depth})
    detail = _error(response, 400, "bad_input")
    assert "name a channel with depth_channel" in detail and "--" not in detail


def test_options_are_honoured(client: TestClient, frame_files: dict[str, bytes]) -> None:
    files = {"color": frame_files["color"], "depth": frame_files["depth_exr"]}
    response = _render(
        client, files, views=9, method="mesh", quilt="3x3", disparity=10, convergence=0.3
    )
    assert response.status_code == 200, response.text
    assert (response.headers["x-lentimux-views"], response.headers["x-lentimux-quilt"]) == (
        "9",
        "3x3",
    )
    assert response.headers["x-lentimux-method"] == "mesh"


def test_lossy_output_is_refused_with_the_reason(
    client: TestClient, frame_files: dict[str, bytes]
) -> None:
    detail = _error(
        _render(client, {"packed": frame_files["packed"]}, format="jpeg"), 400, "lossy_format"
    )
    assert "subpixel" in detail


@pytest.mark.parametrize(
    ("fields", "status", "code"),
    [
        ({"views": 0}, 422, "invalid_option"),
        ({"views": "many"}, 422, "invalid_option"),
        ({"views": "9.0"}, 422, "invalid_option"),  # as --views 9.0 is refused
        ({"views_per_pass": "2.5"}, 422, "invalid_option"),
        ({"convergence": 2}, 422, "invalid_option"),
        ({"method": "magic"}, 422, "invalid_option"),
        ({"output": "both"}, 422, "invalid_option"),
        ({"bit_depth": 12}, 422, "invalid_option"),
        ({"quilt": "2x"}, 422, "invalid_option"),
        ({"colour": "typo"}, 422, "invalid_option"),
        ({"bit_depth": ""}, 422, "invalid_option"),  # empty: never the default
        ({"depth_unknown": "1e39"}, 422, "invalid_option"),
        ({"views": " "}, 422, "invalid_option"),
        ({"depth_channel": ""}, 422, "invalid_option"),
        ({"profile": "nonesuch"}, 404, "profile_not_found"),
    ],
)
def test_bad_options(
    client: TestClient, frame_files: dict[str, bytes], fields: dict, status: int, code: str
) -> None:
    _error(_render(client, {"packed": frame_files["packed"]}, **fields), status, code)


def test_a_misspelt_field_is_told_with_the_nearest(
    client: TestClient, frame_files: dict[str, bytes]
) -> None:
    answer = _render(client, {"packed": frame_files["packed"]}, viewz=9)
    assert _error(answer, 422, "invalid_option") == "viewz: unknown setting (did you mean views?)"
    # The fields that say what the answer is are fields of the form too.
    outpt = _render(client, {"packed": frame_files["packed"]}, outpt="atlas")
    assert _error(outpt, 422, "invalid_option") == "outpt: unknown setting (did you mean output?)"
    colour = client.post("/v1/render", files={"colour": ("c.png", frame_files["color"])})
    detail = _error(colour, 422, "invalid_option")
    assert detail == "colour: unexpected file field (did you mean color?)"


def test_a_disparity_scale_may_be_a_fraction(
    client: TestClient, frame_files: dict[str, bytes]
) -> None:
    files = {"color": frame_files["color"], "depth": frame_files["depth"]}
    answers = [
        _render(client, files, depth_kind="disparity", disparity_scale=scale)
        for scale in ("1/256", "0.00390625")
    ]
    assert [answer.status_code for answer in answers] == [200, 200], answers[0].text
    assert answers[0].content == answers[1].content


def test_option_combinations_are_422_before_any_render(
    tmp_path: Path, frame_files: dict[str, bytes]
) -> None:
    (tmp_path / "small.toml").write_text("[panel]\nwidth = 320\nheight = 180\n")
    # One place in the queue: a request refused in the worker would hold it.
    with TestClient(create_app(ServerSettings(profiles_dir=tmp_path, queue_size=1))) as server:
        packed = {"packed": frame_files["packed"]}
        detail = _error(
            _render(server, packed, method="direct", output="atlas"), 422, "invalid_option"
        )
        assert detail == "output: method direct makes the panel image only, no atlas"
        fine = _render(server, packed, method="mesh", grid="4000x4000")
        assert "grid: 4000x4000 nodes for a " in _error(fine, 422, "invalid_option")
        single = server.get("/v1/patterns/single", params={"profile": "small"})
        assert "give the view" in _error(single, 422, "invalid_option")
        lit = server.get("/v1/patterns/views", params={"profile": "small", "view": 3})
        assert "only the single pattern" in _error(lit, 422, "invalid_option")
        typo = server.get("/v1/patterns/views", params={"profile": "small", "veiw": 3})
        assert "unknown query parameter(s) veiw" in _error(typo, 422, "invalid_option")
        bad_views = server.post("/v1/profiles/lkg/from-visual-json?views=0", content=b"{}")
        _error(bad_views, 422, "invalid_option")  # a query parameter, as a form field is
        fraction = server.post("/v1/profiles/lkg/from-visual-json?views=9.0", content=b"{}")
        assert "views: '9.0' is not a whole number" in _error(fraction, 422, "invalid_option")
        typo_views = server.post("/v1/profiles/lkg/from-visual-json?view=4", content=b"{}")
        assert "unknown query parameter(s) view" in _error(typo_views, 422, "invalid_option")
        twice = server.get("/v1/patterns/views?profile=small&profile=default")
        assert "given twice: profile" in _error(twice, 422, "invalid_option")
        fractional = server.get("/v1/patterns/single", params={"profile": "small", "view": "3.0"})
        assert "view: '3.0' is not a whole number" in _error(fractional, 422, "invalid_option")
        none = server.get("/v1/patterns/views", params={"profile": "small", "views": 0})
        assert _error(none, 422, "invalid_option") == "views: 0 is out of range 1..128"
        assert not (tmp_path / "lkg.toml").exists()
        assert _job_counts(server.get("/metrics").text) == {
            "done": 0,
            "failed": 0,
            "skipped": 0,
            "interrupted": 0,
        }


def test_a_bad_quilt_is_told_in_the_clis_words(
    client: TestClient, frame_files: dict[str, bytes]
) -> None:
    response = _render(client, {"packed": frame_files["packed"]}, quilt="5by5")
    detail = _error(response, 422, "invalid_option")
    assert detail == "quilt: '5by5' is not COLUMNSxROWS, e.g. 5x5"


def test_bad_uploads(client: TestClient, frame_files: dict[str, bytes]) -> None:
    half = frame_files["color"][: len(frame_files["color"]) // 2]
    _error(
        _render(client, {"color": b"GIF89a....", "depth": frame_files["depth"]}),
        415,
        "unsupported_media_type",
    )
    _error(_render(client, {"color": half, "depth": frame_files["depth"]}), 400, "bad_input")
    _error(_render(client, {"color": frame_files["color"]}), 400, "bad_input")
    _error(_render(client, {"color": b"", "depth": frame_files["depth"]}), 400, "bad_input")
    _error(client.post("/v1/render", data={"profile": "small"}), 415, "unsupported_media_type")
    # Formats come from the bytes: a PNG called .exr is still a PNG.
    mislabelled = {
        "color": ("frame.exr", frame_files["color"], "image/x-exr"),
        "depth": ("d.jpg", frame_files["depth"], "image/jpeg"),
    }
    assert (
        client.post("/v1/render", files=mislabelled, data={"profile": "small"}).status_code == 200
    )


def test_a_webp_colour_is_read(
    client: TestClient, frame_files: dict[str, bytes], tmp_path: Path, write_webp: Callable
) -> None:
    png = tmp_path / "c.png"
    png.write_bytes(frame_files["color"])
    webp = write_webp(tmp_path / "c.webp", io.read_color(png))
    as_png = _render(client, {"color": frame_files["color"], "depth": frame_files["depth"]})
    as_webp = _render(client, {"color": webp.read_bytes(), "depth": frame_files["depth"]})
    assert as_webp.status_code == 200, as_webp.text
    assert as_webp.content == as_png.content


def test_a_pfm_depth_map_is_read_upright(
    client: TestClient, frame_files: dict[str, bytes], tmp_path: Path, write_pfm: Callable
) -> None:
    png = tmp_path / "d.png"
    png.write_bytes(frame_files["depth"])
    nearness = io.read_depth(png).values.astype(np.float32) / 65535.0
    exr = io.write_image(tmp_path / "d.exr", nearness, 32)
    pfm = write_pfm(tmp_path / "d.pfm", nearness)
    as_exr = _render(client, {"color": frame_files["color"], "depth": exr.read_bytes()})
    as_pfm = _render(client, {"color": frame_files["color"], "depth": pfm.read_bytes()})
    assert as_pfm.status_code == 200, as_pfm.text
    assert as_pfm.content == as_exr.content


def test_limits(tmp_path: Path, frame_files: dict[str, bytes]) -> None:
    settings = ServerSettings(
        profiles_dir=tmp_path, max_pixels=100 * 100, max_upload_bytes=64 * 1024
    )
    with TestClient(create_app(settings)) as small:
        small.put("/v1/profiles/small", json=SMALL)
        detail = _error(
            _render(small, {"color": frame_files["color"], "depth": frame_files["depth"]}),
            413,
            "too_large",
        )
        assert detail == "color: 160x90 exceeds the limit of 10000 pixels"
        big = {"color": frame_files["color"] + b"\0" * (80 * 1024), "depth": frame_files["depth"]}
        _error(_render(small, big), 413, "too_large")


def test_profiles_resource(client: TestClient, tmp_path: Path) -> None:
    names = {item["name"]: item["source"] for item in client.get("/v1/profiles").json()}
    assert names == {"default": "shipped", "alioscopy-8view": "shipped", "small": "user"}
    assert client.get("/v1/profiles/default").json()["lens"]["pitch"] == 4.5
    stored = tmp_path / "profiles" / "small.toml"
    assert stored.is_file() and "count = 4" in stored.read_text()
    replaced = client.put("/v1/profiles/small", json={**SMALL, "views": {"count": 6}})
    assert replaced.status_code == 200 and replaced.json()["views"]["count"] == 6
    assert not [p for p in stored.parent.iterdir() if p.name.startswith(".")], "no temp files left"
    _error(client.put("/v1/profiles/small", json={"lens": {"pitch": 0}}), 422, "invalid_profile")
    assert client.get("/v1/profiles/small").json()["views"]["count"] == 6, "a bad PUT loses nothing"
    _error(client.put("/v1/profiles/default", json={}), 409, "shipped_profile")
    empty = _error(client.put("/v1/profiles/blank", json={"panel": {}}), 422, "invalid_profile")
    assert empty == "profile blank: holds no settings (a profile sets at least one)"
    assert not (tmp_path / "profiles" / "blank.toml").exists()
    _error(client.delete("/v1/profiles/default"), 409, "shipped_profile")
    assert client.delete("/v1/profiles/small").status_code == 204
    _error(client.get("/v1/profiles/small"), 404, "profile_not_found")
    _error(client.delete("/v1/profiles/small"), 404, "profile_not_found")


@pytest.mark.parametrize(
    ("name", "status", "code"),
    [
        (".hidden", 400, "bad_name"),
        ("a b", 400, "bad_name"),
        ("x" * 80, 400, "bad_name"),
        ("..", 404, "not_found"),  # the URL itself goes up a level: no route there
        ("%2e%2e%2fetc", 404, "not_found"),  # ../etc: a slash in it, no profile route
    ],
)
def test_profile_names_are_checked(client: TestClient, name: str, status: int, code: str) -> None:
    detail = _error(client.put(f"/v1/profiles/{name}", json={}), status, code)
    if code == "bad_name":
        assert "is not a profile name (1-64 letters" in detail


def test_a_name_ending_in_toml_never_reads_a_file_of_the_server(
    tmp_path: Path, frame_files: dict[str, bytes], monkeypatch: pytest.MonkeyPatch
) -> None:
    # load_profile reads "x.toml" as a path: relative to the server's working
    # folder, such a name would serve (or quote) any TOML file there.
    (tmp_path / "planted.toml").write_text("[views]\ncount = 4\n")
    (tmp_path / "pyproject.toml").write_text("[project]\nname = 'secret'\n")
    monkeypatch.chdir(tmp_path)
    with TestClient(create_app(ServerSettings(profiles_dir=tmp_path / "p"))) as server:
        for name in ("planted.toml", "pyproject.toml"):
            _error(server.get(f"/v1/profiles/{name}"), 400, "bad_name")
            _error(server.get("/v1/patterns/views", params={"profile": name}), 400, "bad_name")
            response = _render(server, {"packed": frame_files["packed"]}, profile=name)
            assert "not ending in .toml" in _error(response, 400, "bad_name")
        _error(server.put("/v1/profiles/new.toml", json=SMALL), 400, "bad_name")


def test_tokens_guard_writes(tmp_path: Path, frame_files: dict[str, bytes]) -> None:
    settings = ServerSettings(profiles_dir=tmp_path, token="s3cret", token_for_render=True)
    with TestClient(create_app(settings)) as guarded:
        _error(guarded.put("/v1/profiles/small", json=SMALL), 401, "unauthorized")
        _error(
            guarded.put("/v1/profiles/small", json=SMALL, headers={"Authorization": "Bearer nope"}),
            401,
            "unauthorized",
        )
        ok = guarded.put(
            "/v1/profiles/small", json=SMALL, headers={"Authorization": "Bearer s3cret"}
        )
        assert ok.status_code == 201
        _error(_render(guarded, {"packed": frame_files["packed"]}), 401, "unauthorized")
        assert guarded.get("/v1/profiles").status_code == 200, "reads stay open"
        # Every write: delete and import too.
        _error(guarded.delete("/v1/profiles/small"), 401, "unauthorized")
        imported = guarded.post("/v1/profiles/lkg/from-visual-json", content=b"{}")
        _error(imported, 401, "unauthorized")
        assert guarded.get("/v1/profiles/small").status_code == 200, "still there"
        # The token before the body: a stranger's malformed JSON is told nothing about it.
        json_type = {"content-type": "application/json"}
        _error(guarded.put("/v1/profiles/x", content=b"{", headers=json_type), 401, "unauthorized")


def test_ops_endpoints(client: TestClient, frame_files: dict[str, bytes]) -> None:
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz")
    assert ready.status_code == 200 and ready.json()["gl_renderer"]
    _render(client, {"packed": frame_files["packed"]})
    metrics = client.get("/metrics").text
    assert (
        'lentimux_http_requests_total{method="POST",route="/v1/render",status="200"} 1.0' in metrics
    )
    assert "lentimux_render_seconds_count 1.0" in metrics
    assert "lentimux_queue_depth" in metrics and "lentimux_gl_info{" in metrics
    assert client.get("/docs").status_code == 200
    for probe in ("/healthz", "/readyz"):
        assert client.head(probe).status_code == 200, probe
    spec = client.get("/openapi.json").json()
    assert "/v1/render" in spec["paths"]
    # The errors it describes are the ones sent: {"error", "detail"}, never FastAPI's own.
    assert "HTTPValidationError" not in json.dumps(spec)
    for path, operations in spec["paths"].items():
        for method, operation in operations.items():
            error_schema = operation["responses"]["4XX"]["content"]["application/json"]["schema"]
            assert error_schema == {"$ref": "#/components/schemas/ErrorBody"}, (path, method)
    assert set(spec["components"]["schemas"]["ErrorBody"]["required"]) == {"error", "detail"}
    # Both answers of a create-or-replace are declared: 201 new, 200 replaced.
    for path, method in (
        ("/v1/profiles/{name}", "put"),
        ("/v1/profiles/{name}/from-visual-json", "post"),
    ):
        assert {"200", "201"} <= set(spec["paths"][path][method]["responses"]), (path, method)
    # The render form, which the app reads itself, is described all the same.
    from server.options import RenderOptions

    render = spec["paths"]["/v1/render"]["post"]
    form = render["requestBody"]["content"]["multipart/form-data"]["schema"]["properties"]
    assert {"color", "depth", "packed", "declipse", "output", "format", "bit_depth"} <= set(form)
    assert set(RenderOptions.model_fields) <= set(form)
    assert form["method"]["enum"] == ["raymarch", "mesh", "mrt", "direct", "sweep"]
    assert form["color"]["format"] == "binary" and form["quilt"]["type"] == "string"
    declared = set(render["responses"]["200"]["headers"])
    rendered = _render(client, {"packed": frame_files["packed"]})
    sent = {name for name in rendered.headers if name.lower().startswith("x-lentimux-")}
    assert {name.lower() for name in declared} >= sent, "every header sent is declared"
    # A server without a token asks for none: generated clients are not told to send one.
    assert "securitySchemes" not in spec.get("components", {})
    assert all("security" not in op for ops in spec["paths"].values() for op in ops.values())
    # Described as the route reads them: a visual.json body, the pattern kinds, views.
    visual = spec["paths"]["/v1/profiles/{name}/from-visual-json"]["post"]
    assert (
        visual["requestBody"]["required"] and "application/json" in visual["requestBody"]["content"]
    )
    parameters = {
        p["name"]: p["schema"] for p in spec["paths"]["/v1/patterns/{kind}"]["get"]["parameters"]
    }
    assert parameters["kind"]["enum"] == ["views", "single", "sweep", "ramp"]
    assert parameters["views"]["anyOf"][0] == {"type": "integer", "minimum": 1, "maximum": 128} or (
        parameters["views"].get("minimum") == 1 and parameters["views"].get("maximum") == 128
    ), parameters["views"]
    assert client.head("/metrics").status_code == 200
    assert client.get("/healthz").headers["cache-control"] == "no-store"
    assert client.get("/nowhere").headers["cache-control"] == "no-store"  # errors too
    metrics_media = spec["paths"]["/metrics"]["get"]["responses"]["200"]["content"]
    assert list(metrics_media) == ["text/plain"]
    assert client.get("/metrics").headers["content-type"].startswith("text/plain")
    _error(client.get("/nowhere"), 404, "not_found")
    for invented in ("XYZZY1", "XYZZY2"):
        client.request(invented, "/nowhere")
    counted = client.get("/metrics").text
    for route, status in (("/docs", 200), ("/openapi.json", 200), ("unmatched", 404)):
        label = f'lentimux_http_requests_total{{method="GET",route="{route}",status="{status}"}}'
        assert label in counted
    # Methods a client invents are one series, not one each.
    assert "XYZZY" not in counted
    assert 'lentimux_http_requests_total{method="other",route="unmatched"' in counted


def test_the_metrics_say_when_the_worker_is_busy(client: TestClient) -> None:
    assert "lentimux_render_busy 0.0" in client.get("/metrics").text
    with _worker_held(client.app.state.worker):
        assert "lentimux_render_busy 1.0" in client.get("/metrics").text
    deadline = time.monotonic() + 10
    while "lentimux_render_busy 0.0" not in client.get("/metrics").text:
        assert time.monotonic() < deadline, "still busy after the job"
        time.sleep(0.02)


def test_a_render_past_its_time_is_503_and_dropped_unrun(
    tmp_path: Path, frame_files: dict[str, bytes]
) -> None:
    settings = ServerSettings(profiles_dir=tmp_path, request_timeout_s=0.5)
    with TestClient(create_app(settings)) as slow:
        slow.put("/v1/profiles/small", json=SMALL)
        with _worker_held(slow.app.state.worker):
            response = _render(slow, {"packed": frame_files["packed"]})  # queued behind it
            detail = _error(response, 503, "timeout")
            assert detail == "the request (decoding and render) took longer than 0.5 s"
            assert response.headers["retry-after"]
        # The worker's own count: the held job ran, the dropped one was passed over.
        deadline = time.monotonic() + 10
        while _job_counts(slow.get("/metrics").text)["skipped"] == 0:
            assert time.monotonic() < deadline, "the dropped job was never passed over"
            time.sleep(0.05)
        assert _job_counts(slow.get("/metrics").text) == {
            "done": 1,
            "failed": 0,
            "skipped": 1,
            "interrupted": 0,
        }


def test_importing_over_a_shipped_profile_or_not_text_is_refused(client: TestClient) -> None:
    shipped = client.post("/v1/profiles/default/from-visual-json", content=b"{}")
    assert "shipped profiles cannot be overwritten" in _error(shipped, 409, "shipped_profile")
    binary = client.post("/v1/profiles/lkg/from-visual-json", content=b"\xff\xfe{}")
    assert _error(binary, 422, "invalid_request") == "body: not UTF-8 text"


def test_a_shader_that_does_not_compile_is_500_without_retry(
    tmp_path: Path, frame_files: dict[str, bytes], monkeypatch: pytest.MonkeyPatch
) -> None:
    # An installation with a broken weave shader: no retry will mend it.
    import shutil

    from renderer import shaders
    from renderer.resources import shaders_dir

    broken = tmp_path / "shaders"
    shutil.copytree(shaders_dir(), broken)
    weave = broken / "weave.frag"
    weave.write_text(weave.read_text().replace("void main() {", "void main() {\n    no_such;", 1))
    monkeypatch.setattr(shaders, "shaders_dir", lambda: broken)
    settings = ServerSettings(profiles_dir=tmp_path / "profiles")
    with TestClient(create_app(settings)) as broken_client:
        assert broken_client.put("/v1/profiles/small", json=SMALL).status_code == 201
        files = {"color": frame_files["color"], "depth": frame_files["depth"]}
        response = _render(broken_client, files)
        assert "weave.frag:" in _error(response, 500, "shader_failed")
        assert "retry-after" not in response.headers
        assert broken_client.get("/healthz").status_code == 200  # the worker goes on


def test_an_unexpected_error_is_a_bare_500_and_its_traceback_is_logged(
    client: TestClient,
    frame_files: dict[str, bytes],
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    import server.app

    def broken_encode(*_: object, **__: object) -> bytes:
        raise RuntimeError("encoder exploded")

    monkeypatch.setattr(server.app, "encode", broken_encode)
    with caplog.at_level("ERROR", logger="uvicorn.error"):
        response = _render(client, {"color": frame_files["color"], "depth": frame_files["depth"]})
    assert _error(response, 500, "internal") == "internal error"  # nothing of the bug leaks
    assert response.headers["cache-control"] == "no-store"  # as every answer
    logged = [record for record in caplog.records if record.exc_info]
    assert logged, "the failure left no trace in the server's log"
    assert "encoder exploded" in caplog.text and "broken_encode" in caplog.text
    assert client.get("/healthz").status_code == 200


@pytest.mark.parametrize(
    ("failure", "status", "code", "retry_after"),
    [
        (GPUError("the GL context was lost"), 503, "gpu_unavailable", "5"),
        (LentimuxError("the render went wrong"), 500, "render_failed", None),
    ],
)
def test_a_render_that_fails_is_answered_by_its_kind_and_the_worker_goes_on(
    client: TestClient,
    frame_files: dict[str, bytes],
    monkeypatch: pytest.MonkeyPatch,
    failure: Exception,
    status: int,
    code: str,
    retry_after: str | None,
) -> None:
    from renderer.pipeline import Renderer

    render = Renderer.render
    failures = [failure]

    def fails_once(self: Renderer, *args: object, **kwargs: object) -> object:
        if failures:
            raise failures.pop()
        return render(self, *args, **kwargs)

    monkeypatch.setattr(Renderer, "render", fails_once)
    files = {"color": frame_files["color"], "depth": frame_files["depth"]}
    failed = _render(client, files)
    assert _error(failed, status, code) == str(failure)
    assert failed.headers.get("retry-after") == retry_after
    assert _render(client, files).status_code == 200  # the worker went on
    assert _job_counts(client.get("/metrics").text) == {
        "done": 1,
        "failed": 1,
        "skipped": 0,
        "interrupted": 0,
    }


def test_readyz_is_503_once_the_worker_is_gone(tmp_path: Path) -> None:
    with TestClient(create_app(ServerSettings(profiles_dir=tmp_path))) as server:
        assert server.get("/readyz").status_code == 200
        server.app.state.worker.stop()
        assert _error(server.get("/readyz"), 503, "not_ready")
        probe = server.head("/readyz")
        assert probe.status_code == 503 and probe.content == b""
        assert server.get("/healthz").status_code == 200  # the process is still up


def test_a_full_queue_answers_503_and_the_worker_survives(
    tmp_path: Path, frame_files: dict[str, bytes]
) -> None:
    # HTTP-layer test: the worker is held busy by a job of the test's own.
    with TestClient(create_app(ServerSettings(profiles_dir=tmp_path, queue_size=1))) as busy:
        busy.put("/v1/profiles/small", json=SMALL)
        worker = busy.app.state.worker
        release = threading.Event()
        running = threading.Event()

        def hold(_renderer: object) -> None:
            running.set()
            release.wait(30)

        def fail(_renderer: object) -> None:
            raise RuntimeError("a job that breaks")

        held = worker.submit(hold)
        assert running.wait(10), "the holding job never started"
        queued = worker.submit(fail)  # fills the one queue slot
        response = _render(busy, {"packed": frame_files["packed"]})
        assert _error(response, 503, "queue_full") == "the render queue is full; retry shortly"
        assert response.headers["retry-after"]
        # Told before the upload is read: not even a body that is no form is looked at.
        unread = busy.post("/v1/render", content=b"no form", headers={"content-type": "text/plain"})
        _error(unread, 503, "queue_full")
        assert unread.headers["connection"] == "close" and unread.headers["retry-after"] == "1"
        _error(busy.get("/readyz"), 503, "queue_full")
        probed = busy.head("/readyz")
        assert probed.status_code == 503 and probed.headers["retry-after"] == "1"
        release.set()
        held.result(10)
        with pytest.raises(RuntimeError):
            queued.result(10)
        assert _render(busy, {"packed": frame_files["packed"]}).status_code == 200


def test_stopping_the_worker_cancels_what_is_queued_and_closes_the_renderer() -> None:
    # A server going away renders nothing more for clients it will not answer, and does
    # not wait for them: the running job ends, the queued ones are cancelled.
    from concurrent.futures import CancelledError

    worker = RenderWorker(queue_size=4)
    worker.start()
    running, release = threading.Event(), threading.Event()
    rendered: list[int] = []

    def hold(_renderer: object) -> str:
        running.set()
        release.wait(30)
        return "held"

    def job(number: int):  # noqa: ANN202 - a job for the worker
        return lambda _renderer: rendered.append(number)

    held = worker.submit(hold)
    assert running.wait(10), "the holding job never started"
    queued = [worker.submit(job(number)) for number in range(4)]  # the queue is full
    stopper = threading.Thread(target=worker.stop)
    stopper.start()
    deadline = time.monotonic() + 10
    while not worker._stopping:  # stop() has begun: it took the queue before the release
        assert time.monotonic() < deadline
        time.sleep(0.01)
    release.set()
    stopper.join(10)
    assert not stopper.is_alive() and not worker.alive, "stopped promptly"
    assert held.result(1) == "held" and rendered == []
    for future in queued:
        with pytest.raises(CancelledError):
            future.result(1)
    with pytest.raises(GPUError, match="not running"):
        worker.submit(job(9))


def test_a_running_job_no_one_waits_for_stops_at_its_next_pass() -> None:
    """abandon() drops a queued job and interrupts a running one; stop() interrupts the
    one running. Either way the worker counts it, and renders on (abandon) or ends."""
    from renderer.errors import RenderInterrupted
    from renderer.frame import Frame
    from renderer.profiles import load_profile
    from renderer.views import SynthesisSettings

    frame = Frame(*make_scene("layers", 64, 36).frame())
    settings = SynthesisSettings(views=4, max_disparity=8.0, method="mesh", mesh_draw="passes")
    worker = RenderWorker(queue_size=4)
    worker.start()
    outcomes: list[str] = []
    worker.on_outcome = outcomes.append
    began, go_on = threading.Event(), threading.Event()

    def render_when_told(renderer: object) -> object:
        # The render begins once the test has abandoned it: no race with its passes.
        began.set()
        assert go_on.wait(10)
        return renderer.render(frame, load_profile("default"), settings)  # type: ignore[attr-defined]

    try:
        running = worker.submit(render_when_told)
        assert began.wait(10), "the job never started"
        queued = worker.submit(lambda _renderer: "rendered")
        worker.abandon(queued)
        worker.abandon(running)
        go_on.set()
        with pytest.raises(RenderInterrupted):
            running.result(30)
        assert queued.cancelled()
        assert worker.submit(lambda _renderer: "rendered").result(10) == "rendered"
        assert outcomes == ["interrupted", "skipped", "done"], outcomes
        # The server going away: stop() interrupts the job running as it is called.
        began.clear()
        go_on.clear()
        last = worker.submit(render_when_told)
        assert began.wait(10)
        stopper = threading.Thread(target=worker.stop)
        stopper.start()
        deadline = time.monotonic() + 10
        while not (worker._running is not None and worker._running[1].is_set()):
            assert time.monotonic() < deadline, "stop() never interrupted the running job"
            time.sleep(0.01)
        go_on.set()
        stopper.join(30)
        assert not worker.alive
        with pytest.raises(RenderInterrupted):
            last.result(1)
        assert outcomes[-1] == "interrupted"
    finally:
        go_on.set()
        worker.stop()


def test_a_job_cancelled_while_queued_gives_its_place_back_at_once() -> None:
    # A client that left frees its place in the queue then, not when the worker
    # reaches its job: until then a full queue of jobs no one waits for refused others.
    from server.worker import QueueFull

    worker = RenderWorker(queue_size=2)
    worker.start()
    rendered: list[str] = []
    try:
        with _worker_held(worker):
            frame = np.zeros((1080, 1920, 3), np.uint8)  # what a queued job holds on to
            held_frame = weakref.ref(frame)
            left = worker.submit(lambda _renderer, frame=frame: rendered.append(str(frame.size)))
            del frame
            worker.submit(lambda _renderer: rendered.append("stayed"))
            assert worker.saturated and worker.depth == 2
            with pytest.raises(QueueFull):
                worker.submit(lambda _renderer: rendered.append("refused"))
            assert left.cancel()
            assert worker.depth == 1 and not worker.saturated
            # ... and its job, with the frame it holds, is let go then too.
            gc.collect()
            assert held_frame() is None, "a cancelled job's frame is still held"
            late = worker.submit(lambda _renderer: rendered.append("late"))
            assert worker.saturated
        late.result(10)
        assert rendered == ["stayed", "late"] and worker.depth == 0
    finally:
        worker.stop()


def test_places_held_for_uploads_count_against_the_queue() -> None:
    """A request reserves its place before it reads its upload: a burst of uploads is
    refused before it is in memory, not after each is decoded."""
    from server.worker import QueueFull

    worker = RenderWorker(queue_size=2)
    worker.start()
    try:
        with _worker_held(worker):
            first, second = worker.reserve(), worker.reserve()
            assert worker.saturated and worker.depth == 0, "held, not queued"
            with pytest.raises(QueueFull):
                worker.reserve()
            with pytest.raises(QueueFull):
                worker.submit(lambda _renderer: None)  # no place of its own
            queued = worker.submit(lambda _renderer: "rendered", first)  # in its own place
            assert worker.depth == 1 and worker.saturated
            second.release()
            second.release()  # twice: given back once
            assert not worker.saturated
            first.release()  # taken by its job: nothing to give back
            assert worker.depth == 1 and not worker.saturated
            third = worker.reserve()
            assert worker.saturated
        assert queued.result(10) == "rendered"
        third.release()
        assert not worker.saturated
    finally:
        worker.stop()


def test_a_request_whose_job_the_stopping_worker_cancels_is_told(
    tmp_path: Path, frame_files: dict[str, bytes]
) -> None:
    with TestClient(create_app(ServerSettings(profiles_dir=tmp_path))) as server:
        server.put("/v1/profiles/small", json=SMALL)
        worker = server.app.state.worker
        answers: list[object] = []
        asking = threading.Thread(
            target=lambda: answers.append(_render(server, {"packed": frame_files["packed"]}))
        )
        stopper = threading.Thread(target=worker.stop)
        with _worker_held(worker):
            asking.start()
            deadline = time.monotonic() + 10
            while worker.depth == 0:  # the request's job queued
                assert time.monotonic() < deadline, "the request's job never queued"
                time.sleep(0.01)
            stopper.start()
            asking.join(10)
        stopper.join(10)
        (answer,) = answers
        assert _error(answer, 503, "shutting_down") == "the server is shutting down"


def test_serve_refuses_an_open_bind_without_a_token() -> None:
    import os
    import subprocess
    import sys

    def serve_on_every_address(token: str | None) -> subprocess.CompletedProcess[str]:
        env = {k: v for k, v in os.environ.items() if k != "LENTIMUX_TOKEN"}
        if token is not None:
            env["LENTIMUX_TOKEN"] = token
        return subprocess.run(
            [sys.executable, "-m", "server.cli", "serve", "--host", "0.0.0.0", "--port", "0"],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=Path(__file__).resolve().parents[1],
            env=env,
        )

    done = serve_on_every_address(None)
    assert done.returncode == 2
    assert "without a token" in done.stderr
    # An empty token is no token: refused, not matched by an empty header.
    empty = serve_on_every_address(" ")
    assert empty.returncode == 2
    assert "LENTIMUX_TOKEN: is empty; give a token, or unset it" in empty.stderr
    with pytest.raises(ValidationError, match="is empty"):
        ServerSettings(token="")
    with pytest.raises(ValidationError, match="white space"):
        ServerSettings(token=" secret ")  # HTTP trims headers: it could never match
    assert ServerSettings(token="secret").token == "secret"


def test_serve_refuses_a_file_for_its_profiles_folder(tmp_path: Path) -> None:
    taken = tmp_path / "keep.png"
    taken.write_bytes(b"not a folder")
    done = lentimux("serve", "--profiles-dir", taken, "--port", 0)
    assert done.returncode == 2
    assert f"--profiles-dir: {taken} is a file, not a folder of profiles" in done.stderr
    assert taken.read_bytes() == b"not a folder"


def test_a_pattern_for_another_view_count_and_its_notes(client: TestClient, tmp_path: Path) -> None:
    """As `lentimux pattern --views N`: the default lens (9 phases) shows 9 of 25 views,
    and never view 0 of them."""
    from renderer.profiles import load_profile
    from renderer.weave import LensGeometry, nearest_views, view_positions

    response = client.get("/v1/patterns/single", params={"views": 25, "view": 0})
    assert response.status_code == 200, response.text
    notes = response.headers["X-Lentimux-Notes"]
    assert "lens shows 9 of the 25 views" in notes and "never shows view 0 of 25" in notes
    assert not _decode(response.content, ".png", tmp_path).any()  # black, as the note says
    lit = client.get("/v1/patterns/single", params={"views": 25, "view": 1})
    assert "never shows" not in lit.headers["X-Lentimux-Notes"]
    # The subpixels the lens gives view 1 of 25 (the weave's formula in numpy) are lit.
    geometry = LensGeometry.from_profile(load_profile("default").with_views(25))
    view_one = nearest_views(view_positions(geometry), 25, geometry.invert) == 1
    np.testing.assert_array_equal(_decode(lit.content, ".png", tmp_path), view_one * 255)
    plain = client.get("/v1/patterns/views")
    assert plain.status_code == 200 and "X-Lentimux-Notes" not in plain.headers


def test_patterns_take_a_profile_name_and_the_render_token(
    tmp_path: Path, frame_files: dict[str, bytes]
) -> None:
    settings = ServerSettings(profiles_dir=tmp_path, token="s3cret", token_for_render=True)
    (tmp_path / "small.toml").write_text("[panel]\nwidth = 320\nheight = 180\n[views]\ncount = 4\n")
    with TestClient(create_app(settings)) as guarded:
        bearer = {"Authorization": "Bearer s3cret"}
        # The OpenAPI document asks for the token wherever the server does: bearer.
        spec = guarded.get("/openapi.json").json()
        (scheme,) = spec["components"]["securitySchemes"].values()
        assert scheme["scheme"] == "bearer"
        for path, method in (
            ("/v1/profiles/{name}", "put"),
            ("/v1/profiles/{name}", "delete"),
            ("/v1/profiles/{name}/from-visual-json", "post"),
            ("/v1/render", "post"),
            ("/v1/patterns/{kind}", "get"),
        ):
            assert spec["paths"][path][method]["security"], (path, method)
        assert "security" not in spec["paths"]["/v1/profiles"]["get"]
        _error(guarded.get("/v1/patterns/views?profile=small"), 401, "unauthorized")
        # The token first: a stranger's bad query is told nothing about it.
        _error(guarded.get("/v1/patterns/single?view=abc"), 401, "unauthorized")
        shown = guarded.get("/v1/patterns/views?profile=small", headers=bearer)
        assert shown.status_code == 200 and shown.headers["x-lentimux-profile"] == "small"
        assert shown.headers["content-disposition"] == 'inline; filename="pattern_views.png"'
        for path in (str(tmp_path / "small.toml"), "/etc/nothing.toml"):
            _error(
                guarded.get("/v1/patterns/views", params={"profile": path}, headers=bearer),
                400,
                "bad_name",
            )


def test_work_over_the_pixel_limit_is_refused_before_it_starts(
    tmp_path: Path, frame_files: dict[str, bytes]
) -> None:
    settings = ServerSettings(profiles_dir=tmp_path, max_panel_pixels=320 * 180)
    with TestClient(create_app(settings)) as small:
        huge = {"panel": {"width": 16384, "height": 16384}, "views": {"count": 128}}
        # Not stored by a client (it could never render here); one put there by hand
        # is refused before its work starts.
        assert "panel 16384x16384" in _error(
            small.put("/v1/profiles/huge", json=huge), 413, "too_large"
        )
        (tmp_path / "huge.toml").write_text(
            "[panel]\nwidth = 16384\nheight = 16384\n[views]\ncount = 128\n"
        )
        detail = _error(small.get("/v1/patterns/views?profile=huge"), 413, "too_large")
        assert "panel 16384x16384" in detail
        files = {"color": frame_files["color"], "depth": frame_files["depth"]}
        _error(_render(small, files, profile="huge"), 413, "too_large")
        assert small.put("/v1/profiles/small", json=SMALL).status_code == 201
        detail = _error(_render(small, files, method="mesh", grid="4000x4000"), 413, "too_large")
        assert detail.startswith("grid:")
        unused = _render(small, files, method="raymarch", grid="4000x4000")  # read by no one
        assert unused.status_code == 200, unused.text
        assert "grid has no effect" in unused.headers["x-lentimux-notes"]
        targets = _render(small, files, method="mrt", view_size="320x180")  # 4 views of them
        assert _error(targets, 413, "too_large").startswith("view_size: 4 views of 320x180")
        fits = _render(small, files, method="mrt", view_size="80x45", output="atlas")
        assert fits.status_code == 200, fits.text
        bad = _render(small, files, method="mrt", view_size="80")
        assert "view_size: '80' is not WIDTHxHEIGHT" in _error(bad, 422, "invalid_option")


def test_a_streamed_body_over_the_limit_is_413_for_profiles_too(tmp_path: Path) -> None:
    settings = ServerSettings(profiles_dir=tmp_path, max_upload_bytes=1024)

    def chunks() -> Iterator[bytes]:
        yield b'{"description": "'
        for _ in range(8):
            yield b"x" * 512
        yield b'"}'

    with TestClient(create_app(settings)) as small:
        response = small.put(
            "/v1/profiles/chunked",
            content=chunks(),
            headers={"content-type": "application/json"},
        )
        _error(response, 413, "too_large")
        assert not (tmp_path / "chunked.toml").exists()


def test_a_query_parameter_of_the_wrong_type_is_named_as_sent(client: TestClient) -> None:
    bad = client.get("/v1/patterns/single", params={"profile": "small", "view": "NaN"})
    detail = _error(bad, 422, "invalid_option")
    assert detail.startswith("view: "), detail
    views = client.post("/v1/profiles/lkg/from-visual-json?views=zero", content=b"{}")
    assert _error(views, 422, "invalid_option").startswith("views: ")
    # Whole numbers in ASCII digits, as a client writes them: int() reads more.
    for odd in ("1_0", "\u0669"):
        refused = client.get("/v1/patterns/views", params={"profile": "small", "views": odd})
        assert _error(refused, 422, "invalid_option").startswith("views: "), odd
    # What a message quotes of the request is cut: a megabyte of it is not sent back.
    long = client.get("/v1/patterns/views", params={"profile": "small", "views": "9" * 5000})
    assert len(_error(long, 422, "invalid_option")) < 2100


def test_a_frame_wider_than_the_gl_textures_is_refused_before_it_is_queued(
    client: TestClient, tmp_path: Path
) -> None:
    color = io.write_image(tmp_path / "wide.png", np.zeros((2, 20000, 3), np.uint8))
    depth = io.write_image(tmp_path / "wide_d.png", np.zeros((2, 20000), np.uint16), 16)
    response = _render(client, {"color": color.read_bytes(), "depth": depth.read_bytes()})
    detail = _error(response, 400, "bad_input")
    assert detail.startswith("color: image of 20000x2 exceeds the GL texture limit of ")
    metrics = client.get("/metrics").text
    assert 'lentimux_render_jobs_total{outcome="failed"} 0.0' in metrics, "never queued"


def test_a_method_a_path_does_not_answer_lists_every_one_it_does(client: TestClient) -> None:
    """405 with Allow naming the methods of every route of the path (RFC 9110 15.5.6),
    not only the first route's."""
    for method, path, allowed in (
        ("OPTIONS", "/v1/profiles/tiny", "DELETE, GET, PUT"),
        ("POST", "/healthz", "GET, HEAD"),
        ("DELETE", "/v1/render", "POST"),
    ):
        answer = client.request(method, path)
        _error(answer, 405, "method_not_allowed")
        assert answer.headers["allow"] == allowed, (method, path)


def test_unknown_query_parameters_are_refused(
    client: TestClient, frame_files: dict[str, bytes]
) -> None:
    upload = {"packed": ("p.png", frame_files["packed"])}
    response = client.post("/v1/render?views=3", files=upload, data={"profile": "small"})
    assert "views" in _error(response, 422, "invalid_option")
    for method, path in [
        ("GET", "/v1/profiles"),
        ("GET", "/v1/profiles/small"),
        ("PUT", "/v1/profiles/small"),
        ("DELETE", "/v1/profiles/small"),
    ]:
        refused = client.request(method, f"{path}?replace=1", json=SMALL)
        detail = _error(refused, 422, "invalid_option")
        assert detail == "unknown query parameter(s) replace", (method, path)
    assert client.get("/v1/profiles/small").status_code == 200, "the refused DELETE kept it"
    assert client.get("/healthz?probe=1").status_code == 200  # probes may add what they like


def test_media_types_in_any_case(client: TestClient, frame_files: dict[str, bytes]) -> None:
    parts = b"".join(
        b'--XYZ\r\nContent-Disposition: form-data; name="%s"; filename="%s.png"\r\n\r\n%s\r\n'
        % (name.encode(), name.encode(), frame_files[name])
        for name in ("color", "depth")
    )
    body = parts + b'--XYZ\r\nContent-Disposition: form-data; name="profile"\r\n\r\nsmall\r\n'
    body += b"--XYZ--\r\n"
    response = client.post(
        "/v1/render",
        content=body,
        headers={"content-type": "Multipart/Form-Data; boundary=XYZ"},
    )
    assert response.status_code == 200, response.text
    put = client.put(
        "/v1/profiles/cased",
        content=b'{"views": {"count": 5}}',
        headers={"content-type": "Application/JSON"},
    )
    assert put.status_code == 201, put.text


def test_a_profile_body_over_a_mebibyte_is_refused_and_nothing_stored(client: TestClient) -> None:
    # Every listing sends every stored profile whole: one huge profile would weigh on all.
    huge = {**SMALL, "description": "x" * (1024 * 1024)}
    detail = _error(client.put("/v1/profiles/huge", json=huge), 413, "too_large")
    assert detail == "body: a profile is at most 1048576 bytes"
    _error(client.get("/v1/profiles/huge"), 404, "profile_not_found")
    padded = b'{"serial": "' + b"x" * (1024 * 1024) + b'"}'
    imported = client.post("/v1/profiles/huge/from-visual-json", content=padded)
    _error(imported, 413, "too_large")
    assert client.put("/v1/profiles/huge", json={**SMALL, "description": "fits"}).status_code == 201


def test_a_long_profile_name_is_told_the_limit(client: TestClient) -> None:
    detail = _error(client.put("/v1/profiles/" + "a" * 65, json=SMALL), 400, "bad_name")
    assert "1-64 letters" in detail


def test_messages_name_the_form_field(client: TestClient, frame_files: dict[str, bytes]) -> None:
    half = frame_files["color"][: len(frame_files["color"]) // 2]
    for cut in (half, frame_files["color"][:30]):  # the pixels, or the header itself, cut short
        detail = _error(
            _render(client, {"color": cut, "depth": frame_files["depth"]}), 400, "bad_input"
        )
        assert detail.startswith("color: ") and "color.png" not in detail


def test_profile_folder_problems_are_the_servers(tmp_path: Path) -> None:
    folder = tmp_path / "profiles"
    folder.mkdir()
    (folder / "broken.toml").write_text("[lens]\npitch = -1\n")
    (folder / "odd.toml").mkdir()  # a directory with a profile's name
    (folder / "deep.toml").write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    (folder / "default.toml").write_text("[views]\ncount = 4\n")  # never used: shipped wins
    with TestClient(create_app(ServerSettings(profiles_dir=folder))) as server:
        everything = server.get("/v1/profiles").json()
        listed = {item["name"]: item for item in everything if "error" not in item}
        listed |= {item["name"]: item for item in everything if "error" in item}
        assert "odd" not in listed
        shipped = [item for item in everything if item["name"] == "default"]
        assert [item["source"] for item in shipped] == ["shipped", "user"]
        assert shipped[0]["views"]["count"] == 9
        assert shipped[1]["error"] == (
            "default.toml: not used: default is a shipped profile (rename the file)"
        )
        assert listed["deep"]["error"] == "deep.toml: not valid TOML: nested too deeply"
        _error(server.get("/v1/profiles/deep"), 422, "invalid_profile")
        unknown = server.get("/v1/patterns/views", params={"profile": "nope"})
        assert "available: " in _error(unknown, 404, "profile_not_found")
        assert listed["broken"]["error"].startswith("broken.toml: lens.pitch")
        assert str(folder) not in listed["broken"]["error"]
        for answer in (
            server.get("/v1/profiles/broken"),
            server.get("/v1/patterns/views", params={"profile": "broken"}),
        ):
            detail = _error(answer, 422, "invalid_profile")
            assert detail.startswith("broken.toml: lens.pitch") and str(folder) not in detail
        (folder / "taken.toml").mkdir()
        _error(server.put("/v1/profiles/taken", json=SMALL), 500, "profile_storage")
    plain = tmp_path / "not-a-folder"
    with TestClient(create_app(ServerSettings(profiles_dir=plain))) as server:
        plain.write_text("x")  # a file where the folder would go, after the start
        _error(server.put("/v1/profiles/small", json=SMALL), 500, "profile_storage")
    with pytest.raises(ValidationError, match="is a file, not a folder of profiles"):
        ServerSettings(profiles_dir=plain)  # ... and refused at the start


def test_concurrent_deletes_answer_204_or_404(client: TestClient) -> None:
    statuses: list[int] = []
    for _ in range(5):
        assert client.put("/v1/profiles/gone", json=SMALL).status_code in (200, 201)
        threads = [
            threading.Thread(
                target=lambda: statuses.append(client.delete("/v1/profiles/gone").status_code)
            )
            for _ in range(4)
        ]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    assert set(statuses) <= {204, 404} and statuses.count(204) == 5


def test_concurrent_writes_of_a_new_profile_create_it_once(client: TestClient) -> None:
    def put(name: str, statuses: list[int]) -> None:
        statuses.append(client.put(f"/v1/profiles/{name}", json=SMALL).status_code)

    for attempt in range(3):
        statuses: list[int] = []
        threads = [threading.Thread(target=put, args=(f"new{attempt}", statuses)) for _ in range(4)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        assert sorted(statuses) == [200, 200, 200, 201], statuses


def test_serve_names_the_flag_or_variable_at_fault() -> None:
    import socket

    from cli_process import lentimux

    port = lentimux("serve", "--port", "99999")
    assert port.returncode == 2 and port.stderr.strip() == (
        "lentimux: error: --port: Input should be less than or equal to 65535"
    )
    queue = lentimux("serve", "--port", "0", env={"LENTIMUX_QUEUE_SIZE": "abc"})
    assert queue.returncode == 2 and "LENTIMUX_QUEUE_SIZE: Input should be a valid integer" in (
        queue.stderr
    )
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        busy = lentimux("serve", "--port", taken.getsockname()[1])
    assert busy.returncode == 2 and "cannot listen on 127.0.0.1" in busy.stderr
    assert len(busy.stderr.strip().splitlines()) == 1, busy.stderr
    open_renders = lentimux("serve", "--port", "0", env={"LENTIMUX_TOKEN_FOR_RENDER": "1"})
    assert open_renders.returncode == 2 and open_renders.stderr.strip() == (
        "lentimux: error: LENTIMUX_TOKEN_FOR_RENDER asks renders for a token, "
        "but LENTIMUX_TOKEN sets none: renders would be open to anyone"
    )
    grace = lentimux("serve", "--port", "0", env={"LENTIMUX_SHUTDOWN_GRACE_S": "-1"})
    assert grace.returncode == 2 and "LENTIMUX_SHUTDOWN_GRACE_S: Input should be greater" in (
        grace.stderr
    )
    device = lentimux("serve", "--device", "7", "--port", "0")
    assert device.returncode == 2 and len(device.stderr.strip().splitlines()) == 1, device.stderr
    assert "there is no EGL device 7" in device.stderr


def test_bodies_that_are_not_json_are_told_so(client: TestClient) -> None:
    response = client.put(
        "/v1/profiles/x", content=b"not json", headers={"content-type": "application/json"}
    )
    assert _error(response, 422, "invalid_request").startswith("body: not valid JSON")
    empty = client.post("/v1/profiles/lkg/from-visual-json")
    assert _error(empty, 422, "invalid_request") == "body: a JSON object is required"
    for content, kind in [
        (b"[views]\ncount = 4\n", "application/toml"),
        (b"[1, 2]", "application/json"),
        (b"views=4", "application/x-www-form-urlencoded"),
    ]:
        response = client.put("/v1/profiles/x", content=content, headers={"content-type": kind})
        detail = _error(response, 422, "invalid_request")
        assert detail == "body: a JSON object is required (Content-Type: application/json)"


def test_a_profile_body_is_read_as_strictly_as_a_profile_file(client: TestClient) -> None:
    """A key twice (a TOML file refuses it; JSON would keep the last) and a lone surrogate
    (valid JSON, but no text a file could hold) are 422, and what was stored stays."""
    json_body = {"content-type": "application/json"}
    stored = client.put("/v1/profiles/strict", json={"views": {"count": 9}})
    assert stored.status_code == 201, stored.text
    for body, named in [
        (b'{"views": {"count": 9}, "views": {"count": 7}}', "views: given twice"),
        (b'{"description": "\\ud800"}', "description: holds a lone surrogate"),
        (b'{"views": {"count": 7}, "description": "\\udc00"}', "description: holds a lone"),
    ]:
        response = client.put("/v1/profiles/strict", content=body, headers=json_body)
        assert named in _error(response, 422, "invalid_request"), body
    assert client.get("/v1/profiles/strict").json()["views"]["count"] == 9
    calibration = client.post(
        "/v1/profiles/lkg/from-visual-json", content=b'{"serial": "\\ud800", "pitch": 1}'
    )
    assert "serial: holds a lone surrogate" in _error(calibration, 422, "invalid_profile")
    assert client.get("/v1/profiles/lkg").status_code == 404
    # `lentimux profiles import` is a command: a profile of the name could not be shown.
    word = client.put("/v1/profiles/import", json={"views": {"count": 9}})
    assert "`lentimux profiles import`" in _error(word, 400, "bad_name")
    from test_formats_cli import VISUAL_JSON

    word = client.post("/v1/profiles/import/from-visual-json", json=VISUAL_JSON)
    assert "`lentimux profiles import`" in _error(word, 400, "bad_name")


def test_a_depth_option_out_of_order_is_named_as_the_field(
    client: TestClient, frame_files: dict[str, bytes]
) -> None:
    files = {"color": frame_files["color"], "depth": frame_files["depth"]}
    response = _render(client, files, depth_kind="metric", near=10, far=1)
    assert _error(response, 422, "invalid_option").startswith("near: must be less than far")


def test_options_without_effect_are_noted_in_a_header(
    client: TestClient, frame_files: dict[str, bytes]
) -> None:
    response = _render(client, {"packed": frame_files["packed"]}, grid="64x36")
    assert response.status_code == 200, response.text
    assert response.headers["x-lentimux-notes"] == (
        "grid has no effect with method raymarch (only with mesh, mrt)"
    )
    plain = _render(client, {"packed": frame_files["packed"]})
    assert "x-lentimux-notes" not in plain.headers
    files = {"color": frame_files["color"], "depth": frame_files["depth"]}
    halves = _render(client, files, packed_halves="full")
    assert halves.headers["x-lentimux-notes"] == (
        "packed_halves has no effect without packed or declipse"
    )
    # Views the panel's lens never shows (the default lens has nine phases); a quilt shows all.
    unseen = _render(client, files, profile="default", views=25)
    assert unseen.status_code == 200, unseen.text
    assert "lens shows 9 of the 25 views" in unseen.headers["x-lentimux-notes"]
    quilt = _render(client, files, profile="default", views=25, output="atlas")
    assert quilt.status_code == 200 and "x-lentimux-notes" not in quilt.headers


def test_the_method_asked_for_is_the_one_rendered_over_http(
    client: TestClient, frame_files: dict[str, bytes], tmp_path: Path
) -> None:
    files = {"color": frame_files["color"], "depth": frame_files["depth"]}
    atlas = _render(client, files, method="sweep", output="atlas")
    assert atlas.status_code == 200, atlas.text
    assert atlas.headers["x-lentimux-method"] == "sweep"
    quilt = _decode(atlas.content, ".png", tmp_path)
    raymarch = _decode(_render(client, files, output="atlas").content, ".png", tmp_path)
    assert quilt.shape == raymarch.shape
    assert np.abs(quilt.astype(int) - raymarch).mean() < 3.0  # the same views, as a quilt
    assert not np.array_equal(quilt, raymarch), "sweep's own views, not raymarch's"
    # Exactly what the command line's sweep makes of the same frame and profile.
    np.testing.assert_array_equal(quilt, _cli_render(tmp_path, files, "--method", "sweep"))
    mesh = _render(client, files, method="mesh", grid="80x45", output="atlas")
    assert mesh.status_code == 200, mesh.text
    np.testing.assert_array_equal(
        _decode(mesh.content, ".png", tmp_path),
        _cli_render(tmp_path, files, "--method", "mesh", "--grid", "80x45"),
    )


def _cli_render(tmp_path: Path, files: dict[str, bytes], *options: object) -> np.ndarray:
    """The quilt `lentimux render` makes of these files for the client's profile small."""
    for name, data in files.items():
        (tmp_path / f"cli_{name}.png").write_bytes(data)
    done = lentimux(
        "render",
        "--color",
        tmp_path / "cli_color.png",
        "--depth",
        tmp_path / "cli_depth.png",
        "--profile",
        "small",
        "--profiles-dir",
        tmp_path / "profiles",
        "--atlas",
        tmp_path / "cli_quilt.png",
        *options,
    )
    assert done.returncode == 0, done.stderr
    (quilt,) = tmp_path.glob("cli_quilt_qs*.png")
    image = io.read_color(quilt)
    quilt.unlink()
    return image


def test_an_exr_answer_holds_linear_light_of_an_srgb_frame(
    client: TestClient, frame_files: dict[str, bytes], tmp_path: Path
) -> None:
    # PNG answers hold the frame's sRGB codes; EXR ones the light they stand for
    # (rendered in float: the 8-bit codes are that light coded and rounded).
    from renderer.color import linear_to_srgb

    files = {"color": frame_files["color"], "depth": frame_files["depth"]}
    as_png = _render(client, files)
    as_exr = _render(client, files, format="exr")
    assert as_png.status_code == 200 and as_exr.status_code == 200, as_exr.text
    codes = _decode(as_png.content, ".png", tmp_path)
    assert codes.dtype == np.uint8
    light = _decode(as_exr.content, ".exr", tmp_path)
    coded = linear_to_srgb(light) * 255.0
    assert np.abs(coded - codes).max() <= 0.5 + 0.1  # rounding, and half-float precision


def test_an_8_bit_answer_of_a_linear_frame_is_quantised_once_coded(
    client: TestClient, tmp_path: Path
) -> None:
    # A deep shadow, 0.002 of linear light: as an 8-bit sRGB code it is 7 (IEC
    # 61966-2-1); quantised to 8-bit linear first (code 1, 0.0039) it would come out 13.
    from renderer.color import linear_to_srgb

    color = io.write_image(tmp_path / "c.exr", np.full((18, 32, 3), 0.002, np.float32), 32)
    depth = io.write_image(tmp_path / "d.png", np.full((18, 32), 0.5, np.float32), 16)
    files = {"color": color.read_bytes(), "depth": depth.read_bytes()}
    response = _render(client, files, bit_depth=8)
    assert response.status_code == 200, response.text
    panel = _decode(response.content, ".png", tmp_path)
    assert panel.dtype == np.uint8
    assert np.all(panel == round(float(linear_to_srgb(0.002)) * 255))


def test_a_profile_name_that_differs_only_in_case_is_refused(client: TestClient) -> None:
    # Mine and mine are one file on a case-insensitive disk: the second would replace
    # the first while answering 201 created.
    assert client.put("/v1/profiles/Mine", json=SMALL).status_code == 201
    twin = client.put("/v1/profiles/mine", json=SMALL)
    assert "profile 'Mine' exists, a name that differs only in case" in _error(
        twin, 409, "profile_exists"
    )
    from test_formats_cli import VISUAL_JSON

    imported = client.post("/v1/profiles/MINE/from-visual-json", json=VISUAL_JSON)
    _error(imported, 409, "profile_exists")
    assert client.put("/v1/profiles/Mine", json=SMALL).status_code == 200  # itself: replaced
    assert [p["name"] for p in client.get("/v1/profiles").json()].count("Mine") == 1
    shipped = _error(client.put("/v1/profiles/Default", json=SMALL), 409, "profile_exists")
    assert "the shipped profile 'default' exists" in shipped


@pytest.mark.parametrize(
    ("variable", "value", "field", "expected"),
    [
        ("LENTIMUX_HOST", "::1", "host", "::1"),
        ("LENTIMUX_PORT", "8123", "port", 8123),
        ("LENTIMUX_DEVICE", "1", "device", 1),
        ("LENTIMUX_QUEUE_SIZE", "3", "queue_size", 3),
        ("LENTIMUX_REQUEST_TIMEOUT_S", "2.5", "request_timeout_s", 2.5),
        ("LENTIMUX_SHUTDOWN_GRACE_S", "4", "shutdown_grace_s", 4),
        ("LENTIMUX_UPLOAD_IDLE_TIMEOUT_S", "7", "upload_idle_timeout_s", 7.0),
        ("LENTIMUX_UPLOAD_TIMEOUT_S", "90", "upload_timeout_s", 90.0),
        ("LENTIMUX_MAX_UPLOAD_BYTES", "4096", "max_upload_bytes", 4096),
        ("LENTIMUX_MAX_PIXELS", "1000", "max_pixels", 1000),
        ("LENTIMUX_MAX_PANEL_PIXELS", "2000", "max_panel_pixels", 2000),
        ("LENTIMUX_ALLOW_OPEN_BIND", "1", "allow_open_bind", True),
    ],
)
def test_each_setting_reads_its_variable(
    monkeypatch: pytest.MonkeyPatch, variable: str, value: str, field: str, expected: object
) -> None:
    # The names the README and `serve --help` give are the names read.
    monkeypatch.setenv(variable, value)
    assert getattr(ServerSettings(), field) == expected
    monkeypatch.delenv(variable)
    assert getattr(ServerSettings(), field) != expected, "the default differs"


def test_the_token_variables_guard_what_they_say(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, frame_files: dict[str, bytes]
) -> None:
    monkeypatch.setenv("LENTIMUX_TOKEN", "s3cret")
    monkeypatch.setenv("LENTIMUX_TOKEN_FOR_RENDER", "1")
    monkeypatch.setenv("LENTIMUX_PROFILES_DIR", str(tmp_path / "profiles"))
    with TestClient(create_app(ServerSettings())) as guarded:
        _error(guarded.put("/v1/profiles/small", json=SMALL), 401, "unauthorized")
        auth = {"Authorization": "Bearer s3cret"}
        assert guarded.put("/v1/profiles/small", json=SMALL, headers=auth).status_code == 201
        _error(_render(guarded, {"packed": frame_files["packed"]}), 401, "unauthorized")
        upload = {"packed": ("p.png", frame_files["packed"])}
        rendered = guarded.post("/v1/render", files=upload, data={"profile": "small"}, headers=auth)
        assert rendered.status_code == 200, rendered.text
        assert "access-control-allow-origin" not in rendered.headers  # no CORS headers


def test_decodes_share_a_budget_of_pixels() -> None:
    budget = DecodeBudget(100)
    inside: list[str] = []
    first_in, let_first_go = threading.Event(), threading.Event()

    def first() -> None:
        with budget.held(80):
            inside.append("first")
            first_in.set()
            let_first_go.wait(10)

    def second() -> None:
        with budget.held(500):  # more than the whole budget: waits for all of it
            inside.append("second")

    one = threading.Thread(target=first)
    one.start()
    assert first_in.wait(10)
    two = threading.Thread(target=second)
    two.start()
    two.join(0.2)
    assert inside == ["first"] and two.is_alive()  # 80 of 100 held: no room for it
    # One whose request's time runs out while it waits is answered 503, holding nothing.
    with (
        pytest.raises(ServiceError, match="time ran out") as late,
        budget.held(50, deadline=time.monotonic() + 0.05),
    ):
        pass
    assert late.value.status == 503 and late.value.code == "timeout"
    let_first_go.set()
    one.join(10)
    two.join(10)
    assert inside == ["first", "second"] and budget.free == 100


def test_a_missing_part_and_a_trailing_slash_are_named(
    client: TestClient, frame_files: dict[str, bytes]
) -> None:
    alone = _render(client, {"color": frame_files["color"]})
    assert _error(alone, 400, "bad_input").startswith("depth: missing")
    slash = client.post("/v1/render/", follow_redirects=False)
    _error(slash, 404, "not_found")  # no redirect built from the client's Host header


def test_a_profile_linked_from_outside_the_folder_is_not_served(tmp_path: Path) -> None:
    profiles, elsewhere = tmp_path / "profiles", tmp_path / "secret.toml"
    profiles.mkdir()
    elsewhere.write_text("token = hunter2 is no TOML\n")
    (profiles / "link.toml").symlink_to(elsewhere)
    (profiles / "inside.toml").symlink_to(profiles / "real.toml.bak")
    (profiles / "real.toml.bak").write_text("[views]\ncount = 4\n")
    with TestClient(create_app(ServerSettings(profiles_dir=profiles))) as client:
        listed = {entry["name"]: entry for entry in client.get("/v1/profiles").json()}
        assert "outside the profiles folder; not served" in listed["link"]["error"]
        assert "hunter2" not in json.dumps(listed)
        assert listed["inside"]["views"]["count"] == 4  # a link within the folder is served
        refused = client.get("/v1/profiles/link")
        assert "hunter2" not in refused.text
        assert _error(refused, 422, "invalid_profile") == (
            "link.toml: a link to a file outside the profiles folder; not served"
        )


def test_the_readme_tables_every_error_code_with_its_status() -> None:
    """The README's table of error codes is STATUS's: a code added or moved shows here."""
    from server.errors import STATUS

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    rows = re.findall(r"^\| (\d{3}) \| (`[a-z_]+`(?:, `[a-z_]+`)*) \|", readme, re.M)
    tabled = {code.strip("`"): int(status) for status, codes in rows for code in codes.split(", ")}
    assert tabled == STATUS
