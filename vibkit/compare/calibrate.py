"""Refit the levels of the terms the model has: line amplitudes and mode participation per channel.

A model written from drawings and seed values gets the *level* of what it contains wrong by 10-20 dB
(a transmission-error amplitude, an unbalance force, how strongly a housing mode shows at a given
sensor), and those level mismatches dominate the misfit. :func:`vibkit.compare.diagnose` first judges
the missing physics on the model as given (so that a level fit cannot absorb an effect), then refits
the levels of every term, known and added, with this step. It never adds a term, moves a frequency
or changes a damping. Each iteration has two steps, each simulated and compared:

- **lines** the config lists (``mesh_harmonics``, ``pinion_orders``, ``polygon_orders``,
  ``torque_ripple_harmonics``): ``a <- a sqrt(r)``, with ``r`` the median measured / model power over
  the line's order column (+-1 order bin) in every channel and speed bin where the measurement stands
  above its floor or the model's line above the measured floor (there the floor bounds the line: a
  line the test article lacks is brought down to it). Each line acts linearly on its own cells, so
  the median is its least-squares update in the power domain, robust to other content in a few cells.
- **mode participations** ([[modes]], per channel): fitted on the channel's misfit itself. A
  participation scales only the mode's share of the channel's output, not the dynamics, so one
  simulation per mode (its participations at the compared channels set to 0) gives that share
  exactly, and the maps of any participations follow from the bin-averaged cross-spectra of the
  current output and the shares (:func:`vibkit.compare.overlay.combination`) without simulating or
  framing again. The per-channel gain and floors are re-estimated at every trial as
  :func:`vibkit.compare.compare` does, so the tie of the gain and the participations is resolved by
  the misfit. The objective is the channel's misfit plus the mean squared dB difference of the
  measured and the model's line-free broadband (so that a fit cannot dig an anti-resonance where the
  misfit's floor-referenced cells do not look). The modes share the housing's drive, so a mode's sign
  at a sensor decides how it interferes with its neighbours; the default participations only guess it:
  the magnitudes (Powell, in dB, within +-`MAX_PARTICIPATION_DB` of the starting config's) are fitted
  with the present signs and with the two best other sign patterns, and another pattern wins only
  when it ends `MIN_SIGN_GAIN` (10 %) below the present signs' best.

The calibrated config is kept only when it lowers the misfit, and each change is reported with its
value before and after. The participations it gives are effective values of the built-in model (they
absorb what its transfer paths get wrong), not mode shapes: read them as such.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import ModelConfig
from .overlay import Comparison

__all__ = ["Calibration", "calibrate"]

MIN_CHANGE_DB = 1.0  # a level within 1 dB of the measurement is left alone
MAX_RATIO = 1e3  # at most 30 dB per iteration
MIN_SIGN_GAIN = 0.1  # another sign pattern must end 10 % below the present signs' best objective
MAX_PARTICIPATION_DB = 20.0  # a participation's magnitude stays within +-20 dB of the starting config's

Run = Callable[[ModelConfig], tuple[tuple[Comparison, ...], float, int]]


@dataclass(frozen=True, slots=True, eq=False)
class Calibration:
    """The config with its known terms' levels fitted, and what changed."""

    config: ModelConfig
    comparisons: tuple[Comparison, ...]
    misfit: float
    changes: tuple[dict[str, Any], ...]  # {"parameter", "before", "after", "ratio_db" (of magnitudes), "sign_changed"}
    n_simulations: int

    def to_json(self) -> dict[str, Any]:
        return {"misfit": self.misfit, "changes": [dict(c) for c in self.changes]}


