"""A structural mode seen where an order line sweeps through it (docs/diagnose.md section 3d).

A lightly damped mode that no broadband input reaches (a rig's bench mode) shows only where an
order line crosses it: the line's amplitude rises by the mode's amplification while its frequency
passes the mode's half-power band, which in a run-up lasts a few STFT frames. The speed bins of the
comparison maps (about 10-18 km/h each) average that band away, and the structure stage, which looks
for a fixed-frequency feature in at least half of the speed bins, passes it over on purpose
(section 3). This detector reads the crossing where it happens:

1. **Order cuts frame by frame** (:func:`line_tracks`). Every order line the model has (mesh
   harmonics, pinion and gear/wheel shaft orders, the config's polygon and pinion orders:
   :func:`vibkit.dsp.oma.candidate_orders`) is cut out of the measured and the simulated channel in
   the comparison's own STFT frames (:func:`vibkit.dsp.stft.stft`, Hann, ``frame_s``, half
   overlapping): per frame, the power in the line's main lobe at the frame's speed (the bins the line
   sweeps during the frame, +-1 bin) less the local floor of that frame (:func:`vibkit.dsp.floor.local_floor`,
   rings beyond a guard that covers the lobe). A frame counts where both sides show the line 3
   standard deviations over their floor. Its scatter is the chi-square scatter of the band's power:
   ``var = 1.9 n_b F^2 + 3 F L`` (n_b bins of floor F, line power L; adjacent Hann bins correlate, 4/9
   in power).
2. **A transmissibility fit per line** (:func:`_local_gain`): the measured/model power ratio in dB
   against ``ln f``, over the frames within ``fn (1 +- 0.25)``, is either a local trend (a line of degree
   0-1 in ``ln f``, its degree chosen by its own information criterion: the transfer-path error and an
   excitation that grows faster or slower with speed than modelled) or that trend plus a
   single-degree-of-freedom amplification ``10 log10(1 + A (2 zeta r)^2 |H(f; fn, zeta)|^2)`` (A >= 0
   the peak power ratio, 1-39 dB). The residual variance is each frame's chi-square scatter plus one
   variance the data show beyond it (moment estimate). The statistic is the likelihood ratio; a
   one-sided rise (a run that ends just above the mode) counts only where the resonance shape explains
   it better than the trend's own slope, which the information criterion decides. Two structures'
   transfer functions differ in detail everywhere, so one track's likelihood ratios over all the places
   it is tested (most hold no mode) are wider than chi-square: their 75th percentile over the
   chi-square's is the track's dispersion (quasi-likelihood, at least 1), and every ratio is divided by
   it (:func:`_track_gains`).
3. **Lines pooled at a common fn** (:func:`find_crossings`): a mode sits at one frequency whatever
   the order, so the likelihood ratios of every line whose sweep covers ``fn`` add (a line on several
   channels counts once, by its best channel: its excitation is common to them); an excitation that
   peaks at a speed puts its lines' peaks at different frequencies. ``fn`` is searched every
   ``zeta / 2`` inside the swept ranges, ``zeta`` in 0.005-0.04 (a lightly damped mode; a broad one is
   excited by the broadband and is the structure stage's). A crossing is reported when the pooled
   likelihood ratio exceeds the chi-square quantile (one amplitude per line) of a family-wise
   ``alpha`` = 1 % Bonferroni-divided over every line and channel and every (fn, zeta) tested, the
   pooled information criterion prefers the resonance (``delta BIC = sum(LR - ln n) - 2 ln N > 0``,
   fn and zeta charged once), and the measured lines themselves rise there by more than the model's
   lines, inverted, fall there (a notch of the model raises the ratio too).
4. A frequency a mode of the config explains (within 6 % or its half-power band, as the structure
   stage's :func:`vibkit.compare.structure._known_mode`) is not searched; nor one a located component
   already holds.

:func:`crossing_components` turns each crossing into a fixed-frequency :class:`MismatchComponent`
(``source`` "order line crossing", ``width_hz`` the fitted half-power band), which the diagnosis
appends to its queue after the located components and the modal poles: the naming, the fit and the one
acceptance rule decide as for any other (section 7).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from ..config import ModelConfig
from ..dsp import floor as FL
from ..dsp.stft import stft
from ..recording import Channel
from . import _kernels as K
from .mismatch import MismatchComponent, located_near
from .naming import Candidate
from .overlay import Comparison, frame_len

__all__ = ["SOURCE", "Crossing", "CrossingComponent", "CrossingLine", "LineTrack", "crossing_components",
           "crossing_located_at", "find_crossings", "is_crossing", "line_tracks", "with_evidence"]

log = logging.getLogger(__name__)

SOURCE = "order line crossing"
ZETAS = (0.005, 0.01, 0.02, 0.04)  # damping ratios tried: a lightly damped mode (half-power bands 1-8 % of fn)
WINDOW_REL = 0.25  # the fit window fn (1 +- 0.25), the same for every zeta (so their criteria compare):
# the trend follows what is broader than the resonance
FN_STEP = 0.0025  # relative step of the fn grid: a quarter of the lightest half-power band 2 x 0.005
AMPS_DB = np.arange(1.0, 41.0, 2.0)  # peak amplification 10 log10(1 + A) tried, dB
MAX_DEGREE = 1  # highest degree of the local trend in ln f: the transfer error and the excitation growth, locally a slope
LINE_SIGMAS = 3.0  # a frame shows the line when its power stands this many standard deviations over the floor
MIN_FRAMES = 8  # a track needs this many frames showing the line on both sides
RING = 8  # floor cells each side beyond the guard
NEAR_BIN_CORR = 1.9  # variance factor of a sum of adjacent Hann bins' noise power: 1 + 2 (4/9) + 2 (1/36)
_EPS = 1e-30


@dataclass(frozen=True, slots=True, eq=False)
class LineTrack:
    """One order line followed frame by frame on one channel, in the measurement and in the model.

    Arrays have one entry per frame that shows the line on both sides (time order).
    """

    channel: str
    label: str  # "mesh harmonic 1", "pinion order 1", "wheel order 2"
    order: float  # wheel orders
    t: NDArray[np.float64]  # frame centre, s
    speed_kmh: NDArray[np.float64]
    frequency_hz: NDArray[np.float64]  # the line's mean frequency over the frame
    measured: NDArray[np.float64]  # the line's power over its floor, unit^2
    model: NDArray[np.float64]
    sigma_measured_db: NDArray[np.float64]  # chi-square scatter of 10 log10(measured)
    sigma_model_db: NDArray[np.float64]
    df_hz: float = 0.0  # the frames' bin width: the cut's band is about three of them

    @property
    def ratio_db(self) -> NDArray[np.float64]:
        return 10.0 * np.log10(self.measured / self.model)

    @property
    def sigma_db(self) -> NDArray[np.float64]:
        """Chi-square scatter of :attr:`ratio_db`."""
        return np.hypot(self.sigma_measured_db, self.sigma_model_db)


@dataclass(frozen=True, slots=True)
class CrossingLine:
    """A line whose sweep through the crossing's fn carries evidence of it."""

    channel: str
    label: str
    speed_kmh: float  # where the line is at fn
    gain: float  # its share of the pooled log-likelihood gain (BIC units / 2)
    amplitude_db: float  # fitted peak amplification 10 log10(1 + A)


