"""Mutated and hostile input: every loader gives a VibkitError or a recording, in bounded time and memory.

The mutator and the harness are :mod:`vibkit.fuzz` (``benchmarks/fuzz_loaders.py`` runs 10^4
mutations per format with it). The first tests pin each crash the fuzzer found; the last runs the
harness over every real file in tests/data (tests/data/vendor: eDAQ, nCode, pyuff) plus files vibkit writes.
"""

from __future__ import annotations

import os
import struct
import time
import tracemalloc
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest

from vibkit.errors import FormatError, VibkitError
from vibkit.fuzz import MUTATIONS, corpus, fuzz_file, mutate, try_load
from vibkit.io import load, safe_name
from vibkit.io import store as S
from vibkit.recording import Channel, Recording

TEST_DATA = Path(__file__).resolve().parents[1] / "data"
# the real vendor files are copied into tests/data/vendor; VIBKIT_SHARED_DATA adds another folder of them
EXTRA_DATA = Path(os.environ["VIBKIT_SHARED_DATA"]) if os.environ.get("VIBKIT_SHARED_DATA") else None


def _peak_mib(fn) -> float:
    """Peak MiB that Python and numpy allocated while `fn` ran (tracemalloc)."""
    tracemalloc.start()
    try:
        fn()
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak / 2**20


def _raises_within(mib: float, exc: type[Exception], fn, *args: object) -> str:
    """`fn(*args)` raises `exc` with a tracemalloc peak under `mib` MiB; its message."""
    got: list[str] = []

    def go() -> None:
        with pytest.raises(exc) as e:
            fn(*args)
        got.append(str(e.value))

    peak = _peak_mib(go)
    assert peak < mib, f"peak {peak:.0f} MiB"
    return got[0]


def _rec() -> Recording:
    t = np.arange(4000) / 2000.0
    return Recording((Channel("GB_Z", (2.0 * np.sin(2 * np.pi * 50 * t)).astype(np.float32), 2000.0, "m/s^2"),
                      Channel("TACHO", (np.sin(2 * np.pi * 20 * t) > 0).astype(np.int16), 2000.0, "V", role="tacho")))


# -- the mutator ------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", MUTATIONS)
def test_each_mutation_changes_the_bytes_and_is_reproducible(kind: str) -> None:
    data = b"RIFF header 12 34 5.5e3\n" + bytes(range(256)) * 8
    a = [mutate(data, np.random.default_rng(7), kind) for _ in range(2)]
    assert a[0] == a[1]  # same generator state, same mutation
    assert a[0][0] == kind and a[0][1] != data
    if kind == "truncate":
        assert len(a[0][1]) < len(data)
    if kind == "insert":
        assert len(a[0][1]) > len(data)
    if kind in ("bit_flip", "overwrite_run", "extreme_field"):
        assert len(a[0][1]) == len(data)


def test_unknown_mutation_is_refused() -> None:
    with pytest.raises(ValueError, match=r"kind='shred' is not one of"):
        mutate(b"abc", np.random.default_rng(0), "shred")


# -- crashes the fuzzer found, one by one -----------------------------------------------------
def _wav(tmp_path: Path) -> Path:
    from scipy.io import wavfile

    p = tmp_path / "a.wav"
    wavfile.write(p, 8000, (np.arange(400, dtype=np.int16) * 50).reshape(200, 2))
    return p


@pytest.mark.parametrize(("offset", "value", "match"), [
    (32, b"\x00\x00", r"fmt chunk says 2 channels, 8000 Hz, 16 bits, block align 0"),  # scipy: ZeroDivisionError
    (22, b"\x00\x00", r"fmt chunk says 0 channels"),                                   # scipy: ZeroDivisionError
    (16, b"\x04\x00\x00\x00", r"fmt chunk of 4 bytes, at least 16 needed"),            # scipy: struct.error
    (40, b"\xff\xff\xff\x7f", r"data chunk of 2147483647 bytes at byte 36, but the file ends at 844"),
])
def test_wav_damaged_header_is_a_format_error(tmp_path: Path, offset: int, value: bytes, match: str) -> None:
    p = _wav(tmp_path)
    raw = bytearray(p.read_bytes())
    raw[offset:offset + len(value)] = value
    p.write_bytes(bytes(raw))
    with pytest.raises(FormatError, match=rf"a.wav: not a readable WAV file \({match}"):
        load(p)


