"""Structure before level: the lines and resonances the measurement holds that the model lacks.

A model's transfer paths are never right to 5-20 dB, so a level difference between model and
measurement is weak evidence of missing physics. A line (order-locked or fixed in Hz) or a resonance
is evidence that survives a wrong transfer path: the measurement either has it or not, whatever the
level around it. This stage reads the same features from both sides of a :class:`Comparison`:

- **Prominence of a cell**: its level (dB, the maximum over the Hann main lobe, widened by the
  tolerated order drift) over the median of a ring of columns beside it, beyond a guard band
  (:func:`prominence`). A line stands out of its ring at every speed; broadband of any level and
  shape (a smooth transfer-path error) does not.
- **Order lines** in the speed x order map; **fixed-frequency lines** in the speed x frequency map
  (a lightly damped mode under broadband excitation, narrower than a frequency cell); **resonances**:
  the same statistic on the line-free floor (running median) at widths up to 10 % of the frequency
  (a half-power band ``2 zeta f`` with zeta <= 0.05; a smooth transfer-path error is broader).
- Per column the prominence is pooled over the speed bins (Stouffer's Z with each bin's chi-square
  scatter). For the measurement the pooled Z is standardised robustly over the channel's own columns
  (median and MAD: most columns hold no line, so the channel's own statistics are the null, whatever
  its noise, sensor and frame statistics), and a feature counts where it exceeds the Bonferroni
  quantile of `alpha` over all columns of all feature maps of all channels of the recording. A fixed-frequency feature must also stand out in at least
  half of the speed bins where it is observed (a structure's resonance is excited at every speed; an
  order line crossing a frequency does so in one bin).
- **Matching.** A measured feature is explained when the model's maps (with the broadband it
  lacks filled in up to the measured floor, so both stand on the same floor) show a feature at the same place on any response channel with a pooled
  (analytic) Z of at least ``MODEL_Z`` (a lenient test: "the model lacks it" must be sure), or, for
  a fixed-frequency feature, when a mode of the config lies within 6 % or its half-power band (the
  model has that mode; its place, damping or level at this sensor is a parameter of a modelled term).
  A resonance the model lacks is read from the ratio of the measured to the model's line-free level
  (a smooth transfer-path error is no peak of it) and must also be a peak of the measurement itself
  that the model's level does not have. A measured feature that
  is not explained becomes a :class:`MismatchComponent`, whatever the level error around it.

The components go to the same naming (:mod:`vibkit.compare.naming`) and fitting as the level
ridges of :mod:`vibkit.compare.mismatch`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..config import ModelConfig
from ..dsp import floor as FL
from .mismatch import MismatchComponent
from .naming import NEAR_MODE_REL
from .overlay import ChannelComparison, Comparison
from .terms import model_wheelset_modes

__all__ = ["Feature", "locate_structure", "located_at", "prominence", "structure_features"]

MODEL_Z = 3.0  # pooled Z at which the model "has" a feature (one-sided 0.13 % per column)
LINE_SIGMAS = 3.0  # a line or resonance stands at least this many cell sigmas (of a difference) above its floor
RING = 7  # columns each side of the guard band whose median is a cell's local floor
LINE_GUARD = 3  # guard band of a line (Hann main lobe +-2 columns and one more)
RESONANCE_HALF_WIDTHS = (3, 5, 8, 12)  # half-power half-widths (cells) of the resonances searched
MAX_RESONANCE_REL_WIDTH = 0.10  # widest resonance searched: a half-power band of 10 % (zeta 0.05)
MIN_PRESENT_FRACTION = 0.5  # a fixed-frequency feature is present in at least half of the observed speed bins


@dataclass(frozen=True, slots=True)
class Feature:
    """One line or resonance of the measurement and whether the model explains it."""

    kind: Literal["order", "frequency"]
    shape: Literal["line", "resonance"]
    location: float  # wheel order (kind "order") or Hz
    frequency_hz: float  # at the median speed of the bins where it is present
    width_hz: float  # 0 for a line; the floor's smoothing width for a resonance
    channel: str
    z: float  # robust-standardised pooled prominence of the measurement
    prominence_db: float  # mean prominence over the bins where present
    model_z: float  # best pooled Z of the model's own maps at the place (any channel)
    explained_by: str  # "" (unexplained), "model", or "mode NAME"
    n_bins: int
    n_observed: int
    speed_kmh: tuple[float, float]
    tolerance: float = 0.0  # half-width (axis units) within which another feature is the same one

    def to_json(self) -> dict[str, Any]:
        return {"kind": self.kind, "shape": self.shape, "location": self.location, "frequency_hz": self.frequency_hz,
                "width_hz": self.width_hz, "channel": self.channel, "z": self.z, "prominence_db": self.prominence_db,
                "model_z": self.model_z, "explained_by": self.explained_by,
                "speed_kmh": {"min": self.speed_kmh[0], "max": self.speed_kmh[1]}}


def prominence(power: NDArray, *, guard: int = LINE_GUARD, ring: int = RING, lobe: int = 1) -> NDArray[np.float64]:
    """Per-cell prominence (dB) of `power` (n_bins, n): the max over +-`lobe` columns over the higher of the
    medians of the two rings of `ring` columns beyond +-`guard` columns (a peak stands above both sides; the
    flank of a resonance or a shoulder stands above one only). NaN where the cell is NaN or a ring is less
    than half finite (the ends of the axis)."""
    p = np.asarray(power, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        lv = 10 * np.log10(np.where(p > 0, p, np.nan))
    n = lv.shape[1]
    padded = np.pad(lv, ((0, 0), (lobe, lobe)), constant_values=np.nan)
    peak = np.full(lv.shape, -np.inf)
    for o in range(-lobe, lobe + 1):
        peak = np.fmax(peak, padded[:, lobe + o: lobe + o + n])
    left, right = FL.side_medians(lv, guard=guard, ring=ring)
    out = peak - np.fmax(left, right)
    out[~np.isfinite(lv) | ~np.isfinite(left) | ~np.isfinite(right) | ~np.isfinite(out)] = np.nan
    return out


def _pooled(d: NDArray, sig: NDArray) -> tuple[NDArray, NDArray]:
    """Stouffer Z per column of prominence `d` (n_bins, n) with each bin's dB scatter `sig` (n_bins,)."""
    zc = d / (math.sqrt(2.0) * sig[:, None])  # a cell and its ring median are two estimates
    n = np.sum(np.isfinite(zc), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.nansum(zc, axis=0) / np.sqrt(np.maximum(n, 1))
    z[n == 0] = np.nan
    return z, n



@dataclass(frozen=True, slots=True)
class _Map:
    kind: Literal["order", "frequency"]
    shape: Literal["line", "resonance"]
    axis: NDArray[np.float64]
    d_meas: NDArray[np.float64]  # prominence (n_bins, n)
    z_meas: NDArray[np.float64]  # robust-standardised pooled Z (n,)
    z_model: NDArray[np.float64]  # analytic pooled Z of the model (n,)
    sig: NDArray[np.float64]
    width_cols: int
    power: NDArray[np.float64]  # the measured map (n_bins, n)
    lobe: int  # half-width (columns) of a line's main lobe, with the tolerated drift
    d_model: NDArray[np.float64]  # the model's prominence (n_bins, n)
    model_peak: NDArray[np.bool_]  # (n,) columns where the model's mean level is a local maximum
    # resonance maps (of the measured / model ratio): the prominence (dB, mean over the bins) of the measured
    # and of the model's own line-free level at this width
    meas_level_prom: NDArray[np.float64] | None = None
    model_level_prom: NDArray[np.float64] | None = None


def _maps(c: ChannelComparison) -> list[_Map]:
    """The feature maps of one channel: order lines, fixed lines, resonances at each width."""
    out: list[_Map] = []
    # the model with the broadband it lacks filled in up to the measured floor (overlay._correct): its lines
    # and resonances stand out of the same floor as the measurement's (a model without rail input has
    # almost no broadband, against which any numerical residue would be a "line")
    model_o, model_f = c.model_o, c.model_f
    step_o = float(c.orders[1] - c.orders[0])
    # the tolerated order drift (no tacho: a radius error) widens the main lobe and the guard band
    lobe_o = 1 + math.ceil(c.drift_rel * float(np.nanmax(c.orders)) / step_o) if c.drift_rel > 0 else 1
    lobe_o = min(lobe_o, 4)
    for kind, pm, ps, sig, lobe in (("order", c.measured_o, model_o, np.asarray(c.sigma_db_o), lobe_o),
                                    ("frequency", c.measured_f, model_f, np.asarray(c.sigma_db), 1)):
        guard = LINE_GUARD + lobe - 1
        dm = prominence(pm, guard=guard, lobe=lobe)
        ds = prominence(ps, guard=guard, lobe=lobe)
        zm, _ = _pooled(dm, np.maximum(sig, 1e-3))
        zs, _ = _pooled(ds, np.maximum(sig, 1e-3))
        out.append(_Map(kind, "line", c.orders if kind == "order" else c.frequency_hz, dm, FL.robust_z(zm), zs,
                        np.maximum(sig, 1e-3), 0, pm, lobe, ds, _local_max(ps)))
    for g in RESONANCE_HALF_WIDTHS:
        # a resonance the model lacks, of half-power band ~2g cells: a peak of the measured over the model's
        # line-free level (running medians narrower than it) over the rings beyond +-g cells; a transfer-path
        # error smooth over more than that is no peak of the ratio, a resonance both have is none either
        w = 2 * (g // 2) + 1
        bm = FL.running_median(c.measured_f, w, mode="nearest", min_finite=w)
        bs = FL.running_median(model_f, w, mode="nearest", min_finite=w)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where((bm > 0) & (bs > 0), bm / bs, np.nan)
        dm = prominence(ratio, guard=g, ring=max(RING, g), lobe=g // 3)
        # the median of w cells scatters less than one cell: about sigma sqrt(pi / (2 w)), for each of the two
        sig = np.maximum(np.asarray(c.sigma_db) * math.sqrt(math.pi / (2 * w)), 1e-3)
        zm, _ = _pooled(dm, sig)
        none = np.full(zm.shape, -np.inf)
        # the measurement's and the model's own resonance peaks at this width (prominence of their line-free
        # levels): mean over the bins, in dB
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            own_m = np.nanmean(prominence(bm, guard=g, ring=max(RING, g), lobe=g // 3), axis=0)
            own_s = np.nanmean(prominence(bs, guard=g, ring=max(RING, g), lobe=g // 3), axis=0)
        out.append(_Map("frequency", "resonance", c.frequency_hz, dm, FL.robust_z(zm), none, sig, g, ratio, g // 3,
                        np.full(dm.shape, np.nan), np.zeros(zm.shape, bool), own_m, own_s))
    return out


def structure_features(comparisons: Comparison | Sequence[Comparison], config: ModelConfig | None = None, *,
                       alpha: float = 0.01) -> list[Feature]:
    """Every significant line and resonance of the measurement (one per place), with what explains it (empty: nothing)."""
    return _dedupe(_features(comparisons, config, alpha))


def _features(comparisons: Comparison | Sequence[Comparison], config: ModelConfig | None, alpha: float) -> list[Feature]:
    """The features of every channel and map, before one is kept per place."""
    cmps = [comparisons] if isinstance(comparisons, Comparison) else list(comparisons)
    feats: list[Feature] = []
    for cmp in cmps:
        cfg = config if config is not None else cmp.config
        maps = {c.channel: _maps(c) for c in cmp.channels}
        # one family of tests per recording: every column of every feature map of every channel (Bonferroni)
        n_tests = sum(int(np.isfinite(mp.z_meas).sum()) for mps in maps.values() for mp in mps)
        if n_tests < 10:
            continue
        zc = FL.bonferroni_z(n_tests, alpha)
        for c in cmp.channels:
            for k, mp in enumerate(maps[c.channel]):
                feats.extend(_channel_features(c, mp, [maps[o.channel][k] for o in cmp.channels], cfg, zc))
    return feats


def _channel_features(c: ChannelComparison, mp: _Map, same_maps: list[_Map], config: ModelConfig,
                      zc: float) -> list[Feature]:
    z = mp.z_meas
    step = float(mp.axis[1] - mp.axis[0])
    # candidates: the local maxima of the measured mean level whose pooled prominence is significant (two lines
    # a few cells apart, e.g. a torque-ripple line beside a pinion order, are two maxima of one plateau of Z)
    peaks = np.flatnonzero(_local_max(mp.power) & (np.nan_to_num(z, nan=-np.inf) > zc))
    out = []
    df = float(c.frequency_hz[1] - c.frequency_hz[0])
    for p in peaks:
        col = mp.d_meas[:, p]
        observed = np.isfinite(col)
        present = observed & (col > 2.0 * math.sqrt(2.0) * mp.sig)
        if not present.any() or float(np.mean(col[present])) < _min_db(mp, int(present.sum())):
            continue  # not a line: less than 3 sigmas (of its mean over the bins) above its local floor
        if mp.shape == "line" and _shoulder_drop(mp, p) < _min_db(mp, int(observed.sum())):
            continue  # as wide as a resonance: at one speed a resonance is a peak of the order map too
        if mp.kind == "frequency" and present.sum() < MIN_PRESENT_FRACTION * observed.sum():
            continue  # a fixed-frequency structure shows at every speed; this is a line crossing in some bins
        if mp.shape == "resonance":
            width_hz = 2 * mp.width_cols * df
            if width_hz > MAX_RESONANCE_REL_WIDTH * float(mp.axis[p]):
                continue
            # a resonance is a peak of the measurement itself (the ratio also peaks on the skirt of a known mode
            # whose damping or place the model gets wrong) that the model's level does not have within its band
            h = max(1, mp.width_cols // 2)
            near = slice(max(0, p - h), p + h + 1)
            need = _min_db(mp, int(observed.sum()))
            # where the channel's rail path was calibrated on a reference run ([[transfer]]) the ratio is no longer
            # blurred by the transfer-path error, and a hump of it is a resonance whatever the measurement's shape
            own_peak = c.channel in {t.channel for t in config.transfer} or (
                np.nanmax(mp.meas_level_prom[near], initial=-np.inf) >= need)
            if not own_peak or any(np.nanmax(m.model_level_prom[near], initial=-np.inf) >= need for m in same_maps):
                continue
        else:
            width_hz = 0.0
        loc = float(mp.axis[p])
        # the model has it when its own map shows it (any channel) within the main lobe (+ drift) of the place
        tol_cols = 1 + (math.ceil(c.drift_rel * loc / step) if mp.kind == "order" else 0) + mp.width_cols // 2
        lo, hi = max(0, p - tol_cols), p + tol_cols + 1
        mz = max((_model_support(m, lo, hi) for m in same_maps), default=-np.inf)
        fw = float(np.nanmedian(c.wheel_hz_o[present] if mp.kind == "order" else c.wheel_hz[present]))
        freq = loc * fw if mp.kind == "order" else loc
        explained = "model" if mz >= MODEL_Z else ""
        if not explained and mp.kind == "frequency":
            mode = _known_mode(config, freq, max(width_hz, 2 * df))
            if mode is not None:
                explained = f"mode {mode}"
        vb = c.speed_kmh[present]
        out.append(Feature(mp.kind, mp.shape, loc, freq, width_hz, c.channel, float(z[p]),
                           float(np.mean(col[present])), mz, explained, int(present.sum()), int(observed.sum()),
                           (float(np.nanmin(vb)), float(np.nanmax(vb))), 2 * tol_cols * step))
    return out


def _local_max(power: NDArray) -> NDArray[np.bool_]:
    """Columns where the mean over the speed bins of `power` (n_bins, n) is a local maximum (ties included)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        m = np.nan_to_num(np.nanmean(power, axis=0), nan=-np.inf)
    left = np.concatenate(([-np.inf], m[:-1]))
    right = np.concatenate((m[1:], [-np.inf]))
    return (m >= left) & (m >= right) & np.isfinite(m)


def _min_db(mp: _Map, n_bins: int) -> float:
    """Least mean prominence (dB) over `n_bins` speed bins of a line: LINE_SIGMAS standard errors of that mean."""
    return LINE_SIGMAS * math.sqrt(2.0) * float(np.median(mp.sig)) / math.sqrt(max(n_bins, 1))


def _shoulder_drop(mp: _Map, p: int) -> float:
    """Mean drop (dB) from the peak at column `p` to the columns 2-3 cells beyond its main lobe (the lower side).

    A line's power lies within the main lobe (a Hann window's is +-2 cells about the line, which lies up to half a
    cell from the peak column; widened by the tolerated drift);
    a resonance wider than that stays high there.
    """
    lobe = mp.lobe
    n = mp.axis.size
    with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        lv = 10 * np.log10(mp.power)
        pk = np.nanmax(lv[:, max(0, p - lobe): p + lobe + 1], axis=1)
        left = [lv[:, j] for j in (p - lobe - 3, p - lobe - 2) if 0 <= j < n]
        right = [lv[:, j] for j in (p + lobe + 2, p + lobe + 3) if 0 <= j < n]
        if not left or not right:
            return -np.inf
        # the lower side: a line beside another line is high on one side only, a resonance on both
        drop = pk - np.fmin(np.nanmax(np.vstack(left), axis=0), np.nanmax(np.vstack(right), axis=0))
        return float(np.nanmean(drop)) if np.isfinite(drop).any() else -np.inf


def _model_support(mp: _Map, lo: int, hi: int) -> float:
    """Best pooled Z of the model's map over columns [lo, hi) where its mean prominence makes a line (else -inf)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean_d = np.nanmean(mp.d_model[:, lo:hi], axis=0)
    z = mp.z_model[lo:hi]
    n = np.sum(np.isfinite(mp.d_model[:, lo:hi]), axis=0)
    ok = np.isfinite(z) & np.isfinite(mean_d) & (mean_d >= np.array([_min_db(mp, int(k)) for k in n]))
    ok &= mp.model_peak[lo:hi]  # the model's own peak lies there (not the main lobe of a line beside it)
    return float(np.max(z[ok])) if ok.any() else -np.inf


def _known_mode(config: ModelConfig, freq_hz: float, width_hz: float) -> str | None:
    """A config mode within NEAR_MODE_REL (6 %) of `freq_hz` (or whose half-power band ``f (1 +- zeta)``, at least
    `width_hz` / 2 each side, holds it): a resonance there is that mode, misplaced or with another damping or participation — a
    parameter of a term the model has, not a term it lacks."""
    modes = [(m.name, m.freq_hz, m.damping_ratio) for m in config.modes]
    if config.structure.wheelset_flexible:
        modes += [(str(m.name), float(m.freq_hz), float(m.damping_ratio)) for m in model_wheelset_modes(config)]
    near = [(abs(f - freq_hz), n) for n, f, zeta in modes
            if abs(f - freq_hz) <= max(NEAR_MODE_REL * f, zeta * f, 0.5 * width_hz)]
    return min(near)[1] if near else None


def _dedupe(feats: list[Feature]) -> list[Feature]:
    """One feature per place: the strongest of those (any channel, shape) within each other's tolerance."""
    feats = sorted(feats, key=lambda f: -f.z)
    kept: list[Feature] = []
    for f in feats:
        if any(_same_place(f, k) for k in kept):
            continue
        kept.append(f)
    return kept


def _same_place(a: Feature, b: Feature) -> bool:
    if a.kind == b.kind:
        return abs(a.location - b.location) <= max(a.tolerance, b.tolerance)
    # an order line and a fixed feature at the same frequency (a cruise cannot tell them apart)
    fixed = a if a.kind == "frequency" else b
    return abs(a.frequency_hz - b.frequency_hz) <= fixed.tolerance and a.width_hz == b.width_hz == 0


def locate_structure(comparisons: Comparison | Sequence[Comparison], config: ModelConfig | None = None, *,
                     alpha: float = 0.01) -> tuple[list[MismatchComponent], list[Feature]]:
    """Mismatch components from the measured features the model does not explain, strongest first; and all features."""
    cmps = [comparisons] if isinstance(comparisons, Comparison) else list(comparisons)
    every = _features(cmps, config, alpha)
    feats = _dedupe(every)
    order = {c.channel: i for i, c in enumerate(cmps[0].channels)} if cmps else {}
    comps = []
    for f in feats:
        if f.explained_by:
            continue
        # every channel that shows the feature unexplained (the strongest first)
        # (then in the comparison's channel order: the same text on every run, whatever the set's hash order)
        chans = tuple(sorted({g.channel for g in every if _same_place(f, g) and not g.explained_by} | {f.channel},
                             key=lambda n: (n != f.channel, order.get(n, len(order)))))
        c = next(ch for cmp in cmps for ch in cmp.channels if ch.channel == f.channel)
        fw = f.frequency_hz / f.location if f.kind == "order" else float(np.nanmedian(c.wheel_hz))
        comps.append(MismatchComponent(
            kind=f.kind, sign="excess", order=f.location if f.kind == "order" else f.frequency_hz / max(fw, 1e-9),
            frequency_hz=f.frequency_hz, z=f.z, z_other=float("nan"), excess_db=f.prominence_db,
            peak_db=f.prominence_db, speed_kmh=f.speed_kmh, n_bins=f.n_bins, n_observed=f.n_observed,
            model_above_floor_db=float("nan"), channels=chans, source=cmps[0].source if len(cmps) == 1 else "several",
            width_hz=f.width_hz, levels={"structure": np.array([f.z, f.model_z])}))
    comps.sort(key=lambda m: -m.evidence_score)
    return comps, feats


def located_at(comp: MismatchComponent, comparisons: Comparison | Sequence[Comparison], config: ModelConfig, *,
               alpha: float = 0.01) -> bool:
    """Does the structure stage still find an unexplained feature where `comp` is (same kind, within its lobe)?"""
    cmps = [comparisons] if isinstance(comparisons, Comparison) else list(comparisons)
    comps, _ = locate_structure(cmps, config, alpha=alpha)
    c0 = cmps[0].channels[0]
    step_o, df = float(c0.orders[1] - c0.orders[0]), float(c0.frequency_hz[1] - c0.frequency_hz[0])
    for m in comps:
        if m.kind != comp.kind:
            continue
        if comp.kind == "order" and abs(m.order - comp.order) <= 2 * step_o + c0.drift_rel * comp.order:
            return True
        if comp.kind == "frequency" and abs(m.frequency_hz - comp.frequency_hz) <= max(
                0.5 * max(comp.width_hz, m.width_hz), 2 * df):
            return True
    return False
