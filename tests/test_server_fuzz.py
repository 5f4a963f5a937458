"""``POST /v1/render`` and ``/v1/budget`` under hostile input: malformed multipart,
broken images, bad options.

One app (one render worker, llvmpipe) serves the whole module. The properties:
no answer is a 5xx except a deliberate 503 with Retry-After; every non-200 is
JSON ``{"error": code, "detail": message}`` with a non-empty detail; every 200
is an image in the format asked for; the worker survives, and a good request
after all the abuse still gets a valid render.

The regression tests at the end pin the bugs this fuzzing found (a 500 for a
quilt with a 0 side, for a streamed body over the limit, for an EXR header
with non-UTF-8 bytes, for an undecodable profile file; scratch paths in error
details; upload files left open on a refused form; a float32 overflow).
"""

from __future__ import annotations

import gc
import json
import os
import struct
import tempfile
import warnings
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from renderer import io as rio
from renderer.scenes import make_scene
from server.app import create_app
from server.settings import ServerSettings

pytestmark = pytest.mark.gpu

W, H = 96, 54
MAX_PIXELS = 100_000
MAX_UPLOAD = 512 * 1024
SMALL_PROFILE = {"panel": {"width": 320, "height": 180}, "views": {"count": 4}}
FUZZ = settings(
    # FUZZ_EXAMPLES=2000 for a deeper hunt; 60 keeps the file at a few seconds.
    max_examples=int(os.environ.get("FUZZ_EXAMPLES", "60")),
    deadline=None,
    database=None,
    # The same examples on every run, so that a failure CI finds comes back when rerun;
    # FUZZ_RANDOM=1 draws new ones.
    derandomize=not os.environ.get("FUZZ_RANDOM"),
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FORMAT_MAGIC = {"png": (PNG_MAGIC,), "tiff": (b"II*\x00", b"MM\x00*"), "exr": (b"v/1\x01",)}


# --------------------------------------------------------------------------- inputs


def patch_png_size(png: bytes, width: int, height: int) -> bytes:
    """``png`` with its IHDR claiming ``width x height`` (CRC fixed, pixel data untouched)."""
    data = bytearray(png)
    assert data[:8] == PNG_MAGIC and data[12:16] == b"IHDR"
    data[16:24] = struct.pack(">II", width, height)
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])))
    return bytes(data)


class Blobs(dict[str, bytes]):
    """The test images by name; a short repr, so Hypothesis can print a failing example
    (a 270 kB repr makes it warn, and under ``filterwarnings = error`` that hides the failure)."""

    def __repr__(self) -> str:
        return f"<Blobs: {', '.join(self)}>"


