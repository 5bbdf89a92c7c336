"""Wheelset bending modes in the wheelset's rotating body frame ([model] wheelset_frame = "rotating").

Analytic truths first (a rotating mode under a static load, the quasi-static response, zero speed), then
the kernel's stability and the convergence of its fixed point; the fixed frame stays as it was.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vibkit.config import parse_config
from vibkit.errors import ConfigError
from vibkit.model import OperatingProfile, build_model, line_amplitude, run_model
from vibkit.model.integrator import integrate_linear, newmark_matrices
from vibkit.model.params import model_params
from vibkit.model.rotating import RotatingWheelset, static_preload
from vibkit.model.simulate import internal_rate

SEED000_SHAPES = [  # the default modes (vibkit.model.params._SEED000_WHEELSET), written out
    {"freq_hz": 338.0, "modal_mass_kg": 400.0, "left_wheel": 1.0, "right_wheel": 1.0, "gear_seat": -0.7,
     "left_box": 0.3, "right_box": 0.3, "bore_tilt": 1.61},
    {"freq_hz": 381.0, "modal_mass_kg": 400.0, "left_wheel": 1.0, "right_wheel": -1.0, "gear_seat": 0.4,
     "left_box": 0.3, "right_box": -0.3, "bore_tilt": 0.51},
    {"freq_hz": 591.0, "modal_mass_kg": 300.0, "left_wheel": 1.0, "right_wheel": 1.0, "gear_seat": 0.8,
     "left_box": -0.5, "right_box": -0.5, "bore_tilt": 0.52},
]


def _cfg(frame: str | None = "rotating", *, modes=None, housing: bool = False, flexible: bool = True,
         excitations=None, **model):
    m = dict(model)
    if frame is not None:
        m["wheelset_frame"] = frame
    if modes is not None:
        m["wheelset_modes"] = modes
    return parse_config({
        "channels": {"response": ["GB_Z", "AB_Z"], "stress": ["S"]},
        "modes": [{"name": "housing-1", "freq_hz": 405.0}] if housing else [],
        "excitations": excitations or {},
        "structure": {"wheelset_flexible": flexible},
        "model": m,
    }, source="t.toml")


def _constant(v_kmh: float, duration_s: float, torque_nm: float = 0.0, radius: float = 0.46) -> OperatingProfile:
    return OperatingProfile.synthetic(duration_s=duration_s, kind="constant", v_max_kmh=v_kmh,
                                      torque_nm=torque_nm, wheel_radius_m=radius)


def test_wheelset_frame_is_validated() -> None:
    with pytest.raises(ConfigError, match=r"\[model\] wheelset_frame='rotate' must be 'fixed' or 'rotating' "
                                          r"\(did you mean 'rotating'\?\)"):
        model_params(_cfg("rotate"))
    assert model_params(_cfg(None))["wheelset_frame"] == "fixed"
    assert build_model(_cfg("fixed")).rotating is None
    # effective only with the flexible wheelset
    assert build_model(_cfg("rotating", flexible=False)).rotating is None
    assert build_model(_cfg("rotating")).rotating.n_modes == 3


def test_fixed_frame_key_changes_nothing() -> None:
    """'fixed' given or left out: the same run, bit for bit (the kernel's rotating branch is not entered)."""
    exc = {"polygon_orders": [20], "contact": "hertz", "mesh_harmonics": [1, 2]}
    prof = _constant(250.0, 0.2, 600.0)
    a = run_model(_cfg(None, excitations=exc, housing=True), prof, fs_out=5000.0)
    b = run_model(_cfg("fixed", excitations=exc, housing=True), prof, fs_out=5000.0)
    assert np.array_equal(a.y, b.y) and np.array_equal(a.contact_force_n, b.contact_force_n)


def test_static_preload_from_the_static_loads() -> None:
    """Q_m = P0 (wL + wR) - F_ab (bL + bR) - (F_gb + m_g g) gs, from the wheelset's vertical balance.

    Defaults: P0 70 kN; F_gb = 9.81 (350 (1 - 0.19/0.75) + 40 (1 - 0.38/0.75)) = 2758.6 N; gear 1471.5 N;
    F_ab = (140000 - 9.81 (1800 + 150) - 2758.6) / 2 = 59055.2 N. Mode 1: 140000 - 0.6 F_ab + 0.7 x 4230.1.
    """
    p = model_params(_cfg())
    q, f = static_preload(p, p.wheelset_modes)
    assert f["gearbox_on_axle_n"] == pytest.approx(9.81 * (350 * (1 - 0.19 / 0.75) + 40 * (1 - 0.38 / 0.75)))
    assert f["axlebox_load_n"] == pytest.approx((140000 - 9.81 * 1950 - f["gearbox_on_axle_n"]) / 2)
    fg = f["gearbox_on_axle_n"] + 9.81 * 150
    assert q[0] == pytest.approx(140000 - 0.6 * f["axlebox_load_n"] + 0.7 * fg)
    assert q[1] == pytest.approx(-0.4 * fg)  # antisymmetric: the wheel and box loads cancel
    assert q[2] == pytest.approx(140000 + 1.0 * f["axlebox_load_n"] - 0.8 * fg)
    with pytest.raises(ConfigError, match=r"static_wheel_load_n=5000\.0 does not carry the wheelset"):
        build_model(_cfg(static_wheel_load_n=5000.0))


def test_stiffness_is_the_rotation_average_plus_cos_and_cos2_parts() -> None:
    """K(theta) = K0 + cos(theta) A1 + (cos^2 theta - 1/2) A2 (all modes in one plane, a = 0, vertical rows);
    at theta = 0 it is the fixed-frame model's K (the gear seat along the line of action: cos(-alpha_L) = c_L)."""
    rot_m = build_model(_cfg())
    fix_m = build_model(_cfg("fixed"))
    rot = rot_m.rotating
    assert np.allclose(rot_m.K + rot.stiffness_at(0.0), fix_m.K, rtol=0, atol=1e-12 * np.abs(fix_m.K).max())
    assert np.allclose(rot_m.C + rot.damping_at(0.0), fix_m.C, rtol=0, atol=1e-12 * np.abs(fix_m.C).max())
    th = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    dk = np.array([rot.stiffness_at(t) for t in th])
    assert np.abs(dk.mean(axis=0)).max() < 1e-12 * np.abs(rot_m.K).max()  # K0 is the average
    # only harmonics 1 and 2 of theta (the line of action's phase included)
    spec = np.abs(np.fft.rfft(dk, axis=0)) / th.size
    assert spec[3:].max() < 1e-12 * spec[1:3].max()


def test_rotating_mode_under_a_static_load_responds_at_the_wheel_rate() -> None:
    """One mode, m q'' + (k - m W^2) q = Q cos(W t + a) (spin softening): q = Q / (k - 2 m W^2) cos(W t + a).

    Newmark's phase error at W dt = 2.4e-3 is (W dt)^2 / 12 = 5e-7; far below the mode (f1 = 15 Hz, 338 Hz:
    2 (f1/f_n)^2 = 0.4 %) the amplitude is Q / k within 1 %.
    """
    m, fn, Q, a, f1, dt = 400.0, 338.0, 1.0e5, 0.3, 15.0, 1 / 40000
    k = m * (2 * np.pi * fn) ** 2
    W = 2 * np.pi * f1
    rot = RotatingWheelset(np.array([0]), np.array([a]), np.array([m]), np.array([Q]), np.zeros((6, 1)),
                           np.zeros((6, 1)), np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6, dtype=np.int64),
                           np.zeros(1))
    n = 8000
    t = (np.arange(n) + 1) * dt
    A = Q / (k - 2 * m * W**2)
    x, _, _ = integrate_linear(np.array([[m]]), np.zeros((1, 1)), np.array([[k]]), np.zeros((n, 1)), dt,
                               np.array([A * math.cos(a)]), np.array([-A * W * math.sin(a)]),
                               rotating=rot, theta=W * t, omega=np.full(n, W))
    assert line_amplitude(x[:, 0], 1 / dt, f1) == pytest.approx(A, rel=1e-5)
    assert np.abs(x[:, 0] - A * np.cos(W * t + a)).max() < 1e-5 * A
    assert A == pytest.approx(Q / k, rel=0.01)