def test_wav_cut_inside_the_fmt_chunk_is_a_format_error(tmp_path: Path) -> None:
    p = _wav(tmp_path)
    p.write_bytes(p.read_bytes()[:30])  # scipy: struct.error (unpack requires a buffer of 16 bytes)
    with pytest.raises(FormatError, match=r"a.wav: not a readable WAV file"):
        load(p)


def _mcap(tmp_path: Path) -> tuple[Path, int]:
    """A vibkit MCAP file and the byte offset of its first chunk record."""
    from mcap.reader import make_reader

    p = S.write(_rec(), tmp_path / "a.mcap", block_s=0.5)
    with p.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    return p, min(ci.chunk_start_offset for ci in summary.chunk_indexes)


@pytest.mark.parametrize("length", [2**62, 2**64 - 1, 2**40])
def test_mcap_chunk_length_damaged_is_a_format_error_without_allocating_it(tmp_path: Path, length: int) -> None:
    """Before: FileIO.read(2**62) -> MemoryError / OverflowError; now the length is clamped to the file."""
    p, at = _mcap(tmp_path)
    raw = bytearray(p.read_bytes())
    raw[at + 1:at + 9] = struct.pack("<Q", length)
    p.write_bytes(bytes(raw))
    err: list[Exception] = []

    def go() -> None:
        with pytest.raises(FormatError, match=r"a.mcap: corrupted chunk while reading .* is not a complete chunk") as e:
            load(p)
        err.append(e.value)

    assert _peak_mib(go) < 8 and err


def test_mcap_metadata_flipped_bit_is_found(tmp_path: Path) -> None:
    """The fuzzer's one changed-data MCAP: a bit flipped in the 'recording' metadata record ('fuzz' ->
    'fuZz') loaded silently (metadata records have no CRC and the summary's does not cover them);
    their CRC now sits in a channel record of the summary."""
    rec = Recording(_rec().channels, {"test": "fuzz"})
    p = S.write(rec, tmp_path / "a.mcap")
    assert load(p).metadata["test"] == "fuzz"
    raw = bytearray(p.read_bytes())
    i = raw.index(b"fuzz")
    raw[i + 2] ^= 0x20
    p.write_bytes(bytes(raw))
    with pytest.raises(FormatError, match=r"a.mcap: corrupted metadata records \(CRC [0-9a-f]{8}, the summary says"):
        load(p)


def test_mcap_n_samples_damaged_does_not_allocate_it(tmp_path: Path) -> None:
    """n_samples 10**12 (the summary's CRC catches an edited file; a file written with that count
    would pass it): the blocks are gathered as read, not an np.empty of 4 TB (before: MemoryError)."""
    import dataclasses

    p = S.write(_rec(), tmp_path / "a.mcap", block_s=0.5)
    with S.McapStore(p) as st:
        info = dataclasses.replace(st.info("GB_Z"), n_samples=10**12)
        st._by_name = {**st._by_name, "GB_Z": info}
        msg = _raises_within(8, FormatError, st.read_channel, "GB_Z")
    assert "channel 'GB_Z': samples missing from index 4000 (4000 of 1000000000000 found)" in msg


def test_mcap_zstd_frame_claiming_a_huge_size_is_decompressed_by_what_it_holds() -> None:
    import zstandard

    frame = zstandard.ZstdCompressor().compress(b"\x00" * 1000)
    with pytest.raises(FormatError, match=r"chunk X decompresses to 1000 bytes, its header says 4611686018427387904\)"):
        S._decompress("zstd", frame, 2**62, "chunk X")
    out = S._decompress("zstd", frame, 1000, "chunk X")
    assert out == b"\x00" * 1000
    with pytest.raises(FormatError, match=r"decompresses to more than"):
        S._decompress("zstd", zstandard.ZstdCompressor().compress(b"\x00" * (3 << 20)), 100, "chunk X")


