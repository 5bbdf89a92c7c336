"""Name a mismatch component: map it to a physics term of the vocabulary, with checkable evidence.

Each component yields a ranked list of :class:`Candidate` (most specific explanation first); the
diagnosis fits them in that order and keeps the first that the model, refitted, confirms.

Order-locked excess at wheel order ``o`` must be a line in the measured order spectrum (at least
``LINE_SIGMAS`` cell sigmas above a ring of bins beside it, :func:`line_prominence`: at one speed a
ridge search also reads the flank of a resonance at an order, and no order-locked term explains
that). Then (after correcting a common order scale, see :func:`order_scale`), with the tolerance
``tol = 2 x order step + drift x o`` (drift 0.6 % when the speed comes from a speed channel, whose
wheel radius may be off; 0 with a tacho):

1. ``h * Z`` (mesh harmonic h, Z gear teeth): ``mesh_harmonics`` when h is not modelled;
2. ``h * Z +- k * s`` with s = 1 (gear/wheel shaft) or the ratio (pinion shaft): ``gear_eccentricity``;
3. ``n * e`` or ``h * Z +- n * e`` with e the electrical frequency in wheel orders and n a multiple of 6:
   ``motor_torque_ripple``;
4. an integer order N that is 2, 3 or 4 times a modelled polygon order while the contact is linear:
   ``contact_loss`` (checked: its level grows faster than the fundamental's);
5. any other integer order: ``wheel_polygonization``;
6. ``n * e / (1 - s)`` for a slip 0 < s <= 6 % not in the config: ``motor_torque_ripple`` with that slip.

Fixed-frequency excess at ``f`` (present in at least half of the speed bins where it can be seen: a
resonance is excited at every speed, an excess in fewer bins is an order line crossing there): next to
a known mode whose offset changes with torque across the recordings: ``torque_dependent_stiffness``;
within 4 % of a wheelset bending mode while the wheelset is rigid, and confirmed at the wheelset's own
sensors (an axle-box channel shows a significant excess at a bending frequency, see
:func:`_wheelset_confirmed`): ``wheelset_flexibility`` (``structural_mode`` as the alternative); next
to a known mode (within 6 %): ``structural_mode`` (the mode retuned); else ``structural_mode`` (a new mode).

A component at a term the model already has (a modelled mesh harmonic, polygon order...) is a level
mismatch, not left-out physics: it gives no candidate.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ..config import ModelConfig, ModeSpec
from ..errors import VibkitError
from .mismatch import MismatchComponent
from .overlay import Comparison
from .terms import model_wheelset_modes, wheelset_mode_hz

__all__ = ["PHYSICS", "Candidate", "candidates_for", "order_scale", "torque_candidates", "wheelset_mode_hz"]

log = logging.getLogger(__name__)

LINE_SIGMAS = 3.0  # an order component must stand this many cell sigmas above the order spectrum beside it
NEAR_MODE_REL = 0.06  # an excess within 6 % of a known mode may be that mode retuned (module docstring)

PHYSICS = ("wheel_polygonization", "structural_mode", "wheelset_flexibility", "gear_eccentricity", "mesh_harmonics",
           "motor_torque_ripple", "torque_dependent_stiffness", "contact_loss", "track_irregularity", "none")


@dataclass(frozen=True, slots=True, eq=False)
class Candidate:
    """A physics term that could explain `component`, with its identified parameters."""

    physics: str
    parameters: Mapping[str, object]
    evidence: str
    component: MismatchComponent
    rank: int = 0  # 0 = the most specific explanation of this component

    def __post_init__(self) -> None:
        object.__setattr__(self, "parameters", MappingProxyType(dict(self.parameters)))


def order_scale(comparisons: Sequence[Comparison], *, max_rel: float = 0.01) -> float:
    """Common factor between measured and modelled orders (a wheel-radius error scales all orders).

    The measured and modelled order profiles (mean over speed bins, dB minus a running median)
    are cross-correlated over scale factors in ``1 +- max_rel``; 1.0 when the model has no sharp line.
    """
    from scipy import ndimage

    best_s, best_c, base_c = 1.0, -np.inf, None
    scales = np.linspace(1 - max_rel, 1 + max_rel, 81)
    profiles = []
    for cmp in comparisons:
        for c in cmp.channels:
            with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns (unobservable orders) stay NaN
                lm = 10 * np.log10(np.nanmean(c.measured_o, axis=0))
                ls = 10 * np.log10(np.nanmean(c.model_o, axis=0))
            ok = np.isfinite(lm) & np.isfinite(ls)
            if ok.sum() < 50:
                continue
            o = c.orders[ok]
            hm = lm[ok] - ndimage.median_filter(lm[ok], size=41, mode="nearest")
            hs = ls[ok] - ndimage.median_filter(ls[ok], size=41, mode="nearest")
            profiles.append((o, np.clip(hm, 0, None), np.clip(hs, 0, None)))
    if not profiles:
        return 1.0
    for s in scales:
        tot = 0.0
        for o, hm, hs in profiles:
            tot += float(np.sum(np.interp(o * s, o, hm) * hs))
        if abs(s - 1) < 1e-12:
            base_c = tot
        if tot > best_c:
            best_s, best_c = float(s), tot
    if base_c is not None and best_c <= base_c * 1.05:
        return 1.0  # no clear gain over the nominal orders
    return best_s


def _tol(comp: MismatchComponent, o: float, res_o: float, drift: float = 0.0) -> float:
    """Matching tolerance in orders: two grid steps of the order map plus the tolerated order drift."""
    return 2.0 * res_o + drift * abs(o)


def _mode_offsets(comp: MismatchComponent, comparisons: Sequence[Comparison], f_mode: float) -> list[tuple[float, float]]:
    """(mean torque, frequency of the measured peak near f_mode) per recording with a torque channel."""
    out = []
    for cmp in comparisons:
        if cmp.mean_torque_nm is None:
            continue
        peaks = []
        for c in cmp.channels:
            f = c.frequency_hz
            sel = (f > 0.85 * f_mode) & (f < 1.15 * f_mode)
            with np.errstate(invalid="ignore"):
                ex = np.nanmean(c.measured_f[:, sel], axis=0) - np.nanmean(c.model_f[:, sel], axis=0)
            if np.isfinite(ex).any():
                peaks.append(float(f[sel][int(np.nanargmax(ex))]))
        if peaks:
            out.append((cmp.mean_torque_nm, float(np.median(peaks))))
    return out


def candidates_for(comp: MismatchComponent, config: ModelConfig, comparisons: Sequence[Comparison], *,
                   scale: float = 1.0, context: Sequence[MismatchComponent] = ()) -> list[Candidate]:
    """Ranked physics candidates for `comp` (empty: a level mismatch of a modelled term, or unexplained).

    `context`: the other components located (a harmonic family is evidence for contact loss).
    """
    if comp.sign != "excess":
        return []
    if comp.kind == "order":
        return _order_candidates(comp, config, comparisons, scale, context)
    return _frequency_candidates(comp, config, comparisons)


def _where(comp: MismatchComponent) -> str:
    return (f"{comp.excess_db:.1f} dB above the model (peak {comp.peak_db:.1f} dB) in {comp.n_bins} of "
            f"{comp.n_observed} speed bins, {comp.speed_kmh[0]:.0f}-{comp.speed_kmh[1]:.0f} km/h, on {', '.join(comp.channels)}")


def _order_candidates(comp: MismatchComponent, config: ModelConfig, comparisons: Sequence[Comparison],
                      scale: float, context: Sequence[MismatchComponent] = ()) -> list[Candidate]:
    dt = config.drivetrain
    ex = config.excitations
    z_teeth = dt.gear_teeth
    ratio = dt.ratio
    o = comp.order / scale
    fw = comp.frequency_hz / max(comp.order, 1e-9)
    res_o = _resolution_orders(comparisons, fw)
    tol = _tol(comp, o, res_o, _drift(comparisons))
    prom = line_prominence(comp, comparisons)
    if prom is not None and prom[0] < LINE_SIGMAS * prom[1]:
        # no order-locked term makes anything but a line: a broad excess that a ridge search read at an
        # order (the flank of a resonance at one speed) has no order candidate
        log.info("excess at wheel order %.2f: %.1f dB above the order spectrum beside it (< %g sigma = %.1f dB): "
                 "not a line, no order candidate", comp.order, prom[0], LINE_SIGMAS, LINE_SIGMAS * prom[1])
        return []
    if _separable(comp, comparisons):
        locked = (f"locked to wheel order {o:.2f} (pooled Z {comp.z:.1f}; read at a fixed frequency Z "
                  f"{comp.z_other:.1f}, so not a fixed-frequency resonance)")
    else:
        locked = (f"at wheel order {o:.2f} = {comp.frequency_hz:.1f} Hz; the speed span {comp.speed_kmh[0]:.0f}-"
                  f"{comp.speed_kmh[1]:.0f} km/h is too narrow to tell order-locked from fixed-frequency, so the "
                  "order hypotheses below are tried first and the refit decides")
    where = _where(comp)
    scale_note = f" after a common order scale of {scale:.4f}" if scale != 1.0 else ""
    e_order = dt.motor_pole_pairs * ratio / (1.0 - dt.motor_slip)
    out: list[Candidate] = []

    def add(physics: str, params: dict, why: str) -> None:
        out.append(Candidate(physics, params, f"{where}; {locked}{scale_note}; {why}: {physics}", comp, len(out)))

    # 1. mesh harmonics
    h = round(o / z_teeth)
    if h >= 1 and abs(o - h * z_teeth) <= tol:
        if h in ex.mesh_harmonics:
            return []  # a modelled mesh harmonic: level mismatch
        add("mesh_harmonics", {"harmonics": [h]},
            f"order {o:.2f} = {h} x the mesh order {z_teeth} (gear teeth); the model has harmonics {list(ex.mesh_harmonics)}")
        return out
    # 2. sidebands around a mesh harmonic
    best = None
    for hh in range(1, 5):
        for shaft, s in (("gear", 1.0), ("pinion", ratio)):
            for k in (1, 2, 3):
                for sgn in (1, -1):
                    d = abs(o - (hh * z_teeth + sgn * k * s))
                    if d <= tol and (best is None or d < best[0]):
                        best = (d, hh, shaft, s, sgn * k)
    ripple_hit = None
    for n in (6, 12, 18, 24, 30, 36):
        for base, label in ((0.0, ""), *tuple((hh * z_teeth, f"{hh} x mesh ") for hh in range(1, 4))):
            for sgn in ((1,) if base == 0 else (1, -1)):
                d = abs(o - (base + sgn * n * e_order))
                if d <= tol and (ripple_hit is None or d < ripple_hit[0]):
                    ripple_hit = (d, n, label, sgn)
    even = _even_wheel_sidebands(o, tol, z_teeth, context, scale)
    if even is not None and (ripple_hit is None or even[0] <= ripple_hit[0]):
        _, hh, k, family = even
        st = config.structure
        if st.wheelset_flexible and str(config.model.get("wheelset_frame", "fixed")) == "rotating":
            return []  # the model turns its wheelset's bending with the wheel already: a level mismatch
        add("wheelset_flexibility", {"wheelset_flexible": True, "wheelset_frame": "rotating", "harmonic": hh,
                                     "sidebands": family},
            f"order {o:.2f} = {hh} x mesh {hh * z_teeth} {'+' if k > 0 else '-'} {abs(k)} x the wheel rate; the mesh's "
            f"sidebands the model lacks at the wheel rate are at {', '.join(f'{x:+d}' for x in family)}, even multiples "
            "only: the mesh is modulated twice per revolution, which the wheelset's bending turning with the wheel does "
            "(its sag under the static loads, seen through cos^2 of the wheel angle; seed 000 3.3: 2f1, 4f1, 6f1 and "
            "sidebands at the mesh and polygon bands), while a gear eccentricity modulates once per revolution and "
            "makes +-1 first")
        if best is not None and best[2] == "gear" and not any(e.shaft == "gear" for e in ex.eccentricity):
            add("gear_eccentricity", {"shaft": "gear", "harmonic": hh, "sideband": k},
                f"order {o:.2f} = {hh} x mesh {hh * z_teeth} {'+' if k > 0 else '-'} {abs(k)} x the gear rate, the "
                "alternative (its fit cannot make the even sidebands without the odd ones)")
        return out
    if best is not None and (ripple_hit is None or best[0] <= ripple_hit[0]):
        _, hh, shaft, s, k = best
        modelled = any(e.shaft == shaft for e in ex.eccentricity)
        if modelled:
            return []
        add("gear_eccentricity", {"shaft": shaft, "harmonic": hh, "sideband": k},
            f"order {o:.2f} = {hh} x mesh {hh * z_teeth} {'+' if k > 0 else '-'} {abs(k)} x the {shaft} rate "
            f"({s:.4g} orders), a sideband family spaced by the {shaft} shaft; not an integer polygon order "
            f"{'' if abs(o - round(o)) > tol else '(it is also near an integer order, ruled out by the mesh family)'}")
        return out
    if ripple_hit is not None:
        _, n, label, sgn = ripple_hit
        if n in ex.torque_ripple_harmonics:
            return []
        pinion_note = ""
        k_p = o / ratio
        if abs(k_p - round(k_p)) * ratio <= tol:
            pinion_note = (f"; it is also pinion order {round(k_p)}, which {'the model has' if round(k_p) in ex.pinion_orders else 'the model lacks'}"
                           " and a pinion-shaft line does not explain a 6n electrical harmonic family")
            if round(k_p) in ex.pinion_orders:
                return []  # a modelled pinion line: level mismatch
        add("motor_torque_ripple", {"harmonic": n, "motor_slip": dt.motor_slip},
            f"order {o:.2f} = {label}{'+' if sgn > 0 else '-'}{n} x the electrical frequency ({e_order:.4f} wheel orders: "
            f"{dt.motor_pole_pairs} pole pairs x ratio {ratio:.4f} / (1 - slip {dt.motor_slip:g})){pinion_note}")
        return out
    # 4./5. integer wheel orders
    n_int = round(o)
    if n_int >= 1 and abs(o - n_int) <= tol:
        if n_int in ex.polygon_orders:
            return []  # modelled polygon order: level mismatch
        bases = [n0 for n0 in ex.polygon_orders if n_int % n0 == 0 and 2 <= n_int // n0 <= 4]
        if bases and ex.contact == "hertz":
            return []  # a harmonic of a modelled polygon through the modelled Hertz contact: level mismatch
        if bases and ex.contact == "linear":
            n0 = bases[0]
            family = sorted({round(m.order / scale) for m in (context or ()) if m.kind == "order" and m.sign == "excess"
                             and abs(m.order / scale - round(m.order / scale)) <= tol
                             and round(m.order / scale) % n0 == 0 and 2 <= round(m.order / scale) // n0 <= 4})
            slope = _growth_slope(comparisons, comp, n0, scale)
            if slope is None:
                slope_txt = "its level could not be regressed on the fundamental's"
            else:
                slope_txt = (f"its level changes {slope:.1f} dB per dB of order {n0} across speed "
                             f"({'faster than' if slope > 1.1 else 'about as fast as' if slope > 0.9 else 'slower than'} linear)")
            fam_txt = (f"the harmonics {', '.join(str(k) for k in family)} of order {n0} are all in excess" if len(family) >= 2
                       else f"order {n_int} = {n_int // n0} x the modelled polygon order {n0}")
            add("contact_loss", {"polygon_order": n0, "harmonic_orders": family or [n_int], "growth_db_per_db": slope},
                f"{fam_txt} while the model's contact is linear; {slope_txt}; a separate polygon of order {n_int} "
                "is the alternative")
            add("wheel_polygonization", {"orders": [n_int]},
                f"integer wheel order {n_int}, not a mesh harmonic or sideband, not an electrical harmonic")
            if slope is not None and slope < 0.9 and len(family) < 2:
                out.reverse()  # grows linearly: a separate polygon order fits better
                out = [Candidate(c.physics, c.parameters, c.evidence, c.component, i) for i, c in enumerate(out)]
            return out
        mesh_note = f"{abs(o - round(o / z_teeth) * z_teeth):.1f} orders from the nearest mesh harmonic"
        add("wheel_polygonization", {"orders": [n_int]},
            f"integer wheel order {n_int} (within {abs(o - n_int):.2f}), {mesh_note}, not a sideband of the mesh at the "
            f"gear or pinion rate, not a 6n electrical harmonic ({6 * e_order:.2f}, {12 * e_order:.2f}...)")
        return out
    # 6. electrical harmonic with an unknown slip
    for n in (6, 12, 18, 24):
        e0 = dt.motor_pole_pairs * ratio
        s = 1.0 - n * e0 / o
        if 0.0 < s <= 0.06:
            if n in ex.torque_ripple_harmonics:
                return []
            add("motor_torque_ripple", {"harmonic": n, "motor_slip": round(s, 4)},
                f"non-integer order {o:.2f} = {n} x the electrical frequency with a motor slip of {100 * s:.2f} % "
                f"(not an integer polygon order, not a mesh sideband)")
            return out
    return out


EVEN_SIDEBANDS = (2, 4, 6)  # wheel-rate sidebands of a mesh harmonic that a twice-per-revolution modulation makes


def _even_wheel_sidebands(o: float, tol: float, z_teeth: int, context: Sequence[MismatchComponent],
                          scale: float) -> tuple[float, int, int, list[int]] | None:
    """(distance, harmonic, k, family) when order `o` is a mesh harmonic +- an even multiple of the wheel rate and
    the located order lines the model lacks at that harmonic's wheel-rate sidebands are all even (the gear sits on
    the wheel axle: its rate is the wheel's); None otherwise (no such sideband, or an odd one is there too)."""
    hit = None
    for hh in range(1, 5):
        for k in EVEN_SIDEBANDS:
            for sgn in (1, -1):
                d = abs(o - (hh * z_teeth + sgn * k))
                if d <= tol and (hit is None or d < hit[0]):
                    hit = (d, hh, sgn * k)
    if hit is None:
        return None
    _, hh, k = hit
    found: set[int] = {k}
    for m in context or ():
        if m.kind != "order" or m.sign != "excess":
            continue
        kk = m.order / scale - hh * z_teeth
        if abs(kk - round(kk)) <= tol and 1 <= abs(round(kk)) <= max(EVEN_SIDEBANDS):
            found.add(round(kk))
    if any(x % 2 for x in found):
        return None  # an odd sideband is there too: a once-per-revolution modulation (eccentricity) explains both
    return hit[0], hh, k, sorted(found, key=lambda x: (abs(x), x))


