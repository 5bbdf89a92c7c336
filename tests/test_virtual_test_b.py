"""Virtual test B (recordings/virtual_test_b/): an independent generator of concealed-physics cases.

The set is generated once per module into a temp folder (the binaries are not in the repository).
Checked here: generation is deterministic (same bytes on a rerun); every config parses and names
only channels its recording holds; every truth uses DESIGN.md's physics vocabulary; the recordings
load with vibkit.io.load with the right units and roles; every left-out effect is *present* (a
targeted look, the order spectrum from the recording's own tacho or the PSD in the mode's band,
shows it >= 6 dB above the counterfactual: same seed, effect off) and *concealed* (no prominent
peak of the plain whole-record averaged spectrum is new against the counterfactual; see
recordings/virtual_test_b/checks.py for the definitions).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib
from virtual_test_b_package import PKG
from virtual_test_b_package import load as load_virtual_test_b

from vibkit.config import parse_config
from vibkit.io import load

ROOT = Path(__file__).resolve().parents[1]

VOCABULARY = {"wheel_polygonization", "structural_mode", "wheelset_flexibility", "gear_eccentricity",
              "mesh_harmonics", "motor_torque_ripple", "torque_dependent_stiffness", "contact_loss",
              "track_irregularity", "none"}
KEYS = {"wheel_polygonization": {"orders"}, "structural_mode": {"freq_hz"}, "wheelset_flexibility": set(),
        "gear_eccentricity": {"shaft"}, "mesh_harmonics": {"harmonic"}, "motor_torque_ripple": {"harmonic"},
        "torque_dependent_stiffness": {"shift_pct"}, "contact_loss": {"polygon_order"}, "none": set()}


vtb = load_virtual_test_b()
checks = importlib.import_module("virtual_test_b.checks")

EFFECT_CASES = [c.case_id for c in vtb.CASES if c.physics != "none"]


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("vtb")
    folders = vtb.generate(out)
    assert [f.name for f in folders] == [c.case_id for c in vtb.CASES]
    return out


@pytest.fixture(scope="module")
def counterfactuals() -> dict:
    return {cid: vtb.signals(vtb.case(cid), effect=False) for cid in EFFECT_CASES}


def _on(generated: Path, cid: str) -> list:
    """(file, spec, signals) of the written recordings of `cid`, read back with vibkit.io.load."""
    c = vtb.case(cid)
    out = []
    for fname, spec in vtb.run_specs(c):
        rec = load(generated / cid / fname)
        out.append((fname, spec, checks.signals_from_recording(rec, spec)))
    return out


# ------------------------------------------------------------------------------------------------
def test_case_set_covers_the_vocabulary_and_two_drivetrains():
    phys = [c.physics for c in vtb.CASES]
    assert set(phys) >= VOCABULARY - {"track_irregularity"}
    assert phys.count("none") >= 3
    assert 12 <= len(phys) <= 14
    modes = sorted(c.key["freq_hz"] for c in vtb.CASES if c.physics == "structural_mode")
    assert modes[0] < 80 and 1500 <= modes[-1] <= 2500
    teeth = {(c.spec.gear.pinion_teeth, c.spec.gear.gear_teeth) for c in vtb.CASES}
    assert (35, 85) in teeth and len(teeth) >= 2
    assert {c.spec.fs for c in vtb.CASES} == {5120.0, 10240.0, 12800.0, 25600.0}
    assert len({c.case_id for c in vtb.CASES}) == len(vtb.CASES)


def test_generation_is_deterministic(generated, tmp_path):
    for cid in ("b05_bench_mode_45hz", "b11_torque_stiffness"):
        again = vtb.generate(tmp_path, only=[cid])[0]
        for f in sorted((generated / cid).iterdir()):
            assert (again / f.name).read_bytes() == f.read_bytes(), f"{cid}/{f.name} differs on a rerun"
    assert not list(tmp_path.rglob("*.part")) and not list(tmp_path.rglob(".*tmp*"))


@pytest.mark.parametrize("cid", [c.case_id for c in vtb.CASES])
def test_files_config_and_truth(generated, cid):
    c = vtb.case(cid)
    folder = generated / cid
    truth = json.loads((folder / "truth.json").read_text())
    assert truth["case_id"] == cid and truth["description"]
    exp = truth["expected"]
    assert exp["physics"] in VOCABULARY
    assert set(exp["key"]) == KEYS[exp["physics"]]
    assert set(exp["tolerance"]) <= set(exp["key"])
    files = truth.get("recordings", ["recording.uff"])
    assert sorted(p.name for p in folder.iterdir()) == sorted([*files, "config.toml", "truth.json"])
    cfg = parse_config(tomllib.loads((folder / "config.toml").read_text()), source=str(folder / "config.toml"))
    assert cfg.drivetrain.pinion_teeth == c.spec.gear.pinion_teeth
    assert cfg.drivetrain.gear_teeth == c.spec.gear.gear_teeth
    assert all(not m.participation for m in cfg.modes)
    for fname in files:
        rec = load(folder / fname)
        names = set(rec.names)
        ch = cfg.channels
        named = [*ch.response, *(x for x in (ch.tacho, ch.speed, ch.torque) if x)]
        assert set(named) <= names, f"{cid}: config names {set(named) - names} not in {fname}"
        assert set(ch.response) == {s.name for s in c.spec.sensors}
        for s in c.spec.sensors:
            x = rec.channel(s.name)
            assert x.role == "acceleration" and x.unit == s.unit and x.fs == c.spec.fs
            assert 6.0 <= x.duration <= 10.0
        if ch.tacho:
            t = rec.channel(ch.tacho)
            assert t.unit == "V" and t.fs == c.spec.fs and -0.2 <= t.values.min() < 0.5 < 4.5 < t.values.max() <= 5.2
        if ch.speed:
            sp = rec.channel(ch.speed)
            assert sp.unit == "km/h" and sp.role == "speed" and sp.fs <= 50
        if ch.torque:
            tq = rec.channel(ch.torque)
            assert tq.unit == "N*m" and tq.role == "torque"


@pytest.mark.parametrize("cid", [c.case_id for c in vtb.CASES])
def test_config_leaves_out_exactly_the_effect(generated, cid):
    """The config's [excitations]/[structure] match the physics without the effect, and a control's
    match the recording's physics."""
    c = vtb.case(cid)
    cfg = parse_config(tomllib.loads((generated / cid / "config.toml").read_text()))
    s = vtb.without_effect(c)
    e = cfg.excitations
    assert list(e.polygon_orders) == sorted(s.exc.polygon_mm)
    assert list(e.mesh_harmonics) == sorted(s.exc.mesh_um)
    assert list(e.torque_ripple_harmonics) == sorted(s.exc.ripple)
    assert [x.shaft for x in e.eccentricity] == [x[0] for x in s.exc.eccentricity]
    assert e.contact == s.exc.contact
    assert cfg.structure.wheelset_flexible == s.exc.wheelset_flexible
    assert cfg.structure.torque_dependent_stiffness == s.exc.torque_dependent_stiffness
    listed = {m.name: m for m in cfg.modes}
    for m in c.spec.modes:
        if m.name in listed:
            assert abs(listed[m.name].freq_hz / m.freq_hz - 1) <= 0.025
            assert 0.69 <= listed[m.name].damping_ratio / m.zeta <= 1.51
    if c.physics == "structural_mode":
        f = c.key["freq_hz"]
        assert all(abs(m.freq_hz - f) > c.tolerance["freq_hz"] for m in cfg.modes)
    if c.physics == "none":
        assert s == c.spec