def calibrate(config: ModelConfig, before: Sequence[Comparison],
              run: Run, *,
              iterations: int = 2, misfit: float | None = None) -> Calibration:
    """Fit the amplitude-like parameters of the terms `config` already has (see the module docstring).

    `run(cfg)` simulates and compares every recording: ``(comparisons, misfit, n_simulations)``;
    `misfit` is that of `before` (default: the mean of the comparisons' misfits).
    Returns the input unchanged (no changes, its misfit) when nothing needs calibrating or the
    calibrated model fits worse.
    """
    mis0 = misfit if misfit is not None else (float(np.mean([c.misfit for c in before])) if before else 0.0)
    best = Calibration(config, tuple(before), mis0, (), 0)
    cfg, cur, n_sims = config, tuple(before), 0
    changes: dict[str, dict[str, Any]] = {}
    origin = participations(config, [c.channel for c in before[0].channels] if before else [])
    for _ in range(iterations):
        moved = False
        for update in (_update_lines, fit_participations):
            new_cfg, step, n = update(cfg, cur, run, origin)
            n_sims += n
            if not step:
                continue
            moved = True
            cmps, mis, n = run(new_cfg)
            n_sims += n
            for c in step:
                first = changes.get(c["parameter"], c)
                changes[c["parameter"]] = {**c, "before": first["before"]}
            cfg, cur = new_cfg, cmps
            if mis < best.misfit:
                best = Calibration(cfg, cmps, mis, tuple(changes.values()), n_sims)
        if not moved:
            break
    if best.config is config:
        return Calibration(config, tuple(before), mis0, (), n_sims)
    out = []
    for c in best.changes:
        b, a = c["before"], c["after"]
        out.append({"parameter": c["parameter"], "before": b, "after": a,
                    "ratio_db": round(20 * math.log10(abs(a / b)), 1) if a != 0 and b != 0 else None,
                    "sign_changed": bool(a * b < 0)})
    return dataclasses.replace(best, changes=tuple(out), n_simulations=n_sims)


# -- one least-squares step ----------------------------------------------------------------------
def _line_ratio(comparisons: Sequence[Comparison], order: float) -> float | None:
    """Median measured/model power at the order column `order` (+-1 bin) where either shows a line.

    The cells are the misfit's signal cells: the measurement significantly above its reference, or
    the model's line significantly above the measured floor. Where only the model shows the line the
    measured power is the floor, an upper bound of the line's: the ratio brings the line down to it
    (a censored estimate; a line the test article lacks is not left 30-50 dB too high).
    """
    vals: list[np.ndarray] = []
    for cmp in comparisons:
        for c in cmp.channels:
            if not (c.orders[0] <= order <= c.orders[-1]):
                continue
            i = int(np.argmin(np.abs(c.orders - order)))
            sl = slice(max(0, i - 1), i + 2)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                pm = np.nanmax(c.measured_o[:, sl], axis=1)
                ps = np.nanmax(c.model_o[:, sl], axis=1)
                ref, mfl = c.floor_o[:, i], c.meas_floor_o[:, i]
                thr = 10 ** (c.z_crit * np.sqrt(2.0) * c.sigma_db_o / 10)
            ok = np.isfinite(pm) & np.isfinite(ps) & (ps > 0) & ((pm > ref * thr) | (ps > mfl * thr))
            if ok.any():
                vals.append(pm[ok] / ps[ok])
    if not vals:
        return None
    return float(np.median(np.concatenate(vals)))


def _signs_and_magnitudes(misfit: Callable[[np.ndarray], float],
                          bounds: list[tuple[float, float]]) -> tuple[float, float, np.ndarray, np.ndarray]:
    """Signs and log-magnitudes of factors on a channel's participations minimising `misfit(factors)`.

    The sign of each mode at the sensor is a mode shape's sign, which a default participation only
    guesses, and a sign and a level trade off: the magnitudes (log factors within `bounds`) are fitted
    (Powell) with the present signs, and from the present magnitudes with the two best other sign
    patterns (every combination for up to 5 modes, else one flip at a time, scored at the present and
    at the fitted magnitudes); another pattern wins only when it lowers the objective by
    `MIN_SIGN_GAIN` (a fraction) below the present signs' best (chance correlations of the frames make
    a few %). Returns ``(misfit at factors 1, best misfit, signs, log magnitudes)``.
    """
    from scipy.optimize import minimize

    n = len(bounds)
    ones, zeros = np.ones(n), np.zeros(n)

    def fit(signs: np.ndarray, u0: np.ndarray) -> tuple[float, np.ndarray]:
        f_start = misfit(signs * np.exp(u0))
        res = minimize(lambda u: misfit(signs * np.exp(u)), u0, method="Powell", bounds=bounds,
                       options={"xtol": 0.05, "ftol": 1e-2, "maxfev": 30 * n})
        return (float(res.fun), res.x) if res.fun < f_start else (f_start, u0)

    f0 = misfit(ones)
    f_pos, u_pos = fit(ones, zeros)
    if n <= 5:
        trials = [np.array(c) for c in itertools.product((1.0, -1.0), repeat=n) if min(c) < 0]
    else:
        trials = [np.where(np.arange(n) == i, -1.0, 1.0) for i in range(n)]
    scored = sorted((min(misfit(t), misfit(t * np.exp(u_pos))), i) for i, t in enumerate(trials))
    best = (f_pos, ones, u_pos)
    for _, i in scored[:2]:
        f, u = fit(trials[i], zeros)
        if f < best[0] and f < (1 - MIN_SIGN_GAIN) * f_pos:
            best = (f, trials[i], u)
    return f0, *best