def _resolution_orders(comparisons: Sequence[Comparison], fw: float) -> float:
    """Grid step of the order map (1 / revolutions per frame)."""
    for cmp in comparisons:
        for c in cmp.channels:
            return float(c.orders[1] - c.orders[0])
    return 0.0625


def _drift(comparisons: Sequence[Comparison]) -> float:
    return max((c.drift_rel for cmp in comparisons for c in cmp.channels), default=0.0)


def _growth_slope(comparisons: Sequence[Comparison], comp: MismatchComponent, n0: int, scale: float) -> float | None:
    """Slope (dB/dB) of the measured level at the component's order against the level at order n0, across speed bins."""
    xs, ys = [], []
    for cmp in comparisons:
        for c in cmp.channels:
            if c.channel not in comp.channels:
                continue
            i0 = int(np.argmin(np.abs(c.orders - n0 * scale)))
            i1 = int(np.argmin(np.abs(c.orders - comp.order)))
            w = 2
            with np.errstate(divide="ignore", invalid="ignore"):
                l0 = 10 * np.log10(np.nanmax(c.measured_o[:, max(0, i0 - w): i0 + w + 1], axis=1))
                l1 = 10 * np.log10(np.nanmax(c.measured_o[:, max(0, i1 - w): i1 + w + 1], axis=1))
                fl1 = 10 * np.log10(c.floor_o[:, i1])
            ok = np.isfinite(l0) & np.isfinite(l1) & np.isfinite(fl1) & (l1 > fl1 + 3.0)
            xs.extend(l0[ok] - np.mean(l0[ok]) if ok.sum() else [])
            ys.extend(l1[ok] - np.mean(l1[ok]) if ok.sum() else [])
    if len(xs) < 4:
        return None
    x, y = np.asarray(xs), np.asarray(ys)
    if np.var(x) < 0.5:
        return None
    return float(np.sum(x * y) / np.sum(x * x))


