"""Operating profiles: synthetic shapes, measured speed + torque, recordings, the motor characteristic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vibkit.config import load_config, parse_config
from vibkit.dsp.speed import SpeedReference
from vibkit.errors import ParameterError
from vibkit.model import OperatingProfile, build_model, motor_torque_from_speed, simulate
from vibkit.recording import Channel, Recording


def test_synthetic_traction_cruise_coast_braking() -> None:
    p = OperatingProfile.synthetic(duration_s=100.0, v_max_kmh=300.0)
    v = p.speed_kmh
    assert v[0] == pytest.approx(100.0) and v.max() == pytest.approx(300.0)
    i40, i60, i75, i99 = (np.searchsorted(p.t, x) for x in (40.0, 60.0, 75.0, 99.9))
    assert v[i40] == pytest.approx(300.0, abs=0.1) and v[i60] == pytest.approx(300.0)  # cruise
    assert 294.0 < v[i75] < 300.0  # coasting loses speed
    assert v[i99] < 101.0  # braked back
    assert p.torque_nm is None  # from the motor characteristic at simulation time


def test_motor_characteristic_constant_torque_then_constant_power() -> None:
    # seed 002 eq. 5: traction limited by T_max below the base speed and by P / omega above it.
    # T_max 2000 N m, P 562 kW: base pinion speed 281 rad/s; at 300 km/h omega_p = 470.6 rad/s -> 1194 N m
    m = build_model(load_config())
    t = np.linspace(0, 10, 1001)
    fw_low = np.full_like(
        t, 50 / 3.6 / (2 * math.pi * 0.43)
    )  # at t = 5 s: 38.9 m/s, P/omega = 2559 > T_max
    fw_hi = np.full_like(t, 300 / 3.6 / (2 * math.pi * 0.43))
    hard = 5.0  # m/s^2 demanded: beyond the motor
    tq_low = motor_torque_from_speed(t, fw_low + hard * t / (2 * math.pi * 0.43), m)
    tq_hi = motor_torque_from_speed(t, fw_hi + hard * t / (2 * math.pi * 0.43), m)
    assert tq_low[500] == pytest.approx(2000.0)
    w_p = (300 / 3.6 + hard * 5.0) / 0.43 * 85 / 35
    assert tq_hi[500] == pytest.approx(562e3 / w_p, rel=1e-6)
    # cruise at 300 km/h: resistance 600 + 0.06 * 300^2 = 6000 N per axle -> 6000 * 0.43 / 2.4286 = 1062 N m
    cruise = motor_torque_from_speed(t, fw_hi, m)
    assert cruise[500] == pytest.approx(6000 * 0.43 * 35 / 85, rel=1e-9)
    brake = motor_torque_from_speed(t, fw_hi - hard * t / (2 * math.pi * 0.43), m)
    assert brake[500] < 0  # electric braking


def test_from_speed_with_a_torque_channel_in_kNm() -> None:
    ref = SpeedReference.from_speed_kmh([0.0, 10.0], [100.0, 200.0], wheel_radius_m=0.43)
    tq = Channel("TQ", np.linspace(0.5, 1.5, 101), 10.0, "kN*m", "torque")
    p = OperatingProfile.from_speed(ref, torque=tq)
    np.testing.assert_allclose(p.torque_nm, [500.0, 1500.0])
    assert OperatingProfile.from_speed(ref, torque=800.0).torque_nm[0] == 800.0
    assert OperatingProfile.from_speed(ref).torque_nm is None


def test_from_recording_round_trip_through_simulate() -> None:
    # a simulated recording carries its speed reference (tacho and speed): the profile read back from
    # it reproduces the speed it was made with
    cfg = parse_config(
        {
            "channels": {
                "response": ["GB_Z"],
                "tacho": "TACHO",
                "tacho_pulses_per_rev": 90,
                "speed": "SPEED",
                "torque": "TORQUE",
            }
        }
    )
    prof = OperatingProfile.synthetic(
        duration_s=2.0, kind="run-up", v_start_kmh=150.0, v_max_kmh=250.0, torque_nm=700.0
    )
    rec = simulate(cfg, prof, fs_out=5000.0)
    back = OperatingProfile.from_recording(rec, cfg)
    inner = (back.t > 0.2) & (back.t < 1.8)
    np.testing.assert_allclose(
        back.speed_kmh[inner], prof.wheel_hz_at(back.t[inner]) * 2 * math.pi * 0.43 * 3.6, rtol=2e-3
    )
    np.testing.assert_allclose(back.torque_nm, 700.0)
    # the tacho alone gives the same speed (pulses to within a pulse period)
    tacho_only = cfg.replace(
        channels=cfg.channels.__class__(response=("GB_Z",), tacho="TACHO", tacho_pulses_per_rev=90)
    )
    back_t = OperatingProfile.from_recording(rec.select(["GB_Z", "TACHO"]), tacho_only)
    inner = (back_t.t > 0.2) & (back_t.t < 1.8)
    np.testing.assert_allclose(
        back_t.speed_kmh[inner],
        prof.wheel_hz_at(back_t.t[inner]) * 2 * math.pi * 0.43 * 3.6,
        rtol=5e-3,
    )


def test_wheel_revolutions_are_the_integral_of_speed() -> None:
    p = OperatingProfile(np.array([0.0, 1.0, 2.0]), np.array([10.0, 20.0, 20.0]), None, 0.43)
    # trapezoid: 15 revs in the first second, 20 in the next; constant extrapolation outside
    np.testing.assert_allclose(
        p.wheel_revs_at([0.0, 1.0, 2.0, 3.0, -1.0]), [0.0, 15.0, 35.0, 55.0, -10.0]
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"t": [0.0, 0.0], "wheel_hz": [1.0, 1.0]}, "t must be finite and strictly increasing"),
        ({"t": [0.0, 1.0], "wheel_hz": [1.0, -1.0]}, "wheel_hz must be finite and >= 0"),
        (
            {"t": [0.0, 1.0], "wheel_hz": [1.0, 1.0], "torque_nm": [0.0, np.nan]},
            "torque_nm holds NaN or inf",
        ),
        (
            {"t": [0.0, 1.0], "wheel_hz": [1.0, 1.0], "wheel_radius_m": 5.0},
            "wheel_radius_m=5.0 must be between 0.1 and 2 m",
        ),
    ],
)
def test_profile_errors(kwargs: dict, match: str) -> None:
    args = {"torque_nm": None, "wheel_radius_m": 0.43, **kwargs}
    with pytest.raises(ParameterError, match=match):
        OperatingProfile(
            np.asarray(args["t"]),
            np.asarray(args["wheel_hz"]),
            args["torque_nm"],
            args["wheel_radius_m"],
        )


def test_synthetic_errors() -> None:
    with pytest.raises(ParameterError, match=r"duration_s=0.0 must be > 0 s"):
        OperatingProfile.synthetic(duration_s=0.0)
    with pytest.raises(ParameterError, match=r"kind='cruise' must be one of"):
        OperatingProfile.synthetic(duration_s=1.0, kind="cruise")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"v_max_kmh=-3.0 must be in \(0, 500\] km/h"):
        OperatingProfile.synthetic(duration_s=1.0, v_max_kmh=-3.0)


def test_recording_without_speed_is_an_error() -> None:
    cfg = parse_config({"channels": {"response": ["GB_Z"], "speed": "SPEED"}})
    rec = Recording((Channel("GB_Z", np.zeros(100), 100.0, "m/s^2", "acceleration"),))
    with pytest.raises(ParameterError):
        OperatingProfile.from_recording(rec, cfg)


def test_a_torque_channel_drives_the_model_with_its_quasi_static_part() -> None:
    """Torque-shaft noise (white, 30 N*m RMS at 5120 Hz) must not reach the model's input (sampled on a
    100 Hz speed grid it aliased into the 40-60 Hz suspension modes); a 0.3 Hz traction swing must."""
    from vibkit.model.profiles import QUASI_STATIC_TORQUE_HZ

    fs, dur = 5120.0, 10.0
    t = np.arange(int(fs * dur)) / fs
    rng = np.random.default_rng(1)
    swing = 1000.0 + 200.0 * np.sin(2 * np.pi * 0.3 * t)
    tq = Channel("TORQUE", swing + 30.0 * rng.standard_normal(t.size), fs, "N*m", "torque")
    grid = np.arange(0.0, dur, 0.01)
    ref = SpeedReference.from_speed_kmh(grid, np.full(grid.size, 200.0), wheel_radius_m=0.43)
    p = OperatingProfile.from_speed(ref, torque=tq)
    want = np.interp(grid, t, swing)
    inner = (grid > 1.0) & (grid < dur - 1.0)  # away from the filter's ends
    assert np.max(np.abs(p.torque_nm - want)[inner]) < 0.02 * 200.0  # the swing within 2 %
    assert np.std((p.torque_nm - want)[inner]) < 1.0  # noise 30 -> < 1 N*m RMS
    raw = OperatingProfile.from_speed(ref, torque=tq, torque_lowpass_hz=None)  # the grid's anti-alias only
    assert 1.0 < np.std((raw.torque_nm - want)[inner]) < 30.0
    assert QUASI_STATIC_TORQUE_HZ < 6.0  # below the drivetrain's first torsional mode
    with pytest.raises(ParameterError, match="torque_lowpass_hz"):
        OperatingProfile.from_speed(ref, torque=tq, torque_lowpass_hz=0.0)
