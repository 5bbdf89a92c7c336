"""The built-in model against the seeds' published numbers: the validation table (docs/validation.md).

Each row names the seed and its figure or table, the quantity, the seed's value, the simulation that
gives vibkit's value (a config under ``benchmarks/validation/`` and a constant-speed profile), the ratio
vibkit / seed and whether it is within the row's tolerance. The tolerances are fixed here, before any
run, by the kind of row:

- ``ratio``: a level, trend or ratio: within 25 % (0.75 <= vibkit / seed <= 1.25);
- ``frequency``: a frequency or a speed at which a frequency is crossed: within 3 %;
- ``trend``: a direction the seed states without a number (``falls``, ``rises``, ``present``):
  the sign must match.

A row marked *identified* gave a parameter of the model (its value says which); it does not count as
validation, and every other row runs with that value unchanged.

Run ``python3 benchmarks/validation_table.py`` (about a minute on one core) to print the table and write
it into docs/validation.md and the last section of notebooks/03_model_validation.ipynb;
``--fast`` evaluates only the rows that take a few seconds, ``--json`` prints the rows as JSON.
tests/model/test_validation_table.py runs the fast rows in the default suite and the whole table under
``-m slow``, and checks the committed table against a fresh run.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from vibkit.config import ModelConfig, load_config
from vibkit.model import OperatingProfile, line_amplitude, run_model, simulate
from vibkit.model.components import SEED002_RIPPLE, excitation_series
from vibkit.model.params import iso6336_mesh_stiffness, torque_stiffness_factor
from vibkit.model.simulate import modes_at_torque

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "benchmarks" / "validation"
DOC = ROOT / "docs" / "validation.md"
NOTEBOOK = ROOT / "notebooks" / "03_model_validation.ipynb"
BEGIN, END = "<!-- validation-table: begin (benchmarks/validation_table.py) -->", "<!-- validation-table: end -->"
Kind = Literal["ratio", "frequency", "trend"]
TOLERANCE = {"ratio": 0.25, "frequency": 0.03}


@dataclass(frozen=True, slots=True)
class Row:
    """One row of the table: what the seed says and how vibkit's value is obtained."""

    key: str
    seed: str  # "000", "002", ...
    where: str  # the seed's figure, table or section
    quantity: str
    seed_value: float | None  # None: a trend without a number (see `expect`)
    unit: str
    kind: Kind
    simulation: str  # config and profile
    compute: Callable[[], float]
    expect: str = ""  # trend rows: "falls" (value < 1), "rises" (value > 1), "present" (value > 1)
    identified: str = ""  # non-empty: the parameter this row gave (the row does not count)
    fast: bool = False


@dataclass(frozen=True, slots=True)
class Result:
    row: Row
    value: float

    @property
    def ratio(self) -> float | None:
        if self.row.seed_value is None or self.row.seed_value == 0:
            return None
        return self.value / self.row.seed_value

    @property
    def passed(self) -> bool:
        r = self.row
        if r.kind == "trend":
            return bool(self.value < 1.0) if r.expect == "falls" else bool(self.value > 1.0)
        ratio = self.ratio
        return ratio is not None and math.isfinite(ratio) and abs(ratio - 1.0) <= TOLERANCE[r.kind] + 1e-12

    @property
    def verdict(self) -> str:
        if self.row.identified:
            return "identified" if self.passed else "identified (missed)"
        return "pass" if self.passed else "FAIL"


# -- configs and helpers ----------------------------------------------------------------------------
@functools.cache
def config(name: str) -> ModelConfig:
    return load_config(CONFIGS / f"{name}.toml")


def _kmh_for_pinion_rpm(cfg: ModelConfig, rpm: float) -> float:
    return rpm / 60.0 / cfg.drivetrain.ratio * 2 * math.pi * cfg.drivetrain.wheel_radius_m * 3.6


def _wheel_hz(cfg: ModelConfig, v_kmh: float) -> float:
    return v_kmh / 3.6 / (2 * math.pi * cfg.drivetrain.wheel_radius_m)


