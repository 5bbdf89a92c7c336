#!/usr/bin/env python3
"""Detection limits: per physics, the weakest concealed effect the diagnosis still names first.

    nice -n 10 python3 benchmarks/detection_limits.py [--workers 2] [--nice 10] [--json OUT] [--only LABEL ...]
                                                      [--queue-only] [--method-label TEXT]
    python3 benchmarks/detection_limits.py --table-from OUT.json

For each concealed scenario of the virtual test (recordings/virtual_test) the recording is rebuilt
with the injected effect's amplitude times a factor s (``virtual_test.build(name, effect_scale=s)``:
polygon depth, modal drive, eccentricity indices, ripple fraction, the torque shift; every random
stream as it was, so only the effect changes). The ladder is geometric: s = 1, 1/2, 1/4, ... down to
1/64, stopped after two rungs in a row that are not named; where s = 1 is not named, s = 2, 4, 8 until
it is; where s = 1 is the weakest named, s = 2 as well (the default is at the limit).

Per rung, with the scenario's starting config (concealed_mode: with its rail paths calibrated on
control_cruise, its procedure in docs/diagnose.md section 8):

* *named* (the limit's criterion): the first finding of ``diagnose(recordings, config, max_terms=1,
  calibrate_levels=False)`` is the truth's physics with its key parameter within the tolerance of
  tests/compare/test_compare_recordings.py (polygon order exact, mode frequency within 2 %, shaft,
  harmonic and polygon order exact, the torque pair's shift within 15 Hz of the scaled truth);
* *first candidate* (the cheap reading of tests/compare/test_compare_outside.py, ``--queue-only``
  makes it the criterion): ``compare`` + ``locate_structure`` + ``candidate_queue``, the first
  candidate of the first component against the same key (a mode's place is then the located one, not
  the fitted one).

The limit of a physics is the weakest rung of the unbroken run of named rungs that holds s = 1 (when
s = 1 is not named: the first named rung above it); a rung named again below a miss is in the ladder,
not the limit. Two sizes of each rung, on the best channel:

* *dB over the local floor*: the structure stage's own statistic,
  ``vibkit.compare.structure.prominence`` of the measured map at the effect's place (its level over the
  higher median of the rings of columns beside it, beyond the guard band), the mean over the observed
  speed bins (:func:`_prominence_at`); for a resonance on the measurement's line-free level;
* *dB added*: the measured level at the effect's place over the counterfactual's (the same run without
  the effect, ``build(name, counterfactual=True)``), the median over the speed bins (:func:`_added_at`).

The torque pair has no level of its own (the resonance is in the model): its size is the shift (%).
Prints a markdown table; ``--json OUT`` writes every rung (atomic write). About 4 minutes with two
workers on the 2-core machine (each rung 5-20 s: one or two 8 s recordings, one diagnosis).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import json
import math
import subprocess
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
REC = ROOT / "recordings"
if str(REC) not in sys.path:
    sys.path.insert(0, str(REC))

MIN_SCALE = 1 / 64
MAX_SCALE = 8.0
MISSES_TO_STOP = 2


@dataclass(frozen=True)
class Effect:
    """One concealed physics of the virtual test and how to read its size."""

    label: str  # the row's name
    physics: str  # DESIGN.md vocabulary word
    scenarios: tuple[str, ...]  # the recording(s) of one case (the torque pair: two)
    amplitude: str  # what effect_scale multiplies, in the physics' own unit
    unit: str
    default: float  # the amplitude at s = 1
    orders: tuple[float, ...] = ()  # wheel orders where an order-locked effect shows
    modes: tuple[tuple[float, float], ...] = ()  # (freq_hz, zeta) where a resonance shows
    reference: str | None = None  # a control run the rail paths are calibrated on first
    truth: dict[str, Any] = field(default_factory=dict)


_RATIO = 85 / 35
EFFECTS = (
    Effect("polygon", "wheel_polygonization", ("concealed_polygon",), "polygon depth", "mm", 0.0025,
           orders=(19.0,), truth={"orders": [19]}),
    Effect("structural mode", "structural_mode", ("concealed_mode",), "modal drive", "x of the virtual test's", 1.0,
           modes=((829.79, 0.05),), reference="control_cruise", truth={"freq_hz": 829.79}),
    Effect("mode in a run-up", "structural_mode", ("concealed_mode_runup",), "modal drive", "x of the virtual test's", 1.0,
           modes=((1432.2, 0.015),), truth={"freq_hz": 1432.2}),
    Effect("eccentricity", "gear_eccentricity", ("concealed_eccentricity",), "eccentricity am (pm alike)", "", 0.06,
           orders=tuple(85 + k * _RATIO for k in (-2, -1, 1, 2)), truth={"shaft": "pinion"}),
    Effect("torque ripple", "motor_torque_ripple", ("concealed_torque_ripple",), "ripple", "% of the motor torque", 3.7,
           orders=(6 * 2 / (1 - 0.006) * _RATIO,), truth={"harmonic": 6}),
    Effect("contact loss", "contact_loss", ("concealed_contact_loss",), "polygon depth (Hertz contact)", "mm", 0.037,
           orders=(40.0, 60.0), truth={"polygon_order": 20}),
    Effect("wheelset flexibility", "wheelset_flexibility", ("concealed_wheelset_flex",), "bending-mode drive",
           "x of the virtual test's", 1.0, modes=((338.0, 0.07), (381.0, 0.07), (591.0, 0.05)), truth={}),
    Effect("torque-dependent stiffness", "torque_dependent_stiffness", ("concealed_torque_low", "concealed_torque_high"),
           "resonance shift 500 -> 1500 N*m", "%", 100 * (1872.10 - 1811.20) / 1811.20, truth={"shift_hz": 1872.10 - 1811.20}),
)
# no scenario of recordings/virtual_test conceals a third mesh harmonic (its starting configs list it or the
# generator's 0.2 um third harmonic is left in as a modelled term): that physics has no row here


def key_holds(physics: str, params: dict, truth: dict, scale: float) -> bool:
    """The key parameter within the tolerance of tests/compare/test_compare_recordings.py."""
    if physics == "wheel_polygonization":
        return sorted(params.get("orders", [])) == sorted(truth["orders"])
    if physics == "structural_mode":
        return abs(params["freq_hz"] - truth["freq_hz"]) <= 0.02 * truth["freq_hz"]
    if physics == "gear_eccentricity":
        return params.get("shaft") == truth["shaft"]
    if physics == "motor_torque_ripple":
        return params.get("harmonic") == truth["harmonic"]
    if physics == "contact_loss":
        return params.get("polygon_order") == truth["polygon_order"]
    if physics == "torque_dependent_stiffness":
        peaks = params.get("peaks_hz") or {}
        if len(peaks) < 2:
            return False
        lo, hi = sorted(peaks.values())[0], sorted(peaks.values())[-1]
        return hi > lo and abs((hi - lo) - truth["shift_hz"] * scale) <= 15.0  # 3 frequency bins
    return True


def _mean_db(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.mean(x)) if x.size else float("nan")


def _median_db(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else float("nan")


def _resonance_cells(c, f0: float, zeta: float) -> int:
    """The structure stage's resonance half-width (cells) nearest the mode's half-power half-width zeta f0."""
    from vibkit.compare.structure import RESONANCE_HALF_WIDTHS

    df = float(c.frequency_hz[1] - c.frequency_hz[0])
    return min(RESONANCE_HALF_WIDTHS, key=lambda g: abs(g - zeta * f0 / df))


def _prominence_at(effect: Effect, c) -> float:
    """The structure stage's prominence (dB) of the measurement at the effect's place on channel `c`.

    Order-locked: :func:`vibkit.compare.structure.prominence` of the measured order map with the stage's
    guard band and rings, read at the order bin nearest each of the effect's orders (the bin itself, not the
    maximum over the main lobe: the torque ripple's line lies 2.9 bins from pinion order 12, whose lobe
    would be read instead), the mean over the observed speed bins, the largest over the effect's orders. A
    resonance: the same statistic on the measurement's line-free level (running median of about the
    resonance's width) at the stage's half-width nearest the mode's ``zeta f``, the largest over the modes.
    """
    from vibkit.dsp import floor as FL
    from vibkit.compare.structure import LINE_GUARD, RING, prominence

    vals = []
    with warnings.catch_warnings(), np.errstate(divide="ignore", invalid="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        if effect.orders:
            step = float(c.orders[1] - c.orders[0])
            lobe = min(1 + math.ceil(c.drift_rel * float(np.nanmax(c.orders)) / step), 4) if c.drift_rel > 0 else 1
            d = prominence(c.measured_o, guard=LINE_GUARD + lobe - 1, lobe=lobe - 1)
            for o in effect.orders:
                i = int(np.argmin(np.abs(c.orders - o)))
                if abs(c.orders[i] - o) <= step:
                    vals.append(_mean_db(d[:, i]))
        for f0, zeta in effect.modes:
            g = _resonance_cells(c, f0, zeta)
            w = 2 * (g // 2) + 1
            bm = FL.running_median(c.measured_f, w, mode="nearest", min_finite=w)
            d = prominence(bm, guard=g, ring=max(RING, g), lobe=g // 3)
            i = int(np.argmin(np.abs(c.frequency_hz - f0)))
            vals += [_mean_db(d[:, j]) for j in range(max(0, i - g // 3), min(d.shape[1], i + g // 3 + 1))]
    vals = [v for v in vals if math.isfinite(v)]
    return max(vals) if vals else float("nan")


def _added_at(effect: Effect, c, cf) -> float:
    """dB the effect adds at its place on channel `c` over the counterfactual's same channel `cf` (median over bins).

    Order-locked: the order bin nearest each order, per speed bin; a resonance: the mean power over its
    half-power band ``f (1 +- zeta)``; the largest over the effect's orders or modes. The two maps share their
    speed bins and axes' start and step (the same speed reference); the order axis ends where each run's
    usable band does, so only the common part is read.
    """
    if cf is None or cf.measured_o.shape[0] != c.measured_o.shape[0] or not np.allclose(cf.speed_kmh, c.speed_kmh):
        return float("nan")
    n_o, n_f = min(c.orders.size, cf.orders.size), min(c.frequency_hz.size, cf.frequency_hz.size)
    if not (np.allclose(c.orders[:n_o], cf.orders[:n_o]) and np.allclose(c.frequency_hz[:n_f], cf.frequency_hz[:n_f])):
        return float("nan")
    vals = []
    with warnings.catch_warnings(), np.errstate(divide="ignore", invalid="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        step = float(c.orders[1] - c.orders[0])
        for o in effect.orders:
            i = int(np.argmin(np.abs(c.orders[:n_o] - o)))
            if abs(c.orders[i] - o) <= step:
                vals.append(_median_db(10 * np.log10(c.measured_o[:, i] / cf.measured_o[:, i])))
        for f0, zeta in effect.modes:
            band = (c.frequency_hz[:n_f] >= f0 * (1 - zeta)) & (c.frequency_hz[:n_f] <= f0 * (1 + zeta))
            vals.append(_median_db(10 * np.log10(np.nanmean(c.measured_f[:, :n_f][:, band], axis=1)
                                                 / np.nanmean(cf.measured_f[:, :n_f][:, band], axis=1))))
    vals = [v for v in vals if math.isfinite(v)]
    return max(vals) if vals else float("nan")


def sizes(effect: Effect, comparisons: list, counterfactuals: list | None) -> dict[str, Any]:
    """The effect's size on the best channel: prominence over the local floor, and dB added over the counterfactual."""
    best: dict[str, Any] = {"size_db": None, "size_channel": "", "added_db": None, "added_channel": ""}
    if effect.physics == "torque_dependent_stiffness":
        return best
    for k, cmp in enumerate(comparisons):
        cf_by = {c.channel: c for c in counterfactuals[k].channels} if counterfactuals else {}
        for c in cmp.channels:
            p = _prominence_at(effect, c)
            if math.isfinite(p) and (best["size_db"] is None or p > best["size_db"]):
                best["size_db"], best["size_channel"] = round(p, 2), c.channel
            a = _added_at(effect, c, cf_by.get(c.channel))
            if math.isfinite(a) and (best["added_db"] is None or a > best["added_db"]):
                best["added_db"], best["added_channel"] = round(a, 2), c.channel
    return best


