"""Structure before level (vibkit.compare.structure): lines and resonances the measurement has and the model lacks.

Analytic toy (compare_toy.py): the "measurement" is the toy with an extra term, the model the toy without it.
The structure stage must find the term's line whatever the model's level error (a transfer path 10-20 dB
off at one sensor, a sensitivity x2), and find nothing on a recording the model explains.
"""

from __future__ import annotations

import numpy as np
import pytest

from vibkit.compare import compare
from vibkit.compare.structure import locate_structure, prominence, structure_features
from vibkit.recording import Channel


def _cmp(base_config, toy, truth_cfg, **kw):
    toy_recording, toy_simulate, speed_of_rec = toy
    rec = toy_recording(truth_cfg, seed=3, **kw)
    return compare(rec, base_config, simulator=toy_simulate, speed=speed_of_rec(rec, base_config))


def test_prominence_of_a_line_on_a_flat_floor_is_its_height_over_the_floor() -> None:
    p = np.ones((2, 101))
    p[:, 50] = 100.0  # 20 dB line
    d = prominence(p)
    assert d[0, 50] == pytest.approx(20.0)
    assert np.nanmax(np.abs(d[:, 60:90])) == pytest.approx(0.0)
    # a smooth tilt (a transfer-path error of any level) is no prominence
    tilt = 10 ** (np.linspace(-2, 2, 101))[None, :].repeat(2, axis=0)
    assert np.nanmax(prominence(tilt)) < 0.5
    # the flank of a resonance stands above one side only: no prominence
    f = np.arange(101.0)
    res = 1.0 / ((1 - (f / 60.0) ** 2) ** 2 + (2 * 0.05 * f / 60.0) ** 2)
    assert np.nanmax(prominence(res[None, :])[0, 30:50]) < 0.5


def test_a_missing_polygon_order_is_an_unexplained_order_line(base_config, toy) -> None:
    truth = base_config.with_excitations(polygon_orders=(12, 17), polygon_amplitudes_mm=(0.01, 0.004))
    comps, feats = locate_structure(_cmp(base_config, toy, truth), base_config)
    assert comps, [f.to_json() for f in feats]
    first = comps[0]
    assert first.kind == "order" and round(first.order) == 17
    # the modelled lines (mesh, polygon 12) are explained by the model
    explained = {round(f.location) for f in feats if f.kind == "order" and f.explained_by}
    assert {12, base_config.drivetrain.gear_teeth} <= explained


@pytest.mark.parametrize("gain", [2.0, 0.1])
def test_level_errors_make_no_structure(base_config, toy, gain) -> None:
    """The model explains the recording but its level is wrong (x2 sensitivity, or 20 dB low): no component."""
    comps, _feats = locate_structure(_cmp(base_config, toy, base_config, gain=gain), base_config)
    assert comps == [], [c.describe() for c in comps]


def test_a_transfer_path_error_at_one_sensor_makes_no_structure(base_config, toy) -> None:
    """A smooth 15 dB tilt of one sensor's transfer path (the model's path wrong there) is not a feature."""
    toy_recording, toy_simulate, speed_of_rec = toy
    rec = toy_recording(base_config, seed=3)
    x = rec["GB_Y"]
    spec = np.fft.rfft(x.values.astype(np.float64))
    f = np.fft.rfftfreq(x.n_samples, 1 / x.fs)
    tilt = 10 ** (15 * (f / f[-1]) / 20)  # 0 -> +15 dB over the band
    y = np.fft.irfft(spec * tilt, n=x.n_samples).astype(np.float32)
    rec = rec.with_channels([Channel("GB_Y", y, x.fs, x.unit, x.role) if c.name == "GB_Y" else c for c in rec])
    cmp = compare(rec, base_config, simulator=toy_simulate, speed=speed_of_rec(rec, base_config))
    comps, _ = locate_structure(cmp, base_config)
    assert comps == [], [c.describe() for c in comps]


def test_a_missing_narrow_mode_is_an_unexplained_fixed_feature(base_config, toy) -> None:
    from vibkit.config import ModeSpec

    truth = base_config.replace(modes=(*base_config.modes, ModeSpec("bench", 62.0, 0.01)))
    comps, feats = locate_structure(_cmp(base_config, toy, truth), base_config)
    fixed = [c for c in comps if c.kind == "frequency"]
    assert fixed, [f.to_json() for f in feats]
    assert fixed[0].frequency_hz == pytest.approx(62.0, abs=5.0)
    # a feature at a known mode is explained by it (its level at a sensor is a participation)
    assert all(f.explained_by for f in structure_features(_cmp(base_config, toy, base_config), base_config)
               if f.kind == "frequency" and abs(f.frequency_hz - 405.0) < 10)


def test_the_order_range_comes_from_the_data_a_third_mesh_harmonic_is_searched(base_config, toy) -> None:
    """The order map reaches the usable band's top at the run's low speeds: the 3rd mesh harmonic (order 255,
    beyond the old 2.5x mesh limit) is a line the model lacks."""
    toy_recording, toy_simulate, speed_of_rec = toy
    truth = base_config.with_excitations(mesh_harmonics=(1, 3), mesh_amplitudes=(1.0, 0.3))
    rec = toy_recording(truth, fs=10_000.0, v0=60.0, v1=100.0, seed=5)
    cmp = compare(rec, base_config, simulator=toy_simulate, speed=speed_of_rec(rec, base_config))
    assert cmp.channels[0].orders.max() > 3 * base_config.drivetrain.gear_teeth
    comps, _ = locate_structure(cmp, base_config)
    assert comps and comps[0].kind == "order" and round(comps[0].order) == 3 * base_config.drivetrain.gear_teeth


def test_usable_band_top_is_the_anti_alias_roll_off() -> None:
    from scipy import signal

    from vibkit.compare._kernels import usable_top_hz

    fs = 10_000.0
    x = np.random.default_rng(0).normal(size=200_000)
    assert usable_top_hz(x, fs, 2048) == pytest.approx(0.45 * fs)  # white: the whole band
    sos = signal.butter(12, 0.3 * fs, fs=fs, output="sos")
    top = usable_top_hz(signal.sosfilt(sos, x), fs, 2048)
    assert 0.3 * fs <= top <= 0.36 * fs  # filtered at 0.3 fs: the band ends where the roll-off passes -20 dB
