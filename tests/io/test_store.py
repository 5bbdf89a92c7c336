"""The MCAP store: lossless write -> read, one channel per chunk, windowed streaming reads, errors."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from vibkit.errors import FormatError, ParameterError
from vibkit.io import detect_format, load
from vibkit.io import store as S
from vibkit.io.store import McapRecordingWriter, McapStore
from vibkit.recording import Channel, Recording


def _rec(*, nan: bool = True) -> Recording:
    rng = np.random.default_rng(1)
    acc = rng.normal(0, 3.0, 25600 * 3).astype(np.float32)
    if nan:
        acc[1000] = np.nan
    counts = rng.integers(-30000, 30000, 2000).astype(np.int16)
    return Recording((
        Channel("GB_Z", acc, 25600.0, "m/s^2", "acceleration", location="gearbox housing", direction="+z",
                calibration={"sensitivity_mV_per_g": 10.02, "sensor": "B&K 4534-B", "serial": 3021}),
        Channel("STRAIN", counts, 200.0, "ustrain", "strain", start_time=0.25, scale=0.0125, offset=-3.5,
                first_sample=400, metadata={"somat:channel": "str_1", "DESC.CHAN_2": "axle strain"}),
        Channel("SPEED", np.linspace(0.0, 50.0, 301), 100.0, "m/s", "speed"),
        Channel("EMPTY", np.empty(0, np.float64), 10.0, "N", "other"),
    ), {"test": "line test 7", "vehicle": "EMU 3", "start_time": "2024-05-01T10:00:00+00:00",
        "source_sha256": "ab" * 32, "run": 7, "tags": ["a", "b"]})


def _write(rec: Recording, path: Path, **kw: object) -> Path:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # NaN kept warnings are tested separately
        return S.write(rec, path, **kw)  # type: ignore[arg-type]


def test_round_trip_is_identical_including_metadata(tmp_path: Path) -> None:
    rec = _rec()
    out = _write(rec, tmp_path / "r.mcap")
    back = S.read(out)
    assert back.identical(rec)
    assert back["STRAIN"].data.dtype == np.int16 and back["GB_Z"].data.dtype == np.float32
    assert np.isnan(back["GB_Z"].data[1000])
    assert detect_format(out) == "mcap"
    assert load(out).identical(rec)  # load() keeps the vendor source metadata of an MCAP


def test_nan_samples_are_kept_and_reported(tmp_path: Path) -> None:
    with pytest.warns(UserWarning, match=r"channel 'GB_Z': 1 NaN and 0 inf samples kept"):
        S.write(_rec(), tmp_path / "r.mcap")
    with McapStore(tmp_path / "r.mcap") as st_:
        assert st_.info("GB_Z").nan_count == 1 and st_.info("STRAIN").nan_count == 0


def test_auto_compression_rule() -> None:
    """zstd when it saves >= 15 %, else lz4 when it saves >= 10 %, else none (trial on the first chunk)."""
    rng = np.random.default_rng(0)
    noise = rng.normal(size=50_000).astype(np.float32).tobytes()
    assert S._choose_compression(noise) == "none" and S._choose_compression(b"") == "none"
    assert S._choose_compression(np.zeros(50_000, np.int16).tobytes()) == "zstd"
    # random bytes with 12.5 % runs of zeros: both codecs save ~12 % (zstd ~0.877, lz4 ~0.88 of the size)
    # -> too little for zstd (15 %), enough for lz4 (10 %)
    parts = [rng.bytes(1750) + bytes(250) for _ in range(200)]
    sample = b"".join(parts)
    import lz4.frame
    import zstandard

    z, l4 = len(zstandard.compress(sample)) / len(sample), len(lz4.frame.compress(sample)) / len(sample)
    assert 0.85 < z and l4 <= 0.9, (z, l4)
    assert S._choose_compression(sample) == "lz4"


def test_sniff() -> None:
    assert S.sniff(S.MAGIC + b"\x01rest")
    assert not S.sniff(b"PK\x03\x04....")


@st.composite
def recordings(draw: st.DrawFn) -> Recording:
    n_ch = draw(st.integers(1, 4))
    chans = []
    for i in range(n_ch):
        fs = draw(st.sampled_from([1.0, 12.5, 100.0, 1000.0, 25600.0, 48000.0, 1 / 3]))
        n = draw(st.integers(0, 3000))
        kind = draw(st.sampled_from(["int16", "float32", "float64", ">f4", "uint8", "int32"]))
        rng = np.random.default_rng(draw(st.integers(0, 2**16)))
        if kind in ("int16", "uint8", "int32"):
            info = np.iinfo(kind)
            data = rng.integers(info.min, info.max, n, endpoint=True).astype(kind)
            scale, offset = draw(st.sampled_from([(1.0, 0.0), (0.001220703125, 0.0), (3.1e-5, -2.5)]))
        else:
            data = rng.normal(0, 10, n).astype(kind)
            if n and draw(st.booleans()):
                data[rng.integers(0, n, max(1, n // 50))] = np.nan
            scale, offset = 1.0, 0.0
        chans.append(Channel(f"ch{i}/{kind}", data, fs, "m/s^2", "acceleration",
                             start_time=draw(st.sampled_from([0.0, 0.5, 1e-3])), scale=scale, offset=offset,
                             first_sample=draw(st.sampled_from([0, 1, 123456789])),
                             calibration={"sens": draw(st.floats(0.1, 100))}))
    return Recording(tuple(chans), {"source_file": "x.uff", "n": draw(st.integers(0, 10))})


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rec=recordings(), block_s=st.sampled_from([0.01, 0.37, 1.0]),
       compression=st.sampled_from(["auto", "none", "lz4", "zstd"]),
       window=st.tuples(st.floats(-1, 5), st.floats(0, 6)))
def test_round_trip_and_windows_property(tmp_path: Path, rec: Recording, block_s: float, compression: str,
                                         window: tuple[float, float]) -> None:
    """Write -> read is identical for any rates (25.6 kHz, 1/3 Hz), lengths, dtypes and NaN; a window read
    equals ``Channel.slice_time`` of the whole channel (same sample indexes, start_time, first_sample)."""
    path = tmp_path / f"h{abs(hash((block_s, compression, window)))}.mcap"
    _write(rec, path, block_s=block_s, compression=compression, chunk_bytes=4096, overwrite=True)
    t0, t1 = min(window), max(window)
    with McapStore(path) as st_:
        assert st_.read().identical(rec)
        for ch in rec.channels:
            got = st_.read_channel(ch.name, t0=t0, t1=t1)
            assert got.identical(ch.slice_time(t0, t1)), (ch, t0, t1)


def test_every_chunk_holds_one_channel_and_compression_follows_the_data(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    rec = Recording((
        Channel("NOISE", rng.normal(size=200_000).astype(np.float32), 10_000.0, "m/s^2", "acceleration"),
        Channel("FLAT", np.zeros(200_000, np.float32), 10_000.0, "m/s^2", "acceleration"),
        Channel("COUNTS", rng.integers(-200, 200, 200_000).astype(np.int16), 10_000.0, "MPa", "stress", scale=0.1),
    ))
    out = _write(rec, tmp_path / "c.mcap", chunk_bytes=128 * 1024)
    with out.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        topics_per_chunk = [{summary.channels[c].topic for c in ci.message_index_offsets}
                            for ci in summary.chunk_indexes]
        assert all(len(t) == 1 for t in topics_per_chunk)
        comp = {}
        for ci, topics in zip(summary.chunk_indexes, topics_per_chunk, strict=True):
            comp.setdefault(topics.pop(), set()).add(ci.compression)
        # float noise does not compress (zstd saves ~7 %, lz4 nothing) -> none; zeros and 9-bit counts in
        # int16 save > 15 % with zstd -> zstd; the JSON level topics -> zstd
        assert comp["/vibkit/NOISE"] == {""} and comp["/vibkit/FLAT"] == {"zstd"} and comp["/vibkit/COUNTS"] == {"zstd"}
        assert comp["/vibkit/NOISE/rms"] == {"zstd"}
        # the independent check of the library reader: CRCs valid, counts = statistics
        counts: dict[int, int] = {}
        for _, ch, _msg in reader.iter_messages():
            counts[ch.id] = counts.get(ch.id, 0) + 1
        assert counts == dict(summary.statistics.channel_message_counts)
    from mcap.records import Footer
    from mcap.stream_reader import StreamReader

    with out.open("rb") as fh:  # front to back, every chunk's CRC checked, ends with the footer
        records = list(StreamReader(fh, validate_crcs=True).records)
    assert isinstance(records[-1], Footer) and records[-1].summary_crc != 0
    with McapStore(out) as st_:
        assert {i.name: i.compression for i in st_.channels} == {"NOISE": "none", "FLAT": "zstd", "COUNTS": "zstd"}
    # explicit compression applies to every data chunk
    out2 = _write(rec, tmp_path / "z.mcap", compression="zstd")
    with McapStore(out2) as st_:
        assert {i.compression for i in st_.channels} == {"zstd"}
        assert st_.read().identical(rec)


@pytest.mark.parametrize(("fs", "chunk_bytes"), [(100.0, 64 * 1024),
                                               pytest.param(1000.0, 256 * 1024, marks=pytest.mark.slow)])
def test_window_of_one_channel_reads_only_its_chunks(tmp_path: Path, fs: float, chunk_bytes: int) -> None:
    """16 channels x 1 h (100 Hz: 23 MB; 1 kHz: 230 MB): 10 s of one channel decompresses 1-2 of its chunks
    and reads a few chunk lengths of bytes, not the file."""
    n = round(3600 * fs)
    t = np.arange(n) / fs
    chans = tuple(Channel(f"CH{i:02d}", (np.sin(2 * np.pi * (1 + i) * t) + 1e-3 * i).astype(np.float32), fs,
                          "m/s^2", "acceleration") for i in range(16))
    rec = Recording(chans)
    out = _write(rec, tmp_path / "hour.mcap", chunk_bytes=chunk_bytes, levels_hz=1.0)
    size = out.stat().st_size
    with McapStore(out) as st_:
        before = st_.stats
        got = st_.read_channel("CH07", t0=1800.0, t1=1810.0)
        after = st_.stats
    assert got.identical(chans[7].slice_time(1800.0, 1810.0)) and got.n_samples == round(10 * fs)
    with out.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    ch7 = next(c.id for c in summary.channels.values() if c.topic == "/vibkit/CH07")
    own = [ci for ci in summary.chunk_indexes if set(ci.message_index_offsets) == {ch7}]
    biggest = max(ci.chunk_length for ci in own)
    assert len(own) >= 20  # the channel has many chunks; the window needs one or two
    assert 1 <= after.chunks_decompressed - before.chunks_decompressed <= 2
    read = after.bytes_read - before.bytes_read
    assert read <= 2 * biggest + 4096, (read, biggest)
    assert read < size / 100


def test_streaming_writer_interleaved_equals_whole_write(tmp_path: Path) -> None:
    rec = _rec(nan=False)
    a = _write(rec, tmp_path / "a.mcap", block_s=0.5, chunk_bytes=8192)
    b = tmp_path / "b.mcap"
    rng = np.random.default_rng(3)
    with McapRecordingWriter(b, metadata=rec.metadata, block_s=0.5, chunk_bytes=8192) as w:
        for ch in rec.channels:
            w.add_channel_like(ch)
        pos = dict.fromkeys(rec.names, 0)
        while any(pos[c.name] < c.n_samples for c in rec.channels):  # interleave odd-sized pieces
            for ch in rec.channels:
                k = int(rng.integers(1, 5000))
                w.write_block(ch.name, ch.data[pos[ch.name]:pos[ch.name] + k])
                pos[ch.name] += k
    assert S.read(b).identical(rec) and S.read(a).identical(rec)
    with b.open("rb") as fh:
        summary = make_reader(fh, validate_crcs=True).get_summary()
    assert all(len(ci.message_index_offsets) == 1 for ci in summary.chunk_indexes)
    with McapStore(b) as st_:
        sizes = [blk.n_samples for blk in st_.iter_blocks("GB_Z")]
    assert sizes[:-1] == [12800] * (len(sizes) - 1) and sum(sizes) == rec["GB_Z"].n_samples


def test_add_channel_streaming_fields(tmp_path: Path) -> None:
    out = tmp_path / "s.mcap"
    with McapRecordingWriter(out) as w:
        w.add_channel("T", fs=1000.0, unit="N*m", dtype="float64", role="torque", calibration={"k": 2.0})
        w.write_block("T", np.arange(2500, dtype=np.float64))
    ch = S.read(out)["T"]
    assert ch.role == "torque" and ch.unit == "N*m" and dict(ch.calibration) == {"k": 2.0}
    np.testing.assert_array_equal(ch.data, np.arange(2500.0))


def test_log_times_absolute_and_continuity_by_index(tmp_path: Path) -> None:
    """At 25.6 kHz a sample is 39062.5 ns; log_time = origin + round(k/fs * 1e9) for block k's first sample."""
    rec = Recording((Channel("A", np.zeros(25600 * 3, np.float32), 25600.0, "g", "acceleration"),),
                    {"start_time": "2024-05-01T10:00:00"})
    out = _write(rec, tmp_path / "t.mcap", block_s=0.1)
    origin = 1714557600 * 10**9  # 2024-05-01T10:00:00Z (a time without a zone is taken as UTC)
    with out.open("rb") as fh:
        times = [m.log_time for _, c, m in make_reader(fh).iter_messages(topics=["/vibkit/A"])]
    assert times[0] == origin and len(times) == 30
    assert times[1] - times[0] == 100_000_000 and all(
        t == origin + round(k * 2560 / 25600 * 1e9) for k, t in enumerate(times))


