"""Add a named physics term to the model config and estimate its parameters.

Amplitude-like parameters (polygon depth, eccentricity index, torque-ripple fraction, mesh
amplitude, mode participation) enter the response linearly, so their least-squares value in the
power domain follows from one trial simulation: with the model's power ``P0`` without the term,
``P1`` with it at the trial value ``a0`` and the measured ``Pm`` at the component's cells,
``a = a0 sqrt(median((Pm - P0) / (P1 - P0)))`` (the median makes it robust to cells where other
terms dominate). The result is simulated again and kept only when the misfit falls. A mode's
frequency and damping come from a least-squares fit of the single-degree-of-freedom power response
``A / ((1 - r^2)^2 + (2 zeta r)^2)``, ``r = f / f_n``, to the measured excess over the model around the
ridge (scipy.optimize.curve_fit). The flexible wheelset keeps its FE frequencies; each bending mode's
damping (the same curve fit) and modal mass (the amplitude ratio above, ``m <- m0 / sqrt(r)``) are
estimated and written to ``[model] wheelset_modes``. The other switches (contact law, torque-dependent
stiffness, rail irregularity) have nothing to estimate.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize

from ..config import Eccentricity, ModelConfig, ModeSpec
from ..errors import ParameterError
from ..model.simulate import SimulationError
from . import _kernels as K
from .acceptance import delta_bic, n_parameters
from .mismatch import HUMP_MAX_MODEL_OVER_DB, MismatchComponent
from .naming import Candidate, known_mode_at
from .overlay import Comparison
from .terms import (
    DEFAULT_POLYGON_MM,
    SEED002_RIPPLE,
    default_participation,
    model_te1_um,
    model_wheelset_modes,
)

__all__ = ["FitResult", "apply_term", "fit_mode_shape"]

log = logging.getLogger(__name__)
ZETA_MAX = 0.25  # upper bound of a fitted damping ratio; a fit that runs into it is not a resonance



@dataclass(frozen=True, slots=True, eq=False)
class FitResult:
    """A candidate term fitted: the config with it, its parameters, the comparisons and misfit with it."""

    candidate: Candidate
    config: ModelConfig
    parameters: dict[str, Any]
    comparisons: tuple[Comparison, ...]
    misfit: float
    n_simulations: int
    rejected: str = ""  # why the fit cannot be the term whatever its misfit (then misfit is inf)


def apply_term(config: ModelConfig, cand: Candidate, value: float | None = None,
               mode: tuple[float, float] | None = None,
               participation: Mapping[str, float] | None = None) -> tuple[ModelConfig, dict[str, Any]]:
    """`config` with the candidate's term switched on at `value` (its amplitude-like parameter).

    For ``structural_mode``: `mode` = (freq_hz, damping_ratio) and `participation` per response channel.
    """
    p = dict(cand.parameters)
    ex = config.excitations
    ph = cand.physics
    if ph == "wheel_polygonization":
        # one wheel, one term: every polygon order the candidate names, each with its amplitude (`value`: one
        # for all, or one per order)
        orders = [int(o) for o in p["orders"]]
        if value is None:
            new_amps = [DEFAULT_POLYGON_MM] * len(orders)
        elif np.ndim(value) == 0:
            new_amps = [float(value)] * len(orders)
        else:
            new_amps = [float(v) for v in value]
        amps = ex.polygon_amplitudes_mm
        if amps is None and ex.polygon_orders:
            amps = (DEFAULT_POLYGON_MM,) * len(ex.polygon_orders)
        phases = ex.polygon_phases_rad
        cfg = config.with_excitations(
            polygon_orders=(*ex.polygon_orders, *orders), polygon_amplitudes_mm=(*(amps or ()), *new_amps),
            polygon_phases_rad=None if phases is None else (*phases, *([0.0] * len(orders))))
        return cfg, {"orders": orders, "amplitudes_mm": [round(a, 5) for a in new_amps]}
    if ph == "gear_eccentricity":
        am = float(min(value if value is not None else 0.1, 0.9))
        ecc = (*tuple(e for e in ex.eccentricity if e.shaft != p["shaft"]), Eccentricity(p["shaft"], am=am, pm=0.0))
        return config.with_excitations(eccentricity=ecc), {"shaft": p["shaft"], "am": round(am, 4), "pm": 0.0,
                                                         "sideband_of_harmonic": p.get("harmonic")}
    if ph == "mesh_harmonics":
        h = int(p["harmonics"][0])
        amps = ex.mesh_amplitudes
        te1 = model_te1_um(config)
        if amps is None:
            amps = tuple(te1 / k**2 for k in ex.mesh_harmonics)
        a = float(value if value is not None else te1 / h**2)
        cfg = config.with_excitations(mesh_harmonics=(*ex.mesh_harmonics, h), mesh_amplitudes=(*amps, a))
        return cfg, {"harmonics": [h], "amplitudes_um": [round(a, 5)]}
    if ph == "motor_torque_ripple":
        n = int(p["harmonic"])
        fr = ex.torque_ripple_fractions
        if fr is None:
            fr = tuple(SEED002_RIPPLE.get(k, 0.01) for k in ex.torque_ripple_harmonics)
        a = float(min(value if value is not None else SEED002_RIPPLE.get(n, 0.02), 0.5))
        cfg = config.with_excitations(torque_ripple_harmonics=(*ex.torque_ripple_harmonics, n),
                                      torque_ripple_fractions=(*fr, a))
        slip = float(p.get("motor_slip", config.drivetrain.motor_slip))
        if slip != config.drivetrain.motor_slip:
            cfg = cfg.replace(drivetrain=dataclasses.replace(cfg.drivetrain, motor_slip=slip))
        return cfg, {"harmonic": n, "fraction": round(a, 5), "motor_slip": slip}
    if ph == "contact_loss":
        n0 = int(p["polygon_order"])
        amps = list(ex.polygon_amplitudes_mm or (DEFAULT_POLYGON_MM,) * len(ex.polygon_orders))
        if value is not None:
            amps[ex.polygon_orders.index(n0)] = float(value)
        cfg = config.with_excitations(contact="hertz", polygon_amplitudes_mm=tuple(amps))
        return cfg, {"contact": "hertz", "polygon_order": n0,
                     "polygon_amplitude_mm": round(amps[ex.polygon_orders.index(n0)], 5)}
    if ph == "wheelset_flexibility":
        cfg = config.with_structure(wheelset_flexible=True)
        out_w: dict[str, Any] = {"wheelset_flexible": True, "near_hz": p.get("near_hz")}
        if p.get("wheelset_frame"):  # the bending modes turning with the wheel (docs/model.md): the even sidebands
            cfg = cfg.replace(model={**dict(cfg.model), "wheelset_frame": str(p["wheelset_frame"])})
            out_w = {"wheelset_flexible": True, "wheelset_frame": str(p["wheelset_frame"]),
                     "sidebands": list(p.get("sidebands") or ())}
        return cfg, out_w
    if ph == "torque_dependent_stiffness":
        cfg = config.with_structure(torque_dependent_stiffness=True)
        out: dict[str, Any] = {"torque_dependent_stiffness": True, "peaks_hz": p.get("peaks_hz")}
        fitted = mesh_share_fit(config, p) if p.get("mode") and p.get("runs") else None
        if fitted is not None:
            f_ref, share = fitted
            modes = tuple(dataclasses.replace(m, freq_hz=round(f_ref, 2), mesh_share=round(share, 4))
                          if m.name == p["mode"] else m for m in cfg.modes)
            cfg = cfg.replace(modes=modes)
            out |= {"mode": p["mode"], "freq_hz": round(f_ref, 2), "mesh_share": round(share, 4)}
        return cfg, out
    if ph == "track_irregularity":
        return config.with_excitations(rail_irregularity=True), {"rail_irregularity": True}
    if ph == "structural_mode":
        fn, zeta = mode if mode is not None else (float(p["freq_hz"]), 0.02)
        replaces = p.get("replaces")
        modes = list(config.modes)
        if replaces:  # retune a known mode: frequency and damping; its participation stays
            i = next(i for i, m in enumerate(modes) if m.name == replaces)
            modes[i] = dataclasses.replace(modes[i], freq_hz=round(fn, 2), damping_ratio=round(zeta, 4))
            name = replaces
            part = dict(modes[i].participation)
        else:
            name = f"fitted-{round(fn)}hz"
            part = {ch: round(float(v), 4) for ch, v in (participation or {}).items()}
            if not part:
                part = {ch: 1.0 for ch in config.channels.response}
            modes.append(ModeSpec(name, round(fn, 2), round(zeta, 4), part))
        return config.replace(modes=tuple(modes)), {"freq_hz": round(fn, 2), "damping_ratio": round(zeta, 4),
                                                    "name": name, **({"replaces": replaces} if replaces else {}),
                                                    **({"participation": part} if part else {})}
    raise ValueError(f"no term for physics {ph!r}")


def mesh_share_fit(config: ModelConfig, p: Mapping[str, Any]) -> tuple[float, float] | None:
    """(freq_hz at the reference torque, mesh_share) of mode ``p["mode"]`` from its peaks at several torques.

    ``p["runs"]`` holds (mean torque, measured resonance peak) per run; the mode is put at the peaks:
    ``f^2 = a + b k(T)/k(T_ref)`` (k: the seed-003 mesh-stiffness trend) by least squares, ``f_ref^2 =
    a + b`` and ``mesh_share = b / (a + b)`` clipped to [0, 1]. (The model's own peak is no guide: the
    swept line's maximum in its map moves with the transfer path around the mode.) None when the runs
    do not span two torques or the mode is unknown.
    """
    from ..model.params import model_params, torque_stiffness_factor

    mode = next((m for m in config.modes if m.name == p["mode"]), None)
    runs = [(float(r[0]), float(r[1])) for r in p["runs"] if float(r[1]) > 0]
    if mode is None or len({round(t) for t, _ in runs}) < 2:
        return None
    t_ref = float(model_params(config)["reference_torque_nm"])
    k = np.array([float(torque_stiffness_factor(t, t_ref, kind="mesh")) for t, _ in runs])
    f2 = np.array([f**2 for _, f in runs])
    a, b = np.linalg.lstsq(np.column_stack([np.ones_like(k), k]), f2, rcond=None)[0]
    if not a + b > 0:
        return None
    share = float(np.clip(b / (a + b), 0.0, 1.0))
    # with the share clipped, the reference frequency that fits the runs best on its own
    f_ref = float(np.sqrt(np.mean(f2 / (1.0 + share * (k - 1.0)))))
    return f_ref, share


def fit_mode_shape(comp: MismatchComponent, comparisons: Sequence[Comparison],
                   trial: Sequence[Comparison] | None = None) -> tuple[float, float]:
    """Natural frequency (Hz) and damping ratio of the excess around `comp` (least-squares curve fit).

    Without `trial`: the measured excess over the model of `comparisons`; with `trial`: what the
    trial model adds over the model of `comparisons` (to correct for the coupling of the added mode).
    """
    if comp.width_hz > 0:
        return _fit_hump(comp, comparisons, trial)
    f0 = comp.frequency_hz
    prof = _excess_profile(comp, comparisons, trial, *fit_window(comp))
    if prof is None:
        return f0, 0.02
    f, e = prof

    def model(ff: np.ndarray, a: float, fn: float, zeta: float, c: float) -> np.ndarray:
        return a * K.sdof_power(ff, fn, zeta) + c

    f_peak = float(f[int(np.argmax(e))])
    try:
        popt, _ = optimize.curve_fit(model, f, e, p0=(0.0016, f_peak, 0.02, 0.0),
                                     bounds=([0, 0.85 * f0, 0.002, -0.2], [10.0, 1.15 * f0, ZETA_MAX, 0.5]), maxfev=4000)
        fn, zeta = float(popt[1]), float(popt[2])
    except (RuntimeError, ValueError):
        return f_peak, 0.02
    # the frame's Hann window widens a peak by about 1.5 bins: do not report a damping below that resolution
    return fn, max(zeta, 0.5 * float(f[1] - f[0]) / fn)


def _excess_profile(comp: MismatchComponent, comparisons: Sequence[Comparison], trial: Sequence[Comparison] | None,
                    lo: float, hi: float) -> tuple[np.ndarray, np.ndarray] | None:
    """The excess over the model in ``(lo, hi)`` Hz on `comp`'s channels, each normalised to 1, averaged.

    Per channel and speed bin the excess of the measurement (or of the `trial` model) over the model,
    in units of that bin's median model level over the window, the cells where the model has a line
    left out, then the median over the bins: a line crossing the window (a run-up's mesh sweep) is
    thousands of times a resonance's excess in linear power and would otherwise be what is fitted.
    """
    fs_list, ex_list = [], []
    for k, cmp in enumerate(comparisons):
        for c in cmp.channels:
            if c.channel not in comp.channels:
                continue
            f = c.frequency_hz
            sel = (f > lo) & (f < hi)
            top = c.measured_f if trial is None else trial[k].channel(c.channel).model_f
            ps = c.model_f[:, sel]
            with warnings.catch_warnings(), np.errstate(divide="ignore", invalid="ignore"):
                warnings.simplefilter("ignore", RuntimeWarning)
                level = np.nanmedian(ps, axis=1, keepdims=True)
                line = 10 * np.log10(ps / c.floor_f[:, sel]) > HUMP_MAX_MODEL_OVER_DB
                e = np.nanmedian(np.where(line, np.nan, np.clip(top[:, sel] - ps, 0, None) / level), axis=0)
            ok = np.isfinite(e)
            if ok.sum() >= 0.5 * e.size and e[ok].max() > 0:
                e = np.interp(f[sel], f[sel][ok], e[ok])  # a column with a model line in every bin: from its neighbours
                fs_list.append(f[sel])
                ex_list.append(e / e.max())
    if not ex_list:
        return None
    f = fs_list[0]
    return f, np.mean([np.interp(f, ff, ee) for ff, ee in zip(fs_list, ex_list, strict=True)], axis=0)


def fit_window(comp: MismatchComponent) -> tuple[float, float]:
    """The frequencies (Hz) a mode is fitted over: +-20 % of a line's frequency, a hump's +-max(20 %, its width)."""
    f0 = comp.frequency_hz
    half_bw = max(0.2 * f0, comp.width_hz)
    return f0 - half_bw, f0 + half_bw


def resonance_observed(comp: MismatchComponent, comparisons: Sequence[Comparison], freq_hz: float,
                       damping_ratio: float) -> str:
    """Why a fitted mode's shape was not observed ("" when it was).

    A resonance is identified only where its shape is seen: both half-power frequencies ``f_n (1 +- zeta)``
    inside the window the fit read (:func:`fit_window`), one frequency cell in from its edges, so that the
    response is seen to fall on both sides. A fit whose band runs out of the window describes a level slope
    across it — a transfer-path error, which a real model's paths have by 5-20 dB — not a resonance.
    """
    lo, hi = fit_window(comp)
    df = float(np.diff(comparisons[0].channels[0].frequency_hz[:2])[0])
    a, b = freq_hz * (1 - damping_ratio), freq_hz * (1 + damping_ratio)
    if a >= lo + df and b <= hi - df:
        return ""
    return (f"its half-power band {a:.1f}-{b:.1f} Hz (zeta {damping_ratio:.3f}) runs out of the {lo:.1f}-{hi:.1f} Hz "
            "it was fitted over: no resonance shape observed, a level slope")


def _fit_hump(comp: MismatchComponent, comparisons: Sequence[Comparison],
              trial: Sequence[Comparison] | None) -> tuple[float, float]:
    """:func:`fit_mode_shape` for a broad hump: least squares in dB of ``P_top = 10^(c/10) (P_model + A |H|^2 P_ref)``.

    ``P_top`` (the measurement, or the trial model) and ``P_model`` are the speed-medians of their
    5-column running medians over +-20 % of the hump (lines do not steer the fit); one resonance
    (f_n, zeta) is shared by the channels, each with its own amplitude A and level offset c (+-3 dB).
    The fit is in dB so that every frequency of the window counts alike, whatever its level.
    """
    from .mismatch import broadband_level

    f0 = comp.frequency_hz
    lo, hi = fit_window(comp)
    rows = []  # (f, 10 log10 P_top, P_model / P_ref)
    for k, cmp in enumerate(comparisons):
        for c in cmp.channels:
            if c.channel not in comp.channels:
                continue
            f = c.frequency_hz
            sel = (f > lo) & (f < hi)
            top = c.measured_f if trial is None else trial[k].channel(c.channel).model_f
            pt, p0 = broadband_level(top[:, sel]), broadband_level(c.model_f[:, sel])
            ok = np.isfinite(pt) & np.isfinite(p0) & (pt > 0) & (p0 > 0)
            if ok.sum() >= 8:
                ref = float(np.median(p0[ok]))
                rows.append((f[sel][ok], 10 * np.log10(pt[ok] / ref), p0[ok] / ref))
    if not rows:
        return f0, 0.02
    z0 = float(np.clip(comp.width_hz / (2 * f0), 0.005, 0.2))
    n = len(rows)

    def resid(x: np.ndarray) -> np.ndarray:
        fn, zeta = x[0], x[1]
        out = []
        for j, (ff, lt, p0) in enumerate(rows):
            amp, c = 10 ** x[2 + j], x[2 + n + j]
            out.append(lt - c - 10 * np.log10(p0 + amp * K.sdof_power(ff, fn, zeta) * (2 * zeta) ** 2))
        return np.concatenate(out)

    # amplitude A is that of the peak (|H|^2 (2 zeta)^2 = 1 at resonance): start from the hump's own excess
    a0 = math.log10(max(10 ** (comp.excess_db / 10) - 1.0, 0.05))
    x0 = np.array([f0, z0] + [a0] * n + [0.0] * n)
    lo = np.array([0.85 * f0, 0.002] + [-4.0] * n + [-3.0] * n)
    hi = np.array([1.15 * f0, ZETA_MAX] + [3.0] * n + [3.0] * n)
    try:
        sol = optimize.least_squares(resid, np.clip(x0, lo, hi), bounds=(lo, hi), x_scale="jac")
    except (ValueError, np.linalg.LinAlgError):
        return f0, z0
    fn, zeta = float(sol.x[0]), float(sol.x[1])
    df = float(rows[0][0][1] - rows[0][0][0]) if rows[0][0].size > 1 else 0.0
    return fn, max(zeta, 0.5 * df / fn)


CONTACT_TRIAL_PARTICIPATION = 1e-3  # a contact-driven trial mode's participation (x the default direction factor)


def component_ratio(comp: MismatchComponent, before: Sequence[Comparison], trial: Sequence[Comparison]) -> dict[str, float]:
    """Per channel: median over the component's speed bins of (Pm - P0) / (P1 - P0) at its location."""
    out: dict[str, list[float]] = {}
    for b, t in zip(before, trial, strict=True):
        for cb in b.channels:  # every channel where the trial term adds power (not only where the ridge was significant)
            ct = t.channel(cb.channel)
            if comp.kind == "order":
                i = int(np.argmin(np.abs(cb.orders - comp.order)))
                w = 2
                pm = np.nanmax(cb.measured_o[:, max(0, i - w): i + w + 1], axis=1)
                p0 = np.nanmax(cb.model_o[:, max(0, i - w): i + w + 1], axis=1)
                p1 = np.nanmax(ct.model_o[:, max(0, i - w): i + w + 1], axis=1)
                fl = cb.floor_o[:, i]
            elif comp.width_hz > 0:  # a hump: its excess broadband power over the trial's, summed over its band
                r_h = _hump_ratio(comp, cb, ct)
                if r_h is not None:
                    out.setdefault(cb.channel, []).append(r_h)
                continue
            else:
                i = int(np.argmin(np.abs(cb.frequency_hz - comp.frequency_hz)))
                w = 1
                pm = np.nanmax(cb.measured_f[:, max(0, i - w): i + w + 1], axis=1)
                p0 = np.nanmax(cb.model_f[:, max(0, i - w): i + w + 1], axis=1)
                p1 = np.nanmax(ct.model_f[:, max(0, i - w): i + w + 1], axis=1)
                fl = cb.floor_f[:, i]
            with np.errstate(invalid="ignore", divide="ignore"):
                ok = np.isfinite(pm) & np.isfinite(p1) & (p1 > p0) & (pm > fl)
                r = (pm[ok] - np.fmax(p0[ok], fl[ok] * 0)) / (p1[ok] - p0[ok])
            r = r[np.isfinite(r) & (r > 0)]
            if r.size:
                out.setdefault(cb.channel, []).extend(r.tolist())
    return {k: float(np.median(v)) for k, v in out.items()}


def _hump_ratio(comp: MismatchComponent, before: Any, trial: Any) -> float | None:
    """(P_meas - P_0) / (P_trial - P_0) summed over the hump's half-power band (line-free broadband levels)."""
    from .mismatch import broadband_level

    f = before.frequency_hz
    sel = np.abs(f - comp.frequency_hz) <= max(0.5 * comp.width_hz, 2.0 * float(f[1] - f[0]))
    pm, p0, p1 = (broadband_level(x[:, sel]) for x in (before.measured_f, before.model_f, trial.model_f))
    ex = float(np.nansum(np.clip(pm - p0, 0, None)))
    add = float(np.nansum(np.clip(p1 - p0, 0, None)))
    return ex / add if add > 0 and ex > 0 else None


def fit_candidate(cand: Candidate, config: ModelConfig, recordings: Sequence[Any], before: Sequence[Comparison],
                  run: Callable[[ModelConfig], tuple[tuple[Comparison, ...], float, int]]) -> FitResult:
    """Fit `cand` on top of `config`; `run(cfg)` simulates every recording and returns (comparisons, misfit, n_sims)."""
    comp = cand.component
    ph = cand.physics
    n_sims = 0
    mode = None
    rejected = ""
    from .crossing import is_crossing

    shape_of = fit_mode_shape
    if is_crossing(comp):  # docs 3d: fn and zeta where the crossing says (speed bins average a crossing away)
        def shape_of(c: MismatchComponent, *_: object) -> tuple[float, float]:
            return float(c.frequency_hz), float(getattr(c, "damping_ratio", 0.0) or c.width_hz / (2 * c.frequency_hz))
    if ph == "structural_mode":
        mode = shape_of(comp, before)
        if mode[1] >= 0.9 * ZETA_MAX:
            raise ParameterError(f"the excess at {comp.frequency_hz:.1f} Hz fits no resonance (damping ratio "
                                 f"{mode[1]:.2f} at the fit's bound {ZETA_MAX})")
    if ph == "structural_mode" and not cand.parameters.get("replaces"):
        part0 = {ch: default_participation(config, ch) for ch in config.channels.response}
        for ch in comp.channels:  # seen where the model's default is 0: a small trial participation, scaled below
            if part0.get(ch, 0.0) == 0.0:
                part0[ch] = 0.1
        cfg1, par1 = apply_term(config, cand, None, mode, part0)
        cmp1, mis1, n = run(cfg1)
        n_sims += n
        best = (cfg1, par1, cmp1, mis1)
        ratios = component_ratio(comp, before, cmp1)

        if ratios and float(np.median(list(ratios.values()))) > 10.0:
            # the trial added too little to show its own shape (e.g. a transfer path the model gets 20-30 dB
            # low): bring its level to the measured one first, then read its shape
            part0 = _scaled(part0, ratios)
            cfg1, par1 = apply_term(config, cand, None, mode, part0)
            cmp1, mis1b, n = run(cfg1)
            n_sims += n
            if mis1b <= best[3]:
                best = (cfg1, par1, cmp1, mis1b)
            ratios = component_ratio(comp, before, cmp1)
        # the added mode couples with the drivetrain: correct frequency and damping by what it added in the trial
        fn_sim, z_sim = shape_of(comp, before, cmp1)
        if abs(fn_sim / mode[0] - 1.0) <= 0.1 and 0.002 < z_sim < ZETA_MAX:
            fn2 = mode[0] * mode[0] / fn_sim
            z2 = float(np.clip(mode[1] * mode[1] / z_sim, 0.002, ZETA_MAX))
        else:  # the trial's own shape could not be read: no coupling correction
            fn2, z2 = mode
        part = _scaled(part0, ratios)
        cfg2, par2 = apply_term(config, cand, None, (fn2, z2), part)
        cmp2, mis2, n = run(cfg2)
        n_sims += n
        if mis2 <= best[3]:
            best = (cfg2, par2, cmp2, mis2)
        cfg, par, cmps, mis = best

        k = n_parameters("structural_mode", par)
        coupled_fits = delta_bic(comp, before, cmps, k) > 0 and mis < float(np.mean([c.misfit for c in before]))
        column = comp.width_hz == 0 and cand.rank == 0 and not coupled_fits
        if column or set(comp.channels) <= {t.channel for t in config.transfer}:
            # the mode may be a housing mode the rail excites and the mesh hardly does (a mesh-driven one rings
            # where a run-up's mesh sweeps through it): the same resonance driven by the wheel-rail force alone
            # ([[modes]] drive = "contact"); the variant that explains the component's own cells (by the acceptance
            # rule's information criterion), else the lower misfit, is the candidate's fit. For a column when the mode is the naming
            # rule's first hypothesis and the mesh-coupled mode does not fit it (the variant costs 3-4
            # simulations); for a broad hump only where the rail paths were calibrated on a reference run:
            # otherwise the model's rail-driven broadband is 10-30 dB off, and a contact-driven hump fills that
            # anywhere (on the controls it lowered the misfit by 8-11 % with nothing missing), while a column
            # stands out of the broadband by itself
            alt = _contact_driven(config, cand, mode, comp, before, run)
            n_sims += alt[4]
            explains = [delta_bic(comp, before, c, k) > 0 for c in (cmps, alt[2])]
            if (explains[1] and not explains[0]) or (explains[1] == explains[0] and alt[3] < mis):
                cfg, par, cmps, mis = alt[:4]
        known = None if cand.parameters.get("replaces") else known_mode_at(
            config, float(par["freq_hz"]), before, damping_ratio=float(par["damping_ratio"]))
        if known is not None:
            # the fit moved the new mode into a known mode's band, or made it so broad that it covers one: what it
            # fits is that mode's level or damping
            rejected = (f"fitted at {float(par['freq_hz']):.1f} Hz, zeta {float(par['damping_ratio']):.3f}, over the "
                        f"band of the known mode {known.name!r}")
            log.info("structural_mode %s (%.1f Hz): a level mismatch of that mode", rejected, known.freq_hz)
            mis = math.inf
        elif why := resonance_observed(comp, before, float(par["freq_hz"]), float(par["damping_ratio"])):
            # both sides of the resonance must be seen, as the structure stage requires of a line or resonance
            log.info("structural_mode at %.1f Hz: %s", comp.frequency_hz, why)
            rejected, mis = why, math.inf
        elif float(par["damping_ratio"]) >= 0.9 * ZETA_MAX:
            # the fit ran into its damping bound: the excess has no resonance shape (a broad level error), so
            # the candidate cannot win whatever the misfit says
            log.info("structural_mode at %.1f Hz: damping ratio %.2f at the fit's bound: not a resonance",
                     comp.frequency_hz, float(par["damping_ratio"]))
            rejected, mis = "no resonance shape", math.inf
    elif ph == "wheel_polygonization":
        # the amplitude of each order from its own least-squares level ratio (median channel, and the channel
        # asking least); the refit decides
        cfg1, par1 = apply_term(config, cand, None, mode)
        cmp1, mis1, n = run(cfg1)
        n_sims += n
        best = (cfg1, par1, cmp1, mis1)
        a0 = [float(a) for a in par1["amplitudes_mm"]]
        ratios = [component_ratio(dataclasses.replace(comp, order=float(o)), before, cmp1) for o in par1["orders"]]
        tried: list[list[float]] = []
        for pick in (np.median, np.min):
            amps = [a * math.sqrt(min(max(float(pick(list(r.values()))), 1e-4), 1e4)) if r else a
                    for a, r in zip(a0, ratios, strict=True)]
            if all(abs(math.log(max(a1, 1e-12) / a)) <= 0.05 for a1, a in zip(amps, a0, strict=True)) or amps in tried:
                continue
            tried.append(amps)
            cfg2, par2 = apply_term(config, cand, amps, mode)
            cmp2, mis2, n = run(cfg2)
            n_sims += n
            if mis2 <= best[3]:
                best = (cfg2, par2, cmp2, mis2)
        cfg, par, cmps, mis = best
    elif ph in ("gear_eccentricity", "motor_torque_ripple", "mesh_harmonics"):
        cfg1, par1 = apply_term(config, cand, None, mode)
        cmp1, mis1, n = run(cfg1)
        n_sims += n
        a0 = _current_value(cand, cfg1)
        ratios = component_ratio(comp, before, cmp1)
        best = (cfg1, par1, cmp1, mis1)
        if ratios and a0 is not None:
            # least-squares value from the median channel, and from the channel asking least (a channel whose
            # transfer path the model gets wrong must not inflate the term on the others); the refit decides
            for r in sorted({float(np.median(list(ratios.values()))), float(min(ratios.values()))}):
                a1 = a0 * math.sqrt(min(max(r, 1e-4), 1e4))
                if ph == "gear_eccentricity":
                    a1 = min(a1, 0.9)
                if ph == "motor_torque_ripple":
                    a1 = min(a1, 0.5)
                if abs(math.log(max(a1, 1e-12) / a0)) <= 0.05:
                    continue
                cfg2, par2 = apply_term(config, cand, a1, mode)
                cmp2, mis2, n = run(cfg2)
                n_sims += n
                if mis2 <= best[3]:  # the least-squares value, unless it fits worse
                    best = (cfg2, par2, cmp2, mis2)
        cfg, par, cmps, mis = best
    elif ph == "contact_loss":
        # the law is switched to Hertz; the depth of the polygon it acts on is rescaled to the measured fundamental
        cfg1, par1 = apply_term(config, cand, None, mode)
        cmp1, mis1, n = run(cfg1)
        n_sims += n
        best = (cfg1, par1, cmp1, mis1)
        n0 = int(cand.parameters["polygon_order"])
        a0 = float(par1["polygon_amplitude_mm"])
        r = level_ratio(n0, comp.channels, cmp1)
        if r is not None and abs(math.log(r)) > 0.1:
            cfg2, par2 = apply_term(config, cand, a0 * math.sqrt(r), mode)
            cmp2, mis2, n = run(cfg2)
            n_sims += n
            if mis2 <= mis1:
                best = (cfg2, par2, cmp2, mis2)
        cfg, par, cmps, mis = best
    elif ph == "wheelset_flexibility":
        cfg, par, cmps, mis, n_sims = _fit_wheelset(cand, config, before, run)
    else:
        cfg, par = apply_term(config, cand, None, mode)
        cmps, mis, n = run(cfg)
        n_sims += n
    return FitResult(cand, cfg, par, cmps, mis, n_sims, rejected)


def _scaled(part: Mapping[str, float], ratios: Mapping[str, float], digits: int = 4) -> dict[str, float]:
    """Participations scaled by the least-squares power ratio per channel (the median ratio where a channel has
    none; 0 stays 0 unless the channel has its own ratio), at most +-40 dB."""
    r_all = float(np.median(list(ratios.values()))) if ratios else 1.0
    return {ch: round(p0 * math.sqrt(min(max(ratios.get(ch, r_all), 1e-4), 1e4)), digits) if ch in ratios or p0 else 0.0
            for ch, p0 in part.items()}


def _contact_driven(config: ModelConfig, cand: Candidate, mode: tuple[float, float], comp: MismatchComponent,
                    before: Sequence[Comparison], run: Callable[[ModelConfig], tuple[tuple[Comparison, ...], float, int]]
                    ) -> tuple[ModelConfig, dict[str, Any], tuple[Comparison, ...], float, int]:
    """The structural_mode candidate as a mode driven by the wheel-rail force: (config, parameters, comparisons, misfit, n_sims).

    A trial at a small participation reads the level (component ratio), then the participation at each
    channel, sign included, is fitted on the channel's misfit as the level refit does
    (:func:`vibkit.compare.calibrate.fit_participations`).
    """
    from .calibrate import fit_participations, participations

    def with_mode(part: Mapping[str, float]) -> ModelConfig:
        cfg, _ = apply_term(config, cand, None, mode, part)
        return cfg.replace(modes=(*cfg.modes[:-1], dataclasses.replace(cfg.modes[-1], drive="contact")))

    part = {ch: CONTACT_TRIAL_PARTICIPATION * default_participation(config, ch) for ch in config.channels.response}
    for ch in comp.channels:
        part[ch] = part[ch] or 0.1 * CONTACT_TRIAL_PARTICIPATION
    cfg = with_mode(part)
    cmps, mis, n_sims = run(cfg)
    ratios = component_ratio(comp, before, cmps)
    if ratios:
        part = _scaled(part, ratios, digits=7)
        cfg2 = with_mode(part)
        cmp2, mis2, n = run(cfg2)
        n_sims += n
        if mis2 <= mis:
            cfg, cmps, mis = cfg2, cmp2, mis2
    j = len(cfg.modes) - 1
    cfg3, step, n = fit_participations(cfg, cmps, run, participations(cfg, list(cfg.channels.response)), only=[j])
    n_sims += n
    if step:
        cmp3, mis3, n = run(cfg3)
        n_sims += n
        if mis3 < mis:
            cfg, cmps, mis = cfg3, cmp3, mis3
    m = cfg.modes[j]
    par = {"freq_hz": m.freq_hz, "damping_ratio": m.damping_ratio, "name": m.name, "drive": "contact",
           "participation": dict(m.participation)}
    return cfg, par, cmps, mis, n_sims


def _wheelset_modes(config: ModelConfig) -> list[dict[str, Any]]:
    """The model's wheelset bending modes as ``[model] wheelset_modes`` tables (seed 000 FE by default)."""
    return [{f.name: getattr(m, f.name) for f in dataclasses.fields(m)} for m in model_wheelset_modes(config)]


def _at(comp: MismatchComponent, freq_hz: float) -> MismatchComponent:
    """A fixed-frequency copy of `comp` at `freq_hz`, on every channel (to fit one wheelset mode)."""
    return dataclasses.replace(comp, kind="frequency", frequency_hz=float(freq_hz))


BOX_SCALES = (0.3, 0.1)  # trial scales of the bending modes' axle-box amplitudes (half a decade apart)


def _fit_wheelset(cand: Candidate, config: ModelConfig, before: Sequence[Comparison],
                  run: Callable[[ModelConfig], tuple[tuple[Comparison, ...], float, int]]):
    """Switch the flexible wheelset on and fit each bending mode's damping and modal mass.

    The FE frequencies are kept (the ridge only says where the excess is). Per mode, the damping
    comes from the single-degree-of-freedom fit of the measured excess over the rigid model around
    the mode's frequency (as for a structural mode, corrected by what the trial added), and the
    modal mass from the least-squares amplitude ratio at the mode's cells, ``m <- m0 / sqrt(r)``
    (the response amplitude goes as 1/m), then a line search over the shapes' axle-box amplitudes
    (``BOX_SCALES``; the FE value is the upper bound). Every stage is simulated; the lowest misfit is
    kept (``box_scale`` is reported when a scaled shape wins).
    """
    comp = cand.component
    chans = tuple(c.channel for c in before[0].channels)
    cfg1, par1 = apply_term(config, cand)
    cmp1, mis1, n_sims = run(cfg1)
    best = (cfg1, par1, cmp1, mis1)
    modes = _wheelset_modes(config)
    if not modes:
        return (*best, n_sims)
    comp_all = dataclasses.replace(comp, channels=chans)
    fitted = []
    for m in modes:
        c_k = _at(comp_all, m["freq_hz"])
        fn_m, z_m = fit_mode_shape(c_k, before)  # the measured excess over the rigid model
        _fn_s, z_s = fit_mode_shape(c_k, before, cmp1)  # what the trial (default damping) added
        z = float(m["damping_ratio"]) * z_m / max(z_s, 1e-6) if abs(fn_m / m["freq_hz"] - 1) <= 0.04 else float(m["damping_ratio"])
        fitted.append({**m, "damping_ratio": round(float(np.clip(z, 0.005, 0.2)), 4)})

    def with_modes(ms: list[dict[str, Any]]) -> tuple[ModelConfig, dict[str, Any]]:
        cfg = cfg1.replace(model={**dict(cfg1.model), "wheelset_modes": [dict(x) for x in ms]})
        return cfg, {**par1, "modes_hz": [x["freq_hz"] for x in ms], "damping_ratios": [x["damping_ratio"] for x in ms],
                     "modal_masses_kg": [round(x["modal_mass_kg"], 1) for x in ms]}

    def trial(cfg: ModelConfig) -> tuple[tuple[Comparison, ...], float, int]:
        # a stage whose simulation diverges (e.g. the bending modes turning with the wheel at a small fitted modal
        # mass) is skipped: the stages before it stand
        try:
            return run(cfg)
        except SimulationError as exc:
            log.info("wheelset stage skipped: %s", exc)
            return (), math.inf, len(before)

    cfg2, par2 = with_modes(fitted)
    cmp2, mis2, n = trial(cfg2)
    n_sims += n
    if mis2 <= best[3]:
        best = (cfg2, par2, cmp2, mis2)
    scaled = []
    for m in fitted:
        ratios = component_ratio(_at(comp_all, m["freq_hz"]), before, cmp2) if cmp2 else {}
        r = float(np.median(list(ratios.values()))) if ratios else 1.0
        scaled.append({**m, "modal_mass_kg": float(m["modal_mass_kg"]) / math.sqrt(min(max(r, 1e-4), 1e4))})
    cfg3, par3 = with_modes(scaled)
    cmp3, mis3, n = trial(cfg3)
    n_sims += n
    if mis3 <= best[3]:
        best = (cfg3, par3, cmp3, mis3)
        fitted = scaled
    # the FE shapes' amplitudes at the axle boxes are the least certain part (they set how much of the
    # bending reaches the box and couples with it): a one-parameter line search on a log grid, per decade
    # step the misfit decides; the boxes are never scaled up (the FE shape is an upper bound)
    base = fitted
    for box_scale in BOX_SCALES:
        ms = [{**m, **{k: float(m[k]) * box_scale for k in ("left_box", "right_box") if k in m}} for m in base]
        cfg4, par4 = with_modes(ms)
        cmp4, mis4, n = trial(cfg4)
        n_sims += n
        if mis4 < best[3]:
            best = (cfg4, {**par4, "box_scale": box_scale}, cmp4, mis4)
    return (*best, n_sims)


def level_ratio(order: float, channels: Sequence[str], comparisons: Sequence[Comparison]) -> float | None:
    """Median over channels and speed bins of measured / model power at wheel `order` (+-2 bins)."""
    rs = []
    for cmp in comparisons:
        for c in cmp.channels:
            if c.channel not in channels:
                continue
            i = int(np.argmin(np.abs(c.orders - order)))
            sl = slice(max(0, i - 2), i + 3)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                pm, ps = np.nanmax(c.measured_o[:, sl], axis=1), np.nanmax(c.model_o[:, sl], axis=1)
            ok = np.isfinite(pm) & np.isfinite(ps) & (ps > 0)
            if ok.any():
                rs.append(float(np.median(pm[ok] / ps[ok])))
    return float(np.median(rs)) if rs else None


def _current_value(cand: Candidate, cfg: ModelConfig) -> float | None:
    ex = cfg.excitations
    ph = cand.physics
    if ph == "wheel_polygonization":
        return float(ex.polygon_amplitudes_mm[-1]) if ex.polygon_amplitudes_mm else None
    if ph == "gear_eccentricity":
        return float(next(e.am for e in ex.eccentricity if e.shaft == cand.parameters["shaft"]))
    if ph == "motor_torque_ripple":
        return float(ex.torque_ripple_fractions[-1]) if ex.torque_ripple_fractions else None
    if ph == "mesh_harmonics":
        return float(ex.mesh_amplitudes[-1]) if ex.mesh_amplitudes else None
    return None
