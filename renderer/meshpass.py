"""Method "mesh", draw "passes": the seed's brute force as a list of render passes.

The seed's engine (thesis §2.1.2.1) renders a frame as a list of
``RenderPass`` structures run one after another through one function: each
names its vertex array, shader program, framebuffer and viewport, and a
binding function sets that pass's uniforms before the draw; the viewport's
buffers are cleared first. Its brute force (§3.1, "setting the maximum
number of render targets as one") is one such pass per view, each through
its own shear and projection matrix (:func:`renderer.views.seed_view_matrix`).

:func:`mesh_passes` builds that list and :class:`renderer.pipeline.Renderer`
runs it in a loop. The builder is pure Python: the GL objects are handed in
and only carried, so the plan can be checked without a GPU.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from .atlas import AtlasLayout
from .views import SynthesisSettings, camera_positions, seed_view_matrix

ArrayT = TypeVar("ArrayT")
ProgramT = TypeVar("ProgramT")
FramebufferT = TypeVar("FramebufferT")


@dataclass(frozen=True)
class MeshPass(Generic[ArrayT, ProgramT, FramebufferT]):
    """One view's render pass: what the seed's ``RenderPass`` held, plus its layers."""

    view: int
    vertex_array: ArrayT
    program: ProgramT
    framebuffer: FramebufferT
    viewport: tuple[int, int, int, int]
    """(x, y, width, height) of the view's tile in the atlas; also the scissor and the clear."""
    uniforms: Mapping[str, object]
    """Set before the draw (the seed's binding function); a 4x4 array is a row-major matrix."""
    clear_color: tuple[float, float, float, float]
    layers: tuple[tuple[str, str], ...]
    """(colour, nearness) texture names, drawn in order into the same depth buffer."""


def mesh_passes(
    settings: SynthesisSettings,
    layout: AtlasLayout,
    source_width: int,
    vertex_array: ArrayT,
    program: ProgramT,
    framebuffer: FramebufferT,
    clear_color: tuple[float, float, float, float],
    layers: tuple[tuple[str, str], ...],
) -> list[MeshPass[ArrayT, ProgramT, FramebufferT]]:
    """One pass per view, view 0 first, each into its own tile of the atlas."""
    passes = []
    for view, s in enumerate(camera_positions(settings.views)):
        x0, y0 = layout.tile_origin(view)
        matrix = seed_view_matrix(
            float(s), settings.max_disparity, settings.convergence, source_width
        )
        uniforms = {
            "u_shear": matrix,
            # The gap the shear opens at the view's edge, plus a margin for the
            # cell the edge node was moved from (see views.seed_view_matrix).
            "u_edge_extend": abs(float(matrix[0, 2])) + 4.0 / layout.tile_width,
            # Stretch in source pixels: the shear moves nodes by source pixels,
            # so a cell widens by -s D dn whatever the grid size.
            "u_stretch_scale": float(s) * settings.max_disparity,
        }
        passes.append(
            MeshPass(
                view=view,
                vertex_array=vertex_array,
                program=program,
                framebuffer=framebuffer,
                viewport=(x0, y0, layout.tile_width, layout.tile_height),
                uniforms=uniforms,
                clear_color=clear_color,
                layers=layers,
            )
        )
    return passes


def column_major(matrix: np.ndarray) -> bytes:
    """A row-major numpy matrix as the float32 column-major bytes a GLSL ``mat4`` reads."""
    return np.ascontiguousarray(matrix.T, dtype="f4").tobytes()