def test_iter_blocks_multi_channel_in_time_order_and_values(tmp_path: Path) -> None:
    rec = _rec(nan=False)
    out = _write(rec, tmp_path / "m.mcap", block_s=0.5)
    with McapStore(out) as st_:
        blocks = list(st_.iter_blocks(["STRAIN", "GB_Z"], t0=0.3, t1=2.2))
    starts = [b.start_time for b in blocks]
    assert starts == sorted(starts) and {b.channel for b in blocks} == {"STRAIN", "GB_Z"}
    strain = [b for b in blocks if b.channel == "STRAIN"]
    vals = np.concatenate([b.values for b in strain])
    np.testing.assert_array_equal(vals, rec["STRAIN"].slice_time(0.3, 2.2).values)
    assert strain[0].first_sample == 400 + math.ceil((0.3 - 0.25) * 200 - 1e-9)


def test_level_topic_rms_peak_and_speed(tmp_path: Path) -> None:
    """A sine of amplitude 2 over whole periods has RMS 2/sqrt(2) and peak 2 in every 0.1 s level; a speed of
    10 m/s shows as 36 km/h."""
    fs = 1000.0
    t = np.arange(3000) / fs
    rec = Recording((Channel("ACC", 2 * np.sin(2 * np.pi * 50 * t + 0.3), fs, "m/s^2", "acceleration"),
                     Channel("V", np.full(3000, 10.0), fs, "m/s", "speed")))
    out = _write(rec, tmp_path / "l.mcap")
    with out.open("rb") as fh:
        r = make_reader(fh)
        summary = r.get_summary()
        schema = next(s for s in summary.schemas.values() if s.name == "vibkit.BlockLevel")
        assert schema.encoding == "jsonschema" and json.loads(schema.data)["type"] == "object"
        acc = [json.loads(m.data) for _, _, m in r.iter_messages(topics=["/vibkit/ACC/rms"])]
        spd = [json.loads(m.data) for _, _, m in r.iter_messages(topics=["/vibkit/V/rms"])]
    assert len(acc) == 30  # 10 Hz over 3 s
    # 100 samples = 5 whole periods: the discrete mean of sin^2 is exactly 1/2 (to rounding, 1e-12)
    assert all(abs(d["rms"] - math.sqrt(2)) < 1e-12 and abs(d["peak"] - 2) < 0.01 and d["nan_count"] == 0 for d in acc)
    assert "speed_kmh" not in acc[0] and all(abs(d["speed_kmh"] - 36.0) < 1e-9 for d in spd)
    with McapStore(out) as st_:
        lv = st_.levels("ACC", t0=1.0, t1=2.0)
        sp = st_.levels("V")
    np.testing.assert_allclose(lv.time, 1.0 + 0.1 * np.arange(10), atol=1e-9)
    np.testing.assert_allclose(lv.rms, math.sqrt(2), rtol=1e-12)
    assert lv.speed_kmh is None and lv.unit == "m/s^2" and list(lv.to_frame().columns) == ["time_s", "rms", "peak", "nan_count"]
    np.testing.assert_allclose(sp.speed_kmh, 36.0)
    none = _write(rec, tmp_path / "n.mcap", levels_hz=None)
    with McapStore(none) as st_, pytest.raises(ParameterError, match=r"channel 'ACC' has no level topic /vibkit/ACC/rms"):
        st_.levels("ACC")