def feature_prominence(effect: Effect, feats: list) -> float | None:
    """The structure stage's prominence_db of the feature at the effect's place, if it found one."""
    out = []
    for f in feats:
        if f.kind == "order" and any(abs(f.location - o) <= max(0.15, 0.003 * o) for o in effect.orders):
            out.append(f.prominence_db)
        if f.kind == "frequency" and any(abs(f.frequency_hz - f0) <= max(z * f0, 10.0) for f0, z in effect.modes):
            out.append(f.prominence_db)
    return round(max(out), 2) if out else None


@dataclass
class _Case:
    """What one ladder shares across its rungs: the starting config(s), the reference, the counterfactual maps."""

    config: Any  # the scenario's starting config
    compared: Any  # the config `compare` is run with (rail paths calibrated on the reference, when there is one)
    reference: Any  # the reference Recording, or None
    counterfactuals: list | None  # Comparison of each counterfactual recording with `compared`


def _prepare(effect: Effect) -> _Case:
    import virtual_test as vt

    from vibkit.compare import compare, with_reference
    from vibkit.config import parse_config

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = vt.SCENARIOS[effect.scenarios[0]]
        cfg = parse_config(sc.config, source=f"{sc.name}.toml")
        ref = vt.build(effect.reference).recording if effect.reference else None
        cmp_cfg = cfg
        cf_built = [vt.build(n, counterfactual=True) for n in effect.scenarios]
        if ref is not None:
            cmp_cfg = with_reference(cfg, ref, like=cf_built[0].recording)
        cfs = None if effect.physics == "torque_dependent_stiffness" else [compare(b.recording, cmp_cfg) for b in cf_built]
    return _Case(cfg, cmp_cfg, ref, cfs)


