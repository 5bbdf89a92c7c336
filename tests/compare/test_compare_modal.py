"""Operational modal analysis as evidence of the diagnosis (vibkit.compare.modal)."""

from __future__ import annotations

import pytest
from compare_toy import speed_of_rec, toy_recording, toy_simulate

from vibkit.compare import compare
from vibkit.compare.diagnose import _with_modal, candidate_queue
from vibkit.compare.modal import ModalEvidence, evidence_text, identify, is_modal, modal_components
from vibkit.compare.naming import Candidate
from vibkit.dsp.oma import IdentifiedMode


def _mode(f: float, zeta: float = 0.02, expo: float | None = 0.01) -> IdentifiedMode:
    return IdentifiedMode(f, zeta, {"GB_Z": 1.0, "GB_Y": 0.5}, False, "test", speed_exponent=expo, n_stable=10)


@pytest.fixture(scope="module")
def toy_comparison(base_config):
    rec = toy_recording(base_config, duration_s=8.0)
    return compare(rec, base_config, simulator=toy_simulate, speed=speed_of_rec(rec, base_config))


def test_a_pole_that_stays_put_and_the_config_lacks_is_a_component(base_config, toy_comparison) -> None:
    ev = ModalEvidence(runs=((_mode(405.0 * 1.01), _mode(1234.0, 0.01), _mode(1700.0, expo=None)),),
                       bands_hz=((25.0, 2000.0),), notes=())
    comps = modal_components(ev, base_config, [toy_comparison])
    # 405 * 1.01 is the config's housing-1; 1700 Hz was seen at one speed only (could be a line): neither
    assert [round(c.frequency_hz) for c in comps] == [1234]
    c = comps[0]
    df = float(toy_comparison.channels[0].frequency_hz[1] - toy_comparison.channels[0].frequency_hz[0])
    assert is_modal(c) and c.kind == "frequency" and c.width_hz == pytest.approx(max(2 * 0.01 * 1234.0, 4 * df))
    # a resonance the structure stage located there already is not located twice
    assert modal_components(ev, base_config, [toy_comparison], located=comps) == []
    # the queue names it a structural mode, in the words of the identification
    queue = candidate_queue(base_config, [toy_comparison], comps, modes=ev)
    assert queue and queue[0][1][0].physics == "structural_mode"
    assert queue[0][1][0].evidence.startswith("operational modal analysis identifies a pole at 1234.0 Hz")


def test_every_frequency_candidate_says_what_the_identification_saw(toy_comparison, base_config) -> None:
    ev = ModalEvidence(runs=((_mode(733.0),),), bands_hz=((25.0, 2000.0),), notes=())
    assert "pole at 733.0 Hz" in evidence_text(ev, 740.0)
    assert "no pole within 2% of 1500.0 Hz" in evidence_text(ev, 1500.0)
    assert evidence_text(ev, 2400.0) == ""  # outside the band identified: nothing either way
    comp = modal_components(ev, base_config.replace(modes=()), [toy_comparison])[0]
    cand = Candidate("structural_mode", {"freq_hz": 1500.0}, "a hump; constant; no known mode within 6 %: structural_mode",
                     comp.__class__(**{**{f: getattr(comp, f) for f in comp.__dataclass_fields__}, "source": "structure"}))
    assert _with_modal(cand, ev).evidence.endswith("identifies no pole within 2% of 1500.0 Hz")


def test_identification_of_a_toy_run_finds_its_modes_and_a_run_without_two_channels_gives_none(
        base_config, toy_comparison) -> None:
    # the identification itself is tested on a known 6-mode system in tests/dsp/test_oma.py; the toy drives each
    # channel's modes with its own noise (no common shape), so only its strongest mode is asked for here
    ev = identify([toy_comparison], base_config)
    found = [m.freq_hz for m in ev.runs[0] or ()]
    assert any(abs(f - 405.0) <= 0.02 * 405.0 for f in found), found
    assert ev.bands_hz[0][0] < 405.0 < ev.bands_hz[0][1]
    one = base_config.replace(channels=base_config.channels.__class__(speed="SPEED", response=("GB_Z",)))
    rec = toy_recording(one, duration_s=8.0)
    c1 = compare(rec, one, simulator=toy_simulate, speed=speed_of_rec(rec, one))
    ev1 = identify([c1], one)
    assert ev1.runs == (None,) and "at least two response channels" in ev1.notes[0]


def test_a_mode_tracked_across_torques_is_the_torque_candidate_when_the_peaks_show_none(
        base_config, toy_comparison) -> None:
    from vibkit.dsp.oma import TrackedMode

    df = float(toy_comparison.channels[0].frequency_hz[1] - toy_comparison.channels[0].frequency_hz[0])
    moved = TrackedMode((578.0, 578.0 + 3 * df), (0.02, 0.02), (1.0, 0.97), 100 * 3 * df / 578.0, ("500_nm", "1500_nm"))
    still = TrackedMode((405.0, 405.0 + 0.5 * df), (0.02, 0.02), (1.0, 0.99), 0.1, ("500_nm", "1500_nm"))
    ev = ModalEvidence(runs=((_mode(405.0), _mode(578.0)), (_mode(405.0), _mode(578.0 + 3 * df))),
                       bands_hz=((25.0, 2000.0),) * 2, notes=(), tracked=(still, moved), torques_nm=(500.0, 1500.0),
                       tracked_torques_nm=(500.0, 1500.0))
    queue = candidate_queue(base_config, [toy_comparison, toy_comparison], [], modes=ev)
    cand = queue[0][1][0]
    assert cand.physics == "torque_dependent_stiffness" and cand.parameters["mode"] == "housing-2"
    assert cand.parameters["runs"] == [(500.0, 578.0), (1500.0, 578.0 + 3 * df)]
    assert "operational modal analysis tracks the mode" in cand.evidence
    assert queue[0][0].width_hz == pytest.approx(7 * df)
    # a shift of less than two cells, or a model whose stiffness already follows the torque: no candidate
    small = ModalEvidence(runs=ev.runs, bands_hz=ev.bands_hz, notes=(), tracked=(still,), torques_nm=ev.torques_nm,
                          tracked_torques_nm=ev.tracked_torques_nm)
    assert candidate_queue(base_config, [toy_comparison, toy_comparison], [], modes=small) == []
    modelled = base_config.replace(structure=base_config.structure.__class__(torque_dependent_stiffness=True))
    assert candidate_queue(modelled, [toy_comparison, toy_comparison], [], modes=ev) == []