def participations(config: ModelConfig, channels: Sequence[str]) -> dict[tuple[int, str], float]:
    """{(mode index, channel): participation} where the mode moves the channel (not 0)."""
    from .terms import default_participation

    phi = {(j, ch): float(m.participation.get(ch, default_participation(config, ch)))
           for j, m in enumerate(config.modes) for ch in channels}
    return {k: v for k, v in phi.items() if v != 0.0}


def _broadband_db(p: np.ndarray) -> np.ndarray:
    """Line-free broadband level (dB) of a frequency map (:func:`vibkit.compare.mismatch.broadband_level`)."""
    from .mismatch import broadband_level

    with np.errstate(divide="ignore", invalid="ignore"):
        return 10 * np.log10(broadband_level(p))


def _clip(r: float) -> float:
    return min(max(r, 1.0 / MAX_RATIO), MAX_RATIO)


def _significant(r: float | None) -> bool:
    return r is not None and r > 0 and abs(10 * math.log10(r)) > MIN_CHANGE_DB


def _update_lines(config: ModelConfig, comparisons: Sequence[Comparison], _run: Run,
                  _origin: Mapping[tuple[int, str], float]) -> tuple[ModelConfig, list[dict[str, Any]], int]:
    """One least-squares step of every listed line's amplitude from the median ratio over its order column."""
    from ..model.params import model_params
    from .terms import DEFAULT_POLYGON_MM, SEED002_RIPPLE, model_te1_um

    dt, ex = config.drivetrain, config.excitations
    changes: list[dict[str, Any]] = []
    repl: dict[str, Any] = {}

    def lines(key: str, amp_key: str, orders: Sequence[float], current: Sequence[float], label: Callable[[int], str]) -> None:
        new = list(current)
        for k, o in enumerate(orders):
            r = _line_ratio(comparisons, o)
            if _significant(r) and current[k] > 0:
                new[k] = float(current[k] * math.sqrt(_clip(r)))  # type: ignore[arg-type]
                changes.append({"parameter": f"excitations.{amp_key}[{label(k)}]", "before": float(current[k]),
                                "after": new[k]})
        if new != list(current):
            repl[amp_key] = tuple(round(v, 6) for v in new)

    if ex.mesh_harmonics:
        te1 = model_te1_um(config)
        cur = ex.mesh_amplitudes or tuple(te1 / h**2 for h in ex.mesh_harmonics)
        lines("mesh_harmonics", "mesh_amplitudes", [h * dt.gear_teeth for h in ex.mesh_harmonics], cur,
              lambda k: f"h{ex.mesh_harmonics[k]}")
    if ex.pinion_orders:
        force = float(model_params(config)["pinion_force_n"])
        cur = ex.pinion_amplitudes or (force,) * len(ex.pinion_orders)
        lines("pinion_orders", "pinion_amplitudes", [p * dt.ratio for p in ex.pinion_orders], cur,
              lambda k: f"pinion order {ex.pinion_orders[k]:g}")
    if ex.polygon_orders:
        cur = ex.polygon_amplitudes_mm or (DEFAULT_POLYGON_MM,) * len(ex.polygon_orders)
        lines("polygon_orders", "polygon_amplitudes_mm", [float(n) for n in ex.polygon_orders], cur,
              lambda k: f"order {ex.polygon_orders[k]}")
    if ex.torque_ripple_harmonics:
        e = dt.motor_pole_pairs * dt.ratio / (1 - dt.motor_slip)  # electrical frequency in wheel orders
        cur = ex.torque_ripple_fractions or tuple(SEED002_RIPPLE.get(h, 0.037 * 6 / h) for h in ex.torque_ripple_harmonics)
        lines("torque_ripple_harmonics", "torque_ripple_fractions", [h * e for h in ex.torque_ripple_harmonics], cur,
              lambda k: f"harmonic {ex.torque_ripple_harmonics[k]}")
        if "torque_ripple_fractions" in repl:  # at most half the motor torque
            repl["torque_ripple_fractions"] = tuple(min(v, 0.5) for v in repl["torque_ripple_fractions"])
            for c in changes:
                if c["parameter"].startswith("excitations.torque_ripple_fractions"):
                    c["after"] = min(c["after"], 0.5)
    return (config.with_excitations(**repl) if repl else config), changes, 0