def make_blobs(directory: Path) -> Blobs:
    """Every image the tests upload, as bytes (good ones first)."""
    color, nearness = make_scene("layers", W, H).frame()

    def write(name: str, array: np.ndarray, bits: int | None) -> bytes:
        return rio.write_image(directory / name, array, bits).read_bytes()

    part_nan = nearness.copy()
    part_nan[:, : W // 2] = np.nan
    part_inf = nearness.copy()
    part_inf[::3] = np.inf
    color_png = write("color.png", color, 8)
    blobs = Blobs(
        {
            "color_png": color_png,
            "depth_png16": write("depth16.png", nearness, 16),
            "depth_png8": write("depth8.png", nearness, 8),
            "color_tiff16": write("color.tif", color, 16),
            "color_jpeg": write("color.jpg", color, 8),
            "color_exr": write("color.exr", color, 16),
            "depth_exr": write("depth.exr", nearness, 32),
            "depth_exr_all_nan": write("nan.exr", np.full((H, W), np.nan, np.float32), 32),
            "depth_exr_part_nan": write("part_nan.exr", part_nan, 32),
            "depth_exr_part_inf": write("part_inf.exr", part_inf, 32),
            "color_exr_nan": write("color_nan.exr", np.full((H, W, 3), np.nan, np.float32), 32),
            "color_rgba": write(
                "rgba.png", np.dstack([color, np.ones((H, W))]).astype(np.float32), 8
            ),
            "one_pixel": write("one.png", np.zeros((1, 1, 3), np.uint8), 8),
            "packed": write("packed.png", np.concatenate([color, np.dstack([nearness] * 3)], 1), 8),
            "packed_odd": write("packed_odd.png", np.zeros((H, 2 * W + 1, 3), np.uint8), 8),
            "too_many_pixels": write("big.png", np.zeros((400, 300, 3), np.uint8), 8),
            "huge_header": patch_png_size(color_png, 100_000, 100_000),
            "lying_header": patch_png_size(color_png, 2 * W, 2 * H),
            "png_half": color_png[: len(color_png) // 2],
            "png_magic_only": PNG_MAGIC,
            "random": bytes(np.random.default_rng(7).integers(0, 256, 2000, dtype=np.uint8)),
            "empty": b"",
            "text": b"GIF89a is not welcome here\n",
        }
    )
    return blobs


BLOB_NAMES = [
    "color_png", "depth_png16", "depth_png8", "color_tiff16", "color_jpeg", "color_exr",
    "depth_exr", "depth_exr_all_nan", "depth_exr_part_nan", "depth_exr_part_inf",
    "color_exr_nan", "color_rgba", "one_pixel", "packed", "packed_odd", "too_many_pixels",
    "huge_header", "lying_header", "png_half", "png_magic_only", "random", "empty", "text",
]  # fmt: skip


@pytest.fixture(scope="module")
def blobs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    made = make_blobs(tmp_path_factory.mktemp("blobs"))
    assert sorted(made) == sorted(BLOB_NAMES)
    return made


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    settings_ = ServerSettings(
        profiles_dir=tmp_path_factory.mktemp("profiles"),
        queue_size=4,
        max_upload_bytes=MAX_UPLOAD,
        max_pixels=MAX_PIXELS,
    )
    with TestClient(create_app(settings_), raise_server_exceptions=False) as test_client:
        created = test_client.put("/v1/profiles/small", json=SMALL_PROFILE)
        assert created.status_code in (200, 201), created.text
        yield test_client


@pytest.fixture(autouse=True)
def _collect_garbage() -> Iterator[None]:
    # An upload file left open is a ResourceWarning (an error here) when it is
    # collected: collect now, so it is blamed on the test that leaked it.
    yield
    gc.collect()


def good_files(blobs: dict[str, bytes]) -> dict[str, tuple[str, bytes, str]]:
    return {
        "color": ("color.png", blobs["color_png"], "image/png"),
        "depth": ("depth.png", blobs["depth_png16"], "image/png"),
    }


def post(client: TestClient, files: object = None, data: object = None, **kwargs: object):
    return client.post("/v1/render", files=files, data=data, **kwargs)  # type: ignore[arg-type]


def check_answer(response, image_format: str | None = "png") -> None:
    """The invariants every answer of /v1/render keeps."""
    status = response.status_code
    # One client at a time and a queue of 4: no 503 is the load's; any is a fault.
    assert status < 500, (status, response.content[:300])
    if status == 200:
        if image_format is not None:
            assert response.content.startswith(FORMAT_MAGIC[image_format]), response.headers
        assert response.headers["x-lentimux-views"].isdigit()
        return
    assert response.headers["content-type"].startswith("application/json"), response.headers
    body = response.json()
    assert isinstance(body, dict) and set(body) >= {"error", "detail"}, body
    assert isinstance(body["error"], str) and body["error"], body
    assert isinstance(body["detail"], str) and body["detail"].strip(), body


def worker_alive(client: TestClient) -> bool:
    return bool(client.app.state.worker.alive)  # type: ignore[attr-defined]


def decode_png(data: bytes) -> np.ndarray:
    with tempfile.TemporaryDirectory(prefix="lentimux-test-") as scratch:
        path = Path(scratch) / "answer.png"
        path.write_bytes(data)
        return rio.read_color(path)


def assert_good_render(client: TestClient, blobs: dict[str, bytes]) -> None:
    response = post(client, good_files(blobs), {"profile": "small"})
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "image/png"
    image = decode_png(response.content)
    assert image.shape == (180, 320, 3) and image.dtype == np.uint8
    assert image.std() > 1.0  # a picture, not a blank


# --------------------------------------------------------------------------- strategies

# In-range values are drawn as often as absurd ones, so requests also get past validation.
floats_as_text = st.one_of(
    st.floats(0.0, 1.0).map(repr),
    st.floats(1e-6, 4096.0).map(repr),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["", "abc", "1e999", "-0", "0x10", " 1 ", "1,5", "NaN", "-inf", "1e-320", "½"]),
)
ints_as_text = st.one_of(
    st.integers(1, 128).map(str),
    st.integers(-(10**12), 10**12).map(str),
    st.sampled_from(["", "abc", "1e9", "4.0", "4.5", "+4", "٤", "0", "-1", "129", "128"]),
)


@st.composite
def pairs(draw: st.DrawFn) -> str:
    if draw(st.booleans()):
        first, second = draw(st.integers(0, 64)), draw(st.integers(0, 64))
        if draw(st.booleans()):
            first, second = -first, second
        return f"{first}{draw(st.sampled_from(['x', 'X']))}{second}"
    return draw(st.sampled_from(["2x", "x2", "5x5x5", "", "axb", "5*5", "100000x100000", "3x-3"]))


OPTION_VALUES: dict[str, st.SearchStrategy[str]] = {
    "output": st.sampled_from(["panel", "atlas", "x", "", "PANEL", "both"]),
    "format": st.sampled_from(["png", "tiff", "exr", "PNG", "jpeg", "jpg", "webp", "bmp", ""]),
    "bit_depth": st.sampled_from(["8", "16", "12", "32", "", "abc", "08"]),
    "profile": st.sampled_from(["small", "nope", "", "../small", "/nonexistent/x.toml", "a" * 80]),
    "views": ints_as_text,
    "method": st.sampled_from(["raymarch", "mesh", "bogus", "", "Mesh"]),
    "depth_kind": st.sampled_from(["nearness", "farness", "metric", "disparity", "bogus", ""]),
    "disparity": floats_as_text,
    "convergence": floats_as_text,
    "near": floats_as_text,
    "far": floats_as_text,
    "depth_unknown": floats_as_text,
    "disparity_scale": floats_as_text,
    "depth_channel": st.sampled_from(["Z", "Y", "R", "G", "Q", "", "x" * 65]),
    "quilt": pairs(),
    # Mesh grids are kept small: a huge one holds the worker for long (see the report).
    "grid": pairs(),
}
UNKNOWN_FIELDS = st.sampled_from(["bogus", "Views", "profile ", "panel", "token", "é"])


@st.composite
def options(draw: st.DrawFn) -> dict[str, str]:
    chosen = draw(st.lists(st.sampled_from(sorted(OPTION_VALUES)), unique=True, max_size=5))
    fields = {name: draw(OPTION_VALUES[name]) for name in chosen}
    if draw(st.integers(0, 5)) == 0:
        fields[draw(UNKNOWN_FIELDS)] = draw(st.text(max_size=10))
    fields.setdefault("profile", "small")  # the default profile is slow on llvmpipe
    return fields


def requested_format(fields: dict[str, str]) -> str | None:
    image_format = fields.get("format", "png").lower()
    return image_format if image_format in FORMAT_MAGIC else None


# How to damage an upload: drawn as plain values (never from the bytes), applied by mutate().
MUTATIONS = st.one_of(
    st.just(("as_is",)),
    st.tuples(st.just("cut"), st.floats(0.0, 1.0, exclude_max=True)),
    st.tuples(st.just("flip"), st.integers(0, 300), st.integers(1, 255)),
    st.tuples(st.just("prefix"), st.binary(min_size=1, max_size=8)),
    st.tuples(st.just("tail"), st.binary(min_size=1, max_size=64)),
)


def mutate(data: bytes, mutation: tuple) -> bytes:
    how = mutation[0]
    if how == "cut":
        return data[: int(mutation[1] * len(data))]
    if how == "flip" and data:
        flipped = bytearray(data)
        flipped[mutation[1] % len(data)] ^= mutation[2]
        return bytes(flipped)
    if how == "prefix":
        return mutation[1] + data
    if how == "tail":
        return data + mutation[1]
    return data


LABELS = st.sampled_from(
    [
        ("x.png", "image/png"),
        ("x.exr", "image/x-exr"),
        ("x.jpg", "image/jpeg"),
        ("x", "application/octet-stream"),
        ("../../etc/passwd", "text/plain"),
        ('we"ird name.tif', "image/tiff"),
        ("ünï.png", "image/png"),
    ]
)


# --------------------------------------------------------------------------- properties


@FUZZ
@given(data=st.data())
def test_fuzz_uploads(client: TestClient, blobs: dict[str, bytes], data: st.DataObject) -> None:
    """Broken, truncated, mislabelled, oversized and NaN images in every file field."""
    files, fields = draw_upload(data, blobs)
    response = post(client, files, fields)
    event(f"HTTP {response.status_code}")
    check_answer(response, requested_format(fields))
    assert worker_alive(client)


@FUZZ
@given(data=st.data())
def test_fuzz_budget(client: TestClient, blobs: dict[str, bytes], data: st.DataObject) -> None:
    """/v1/budget under the same uploads and options: JSON, never a 5xx."""
    files, fields = draw_upload(data, blobs)
    response = client.post("/v1/budget", files=files, data=fields)
    event(f"HTTP {response.status_code}")
    assert response.status_code < 500, (response.status_code, response.content[:300])
    body = response.json()
    if response.status_code == 200:
        assert body["profile"] == "small" and 0.0 <= body["beyond_share"] <= 1.0, body
        assert body["sharp_step"] > 0 and body["worst_ratio"] >= 0, body
    else:
        assert isinstance(body["error"], str) and body["detail"].strip(), body


def draw_upload(
    data: st.DataObject, blobs: dict[str, bytes]
) -> tuple[list[tuple[str, tuple[str, bytes, str]]], dict[str, str]]:
    """Files, each perhaps broken, and the small profile with options, perhaps absurd."""
    files: list[tuple[str, tuple[str, bytes, str]]] = []
    layout = data.draw(st.sampled_from(["pair", "pair", "pair", "packed", "color_only", "all"]))
    names = {"pair": ["color", "depth"], "packed": ["packed"], "color_only": ["color"]}.get(
        layout, ["color", "depth", "packed"]
    )
    for field in names:
        blob = data.draw(st.sampled_from(BLOB_NAMES), label=field)
        filename, content_type = data.draw(LABELS)
        files.append((field, (filename, mutate(blobs[blob], data.draw(MUTATIONS)), content_type)))
    fields = {"profile": "small"}
    if data.draw(st.booleans()):
        fields |= data.draw(options())
    return files, fields


@FUZZ
@given(fields=options())
def test_fuzz_options(client: TestClient, blobs: dict[str, bytes], fields: dict[str, str]) -> None:
    """Good images with every render option given valid, invalid and absurd values."""
    response = post(client, good_files(blobs), fields)
    event(f"HTTP {response.status_code}")
    check_answer(response, requested_format(fields))
    assert worker_alive(client)


BOUNDARY = st.text(
    alphabet="abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789'()+_,-./:=?",
    min_size=1,
    max_size=70,
)


@st.composite
def multipart_bodies(draw: st.DrawFn, blobs: dict[str, bytes]) -> tuple[bytes, str]:
    """A hand-built multipart body, then broken in one of many ways."""
    boundary = draw(BOUNDARY)
    parts = [
        (b'name="color"; filename="c.png"', blobs["color_png"]),
        (b'name="depth"; filename="d.png"', blobs["depth_png16"]),
        (b'name="profile"', b"small"),
    ]
    body = (
        b"".join(
            b"--%s\r\nContent-Disposition: form-data; %s\r\n\r\n%s\r\n"
            % (boundary.encode(), disposition, payload)
            for disposition, payload in parts
        )
        + b"--%s--\r\n" % boundary.encode()
    )
    content_type = f"multipart/form-data; boundary={boundary}"
    how = draw(
        st.sampled_from(
            [
                "random_body",
                "cut",
                "other_boundary",
                "no_boundary",
                "quoted_boundary",
                "empty_boundary",
                "no_final",
                "bad_header",
                "no_disposition",
                "bare_lf",
                "junk_inside",
                "duplicate",
                "empty",
            ]
        )
    )
    if how == "random_body":
        body = draw(st.binary(max_size=2048))
        if draw(st.booleans()):
            body = b"--" + boundary.encode() + b"\r\n" + body
    elif how == "cut":
        body = body[: draw(st.integers(0, len(body) - 1))]
    elif how == "other_boundary":
        content_type = f"multipart/form-data; boundary={draw(BOUNDARY)}x"
    elif how == "no_boundary":
        content_type = draw(st.sampled_from(["multipart/form-data", "multipart/form-data;"]))
    elif how == "quoted_boundary":
        content_type = f'multipart/form-data; boundary="{boundary}'
    elif how == "empty_boundary":
        content_type = "multipart/form-data; boundary="
    elif how == "no_final":
        body = body[: -len(f"--{boundary}--\r\n")]
    elif how == "bad_header":
        body = body.replace(
            b"Content-Disposition: form-data; ", b"Content-Disposition form-data ", 1
        )
    elif how == "no_disposition":
        body = body.replace(b"Content-Disposition", b"Content-Type", 1)
    elif how == "bare_lf":
        body = body.replace(b"\r\n", b"\n")
    elif how == "junk_inside":
        at = draw(st.integers(0, len(body)))
        body = body[:at] + draw(st.binary(min_size=1, max_size=64)) + body[at:]
    elif how == "duplicate":
        extra = b'--%s\r\nContent-Disposition: form-data; name="profile"\r\n\r\nsmall\r\n' % (
            boundary.encode()
        )
        body = extra + body
    elif how == "empty":
        body = b""
    return body, content_type


# Starlette's MultiPartParser makes the UploadFile of a part when its headers
# end, and closes it only when the part ends or the parse fails: a body that
# stops inside a file part leaves that one file to the garbage collector
# (see test_body_cut_inside_a_file_part_closes_its_file).
UNTERMINATED_PART_LEAK = "ignore:Unclosed file <tempfile.SpooledTemporaryFile:ResourceWarning"


@pytest.mark.filterwarnings(UNTERMINATED_PART_LEAK)
@FUZZ
@given(data=st.data())
def test_fuzz_malformed_multipart(
    client: TestClient, blobs: dict[str, bytes], data: st.DataObject
) -> None:
    body, content_type = data.draw(multipart_bodies(blobs))
    response = post(client, content=body, headers={"content-type": content_type})
    event(f"HTTP {response.status_code}")
    check_answer(response)
    assert worker_alive(client)


def test_worker_still_renders_after_the_fuzzing(client: TestClient, blobs: dict[str, bytes]):
    # Runs after the properties above (pytest keeps the file's order).
    assert client.get("/readyz").status_code == 200
    assert_good_render(client, blobs)


# --------------------------------------------------------------------------- specific cases


def error_of(response, status: int, code: str) -> str:
    check_answer(response)
    assert response.status_code == status, response.text
    assert response.json()["error"] == code, response.text
    return response.json()["detail"]


def test_good_render_carries_its_headers(client: TestClient, blobs: dict[str, bytes]) -> None:
    response = post(client, good_files(blobs), {"profile": "small"})
    assert response.status_code == 200
    headers = response.headers
    assert headers["x-lentimux-profile"] == "small" and headers["x-lentimux-views"] == "4"
    assert headers["x-lentimux-quilt"] == "2x2" and headers["x-lentimux-gl-renderer"]
    for stage in ("decode", "render", "queue", "encode"):
        assert float(headers[f"x-lentimux-{stage}-ms"]) >= 0.0


def test_lossy_format_is_refused(client: TestClient, blobs: dict[str, bytes]) -> None:
    for name in ("jpeg", "JPG", "webp"):
        detail = error_of(
            post(client, good_files(blobs), {"profile": "small", "format": name}),
            400,
            "lossy_format",
        )
        assert "lossy" in detail


def test_unknown_profile_is_404(client: TestClient, blobs: dict[str, bytes]) -> None:
    detail = error_of(
        post(client, good_files(blobs), {"profile": "nope"}), 404, "profile_not_found"
    )
    assert "nope" in detail and "small" in detail  # lists what there is


@pytest.mark.parametrize(
    ("field", "value", "status", "code"),
    [
        ("views", "0", 422, "invalid_option"),
        ("views", "abc", 422, "invalid_option"),
        ("views", "1e9", 422, "invalid_option"),
        ("views", "129", 422, "invalid_option"),
        ("disparity", "-1", 422, "invalid_option"),
        ("disparity", "nan", 422, "invalid_option"),
        ("disparity", "inf", 422, "invalid_option"),
        ("convergence", "2", 422, "invalid_option"),
        ("method", "bogus", 422, "invalid_option"),
        ("format", "jpeg", 400, "lossy_format"),
        ("format", "bmp", 422, "invalid_option"),
        ("output", "x", 422, "invalid_option"),
        ("bit_depth", "12", 422, "invalid_option"),
        ("quilt", "2x", 422, "invalid_option"),
        ("quilt", "0x0", 422, "invalid_option"),  # was a ZeroDivisionError: 500
        ("quilt", "0x5", 422, "invalid_option"),
        ("quilt", "5x0", 422, "invalid_option"),
        ("quilt", "129x1", 422, "invalid_option"),
        ("quilt", "1x1", 422, "invalid_option"),  # 1 tile cannot hold 4 views
        ("grid", "1x1", 422, "invalid_option"),
        ("grid", "16385x2", 422, "invalid_option"),
        ("depth_unknown", "1e300", 422, "invalid_option"),  # overflowed float32 in hole_mask
        ("depth_unknown", "nan", 422, "invalid_option"),
        ("profile", "../small", 400, "bad_name"),
        ("depth_channel", "Q", 400, "bad_input"),
        ("bogus", "1", 422, "invalid_option"),
    ],
)
def test_bad_option(
    client: TestClient, blobs: dict[str, bytes], field: str, value: str, status: int, code: str
) -> None:
    detail = error_of(
        post(client, good_files(blobs), {"profile": "small", field: value}), status, code
    )
    if code == "invalid_option":
        assert field in detail, detail


def test_mislabelled_png_is_told_by_its_bytes(client: TestClient, blobs: dict[str, bytes]) -> None:
    files = {
        "color": ("color.exr", blobs["color_png"], "image/x-exr"),
        "depth": ("depth.jpg", blobs["depth_png16"], "image/jpeg"),
    }
    response = post(client, files, {"profile": "small"})
    assert response.status_code == 200, response.text
    assert decode_png(response.content).shape == (180, 320, 3)


@pytest.mark.parametrize(
    ("blob", "status", "code"),
    [
        ("random", 415, "unsupported_media_type"),
        ("text", 415, "unsupported_media_type"),
        ("empty", 400, "bad_input"),
        ("png_half", 400, "bad_input"),
        ("png_magic_only", 400, "bad_input"),
        ("lying_header", 400, "bad_input"),
    ],
)
def test_broken_colour_image(
    client: TestClient, blobs: dict[str, bytes], blob: str, status: int, code: str
) -> None:
    files = good_files(blobs) | {"color": ("color.png", blobs[blob], "image/png")}
    detail = error_of(post(client, files, {"profile": "small"}), status, code)
    assert "color" in detail


def test_too_many_pixels_is_413(client: TestClient, blobs: dict[str, bytes]) -> None:
    files = good_files(blobs) | {"color": ("big.png", blobs["too_many_pixels"], "image/png")}
    detail = error_of(post(client, files, {"profile": "small"}), 413, "too_large")
    assert "300x400" in detail and str(MAX_PIXELS) in detail


def test_huge_declared_size_is_413_without_decoding(
    client: TestClient, blobs: dict[str, bytes]
) -> None:
    # A 1 kB PNG whose header claims 100000x100000 (was a 400 from OIIO's own limit).
    files = good_files(blobs) | {"color": ("huge.png", blobs["huge_header"], "image/png")}
    detail = error_of(post(client, files, {"profile": "small"}), 413, "too_large")
    assert "100000x100000" in detail
    assert worker_alive(client)


def test_body_over_the_upload_limit_is_413(client: TestClient, blobs: dict[str, bytes]) -> None:
    files = good_files(blobs) | {"color": ("big.png", b"\x89PNG" + bytes(MAX_UPLOAD), "image/png")}
    error_of(post(client, files, {"profile": "small"}), 413, "too_large")


def test_all_nan_depth_is_400_and_part_nan_renders(
    client: TestClient, blobs: dict[str, bytes]
) -> None:
    all_nan = good_files(blobs) | {"depth": ("d.exr", blobs["depth_exr_all_nan"], "image/x-exr")}
    detail = error_of(post(client, all_nan, {"profile": "small"}), 400, "bad_input")
    assert "hole" in detail
    for kind in ("nearness", "metric", "disparity"):
        part_nan = good_files(blobs) | {
            "depth": ("d.exr", blobs["depth_exr_part_nan"], "image/x-exr")
        }
        response = post(client, part_nan, {"profile": "small", "depth_kind": kind})
        assert response.status_code == 200, (kind, response.text)
        assert decode_png(response.content).shape == (180, 320, 3)


@pytest.mark.parametrize(
    ("body", "content_type", "status", "code"),
    [
        (b"\x00garbage", "multipart/form-data; boundary=abc", 400, "bad_request"),
        (b"--abc\r\n\r\n", "multipart/form-data", 400, "bad_request"),
        (b'--abc\r\nContent-Disposition: form-data; name="a"\r\n\r\n1\r\n--abc--\r\n',
         "multipart/form-data; boundary=zzz", 400, "bad_request"),
        (b"--abc\r\n\r\n1\r\n--abc--\r\n", "multipart/form-data; boundary=abc", 400, "bad_request"),
        (b"--abc--\r\n", "multipart/form-data; boundary=abc", 400, "bad_input"),
        (b"a=b", "application/x-www-form-urlencoded", 415, "unsupported_media_type"),
        (b"{}", "application/json", 415, "unsupported_media_type"),
    ],
)  # fmt: skip
def test_malformed_multipart(
    client: TestClient, body: bytes, content_type: str, status: int, code: str
) -> None:
    response = post(client, content=body, headers={"content-type": content_type})
    error_of(response, status, code)


def test_field_given_twice_and_file_where_text_belongs(
    client: TestClient, blobs: dict[str, bytes]
) -> None:
    files = list(good_files(blobs).items()) + [("views", (None, b"4")), ("views", (None, b"5"))]
    assert error_of(post(client, files), 422, "invalid_option") == "views: given more than once"
    files = list(good_files(blobs).items()) + [("quilt", (None, b"0x3"))]
    assert error_of(post(client, files), 422, "invalid_option") == (
        "quilt (columns): Input should be greater than or equal to 1"
    )
    files = list(good_files(blobs).items()) + [("color", ("c.png", blobs["color_png"]))]
    assert error_of(post(client, files), 400, "bad_input") == "color: given more than once"
    files = list(good_files(blobs).items()) + [("extra", ("x.png", blobs["color_png"]))]
    assert "extra" in error_of(post(client, files), 422, "invalid_option")
    as_text = [("color", (None, b"abc")), ("depth", (None, b"abc"))]
    detail = error_of(post(client, as_text), 400, "bad_input")
    assert "file upload" in detail


# --------------------------------------------------------------------------- found by fuzzing


def test_streamed_body_over_the_upload_limit_is_413(client: TestClient) -> None:
    # No Content-Length, so the limit has to count the stream (was a 500: the
    # 413 arrived wrapped in an ExceptionGroup by the HTTP middleware).
    def chunks() -> Iterator[bytes]:
        yield b'--XX\r\nContent-Disposition: form-data; name="color"; filename="c.png"\r\n\r\n'
        for _ in range(MAX_UPLOAD // 8192 + 2):
            yield bytes(8192)
        yield b"\r\n--XX--\r\n"

    response = post(
        client, content=chunks(), headers={"content-type": "multipart/form-data; boundary=XX"}
    )
    error_of(response, 413, "too_large")


@pytest.mark.parametrize("case", ["huge_header", "png_magic_only", "lying_header", "exr_at_8_bits"])
def test_details_do_not_leak_scratch_paths(
    client: TestClient, blobs: dict[str, bytes], case: str
) -> None:
    fields = {"profile": "small"}
    files = good_files(blobs)
    if case == "exr_at_8_bits":
        fields |= {"format": "exr", "bit_depth": "8"}
    else:
        files |= {"color": ("c.png", blobs[case], "image/png")}
    response = post(client, files, fields)
    check_answer(response)
    assert response.status_code in (400, 413, 422), response.text
    detail = response.json()["detail"]
    assert "lentimux-" not in detail and tempfile.gettempdir() not in detail, detail


@pytest.mark.parametrize(
    "content", [b"\xff\xfe not utf-8", b"a = " + b"[" * 5000 + b"]" * 5000, None]
)
def test_a_profile_is_a_name_never_a_server_path(
    client: TestClient, blobs: dict[str, bytes], tmp_path: Path, content: bytes | None
) -> None:
    # A ``*.toml`` path is taken as a name, never read from the server's disk: else an
    # undecodable or too deeply nested file would be a 500, any other an oracle of what is there.
    if content is None:
        path = Path(__file__).resolve().parents[1] / "configs" / "default.toml"
    else:
        path = tmp_path / "weird.toml"
        path.write_bytes(content)
    response = post(client, good_files(blobs), {"profile": str(path)})
    error_of(response, 400, "bad_name")


@pytest.mark.parametrize("field", ["color", "depth"])
def test_exr_with_a_damaged_header_is_a_client_error(
    client: TestClient, blobs: dict[str, bytes], field: str
) -> None:
    # One bit set in the NUL that ends the attribute name "lineOrder": the header
    # still opens, then OIIO's error message holds non-UTF-8 bytes and
    # ImageInput.geterror() raised UnicodeDecodeError (was a 500).
    exr = bytearray(blobs["color_exr" if field == "color" else "depth_exr"])
    exr[exr.index(b"lineOrder\x00lineOrder") + 9] ^= 0x80
    files = good_files(blobs) | {field: (f"{field}.exr", bytes(exr), "image/x-exr")}
    detail = error_of(post(client, files, {"profile": "small"}), 400, "bad_input")
    assert detail.startswith(f"{field}: ")  # the form field, not the scratch file


def multipart_cut_inside_a_file(blobs: dict[str, bytes]) -> bytes:
    head = b'--abc\r\nContent-Disposition: form-data; name="color"; filename="c.png"\r\n\r\n'
    return head + blobs["color_png"][:1000]


@pytest.mark.filterwarnings(UNTERMINATED_PART_LEAK)
def test_body_cut_inside_a_file_part_is_400(client: TestClient, blobs: dict[str, bytes]) -> None:
    body = multipart_cut_inside_a_file(blobs)
    response = post(
        client, content=body, headers={"content-type": "multipart/form-data; boundary=abc"}
    )
    detail = error_of(response, 400, "bad_request")
    assert detail == "malformed multipart body: cut short (no closing boundary)"


def test_a_malformed_multipart_body_is_named_so(client: TestClient) -> None:
    for body, content_type, told in (
        (b"garbage", "multipart/form-data", "Missing boundary in multipart."),
        (
            b"--B\r\nContent-Disposition: form-data\r\n\r\nx\r\n--B--\r\n",
            "multipart/form-data; boundary=B",
            'The Content-Disposition header field "name" must be provided.',
        ),
    ):
        response = post(client, content=body, headers={"content-type": content_type})
        assert error_of(response, 400, "bad_request") == f"malformed multipart body: {told}"


def test_a_multipart_epilogue_is_no_cut(client: TestClient, blobs: dict[str, bytes]) -> None:
    # RFC 2046 allows text after the closing delimiter; the body is whole.
    boundary = "lentimux-epilogue"
    parts = b""
    for name, (filename, data, kind) in good_files(blobs).items():
        parts += f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"; '.encode()
        parts += f'filename="{filename}"\r\nContent-Type: {kind}\r\n\r\n'.encode()
        parts += data + b"\r\n"
    body = parts + f"--{boundary}--\r\nan epilogue, which readers ignore\r\n".encode()
    kind = f"multipart/form-data; boundary={boundary}"
    response = post(client, content=body, headers={"content-type": kind})
    assert response.status_code == 200, response.text


def test_rejected_form_closes_its_upload_files(client: TestClient, blobs: dict[str, bytes]):
    # A form refused in _read_form (a field twice, a stray file field) closes its
    # UploadFiles itself, not leaving them to the garbage collector.
    twice = list(good_files(blobs).items()) + [("views", (None, b"4")), ("views", (None, b"5"))]
    stray = list(good_files(blobs).items()) + [("extra", ("x.png", blobs["color_png"]))]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ResourceWarning)
        error_of(post(client, twice), 422, "invalid_option")
        error_of(post(client, stray), 422, "invalid_option")
        gc.collect()
    leaked = [str(w.message) for w in caught if "SpooledTemporaryFile" in str(w.message)]
    assert not leaked, leaked


def test_readyz_and_a_good_render_at_the_very_end(client: TestClient, blobs: dict[str, bytes]):
    ready = client.get("/readyz")
    assert ready.status_code == 200 and json.loads(ready.content)["status"] == "ready"
    assert_good_render(client, blobs)