@dataclass(frozen=True, slots=True)
class Crossing:
    """A fixed-frequency resonance that the order lines sweeping through it show, and its statistics."""

    freq_hz: float
    damping_ratio: float
    lines: tuple[CrossingLine, ...]
    lr: float  # pooled likelihood ratio 2 (lnL_res - lnL_trend), same trend degree
    threshold: float  # chi-square quantile of alpha / n_tests with one dof per line
    delta_bic: float  # pooled BIC_trend - BIC_res (> 0: the resonance)
    n_frames: int
    n_tests: int

    def evidence(self) -> str:
        by_line = sorted(self.lines, key=lambda ln: -ln.gain)
        parts = [f"{ln.label} on {ln.channel} at {ln.speed_kmh:.0f} km/h (+{ln.amplitude_db:.0f} dB)" for ln in by_line]
        return (f"the order lines sweeping through {self.freq_hz:.1f} Hz rise there as a resonance of damping "
                f"{self.damping_ratio:.3f} would make them, frame by frame: " + ", ".join(parts)
                + f" (likelihood ratio {self.lr:.1f} over {self.n_frames} frames against a smooth transmissibility "
                f"trend, threshold {self.threshold:.1f} for 1 % over {self.n_tests} tests; delta BIC {self.delta_bic:.1f})")


