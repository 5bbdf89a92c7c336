"""Transfer-path calibration on a reference run (vibkit.compare.transfer) and broad-hump location.

Analytic truth: a 'measurement' made by the built-in model whose rail path was filtered by a known
curve (vibkit.model.transfer, another rail realisation) must give that curve back. On the bundled
recordings: with control_cruise as the reference, the 830 Hz mode concealed in concealed_mode is
located as a broad fixed-frequency hump on the housing channels, and the generator's counterfactual
(the same run without the mode) shows no component there.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover (Python 3.10)
    import tomli as tomllib

from vibkit.compare import compare, diagnose, locate
from vibkit.compare.transfer import calibrate_transfer, estimate_transfer
from vibkit.config import ChannelMap, Excitations, ModelConfig, ModeSpec, TransferSpec, load_config
from vibkit.errors import ParameterError
from vibkit.io import load
from vibkit.model import OperatingProfile, simulate

REC = Path(__file__).resolve().parents[2] / "recordings"
FS = 5120.0
F_MODE = 829.79  # recordings/concealed_mode.truth.json


def _config() -> ModelConfig:
    return ModelConfig(channels=ChannelMap(speed="SPEED", response=("GB_Z", "GB_Y")),
                       modes=(ModeSpec("housing-1", 578.0, 0.02), ModeSpec("housing-3", 927.0, 0.02)),
                       excitations=Excitations(mesh_harmonics=(1,), pinion_orders=(12.0,), rail_irregularity=True))


def _truth_db(f: np.ndarray) -> np.ndarray:
    return 8.0 * np.exp(-0.5 * ((f - 700.0) / 60.0) ** 2) - 4.0 * (f > 1500.0) + 3.0


def test_estimated_curve_is_the_one_the_measurement_was_made_with() -> None:
    cfg = _config()
    f = np.fft.rfftfreq(1024, 1 / FS)
    truth = tuple(TransferSpec(ch, tuple(f), tuple(_truth_db(f))) for ch in cfg.channels.response)
    prof = OperatingProfile.synthetic(duration_s=8.0, kind="constant", v_max_kmh=220.0)
    meas = simulate(cfg.replace(transfer=truth), prof, fs_out=FS, seed=7)  # another rail realisation
    est = estimate_transfer(meas, cfg)
    assert [t.channel for t in est] == ["GB_Z", "GB_Y"]
    fw = 220.0 / 3.6 / (2 * np.pi * cfg.drivetrain.wheel_radius_m)
    lines = (12.0 * cfg.drivetrain.ratio * fw, cfg.drivetrain.gear_teeth * fw)  # the model's own lines: interpolated
    for t in est:
        fe, ge = np.asarray(t.freq_hz), np.asarray(t.gain_db)
        band = (fe > 100) & (fe < 2000) & (np.abs(fe - 1500.0) > 25.0)  # the median window smooths the step
        for fl in lines:
            band &= np.abs(fe - fl) > 40.0
        err = np.abs(ge[band] - _truth_db(fe[band]))
        assert np.median(err) < 0.5, (t.channel, np.median(err))
        assert np.quantile(err, 0.9) < 1.0, (t.channel, np.quantile(err, 0.9))
        assert t.modes == ("housing-1", "housing-3") and t.path == "rail"


def test_two_references_are_averaged_in_db() -> None:
    cfg = _config()
    prof = OperatingProfile.synthetic(duration_s=4.0, kind="constant", v_max_kmh=220.0)
    a = simulate(cfg, prof, fs_out=FS, seed=3)
    b = simulate(cfg, prof, fs_out=FS, seed=4)
    one = calibrate_transfer(a, cfg).transfer
    both = calibrate_transfer([a, b], cfg).transfer
    two = calibrate_transfer(b, cfg).transfer
    for x, y, z in zip(one, both, two, strict=True):
        np.testing.assert_allclose(y.gain_db, 0.5 * (np.asarray(x.gain_db) + np.asarray(z.gain_db)), atol=0.011)


def test_a_model_without_rail_cannot_be_calibrated() -> None:
    cfg = _config().with_excitations(rail_irregularity=False)
    prof = OperatingProfile.synthetic(duration_s=2.0, kind="constant", v_max_kmh=220.0)
    rec = simulate(_config(), prof, fs_out=FS).with_metadata(source_file="ref.mcap")
    with pytest.raises(ParameterError, match=r"ref\.mcap: .*rail_irregularity is false"):
        estimate_transfer(rec, cfg)


@pytest.fixture(scope="module")
def mode_case():
    sys.path.insert(0, str(REC))
    try:
        import virtual_test as vt
    finally:
        sys.path.remove(str(REC))
    cfg = load_config(REC / "concealed_mode.toml")
    ref, ref_cfg = load(REC / "control_cruise.mcap"), load_config(REC / "control_cruise.toml")
    from vibkit.compare import with_reference

    calibrated = with_reference(cfg, ref, reference_config=ref_cfg)
    counterfactual = vt.build("concealed_mode", counterfactual=True).recording
    return cfg, calibrated, load(REC / "concealed_mode.mcap"), counterfactual, (ref, ref_cfg)


def test_reference_calibration_brings_the_model_to_the_recording(mode_case) -> None:
    cfg, calibrated, rec, _cf, _ref = mode_case
    raw, cal = compare(rec, cfg), compare(rec, calibrated)
    assert cal.misfit < 0.3 * raw.misfit, (raw.misfit, cal.misfit)
    assert {t.channel for t in calibrated.transfer} == set(cfg.channels.response)
    assert all(t.reference.endswith("control_cruise.uff") or "control_cruise" in t.reference for t in calibrated.transfer)


def test_concealed_mode_is_located_as_a_hump_only_where_the_recording_has_it(mode_case) -> None:
    _cfg, calibrated, rec, cf, _ref = mode_case
    comps = locate(compare(rec, calibrated))
    hump = [c for c in comps if c.kind == "frequency" and c.sign == "excess" and abs(c.frequency_hz / F_MODE - 1) < 0.03]
    assert hump, [c.describe() for c in comps]
    assert comps[0] is hump[0], "the concealed mode is the strongest component"
    assert hump[0].width_hz > 0 and {"GB_Z", "GB_Y"} <= set(hump[0].channels)
    # the same run without the mode, calibrated on the same reference: nothing there
    near = [c for c in locate(compare(cf, calibrated)) if c.kind == "frequency" and c.sign == "excess"
            and abs(c.frequency_hz / F_MODE - 1) < 0.1]
    assert not near, [c.describe() for c in near]


@pytest.mark.slow
def test_concealed_mode_with_reference_is_found_and_fitted_as_a_rail_driven_mode(mode_case) -> None:
    """Calibrated on control_cruise, the hump is named structural_mode first, within 2 % of the generator's
    829.8 Hz, as a mode the wheel-rail force drives (the generator's is excited by the rail only); with the
    rail paths calibrated, the hump is a peak of the measured/model ratio (compare.structure); the whole
    misfit ends well below where it started."""
    cfg, _cal, rec, _cf, (ref, ref_cfg) = mode_case
    res = diagnose(rec, cfg, reference=ref, reference_config=ref_cfg)
    assert res.findings, [c.describe() for c in res.components[:3]]
    first = res.findings[0]
    assert first.physics == "structural_mode", first.evidence
    p = dict(first.parameters)
    assert p["freq_hz"] == pytest.approx(F_MODE, rel=0.02)
    assert p["drive"] == "contact"
    # its own cells (the structure component's 80 Hz window on all three channels, AB_Z included where the mode
    # does not show) improve: 15.3 -> 12.0 dB^2; the acceptance rule's information criterion judged them
    assert first.local_misfit_after < first.local_misfit_before
    assert res.misfit_after < 0.75 * res.misfit_before
    # the written config holds the mode with its drive
    from vibkit.config import parse_config

    again = parse_config(tomllib.loads(res.model_config))
    assert any(m.drive == "contact" and m.freq_hz == p["freq_hz"] for m in again.modes)


@pytest.mark.slow
def test_counterfactual_with_reference_gives_no_finding(mode_case) -> None:
    cfg, _cal, _rec, cf, (ref, ref_cfg) = mode_case
    res = diagnose(cf, cfg, reference=ref, reference_config=ref_cfg)
    assert res.findings == (), [f.evidence for f in res.findings]
    assert res.config_before.transfer and res.params["reference"]


def test_reference_config_missing_a_response_channel_is_named(mode_case) -> None:
    cfg, _cal, rec, _cf, (ref, ref_cfg) = mode_case
    bad = ref_cfg.replace(channels=ref_cfg.channels.__class__(**{**{f: getattr(ref_cfg.channels, f) for f in
                                                                   ("tacho", "tacho_pulses_per_rev", "speed",
                                                                    "speed_delay_s", "torque", "stress")},
                                                                "response": ("GB_Z", "GB_Y")}))
    with pytest.raises(ParameterError, match="lacks response channel\\(s\\) 'AB_Z'"):
        diagnose(rec, cfg, reference=ref, reference_config=bad)


def test_reference_of_another_sample_rate_is_refused(mode_case) -> None:
    _cfg, _cal, _rec, _cf, (ref, ref_cfg) = mode_case
    demo = load(REC / "demo_linetest.mcap")  # 10 kHz; control_cruise is 5120 Hz
    with pytest.raises(ParameterError, match=r"channel 'GB_Z' is sampled at 5120 Hz but demo_linetest\.mcap at 10000 Hz"):
        diagnose(demo, load_config(REC / "demo_linetest.toml"), reference=ref, reference_config=ref_cfg)
