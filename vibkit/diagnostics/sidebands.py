"""Mesh harmonics and sideband families in the order domain, with cepstrum and TSA metrics.

Method
------
* Order spectrum against the **wheel** (the gear sits on the axle, so the mesh is wheel order
  z_gear and the pinion turns z_gear/z_pinion times per wheel revolution), per speed class as in
  :mod:`.polygon` and power-averaged: speed variation does not smear the lines. Blocks hold a
  multiple of z_pinion / gcd(z_gear, z_pinion) wheel revolutions, so mesh harmonics, wheel
  sidebands (h z_gear +- k) *and* pinion sidebands (h z_gear +- k z_gear/z_pinion) all fall on
  exact bins: with the Hann window their amplitudes read without scalloping loss.
* **Significance** of each line: the chi-square test against the local median floor of
  :mod:`vibkit.dsp.floor` with false-alarm probability `false_alarm` per line.
  A family (one mesh harmonic, one shaft) is significant when at least two of its 2 `max_k`
  sidebands are: under H0 the family false-alarm rate is about C(2K, 2) p^2 (``params``), and the
  single-line rate p is what tests measure.
* Amplitudes are noise-corrected (sqrt(P - floor)); **modulation indices** from the first pair:
  AM m = (SB_-1 + SB_+1) / carrier (= 2 SB / carrier); FM beta solving J1(beta)/J0(beta) =
  mean(SB_+-1) / carrier; **sideband energy ratio** SER = sum of the 2K sideband amplitudes /
  carrier (GE Bently Nevada, REFERENCE 4.2).
* **Cepstrum** (real, of the log order power spectrum over the mesh band): rahmonics at quefrency
  1/spacing revolutions (the shaft periods) corroborate a family; reported as robust z-scores
  against the neighbouring quefrencies.
* **TSA metrics per shaft** (REFERENCE 4.4/4.5): time-synchronous average of the pinion and of the
  wheel/gear shaft (angle resampling by :func:`vibkit.dsp.orders.angle_resample`, averaged over
  revolutions); FM0 = peak-to-peak / sum of mesh-harmonic amplitudes; residual r = TSA without
  shaft orders 1-3 and mesh harmonics; difference d = r without the first-order mesh sidebands;
  FM4 = kurtosis of d (3 for Gaussian d); NA4 = kurtosis of r of the last of `n_groups`
  consecutive groups of revolutions normalised by the variance averaged over the groups so far.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy import optimize, special

from .. import units
from ..config import SEED_DRIVETRAIN, Drivetrain
from ..dsp import floor as sig
from ..dsp.orders import angle_resample
from ..dsp.speed import SpeedReference
from ..errors import ParameterError
from ..recording import Channel
from ._segments import class_spectra

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Sideband", "SidebandFamily", "SidebandResult", "TsaMetrics", "find_sidebands", "tsa_metrics"]


@dataclass(frozen=True, slots=True)
class Sideband:
    k: int                  # -K..-1, 1..K (lower negative)
    order: float            # wheel order
    amplitude: float        # noise-corrected, channel unit (peak)
    significant: bool


@dataclass(frozen=True, slots=True)
class SidebandFamily:
    harmonic: int
    shaft: str                   # "pinion" or "wheel" (the gear shaft is the wheel axle)
    spacing: float               # wheel orders
    carrier_order: float
    carrier_amplitude: float
    carrier_significant: bool
    sidebands: tuple[Sideband, ...]
    significant: bool
    n_significant: int
    am_index: float
    fm_index: float
    ser: float
    rahmonic_z: float            # cepstral corroboration at quefrency 1/spacing revs


@dataclass(frozen=True, slots=True)
class TsaMetrics:
    shaft: str
    teeth: int
    n_revs: int
    fm0: float
    fm4: float
    na4: float
    na4_trend: tuple[float, ...]
    samples_per_rev: int


@dataclass(frozen=True, slots=True, eq=False)
class SidebandResult:
    """Mesh harmonics, sideband families, cepstrum corroboration and TSA metrics of one channel."""

    channel: str
    unit: str
    mesh_order: int
    orders: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    floor: NDArray[np.float64]
    threshold: NDArray[np.float64]
    families: tuple[SidebandFamily, ...]
    quefrency_revs: NDArray[np.float64]
    cepstrum: NDArray[np.float64]
    tsa: tuple[TsaMetrics, ...]
    speed_kmh: tuple[float, float]
    params: Mapping[str, object] = field(default_factory=dict)

    def family(self, harmonic: int, shaft: str) -> SidebandFamily:
        for f in self.families:
            if f.harmonic == harmonic and f.shaft == shaft:
                return f
        raise ParameterError(f"no family for {harmonic=} {shaft=}; harmonics analysed: "
                             f"{sorted({f.harmonic for f in self.families})}")

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        rows = []
        for f in self.families:
            for s in f.sidebands:
                rows.append({"harmonic": f.harmonic, "shaft": f.shaft, "k": s.k, "order": s.order,
                             "amplitude": s.amplitude, "significant": s.significant,
                             "carrier_amplitude": f.carrier_amplitude, "family_significant": f.significant})
        return pd.DataFrame(rows)

    def to_json(self) -> dict[str, Any]:
        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "channel": self.channel, "unit": self.unit, "mesh_order": self.mesh_order,
            "families": [{"harmonic": f.harmonic, "shaft": f.shaft, "spacing": f.spacing,
                          "carrier_order": f.carrier_order, "carrier_amplitude": f.carrier_amplitude,
                          "carrier_significant": f.carrier_significant,
                          "sidebands": [{"k": s.k, "order": s.order, "amplitude": s.amplitude, "significant": s.significant}
                                        for s in f.sidebands],
                          "significant": f.significant, "n_significant": f.n_significant,
                          "am_index": num(f.am_index), "fm_index": num(f.fm_index), "ser": num(f.ser),
                          "rahmonic_z": num(f.rahmonic_z)} for f in self.families],
            "tsa": [{"shaft": t.shaft, "teeth": t.teeth, "n_revs": t.n_revs, "fm0": num(t.fm0), "fm4": num(t.fm4),
                     "na4": num(t.na4), "na4_trend": [num(v) for v in t.na4_trend]} for t in self.tsa],
            "speed_kmh": {"min": self.speed_kmh[0], "max": self.speed_kmh[1]},
            "params": dict(self.params),
        }

    def to_report_section(self) -> dict[str, Any]:
        """Title, summary, family table and figure name (a function of vibkit.report.diagnostics) for the HTML report."""
        sig_f = [f"{f.harmonic}x mesh +- {f.shaft}" for f in self.families if f.significant]
        return {"title": f"Mesh sidebands - {self.channel}",
                "summary": (f"Mesh order {self.mesh_order} (wheel orders); significant sideband families: "
                            f"{sig_f or 'none'} (P_fa {self.params['false_alarm']:g} per line). "
                            + "; ".join(f"{t.shaft}: FM0 {t.fm0:.2f}, FM4 {t.fm4:.2f}, NA4 {t.na4:.2f}" for t in self.tsa)),
                "table": self.to_frame(), "figure": "plot_sidebands"}



def _fm_index(ratio: float) -> float:
    """beta with J1(beta)/J0(beta) = ratio (first sideband over carrier), on the first branch."""
    if not (math.isfinite(ratio) and ratio > 0):
        return 0.0 if ratio == 0 else math.nan
    f = lambda b: special.j1(b) / special.j0(b) - ratio  # noqa: E731
    hi = 2.4048 - 1e-9  # first zero of J0: J1/J0 -> inf
    return float(optimize.brentq(f, 1e-12, hi)) if f(1e-12) < 0 < f(hi) else math.nan


def _kurt(x: NDArray[np.float64]) -> float:
    d = x - x.mean()
    s2 = float(np.sum(d * d))
    return float(x.size * np.sum(d**4) / s2**2) if s2 > 0 else math.nan


def _tsa(x: Channel, speed: SpeedReference, shaft_order: float, spr: int) -> tuple[NDArray[np.float64], NDArray, NDArray]:
    """TSA over all revolutions, plus per-revolution rows (n_revs, spr) of complete revolutions."""
    a = angle_resample(x, speed, samples_per_rev=spr, shaft_order=shaft_order)
    k = np.rint(a.revs * spr).astype(np.int64)
    ok = np.isfinite(a.values)
    rev = k // spr
    r0 = int(rev.min())
    # complete revolutions only: every phase present, finite, in one segment
    cnt = np.bincount(rev[ok] - r0, minlength=int(rev.max()) - r0 + 1)
    seg_first = np.full(cnt.size, -1, np.int64)
    seg_first[rev - r0] = a.segment  # a revolution split by a segment gap keeps fewer samples
    full = np.flatnonzero(cnt == spr)
    if full.size == 0:
        raise ParameterError(f"channel {x.name!r}: no complete revolution of the shaft (order {shaft_order:g}) for the TSA")
    keep = ok & np.isin(rev - r0, full)
    order = np.lexsort((k[keep] % spr, rev[keep]))
    R = a.values[keep][order].reshape(full.size, spr)
    return R.mean(axis=0), R, full


def tsa_metrics(x: Channel, speed: SpeedReference, *, shaft: str, teeth: int, shaft_order: float,
                samples_per_rev: int | None = None, n_harmonics: int = 3, n_groups: int = 8) -> TsaMetrics:
    """FM0, FM4 and NA4 of the TSA of one shaft (module docstring; REFERENCE 4.5).

    Parameters
    ----------
    shaft : str
        Label ("pinion", "wheel").
    teeth : int
        Teeth of the gear on that shaft (mesh = `teeth` orders of the shaft).
    shaft_order : float
        The shaft's rotation in wheel orders.
    samples_per_rev : int, optional
        Default: power of two >= 4 (n_harmonics + 1) teeth.
    """
    if teeth < 1:
        raise ParameterError(f"{teeth=} must be >= 1")
    spr = samples_per_rev or int(2 ** math.ceil(math.log2(4 * (n_harmonics + 1) * teeth)))
    if spr < 2 * (n_harmonics * teeth + 2):
        raise ParameterError(f"samples_per_rev={spr} cannot hold {n_harmonics} mesh harmonics of {teeth} teeth")
    tsa, rows, _ = _tsa(x, speed, shaft_order, spr)
    n_rev = rows.shape[0]

    def parts(t: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray]:
        X = np.fft.rfft(t)
        amp = np.abs(X) * 2 / t.size
        mesh = [h * teeth for h in range(1, n_harmonics + 1) if h * teeth < X.size]
        Xr = X.copy()
        Xr[0] = 0
        Xr[[1, 2, 3]] = 0
        Xr[mesh] = 0
        Xd = Xr.copy()
        for m in mesh:
            Xd[[m - 1, m + 1]] = 0
        return amp[mesh], np.fft.irfft(Xr, t.size), np.fft.irfft(Xd, t.size)

    mesh_amp, _r, d = parts(tsa)
    fm0 = float(np.ptp(tsa) / mesh_amp.sum()) if mesh_amp.sum() > 0 else math.nan
    fm4 = _kurt(d)
    groups = np.array_split(np.arange(n_rev), min(n_groups, n_rev))
    var_hist, na4_trend = [], []
    for g in groups:
        _, rg, _ = parts(rows[g].mean(axis=0))
        dv = rg - rg.mean()
        var_hist.append(float(np.mean(dv * dv)))
        mv = float(np.mean(var_hist))
        na4_trend.append(float(np.mean(dv**4) / mv**2) if mv > 0 else math.nan)
    return TsaMetrics(shaft, int(teeth), n_rev, fm0, fm4, na4_trend[-1], tuple(na4_trend), spr)


def find_sidebands(x: Channel, speed: SpeedReference, *, drivetrain: Drivetrain = SEED_DRIVETRAIN,
                   harmonics: Sequence[int] = (1, 2, 3), max_k: int = 6, false_alarm: float = 1e-4,
                   revs_per_block: int | None = None, segment_kmh: float = 25.0, min_speed_kmh: float = 30.0,
                   floor_half_width_orders: float = 3.0, tsa: bool = True,
                   tsa_max_revs: int = 2000) -> SidebandResult:
    """Mesh harmonics h z_gear and sideband families h z_gear +- k f_pinion, +- k f_wheel (module docstring).

    Parameters
    ----------
    x : Channel
        Gearbox acceleration (any acceleration unit).
    speed : SpeedReference
    drivetrain : Drivetrain
        Teeth counts (mesh order = gear_teeth wheel orders; pinion spacing gear/pinion).
    harmonics : sequence of int
        Mesh harmonics to examine; those above the recorded order range (Nyquist at the top speed)
        are left out with a note in ``params["harmonics_dropped"]``.
    max_k : int
        Sidebands per side and family.
    false_alarm : float
        False-alarm probability per line.
    revs_per_block : int, optional
        Default: the smallest multiple of z_pinion/gcd(z_gear, z_pinion) that is >= 16.
    segment_kmh, min_speed_kmh : float
        Speed classes as in :func:`~vibkit.diagnostics.polygon.polygon_orders`.
    floor_half_width_orders : float
        Half width of the local-floor neighbourhood.
    tsa : bool
        Also compute the TSA metrics of the pinion and the wheel/gear shaft.
    tsa_max_revs : int
        The TSA uses the longest analysed span (steadiest running), at most this many wheel
        revolutions of it (``params["tsa_span_s"]``), which bounds its memory on long records.

    Returns
    -------
    SidebandResult
    """
    if not isinstance(speed, SpeedReference):
        raise ParameterError(f"speed must be a SpeedReference (sidebands are found in the order domain), got {type(speed).__name__}")
    if units.quantity(x.unit) != "acceleration":
        raise ParameterError(f"channel {x.name!r}: unit {x.unit!r} is not an acceleration unit")
    hs = sorted({int(h) for h in harmonics})
    if not hs or hs[0] < 1:
        raise ParameterError(f"harmonics={list(harmonics)!r} must hold integers >= 1")
    if not (isinstance(max_k, int) and max_k >= 1):
        raise ParameterError(f"{max_k=} must be an integer >= 1")
    if not (0 < false_alarm <= 0.1):
        raise ParameterError(f"{false_alarm=} must be in (0, 0.1]")
    zg, zp = drivetrain.gear_teeth, drivetrain.pinion_teeth
    ratio = zg / zp
    base = zp // math.gcd(zg, zp)
    rpb = revs_per_block if revs_per_block is not None else base * math.ceil(16 / base)
    if rpb % base:
        raise ParameterError(f"{revs_per_block=} must be a multiple of {base} (= z_pinion/gcd) so pinion sidebands fall on bins")
    span = max_k * ratio + floor_half_width_orders + 1.0
    f_top = float(speed.speed_kmh.max()) / (2 * np.pi * 3.6 * speed.wheel_radius_m)
    nyq_order = 0.45 * x.fs / f_top
    kept = [h for h in hs if h * zg + span <= nyq_order]
    dropped = [h for h in hs if h not in kept]
    if not kept:
        raise ParameterError(f"channel {x.name!r} (fs={x.fs:g} Hz): the mesh order {zg} + sidebands ({zg + span:.0f}) exceeds "
                             f"the recorded order range {nyq_order:.0f} at the top speed")
    cs = class_spectra(x, speed, max_order=kept[-1] * zg + span, revs_per_block=rpb, segment_kmh=segment_kmh,
                       min_speed_kmh=min_speed_kmh)
    k_acc = units.conversion_factor(x.unit, "m/s^2")
    orders, P, N = cs.orders, cs.power * k_acc**2, cs.n_blocks
    nb = orders.size
    hw = round(floor_half_width_orders * rpb)
    nus = sig.welch_dof(N)
    F = sig.local_floor(P, nus, half_width=hw, guard=2)
    w = N / N.sum()
    Pm, Fm = w @ P, w @ F
    nu_eff = sig.satterthwaite(w, F, nus)
    thr = Fm * sig.threshold_factor(nu_eff, false_alarm)

    def line(o: float) -> tuple[float, bool]:
        kb = round(o * rpb)
        if not 0 <= kb < nb:
            return math.nan, False
        return float(math.sqrt(max(Pm[kb] - Fm[kb], 0.0))), bool(Pm[kb] > thr[kb])

    # cepstrum of the log power over the mesh band
    lo_b = max(1, round((kept[0] * zg - span) * rpb))
    hi_b = min(nb, round((kept[-1] * zg + span) * rpb) + 1)
    logp = np.log(np.maximum(Pm[lo_b:hi_b], 1e-300))
    ceps = np.fft.irfft(logp - logp.mean())
    quef = np.arange(ceps.size) / (ceps.size / rpb)  # revolutions per quefrency bin: 1/(n ΔO)
    half = ceps.size // 2
    ceps, quef = np.abs(ceps[:half]), quef[:half]

    def rahmonic_z(spacing: float) -> float:
        q = 1.0 / spacing
        j = round(q / quef[1]) if quef.size > 1 else 0
        if not 2 <= j < half - 2:
            return math.nan
        peak = float(ceps[j - 1:j + 2].max())
        nbh = np.concatenate([ceps[max(1, j - 20):j - 2], ceps[j + 3:j + 21]])
        med = float(np.median(nbh))
        mad = 1.4826 * float(np.median(np.abs(nbh - med)))
        return (peak - med) / mad if mad > 0 else math.nan

    fams = []
    for h in kept:
        c_amp, c_sig = line(h * zg)
        for shaft, spacing in (("pinion", ratio), ("wheel", 1.0)):
            sbs = []
            for k in [*range(-max_k, 0), *range(1, max_k + 1)]:
                o = h * zg + k * spacing
                a, s = line(o)
                sbs.append(Sideband(k, float(o), a, s))
            n_sig = sum(s.significant for s in sbs)
            first = [s.amplitude for s in sbs if abs(s.k) == 1]
            am = (sum(first) / c_amp) if c_amp > 0 else math.nan
            fm = _fm_index(0.5 * sum(first) / c_amp) if c_amp > 0 else math.nan
            ser = (sum(s.amplitude for s in sbs) / c_amp) if c_amp > 0 else math.nan
            fams.append(SidebandFamily(h, shaft, float(spacing), float(h * zg), c_amp, c_sig, tuple(sbs), n_sig >= 2, n_sig,
                                       am, fm, ser, rahmonic_z(spacing)))
    tsa_out: list[TsaMetrics] = []
    tsa_span: tuple[float, float] | None = None
    if tsa:
        if tsa_max_revs < 8:
            raise ParameterError(f"{tsa_max_revs=} must be >= 8 revolutions")
        revs_of = [float(np.diff(speed.wheel_revs_at([a, b]))[0]) for _, a, b in cs.spans]
        j = int(np.argmax(revs_of))
        a, b = cs.spans[j][1], cs.spans[j][2]
        if revs_of[j] > tsa_max_revs:
            tg = np.linspace(a, b, 4097)
            rv = speed.wheel_revs_at(tg) - speed.wheel_revs_at(a)
            b = float(np.interp(tsa_max_revs, rv, tg))
        tsa_span = (a, b)
        xt = x.slice_time(a, b)
        tsa_out.append(tsa_metrics(xt, speed, shaft="pinion", teeth=zp, shaft_order=ratio))
        tsa_out.append(tsa_metrics(xt, speed, shaft="wheel", teeth=zg, shaft_order=1.0))
    k2 = 2 * max_k
    params = {"reference": "wheel", "mesh_order": zg, "harmonics": kept, "harmonics_dropped": dropped, "max_k": max_k,
              "false_alarm": false_alarm, "family_false_alarm": math.comb(k2, 2) * false_alarm**2,
              "family_rule": ">= 2 significant sidebands of 2*max_k", "revs_per_block": rpb, "resolution_orders": 1 / rpb,
              "shaft_orders": {"pinion": ratio, "wheel": 1.0}, "segment_kmh": segment_kmh, "min_speed_kmh": min_speed_kmh,
              "floor_half_width_orders": floor_half_width_orders,
              "criterion": "chi-square of the averaged periodogram (nu = 2K/(1 + 2 rho^2 (K-1)/K), rho = 0.1667, Satterthwaite), local median floor",
              "n_segments": len(cs.classes), "am_index": "(SB-1 + SB+1)/carrier", "fm_index": "J1/J0 = mean(SB+-1)/carrier",
              "ser": "sum of 2*max_k sideband amplitudes / carrier", "cepstrum": "real cepstrum of log power, mesh band",
              "speed_source": speed.source, "unit_si": "m/s^2", "tsa_span_s": tsa_span, "tsa_max_revs": tsa_max_revs}
    return SidebandResult(x.name, "m/s^2", zg, orders, np.sqrt(Pm), np.sqrt(Fm), np.sqrt(thr), tuple(fams), quef, ceps,
                          tuple(tsa_out), cs.speed_kmh, MappingProxyType(params))