@functools.cache
def _run(name: str, v_kmh: float, torque_nm: float | None, duration_s: float = 1.0, *, depth_mm: float | None = None,
         flexible: bool | None = None, mesh: bool = True, seed: int = 0, fs_out: float = 10_000.0):
    """run_model of config `name` at a constant speed and torque (the response at the internal rate)."""
    cfg = config(name)
    if depth_mm is not None:
        cfg = cfg.with_excitations(polygon_amplitudes_mm=(depth_mm,))
    if flexible is not None:
        cfg = cfg.with_structure(wheelset_flexible=flexible)
    if not mesh:
        cfg = cfg.with_excitations(mesh_harmonics=())
    prof = OperatingProfile.synthetic(duration_s=duration_s, kind="constant", v_max_kmh=v_kmh, torque_nm=torque_nm,
                                      wheel_radius_m=cfg.drivetrain.wheel_radius_m)
    return run_model(modes_at_torque(cfg, prof), prof, fs_out=fs_out, seed=seed)


def _steady(r, name: str, skip_s: float = 0.3) -> np.ndarray:
    """Channel `name` of a run without its first `skip_s` simulated (the 0.2 s warm-up included)."""
    return r.channel(name)[int(skip_s * r.fs_internal):].astype(float)


# -- seed 000 ---------------------------------------------------------------------------------------
def _s000_stress(depth_mm: float, *, flexible: bool, torque_nm: float, mesh: bool) -> np.ndarray:
    return _steady(_run("seed000", 280.0, torque_nm, 1.0, depth_mm=depth_mm, flexible=flexible, mesh=mesh), "S_HOLE")


def s000_polygon_max() -> float:
    lo, hi = (_s000_stress(d, flexible=False, torque_nm=0.0, mesh=False) for d in (0.01, 0.08))
    return float(np.max(np.abs(hi)) / np.max(np.abs(lo)))


def s000_polygon_mean() -> float:
    lo, hi = (_s000_stress(d, flexible=False, torque_nm=0.0, mesh=False) for d in (0.01, 0.08))
    return float(np.mean(np.abs(hi)) / np.mean(np.abs(lo)))


def s000_flexible() -> float:
    rigid = _s000_stress(0.01, flexible=False, torque_nm=800.0, mesh=True)
    flex = _s000_stress(0.01, flexible=True, torque_nm=800.0, mesh=True)
    return float(np.max(np.abs(flex)) / np.max(np.abs(rigid)))


def s000_gearing_range() -> float:
    s = _s000_stress(0.01, flexible=False, torque_nm=800.0, mesh=True)
    return float((s.max() - s.min()) * 1e3)  # kPa


@functools.cache
def _s000_line() -> np.ndarray:
    cfg = config("seed000_line")
    prof = OperatingProfile.synthetic(duration_s=3.0, kind="constant", v_max_kmh=300.0,
                                      wheel_radius_m=cfg.drivetrain.wheel_radius_m)
    return simulate(cfg, prof, fs_out=10_000.0, seed=1)["GB_Z"].slice_time(0.5, None).values.astype(float)


def s000_line_rms() -> float:
    x = _s000_line()
    return float(np.sqrt(np.mean((x - x.mean()) ** 2)))


def s000_line_peak() -> float:
    return float(np.max(np.abs(_s000_line())))


@functools.cache
def _s000_sweep() -> tuple[np.ndarray, np.ndarray]:
    """Amplitude of the 20th wheel order at GB_Z over constant speeds (linear contact: small-signal)."""
    cfg = config("seed000").with_excitations(contact="linear", mesh_harmonics=())
    speeds = np.arange(170.0, 311.0, 2.5)
    amp = []
    for v in speeds:
        prof = OperatingProfile.synthetic(duration_s=0.4, kind="constant", v_max_kmh=float(v), torque_nm=0.0)
        rec = simulate(cfg, prof, fs_out=5000.0)
        amp.append(line_amplitude(rec["GB_Z"].values[500:], 5000.0, 20 * _wheel_hz(cfg, float(v))))
    return speeds, np.array(amp)


