"""Speed reference: wheel (axle) rotation over time, from a tacho, a speed channel or the vibration.

:class:`SpeedReference` is the one form every order-domain pipeline takes. It is built by the
estimators of this module (tacho pulses, a GPS/train-bus speed channel, tacholess tracking of a
known order) or directly from a known profile (:meth:`SpeedReference.from_profile`), which is how
the model and the tests use it.
"""

from __future__ import annotations

import itertools
import logging
import math
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import units
from ..errors import ParameterError, nearest
from ..recording import Channel, Recording

if TYPE_CHECKING:  # pragma: no cover
    from scipy.interpolate import BSpline

    from ..config import ModelConfig

__all__ = ["SpeedChoice", "SpeedReference", "looks_like_tacho", "refine_speed", "speed_choice", "speed_from_channel",
           "speed_from_tacho", "speed_from_vibration", "speed_reference"]


@dataclass(frozen=True, slots=True, eq=False)
class SpeedReference:
    """Wheel (axle) rotation frequency over time.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Times in s (relative to the recording's start), strictly increasing.
    wheel_hz : ndarray, shape (n,)
        Axle rotation frequency in rev/s at `t`.
    wheel_radius_m : float
        Rolling radius used to convert to vehicle speed.
    source : str
        ``"tacho"``, ``"speed"``, ``"vibration"`` or ``"given"``.
    confidence : ndarray, shape (n,)
        0..1 per sample (1 for a clean tacho; from the ridge's SNR for tacholess estimates).
    segments : tuple of (t0, t1)
        Valid spans; gaps in the reference lie between them and are never interpolated across.
    params : Mapping
        Every setting used and what was repaired (``missing_pulses``, ``extra_pulses``...).
    """

    t: NDArray[np.float64]
    wheel_hz: NDArray[np.float64]
    wheel_radius_m: float
    source: str = "given"
    confidence: NDArray[np.float64] | None = None
    segments: tuple[tuple[float, float], ...] = ()
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        f = np.asarray(self.wheel_hz, dtype=np.float64)
        if t.ndim != 1 or t.shape != f.shape or t.size < 2:
            raise ParameterError(f"SpeedReference: t and wheel_hz must be 1-D of equal length >= 2, got {t.shape} and {f.shape}")
        if np.any(np.diff(t) <= 0):
            raise ParameterError("SpeedReference: t must be strictly increasing")
        if not np.all(np.isfinite(f)):
            raise ParameterError("SpeedReference: wheel_hz holds NaN or inf; split the reference into segments instead")
        conf = np.ones_like(t) if self.confidence is None else np.asarray(self.confidence, dtype=np.float64)
        segs = self.segments or ((float(t[0]), float(t[-1])),)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "wheel_hz", f)
        object.__setattr__(self, "confidence", conf)
        object.__setattr__(self, "segments", tuple((float(a), float(b)) for a, b in segs))
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))
        object.__setattr__(self, "wheel_radius_m", float(self.wheel_radius_m))

    # -- constructors --------------------------------------------------------------------------
    @classmethod
    def from_profile(cls, t: ArrayLike, wheel_hz: ArrayLike, *, wheel_radius_m: float,
                     source: str = "given", **params: object) -> SpeedReference:
        return cls(np.asarray(t, float), np.asarray(wheel_hz, float), wheel_radius_m, source, params=params)

    @classmethod
    def from_speed_kmh(cls, t: ArrayLike, speed_kmh: ArrayLike, *, wheel_radius_m: float,
                       source: str = "given", **params: object) -> SpeedReference:
        f = np.asarray(speed_kmh, float) / 3.6 / (2 * np.pi * wheel_radius_m)
        return cls(np.asarray(t, float), f, wheel_radius_m, source, params=params)

    # -- derived -------------------------------------------------------------------------------
    @property
    def speed_kmh(self) -> NDArray[np.float64]:
        """Vehicle speed in km/h at `t` (v = 2 pi R f)."""
        return self.wheel_hz * 2 * np.pi * self.wheel_radius_m * 3.6

    @property
    def t_start(self) -> float:
        return float(self.t[0])

    @property
    def t_end(self) -> float:
        return float(self.t[-1])

    def wheel_hz_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """Axle rotation frequency at times `t` (linear between reference points)."""
        return np.interp(np.asarray(t, float), self.t, self.wheel_hz)

    def speed_kmh_at(self, t: ArrayLike) -> NDArray[np.float64]:
        return self.wheel_hz_at(t) * 2 * np.pi * self.wheel_radius_m * 3.6

    def wheel_revs_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """Cumulative axle revolutions since ``t[0]`` at times `t`.

        Exact integral of the piecewise-linear ``wheel_hz`` (trapezoids between reference points,
        and the quadratic within the interval that holds each `t`).
        """
        tq = np.asarray(t, float)
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (self.wheel_hz[1:] + self.wheel_hz[:-1]) * np.diff(self.t))])
        i = np.clip(np.searchsorted(self.t, tq, side="right") - 1, 0, self.t.size - 2)
        dt = tq - self.t[i]
        slope = (self.wheel_hz[i + 1] - self.wheel_hz[i]) / (self.t[i + 1] - self.t[i])
        return cum[i] + self.wheel_hz[i] * dt + 0.5 * slope * dt * dt

    def __repr__(self) -> str:
        v = self.speed_kmh
        return (f"SpeedReference({self.source}, {self.t[0]:.2f}-{self.t[-1]:.2f} s, "
                f"{v.min():.1f}-{v.max():.1f} km/h, {len(self.segments)} segment(s))")


# =================================================================================================
# Estimators
# =================================================================================================

_log = logging.getLogger(__name__)
_KMH_PER_WHEEL_HZ = 2 * np.pi * 3.6  # times R


def _check_radius(wheel_radius_m: float) -> float:
    r = float(wheel_radius_m)
    if not (math.isfinite(r) and 0.1 <= r <= 2.0):
        raise ParameterError(f"{wheel_radius_m=} must be a rolling radius between 0.1 and 2 m")
    return r


def _check_positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(f"{name}={value!r} must be a finite number > 0")
    return v


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the runs of True in `mask`."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(d[::2], d[1::2], strict=True)]