def test_weakly_coupled_mode_gives_the_bore_stress_of_cos2() -> None:
    """Through simulate's path: a mode with shape 0.01 at the wheels only (coupling k_H 0.01^2 / k = 1e-4),
    bore_tilt 1. Q = 2 x 0.01 P0 = 1400 N, q = Q / (k - 2 m W^2) cos(theta); the housing bore sees
    q cos(theta) = (q/2)(1 + cos 2 theta): stress mean and 2f1 line s_bore q / 2 (s_bore 8 MPa/mm), no f1."""
    mode = [{"freq_hz": 338.0, "modal_mass_kg": 400.0, "left_wheel": 0.01, "right_wheel": 0.01, "bore_tilt": 1.0}]
    cfg = _cfg(modes=mode)
    prof = _constant(100.0, 1.0)
    r = run_model(cfg, prof, fs_out=5000.0)
    f1 = 100 / 3.6 / (2 * np.pi * 0.46)
    k = 400.0 * (2 * np.pi * 338.0) ** 2
    amp = 1400.0 / (k - 2 * 400.0 * (2 * np.pi * f1) ** 2)
    s = r.channel("S")[int(0.3 * r.fs_internal):].astype(float)
    s = s[: int(int(s.size / r.fs_internal * f1) * r.fs_internal / f1)]  # whole revolutions (the mean)
    expect = 8.0 * 1e3 * amp / 2  # MPa
    assert s.mean() == pytest.approx(expect, rel=0.01)
    assert line_amplitude(s, r.fs_internal, 2 * f1) == pytest.approx(expect, rel=0.01)
    assert line_amplitude(s, r.fs_internal, f1) < 1e-3 * expect


