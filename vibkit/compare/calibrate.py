"""Refit the levels of the terms the model has: line amplitudes and mode participation per channel.

A model written from drawings and seed values gets the *level* of what it contains wrong by 10-20 dB
(a transmission-error amplitude, an unbalance force, how strongly a housing mode shows at a given
sensor), and those level mismatches dominate the misfit. :func:`vibkit.compare.diagnose` first judges
the missing physics on the model as given (so that a level fit cannot absorb an effect), then refits
the levels of every term, known and added, with this step. It never adds a term, moves a frequency
or changes a damping.

Each parameter acts linearly on its own part of the response, so one comparison gives its
least-squares update in the power domain, ``a <- a sqrt(r)``, with ``r`` the median over the term's
cells of measured / model power (robust to other content sharing a few of the cells):

- a line the config lists (``mesh_harmonics``, ``pinion_orders``, ``polygon_orders``,
  ``torque_ripple_harmonics``): the cells of its order column (+-1 order bin) in every channel and
  speed bin where the measurement stands above its floor or the model's line above the measured
  floor (there the floor bounds the line: a line the test article lacks is brought down to it);
- a known mode ([[modes]]) at one channel: its participation at that channel from the cells within
  its half-power band (at least 3 frequency cells, at most +-5 %), in every speed bin.

The update is simulated, compared and iterated (`iterations`); the calibrated config is kept only
when it lowers the misfit, and each change is reported with its value before and after.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import ModelConfig
from .overlay import Comparison

__all__ = ["Calibration", "calibrate"]

MIN_CHANGE_DB = 1.0  # a level within 1 dB of the measurement is left alone
MAX_RATIO = 1e3  # at most 30 dB per iteration


@dataclass(frozen=True, slots=True, eq=False)
class Calibration:
    """The config with its known terms' levels fitted, and what changed."""

    config: ModelConfig
    comparisons: tuple[Comparison, ...]
    misfit: float
    changes: tuple[dict[str, Any], ...]  # {"parameter", "before", "after", "ratio_db"}
    n_simulations: int

    def to_json(self) -> dict[str, Any]:
        return {"misfit": self.misfit, "changes": [dict(c) for c in self.changes]}


def calibrate(config: ModelConfig, before: Sequence[Comparison],
              run: Callable[[ModelConfig], tuple[tuple[Comparison, ...], float, int]], *,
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
    for _ in range(iterations):
        new_cfg, step = _update(cfg, cur)
        if not step:
            break
        cmps, mis, n = run(new_cfg)
        n_sims += n
        for c in step:
            first = changes.get(c["parameter"], c)
            changes[c["parameter"]] = {**c, "before": first["before"]}
        cfg, cur = new_cfg, cmps
        if mis < best.misfit:
            best = Calibration(cfg, cmps, mis, tuple(changes.values()), n_sims)
    if best.config is config:
        return Calibration(config, tuple(before), mis0, (), n_sims)
    out = []
    for c in best.changes:
        b, a = c["before"], c["after"]
        out.append({"parameter": c["parameter"], "before": b, "after": a,
                    "ratio_db": round(20 * math.log10(a / b), 1) if b > 0 and a > 0 else None})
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


def _mode_ratio(comparisons: Sequence[Comparison], channel: str, f_n: float, zeta: float) -> float | None:
    """Median measured/model power over the mode's half-power band at `channel` (every speed bin)."""
    vals: list[np.ndarray] = []
    for cmp in comparisons:
        for c in cmp.channels:
            if c.channel != channel:
                continue
            f = c.frequency_hz
            df = float(f[1] - f[0])
            hw = min(max(zeta * f_n, 3 * df), 0.05 * f_n)
            sel = np.abs(f - f_n) <= hw
            pm, ps = c.measured_f[:, sel], c.model_f[:, sel]
            ok = np.isfinite(pm) & np.isfinite(ps) & (ps > 0)
            if ok.sum() >= 3:
                vals.append((pm[ok] / ps[ok]).ravel())
    if not vals:
        return None
    return float(np.median(np.concatenate(vals)))


def _clip(r: float) -> float:
    return min(max(r, 1.0 / MAX_RATIO), MAX_RATIO)


def _significant(r: float | None) -> bool:
    return r is not None and r > 0 and abs(10 * math.log10(r)) > MIN_CHANGE_DB


def _update(config: ModelConfig, comparisons: Sequence[Comparison]) -> tuple[ModelConfig, list[dict[str, Any]]]:
    from ..model.components import DEFAULT_POLYGON_MM
    from ..model.params import model_params
    from .fit import SEED002_RIPPLE, _model_te1_um, default_participation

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
        te1 = _model_te1_um(config)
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
        if "torque_ripple_fractions" in repl:
            repl["torque_ripple_fractions"] = tuple(min(v, 0.5) for v in repl["torque_ripple_fractions"])
    cfg = config.with_excitations(**repl) if repl else config
    channels = [c.channel for c in comparisons[0].channels] if comparisons else []
    modes = list(cfg.modes)
    for j, m in enumerate(modes):
        part = dict(m.participation)
        for ch in channels:
            phi = float(part.get(ch, default_participation(cfg, ch)))
            if phi == 0.0:
                continue  # the model has no motion of this mode at the channel: nothing to scale
            r = _mode_ratio(comparisons, ch, m.freq_hz, m.damping_ratio)
            if _significant(r):
                new = round(phi * math.sqrt(_clip(r)), 5)  # type: ignore[arg-type]
                changes.append({"parameter": f"modes.{m.name}.participation.{ch}", "before": phi, "after": new})
                part[ch] = new
        if part != dict(m.participation):
            modes[j] = dataclasses.replace(m, participation=part)
    if modes != list(cfg.modes):
        cfg = cfg.replace(modes=tuple(modes))
    return cfg, changes
