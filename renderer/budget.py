"""The depth budget of a frame on a panel: how far its content moves between
neighbouring views, against how far the panel can move it and keep it sharp.

A lenticular panel samples the light field at its lenses: across, one sample
per lens (``pitch / 3`` panel pixels for a lens pitch of ``pitch`` subpixels);
along the view cone, one per view. Content that moves ``m`` panel pixels
between neighbouring views is shown at the panel's full resolution while ``m``
is at most one lens; farther from the screen plane the panel can show its
detail only ``m / lens`` times coarser (the display's depth of field: Zwicker,
Matusik, Durand and Pfister, "Antialiasing for Automultiscopic 3D Displays",
EGSR 2006). Without ``--prefilter`` the detail it cannot show aliases between
the views (it flickers as the eye moves); with it, it is blurred away.

The motion follows the disparity model (README, Conventions): neighbouring
cameras are ``2 / (N - 1)`` apart, so content of nearness ``n`` moves
``2 D |n - c| / (N - 1)`` source pixels between them, times the panel's width
over the source's once the views are stretched to the panel. Where the lens
shows fewer views than are rendered (25 views on a lens of 9 phases), the
neighbours an eye sees are views the lens shows, up to ``gap`` rendered views
apart, and move ``gap`` times as far.

"Sharp" is the lens's sampling alone: crosstalk between neighbouring views
softens any content off the screen plane a little (``lentimux simulate``
shows it).

Pure numpy: ``lentimux budget`` prints it, and so can anything holding a frame.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .errors import InputError
from .profiles import Profile
from .views import MAX_DISPARITY, SynthesisSettings
from .weave import LensGeometry, shown_views

FIT_PERCENTILES = (1.0, 99.0)
"""The nearness range a suggestion fits: all but the nearest and the farthest 1 % of
the picture, so that a few stray depth values (an estimator's specks) do not set it."""


@dataclass(frozen=True)
class DepthBudget:
    """One frame's depth budget (see the module's docstring); lengths in panel pixels."""

    views: int
    max_disparity: float
    convergence: float
    panel_per_source: float
    """Panel pixels per source pixel across: the views are stretched to the panel."""
    lens: float
    """The lens pitch across, in panel pixels: the panel's depth of field per view."""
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
    """The share of the picture's known depth that moves more than one lens a view."""
    worst_lenses: float
    """The largest motion between neighbouring views, in lenses."""
    fitting_disparity: float | None
    """The largest D at this convergence that keeps the fit range within one lens a
    view (None: any, as with one view shown or a fit range at the screen plane; it
    may exceed MAX_DISPARITY, the most lentimux takes)."""
    centred_convergence: float
    """The convergence that halves the fit range about the screen plane."""
    centred_disparity: float | None
    """The largest D that keeps the fit range within one lens a view at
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
        found["fit_range"] = list(self.fit_range)
        found["cone_front"] = self.cone_front
        found["cone_behind"] = self.cone_behind
        return found


def step_per_nearness(
    views: int, max_disparity: float, panel_per_source: float, view_gap: int = 1
) -> float:
    """Panel pixels that content at unit |n - c| moves between neighbouring views the
    lens shows, ``view_gap`` rendered views apart."""
    if views < 2:
        return 0.0
    return 2.0 * max_disparity / (views - 1) * panel_per_source * view_gap


def shown_view_gap(profile: Profile, views: int) -> int:
    """The most rendered views between two neighbouring views the lens shows (1: it
    shows them all; 0: it shows one). Across the cone only: the last view and the
    first are not neighbours (the pseudoscopic edge)."""
    if views < 2:
        return 0
    shown = np.flatnonzero(shown_views(LensGeometry.from_profile(profile.with_views(views))))
    return int(np.diff(shown).max()) if shown.size > 1 else 0


def _fitting_disparity(
    views: int, lens: float, panel_per_source: float, view_gap: int, spread: float
) -> float | None:
    """The D for which content ``spread`` of nearness from the screen plane moves one
    lens between neighbouring views (None: any D, nothing there moves)."""
    if views < 2 or view_gap == 0 or spread <= 0.0:
        return None
    return lens * (views - 1) / (2.0 * panel_per_source * view_gap * spread)


def depth_budget(
    nearness: np.ndarray, settings: SynthesisSettings, profile: Profile
) -> DepthBudget:
    """The depth budget of a nearness map (H, W; NaN holes left out) rendered with
    ``settings`` for ``profile``'s panel."""
    known = nearness[np.isfinite(nearness)]
    if known.size == 0:
        raise InputError("depth: holds no known depth (every value is a hole)")
    width = nearness.shape[1]
    panel_per_source = profile.panel.width / width
    lens = float(profile.lens.pitch) / 3.0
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
    spread_here = max(high - convergence, convergence - low, 0.0)
    return DepthBudget(
        views=views,
        max_disparity=disparity,
        convergence=convergence,
        panel_per_source=panel_per_source,
        lens=lens,
        view_gap=gap,
        nearest=nearest,
        farthest=farthest,
        fit_range=(low, high),
        front_step=per_nearness * max(nearest - convergence, 0.0),
        behind_step=per_nearness * max(convergence - farthest, 0.0),
        # A motion of one lens within float rounding is within: a D suggested for
        # exactly one lens must not put the depth piled at 8-bit extremes beyond.
        beyond_share=float(np.count_nonzero(steps > lens * (1.0 + 1e-6))) / known.size,
        worst_lenses=float(steps.max()) / lens,
        fitting_disparity=_fitting_disparity(views, lens, panel_per_source, gap, spread_here),
        centred_convergence=(low + high) / 2.0,
        centred_disparity=_fitting_disparity(
            views, lens, panel_per_source, gap, (high - low) / 2.0
        ),
    )


def _down(value: float) -> str:
    """A D to suggest, to 0.1 px rounded down: rounded up it would move a hair more
    than a lens."""
    return f"{math.floor(value * 10.0) / 10.0:.1f}"


def describe_budget(budget: DepthBudget) -> list[str]:
    """The budget as ``lentimux budget`` prints it, a line each."""
    fit_share = f"{100 - FIT_PERCENTILES[0] * 2:g} %"
    lines = [
        f"depth: nearness {budget.farthest:.2f}..{budget.nearest:.2f} "
        f"({fit_share} of the picture within {budget.fit_range[0]:.2f}.."
        f"{budget.fit_range[1]:.2f}); screen plane c = {budget.convergence:.2f}, "
        f"D = {budget.max_disparity:g} px, {budget.views} view{'s' if budget.views != 1 else ''}",
        f"panel: lenses {budget.lens:.2f} px apart: content that moves up to that far "
        "between neighbouring views stays sharp (its depth of field)",
    ]
    if budget.view_gap == 0:
        lines.append(
            "one view"
            + (" shown by the lens" if budget.views > 1 else "")
            + ": nothing moves between views"
        )
        return lines
    shown = (
        f" the lens shows (up to {budget.view_gap} rendered views apart)"
        if budget.view_gap > 1
        else ""
    )
    lines.append(
        f"between neighbouring views{shown}: up to {budget.front_step:.2f} px in front of the "
        f"screen, {budget.behind_step:.2f} px behind (first view to last: "
        f"{budget.cone_front:.1f} px, {budget.cone_behind:.1f} px)"
    )
    if budget.beyond_share == 0.0:
        lines.append(
            f"within the depth of field: all of the picture (up to {budget.worst_lenses:.2f} "
            "lenses a view)"
        )
    else:
        lines.append(
            f"beyond the depth of field: {100.0 * budget.beyond_share:.1f} % of the picture, "
            f"up to {budget.worst_lenses:.2f} lenses a view (its detail shows "
            f"{max(budget.worst_lenses, 1.0):.1f} times coarser there; without --prefilter "
            "it flickers between views)"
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
    """The screen plane at the middle of the depth, where it allows more disparity."""
    centred = f"; --convergence {budget.centred_convergence:.2f}"
    if budget.centred_disparity is None:  # the fit range is flat: put it at the screen
        return f"{centred} puts it at the screen plane, for any --disparity"
    if budget.centred_disparity <= fitting * 1.01:
        return ""  # the screen plane is at the middle already
    if budget.centred_disparity > MAX_DISPARITY:
        return f"{centred} allows any --disparity up to {MAX_DISPARITY:g}"
    return (
        f"{centred} --disparity {_down(budget.centred_disparity)} puts the screen plane "
        "at its middle"
    )