def fit_participations(config: ModelConfig, comparisons: Sequence[Comparison], run: Run,
                        origin: Mapping[tuple[int, str], float], *,
                        only: Sequence[int] | None = None) -> tuple[ModelConfig, list[dict[str, Any]], int]:
    """Each known mode's participation at each channel, fitted on that channel's misfit itself.

    A participation scales only the mode's share of the channel's output, not the dynamics, so one
    simulation per mode with its participations at the compared channels set to 0 gives that share
    exactly (the difference), and the maps of any participations follow from the cross-spectra of the
    current output and the shares (:func:`vibkit.compare.overlay.combination`), the per-channel gain
    and floors re-estimated at every trial as :func:`vibkit.compare.compare` does. The objective is
    the channel's misfit plus the mean squared dB difference of the measured and the model's
    line-free broadband (:func:`_broadband_db`); signs and magnitudes by
    :func:`_signs_and_magnitudes`, magnitudes within +-`MAX_PARTICIPATION_DB` of `origin` (the
    starting config's participations).
    """
    from .overlay import combination

    if not comparisons or not config.modes:
        return config, [], 0
    channels = [c.channel for c in comparisons[0].channels]
    phi = {k: v for k, v in participations(config, channels).items() if only is None or k[0] in only}
    shares: dict[tuple[int, str], list[np.ndarray]] = {}
    n_sims = 0
    for j in sorted({j for j, _ in phi}):
        chs = [ch for jj, ch in phi if jj == j]
        zeroed = dataclasses.replace(config.modes[j], participation={**config.modes[j].participation,
                                                                      **dict.fromkeys(chs, 0.0)})
        without, _, n = run(config.replace(modes=(*config.modes[:j], zeroed, *config.modes[j + 1:])))
        n_sims += n
        for ch in chs:
            d = [np.asarray(c.simulation[ch].values, float) - np.asarray(w.simulation[ch].values, float)
                 for c, w in zip(comparisons, without, strict=True)]
            if any(np.any(x != 0) for x in d):
                shares[(j, ch)] = d
    half = MAX_PARTICIPATION_DB * math.log(10) / 20
    new_phi: dict[tuple[int, str], float] = {}
    for ch in channels:
        keys = [k for k in shares if k[1] == ch]
        if not keys:
            continue
        evaluate = [combination(c, ch, [np.asarray(c.simulation[ch].values, float), *(shares[k][r] for k in keys)],
                                full=False) for r, c in enumerate(comparisons)]

        measured_bb = [_broadband_db(c.channel(ch).measured_f) for c in comparisons]

        def misfit(factors: Sequence[float], evaluate=evaluate, measured_bb=measured_bb) -> float:
            coef = [1.0, *(f - 1.0 for f in factors)]
            tot = cells = 0.0
            for ev, bb in zip(evaluate, measured_bb, strict=True):
                cc = ev(coef)
                d = bb - _broadband_db(cc.model_f)
                d = d[np.isfinite(d)]
                tot += (cc.misfit + (float(np.mean(d**2)) if d.size else 0.0)) * cc.n_misfit_cells
                cells += cc.n_misfit_cells
            return tot / cells if cells else 0.0

        lo = [math.log(abs(origin.get(k, phi[k]) / phi[k])) - half for k in keys]
        f0, best_f, signs, u = _signs_and_magnitudes(misfit, [(min(x, 0.0), max(x + 2 * half, 0.0)) for x in lo])
        if best_f < f0:
            for k, sk, uk in zip(keys, signs, u, strict=True):
                if sk < 0 or abs(20 * uk / math.log(10)) > MIN_CHANGE_DB:
                    new_phi[k] = round(float(phi[k] * sk * math.exp(uk)), 5)
    if not new_phi:
        return config, [], n_sims
    modes = list(config.modes)
    changes = []
    for (j, ch), v in sorted(new_phi.items()):
        modes[j] = dataclasses.replace(modes[j], participation={**modes[j].participation, ch: v})
        changes.append({"parameter": f"modes.{modes[j].name}.participation.{ch}", "before": phi[(j, ch)], "after": v})
    return config.replace(modes=tuple(modes)), changes, n_sims