def test_attachment_of_the_source(tmp_path: Path) -> None:
    src = tmp_path / "orig.rsp"
    src.write_bytes(b"\x00vendor bytes\xff" * 100)
    out = _write(_rec(), tmp_path / "a.mcap", attach_source=src)
    with McapStore(out) as st_:
        assert st_.attachments == ["orig.rsp"] and st_.attachment("orig.rsp") == src.read_bytes()
        with pytest.raises(ParameterError, match=r"no attachment 'orig.rs' in .*did you mean 'orig.rsp'"):
            st_.attachment("orig.rs")


def test_existing_output_needs_overwrite_and_abort_leaves_nothing(tmp_path: Path) -> None:
    out = _write(_rec(), tmp_path / "o.mcap")
    with pytest.raises(ParameterError, match=r"o.mcap: output exists; use --force to overwrite"):
        _write(_rec(), out)
    _write(_rec(nan=False), out, overwrite=True)
    assert S.read(out).identical(_rec(nan=False))
    new = tmp_path / "n.mcap"
    with pytest.raises(RuntimeError, match="boom"), McapRecordingWriter(new) as w:
        w.add_channel("A", fs=10.0, unit="m", dtype="float64")
        w.write_block("A", np.zeros(100))
        raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.mcap"]


def test_gap_in_sample_indexes_is_a_format_error(tmp_path: Path) -> None:
    out = tmp_path / "gap.mcap"
    with McapRecordingWriter(out, block_s=1.0) as w:
        w.add_channel("A", fs=100.0, unit="m", dtype="float32", first_sample=5)
        w.write_block("A", np.zeros(200, np.float32))
        w._channels["A"].n_written += 7  # forge a gap of 7 samples after index 205
        w.write_block("A", np.zeros(100, np.float32))
    with McapStore(out) as st_, pytest.raises(FormatError, match=r"channel 'A': gap in samples at index 205 \(next block starts at 212\)"):
        st_.read_channel("A")


