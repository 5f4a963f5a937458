"""Shared fixtures: one headless GL renderer per test session (llvmpipe in CI).

Every test that takes ``gpu`` fails if the context holds a GL error before or
after it, as moderngl's own suite does.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from renderer.pipeline import Renderer


@pytest.fixture(scope="session")
def _session_renderer() -> Iterator[Renderer]:
    renderer = Renderer()
    yield renderer
    renderer.close()


@pytest.fixture
def gpu(_session_renderer: Renderer) -> Iterator[Renderer]:
    # Tests may reach the context directly (ctx.program, ctx.error): make it the
    # thread's current one first, as the renderer's own entry points do; an
    # earlier test may have created and closed another renderer on this thread.
    _session_renderer._activate()
    assert _session_renderer.ctx.error == "GL_NO_ERROR"
    yield _session_renderer
    _session_renderer._activate()
    assert _session_renderer.ctx.error == "GL_NO_ERROR"


@pytest.fixture(scope="session")
def sample(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``lentimux sample``'s frame at 320x180, written once: read, never written to."""
    from cli_process import lentimux

    directory = tmp_path_factory.mktemp("sample")
    done = lentimux("sample", directory, "--size", "320x180")
    assert done.returncode == 0, done.stderr
    return directory


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def write_webp() -> Callable[[Path, np.ndarray], Path]:
    """A writer of 8-bit RGB images as lossless WebP files (lentimux reads WebP, and
    writes none: its outputs are PNG, TIFF and EXR)."""
    import OpenImageIO as oiio

    def write(path: Path, pixels: np.ndarray) -> Path:
        spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 3, "uint8")
        spec.attribute("compression", "lossless")
        out = oiio.ImageOutput.create(str(path))
        assert out is not None and out.open(str(path), spec) and out.write_image(pixels)
        out.close()
        return path

    return write


@pytest.fixture
def write_pfm() -> Callable[..., Path]:
    """A writer of PFM files by the format's own description (netpbm, Debevec), not
    through OpenImageIO: a header ``Pf`` (grey) or ``PF`` (RGB), the size, a scale
    whose sign gives the byte order (negative: little-endian), then float32 rows
    from the bottom of the picture to its top, as Middlebury's disparity maps are."""

    def write(path: Path, pixels: np.ndarray, scale: float = -1.0) -> Path:
        magic = b"PF" if pixels.ndim == 3 else b"Pf"
        order = "<f4" if scale < 0 else ">f4"
        rows = np.ascontiguousarray(pixels[::-1].astype(order))
        header = b"%s\n%d %d\n%r\n" % (magic, pixels.shape[1], pixels.shape[0], scale)
        path.write_bytes(header + rows.tobytes())
        return path

    return write


RENDERS = ("Renderer", "lentimux", "create_app", "RenderWorker")
"""Names a test module imports to render: a Renderer of its own, a real ``lentimux``
process, the HTTP app or its worker."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    # Tests that may render carry the `gpu` marker, so a GPU host can run `pytest -m gpu`:
    # those that take the shared context, and every test of a module that renders.
    for item in items:
        module = getattr(item, "module", None)
        renders = any(hasattr(module, name) for name in RENDERS)
        if "gpu" in getattr(item, "fixturenames", ()) or renders:
            item.add_marker(pytest.mark.gpu)
