"""Speed reference from tacho, speed channel and vibration, against the analytic profile."""

from __future__ import annotations

import numpy as np
import pytest

from vibkit.config import ChannelMap, Drivetrain, ModelConfig, parse_config
from vibkit.dsp.speed import (
    SpeedReference,
    looks_like_tacho,
    refine_speed,
    speed_choice,
    speed_from_channel,
    speed_from_tacho,
    speed_from_vibration,
    speed_reference,
)
from vibkit.errors import ParameterError
from vibkit.recording import Channel, Recording
from vibkit.testing import order_locked, runup_profile, speed_channel, tacho_channel

R = 0.43


@pytest.fixture(scope="module")
def runup() -> SpeedReference:
    return runup_profile(100.0, 350.0, 30.0, wheel_radius_m=R)


def _rel_err(ref: SpeedReference, truth: SpeedReference) -> np.ndarray:
    return ref.wheel_hz / truth.wheel_hz_at(ref.t) - 1.0


def test_clean_tacho_is_exact(runup: SpeedReference) -> None:
    tc, _ = tacho_channel(runup, pulses_per_rev=60, fs=50_000.0)
    ref = speed_from_tacho(tc, pulses_per_rev=60, wheel_radius_m=R)
    # sub-sample crossings of a linear 2-sample rise are exact; only the spline's fit of a smooth
    # profile with knots every 0.2 s remains (~1e-6)
    assert np.abs(_rel_err(ref, runup)).max() < 1e-5
    assert ref.params["missing_pulses"] == 0 and ref.params["extra_pulses"] == 0
    assert ref.source == "tacho" and len(ref.segments) == 1


def test_tacho_with_missing_extra_and_jitter_within_0p1_percent(runup: SpeedReference) -> None:
    # 2 % missing, 1 % extra pulses, jitter 20 us (2.5-9 % of the 0.8-0.23 ms pulse period).
    # The spline over 0.2 s averages ~250-900 pulses: speed noise ~ 1e-4 relative, bias none
    tc, _ = tacho_channel(runup, pulses_per_rev=60, fs=50_000.0, missing_fraction=0.02, extra_fraction=0.01,
                          jitter_s=2e-5, duty=0.3, seed=1)
    ref = speed_from_tacho(tc, pulses_per_rev=60, wheel_radius_m=R)
    assert np.abs(_rel_err(ref, runup)).max() < 1e-3
    n_pulses = 60 * runup.wheel_revs_at(30.0)
    # the counts reported are those injected: binomial spread sqrt(n p) ~ 29 / 20 pulses
    assert ref.params["missing_pulses"] == pytest.approx(0.02 * n_pulses, abs=120)
    assert ref.params["extra_pulses"] == pytest.approx(0.01 * n_pulses, abs=80)
    assert 1.5e-5 < ref.params["jitter_rms_s"] < 3e-5  # the injected 20 us


def test_sine_tacho_on_the_pinion_with_noise() -> None:
    # a magnetic pick-up on the pinion: sine wave, 1 pulse per rev, offset and noise
    truth = runup_profile(150.0, 200.0, 20.0, wheel_radius_m=R)
    ratio = 85 / 35
    t = np.arange(0.0, 20.0, 1e-4)
    x = 2.0 + 3.0 * np.sin(2 * np.pi * ratio * truth.wheel_revs_at(t))
    x = x + np.random.default_rng(0).normal(0, 0.1, t.size)
    ch = Channel("PU", x, 1e4, "V", "tacho")
    ref = speed_from_tacho(ch, pulses_per_rev=1, wheel_radius_m=R, shaft_order=ratio)
    assert np.abs(_rel_err(ref, truth)).max() < 1e-3


def test_tacho_dropout_splits_into_segments_never_bridged(runup: SpeedReference) -> None:
    tc, _ = tacho_channel(runup, pulses_per_rev=30, fs=20_000.0)
    x = tc.values.copy()
    x[(tc.time > 10.0) & (tc.time < 11.0)] = 0.0  # cable off for 1 s
    ref = speed_from_tacho(tc.with_values(x), pulses_per_rev=30, wheel_radius_m=R)
    assert len(ref.segments) == 2 and len(ref.params["gaps"]) == 1
    g0, g1 = ref.params["gaps"][0]
    assert 9.95 < g0 <= 10.0 and 11.0 <= g1 < 11.05
    assert ref.segments[0][1] <= 10.0 and ref.segments[1][0] >= 11.0
    assert not np.any((ref.t > 10.0) & (ref.t < 11.0))  # no reference point inside the gap
    assert np.abs(_rel_err(ref, runup)).max() < 1e-3


