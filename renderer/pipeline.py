"""The renderer: one GL context and every GL object of the pipeline.

``Renderer`` is the single owner of a headless context. It compiles each
program variant when first needed and keeps the most recently used
(``KEPT_PROGRAMS``, dropping a program with the vertex arrays made for it),
keeps textures and framebuffers between frames (re-creating one only when
its size or format changes) and releases every object it holds, kind by
kind (framebuffers before what they attach), in :meth:`Renderer.close`. A GL context belongs
to the thread that made it: use a ``Renderer`` from one thread only (the
server gives it a worker thread of its own; the batch runner renders on its
main thread, with readers and writers beside it).

Data flow of :meth:`Renderer.render`::

    Frame (colour, nearness) --upload--> textures --synthesis--> atlas
        --weave (profile)--> panel image --readback--> numpy

The atlas holds the views as quilt tiles, or (raymarch and sweep, for a
panel alone) side by side per pixel, which the weave reads faster; reading
the atlas back gives the quilt either way (:class:`AtlasStorage`).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
import warnings
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import moderngl
import numpy as np

from . import mrt, shaders
from .atlas import AtlasLayout, layout_for, panel_layout
from .color import is_srgb
from .context import create_context, gil_free_finish, gl_info
from .depth import UNIT_RANGE_SLACK, check_unit_range
from .edges import align_depth_edges
from .errors import GPUError, InputError, RenderInterrupted, ShaderError
from .frame import Frame, bit_depth_of
from .holes import fill_holes
from .meshpass import MeshPass, column_major, mesh_passes
from .profiles import Profile
from .views import (
    PANEL_ONLY_METHODS,
    SIDE_BY_SIDE_METHODS,
    SynthesisSettings,
    camera_positions,
    grid_indices,
    grid_nodes,
    prefilter_step,
    shear_matrix,
)
from .weave import LensGeometry, weave_defines, weave_uniforms

# Texture formats by bits per channel: 8 -> RGBA8, 16 -> RGBA16 (normalised), 32 -> RGBA32F.
_GL_DTYPE = {8: "f1", 16: "nu2", 32: "f4"}
_NUMPY_DTYPE = {8: np.uint8, 16: np.uint16, 32: np.float32}
_NUMPY_OF_GL = {gl: _NUMPY_DTYPE[bits] for bits, gl in _GL_DTYPE.items()}
# The same formats as image units see them (sweep.comp's imageStore).
_IMAGE_FORMAT = {"f1": "rgba8", "nu2": "rgba16", "f4": "rgba32f"}
# Pixels per block of the local nearness ranges the search starts from (synthesis.glsl).
NEARNESS_BLOCK = 16
# raymarch: coarse steps at the cone's edge above which a search starts from its
# local range (at 4 or fewer, the ranges' code costs more than it saves) and
# loops for as long as it needs; at or below, every search takes that many
# steps without a branch (synthesis.glsl, COARSE_STEPS).
LOCAL_RANGE_STEPS = 4.0
# GL_CLIP_DISTANCE0..3: the tile bounds of mesh_instanced.vert.
_CLIP_PLANES = (0x3000, 0x3001, 0x3002, 0x3003)
TRIANGLES_PER_DRAW = 2_000_000
"""mesh, instanced: the most triangles a draw call takes by default
(Renderer.triangles_per_draw, Renderer._mesh_instanced)."""
# Texture units of synthesis.glsl's NEAREST samplers (colour, background colour):
# units 0-5 hold the textures themselves.
_TEXEL_UNITS = (6, 7)
_SOURCE_DTYPE = {np.dtype(np.uint8): "f1", np.dtype(np.uint16): "nu2", np.dtype(np.float32): "f4"}


@dataclass
class RenderResult:
    """What :meth:`Renderer.render` made; ``timings_ms`` holds one entry per stage run.

    ``srgb``: the encoding of the panel's and atlas's colour values, the colour
    image's (``SynthesisSettings.color_encoding``): write them with
    ``io.write_image(..., srgb=result.srgb)`` to store each format's own.
    """

    layout: AtlasLayout
    panel: np.ndarray | None = None
    atlas: np.ndarray | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)
    srgb: bool = True


KEPT_GRIDS = 4
"""Mesh grid sizes whose index buffers a Renderer keeps (least recently used dropped)."""
KEPT_PROGRAMS = 48
"""Programs (and compute shaders) a Renderer keeps, least recently used dropped: each
holds ~2.5 MB of compiled code on llvmpipe, and a service sees many defines."""
SWEEP_GROUP = 32
"""Invocations per work group of ``sweep.comp`` (its local_size_x)."""


class AtlasStorage(NamedTuple):
    """How the atlas texture holds the views of ``layout``: as its quilt tiles, or
    ``side_by_side`` per pixel (:func:`renderer.atlas.side_by_side`)."""

    layout: AtlasLayout
    side_by_side: bool

    @property
    def texture(self) -> str:
        """The renderer's texture of that storage (one each: alternating panel and
        atlas renders re-create neither)."""
        return "atlas_side_by_side" if self.side_by_side else "atlas"


class Renderer:
    """Owns one headless GL context and renders frames through it.

    Use it, and close it (``close()``, or use it in a ``with`` block), on the
    thread that created it: a GL context is current on one thread at a time,
    and on another every call would draw nowhere (a black panel, no error),
    so any other thread is refused with a GPUError. Its GL objects can only
    be released there, so it is never done from a garbage collector, which
    warns (ResourceWarning) instead.
    """

    def __init__(self, device: int | None = None, require_gpu: bool | None = None) -> None:
        """On EGL ``device`` (default ``$LENTIMUX_DEVICE``, else EGL's own); ``require_gpu``
        (default ``$LENTIMUX_REQUIRE_GPU``) refuses a software rasteriser (GPUError)."""
        self._thread = threading.get_ident()
        self.ctx = create_context(device, require_gpu)
        try:
            self.info = gl_info(self.ctx)
            self._finish = gil_free_finish(self.ctx)
        except BaseException:  # no renderer to close it later: the context goes now
            self.ctx.release()
            raise
        self.exact_rows = not self.info["software"]
        """Searches read depth at the centre of the row they counted (synthesis.glsl
        EXACT_ROWS): GPUs round texel coordinates in fixed point. llvmpipe's NEAREST
        reads that row anyway, and the arithmetic cost its raymarch 3 %."""
        self._programs: dict[str, moderngl.Program] = {}
        self._computes: dict[str, moderngl.ComputeShader] = {}
        self._arrays: dict[int, moderngl.VertexArray] = {}
        self._textures: dict[str, moderngl.Texture] = {}
        self._texture_arrays: dict[str, moderngl.TextureArray] = {}  # mrt: views per side
        self._renderbuffers: dict[str, moderngl.Renderbuffer] = {}
        # NEAREST samplers for whole-texel reads of a LINEAR texture, by texture name.
        self._texel_samplers: dict[str, moderngl.Sampler] = {}
        self._framebuffers: dict[str, moderngl.Framebuffer] = {}
        self._grid_indices: dict[tuple[int, int], moderngl.Buffer] = {}
        self._grids: dict[tuple[int, int, int], tuple[moderngl.Buffer, moderngl.VertexArray]] = {}
        self._nearness_range = (0.0, 1.0)
        self._background_range = (0.0, 1.0)
        self._has_background = False
        self._blocks_stale: set[str] = set()  # layers whose nearness_blocks are out of date
        self._atlas_storage: AtlasStorage | None = None  # the views the last synthesis made
        self._panel_ready = False  # the panel texture holds this frame's (or quilt's) panel
        self._closed = False
        self._interrupt: threading.Event | None = None  # see interruptible
        self.triangles_per_draw: int | None = TRIANGLES_PER_DRAW
        """mesh, instanced: the most triangles of one draw call; None draws every view
        in one call. moderngl holds Python's GIL through a call, and on llvmpipe a draw
        of every view of a fine grid blocks for seconds: bounded draws let a server's
        or a batch's other threads run between them. A benchmark with nothing else to
        run draws in one call, as the seed's comparison of draws asks."""

    # -- lifetime ---------------------------------------------------------

    def _activate(self) -> None:
        """Make this renderer's context current on the calling thread.

        Another Renderer created on the same thread takes the thread's
        current context; every entry point takes it back.
        """
        if self._closed:
            raise GPUError("renderer is closed")
        if threading.get_ident() != self._thread:
            raise GPUError(
                "renderer: used from a thread other than the one that created it (its GL "
                "context is current there); create a Renderer on each thread that renders"
            )
        self.ctx.__enter__()

    def close(self) -> None:
        """Release every GL object, then the context. Safe to call twice."""
        if self._closed:
            return
        self._activate()
        self._closed = True
        # Users before what they use: framebuffers and vertex arrays hold
        # textures, renderbuffers, buffers and programs. The context goes last,
        # and goes even if a release before it fails.
        caches: list[dict[Any, Any]] = [
            self._framebuffers,
            self._arrays,
            self._grid_indices,
            self._renderbuffers,
            self._texel_samplers,
            self._textures,
            self._texture_arrays,
            self._programs,
            self._computes,
        ]
        try:
            for _, array in self._grids.values():
                array.release()
            for cache in caches:
                for obj in cache.values():
                    obj.release()
        finally:
            self._grids.clear()
            for cache in caches:
                cache.clear()
            self.ctx.release()

    def __enter__(self) -> Renderer:
        return self

    def __del__(self) -> None:
        if not getattr(self, "_closed", True):
            # At interpreter shutdown nothing can be said any more (or imported).
            with contextlib.suppress(Exception):
                warnings.warn(
                    "Renderer was not closed: its GL context is leaked (use close() or `with`)",
                    ResourceWarning,
                    stacklevel=2,
                )

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def gl_renderer(self) -> str:
        return str(self.info["renderer"])

    @contextmanager
    def interruptible(self, stop: threading.Event) -> Iterator[None]:
        """Renders inside this block end at their next stage or pass once ``stop`` is set,
        from any thread, raising RenderInterrupted; the renderer stays usable.

        For a render no one waits for any more (a server's client gone, its time up,
        the server stopping): a draw cannot be interrupted, but a seed-style render
        draws its views in passes, ~0.3 s a view for a fine mesh on llvmpipe, 48 views
        of them. Stopped before the frame's upload, the renderer is as it was (as for
        a refused frame); after it, the earlier frame's views and panel are gone, and
        whatever the stage stopped part-way was making is dropped, as by a failed one.
        """
        outer, self._interrupt = self._interrupt, stop
        try:
            yield
        finally:
            self._interrupt = outer

    def _check_interrupted(self) -> None:
        if self._interrupt is not None and self._interrupt.is_set():
            raise RenderInterrupted("the render was stopped before its end")

    # -- GL objects -------------------------------------------------------

    def _program(
        self, vertex: str, fragment: str, defines: Mapping[str, object] | None = None
    ) -> moderngl.Program:
        key = f"{vertex}|{fragment}|{sorted((defines or {}).items())}"
        if key in self._programs:
            self._programs[key] = self._programs.pop(key)  # the most recently used, last
        else:
            self._drop_oldest_programs()
            vs = shaders.load(vertex, dict(defines or {}))
            fs = shaders.load(fragment, dict(defines or {}))
            try:
                self._programs[key] = self.ctx.program(
                    vertex_shader=vs.text, fragment_shader=fs.text
                )
            except moderngl.Error as exc:
                message = str(exc)
                stage, name = (vs, vertex) if "vertex_shader" in message else (fs, fragment)
                raise ShaderError(
                    f"{name}: compile failed\n{shaders.explain_compile_error(stage, message)}"
                ) from None
        return self._programs[key]

    def _drop_oldest_programs(self) -> None:
        """Make room for one more program: release the least recently used (a render
        uses a handful, so never one it is still to draw with), and its vertex arrays."""
        while len(self._programs) >= KEPT_PROGRAMS:
            program = self._programs.pop(next(iter(self._programs)))
            # Every vertex array made for it: GL reuses a released program's name, and
            # a cached array under that name would draw with the wrong program.
            array = self._arrays.pop(program.glo, None)
            if array is not None:
                array.release()
            for key in [key for key in self._grids if key[2] == program.glo]:
                self._grids.pop(key)[1].release()
            program.release()

    def _fullscreen(self, program: moderngl.Program) -> moderngl.VertexArray:
        """The attribute-less vertex array that draws ``fullscreen.vert``'s triangle with ``program``."""
        if program.glo not in self._arrays:
            self._arrays[program.glo] = self.ctx.vertex_array(program, [])
        return self._arrays[program.glo]

    def _texture(
        self, name: str, size: tuple[int, int], components: int, dtype: str, filtered: bool = True
    ) -> moderngl.Texture:
        texture = self._textures.get(name)
        if texture is not None and (texture.size, texture.components, texture.dtype) == (
            size,
            components,
            dtype,
        ):
            return texture
        # Checked before anything is released: a refused size leaves the renderer as it was.
        limit = self.info["max_texture_size"]
        if max(size) > limit:
            raise InputError(
                f"image of {size[0]}x{size[1]} exceeds the GL texture limit of {limit} pixels"
            )
        self._drop_framebuffers_using(name)
        if texture is not None:
            texture.release()
            del self._textures[name]
        stale_depth = self._renderbuffers.pop(name, None)  # sized for the old texture
        if stale_depth is not None:
            stale_depth.release()
        texture = self.ctx.texture(size, components, dtype=dtype, alignment=1)
        texture.repeat_x = texture.repeat_y = False
        # Always explicit: moderngl's default differs by format (NEAREST for
        # normalised 16-bit textures, LINEAR for 8-bit and float ones).
        texture.filter = (
            (moderngl.LINEAR, moderngl.LINEAR) if filtered else (moderngl.NEAREST, moderngl.NEAREST)
        )
        self._textures[name] = texture
        return texture

    def _framebuffer(self, name: str, color: str, depth: bool = False) -> moderngl.Framebuffer:
        texture = self._textures[color]
        key = f"{name}:{color}:{depth}"
        framebuffer = self._framebuffers.get(key)
        if framebuffer is not None:
            return framebuffer
        depth_attachment = None
        if depth:
            renderbuffer = self._renderbuffers.get(color)
            if renderbuffer is not None and renderbuffer.size != texture.size:
                renderbuffer.release()
                renderbuffer = None
            if renderbuffer is None:
                renderbuffer = self.ctx.depth_renderbuffer(texture.size)
                self._renderbuffers[color] = renderbuffer
            depth_attachment = renderbuffer
        framebuffer = self.ctx.framebuffer(
            color_attachments=[texture], depth_attachment=depth_attachment
        )
        self._framebuffers[key] = framebuffer
        return framebuffer

    def _drop_framebuffers_using(self, texture_name: str) -> None:
        stale = [key for key in self._framebuffers if key.split(":")[1] == texture_name]
        if stale:
            # moderngl re-binds the last bound framebuffer after creating a new
            # one; a released one there is GL_INVALID_OPERATION. Park on a 1x1.
            self._parking_framebuffer().use()
        for key in stale:
            self._framebuffers.pop(key).release()

    def _release_bound(self, framebuffer: moderngl.Framebuffer) -> None:
        """Release a framebuffer that may be the bound one (attach_layers binds it):
        parked first, as in _drop_framebuffers_using, or the next draw's bind of the
        released one is GL_INVALID_OPERATION."""
        self._parking_framebuffer().use()
        framebuffer.release()

    def _parking_framebuffer(self) -> moderngl.Framebuffer:
        if "parking" not in self._textures:
            self._textures["parking"] = self.ctx.texture((1, 1), 4)
            self._framebuffers["parking:parking:False"] = self.ctx.framebuffer(
                [self._textures["parking"]]
            )
        return self._framebuffers["parking:parking:False"]

    def _grid(
        self, columns: int, rows: int, program: moderngl.Program
    ) -> tuple[moderngl.Buffer, moderngl.VertexArray]:
        """The index buffer of a grid and its vertex array for ``program`` (both kept).

        The last ``KEPT_GRIDS`` grid sizes are kept: a 1080p grid's indices are
        ~50 MB, and a long-running worker meets many frame sizes.
        """
        if columns < 2 or rows < 2:
            raise InputError(
                f"grid: {columns}x{rows} nodes make no cell; mesh and mrt need a frame "
                "(or a --grid) of at least 2x2"
            )
        size = (columns, rows)
        if size in self._grid_indices:  # most recently used last
            self._grid_indices[size] = self._grid_indices.pop(size)
        key = (columns, rows, program.glo)
        if key not in self._grids:
            indices = self._grid_indices.get(size)
            if indices is None:
                while len(self._grid_indices) >= KEPT_GRIDS:
                    self._drop_grid(next(iter(self._grid_indices)))
                indices = self.ctx.buffer(grid_indices(columns, rows).tobytes())
                self._grid_indices[size] = indices
            array = self.ctx.vertex_array(program, [], index_buffer=indices, index_element_size=4)
            self._grids[key] = (indices, array)
        return self._grids[key]

    def _drop_grid(self, size: tuple[int, int]) -> None:
        for key in [key for key in self._grids if key[:2] == size]:
            self._grids.pop(key)[1].release()
        self._grid_indices.pop(size).release()

    def _check(self, stage: str) -> None:
        error = self.ctx.error
        if error != "GL_NO_ERROR":
            raise GPUError(f"{stage}: OpenGL reported {error}")

    @contextmanager
    def _stage(self, timings: dict[str, float] | None, name: str) -> Iterator[None]:
        """Run one stage; with a ``timings`` dict, wait for the GPU and record its milliseconds.

        Without one the GPU is left to overlap stages: only the readback waits (and on
        llvmpipe the weave, for the atlas it samples).
        """
        self._check_interrupted()
        start = time.perf_counter()
        try:
            yield
        except moderngl.Error as exc:  # the driver refused (framebuffer, memory): typed
            self._clear_errors()
            raise GPUError(f"{name}: {exc}") from None
        except BaseException:
            self._clear_errors()  # whatever the stage left is not the next stage's fault
            raise
        if timings is not None:
            self._finish()
            timings[name] = timings.get(name, 0.0) + (time.perf_counter() - start) * 1000.0
        self._check(name)

    def _clear_errors(self) -> None:
        for _ in range(16):  # glGetError returns one flag a call
            if self.ctx.error == "GL_NO_ERROR":
                return

    # -- stages -----------------------------------------------------------

    def upload(
        self,
        frame: Frame,
        timings: dict[str, float] | None = None,
        *,
        align_edges: bool = False,
    ) -> None:
        """Send the frame's colour and (hole-filled) nearness, and its background layer, to the GPU.

        ``align_edges`` snaps soft depth edges to the colour edges first
        (:func:`renderer.edges.align_depth_edges`).
        """
        _check_arguments(frame=frame)
        self._activate()
        with self._stage(timings, "prepare"):
            nearness = frame.nearness
            if align_edges:
                nearness = align_depth_edges(nearness, frame.color)
            # Both layers checked before either is kept: a refused frame changes nothing.
            nearness, nearness_range = _prepared_nearness(nearness, "depth")
            background, background_range = None, self._background_range
            if frame.background_nearness is not None:
                background, background_range = _prepared_nearness(
                    frame.background_nearness, "background depth"
                )
        with self._stage(timings, "upload"):
            # The views and panel were the last frame's: none is there to weave or read.
            self._atlas_storage = None
            self._panel_ready = False
            self._upload_layer("", frame.color, nearness)
            # Frame holds both background images or neither.
            self._has_background = frame.background_color is not None
            if frame.background_color is not None and background is not None:
                self._upload_layer("background_", frame.background_color, background)
        # Kept once the frame is in (a texture over the size limit is refused above).
        self._nearness_range, self._background_range = nearness_range, background_range

    def _upload_layer(self, prefix: str, color: np.ndarray, nearness: np.ndarray) -> None:
        size = (color.shape[1], color.shape[0])
        texture = self._texture(f"{prefix}color", size, 3, _SOURCE_DTYPE[color.dtype])
        texture.write(np.ascontiguousarray(color))
        # Sampled NEAREST: each source pixel is a flat patch of depth, so a
        # depth edge stays an edge instead of a ramp through depths that
        # exist nowhere in the frame (and llvmpipe searches ~40% faster).
        depth = self._texture(f"{prefix}nearness", size, 1, "f4", filtered=False)
        depth.write(np.ascontiguousarray(nearness, dtype=np.float32))
        self._blocks_stale.add(prefix)

    def _reduce_blocks(self, prefix: str) -> None:
        """The local nearness ranges of a layer, made when a search first needs them.

        Reduced on the GPU: numpy takes ~12 ms for a 1080p map, the GPU ~1.
        """
        if prefix not in self._blocks_stale:
            return
        depth = self._textures[f"{prefix}nearness"]
        width, height = depth.size
        runs = -(-width // NEARNESS_BLOCK)
        self._texture(f"{prefix}nearness_blocks", (runs, height), 2, "f4", filtered=False)
        program = self._program(
            "fullscreen.vert", "nearness_blocks.frag", {"NEARNESS_BLOCK": NEARNESS_BLOCK}
        )
        framebuffer = self._framebuffer("blocks", f"{prefix}nearness_blocks")
        framebuffer.use()
        depth.use(0)
        _set_uniforms(program, {"u_nearness": 0})
        self._fullscreen(program).render(moderngl.TRIANGLES, vertices=3)
        self._blocks_stale.discard(prefix)

    def synthesize(
        self,
        settings: SynthesisSettings,
        layout: AtlasLayout,
        bit_depth: int = 8,
        timings: dict[str, float] | None = None,
        *,
        as_quilt: bool = False,
    ) -> None:
        """Render every view of the uploaded frame into the atlas texture.

        raymarch and sweep store the views side by side per pixel, which the
        weave reads faster; ``as_quilt`` asks for quilt tiles instead, cheaper
        when the atlas is to be read back. ``read("atlas")`` gives the quilt
        either way.
        """
        _check_arguments(settings=settings, layout=layout)
        self._activate()
        if "color" not in self._textures:
            raise GPUError("synthesize: no frame uploaded")
        if layout.views != settings.views:
            raise InputError(
                f"atlas: layout holds {layout.views} views, settings ask for {settings.views}"
            )
        if settings.method in PANEL_ONLY_METHODS:
            raise InputError(
                f"method: {settings.method} renders the panel's subpixels directly, "
                "without views or an atlas; use raymarch (the same search) for those"
            )
        source_w, source_h = self._textures["color"].size
        # Side by side per pixel where the row fits a texture.
        side_by_side = (
            not as_quilt
            and settings.method in SIDE_BY_SIDE_METHODS
            and layout.tile_width * layout.views <= self.info["max_texture_size"]
        )
        storage = AtlasStorage(layout, side_by_side)
        size = (
            (layout.tile_width * layout.views, layout.tile_height)
            if side_by_side
            else (layout.width, layout.height)
        )
        with self._stage(timings, "synthesis"):
            # No views until this synthesis has made them: a refused one leaves none
            # behind for a weave or a read to take for its own (nor a panel of others).
            self._atlas_storage = None
            self._panel_ready = False
            self._texture(storage.texture, size, 4, _GL_DTYPE[bit_depth])
            if settings.method == "raymarch":
                self._raymarch(settings, storage, source_w)
            elif settings.method == "sweep":
                self._sweep(settings, storage, source_w, source_h, _GL_DTYPE[bit_depth])
            elif settings.method == "mrt":
                self._mrt(settings, layout, source_w, source_h, _GL_DTYPE[bit_depth])
            else:
                self._mesh(settings, layout, source_w, source_h)
            self._atlas_storage = storage

    def _raymarch(self, settings: SynthesisSettings, storage: AtlasStorage, source_w: int) -> None:
        layout = storage.layout
        background = self._has_background and settings.holes == "background"
        # Coarse steps counted in pixels of the view being drawn (steps_per_pixel, 0.5 by
        # default), so per source pixel scaled by the view's width: finer ones only find
        # features the view is too small to show.
        steps_per_source_pixel = layout.tile_width / source_w * settings.steps_per_pixel
        # Long searches (large views) start from the local range of their ray,
        # short ones (a panel-sized quilt's small views) are cheaper without.
        ranges = [self._nearness_range] + ([self._background_range] if background else [])
        local, coarse_steps = _search_shape(settings.max_disparity * steps_per_source_pixel, ranges)
        uniforms = self._bind_synthesis_inputs(
            settings, source_w, steps_per_source_pixel, background, local
        )
        defines = _synthesis_defines(
            settings,
            background,
            local,
            self._textures["color"].dtype,
            coarse_steps,
            exact_rows=self.exact_rows,
        )
        defines["INTERLEAVED"] = int(storage.side_by_side)
        program = self._program("fullscreen.vert", "raymarch.frag", defines)
        self._framebuffer("synthesis", storage.texture).use()
        _set_uniforms(program, {**uniforms, **_quilt_uniforms(layout)})
        self._draw_synthesis(program)

    def _sweep(
        self,
        settings: SynthesisSettings,
        storage: AtlasStorage,
        source_w: int,
        source_h: int,
        dtype: str,
    ) -> None:
        """Method ``sweep`` (``shaders/sweep.comp``): every view row warped forward."""
        layout = storage.layout
        image_format = _IMAGE_FORMAT[dtype]
        background = self._has_background and settings.holes == "background"
        defines = {
            "HOLES": _holes_define(settings.holes == "background"),
            "BACKGROUND_LAYER": int(background),
            "IMAGE_FORMAT": image_format,
            "INTERLEAVED": int(storage.side_by_side),
        }
        program = self._compute("sweep.comp", defines)
        # One step per view pixel: tiles as wide as the source walk every pixel.
        step = max(1, source_w // layout.tile_width)
        if not storage.side_by_side and layout.views < layout.columns * layout.rows:
            # Unused quilt tiles are black, as raymarch leaves them; sweep only writes views.
            self._framebuffer("synthesis", "atlas").clear(0.0, 0.0, 0.0, 1.0)
        self._textures["color"].use(0)
        self._textures["nearness"].use(1)
        layer: dict[str, object] = {}
        if background:
            self._textures["background_color"].use(2)
            self._textures["background_nearness"].use(3)
            layer = {"u_background_color": 2, "u_background_nearness": 3}
        self._textures[storage.texture].bind_to_image(0, read=False, write=True)
        _set_uniforms(
            program,
            {
                **layer,
                "u_color": 0,
                "u_nearness": 1,
                "u_layout": (layout.columns, layout.rows),
                "u_tile": (layout.tile_width, layout.tile_height),
                "u_views": settings.views,
                "u_max_disparity": settings.max_disparity,
                "u_convergence": settings.convergence,
                "u_source": (source_w, source_h),
                "u_step": step,
                "u_hole_threshold": settings.hole_threshold,
            },
        )
        invocations = settings.views * layout.tile_height
        program.run(-(-invocations // SWEEP_GROUP))
        # The weave samples the atlas and the readback reads it: both after the stores.
        self.ctx.memory_barrier()

    def _compute(self, name: str, defines: Mapping[str, object]) -> moderngl.ComputeShader:
        key = f"{name}|{sorted(defines.items())}"
        if key in self._computes:
            self._computes[key] = self._computes.pop(key)
        else:
            while len(self._computes) >= KEPT_PROGRAMS:
                self._computes.pop(next(iter(self._computes))).release()
            source = shaders.load(name, dict(defines))
            try:
                self._computes[key] = self.ctx.compute_shader(source.text)
            except moderngl.Error as exc:
                raise ShaderError(
                    f"{name}: compile failed\n{shaders.explain_compile_error(source, str(exc))}"
                ) from None
        return self._computes[key]

    def _bind_synthesis_inputs(
        self,
        settings: SynthesisSettings,
        source_w: int,
        steps_per_source_pixel: float,
        background: bool,
        local_range: bool = False,
    ) -> dict[str, object]:
        """Bind the source textures to units 0-7; the uniforms of ``synthesis.glsl``.

        Draw with :meth:`_draw_synthesis`, which unbinds the texel samplers again.
        """
        if local_range:
            for prefix in ("", "background_") if background else ("",):
                self._reduce_blocks(prefix)
            self._textures["nearness_blocks"].use(4)
        source_h = self._textures["nearness"].size[1]
        self._textures["color"].use(0)
        self._textures["nearness"].use(1)
        self._texel_sampler("color").use(_TEXEL_UNITS[0])
        uniforms: dict[str, object] = {
            "u_color": 0,
            "u_color_texels": _TEXEL_UNITS[0],
            "u_nearness": 1,
            "u_nearness_blocks": 4,
            "u_max_disparity": settings.max_disparity,
            "u_convergence": settings.convergence,
            "u_source_width": float(source_w),
            "u_inv_source_width": 1.0 / source_w,
            "u_source_height": float(source_h),
            "u_inv_source_height": 1.0 / source_h,
            "u_steps_per_source_pixel": steps_per_source_pixel,
            "u_nearness_range": self._nearness_range,
            "u_hole_threshold": settings.hole_threshold,
            "u_prefilter_scale": prefilter_step(settings),
        }
        if background:
            self._textures["background_color"].use(2)
            self._textures["background_nearness"].use(3)
            if local_range:
                self._textures["background_nearness_blocks"].use(5)
            self._texel_sampler("background_color").use(_TEXEL_UNITS[1])
            uniforms.update(
                {
                    "u_background_color": 2,
                    "u_background_color_texels": _TEXEL_UNITS[1],
                    "u_background_nearness": 3,
                    "u_background_blocks": 5,
                    "u_background_range": self._background_range,
                }
            )
        return uniforms

    def _draw_synthesis(self, program: moderngl.Program) -> None:
        """One full-screen draw of a program that includes synthesis.glsl."""
        self._fullscreen(program).render(moderngl.TRIANGLES, vertices=3)
        # A sampler bound to a unit overrides the filter of any texture used there after.
        self.ctx.clear_samplers(_TEXEL_UNITS[0], _TEXEL_UNITS[-1] + 1)

    def _texel_sampler(self, name: str) -> moderngl.Sampler:
        """A NEAREST sampler of texture ``name``: whole texels of a LINEAR
        texture without the bilinear read's four texels and weights (on
        llvmpipe 1.5 ms of raymarch's 26 for the hole fill's one read)."""
        sampler = self._texel_samplers.get(name)
        if sampler is None:
            sampler = self.ctx.sampler(
                repeat_x=False, repeat_y=False, filter=(moderngl.NEAREST, moderngl.NEAREST)
            )
            self._texel_samplers[name] = sampler
        sampler.texture = self._textures[name]  # re-created when the frame's size changes
        return sampler

    # -- method "mesh": the displacement grid, per pass or instanced -------
    # Shaders mesh_grid.glsl (the grid), mesh.vert (one view per draw),
    # mesh_instanced.vert (every view in one draw), mesh.frag, mesh_fill.frag.

    def _mesh(
        self, settings: SynthesisSettings, layout: AtlasLayout, source_w: int, source_h: int
    ) -> None:
        columns, rows = grid_nodes(settings, source_w, source_h)
        tear = settings.holes == "background"
        defines = {"HOLES": _holes_define(tear)}
        vertex = "mesh.vert" if settings.mesh_draw == "passes" else "mesh_instanced.vert"
        program = self._program(vertex, "mesh.frag", defines)
        _, array = self._grid(columns, rows, program)
        if tear:
            # Colour and nearness of every view, holes marked by alpha < 0,
            # then filled into the atlas by mesh_fill.frag.
            self._texture("mesh_views", (layout.width, layout.height), 4, "f4", filtered=False)
            framebuffer = self._framebuffer("mesh", "mesh_views", depth=True)
            clear = (0.0, 0.0, 0.0, -1.0)
        else:
            framebuffer = self._framebuffer("mesh", "atlas", depth=True)
            clear = (0.0, 0.0, 0.0, 1.0)
        # A background layer is one more torn mesh behind the frame's: the
        # depth test shows it through the holes of the first, and the fill
        # pass only sees what neither covers.
        layers = [("color", "nearness")]
        if tear and self._has_background:
            layers.insert(0, ("background_color", "background_nearness"))
        _set_uniforms(
            program,
            {
                "u_color": 0,
                "u_nearness": 1,
                "u_grid": (columns, rows),
                "u_hole_threshold": settings.hole_threshold,
            },
        )
        self.ctx.enable(moderngl.DEPTH_TEST)
        # Nearness 0 lands on the far plane, z = 1, the cleared depth: it must pass.
        self.ctx.depth_func = "<="
        try:
            if settings.mesh_draw == "passes":
                passes = mesh_passes(
                    settings, layout, source_w, array, program, framebuffer, clear, tuple(layers)
                )
                if layout.columns * layout.rows > layout.views:
                    # Tiles no pass owns must read as empty, not as the last frame.
                    framebuffer.use()
                    framebuffer.clear(*clear, depth=1.0)
                self._run_mesh_passes(passes)
            else:
                self._mesh_instanced(
                    settings, layout, source_w, program, array, framebuffer, clear, layers
                )
        finally:
            self.ctx.disable(moderngl.DEPTH_TEST)
        if tear:
            self._fill_mesh_holes(settings, layout, source_w)

    def _run_mesh_passes(
        self,
        passes: list[MeshPass[moderngl.VertexArray, moderngl.Program, moderngl.Framebuffer]],
    ) -> None:
        """The seed's render loop (thesis §2.1.2.1): each pass binds, sets uniforms, clears, draws."""
        try:
            for step in passes:
                self._check_interrupted()
                step.framebuffer.use()
                for name, value in step.uniforms.items():
                    if name not in step.program:
                        continue  # optimised away
                    if isinstance(value, np.ndarray):
                        _uniform(step.program, name).write(column_major(value))
                    else:
                        _uniform(step.program, name).value = value
                step.framebuffer.viewport = step.viewport
                step.framebuffer.scissor = step.viewport
                # The pass's own depth buffer: its tile of the atlas-sized one,
                # cleared here (the seed kept one render buffer per pass).
                step.framebuffer.clear(*step.clear_color, depth=1.0, viewport=step.viewport)
                for color, nearness in step.layers:
                    self._textures[color].use(0)
                    self._textures[nearness].use(1)
                    step.vertex_array.render(moderngl.TRIANGLES)
        finally:
            for framebuffer in {id(step.framebuffer): step.framebuffer for step in passes}.values():
                framebuffer.scissor = None  # type: ignore[assignment]  # None disables the scissor
                width, height = framebuffer.size
                framebuffer.viewport = (0, 0, width, height)

    def _mesh_instanced(
        self,
        settings: SynthesisSettings,
        layout: AtlasLayout,
        source_w: int,
        program: moderngl.Program,
        array: moderngl.VertexArray,
        framebuffer: moderngl.Framebuffer,
        clear: tuple[float, float, float, float],
        layers: list[tuple[str, str]],
    ) -> None:
        """Every view, per layer, in as few draws as ``triangles_per_draw`` allows:
        instance v is view v, clipped to its tile."""
        framebuffer.use()
        framebuffer.clear(*clear, depth=1.0)
        _set_uniforms(
            program,
            {
                "u_views": settings.views,
                "u_layout": (layout.columns, layout.rows),
                "u_tile_size": (float(layout.tile_width), float(layout.tile_height)),
                "u_atlas_size": (float(layout.width), float(layout.height)),
                "u_max_disparity": settings.max_disparity,
                "u_convergence": settings.convergence,
                "u_source_width": float(source_w),
            },
        )
        # Views per draw, by triangles (see triangles_per_draw).
        triangles = array.vertices // 3
        bound = self.triangles_per_draw
        per_draw = settings.views if bound is None else bound // max(1, triangles)
        chunk = max(1, min(settings.views, per_draw))
        for plane in _CLIP_PLANES:
            self.ctx.enable_direct(plane)
        try:
            for first in range(0, settings.views, chunk):
                self._check_interrupted()
                _set_uniforms(program, {"u_first_view": first})
                for color, nearness in layers:
                    self._textures[color].use(0)
                    self._textures[nearness].use(1)
                    array.render(moderngl.TRIANGLES, instances=min(chunk, settings.views - first))
        finally:
            for plane in _CLIP_PLANES:
                self.ctx.disable_direct(plane)

    def _fill_mesh_holes(
        self, settings: SynthesisSettings, layout: AtlasLayout, source_w: int
    ) -> None:
        program = self._program("fullscreen.vert", "mesh_fill.frag")
        self._framebuffer("synthesis", "atlas").use()
        self._textures["mesh_views"].use(0)
        # No hole is wider than the largest stretch, D source pixels at s = +-1.
        widest = int(np.ceil(settings.max_disparity * layout.tile_width / source_w)) + 2
        _set_uniforms(
            program,
            {
                "u_mesh_views": 0,
                "u_tile_width": float(layout.tile_width),
                "u_inv_tile_width": 1.0 / layout.tile_width,
                "u_max_search": widest,
            },
        )
        self._fullscreen(program).render(moderngl.TRIANGLES, vertices=3)

    # -- method "mrt": the seed's multiple-render-target algorithm ----------
    # Pass plan, pull and layer attachments in renderer/mrt.py; shaders
    # mesh.vert (the sheared grid), mrt.frag (the views of a pass) and
    # combine.frag (the views into the quilt).

    def _texture_array(
        self, name: str, size: tuple[int, int], layers: int, dtype: str
    ) -> moderngl.TextureArray:
        texture = self._texture_arrays.get(name)
        if texture is not None and (texture.size, texture.dtype) == ((*size, layers), dtype):
            return texture
        if max(size) > self.info["max_texture_size"]:
            raise InputError(
                f"view_size: {size[0]}x{size[1]} exceeds the GL texture limit of "
                f"{self.info['max_texture_size']} pixels"
            )
        if layers > self.info["max_array_texture_layers"]:
            raise InputError(
                f"views: {layers} per side exceed the GL limit of "
                f"{self.info['max_array_texture_layers']} array layers"
            )
        self._drop_framebuffers_using(name)
        if texture is not None:
            texture.release()
            del self._texture_arrays[name]
        array = self.ctx.texture_array((*size, layers), 4, dtype=dtype)
        array.repeat_x = array.repeat_y = False
        array.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self._texture_arrays[name] = array
        return array

    def _mrt_depth(self, size: tuple[int, int]) -> moderngl.Renderbuffer:
        # One depth buffer serves every pass: the passes run one after another
        # (the seed kept one per pass and noted that one would do).
        depth = self._renderbuffers.get("mrt")
        if depth is not None and depth.size == size:
            return depth
        for name in ("mrt_left", "mrt_right"):
            self._drop_framebuffers_using(name)
        if depth is not None:
            depth.release()
        depth = self.ctx.depth_renderbuffer(size)
        self._renderbuffers["mrt"] = depth
        return depth

    def _mrt_framebuffer(
        self,
        settings: SynthesisSettings,
        array: moderngl.TextureArray,
        step: mrt.MrtPass,
        depth: moderngl.Renderbuffer,
    ) -> moderngl.Framebuffer:
        """The framebuffer of one mrt pass, its layers attached; InputError naming
        ``view_size`` where render targets of the size asked for cannot be drawn into
        (the GL's memory), a GPUError where the renderer's own size cannot."""
        framebuffer = None
        try:
            framebuffer = self.ctx.framebuffer([array] * len(step.views))
            mrt.attach_layers(framebuffer, array.glo, step.layers, depth.glo)
        except (moderngl.Error, GPUError) as exc:
            if framebuffer is not None:  # incomplete: never kept for the next call
                self._release_bound(framebuffer)
            # Only an incomplete framebuffer is the size's doing (what the GL could not
            # allocate); a missing entry point or format is the GL's.
            if settings.view_size is None or "complete" not in str(exc):
                raise
            width, height = settings.view_size
            raise InputError(
                f"view_size: {width}x{height} render targets could not be made ({exc})"
            ) from None
        except BaseException:
            if framebuffer is not None:
                self._release_bound(framebuffer)
            raise
        return framebuffer

    def _mrt(
        self,
        settings: SynthesisSettings,
        layout: AtlasLayout,
        source_w: int,
        source_h: int,
        dtype: str,
    ) -> None:
        columns, rows = grid_nodes(settings, source_w, source_h)
        view_w, view_h = settings.view_size or (layout.tile_width, layout.tile_height)
        per_pass = mrt.effective_views_per_pass(
            settings.views_per_pass, self.info["max_draw_buffers"]
        )
        plan = mrt.pass_plan(settings.views, per_pass)
        layers = max(1, settings.views // 2)  # an array needs a layer even when N = 1
        limit = self.info["max_texture_size"]
        if settings.view_size is not None and max(view_w, view_h) > limit:
            raise InputError(
                f"view_size: {view_w}x{view_h} render targets exceed the GL's textures "
                f"({limit} px a side)"
            )
        try:
            arrays = {
                side: self._texture_array(f"mrt_{side}", (view_w, view_h), layers, dtype)
                for side in ("left", "right")
            }
            depth = self._mrt_depth((view_w, view_h))
        except moderngl.Error as exc:
            if settings.view_size is None:
                raise
            # A size asked for that the GL cannot hold (its memory): the option is named.
            raise InputError(
                f"view_size: {layers} render targets a side of {view_w}x{view_h} could "
                f"not be made ({exc})"
            ) from None
        positions = camera_positions(settings.views)
        pull = mrt.pull_per_view(settings.views, settings.max_disparity, source_w)
        self._textures["color"].use(0)
        self._textures["nearness"].use(1)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.depth_func = "<="  # nearness 0 lies on the far plane, the cleared depth
        try:
            for step in plan:
                self._check_interrupted()
                array = arrays[step.side]
                key = f"mrt-{step.side}-{step.first_layer}-{len(step.views)}:mrt_{step.side}:True"
                framebuffer = self._framebuffers.get(key)
                if framebuffer is None:
                    framebuffer = self._mrt_framebuffer(settings, array, step, depth)
                    self._framebuffers[key] = framebuffer
                program = self._program("mesh.vert", "mrt.frag", {"MRT_VIEWS": len(step.views)})
                _, grid = self._grid(columns, rows, program)
                shear = shear_matrix(
                    float(positions[step.base_view]),
                    settings.max_disparity,
                    settings.convergence,
                    source_w,
                )
                _set_uniforms(
                    program,
                    {
                        "u_color": 0,
                        "u_nearness": 1,
                        "u_grid": (columns, rows),
                        "u_edge_extend": abs(float(shear[0, 2])) + 4.0 / view_w,
                        "u_pull": mrt.side_sign(step.side) * pull,
                        "u_convergence": settings.convergence,
                    },
                )
                _uniform(program, "u_shear").write(shear.T.astype("f4").tobytes())  # column-major
                framebuffer.use()
                framebuffer.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
                grid.render(moderngl.TRIANGLES)
        finally:
            self.ctx.disable(moderngl.DEPTH_TEST)
        program = self._program("fullscreen.vert", "combine.frag")
        framebuffer = self._framebuffer("mrt-combine", "atlas")
        framebuffer.use()
        self._textures["color"].use(0)
        arrays["left"].use(2)
        arrays["right"].use(3)
        _set_uniforms(
            program,
            {
                "u_color": 0,
                "u_left": 2,
                "u_right": 3,
                **_quilt_uniforms(layout),
            },
        )
        self._fullscreen(program).render(moderngl.TRIANGLES, vertices=3)

    # -- end of method "mrt" ------------------------------------------------

    def synthesize_panel(
        self,
        profile: Profile,
        settings: SynthesisSettings,
        bit_depth: int = 8,
        timings: dict[str, float] | None = None,
    ) -> None:
        """Method ``direct``: every subpixel of the panel synthesized at its own view position."""
        _check_arguments(profile=profile, settings=settings)
        self._activate()
        if "color" not in self._textures:
            raise GPUError("synthesize_panel: no frame uploaded")
        geometry = LensGeometry.from_profile(profile)
        source_w = self._textures["color"].size[0]
        with self._stage(timings, "synthesis"):
            # No views (this method makes none) and no panel until this one is drawn.
            self._atlas_storage = None
            self._panel_ready = False
            background = self._has_background and settings.holes == "background"
            defines = {
                **weave_defines(geometry),
                **_synthesis_defines(
                    settings,
                    background,
                    local_range=True,
                    color_dtype=self._textures["color"].dtype,
                    exact_rows=self.exact_rows,
                ),
            }
            program = self._program("fullscreen.vert", "direct.frag", defines)
            self._texture("panel", (geometry.width, geometry.height), 4, _GL_DTYPE[bit_depth])
            # The panel's pixels are the views' pixels: search as finely as a
            # panel-wide view would.
            steps_per_source_pixel = geometry.width / source_w * settings.steps_per_pixel
            # (Binding may first draw the local ranges into their own texture.)
            uniforms = self._bind_synthesis_inputs(
                settings, source_w, steps_per_source_pixel, background, local_range=True
            )
            self._framebuffer("weave", "panel").use()
            # One layout-free weave: only the lens uniforms of weave_uniforms matter here.
            lens = weave_uniforms(geometry, layout_for(1, geometry.width, geometry.height, 1.0))
            _set_uniforms(
                program,
                {
                    **uniforms,
                    **lens,
                    "u_panel_size": (float(geometry.width), float(geometry.height)),
                },
            )
            self._draw_synthesis(program)
            self._panel_ready = True

    def load_atlas(self, atlas: np.ndarray, layout: AtlasLayout) -> None:
        """Upload an existing quilt image (H, W, 3) so it can be woven without synthesis."""
        _check_arguments(layout=layout)
        self._activate()
        if not isinstance(atlas, np.ndarray) or atlas.ndim != 3 or atlas.shape[2] != 3:
            shape = getattr(atlas, "shape", type(atlas).__name__)
            raise InputError(f"atlas: expected an (H, W, 3) image, got {shape}")
        if atlas.dtype not in (np.uint8, np.uint16, np.float32):
            raise InputError(f"atlas: dtype {atlas.dtype} is not uint8, uint16 or float32")
        if atlas.shape[:2] != (layout.height, layout.width):
            raise InputError(
                f"atlas: image is {atlas.shape[1]}x{atlas.shape[0]}, layout needs {layout.width}x{layout.height}"
            )
        if atlas.dtype == np.float32 and not np.isfinite(atlas).all():
            raise InputError("atlas: holds NaN or infinite values (a Frame's colour may not)")
        rgba = np.concatenate(
            [atlas, np.full(atlas.shape[:2] + (1,), _opaque(atlas.dtype), atlas.dtype)], axis=2
        )
        bits = bit_depth_of(atlas)
        with self._stage(None, "load_atlas"):
            texture = self._texture("atlas", (layout.width, layout.height), 4, _GL_DTYPE[bits])
            self._atlas_storage = AtlasStorage(layout, False)
            self._panel_ready = False
            texture.write(np.ascontiguousarray(rgba.astype(_NUMPY_DTYPE[bits])))

    def weave(
        self,
        profile: Profile,
        layout: AtlasLayout,
        bit_depth: int = 8,
        timings: dict[str, float] | None = None,
        *,
        srgb: bool = True,
    ) -> None:
        """Map the atlas texture through the profile's lens pattern into the panel texture.

        ``srgb``: the atlas holds sRGB codes (blended views mix in linear light);
        False for linear values (EXR).
        """
        _check_arguments(profile=profile, layout=layout)
        self._activate()
        geometry = LensGeometry.from_profile(profile)
        if geometry.views != layout.views:
            raise InputError(
                f"weave: profile has {geometry.views} views, the atlas holds {layout.views}"
            )
        storage = self._atlas_storage
        if storage is None:
            raise GPUError("weave: no atlas yet; synthesize a frame or load_atlas first")
        made_for = storage.layout
        if (made_for.width, made_for.height) != (layout.width, layout.height):
            raise InputError(
                f"weave: the layout is {layout.width}x{layout.height} pixels, "
                f"the atlas {made_for.width}x{made_for.height}"
            )
        if storage.side_by_side and made_for != layout:
            raise InputError(
                f"weave: the atlas holds the views of a {made_for.columns}x{made_for.rows} "
                f"quilt of {made_for.views}, side by side per pixel; the layout is "
                f"{layout.columns}x{layout.rows} of {layout.views}: weave with the atlas's own"
            )
        if self.info["software"]:
            # llvmpipe finishes the atlas inside the weave's draw call, which
            # holds the GIL: finish it here without it (a GPU need not wait).
            self._finish()
        with self._stage(timings, "weave"):
            defines = weave_defines(geometry, srgb, storage.side_by_side)
            program = self._program("fullscreen.vert", "weave.frag", defines)
            self._texture("panel", (geometry.width, geometry.height), 4, _GL_DTYPE[bit_depth])
            framebuffer = self._framebuffer("weave", "panel")
            framebuffer.use()
            self._textures[storage.texture].use(0)
            _set_uniforms(program, {"u_atlas": 0, **weave_uniforms(geometry, layout)})
            self._fullscreen(program).render(moderngl.TRIANGLES, vertices=3)
            self._panel_ready = True

    def read(self, name: str, timings: dict[str, float] | None = None) -> np.ndarray:
        """Read the atlas (as its quilt) or the panel back as (H, W, 3), row 0 at the top."""
        self._activate()
        if name not in ("atlas", "panel"):
            raise InputError(f"read: {name!r} is not atlas or panel")
        storage = self._atlas_storage
        if (storage is None) if name == "atlas" else not self._panel_ready:
            raise GPUError(f"read: no {name} rendered yet")
        with self._stage(timings, f"readback_{name}"):
            if name == "atlas" and storage is not None and storage.side_by_side:
                self._draw_quilt(storage)
            self._finish()  # the read waits for the GPU anyway; wait without holding the GIL
            texture = self._textures[name]
            width, height = texture.size
            # RGB straight from GL (glReadPixels drops alpha as it packs): reading
            # RGBA gave a strided view that every writer then copied, ~9 ms a
            # 1080p panel on llvmpipe against ~1 ms more for the packing.
            # Into an array of the caller's own, writable (np.frombuffer of the bytes
            # read would be read-only), with no copy.
            image = np.empty((height, width, 3), _NUMPY_OF_GL[texture.dtype])
            self._framebuffer("readback", name).read_into(
                image,
                viewport=(0, 0, width, height),
                components=3,
                alignment=1,
                dtype=texture.dtype,
            )
            return image

    def _draw_quilt(self, storage: AtlasStorage) -> None:
        """Draw the quilt of views stored side by side into the ``atlas`` texture
        (``shaders/quilt.frag``), for reading back; the side-by-side views stay for the weave."""
        if self.info["software"]:
            self._finish()  # llvmpipe would finish the synthesis in the draw, holding the GIL
        layout = storage.layout
        views = self._textures[storage.texture]
        self._texture("atlas", (layout.width, layout.height), 4, views.dtype)
        program = self._program("fullscreen.vert", "quilt.frag", {})
        self._framebuffer("synthesis", "atlas").use()
        views.use(0)
        _set_uniforms(program, {"u_atlas": 0, **_quilt_uniforms(layout)})
        self._fullscreen(program).render(moderngl.TRIANGLES, vertices=3)

    # -- the whole chain --------------------------------------------------

    def render(
        self,
        frame: Frame,
        profile: Profile,
        settings: SynthesisSettings,
        *,
        panel: bool = True,
        atlas: bool = False,
        layout: AtlasLayout | None = None,
        bit_depth: int | None = None,
        timed: bool = True,
    ) -> RenderResult:
        """Frame -> views in the atlas -> woven panel image, returning the images asked for.

        ``layout`` defaults to a panel-sized quilt (:func:`panel_layout`);
        ``bit_depth`` defaults to the colour source's (8, 16, or 32 = float).
        The profile's view count is replaced by ``settings.views`` when they differ.
        ``timed`` waits for the GPU after each stage to fill ``timings_ms``;
        ``timed=False`` lets the stages overlap (faster, no per-stage figures).
        """
        _check_arguments(frame=frame, settings=settings, profile=profile)
        if layout is not None:
            _check_arguments(layout=layout)
        bits = bit_depth if bit_depth is not None else frame.bit_depth
        if isinstance(bits, bool) or bits not in _GL_DTYPE:
            raise InputError(f"bit depth: {bits!r} is not 8, 16 or 32")
        if profile.views.count != settings.views:
            profile = profile.with_views(settings.views)
        if settings.method in PANEL_ONLY_METHODS:
            return self._render_direct(frame, profile, settings, panel, atlas, bits, timed)
        layout = layout or panel_layout(profile, settings.views, frame.width / frame.height)
        srgb = is_srgb(settings.color_encoding, frame.color.dtype)
        result = RenderResult(layout=layout, srgb=srgb)
        timings = result.timings_ms if timed else None
        self.upload(frame, timings, align_edges=settings.depth_edges == "align")
        # Read back, the atlas is cheaper as a quilt; woven only, interleaved.
        self.synthesize(settings, layout, bits, timings, as_quilt=atlas)
        if panel:
            self.weave(profile, layout, bits, timings, srgb=srgb)
            result.panel = self.read("panel", timings)
        if atlas:
            result.atlas = self.read("atlas", timings)
        return result

    def _render_direct(
        self,
        frame: Frame,
        profile: Profile,
        settings: SynthesisSettings,
        panel: bool,
        atlas: bool,
        bits: int,
        timed: bool,
    ) -> RenderResult:
        if atlas:
            raise InputError(f"method: {settings.method} makes the panel image only, no atlas")
        if not panel:
            raise InputError(f"method: {settings.method} makes the panel image; ask for it")
        # No atlas: the layout reported is the one a view-based method would use.
        result = RenderResult(
            layout=panel_layout(profile, settings.views, frame.width / frame.height),
            srgb=is_srgb(settings.color_encoding, frame.color.dtype),
        )
        timings = result.timings_ms if timed else None
        self.upload(frame, timings, align_edges=settings.depth_edges == "align")
        self.synthesize_panel(profile, settings, bits, timings)
        result.panel = self.read("panel", timings)
        return result

    def render_views(self, frame: Frame, settings: SynthesisSettings) -> np.ndarray:
        """Every view at the source resolution, (N, H, W, 3): for measuring against ground truth."""
        from .atlas import fitting_tile_layout, split

        _check_arguments(frame=frame, settings=settings)
        limit = self.info["max_texture_size"]
        layout = fitting_tile_layout(settings.views, frame.width, frame.height, limit)
        if layout.width > limit or layout.height > limit:
            raise InputError(
                f"views: {settings.views} views of {frame.width}x{frame.height} do not fit one "
                f"texture of the GL's {limit}x{limit} (a {layout.width}x{layout.height} quilt); "
                "render fewer at a time, or one at a position with "
                "renderer.evaluate.synthesize_at"
            )
        self.upload(frame, align_edges=settings.depth_edges == "align")
        self.synthesize(settings, layout, 32, as_quilt=True)
        return split(self.read("atlas"), layout)


_ARGUMENT_KINDS: dict[str, tuple[type, str]] = {
    "frame": (Frame, "a Frame(color, nearness)"),
    "settings": (SynthesisSettings, "a SynthesisSettings"),
    "profile": (Profile, "a Profile (load_profile(name))"),
    "layout": (AtlasLayout, "an AtlasLayout (renderer.atlas.layout_for)"),
}


def _check_arguments(**given: object) -> None:
    """The render methods' arguments of the kinds they need (by name: frame, settings,
    profile, layout), or an InputError that says what to pass (a LoadedFrame for its
    frame, a profile's name for the profile, are easy slips)."""
    from .loading import LoadedFrame

    for name, value in given.items():
        if name == "frame" and isinstance(value, LoadedFrame):
            raise InputError("frame: got a LoadedFrame; pass its .frame")
        kind, what = _ARGUMENT_KINDS[name]
        if not isinstance(value, kind):
            raise InputError(f"{name}: expected {what}, got {type(value).__name__}")


def _prepared_nearness(nearness: np.ndarray, what: str) -> tuple[np.ndarray, tuple[float, float]]:
    """Holes filled, clipped to [0, 1]; with its (nearest, farthest) range for the search.

    NaN and infinities are holes, as in depth files; a map mostly outside
    [0, 1] is refused (depth.check_unit_range), a few overshoots are clipped.
    """
    # Two passes in the common case (no holes, in range): the frame's prepare time.
    low, high = float(nearness.min()), float(nearness.max())
    if not (math.isfinite(low) and math.isfinite(high)):  # NaN (min/max pass it on) or inf
        finite = np.isfinite(nearness)
        if not finite.any():
            raise InputError(f"{what}: no valid pixels (all holes)")
        check_unit_range(nearness[finite], "nearness", what)
        nearness = fill_holes(np.where(finite, nearness, np.float32(np.nan)))
        low, high = float(nearness.min()), float(nearness.max())
    elif low < -UNIT_RANGE_SLACK or high > 1.0 + UNIT_RANGE_SLACK:
        check_unit_range(nearness, "nearness", what)
    if low < 0.0 or high > 1.0:
        nearness = np.clip(nearness, 0.0, 1.0)
        low, high = max(low, 0.0), min(high, 1.0)
    return nearness, (low, high)


def _search_shape(steps_per_nearness: float, ranges: list[tuple[float, float]]) -> tuple[bool, int]:
    """How raymarch searches: (from its local range, COARSE_STEPS) given the
    coarse steps per unit of nearness at the cone's edge and the nearness
    ranges searched. Long searches start from their local range and loop as
    long as each needs (COARSE_STEPS 0); short ones all take the most steps
    any of them takes, without a branch."""
    low = min(r[0] for r in ranges)
    high = max(r[1] for r in ranges)
    # A hair over, so that float rounding in the shader never makes one
    # fragment's count larger.
    most_steps = math.ceil(steps_per_nearness * (high - low) * (1.0 + 1e-6))
    if most_steps > LOCAL_RANGE_STEPS:
        return True, 0
    return False, max(most_steps, 1)


def _synthesis_defines(
    settings: SynthesisSettings,
    background: bool,
    local_range: bool = False,
    color_dtype: str = "f1",
    coarse_steps: int = 0,
    *,
    exact_rows: bool,
) -> dict[str, object]:
    """The defines of ``synthesis.glsl`` for these settings (``local_range``: long
    searches; ``color_dtype``: the colour texture's, for the encoding ``auto`` means;
    ``coarse_steps``: the most coarse steps of any search in the draw, to search
    without branches, or 0 for a loop as long as each search; ``exact_rows``: see
    Renderer.exact_rows)."""
    numpy_dtype = np.dtype(np.float32 if color_dtype == "f4" else np.uint8)
    return {
        "COLOR_SRGB": int(settings.prefilter and is_srgb(settings.color_encoding, numpy_dtype)),
        "NEARNESS_BLOCK": NEARNESS_BLOCK,
        "LOCAL_RANGE": int(local_range),
        "REFINE_STEPS": settings.refine_steps,
        "COARSE_STEPS": coarse_steps,
        "HOLES": _holes_define(settings.holes == "background"),
        "BACKGROUND_LAYER": int(background),
        "PREFILTER": int(settings.prefilter),
        "PREFILTER_TAPS": 4,
        "EXACT_ROWS": int(exact_rows),
    }


def _holes_define(background: bool) -> str:
    """The shaders' HOLES define: fill behind a depth step with the background, or stretch."""
    return "HOLES_BACKGROUND" if background else "HOLES_STRETCH"


def _quilt_uniforms(layout: AtlasLayout) -> dict[str, object]:
    """The uniforms of common.glsl's quilt_view and side_by_side_view: where a pixel of
    the atlas lies in which view (raymarch.frag, combine.frag, quilt.frag)."""
    return {
        "u_layout": (layout.columns, layout.rows),
        "u_tile_size": (float(layout.tile_width), float(layout.tile_height)),
        "u_inv_tile_size": (1.0 / layout.tile_width, 1.0 / layout.tile_height),
        "u_views": layout.views,
        "u_inv_views": 1.0 / layout.views,
    }


def _opaque(dtype: np.dtype) -> float:
    return {np.dtype(np.uint8): 255, np.dtype(np.uint16): 65535}.get(np.dtype(dtype), 1.0)


def _uniform(program: moderngl.Program | moderngl.ComputeShader, name: str) -> moderngl.Uniform:
    member = program[name]
    if not isinstance(member, moderngl.Uniform):
        raise GPUError(f"{name} is not a uniform of the program")
    return member


def _set_uniforms(
    program: moderngl.Program | moderngl.ComputeShader, values: Mapping[str, object]
) -> None:
    # Uniforms the compiler optimised away are absent from the program; skipping them is fine.
    for name, value in values.items():
        if name in program:
            _uniform(program, name).value = value
