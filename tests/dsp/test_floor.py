"""The one noise floor and significance mechanism (vibkit.dsp.floor) against the chi-square law it states."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal, stats

from vibkit.dsp import floor as FL


def _loop_floor(power: np.ndarray, nu: float, half_width: int, guard: int) -> np.ndarray:
    """Bin-by-bin reference: median of the neighbours within +-half_width beyond +-guard, widened at the ends."""
    n = power.size
    out = np.empty(n)
    for i in range(n):
        lo, hi = max(0, i - half_width), min(n, i + half_width + 1)
        nb = np.concatenate([power[lo:max(lo, i - guard)], power[min(hi, i + guard + 1):hi]])
        if nb.size < 4:
            lo2, hi2 = max(0, i - 2 * half_width), min(n, i + 2 * half_width + 1)
            nb = np.concatenate([power[lo2:max(lo2, i - guard)], power[min(hi2, i + guard + 1):hi2]])
        out[i] = np.median(nb)
    return out * nu / stats.chi2.ppf(0.5, nu)


def test_guarded_floor_equals_the_bin_by_bin_definition() -> None:
    rng = np.random.default_rng(1)
    p = rng.chisquare(6, size=(3, 700)) / 6
    nus = np.array([6.0, 12.0, 40.0])
    got = FL.local_floor(p, nus, half_width=25, guard=2)
    want = np.stack([_loop_floor(p[i], nus[i], 25, 2) for i in range(3)])
    np.testing.assert_allclose(got, want, rtol=1e-12)
    np.testing.assert_allclose(FL.local_floor(p[1], 12.0, half_width=25, guard=2), want[1], rtol=1e-12)


def test_floor_of_a_welch_average_is_its_mean_level_and_ignores_a_line() -> None:
    # white noise of PSD 2 sigma^2/fs with a strong sine: the floor at the sine's bin is the noise level
    fs, sigma, n = 1000.0, 0.3, 400_000
    rng = np.random.default_rng(7)
    t = np.arange(n) / fs
    x = sigma * rng.standard_normal(n) + 1.0 * np.sin(2 * np.pi * 123.0 * t)
    f, pxx = signal.welch(x, fs, window="hann", nperseg=1024, noverlap=512)
    k = 1 + (n - 1024) // 512
    nu = float(FL.welch_dof(k))
    fl = FL.local_floor(pxx, nu, half_width=30, guard=3)
    level = 2 * sigma**2 / fs
    i = int(np.argmin(np.abs(f - 123.0)))
    assert fl[i] == pytest.approx(level, rel=0.05)
    assert np.median(fl[5:-5]) == pytest.approx(level, rel=0.02)
    assert pxx[i] > fl[i] * FL.threshold_factor(nu, 1e-6)


def test_false_alarm_rate_per_bin_is_the_stated_one() -> None:
    rng = np.random.default_rng(3)
    k = 8
    nu = float(FL.welch_dof(k))
    p = rng.chisquare(nu, size=(40, 2000)) / nu  # cells of known law, mean 1
    fl = FL.local_floor(p, nu, half_width=40, guard=2)
    for pfa in (0.01, 0.05):
        rate = float(np.mean(p > fl * FL.threshold_factor(nu, pfa)))
        assert rate == pytest.approx(pfa, rel=0.2)


def test_median_to_mean_is_the_chi_square_ratio() -> None:
    assert float(FL.median_to_mean(2.0)) == pytest.approx(1.0 / np.log(2.0), rel=1e-9)  # exponential: median = ln 2
    assert float(FL.median_to_mean(1e6)) == pytest.approx(1.0, abs=1e-5)


def test_side_medians_and_robust_z() -> None:
    v = np.arange(20, dtype=float)[None, :]
    left, right = FL.side_medians(v, guard=1, ring=3)
    assert left[0, 10] == pytest.approx(7.0) and right[0, 10] == pytest.approx(13.0)
    assert np.isnan(left[0, 0]) and np.isnan(right[0, -1])
    rng = np.random.default_rng(0)
    z = FL.robust_z(5.0 + 2.0 * rng.standard_normal(20000))
    assert np.median(z) == pytest.approx(0.0, abs=0.03) and np.std(z) == pytest.approx(1.0, rel=0.03)


def test_components_take_each_runs_peak() -> None:
    sig = np.array([0, 1, 1, 0, 0, 1, 0, 1, 1, 1], bool)
    pw = np.array([0, 2, 3, 0, 0, 5, 0, 1, 4, 2], float)
    assert FL.components(sig, pw) == [2, 5, 8]
