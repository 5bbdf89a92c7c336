"""Wheel-polygon orders: wheel-order spectrum over speed segments, significance, classification.

Method
------
1. The record is cut into **speed segments**: contiguous spans whose vehicle speed stays in one
   `segment_kmh`-wide class (spans below `min_speed_kmh`, or shorter than two blocks of
   `revs_per_block` revolutions, are not analysed; ``params["skipped_revs"]`` says how much).
2. Each span is order-tracked against the wheel (:func:`vibkit.dsp.orders.order_spectrum`, Hann
   window, peak scaling, blocks of `revs_per_block` revolutions -> resolution 1/revs_per_block
   orders, 50 % overlap; samples per revolution chosen so every analysed order is inside the
   anti-alias pass band at every speed of the span). Spans of one class are power-averaged.
3. **Significance** (stated criterion, :mod:`vibkit.dsp.floor`): each bin's power
   is compared with the local floor (median of the +-`floor_half_width_orders` neighbouring orders,
   guard of +-2 bins, converted to a mean) by the chi-square law of an averaged periodogram
   (nu = 2K / (1 + 2 rho^2 (K-1)/K) per class, Satterthwaite across classes); significant when above the
   chi-square quantile of false-alarm probability `false_alarm` per bin. Amplitudes are
   noise-corrected: sqrt(P - floor).
4. **Classification** of each significant component of the class-averaged spectrum:
   * *order-locked* when it is also significant (p = 0.01) at the same order (+-1 bin) in at
     least max(2, 30 %) of the speed classes (with a single class, locking cannot be tested:
     ``note`` says so);
   * locked and integer (within 0.3 bin of the interpolated peak) -> ``polygon`` (a note flags a
     coincidence with a pinion order k * z_gear / z_pinion, e.g. 7 * 85/35 = 17);
   * locked, non-integer, equal to k * z_gear / z_pinion -> ``pinion``; to h z_gear +- k ratio
     -> ``mesh``; other non-integer locked orders -> ``corrugation`` (constant wavelength
     lambda = 2 pi R / order, reported in mm);
   * not locked -> ``resonance`` when the per-class peaks near it share one frequency (a fixed
     frequency moves in order as 1/speed), else ``other``.
   Fixed-frequency lines found in two or more classes at different orders are also reported as
   ``resonance`` components (``freq_hz``), whether or not they reach the class-averaged spectrum.
5. **Equivalent radial deviation** (an estimate, a lower bound): per class the noise-corrected
   acceleration amplitude a at the order's frequency f = N f_wheel is turned into displacement
   a / (2 pi f)^2, averaged over classes (block-weighted). The axle box follows the wheel-rail
   displacement below the P2/contact resonances and less above them, so the real out-of-round
   amplitude is at least this. Level L = 20 log10(r_rms / 1 um) dB with r_rms = r / sqrt 2
   (EN 15610 / ISO 3095 roughness-level convention, REFERENCE 5.3).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .. import units
from ..config import SEED_DRIVETRAIN, Drivetrain
from ..dsp import floor as sig
from ..dsp.speed import SpeedReference
from ..errors import ParameterError
from ..recording import Channel
from ._segments import class_spectra

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["PolygonComponent", "PolygonResult", "polygon_orders"]

_KMH = 2 * np.pi * 3.6


@dataclass(frozen=True, slots=True)
class PolygonComponent:
    """One significant component of the wheel-order spectrum (or a fixed-frequency line)."""

    order: float                 # wheel order (interpolated peak); NaN for a resonance seen only per class
    amplitude: float             # noise-corrected, in the channel's unit (peak)
    kind: str                    # polygon | pinion | mesh | corrugation | resonance | other
    significant: bool
    freq_hz: float               # frequency at the mean speed (resonance: its fixed frequency)
    locked_classes: int          # speed classes where it is significant at the same order
    n_classes: int
    wavelength_mm: float         # 2 pi R / order for order-locked components, else NaN
    radial_deviation_um: float   # equivalent radial deviation (peak), polygon components
    level_db_re_1um: float
    note: str = ""


@dataclass(frozen=True, slots=True, eq=False)
class PolygonResult:
    """Wheel-order spectrum of one channel, its significant components and the order table.

    Attributes
    ----------
    channel, unit : str
    orders, amplitude, floor, threshold : ndarray, shape (n_bins,)
        Class-averaged order spectrum (peak scaling, not noise-corrected), its local floor and the
        significance threshold, all as amplitudes in `unit`.
    table_orders : ndarray of int, shape (max_order,)
        1 .. max_order.
    table_amplitude, table_radial_um, table_level_db : ndarray, shape (max_order,)
        Noise-corrected amplitude, equivalent radial deviation (um, peak) and level (dB re 1 um, rms;
        -inf when nothing stands above the floor).
    table_significant : ndarray of bool
        A polygon component sits at that order.
    table_kind : tuple of str
        Kind of the significant component at that order ("" when none).
    components : tuple of PolygonComponent
    classes : tuple of dict
        Speed classes analysed: lo_kmh, hi_kmh, mean_kmh, n_blocks, revs, wheel_hz.
    speed_kmh : (float, float)
        Range of the analysed speeds.
    params : Mapping
    """

    channel: str
    unit: str
    orders: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    floor: NDArray[np.float64]
    threshold: NDArray[np.float64]
    table_orders: NDArray[np.int64]
    table_amplitude: NDArray[np.float64]
    table_radial_um: NDArray[np.float64]
    table_level_db: NDArray[np.float64]
    table_significant: NDArray[np.bool_]
    table_kind: tuple[str, ...]
    components: tuple[PolygonComponent, ...]
    classes: tuple[dict[str, Any], ...]
    speed_kmh: tuple[float, float]
    params: Mapping[str, object] = field(default_factory=dict)

    @property
    def channels(self) -> list[str]:
        return [self.channel]

    @property
    def polygon_orders(self) -> list[int]:
        return [int(o) for o, s in zip(self.table_orders, self.table_significant, strict=True) if s]

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame({"order": self.table_orders, "amplitude": self.table_amplitude,
                             "radial_deviation_um": self.table_radial_um, "level_db_re_1um": self.table_level_db,
                             "significant": self.table_significant, "kind": list(self.table_kind)})

    def to_json(self) -> dict[str, Any]:
        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "channel": self.channel, "unit": self.unit,
            "orders": [{"order": int(o), "amplitude": float(a), "level_db_re_1um": num(lv), "significant": bool(s),
                        "radial_deviation_um": float(r), "kind": k}
                       for o, a, lv, s, r, k in zip(self.table_orders, self.table_amplitude, self.table_level_db,
                                                    self.table_significant, self.table_radial_um, self.table_kind,
                                                    strict=True)],
            "components": [{"order": num(c.order), "amplitude": c.amplitude, "kind": c.kind, "significant": c.significant,
                            "freq_hz": num(c.freq_hz), "locked_classes": c.locked_classes, "n_classes": c.n_classes,
                            "wavelength_mm": num(c.wavelength_mm), "radial_deviation_um": num(c.radial_deviation_um),
                            "level_db_re_1um": num(c.level_db_re_1um), "note": c.note} for c in self.components],
            "speed_kmh": {"min": self.speed_kmh[0], "max": self.speed_kmh[1]},
            "classes": [dict(c) for c in self.classes],
            "params": dict(self.params),
        }

    def to_report_section(self) -> dict[str, Any]:
        """Title, summary sentence, order table and figure name (a function of vibkit.report.diagnostics) for the HTML report."""
        pol = self.polygon_orders
        others = [f"{c.kind} {c.order:.2f}" if math.isfinite(c.order) else f"{c.kind} {c.freq_hz:.0f} Hz"
                  for c in self.components if c.kind != "polygon"]
        return {"title": f"Wheel polygon orders - {self.channel}",
                "summary": (f"Polygon orders above the local floor (P_fa {self.params['false_alarm']:g} per bin): "
                            f"{pol or 'none'}; other components: {others or 'none'}; "
                            f"{self.speed_kmh[0]:.0f}-{self.speed_kmh[1]:.0f} km/h in {len(self.classes)} speed classes. "
                            "Radial deviation is a lower-bound estimate a/(2 pi f)^2."),
                "table": self.to_frame(), "figure": "plot_polygon_orders"}



def _interp_peak(p: NDArray[np.float64], k: int) -> float:
    """Gaussian (log-parabolic) peak interpolation in bins (accurate to ~0.05 bin for Hann)."""
    if k <= 0 or k >= p.size - 1 or min(p[k - 1], p[k], p[k + 1]) <= 0:
        return float(k)
    a, b, c = np.log(p[k - 1]), np.log(p[k]), np.log(p[k + 1])
    den = a - 2 * b + c
    return float(k + (0.5 * (a - c) / den if den < 0 else 0.0))


def polygon_orders(x: Channel, speed: SpeedReference, *, drivetrain: Drivetrain = SEED_DRIVETRAIN,
                   max_order: int = 40, revs_per_block: int = 8, segment_kmh: float = 25.0,
                   min_speed_kmh: float = 30.0, false_alarm: float = 1e-4,
                   floor_half_width_orders: float = 2.0) -> PolygonResult:
    """Wheel-polygon orders of an axle-box or gearbox acceleration (module docstring).

    Parameters
    ----------
    x : Channel
        Acceleration channel (vertical), any acceleration unit.
    speed : SpeedReference
        Wheel speed reference (tacho, speed channel or tacholess).
    drivetrain : Drivetrain
        Teeth counts (pinion/mesh order attribution) and wheel radius (wavelength).
    max_order : int
        Highest wheel order of the table (orders 1..max_order).
    revs_per_block : int
        Revolutions per FFT block: order resolution 1/revs_per_block.
    segment_kmh : float
        Width of the speed classes (km/h).
    min_speed_kmh : float
        Slower stretches are not analysed.
    false_alarm : float
        False-alarm probability per order bin of the significance test (family-wise about
        n_bins * false_alarm over the spectrum; ``params["n_bins_tested"]``).
    floor_half_width_orders : float
        Half width of the local-floor neighbourhood in orders.

    Returns
    -------
    PolygonResult

    Raises
    ------
    ParameterError
        Bad options, a channel that is not an acceleration, no speed class long enough.
    """
    if not isinstance(speed, SpeedReference):
        raise ParameterError(f"speed must be a SpeedReference (polygon orders need the wheel speed), got {type(speed).__name__}")
    if units.quantity(x.unit) != "acceleration":
        raise ParameterError(f"channel {x.name!r}: unit {x.unit!r} is not an acceleration unit; polygon orders need "
                             "axle-box or gearbox accelerations")
    if isinstance(max_order, bool) or not isinstance(max_order, (int, np.integer)) or max_order < 1:
        raise ParameterError(f"{max_order=} must be an integer >= 1")
    if isinstance(revs_per_block, bool) or not isinstance(revs_per_block, (int, np.integer)) or revs_per_block < 2:
        raise ParameterError(f"{revs_per_block=} must be an integer >= 2 (resolution 1/revs_per_block orders)")
    if not (math.isfinite(segment_kmh) and segment_kmh > 0):
        raise ParameterError(f"{segment_kmh=} must be > 0 km/h")
    if not (0 < false_alarm <= 0.1):
        raise ParameterError(f"{false_alarm=} must be in (0, 0.1]")
    if not (floor_half_width_orders * revs_per_block >= 6):
        raise ParameterError(f"{floor_half_width_orders=} must span >= 6 bins (1/{revs_per_block} orders each)")
    if not min_speed_kmh > 0:
        raise ParameterError(f"{min_speed_kmh=} must be > 0 km/h")
    rpb = int(revs_per_block)
    k_acc = units.conversion_factor(x.unit, "m/s^2")
    vmax = float(speed.speed_kmh.max())
    if vmax <= min_speed_kmh:
        raise ParameterError(f"the speed reference never exceeds {min_speed_kmh=} (max {vmax:.1f} km/h): no polygon analysis")
    cs = class_spectra(x, speed, max_order=max_order + floor_half_width_orders + 1.0, revs_per_block=rpb,
                       segment_kmh=segment_kmh, min_speed_kmh=min_speed_kmh)
    orders, P, N, fw, _edges, skipped = cs.orders, cs.power * k_acc**2, cs.n_blocks, cs.wheel_hz, cs.edges, cs.skipped_revs
    keys = list(cs.class_index)
    nb = orders.size
    hw = round(floor_half_width_orders * rpb)
    nus = sig.welch_dof(N)
    F = sig.local_floor(P, nus, half_width=hw, guard=2)
    w = N / N.sum()
    Pm = w @ P
    Fm = w @ F
    nu_eff = sig.satterthwaite(w, F, nus)
    thr = Fm * sig.threshold_factor(nu_eff, false_alarm)
    in_range = (orders >= 0.5) & (orders <= max_order + 0.5 / rpb)
    sig_all = (Pm > thr) & in_range
    peaks = sig.components(sig_all, Pm)
    thr_cls = F * sig.threshold_factor(nus, 0.01)[:, None]
    sig_cls_loose = P > thr_cls
    sig_cls = (P > F * sig.threshold_factor(nus, false_alarm)[:, None]) & in_range[None, :]
    ratio = drivetrain.ratio
    Z = drivetrain.gear_teeth
    R = drivetrain.wheel_radius_m
    n_cls = len(keys)
    need = 1 if n_cls == 1 else max(2, math.ceil(0.3 * n_cls))
    fw_mean = float(w @ fw)

    def pinion_k(o: float, tol: float) -> int | None:
        k = round(o / ratio)
        return k if k >= 1 and abs(o - k * ratio) <= tol else None

    def mesh_rel(o: float, tol: float) -> str | None:
        for h in range(1, int((o + 10 * ratio) // Z) + 2):
            for k in range(0, 11):
                for sgn in (1, -1):
                    if abs(o - (h * Z + sgn * k * ratio)) <= tol:
                        return f"{h}x mesh" + (f" {'+' if sgn > 0 else '-'} {k} pinion" if k else "")
        return None

    bin_w = 1.0 / rpb
    excess = P - F

    def class_line(i: int, kb: int) -> bool:
        """Class i holds a narrow, significant line peaking within +-1 bin of kb (not a swept plateau)."""
        lo, hi = max(0, kb - 1), min(nb, kb + 2)
        if not sig_cls_loose[i, lo:hi].any():
            return False
        kp = lo + int(np.argmax(P[i, lo:hi]))
        peak = excess[i, kp]
        if peak <= 0 or not (0 < kp < nb - 1) or P[i, kp] < max(P[i, kp - 1], P[i, kp + 1]):
            return False
        side = [excess[i, j] for j in (kp - 3, kp + 3) if 0 <= j < nb]
        return all(e < 0.3 * peak for e in side)

    # 1. order-domain components of the class-averaged spectrum, locked or not
    raw: list[tuple[int, float, int]] = []  # (bin, order, locked classes)
    for kb in peaks:
        o = float(orders[kb] + (_interp_peak(Pm, kb) - kb) * bin_w)
        raw.append((kb, o, sum(class_line(i, kb) for i in range(n_cls))))
    locked_orders = [o for _, o, n in raw if n >= need]
    # 2. fixed-frequency lines: per-class components (not views of a locked order) clustered by frequency
    cand: list[tuple[float, float, int, float]] = []  # (freq, order, class, amplitude)
    for i in range(n_cls):
        for kb in sig.components(sig_cls[i], P[i]):
            o = float(orders[kb])
            if any(abs(o - lo) <= 1.01 * bin_w for lo in locked_orders):
                continue
            cand.append((o * fw[i], o, i, float(math.sqrt(max(excess[i, kb], 0.0)))))
    cand.sort()
    clusters: list[list[tuple[float, float, int, float]]] = []
    for c in cand:
        if clusters and c[0] - clusters[-1][-1][0] <= max(0.01 * c[0], 1.5 * bin_w * fw[c[2]]):
            clusters[-1].append(c)
        else:
            clusters.append([c])
    fixed = []
    for cl in clusters:
        cls_set = {c[2] for c in cl}
        o_lo, o_hi = min(c[1] for c in cl), max(c[1] for c in cl)
        if len(cls_set) >= 2 and o_hi - o_lo > 2 * bin_w:
            fixed.append((float(np.median([c[0] for c in cl])), len(cls_set), o_lo, o_hi, float(max(c[3] for c in cl))))
    comps: list[PolygonComponent] = []
    for kb, o, locked_n in raw:
        locked = locked_n >= need
        amp = float(math.sqrt(max(Pm[kb] - Fm[kb], 0.0)))
        note = "" if n_cls > 1 else "one speed class only: order locking not tested"
        tol = 0.3 * bin_w
        wl = math.nan
        f_c = o * fw_mean
        if locked:
            wl = 2 * math.pi * R / o * 1e3
            if abs(o - round(o)) <= tol and round(o) >= 1:
                kind = "polygon"
                o = float(round(o))
                pk = pinion_k(o, tol)
                if pk is not None:
                    note = (note + "; " if note else "") + f"coincides with pinion order {pk} ({pk} x {Z}/{drivetrain.pinion_teeth})"
            elif (pk := pinion_k(o, max(tol, 0.5 * bin_w))) is not None:
                kind, note = "pinion", f"pinion order {pk} ({pk} x {Z}/{drivetrain.pinion_teeth})"
            elif (mr := mesh_rel(o, max(tol, 0.5 * bin_w))) is not None:
                kind, note = "mesh", mr
            else:
                kind = "corrugation"
                note = f"constant wavelength {wl:.1f} mm (order {o:.2f} is not an integer)"
        else:
            hit = [fr for fr in fixed if o * fw.min() * 0.99 <= fr[0] <= o * fw.max() * 1.01]
            if hit:
                kind, f_c = "resonance", hit[0][0]
                note = f"not order-locked: the fixed-frequency line at {hit[0][0]:.1f} Hz sweeps this order"
            else:
                kind, note = "other", f"not order-locked (a line in {locked_n} of {n_cls} speed classes)"
        a_cls = np.sqrt(np.clip(excess[:, kb], 0.0, None))
        r_um = float(np.sum(w * a_cls / (2 * np.pi * o * fw) ** 2) * 1e6) if kind == "polygon" else math.nan
        lev = 20 * math.log10(r_um / math.sqrt(2)) if r_um > 0 else (-math.inf if kind == "polygon" else math.nan)
        comps.append(PolygonComponent(o, amp, kind, True, f_c, locked_n, n_cls, wl, r_um, lev, note))
    for f_r, n_in, o_lo, o_hi, a_max in fixed:
        comps.append(PolygonComponent(math.nan, a_max, "resonance", True, f_r, 0, n_cls, math.nan, math.nan, math.nan,
                                      f"fixed frequency {f_r:.1f} Hz: a line in {n_in} speed classes at orders "
                                      f"{o_lo:.2f}-{o_hi:.2f}"))
    # order table 1..max_order at the exact integer bins
    t_orders = np.arange(1, max_order + 1)
    kb_int = np.rint(t_orders * rpb - orders[0] * rpb).astype(int)
    kb_int = np.clip(kb_int, 0, nb - 1)
    t_amp = np.sqrt(np.clip(Pm[kb_int] - Fm[kb_int], 0.0, None))
    a_cls = np.sqrt(np.clip(P[:, kb_int] - F[:, kb_int], 0.0, None))          # (n_cls, max_order)
    t_r = (w[:, None] * a_cls / (2 * np.pi * t_orders[None, :] * fw[:, None]) ** 2).sum(axis=0) * 1e6
    with np.errstate(divide="ignore"):
        t_lev = 20 * np.log10(t_r / math.sqrt(2))
    t_kind = []
    t_sig = np.zeros(max_order, bool)
    for i, o in enumerate(t_orders):
        k = ""
        for c in comps:
            if math.isfinite(c.order) and abs(c.order - o) <= 0.3 * bin_w:
                k = c.kind
                t_sig[i] = c.kind == "polygon"
        t_kind.append(k)
    classes = cs.classes
    v_lo, v_hi = cs.speed_kmh
    params = {"max_order": max_order, "revs_per_block": rpb, "resolution_orders": bin_w, "segment_kmh": segment_kmh,
              "min_speed_kmh": min_speed_kmh, "false_alarm": false_alarm,
              "n_bins_tested": int(in_range.sum()), "family_false_alarm": float(1 - (1 - false_alarm) ** in_range.sum()),
              "floor_half_width_orders": floor_half_width_orders, "floor": "median of neighbours, guard +-2 bins",
              "criterion": "chi-square of the averaged periodogram (nu = 2K/(1 + 2 rho^2 (K-1)/K), rho = 0.1667, Satterthwaite across classes)",
              "locking": f"a narrow line (p=0.01, peak within +-1 bin, < 30 % excess 3 bins off) at the same order in "
                         f">= {need} of {n_cls} speed classes",
              "window": "hann", "scaling": "peak", "n_segments": n_cls, "skipped_revs": skipped,
              "wheel_radius_m": R, "gear_teeth": Z, "pinion_teeth": drivetrain.pinion_teeth,
              "radial_deviation": "sum_classes w a/(2 pi N f_wheel)^2 (lower-bound estimate), level of r/sqrt2 re 1 um",
              "speed_source": speed.source, "unit_si": "m/s^2"}
    return PolygonResult(x.name, "m/s^2", orders, np.sqrt(Pm), np.sqrt(Fm), np.sqrt(thr), t_orders, t_amp, t_r, t_lev,
                         t_sig, tuple(t_kind), tuple(comps), classes, (v_lo, v_hi), MappingProxyType(params))
