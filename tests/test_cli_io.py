"""``vibkit ingest | info | export`` in-process: outputs, JSON keys, and one-line errors (exit 2)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from vibkit.cli import main
from vibkit.io import file_sha256, load
from vibkit.io import store as S
from vibkit.io.store import McapStore
from vibkit.recording import Channel, Recording


def _mcap(path: Path, names: tuple[str, ...] = ("A", "B"), *, n: int = 1000, nan: bool = False,
          start_time: str = "2024-03-01T08:00:00") -> Path:
    rng = np.random.default_rng(len(names))
    chans = []
    for i, name in enumerate(names):
        x = rng.normal(0, 1 + i, n).astype(np.float32)
        if nan:
            x[3] = np.nan
        chans.append(Channel(name, x, 500.0, "m/s^2", "acceleration"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return S.write(Recording(tuple(chans), {"test": path.stem, "start_time": start_time}), path)


def _err(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err  # ONE line
    return err[0]


# -- ingest ---------------------------------------------------------------------------------------
def test_ingest_rpc3_keeps_counts_scales_and_never_touches_the_source(shared_data: Path, tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    src = shared_data / "rpc3-signalexample" / "SignalExample.rsp"
    sha = file_sha256(src)
    out = tmp_path / "sig.mcap"
    assert main(["ingest", str(src), "-o", str(out), "--attach"]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith(f"{out}: 5 channels from 1 file(s)")
    assert file_sha256(src) == sha
    rec = load(src)
    back = S.read(out)
    assert back.identical(rec)  # int16 counts, SCALE.CHAN_n, every rpc3: key, source_sha256
    assert back.metadata["source_sha256"] == sha and back["ACC_76zGlob"].data.dtype == np.int16
    with McapStore(out) as st:
        assert st.attachment("SignalExample.rsp") == src.read_bytes()


def test_ingest_several_sources_into_one_recording(shared_data: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    a = shared_data / "rpc3-signalexample" / "SignalExample.rsp"
    b = shared_data / "uff-pyuff" / "Sample_UFF58b_bin.uff"
    out = tmp_path / "both.mcap"
    assert main(["ingest", str(a), str(b), "-o", str(out)]) == 0
    back = S.read(out)
    ra, rb = load(a), load(b)
    assert back.names == ra.names + rb.names  # 250 Hz and 65536 Hz side by side
    for ch in (*ra.channels, *rb.channels):
        assert back[ch.name].identical(ch)
    assert [s["file"] for s in back.metadata["sources"]] == [a.name, b.name]
    assert back.metadata["source_file"] == f"{a.name}; {b.name}"


def test_ingest_channel_name_clash_names_both_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a, b = _mcap(tmp_path / "a.mcap", ("GB_Z", "X")), _mcap(tmp_path / "b.mcap", ("Y", "GB_Z"))
    out = tmp_path / "o.mcap"
    assert main(["ingest", str(a), str(b), "-o", str(out)]) == 2
    assert f"channel 'GB_Z' is in both {a} and {b}" in _err(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap", "b.mcap"]  # no half file, no temp


def test_ingest_config_gives_the_channels_their_roles(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A vendor file says a tacho is a voltage (role 'other'); the config's [channels] table says it is the
    tacho: stored with that role, so a verb without --config finds it by its role."""
    from vibkit.config import ModelConfig
    from vibkit.dsp.speed import speed_reference
    from vibkit.io import uff

    rng = np.random.default_rng(0)
    fs, n = 2048.0, 4096
    t = np.arange(n) / fs
    chans = (Channel("ACC", rng.normal(size=n), fs, "m/s^2", "acceleration"),
             Channel("KEY", np.where(np.sin(2 * np.pi * 20.0 * t) > 0, 5.0, 0.0), fs, "V", "other"),
             Channel("SG", rng.normal(size=n), fs, "MPa", "stress"))
    src = uff.write(Recording(chans, {"test": "roles"}), tmp_path / "r.uff")
    cfg = tmp_path / "m.toml"
    cfg.write_text('[channels]\ntacho = "KEY"\ntacho_pulses_per_rev = 1\nresponse = ["ACC"]\nstress = ["SG"]\n')
    out = tmp_path / "r.mcap"
    assert main(["ingest", str(src), "-o", str(out)]) == 0
    assert load(out)["KEY"].role == "other"
    out2 = tmp_path / "r2.mcap"
    assert main(["ingest", str(src), "-o", str(out2), "--config", str(cfg)]) == 0
    rec = load(out2)
    assert [(c.name, c.role) for c in rec] == [("ACC", "acceleration"), ("KEY", "tacho"), ("SG", "stress")]
    assert rec["KEY"].metadata["pulses_per_rev"] == 1
    ref = speed_reference(rec, ModelConfig())  # no [channels]: the tacho is found by its role
    assert ref.source == "tacho" and np.median(ref.wheel_hz_at(t[t < 1.9])) == pytest.approx(20.0, rel=1e-3)
    capsys.readouterr()
    # a channel the config names but the file lacks, or one whose unit contradicts its part: one line, no file
    bad = tmp_path / "bad.toml"
    bad.write_text('[channels]\ntorque = "TQ"\n')
    assert main(["ingest", str(src), "-o", str(tmp_path / "x.mcap"), "--config", str(bad)]) == 2
    assert f"{bad}: [channels] torque names channel 'TQ', which the source(s) lack; they hold ACC, KEY, SG" in _err(capsys)
    bad.write_text('[channels]\nspeed = "ACC"\n')
    assert main(["ingest", str(src), "-o", str(tmp_path / "x.mcap"), "--config", str(bad)]) == 2
    assert "[channels] speed names channel 'ACC' (m/s^2), which the source gives the role 'acceleration', not 'speed'" in _err(capsys)
    bad.write_text('[channels]\ntacho = "ACC"\n')
    assert main(["ingest", str(src), "-o", str(tmp_path / "x.mcap"), "--config", str(bad)]) == 2
    assert "[channels] tacho names channel 'ACC'" in _err(capsys)
    assert not (tmp_path / "x.mcap").exists()


