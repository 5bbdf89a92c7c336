"""Pipelines on records of 40 min to 3 h, synthesised block by block, against their analytic answers.

Issue 15: over 40 min a clean 90 pulse/rev tacho at 10 kHz on a 100 -> 320 km/h run-up gave ~1e5
invented missing and extra pulses and a speed 42 % wrong. At 320 km/h a pulse lasts 3.4 samples, so
sample-quantised edges give intervals of 3 or 4 samples; the intervals were differences of absolute
times (t ~ 2.4e3 s, rounding ~5e-13 s), which put a 3-sample interval against a 4-sample median
period on either side of the 0.75-period "extra pulse" rule. Intervals are now differences of sample
indices (exact) and the period is not quantised (`_local_period`).

Memory: the tacho is uint8 counts (1 byte a sample) and the vibration float32, written in blocks;
`speed_from_tacho` reads the tacho in blocks of 2**22 samples, so no whole-record float64 exists.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vibkit.dsp._kernels import schmitt_crossings, schmitt_crossings_block, schmitt_state
from vibkit.dsp.speed import _local_period, speed_from_tacho
from vibkit.testing import LinearRunup

R = 0.43


def _speed_error(ref, runup: LinearRunup) -> float:  # type: ignore[no-untyped-def]
    """Largest relative speed error away from the first and last second (the spline's free ends)."""
    inner = (ref.t > ref.t[0] + 1.0) & (ref.t < ref.t[-1] - 1.0)
    return float(np.max(np.abs(ref.wheel_hz[inner] / runup.wheel_hz_at(ref.t[inner]) - 1.0)))


def test_schmitt_trigger_in_blocks_equals_one_pass() -> None:
    rng = np.random.default_rng(3)
    x = np.repeat(rng.random(2000) > 0.5, 7).astype(np.float64) * 5 + rng.normal(0, 0.3, 14000)
    x[5000:5010] = np.nan
    whole = schmitt_crossings(x, 1.5, 3.5, 2.5)
    state = schmitt_state()
    # block edges anywhere, including between the last sample below mid and the one after it
    cuts = [0, 1, 2, 700, 701, 5005, 9999, 14000]
    parts = [schmitt_crossings_block(x[a:b], 1.5, 3.5, 2.5, a, state) for a, b in itertools.pairwise(cuts)]
    np.testing.assert_array_equal(np.concatenate(parts), whole)


def test_local_period_resolves_a_fraction_of_a_sample() -> None:
    # edges of a 3.4-sample pulse quantised to the sample grid: intervals 3 or 4, mean 3.4. The running
    # median is 3 or 4; the mean of the whole intervals in its window is within 1/15 sample + drift
    edges = np.floor(np.arange(10_000) * 3.4) + 0.5
    p = _local_period(np.diff(edges))
    assert np.abs(p[20:-20] - 3.4).max() < 0.1
    # a missing pulse (double interval) and an extra one (split interval) do not move it
    d = np.diff(edges)
    d[500] *= 2
    d[700] *= 0.3
    p = _local_period(d)
    assert np.abs(p[20:-20] - 3.4).max() < 0.2


@pytest.mark.parametrize("n", [1, 2, 7, 14, 15, 16, 1000])
def test_local_period_kernel_equals_median_filter_and_window_mean(n: int) -> None:
    """The one-pass kernel against the plain statement: scipy's running median (edges repeated), the
    whole intervals (0.6..1.4 of their own median), their mean over the window clipped to the record
    (np.convolve of the masked intervals and of the mask), the median where none is whole. Only the
    order of the sums differs: 1e-12."""
    from scipy.ndimage import median_filter

    rng = np.random.default_rng(n)
    d = np.floor(rng.uniform(2.0, 5.0, n) * 4) / 4  # quantised: ties in the sorted window
    d[rng.random(n) < 0.05] *= 2  # missing pulses
    d[rng.random(n) < 0.05] *= 0.3  # extra pulses
    win = 15 if n >= 15 else max(1, (n // 2) * 2 - 1)
    p0 = median_filter(d, size=win, mode="nearest")
    ok = (d > 0.6 * p0) & (d < 1.4 * p0)
    box = np.ones(win)
    s_, c_ = np.convolve(np.where(ok, d, 0.0), box, "same"), np.convolve(ok.astype(float), box, "same")
    want = np.where(c_ > 0, s_ / np.maximum(c_, 1), p0)
    np.testing.assert_allclose(_local_period(d), want, rtol=1e-12, atol=0)


def test_tacho_40_min_90_pulses_per_rev_is_exact() -> None:
    """The issue's case: 40 min at 10 kHz, 90 pulses/rev, 100 -> 320 km/h (3.4 samples a pulse at the
    top). No pulse is missing or extra; the speed is within 0.1 % (the issue's goal); measured 4e-4 at
    the ends of the record, where the sample-quantised edges (+-0.5 sample of 3.4) are averaged by a
    spline over 0.2 s (~590 pulses)."""
    runup = LinearRunup(100.0, 320.0, 40 * 60.0, wheel_radius_m=R)
    tacho = runup.tacho(pulses_per_rev=90, fs=10_000.0)
    ref = speed_from_tacho(tacho, pulses_per_rev=90, wheel_radius_m=R)
    assert ref.params["missing_pulses"] == 0
    assert ref.params["extra_pulses"] == 0
    assert ref.params["gaps"] == []
    n_true = int(np.floor(runup.revs_at(np.array(runup.duration_s - 1e-4)) * 90))
    assert abs(ref.params["pulses"] - n_true) <= 1
    assert _speed_error(ref, runup) < 1e-3


@pytest.mark.slow
def test_three_hours_tacho_speed_order_spectrum_spectrum_intensity_rainflow() -> None:
    """Every pipeline on one 3 h record (100 -> 320 km/h), each against its analytic answer.

    - speed from a 90 pulse/rev tacho at 10 kHz: within 0.1 % (issue 15 item 5);
    - order spectrum of ``sin(2 pi 5 theta) + 0.5 sin(2 pi 3 theta)`` at 1024 Hz: peaks of 1 and 0.5 at
      orders 5 and 3, within 0.5 % (flattop window: scalloping < 0.1 %; cubic interpolation droop
      < 0.6 % below 0.2 fs, and order 5 stays below 165 Hz = 0.16 fs);
    - amplitude spectrum of a 100 Hz sine of amplitude 2 (streamed in blocks): a peak of 2 within 0.5 %;
    - rainflow of ``sin(2 pi 5 theta)``: one full cycle per carrier period (5 per revolution), of
      range 2 (the sampled peaks of 165 Hz at 1024 Hz fall short by up to 12 %, hence range > 1.5 to
      count, and the largest is 2 within 0.1 % where the carrier is slow);
    - vibration intensity of that signal as a velocity in m/s: v_rms = 1000 / sqrt 2 mm/s within 0.5 %.

    The tacho is sampled at 10 kHz (the issue's case: 3.4 samples a pulse at the top speed), the
    vibration at 1024 Hz to keep the slow run short.
    """
    from vibkit.diagnostics.fatigue import rainflow_cycles
    from vibkit.diagnostics.intensity import vibration_intensity
    from vibkit.dsp.orders import order_spectrum
    from vibkit.dsp.spectra import amplitude_spectrum

    T = 3 * 3600.0
    runup = LinearRunup(100.0, 320.0, T, wheel_radius_m=R)
    tacho = runup.tacho(pulses_per_rev=90, fs=10_000.0)
    ref = speed_from_tacho(tacho, pulses_per_rev=90, wheel_radius_m=R)
    del tacho
    assert ref.params["missing_pulses"] == 0 and ref.params["extra_pulses"] == 0
    assert _speed_error(ref, runup) < 1e-3

    acc = runup.order_locked({5.0: 1.0, 3.0: 0.5}, fs=1024.0)
    with pytest.warns(UserWarning, match="attenuated at the top speed"):  # orders above 6.2 only
        os_ = order_spectrum(acc, ref, samples_per_rev=64, max_order=20.0, revs_per_block=256)
    for k, a in ((5.0, 1.0), (3.0, 0.5)):
        i = int(np.argmin(np.abs(os_.orders - k)))
        assert os_.amplitude[i] == pytest.approx(a, rel=5e-3)

    del acc
    vel = runup.order_locked({5.0: 1.0}, fs=1024.0, name="GB_Z", unit="m/s", role="velocity")
    rc = rainflow_cycles(vel)
    n_full = float(np.sum(rc.count[rc.range > 1.5]))
    n_carrier = 5 * float(runup.revs_at(np.array(T)))
    assert n_full == pytest.approx(n_carrier, rel=1e-3)
    assert float(rc.range.max()) == pytest.approx(2.0, rel=1e-3)

    def blocks():  # a 100 Hz sine of amplitude 2, 3 h at 1024 Hz, never whole
        n, b = round(T * 1024.0), 1 << 20
        for s in range(0, n, b):
            t = np.arange(s, min(n, s + b)) / 1024.0
            yield 2.0 * np.sin(2 * np.pi * 100.0 * t)

    sp = amplitude_spectrum(blocks(), fs=1024.0, unit="m/s^2", name="SINE", nperseg=4096)
    i = int(np.argmax(sp.amplitude))
    assert sp.frequency_hz[i] == pytest.approx(100.0, abs=0.3)
    assert sp.amplitude[i] == pytest.approx(2.0, rel=5e-3)

    # velocity of peak 1 m/s = 1000 mm/s at order 5 (51..165 Hz, inside 10-400 Hz): v_rms = 1000/sqrt 2
    res = vibration_intensity([vel], band_hz=(10.0, 400.0))
    assert res.channels[0].v_rms_mm_s == pytest.approx(1000 / np.sqrt(2), rel=5e-3)


def test_whole_record_block_gets_a_fast_fft_length() -> None:
    """An hour at 256/rev in one block: ~2e7 samples, whose FFT took 50 s with a large prime factor and
    1.3 s at an 11-smooth length. The block loses < 0.6 % of its revolutions (0.15 % at 77 733)."""
    from vibkit.dsp.orders import _fast_revs

    for n in (77_733, 23_456, 12_345, 200_003):
        m = _fast_revs(n, 256)
        k = m * 256
        for p in (2, 3, 5, 7, 11):
            while k % p == 0:
                k //= p
        assert k == 1 and 0 <= n - m < 0.006 * n
    assert _fast_revs(77_733, 256) == 77_616


# -- 3 h: the speed channel, tacholess speed, STFT, polygon and mesh sidebands ----------------------
# One 3 h run-up (100 -> 320 km/h, f_wheel 10.3 -> 32.9 Hz, 2.3e5 wheel revolutions) for all of them.
# The vibration is sampled at 4096 or 8192 Hz instead of an eDAQ's 10-25.6 kHz: every method below works
# in orders, or in Hz relative to the line it follows, so what a test needs is that its highest order
# lies inside the recorded band at the top speed (polygon: order 43 = 1.4 kHz; the seed gear's mesh
# family, 85 + 6 x 85/35 pinion sidebands + the floor's 4 orders = 104 orders = 3.4 kHz, below
# 0.45 fs at 8192 Hz), not the sample rate itself; lower rates keep the slow run short.
T3 = 3 * 3600.0
FS_MESH = 8192.0
GEAR = (85, 35)  # the seed gearbox (gear_teeth, pinion_teeth)


@pytest.fixture(scope="module")
def run3h() -> LinearRunup:
    return LinearRunup(100.0, 320.0, T3, wheel_radius_m=R)


@pytest.fixture(scope="module")
def mesh3h(run3h: LinearRunup):  # type: ignore[no-untyped-def]
    """``2 (1 + 0.3 cos 2 pi r theta) sin 2 pi 85 theta`` (r = 85/35: AM at the pinion rate, m = 0.3) =
    the carrier 2 at order 85 and sidebands 2 m / 2 = 0.3 at 85 +- r; 3 h at 8192 Hz, float32 (354 MB)."""
    z, p = GEAR
    r = z / p
    return run3h.order_locked({float(z): 2.0, z + r: 0.3, z - r: 0.3}, fs=FS_MESH, name="GB_Z")


def test_three_hours_speed_channel_quantised_and_delayed(run3h: LinearRunup) -> None:
    """A train-bus speed at 10 Hz in steps of 0.1 km/h, 0.5 s late: within 0.1 % of the run-up over 3 h.

    The staircase (a step every 4.9 s at 0.02 km/h/s) is averaged by the spline over 3 plateaus (14.7 s);
    what is left is a fraction of the 0.05 km/h rounding, < 5e-4 of 100 km/h (measured 6.7e-5)."""
    from vibkit.dsp.speed import speed_from_channel

    ch = run3h.speed_channel(fs=10.0, step_kmh=0.1, delay_s=0.5)
    ref = speed_from_channel(ch, wheel_radius_m=R, delay_s=0.5)
    assert ref.params["gaps"] == [] and ref.params["invalid_samples"] == 0
    assert ref.params["quantum_kmh"] == pytest.approx(0.1, rel=1e-6)
    assert _speed_error(ref, run3h) < 1e-3


@pytest.mark.slow
def test_three_hours_speed_from_vibration(run3h: LinearRunup, mesh3h) -> None:  # type: ignore[no-untyped-def]
    """Tacholess speed from the mesh (order 85) over 3 h: within 0.1 %, every frame confident.

    0.5 s frames (2 Hz bins: 0.23 % of the 874 Hz mesh at 100 km/h); the log-parabola through the peak's
    three bins resolves a fraction of that, and the spline over 1 s averages the rest (measured 3.6e-5).
    The tracker holds the STFT of its search band only (float32) and the ridge's back pointers: 0.8 GB
    traced here, where the whole map and its float64 copies (power, SNR, score) took 4.3 GB."""
    from vibkit.dsp.speed import speed_from_vibration

    ref = speed_from_vibration(mesh3h, order=float(GEAR[0]), wheel_radius_m=R, speed_range_kmh=(80.0, 340.0))
    assert ref.params["good_fraction"] == 1.0 and ref.params["gaps"] == []
    assert _speed_error(ref, run3h) < 1e-3


@pytest.mark.slow
def test_three_hours_stft_streamed(run3h: LinearRunup, mesh3h) -> None:  # type: ignore[no-untyped-def]
    """STFT of 3 h in blocks of 2**20 samples equals the STFT of the whole array, and every frame holds
    the carrier at 85 f_wheel(t) with its amplitude 2 within 0.5 % (flattop: < 0.1 % between bins;
    the line moves 0.18 Hz = 0.18 bins within a 1 s frame)."""
    from vibkit.dsp.stft import stft

    n, b = mesh3h.n_samples, 1 << 20
    blocks = (mesh3h.data[s:s + b] for s in range(0, n, b))
    nps = int(FS_MESH)
    sg = stft(blocks, window="flattop", nperseg=nps, hop=nps, fs=FS_MESH, unit="m/s^2", name="GB_Z", n_samples=n)
    whole = stft(mesh3h, window="flattop", nperseg=nps, hop=nps)
    np.testing.assert_array_equal(sg.amplitude, whole.amplitude)
    del whole
    assert sg.t.size == (n - nps // 2 - nps) // nps + 1  # whole frames: the first is centred at 1 s (scipy's frame 1)
    np.testing.assert_allclose(sg.t, 1.0 + np.arange(sg.t.size), rtol=0, atol=1e-9)  # centres, exact
    k = np.rint(GEAR[0] * run3h.wheel_hz_at(sg.t) / sg.resolution_hz).astype(np.int64)
    amp = sg.amplitude[k, np.arange(sg.t.size)]
    assert np.abs(amp / 2.0 - 1).max() < 5e-3


@pytest.mark.slow
def test_three_hours_polygon_orders(run3h: LinearRunup) -> None:
    """Polygon orders 3, 8 and 20 of 1, 0.5 and 0.25 m/s^2 over 3 h (2.3e5 wheel revolutions in 9 speed
    classes): exactly these orders, each amplitude within 0.5 % (Hann at integer bins: no scalloping; the
    samples per revolution and the upsampling are chosen so that the interpolation keeps order 43, 1.4 kHz
    at the top speed, within 0.6 %, and order 20 within 0.1 %)."""
    from vibkit.diagnostics.polygon import polygon_orders

    want = {3: 1.0, 8: 0.5, 20: 0.25}
    acc = run3h.order_locked({float(k): a for k, a in want.items()}, fs=4096.0, name="AB_Z")
    res = polygon_orders(acc, run3h.speed())
    assert res.polygon_orders == sorted(want)
    for k, a in want.items():
        assert res.table_amplitude[k - 1] == pytest.approx(a, rel=5e-3), k
    assert res.speed_kmh[0] == pytest.approx(100.0, abs=0.5) and res.speed_kmh[1] == pytest.approx(320.0, abs=0.5)


@pytest.mark.slow
def test_three_hours_mesh_sidebands(run3h: LinearRunup, mesh3h) -> None:  # type: ignore[no-untyped-def]
    """AM at the pinion rate over 3 h: carrier 2 and sidebands A m / 2 = 0.3 at 85 +- 85/35 within 0.5 %,
    AM index 0.3; the pinion family is significant, the wheel family (85 +- k) empty. Blocks of 7 wheel
    revolutions' multiples (35 / gcd(85, 35)) put every sideband on a bin (Hann, no scalloping)."""
    from vibkit.config import Drivetrain
    from vibkit.diagnostics.sidebands import find_sidebands

    z, p = GEAR
    res = find_sidebands(mesh3h, run3h.speed(), drivetrain=Drivetrain(pinion_teeth=p, gear_teeth=z), harmonics=(1,))
    pin, whl = res.family(1, "pinion"), res.family(1, "wheel")
    assert pin.carrier_amplitude == pytest.approx(2.0, rel=5e-3)
    for s in pin.sidebands:
        if abs(s.k) == 1:
            assert s.amplitude == pytest.approx(0.3, rel=5e-3) and s.significant
    assert pin.am_index == pytest.approx(0.3, rel=5e-3)
    assert pin.significant and not whl.significant
