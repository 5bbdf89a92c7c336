"""One analysis layer (vibkit.analysis): the same file and options give the same numbers in the verb's
--json and in the report (issue 15 item 1: the report computed its own spectra and intensity, 584.0 Hz /
24.6 in `vibkit spectrum` against 576.8 Hz / 22.5 in the report, 22.0 against 21.8 mm/s in intensity)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vibkit import analysis
from vibkit.cli import main
from vibkit.config import load_config
from vibkit.errors import ParameterError
from vibkit.recording import Channel, Recording
from vibkit.testing import order_locked, runup_profile, tacho_channel


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """10 s run-up 100 -> 200 km/h: tacho, gearbox and axle-box verticals (polygon order 20, mesh 85, a fixed
    578 Hz resonance line) and a strain gauge, as MCAP."""
    from vibkit.io.store import write

    speed = runup_profile(100.0, 200.0, 10.0)
    tacho, _ = tacho_channel(speed, pulses_per_rev=90, fs=5_120.0)
    gb, theta = order_locked(speed, {20.0: 0.8, 85.0: 2.0, 86.0: 0.3, 84.0: 0.3}, fs=5_120.0, noise_rms=0.1, seed=1,
                             name="GB_Z")
    t = np.arange(gb.n_samples) / gb.fs
    gb = gb.with_values(gb.values + 0.5 * np.sin(2 * np.pi * 578.0 * t)).replace(direction="z")
    ab, _ = order_locked(speed, {20.0: 1.5, 40.0: 0.4}, fs=5_120.0, noise_rms=0.1, seed=2, name="AB_Z")
    strain = Channel("SG_1", 40.0 * np.sin(2 * np.pi * 20.0 * theta) + 5.0, 5_120.0, "MPa", "stress")
    rec = Recording((tacho.replace(metadata={"pulses_per_rev": 90}), gb, ab.replace(direction="z"), strain))
    path = tmp_path_factory.mktemp("analysis") / "run.mcap"
    write(rec, path)
    return path


@pytest.fixture(scope="module")
def report(recording: Path) -> dict[str, Any]:
    """The report's sections by title, built by the report's own section functions (those of the
    analyses compared; the STFT, order and fatigue figures are left out to keep the test short)."""
    from vibkit.dsp.speed import speed_reference
    from vibkit.io import load
    from vibkit.report import full

    rec, cfg = load(recording), load_config(None)
    names = ["GB_Z", "AB_Z"]
    speed = speed_reference(rec, cfg)
    secs = [full._spectra_section(rec, names, cfg, speed), full._intensity_section(rec, names, cfg, speed),
            *full._polygon_sections(rec, names, cfg, speed), *full._sideband_sections(rec, names, cfg, speed),
            *full._fatigue_sections(rec, cfg, speed, None)]
    return {s.title: s for s in secs}


def _cli_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _table(section: Any, title: str | None = None) -> list[dict[str, Any]]:
    return next(rows for t, rows in section.tables if title is None or t == title)


def test_spectrum_report_equals_verb(recording: Path, report: dict[str, Any], capsys: pytest.CaptureFixture[str]) -> None:
    rows = _table(report["Spectra"], "Largest peaks")
    for name in ("GB_Z", "AB_Z"):
        got = _cli_json(capsys, "spectrum", str(recording), "--channel", name)
        top = sorted(got["peaks"], key=lambda p: -p["amplitude"])[:5]
        mine = [r for r in rows if r["channel"] == name]
        assert [r["frequency [Hz]"] for r in mine] == [p["frequency_hz"] for p in top]
        assert [r["amplitude [m/s^2 peak]"] for r in mine] == [p["amplitude"] for p in top]
    # the 578 Hz line is found by both at one frequency
    assert any(abs(r["frequency [Hz]"] - 578.0) < 1.0 for r in rows if r["channel"] == "GB_Z")


def test_intensity_report_equals_verb(recording: Path, report: dict[str, Any], capsys: pytest.CaptureFixture[str]) -> None:
    got = _cli_json(capsys, "intensity", str(recording))
    sec = report["Vibration severity (ISO 10816-1) and intensity"]
    rows = _table(sec)
    assert {r["channel"]: r["v_rms_mm_s"] for r in rows} == {c["name"]: c["v_rms_mm_s"] for c in got["channels"]}
    assert f"{got['vibration_intensity_mm_s']:.2f} mm/s" in sec.paragraphs[0]


def test_polygon_report_equals_verb(recording: Path, report: dict[str, Any], capsys: pytest.CaptureFixture[str]) -> None:
    got = _cli_json(capsys, "polygon", str(recording))
    assert got["polygon_orders"] == [20, 40]
    for ch in got["channels"]:
        rows = _table(report[f"Wheel polygon orders - {ch['channel']}"])
        assert [r["amplitude"] for r in rows] == [o["amplitude"] for o in ch["orders"]][:len(rows)]


def test_sidebands_report_equals_verb(recording: Path, report: dict[str, Any], capsys: pytest.CaptureFixture[str]) -> None:
    got = _cli_json(capsys, "sidebands", str(recording))
    rows = _table(report[f"Mesh sidebands - {got['channel']}"])
    cli = [s["amplitude"] for f in got["families"] for s in f["sidebands"]]
    assert [r["amplitude"] for r in rows] == cli[:len(rows)]


def test_fatigue_report_equals_verb(recording: Path, report: dict[str, Any], capsys: pytest.CaptureFixture[str]) -> None:
    got = _cli_json(capsys, "fatigue", str(recording))
    sec = report["Fatigue - SG_1"]
    assert f"Miner damage {got['damage']:.3g}" in sec.paragraphs[0]
    assert f"range {got['equivalent_range']:.2f} MPa" in sec.paragraphs[0]
    # the damage per km needs the distance, from the tacho: in both
    assert got["damage_per_km"] is not None and f"{got['damage_per_km']:.3g} per km" in sec.paragraphs[0]


def test_analysis_functions_are_the_verbs(recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The Python call with default options gives the verb's JSON (notebooks and batch use it)."""
    from vibkit.io import load

    rec, cfg = load(recording), load_config(None)
    got = _cli_json(capsys, "intensity", str(recording))
    assert analysis.jsonable(analysis.intensity(rec, cfg).to_json()) == got
    got = _cli_json(capsys, "fatigue", str(recording))
    assert analysis.jsonable(analysis.fatigue(rec, cfg).to_json()) == got