def _resonant_speed(lo: float, hi: float) -> float:
    v, a = _s000_sweep()
    sel = np.flatnonzero((v >= lo) & (v <= hi))
    i = int(sel[np.argmax(a[sel])])
    if 0 < i < v.size - 1:  # parabolic interpolation of the peak
        y0, y1, y2 = np.log(a[i - 1 : i + 2])
        d = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
        return float(v[i] + d * (v[1] - v[0]))
    return float(v[i])


@functools.cache
def _s000_force_sweep() -> tuple[np.ndarray, np.ndarray]:
    """Amplitude of the 20th-order wheel-rail force over constant speeds (linear contact, 1 um polygon)."""
    cfg = config("seed000").with_excitations(contact="linear", mesh_harmonics=(), polygon_amplitudes_mm=(0.001,))
    speeds = np.arange(280.0, 461.0, 10.0)
    amp = []
    for v in speeds:
        prof = OperatingProfile.synthetic(duration_s=0.4, kind="constant", v_max_kmh=float(v), torque_nm=0.0)
        r = run_model(cfg, prof, fs_out=5000.0)
        f = r.contact_force_n[int(0.15 * r.fs_internal):, 0].astype(float)
        amp.append(line_amplitude(f, r.fs_internal, 20 * _wheel_hz(cfg, float(v))))
    return speeds, np.array(amp)


def s000_force_peak_speed() -> float:
    v, a = _s000_force_sweep()
    i = int(np.argmax(a))
    if 0 < i < v.size - 1:
        y0, y1, y2 = np.log(a[i - 1 : i + 2])
        return float(v[i] + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2) * (v[1] - v[0]))
    return float(v[i])


# -- seed 002 ---------------------------------------------------------------------------------------
S002_TORQUE = 700.0  # N m: Fig. 16, the motor torque at 300 km/h fluctuates 400-1000 N m about it


def _s002(torque_nm: float, depth_mm: float = 0.02):
    return _run("seed002", 300.0, torque_nm, 1.0, depth_mm=depth_mm, fs_out=10_000.0)


def _s002_line(torque_nm: float, harmonic: int, what: str) -> float:
    cfg = config("seed002")
    fw = _wheel_hz(cfg, 300.0)
    r = _s002(torque_nm)
    f = {"polygon": 20 * fw, "mesh": cfg.drivetrain.gear_teeth * fw}[what] * harmonic
    return line_amplitude(_steady(r, "GB_Z"), r.fs_internal, f)


def s002_ratio(harmonic: int, what: str) -> Callable[[], float]:
    def f() -> float:
        return _s002_line(S002_TORQUE, harmonic, what) / _s002_line(0.0, harmonic, what)
    return f


def s002_contact_loss_depth() -> float:
    """Smallest 20th-order depth (mm) at which the minimum wheel-rail force reaches 0 (linear in between)."""
    depths = np.arange(0.01, 0.0801, 0.005)
    runs = [_s002(S002_TORQUE, float(d)) for d in depths]
    fmin = np.array([r.contact_force_n[int(0.3 * r.fs_internal):].min() for r in runs])
    k = int(np.argmax(fmin <= 0.0)) if np.any(fmin <= 0.0) else -1
    if k <= 0:
        return float("nan") if k < 0 else float(depths[0])
    return float(depths[k - 1] + (depths[k] - depths[k - 1]) * fmin[k - 1] / (fmin[k - 1] - fmin[k]))


def s002_stress(torque_nm: float, what: str) -> Callable[[], float]:
    def f() -> float:
        s = _steady(_s002(torque_nm), "S_A")
        return float({"mean": s.mean(), "max": s.max(), "min": s.min(), "range": s.max() - s.min()}[what])
    return f


def s002_range_ratio() -> float:
    return s002_stress(S002_TORQUE, "range")() / s002_stress(0.0, "range")()


