"""View synthesis settings and the pure math behind the GPU methods.

Every method implements the disparity model (README, Conventions),
``x_v = x_src - s_v * D * (n - c)``; see ``shaders/synthesis.glsl`` (the
backward search of ``raymarch`` and ``direct``), ``shaders/sweep.comp`` and
``shaders/mesh_grid.glsl`` (the grid ``mesh`` and ``mrt`` displace, drawn by
``mesh_instanced.vert`` or ``mesh.vert``) for how each one evaluates it
(``mrt``: also ``renderer/mrt.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from .color import COLOR_ENCODINGS, ColorEncoding
from .errors import InputError

HoleMode = Literal["background", "stretch"]
HOLE_MODES: tuple[str, ...] = ("background", "stretch")
DepthEdges = Literal["keep", "align"]
DEPTH_EDGES: tuple[str, ...] = ("keep", "align")
Method = Literal["raymarch", "mesh", "mrt", "direct", "sweep"]
METHODS: tuple[str, ...] = ("raymarch", "mesh", "mrt", "direct", "sweep")
PANEL_ONLY_METHODS: tuple[str, ...] = ("direct",)
"""Methods that synthesize the panel's subpixels themselves: no atlas, no views."""
SIDE_BY_SIDE_METHODS: tuple[str, ...] = ("raymarch", "sweep")
"""Methods that, for a panel alone, store the views side by side per pixel
(:func:`renderer.atlas.side_by_side`) rather than as the quilt: the weave reads them faster."""
MeshDraw = Literal["instanced", "passes"]
MESH_DRAWS: tuple[str, ...] = ("instanced", "passes")
MAX_VIEWS = 128
MAX_DISPARITY = 2048.0
"""The largest D, source pixels: a larger one is a scaled map or a typo, not a picture."""


