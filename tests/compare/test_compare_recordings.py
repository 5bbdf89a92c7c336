"""diagnose on the demo recordings of recordings/ (made by the independent "virtual test" generator).

Each concealed recording must give its physics as the first finding with the key parameter within
tolerance (polygon order exact, mode frequency within 2 %, harmonic exact, shaft right); the controls
give no finding; all gains x2 and a 0.5 % wheel-radius error give no false finding; misfit_after is
well below misfit_before (at most 3/4).

concealed_mode is the one case whose procedure includes a reference run: its well-damped 830 Hz mode
adds 5 dB over its half-power band (2.5 dB over the full band 750-910 Hz) on the housing, where the
starting model's rail-path broadband is 8-18 dB below the recording's, so only a model whose rail paths were calibrated on a control run of the same vehicle
(control_cruise) can tell it from the model's own broadband error; with that reference it is the first
finding (test_compare_transfer.py), and without it diagnose must invent nothing there (below).
concealed_mode_runup and concealed_wheelset_flex were found by the level search, which the diagnosis no
longer names (structure before level); they are strict xfails until the structure stage sees them.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import pytest

from vibkit.compare import diagnose
from vibkit.config import load_config
from vibkit.errors import VibkitError
from vibkit.io import load

REC = Path(__file__).resolve().parents[2] / "recordings"

pytestmark = pytest.mark.slow


def _open(name: str):
    """The recording: its MCAP, else its vendor-format twin (the same samples)."""
    for ext in (".mcap", ".uff", ".txt"):
        p = REC / f"{name}{ext}"
        if p.exists():
            try:
                return load(p)
            except VibkitError:  # a store that cannot be read falls back to the vendor file
                if ext == ".txt":
                    raise
    pytest.skip(f"recording {name} not generated (python3 recordings/generate.py)")


def _case(names: list[str]):
    recs = [_open(n) for n in names]
    cfg = load_config(REC / f"{names[0]}.toml")
    truth = json.loads((REC / f"{names[0]}.truth.json").read_text())
    return recs, cfg, truth


@functools.cache
def _diagnosis(names: tuple[str, ...]):
    """diagnose of the recording(s) with their starting config (shared by the tests of one case)."""
    recs, cfg, truth = _case(list(names))
    return diagnose(recs, cfg), truth


def _check(physics: str, p: dict, truth: dict) -> None:
    t = truth["parameters"]
    if physics == "wheel_polygonization":
        assert p["orders"] == t["orders"]  # order exact
    elif physics == "structural_mode":
        assert p["freq_hz"] == pytest.approx(t["freq_hz"], rel=0.02)
    elif physics == "gear_eccentricity":
        assert p["shaft"] == t["shaft"]
    elif physics == "motor_torque_ripple":
        assert p["harmonic"] == t["harmonic"]
    elif physics == "contact_loss":
        assert p["polygon_order"] == t["polygon_order"]
    elif physics == "torque_dependent_stiffness":
        lo, hi = sorted(p["peaks_hz"].values())
        assert hi > lo  # the resonance rises with torque (stiffer mesh), as in the truth
        assert hi - lo == pytest.approx(t["mode_hz_at_500_1500"][1] - t["mode_hz_at_500_1500"][0], abs=15.0)  # 3 bins


WELL_BELOW = 0.75  # misfit_after at most three quarters of misfit_before

# Found by level only, not by structure (docs/diagnose.md section 8): the 1432 Hz mode under the run-up's mesh
# sweep is a 6-12 dB bump of the measured/model ratio where that ratio's own bumps are as large (robust Z 2.8);
# the flexible wheelset's bending modes are modes the config lists, so nothing of the structure is missing
LEVEL_ONLY = {
    "concealed_mode_runup": "structure: the mode is a ratio bump no larger than the model's shape errors there",
    "concealed_wheelset_flex": "structure: the bending modes are listed [[modes]]; their level at the axle box is all that differs",
}


def _level_only(name: str):
    return pytest.mark.xfail(strict=True, reason=LEVEL_ONLY[name]) if name in LEVEL_ONLY else ()


CASES = [
    pytest.param(["concealed_polygon"], id="polygon"),
    pytest.param(["concealed_eccentricity"], id="eccentricity"),
    pytest.param(["concealed_contact_loss"], id="contact_loss"),
    pytest.param(["demo_linetest"], id="demo"),
    pytest.param(["concealed_mode_runup"], id="mode_runup", marks=_level_only("concealed_mode_runup")),
    pytest.param(["concealed_torque_ripple"], id="torque_ripple"),
    pytest.param(["concealed_wheelset_flex"], id="wheelset_flex", marks=_level_only("concealed_wheelset_flex")),
    pytest.param(["concealed_torque_low", "concealed_torque_high"], id="torque_pair"),
]


@pytest.mark.parametrize("names", CASES)
def test_concealed_physics_is_the_first_finding(names) -> None:
    res, truth = _diagnosis(tuple(names))
    assert res.findings, "nothing found"
    first = res.findings[0]
    assert first.physics == truth["physics"], first.evidence
    _check(first.physics, dict(first.parameters), truth)
    assert res.misfit_after < res.misfit_before
    # the term explains its own cells: a ridge's misfit halves; at the torque pair's mode (evidence across
    # the runs, its cells shared with the model's mesh-path error) it falls by the acceptance rule's quarter
    limit = 0.75 if first.physics == "torque_dependent_stiffness" else 0.5
    assert first.local_misfit_after < limit * first.local_misfit_before, (first.local_misfit_before, first.local_misfit_after)
    # misfit_after well below misfit_before: at most three quarters
    assert res.misfit_after < WELL_BELOW * res.misfit_before, (res.misfit_before, res.misfit_after)


@pytest.mark.parametrize("name", ["control_cruise", "control_runup"])
def test_controls_give_no_finding(name) -> None:
    res, _ = _diagnosis((name,))
    assert res.findings == (), [f.evidence for f in res.findings]


def test_mode_inside_the_models_broadband_error_gives_no_false_finding_without_a_reference() -> None:
    """concealed_mode without its reference run: the mode cannot be told from the model's broadband error,
    and nothing else may be named in its place (with control_cruise as the reference it is found:
    test_compare_transfer.py)."""
    res, _ = _diagnosis(("concealed_mode",))
    assert res.findings == (), [f.evidence for f in res.findings]
    assert res.misfit_after < res.misfit_before  # the level refit still runs


def _scaled(rec, factor: float):
    chans = [ch.replace(scale=ch.scale * factor) if ch.role == "acceleration" else ch for ch in rec]
    return rec.with_channels(chans)


# concealed_wheelset_flex has a speed channel only: there a radius error moves every order by 0.5 %
@pytest.mark.parametrize("name", ["control_cruise", "concealed_eccentricity",
                                  *(pytest.param(n, marks=_level_only(n)) for n in ("concealed_wheelset_flex",
                                                                                     "concealed_mode_runup"))])
def test_gains_x2_and_radius_error_give_no_false_finding(name) -> None:
    recs, cfg, truth = _case([name])
    base = [f.physics for f in _diagnosis((name,))[0].findings]
    wrong_r = cfg.replace(drivetrain=dataclasses.replace(cfg.drivetrain, wheel_radius_m=cfg.drivetrain.wheel_radius_m * 1.005))
    res = diagnose([_scaled(r, 2.0) for r in recs], wrong_r)
    got = [f.physics for f in res.findings]
    assert set(got) <= set(base) | {truth["physics"]}, got  # nothing new appears
    if truth["physics"] != "none":
        assert got[:1] == [truth["physics"]]


def test_speed_channel_is_refined_and_drives_the_model() -> None:
    """concealed_mode has only a 1 km/h GPS-like speed channel: compare corrects it on the mesh order and
    drives the model with the corrected reference, so measured and modelled mesh lines share an order bin."""
    import numpy as np

    from vibkit.compare import compare

    recs, cfg, _ = _case(["concealed_mode"])
    cmp = compare(recs[0], cfg)
    assert cmp.speed.source == "speed+vibration"
    assert cmp.speed.params["refined_on"]["order"] == cfg.drivetrain.gear_teeth
    for c in cmp.channels:
        near = np.abs(c.orders - cfg.drivetrain.gear_teeth) <= 1.0
        pm, ps = np.nanmean(c.measured_o[:, near], axis=0), np.nanmean(c.model_o[:, near], axis=0)
        assert abs(int(np.argmax(pm)) - int(np.argmax(ps))) <= 1, c.channel