def s002_ripple(h: int) -> Callable[[], float]:
    """The motor torque's h-th harmonic of the electrical frequency, % of the mean (the model's excitation)."""
    def f() -> float:
        from vibkit.model import build_model

        cfg = config("seed002").with_excitations(torque_ripple_harmonics=(6, 12, 18))
        m = build_model(cfg)
        fs = 40_000.0
        t = np.arange(int(fs)) / fs
        fw = _wheel_hz(cfg, 300.0)
        ex = excitation_series(m, t, fw * t, np.full(t.size, fw), np.full(t.size, S002_TORQUE), None, np.zeros(t.size))
        fel = cfg.drivetrain.motor_pole_pairs * cfg.drivetrain.ratio * fw
        return 100 * line_amplitude(ex.U[:, 0], fs, h * fel) / S002_TORQUE
    return f


# -- seed 003 ---------------------------------------------------------------------------------------
def s003_mode(name: str, torque_nm: float) -> float:
    cfg = config("seed003")
    prof = OperatingProfile.synthetic(duration_s=1.0, kind="constant", v_max_kmh=150.0, torque_nm=torque_nm)
    return next(m.freq_hz for m in modes_at_torque(cfg, prof).modes if m.name == name)


def s003_mesh_amp_ratio(rpm: float) -> Callable[[], float]:
    """Mesh-frequency amplitude at GB_Z, 1500 N m over 500 N m, at a pinion speed."""
    def f() -> float:
        cfg = config("seed003")
        v = _kmh_for_pinion_rpm(cfg, rpm)
        fm = cfg.drivetrain.gear_teeth * _wheel_hz(cfg, v)
        amps = []
        for tq in (500.0, 1500.0):
            r = _run("seed003", v, tq, 1.0)
            amps.append(line_amplitude(_steady(r, "GB_Z"), r.fs_internal, fm))
        return amps[1] / amps[0]
    return f


def s003_mesh_stiffness_kn_per_mm(torque_nm: float) -> float:
    k = iso6336_mesh_stiffness(35, 85, mn_mm=6.0, alpha_n_deg=20.0, beta_deg=18.0, b_mm=65.0)
    return float(k * torque_stiffness_factor(torque_nm, 1000.0, kind="mesh")) / 1e6


# -- seed 004 ---------------------------------------------------------------------------------------
@functools.cache
def _s004():
    cfg = config("seed004")
    v = _kmh_for_pinion_rpm(cfg, 4100.0)
    prof = OperatingProfile.synthetic(duration_s=2.6, kind="constant", v_max_kmh=v, torque_nm=1300.0)
    return simulate(cfg, prof, fs_out=12_800.0).slice_time(0.5, None), v


def s004_intensity() -> float:
    from vibkit.diagnostics.intensity import vibration_intensity

    rec, _ = _s004()
    return float(vibration_intensity(rec, channels=["GB_X", "GB_Y", "GB_Z"], window_s=2.0).vibration_intensity_mm_s)


def s004_top_peak_hz() -> float:
    """Frequency of the largest line of the GB_Z acceleration spectrum, relative to the nearer of f_N, 2 f_N."""
    rec, v = _s004()
    x = rec["GB_Z"].values.astype(float)
    fs = rec["GB_Z"].fs
    spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size)))
    f = np.fft.rfftfreq(x.size, 1 / fs)
    sel = f > 20.0
    f_top = float(f[sel][np.argmax(spec[sel])])
    fn = 85 * _wheel_hz(config("seed004"), v)
    return f_top / min((fn, 2 * fn), key=lambda g: abs(f_top - g)) * 2391.7  # on the seed's f_N scale


def s004_sidebands(shaft: str) -> Callable[[], float]:
    """Mean sideband f_N +- f_shaft over the level 0.37 f_shaft beside them (> 1: a sideband is present)."""
    def f() -> float:
        rec, v = _s004()
        cfg = config("seed004")
        x = rec["GB_Z"].values.astype(float)
        fs = rec["GB_Z"].fs
        fw = _wheel_hz(cfg, v)
        fn = 85 * fw
        fsh = fw * (cfg.drivetrain.ratio if shaft == "pinion" else 1.0)
        on = np.mean([line_amplitude(x, fs, fn + s * fsh) for s in (-1, 1)])
        off = np.mean([line_amplitude(x, fs, fn + s * 0.63 * fsh) for s in (-1, 1)])
        return on / max(off, 1e-12)
    return f