def _smooth_spline(t: NDArray[np.float64], y: NDArray[np.float64], spacing_s: float) -> BSpline:
    """Least-squares cubic spline of y(t) with interior knots every `spacing_s` (local, banded).

    Dense data are first reduced to bin means (16 bins per knot interval, weighted by count; 8 beyond
    4096 intervals, i.e. records of more than ~15 min at 0.2 s, where the least-squares solve of the
    bins dominates); a smooth curve's bin mean lies on the curve to second order in the bin width, so
    the fit is unchanged while the cost stays O(n).
    """
    from scipy.interpolate import make_lsq_spline

    t0, t1 = float(t[0]), float(t[-1])
    n_int = max(1, int(np.floor((t1 - t0) / spacing_s)))
    n_bins = (16 if n_int <= 4096 else 8) * n_int
    w = np.ones_like(t)
    if t.size > 2 * n_bins:
        from ._kernels import bin_sums

        cnt, st, sy = bin_sums(t, y, n_bins)  # one pass, no temporaries over the pulses
        ok = cnt > 0
        tb = st[ok] / cnt[ok] + t0
        yb = sy[ok] / cnt[ok] + y[0]
        t, y, w = tb, yb, np.sqrt(cnt[ok])
    interior = t0 + (t1 - t0) * np.arange(1, n_int) / n_int
    # each knot interval must hold data (Schoenberg-Whitney); drop knots of empty intervals
    if interior.size:
        c = np.histogram(t, np.concatenate([[t0], interior, [t1 + 1e-12]]))[0]
        while interior.size and np.any(c[:-1] < 2):
            interior = np.delete(interior, int(np.argmax(c[:-1] < 2)))
            c = np.histogram(t, np.concatenate([[t0], interior, [t1 + 1e-12]]))[0]
    knots = np.concatenate([[t0] * 4, interior, [t[-1]] * 4])
    knots[-4:] = max(t1, float(t[-1]))
    k = 3 if t.size >= interior.size + 4 else 1
    if k == 1:
        knots = np.concatenate([[t0] * 2, [t1] * 2])
        return make_lsq_spline(t, y, knots, k=k, w=w, method="norm-eq")
    return _lsq_spline(t, y, knots, k, w)


def _lsq_spline(x: NDArray[np.float64], y: NDArray[np.float64], knots: NDArray[np.float64], k: int,
                w: NDArray[np.float64]) -> BSpline:
    """Weighted least-squares spline (min sum (w (y - s(x)))^2), the banded normal equations solved by Cholesky.

    What ``make_lsq_spline(method="norm-eq")`` solves, in O(n): its time grew with the square of the
    number of knots (18 000 knot intervals, an hour at 0.2 s: 1.07 s against 0.08 s here; the same
    spline to 1e-10 of the speed). Each row of the design matrix holds the k + 1 basis functions that
    are nonzero at x; the normal matrix is summed diagonal by diagonal from them.
    """
    from scipy.interpolate import BSpline, make_lsq_spline
    from scipy.linalg import solveh_banded

    nc = knots.size - k - 1
    A = BSpline.design_matrix(x, knots, k).tocsr()
    rows_ok = A.nnz == x.size * (k + 1) and not np.any(np.diff(A.indptr) != k + 1)
    if rows_ok:
        J = A.indices.reshape(-1, k + 1)
        j0 = J[:, 0]
        rows_ok = bool(np.all(J == j0[:, None] + np.arange(k + 1)))
    if not rows_ok:  # not the layout assumed (k + 1 consecutive columns a row): scipy's own solver
        return make_lsq_spline(x, y, knots, k=k, w=w, method="norm-eq")
    B = A.data.reshape(-1, k + 1)
    w2 = w * w
    ab = np.zeros((k + 1, nc))  # upper banded form: ab[k - d, j] = M[j - d, j]
    for d in range(k + 1):
        for a in range(k + 1 - d):
            ab[k - d] += np.bincount(j0 + a + d, weights=w2 * B[:, a] * B[:, a + d], minlength=nc)
    rhs = np.zeros(nc)
    for a in range(k + 1):
        rhs += np.bincount(j0 + a, weights=w2 * y * B[:, a], minlength=nc)
    return BSpline.construct_fast(knots, solveh_banded(ab, rhs), k)


def _grid(t0: float, t1: float, rate_hz: float) -> NDArray[np.float64]:
    n = max(2, int(np.floor((t1 - t0) * rate_hz)) + 1)
    g = t0 + np.arange(n) / rate_hz
    if g[-1] < t1 - 1e-9:
        g = np.append(g, t1)
    return g


def _assemble(pieces: list[tuple[NDArray, NDArray, NDArray]], wheel_radius_m: float, source: str,
              params: dict[str, object], what: str) -> SpeedReference:
    if not pieces:
        raise ParameterError(f"{what}: no valid speed segment remains")
    t = np.concatenate([p[0] for p in pieces])
    f = np.concatenate([p[1] for p in pieces])
    c = np.concatenate([p[2] for p in pieces])
    segs = tuple((float(p[0][0]), float(p[0][-1])) for p in pieces)
    # a segment boundary repeats no time: nudge a shared end (t strictly increasing)
    keep = np.concatenate([[True], np.diff(t) > 0])
    return SpeedReference(t[keep], f[keep], wheel_radius_m, source, c[keep], segs, params)


# -- tacho -----------------------------------------------------------------------------------------
def _rail_fraction(x: NDArray[np.float64]) -> tuple[float, float]:
    """Largest fraction of samples sitting exactly at the minimum or maximum, and that value."""
    vmax, vmin = float(x.max()), float(x.min())
    fmax, fmin = float(np.mean(x == vmax)), float(np.mean(x == vmin))
    return (fmax, vmax) if fmax >= fmin else (fmin, vmin)


def _tacho_levels(x: NDArray[np.float64], name: str, unit: str) -> tuple[float, float, float]:
    vmin, vmax = float(x.min()), float(x.max())
    if vmax - vmin <= 1e-12 * max(abs(vmin), abs(vmax), 1e-300):
        raise ParameterError(f"tacho channel {name!r} is flat (every sample {vmin:g} {unit}): no pulses to detect")
    at_rail, rail = _rail_fraction(x)
    if at_rail >= 0.98:
        raise ParameterError(
            f"tacho channel {name!r} is saturated: {100 * at_rail:.1f} % of samples sit at {rail:g} {unit} "
            "(rule: under 98 % at one extreme value)")
    p_lo, p_hi = np.percentile(x, [0.1, 99.9])
    if not p_hi - p_lo > 1e-9 * max(abs(p_lo), abs(p_hi), 1e-300):
        raise ParameterError(
            f"tacho channel {name!r} has no edges: 99.8 % of samples lie at {p_lo:g} {unit} (rule: a pulse train "
            "spends > 0.1 % of the time in each state)")
    mid0 = 0.5 * (p_lo + p_hi)
    low = float(np.median(x[x < mid0]))
    high = float(np.median(x[x >= mid0]))
    amp = high - low
    return low + 0.3 * amp, low + 0.7 * amp, low + 0.5 * amp