@dataclass(frozen=True, slots=True, eq=False)
class CrossingComponent(MismatchComponent):
    """A mismatch component located by the crossing detector; `evidence` says which lines crossed it where."""

    evidence: str = ""
    damping_ratio: float = 0.0


def is_crossing(comp: MismatchComponent) -> bool:
    return comp.source == SOURCE


# ----------------------------------------------------------------------------------------------- order cuts


def _line_label(order: float, config: ModelConfig) -> str:
    dt = config.drivetrain
    h = order / dt.gear_teeth
    if abs(h - round(h)) < 1e-6 and round(h) >= 1:
        return f"mesh harmonic {round(h)}"
    k = order / dt.ratio
    if abs(k - round(k)) < 1e-6 and round(k) >= 1:
        return f"pinion order {round(k)}"
    return f"wheel order {order:g}"


def _frames(x: Channel, nperseg: int) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float32]]:
    s = stft(x, window="hann", nperseg=nperseg, hop=nperseg // 2, scaling="psd")
    return s.t, s.frequency_hz, s.amplitude.T  # (n_frames, n_freq)


def _cut(p: NDArray[np.float32], df: float, lo_bin: NDArray[np.int64], hi_bin: NDArray[np.int64],
         rows: NDArray[np.int64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(line power over the floor, its standard deviation, the floor's noise-only standard deviation) per frame."""
    half = int(np.max((hi_bin - lo_bin + 1) // 2 + 1))
    guard = half + 1
    a = max(0, int(lo_bin.min()) - guard - RING)
    b = min(p.shape[1], int(hi_bin.max()) + guard + RING + 1)
    sub = np.asarray(p[rows, a:b], dtype=np.float64)
    floor = FL.local_floor(sub, 2.0, half_width=guard + RING, guard=guard)  # one periodogram: 2 dof per bin
    centre = np.clip((lo_bin + hi_bin) // 2 - a, 0, sub.shape[1] - 1)
    fl = floor[np.arange(rows.size), centre]
    n_b = hi_bin - lo_bin + 1
    tot = np.array([sub[j, lo_bin[j] - a: hi_bin[j] - a + 1].sum() for j in range(rows.size)])
    line = (tot - n_b * fl) * df
    noise_var = NEAR_BIN_CORR * n_b * (fl * df) ** 2
    var = noise_var + 3.0 * (fl * df) * np.clip(line, 0.0, None)
    return line, np.sqrt(var), np.sqrt(noise_var)


def line_tracks(cmp: Comparison, orders: Sequence[float] | None = None) -> list[LineTrack]:
    """Every order line of `orders` (default: those a running drivetrain of the config makes) cut frame by frame
    from the measured and the simulated response channels of `cmp` (module docstring, step 1)."""
    from ..dsp.oma import candidate_orders

    config = cmp.config
    orders = candidate_orders(config) if orders is None else list(orders)
    frame_s = float(cmp.params.get("frame_s", 0.2))  # type: ignore[arg-type]
    sp = cmp.speed
    out: list[LineTrack] = []
    for c in cmp.channels:
        meas, sim = cmp.recording[c.channel], cmp.simulation[c.channel]
        nperseg = frame_len(meas.fs, frame_s)
        if meas.n_samples < 2 * nperseg or sim.fs != meas.fs:
            continue
        t, f, pm = _frames(meas, nperseg)
        ts, _, ps = _frames(sim, nperseg)
        n = min(t.size, ts.size)
        t, pm, ps = t[:n], pm[:n], ps[:n]
        half = 0.5 * nperseg / meas.fs
        ok = np.zeros(n, bool)
        for a, b in sp.segments:  # a frame lies inside one valid span of the speed reference
            ok |= (t - half >= a - 1e-9) & (t + half <= b + 1e-9)
        t0, t1 = np.clip(t - half, sp.t_start, sp.t_end), np.clip(t + half, sp.t_start, sp.t_end)
        with np.errstate(invalid="ignore", divide="ignore"):
            fw_mean = (sp.wheel_revs_at(t1) - sp.wheel_revs_at(t0)) / np.maximum(t1 - t0, 1e-12)
        fw0, fw1 = sp.wheel_hz_at(t0), sp.wheel_hz_at(t1)
        v = fw_mean * 2 * np.pi * sp.wheel_radius_m * 3.6
        df = float(f[1] - f[0])
        top = float(c.frequency_hz[-1])  # the channel's usable band (compare's anti-alias rule)
        for o in orders:
            f_lo, f_hi = o * np.minimum(fw0, fw1), o * np.maximum(fw0, fw1)
            lo_bin = np.floor(f_lo / df).astype(np.int64) - 1
            hi_bin = np.ceil(f_hi / df).astype(np.int64) + 1
            # the lobe must stay clear of DC (3 bins) and below the usable top, with room for the floor's rings
            keep = ok & np.isfinite(f_lo) & (lo_bin >= 3) & (f_hi + 2 * df < top)
            rows = np.flatnonzero(keep)
            if rows.size < MIN_FRAMES:
                continue
            lm, sm, nm = _cut(pm, df, lo_bin[rows], hi_bin[rows], rows)
            ls, ss, ns = _cut(ps, df, lo_bin[rows], hi_bin[rows], rows)
            shown = (lm > LINE_SIGMAS * nm) & (ls > LINE_SIGMAS * ns)
            if shown.sum() < MIN_FRAMES:
                continue
            sel = rows[shown]
            lm, sm, ls, ss = lm[shown], sm[shown], ls[shown], ss[shown]
            out.append(LineTrack(c.channel, _line_label(o, config), float(o), t[sel], v[sel], o * fw_mean[sel],
                                 lm, ls, FL.LOG10_DB * sm / lm, FL.LOG10_DB * ss / ls, df))
    return out


# ------------------------------------------------------------------------------------- transmissibility fit


def _amplification_db(f: NDArray[np.float64], fn: float, zeta: float, amp: NDArray[np.float64]) -> NDArray[np.float64]:
    """``10 log10(1 + A (2 zeta r)^2 |H|^2)``, shape (n_amp, n_frames); A the peak power ratio, r = f / fn.

    ``(2 zeta r)^2 |H|^2`` is 1 at fn and falls to 0 on both sides (the share of the line the mode carries)."""
    g = (2 * zeta * f / fn) ** 2 * K.sdof_power(f, fn, zeta)
    return 10.0 * np.log10(1.0 + amp[:, None] * g[None, :])


def _trend(y: NDArray, b: NDArray, sig2: NDArray) -> tuple[float, NDArray]:
    """(-2 lnL, weights) of the weighted least-squares trend `b` with the extra variance s0^2 the residuals show
    beyond the chi-square scatter `sig2` (moment estimate, iterated)."""
    s02 = 0.0
    n, p = b.shape
    for _ in range(3):
        w = 1.0 / (sig2 + s02)
        sw = np.sqrt(w)
        coef, *_ = np.linalg.lstsq(b * sw[:, None], y * sw, rcond=None)
        e = y - b @ coef
        s02 = max(0.0, float(np.sum(e * e - sig2)) / max(n - p, 1))
    w = 1.0 / (sig2 + s02)
    return float(np.sum(w * e * e) - np.sum(np.log(w))), w


def _local_gain(y: NDArray[np.float64], f: NDArray[np.float64], sig: NDArray[np.float64], fn: float, zeta: float,
                df_hz: float = 0.0) -> tuple[float, float, int]:
    """Trend against trend + resonance at (fn, zeta) over the frames within ``fn (1 +- 0.25)`` (module docstring).

    ``zeta' = max(zeta, df / fn)``: the cut's band (about three bins) holds the mode's own ringing while the line is
    within a bin of it, so a resonance narrower than a bin is seen a bin wide. Returns ``(lr, amplitude_db, n)``:
    the likelihood ratio ``2 dlnL`` of the resonance at the trend's degree (0-2, chosen by the trend's own
    information criterion; the resonance's peak amplification fitted, >= 0), that amplification, and the frames
    used; lr NaN where the window holds fewer than ``MIN_FRAMES`` frames or fewer than two within ``fn (1 +- 2 zeta')``.
    """
    zs = zeta
    win = np.abs(f / fn - 1.0) <= WINDOW_REL
    near = np.abs(f / fn - 1.0) <= 2 * zs
    n = int(win.sum())
    if n < MIN_FRAMES or near.sum() < 2:
        return math.nan, 0.0, n
    yw, fw, s2 = y[win], f[win], sig[win] ** 2
    x = np.log(fw / fn)
    amps = 10 ** (AMPS_DB / 10) - 1.0
    c = _amplification_db(fw, fn, zs, amps)  # (n_amp, n)
    ln_n = math.log(n)
    best = (math.inf, 0)
    fits = []
    for d in range(MAX_DEGREE + 1):
        bas = np.vander(x, d + 1, increasing=True)
        m2l, w = _trend(yw, bas, s2)
        fits.append((bas, w))
        if m2l + (d + 2) * ln_n < best[0]:
            best = (m2l + (d + 2) * ln_n, d)
    bas, w = fits[best[1]]
    # the resonance scored with the trend's weights: chi2(y - c) after projecting the trend out
    sw = np.sqrt(w)
    q, _ = np.linalg.qr(bas * sw[:, None])
    ry = yw * sw - q @ (q.T @ (yw * sw))
    cw = c * sw
    pc = cw - (cw @ q) @ q.T
    chi = float(ry @ ry) - 2 * (pc @ ry) + np.einsum("kn,kn->k", pc, pc)
    j = int(np.argmin(chi))
    return max(float(ry @ ry) - float(chi[j]), 0.0), float(AMPS_DB[j]), n


@dataclass(frozen=True, slots=True)
class _TrackFit:
    """The resonance's fit of one track on the common (fn, zeta) grid."""

    lr: NDArray[np.float64]  # (n_fn, n_zeta): likelihood ratio over the dispersion, NaN where not tested
    amp_db: NDArray[np.float64]  # fitted peak amplification
    n: NDArray[np.int64]  # frames in the window
    dispersion: float  # the track's own overdispersion of the likelihood ratio (quasi-likelihood)

    @property
    def gain(self) -> NDArray[np.float64]:
        """(BIC_trend - BIC_res) / 2 with the amplitude charged (fn and zeta are charged when pooling)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return 0.5 * (self.lr - np.log(np.maximum(self.n, 1)))


LR_NULL_Q75 = float(stats.chi2.ppf(0.5, 1))  # 75th percentile of the one-sided amplitude's LR, 1/2 chi2_0 + 1/2 chi2_1


def _track_gains(tr: LineTrack, fn_grid: NDArray[np.float64], y: NDArray[np.float64] | None = None,
                 sig: NDArray[np.float64] | None = None) -> _TrackFit:
    """:func:`_local_gain` of the track's ratio (or of `y` with scatter `sig`) at every (fn, zeta) of the grid
    inside its sweep (fn every ``zeta / 2``, four points per half-power band), over the track's dispersion.

    A measured/model ratio is rough beyond its chi-square scatter (two structures' transfer functions differ in
    detail everywhere), so the likelihood ratios of one track over the places it is tested, most of which hold no
    mode, are larger than chi-square: their 75th percentile over the chi-square's (0.455, the 1/2 chi2_0 + 1/2
    chi2_1 of a one-sided amplitude) is the track's dispersion (quasi-likelihood), at least 1, and every ratio is
    divided by it (the measurement's own scatter sets the scale, as the structure stage's robust standardisation).
    """
    y = tr.ratio_db if y is None else y
    sig = tr.sigma_db if sig is None else sig
    f = tr.frequency_hz
    shape = (fn_grid.size, len(ZETAS))
    lr, amp = np.full(shape, np.nan), np.zeros(shape)
    n = np.zeros(shape, dtype=np.int64)
    lo, hi = float(f.min()), float(f.max())
    for k, zeta in enumerate(ZETAS):
        step = max(1, round(0.5 * zeta / FN_STEP))
        for i in range(0, fn_grid.size, step):
            fn = float(fn_grid[i])
            if lo <= fn <= hi:
                lr[i, k], amp[i, k], n[i, k] = _local_gain(y, f, sig, fn, zeta, tr.df_hz)
    fin = lr[np.isfinite(lr)]
    disp = max(1.0, float(np.quantile(fin, 0.75)) / LR_NULL_Q75) if fin.size >= 20 else 1.0
    return _TrackFit(lr / disp, amp, n, disp)


# ------------------------------------------------------------------------------------------------ pooling


def _fn_grid(tracks: Sequence[LineTrack]) -> NDArray[np.float64]:
    lo = min(float(t.frequency_hz.min()) for t in tracks)
    hi = max(float(t.frequency_hz.max()) for t in tracks)
    return np.exp(np.arange(math.log(lo), math.log(hi) + FN_STEP, FN_STEP))


def _excluded(fn_grid: NDArray[np.float64], config: ModelConfig, located: Sequence[MismatchComponent]) -> NDArray[np.bool_]:
    """(n_fn, n_zeta): places a mode of the config or a located component already explains."""
    from .structure import _known_mode

    out = np.zeros((fn_grid.size, len(ZETAS)), bool)
    for i, f in enumerate(fn_grid):
        for k, zeta in enumerate(ZETAS):
            out[i, k] = _known_mode(config, float(f), 2 * zeta * float(f)) is not None
        if located_near(located, float(f), 0.02 * float(f)):
            out[i] = True
    return out


def find_crossings(comparisons: Comparison | Sequence[Comparison], config: ModelConfig | None = None, *,
                   located: Sequence[MismatchComponent] = (), alpha: float = 0.01, max_crossings: int = 1,
                   tracks: Sequence[LineTrack] | None = None) -> tuple[Crossing, ...]:
    """The fixed-frequency resonances the model lacks that the order lines sweeping through them show.

    Parameters
    ----------
    comparisons : Comparison or sequence of Comparison
        Measurement and model of each recording (:func:`vibkit.compare.compare`).
    config : ModelConfig, optional
        The model whose modes explain a resonance already (default: the first comparison's).
    located : sequence of MismatchComponent
        Components already located: a crossing at one of them is not reported again.
    alpha : float
        Family-wise false-alarm probability over every line and every (fn, zeta) tested (Bonferroni).
    max_crossings : int
        Most crossings reported (strongest first, each at least a half-power band from the others).
    tracks : sequence of LineTrack, optional
        The order cuts (default :func:`line_tracks` of every comparison).

    Returns
    -------
    tuple of Crossing
    """
    cmps = [comparisons] if isinstance(comparisons, Comparison) else list(comparisons)
    if not (0 < alpha < 0.5):
        from ..errors import ParameterError

        raise ParameterError(f"{alpha=} must be in (0, 0.5)")
    config = cmps[0].config if config is None else config
    if tracks is None:
        trs, rec_of = [], []
        for r, c in enumerate(cmps):
            for t in line_tracks(c):
                trs.append(t)
                rec_of.append(r)
    else:
        trs, rec_of = list(tracks), [0] * len(tracks)
    if not trs:
        return ()
    grid = _fn_grid(trs)
    fits = [_track_gains(t, grid) for t in trs]
    n_z = len(ZETAS)
    tested = np.stack([np.isfinite(ft.gain) for ft in fits])  # (n_tracks, n_fn, n_z)
    n_tests = int(tested.sum())  # every line on every channel x every (fn, zeta) it was tested at
    # a line is one piece of evidence however many channels show it (its excitation is common to them): per line of
    # each recording, the channel that gains most
    groups: dict[tuple[int, float], list[int]] = {}
    for j, (r, t) in enumerate(zip(rec_of, trs, strict=True)):
        groups.setdefault((r, t.order), []).append(j)
    gain_t = np.stack([np.where(np.isfinite(ft.gain), ft.gain, -np.inf) for ft in fits])
    pick = np.empty((len(groups), grid.size, n_z), dtype=np.int64)
    for g, idx in enumerate(groups.values()):
        pick[g] = np.asarray(idx)[np.argmax(gain_t[idx], axis=0)]
    sel_gain = np.take_along_axis(gain_t, pick, axis=0)  # (n_groups, n_fn, n_z)
    sel_lr = np.take_along_axis(np.stack([ft.lr for ft in fits]), pick, axis=0)
    sel_n = np.take_along_axis(np.stack([ft.n for ft in fits]), pick, axis=0)
    g_cover = np.isfinite(sel_gain)
    pos = g_cover & (sel_gain > 0)
    pooled = np.where(pos, sel_gain, 0.0).sum(axis=0)  # (n_fn, n_z)
    lr_pooled = np.where(g_cover, sel_lr, 0.0).sum(axis=0)
    m_cover = g_cover.sum(axis=0)
    n_frames = np.where(g_cover, sel_n, 0).sum(axis=0)
    with np.errstate(divide="ignore"):
        # the amplitudes were charged per line; fn and zeta once for the pool
        dbic = 2 * pooled - 2 * np.log(np.maximum(n_frames, 1))
    thr = np.where(m_cover > 0, stats.chi2.isf(alpha / max(n_tests, 1), np.maximum(m_cover, 1)), np.inf)
    ok = (m_cover > 0) & (dbic > 0) & (lr_pooled > thr) & ~_excluded(grid, config, located)
    out: list[Crossing] = []
    score = np.where(ok, dbic, -np.inf)
    while len(out) < max_crossings and np.isfinite(score).any() and score.max() > 0:
        i, k = np.unravel_index(int(np.argmax(score)), score.shape)
        fn, zeta = float(grid[i]), ZETAS[k]
        chosen = [int(pick[g, i, k]) for g in range(len(groups)) if pos[g, i, k]]
        # a resonance of the measurement, not a notch (antiresonance) of the model: the ratio rises either way, so the
        # two explanations are compared with the same shape and one amplitude per line: the measured lines must
        # rise there as the resonance makes them (pooled information criterion > 0), and by more than the model's
        # lines, inverted, fall there
        g_meas = sum(_nan0(_local_gain(10 * np.log10(trs[j].measured), trs[j].frequency_hz, trs[j].sigma_measured_db,
                                       fn, zeta, trs[j].df_hz)[0]) for j in chosen)
        g_notch = sum(_nan0(_local_gain(-10 * np.log10(trs[j].model), trs[j].frequency_hz, trs[j].sigma_model_db,
                                        fn, zeta, trs[j].df_hz)[0]) for j in chosen)
        if not g_meas > max(g_notch, 0.0):
            log.info("crossing at %.1f Hz: a notch of the model (measured lines' gain %.1f, the model's inverted %.1f)",
                     fn, g_meas, g_notch)
            score[np.abs(grid - fn) <= 2 * zeta * fn, k] = -np.inf
            continue
        lines = []
        for j in chosen:
            tr = trs[j]
            at = int(np.argmin(np.abs(tr.frequency_hz - fn)))
            lines.append(CrossingLine(tr.channel, tr.label, float(tr.speed_kmh[at]), float(fits[j].gain[i, k]),
                                      float(fits[j].amp_db[i, k])))
        out.append(Crossing(fn, zeta, tuple(lines), float(lr_pooled[i, k]), float(thr[i, k]), float(dbic[i, k]),
                            int(n_frames[i, k]), n_tests))
        # one crossing per place: the next at least the half-power band (and 2 %) away
        score[np.abs(grid - fn) <= max(2 * zeta, 0.02) * fn, :] = -np.inf
    return tuple(out)



def _nan0(v: float) -> float:
    return 0.0 if not math.isfinite(v) else v


def crossing_components(comparisons: Sequence[Comparison], config: ModelConfig,
                        located: Sequence[MismatchComponent] = (), *, alpha: float = 0.01) -> list[CrossingComponent]:
    """The strongest crossing (:func:`find_crossings`) as a fixed-frequency mismatch component, for the diagnosis's
    queue after the located components and the modal poles; empty when there is none.

    Its cells are the fitted half-power band ``2 zeta fn`` (at least two frequency cells each side); `evidence`
    says which lines crossed fn at which speeds. It is named, fitted and judged like any other component (the
    one acceptance rule, docs/diagnose.md section 7).
    """
    cmps = list(comparisons)
    if not cmps:
        return []
    found = find_crossings(cmps, config, located=located, alpha=alpha)
    c0 = cmps[0].channels[0]
    df = float(c0.frequency_hz[1] - c0.frequency_hz[0])
    out = []
    for cr in found:
        n_bins = sum(int(c.channels[0].speed_kmh.size) for c in cmps)
        speeds = [ln.speed_kmh for ln in cr.lines]
        amp = max(ln.amplitude_db for ln in cr.lines)
        out.append(CrossingComponent(
            kind="frequency", sign="excess", order=math.nan, frequency_hz=float(cr.freq_hz), z=math.nan,
            z_other=math.nan, excess_db=float(amp), peak_db=float(amp), speed_kmh=(min(speeds), max(speeds)),
            n_bins=n_bins, n_observed=n_bins, model_above_floor_db=math.nan,
            channels=tuple(sorted({ln.channel for ln in cr.lines})), source=SOURCE,
            width_hz=float(max(2.0 * cr.damping_ratio * cr.freq_hz, 4 * df)), evidence=cr.evidence(),
            damping_ratio=float(cr.damping_ratio)))
    return out


def crossing_located_at(comp: MismatchComponent, comparisons: Sequence[Comparison], config: ModelConfig, *,
                        alpha: float = 0.01) -> bool:
    """Does the crossing detector still find a crossing within `comp`'s band (the acceptance rule's condition 1)?"""
    return any(abs(c.freq_hz - comp.frequency_hz) <= max(0.5 * comp.width_hz, 0.02 * comp.frequency_hz)
               for c in find_crossings(list(comparisons), config, alpha=alpha, max_crossings=3))


def with_evidence(cand: Candidate) -> Candidate:
    """`cand` with its crossing component's evidence (which lines crossed fn where) appended."""
    import dataclasses

    comp = cand.component
    if not isinstance(comp, CrossingComponent) or not comp.evidence:
        return cand
    return dataclasses.replace(cand, evidence=cand.evidence + "; " + comp.evidence)
