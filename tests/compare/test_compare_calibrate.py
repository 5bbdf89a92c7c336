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