def test_rpc3_infinite_header_number_is_a_format_error(tmp_path: Path) -> None:
    from vibkit.io import rpc3

    p = rpc3.write(_rec(), tmp_path / "a.rsp")
    raw = bytearray(p.read_bytes())
    i = raw.index(b"FRAMES")
    val = raw[i + 32:i + 128]
    raw[i + 32:i + 128] = b"inf".ljust(len(val), b" ")  # before: OverflowError (float infinity to integer)
    p.write_bytes(bytes(raw))
    with pytest.raises(FormatError, match=r"a.rsp: RPC III header FRAMES='inf' is not an integer"):
        load(p)


def test_tdms_string_length_damaged_is_not_allocated(tmp_path: Path) -> None:
    """The first object path's length (u32 after the 28-byte lead-in and the object count) set to
    2**32 - 1: npTDMS's file.read(n) allocated 4 GiB (the fuzzer's 4096 MiB peak); now the read is
    clamped to the file and the garbage path is a FormatError."""
    pytest.importorskip("nptdms")
    from nptdms import ChannelObject, TdmsWriter

    p = tmp_path / "a.tdms"
    with TdmsWriter(str(p)) as w:
        w.write_segment([ChannelObject("rig", "GB_Z", np.ones(500), properties={"wf_increment": 1e-3})])
    raw = bytearray(p.read_bytes())
    raw[32:36] = b"\xff\xff\xff\xff"
    p.write_bytes(bytes(raw))
    msg = _raises_within(8, FormatError, load, p)
    assert "not a readable TDMS file" in msg or "holds no channels" in msg


def test_tdms_channel_claiming_more_samples_than_the_file_holds(tmp_path: Path) -> None:
    """A raw data index claiming 2**36 values: no 512 GiB allocation (npTDMS reads the last segment
    to the end of the file, or vibkit refuses the claim)."""
    pytest.importorskip("nptdms")
    from nptdms import ChannelObject, TdmsWriter

    p = tmp_path / "a.tdms"
    with TdmsWriter(str(p)) as w:
        w.write_segment([ChannelObject("rig", "GB_Z", np.ones(500), properties={"wf_increment": 1e-3})])
        w.write_segment([ChannelObject("rig", "GB_Z", np.ones(500), properties={"wf_increment": 1e-3})])
    raw = bytearray(p.read_bytes())
    i = raw.index(struct.pack("<Q", 500))  # the first segment's raw data index: number of values (u64)
    raw[i:i + 8] = struct.pack("<Q", 2**36)
    p.write_bytes(bytes(raw))

    def go() -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                load(p)
            except FormatError:
                pass

    assert _peak_mib(go) < 8


def test_tdms_cut_anywhere_is_a_format_error(tmp_path: Path) -> None:
    """Cut inside the metadata, npTDMS raises struct.error (unpack requires a buffer of 4 bytes)."""
    pytest.importorskip("nptdms")
    from nptdms import ChannelObject, TdmsWriter

    p = tmp_path / "a.tdms"
    with TdmsWriter(str(p)) as w:
        w.write_segment([ChannelObject("rig", "GB_Z", np.ones(5), properties={"wf_increment": 1e-3})])
    whole = p.read_bytes()
    for n in range(4, len(whole) - 5 * 8):  # up to the samples (a cut in them is read as a shorter channel)
        p.write_bytes(whole[:n])
        with pytest.raises(FormatError, match=r"a.tdms: (not a readable TDMS file|TDMS file holds no channels)"):
            load(p)