def test_corrupted_and_foreign_files(tmp_path: Path) -> None:
    good = _write(_rec(nan=False), tmp_path / "g.mcap", compression="none")
    raw = good.read_bytes()
    trunc = tmp_path / "trunc.mcap"
    trunc.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FormatError, match=r"trunc.mcap: truncated or corrupted MCAP file"):
        McapStore(trunc)
    # flip a sample byte inside the first chunk: the chunk CRC fails
    flipped = bytearray(raw)
    flipped[2000] ^= 0xFF
    bad = tmp_path / "crc.mcap"
    bad.write_bytes(bytes(flipped))
    with McapStore(bad) as st_, pytest.raises(FormatError, match=r"crc.mcap: corrupted chunk while reading GB_Z"):
        st_.read_channel("GB_Z")
    # change one bit of the summary (the last index record's name, still valid UTF-8): the footer's
    # summary CRC catches what the parser cannot
    offsets_start = int.from_bytes(raw[-37 + 17:-37 + 25], "little")
    summ = bytearray(raw)
    summ[offsets_start - 1] ^= 0x01
    bad_summary = tmp_path / "summary.mcap"
    bad_summary.write_bytes(bytes(summ))
    with pytest.raises(FormatError, match=r"summary.mcap: corrupted MCAP summary \(CRC 0x[0-9a-f]{8}, footer says"):
        McapStore(bad_summary)
    notm = tmp_path / "x.mcap"
    notm.write_bytes(b"hello world, not mcap")
    with pytest.raises(FormatError, match=r"x.mcap: not an MCAP file"):
        McapStore(notm)
    from mcap.writer import Writer

    foreign = tmp_path / "f.mcap"
    with foreign.open("wb") as fh:
        w = Writer(fh)
        w.start()
        cid = w.register_channel("/imu", "json", 0)
        w.add_message(cid, log_time=0, data=b"{}", publish_time=0)
        w.finish()
    with pytest.raises(FormatError, match=r"f.mcap: MCAP file has no 'vibkit' metadata record"):
        McapStore(foreign)
    with pytest.raises(FormatError, match=r"nope.mcap: file not found"):
        McapStore(tmp_path / "nope.mcap")