# -- the rows (tolerances fixed by their kind, before running) -------------------------------------
S000 = "seed000.toml, 280 km/h constant, 1 s (+0.2 s warm-up; first 0.3 s skipped)"
S002 = f"seed002.toml, 300 km/h constant, {S002_TORQUE:.0f} N m vs 0, 0.02 mm, 1 s (+0.2 s warm-up; first 0.3 s skipped)"
ROWS: tuple[Row, ...] = (
    Row("s000_polygon_max", "000", "3.1, Fig. 14", "peak abs. stress, polygon 0.08 mm / 0.01 mm", 50.0, "-", "ratio",
        S000 + ", no torque, no mesh", s000_polygon_max),
    Row("s000_polygon_mean", "000", "3.1, Fig. 14", "mean abs. stress, polygon 0.08 mm / 0.01 mm", 2.5, "-", "ratio",
        S000 + ", no torque, no mesh", s000_polygon_mean),
    Row("s000_flexible", "000", "3.3, Fig. 17", "peak abs. stress, flexible / rigid wheelset (367 / 114 kPa)",
        367194 / 114489, "-", "ratio", S000 + ", 800 N m, mesh 1-2, wheelset_flexible on/off (modes in the rotating frame)", s000_flexible),
    Row("s000_gearing_range", "000", "3.2, Fig. 15", "stress range with gearing (-80..100 kPa)", 180.0, "kPa", "ratio",
        S000 + ", 800 N m, mesh 1-2", s000_gearing_range),
    Row("s000_line_rms", "000", "2.3, Fig. 7", "line test GB_Z RMS at 300 km/h", 63.6, "m/s^2", "ratio",
        "seed000_line.toml (seed 001's measured polygon), 300 km/h, 3 s, seed 1", s000_line_rms),
    Row("s000_line_peak", "000", "2.3, Fig. 7", "line test GB_Z peak at 300 km/h", 600.0, "m/s^2", "ratio",
        "seed000_line.toml, as above", s000_line_peak),
    Row("s000_res_405", "000", "3.1, Fig. 12", "speed of the 20th-order resonance on the 405 Hz mode", 200.0, "km/h",
        "frequency", "seed000.toml, linear contact, 170-310 km/h every 2.5 km/h, 0.4 s each",
        lambda: _resonant_speed(170.0, 240.0), fast=False),
    Row("s000_res_578", "000", "3.1, Fig. 12", "speed of the 20th-order resonance on the 578 Hz mode", 280.0, "km/h",
        "frequency", "as above", lambda: _resonant_speed(240.0, 310.0)),
    Row("s000_force_peak", "000", "3.1, Fig. 11", "speed of the largest 20th-order wheel-rail force (P1, ~750 Hz)",
        360.0, "km/h", "frequency", "seed000.toml, linear contact, 1 um, 280-460 km/h every 10 km/h, 0.4 s each",
        s000_force_peak_speed, identified="rail_mass_kg 71 (default 60) in seed000*.toml and seed002.toml"),
    Row("s002_578", "002", "III.A, Fig. 7", "GB_Z at 578 Hz, torque / no torque (33 / 21 m/s^2)", 33 / 21, "-",
        "ratio", S002, s002_ratio(1, "polygon")),
    Row("s002_1156", "002", "III.A, Fig. 7", "GB_Z at 1156 Hz, torque / no torque (46 / 11 m/s^2)", 46 / 11, "-",
        "ratio", S002, s002_ratio(2, "polygon")),
    Row("s002_2450", "002", "III.A, Fig. 7", "GB_Z at the mesh 2450 Hz, torque / no torque (17 / 2 m/s^2)", 17 / 2,
        "-", "ratio", S002, s002_ratio(1, "mesh")),
    Row("s002_578_abs", "002", "III.A, Fig. 7", "GB_Z at 578 Hz with torque", 33.0, "m/s^2", "ratio", S002,
        lambda: _s002_line(S002_TORQUE, 1, "polygon")),
    Row("s002_contact_loss", "002", "III.A, Fig. 10", "polygon depth from which the min wheel-rail force is 0",
        0.02, "mm", "ratio", "seed002.toml, 300 km/h, 700 N m, depths 0.01-0.08 mm every 0.005 mm",
        s002_contact_loss_depth),
    Row("s002_mean_t", "002", "III.B, Fig. 13", "stress mean at point A with torque", 3.87, "MPa", "ratio", S002,
        s002_stress(S002_TORQUE, "mean"),
        identified="the default stress_bracket_mpa_per_kn (0.8) was set from it"),
    Row("s002_range_t", "002", "III.B, Fig. 13", "stress range with torque (-5.11..13.3 MPa)", 18.41, "MPa", "ratio",
        S002, s002_stress(S002_TORQUE, "range")),
    Row("s002_mean_0", "002", "III.B, Fig. 13", "stress mean at point A without torque", 0.94, "MPa", "ratio", S002,
        s002_stress(0.0, "mean")),
    Row("s002_range_0", "002", "III.B, Fig. 13", "stress range without torque (-7.01..7.33 MPa)", 14.34, "MPa",
        "ratio", S002, s002_stress(0.0, "range")),
    Row("s002_range_ratio", "002", "III.B, Figs. 13-14", "stress range, torque / no torque", 18.41 / 14.34, "-",
        "ratio", S002, s002_range_ratio),
    *(Row(f"s002_ripple_{h}", "002", "IV.A, Fig. 16", f"torque ripple {h}X of the electrical frequency", v * 100, "%",
          "ratio", "seed002.toml + torque_ripple_harmonics [6, 12, 18], 300 km/h, 700 N m: the motor torque",
          s002_ripple(h), identified="the default torque_ripple_fractions are these values", fast=True)
      for h, v in SEED002_RIPPLE.items()),
    Row("s003_mode8_1000", "003", "Table 2", "mode 8 at 1000 N m (from mode 8 at 500 and 1500 N m)", 1864.52, "Hz",
        "frequency", "seed003.toml (mesh_share of mode 8 fitted to 500/1500 N m)",
        lambda: s003_mode("mode-8", 1000.0), fast=True),
    Row("s003_mode8_1500", "003", "Table 2", "mode 8 at 1500 N m", 1872.10, "Hz", "frequency", "seed003.toml",
        lambda: s003_mode("mode-8", 1500.0), identified="mode 8's mesh_share and freq_hz", fast=True),
    Row("s003_mode7_shift", "003", "Table 2", "mode 7 shift 500 -> 1500 N m (1752 -> 1720 Hz)", 1720.27 - 1752.0, "Hz",
        "ratio", "seed003.toml", lambda: s003_mode("mode-7", 1500.0) - s003_mode("mode-7", 500.0), fast=True),
    Row("s003_mesh_2250", "003", "Figs. 6-7", "mesh-line amplitude at 2250 rpm, 1500 / 500 N m", None, "-", "trend",
        "seed003.toml, 2250 rpm (144 km/h) constant, 1 s", s003_mesh_amp_ratio(2250.0), expect="falls"),
    Row("s003_mesh_3000", "003", "Figs. 6, 8", "mesh-line amplitude at 3000 rpm, 1500 / 500 N m", None, "-", "trend",
        "seed003.toml, 3000 rpm (192 km/h) constant, 1 s", s003_mesh_amp_ratio(3000.0), expect="falls"),
    Row("s003_kmesh_1000", "003", "Table 3", "mean mesh stiffness at 1000 N m (ISO 6336-1 in vibkit)", 1108.22,
        "kN/mm", "ratio", "vibkit.model.params.iso6336_mesh_stiffness, seed gear",
        lambda: s003_mesh_stiffness_kn_per_mm(1000.0), fast=True),
    Row("s003_kmesh_trend", "003", "Table 3", "mesh stiffness 1500 / 500 N m (909 -> 1243 kN/mm)", 1242.83 / 909.28,
        "-", "ratio", "torque_stiffness_factor",
        lambda: s003_mesh_stiffness_kn_per_mm(1500.0) / s003_mesh_stiffness_kn_per_mm(500.0),
        identified="torque_stiffness_factor is this table", fast=True),
    Row("s004_intensity", "004", "4.2, Fig. 20", "vibration intensity at rated (560 kW, 4100 rpm)", 21.317, "mm/s",
        "ratio", "seed004.toml, 4100 rpm (274 km/h), 1300 N m, 2.6 s at 12.8 kHz", s004_intensity),
    Row("s004_top_peak", "004", "4.1, Figs. 14-16", "largest acceleration line (at f_N or 2 f_N)", 2391.7, "Hz",
        "frequency", "seed004.toml, as above", s004_top_peak_hz),
    Row("s004_sb_pinion", "004", "4.1, Figs. 14-16", "sidebands f_N +- f_Z1 (pinion) over the floor beside", None,
        "-", "trend", "seed004.toml, as above", s004_sidebands("pinion"), expect="present"),
    Row("s004_sb_gear", "004", "4.1, Figs. 14-16", "sidebands f_N +- f_Z2 (gear) over the floor beside", None, "-",
        "trend", "seed004.toml, as above", s004_sidebands("gear"), expect="present"),
)