def test_tdms_cut_in_the_samples_reads_what_is_there_with_one_warning(tmp_path: Path,
                                                                     capfd: pytest.CaptureFixture[str]) -> None:
    """npTDMS logs its own lines on stderr for a cut last segment; vibkit says it once, as a warning."""
    pytest.importorskip("nptdms")
    from nptdms import ChannelObject, TdmsWriter

    p = tmp_path / "a.tdms"
    with TdmsWriter(str(p)) as w:
        w.write_segment([ChannelObject("rig", "GB_Z", np.ones(500), properties={"wf_increment": 1e-3,
                                                                                  "unit_string": "V"})])
    p.write_bytes(p.read_bytes()[:-100])
    with pytest.warns(UserWarning, match=r"a.tdms: npTDMS: Last segment of file has less data than expected"):
        ch = load(p).channel("GB_Z")
    assert 0 < ch.n_samples < 500
    assert "nptdms" not in capfd.readouterr().err


def test_uff58b_num_pts_1e12_is_an_error_before_reading(tmp_path: Path) -> None:
    from vibkit.io import uff

    p = uff.write(_rec(), tmp_path / "a.uff", binary=True)
    raw = p.read_bytes()
    n = b"%10d" % 4000
    assert n in raw
    p.write_bytes(raw.replace(n, b"1000000000000"[:10].rjust(10), 1))
    msg = _raises_within(16, FormatError, load, p)
    assert "num_pts=1000000000" in msg


# -- hostile content --------------------------------------------------------------------------
def _sie_block(group: int, payload: bytes) -> bytes:
    head = struct.pack(">III", len(payload) + 20, group, 0x51EDA7A0) + payload
    return head + struct.pack(">II", zlib.crc32(head), len(payload) + 20)


_SIE_XML = """<?xml version="1.0" encoding="UTF-8"?>
<sie version="1.0" xmlns="http://www.somat.com/SIE">
 <decoder id="0"><loop>
   <read var="size" bits="32" type="uint" endian="big"/>
   <read var="group" bits="32" type="uint" endian="big"/>
   <read var="syncword" bits="32" type="uint" endian="big" value="0x51EDA7A0"/>
   <read var="payload" octets="{$size - 20}" type="raw"/>
   <read var="checksum" bits="32" type="uint" endian="big"/>
   <read var="size2" bits="32" type="uint" endian="big" value="{$size}"/>
 </loop></decoder>
 <test id="0"/>
 <decoder id="2">
  <read var="v0" bits="64" type="uint" endian="little"/>
  <set var="x" value="EXPR"/>
  <loop var="v0"><read var="v1" bits="16" type="int" endian="little"/><sample/></loop>
 </decoder>
 <ch id="0" test="0" name="GB_Z" group="2">
  <tag id="core:schema">somat:sequential</tag><tag id="core:sample_rate">100</tag>
  <tag id="somat:datamode_type">time_history</tag>
  <dim index="0"><tag id="core:units">seconds</tag><xform scale="0.01" offset="0"/><data decoder="2" v="0"/></dim>
  <dim index="1"><tag id="core:units">m/s^2</tag><data decoder="2" v="1"/></dim>
 </ch>
</sie>
"""
_SIE_DATA = struct.pack("<Q", 0) + np.arange(8, dtype="<i2").tobytes()


def _sie(tmp_path: Path, expr: str, *, wrap: int = 0) -> Path:
    xml = _SIE_XML.replace("EXPR", expr)
    if wrap:
        xml = xml.replace(" <test id=", " " + "<x>" * wrap + "</x>" * wrap + "\n <test id=")
    p = tmp_path / "h.sie"
    p.write_bytes(_sie_block(0, xml.encode()) + _sie_block(2, _SIE_DATA))
    return p


@pytest.mark.parametrize(("expr", "match"), ids=["power", "5000-parens", "100-parens", "400-terms", "200-minus",
                                                 "300-digits"], argvalues=[
    ("{2 ** 99999999}", r"uses something other than numbers"),                     # no power operator at all
    ("{" + "(" * 5000 + "1" + ")" * 5000 + "}", r"longer than 1000"),               # parser recursion
    ("{" + "(" * 100 + "1" + ")" * 100 + "}", r"nests parentheses deeper than 32"),
    ("{" + "+".join(["1"] * 400) + "}", r"nests deeper than 32 operations"),         # _eval recursion
    ("{" + "- " * 200 + "1}", r"nests deeper than 32 operations"),
    ("{" + "9" * 300 + " + 1}", r"uses something other than numbers"),             # a 300-digit integer
])
def test_sie_hostile_expression_is_a_format_error(tmp_path: Path, expr: str, match: str) -> None:
    with pytest.raises(FormatError, match=match):
        load(_sie(tmp_path, expr))