def test_parameter_errors(tmp_path: Path) -> None:
    rec = _rec(nan=False)
    with pytest.raises(ParameterError, match=r"block_s=0 must be a finite number of seconds > 0"):
        S.write(rec, tmp_path / "e.mcap", block_s=0)
    with pytest.raises(ParameterError, match=r"compression='zst' is not one of .* \(did you mean 'zstd'\?\)"):
        S.write(rec, tmp_path / "e.mcap", compression="zst")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"chunk_bytes=100 must be an integer >= 1024"):
        S.write(rec, tmp_path / "e.mcap", chunk_bytes=100)
    with pytest.raises(ParameterError, match=r"levels_hz=0.0 must be a finite rate in Hz > 0, or None"):
        S.write(rec, tmp_path / "e.mcap", levels_hz=0.0)
    with pytest.raises(FormatError, match=r"nofile.bin: cannot read the file to attach \(not a file\)"):
        S.write(rec, tmp_path / "e.mcap", attach_source=tmp_path / "nofile.bin")
    assert not (tmp_path / "e.mcap").exists()
    with pytest.raises(ParameterError, match=r"rec must be a Recording, got list"):
        S.write([], tmp_path / "e.mcap")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=r"key '_vibkit_json' is reserved"):
        S.write(Recording((), {"_vibkit_json": "x"}), tmp_path / "e.mcap")
    with McapRecordingWriter(tmp_path / "w.mcap") as w:
        w.add_channel("A", fs=10.0, unit="m", dtype="int16")
        with pytest.raises(ParameterError, match=r"channel 'A' added twice"):
            w.add_channel("A", fs=10.0, unit="m")
        with pytest.raises(ParameterError, match=r"channel 'A': samples of dtype float64 do not match the channel's dtype int16"):
            w.write_block("A", np.zeros(3))
        with pytest.raises(ParameterError, match=r"channel 'B' was not added"):
            w.write_block("B", np.zeros(3, np.int16))
        with pytest.raises(ParameterError, match=r"channel 'A': samples must be 1-D, got shape \(2, 2\)"):
            w.write_block("A", np.zeros((2, 2), np.int16))
        with pytest.raises(ParameterError, match=r"channel 'N': start_time=-1.0 s is before the recording's start"):
            w.add_channel("N", fs=10.0, unit="m", start_time=-1.0)
        with pytest.raises(ParameterError, match=r"channel names 'A' and 'A/rms' clash with the level topic"):
            w.add_channel("A/rms", fs=10.0, unit="m")
        with pytest.raises(ParameterError, match=r"channel 'C': dtype=.nope. is not a numpy dtype"):
            w.add_channel("C", fs=10.0, unit="m", dtype="nope")
        w.close_channel("A")
        with pytest.raises(ParameterError, match=r"channel 'A' of .* is already closed"):
            w.write_block("A", np.zeros(3, np.int16))
    with pytest.raises(ParameterError, match=r"writer already finished or aborted"):
        w.write_block("A", np.zeros(3, np.int16))
    out = _write(rec, tmp_path / "r.mcap")
    with McapStore(out) as st_:
        with pytest.raises(ParameterError, match=r"no channel 'GB_X' in .*r.mcap \(did you mean 'GB_Z'\?\)"):
            st_.read_channel("GB_X")
        with pytest.raises(ParameterError, match=r"t1=1.0 is before t0=2.0"):
            st_.read_channel("GB_Z", t0=2.0, t1=1.0)
        with pytest.raises(ParameterError, match=r"t0=nan must be a finite time in s"):
            st_.read_channel("GB_Z", t0=float("nan"))


