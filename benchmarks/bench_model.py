"""Benchmark: 60 s of a line-test run at 10 kHz output, all terms on, vs scipy solve_ivp of the same model.

Run once: ``python3 benchmarks/bench_model.py`` (one core). vibkit's fixed-step Newmark kernel (numba)
simulates the whole run; scipy's ``solve_ivp`` (RK45, the obvious baseline) integrates the same equations
(same M, C, K0, the same remainder forces and excitation series, evaluated per call) over a short window,
and its time is scaled to the full duration. Both are compared on that window (relative RMS difference of
the housing acceleration) so the ratio is between two solutions of one model.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from vibkit.config import Eccentricity, load_config
from vibkit.model import (
    OperatingProfile,
    run_model,
    sensor_for,
    simulate,
)
from vibkit.model.components import TrackProfile, excitation_series, motor_torque_from_speed
from vibkit.model.simulate import _initial_state, _remainder, _slip_hz


def all_terms_config():
    base = load_config(
        os.path.join(os.path.dirname(__file__), "..", "vibkit", "data", "seed_gearbox.toml")
    )
    return base.with_excitations(
        polygon_orders=(20,),
        polygon_amplitudes_mm=(0.03,),
        mesh_harmonics=(1, 2, 3),
        contact="hertz",
        rail_irregularity=True,
        eccentricity=(Eccentricity("pinion", 0.1, 0.1),),
        torque_ripple_harmonics=(6, 12, 18),
        pinion_orders=(1.0,),
    ).with_structure(wheelset_flexible=True, torque_dependent_stiffness=True).replace(
        model={**base.model, "mesh_backlash_um": 150.0}  # tooth separation
    )


def ivp_window(cfg, prof, t0: float, t1: float, fs_int: float, seed: int):
    """solve_ivp (RK45, rtol 1e-6) of the same model from the vibkit state at t0; GB_Z at the internal times."""
    from scipy.integrate import solve_ivp

    ref = run_model(cfg, prof, t_start=t0, t_end=t1, seed=seed)
    m = ref.model
    n = m.ndof
    p = m.params
    R = cfg.drivetrain.wheel_radius_m
    tq_prof = (
        motor_torque_from_speed(prof.t, prof.wheel_hz, m)
        if prof.torque_nm is None
        else prof.torque_nm
    )
    slip = _slip_hz(m, prof.wheel_hz, tq_prof)
    slip_cum = np.concatenate([[0.0], np.cumsum(0.5 * (slip[1:] + slip[:-1]) * np.diff(prof.t))])
    t_lo = ref.t0
    x_lo = 2 * np.pi * R * float(prof.wheel_revs_at(np.array([t_lo]))[0])
    x_hi = (
        2
        * np.pi
        * R
        * float(prof.wheel_revs_at(np.array([ref.t0 + ref.y.shape[0] / ref.fs_internal]))[0])
    )
    track = None  # the same seeded profile as vibkit's (same span, same grid)
    if cfg.excitations.rail_irregularity:
        track = TrackProfile(
            x_lo - 1.0,
            x_hi + 1.0,
            av=p["rail_psd_av"],
            a_s=p["rail_roughness_psd"],
            min_wavelength_m=p["rail_min_wavelength_m"],
            seed=seed,
        )
    v_mean = max(float(np.mean(prof.wheel_hz)) * 2 * np.pi * R, 1.0)
    c0 = 2 * p["creep_coefficient_n"] * R**2 / v_mean
    C = m.C.copy()
    ic = m.index("theta_g")
    C[ic, ic] += c0
    Minv = np.linalg.inv(m.M)
    hertz = cfg.excitations.contact == "hertz"
    tds = cfg.structure.torque_dependent_stiffness

    def rhs(t: float, s: np.ndarray) -> np.ndarray:
        x, v = s[:n], s[n:]
        tt = np.array([t])
        ex = excitation_series(
            m,
            tt,
            prof.wheel_revs_at(tt),
            prof.wheel_hz_at(tt),
            np.interp(tt, prof.t, tq_prof),
            track,
            2 * np.pi * np.interp(tt, prof.t, slip_cum),
        )
        h = _remainder(m, x, v, ex, 0, hertz, tds, c0, ic, theta=2 * np.pi * float(prof.wheel_revs_at(tt)[0]),
                       omega=2 * np.pi * float(prof.wheel_hz_at(tt)[0]))
        a = Minv @ (m.B @ ex.U[0] + h - C @ v - m.K @ x)
        return np.concatenate([v, a])

    # both start from the same static state at the first internal time (warm-up included)
    t_eval = ref.t
    first = t_eval[:1]
    ex0 = excitation_series(
        m,
        first,
        prof.wheel_revs_at(first),
        prof.wheel_hz_at(first),
        np.interp(first, prof.t, tq_prof),
        track,
        2 * np.pi * np.interp(first, prof.t, slip_cum),
    )
    xs, vs, _ = _initial_state(m, ex0, C, hertz, tds, c0, ic, 2 * np.pi * float(prof.wheel_revs_at(first)[0]),
                               2 * np.pi * float(prof.wheel_hz_at(first)[0]))
    sensor = m.sensor_rows(sensor_for("GB_Z", p))[0]
    tic = time.perf_counter()
    sol = solve_ivp(
        rhs,
        (t_eval[0], t_eval[-1]),
        np.concatenate([xs, vs]),
        method="RK45",
        t_eval=t_eval,
        rtol=1e-6,
        atol=1e-12,
        max_step=1.0 / fs_int,
    )
    el = time.perf_counter() - tic
    # accelerations of the ivp solution from its RHS at each output time
    gbz = np.array([sensor @ rhs(t, y)[n:] for t, y in zip(sol.t, sol.y.T, strict=True)])
    return el, sol.t, gbz, ref.channel("GB_Z").astype(float)[: sol.t.size], sol.nfev


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--fs", type=float, default=10_000.0)
    ap.add_argument(
        "--ivp-window", type=float, default=0.05, help="solve_ivp window (s), scaled to --duration"
    )
    ap.add_argument(
        "--wheelset-frame", choices=("fixed", "rotating"), default="fixed",
        help="[model] wheelset_frame of the flexible wheelset (default fixed)",
    )
    args = ap.parse_args()
    cfg = all_terms_config()
    cfg = cfg.replace(model={**cfg.model, "wheelset_frame": args.wheelset_frame})
    prof = OperatingProfile.synthetic(duration_s=args.duration, v_max_kmh=300.0)
    simulate(
        cfg, OperatingProfile.synthetic(duration_s=0.2, kind="constant"), fs_out=args.fs
    )  # numba compile/cache
    tic = time.perf_counter()
    rec = simulate(cfg, prof, fs_out=args.fs, seed=0)
    t_vibkit = time.perf_counter() - tic
    fs_int = float(rec.metadata["model_fs_internal_hz"])
    # solve_ivp on a window at cruise (t = 0.5 duration), starting both from the static state
    t0 = 0.5 * args.duration
    # a short warm-up for the window (both solvers start from the same static state)
    cfg_w = cfg.replace(model={**cfg.model, "warmup_s": 0.01})
    el, t_ivp, g_ivp, g_vk, nfev = ivp_window(cfg_w, prof, t0, t0 + args.ivp_window, fs_int, 0)
    # compare at the output rate (the anti-aliasing filter vibkit applies), second half of the window
    from scipy.signal import resample_poly

    down = round(fs_int / args.fs)
    a_ivp, a_vk = resample_poly(g_ivp, 1, down), resample_poly(g_vk, 1, down)
    sel = slice(a_vk.size // 2, a_vk.size - 8)
    diff = float(np.sqrt(np.mean((a_ivp[sel] - a_vk[sel]) ** 2)) / np.sqrt(np.mean(a_vk[sel] ** 2)))
    span = t_ivp[-1] - t_ivp[0]
    t_ivp_full = el * args.duration / span
    load = os.getloadavg()[0]
    out = {
        "load_average_1min": round(load, 2),
        "duration_s": args.duration,
        "fs_out_hz": args.fs,
        "fs_internal_hz": fs_int,
        "vibkit_s": round(t_vibkit, 2),
        "target_s": 30.0,
        "solve_ivp_window_s": round(span, 4),
        "solve_ivp_window_time_s": round(el, 2),
        "solve_ivp_nfev": int(nfev),
        "solve_ivp_scaled_s": round(t_ivp_full, 1),
        "ratio_ivp_over_vibkit": round(t_ivp_full / t_vibkit, 1),
        "rel_rms_difference_gb_z": round(diff, 4),
        "terms": rec.metadata["model_terms"],
        "wheelset_frame": args.wheelset_frame,
    }
    print(
        f"vibkit simulate, {args.duration:g} s at {args.fs:g} Hz out ({fs_int:g} Hz internal), all terms: "
        f"{t_vibkit:.2f} s (target < 30 s)"
    )
    print(
        f"scipy solve_ivp RK45, same model: {el:.2f} s for {span:.3f} s -> {t_ivp_full:.0f} s for {args.duration:g} s; "
        f"ratio {t_ivp_full / t_vibkit:.0f}x; GB_Z relative RMS difference {diff:.3%}"
    )
    print(f"(1-min load average {load:.1f} on {os.cpu_count()} cores: times scale with it)")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
