"""Locate mismatch: significant residual -> components (order-locked ridges, fixed-frequency ridges).

A ridge is a column of a comparison map (one wheel order of the speed x order map, or one
frequency of the speed x frequency map) whose residual stands out across the speed bins. Per bin
the residual ``d_b = L_meas - L_ref`` (dB) has standard deviation ``sqrt(2) sigma_b``; the column's
pooled statistic is Stouffer's ``Z = sum_b (d_b / (sqrt(2) sigma_b)) / sqrt(n_b)``, which is <= N(0, 1)
under the null hypothesis that the model explains the column (the reference level is the model's
neighbourhood maximum or the floor, so ``E[d] <= 0``). A column counts when Z exceeds the one-sided
normal quantile of ``alpha`` over all columns of the map (Bonferroni). Ridges found in the order map
and the frequency map of every channel are merged; each keeps both statistics, so the evidence can
say whether the component is order-locked or fixed in Hz.

A well-damped resonance is not a column but a hump: a few dB over tens of columns, each of which
stays inside the model-level spread. Humps are found on the speed-median residual ``L_meas - L_model`` of
the frequency map, running-median smoothed over windows of 5 to 33 columns (a half-power band ``2 zeta f``); the
null scatter of each smoothing is the robust (MAD) spread of the smoothed residual along the
channel's own frequency axis, so that a model whose broadband is wrong by a few dB everywhere
finds no hump, and a hump counts where it exceeds that scatter by the Bonferroni quantile over
the independent windows of every width (:func:`_humps`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray
from scipy import signal as _signal

from ..dsp import floor as FL
from ..errors import ParameterError
from . import _kernels as K
from .overlay import ChannelComparison, Comparison

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = ["MismatchComponent", "locate"]


@dataclass(frozen=True, slots=True, eq=False)
class MismatchComponent:
    """One ridge of significant residual.

    ``kind`` "order": locked to the wheel at ``order`` (wheel orders); "frequency": fixed at
    ``frequency_hz``. ``sign`` "excess": the measurement holds more than the model; "deficit": less.
    """

    kind: Literal["order", "frequency"]
    sign: Literal["excess", "deficit"]
    order: float  # wheel order of the ridge (for a fixed-frequency ridge: at the median speed)
    frequency_hz: float  # for an order ridge: at the median speed of the bins where it is present
    z: float  # pooled statistic of the ridge's own map
    z_other: float  # best pooled statistic of the same component read in the other map
    excess_db: float  # mean |residual| in dB over the speed bins where the ridge is present
    peak_db: float
    speed_kmh: tuple[float, float]  # span of speed bins where the ridge is present
    n_bins: int  # speed bins where it is present
    n_observed: int  # speed bins where its location could be observed
    model_above_floor_db: float  # mean model level over the floor at the ridge (is the term in the model?)
    channels: tuple[str, ...]
    source: str
    levels: Mapping[str, NDArray[np.float64]] = field(default_factory=dict)  # speed_kmh, measured_db, model_db, floor_db
    width_hz: float = 0.0  # a broad hump: the frequency window it was found over (0: one column)

    def __post_init__(self) -> None:
        object.__setattr__(self, "levels", MappingProxyType(dict(self.levels)))

    @property
    def evidence_score(self) -> float:
        """Ordering of components: pooled Z times the mean dB excess."""
        return float(self.z * max(self.excess_db, 0.0))

    def describe(self) -> str:
        where = (f"wheel order {self.order:.2f}" if self.kind == "order" else f"{self.frequency_hz:.1f} Hz")
        return (f"{self.sign} at {where} on {', '.join(self.channels)}: {self.excess_db:.1f} dB "
                f"over {self.n_bins}/{self.n_observed} speed bins {self.speed_kmh[0]:.0f}-{self.speed_kmh[1]:.0f} km/h (Z={self.z:.1f})")


def _pooled(d: NDArray, sig: NDArray) -> tuple[NDArray, NDArray]:
    """Stouffer Z per column of residual `d` (n_bins, n) with per-bin sigma (n_bins, 1)."""
    zc = d / sig
    n = np.sum(np.isfinite(zc), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.nansum(zc, axis=0) / np.sqrt(np.maximum(n, 1))
    z[n == 0] = np.nan
    return z, n


def _residuals(c: ChannelComparison, kind: str, sign: str) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    drift = c.drift_rel
    if kind == "order":
        pm, ps, ref, mfl, axis = c.measured_o, c.model_o, c.floor_o, c.meas_floor_o, c.orders
    else:
        pm, ps, ref, mfl, axis = c.measured_f, c.model_f, c.floor_f, c.meas_floor_f, c.frequency_hz
    step = float(axis[1] - axis[0])
    with np.errstate(divide="ignore", invalid="ignore"):
        if sign == "excess":
            nb = K.relative_max_filter(ps, axis, drift, step)
            d = 10 * np.log10(pm) - 10 * np.log10(np.fmax(nb, ref))
            lf = 10 * np.log10(ref)
        else:
            nb = K.relative_max_filter(pm, axis, drift, step)
            d = 10 * np.log10(ps) - 10 * np.log10(np.fmax(nb, mfl))
            lf = 10 * np.log10(mfl)
        lm, ls = 10 * np.log10(pm), 10 * np.log10(ps)
    return d, lm, ls, lf, axis


def _ridges(c: ChannelComparison, kind: Literal["order", "frequency"], sign: Literal["excess", "deficit"],
            alpha: float, source: str) -> list[MismatchComponent]:
    d, lm, ls, lf, axis = _residuals(c, kind, sign)
    # statistical scatter of both estimates plus the model-level spread the channel shows elsewhere
    s1 = c.sigma_db_o if kind == "order" else c.sigma_db
    sig = np.sqrt(2.0 * s1[:, None] ** 2 + c.level_spread_db**2)
    z, n = _pooled(d, sig)
    n_cols = int(np.sum(n > 0))
    if n_cols == 0:
        return []
    zc = FL.bonferroni_z(n_cols, alpha)
    step = float(axis[1] - axis[0])
    # one peak per resolution element: the resolution is 1/frame on the frequency axis, 1/(frame*fw) in orders
    df = float(c.frequency_hz[1] - c.frequency_hz[0])
    res = df if kind == "frequency" else 2 * step
    zz = np.nan_to_num(z, nan=-np.inf)
    peaks, _ = _signal.find_peaks(zz, height=zc, distance=max(1, round(res / step)))
    out = []
    for p in peaks:
        col = d[:, p]
        present = np.isfinite(col) & (col > 2.0 * sig[:, 0])  # bins where this column clearly stands out (2 sigma)
        observed = np.isfinite(col)
        if not present.any():
            continue
        # refine the location: centroid of the pooled statistic over the peak's +-half resolution
        w = max(1, round(0.5 * res / step))
        lo, hi = max(0, p - w), min(z.size, p + w + 1)
        zw = np.clip(np.nan_to_num(z[lo:hi]), 0, None)
        loc = float(np.sum(axis[lo:hi] * zw) / np.sum(zw)) if zw.sum() > 0 else float(axis[p])
        vb = c.speed_kmh[present]
        fw_p = float(np.nanmedian(c.wheel_hz[present]))
        if kind == "order":
            order, freq = loc, loc * fw_p
        else:
            freq, order = loc, loc / max(fw_p, 1e-9)
        with np.errstate(invalid="ignore"):
            model_over = float(np.nanmean((ls[:, p] - lf[:, p])[observed]))
        levels = {"speed_kmh": c.speed_kmh.copy(), "measured_db": lm[:, p].copy(), "model_db": ls[:, p].copy(),
                  "floor_db": lf[:, p].copy()}
        out.append(MismatchComponent(
            kind=kind, sign=sign, order=order, frequency_hz=freq, z=float(z[p]), z_other=float("nan"),
            excess_db=float(np.mean(col[present])), peak_db=float(np.max(col[present])),
            speed_kmh=(float(np.min(vb)), float(np.max(vb))), n_bins=int(present.sum()), n_observed=int(observed.sum()),
            model_above_floor_db=model_over, channels=(c.channel,), source=source, levels=levels))
    return out


HUMP_WIDTHS = (5, 9, 17, 33)  # smoothing windows (frequency columns) of the hump search
HUMP_MAX_MODEL_OVER_DB = 3.0  # a hump whose centre half holds a model line this far above the model's floor sits on it


def _smooth(d: NDArray, w: int) -> NDArray[np.float64]:
    """Running median of each row of `d` over `w` columns (a line narrower than w/2 columns does not move it)."""
    return FL.running_median(d, w, mode="nearest", min_finite=w)


def broadband_level(p: NDArray, w: int = 5) -> NDArray[np.float64]:
    """Line-free broadband level of a map block (n_bins, n): speed-median of its `w`-column running median."""
    with warnings.catch_warnings():  # a column NaN in every speed bin stays NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(_smooth(p, w), axis=0)


def _humps(c: ChannelComparison, alpha: float, source: str) -> list[MismatchComponent]:
    """Broad fixed-frequency excesses of one channel (see the module docstring)."""
    axis = c.frequency_hz
    with np.errstate(divide="ignore", invalid="ignore"):
        lm, ls, lf = 10 * np.log10(c.measured_f), 10 * np.log10(c.model_f), 10 * np.log10(c.floor_f)
    d = lm - ls  # a hump is broadband against the model's broadband (not against a floor wider than itself)
    n_valid = int(np.isfinite(d).any(axis=0).sum())
    widths = [w for w in HUMP_WIDTHS if 8 * w <= n_valid]
    if not widths:
        return []
    n_rows = max(1, int(np.sum(np.isfinite(d).any(axis=1))))
    stat = math.sqrt(2.0) * float(np.nanmedian(c.sigma_db))  # scatter of one cell's difference of two estimates
    zc = FL.bonferroni_z(max(1, round(sum(n_valid / w for w in widths))), alpha)
    best: list[tuple[float, int, int, float]] = []  # (z, centre column, width, mean excess dB)
    rows_w: dict[int, NDArray] = {}
    for w in widths:
        rows_w[w] = _smooth(d, w)
        with warnings.catch_warnings():  # columns outside the compared band are NaN in every bin
            warnings.simplefilter("ignore", RuntimeWarning)
            # a resonance excited by the broadband rail input shows at every speed: the lower quartile over the
            # speed bins (a line crossing the window in one bin does not make a hump)
            sm = np.nanpercentile(rows_w[w], 25, axis=0)
        fin = np.isfinite(sm)
        centre = float(np.median(sm[fin]))
        scale = max(1.4826 * float(np.median(np.abs(sm[fin] - centre))), stat / math.sqrt(w * n_rows))
        z = (sm - centre) / scale
        peaks, _ = _signal.find_peaks(np.nan_to_num(z, nan=-np.inf), height=zc, distance=w)
        best += [(float(z[p]), int(p), w, float(sm[p] - centre)) for p in peaks]
    best.sort(reverse=True)
    kept: list[tuple[float, int, int, float]] = []
    for b in best:  # one hump per location: the width that makes it most significant
        if all(abs(b[1] - k[1]) > 0.5 * max(b[2], k[2]) for k in kept):
            kept.append(b)
    out = []
    for z, p, w, ex in kept:
        lo, hi = max(0, p - w // 2), min(axis.size, p + w // 2 + 1)
        rows = rows_w[w][:, p]  # each speed bin's smoothed residual at the hump
        observed = np.isfinite(rows)
        present = observed & (rows > max(1.0, 0.5 * ex))
        if not present.any():
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            r = np.nanmedian(d[:, lo:hi], axis=0)
        seg = np.clip(np.nan_to_num(r), 0, None)
        freq = float(np.sum(axis[lo:hi] * seg) / np.sum(seg)) if seg.sum() > 0 else float(axis[p])
        fw_p = float(np.nanmedian(c.wheel_hz[present]))
        vb = c.speed_kmh[present]
        q = max(1, w // 4)
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            model_over = float(np.nanmean((ls[:, p] - lf[:, p])[observed]))
            line_over = float(np.nanmax(np.nanmean((ls - lf)[observed, max(0, p - q): p + q + 1], axis=0)))
        if line_over > HUMP_MAX_MODEL_OVER_DB:
            continue  # the model has a line or a resonance peak there: a line-shape or level mismatch, not a hump
        levels = {"speed_kmh": c.speed_kmh.copy(), "measured_db": lm[:, p].copy(), "model_db": ls[:, p].copy(),
                  "floor_db": lf[:, p].copy()}
        out.append(MismatchComponent(
            kind="frequency", sign="excess", order=freq / max(fw_p, 1e-9), frequency_hz=freq, z=z, z_other=float("nan"),
            excess_db=ex, peak_db=float(np.nanmax(r)), speed_kmh=(float(np.min(vb)), float(np.max(vb))),
            n_bins=int(present.sum()), n_observed=int(observed.sum()), model_above_floor_db=model_over,
            channels=(c.channel,), source=source, levels=levels, width_hz=float(w * (axis[1] - axis[0]))))
    return out


def _cross_z(comp: MismatchComponent, c: ChannelComparison) -> float:
    """Pooled Z of `comp` read in the other map: along its order (if fixed) or its frequency (if order-locked)."""
    other = "frequency" if comp.kind == "order" else "order"
    d, *_rest, axis = _residuals(c, other, comp.sign)
    s1 = c.sigma_db_o if other == "order" else c.sigma_db
    sig = np.sqrt(2.0 * s1[:, None] ** 2 + c.level_spread_db**2)
    loc = comp.frequency_hz if other == "frequency" else comp.order
    step = float(axis[1] - axis[0])
    df = float(c.frequency_hz[1] - c.frequency_hz[0])
    res = df if other == "frequency" else 2 * step
    w = max(1, round(0.5 * res / step))
    i = int(np.argmin(np.abs(axis - loc)))
    z, _ = _pooled(d[:, max(0, i - w): i + w + 1], sig)
    return float(np.nanmax(z)) if np.isfinite(z).any() else float("nan")


def located_near(located: Sequence[MismatchComponent], freq_hz: float, tol_hz: float) -> bool:
    """A located fixed-frequency component holds `freq_hz`: within half its width or `tol_hz` of its place."""
    return any(c.kind == "frequency" and abs(c.frequency_hz - freq_hz) <= max(0.5 * c.width_hz, tol_hz) for c in located)


def _same(a: MismatchComponent, b: MismatchComponent, tol_rel: float, step_o: float = 0.0625) -> bool:
    if a.sign != b.sign:
        return False
    if a.kind == b.kind == "order":
        return abs(a.order - b.order) <= tol_rel * a.order + 2 * step_o
    if a.kind == b.kind == "frequency":
        tol = max(tol_rel * a.frequency_hz, 6.0, 0.5 * max(a.width_hz, b.width_hz))
        return abs(a.frequency_hz - b.frequency_hz) <= tol
    return False


def _overlaps(a: MismatchComponent, b: MismatchComponent) -> bool:
    """An order ridge and a frequency ridge describing the same cells (narrow speed span)."""
    if a.sign != b.sign or a.kind == b.kind:
        return False
    o, f = (a, b) if a.kind == "order" else (b, a)
    lo, hi = o.speed_kmh
    v_med = 0.5 * (lo + hi)
    f_at_lo, f_at_hi = o.frequency_hz * lo / v_med, o.frequency_hz * hi / v_med
    return min(f_at_lo, f_at_hi) - 10.0 <= f.frequency_hz <= max(f_at_lo, f_at_hi) + 10.0


def locate(comparisons: Comparison | Sequence[Comparison], *, alpha: float = 0.01,
           signs: Sequence[str] = ("excess", "deficit")) -> tuple[MismatchComponent, ...]:
    """Mismatch components of one or more comparisons, strongest evidence first.

    Parameters
    ----------
    comparisons : Comparison or sequence of Comparison
        Output of :func:`vibkit.compare.compare` (one per recording).
    alpha : float
        Family-wise false-alarm probability per map for a ridge (Bonferroni over its columns).
    signs : sequence of {"excess", "deficit"}
        Which residual signs to look for.

    Returns
    -------
    tuple of MismatchComponent
        Merged over channels (same kind, location within resolution); an order ridge and a
        frequency ridge covering the same cells are kept as the one with the larger pooled Z.
    """
    if isinstance(comparisons, Comparison):
        comparisons = [comparisons]
    if not (0 < alpha < 0.5):
        raise ParameterError(f"{alpha=} must be in (0, 0.5)")
    for s in signs:
        if s not in ("excess", "deficit"):
            raise ParameterError(f"signs holds {s!r}: each must be 'excess' or 'deficit'")
    found: list[MismatchComponent] = []
    for cmp in comparisons:
        for c in cmp.channels:
            for kind in ("order", "frequency"):
                for sign in signs:
                    for comp in _ridges(c, kind, sign, alpha, cmp.source):  # type: ignore[arg-type]
                        zo = _cross_z(comp, c)
                        found.append(_with(comp, z_other=zo))
            if "excess" in signs:
                for comp in _humps(c, alpha, cmp.source):
                    found.append(_with(comp, z_other=_cross_z(comp, c)))
    # merge over channels (and recordings): keep the strongest, union of channels
    chan_cmps = [c for cmp in comparisons for c in cmp.channels]
    drift = max((c.drift_rel for c in chan_cmps), default=0.0)
    step_o = float(chan_cmps[0].orders[1] - chan_cmps[0].orders[0]) if chan_cmps else 0.0625
    found.sort(key=lambda m: -m.evidence_score)
    merged: list[MismatchComponent] = []
    for m in found:
        for i, k in enumerate(merged):
            if _same(k, m, drift, step_o):
                chans = tuple(dict.fromkeys(k.channels + m.channels))
                merged[i] = _with(k, channels=chans, n_bins=max(k.n_bins, m.n_bins),
                                  speed_kmh=(min(k.speed_kmh[0], m.speed_kmh[0]), max(k.speed_kmh[1], m.speed_kmh[1])))
                break
        else:
            merged.append(m)
    # an order ridge and a frequency ridge over the same cells are one component: keep the better
    # concentrated one; when the speed span cannot tell them apart (pooled Z within 10 %), keep the
    # order ridge if it sits on an integer order (the more specific hypothesis), else the fixed one
    df = float(chan_cmps[0].frequency_hz[1] - chan_cmps[0].frequency_hz[0]) if chan_cmps else 5.0
    keep = []
    for m in merged:
        drop = False
        for k in merged:
            if k is m or not _overlaps(k, m):
                continue
            o_r = m if m.kind == "order" else k
            # can the speed span tell them apart? an order ridge moves o * (v_hi - v_lo) / v in Hz across it
            v_lo, v_hi = o_r.speed_kmh
            move_hz = o_r.frequency_hz * (v_hi - v_lo) / max(0.5 * (v_hi + v_lo), 1e-9)
            tie = abs(k.z - m.z) <= 0.1 * max(k.z, m.z) or move_hz < 2.0 * df
            if tie:
                o = m if m.kind == "order" else k
                integer = abs(o.order - round(o.order)) <= max(0.05, 0.0025 * o.order)
                preferred = "order" if integer else "frequency"
                drop = m.kind != preferred
            else:
                drop = k.z > m.z
            if drop:
                break
        if not drop:
            keep.append(m)
    keep.sort(key=lambda m: -m.evidence_score)
    return tuple(keep)


def _with(m: MismatchComponent, **changes: object) -> MismatchComponent:
    import dataclasses

    return dataclasses.replace(m, **changes)


def components_frame(components: Sequence[MismatchComponent]) -> pd.DataFrame:
    """A table of components (one row each)."""
    import pandas as pd

    return pd.DataFrame([{
        "kind": m.kind, "sign": m.sign, "order": m.order, "frequency_hz": m.frequency_hz, "z": m.z, "z_other": m.z_other,
        "excess_db": m.excess_db, "n_bins": m.n_bins, "n_observed": m.n_observed, "speed_lo_kmh": m.speed_kmh[0],
        "speed_hi_kmh": m.speed_kmh[1], "model_above_floor_db": m.model_above_floor_db, "channels": ",".join(m.channels),
        "source": m.source} for m in components])
