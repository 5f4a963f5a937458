"""Depth conversion: every depth kind a user meets, normalised to nearness.

Nearness ``n`` is in [0, 1] with 1 = nearest (README, Conventions); NaN
marks a hole (unknown depth). Pure numpy, no GPU.

Kinds and their formulas:

- ``nearness``: white = near. Integer files: ``n = code / integer_max``;
  float files: the stored value, clipped to [0, 1].
- ``farness``: white = far. As ``nearness``, then ``n = 1 - value``.
- ``metric``: distance ``z`` (same unit as the file; integer codes are used as
  plain numbers). Mapped through inverse depth between a near and a far
  plane, ``n = (1/z - 1/far) / (1/near - 1/far)``, clipped to [0, 1],
  because disparity is linear in ``1/z``. ``z <= 0`` is a hole; ``z = +inf``
  (the sky of a CG render) is infinitely far, ``1/z = 0``: nearness 0, not a
  hole. Planes left unset are the nearest finite distance of the map and its
  farthest, which is infinity where the map has a sky (then ``n = near / z``).
- ``disparity``: ``d = raw * disparity_scale`` pixels. ``D`` = the largest
  finite ``|d|``, ``n = d / D`` and the renderer uses convergence 0, so the
  view at ``s = +1`` reproduces the given disparity exactly. A map with
  negative disparities gives ``n`` in [-1, 1]; the shear is linear in ``n``,
  so that is still exact.

For every kind NaN, +-inf (metric: -inf) and the declared ``unknown`` raw value
are holes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .errors import InputError

DepthKind = Literal["nearness", "farness", "metric", "disparity"]
DEPTH_KINDS: tuple[str, ...] = ("nearness", "farness", "metric", "disparity")

# Relative aspect-ratio difference tolerated between depth and colour: depth
# maps from estimators are often rounded to a multiple of 8 or 14 pixels.
ASPECT_TOLERANCE = 0.01


def _finite_number(field: str, value: object) -> float:
    """``value`` as a float, or InputError naming ``field`` if it is not a finite number."""
    if isinstance(value, bool):
        raise InputError(f"{field}: expected a number, got {value!r}")
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{field}: expected a number, got {value!r}") from None
    if not math.isfinite(number):
        raise InputError(f"{field}: must be a finite number, got {value!r}")
    return number


@dataclass(frozen=True)
class DepthSpec:
    """How to read a depth file's raw values.

    ``near`` / ``far``: for ``metric``, the distances (same unit as the file)
    that map to nearness 1 and 0; ``None`` takes the smallest / largest finite
    positive value of the data (the far plane at infinity where the map holds +inf,
    a sky). ``unknown``: a raw value marking a hole (e.g. 0
    in many disparity maps), compared with the raw values before any scaling.
    ``disparity_scale``: for ``disparity``, pixels per raw unit (integer files
    store codes, e.g. 1/256 for KITTI's 16-bit PNGs).
    """

    kind: DepthKind = "nearness"
    near: float | None = None
    far: float | None = None
    unknown: float | None = None
    disparity_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in DEPTH_KINDS:
            raise InputError(f"depth.kind: {self.kind!r} is not one of {', '.join(DEPTH_KINDS)}")
        for field in ("near", "far"):
            value = getattr(self, field)
            if value is not None and _finite_number(f"depth.{field}", value) <= 0:
                raise InputError(f"depth.{field}: must be > 0, got {value!r}")
        if self.near is not None and self.far is not None and not self.near < self.far:
            raise InputError(
                f"depth.near: must be less than depth.far, got near={self.near!r}, far={self.far!r}"
            )
        if self.unknown is not None:
            _finite_number("depth.unknown", self.unknown)
            if abs(self.unknown) > float(np.finfo(np.float32).max):
                raise InputError(
                    f"depth.unknown: {self.unknown} is beyond the range of the depth values"
                )
        if _finite_number("depth.disparity_scale", self.disparity_scale) <= 0:
            raise InputError(f"depth.disparity_scale: must be > 0, got {self.disparity_scale!r}")


@dataclass(frozen=True)
class DepthImage:
    """Raw depth values as read from a file, row 0 = top.

    ``values``: (H, W) float32; integer files keep their codes as numbers
    (0..255 or 0..65535), float files their stored values.
    ``integer_max``: 255 or 65535 when the file held integers, None for floats.
    ``source``: the file name, used in messages.
    """

    values: np.ndarray
    integer_max: int | None
    source: str


@dataclass(frozen=True)
class Nearness:
    """A nearness map (H, W) float32, 1 = nearest, NaN = hole.

    ``max_disparity``: for kind ``disparity`` the largest shift ``D`` in pixels
    implied by the data (render it with convergence 0); None for other kinds.
    """

    nearness: np.ndarray
    max_disparity: float | None


def hole_mask(depth: DepthImage, spec: DepthSpec) -> np.ndarray:
    """(H, W) bool, True where the raw value is a hole for ``spec``.

    Holes: NaN, +-inf, the raw ``spec.unknown`` value, and for ``metric`` also
    ``z <= 0`` (a distance must be positive), but not ``z = +inf`` (infinitely far).
    """
    raw = np.asarray(depth.values, dtype=np.float32)
    holes = ~np.isfinite(raw)
    if spec.kind == "metric":
        holes &= ~(raw == np.inf)
    if spec.unknown is not None:
        # Compare in float32, the precision the raw values are stored in.
        holes |= raw == np.float32(spec.unknown)
    if spec.kind == "metric":
        holes |= raw <= 0
    return holes


def to_nearness(depth: DepthImage, spec: DepthSpec) -> Nearness:
    """Convert raw depth values to nearness in [0, 1] (NaN = hole).

    See the module docstring for each kind's formula. Raises InputError when
    every pixel is a hole, when a disparity map is all zero, or when a metric
    map's near plane is not closer than its far plane.
    """
    raw = np.asarray(depth.values, dtype=np.float32)
    if raw.ndim != 2 or raw.size == 0:
        raise InputError(
            f"{depth.source}: depth values must be a non-empty 2-D array, got shape {raw.shape}"
        )
    holes = hole_mask(depth, spec)
    valid = ~holes
    if not valid.any():
        raise InputError(f"{depth.source}: depth map has no valid pixels (all holes)")

    # Work on the valid pixels only: holes never enter arithmetic, so no
    # numpy warnings for 1/0 or NaN and no NaN leaking into min/max. Without
    # holes that is every pixel in order: the flat view gives the same values
    # without the masked gather and scatter (~15 ms a 1080p frame).
    whole = bool(valid.all())
    values = (raw.reshape(-1) if whole else raw[valid]).astype(np.float64)
    max_disparity: float | None = None
    if spec.kind in ("nearness", "farness"):
        # In place: ``values`` is this call's own copy, and each fresh 16 MB
        # temporary of a 1080p map costs more in page faults than its arithmetic.
        if depth.integer_max is not None:
            np.divide(values, depth.integer_max, out=values)
        else:
            check_unit_range(values, spec.kind, depth.source)
        np.clip(values, 0.0, 1.0, out=values)
        if spec.kind == "farness":
            np.subtract(1.0, values, out=values)
    elif spec.kind == "metric":
        values = _metric_to_nearness(values, spec, depth.source)
    else:
        values, max_disparity = _disparity_to_nearness(values, spec, depth.source)

    if whole:
        nearness = values.astype(np.float32).reshape(raw.shape)
    else:
        nearness = np.full(raw.shape, np.nan, dtype=np.float32)
        nearness[valid] = values
    return Nearness(nearness=nearness, max_disparity=max_disparity)


def check_unit_range(values: np.ndarray, kind: str, source: str) -> None:
    """A float map of nearness or farness lies in [0, 1]; filtering may overshoot a
    little, but a map mostly outside it holds something else (distances, pixels),
    which clipping would flatten without a word."""
    low, high = float(values.min()), float(values.max())
    if low >= -UNIT_RANGE_SLACK and high <= 1.0 + UNIT_RANGE_SLACK:
        return
    outside = np.count_nonzero((values < -UNIT_RANGE_SLACK) | (values > 1.0 + UNIT_RANGE_SLACK))
    if outside > 0.01 * values.size:
        raise InputError(
            f"{source}: {kind} lies in 0..1, but {100.0 * outside / values.size:.0f} % of "
            f"the values do not (they span {low:g}..{high:g}); for distances give "
            "--depth-kind metric with --near and --far, for pixels of shift --depth-kind disparity"
        )


UNIT_RANGE_SLACK = 0.01
"""How far a float nearness or farness map may overshoot [0, 1] (then clipped)."""


def _metric_to_nearness(z: np.ndarray, spec: DepthSpec, source: str) -> np.ndarray:
    """Inverse-depth mapping of positive distances ``z`` (+inf: infinitely far) to
    nearness in [0, 1]."""
    finite = z[np.isfinite(z)]
    if finite.size == 0 and spec.near is None:
        raise InputError(
            f"{source}: metric depth is infinitely far everywhere; give its near plane "
            "(--near, near over HTTP, or the profile's depth.near)"
        )
    near = float(finite.min()) if spec.near is None else float(spec.near)
    if spec.far is not None:
        far = float(spec.far)
    else:  # with a sky at infinity, the far plane is there: 1/far = 0, n = near / z
        far = math.inf if finite.size < z.size else float(finite.max())
    if spec.near is None and spec.far is None and near == far:
        raise InputError(
            f"{source}: metric depth is constant ({near:g}); give its near and far planes "
            "(--near and --far, or the profile's depth.near and depth.far)"
        )
    if not near < far:
        raise InputError(
            f"{source}: metric near plane {near:g} is not closer than far plane {far:g};"
            " give its near and far planes (--near and --far, or the profile's depth.near and"
            " depth.far)"
        )
    n = (1.0 / z - 1.0 / far) / (1.0 / near - 1.0 / far)
    return np.clip(n, 0.0, 1.0)


def _disparity_to_nearness(
    raw: np.ndarray, spec: DepthSpec, source: str
) -> tuple[np.ndarray, float]:
    """``n = d / D`` with ``d = raw * scale`` pixels and ``D = max |d|``; returns (n, D)."""
    d = raw * spec.disparity_scale
    max_disparity = float(np.abs(d).max())
    if max_disparity == 0.0:
        raise InputError(f"{source}: disparity map is all zero")
    return d / max_disparity, max_disparity


def resample_nearness(n: np.ndarray, height: int, width: int, source: str) -> np.ndarray:
    """Resample a nearness map (h, w) to the colour resolution (height, width).

    Method: bilinear interpolation on pixel centres (align-centres convention:
    source coordinate ``= (dst + 0.5) * src_size / dst_size - 0.5``, clamped
    to ``[0, src_size - 1]`` at the borders) where all four taps are known.
    Where any of the four taps is a hole (NaN), the output takes the value of
    the nearest tap instead (which may itself be NaN), so holes never blur into
    their neighbours and depth edges next to holes keep their values. No
    low-pass prefilter is applied when shrinking.

    Depth and colour must have the same aspect ratio (within 1%); otherwise
    InputError. Returns a new (height, width) float32 array.
    """
    src = np.asarray(n, dtype=np.float32)
    if src.ndim != 2 or src.size == 0:
        raise InputError(f"{source}: depth must be a non-empty 2-D array, got shape {src.shape}")
    if height <= 0 or width <= 0:
        raise InputError(f"{source}: target size {width}x{height} is not positive")
    h, w = src.shape
    if (h, w) == (height, width):
        return src.copy()
    aspect_depth, aspect_color = w / h, width / height
    if abs(aspect_depth - aspect_color) / aspect_color > ASPECT_TOLERANCE:
        raise InputError(
            f"{source}: depth is {w}x{h}, aspect {aspect_depth:.4g} differs from colour"
            f" {width}x{height} (aspect {aspect_color:.4g})"
        )

    y0, y1, fy = _taps(h, height)
    x0, x1, fx = _taps(w, width)
    fy = fy[:, None]
    fx = fx[None, :]
    rows0, rows1 = src[y0], src[y1]
    # NaN in any tap propagates through the products (NaN * 0 is NaN), which
    # is exactly the "any tap is a hole" test. errstate: a stray inf tap would
    # give inf * 0 -> NaN; that is handled as a hole too, without a warning.
    with np.errstate(invalid="ignore"):
        top = rows0[:, x0] * (1 - fx) + rows0[:, x1] * fx
        bottom = rows1[:, x0] * (1 - fx) + rows1[:, x1] * fx
        out = top * (1 - fy) + bottom * fy
    out = out.astype(np.float32, copy=False)

    bad_y, bad_x = np.nonzero(np.isnan(out))
    if bad_y.size:
        # Nearest tap: the lower index unless the fraction is at least 0.5.
        near_y = np.where(fy[:, 0] >= 0.5, y1, y0)
        near_x = np.where(fx[0, :] >= 0.5, x1, x0)
        out[bad_y, bad_x] = src[near_y[bad_y], near_x[bad_x]]
    return out


def _taps(src_size: int, dst_size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per destination index: lower tap, upper tap and fraction (align-centres, clamped)."""
    coord = (np.arange(dst_size, dtype=np.float64) + 0.5) * (src_size / dst_size) - 0.5
    coord = np.clip(coord, 0.0, src_size - 1)
    lower = np.floor(coord).astype(np.intp)
    upper = np.minimum(lower + 1, src_size - 1)
    frac = (coord - lower).astype(np.float32)
    return lower, upper, frac


def nearness_blocks(nearness: np.ndarray, block: int) -> np.ndarray:
    """(H, ceil(W / block), 2) float32: the smallest and largest nearness of each
    run of ``block`` pixels in each row (the last run takes the row's last pixels)."""
    height, width = nearness.shape
    runs = -(-width // block)
    padded = np.pad(nearness, ((0, 0), (0, runs * block - width)), mode="edge")
    ranges = np.empty((height, runs, 2), dtype=np.float32)
    low, high = ranges[:, :, 0], ranges[:, :, 1]
    low[...] = high[...] = padded[:, 0::block]
    for offset in range(1, block):  # strided slices: far faster than a reduction over the block
        np.minimum(low, padded[:, offset::block], out=low)
        np.maximum(high, padded[:, offset::block], out=high)
    return ranges