@dataclass(frozen=True)
class SynthesisSettings:
    """How views are made from a frame.

    ``max_disparity`` (D) is the largest shift, in source pixels, at the edge
    of the view cone (s = +-1); ``convergence`` (c) is the nearness that stays
    put (the screen plane).
    """

    views: int = 9
    max_disparity: float = 24.0
    convergence: float = 0.5
    method: Method = "raymarch"
    grid: tuple[int, int] | None = None
    """mesh, mrt: grid nodes (columns, rows); None = one node per source pixel."""
    steps_per_pixel: float = 0.5
    """raymarch, direct: coarse search steps per view pixel of search span."""
    refine_steps: int = 2
    """raymarch, direct: bisection steps after the coarse search (a secant step follows)."""
    holes: HoleMode = "background"
    """What a view shows behind a foreground edge: the background continued
    (from the frame's background layer where it has one) or the edge stretched."""
    hole_threshold: float = 1.0
    """Source pixels of stretch across a depth step that make it a hole."""
    prefilter: bool = False
    """Low-pass content along x where it shifts more than a pixel between
    neighbouring views (anti-aliasing between views, raymarch and direct)."""
    prefilter_step: float | None = None
    """The shift between neighbouring views, in source pixels per unit of nearness,
    that the prefilter smooths over; None: these views' own, 2 D / (N - 1). (Given
    to render one view of a larger set alone, as ``renderer.evaluate`` does.)"""
    depth_edges: DepthEdges = "keep"
    """``align``: snap soft depth edges to the colour edges first (renderer.edges)."""
    color_encoding: ColorEncoding = "auto"
    """How the colour is coded: ``srgb`` codes are decoded to blend views in
    linear light; ``linear`` values (EXR) are blended as they are; ``auto``:
    linear for float images, sRGB for 8- and 16-bit ones (renderer.color)."""
    views_per_pass: int = 4
    """mrt: views drawn per pass through multiple render targets, 1..8 (capped by the GL)."""
    view_size: tuple[int, int] | None = None
    """mrt: render-target size (width, height) of each view; None = the atlas tile."""
    mesh_draw: MeshDraw = "instanced"
    """mesh: every view in one instanced draw, or one render pass per view as the seed ran it."""

    def __post_init__(self) -> None:
        self._check_types()
        if not 1 <= self.views <= MAX_VIEWS:
            raise InputError(f"views: {self.views} is out of range 1..{MAX_VIEWS}")
        if not (0.0 <= self.max_disparity <= MAX_DISPARITY) or not np.isfinite(self.max_disparity):
            raise InputError(
                f"disparity: {self.max_disparity:g} is out of range 0..{MAX_DISPARITY:g} pixels (from "
                "--disparity, the profile, or a disparity map; a map stored scaled, as 16-bit "
                "files often are, needs --disparity-scale)"
            )
        if not 0.0 <= self.convergence <= 1.0:
            raise InputError(f"convergence: {self.convergence} is out of range 0..1 (nearness)")
        if self.method not in METHODS:
            raise InputError(f"method: {self.method!r} is not one of {', '.join(METHODS)}")
        if self.grid is not None and (min(self.grid) < 2 or max(self.grid) > 16384):
            raise InputError(f"grid: {self.grid} must have 2..16384 nodes per side")
        if not 0.05 <= self.steps_per_pixel <= 8.0:
            raise InputError(f"steps_per_pixel: {self.steps_per_pixel} is out of range 0.05..8")
        if not 0 <= self.refine_steps <= 16:
            raise InputError(f"refine_steps: {self.refine_steps} is out of range 0..16")
        if self.holes not in HOLE_MODES:
            raise InputError(f"holes: {self.holes!r} is not one of {', '.join(HOLE_MODES)}")
        if self.color_encoding not in COLOR_ENCODINGS:
            raise InputError(
                f"color_encoding: {self.color_encoding!r} is not one of {', '.join(COLOR_ENCODINGS)}"
            )
        if self.depth_edges not in DEPTH_EDGES:
            raise InputError(
                f"depth_edges: {self.depth_edges!r} is not one of {', '.join(DEPTH_EDGES)}"
            )
        if not 0.0 < self.hole_threshold <= 1024.0:
            raise InputError(
                f"hole_threshold: {self.hole_threshold} is out of range (0, 1024] pixels"
            )
        if not 1 <= self.views_per_pass <= 8:
            raise InputError(f"views_per_pass: {self.views_per_pass} is out of range 1..8")
        if self.mesh_draw not in MESH_DRAWS:
            raise InputError(f"mesh_draw: {self.mesh_draw!r} is not one of {', '.join(MESH_DRAWS)}")
        if self.view_size is not None and (min(self.view_size) < 1 or max(self.view_size) > 16384):
            raise InputError(f"view_size: {self.view_size} must be 1..16384 pixels per side")

    def _check_types(self) -> None:
        """Each field of the type it is used as, before any comparison: from Python a
        string, a bool or None where a number goes is an InputError naming the field."""
        for name in ("views", "refine_steps", "views_per_pass"):
            if not _is_whole(getattr(self, name)):
                raise InputError(f"{name}: {getattr(self, name)!r} is not a whole number")
        for name in ("max_disparity", "convergence", "steps_per_pixel", "hole_threshold"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise InputError(f"{name}: {value!r} is not a number")
        step = self.prefilter_step
        if step is not None and (
            isinstance(step, bool)
            or not isinstance(step, (int, float, np.number))
            or not 0.0 <= step <= 4096.0
        ):
            raise InputError(f"prefilter_step: {step!r} is not a number of pixels in 0..4096")
        if not isinstance(self.prefilter, (bool, np.bool_)):
            raise InputError(f"prefilter: {self.prefilter!r} is not true or false")
        for name in ("grid", "view_size"):
            pair = getattr(self, name)
            if pair is not None and not (
                isinstance(pair, (tuple, list)) and len(pair) == 2 and all(map(_is_whole, pair))
            ):
                raise InputError(f"{name}: {pair!r} is not a pair of whole numbers (columns, rows)")


def _is_whole(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def camera_positions(views: int) -> np.ndarray:
    """s_v = 2v/(N-1) - 1 for v = 0..N-1 ([0.0] when N = 1)."""
    if views == 1:
        return np.zeros(1)
    return 2.0 * np.arange(views) / (views - 1) - 1.0


def shear_matrix(
    s: float, max_disparity: float, convergence: float, source_width: int
) -> np.ndarray:
    """The orthographic shear of view ``s`` for ``mesh.vert``, acting on (x_ndc, y_ndc, n, 1).

    x moves by ``-s D (n - c)`` source pixels, i.e. ``2 s D / W`` NDC units per
    unit of nearness; z becomes ``1 - 2n`` so the depth test keeps the nearest.
    """
    k = 2.0 * s * max_disparity / source_width
    return np.array(
        [
            [1.0, 0.0, -k, k * convergence],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, -2.0, 1.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def orthographic_matrix(
    left: float, right: float, bottom: float, top: float, near: float, far: float
) -> np.ndarray:
    """The orthographic projection of ``glOrtho`` (the seed built its projection with
    it, one side pulled in; see :func:`seed_view_matrix` for why this one is whole)."""
    return np.array(
        [
            [2.0 / (right - left), 0.0, 0.0, -(right + left) / (right - left)],
            [0.0, 2.0 / (top - bottom), 0.0, -(top + bottom) / (top - bottom)],
            [0.0, 0.0, -2.0 / (far - near), -(far + near) / (far - near)],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def seed_view_matrix(
    s: float, max_disparity: float, convergence: float, source_width: int
) -> np.ndarray:
    """The seed's per-pass matrix (thesis §2.2.4.2): an orthographic projection times a shear.

    The shear moves x by ``-k (n - c)`` with ``k = 2 s D / W`` (NDC per unit of
    nearness) and leaves z = n; ``glOrtho(-1, 1, -1, 1, -1, 0)`` keeps x and y
    and maps n to ``z = 1 - 2n``. The product is :func:`shear_matrix`, to the bit.

    How it relates to the seed: the seed sheared x by ``a h`` (no convergence
    plane) and pulled one side of the projection in to hide the gap the shear
    leaves at the view's edge. A pulled-in side is a zoom of
    ``W / (W - |s| D max|n - c|)`` about the other edge, different in every
    view: points at the convergence plane would move between views and every
    pixel would leave ``x_v = x - s D (n - c)`` by up to that gap. Ours keeps
    the projection whole and covers the gap instead by pushing the grid's
    outer columns out by ``u_edge_extend`` (shaders/mesh.vert), which
    stretches only the outermost cell.
    """
    k = 2.0 * s * max_disparity / source_width
    shear = np.array(
        [
            [1.0, 0.0, -k, k * convergence],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    return orthographic_matrix(-1.0, 1.0, -1.0, 1.0, -1.0, 0.0) @ shear


def view_step(views: int, max_disparity: float) -> float:
    """Source pixels that content at unit |n - c| moves between neighbouring views:
    neighbouring cameras are 2 / (N - 1) apart, so 2 D / (N - 1) (0 for one view)."""
    return 2.0 / (views - 1) * max_disparity if views > 1 else 0.0


def prefilter_step(settings: SynthesisSettings) -> float:
    """The prefilter's width per unit |n - c|, source pixels: the view step (of two
    views for one), unless given."""
    if settings.prefilter_step is not None:
        return float(settings.prefilter_step)
    return view_step(max(settings.views, 2), settings.max_disparity)


def grid_nodes(settings: SynthesisSettings, source_w: int, source_h: int) -> tuple[int, int]:
    """The (columns, rows) of the mesh and mrt grid for a frame of that size: the
    settings' grid, or one node per source pixel. A grid over twice the frame's
    pixels each way is refused: finer than the depth map adds nothing but time
    (and memory)."""
    columns, rows = settings.grid or (source_w, source_h)
    if columns > 2 * source_w or rows > 2 * source_h:
        raise InputError(
            f"grid: {columns}x{rows} nodes for a {source_w}x{source_h} frame; "
            f"at most {2 * source_w}x{2 * source_h}"
        )
    return columns, rows


def grid_indices(columns: int, rows: int) -> np.ndarray:
    """Triangle list (uint32) over a row-major grid of nodes, two triangles per cell."""
    node = np.arange(columns * rows, dtype=np.uint32).reshape(rows, columns)
    a, b = node[:-1, :-1], node[:-1, 1:]
    c, d = node[1:, :-1], node[1:, 1:]
    return np.stack([a, b, c, b, d, c], axis=-1).ravel()