def _whole_period_error(te: NDArray[np.float64], a: int, b: int, period: float) -> float:
    """How far the interval te[a]..te[b] is from a whole number (>= 1) of periods (0.5 off the ends)."""
    if a < 0 or b >= te.size:
        return 0.5
    r = (te[b] - te[a]) / period
    return abs(r - max(1.0, round(r)))


def _remove_extra(te: NDArray[np.float64], period: NDArray[np.float64]) -> tuple[NDArray[np.float64], int]:
    """Drop spurious pulses: for each interval < 0.75 of the local period, remove the pulse whose
    removal leaves the joined interval closest to a whole number of periods (when that is closer
    than the short interval is to one period). Removing a true pulse by mistake costs nothing in
    the count: the joined interval then reads as two periods, i.e. one missing pulse."""
    short = np.flatnonzero(np.diff(te) < 0.75 * period)
    if short.size == 0:  # a clean tacho: no copy of the edges
        return te, 0
    keep = np.ones(te.size, bool)
    n_removed = 0
    for i in short:
        # pulses i and i+1 are too close; find kept neighbours
        if not (keep[i] and keep[i + 1]):
            continue
        prev = i - 1
        while prev >= 0 and not keep[prev]:
            prev -= 1
        nxt = i + 2
        while nxt < te.size and not keep[nxt]:
            nxt += 1
        T = float(period[i])
        # removing i joins prev..i+1 ; removing i+1 joins i..nxt
        e_i, e_next = _whole_period_error(te, prev, i + 1, T), _whole_period_error(te, i, nxt, T)
        if min(e_i, e_next) >= abs((te[i + 1] - te[i]) / T - 1.0):
            continue
        keep[i if e_i <= e_next else i + 1] = False
        n_removed += 1
    return te[keep], n_removed


_EDGE_BLOCK = 1 << 22  # samples converted to float64 at a time by the edge detector
_LEVEL_SAMPLES = 1 << 22  # a longer tacho takes its levels from 64 windows spread over it


def _level_sample(ch: Channel) -> NDArray[np.float64]:
    """The samples the automatic levels are taken from: all of them up to 2**22, else 64 evenly spread
    windows of 2**16 (a pulse train's two states and rails are the same throughout a record)."""
    n = ch.n_samples
    if n <= _LEVEL_SAMPLES:
        x = ch.values
    else:
        w = _LEVEL_SAMPLES // 64
        starts = np.linspace(0, n - w, 64).astype(np.int64)
        x = np.concatenate([ch.data[s:s + w] for s in starts]).astype(np.float64)
        if ch.is_scaled:
            x = x * ch.scale + ch.offset
    return x[np.isfinite(x)]


def _tacho_edges(ch: Channel, levels: tuple[float, float] | None) -> tuple[NDArray[np.float64], tuple[float, float], int]:
    """Rising-edge sample indices (fractional, from 0), the hysteresis levels used and the NaN count.

    The channel is read in blocks of 2**22 samples (the trigger's state carried across) and scaled
    sample by sample in the trigger, so a long record never exists in float64."""
    from ._kernels import schmitt_crossings_block, schmitt_state

    name = ch.name
    xf = _level_sample(ch)
    if xf.size == 0:
        raise ParameterError(f"tacho channel {name!r} holds no finite sample")
    if levels is None:
        lo, hi, mid = _tacho_levels(xf, name, ch.unit)
    else:
        lo, hi = (float(v) for v in levels)
        if not lo < hi:
            raise ParameterError(f"{levels=} must be (low, high) with low < high")
        mid = 0.5 * (lo + hi)
    state = schmitt_state()
    parts, n_nan = [], 0
    scale, shift = (float(ch.scale), float(ch.offset)) if ch.is_scaled else (1.0, 0.0)
    for s in range(0, ch.n_samples, _EDGE_BLOCK):
        blk = ch.data[s:s + _EDGE_BLOCK]  # as stored: the kernel scales each sample (no float64 copy)
        if blk.dtype.kind == "f":  # integers hold no NaN
            n_nan += int(np.count_nonzero(np.isnan(blk)))
        parts.append(schmitt_crossings_block(blk, lo, hi, mid, s, state, scale, shift))
    if n_nan == ch.n_samples:
        raise ParameterError(f"tacho channel {name!r} holds no finite sample")
    if n_nan:
        warnings.warn(f"tacho channel {name!r}: {n_nan} NaN samples; no edge is detected across them",
                      stacklevel=3)
    idx = np.concatenate(parts) if parts else np.zeros(0)
    if idx.size < 4:
        at_rail, rail = _rail_fraction(xf)
        if at_rail >= 0.5:
            raise ParameterError(
                f"tacho channel {name!r} is saturated: {100 * at_rail:.1f} % of samples sit at {rail:g} {ch.unit} "
                f"and only {idx.size} edges pass the levels {lo:g}/{hi:g} (need >= 4 pulses)")
        raise ParameterError(
            f"tacho channel {name!r} has no edges: {idx.size} rising edges through the hysteresis levels "
            f"{lo:g}/{hi:g} {ch.unit} (need >= 4 pulses)")
    return idx, (lo, hi), n_nan