@pytest.mark.parametrize("expr", ["{1 &lt;&lt; 99999999999}", "{1 &lt;&lt; -1}", "{(0 - 1) | 99999999999999999999.0}",
                                  "{5 &amp; 3}"])
def test_sie_bitwise_operators_never_build_giant_integers(tmp_path: Path, expr: str) -> None:
    """``1 << 10**11`` was a 12-GB Python integer (a hang, then MemoryError); now NaN, or the value."""
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert load(_sie(tmp_path, expr)).channel("GB_Z").n_samples == 8
    assert time.perf_counter() - t0 < 5


def test_the_hostile_sie_template_reads(tmp_path: Path) -> None:
    """The template the hostile cases edit is a valid file: GB_Z, 8 samples at 100 Hz."""
    ch = load(_sie(tmp_path, "{$v0 + 1}")).channel("GB_Z")
    assert ch.fs == 100.0 and list(ch.values) == list(range(8))


@pytest.mark.parametrize("op", ['<read var="p" octets="{1 / 0}" type="raw"/>',
                                '<seek offset="{1 &lt;&lt; 99999}" from="current"/>'])
def test_sie_decoder_computing_nan_lengths_is_a_format_error(tmp_path: Path, op: str) -> None:
    """int(nan) was a ValueError out of the decoder (x / 0 is NaN in the decoder language)."""
    p = tmp_path / "h.sie"
    xml = _SIE_XML.replace('<set var="x" value="EXPR"/>', op)
    p.write_bytes(_sie_block(0, xml.encode()) + _sie_block(2, _SIE_DATA))
    with pytest.raises(FormatError, match=r"decoder computes a (raw read length|seek offset) of nan"):
        load(p)


def test_sie_xml_nested_100000_deep_is_a_format_error(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match=r"h.sie: the XML metadata \(group 0\) nests 65 elements deep, more than the 64"):
        load(_sie(tmp_path, "0", wrap=100_000))


def test_uff_ascii_header_claiming_1e12_samples(tmp_path: Path) -> None:
    from vibkit.io import uff

    p = uff.write(_rec(), tmp_path / "a.uff")
    raw = p.read_bytes()
    n = b"%10d" % 4000
    p.write_bytes(raw.replace(n, b"%10d" % 999999999, 1))
    t0 = time.perf_counter()
    _raises_within(64, FormatError, load, p)
    assert time.perf_counter() - t0 < 10