def _frequency_candidates(comp: MismatchComponent, config: ModelConfig,
                          comparisons: Sequence[Comparison]) -> list[Candidate]:
    f = comp.frequency_hz
    where = _where(comp)
    if not _separable(comp, comparisons):
        fixed = (f"at {f:.1f} Hz; the speed span {comp.speed_kmh[0]:.0f}-{comp.speed_kmh[1]:.0f} km/h is too narrow to "
                 "tell a fixed resonance from an order-locked line, and no order family explains it")
    else:
        fixed = (f"constant {f:.1f} Hz across {comp.speed_kmh[0]:.0f}-{comp.speed_kmh[1]:.0f} km/h (pooled Z {comp.z:.1f} at a "
                 f"fixed frequency; along any wheel order Z {comp.z_other:.1f}), so not order-locked")
    out: list[Candidate] = []

    def add(physics: str, params: dict, why: str) -> None:
        out.append(Candidate(physics, params, f"{where}; {fixed}; {why}: {physics}", comp, len(out)))

    if 2 * comp.n_bins < comp.n_observed:
        # a structure's resonance is excited at every speed (rail roughness is broadband): an excess at a fixed
        # frequency in fewer than half of the speed bins where it could be seen is an order line crossing there
        return []
    near_mode = [m for m in config.modes if _near_mode(m, f)]
    torques = {round(c.mean_torque_nm) for c in comparisons if c.mean_torque_nm is not None}
    inside = known_mode_at(config, f, comparisons)
    if inside is not None and len(torques) < 2:
        return []  # within a known mode's half-power band: a level mismatch of that mode, not left-out physics
    if near_mode and len(torques) >= 2:
        m = min(near_mode, key=lambda m: abs(m.freq_hz - f))
        offs = _mode_offsets(comp, comparisons, m.freq_hz)
        if len(offs) >= 2:
            offs.sort()
            (t_lo, f_lo), (t_hi, f_hi) = offs[0], offs[-1]
            if abs(f_hi - f_lo) > 0.5 * _df(comparisons):
                add("torque_dependent_stiffness", {"mode": m.name, "peaks_hz": {f"{t:.0f}_nm": fr for t, fr in offs}},
                    f"the resonance next to mode {m.name!r} ({m.freq_hz:.1f} Hz) sits at {f_lo:.1f} Hz at {t_lo:.0f} N*m and "
                    f"{f_hi:.1f} Hz at {t_hi:.0f} N*m: it moves with torque, which a fixed mode cannot do")
    ws = [w for w in wheelset_mode_hz(config) if abs(w - f) <= 0.04 * w]
    if ws and not config.structure.wheelset_flexible:
        confirmed, ws_txt = _wheelset_confirmed(config, comparisons)
        if confirmed:
            add("wheelset_flexibility", {"wheelset_flexible": True, "near_hz": ws[0]},
                f"within {abs(ws[0] - f) / ws[0] * 100:.1f} % of the wheelset bending mode at {ws[0]:.0f} Hz while the "
                f"model's wheelset is rigid; {ws_txt}; an added housing mode is the alternative")
        else:
            ws = []  # the wheelset's own sensors do not show its bending modes: not the wheelset
    if near_mode:
        m = min(near_mode, key=lambda m: abs(m.freq_hz - f))
        add("structural_mode", {"freq_hz": round(f, 2), "replaces": m.name},
            f"next to the known mode {m.name!r} at {m.freq_hz:.1f} Hz, which the measurement places at {f:.1f} Hz")
    if near_mode:
        m = min(near_mode, key=lambda m: abs(m.freq_hz - f))
        why = f"an additional mode next to the known {m.name!r} ({m.freq_hz:.1f} Hz)"
    else:
        why = "no known mode within 6 %"
    add("structural_mode", {"freq_hz": round(f, 2)},
        why + ("" if not ws else f"; the wheelset bending mode at {ws[0]:.0f} Hz is the alternative"))
    if near_mode:  # a retune of a known mode and a new one differ: keep both, the fit decides
        pass
    return out