def test_ingest_interrupted_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    src = _mcap(tmp_path / "src.mcap", n=20_000)
    sha = file_sha256(src)
    calls = {"n": 0}
    real = S.McapRecordingWriter.write_block

    def failing(self: S.McapRecordingWriter, name: str, samples: np.ndarray) -> None:
        calls["n"] += 1
        if calls["n"] == 25:
            raise KeyboardInterrupt  # Ctrl-C half-way through the blocks
        real(self, name, samples)

    monkeypatch.setattr(S.McapRecordingWriter, "write_block", failing)
    out = tmp_path / "out" / "o.mcap"
    assert main(["ingest", str(src), "-o", str(out)]) == 130
    assert calls["n"] == 25 and not out.exists() and list(out.parent.iterdir()) == []
    assert file_sha256(src) == sha


def test_ingest_of_an_mcap_streams_without_reading_it_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    """An MCAP source goes through ``store.open_stream`` block by block; ``store.read`` is never called."""
    a, b = _mcap(tmp_path / "a.mcap", ("A", "B"), n=5000), _mcap(tmp_path / "b.mcap", ("C",), n=700)

    def no_whole_read(*args: object, **kw: object) -> None:
        raise AssertionError("store.read called: the MCAP source was loaded whole")

    monkeypatch.setattr(S, "read", no_whole_read)
    monkeypatch.setattr(S.McapStore, "read", no_whole_read)
    out = tmp_path / "m.mcap"
    assert main(["ingest", str(a), str(b), "-o", str(out), "--block-s", "0.1"]) == 0
    monkeypatch.undo()
    merged = S.read(out)
    ra, rb = S.read(a), S.read(b)
    assert merged.names == ["A", "B", "C"]
    for ch in (*ra.channels, *rb.channels):
        assert merged[ch.name].identical(ch)
    with McapStore(out) as st:
        assert st.info("A").block_samples == 50  # --block-s 0.1 at 500 Hz
    assert merged.metadata["test"] == "a; b" and merged.metadata["start_time"] == "2024-03-01T08:00:00"