def _first_ok(effect: Effect, physics: str | None, params: dict, scale: float) -> bool:
    return bool(physics == effect.physics and key_holds(physics, params, effect.truth, scale))


def run_rung(effect: Effect, scale: float, case: _Case, *, full: bool) -> dict[str, Any]:
    """Rebuild the case at `scale`; the candidate queue (and with `full` the diagnosis); judge the first of each."""
    import virtual_test as vt

    from vibkit.compare import compare, diagnose
    from vibkit.compare.diagnose import candidate_queue
    from vibkit.compare.structure import locate_structure

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        built = [vt.build(n, effect_scale=scale) for n in effect.scenarios]
        cmps = [compare(b.recording, case.compared) for b in built]
        comps, feats = locate_structure(cmps, case.compared)
        queue = candidate_queue(case.compared, cmps, comps)
        size = sizes(effect, cmps, case.counterfactuals)
        t_queue = time.perf_counter() - t0
        res = None
        if full:
            res = diagnose([b.recording for b in built], case.config, reference=case.reference, max_terms=1,
                           calibrate_levels=False)
    first = queue[0][1][0] if queue else None
    params = {k: v for k, v in dict(first.parameters).items() if _jsonable(v)} if first else {}
    row: dict[str, Any] = {
        "scale": scale,
        "amplitude": round(effect.default * scale, 6),
        "queue_named": _first_ok(effect, first.physics if first else None, params, scale),
        # the truth among the first component's candidates (the reading of tests/compare/test_compare_outside.py)
        "queue_in_first_component": bool(queue and any(_first_ok(effect, c.physics, dict(c.parameters), scale)
                                                       for c in queue[0][1])),
        "queue_first": first.physics if first else "none",
        "queue_first_parameters": params,
        "queue_first_component": queue[0][0].describe() if queue else "",
        "n_components": len(comps),
        **size,
        "feature_prominence_db": None if effect.physics == "torque_dependent_stiffness"
        else feature_prominence(effect, feats),
        "seconds_queue": round(t_queue, 1),
    }
    if res is not None:
        f = res.findings[0] if res.findings else None
        fparams = {k: v for k, v in dict(f.parameters).items() if _jsonable(v)} if f else {}
        row.update({"finding_named": _first_ok(effect, f.physics if f else None, fparams, scale),
                    "finding": f.physics if f else "none", "finding_parameters": fparams,
                    "misfit_before": round(res.misfit_before, 2), "misfit_after": round(res.misfit_after, 2),
                    "n_simulations": res.n_simulations})
    row["named"] = row["finding_named"] if full else row["queue_named"]
    row["first"] = row["finding"] if full else row["queue_first"]
    if effect.physics == "contact_loss":
        row["contact_loss_fraction"] = round(float(built[0].contact_loss_fraction), 5)
    if effect.physics == "torque_dependent_stiffness":
        row["true_shift_hz"] = round(effect.truth["shift_hz"] * scale, 2)
    row["seconds"] = round(time.perf_counter() - t0, 1)
    return row