def test_bad_tacho_channels() -> None:
    flat = Channel("T1", np.full(10_000, 2.5), 1e4, "V", "tacho")
    with pytest.raises(ParameterError, match="tacho channel 'T1' is flat"):
        speed_from_tacho(flat, pulses_per_rev=1, wheel_radius_m=R)
    sat = np.full(10_000, 10.0)
    sat[:3] = 0.0
    with pytest.raises(ParameterError, match=r"tacho channel 'T2' is saturated: 100.0 % of samples sit at 10 V \(rule: under 98 %"):
        speed_from_tacho(Channel("T2", sat, 1e4, "V", "tacho"), pulses_per_rev=1, wheel_radius_m=R)
    one = np.zeros(10_000)
    one[5000:5100] = 5.0  # a single pulse, no rail
    one += np.random.default_rng(0).normal(0, 0.01, one.size)
    with pytest.raises(ParameterError, match="tacho channel 'T3' has no edges: 1 rising edges"):
        speed_from_tacho(Channel("T3", one, 1e4, "V", "tacho"), pulses_per_rev=1, wheel_radius_m=R)
    ok = Channel("T4", np.sin(np.arange(10_000) / 10.0), 1e4, "V", "tacho")
    with pytest.raises(ParameterError, match="pulses_per_rev=0 must be an integer >= 1"):
        speed_from_tacho(ok, pulses_per_rev=0, wheel_radius_m=R)
    with pytest.raises(ParameterError, match=r"wheel_radius_m=43.0 must be a rolling radius"):
        speed_from_tacho(ok, pulses_per_rev=1, wheel_radius_m=43.0)


def test_gps_like_speed_channel_within_0p5_percent_after_delay_compensation(runup: SpeedReference) -> None:
    # 10 Hz, 1 km/h steps, 0.2 s late. The lag alone is 2.3 m/s^2 * 0.2 s = 1.7 km/h (1.7 % at
    # 100 km/h); after compensation only the quantisation remains, averaged by the spline
    sc = speed_channel(runup, fs=10.0, step_kmh=1.0, delay_s=0.2)
    ref = speed_from_channel(sc, wheel_radius_m=R, delay_s=0.2)
    assert np.abs(_rel_err(ref, runup)).max() < 5e-3
    assert ref.params["quantum_kmh"] == pytest.approx(1.0)
    raw = speed_from_channel(sc, wheel_radius_m=R, delay_s=0.0)
    assert np.abs(_rel_err(raw, runup)).max() > 1e-2  # the uncompensated lag is visible


@pytest.mark.parametrize(("unit", "shaft_order"), [("m/s", 1.0), ("rpm", 85 / 35), ("rev/s", 1.0)])
def test_speed_channel_units(runup: SpeedReference, unit: str, shaft_order: float) -> None:
    t = np.arange(0.0, 30.0, 0.05)
    f = runup.wheel_hz_at(t)
    v = {"m/s": f * 2 * np.pi * R, "rpm": f * shaft_order * 60, "rev/s": f}[unit]
    ref = speed_from_channel(Channel("S", v, 20.0, unit, "speed"), wheel_radius_m=R, shaft_order=shaft_order)
    assert np.abs(_rel_err(ref, runup)).max() < 1e-3


def test_speed_channel_gaps_and_bad_channels(runup: SpeedReference) -> None:
    sc = speed_channel(runup, fs=10.0, step_kmh=0.1)
    v = sc.values.copy()
    v[100:110] = np.nan  # 1 s of dropped bus messages
    with pytest.warns(UserWarning, match="10 samples out of range, NaN or stuck"):
        ref = speed_from_channel(sc.with_values(v), wheel_radius_m=R)
    assert len(ref.segments) == 2 and len(ref.params["gaps"]) == 1
    with pytest.raises(ParameterError, match=r"speed channel 'S' is out of range: all samples lie outside 0..500 km/h"):
        speed_from_channel(Channel("S", np.full(100, 9999.0), 10.0, "km/h", "speed"), wheel_radius_m=R)
    with pytest.raises(ParameterError, match=r"speed channel 'S' is stuck at 123 km/h for 100.0 s"):
        speed_from_channel(Channel("S", np.full(1000, 123.0), 10.0, "km/h", "speed"), wheel_radius_m=R)
    with pytest.raises(ParameterError, match="speed channel 'S': unit 'N' is not a speed"):
        speed_from_channel(Channel("S", np.ones(100), 10.0, "N", "other"), wheel_radius_m=R)
    with pytest.raises(ParameterError, match=r"delay_s=-1.0 must be in \[0, 60\) s"):
        speed_from_channel(sc, wheel_radius_m=R, delay_s=-1.0)


