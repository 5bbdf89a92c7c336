"""The order-line crossing detector (vibkit.compare.crossing, docs/diagnose.md section 3d).

Analytic checks of its two stages: the order cut reads a line's power frame by frame, and the
transmissibility fit finds a resonance an order line sweeps through, and nothing in a smooth tilt or
in noise; the built-in model as its own test article: a bench mode the config lacks, crossed by the
pinion line, is found, and the model against itself gives nothing.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vibkit.compare.crossing import SOURCE, LineTrack, _amplification_db, find_crossings
from vibkit.config import ChannelMap, Excitations, ModelConfig, ModeSpec

CFG = ModelConfig(channels=ChannelMap(speed="SPEED", response=("GB_Z",)), modes=(ModeSpec("housing-1", 405.0, 0.02),),
                  excitations=Excitations(mesh_harmonics=(1,)))


def _track(ratio_db: np.ndarray, f: np.ndarray, sigma_db: float, *, label: str = "pinion order 1",
           order: float = 85 / 35, channel: str = "GB_Z") -> LineTrack:
    model = 1e-3 * (f / f[0]) ** 2  # a smooth model line (its excitation grows with speed)
    v = f / order * 2 * math.pi * 0.43 * 3.6
    s = np.full(f.size, sigma_db / math.sqrt(2))
    return LineTrack(channel, label, order, np.arange(f.size) * 0.1, v, f, model * 10 ** (ratio_db / 10), model, s, s,
                     df_hz=0.5)


def test_amplification_is_the_peak_ratio_at_fn_and_vanishes_away_from_it() -> None:
    """10 log10(1 + A (2 zeta r)^2 |H|^2): A = 99 gives 20 dB at r = 1; at r = 1 +- zeta the half-power point
    (the shape falls to about 1/2: 1 + 49.5 -> 17.0 dB, to 1 % of the exact 1/(1 + (1 -(1 + z)^2)^2 / (2 z (1 + z))^2));
    at r = 2 it is (2 zeta 2)^2 / 9 of A (0.066 dB for zeta 0.02)."""
    f = np.array([50.0, 50.0 * 1.02, 100.0])
    a = _amplification_db(f, 50.0, 0.02, np.array([99.0]))[0]
    assert a[0] == pytest.approx(20.0, abs=1e-9)
    assert a[1] == pytest.approx(10 * math.log10(1 + 99 * 0.5), abs=0.1)
    assert a[2] == pytest.approx(10 * math.log10(1 + 99 * (0.08**2 / (9 + 0.08**2))), abs=1e-6)


@pytest.mark.parametrize("fn", [45.0, 62.0])
def test_a_resonance_the_line_sweeps_through_is_found_at_its_frequency(fn: float) -> None:
    """A pinion line sweeping 30-70 Hz in 200 frames; its measured/model ratio is a 6 dB/octave trend plus a
    zeta 0.02 resonance of +15 dB at fn, with 0.5 dB scatter per frame: fn within 2 % (the grid step is
    0.25 %, the half-power band 4 %)."""
    rng = np.random.default_rng(3)
    f = np.linspace(30.0, 70.0, 200)
    r = 3.0 + 6.0 * np.log2(f / 50.0) + _amplification_db(f, fn, 0.02, np.array([10**1.5 - 1]))[0]
    found = find_crossings([], CFG, tracks=[_track(r + rng.normal(0, 0.5, f.size), f, 0.5)])
    assert found, "nothing found"
    assert found[0].freq_hz == pytest.approx(fn, rel=0.02)
    assert found[0].lines[0].label == "pinion order 1"
    assert "pinion order 1 on GB_Z at" in found[0].evidence()


def test_a_one_sided_rise_into_a_resonance_is_found() -> None:
    """The run ends just above the mode (the line reaches 1.04 fn): the rise and the peak are there, the far side
    is not; the resonance shape explains the rise better than the trend's slope (information criterion)."""
    rng = np.random.default_rng(4)
    f = np.linspace(30.0, 62.0 * 1.04, 200)
    r = 2.0 * np.log2(f / 50.0) + _amplification_db(f, 62.0, 0.02, np.array([10**1.5 - 1]))[0]
    found = find_crossings([], CFG, tracks=[_track(r + rng.normal(0, 0.5, f.size), f, 0.5)])
    assert found and found[0].freq_hz == pytest.approx(62.0, rel=0.02)