@pytest.mark.parametrize("cid", [c for c in EFFECT_CASES if vtb.case(c).physics != "torque_dependent_stiffness"])
def test_effect_present_against_counterfactual(generated, counterfactuals, cid):
    c = vtb.case(cid)
    gain = checks.presence_db(c, _on(generated, cid), counterfactuals[cid])
    assert gain >= 6.0, f"{cid}: the effect stands only {gain:.1f} dB above the counterfactual"


@pytest.mark.parametrize("cid", [c for c in EFFECT_CASES if vtb.case(c).physics != "torque_dependent_stiffness"])
def test_effect_concealed_in_plain_spectrum(generated, counterfactuals, cid):
    c = vtb.case(cid)
    new = checks.new_prominent_peaks(c, _on(generated, cid), counterfactuals[cid])
    assert not new, f"{cid}: the effect makes new prominent peaks {new}"


def test_torque_pair_shift_present_and_each_run_looks_known(generated, counterfactuals):
    cid = "b11_torque_stiffness"
    c = vtb.case(cid)
    cfg = parse_config(tomllib.loads((generated / cid / "config.toml").read_text()))
    f_cfg = next(m.freq_hz for m in cfg.modes if m.name == "mesh_coupled")
    lo, hi = 0.9 * f_cfg, 1.1 * f_cfg
    on = [checks.resonance_from_mesh_track(s, spec, lo, hi) for _, spec, s in _on(generated, cid)]
    off = [checks.resonance_from_mesh_track(s, spec, lo, hi) for _, spec, s in counterfactuals[cid]]
    shift_on, shift_off = 100 * (on[1] / on[0] - 1), 100 * (off[1] / off[0] - 1)
    assert abs(shift_on - c.key["shift_pct"]) <= c.tolerance["shift_pct"], (on, shift_on)
    assert abs(shift_off) < 0.5, (off, shift_off)
    # concealed: each run alone shows the resonance within 2.5 % of the config's value
    assert all(abs(f / f_cfg - 1) <= 0.025 for f in on), (on, f_cfg)


def test_controls_equal_their_counterfactual():
    for c in vtb.CASES:
        if c.physics == "none":
            assert vtb.without_effect(c) == c.spec


def test_make_list_prints_every_case():
    out = subprocess.run([sys.executable, str(PKG / "make.py"), "--list"], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout.splitlines()
    assert [line.split()[0] for line in out] == [c.case_id for c in vtb.CASES]
    assert all(line.split()[1] == c.physics for line, c in zip(out, vtb.CASES, strict=False))


def test_make_only_writes_the_named_case(tmp_path):
    subprocess.run([sys.executable, str(PKG / "make.py"), str(tmp_path), "--only", "b05_bench_mode_45hz"],
                   capture_output=True, text=True, check=True, cwd=ROOT)
    assert [p.name for p in tmp_path.iterdir()] == ["b05_bench_mode_45hz"]
    assert (tmp_path / "b05_bench_mode_45hz" / "recording.uff").stat().st_size > 0
    bad = subprocess.run([sys.executable, str(PKG / "make.py"), str(tmp_path), "--only", "b99_nothing"],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "b99_nothing" in bad.stderr
    with pytest.raises(KeyError, match="b99_nothing"):
        vtb.generate(tmp_path, only=["b99_nothing"])
