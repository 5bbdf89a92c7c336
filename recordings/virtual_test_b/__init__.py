"""Virtual test B: an independent generator of concealed-physics test recordings for ``diagnose``.

Not part of the vibkit package. Use::

    from virtual_test_b import generate          # with recordings/ on sys.path, or load by path
    folders = generate("/tmp/vtb")               # every case: OUT/CASE/{recording.uff,config.toml,truth.json}
    generate("/tmp/vtb", only=["b04_polygon_runup"])

or ``python3 recordings/virtual_test_b/make.py OUT_DIR [--only CASE ...] [--list]``.
The physics is in :mod:`.physics` and README.md; the cases in :mod:`.cases`.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import tomllib

from .cases import Case, all_cases, run_specs, without_effect
from .physics import Signals, Spec, _rng, mode_frequency, synthesise

__all__ = ["CASES", "Case", "build", "case", "config_text", "generate", "signals", "truth"]

CASES: tuple[Case, ...] = all_cases()
_BY_ID = {c.case_id: c for c in CASES}
START_TIME = "2026-03-14T10:00:00"


def case(case_id: str) -> Case:
    try:
        return _BY_ID[case_id]
    except KeyError:
        raise KeyError(f"no case {case_id!r}; cases: {', '.join(_BY_ID)}") from None


def signals(c: Case, *, effect: bool = True) -> list[tuple[str, Spec, Signals]]:
    """(file name, spec, signals) of every recording of `c`, with the effect or without it
    (the counterfactual: same seed, same everything, the effect off)."""
    spec = c.spec if effect else without_effect(c)
    return [(fname, s, synthesise(s)) for fname, s in run_specs(c, spec)]


def build(c: Case, sig: Signals, spec: Spec):
    """The :class:`vibkit.recording.Recording` of one run."""
    from vibkit.recording import Channel, Recording

    chans = []
    for s in spec.sensors:
        chans.append(Channel(s.name, sig.accel[s.name], spec.fs, s.unit, role="acceleration",
                             location={"gb_v": "gearbox housing", "gb_l": "gearbox housing",
                                       "axlebox": "axle box"}[s.loc], direction=s.direction))
    if spec.tacho:
        chans.append(Channel(spec.tacho[0], sig.tacho, spec.fs, "V", role="tacho", location="wheel axle"))
    if spec.speed:
        chans.append(Channel(spec.speed[0], sig.speed, spec.speed[1], "km/h", role="speed"))
    if spec.torque:
        chans.append(Channel(spec.torque[0], sig.torque, spec.torque[1], "N*m", role="torque"))
    g = spec.gear
    meta = {"test": f"virtual test B / {c.case_id}", "vehicle": "virtual HST (test B)",
            "drivetrain": f"{g.pinion_teeth}/{g.gear_teeth}, R {g.wheel_radius_m} m", "start_time": START_TIME}
    return Recording(tuple(chans), meta)


# ------------------------------------------------------------------------------------------------
# config and truth
# ------------------------------------------------------------------------------------------------
def _v(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, str):
        return json.dumps(x)
    if isinstance(x, float):
        return repr(round(x, 6))
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_v(i) for i in x) + "]"
    if isinstance(x, dict):
        return "{ " + ", ".join(f"{k} = {_v(v)}" for k, v in x.items()) + " }"
    return str(x)


def config_text(c: Case) -> str:
    """The config an analyst starts from: the case's physics without the left-out effect, known modes
    with their frequencies off by up to 1.5 % and damping by x0.7-1.5, no participations."""
    s = without_effect(c)
    e, g = s.exc, s.gear
    rng = _rng(s.seed, "config")
    lines = ["# virtual test B: the model an analyst starts from (one effect of the recording left out)", "",
             "[drivetrain]", f"pinion_teeth = {g.pinion_teeth}", f"gear_teeth = {g.gear_teeth}",
             f"wheel_radius_m = {g.wheel_radius_m}", f"motor_pole_pairs = {g.pole_pairs}"]
    if e.ripple or c.physics == "motor_torque_ripple":
        lines.append(f"motor_slip = {g.slip}")
    lines += ["", "[channels]"]
    if s.tacho:
        lines += [f"tacho = {_v(s.tacho[0])}", f"tacho_pulses_per_rev = {s.tacho[1]}"]
    if s.speed:
        lines += [f"speed = {_v(s.speed[0])}", f"speed_delay_s = {s.speed[2]}"]
    if s.torque:
        lines.append(f"torque = {_v(s.torque[0])}")
    lines.append(f"response = {_v([x.name for x in s.sensors])}")
    for m in s.modes:
        listed = m.name in c.config_lists
        if m.name in s.hidden_modes and not listed:
            continue
        if m.kind == "wheelset" and not e.wheelset_flexible and not listed:
            continue
        if m.freq_hz > 0.45 * s.fs:
            continue  # out of the recorded band: the analyst does not list it
        f = m.freq_hz * (1.0 + rng.uniform(-0.015, 0.015))
        z = m.zeta * rng.uniform(0.7, 1.5)
        if c.physics == "torque_dependent_stiffness" and m.mesh_share > 0:
            # the analyst's value of a mesh-coupled mode: between the runs' (a test at mid torque)
            f = mode_frequency(m, c.spec, 0.5 * sum(t for _, t in c.runs)) * (1.0 + rng.uniform(-0.005, 0.005))
        lines += ["", "[[modes]]", f"name = {_v(m.name)}", f"freq_hz = {round(f, 1)}",
                  f"damping_ratio = {round(z, 4)}"]
    lines += ["", "[excitations]"]
    orders = sorted(e.polygon_mm)
    lines.append(f"polygon_orders = {_v(orders)}")
    if orders and c.physics in ("contact_loss", "none"):
        lines.append(f"polygon_amplitudes_mm = {_v([float(e.polygon_mm[o]) for o in orders])}")
    lines.append(f"mesh_harmonics = {_v(sorted(e.mesh_um))}")
    lines.append(f"pinion_orders = {_v([float(o) for o in sorted(e.pinion_n)])}")
    lines.append(f"rail_irregularity = {_v(e.rail_um > 0 and s.profile.kind == 'line')}")
    lines.append(f"contact = {_v(e.contact)}")
    ecc = [{"shaft": sh, "am": float(am), "pm": float(pm)} for sh, am, pm in e.eccentricity]
    lines.append(f"eccentricity = {_v(ecc)}")
    lines.append(f"torque_ripple_harmonics = {_v(sorted(e.ripple))}")
    lines += ["", "[structure]", f"wheelset_flexible = {_v(e.wheelset_flexible)}",
              f"torque_dependent_stiffness = {_v(e.torque_dependent_stiffness)}", ""]
    text = "\n".join(lines)
    from vibkit.config import parse_config

    parse_config(tomllib.loads(text), source=f"{c.case_id}/config.toml")  # validate
    return text


def truth(c: Case) -> dict:
    d = {"case_id": c.case_id, "description": c.description,
         "expected": {"physics": c.physics, "key": c.key, "tolerance": c.tolerance}}
    if c.runs:
        d["recordings"] = list(c.files)
        d["torque_nm"] = {f: t for f, t in c.runs}
    return d


# ------------------------------------------------------------------------------------------------
# writing
# ------------------------------------------------------------------------------------------------
def _atomic_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_case(c: Case, out_dir: str | Path) -> Path:
    from vibkit.io import uff

    folder = Path(out_dir) / c.case_id
    folder.mkdir(parents=True, exist_ok=True)
    for fname, spec, sig in signals(c):
        tmp = folder / f".{fname}.tmp.uff"
        uff.write(build(c, sig, spec), tmp, overwrite=True, binary=True)
        os.replace(tmp, folder / fname)
    _atomic_bytes(folder / "config.toml", config_text(c).encode())
    _atomic_bytes(folder / "truth.json", (json.dumps(truth(c), indent=2) + "\n").encode())
    return folder


def generate(out_dir: str | Path, only: Iterable[str] | None = None) -> list[Path]:
    """Write the cases (all, or those named in `only`) under `out_dir`; returns the case folders."""
    chosen = [case(i) for i in only] if only else list(CASES)
    return [write_case(c, out_dir) for c in chosen]


def listing() -> list[str]:
    return [f"{c.case_id:28s} {c.physics:28s} {json.dumps(c.key)}" for c in CASES]
