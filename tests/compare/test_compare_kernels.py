"""The ndarray kernels of vibkit.compare against closed-form results."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vibkit.compare import _kernels as K
from vibkit.dsp import floor as FL


def test_frame_psd_of_a_sine_integrates_to_its_mean_square() -> None:
    # amplitude A sine: mean square A^2/2; the one-sided PSD integrates to it (Parseval), any frame length
    fs, a, f = 10_000.0, 3.0, 1234.5
    t = np.arange(40_000) / fs
    x = a * np.sin(2 * np.pi * f * t)
    for n in (512, 2048):
        p, centre = K.frame_psd(x, fs, n, n // 2)
        df = fs / n
        ms = float(np.mean(np.sum(p, axis=1) * df))
        assert ms == pytest.approx(a * a / 2, rel=0.01)  # float32 frames, Hann leakage within 1 %
        assert centre[0] == pytest.approx((n - 1) / 2)
        assert abs(np.fft.rfftfreq(n, 1 / fs)[int(np.argmax(p.mean(axis=0)))] - f) <= df


def test_white_noise_psd_level_and_its_db_scatter_follow_chi_square() -> None:
    # white noise of variance s2 has one-sided PSD 2 s2 / fs; the average of K frames scatters in dB by db_sigma(nu)
    fs, s2, n, k = 1000.0, 4.0, 256, 8
    rng = np.random.default_rng(0)
    x = rng.normal(0, math.sqrt(s2), n // 2 * (k + 1) * 400)
    p, _ = K.frame_psd(x, fs, n, n // 2)
    p = p[: (p.shape[0] // k) * k].reshape(-1, k, p.shape[1]).mean(axis=1)[:, 5:-5]
    assert float(np.mean(p)) == pytest.approx(2 * s2 / fs, rel=0.02)
    sd = float(np.std(10 * np.log10(p)))
    # Welch's dof for 8 half-overlapping Hann frames; the empirical scatter agrees within 10 %
    assert sd == pytest.approx(float(FL.db_sigma(FL.welch_dof(k))), rel=0.1)


def test_db_sigma_closed_form() -> None:
    # nu = 2 (one periodogram): psi'(1) = pi^2 / 6 -> sigma = 10/ln10 * pi / sqrt(6) = 5.57 dB
    assert float(FL.db_sigma(2.0)) == pytest.approx(10 / math.log(10) * math.pi / math.sqrt(6), rel=1e-9)
    assert float(FL.welch_dof(1)) == pytest.approx(2.0)


def test_bonferroni_z_is_the_normal_quantile() -> None:
    assert FL.bonferroni_z(1, 0.05) == pytest.approx(1.6449, abs=1e-4)
    assert FL.bonferroni_z(1000, 0.01) == pytest.approx(4.2649, abs=1e-3)


def test_speed_bins_merge_sparse_bins() -> None:
    v = np.concatenate([np.full(50, 100.0), [150.0], np.full(50, 200.0)])
    edges = K.speed_bins(v, width_kmh=10.0, min_frames=5, max_bins=24)
    counts = np.histogram(v, bins=edges)[0]
    assert counts.sum() == v.size and counts.min() >= 5


def test_running_floor_ignores_lines() -> None:
    # a flat floor of 1 with a few strong lines: the median floor stays at the floor's mean level
    p = np.ones((2, 400))
    p[:, ::50] = 1000.0
    fl = FL.local_floor(p, np.array([1e9, 1e9]), half_width=20)
    assert np.allclose(fl, 1.0, rtol=1e-6)


@settings(max_examples=25, deadline=None)
@given(st.floats(0.001, 0.02), st.integers(5, 300))
def test_relative_max_filter_covers_a_proportional_shift(rel: float, i: int) -> None:
    # a line at axis value a moved to a (1 + rel) stays inside the filtered neighbourhood of a
    axis = np.arange(0, 400, 0.5)
    p = np.zeros((1, axis.size))
    j = int(np.argmin(np.abs(axis - axis[i] * (1 + rel * 0.99))))
    p[0, j] = 1.0
    out = K.relative_max_filter(p, axis, rel, 0.5)
    assert out[0, i] == 1.0
