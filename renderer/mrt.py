"""Method ``mrt``: the seed thesis's multiple-render-target view synthesis (§2.2.2-2.2.4).

The views are split into a left and a right side around the original view.
Each side is rendered in passes; a pass draws the displacement grid once,
sheared for the pass's *base view* (its innermost one), and writes up to
``views_per_pass`` views at once through multiple render targets. Only the
base view is exact: the others share its geometry, so the fragment shader
"pulls" the source texture sideways by an amount from the fragment's
nearness and the view's distance from the base (``texcoord + vec2(mod * i,
0)``, ``shaders/mrt.frag``). A combiner pass then copies the views from the
two per-side texture arrays into the quilt atlas (``shaders/combine.frag``).

A choice where the thesis is terse: it shears each pass by "adding up the
view_disparity multiplied by the number of views for each pass", which read
literally leaves the first pass of each side unsheared, exact at the
original view (which odd N copies from the source anyway). Here each pass is
sheared for its own innermost view, one view step out from the previous
pass's outermost: every pass then has one exact view, and the largest pull
is the pass size minus one, not the pass size.

How the seed's ``Init()`` parameters map onto lentimux:

- ``grid_size``: ``SynthesisSettings.grid`` (default: one node per source pixel).
  It counts nodes, where the seed counts cells: a grid of 384x216 here has
  383x215 cells, 0.5 % fewer triangles than the seed's grid of that size.
- ``input_size`` (the render-target size): ``SynthesisSettings.view_size``,
  ``--view-size`` (default: the atlas tile, so the combiner copies pixel for pixel).
- ``output_size``: the atlas layout's size.
- ``num_views``: ``SynthesisSettings.views``.
- ``view_disparity``: derived from the project's disparity model instead of
  being a free parameter: neighbouring views are ``2 / (N - 1)`` apart in
  camera position, i.e. ``2 D / (N - 1)`` source pixels per unit of
  ``n - c`` (:func:`pull_per_view`). The seed scaled its raw value by an
  empirical constant "because the distortion was too large"; the model gives
  the exact amount, so there is no such constant here.
- ``max_draw_buffers``: ``SynthesisSettings.views_per_pass``, clamped to
  ``GL_MAX_DRAW_BUFFERS`` (:func:`effective_views_per_pass`).

Everything here but :func:`attach_layers` (and the GL entry points it loads) is
plain numpy/Python and needs no GPU.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .context import gl_entry_point
from .errors import GPUError, InputError

Side = Literal["left", "right"]


@dataclass(frozen=True)
class MrtPass:
    """One view-rendering pass: its side, its views (innermost first) and their array layers."""

    side: Side
    views: tuple[int, ...]
    first_layer: int
    """Layer of ``views[0]`` in the side's texture array; the others follow in order."""

    @property
    def base_view(self) -> int:
        """The view whose shear the grid is drawn with (exact); the rest are pulled from it."""
        return self.views[0]

    @property
    def layers(self) -> tuple[int, ...]:
        return tuple(range(self.first_layer, self.first_layer + len(self.views)))


def effective_views_per_pass(requested: int, max_draw_buffers: int) -> int:
    """Views per pass the GL can give: the seed's min(user value, GL_MAX_DRAW_BUFFERS)."""
    if requested < 1:
        raise InputError(f"views_per_pass: {requested} must be at least 1")
    return max(1, min(requested, max_draw_buffers))


def centre_view(views: int) -> int | None:
    """The view at s = 0 (the source itself) for odd N; None for even N."""
    return views // 2 if views % 2 == 1 else None