# -- identification (python3 benchmarks/validation_table.py --identify; the configs hold the results) -----
def identify_rail_mass(target_kmh: float = 360.0) -> float:
    """rail_mass_kg that puts seed 000's largest 20th-order wheel-rail force (Fig. 11) at `target_kmh`."""
    global config
    base = load_config(CONFIGS / "seed000.toml")
    keep = config
    lo, hi = 60.0, 90.0
    try:
        for _ in range(8):
            mid = 0.5 * (lo + hi)
            cfg = base.replace(model={**base.model, "rail_mass_kg": mid})
            config = lambda name, c=cfg: c  # noqa: E731
            _s000_force_sweep.cache_clear()
            lo, hi = (mid, hi) if s000_force_peak_speed() > target_kmh else (lo, mid)
    finally:
        config = keep
        _s000_force_sweep.cache_clear()
    return 0.5 * (lo + hi)


def identify_seed000_stress() -> tuple[float, float]:
    """(stress_modal_mpa_per_mm, stress_bracket_mpa_per_kn) of seed 000's hotspot from its 3.2: the peak 40 kPa
    without gearing (0.01 mm, 280 km/h, no torque) and the mean 27 kPa with gearing at 800 N m.

    The stress is linear in both coefficients: runs with unit coefficients, then a 2x2 fixed point.
    """
    from scipy.optimize import brentq

    base = load_config(CONFIGS / "seed000.toml")

    def s(sm: float, sb: float, torque: float, mesh: bool) -> np.ndarray:
        cfg = base.replace(model={**base.model, "stress_modal_mpa_per_mm": sm, "stress_bracket_mpa_per_kn": sb})
        cfg = cfg if mesh else cfg.with_excitations(mesh_harmonics=())
        prof = OperatingProfile.synthetic(duration_s=1.0, kind="constant", v_max_kmh=280.0, torque_nm=torque)
        return _steady(run_model(cfg, prof), "S_HOLE")

    mean_b, mean_m = s(0.0, 1.0, 800.0, True).mean(), s(1.0, 0.0, 800.0, True).mean()
    a, b = s(1.0, 0.0, 0.0, False), s(0.0, 1.0, 0.0, False)
    sm = 0.0
    for _ in range(10):
        sb = (0.027 - sm * mean_m) / mean_b
        sm = brentq(lambda x, sb=sb: float(np.max(np.abs(x * a + sb * b))) - 0.040, 1e-3, 1e3)
    return sm, sb