def _jsonable(v: Any) -> bool:
    try:
        json.dumps(v)
    except TypeError:
        return False
    return True


def _rung(effect: Effect, scale: float, case: _Case, full: bool) -> dict[str, Any]:
    """:func:`run_rung`, or a row with the error the method raised (never named)."""
    try:
        return run_rung(effect, scale, case, full=full)
    except Exception as exc:  # a rung the method refuses is a row of the table, not the end of the sweep
        return {"scale": scale, "amplitude": round(effect.default * scale, 6), "named": False,
                "first": f"error: {type(exc).__name__}: {exc}", "queue_named": False, "queue_first": "error",
                "size_db": None, "added_db": None, "seconds": 0.0}


def run_chain(args: tuple[Effect, bool]) -> dict[str, Any]:
    """The ladder of one effect (module docstring), rung after rung; its limit."""
    effect, full = args
    t0 = time.perf_counter()
    case = _prepare(effect)
    rungs = [_rung(effect, 1.0, case, full)]
    if rungs[0]["named"]:
        s, misses = 0.5, 0
        while s >= MIN_SCALE * (1 - 1e-9) and misses < MISSES_TO_STOP:
            r = _rung(effect, s, case, full)
            rungs.append(r)
            misses = 0 if r["named"] else misses + 1
            s /= 2
        if not rungs[1]["named"]:  # the default is at the limit: one rung above it too
            rungs.append(_rung(effect, 2.0, case, full))
    else:
        s = 2.0
        while s <= MAX_SCALE:
            r = _rung(effect, s, case, full)
            rungs.append(r)
            if r["named"]:
                break
            s *= 2
    rungs.sort(key=lambda r: r["scale"])
    limit, q_limit = _limit(rungs, "named"), _limit(rungs, "queue_named")
    return {
        "label": effect.label,
        "physics": effect.physics,
        "scenarios": list(effect.scenarios),
        "reference": effect.reference,
        "amplitude_name": effect.amplitude,
        "unit": effect.unit,
        "default_amplitude": effect.default,
        "truth": effect.truth,
        "criterion": "finding" if full else "queue",
        "named_at_default": bool(next(r for r in rungs if r["scale"] == 1.0)["named"]),
        "limit": None if limit is None else {"scale": limit["scale"], "amplitude": limit["amplitude"],
                                             "size_db": limit["size_db"], "added_db": limit["added_db"]},
        "queue_limit": None if q_limit is None else {"scale": q_limit["scale"], "amplitude": q_limit["amplitude"],
                                                     "size_db": q_limit["size_db"], "added_db": q_limit["added_db"]},
        "not_named_below": _not_named_below(rungs, limit),
        "seconds": round(time.perf_counter() - t0, 1),
        "rungs": rungs,
    }


