"""Computed order tracking against analytic run-ups; kernels tested directly."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import spline_filter1d

from vibkit.dsp._kernels import bspline_eval_at, invert_revs, schmitt_crossings
from vibkit.dsp.orders import (
    angle_resample,
    order_cut,
    order_map,
    order_spectrum,
    speed_frequency_map,
)
from vibkit.dsp.speed import SpeedReference, speed_from_tacho
from vibkit.errors import ParameterError
from vibkit.testing import order_locked, runup_profile, tacho_channel

R = 0.43


@pytest.fixture(scope="module")
def runup() -> SpeedReference:
    return runup_profile(100.0, 350.0, 30.0, wheel_radius_m=R)


# -- kernels ---------------------------------------------------------------------------------------
def test_bspline_kernel_interpolates_and_passes_band() -> None:
    x = np.sin(2 * np.pi * 0.05 * np.arange(400)) + 0.3 * np.cos(2 * np.pi * 0.21 * np.arange(400))
    c = spline_filter1d(x, order=3, mode="mirror")
    np.testing.assert_allclose(bspline_eval_at(c, np.arange(400.0)), x, atol=1e-12)  # through the samples
    u = np.linspace(20, 380, 997)
    want = np.sin(2 * np.pi * 0.05 * u) + 0.3 * np.cos(2 * np.pi * 0.21 * u)
    # cubic spline interpolation error ~ (pi f/fs)^4 / 6: 1e-4 at 0.05 fs, ~1.3 % at 0.21 fs (x 0.3)
    assert np.abs(bspline_eval_at(c, u) - want).max() < 5e-3


def test_invert_revs_is_the_exact_inverse_of_the_integral() -> None:
    ref = runup_profile(50.0, 300.0, 10.0, n=101)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (ref.wheel_hz[1:] + ref.wheel_hz[:-1]) * np.diff(ref.t))])
    t = np.sort(np.random.default_rng(0).uniform(0, 10, 1000))
    revs = ref.wheel_revs_at(t)
    tq, fq = invert_revs(ref.t, ref.wheel_hz, cum, revs)
    np.testing.assert_allclose(tq, t, atol=1e-9)
    np.testing.assert_allclose(fq, ref.wheel_hz_at(t), rtol=1e-9)


def test_schmitt_trigger_ignores_chatter_and_interpolates() -> None:
    x = np.array([0, 0, 1, 3, 2.4, 2.6, 3, 5, 5, 0, 0, 5.0])
    idx = schmitt_crossings(x, 1.5, 3.5, 2.5)
    # one edge for the chattering rise (armed below 1.5, fires above 3.5): last 2.5 crossing is
    # between samples 4 (2.4) and 5 (2.6) -> 4.5; second edge between 10 and 11 -> 10.5
    np.testing.assert_allclose(idx, [4.5, 10.5])


# -- order spectrum ----------------------------------------------------------------------------------
@pytest.mark.parametrize("k", [20.0, 23.37, 7.5])
@pytest.mark.parametrize("shape", ["smooth", "linear"])
def test_runup_order_peaks_at_k_with_amplitude_within_1_percent(runup: SpeedReference, k: float, shape: str) -> None:
    # any order k (non-integer too) locked to the wheel in a 100 -> 350 km/h run-up: one whole-record
    # block of ~1400 revolutions resolves 0.0007 orders; flattop scalloping < 0.1 %
    sp = runup_profile(100.0, 350.0, 30.0, wheel_radius_m=R, shape=shape)
    ch, _ = order_locked(sp, {k: 1.5, 3.0: 0.4}, fs=10_000.0, noise_rms=0.2)
    os_ = order_spectrum(ch, sp, max_order=30.0, samples_per_rev=256)
    band = os_.orders > 5.0 if k > 5 else os_.orders > 0
    i = int(np.flatnonzero(band)[np.argmax(os_.amplitude[band])])
    assert abs(os_.orders[i] - k) < 0.01
    assert os_.amplitude[i] == pytest.approx(1.5, rel=0.01)
    assert os_.unit == "m/s^2 peak" and os_.speed_kmh[0] == pytest.approx(100.0, abs=0.5)
    assert os_.speed_kmh[1] == pytest.approx(350.0, abs=0.5)


def test_order_spectrum_from_a_repaired_tacho_finds_23p37(runup: SpeedReference) -> None:
    # the benchmark case: 60/rev tacho with 2 % missing and 1 % extra pulses
    tc, _ = tacho_channel(runup, pulses_per_rev=60, fs=50_000.0, missing_fraction=0.02, extra_fraction=0.01,
                          jitter_s=1e-5, duty=0.3, seed=4)
    ref = speed_from_tacho(tc, pulses_per_rev=60, wheel_radius_m=R)
    ch, _ = order_locked(runup, {23.37: 1.0}, fs=10_000.0, noise_rms=0.1)
    os_ = order_spectrum(ch, ref, max_order=30.0)
    i = int(np.argmax(os_.amplitude))
    assert abs(os_.orders[i] - 23.37) < 0.01
    assert os_.amplitude[i] == pytest.approx(1.0, rel=0.01)


def test_pinion_and_mesh_reference_shafts(runup: SpeedReference) -> None:
    ratio = 85 / 35
    ch, _ = order_locked(runup, {ratio * 2: 1.0, 85.0: 0.7}, fs=20_000.0)
    pin = order_spectrum(ch, runup, shaft_order=ratio, max_order=10.0, samples_per_rev=128)
    assert pin.orders[np.argmax(pin.amplitude)] == pytest.approx(2.0, abs=0.01)
    # the mesh at 85 x 36 Hz = 3.06 kHz is 0.15 fs: within the cubic interpolation's 0.2 fs band
    mesh = order_spectrum(ch, runup, shaft_order=85.0, max_order=1.3, samples_per_rev=8)
    hi = mesh.orders > 0.5  # the pinion line sits at 2 * 2.43 / 85 = 0.057 mesh orders
    i = int(np.flatnonzero(hi)[np.argmax(mesh.amplitude[hi])])
    assert mesh.orders[i] == pytest.approx(1.0, abs=0.01)
    assert mesh.amplitude[i] == pytest.approx(0.7, rel=0.01)


def test_angle_signal_segments_follow_speed_gaps(runup: SpeedReference) -> None:
    ch, theta = order_locked(runup, {10.0: 1.0}, fs=5000.0)
    gapped = SpeedReference(runup.t, runup.wheel_hz, R, "given", segments=((0.0, 12.0), (13.0, 30.0)))
    a = angle_resample(ch, gapped, samples_per_rev=64)
    assert set(np.unique(a.segment)) == {0, 1}
    t_of = np.interp(a.revs, theta, ch.time)
    assert not np.any((t_of > 12.0 + 1e-3) & (t_of < 13.0 - 1e-3))  # nothing resampled inside the gap
    # the angle is absolute: values equal sin(2 pi 10 revs) (filter edge transients aside)
    inner = (a.revs > a.revs[0] + 5) & (a.revs < a.revs[-1] - 5) & (np.abs(t_of - 12.5) > 0.6)
    np.testing.assert_allclose(a.values[inner], np.sin(2 * np.pi * 10 * a.revs[inner]), atol=2e-3)
    np.testing.assert_allclose(a.speed_kmh[inner], runup.speed_kmh_at(t_of[inner]), rtol=1e-6)


def test_anti_alias_filter_removes_what_would_alias(runup: SpeedReference) -> None:
    # order 40 is above 32 = samples_per_rev/2 at every speed: without the filter it folds to
    # order 24; with the filter (stop band from the angular Nyquist at the lowest speed) it is gone
    ch, _ = order_locked(runup, {40.0: 1.0, 10.0: 1.0}, fs=10_000.0)
    with pytest.warns(UserWarning, match="attenuated at the top speed"):
        on = order_spectrum(ch, runup, max_order=32.0, samples_per_rev=64)
    a = angle_resample(ch, runup, samples_per_rev=64, anti_alias=False)
    from scipy.signal import get_window

    w = get_window("flattop", a.values.size)
    off = 2 * np.abs(np.fft.rfft(a.values * w)) / w.sum()
    o = np.fft.rfftfreq(a.values.size, 1 / 64)
    near24 = np.abs(o - 24.0) < 0.05
    assert off[near24].max() > 0.5  # aliased
    assert on.amplitude[np.abs(on.orders - 24.0) < 0.05].max() < 1e-3  # filtered (> 60 dB down)
    assert on.amplitude[np.argmin(np.abs(on.orders - 10.0))] == pytest.approx(1.0, rel=0.01)


def test_order_map_and_cut_track_a_speed_dependent_amplitude(runup: SpeedReference) -> None:
    # the amplitude of order 20 grows linearly with speed: A = v / 100 (km/h); the cut recovers it
    t = np.arange(0.0, 30.0, 1e-4)
    theta = runup.wheel_revs_at(t)
    amp = runup.speed_kmh_at(t) / 100.0
    from vibkit.recording import Channel

    ch = Channel("ACC", amp * np.sin(2 * np.pi * 20 * theta), 1e4, "m/s^2", "acceleration")
    cut = order_cut(ch, runup, order=20.0, revs_per_block=32, speed_bins_kmh=np.arange(100, 351, 25.0))
    # within a 32-rev block (~1-3 s) the speed changes by < 3 %; the block's value is the RMS of
    # A over the block, which equals A at the block's mean speed to < 0.1 % -> 1 % tolerance
    np.testing.assert_allclose(cut.block_amplitude, cut.block_speed_kmh / 100.0, rtol=0.01)
    # bins: the mean of A over the blocks of a 25 km/h bin is A at their mean speed; the bin centre
    # is within +-12.5 km/h of it -> compare with the edges
    ok = cut.counts > 0
    lo, hi = cut.speed_kmh[ok] - 12.5, cut.speed_kmh[ok] + 12.5
    assert np.all((cut.amplitude[ok] >= lo / 100) & (cut.amplitude[ok] <= hi / 100))
    assert cut.bandwidth_orders == pytest.approx(4 / 32)
    om = order_map(ch, runup, max_order=30.0, revs_per_block=32, speed_bins_kmh=10)
    j = int(np.argmin(np.abs(om.orders - 20.0)))
    filled = om.counts > 0
    assert np.all(np.argmax(om.amplitude[filled], axis=1) == j)
    assert om.amplitude.shape == (10, om.orders.size)
    sf = speed_frequency_map(ch, runup, speed_bins_kmh=10, nperseg=2048)
    # the peak frequency in each speed bin is order 20 at a speed inside that bin, f = 20 v / (2 pi R)
    full = sf.counts > 0
    f_pk = sf.frequency_hz[np.nanargmax(sf.amplitude[full], axis=1)]
    to_hz = 20 / 3.6 / (2 * np.pi * R)
    res = sf.params["resolution_hz"]
    assert np.all(f_pk >= sf.speed_edges_kmh[:-1][full] * to_hz - res)
    assert np.all(f_pk <= sf.speed_edges_kmh[1:][full] * to_hz + res)


def test_order_errors(runup: SpeedReference) -> None:
    ch, _ = order_locked(runup, {10.0: 1.0}, fs=2000.0)
    with pytest.raises(ParameterError, match=r"max_order=200.0 exceeds the Nyquist order 128 of samples_per_rev=256"):
        order_spectrum(ch, runup, max_order=200.0)
    # fs 2000 Hz: at 100 km/h (10.28 Hz) the Nyquist order is 1000 / 10.28 = 97.3
    with pytest.raises(ParameterError, match=r"max_order=120.0 exceeds the Nyquist order 97.3 at the lowest speed \(100.0 km/h\)"):
        order_spectrum(ch, runup, max_order=120.0, samples_per_rev=256)
    with pytest.raises(ParameterError, match="revs_per_block=100000 is longer than the longest speed segment"):
        order_spectrum(ch, runup, max_order=20.0, revs_per_block=100_000)
    with pytest.raises(ParameterError, match="window='hamm' is not one of"):
        order_spectrum(ch, runup, window="hamm")  # type: ignore[arg-type]
    late = SpeedReference.from_profile([100.0, 200.0], [20.0, 20.0], wheel_radius_m=R)
    with pytest.raises(ParameterError, match=r"channel 'ACC' .* does not overlap the valid segments"):
        angle_resample(ch, late)
    with pytest.raises(ParameterError, match="samples_per_rev=3 must be an integer >= 4"):
        angle_resample(ch, runup, samples_per_rev=3)


def test_prefilter_and_decimation_kernels_equal_scipy() -> None:
    from scipy.signal import firwin, upfirdn

    from vibkit.dsp._kernels import bspline_coefficients, fir_decimate

    x = np.random.default_rng(0).normal(size=5000)
    np.testing.assert_allclose(bspline_coefficients(x), spline_filter1d(x, order=3, mode="mirror"), atol=1e-12)
    h = firwin(61, 0.3)
    y = upfirdn(h, x, down=3)
    np.testing.assert_allclose(fir_decimate(x, h, 3, 20, 1000), y[20:1020], atol=1e-12)


@pytest.mark.parametrize("window", ["hann", "flattop", "blackmanharris", "boxcar"])
@pytest.mark.parametrize("L", [9, 10, 64, 1001])
def test_window_applied_to_the_bins_equals_windowing_the_samples(window: str, L: int) -> None:
    """A periodic cosine window shifts the spectrum by +-k bins: applied to the kept bins of the
    unwindowed transform (bins below 0 and above L/2 by symmetry) it gives the windowed transform's
    power, to rounding (1e-12 of the largest), down to blocks of 2 K + 1 samples."""
    from scipy.signal import get_window

    from vibkit.dsp._kernels import cosine_windowed_power
    from vibkit.dsp.stft import _COSINE_TERMS

    x = np.random.default_rng(L).normal(size=(3, L))
    a = np.asarray((1.0,) if window == "boxcar" else _COSINE_TERMS[window])
    want = np.abs(np.fft.rfft(x * get_window(window, L, fftbins=True), axis=1)) ** 2
    scale2 = np.linspace(1.0, 2.0, L // 2 + 1)
    got = np.empty_like(want)
    cosine_windowed_power(np.fft.rfft(x, axis=1), a, L, scale2, got)
    np.testing.assert_allclose(got, want * scale2, rtol=0, atol=1e-12 * want.max())


@pytest.mark.parametrize("L", [1100 * 1024, 2 * 524309])  # 1024 rows of 1100; 2 x a prime: one rfft
def test_fourstep_transform_equals_rfft(L: int) -> None:
    """The whole-record block's transform (columns, twiddles, half the rows, gathered) against one
    rfft: the same bins to rounding, 1e-13 of the largest (seen: 6e-16)."""
    from scipy import fft

    from vibkit.dsp.orders import _rfft_bins

    x = np.random.default_rng(1).normal(size=L) + np.sin(2 * np.pi * 0.1234 * np.arange(L))
    want = fft.rfft(x)
    got = _rfft_bins(x, L // 2 + 1)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(want).max())


def test_angle_resample_equals_full_filter_then_decimate(runup: SpeedReference) -> None:
    """The chunked path (fused inversion + B-spline at m spr, then only the kept outputs of the order
    filter) against the straightforward one: every time by the exact inverse of the whole reference,
    every value by the B-spline of scipy's prefilter, the whole oversampled signal through the FIR
    (np.convolve), then every m-th sample. Only rounding differs (times ~1e-15 s at 30 s times a slope
    of ~3e3 /s, sums of 300 products): 1e-10 of the amplitude; the ends (mirrored) are left out."""
    from scipy.signal import firwin, kaiserord

    from vibkit.dsp._kernels import bspline_eval_at, invert_revs

    spr, fs = 64, 5000.0
    ch, _ = order_locked(runup, {7.3: 1.0, 26.0: 0.5, 45.0: 0.3}, fs=fs, noise_rms=0.1)
    a = angle_resample(ch, runup, samples_per_rev=spr)
    m = a.params["segments"][0]["oversampling"]
    assert m > 1 and len(a.params["segments"]) == 1
    # the order filter as the module docstring states it: Kaiser, pass 0.8 / stop 1.0 of spr/2, 70 dB
    numtaps, beta = kaiserord(70.0, 0.2 / m)
    numtaps = 2 * m * int(np.ceil((numtaps - 1) / (2 * m))) + 1
    h = firwin(numtaps, 0.9 / m, window=("kaiser", beta))
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (runup.wheel_hz[1:] + runup.wheel_hz[:-1]) * np.diff(runup.t))])
    k0 = round(a.revs[0] * spr)
    revs_hi = (m * k0 + np.arange(m * (a.revs.size - 1) + 1)) / (m * spr) - runup.wheel_revs_at(runup.t[0])
    t_hi, _ = invert_revs(runup.t, runup.wheel_hz, cum, revs_hi)
    v_hi = bspline_eval_at(spline_filter1d(ch.values, order=3, mode="mirror"), (t_hi - ch.start_time) * fs)
    want = np.convolve(v_hi, h, mode="same")[::m]
    inner = slice(numtaps, a.values.size - numtaps)
    np.testing.assert_allclose(a.values[inner], want[inner], rtol=0, atol=1e-10 * np.abs(want).max())


@pytest.mark.parametrize("n", [1023, 1024, 1025, 1026, 1027, 100_003])  # every n mod 4
def test_four_lane_prefilter_equals_one_pass_and_scipy(n: int) -> None:
    """The prefilter run as 4 lanes, each warmed up over 40 samples (|z|**40 = 1e-23), against the one
    causal + one anti-causal pass and scipy: to rounding (1e-13 of the largest), any length."""
    from vibkit.dsp._kernels import _bspline_coefficients_serial, bspline_coefficients

    x = np.random.default_rng(n).normal(size=n).astype(np.float32)  # the hour's channels are float32
    c = bspline_coefficients(x)
    tol = 1e-13 * np.abs(c).max()
    np.testing.assert_allclose(c, _bspline_coefficients_serial(x), rtol=0, atol=tol)
    np.testing.assert_allclose(c, spline_filter1d(x.astype(np.float64), order=3, mode="mirror"), rtol=0, atol=tol)


def test_nan_samples_stay_local_and_are_reported(runup: SpeedReference) -> None:
    ch, _ = order_locked(runup, {10.0: 1.0}, fs=5000.0)
    x = ch.values.copy()
    x[50_000:50_010] = np.nan  # 2 ms of dropout at t = 10 s
    with pytest.warns(UserWarning, match="10 NaN samples"):
        a = angle_resample(ch.with_values(x), runup, samples_per_rev=64)
    bad = np.isnan(a.values)
    assert 0 < bad.sum() < 0.01 * a.values.size  # only near the dropout, not the whole segment
    t_of = np.interp(a.revs, runup.wheel_revs_at(ch.time), ch.time)
    assert np.all(np.abs(t_of[bad] - 10.001) < 0.1)