def test_intensity_one_channel_at_a_time_is_the_same(recording: Path) -> None:
    """vibration_intensity(load=...) on a sample-less description of the MCAP (what a batch worker does)
    gives the numbers of the recording read whole, and reads each channel once."""
    from vibkit.batch import _channel_reader, _skeleton
    from vibkit.io import load

    rec, cfg = load(recording), load_config(None)
    skel = _skeleton(recording)
    assert all(c.data.strides == (0,) for c in skel)  # no samples held
    read: set[str] = set()
    lazy = analysis.intensity(skel, cfg, speed=analysis.speed_for(rec, cfg, tacholess=False),
                              load=_channel_reader(recording, read))
    assert analysis.jsonable(lazy.to_json()) == analysis.jsonable(analysis.intensity(rec, cfg).to_json())
    assert read == {"GB_Z", "AB_Z"}


def test_orders_report_equals_verb(recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The report's order table is `vibkit orders FILE --channel C --json`'s peaks, largest first (issue 15:
    the report computed its own order spectrum, with its own maximum order and peak separation)."""
    from vibkit.dsp.speed import speed_reference
    from vibkit.io import load
    from vibkit.report import full

    rec, cfg = load(recording), load_config(None)
    sec = full._orders_section(rec, ["GB_Z", "AB_Z"], cfg, speed_reference(rec, cfg))
    rows = _table(sec, "Largest order peaks")
    for name in ("GB_Z", "AB_Z"):
        got = _cli_json(capsys, "orders", str(recording), "--channel", name)
        top = sorted(got["peaks"], key=lambda p: -p["amplitude"])[:6]
        mine = [r for r in rows if r["channel"] == name]
        assert [r["wheel order"] for r in mine] == [p["order"] for p in top]
        assert [r["amplitude [m/s^2 peak]"] for r in mine] == [p["amplitude"] for p in top]
    # the lines of the recording: order 20 and the mesh order 85 on GB_Z
    gb = [r["wheel order"] for r in rows if r["channel"] == "GB_Z"]
    assert any(abs(o - 20.0) < 0.05 for o in gb) and any(abs(o - 85.0) < 0.05 for o in gb)


def test_orders_extract_and_modes_functions_are_the_verbs(recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`vibkit orders`, `vibkit orders --extract` and `vibkit modes` --json are the analysis functions' to_json
    with the same options (what `vibkit batch` and notebooks call)."""
    from vibkit.io import load

    rec, cfg = load(recording), load_config(None)
    got = _cli_json(capsys, "orders", str(recording), "--channel", "AB_Z", "--cut", "20")
    res = analysis.orders(rec, cfg, analysis.OrdersOptions(channel="AB_Z", cuts=(20.0,)))
    assert analysis.jsonable(res.to_json()) == got
    assert res.headline()["orders_peak_order"] == pytest.approx(20.0, abs=0.05)
    got = _cli_json(capsys, "orders", str(recording), "--channel", "GB_Z", "--extract", "20,85")
    res = analysis.extract(rec, cfg, analysis.ExtractOptions(orders=(20.0, 85.0), channel="GB_Z"))
    assert analysis.jsonable(res.to_json()) == got
    head = res.headline()
    assert head["extract_o20_median"] == pytest.approx(0.8, rel=0.03)  # the amplitudes put in
    assert head["extract_o85_median"] == pytest.approx(2.0, rel=0.03)
    got = _cli_json(capsys, "modes", str(recording), "--max-order", "16", "--band", "400", "800")
    res = analysis.modes(rec, cfg, analysis.ModesOptions(max_order=16, band_hz=(400.0, 800.0)))
    assert analysis.jsonable(res.to_json()) == got
    # the order lines (20, 40, 85 of the wheel) were removed with the tacho's speed in both
    assert got["band_hz"] == [400.0, 800.0] and got["channels"] == ["GB_Z", "AB_Z"]
    assert got["removed_orders"] == pytest.approx([20.0, 40.0, 85.0], abs=0.01)  # as detected in the order spectrum
    assert analysis.headline("modes", res)["modes_removed_orders"] == "20 40 85"


def test_extract_needs_orders_and_says_which_option() -> None:
    with pytest.raises(ParameterError, match=r"^--extract: give at least one order$"):
        analysis.ExtractOptions().check()
    with pytest.raises(ParameterError, match=r"^--bandwidth-hz: bandwidth_hz=0.0 must be a finite number > 0$"):
        analysis.ExtractOptions(orders=(20.0,), bandwidth_hz=0.0).check()
    with pytest.raises(ParameterError, match=r"^--band 800 400: need 0 < LO < HI \(Hz\)$"):
        analysis.ModesOptions(band_hz=(800.0, 400.0)).check()


def test_report_extraction_is_the_verbs(recording: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The report's order-extraction section states the band and time constant of
    `vibkit orders FILE --channel C --extract ORDERS` (vibkit.analysis.extract, one function for both)."""
    from vibkit.dsp.speed import speed_reference
    from vibkit.io import load
    from vibkit.report.modes import extraction_section

    rec, cfg = load(recording), load_config(None)
    sec = extraction_section(rec, ["GB_Z"], cfg, speed_reference(rec, cfg))
    got = _cli_json(capsys, "orders", str(recording), "--channel", "GB_Z", "--extract", "20,85")
    assert f"{got['bandwidth_hz']:g} Hz (-3 dB) band, time constant {got['time_constant_s']:.3g} s" in sec.paragraphs[0]
    assert "Wheel orders 20, 85 of GB_Z" in sec.paragraphs[0]