def _limit(rungs: list[dict], key: str) -> dict | None:
    """The weakest rung of the unbroken run of named rungs that holds the default (or, when the default is not
    named, the first named above it): a rung named below a miss is listed in the ladder, never the limit."""
    by = sorted(rungs, key=lambda r: r["scale"])
    i = next((k for k, r in enumerate(by) if r["scale"] == 1.0), None)
    if i is None:
        return None
    if not by[i].get(key):
        return next((r for r in by[i + 1:] if r.get(key)), None)
    while i > 0 and by[i - 1].get(key):
        i -= 1
    return by[i]


def _not_named_below(rungs: list[dict], limit: dict | None) -> dict | None:
    """The rung just below the limit (or the strongest tried when nothing is named): what nothing found means."""
    below = [r for r in rungs if not r["named"] and (limit is None or r["scale"] < limit["scale"])]
    if not below:
        return None
    r = max(below, key=lambda r: r["scale"])
    return {"scale": r["scale"], "amplitude": r["amplitude"], "size_db": r["size_db"], "added_db": r["added_db"],
            "first": r["first"]}


def method_version(label: str = "") -> dict[str, str]:
    """Which diagnosis the limits describe: the vibkit/compare imported, its sources' hash, its checkout's commit."""
    import vibkit.compare

    pkg = Path(vibkit.compare.__file__).parent
    h = hashlib.sha256()
    for p in sorted(pkg.glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    try:  # the commit of the work tree vibkit is imported from, and whether compare/ differs from it
        git = ["git", "-C", str(pkg)]
        commit = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                check=True).stdout.strip()
        dirty = subprocess.run([*git, "status", "--porcelain", "."], capture_output=True, text=True,
                               check=True).stdout.strip()
        commit += " (compare/ with uncommitted changes)" if dirty else ""
    except (OSError, subprocess.CalledProcessError):
        commit = "not a git work tree"
    return {"label": label, "compare_sha256": h.hexdigest()[:16], "commit": commit}


