"""diagnose on the analytic toy model: each injected term is named first, fitted, and the misfit falls.

The toy (compare_toy.py) is linear in every amplitude, so a fitted amplitude must come back within
a few per cent (the cell scatter of ~1-2 dB over 15 speed bins averages down to ~0.5 dB ~ 6 % in
amplitude; 10 % tolerances below).
"""

from __future__ import annotations

import pytest
from compare_toy import speed_of_rec, toy_recording, toy_simulate

from vibkit.compare import check_recordings, compare, diagnose
from vibkit.config import Eccentricity, ModeSpec, parse_config
from vibkit.errors import ParameterError

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib


def _diag(rec, cfg, **kw):
    return diagnose(rec, cfg, simulator=toy_simulate, speeds=[speed_of_rec(rec, cfg)], **kw)


CASES = {
    "polygon": (lambda b: b.with_excitations(polygon_orders=(12, 20), polygon_amplitudes_mm=(0.01, 0.015)),
                "wheel_polygonization", lambda p: p["orders"] == [20] and p["amplitudes_mm"][0] == pytest.approx(0.015, rel=0.1)),
    "mode": (lambda b: b.replace(modes=(*b.modes, ModeSpec("x", 733.0, 0.015))),
             "structural_mode", lambda p: p["freq_hz"] == pytest.approx(733.0, rel=0.02)
             and p["damping_ratio"] == pytest.approx(0.015, abs=0.006)),
    "eccentricity": (lambda b: b.with_excitations(eccentricity=(Eccentricity("pinion", 0.2),)),
                     "gear_eccentricity", lambda p: p["shaft"] == "pinion" and p["am"] == pytest.approx(0.2, rel=0.1)),
    "torque_ripple": (lambda b: b.with_excitations(torque_ripple_harmonics=(6,), torque_ripple_fractions=(0.01,)),
                      "motor_torque_ripple", lambda p: p["harmonic"] == 6 and p["fraction"] == pytest.approx(0.01, rel=0.1)),
    "contact_loss": (lambda b: b.with_excitations(contact="hertz"), "contact_loss", lambda p: p["contact"] == "hertz"),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
def test_injected_effect_is_named_first_and_fitted(base_config, case) -> None:
    make, physics, check = CASES[case]
    start = base_config.with_excitations(polygon_amplitudes_mm=(0.03,)) if case == "contact_loss" else base_config
    truth = make(start)
    rec = toy_recording(truth, fs=10_000.0)
    res = _diag(rec, start)
    assert res.findings, f"{case}: nothing found"
    first = res.findings[0]
    assert first.physics == physics, first.evidence
    assert check(dict(first.parameters)), dict(first.parameters)
    assert res.misfit_after < 0.5 * res.misfit_before
    assert first.misfit_after == res.misfit_after or len(res.findings) > 1
    assert "dB above the model" in first.evidence and "km/h" in first.evidence
    if case == "mode":  # the operational modal analysis of the measurement is part of the evidence, either way
        assert "operational modal analysis identifies" in first.evidence, first.evidence


@pytest.mark.slow
@pytest.mark.parametrize("p", [0.2, 0.35])
def test_broad_mode_below_the_line_level_is_located_as_a_hump_and_fitted(base_config, p) -> None:
    """A well-damped mode (zeta 0.05, 110 Hz half-power band) a few dB over the broadband: no column of the
    maps stands out; the structure stage finds it as a resonance of the measurement that the model lacks (a
    peak of the measured over the model's line-free level); frequency, damping and participation come back.
    The toy's broadband is exact, so the comparison is run without its broadband allowance (transfer_octaves=0)."""
    truth = base_config.replace(modes=(*base_config.modes, ModeSpec("x", 1100.0, 0.05, {"GB_Z": p, "GB_Y": 0.6 * p})))
    rec = toy_recording(truth, fs=10_000.0)
    res = _diag(rec, base_config, transfer_octaves=0.0)
    first = res.findings[0]
    assert first.component.width_hz > 0 and first.component.kind == "frequency"
    assert first.physics == "structural_mode", first.evidence
    par = dict(first.parameters)
    assert par["freq_hz"] == pytest.approx(1100.0, rel=0.02)
    assert par["damping_ratio"] == pytest.approx(0.05, abs=0.01)
    assert par["participation"]["GB_Z"] == pytest.approx(p, rel=0.15)
    assert first.local_misfit_after < 0.1 * first.local_misfit_before
    assert res.to_json()["findings"][0]["location"]["width_hz"] == first.component.width_hz > 0


def test_explained_recording_gives_no_finding_with_an_exact_broadband(base_config) -> None:
    res = _diag(toy_recording(base_config, fs=10_000.0, seed=3), base_config, transfer_octaves=0.0)
    assert res.findings == (), [f.evidence for f in res.findings]


def test_explained_recording_gives_no_finding(base_config) -> None:
    res = _diag(toy_recording(base_config, fs=10_000.0, seed=3), base_config)
    assert res.findings == ()
    assert res.misfit_after == res.misfit_before
    assert res.to_json()["findings"] == []


@pytest.mark.parametrize("kw", [{"gain": 2.0}, {"radius_factor": 1.005},
                                pytest.param({"gain": 2.0, "radius_factor": 0.995}, marks=pytest.mark.slow)])  # both at once: slow run
def test_wrong_sensitivity_and_wheel_radius_give_no_false_finding(base_config, kw) -> None:
    res = _diag(toy_recording(base_config, fs=10_000.0, seed=5, **kw), base_config)
    assert res.findings == (), [f.evidence for f in res.findings]


@pytest.mark.slow
def test_polygon_survives_gain_and_radius_errors(base_config) -> None:
    truth = base_config.with_excitations(polygon_orders=(12, 20), polygon_amplitudes_mm=(0.01, 0.015))
    res = _diag(toy_recording(truth, fs=10_000.0, gain=2.0, radius_factor=1.005), base_config)
    assert [f.physics for f in res.findings][:1] == ["wheel_polygonization"]
    assert res.findings[0].parameters["orders"] == [20]


@pytest.mark.slow
def test_improved_config_loads_back_and_reproduces_misfit_after(base_config) -> None:
    truth = base_config.with_excitations(polygon_orders=(12, 20), polygon_amplitudes_mm=(0.01, 0.015))
    rec = toy_recording(truth, fs=10_000.0)
    res = _diag(rec, base_config)
    cfg = parse_config(tomllib.loads(res.model_config))
    assert cfg.excitations.polygon_orders == (12, 20)
    again = compare(rec, cfg, simulator=toy_simulate, speed=speed_of_rec(rec, cfg))
    assert again.misfit == pytest.approx(res.misfit_after, rel=1e-9)
    js = res.to_json()
    assert set(js) >= {"misfit_before", "misfit_after", "findings", "model_config"}
    assert set(js["findings"][0]) >= {"physics", "parameters", "evidence", "misfit_after"}


def test_recordings_of_different_sample_rates_are_refused(base_config) -> None:
    a = toy_recording(base_config, duration_s=4.0, fs=5000.0)
    b = toy_recording(base_config, duration_s=4.0, fs=10_000.0).with_metadata(source_file="b.mcap")
    with pytest.raises(ParameterError, match=r"b\.mcap: channel 'GB_Z' is sampled at 10000 Hz but toy\.mcap at 5000 Hz"):
        check_recordings([a, b], base_config)


def test_recordings_of_different_drivetrains_are_refused(base_config) -> None:
    a = toy_recording(base_config, duration_s=4.0).with_metadata(drivetrain="35/85")
    b = toy_recording(base_config, duration_s=4.0).with_metadata(source_file="b.mcap", drivetrain="30/90")
    with pytest.raises(ParameterError, match=r"b\.mcap: drivetrain '30/90' differs from toy\.mcap's '35/85'"):
        diagnose([a, b], base_config, simulator=toy_simulate)


def test_bad_options_are_named(base_config) -> None:
    rec = toy_recording(base_config, duration_s=4.0)
    with pytest.raises(ParameterError, match=r"max_terms=-1 must be >= 0"):
        diagnose(rec, base_config, simulator=toy_simulate, max_terms=-1)
    with pytest.raises(ParameterError, match="diagnose needs at least one recording"):
        diagnose([], base_config, simulator=toy_simulate)
    with pytest.raises(ParameterError, match="speeds holds 2 references for 1 recordings"):
        diagnose(rec, base_config, simulator=toy_simulate, speeds=[speed_of_rec(rec, base_config)] * 2)


def test_an_order_component_must_be_a_line_in_the_order_map(base_config) -> None:
    """At one speed (cruise) a ridge search can read the flank of a resonance at an order; no
    order-locked term makes anything but a line. The polygon line the model lacks stands tens of dB
    above the order spectrum beside it and gets its candidates; the same component moved onto the
    flank of a mode the model lacks (0.5-1 order off its peak) gets none."""
    import dataclasses

    from vibkit.compare import locate
    from vibkit.compare.naming import LINE_SIGMAS, candidates_for, line_prominence

    truth = base_config.with_excitations(polygon_orders=(12, 20), polygon_amplitudes_mm=(0.01, 0.015)).replace(
        modes=(*base_config.modes, ModeSpec("x", 540.0, 0.03)))
    rec = toy_recording(truth, fs=10_000.0, v0=220.0, v1=220.0)
    cmp = compare(rec, base_config, simulator=toy_simulate, speed=speed_of_rec(rec, base_config))
    line = next(c for c in locate([cmp]) if c.kind == "order" and abs(c.order - 20.0) < 0.1)
    prom, sig = line_prominence(line, [cmp])
    assert prom > 10.0 and prom > LINE_SIGMAS * sig
    assert [c.physics for c in candidates_for(line, base_config, [cmp])][:1] == ["wheel_polygonization"]
    fw = line.frequency_hz / line.order
    flank = dataclasses.replace(line, order=24.0, frequency_hz=24.0 * fw)  # 540 Hz mode at 23.9 orders
    prom_f, sig_f = line_prominence(flank, [cmp])
    assert prom_f < LINE_SIGMAS * sig_f
    assert candidates_for(flank, base_config, [cmp]) == []


def test_mode_frequency_fit_is_not_pulled_by_a_line_crossing_it(base_config) -> None:
    """A lightly damped mode the config lacks, excited by broadband only, at 1600 Hz; the run-up's strong mesh
    line (20 % stronger than the model's) sweeps 1311-2621 Hz and crosses it in one speed bin. The curve fit of
    a column component (as located where a model line in the window makes the hump search pass the hump
    over, e.g. concealed_mode_runup) must give the mode, not the line: per speed bin the excess is read
    relative to that bin's model level and the bins are combined by their median (the line's power
    difference is thousands of times the mode's; the plain mean over the bins gave 1313 Hz)."""
    import dataclasses

    from vibkit.compare import locate
    from vibkit.compare.fit import fit_mode_shape

    start = base_config.with_excitations(mesh_amplitudes=(10.0,))
    truth = start.replace(modes=(*start.modes, ModeSpec("x", 1600.0, 0.015, {"GB_Z": 0.1, "GB_Y": 0.06})))
    rec = toy_recording(truth.with_excitations(mesh_amplitudes=(12.0,)), fs=10_000.0, seed=4)
    cmp = compare(rec, start, simulation=toy_simulate(start, rec), speed=speed_of_rec(rec, start))
    near = [c for c in locate(cmp) if c.kind == "frequency" and c.sign == "excess" and abs(c.frequency_hz / 1600 - 1) < 0.03]
    assert near, [c.describe() for c in locate(cmp)[:5]]
    for comp in (near[0], dataclasses.replace(near[0], width_hz=0.0)):  # the hump and the column fit
        fn, zeta = fit_mode_shape(comp, [cmp])
        assert fn == pytest.approx(1600.0, rel=0.005)
        assert zeta == pytest.approx(0.015, abs=0.005)


def test_known_mode_at_is_the_half_power_band_within_six_percent(base_config) -> None:
    from vibkit.compare.naming import known_mode_at

    rec = toy_recording(base_config, fs=10_000.0, duration_s=4.0)
    cmp = compare(rec, base_config, simulation=toy_simulate(base_config, rec), speed=speed_of_rec(rec, base_config))
    cfg = base_config.replace(modes=(*base_config.modes, ModeSpec("wheel-rail", 750.0, 0.08)))
    assert known_mode_at(cfg, 402.6, [cmp]).name == "housing-1"  # 2 zeta f = 16 Hz
    assert known_mode_at(cfg, 425.0, [cmp]) is None
    assert known_mode_at(cfg, 790.0, [cmp]).name == "wheel-rail"
    assert known_mode_at(cfg, 800.0, [cmp]) is None  # inside 2 zeta f = 120 Hz, but beyond the 6 % of a near mode


def test_a_listed_mode_the_measurement_places_elsewhere_is_a_correction_not_a_finding(base_config) -> None:
    # the test article has mode x at 733 Hz; the analyst lists it 4.5 % high: a parameter of a term the config
    # has (like a participation), so the diagnosis moves it and says so, and names no left-out physics
    truth = base_config.replace(modes=(*base_config.modes, ModeSpec("x", 733.0, 0.015)))
    start = base_config.replace(modes=(*base_config.modes, ModeSpec("x", 733.0 * 1.045, 0.015)))
    res = _diag(toy_recording(truth, fs=10_000.0), start)
    assert res.findings == (), [(f.physics, dict(f.parameters)) for f in res.findings]
    assert [f.parameters["replaces"] for f in res.corrections] == ["x"]
    assert res.corrections[0].parameters["freq_hz"] == pytest.approx(733.0, rel=0.01)
    assert next(m for m in res.config_after.modes if m.name == "x").freq_hz == pytest.approx(733.0, rel=0.01)
    js = res.to_json()
    assert js["findings"] == [] and js["corrections"][0]["parameters"]["replaces"] == "x"


def test_a_mode_whose_half_power_band_leaves_the_fitted_window_is_no_resonance(base_config) -> None:
    from vibkit.compare.fit import fit_window, resonance_observed
    from vibkit.compare.mismatch import MismatchComponent

    rec = toy_recording(base_config, duration_s=4.0)
    cmp = compare(rec, base_config, simulator=toy_simulate, speed=speed_of_rec(rec, base_config))
    df = float(cmp.channels[0].frequency_hz[1] - cmp.channels[0].frequency_hz[0])
    line = MismatchComponent(kind="frequency", sign="excess", order=float("nan"), frequency_hz=55.0, z=5.0, z_other=0.0,
                             excess_db=3.0, peak_db=3.0, speed_kmh=(200.0, 200.0), n_bins=1, n_observed=1,
                             model_above_floor_db=0.0, channels=("GB_Z",), source="toy")
    assert fit_window(line) == pytest.approx((44.0, 66.0))
    # both sides seen: a lightly damped mode at the line
    assert resonance_observed(line, [cmp], 55.0, 0.02) == ""
    # the upper half-power frequency (68.4 Hz) lies beyond the window: a level slope across it, not a resonance
    why = resonance_observed(line, [cmp], 58.4, 0.172)
    assert "runs out of the 44.0-66.0 Hz" in why
    # one cell in from the edge: a band reaching the last cell is not seen to fall
    assert resonance_observed(line, [cmp], 55.0, (11.0 - 0.5 * df) / 55.0) != ""


def test_a_candidate_whose_simulation_diverges_fails_and_the_diagnosis_goes_on(base_config) -> None:
    from vibkit.model.simulate import SimulationError

    truth = base_config.with_excitations(polygon_orders=(12, 20), polygon_amplitudes_mm=(0.01, 0.015))
    rec = toy_recording(truth)

    def diverging(cfg, r):
        if 20 in cfg.excitations.polygon_orders:
            raise SimulationError("simulation unstable at step 1 (t=0.000050 s, internal rate 20000 Hz): test")
        return toy_simulate(cfg, r)

    res = diagnose(rec, base_config, simulator=diverging, speeds=[speed_of_rec(rec, base_config)], max_terms=1)
    assert not any(20 in f.parameters.get("orders", ()) for f in res.findings)
    assert res.unexplained  # the polygon line is still reported as left unexplained