def test_quasi_static_response_of_the_coupled_modes() -> None:
    """Seed 000's three modes, every coupling, linear contact, no excitation but the preload, 5 km/h
    (f1 = 0.48 Hz, far below every mode but the 3 Hz bogie, which the bending hardly moves): the stress is
    the quasi-static solution x(theta) = (K0 + dK(theta))^-1 Q(theta) at every instant (within 1 % of its range),
    dK from RotatingWheelset.stiffness_at (numpy), the run from the kernel's inline remainder."""
    cfg = _cfg(housing=True, excitations={"contact": "linear"})
    prof = _constant(5.0, 2.4)
    r = run_model(cfg, prof, fs_out=2000.0)
    m = r.model
    rot = m.rotating
    i_out = r.names.index("S")
    ox = m.stress_row("S")
    orot = m.stress_row_rotating("S")
    idx = np.arange(int(0.4 * r.fs_internal), r.y.shape[0], int(0.05 * r.fs_internal))
    th = 2 * np.pi * r.wheel_revs[idx]
    w = 2 * np.pi * 5.0 / 3.6 / (2 * np.pi * 0.46)
    qs = []
    for t in th:
        x = np.linalg.lstsq(m.K + rot.stiffness_at(t, w), rot.preload_at(t), rcond=None)[0]
        qs.append(ox @ x + (orot * np.cos(t + rot.phase_rad)) @ x[rot.mode_index])
    qs = np.array(qs)
    sim = r.y[idx, i_out].astype(float)
    assert np.ptp(qs) > 0.1  # MPa: the sag turning with the wheel
    assert np.abs(sim - qs).max() < 0.01 * np.ptp(qs)


@pytest.mark.parametrize("phase,modes", [(0.0, SEED000_SHAPES),
                                         (0.7, [dict(mm, gear_seat=0.0) for mm in SEED000_SHAPES])])
def test_zero_speed_is_the_fixed_frame_at_the_modes_phase(phase, modes) -> None:
    """At rest the plane stays at a: the rotating model is the fixed one with every shape x cos(a) (the gear
    seat's line-of-action share needs a = 0 or no gear-seat shape), plus the static sag under the preload,
    a constant. A torque step drives the dynamics; linear contact, the teeth never separate."""
    rot_modes = [dict(mm, phase_rad=phase) for mm in modes]
    fix_modes = [{k: (v * math.cos(phase) if k not in ("freq_hz", "modal_mass_kg") else v) for k, v in mm.items()}
                 for mm in modes]
    exc = {"contact": "linear"}
    t = np.linspace(0.0, 0.4, 401)
    prof = OperatingProfile(t, np.zeros_like(t), np.where(t > 0.05, 800.0, 0.0), 0.46)
    a = run_model(_cfg(modes=rot_modes, excitations=exc), prof, fs_out=2000.0)
    b = run_model(_cfg("fixed", modes=fix_modes, excitations=exc), prof, fs_out=2000.0)
    d = a.y.astype(float) - b.y.astype(float)
    dyn = np.ptp(b.y.astype(float), axis=0)
    assert dyn.min() > 0
    assert np.all(np.ptp(d, axis=0) < 1e-4 * dyn + 1e-9)
    # the constant is the static sag under the preload at theta = a (theta = 0 at rest)
    m = a.model
    x = np.linalg.lstsq(m.K + m.rotating.stiffness_at(0.0), m.rotating.preload_at(0.0), rcond=None)[0]
    i = a.names.index("S")
    s0 = m.stress_row("S") @ x + (m.stress_row_rotating("S") * np.cos(m.rotating.phase_rad)) @ x[m.rotating.mode_index]
    assert d[:, i].mean() == pytest.approx(s0, rel=1e-4)