def evaluate(rows: tuple[Row, ...] = ROWS, *, fast: bool = False) -> list[Result]:
    """vibkit's value for every row (only the fast ones with `fast`)."""
    return [Result(r, float(r.compute())) for r in rows if r.fast or not fast]


def _fmt(x: float | None) -> str:
    if x is None or not math.isfinite(x):
        return "-" if x is None else "n/a"
    a = abs(x)
    return f"{x:.3g}" if a < 100 or a >= 1e5 else f"{x:.0f}"


def markdown(results: list[Result]) -> str:
    """The table as markdown (one row per result)."""
    lines = [
        "| seed | where | quantity | seed | vibkit | ratio | tolerance | verdict | simulation |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for res in results:
        r = res.row
        tol = {"ratio": "25 %", "frequency": "3 %", "trend": r.expect}[r.kind]
        seed = r.expect if r.seed_value is None else f"{_fmt(r.seed_value)} {r.unit}".replace(" -", "")
        val = f"{_fmt(res.value)} {r.unit}".replace(" -", "")
        verdict = res.verdict + (f" ({r.identified})" if r.identified else "")
        lines.append(f"| {r.seed} | {r.where} | {r.quantity} | {seed} | {val} | {_fmt(res.ratio)} | {tol} | "
                     f"{verdict} | {r.simulation} |")
    n = sum(1 for x in results if not x.row.identified)
    ok = sum(1 for x in results if not x.row.identified and x.passed)
    lines.append("")
    lines.append(f"{ok} of {n} validation rows within tolerance ({len(results) - n} rows identified parameters "
                 "and do not count).")
    return "\n".join(lines)


def write_doc(table: str, path: Path = DOC) -> None:
    text = path.read_text()
    a, b = text.index(BEGIN) + len(BEGIN), text.index(END)
    path.write_text(text[:a] + "\n" + table + "\n" + text[b:])


def write_notebook(table: str, path: Path = NOTEBOOK) -> None:
    """Put the table into the notebook's cell tagged ``validation-table`` (its last section)."""
    nb = json.loads(path.read_text())
    for cell in nb["cells"]:
        if "validation-table" in cell.get("metadata", {}).get("tags", []):
            head = "## 4. The seeds' published numbers, side by side\n\n" \
                   "Generated by `benchmarks/validation_table.py` (docs/validation.md says what each row means and " \
                   "what the model cannot reproduce).\n\n"
            cell["source"] = (head + table).splitlines(keepends=True)
            break
    else:
        raise SystemExit(f"{path}: no cell tagged 'validation-table'")
    path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n")


def committed_values(path: Path = DOC) -> dict[str, str]:
    """quantity -> the vibkit column of the table committed in docs/validation.md."""
    text = path.read_text()
    body = text[text.index(BEGIN) + len(BEGIN) : text.index(END)]
    out = {}
    for line in body.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 9 and cells[0] not in ("seed", "---"):
            out[f"{cells[0]}:{cells[2]}"] = cells[4]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fast", action="store_true", help="only the rows that take a few seconds")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    ap.add_argument("--no-write", action="store_true", help="do not write docs/validation.md and the notebook")
    ap.add_argument("--identify", action="store_true", help="print the identified parameters and stop")
    args = ap.parse_args(argv)
    if args.identify:
        print(f"rail_mass_kg = {identify_rail_mass():.1f}   (seed000*.toml, seed002.toml)")
        sm, sb = identify_seed000_stress()
        print(f"stress_modal_mpa_per_mm = {sm:.3f}, stress_bracket_mpa_per_kn = {sb:.5f}   (seed000.toml)")
        return 0
    results = evaluate(fast=args.fast)
    table = markdown(results)
    if args.json:
        print(json.dumps([{"key": x.row.key, "seed": x.row.seed, "quantity": x.row.quantity,
                           "seed_value": x.row.seed_value, "vibkit": x.value, "ratio": x.ratio,
                           "verdict": x.verdict} for x in results], indent=1))
    else:
        print(table)
    if not (args.fast or args.no_write):
        write_doc(table)
        write_notebook(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
