"""The one place that creates a headless OpenGL context.

moderngl on EGL with an OpenGL 4.3 core profile. The EGL device is chosen by
index (argument, else ``LENTIMUX_DEVICE``), so a host with several GPUs can
run one render worker per device. Failures become :class:`GPUError` with the
fix spelled out instead of a loader traceback. ``LENTIMUX_REQUIRE_GPU=1``
refuses a software rasteriser: a container whose GPU driver is not reached
falls back to llvmpipe silently otherwise, tens of times slower.
"""

from __future__ import annotations

import ctypes.util
import os
import re
from collections.abc import Callable
from typing import Any

import moderngl

from .errors import GPUError, InputError

REQUIRED_GL = 430
DEVICE_ENV = "LENTIMUX_DEVICE"
MESA_PACKAGES = "libegl1 libegl-mesa0 libgl1-mesa-dri libgl1"
REQUIRE_GPU_ENV = "LENTIMUX_REQUIRE_GPU"
DEVICE_INDEX_ENV = "GLCONTEXT_DEVICE_INDEX"
"""glcontext's own variable: where set, it overrides the index a program asks for."""
_SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "lavapipe")


def device_from_env(device: int | None = None) -> int | None:
    """The EGL device index to use: the argument, else ``$LENTIMUX_DEVICE``, else the default."""
    if device is not None:
        if isinstance(device, bool) or not isinstance(device, int) or device < 0:
            raise InputError(f"device: {device!r} is not an EGL device index (0, 1, ...)")
        return device
    raw = os.environ.get(DEVICE_ENV, "").strip()
    if not raw:
        return None
    try:
        value = int(raw)
    except ValueError:
        raise InputError(f"{DEVICE_ENV}={raw!r} is not an EGL device index (0, 1, ...)") from None
    if value < 0:
        raise InputError(f"{DEVICE_ENV}={raw!r} is not an EGL device index (0, 1, ...)")
    return value


def gpu_required_from_env() -> bool:
    """Whether ``$LENTIMUX_REQUIRE_GPU`` asks for a GPU: the words ``lentimux serve``'s
    settings read as true (1, true, yes, on) or false (0, false, no, off; unset)."""
    raw = os.environ.get(REQUIRE_GPU_ENV, "").strip().lower()
    if raw in ("", "0", "false", "no", "off", "f", "n"):
        return False
    if raw in ("1", "true", "yes", "on", "t", "y"):
        return True
    raise InputError(f"{REQUIRE_GPU_ENV}={raw!r}: give 1 (refuse a software renderer) or 0")


def create_context(device: int | None = None, require_gpu: bool | None = None) -> moderngl.Context:
    """Create a standalone EGL context; raise :class:`GPUError` naming the fix when that fails.

    ``require_gpu`` (default ``$LENTIMUX_REQUIRE_GPU``) refuses a software rasteriser."""
    required = gpu_required_from_env() if require_gpu is None else require_gpu
    # glcontext's EGL backend loads both: EGL for the context, libGL for the GL calls.
    for library, what in (("EGL", "libEGL.so.1"), ("GL", "libGL.so.1")):
        if ctypes.util.find_library(library) is None:
            raise GPUError(
                f"no {what} found; install the Debian packages {MESA_PACKAGES} "
                f"(apt-get install {MESA_PACKAGES}), or your GPU vendor's EGL and GL libraries"
            )
    kwargs: dict[str, Any] = {"backend": "egl", "require": REQUIRED_GL}
    index = device_from_env(device)
    overriding = os.environ.get(DEVICE_INDEX_ENV, "").strip()
    if index is not None and overriding and overriding != str(index):
        raise InputError(
            f"device: {index} asked for, but {DEVICE_INDEX_ENV}={overriding} is set, and "
            f"glcontext would use that; unset it, or give --device {overriding}"
        )
    if index is not None:
        kwargs["device_index"] = index
    try:
        ctx = moderngl.create_standalone_context(**kwargs)
    except Exception as exc:  # glcontext raises bare Exception/OSError subclasses
        where = f"EGL device {index}" if index is not None else "the default EGL device"
        found = re.search(r"found (\d+) devices", str(exc))
        if index is not None and found and int(found.group(1)) > 0:  # a wrong index
            raise InputError(
                f"device: there is no {where}; this host has {found.group(1)} "
                f"(indices 0 to {int(found.group(1)) - 1})"
            ) from None
        raise GPUError(
            f"cannot create an OpenGL {REQUIRED_GL // 100}.{REQUIRED_GL % 100 // 10} core context on "
            f"{where}: {exc}. On Debian/Ubuntu install {MESA_PACKAGES} for the Mesa software "
            "renderer, or the NVIDIA driver's EGL libraries on a GPU host"
        ) from exc
    renderer = str(ctx.info["GL_RENDERER"])
    if required and is_software(renderer):
        ctx.release()
        where = f"EGL device {index}" if index is not None else "the default EGL device"
        raise GPUError(
            f"{where} renders with {renderer}, a software rasteriser, and "
            f"{REQUIRE_GPU_ENV}=1 asks for a GPU: the GPU driver's EGL library is not reached "
            "(on NVIDIA, its glvnd vendor file 10_nvidia.json and libEGL_nvidia.so.0; in a "
            "container, the driver's libraries mounted in), or another --device is the GPU"
        )
    return ctx


def is_software(renderer: str) -> bool:
    """Whether a GL_RENDERER string names a software rasteriser (llvmpipe and its kin)."""
    return any(name in renderer.lower() for name in _SOFTWARE_RENDERERS)


def gl_info(ctx: moderngl.Context) -> dict[str, Any]:
    """Vendor, renderer, version and the limits the pipeline depends on."""
    info = ctx.info
    renderer = str(info["GL_RENDERER"])
    return {
        "vendor": str(info["GL_VENDOR"]),
        "renderer": renderer,
        "version": str(info["GL_VERSION"]),
        "version_code": ctx.version_code,
        "software": is_software(renderer),
        "max_texture_size": int(info["GL_MAX_TEXTURE_SIZE"]),
        "max_array_texture_layers": int(info["GL_MAX_ARRAY_TEXTURE_LAYERS"]),
        "max_draw_buffers": int(info["GL_MAX_DRAW_BUFFERS"]),
        "max_viewport_dims": tuple(int(v) for v in info["GL_MAX_VIEWPORT_DIMS"]),
        "max_samples": int(info["GL_MAX_SAMPLES"]),
    }


def gil_free_finish(ctx: moderngl.Context) -> Callable[[], None]:
    """``glFinish`` for the calling thread's current context, called through ctypes.

    moderngl keeps the GIL while the driver waits for the GPU, and on
    llvmpipe that wait is the whole rasterisation (tens of milliseconds a
    frame), during which no other Python thread (a batch's decoders and
    encoders) can run any Python code. ctypes releases the GIL for the call; after it, the
    moderngl call that would have waited finds the work done. Falls back to
    ``ctx.finish`` where EGL does not hand out the core entry point.
    """
    address = gl_entry_point("glFinish")
    if address is None:
        return ctx.finish
    return ctypes.CFUNCTYPE(None)(address)


def gl_entry_point(name: str) -> int | None:
    """The address of GL function ``name`` from EGL (for calls moderngl does not
    offer), or None where there is no EGL library or it does not know the name."""
    library = ctypes.util.find_library("EGL")
    if library is None:
        return None
    egl = ctypes.CDLL(library)
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    address: int | None = egl.eglGetProcAddress(name.encode())
    return address or None
