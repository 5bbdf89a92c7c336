"""``vibkit batch`` and ``vibkit.batch.run`` on a real dask LocalCluster (threads, one worker) with small recordings."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from vibkit import batch
from vibkit.cli import main
from vibkit.errors import ParameterError
from vibkit.recording import Channel, Recording
from vibkit.testing import order_locked, runup_profile, tacho_channel

distributed = pytest.importorskip("distributed")


def _recording(path: Path, *, v1_kmh: float, seed: int) -> Path:
    from vibkit.io.store import write

    speed = runup_profile(80.0, v1_kmh, 6.0)
    tacho, _ = tacho_channel(speed, pulses_per_rev=90, fs=5_000.0)
    acc, _ = order_locked(speed, {20.0: 1.0, 85.0: 0.5}, fs=5_000.0, noise_rms=0.05, seed=seed, name="GB_Z")
    acc = acc.replace(direction="z")
    other = Channel("SUPPLY", 24.0 + 0.1 * np.sin(np.arange(30_000) / 500.0), 5_000.0, "V")  # used by no analysis
    rec = Recording((tacho.replace(metadata={"pulses_per_rev": 90}), acc, other), {"test": path.stem})
    write(rec, path)
    return path


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("campaign")
    _recording(d / "run_a.mcap", v1_kmh=200.0, seed=1)
    _recording(d / "run_b.mcap", v1_kmh=250.0, seed=2)
    (d / "run_c.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 8)  # a corrupt recording among good ones
    (d / "notes.md").write_text("not a recording")
    return d


@pytest.fixture(scope="module")
def client():  # type: ignore[no-untyped-def]
    from dask.distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_rows_json_and_resume(folder: Path, client, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "out"
    df = batch.run([folder], None, "info,intensity", client, out_dir=out)
    assert list(df["file"]) == [str(folder / f"run_{k}.mcap") for k in "abc"]  # the folder's recordings, not notes.md
    assert list(df["status"]) == ["ok", "ok", "error"]
    bad = df.iloc[2]
    assert "run_c.mcap" in bad["error"] and "\n" not in bad["error"]
    assert np.isfinite(df["intensity_iso_max_mm_s"][:2]).all()
    # of an MCAP only the channels the analyses use are read: the tacho (speed classes) and GB_Z, not SUPPLY
    assert list(df["channels_read"][:2]) == [2, 2]
    # the summary on disk is the frame, parquet and csv
    pd.testing.assert_frame_equal(pd.read_parquet(out / "summary.parquet"), df)
    assert len(pd.read_csv(out / "summary.csv")) == 3
    # per-recording JSON: byte for byte what the single-file verb's --json writes
    for verb in ("info", "intensity"):
        cli_json = tmp_path / f"{verb}.json"
        assert main([verb, str(folder / "run_a.mcap"), "--json", str(cli_json)]) == 0
        assert (out / "run_a" / f"{verb}.json").read_bytes() == cli_json.read_bytes()
    assert not list(out.rglob("*.part"))  # atomic writes leave no temp file
    # a rerun skips what is done (same sha256, config, analyses) and retries what failed
    again = batch.run([folder], None, ["info", "intensity"], client, out_dir=out)
    assert list(again["skipped"]) == [True, True, False]
    pd.testing.assert_series_equal(again["intensity_iso_max_mm_s"], df["intensity_iso_max_mm_s"])


def test_other_config_in_out_dir_is_refused(folder: Path, client, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "out"
    batch.run([folder / "run_a.mcap"], None, "info", client, out_dir=out)
    cfg = tmp_path / "m.toml"
    cfg.write_text("[drivetrain]\ngear_teeth = 84\n")
    with pytest.raises(ParameterError, match=r"holds another batch's results for a different config"):
        batch.run([folder / "run_a.mcap"], cfg, "info", client, out_dir=out)
    df = batch.run([folder / "run_a.mcap"], cfg, "info", client, out_dir=out, force=True)
    assert list(df["skipped"]) == [False]
    assert list(df["channels_read"]) == [0]  # info reads the store's summary, no samples


def test_same_file_same_numbers_as_the_verbs(folder: Path, client, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """polygon and spectrum through the batch are the verbs' numbers (the analysis layer)."""
    df = batch.run([folder / "run_b.mcap"], None, "spectrum,polygon", client, out_dir=tmp_path / "o")
    assert df["status"].tolist() == ["ok"], df["error"].tolist()
    assert main(["polygon", str(folder / "run_b.mcap"), "--json"]) == 0
    poly = json.loads(capsys.readouterr().out)
    assert json.loads((tmp_path / "o" / "run_b" / "polygon.json").read_text()) == poly
    assert df["polygon_orders"].iloc[0] == "20"
    assert main(["spectrum", str(folder / "run_b.mcap"), "--channel", "GB_Z", "--json"]) == 0
    spec = json.loads(capsys.readouterr().out)
    top = max(spec["peaks"], key=lambda p: p["amplitude"])
    assert df["spectrum_peak_hz"].iloc[0] == top["frequency_hz"]


