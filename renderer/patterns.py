"""Calibration test patterns: synthetic views to weave and look at on a real panel.

:func:`pattern_views` makes N views (N, h, w, 3) float32 in [0, 1]; tile them
into a quilt (:func:`renderer.atlas.compose`) and weave them with the profile
you are tuning, then look at the panel. Four kinds:

``views``
    View v is a saturated colour of its own (hue v/N) with its number ``v``
    drawn large in black. Tells you which view reaches your eye.
``single``
    View V is white, every other view black. With a correct lens the whole
    panel lights up evenly from one place; errors show as bands.
``sweep``
    View v shows a white vertical line at x = (v + 0.5)/N of the width and a
    white horizontal line at y = (v + 0.5)/N of the height, on black. Moving
    your head, the lines should glide smoothly across the picture.
``ramp``
    View v is grey v/(N-1): a phase ramp. Moving your head, the panel should
    brighten (or darken) evenly from black to white, then jump back at the
    lens wrap.

Tuning a panel, step by step (X = pitch in subpixels, W = panel width in
pixels; change one parameter at a time, re-weave, look again):

1. **View order** (``invert_views``). Show ``views``. Move your head from
   left to right: the numbers must count *up* (view 0 is the leftmost
   camera, so the leftmost eye position sees it). If they count down, flip
   ``invert_views``. (Equally: with ``sweep``, the vertical line must move the
   same way your head does.)
2. **Pitch** (``pitch``). Show ``single`` and find the position where the
   panel is brightest. A wrong pitch shows as bright and dark *vertical*
   bands that move sideways as you move, but never go away. n
   bands across the width mean a pitch error of about n X² / (3 W)
   subpixels; change the pitch in the direction that widens the bands until
   the panel lights up as one field. Fine-tune with ``ramp``: the whole panel
   should have one grey level at any position.
3. **Slant** (``tan_slant``). Still with ``single``: *horizontal* bands (the
   brightness changing from top to bottom) mean a slant error. n bands over
   the height H mean an error in tan(alpha) of about n X / (3 H). Tilted
   bands mean both pitch and slant are off: fix the pitch first (make the
   bands horizontal), then the slant.
4. **Offset** (``offset``). Stand in the middle of the viewing zone, in front
   of the panel, and show ``views``: you should see the middle number,
   N // 2, with the left and right eyes on neighbouring numbers. Each view
   you are off is X / N subpixels of offset (adding moves the numbers up;
   down with ``invert_views``).
   With ``ramp`` the wrap (the jump from white to black) should then sit at
   the edges of the viewing zone, not in front of the panel.
5. **Check** with ``sweep``: the lines move smoothly and stay single. Lines
   that double or jump in steps of more than one view show crosstalk or a
   remaining pitch error; a jump back to the first position is the lens wrap
   (the pseudoscopic edge), expected only at the side of the zone.
"""

from __future__ import annotations

import colorsys

import numpy as np

from .errors import InputError
from .scenes import text_bitmap

PATTERNS = ("views", "single", "sweep", "ramp")


def view_colours(views: int) -> np.ndarray:
    """(N, 3) float32 saturated colours, hue v/N (view 0 red), distinct for every N <= 128."""
    return np.array(
        [colorsys.hsv_to_rgb(v / views, 1.0, 1.0) for v in range(views)], dtype=np.float32
    )


def _number_mask(number: int, width: int, height: int) -> np.ndarray:
    """(h, w) bool: ``number`` in the built-in font, about 40 % of the height, centred."""
    bitmap = np.asarray(text_bitmap(str(number)))[:-1, :-1]  # drop the cell's blank row/column
    scale = max(1, min(int(0.4 * height / bitmap.shape[0]), int(0.8 * width / bitmap.shape[1])))
    ink = np.kron(bitmap, np.ones((scale, scale), dtype=bool))
    ink = ink[:height, :width]  # tiny views: clip rather than fail
    mask = np.zeros((height, width), dtype=bool)
    top, left = (height - ink.shape[0]) // 2, (width - ink.shape[1]) // 2
    mask[top : top + ink.shape[0], left : left + ink.shape[1]] = ink
    return mask


def line_width_for(width: int, height: int) -> int:
    """Default sweep line width in pixels: about 1/120 of the shorter side, at least 1."""
    return max(1, round(min(width, height) / 120))


def _band(size: int, centre: float, line_width: int) -> np.ndarray:
    """(size,) bool: pixels whose centre lies less than half a line width from ``centre`` (pixels).

    At least the pixel holding ``centre`` is always set.
    """
    centres = np.arange(size) + 0.5
    band = np.abs(centres - centre) < line_width / 2.0
    band[min(int(np.floor(centre)), size - 1)] = True
    return band


def _check(kind: str, views: int, width: int, height: int, view: int | None) -> None:
    if kind not in PATTERNS:
        raise InputError(f"pattern: unknown kind {kind!r} (expected one of {', '.join(PATTERNS)})")
    if not 1 <= views <= 128:
        raise InputError(f"pattern: views: expected 1..128, got {views}")
    if width < 1 or height < 1:
        raise InputError(f"pattern: size {width}x{height} has no pixels")
    if kind == "single" and view is None:
        raise InputError(f"pattern: single: give the view to light (view 0..{views - 1})")
    if kind == "single" and view is not None and not 0 <= view < views:
        raise InputError(f"pattern: single: view must be 0..{views - 1}, got {view}")


def pattern_views(
    kind: str,
    views: int,
    width: int,
    height: int,
    view: int | None = None,
    line_width: int | None = None,
) -> np.ndarray:
    """(N, height, width, 3) float32 views of the test pattern ``kind`` (see the module docstring).

    ``view`` is the lit view of ``single``; ``line_width`` (pixels) the
    thickness of the ``sweep`` lines (default :func:`line_width_for`).
    """
    _check(kind, views, width, height, view)
    out = np.zeros((views, height, width, 3), dtype=np.float32)
    if kind == "views":
        for v, colour in enumerate(view_colours(views)):
            out[v] = colour
            out[v][_number_mask(v, width, height)] = 0.0
    elif kind == "single":
        out[view] = 1.0
    elif kind == "sweep":
        thickness = line_width or line_width_for(width, height)
        for v in range(views):
            fraction = (v + 0.5) / views
            out[v][:, _band(width, fraction * width, thickness)] = 1.0
            out[v][_band(height, fraction * height, thickness), :] = 1.0
    else:  # ramp
        for v in range(views):
            out[v] = v / (views - 1) if views > 1 else 0.5
    return out