def _as_linear(rot: RotatingWheelset) -> RotatingWheelset:
    """The same couplings with the contacts as linear springs (the kernel's slots 0, 1 empty), no preload."""
    n = rot.J0.shape[1]
    pad = lambda a, fill: np.concatenate([np.full((2, *a.shape[1:]), fill), a])  # noqa: E731
    return dataclasses.replace(rot, preload_n=np.zeros(rot.n_modes), J0=pad(rot.J0, 0.0).reshape(-1, n),
                               phi=pad(rot.phi, 0.0), alpha_rad=pad(rot.alpha_rad, 0.0),
                               stiffness=pad(rot.stiffness, 0.0), damping=pad(rot.damping, 0.0),
                               torque_scaled=np.zeros(rot.J0.shape[0] + 2, dtype=np.int64))


@pytest.mark.parametrize("damped", [False, True])
def test_free_vibration_at_constant_speed_is_stable(damped: bool) -> None:
    """No forcing, 280 km/h, every coupling (contacts as linear springs): undamped, the energy
    1/2 v'Mv + 1/2 x'(K0 + dK(theta))x keeps its level over 30 revolutions (a stable periodic system; no
    parametric growth); damped, it decays."""
    m = build_model(_cfg(housing=True))
    rot = _as_linear(m.rotating)
    w = 280 / 3.6 / 0.46
    dt = 1 / 20000
    n = 12000
    th = w * (np.arange(n) + 1) * dt
    rng = np.random.default_rng(3)
    x0 = rng.standard_normal(m.ndof) * 1e-5
    x0[m.index("theta_g")] = x0[m.index("theta_m")] = x0[m.index("theta_p")] = 0.0
    c = m.C if damped else np.zeros_like(m.C)
    rot = rot if damped else dataclasses.replace(rot, damping=np.zeros_like(rot.damping))
    x, v, _ = integrate_linear(m.M, c, m.K, np.zeros((n, m.ndof)), dt, x0, np.zeros(m.ndof),
                               rotating=rot, theta=th, omega=np.full(n, w))
    e = np.array([0.5 * v[k] @ m.M @ v[k] + 0.5 * x[k] @ (m.K + rot.stiffness_at(th[k], w)) @ x[k]
                  for k in range(0, n, 20)])
    first, last = e[: e.size // 5], e[-e.size // 5:]
    if damped:
        assert last.max() < 1e-3 * first.max()
    else:
        assert 0.8 < last.mean() / first.mean() < 1.25
        assert e.max() < 1.5 * e[0]


def test_the_remainder_stays_a_contraction() -> None:
    """The iterated part dK(theta) against K_eff = K0 + 2C/dt + 4M/dt^2: the spectral radius of
    K_eff^-1 dK (the fixed point's rate) is far below 1: measured 0.022 at this config's 20 kHz (0.0058 at
    40 kHz: ~ dt^2, the 4M/dt^2 it is weighed against), 0.12 at the 8 kHz floor (1e-10 in ~11 of the 50
    passes)."""
    cfg = _cfg(housing=True, excitations={"polygon_orders": [20], "mesh_harmonics": [1, 2], "contact": "hertz"})
    m = build_model(cfg)
    fs = internal_rate(m, _constant(300.0, 1.0), 10000.0)
    for rate, bound in ((fs, 0.05), (8000.0, 0.2)):
        A = newmark_matrices(m.M, m.C, m.K, 1 / rate)[0]
        rho = max(np.abs(np.linalg.eigvals(A @ m.rotating.stiffness_at(t, 2 * np.pi * 60))).max()
                  for t in np.linspace(0, np.pi, 7))
        assert rho < bound, (rate, rho)