def side_views(views: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(left, right) view indices, each ordered from the centre outward.

    Each side holds ``N // 2`` views. For odd N the centre view is the
    source frame and belongs to neither side: the combiner copies it from the
    source texture, so it costs no pass (the seed's "the middle one is the
    original").
    """
    half = views // 2
    left = tuple(range(half - 1, -1, -1))
    right = tuple(range(views - half, views))
    return left, right


def passes_per_side(views: int, views_per_pass: int) -> int:
    """The seed's ``ceil((num_views / 2) / max_draw_buffers)``, with N / 2 rounded down.

    Rounding down is the choice that matches the views a side holds (the
    centre view of odd N needs no pass), and keeps 25 views at 4 per pass at
    three passes per side rather than four.
    """
    return math.ceil((views // 2) / views_per_pass)


def pass_sizes(count: int, passes: int) -> list[int]:
    """``count`` views over ``passes`` passes, as even as possible, larger passes first.

    The seed divides views "so that each pass renders the smallest possible
    number of views": 12 views at up to 8 per pass are two passes of 6, not
    8 + 4, which keeps the largest pull (and its artifacts) as small as the
    pass count allows.
    """
    if passes == 0:
        return []
    base, extra = divmod(count, passes)
    return [base + (1 if p < extra else 0) for p in range(passes)]


def pass_plan(views: int, views_per_pass: int) -> list[MrtPass]:
    """Every view-rendering pass, left side first, each side from the centre outward."""
    if views_per_pass < 1:
        raise InputError(f"views_per_pass: {views_per_pass} must be at least 1")
    plan: list[MrtPass] = []
    passes = passes_per_side(views, views_per_pass)
    for side, ordered in zip(("left", "right"), side_views(views), strict=True):
        layer = 0
        for size in pass_sizes(len(ordered), passes):
            plan.append(MrtPass(side, ordered[layer : layer + size], layer))  # type: ignore[arg-type]
            layer += size
    return plan


def pull_per_view(views: int, max_disparity: float, source_width: int) -> float:
    """Texture-u shift per view step per unit of (n - c), toward the right side (s grows).

    A fragment of the base view ``s_b`` shows source point ``x_src`` with
    nearness ``n``, at ``x = x_src - s_b D (n - c)``. Assuming the depth
    there does not change, view ``s_b + k ds`` sees at the same ``x`` the
    point ``x_src + k ds D (n - c)``: ``k`` steps of ``ds D / W`` in texture
    u per unit of ``n - c``, with ``ds = 2 / (N - 1)``. Where the depth does
    change (an edge, a slope) the assumption is wrong by more the larger
    ``k``: the seed's artifacts, which grow with the views per pass.
    """
    if views < 2:
        return 0.0
    return float(2.0 * max_disparity / ((views - 1) * source_width))


def side_sign(side: Side) -> float:
    """Direction of the pull: left views move to smaller s, right views to larger."""
    return -1.0 if side == "left" else 1.0


# -- layer attachments (the one thing moderngl does not expose) ---------------
#
# moderngl attaches a texture array as a *layered* attachment (all layers,
# drawn to layer 0 without a geometry shader) and has no call for one layer,
# so the pass framebuffers are made by moderngl with the arrays attached
# whole, then pointed at single layers with glFramebufferTextureLayer and
# given the depth renderbuffer (which a layered framebuffer cannot have:
# INCOMPLETE_LAYER_TARGETS). The contexts are EGL (renderer.context), so the
# entry points come from eglGetProcAddress.

_GL_FRAMEBUFFER = 0x8D40
_GL_COLOR_ATTACHMENT0 = 0x8CE0
_GL_DEPTH_ATTACHMENT = 0x8D00
_GL_RENDERBUFFER = 0x8D41
_GL_FRAMEBUFFER_COMPLETE = 0x8CD5

_gl: dict[str, Any] = {}


def _entry_points() -> dict[str, Any]:
    if not _gl:
        uint, sint = ctypes.c_uint, ctypes.c_int
        prototypes = {
            "glFramebufferTextureLayer": ctypes.CFUNCTYPE(None, uint, uint, uint, sint, sint),
            "glFramebufferRenderbuffer": ctypes.CFUNCTYPE(None, uint, uint, uint, uint),
            "glCheckFramebufferStatus": ctypes.CFUNCTYPE(uint, uint),
        }
        for name, prototype in prototypes.items():
            address = gl_entry_point(name)
            if address is None:
                raise GPUError(f"mrt: the GL driver has no {name} (through EGL)")
            _gl[name] = prototype(address)
    return _gl


def attach_layers(
    framebuffer: Any, array_glo: int, layers: tuple[int, ...], depth_glo: int
) -> None:
    """Point colour attachment i of ``framebuffer`` at ``layers[i]`` of the array; add the depth.

    ``framebuffer`` must have been made with the array attached ``len(layers)`` times.
    """
    gl = _entry_points()
    framebuffer.use()
    for index, layer in enumerate(layers):
        gl["glFramebufferTextureLayer"](
            _GL_FRAMEBUFFER, _GL_COLOR_ATTACHMENT0 + index, array_glo, 0, layer
        )
    gl["glFramebufferRenderbuffer"](
        _GL_FRAMEBUFFER, _GL_DEPTH_ATTACHMENT, _GL_RENDERBUFFER, depth_glo
    )
    status = gl["glCheckFramebufferStatus"](_GL_FRAMEBUFFER)
    if status != _GL_FRAMEBUFFER_COMPLETE:
        raise GPUError(f"mrt: pass framebuffer incomplete (status 0x{status:04x})")
    # moderngl turns depth writes off for a framebuffer it made without depth.
    framebuffer.depth_mask = True


def layer_table(views: int, plan: list[MrtPass]) -> np.ndarray:
    """(N, 2) int32: per view, (side: -1 centre / 0 left / 1 right, layer in that side's array)."""
    table = np.full((views, 2), (-1, 0), np.int32)
    for p in plan:
        for view, layer in zip(p.views, p.layers, strict=True):
            table[view] = (0 if p.side == "left" else 1, layer)
    return table