def test_ingest_bad_inputs_exit_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = _mcap(tmp_path / "s.mcap")
    out = _mcap(tmp_path / "exists.mcap")
    assert main(["ingest", str(src), "-o", str(out)]) == 2
    assert _err(capsys) == f"vibkit ingest: error: {out}: output exists; use --force to overwrite"
    assert main(["ingest", str(src), "-o", str(out), "--force"]) == 0
    capsys.readouterr()
    assert main(["ingest", str(src), "-o", str(src), "--force"]) == 2
    assert _err(capsys).endswith(f"{src}: output would overwrite its source file")
    junk = tmp_path / "junk.bin"
    junk.write_bytes(bytes(range(256)) * 4)
    assert main(["ingest", str(junk), "-o", str(tmp_path / "j.mcap")]) == 2
    assert f"{junk}: unknown format" in _err(capsys)
    trunc = tmp_path / "trunc.mcap"
    trunc.write_bytes(src.read_bytes()[:3000])
    assert main(["ingest", str(trunc), "-o", str(tmp_path / "t.mcap")]) == 2
    assert f"{trunc}: truncated or corrupted MCAP file" in _err(capsys)
    assert main(["ingest", str(src), "-o", str(tmp_path / "f.mcap"), "--format", "sei"]) == 2
    assert "--format 'sei' is not known (did you mean 'sie'?)" in _err(capsys)
    assert main(["ingest", str(src), "-o", str(tmp_path / "g.mcap"), "--fs", "100"]) == 2
    assert "--fs=100 is not used by the mcap reader" in _err(capsys)
    assert main(["ingest", str(tmp_path / "missing.uff"), "-o", str(tmp_path / "m.mcap")]) == 2
    assert "missing.uff: file not found" in _err(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exists.mcap", "junk.bin", "s.mcap", "trunc.mcap"]


def test_ingest_nan_samples_are_kept_with_a_warning(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = _mcap(tmp_path / "n.mcap", nan=True)
    out = tmp_path / "o.mcap"
    assert main(["ingest", str(src), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "vibkit: warning:" in err and "channel 'A': 1 NaN and 0 inf samples kept" in err
    assert np.isnan(S.read(out)["A"].data[3])


# -- info -----------------------------------------------------------------------------------------
def test_info_json_keys_for_mcap_and_vendor_file(shared_data: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    src = _mcap(tmp_path / "i.mcap", nan=True)
    assert main(["info", str(src), "--json"]) == 0
    out = capsys.readouterr()
    d = json.loads(out.out)
    assert {"channels", "duration_s", "metadata"} <= set(d)
    assert [c["name"] for c in d["channels"]] == ["A", "B"]
    c = d["channels"][0]
    assert {"name", "unit", "role", "fs", "n_samples", "start_time"} <= set(c)
    assert (c["unit"], c["role"], c["fs"], c["n_samples"], c["start_time"], c["nan_count"]) == (
        "m/s^2", "acceleration", 500.0, 1000, 0.0, 1)
    assert d["duration_s"] == 2.0 and d["metadata"]["test"] == "i"
    assert "non-finite samples (kept): A (1 NaN, 0 inf), B (1 NaN, 0 inf)" in out.err
    rsp = shared_data / "rpc3-signalexample" / "SignalExample.rsp"
    assert main(["info", str(rsp), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["format"] == "rpc3" and len(d["channels"]) == 5 and d["duration_s"] == pytest.approx(8.192)
    assert d["channels"][1]["unit"] == "m/s^2" and d["channels"][1]["n_samples"] == 2048


def test_info_table_and_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = _mcap(tmp_path / "t.mcap")
    assert main(["info", str(src)]) == 0
    text = capsys.readouterr().out
    assert "2 channels, 2.000 s" in text and "m/s^2" in text and "fs [Hz]" in text and "test: t" in text
    empty = tmp_path / "e.txt"
    empty.write_bytes(b"")
    assert main(["info", str(empty)]) == 2
    assert _err(capsys) == f"vibkit info: error: {empty}: file is empty"


# -- export ---------------------------------------------------------------------------------------
def test_export_by_extension(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = _mcap(tmp_path / "s.mcap")
    rec = S.read(src)
    for ext, fmt in ((".csv", "csv"), (".uff", "uff"), (".rpc", "rpc3"), (".txt", "edaq-csv"), (".mcap", "mcap")):
        out = tmp_path / f"out{ext}"
        assert main(["export", str(src), "-o", str(out)]) == 0, capsys.readouterr().err
        assert capsys.readouterr().out.strip() == f"{out}: 2 channels written as {fmt}"
        back = load(out, format=fmt)
        assert back.names == rec.names
        for a, b in zip(rec.channels, back.channels, strict=True):
            assert b.fs == pytest.approx(a.fs) and b.n_samples == a.n_samples
            # float32 samples: csv/txt keep them to print precision (rel 1e-6); UFF is binary 58b (exact);
            # RPC III stores int16 counts with SCALE = max|x| / 32752, so the error is at most half a count
            if fmt in ("uff", "mcap"):
                assert np.array_equal(b.data, a.data) and b.data.dtype == a.data.dtype
            tol = 0.51 * np.max(np.abs(a.values)) / 32752 if fmt == "rpc3" else 1e-5 * np.max(np.abs(a.values))
            np.testing.assert_allclose(b.values, a.values, rtol=0, atol=tol)
    assert main(["export", str(src), "-o", str(tmp_path / "ascii.uff"), "--uff-ascii"]) == 0
    capsys.readouterr()
    assert b"58b" not in (tmp_path / "ascii.uff").read_bytes()[:200]
    assert S.read(tmp_path / "out.mcap").identical(rec)


def test_export_bad_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = _mcap(tmp_path / "s.mcap")
    sha = file_sha256(src)
    assert main(["export", str(src), "-o", str(src)]) == 2
    assert _err(capsys).endswith(f"{src}: output would overwrite its source file")
    assert main(["export", str(src), "-o", str(tmp_path / "x.xlsx")]) == 2
    assert "x.xlsx: unknown output extension '.xlsx'; use one of .csv" in _err(capsys)
    (tmp_path / "e.csv").write_text("exists")
    assert main(["export", str(src), "-o", str(tmp_path / "e.csv")]) == 2
    assert _err(capsys).endswith("e.csv: output exists; use --force to overwrite")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        uneq = S.write(Recording((Channel("A", np.zeros(100), 100.0, "m", "other"),
                                  Channel("B", np.zeros(50), 100.0, "m", "other"))), tmp_path / "u.mcap")
    assert main(["export", str(uneq), "-o", str(tmp_path / "u.rpc")]) == 2
    assert ("u.rpc: rpc3 needs channels of equal length and rate; 'A' has 100 samples at 100 Hz but 'B' has 50 "
            "at 100 Hz") in _err(capsys)
    nan = _mcap(tmp_path / "n.mcap", nan=True)
    assert main(["export", str(nan), "-o", str(tmp_path / "n.csv")]) == 0
    assert "channel 'A': 1 NaN/inf samples (kept in the export)" in capsys.readouterr().err
    assert file_sha256(src) == sha