@pytest.fixture(scope="module")
def mesh_run() -> tuple[SpeedReference, Channel]:
    # realistic run-up 100 -> 350 km/h in 120 s (0.58 m/s^2); mesh order 85 (+ 2nd harmonic and a
    # polygon order 20) in white noise 3x the mesh amplitude
    truth = runup_profile(100.0, 350.0, 120.0, wheel_radius_m=R)
    ch, _ = order_locked(truth, {85.0: 1.0, 170.0: 0.5, 20.0: 0.3}, fs=10_000.0, noise_rms=3.0, seed=2)
    return truth, ch


def test_tacholess_within_0p5_percent_where_confident(mesh_run: tuple[SpeedReference, Channel]) -> None:
    truth, ch = mesh_run
    ref = speed_from_vibration(ch, order=85.0, wheel_radius_m=R)
    good = ref.confidence >= 0.9
    assert good.mean() > 0.9
    assert np.abs(_rel_err(ref, truth)[good]).max() < 5e-3
    assert ref.source == "vibration"


def test_tacholess_on_noise_says_it_cannot() -> None:
    noise = Channel("N", np.random.default_rng(1).normal(size=100_000), 10_000.0, "m/s^2", "acceleration")
    with pytest.raises(ParameterError, match=r"channel 'N': order 85 not found with confidence >= 0.9"):
        speed_from_vibration(noise, order=85.0, wheel_radius_m=R)
    with pytest.raises(ParameterError, match=r"channel 'N': order=3000.0 at 20 km/h is .* above the usable band"):
        speed_from_vibration(noise, order=3000.0, wheel_radius_m=R)


def test_speed_reference_prefers_tacho_then_speed_then_vibration(runup: SpeedReference,
                                                                  mesh_run: tuple[SpeedReference, Channel]) -> None:
    tc, _ = tacho_channel(runup, pulses_per_rev=90, fs=20_000.0)
    sc = speed_channel(runup, fs=10.0, step_kmh=1.0, delay_s=0.2)
    rec = Recording((tc, sc))
    cfg = parse_config({"channels": {"tacho": "TACHO", "tacho_pulses_per_rev": 90}})
    assert speed_reference(rec, cfg).source == "tacho"
    cfg2 = ModelConfig(channels=ChannelMap(speed="SPEED", speed_delay_s=0.2))
    r2 = speed_reference(rec, cfg2)
    assert r2.source == "speed" and r2.params["delay_s"] == 0.2
    # roles only: the tacho role wins; pulses per rev from the channel's metadata
    rec3 = Recording((tc.replace(metadata={"pulses_per_rev": 90}), sc))
    assert speed_reference(rec3, ModelConfig()).params["pulses_per_rev"] == 90
    _truth, acc = mesh_run
    r4 = speed_reference(Recording((acc,)), ModelConfig(drivetrain=Drivetrain(gear_teeth=85)))
    assert r4.source == "vibration" and r4.params["order"] == 85.0
    with pytest.raises(ParameterError, match="no speed reference: the config names no"):
        speed_reference(Recording((Channel("X", np.zeros(10), 1.0, "N*m", "torque"),)), ModelConfig())


def test_speed_choice_names_the_source_and_the_unused_tacho(runup: SpeedReference) -> None:
    """What speed_reference will use, said before computing; a pulse train in V left as role
    'other' (as a UFF stores a tacho) is listed as tacho-like when the speed channel is chosen."""
    tc, _ = tacho_channel(runup, pulses_per_rev=90, fs=20_000.0)
    sc = speed_channel(runup, fs=10.0, step_kmh=1.0)
    other = tc.replace(role="other", name="CH4")  # a pulse train, not named like a tacho
    rec = Recording((other, sc))
    c = speed_choice(rec, ModelConfig())
    assert (c.kind, c.channel, c.why, c.tacho_like) == ("speed", "SPEED", "role speed", ("CH4",))
    assert c.describe() == "speed channel SPEED (role speed)"
    cfg = parse_config({"channels": {"tacho": "CH4", "tacho_pulses_per_rev": 90}})
    c2 = speed_choice(rec, cfg)
    assert (c2.kind, c2.pulses_per_rev, c2.tacho_like) == ("tacho", 90, ())
    assert c2.describe() == "tacho CH4 (90 pulses/rev, [channels] tacho)"
    assert speed_reference(rec, cfg).source == "tacho"
    # named like a tacho, or a two-level pulse train, in V and role other; not a sine or a speed
    sine = Channel("CH5", np.sin(np.arange(5000) / 10.0), 1000.0, "V")
    assert looks_like_tacho(other) and not looks_like_tacho(sine) and not looks_like_tacho(sc)
    assert looks_like_tacho(sine.replace(name="Tacho_Axle1"))
    assert not looks_like_tacho(tc)  # role tacho already: used as one


