"""Why two rows of the validation table miss (docs/validation.md, "What the model cannot reproduce").

Prints the numbers that page quotes for the two misses issue 17 names, from the same configs and runs as
benchmarks/validation_table.py (about 15 s on one core):

1. seed 000 3.3 (flexible / rigid peak housing stress): the lines of vibkit's S_HOLE stress at 280 km/h,
   800 N m, rigid and flexible wheelset, the modes in the fixed and in the rotating frame (the wheel rate f
   and its multiples, the 20th order and its wheel-order sidebands, the mesh), with the mean and the peak,
   the GB_Z mesh line's wheel-order sidebands, and again with seed 004's run-out TE. In the fixed frame the
   flexible wheelset adds no rotation line; in the rotating frame the static sag turns with the wheel:
   lines at 2f, 4f, 6f (no f: see docs/validation.md) and even-order sidebands.
2. seed 002 Fig. 10 (contact loss from 0.02 mm): the 20th-order wheel-rail force per um of polygon
   (linear contact, 1 um) at seed 002's 577.6 Hz, rigid and flexible wheelset, and how the track's
   damping and the tread move it and seed 000's Fig. 11 force peak (the row s000_force_peak) with it.

Run ``python3 benchmarks/validation_misses.py``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import validation_table as vt

from vibkit.model import OperatingProfile, line_amplitude, run_model
from vibkit.model.simulate import modes_at_torque


def seed000_flexible_lines() -> None:
    cfg = vt.config("seed000")
    fw = vt._wheel_hz(cfg, 280.0)
    print(
        f"seed 000 3.3: S_HOLE at 280 km/h, 800 N m, 0.01 mm (wheel rate f = {fw:.1f} Hz), line amplitudes kPa"
    )
    prof = OperatingProfile.synthetic(
        duration_s=1.0, kind="constant", v_max_kmh=280.0, torque_nm=800.0, wheel_radius_m=0.43
    )
    peaks = {}
    for label, flex, frame in (
        ("rigid            ", False, "fixed"),
        ("flexible, fixed  ", True, "fixed"),
        ("flexible, rotating", True, "rotating"),  # seed000.toml's frame (the table's 3.3 row)
    ):
        c = cfg.with_structure(wheelset_flexible=flex).replace(model={**cfg.model, "wheelset_frame": frame})
        r = run_model(modes_at_torque(c, prof), prof, fs_out=10_000.0)
        s = vt._steady(r, "S_HOLE")
        g = vt._steady(r, "GB_Z")
        lines = {
            k: 1e3 * line_amplitude(s, r.fs_internal, h * fw)
            for k, h in (
                ("f", 1),
                ("2f", 2),
                ("4f", 4),
                ("6f", 6),
                ("18f", 18),
                ("20f", 20),
                ("22f", 22),
                ("40f", 40),
                ("85f (mesh)", 85),
            )
        }
        text = ", ".join(f"{k} {v:.2f}" for k, v in lines.items())
        peaks[label] = np.abs(s).max()
        print(
            f"  {label}: {text}; mean {1e3 * s.mean():.1f}, max |s| {1e3 * peaks[label]:.1f}, "
            f"max |s - mean| {1e3 * np.abs(s - s.mean()).max():.1f}"
        )
        mesh = line_amplitude(g, r.fs_internal, 85 * fw)
        side = ", ".join(
            f"{k:+d} {20 * np.log10(max(line_amplitude(g, r.fs_internal, (85 + k) * fw), 1e-12) / mesh):.1f}"
            for k in (-6, -4, -2, 2, 4, 6)
        )
        print(f"    GB_Z mesh line {mesh:.3f} m/s^2; wheel-order sidebands dB re mesh: {side}")
    rigid = peaks["rigid            "]
    print(
        f"  flexible / rigid max |s|: fixed {peaks['flexible, fixed  '] / rigid:.2f}, "
        f"rotating {peaks['flexible, rotating'] / rigid:.2f} (seed 3.21)"
    )


def seed000_runout_lines() -> None:
    """The same run with seed 004's shaft-rate TE (run-out 0.5 F_p = 13.7 um, te_shaft_um)."""
    base = vt.config("seed000")
    fw = vt._wheel_hz(base, 280.0)
    cfg = base.replace(model={**base.model, "te_shaft_um": 13.7, "wheelset_frame": "fixed"})  # as documented
    prof = OperatingProfile.synthetic(
        duration_s=1.0, kind="constant", v_max_kmh=280.0, torque_nm=800.0, wheel_radius_m=0.43
    )
    peaks = {}
    for flex in (False, True):
        r = run_model(
            modes_at_torque(cfg.with_structure(wheelset_flexible=flex), prof), prof, fs_out=10_000.0
        )
        s = vt._steady(r, "S_HOLE")
        peaks[flex] = np.abs(s).max()
        print(
            f"  te_shaft_um 13.7, {'flexible' if flex else 'rigid   '}: f {1e3 * line_amplitude(s, r.fs_internal, fw):.2f}, "
            f"pinion rate {1e3 * line_amplitude(s, r.fs_internal, fw * cfg.drivetrain.ratio):.2f}, "
            f"max |s| {1e3 * peaks[flex]:.1f}"
        )
    print(f"  flexible / rigid peak with the run-out: {peaks[True] / peaks[False]:.2f}")


def _force_per_um(name: str, v_kmh: float, *, flexible: bool = False, **model: object) -> float:
    cfg = vt.config(name)
    cfg = cfg.replace(model={**cfg.model, **model}).with_structure(wheelset_flexible=flexible)
    cfg = cfg.with_excitations(contact="linear", mesh_harmonics=(), polygon_amplitudes_mm=(0.001,))
    prof = OperatingProfile.synthetic(
        duration_s=0.4,
        kind="constant",
        v_max_kmh=v_kmh,
        torque_nm=0.0,
        wheel_radius_m=cfg.drivetrain.wheel_radius_m,
    )
    r = run_model(cfg, prof, fs_out=5000.0)
    f = r.contact_force_n[int(0.15 * r.fs_internal) :, 0].astype(float)
    return line_amplitude(f, r.fs_internal, 20 * vt._wheel_hz(cfg, v_kmh)) / 1e3  # kN per um


def seed002_force_per_um() -> None:
    print(
        "seed 002 Fig. 10: 20th-order wheel-rail force per um of polygon, kN/um (loss at 0.02 mm needs "
        "70 kN / 20 um = 3.5)"
    )
    print(f"  seed002.toml, rigid wheelset: {_force_per_um('seed002', 300.0):.2f}")
    print(
        f"  seed002.toml, flexible wheelset (seed 000's modes): {_force_per_um('seed002', 300.0, flexible=True):.2f}"
    )
    speeds = np.arange(280.0, 461.0, 20.0)
    for label, model in (
        ("as configured", {}),
        ("track_damping 60 kN s/m", {"track_damping_ns_per_m": 6e4}),
        ("tread worn (LM)", {"tread": "worn"}),
        ("both", {"tread": "worn", "track_damping_ns_per_m": 6e4}),
    ):
        curve = np.array([_force_per_um("seed000", float(v), **model) for v in speeds])
        print(
            f"  {label:24s}: seed 002 at 577.6 Hz {_force_per_um('seed002', 300.0, **model):.2f}; seed 000 "
            f"Fig. 11 peak {curve.max():.2f} at {speeds[int(np.argmax(curve))]:.0f} km/h (seed: 360)"
        )


if __name__ == "__main__":
    seed000_flexible_lines()
    seed000_runout_lines()
    seed002_force_per_um()