def test_bad_paths_and_analyses(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = str(tmp_path / "o")
    assert main(["batch", str(tmp_path / "nothing*.mcap"), "-o", out]) == 2
    assert "nothing*.mcap: the pattern matches no file" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["batch", str(empty), "-o", out]) == 2
    assert "folder holds no recording" in capsys.readouterr().err
    assert main(["batch", str(tmp_path / "no_such_recording.mcap"), "-o", out]) == 2
    assert "no_such_recording.mcap: no such file or folder" in capsys.readouterr().err
    assert not Path(out).exists()  # refused before anything is written
    with pytest.raises(ParameterError, match=r"--analyses: 'intensty' is not an analysis \(did you mean 'intensity'"):
        batch.parse_analyses("info,intensty")


def test_scheduler_that_does_not_answer(folder: Path, tmp_path: Path, capsys, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from vibkit.cli import batch as cli_batch

    monkeypatch.setattr(cli_batch, "SCHEDULER_TIMEOUT_S", 1.0)  # 10 s in use; the test need not wait that long
    t0 = time.monotonic()
    code = main(["batch", str(folder / "run_a.mcap"), "-o", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and time.monotonic() - t0 < 8
    assert err[-1].startswith("vibkit batch: error: --scheduler tcp://127.0.0.1:9: no dask scheduler answers within 1 s")


def test_cli_on_a_local_cluster(folder: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "o"
    assert main(["batch", str(folder / "run_a.mcap"), str(folder / "run_c.mcap"), "-o", str(out), "--workers", "1",
                 "--json"]) == 0
    cap = capsys.readouterr()
    got = json.loads(cap.out)
    assert got == {"summary": str(out / "summary.parquet"), "n_ok": 1, "n_error": 1, "seconds": got["seconds"],
                   "n_skipped": 0, "csv": str(out / "summary.csv")}
    assert "dashboard http" in cap.err and "run_c.mcap" in cap.err


def test_an_analysis_that_cannot_run_says_what_the_verb_says(folder: Path, client, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """fatigue without a stress channel: the row's error is the verb's one line (the choice sees every channel
    although the worker reads none of them), and the recording's other analyses still write their JSON."""
    df = batch.run([folder / "run_a.mcap"], None, "info,fatigue", client, out_dir=tmp_path / "o")
    assert main(["fatigue", str(folder / "run_a.mcap")]) == 2
    verb = capsys.readouterr().err.strip().splitlines()[-1].removeprefix("vibkit fatigue: error: ")
    assert df["error"].iloc[0] == f"fatigue: {verb}"
    assert "channels: TACHO, GB_Z, SUPPLY" in verb
    assert (tmp_path / "o" / "run_a" / "info.json").is_file()
    assert not (tmp_path / "o" / "run_a" / "fatigue.json").exists()


def test_a_config_naming_tacho_and_speed(client, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """The bundled control run's config names TACHO and SPEED: the worker reads both (the speed choice checks
    every channel the config names) and its JSON is the verb's, with the config beside the recording."""
    import shutil

    root = Path(__file__).resolve().parents[1] / "recordings"
    for name in ("control_runup.mcap", "control_runup.toml"):
        shutil.copy(root / name, tmp_path / name)
    rec = tmp_path / "control_runup.mcap"
    df = batch.run([rec], None, "intensity,polygon", client, out_dir=tmp_path / "o")
    assert df["status"].tolist() == ["ok"], df["error"].tolist()
    for verb in ("intensity", "polygon"):
        assert main([verb, str(rec), "--json", str(tmp_path / f"{verb}.json")]) == 0
        assert (tmp_path / "o" / "control_runup" / f"{verb}.json").read_bytes() == (tmp_path / f"{verb}.json").read_bytes()


@pytest.fixture(scope="module")
def two_axis(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """6 s run-up with a tacho and two accelerometers (mode shapes need two), orders 20 and 85."""
    from vibkit.io.store import write

    speed = runup_profile(80.0, 200.0, 6.0)
    tacho, _ = tacho_channel(speed, pulses_per_rev=90, fs=5_000.0)
    gb, _ = order_locked(speed, {20.0: 1.0, 85.0: 0.5}, fs=5_000.0, noise_rms=0.05, seed=3, name="GB_Z")
    ab, _ = order_locked(speed, {20.0: 0.6}, fs=5_000.0, noise_rms=0.05, seed=4, name="AB_Z")
    path = tmp_path_factory.mktemp("two") / "run_m.mcap"
    write(Recording((tacho.replace(metadata={"pulses_per_rev": 90}), gb.replace(direction="z"), ab.replace(direction="z"))),
          path)
    return path


def test_orders_extract_and_modes_are_the_verbs(two_axis: Path, client, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """orders, extract (orders from --extract-orders) and modes through the batch: each JSON byte for byte the
    verb's --json, the same numbers as the analysis function, and their headline columns in the row."""
    from vibkit import analysis
    from vibkit.config import load_config
    from vibkit.io import load

    modes_opts = analysis.ModesOptions(max_order=16, band_hz=(300.0, 900.0))
    out = tmp_path / "o"
    df = batch.run([two_axis], None, "orders,extract,modes", client, out_dir=out,
                   options={"extract": analysis.ExtractOptions(orders=(20.0, 85.0)), "modes": modes_opts})
    assert df["status"].tolist() == ["ok"], df["error"].tolist()
    verbs = {"orders": ["orders", str(two_axis), "--channel", "GB_Z"],
             "extract": ["orders", str(two_axis), "--channel", "GB_Z", "--extract", "20,85"],
             "modes": ["modes", str(two_axis), "--max-order", "16", "--band", "300", "900"]}
    for name, argv in verbs.items():
        cli_json = tmp_path / f"{name}.json"
        assert main([*argv, "--json", str(cli_json)]) == 0
        assert (out / "run_m" / f"{name}.json").read_bytes() == cli_json.read_bytes(), name
    rec, cfg = load(two_axis), load_config(None)
    ex = analysis.extract(rec, cfg, analysis.ExtractOptions(orders=(20.0, 85.0)))
    assert json.loads((out / "run_m" / "extract.json").read_text()) == analysis.jsonable(ex.to_json())
    row = df.iloc[0]
    assert row["extract_o20_median"] == ex.headline()["extract_o20_median"]
    assert row["extract_o20_median"] == pytest.approx(1.0, rel=0.03) and row["extract_o85_median"] == pytest.approx(0.5, rel=0.03)
    assert row["orders_peak_order"] == pytest.approx(20.0, abs=0.05)
    assert row["modes_removed_orders"] == analysis.headline("modes", analysis.modes(rec, cfg, modes_opts))["modes_removed_orders"]
    assert row["channels_read"] == 3  # the tacho and both accelerometers (modes' shapes)
    # other extract orders are not a rerun of the same results
    again = batch.run([two_axis], None, "orders,extract,modes", client, out_dir=out,
                      options={"extract": analysis.ExtractOptions(orders=(20.0,)), "modes": modes_opts})
    assert again["skipped"].tolist() == [False] and "extract_o85_median" not in again.columns


def test_extract_needs_its_orders(two_axis: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = str(tmp_path / "o")
    assert main(["batch", str(two_axis), "-o", out, "--analyses", "info,extract"]) == 2
    assert "--analyses extract needs the orders to extract: --extract-orders ORDER[,ORDER...]" in capsys.readouterr().err
    assert main(["batch", str(two_axis), "-o", out, "--analyses", "extract", "--extract-orders", "20,x"]) == 2
    assert "--extract-orders: 'x' is not a number" in capsys.readouterr().err
    assert main(["batch", str(two_axis), "-o", out, "--extract-orders", "20"]) == 2
    assert "--extract-orders is an option of the extract analysis: add extract to --analyses" in capsys.readouterr().err
    assert not Path(out).exists()


def test_the_benchmarks_runup_writer_gives_its_speed_and_channels(tmp_path) -> None:
    """vibkit.testing.write_runup_mcap (the batch benchmarks' campaigns): the tacho gives the run-up's speed."""
    import numpy as np

    from vibkit.config import ModelConfig
    from vibkit.dsp.speed import speed_reference
    from vibkit.io import load
    from vibkit.testing import LinearRunup, write_runup_mcap

    path = tmp_path / "run.mcap"
    write_runup_mcap(path, minutes=0.25, fs=5000.0, channels=("GB_Z", "CH01_Y"), v1_kmh=200.0, seed=3)
    rec = load(path)
    assert list(rec.names) == ["TACHO", "GB_Z", "CH01_Y"] and rec["GB_Z"].n_samples == 15 * 5000
    assert rec["CH01_Y"].unit == "m/s^2" and rec["TACHO"].role == "tacho"
    sp = speed_reference(rec, ModelConfig())
    truth = LinearRunup(100.0, 200.0, 15.0)
    t = np.linspace(2.0, 13.0, 50)
    np.testing.assert_allclose(sp.wheel_hz_at(t), truth.wheel_hz_at(t), rtol=2e-3)