def test_store_infos_without_reading_samples(tmp_path: Path) -> None:
    rec = _rec()
    out = _write(rec, tmp_path / "i.mcap")
    with McapStore(out) as st_:
        assert st_.names == rec.names
        info = st_.info("STRAIN")
        assert (info.unit, info.fs, info.role, info.dtype, info.n_samples, info.start_time, info.scale,
                info.offset, info.first_sample) == ("ustrain", 200.0, "strain", "<i2", 2000, 0.25, 0.0125, -3.5, 400)
        assert st_.duration == rec.duration and dict(st_.metadata) == dict(rec.metadata)
        assert st_.stats.chunks_decompressed == 0 and st_.stats.bytes_read < out.stat().st_size / 10


def test_open_stream_rebuilds_the_recording(tmp_path: Path) -> None:
    rec = _rec()
    out = _write(rec, tmp_path / "s.mcap", block_s=0.25)
    with S.open_stream(out) as stream:
        assert [c.n_samples for c in stream.channels] == [0, 0, 0, 0]
        assert all(t.identical(ch.slice_time(None, ch.start_time)) for t, ch in zip(stream.channels, rec.channels, strict=True))
        parts: dict[str, list[np.ndarray]] = {}
        for name, data in stream.blocks:
            parts.setdefault(name, []).append(data)
        assert sum(len(v) for v in parts.values()) == stream.n_blocks
    for ch in rec.channels:
        if ch.n_samples:
            got = np.concatenate(parts[ch.name])
            assert got.dtype == ch.data.dtype and np.array_equal(got, ch.data, equal_nan=True)
    assert "EMPTY" not in parts and dict(stream.metadata) == dict(rec.metadata)


