"""Refitting the levels of the terms a model already has (vibkit.compare.calibrate), on the analytic toy.

The toy is linear in every amplitude: a measurement made with the second mesh harmonic three times
the first must give back that ratio (the overall scale is shared with the per-channel gain, so only
ratios between lines are identifiable), and the misfit must fall to about zero.
"""

from __future__ import annotations

import dataclasses

import pytest
from compare_toy import speed_of_rec, toy_recording, toy_simulate

from vibkit.compare import compare, diagnose
from vibkit.compare.calibrate import calibrate
from vibkit.config import ChannelMap, Excitations, ModelConfig, ModeSpec


@pytest.fixture(scope="module")
def case():
    start = ModelConfig(channels=ChannelMap(speed="SPEED", response=("GB_Z", "GB_Y", "AB_Z")),
                        excitations=Excitations(mesh_harmonics=(1, 2), polygon_orders=(12,)),
                        modes=(ModeSpec("housing", 480.0, 0.02),))
    truth = start.with_excitations(mesh_amplitudes=(1.0, 3.0)).replace(
        modes=(dataclasses.replace(start.modes[0], participation={"GB_Z": 2.0, "GB_Y": 0.6}),))
    rec = toy_recording(truth, fs=10_000.0)
    sp = speed_of_rec(rec, start)

    def run(cfg):
        c = compare(rec, cfg, simulator=toy_simulate, speed=sp)
        return (c,), c.misfit, 1

    return start, rec, sp, run


def test_line_levels_and_mode_participation_are_refitted(case) -> None:
    start, _rec, _sp, run = case
    before, mis0, _ = run(start)
    cal = calibrate(start, before, run, iterations=3)
    ex = cal.config.excitations
    assert ex.mesh_amplitudes[1] / ex.mesh_amplitudes[0] == pytest.approx(3.0, rel=0.1)
    assert cal.misfit < 0.1 * mis0
    changed = {c["parameter"] for c in cal.changes}
    assert "modes.housing.participation.GB_Z" in changed
    assert all(c["before"] > 0 and c["after"] > 0 for c in cal.changes)
    # only levels change: no term added, no frequency or damping moved
    assert ex.mesh_harmonics == start.excitations.mesh_harmonics
    assert [(m.freq_hz, m.damping_ratio) for m in cal.config.modes] == [(480.0, 0.02)]


def test_a_model_that_fits_is_left_alone(case) -> None:
    start, _rec, sp, _run = case
    rec = toy_recording(start, fs=10_000.0, seed=7)

    def run(cfg):
        c = compare(rec, cfg, simulator=toy_simulate, speed=sp)
        return (c,), c.misfit, 1

    before, mis0, _ = run(start)
    cal = calibrate(start, before, run)
    assert cal.config is start and cal.changes == () and cal.misfit == mis0


@pytest.mark.slow  # a full diagnosis and its config reloaded and rerun: 24 s on one core
def test_diagnose_reports_the_refit_and_its_config_reproduces_it(case) -> None:
    start, rec, sp, _run = case
    res = diagnose(rec, start, simulator=toy_simulate, speeds=[sp])
    assert res.findings == ()  # levels only: nothing is missing
    assert res.calibration is not None and res.calibration.changes
    assert res.misfit_after == res.calibration.misfit < 0.1 * res.misfit_before
    assert res.to_json()["calibration"]["changes"]
    again = compare(rec, res.config_after, simulator=toy_simulate, speed=sp)
    assert again.misfit == pytest.approx(res.misfit_after, abs=1e-9)
    off = diagnose(rec, start, simulator=toy_simulate, speeds=[sp], calibrate_levels=False)
    assert off.calibration is None and off.misfit_after == off.misfit_before


def test_a_line_the_test_article_lacks_is_brought_down_to_the_floor(case) -> None:
    """The model's polygon line stands 20-40 dB above a measurement that has none: the censored ratio
    (measured floor / model line) lowers it until the misfit it made is gone; the other lines stay."""
    start, _rec, sp, _run = case
    rec = toy_recording(start.with_excitations(polygon_amplitudes_mm=(1e-5,)), fs=10_000.0, seed=3)

    def run(cfg):
        c = compare(rec, cfg, simulator=toy_simulate, speed=sp)
        return (c,), c.misfit, 1

    before, mis0, _ = run(start)
    assert mis0 > 10.0  # the polygon line the recording lacks is the misfit
    cal = calibrate(start, before, run, iterations=3)
    amp = cal.config.excitations.polygon_amplitudes_mm[0]
    assert amp < 0.1 * 0.01  # at least 20 dB down from the toy's default 0.01 mm
    assert cal.misfit < 0.2 * mis0
    assert not any(c["parameter"].startswith("excitations.mesh") for c in cal.changes)


@pytest.mark.slow
def test_built_in_model_participations_with_their_sign_are_refitted() -> None:
    """The built-in model as its own test article: its housing modes seen at GB_Z with another sign and
    level than the config's defaults (housing-1 x2.5, housing-2 -1). The modes share the housing's rigid-body
    drive, so the sign sets how they interfere between 405 and 578 Hz; the fit must find both, and the
    misfit must fall to a small part of what it was."""
    from pathlib import Path

    import numpy as np

    from vibkit.config import load_config
    from vibkit.model import OperatingProfile, simulate

    base = load_config(Path(__file__).resolve().parents[2] / "vibkit" / "data" / "seed_gearbox.toml")
    base = base.replace(channels=dataclasses.replace(base.channels, tacho=None))
    h1, h2 = base.modes
    truth = base.replace(modes=(dataclasses.replace(h1, participation={"GB_Z": 2.5}),
                                dataclasses.replace(h2, participation={"GB_Z": -1.0})))
    prof = OperatingProfile.synthetic(duration_s=6.0, v_max_kmh=250.0, kind="run-up", v_start_kmh=150.0)
    rec = simulate(truth, prof, fs_out=5120.0)
    rng = np.random.default_rng(1)
    rec = rec.with_channels([ch.with_values(ch.values + rng.normal(0, 0.02, ch.n_samples)) if ch.role == "acceleration"
                             else ch for ch in rec])
    sp = compare(rec, base).speed

    def run(cfg):
        c = compare(rec, cfg, speed=sp)
        return (c,), c.misfit, 1

    before, mis0, _ = run(base)
    cal = calibrate(base, before, run)
    got = {m.name: m.participation for m in cal.config.modes}
    assert got["housing-2"]["GB_Z"] < 0  # the sign
    assert got["housing-1"]["GB_Z"] / got["housing-2"]["GB_Z"] == pytest.approx(-2.5, rel=0.25)
    assert cal.misfit < 0.25 * mis0, (mis0, cal.misfit)
