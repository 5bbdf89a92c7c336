"""`vibkit compare` and `vibkit diagnose` in-process on a recording made by the built-in model with a term the config lacks."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from vibkit.cli import main
from vibkit.config import dumps_config, load_config
from vibkit.io import store

model = pytest.importorskip("vibkit.model")


@pytest.fixture(scope="module")
def polygon_case(tmp_path_factory) -> tuple[Path, Path]:
    """A 10 s traction run simulated WITH a 20th-order polygon (0.02 mm), and the seed config WITHOUT it."""
    d = tmp_path_factory.mktemp("cli")
    base = load_config(Path(__file__).resolve().parents[2] / "vibkit" / "data" / "seed_gearbox.toml")
    truth = base.with_excitations(polygon_orders=(20,), polygon_amplitudes_mm=(0.02,))
    prof = model.OperatingProfile.synthetic(duration_s=10.0, v_max_kmh=300.0)
    rec = model.simulate(truth, prof, fs_out=10_000.0, seed=3).with_metadata(source_file="poly.mcap")
    store.write(rec, d / "poly.mcap")
    (d / "start.toml").write_text(dumps_config(base))
    return d / "poly.mcap", d / "start.toml"


def test_diagnose_json_names_the_polygon_and_writes_a_config_that_loads(polygon_case, tmp_path, capsys) -> None:
    rec, cfg = polygon_case
    out_cfg = tmp_path / "improved.toml"
    rc = main(["diagnose", str(rec), "--config", str(cfg), "--json", "--write-config", str(out_cfg)])
    assert rc == 0
    js = json.loads(capsys.readouterr().out)
    assert set(js) >= {"misfit_before", "misfit_after", "findings", "model_config"}
    f = js["findings"][0]
    assert f["physics"] == "wheel_polygonization" and f["parameters"]["orders"] == [20]
    assert f["parameters"]["amplitudes_mm"][0] == pytest.approx(0.02, rel=0.25)
    assert js["misfit_after"] < 0.2 * js["misfit_before"]
    back = load_config(out_cfg)
    assert 20 in back.excitations.polygon_orders
    # an existing output is not overwritten without --force
    rc = main(["diagnose", str(rec), "--config", str(cfg), "--write-config", str(out_cfg)])
    assert rc == 2
    assert "output exists; use --force" in capsys.readouterr().err


def test_compare_json_and_figures(polygon_case, tmp_path, capsys) -> None:
    rec, cfg = polygon_case
    rc = main(["compare", str(rec), "--config", str(cfg), "--json", "--png", str(tmp_path / "figs")])
    assert rc == 0
    js = json.loads(capsys.readouterr().out)
    assert {c["name"] for c in js["channels"]} == {"GB_Z", "GB_Y", "AB_Z"}
    top = js["components"][0]
    assert top["kind"] == "order" and top["order"] == pytest.approx(20.0, abs=0.05)
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == ["compare_AB_Z.png", "compare_GB_Y.png", "compare_GB_Z.png"]


def test_missing_response_channel_exits_2_with_one_line(polygon_case, tmp_path, capsys) -> None:
    rec, cfg = polygon_case
    bad = tmp_path / "bad.toml"
    bad.write_text(cfg.read_text().replace('response = ["GB_Z", "GB_Y", "AB_Z"]', 'response = ["GB_Z", "GB_X"]'))
    rc = main(["diagnose", str(rec), "--config", str(bad)])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "[channels] response names channel 'GB_X', which the recording lacks" in err[0]


@pytest.mark.slow  # two full diagnoses through the CLI: 35 s on one core (the suite stays under 5 min)
def test_diagnose_json_reports_the_level_refit_and_it_can_be_switched_off(polygon_case, capsys) -> None:
    rec, cfg = polygon_case
    assert main(["diagnose", str(rec), "--config", str(cfg), "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    cal = js["calibration"]
    assert cal is not None and cal["misfit"] >= js["misfit_after"] - 1e-12
    for c in cal["changes"]:
        assert set(c) == {"parameter", "before", "after", "ratio_db", "sign_changed"} and c["before"] != 0
        assert c["sign_changed"] == (c["before"] * c["after"] < 0)
        if c["after"] != 0:
            assert c["ratio_db"] == pytest.approx(20 * math.log10(abs(c["after"] / c["before"])), abs=0.05)
    assert main(["diagnose", str(rec), "--config", str(cfg), "--json", "--no-refit-levels"]) == 0
    off = json.loads(capsys.readouterr().out)
    assert off["calibration"] is None
    assert off["misfit_after"] == pytest.approx(off["findings"][-1]["misfit_after"])


@pytest.mark.slow  # a 10 s reference run simulated and a full diagnosis with it: a minute on one core
def test_diagnose_with_a_reference_run_keeps_the_transfer_curves(polygon_case, tmp_path, capsys) -> None:
    """--reference: a healthy run of the same vehicle (no polygon, another rail) calibrates the rail paths
    first; the polygon is still the finding, and the written config (with [[transfer]]) reproduces misfit_after."""
    from vibkit.compare import compare
    from vibkit.io import load

    rec, cfg = polygon_case
    base = load_config(cfg)
    prof = model.OperatingProfile.synthetic(duration_s=10.0, v_max_kmh=300.0)
    healthy = model.simulate(base, prof, fs_out=10_000.0, seed=11).with_metadata(source_file="healthy.mcap")
    store.write(healthy, tmp_path / "healthy.mcap")
    out_cfg = tmp_path / "improved.toml"
    rc = main(["diagnose", str(rec), "--config", str(cfg), "--reference", str(tmp_path / "healthy.mcap"),
               "--json", "--write-config", str(out_cfg), "--report", str(tmp_path / "r.html")])
    assert rc == 0
    js = json.loads(capsys.readouterr().out)
    assert js["reference"] and "healthy.mcap" in js["reference"][0]
    f = js["findings"][0]
    assert f["physics"] == "wheel_polygonization" and f["parameters"]["orders"] == [20]
    back = load_config(out_cfg)
    assert {t.channel for t in back.transfer} == {"GB_Z", "GB_Y", "AB_Z"}
    assert compare(load(rec), back).misfit == pytest.approx(js["misfit_after"], rel=1e-6)
    html = (tmp_path / "r.html").read_text()
    assert "calibrated on the reference run(s)" in html and "Rail-path correction per channel" in html


def test_reference_config_without_reference_is_refused(polygon_case, capsys) -> None:
    rec, cfg = polygon_case
    assert main(["diagnose", str(rec), "--config", str(cfg), "--reference-config", str(cfg)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--reference-config needs --reference" in err[0]


def test_compare_with_a_reference_run(polygon_case, tmp_path, capsys) -> None:
    """compare --reference shows the calibrated comparison: against a healthy run of the same vehicle
    the missing polygon is still the strongest component, and the misfit is that of the calibrated model."""
    from vibkit.compare import compare, with_reference
    from vibkit.io import load

    rec, cfg = polygon_case
    base = load_config(cfg)
    prof = model.OperatingProfile.synthetic(duration_s=10.0, v_max_kmh=300.0)
    healthy = model.simulate(base, prof, fs_out=10_000.0, seed=11).with_metadata(source_file="healthy.mcap")
    store.write(healthy, tmp_path / "healthy.mcap")
    assert main(["compare", str(rec), "--config", str(cfg), "--reference", str(tmp_path / "healthy.mcap"), "--json"]) == 0
    out = capsys.readouterr()
    js = json.loads(out.out)
    assert "calibrated on" in out.err
    want = compare(load(rec), with_reference(base, load(tmp_path / "healthy.mcap"), like=load(rec))).misfit
    assert js["misfit"] == pytest.approx(want, rel=1e-9)
    top = js["components"][0]
    assert top["kind"] == "order" and top["order"] == pytest.approx(20.0, abs=0.1)