def _wheelset_channels(config: ModelConfig, comparisons: Sequence[Comparison]) -> list[str]:
    """Response channels on the wheelset or its axle boxes (the model's sensor table or the name prefix)."""
    try:
        from ..model.assembly import sensor_for
        from ..model.params import model_params

        mp = model_params(config)
        names = {c.channel for cmp in comparisons for c in cmp.channels}
        return sorted(n for n in names if sensor_for(n, mp).body in ("axlebox", "wheelset"))
    except (ImportError, AttributeError, KeyError, VibkitError):
        return []


def _wheelset_confirmed(config: ModelConfig, comparisons: Sequence[Comparison], *,
                        alpha: float = 0.01) -> tuple[bool, str]:
    """Do the wheelset's own sensors (axle box) show an excess at its bending frequencies?

    The wheelset's bending modes move the axle first: their excess must be seen where the wheelset
    is measured. Per axle-box channel and bending frequency ``f_k``, the residual ``d`` (measured over
    max(model, floor), dB) is summarised by its median over ``f_k +- 3 %`` in each speed bin (robust to a line crossing the band); its scatter is
    ``sqrt(2 sigma^2 / n_eff + spread^2)`` (``n_eff`` half the cells: neighbouring Hann bins are
    correlated) and the bins are pooled with Stouffer's Z. Confirmed when the largest Z exceeds
    the one-sided normal quantile of ``alpha`` over (channels x modes) tests. Without an axle-box
    channel the test cannot be made and the candidate stands on the ridge alone.
    """
    from scipy import stats

    chans = _wheelset_channels(config, comparisons)
    freqs = wheelset_mode_hz(config)
    if not chans:
        return True, "no axle-box or wheelset channel to check it against"
    best = (-np.inf, "", 0.0)
    for cmp in comparisons:
        for c in cmp.channels:
            if c.channel not in chans:
                continue
            f = c.frequency_hz
            with np.errstate(divide="ignore", invalid="ignore"):
                d = 10 * np.log10(c.measured_f) - 10 * np.log10(np.fmax(c.model_f, c.floor_f))
            for fk in freqs:
                sel = np.abs(f - fk) <= 0.03 * fk
                n_eff = max(1.0, 0.5 * sel.sum())
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    db = np.nanmedian(d[:, sel], axis=1)  # the median: a line crossing the band is not a mode
                sb = np.sqrt(2.0 * c.sigma_db**2 / n_eff + c.level_spread_db**2)
                ok = np.isfinite(db) & (sb > 0)
                if not ok.any():
                    continue
                z = float(np.sum(db[ok] / sb[ok]) / np.sqrt(ok.sum()))
                if z > best[0]:
                    best = (z, f"{c.channel} at {fk:.0f} Hz", float(np.mean(db[ok])))
    n_tests = max(1, len(chans) * len(freqs) * len(comparisons))
    zc = float(stats.norm.isf(alpha / n_tests))
    if not np.isfinite(best[0]):
        return True, "no axle-box cell to check it against"
    ok = best[0] > zc
    return ok, (f"the axle box confirms it: {best[2]:+.1f} dB over the model at {best[1]} (Z {best[0]:.1f} > {zc:.2f})"
                if ok else f"the axle box does not (best {best[1]}: Z {best[0]:.1f} <= {zc:.2f})")