def test_level_topic_ignores_and_counts_nan(tmp_path: Path) -> None:
    """NaN samples are left out of RMS/peak and counted; an all-NaN 0.1 s gives null; a short last sub-block
    (250 samples = 2.5 levels) gives a level of its own over its 50 samples."""
    x = np.ones(250, np.float32) * 3
    x[5] = np.nan
    x[100:200] = np.nan
    x[200:] = -4.0
    out = _write(Recording((Channel("X", x, 1000.0, "N", "other"),)), tmp_path / "n.mcap", block_s=10.0)
    with out.open("rb") as fh:
        msgs = [json.loads(m.data) for _, _, m in make_reader(fh).iter_messages(topics=["/vibkit/X/rms"])]
    assert msgs == [{"rms": 3.0, "peak": 3.0, "nan_count": 1},
                    {"rms": None, "peak": None, "nan_count": 100},
                    {"rms": 4.0, "peak": 4.0, "nan_count": 0}]
    with McapStore(out) as st_:
        lv = st_.levels("X")
    assert np.isnan(lv.rms[1]) and list(lv.nan_count) == [1, 100, 0]


@pytest.mark.parametrize("compression", ["none", "lz4", "zstd"])
def test_single_channel_fast_path_equals_the_mcap_reader(compression: str, tmp_path: Path) -> None:
    """One channel is read straight from its chunks; the mcap library's reader must see the same samples."""
    from mcap.reader import make_reader

    rec = _rec(nan=False)
    path = _write(rec, tmp_path / f"{compression}.mcap", compression=compression)
    with McapStore(path) as st:
        name = st.names[0]
        ours = np.concatenate([b.data for b in st.iter_blocks(name)])
        window = np.concatenate([b.data for b in st.iter_blocks(name, t0=0.3, t1=0.7)])
    theirs = []
    with path.open("rb") as fh:
        for _s, _ch, msg in make_reader(fh, validate_crcs=True).iter_messages(topics=[f"/vibkit/{name}"]):
            theirs.append(np.frombuffer(msg.data, dtype=ours.dtype, offset=24))
    np.testing.assert_array_equal(ours, np.concatenate(theirs))
    np.testing.assert_array_equal(window, rec[name].slice_time(0.3, 0.7).data)