@pytest.mark.parametrize("seed", range(4))
def test_a_smooth_tilt_and_noise_give_nothing(seed: int) -> None:
    """A 15 dB transfer tilt across the sweep with chi-square-sized scatter, on two lines and two channels: no
    crossing (family-wise alpha 1 % over every line and every (fn, zeta) tested)."""
    rng = np.random.default_rng(seed)
    tracks = []
    for label, order, f in (("pinion order 1", 85 / 35, np.linspace(30.0, 70.0, 200)),
                            ("mesh harmonic 1", 85.0, np.linspace(1050.0, 2450.0, 200))):
        for ch in ("GB_Z", "GB_Y"):
            r = 15.0 * np.log(f / f[0]) / np.log(f[-1] / f[0]) + rng.normal(0, 0.5, f.size)
            tracks.append(_track(r, f, 0.5, label=label, order=order, channel=ch))
    assert find_crossings([], CFG, tracks=tracks) == ()


def test_a_known_mode_is_not_a_crossing() -> None:
    """The same resonance at 405 Hz, where the config lists housing-1: explained by the config's mode, not searched."""
    rng = np.random.default_rng(5)
    f = np.linspace(300.0, 520.0, 200)
    r = _amplification_db(f, 405.0, 0.02, np.array([10**1.5 - 1]))[0] + rng.normal(0, 0.5, f.size)
    assert find_crossings([], CFG, tracks=[_track(r, f, 0.5)]) == ()


def test_a_notch_of_the_model_is_not_a_crossing() -> None:
    """The ratio rises at 50 Hz because the model's line dips there (an antiresonance the measurement lacks):
    the measured line is smooth, so the rise is the model's notch, not a mode of the measurement."""
    rng = np.random.default_rng(6)
    f = np.linspace(30.0, 70.0, 200)
    dip = _amplification_db(f, 50.0, 0.02, np.array([10**1.5 - 1]))[0]
    tr = _track(dip + rng.normal(0, 0.5, f.size), f, 0.5)
    tr = dataclasses.replace(tr, measured=1e-3 * (f / f[0]) ** 2 * 10 ** (rng.normal(0, 0.35, f.size) / 10),
                             model=1e-3 * (f / f[0]) ** 2 * 10 ** (-dip / 10))
    assert find_crossings([], CFG, tracks=[tr]) == ()


def test_built_in_model_bench_mode_crossed_by_the_pinion_line() -> None:
    """The built-in model as its own test article: a zeta 0.02 mode at 58 Hz the analyst's config lacks, crossed by
    the pinion line (37-70 Hz) of a 150-280 km/h run-up: found within 2 %; the model against itself (another noise
    seed): nothing. (57.4 Hz at the time of writing; a zeta 0.01 mode at 52 Hz is not found, docs 3d.)"""
    from pathlib import Path

    from vibkit.compare import compare
    from vibkit.config import load_config
    from vibkit.model import OperatingProfile, simulate

    base = load_config(Path(__file__).resolve().parents[2] / "vibkit" / "data" / "seed_gearbox.toml")
    base = base.replace(channels=dataclasses.replace(base.channels, tacho=None))
    base = base.with_excitations(pinion_orders=(1.0,), pinion_amplitudes=(2000.0,))
    truth = base.replace(modes=(*base.modes, ModeSpec("bench", 58.0, 0.02)))
    prof = OperatingProfile.synthetic(duration_s=8.0, v_max_kmh=280.0, kind="run-up", v_start_kmh=150.0)
    out = {}
    for name, cfg in (("mode", truth), ("self", base)):
        rec = simulate(cfg, prof, fs_out=5120.0, seed=1)
        rng = np.random.default_rng(1)
        rec = rec.with_channels([ch.with_values(ch.values + rng.normal(0, 0.02, ch.n_samples))
                                 if ch.role == "acceleration" else ch for ch in rec])
        out[name] = find_crossings(compare(rec, base))
    assert out["mode"] and out["mode"][0].freq_hz == pytest.approx(58.0, rel=0.02)
    assert out["self"] == ()


def test_source_names_the_detector() -> None:
    assert SOURCE == "order line crossing"