def line_prominence(comp: MismatchComponent, comparisons: Sequence[Comparison]) -> tuple[float, float] | None:
    """(prominence dB, one cell's sigma dB) of the measured order spectrum at an order component.

    Prominence: the measured level at the component's order (max over +-1 bin, the Hann main lobe) over
    the median of a ring of 7 bins each side beyond the main lobe and the tolerated order drift,
    averaged over the component's channels and the speed bins that observe it. An order-locked
    excitation is a line in the order map (tens of dB on the recordings of recordings/); a resonance
    or a broadband level error read at one speed is as wide there as in frequency (under 1 dB).
    """
    proms: list[float] = []
    sigs: list[float] = []
    for cmp in comparisons:
        for c in cmp.channels:
            if c.channel not in comp.channels or c.orders.size < 3:
                continue
            step = float(c.orders[1] - c.orders[0])
            i = int(np.argmin(np.abs(c.orders - comp.order)))
            r0 = max(3, math.ceil(c.drift_rel * comp.order / step) + 3)
            ring = [j for j in (*range(i - r0 - 6, i - r0 + 1), *range(i + r0, i + r0 + 7)) if 0 <= j < c.orders.size]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                pk = np.nanmax(c.measured_o[:, max(0, i - 1): i + 2], axis=1)
                rg = np.nanmedian(c.measured_o[:, ring], axis=1)
            ok = np.isfinite(pk) & np.isfinite(rg) & (rg > 0) & (pk > 0)
            proms.extend((10 * np.log10(pk[ok] / rg[ok])).tolist())
            sigs.extend(np.asarray(c.sigma_db_o)[ok].tolist())
    if not proms:
        return None
    return float(np.mean(proms)), float(np.median(sigs))