def test_csv_header_claiming_1e12_samples_or_a_zero_interval(tmp_path: Path) -> None:
    p = tmp_path / "a.csv"
    rows = "\n".join(f"{i / 100:.2f},{np.sin(i):.4f}" for i in range(50))
    p.write_text("Samples: 1000000000000\nSample rate: 100 Hz\ntime [s],GB_Z [m/s^2]\n" + rows + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert load(p).channel("GB_Z").n_samples == 50  # a count in the header is metadata, the rows are the data
    p.write_text("Delta T = 1e-320 s\nGB_Z\n" + "\n".join(f"{np.sin(i):.4f}" for i in range(50)) + "\n")
    with pytest.raises(VibkitError, match=r"fs=inf must be a finite number > 0|must be > 0"):
        load(p)


@pytest.mark.parametrize(("name", "safe"), [
    ("GB_Z", "GB_Z"), ("rig/GB_Z", "rig/GB_Z"), ("a/../../../../tmp/evil", "a/_/_/_/_/tmp/evil"),
    ("/etc/passwd", "etc/passwd"), ("GB\x1b[31mZ", "GB_[31mZ"), ("..", "_"), ("a\nb", "a_b"),
    ("x\u202eZ_BG", "x_Z_BG"),
])
def test_safe_channel_names(name: str, safe: str) -> None:
    assert safe_name(name) == safe


def test_channel_names_from_a_file_are_sanitised_and_outputs_stay_in_their_folder(tmp_path: Path) -> None:
    from vibkit.cli._common import output_path
    from vibkit.io import uff

    rec = Recording((Channel("a/../../../../evil\x1b", np.ones(100, np.float32), 100.0, "m/s^2"),))
    p = uff.write(rec, tmp_path / "h.uff")
    with pytest.warns(UserWarning, match=r"channel name 'a/../../../../evil\\x1b' holds control characters .* read as "
                                         r"'a/_/_/_/_/evil_'"):
        got = load(p)
    assert got.names == ["a/_/_/_/_/evil_"]
    out = output_path(tmp_path / "figs", "compare_", rec.channels[0].name, ".png")
    assert out.parent == tmp_path / "figs" and out.name == "compare_a_.._.._.._.._evil_.png"


# -- the harness on every real file -----------------------------------------------------------
def _seeds(tmp_path_factory: pytest.TempPathFactory) -> list:
    folders = [f for f in (TEST_DATA, EXTRA_DATA) if f is not None and f.is_dir()]
    return corpus(folders, tmp_path_factory.mktemp("fuzz-seeds"))


def test_try_load_classifies_ok_error_and_crash(tmp_path: Path) -> None:
    p = S.write(_rec(), tmp_path / "a.mcap")
    assert try_load(p).result == "ok"
    (tmp_path / "b.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 100)
    o = try_load(tmp_path / "b.mcap")
    assert o.result == "error" and o.exception == "FormatError"


def test_fuzz_quick(tmp_path_factory: pytest.TempPathFactory) -> None:
    """15 mutations of each of the small seeds (about 2 s): no crash, no changed MCAP data."""
    seeds = [s for s in _seeds(tmp_path_factory) if s.path.stat().st_size < 70_000]
    assert {"mcap", "wav", "uff", "sie", "rpc3", "csv", "edaq-csv"} <= {s.fmt for s in seeds}
    rng = np.random.default_rng(18)
    work = tmp_path_factory.mktemp("fuzz-quick")
    crashes = [t for s in seeds for t in fuzz_file(s, 15, rng, work / s.path.stem, time_limit_s=5.0)
               if t.result == "crash"]
    assert not crashes, [(t.fmt, t.seed, t.kind, t.exception, t.message) for t in crashes[:5]]


@pytest.mark.slow
def test_fuzz_every_loader_on_every_real_file(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Mutations of every seed for ~30 s in all (shared out by seed): only VibkitError or a recording,
    each within 5 s and 4x the unmutated load's memory + 16 MiB; a mutated MCAP that loads is the original."""
    seeds = _seeds(tmp_path_factory)
    rng = np.random.default_rng(2026)
    work = tmp_path_factory.mktemp("fuzz-all")
    budget = 24.0 / len(seeds)
    crashes, counts = [], dict.fromkeys({s.fmt for s in seeds}, 0)
    for s in seeds:
        trials = fuzz_file(s, 10_000, rng, work / s.path.stem, time_limit_s=5.0, budget_s=budget)
        crashes += [t for t in trials if t.result == "crash"]
        counts[s.fmt] += len(trials)
    for s in seeds:  # a slow loader on a loaded machine (asammdf on CI: 8 in its share) still gets its 10 mutations
        if counts[s.fmt] < 10:
            trials = fuzz_file(s, 10 - counts[s.fmt], rng, work / f"{s.path.stem}-more", time_limit_s=5.0)
            crashes += [t for t in trials if t.result == "crash"]
            counts[s.fmt] += len(trials)
    assert not crashes, [(t.fmt, t.seed, t.kind, t.exception, t.message) for t in crashes[:5]]
    assert min(counts.values()) >= 10, counts