def _local_period(d: NDArray[np.float64], win: int = 15) -> NDArray[np.float64]:
    """Local pulse period at each interval `d` (any unit), not quantised by the sampling.

    A running median (`win` intervals) of the intervals is robust to missing and extra pulses but,
    for sample-quantised edges, is itself quantised (3 or 4 samples for a 3.4-sample pulse). The
    period is therefore the mean of the intervals within the same window that lie within 0.6..1.4
    of that median (whole periods: a missing pulse's double interval and an extra pulse's split
    ones are left out), which resolves a fraction of a sample; the median where none does.
    One numba pass (:func:`._kernels.local_period`): 9 bytes of temporaries an interval, where the
    numpy passes held ~60 in chunks (an hour at 90/rev, 7e6 intervals: 0.45 -> 0.15 s).
    """
    from ._kernels import local_period

    win = win if d.size >= win else max(1, (d.size // 2) * 2 - 1)
    return local_period(np.ascontiguousarray(d, dtype=np.float64), win)


def speed_from_tacho(ch: Channel, *, pulses_per_rev: int, wheel_radius_m: float,
                     shaft_order: float = 1.0, levels: tuple[float, float] | None = None,
                     smoothing_s: float | None = None, max_missing: int = 3,
                     output_rate_hz: float = 100.0) -> SpeedReference:
    """Wheel speed from tacho pulses: hysteresis edges, repair, spline-smoothed angle.

    Edges are found with a Schmitt trigger (armed below the low level, fired above the high one)
    whose levels default to 30 % / 70 % between the signal's two state levels (medians of the
    samples below and above mid-range), at the sub-sample crossing of the 50 % level. Against a
    running median of the pulse interval, an interval shorter than 0.75 period marks an extra
    pulse (the one whose removal leaves whole periods is dropped) and an interval of n periods
    (n >= 2) marks n - 1 missing pulses, which are counted rather than invented. An interval of
    more than ``max_missing + 1`` periods is a gap: the reference is split there, never
    interpolated across. The cumulative angle (pulse count / `pulses_per_rev`) is fitted by a
    least-squares cubic spline with knots every `smoothing_s`, which averages jitter and tooth
    spacing errors; its derivative is the speed.

    Parameters
    ----------
    ch : Channel
        Tacho signal (any unit; a pulse train, square or sine wave).
    pulses_per_rev : int
        Pulses per revolution of the shaft the tacho sees.
    wheel_radius_m : float
        Rolling radius in m (vehicle speed v = 2 pi R f_wheel).
    shaft_order : float
        Rotation of the tacho's shaft in wheel orders (1 for an axle tacho, the gear ratio for a
        tacho on the motor/pinion shaft).
    levels : (low, high) or None
        Hysteresis levels in the channel's unit; None for automatic levels.
    smoothing_s : float or None
        Knot spacing of the smoothing spline in s; None: the largest of 0.2 s, 2 revolutions
        and 64 pulses at the median speed.
    max_missing : int
        Most consecutive missing pulses repaired; a longer silence is a gap.
    output_rate_hz : float
        Rate of the returned reference in Hz.

    Returns
    -------
    SpeedReference
        ``source="tacho"``; ``params`` holds ``pulses``, ``missing_pulses``, ``extra_pulses``,
        ``gaps`` [(t0, t1), ...], ``levels``, ``smoothing_s``, ``jitter_rms_s``.

    Raises
    ------
    ParameterError
        A flat, saturated or edge-less tacho channel; bad parameters.
    """
    name = ch.name
    if isinstance(pulses_per_rev, bool) or not isinstance(pulses_per_rev, (int, np.integer)) or pulses_per_rev < 1:
        raise ParameterError(f"{pulses_per_rev=} must be an integer >= 1")
    R = _check_radius(wheel_radius_m)
    shaft_order = _check_positive("shaft_order", shaft_order)
    output_rate_hz = _check_positive("output_rate_hz", output_rate_hz)
    if smoothing_s is not None:
        smoothing_s = _check_positive("smoothing_s", smoothing_s)
    if max_missing < 0:
        raise ParameterError(f"{max_missing=} must be >= 0")
    idx, (lo, hi), n_nan = _tacho_edges(ch, levels)
    # Intervals and periods are taken in samples from the edges' sample indices (integers plus a
    # sub-sample fraction, exact in float64), never as differences of absolute times: an hour into
    # a record t ~ 4e3 s carries a rounding error of 1e-12 s that puts a 3-sample interval of a
    # sample-quantised edge on either side of the 0.75-period rule, and a median of quantised
    # intervals is itself quantised (3 or 4 samples for a 3.4-sample pulse): see _local_period.
    n_edges = int(idx.size)
    from ._kernels import whole_periods

    period = _local_period(np.diff(idx))
    idx, n_extra = _remove_extra(idx, period)
    te = ch.start_time + idx / ch.fs
    if n_extra:  # else the edges are the same and so is their period (a second pass took 0.4 s an hour)
        period = _local_period(np.diff(idx))
    n_per, n_missing = whole_periods(idx, period, max_missing)
    gap = n_per > max_missing + 1
    med_hz = 1.0 / (float(np.median(period)) / ch.fs * pulses_per_rev)
    del idx, period
    # split at gaps
    bounds = np.concatenate([[0], np.flatnonzero(gap) + 1, [te.size]])
    spacing = smoothing_s if smoothing_s is not None else max(0.2, 2.0 / med_hz, 64.0 / (med_hz * pulses_per_rev))
    pieces: list[tuple[NDArray, NDArray, NDArray]] = []
    gaps: list[tuple[float, float]] = []
    short: list[tuple[float, float]] = []
    resid: list[NDArray] = []
    for a, b in itertools.pairwise(bounds):
        if a > 0:
            gaps.append((float(te[a - 1]), float(te[a])))
        if b - a < 6:
            if b - a >= 1:
                short.append((float(te[a]), float(te[b - 1])))
            continue
        ts = te[a:b]
        revs = np.concatenate([[0.0], np.cumsum(n_per[a:b - 1])]) / pulses_per_rev
        spl = _smooth_spline(ts, revs, spacing)
        g = _grid(float(ts[0]), float(ts[-1]), output_rate_hz)
        f_shaft = spl.derivative()(g)
        # the jitter (an r.m.s.) from at most 2**20 pulses evenly spread: the same estimate to
        # 0.1 %, without evaluating the spline twice at every pulse of an hour-long record
        q = slice(None, None, max(1, ts.size >> 20))
        resid.append((revs[q] - spl(ts[q])) / np.maximum(spl.derivative()(ts[q]), 1e-12))
        if np.any(f_shaft <= 0):
            _log.info("tacho %s: non-positive fitted speed in %.2f-%.2f s clipped", name, g[0], g[-1])
            f_shaft = np.maximum(f_shaft, 1e-6)
        pieces.append((g, f_shaft / shaft_order, np.ones_like(g)))
    if short:
        warnings.warn(f"tacho channel {name!r}: {len(short)} stretch(es) of fewer than 6 pulses between gaps "
                      f"are not used: {short[:3]}", stacklevel=2)
    jitter = float(np.sqrt(np.mean(np.concatenate(resid) ** 2))) if resid else float("nan")
    params = {"channel": name, "pulses_per_rev": int(pulses_per_rev), "shaft_order": shaft_order,
              "pulses": n_edges, "extra_pulses": int(n_extra), "missing_pulses": n_missing,
              "gaps": gaps, "unused_stretches": short, "levels": (float(lo), float(hi)),
              "smoothing_s": float(spacing), "max_missing": int(max_missing),
              "output_rate_hz": output_rate_hz, "jitter_rms_s": jitter, "nan_samples": n_nan}
    _log.info("tacho %s: %d pulses, %d extra removed, %d missing repaired, %d gaps",
              name, n_edges, n_extra, n_missing, len(gaps))
    return _assemble(pieces, R, "tacho", params, f"tacho channel {name!r}")


# -- speed channel ---------------------------------------------------------------------------------
def speed_from_channel(ch: Channel, *, wheel_radius_m: float, delay_s: float = 0.0,
                       shaft_order: float = 1.0, max_speed_kmh: float = 500.0, stuck_s: float = 60.0,
                       smoothing_s: float | None = None, output_rate_hz: float = 100.0) -> SpeedReference:
    """Wheel speed from a recorded speed channel (GPS, train bus, rpm of a shaft).

    The channel may be quantised (e.g. 1 km/h steps), delayed and slowly sampled. Its times are
    shifted by `delay_s` (the channel lags the vibration), samples that are NaN, negative, above
    `max_speed_kmh` or part of a nonzero value repeated exactly for longer than `stuck_s` are
    invalid and split the reference into segments (reported as ``gaps``), and each segment is
    fitted by a least-squares cubic spline whose knot spacing spans several quantisation steps, so
    the staircase of a quantised channel averages out.

    Parameters
    ----------
    ch : Channel
        Speed in a unit of :mod:`vibkit.units`: ``km/h``, ``m/s`` (vehicle speed), or ``rpm``,
        ``rev/s``, ``rad/s`` (rotation of the shaft of `shaft_order`).
    wheel_radius_m : float
        Rolling radius in m.
    delay_s : float
        How much the speed channel lags the vibration, in s (>= 0).
    shaft_order : float
        For a rotational-speed channel: rotation of its shaft in wheel orders.
    max_speed_kmh, stuck_s : float
        Validity rules (see above).
    smoothing_s : float or None
        Knot spacing in s; None: 3 median plateau durations, clipped to 1..30 s.
    output_rate_hz : float
        Rate of the returned reference in Hz.

    Raises
    ------
    ParameterError
        Unit that is not a speed, a channel entirely out of range or stuck, bad parameters.
    """
    name = ch.name
    R = _check_radius(wheel_radius_m)
    if not (math.isfinite(delay_s) and 0.0 <= delay_s < 60.0):
        raise ParameterError(f"{delay_s=} must be in [0, 60) s")
    shaft_order = _check_positive("shaft_order", shaft_order)
    max_speed_kmh = _check_positive("max_speed_kmh", max_speed_kmh)
    stuck_s = _check_positive("stuck_s", stuck_s)
    output_rate_hz = _check_positive("output_rate_hz", output_rate_hz)
    q = units.quantity(ch.unit)
    v = ch.values
    if q in ("vehicle_speed", "velocity"):
        wheel_hz = v * units.conversion_factor(ch.unit, "m/s") / (2 * np.pi * R)
    elif q == "rotational_speed":
        wheel_hz = v * units.conversion_factor(ch.unit, "rev/s") / shaft_order
    elif q == "angular_velocity":
        wheel_hz = v / (2 * np.pi) / shaft_order
    else:
        raise ParameterError(f"speed channel {name!r}: unit {ch.unit!r} is not a speed (km/h, m/s, rpm, rev/s, rad/s)")
    kmh = wheel_hz * _KMH_PER_WHEEL_HZ * R
    t = ch.time - delay_s
    finite = np.isfinite(kmh)
    in_range = finite & (kmh >= 0) & (kmh <= max_speed_kmh)
    if not in_range.any():
        lo, hi = (np.nanmin(kmh), np.nanmax(kmh)) if finite.any() else (np.nan, np.nan)
        raise ParameterError(
            f"speed channel {name!r} is out of range: all samples lie outside 0..{max_speed_kmh:g} km/h "
            f"(min {lo:.1f}, max {hi:.1f} km/h)")
    # stuck: identical nonzero values for longer than stuck_s
    stuck = np.zeros_like(in_range)
    same = np.concatenate([[False], v[1:] == v[:-1]])
    change = ~same
    run_id = np.cumsum(change) - 1
    starts = np.flatnonzero(change)
    ends = np.concatenate([starts[1:], [v.size]])
    dur = (ends - starts) / ch.fs
    long_run = (dur > stuck_s) & (v[starts] != 0) & np.isfinite(v[starts])
    if long_run.any():
        stuck = long_run[run_id]
    valid = in_range & ~stuck
    if not valid.any():
        i = int(np.argmax(dur * long_run))
        raise ParameterError(
            f"speed channel {name!r} is stuck at {v[starts[i]]:g} {ch.unit} for {dur[i]:.1f} s "
            f"(rule: a nonzero speed may not repeat exactly for longer than {stuck_s=:g} s)")
    n_bad = int((~valid).sum())
    if n_bad:
        warnings.warn(f"speed channel {name!r}: {n_bad} samples out of range, NaN or stuck; "
                      "the reference is split around them", stacklevel=2)
    # quantum and plateau duration
    dv = np.abs(np.diff(kmh[valid]))
    dv = dv[dv > 1e-9]
    quantum = float(np.min(dv)) if dv.size else 0.0
    plateau_s = float(np.median(dur[(~long_run) & (dur > 0)])) if np.any(~long_run) else 1.0 / ch.fs
    spacing = smoothing_s if smoothing_s is not None else float(np.clip(3 * plateau_s, 1.0, 30.0))
    spacing = max(spacing, 4.0 / ch.fs)
    pieces, gaps, short = [], [], []
    runs = _runs(valid)
    for j, (a, b) in enumerate(runs):
        if j > 0:
            gaps.append((float(t[runs[j - 1][1] - 1]), float(t[a])))
        if b - a < 4:
            short.append((float(t[a]), float(t[b - 1])))
            continue
        spl = _smooth_spline(t[a:b], wheel_hz[a:b], spacing)
        g = _grid(float(t[a]), float(t[b - 1]), output_rate_hz)
        pieces.append((g, np.maximum(spl(g), 0.0), np.ones_like(g)))
    if short:
        warnings.warn(f"speed channel {name!r}: {len(short)} stretch(es) of fewer than 4 valid samples not used",
                      stacklevel=2)
    params = {"channel": name, "unit": ch.unit, "delay_s": float(delay_s), "shaft_order": shaft_order,
              "quantum_kmh": quantum, "smoothing_s": spacing, "max_speed_kmh": max_speed_kmh,
              "stuck_s": stuck_s, "invalid_samples": n_bad, "gaps": gaps, "unused_stretches": short,
              "output_rate_hz": output_rate_hz}
    return _assemble(pieces, R, "speed", params, f"speed channel {name!r}")


# -- tacholess -------------------------------------------------------------------------------------
def speed_from_vibration(ch: Channel, *, order: float, wheel_radius_m: float,
                         speed_range_kmh: tuple[float, float] = (20.0, 400.0), frame_s: float = 0.5,
                         hop_s: float | None = None, max_accel_ms2: float = 3.0, min_confidence: float = 0.9,
                         smoothing_s: float = 1.0) -> SpeedReference:
    """Wheel speed tracked from a known order of the vibration (tacholess), with a confidence.

    The STFT (Hann, `frame_s`) of `ch` is searched in the band ``order * f_wheel`` for
    `speed_range_kmh`; the ridge is the path of largest summed power (relative to each frame's
    strongest bin, so the strongest continuous component wins) whose frequency changes by
    no more than `max_accel_ms2` allows between frames (dynamic programming), refined to sub-bin
    frequency by a parabola through the log power. The confidence of a frame is the probability
    that its peak is not noise: with M bins in the band and the ridge's power P over the band's
    median power P50, ``(1 - 2**(-P/P50))**M`` (a noise bin's power is exponential, so a noise bin
    exceeds s times the median with probability 2**-s). Frames below `min_confidence` are gaps;
    each run of good frames is one segment, smoothed by a cubic spline with knots every
    `smoothing_s`.

    Parameters
    ----------
    ch : Channel
        Vibration signal holding the order (e.g. the gear mesh, order = gear teeth).
    order : float
        Order of the tracked component, in wheel orders.
    wheel_radius_m : float
        Rolling radius in m.
    speed_range_kmh : (float, float)
        Where to search.
    frame_s, hop_s : float
        STFT frame length and hop in s (hop default frame_s / 4).
    max_accel_ms2 : float
        Largest vehicle acceleration the ridge may follow, in m/s^2.
    min_confidence : float
        Frames below are not used (0..1).
    smoothing_s : float
        Knot spacing of the smoothing spline in s.

    Raises
    ------
    ParameterError
        Bad parameters, a band above the Nyquist frequency, no frame with good confidence.
    """
    name = ch.name
    R = _check_radius(wheel_radius_m)
    order = _check_positive("order", order)
    v0, v1 = (float(v) for v in speed_range_kmh)
    if not (0 < v0 < v1):
        raise ParameterError(f"{speed_range_kmh=} must be (low, high) with 0 < low < high")
    frame_s = _check_positive("frame_s", frame_s)
    hop_s = frame_s / 4 if hop_s is None else _check_positive("hop_s", hop_s)
    max_accel_ms2 = _check_positive("max_accel_ms2", max_accel_ms2)
    if not 0.0 <= min_confidence < 1.0:
        raise ParameterError(f"{min_confidence=} must be in [0, 1)")
    fw0, fw1 = v0 / 3.6 / (2 * np.pi * R), v1 / 3.6 / (2 * np.pi * R)
    nyq = ch.fs / 2
    if order * fw0 >= 0.95 * nyq:
        raise ParameterError(f"channel {name!r}: {order=} at {v0:g} km/h is {order * fw0:.1f} Hz, above "
                             f"the usable band of fs/2={nyq:g} Hz")
    nperseg = round(frame_s * ch.fs)
    hop = max(1, round(hop_s * ch.fs))
    if nperseg > ch.n_samples:
        raise ParameterError(f"channel {name!r}: {frame_s=} s is longer than the record ({ch.duration:.3f} s)")
    from .stft import _stft_map, as_source

    f_all = np.fft.rfftfreq(nperseg, 1.0 / ch.fs)
    ib = np.flatnonzero((f_all >= order * fw0) & (f_all <= min(order * fw1, 0.95 * nyq)))
    if ib.size < 3:
        raise ParameterError(f"channel {name!r}: the search band holds {ib.size} frequency bins; lengthen frame_s")
    # the STFT of the search band only, float32 (frames, bins): a 3 h record at 5 kHz is 86 400 frames,
    # whose whole map and its float64 copies (power, SNR, score) took 1.2 GB; the band alone 0.3 GB
    src = as_source(ch, fs=None, unit=None, name=None)
    tf, fb, S, _, _ = _stft_map(src, "hann", nperseg, hop, "psd", cols=slice(int(ib[0]), int(ib[-1]) + 1))
    med = np.concatenate([np.median(S[a:a + 8192], axis=1).astype(np.float64) for a in range(0, S.shape[0], 8192)])
    med = np.where(med > 0, med, np.finfo(float).tiny)
    pmax = S.max(axis=1).astype(np.float64)
    # score: power relative to the frame's strongest bin, so the ridge follows the strongest
    # continuous component (a weaker order-locked line elsewhere in the band is not taken); the SNR
    # P / median over its maximum is that, the median cancels. In place: S is the score from here on
    S /= np.maximum(pmax, np.finfo(np.float32).tiny).astype(np.float32)[:, None]
    df = fb[1] - fb[0]
    dmax_hz = order * max_accel_ms2 / (2 * np.pi * R) * hop / ch.fs
    jump = max(1, int(np.ceil(dmax_hz / df)))
    path = _ridge(S, jump)
    rows = np.arange(S.shape[0])
    k = path
    km = np.clip(k, 1, ib.size - 2)
    # the parabola through the log powers is the same through the log scores (a constant apart)
    delta = np.where(k == km, _log_parabola_offset(S[rows, km - 1], S[rows, km], S[rows, km + 1]), 0.0)
    f_peak = fb[0] + (k + delta) * df
    conf = _peak_confidence(S[rows, k] * pmax / med, ib.size)
    del S
    good = conf >= min_confidence
    pieces, gaps = [], []
    runs = [r for r in _runs(good) if r[1] - r[0] >= 3]
    if not runs:
        raise ParameterError(
            f"channel {name!r}: order {order:g} not found with confidence >= {min_confidence:g} in any frame "
            f"(best {conf.max():.2f}); give a tacho or speed channel")
    for j, (a0, b0) in enumerate(runs):
        if j > 0:
            gaps.append((float(tf[runs[j - 1][1] - 1]), float(tf[a0])))
        ts, fs_ = tf[a0:b0], f_peak[a0:b0] / order
        spl = _smooth_spline(ts, fs_, max(smoothing_s, 2 * hop / ch.fs))
        pieces.append((ts, np.maximum(spl(ts), 1e-6), conf[a0:b0]))
    frac = float(np.mean(good))
    params = {"channel": name, "order": order, "speed_range_kmh": (v0, v1), "frame_s": nperseg / ch.fs,
              "hop_s": hop / ch.fs, "max_accel_ms2": max_accel_ms2, "min_confidence": min_confidence,
              "smoothing_s": smoothing_s, "good_fraction": frac, "gaps": gaps,
              "frame_t": tf, "frame_confidence": conf, "frame_wheel_hz": f_peak / order}
    if frac < 0.5:
        warnings.warn(f"channel {name!r}: only {100 * frac:.0f} % of frames track order {order:g} with "
                      f"confidence >= {min_confidence:g}", stacklevel=2)
    return _assemble(pieces, R, "vibration", params, f"channel {name!r}")


def _log_parabola_offset(a: ArrayLike, b: ArrayLike, c: ArrayLike) -> NDArray[np.float64]:
    """Sub-bin offset of a peak from the power at it (`b`) and its two neighbours: the vertex of the parabola
    through the log powers, 0 where it is flat or more than one bin away."""
    la, lb, lc = (np.log(np.maximum(x, 1e-300)) for x in (a, b, c))
    den = la - 2 * lb + lc
    d = np.where(np.abs(den) > 0, 0.5 * (la - lc) / np.where(den == 0, 1, den), 0.0)
    return np.where(np.abs(d) <= 1, d, 0.0)


def _peak_confidence(snr_peak: ArrayLike, n_bins: int) -> NDArray[np.float64]:
    """Probability that a peak `snr_peak` times the band's median power is not the largest of `n_bins`
    bins of noise (chi-square 2: ``P(X > s) = 2^-s`` per bin for a power over its median)."""
    return np.exp(n_bins * np.log1p(-np.minimum(np.exp2(-snr_peak), 1 - 1e-16)))


def refine_speed(ref: SpeedReference, ch: Channel, *, order: float, rel_band: float = 0.02, frame_s: float = 0.5,
                 min_confidence: float = 0.9, min_fraction: float = 0.5, smoothing_s: float = 1.0) -> SpeedReference:
    """A coarse speed reference (speed channel, GPS) corrected on a known order of the vibration.

    A train-bus or GPS speed has a resolution of about 1 km/h (0.4 % at 250 km/h), a delay and a
    rolling-radius error, so the mesh line of a gearbox (85 wheel orders) lands one or two order bins
    away from where the reference puts it. Per STFT frame the peak of `ch` within ``order * f_ref
    (1 +- rel_band)`` is located (parabola through the log power); its confidence is that of
    :func:`speed_from_vibration` (probability that the peak is not noise among the band's bins). The
    ratio measured/reference of the confident frames is smoothed by a cubic spline with knots every
    `smoothing_s` (held constant beyond the first and last confident frame) and multiplies the
    reference, so the result keeps the reference's time grid and segments and follows the order
    line exactly where it is seen.

    Returns `ref` unchanged when fewer than `min_fraction` of the frames are confident (the order is
    not there or not the strongest line of its band). The result's ``source`` is ``"speed+vibration"``
    and its ``params`` say which channel and order, the confident fraction and the median correction.
    """
    order = _check_positive("order", order)
    if not (0 < rel_band < 0.2):
        raise ParameterError(f"{rel_band=} must be in (0, 0.2)")
    nperseg = round(_check_positive("frame_s", frame_s) * ch.fs)
    if nperseg > ch.n_samples or nperseg < 16:
        return ref
    from .stft import _stft_map, as_source

    # only the bins some frame searches (order x the reference's speed range +- rel_band), float32: on a
    # 3 h record the whole map and its float64 copy were 12 bytes a bin and frame, of which this is a band
    f_all = np.fft.rfftfreq(nperseg, 1.0 / ch.fs)
    f_lo = order * float(ref.wheel_hz.min()) * (1 - rel_band)
    f_hi = min(order * float(ref.wheel_hz.max()) * (1 + rel_band), 0.95 * ch.fs / 2)
    cols = np.flatnonzero((f_all >= f_lo) & (f_all <= f_hi))
    if cols.size < 8:
        _log.info("refine_speed: order %g on %s lies outside the recorded band; reference kept", order, ch.name)
        return ref
    tf, f, P_all, _, _ = _stft_map(as_source(ch, fs=None, unit=None, name=None), "hann", nperseg,
                                   max(1, nperseg // 4), "psd", cols=slice(int(cols[0]), int(cols[-1]) + 1))
    df = float(f_all[1] - f_all[0])
    inside = np.zeros(tf.size, bool)
    half = nperseg / (2 * ch.fs)
    for a, b in ref.segments:
        inside |= (tf - half >= a) & (tf + half <= b)
    f_ref = order * ref.wheel_hz_at(tf)
    ratio = np.full(tf.size, np.nan)
    conf = np.zeros(tf.size)
    for j in np.flatnonzero(inside & (f_ref > 0)):
        lo, hi = f_ref[j] * (1 - rel_band), min(f_ref[j] * (1 + rel_band), 0.95 * ch.fs / 2)
        ib = np.flatnonzero((f >= lo) & (f <= hi))
        if ib.size < 8:
            continue
        P = P_all[j, ib].astype(np.float64)
        med = float(np.median(P))
        if not med > 0:
            continue
        k = int(np.argmax(P))
        conf[j] = float(_peak_confidence(P[k] / med, ib.size))
        d = float(_log_parabola_offset(P[k - 1], P[k], P[k + 1])) if 0 < k < ib.size - 1 else 0.0
        ratio[j] = (f[ib[0]] + (k + d) * df) / f_ref[j]
    good = (conf >= min_confidence) & np.isfinite(ratio)
    n_in = int(np.count_nonzero(inside))
    frac = float(good.sum() / n_in) if n_in else 0.0
    if frac < min_fraction or good.sum() < 4:
        _log.info("refine_speed: order %g on %s confident in %.0f %% of frames; reference kept", order, ch.name, 100 * frac)
        return ref
    tg, rg = tf[good], ratio[good]
    corr = np.full(ref.t.size, float(np.median(rg)))
    if tg[-1] - tg[0] > 2 * smoothing_s:
        try:  # knots every smoothing_s; an interval without confident frames makes the fit singular
            corr = _smooth_spline(tg, rg, smoothing_s)(np.clip(ref.t, tg[0], tg[-1]))
        except (ValueError, np.linalg.LinAlgError):
            corr = np.interp(ref.t, tg, rg)
    params = dict(ref.params)
    params.update(refined_on={"channel": ch.name, "order": order, "rel_band": rel_band, "frame_s": nperseg / ch.fs,
                              "min_confidence": min_confidence, "confident_fraction": frac,
                              "median_correction": float(np.median(rg)), "reference_source": ref.source})
    return SpeedReference(ref.t, ref.wheel_hz * corr, ref.wheel_radius_m, "speed+vibration", ref.confidence,
                          ref.segments, params)


def _ridge(score: NDArray[np.float64], jump: int) -> NDArray[np.int64]:
    """Path through (frames, bins) maximising the summed score with |bin step| <= jump."""
    from ._kernels import ridge_path

    return ridge_path(np.ascontiguousarray(score), int(jump))


# -- pick from a recording -------------------------------------------------------------------------
def _pulses_per_rev(ch: Channel, config: ModelConfig) -> int | None:
    """The config's tacho_pulses_per_rev when the config gives it, else the channel's metadata, else None."""
    if "channels.tacho_pulses_per_rev" in config.given_keys:
        return int(config.channels.tacho_pulses_per_rev)
    if "pulses_per_rev" in ch.metadata:
        return int(ch.metadata["pulses_per_rev"])  # type: ignore[call-overload]
    return None


def _no_ppr(ch: Channel) -> ParameterError:
    return ParameterError(f"tacho channel {ch.name!r} does not say its pulses per wheel revolution (no "
                          "'pulses_per_rev' in its metadata): give [channels] tacho_pulses_per_rev in --config")


@dataclass(frozen=True, slots=True)
class SpeedChoice:
    """Which source :func:`speed_reference` takes the speed from, decided before any computation.

    Attributes
    ----------
    kind : {"tacho", "speed", "vibration"}
        Tacho pulses, a speed channel, or tacholess tracking of the mesh order in a vibration.
    channel : str
        The channel the speed comes from.
    why : str
        What picked it: ``"[channels] tacho"``, ``"[channels] speed"``, ``"role tacho"``,
        ``"role speed"`` or ``"no tacho or speed channel"``.
    pulses_per_rev : int or None
        Of a tacho (None for the other kinds).
    tacho_like : tuple of str
        Channels that look like a tacho (named like one, or a two-level pulse train) but are not
        used as one: a coarse speed channel or an estimate was chosen while one of these exists.
    """

    kind: str
    channel: str
    why: str
    pulses_per_rev: int | None = None
    tacho_like: tuple[str, ...] = ()

    def describe(self) -> str:
        """``tacho TACHO (90 pulses/rev, [channels] tacho)`` and the like, for a one-line message."""
        if self.kind == "tacho":
            return f"tacho {self.channel} ({self.pulses_per_rev} pulses/rev, {self.why})"
        if self.kind == "speed":
            return f"speed channel {self.channel} ({self.why})"
        return f"estimated from the vibration (mesh order on {self.channel}; {self.why})"


_TACHO_NAME = re.compile(r"tach|pulse|puls|encoder|phonic|keyphas|zahnrad|impuls|\bppr\b|once.?per.?rev", re.I)


def looks_like_tacho(ch: Channel) -> bool:
    """A channel that is probably a tacho the source did not mark as one: role ``other``, in V (or
    counts, unit 1), and named like a tacho or holding a two-level pulse train (>= 80 % of the first
    100 000 samples within 20 % of the range from the lowest or highest level, >= 20 edges)."""
    if ch.role != "other" or ch.unit not in ("V", "mV", "1"):
        return False
    if _TACHO_NAME.search(ch.name):
        return True
    x = np.asarray(ch.data[:100_000], dtype=np.float64)
    x = x[np.isfinite(x)]
    if x.size < 100:
        return False
    lo, hi = float(x.min()), float(x.max())
    if not hi > lo:
        return False
    u = (x - lo) / (hi - lo)
    two_level = np.count_nonzero((u < 0.2) | (u > 0.8)) >= 0.8 * u.size  # a sine: 59 %
    edges = np.count_nonzero(np.diff(u > 0.5))
    return bool(two_level and edges >= 20)


def speed_choice(rec: Recording, config: ModelConfig, *, vibration_channel: str | None = None) -> SpeedChoice:
    """The source :func:`speed_reference` uses (see there for the order of preference).

    Raises
    ------
    ParameterError
        As :func:`speed_reference`: a config channel that is not in the recording, a tacho without
        pulses per revolution, or no source at all.
    """
    cm = config.channels
    for key, name in (("tacho", cm.tacho), ("speed", cm.speed), ("torque", cm.torque)):
        if name and name not in rec:
            src = f" ({config.source})" if config.source else ""
            raise ParameterError(f"[channels] {key}={name!r}{src}: no such channel in the recording"
                                 f"{nearest(name, rec.names)}; channels: {', '.join(rec.names)}")
    if cm.tacho:
        ch = rec.channel(cm.tacho)
        ppr = _pulses_per_rev(ch, config)
        # a config that names the tacho but not its pulses means the documented default
        return SpeedChoice("tacho", ch.name, "[channels] tacho",
                           ppr if ppr is not None else int(config.channels.tacho_pulses_per_rev))
    like = tuple(c.name for c in rec.channels if looks_like_tacho(c))
    if cm.speed:
        return SpeedChoice("speed", cm.speed, "[channels] speed", tacho_like=like)
    tachos = rec.by_role("tacho")
    speeds = rec.by_role("speed")
    if tachos:
        ch = tachos[0]
        ppr = _pulses_per_rev(ch, config)
        if ppr is not None:
            return SpeedChoice("tacho", ch.name, "role tacho", ppr)
        if not speeds:
            raise _no_ppr(ch)
        _log.info("speed reference: tacho %s has no pulses_per_rev; using speed channel %s", ch.name, speeds[0].name)
        like = (ch.name, *like)
    if speeds:
        return SpeedChoice("speed", speeds[0].name, "role speed", tacho_like=like)
    name = vibration_channel or (cm.response[0] if cm.response else None)
    if name is None:
        acc = rec.by_role("acceleration")
        name = acc[0].name if acc else None
    if name is None:
        raise ParameterError(
            "no speed reference: the config names no [channels] tacho or speed, no channel has role tacho "
            "or speed, and there is no response/acceleration channel to track the mesh order in")
    return SpeedChoice("vibration", name, "no tacho or speed channel", tacho_like=like)


def speed_reference(rec: Recording, config: ModelConfig, *, vibration_channel: str | None = None) -> SpeedReference:
    """The recording's speed reference, from the best source there is (:func:`speed_choice`).

    Order of preference: ``[channels] tacho`` of the config (with ``tacho_pulses_per_rev``), then
    ``[channels] speed`` (with ``speed_delay_s``), then a channel of role ``tacho`` or ``speed``,
    then tacholess tracking of the mesh order (``gear_teeth`` wheel orders) on `vibration_channel`
    or the first ``[channels] response`` / acceleration channel.

    Raises
    ------
    ParameterError
        When the recording holds no usable source (the message names what is missing).
    """
    choice = speed_choice(rec, config, vibration_channel=vibration_channel)
    cm, dt = config.channels, config.drivetrain
    R = dt.wheel_radius_m
    ch = rec.channel(choice.channel)
    _log.info("speed reference: %s", choice.describe())
    if choice.kind == "tacho":
        return speed_from_tacho(ch, pulses_per_rev=int(choice.pulses_per_rev or 0), wheel_radius_m=R)
    if choice.kind == "speed":
        return speed_from_channel(ch, wheel_radius_m=R, delay_s=cm.speed_delay_s)
    return speed_from_vibration(ch, order=float(dt.gear_teeth), wheel_radius_m=R)