def _separable(comp: MismatchComponent, comparisons: Sequence[Comparison]) -> bool:
    """Does the speed span move an order-locked ridge by >= 2 frequency cells (so order and fixed differ)?"""
    v_lo, v_hi = comp.speed_kmh
    move = comp.frequency_hz * (v_hi - v_lo) / max(0.5 * (v_hi + v_lo), 1e-9)
    return move >= 2.0 * _df(comparisons)


def known_mode_at(config: ModelConfig, freq_hz: float, comparisons: Sequence[Comparison], *,
                  damping_ratio: float = 0.0) -> ModeSpec | None:
    """The config's mode nearest `freq_hz` if `freq_hz` lies within its half-power bandwidth (``2 zeta f``, at
    least 2 bins, at most the 6 % of a near mode) of it, or if it lies inside the half-power band
    ``freq_hz (1 +- damping_ratio)`` of a resonance at `freq_hz` (a broad fitted mode that covers a known one).

    An excess there is a level or damping mismatch of that mode, and a new mode fitted there duplicates
    it (two resonances whose bands overlap that much cannot be told apart by their spectrum). With a
    flexible wheelset its bending modes are modes of the model too.
    """
    df = _df(comparisons)
    bending = model_wheelset_modes(config) if config.structure.wheelset_flexible else ()
    modes = (*config.modes, *(ModeSpec(str(m.name), float(m.freq_hz), float(m.damping_ratio)) for m in bending))

    def inside(m: ModeSpec) -> bool:
        d = abs(m.freq_hz - freq_hz)
        return (_near_mode(m, freq_hz) and d <= max(2.0 * m.damping_ratio * m.freq_hz, 2.0 * df)) or (
            d <= damping_ratio * freq_hz)

    near = [m for m in modes if inside(m)]
    return min(near, key=lambda m: abs(m.freq_hz - freq_hz)) if near else None


