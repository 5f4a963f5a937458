"""The depth budget of a frame on a panel: how far its content moves between
neighbouring views, against how far the panel can move it and keep its detail.

A lenticular panel samples the light field at its lenses: across, one sample
per lens (``pitch / 3`` panel pixels for a lens pitch of ``pitch`` subpixels);
along the view cone, one per view. Content that moves ``m`` panel pixels
between neighbouring views is shown at the panel's full resolution while ``m``
is at most one lens; farther from the screen plane the panel can show its
detail only ``m / lens`` times coarser (the display's depth of field: Zwicker,
Matusik, Durand and Pfister, "Antialiasing for Automultiscopic 3D Displays",
EGSR 2006), and detail finer than that aliases between the views: it
flickers as the eye moves. A frame whose pixels are wider than a lens on the
panel (a small frame stretched to a large panel) holds no detail finer than
its pixel, so it keeps all it has while ``m`` is at most one of its pixels:
the limit, ``sharp_step``, is the wider of the two.

The motion follows the disparity model (README, Conventions): content of
nearness ``n`` moves :func:`renderer.views.view_step` ``|n - c|`` source
pixels between neighbouring views, times the panel's width over the source's
once the views are stretched to the panel. Where the lens shows fewer views
than are rendered (25 views on a lens of 9 phases), the neighbours an eye
sees are views the lens shows, up to ``view_gap`` rendered views apart, and
move that many times as far.

The limit counts the lens's sampling alone: crosstalk between neighbouring
views softens any content off the screen plane a little (``lentimux
simulate`` shows it). Independent of ``--prefilter``, whose blur goes by the
motion between rendered views in source pixels.

Pure numpy: ``lentimux budget`` prints it, and so can anything holding a frame.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .edges import align_depth_edges
from .errors import InputError
from .frame import Frame
from .profiles import Profile
from .views import MAX_DISPARITY, SynthesisSettings, view_step
from .weave import LensGeometry, shown_views

FIT_PERCENTILES = (1.0, 99.0)
"""The nearness range a suggestion fits: all but the nearest and the farthest 1 % of
the picture, so that a few stray depth values (an estimator's specks) do not set it."""
FIT_SHARE = FIT_PERCENTILES[1] - FIT_PERCENTILES[0]
"""The percentage of the picture that the fit range holds."""
CONVERGENCE_DIGITS = 2
"""A suggested convergence is rounded to this many decimals, as it is printed, and
the disparity suggested with it fits the rounded value."""


@dataclass(frozen=True)
class DepthBudget:
    """One frame's depth budget (see the module's docstring); lengths in panel pixels."""

    views: int
    max_disparity: float
    convergence: float
    panel_per_source: float
    """Panel pixels per source pixel across: the views are stretched to the panel."""
    lens: float
    """The lens pitch across, in panel pixels."""
    sharp_step: float
    """The most content may move between neighbouring views and keep its detail: a
    lens, or a source pixel where that is wider (the depth of field per view)."""
    view_gap: int
    """Rendered views between neighbouring views the lens shows: 1 where it shows
    every view, 0 where it shows only one (nothing then moves)."""
    nearest: float
    farthest: float
    fit_range: tuple[float, float]
    """The nearness range suggestions fit (FIT_PERCENTILES of the known depth)."""
    front_step: float
    """How far the nearest content in front of the screen plane moves between
    neighbouring views (0 when nothing is in front)."""
    behind_step: float
    """The same for the farthest content behind it."""
    beyond_share: float
    """The share of the picture's known depth that moves more than ``sharp_step``."""
    worst_ratio: float
    """The largest motion between neighbouring views over ``sharp_step``: how many
    times coarser the detail that moves most shows (within the limit at 1 or less)."""
    fitting_disparity: float | None
    """The largest D at this convergence that keeps the fit range within the limit
    (None: any, as with one view shown or a fit range at the screen plane; it may
    exceed MAX_DISPARITY, the most lentimux takes)."""
    centred_convergence: float
    """The convergence at the middle of the fit range, to CONVERGENCE_DIGITS."""
    centred_disparity: float | None
    """The largest D that keeps the fit range within the limit at
    ``centred_convergence`` (None: any)."""

    @property
    def cone_front(self) -> float:
        """How far the nearest content moves from the first view to the last:
        ``2 D (n - c)`` source pixels, in panel pixels."""
        return (
            2.0
            * self.max_disparity
            * max(self.nearest - self.convergence, 0.0)
            * (self.panel_per_source)
        )

    @property
    def cone_behind(self) -> float:
        return (
            2.0
            * self.max_disparity
            * max(self.convergence - self.farthest, 0.0)
            * (self.panel_per_source)
        )

    def as_dict(self) -> dict[str, Any]:
        found = asdict(self)
        found["cone_front"] = self.cone_front
        found["cone_behind"] = self.cone_behind
        return found


def step_per_nearness(
    views: int, max_disparity: float, panel_per_source: float, view_gap: int = 1
) -> float:
    """Panel pixels that content at unit |n - c| moves between neighbouring views the
    lens shows, ``view_gap`` rendered views apart."""
    return view_step(views, max_disparity) * panel_per_source * view_gap


def shown_view_gap(profile: Profile, views: int) -> int:
    """The most rendered views between two neighbouring views the lens shows (1: it
    shows them all; 0: it shows one). Across the cone only: the last view and the
    first are not neighbours (the pseudoscopic edge)."""
    if views < 2:
        return 0
    shown = np.flatnonzero(shown_views(LensGeometry.from_profile(profile.with_views(views))))
    return int(np.diff(shown).max()) if shown.size > 1 else 0


def _fitting_disparity(
    views: int, sharp_step: float, panel_per_source: float, view_gap: int, spread: float
) -> float | None:
    """The D for which content ``spread`` of nearness from the screen plane moves
    ``sharp_step`` between neighbouring views (None: any D, nothing there moves)."""
    per_disparity = step_per_nearness(views, 1.0, panel_per_source, view_gap) * spread
    return sharp_step / per_disparity if per_disparity > 0.0 else None


def depth_budget(
    nearness: np.ndarray, settings: SynthesisSettings, profile: Profile
) -> DepthBudget:
    """The depth budget of a nearness map (H, W; NaN holes left out) rendered with
    ``settings`` for ``profile``'s panel."""
    known = nearness[np.isfinite(nearness)]
    if known.size == 0:
        raise InputError("depth: holds no known depth (every value is a hole)")
    panel_per_source = profile.panel.width / nearness.shape[1]
    lens = float(profile.lens.pitch) / 3.0
    sharp_step = max(lens, panel_per_source)
    views, disparity, convergence = (
        settings.views,
        float(settings.max_disparity),
        float(settings.convergence),
    )
    gap = shown_view_gap(profile, views)
    per_nearness = step_per_nearness(views, disparity, panel_per_source, gap)
    nearest, farthest = float(known.max()), float(known.min())
    low, high = (float(value) for value in np.percentile(known, FIT_PERCENTILES))
    steps = per_nearness * np.abs(known - convergence)
    centred = round((low + high) / 2.0, CONVERGENCE_DIGITS)

    def fitting(c: float) -> float | None:
        spread = max(high - c, c - low, 0.0)
        return _fitting_disparity(views, sharp_step, panel_per_source, gap, spread)

    return DepthBudget(
        views=views,
        max_disparity=disparity,
        convergence=convergence,
        panel_per_source=panel_per_source,
        lens=lens,
        sharp_step=sharp_step,
        view_gap=gap,
        nearest=nearest,
        farthest=farthest,
        fit_range=(low, high),
        front_step=per_nearness * max(nearest - convergence, 0.0),
        behind_step=per_nearness * max(convergence - farthest, 0.0),
        # A motion of one limit within float rounding is within: a D suggested for
        # exactly the limit must not put the depth piled at 8-bit extremes beyond.
        beyond_share=float(np.count_nonzero(steps > sharp_step * (1.0 + 1e-6))) / known.size,
        worst_ratio=float(steps.max()) / sharp_step,
        fitting_disparity=fitting(convergence),
        centred_convergence=centred,
        centred_disparity=fitting(centred),
    )


def _down(value: float) -> str:
    """A D to suggest, to 0.1 px rounded down: rounded up it would move a hair more
    than the limit."""
    return f"{math.floor(value * 10.0) / 10.0:.1f}"


def describe_budget(budget: DepthBudget) -> list[str]:
    """The budget as ``lentimux budget`` prints it, a line each."""
    fit_share = f"{FIT_SHARE:g} %"
    views = f"{budget.views} view{'s' if budget.views != 1 else ''}"
    lines = [
        f"depth: nearness {budget.farthest:.2f}..{budget.nearest:.2f} ({fit_share} of the "
        f"picture within {budget.fit_range[0]:.2f}..{budget.fit_range[1]:.2f}); screen plane "
        f"c = {budget.convergence:.2f}, D = {budget.max_disparity:g} px, {views}",
    ]
    if budget.sharp_step > budget.lens:
        lines.append(
            f"panel: lenses {budget.lens:.2f} px apart, the frame's pixels {budget.sharp_step:.2f} "
            "px wide on it: content that moves up to a pixel between neighbouring views keeps "
            "its detail (the depth of field)"
        )
    else:
        lines.append(
            f"panel: lenses {budget.lens:.2f} px apart: content that moves up to that far "
            "between neighbouring views stays sharp (its depth of field)"
        )
    if budget.view_gap == 0:
        shown = " shown by the lens" if budget.views > 1 else ""
        lines.append(f"one view{shown}: nothing moves between views")
        return lines
    apart = (
        f" the lens shows (up to {budget.view_gap} rendered views apart)"
        if budget.view_gap > 1
        else ""
    )
    lines.append(
        f"between neighbouring views{apart}: up to {budget.front_step:.2f} px in front of the "
        f"screen, {budget.behind_step:.2f} px behind (first view to last: "
        f"{budget.cone_front:.1f} px, {budget.cone_behind:.1f} px)"
    )
    if budget.beyond_share == 0.0:
        lines.append(
            f"within the depth of field: all of the picture (at most {budget.worst_ratio:.2f} "
            "of it between neighbouring views)"
        )
    else:
        lines.append(
            f"beyond the depth of field: {100.0 * budget.beyond_share:.1f} % of the picture, "
            f"moving up to {budget.worst_ratio:.2f} times it between neighbouring views (its "
            f"detail shows up to {budget.worst_ratio:.2f} times coarser there, or flickers "
            "between views)"
        )
    fitting = budget.fitting_disparity
    if fitting is None:
        lines.append(f"{fit_share} of the picture lies at the screen plane: any --disparity fits")
        return lines
    if fitting > MAX_DISPARITY:
        lines.append(
            f"any --disparity up to {MAX_DISPARITY:g} (the most lentimux takes) keeps "
            f"{fit_share} of the picture within it"
        )
        return lines
    fits = fitting >= budget.max_disparity
    lines.append(
        ("any --disparity up to" if fits else "--disparity")
        + f" {_down(fitting)} {'keeps' if fits else 'would keep'} {fit_share} of "
        f"the picture within it at c = {budget.convergence:.2f}"
        + _centred_suggestion(budget, fitting)
    )
    return lines


def _centred_suggestion(budget: DepthBudget, fitting: float) -> str:
    """The screen plane at the middle of the depth, where it allows more disparity;
    nothing where it is there already, to the digits printed."""
    if round(budget.convergence, CONVERGENCE_DIGITS) == budget.centred_convergence:
        return ""
    centred = f"; --convergence {budget.centred_convergence:.{CONVERGENCE_DIGITS}f}"
    if budget.centred_disparity is None:  # the fit range is flat: put it at the screen
        return f"{centred} puts it at the screen plane, for any --disparity"
    if budget.centred_disparity <= fitting:
        return ""
    if budget.centred_disparity > MAX_DISPARITY:
        return f"{centred} allows any --disparity up to {MAX_DISPARITY:g}"
    return (
        f"{centred} --disparity {_down(budget.centred_disparity)} puts the screen plane "
        "at its middle"
    )


def frame_budget(frame: Frame, settings: SynthesisSettings, profile: Profile) -> DepthBudget:
    """The depth budget of a frame, measured on the depth its views are made from (its
    edges aligned with ``--depth-edges align``); a background layer is left out."""
    nearness = frame.nearness
    if settings.depth_edges == "align":
        nearness = align_depth_edges(nearness, frame.color)
    return depth_budget(nearness, settings, profile)