def _fmt_scale(s: float) -> str:
    return f"x{s:g}" if s >= 1 else f"x1/{round(1 / s):d}"


def _fmt_amp(effect: dict, r: dict | None) -> str:
    """The amplitude of rung `r` in the physics' own unit (a factor where the unit is the virtual test's own)."""
    if r is None:
        return "-"
    if effect["unit"].startswith("x "):
        return f"{effect['amplitude_name']} {_fmt_scale(r['scale'])}"
    return f"{r['amplitude']:.3g} {effect['unit']}".strip() + f" ({_fmt_scale(r['scale'])})"


def _db(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def table(results: list[dict]) -> str:
    """The markdown table of docs/diagnose.md section 8d."""
    lines = ["| physics (case) | scaled (x1 = the recording's) | named at x1 | limit: dB over the local floor | "
             "dB added | limit in the physics' unit | the rung below: dB over the floor / added, first finding | "
             "first candidate named down to | ladder: scale: first finding (dB over the floor) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for e in results:
        lim, below, q = e["limit"], e["not_named_below"], e["queue_limit"]
        shift = e["physics"] == "torque_dependent_stiffness"
        x1 = f"{e['amplitude_name']} {e['default_amplitude']:.3g} {e['unit']}".strip() if not e["unit"].startswith("x ") \
            else e["amplitude_name"]
        if lim is None:
            db = added = amp = f"not named up to {_fmt_scale(max(r['scale'] for r in e['rungs']))}"
        else:
            db, added, amp = ("n/a (a shift)" if shift else _db(lim["size_db"]), "n/a" if shift else _db(lim["added_db"]),
                              _fmt_amp(e, lim))
        if below is None:
            below_txt = "-"
        else:
            sizes_txt = "" if shift else f"{_db(below['size_db'])} / {_db(below['added_db'])} dB, "
            below_txt = f"{_fmt_scale(below['scale'])}: {sizes_txt}{below['first']}"
        rungs = "; ".join(f"{_fmt_scale(r['scale'])}: " + (r["first"] if r["named"] else f"~~{r['first']}~~")
                          + ("" if r.get("size_db") is None else f" ({r['size_db']:.1f})") for r in e["rungs"])
        case = " + ".join(e["scenarios"]) + (f", reference {e['reference']}" if e.get("reference") else "")
        lines.append(f"| {e['physics']} ({e['label']}: {case}) | {x1} | {'yes' if e['named_at_default'] else 'no'} | "
                     f"{db} | {added} | {amp} | {below_txt} | {'-' if q is None else _fmt_scale(q['scale'])} | {rungs} |")
    return "\n".join(lines)


def _be_nice(increment: int) -> None:
    """Lower a worker's priority (the machine is shared); a niceness already at its maximum stays there."""
    import os

    if increment > 0:
        os.nice(increment)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--nice", type=int, default=10, help="niceness the workers add to their own (default 10: a "
                                                         "shared machine)")
    ap.add_argument("--json", type=Path, help="write every rung and the limits to this file (atomic)")
    ap.add_argument("--only", nargs="+", metavar="LABEL", help="the effects to sweep (labels of the table)")
    ap.add_argument("--table-from", type=Path, metavar="JSON", help="print the table of a stored --json and stop")
    ap.add_argument("--method-label", default="", help="what the vibkit imported is, for the JSON (e.g. a snapshot)")
    ap.add_argument("--queue-only", action="store_true",
                    help="judge the first candidate of the queue only (no diagnose per rung: about 5x faster)")
    args = ap.parse_args(argv)
    if args.table_from is not None:
        print(table(json.loads(args.table_from.read_text())["physics"]))
        return 0
    effects = [e for e in EFFECTS if not args.only or e.label in args.only]
    if args.only and len(effects) != len(args.only):
        known = ", ".join(repr(e.label) for e in EFFECTS)
        print(f"--only: unknown label among {args.only}; known: {known}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    # the long ladders first (named at the default: down to 1/64; the torque pair: two runs a rung), so that two
    # workers end together
    longest = ("torque-dependent stiffness", "eccentricity", "torque ripple", "polygon", "contact loss")
    order = sorted(effects, key=lambda e: longest.index(e.label) if e.label in longest else len(longest))
    with ProcessPoolExecutor(max_workers=max(1, args.workers), initializer=_be_nice, initargs=(args.nice,)) as pool:
        done = dict(zip([e.label for e in order], pool.map(run_chain, [(e, not args.queue_only) for e in order]),
                        strict=True))
    results = [done[e.label] for e in effects]
    out = table(results)
    print(out)
    if args.json is not None:
        from vibkit.io.atomic import atomic_write_bytes

        doc = {
            "generator": "benchmarks/detection_limits.py",
            "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "seconds": round(time.perf_counter() - t0, 1),
            "method": method_version(args.method_label),
            "virtual_test": "recordings/virtual_test (build(name, effect_scale=s))",
            "ladder": {"down": "1, 1/2, 1/4, ... 1/64, stopped after 2 rungs in a row not named",
                       "up": "2, 4, 8 when 1 is not named, until named", "at_limit": "2 when 1/2 is not named"},
            "criterion": "queue" if args.queue_only else "finding",
            "named": "finding: the first finding of diagnose(max_terms=1, calibrate_levels=False) is the truth's physics "
                     "with its key in tolerance; queue: the first candidate of the first component of candidate_queue",
            "size_db": "the structure stage's prominence (vibkit.compare.structure.prominence) of the measured map at the "
                       "effect's place, mean over the observed speed bins, best order/mode and channel",
            "added_db": "the measured level at the effect's place over the counterfactual's (the same run without the "
                        "effect), median over the speed bins, best order/mode and channel",
            "third_mesh_harmonic": "no concealed scenario in recordings/virtual_test",
            "physics": results,
        }
        atomic_write_bytes(args.json, (json.dumps(doc, indent=1) + "\n").encode(), overwrite=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