def _near_mode(m: ModeSpec, freq_hz: float) -> bool:
    return abs(m.freq_hz - freq_hz) <= max(NEAR_MODE_REL * m.freq_hz, 10.0)


def _df(comparisons: Sequence[Comparison]) -> float:
    for cmp in comparisons:
        for c in cmp.channels:
            return float(c.frequency_hz[1] - c.frequency_hz[0])
    return 5.0



def peak_hz(c_list: Sequence, f_lo: float, f_hi: float, which: str) -> float | None:
    """Frequency of the maximum of the channel-averaged dB spectrum (mean over speed bins) within [f_lo, f_hi]."""
    rows = []
    f = None
    for c in c_list:
        f = c.frequency_hz
        sel = (f >= f_lo) & (f <= f_hi)
        with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            rows.append(10 * np.log10(np.nanmean(getattr(c, which)[:, sel], axis=0)))
    if not rows or f is None:
        return None
    mean = np.nanmean(np.vstack(rows), axis=0)
    if not np.isfinite(mean).any():
        return None
    return float(f[(f >= f_lo) & (f <= f_hi)][int(np.nanargmax(mean))])


def torque_candidates(config: ModelConfig, comparisons: Sequence[Comparison], *,
                      modelled_too: bool = False) -> list[Candidate]:
    """`torque_dependent_stiffness` from recordings at different mean torques (needs two or more).

    For every known mode, the measured resonance peak near it (+-10 %, channel-averaged spectrum) is
    located in each recording; when it moves with torque by at least two frequency cells more than
    the model's does, the stiffness depends on torque (a fixed mode cannot move).
    """
    if config.structure.torque_dependent_stiffness and not modelled_too:
        return []  # (``modelled_too``: is the shift still unexplained with the term in the model?)
    runs = [c for c in comparisons if c.mean_torque_nm is not None]
    if len({round(c.mean_torque_nm, -1) for c in runs}) < 2:
        return []
    runs = sorted(runs, key=lambda c: c.mean_torque_nm)
    lo, hi = runs[0], runs[-1]
    df = _df(comparisons)
    best = None
    for m in config.modes:
        band = (0.9 * m.freq_hz, 1.1 * m.freq_hz)
        pm = [peak_hz(r.channels, *band, "measured_f") for r in (lo, hi)]
        ps = [peak_hz(r.channels, *band, "model_f") for r in (lo, hi)]
        if None in pm or None in ps:
            continue
        shift_m, shift_s = pm[1] - pm[0], ps[1] - ps[0]
        if abs(shift_m) >= 2 * df and abs(shift_m - shift_s) >= 2 * df and (best is None or abs(shift_m) > abs(best[1])):
            best = (m, shift_m, shift_s, pm, ps)
    if best is None:
        return []
    m, shift_m, shift_s, pm, ps = best
    comp = MismatchComponent(
        kind="frequency", sign="excess", order=float("nan"), frequency_hz=float(0.5 * (pm[0] + pm[1])), z=float("nan"),
        z_other=float("nan"), excess_db=0.0, peak_db=0.0, speed_kmh=(float(lo.speed.speed_kmh.min()),
                                                                    float(hi.speed.speed_kmh.max())),
        n_bins=0, n_observed=0, model_above_floor_db=float("nan"),
        channels=tuple(c.channel for c in lo.channels), source=f"{lo.source} + {hi.source}",
        # its cells: the band that holds the resonance in every run (both peaks and two cells beyond)
        width_hz=float(abs(pm[1] - pm[0]) + 4 * df))
    ev = (f"the resonance next to the known mode {m.name!r} ({m.freq_hz:.0f} Hz) sits at {pm[0]:.0f} Hz at "
          f"{lo.mean_torque_nm:.0f} N*m ({lo.source}) and at {pm[1]:.0f} Hz at {hi.mean_torque_nm:.0f} N*m ({hi.source}): "
          f"it moves {shift_m:+.0f} Hz with torque while the model's moves {shift_s:+.0f} Hz; a fixed mode cannot move, "
          "a mesh/bearing stiffness that grows with load can: torque_dependent_stiffness")
    return [Candidate("torque_dependent_stiffness",
                      {"mode": m.name, "peaks_hz": {f"{lo.mean_torque_nm:.0f}_nm": pm[0], f"{hi.mean_torque_nm:.0f}_nm": pm[1]},
                       # (torque, measured peak) per run: what the mode's mesh share is fitted to
                       "runs": [(float(lo.mean_torque_nm), pm[0]), (float(hi.mean_torque_nm), pm[1])]},
                      ev, comp, 0)]