def test_the_two_frequency_facts() -> None:
    # seed 004: pinion 4100 rpm, 35 teeth -> mesh 4100/60*35 = 2391.7 Hz
    dt = Drivetrain(pinion_teeth=35, gear_teeth=85)
    wheel_hz = 4100 / 60 / dt.ratio
    assert dt.mesh_hz(wheel_hz) == pytest.approx(2391.7, abs=0.05)
    # polygon order 20 at 280 km/h on R = 0.43 m: f = N v / (2 pi R) = 575.7 Hz
    ref = SpeedReference.from_speed_kmh([0.0, 10.0], [280.0, 280.0], wheel_radius_m=0.43)
    assert 20 * ref.wheel_hz[0] == pytest.approx(575.75, abs=0.01)  # 575.7 as printed in the seed


def test_speed_channel_refined_on_the_mesh_order() -> None:
    """A 1 km/h-quantised speed channel read with a 0.3 % rolling-radius error puts the 85th order ~0.25
    order off; refined on that order of the vibration it is within 0.02 % of the truth."""
    truth = runup_profile(150.0, 250.0, 20.0, wheel_radius_m=R)
    acc, _ = order_locked(truth, {85.0: 1.0, 2.43: 0.5}, fs=5120.0, noise_rms=0.5, seed=4)
    sp = speed_channel(truth, fs=10.0, step_kmh=1.0)
    coarse = speed_from_channel(sp, wheel_radius_m=R * 0.997)  # the analyst's radius 0.3 % small
    assert np.median(np.abs(_rel_err(coarse, truth))) > 2e-3
    ref = refine_speed(coarse, acc, order=85.0)
    assert ref.source == "speed+vibration"
    assert ref.params["refined_on"]["confident_fraction"] > 0.9
    inner = (ref.t > 1.0) & (ref.t < 19.0)
    assert np.median(np.abs(_rel_err(ref, truth)[inner])) < 2e-4
    assert ref.segments == coarse.segments and np.array_equal(ref.t, coarse.t)


def test_refine_speed_keeps_the_reference_without_the_order() -> None:
    truth = runup_profile(150.0, 250.0, 20.0, wheel_radius_m=R)
    noise, _ = order_locked(truth, {}, fs=5120.0, noise_rms=1.0, seed=5)
    coarse = speed_from_channel(speed_channel(truth, fs=10.0), wheel_radius_m=R)
    assert refine_speed(coarse, noise, order=85.0) is coarse
    with pytest.raises(ParameterError, match="rel_band"):
        refine_speed(coarse, noise, order=85.0, rel_band=0.5)


def test_refine_speed_bridges_frames_without_the_order() -> None:
    """The mesh line absent for 4 s in the middle (coasting with no torque): the correction is carried
    across the gap and the result stays within 0.05 % of the truth where the line is seen."""
    truth = runup_profile(150.0, 250.0, 20.0, wheel_radius_m=R)
    acc, _ = order_locked(truth, {85.0: 1.0}, fs=5120.0, noise_rms=0.5, seed=6)
    v = acc.values.copy()
    t = np.arange(v.size) / acc.fs
    gap = (t > 8.0) & (t < 12.0)
    v[gap] = np.random.default_rng(7).normal(0, 0.5, int(gap.sum()))
    coarse = speed_from_channel(speed_channel(truth, fs=10.0), wheel_radius_m=R * 0.997)
    ref = refine_speed(coarse, acc.with_values(v), order=85.0)
    assert ref.source == "speed+vibration"
    seen = ((ref.t > 1.0) & (ref.t < 7.5)) | ((ref.t > 12.5) & (ref.t < 19.0))
    assert np.median(np.abs(_rel_err(ref, truth)[seen])) < 5e-4
    assert np.all(np.isfinite(ref.wheel_hz))
