"""Mutated vendor files for fuzzing the loaders (used by ``tests/io/test_fuzz.py`` and
``benchmarks/fuzz_loaders.py``).

:func:`mutate` makes one damaged copy of a file's bytes (bit flips, overwritten runs,
truncation, insertion, a header number edited, an extreme 4- or 8-byte field); :func:`try_load`
reads it with :func:`vibkit.io.load` under a time limit and measures the peak memory Python and
numpy allocated (tracemalloc). A loader passes when every mutation gives a :class:`VibkitError` or
a recording, in bounded time and memory.
"""

from __future__ import annotations

import math
import re
import signal
import time
import tracemalloc
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import VibkitError

__all__ = ["MUTATIONS", "Outcome", "Seed", "Trial", "corpus", "fuzz_file", "memory_limit", "mutate", "mutated_copy",
           "same_recording", "try_load"]

MUTATIONS = ("bit_flip", "overwrite_run", "truncate", "insert", "edit_number", "extreme_field")

# numbers a header field is edited to: huge, zero, negative, not a number, too many digits
_NUMBERS = (b"0", b"-1", b"1", b"1000000000000", b"99999999999999999999999", b"1e308", b"-1e308", b"1e-308",
            b"nan", b"inf", b"4294967295", b"2147483648", b"9" * 400, b"1e999999", b"0.0")
_EXTREME = (b"\xff\xff\xff\xff", b"\xff\xff\xff\x7f", b"\x00\x00\x00\x80", b"\x00\x00\x00\x00",
            b"\x01\x00\x00\x00", b"\x7f\xff\xff\xff", b"\xff" * 8, b"\xff\xff\xff\xff\xff\xff\xff\x7f",
            b"\x00" * 8, b"\x00\x00\x00\x00\x00\x00\xf0\x7f")  # the last: +inf as little-endian float64
_NUMBER = re.compile(rb"[-+]?\d+(?:\.\d*)?(?:[eEdD][-+]?\d+)?")


def _where(rng: np.random.Generator, n: int) -> int:
    """An offset in [0, n): half of the draws in the first 1 KiB, where headers are."""
    if n <= 1:
        return 0
    if rng.random() < 0.5:
        return int(rng.integers(0, min(n, 1024)))
    return int(rng.integers(0, n))


def mutate(data: bytes, rng: np.random.Generator, kind: str | None = None) -> tuple[str, bytes]:
    """One damaged copy of `data`: ``(kind, bytes)``; `kind` one of :data:`MUTATIONS` (random if None)."""
    kind = kind or MUTATIONS[int(rng.integers(len(MUTATIONS)))]
    n = len(data)
    buf = bytearray(data)
    if kind == "bit_flip":
        for _ in range(int(rng.integers(1, 9))):
            i = _where(rng, n)
            buf[i] ^= 1 << int(rng.integers(8))
    elif kind == "overwrite_run":
        i, k = _where(rng, n), int(rng.integers(1, 65))
        fill = rng.integers(0, 256, k, dtype=np.uint8).tobytes() if rng.random() < 0.5 else bytes([int(rng.integers(256))]) * k
        buf[i:i + k] = fill[: max(0, min(k, n - i))]
    elif kind == "truncate":
        buf = buf[: int(rng.integers(0, n))] if n else buf
    elif kind == "insert":
        i, k = _where(rng, n), int(rng.integers(1, 257))
        buf[i:i] = rng.integers(0, 256, k, dtype=np.uint8).tobytes()
    elif kind == "edit_number":
        head = bytes(buf[: 1 << 16])
        found = list(_NUMBER.finditer(head))
        if not found:
            return mutate(data, rng, "extreme_field")
        # half of the edits in the first numbers (the header), the rest anywhere in the head
        m = found[int(rng.integers(min(len(found), 40)))] if rng.random() < 0.5 else found[int(rng.integers(len(found)))]
        buf[m.start():m.end()] = _NUMBERS[int(rng.integers(len(_NUMBERS)))]
    elif kind == "extreme_field":
        i = _where(rng, n)
        if rng.random() < 0.5:
            i -= i % 4  # aligned, as binary headers lay their fields out
        v = _EXTREME[int(rng.integers(len(_EXTREME)))]
        buf[i:i + len(v)] = v
        del buf[n:]
    else:
        raise ValueError(f"{kind=} is not one of {MUTATIONS}")
    return kind, bytes(buf)


@dataclass(frozen=True, slots=True)
class Outcome:
    """What loading one mutated file gave."""

    result: str            # "ok", "error" (a VibkitError) or "crash" (any other exception, or the time limit)
    exception: str         # type name of the exception ("" when ok)
    message: str           # its message (first 200 characters)
    seconds: float
    peak_bytes: int        # tracemalloc peak during the load
    recording: object = None


def _options_for(path: str | Path, fmt: str, options: dict) -> dict:
    """`options` when the reader of `path` takes them (a mutated CSV may be detected as another format)."""
    if not options:
        return options
    import inspect

    from .io import detect_format, loader

    fmt = detect_format(Path(path)) if fmt == "auto" else fmt
    reader = getattr(loader(fmt), "read_edaq" if fmt == "edaq-csv" else "read")
    params = inspect.signature(reader).parameters
    return {k: v for k, v in options.items() if k in params or fmt == "edaq-csv"}


class _TimeLimit(BaseException):
    """Raised by the SIGALRM handler: the loader ran past the limit (caught by try_load only)."""


def _alarm(signum: int, frame: object) -> None:
    raise _TimeLimit


def try_load(path: str | Path, *, fmt: str = "auto", options: dict | None = None, time_limit_s: float = 5.0,
             keep: bool = False) -> Outcome:
    """Load `path` with :func:`vibkit.io.load`; classify the result, timing and peak memory.

    The time limit uses SIGALRM (main thread only; elsewhere only the elapsed time is reported).
    An exception other than :class:`VibkitError` is a ``crash``; so is a load that ran past the limit.
    """
    from .io import load

    use_alarm = hasattr(signal, "setitimer")
    if use_alarm:
        try:
            old = signal.signal(signal.SIGALRM, _alarm)
        except ValueError:  # not the main thread
            use_alarm = False
    started = tracemalloc.is_tracing()
    if not started:
        tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    t0 = time.perf_counter()
    rec = None
    try:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, time_limit_s)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                rec = load(path, format=fmt, **_options_for(path, fmt, options or {}))
            result, exc_name, msg = "ok", "", ""
        finally:
            if use_alarm:
                signal.setitimer(signal.ITIMER_REAL, 0)
    except VibkitError as exc:
        result, exc_name, msg = "error", type(exc).__name__, str(exc)[:200]
    except _TimeLimit:
        result, exc_name, msg = "crash", "TimeLimit", f"still loading after {time_limit_s:g} s"
    except Exception as exc:  # the point of fuzzing: anything else is a bug to report, not to hide
        result, exc_name, msg = "crash", type(exc).__name__, str(exc)[:200]
    finally:
        seconds = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1] - base
        if not started:
            tracemalloc.stop()
        if use_alarm:
            signal.signal(signal.SIGALRM, old)
    if seconds > time_limit_s and result != "crash":
        result, exc_name, msg = "crash", "TimeLimit", f"took {seconds:.1f} s > {time_limit_s:g} s"
    return Outcome(result, exc_name, msg, seconds, max(0, peak), rec if keep else None)


@dataclass(frozen=True, slots=True)
class Seed:
    """A file to mutate, its format and the loader options it needs (``fs`` for a rate-less CSV)."""

    fmt: str
    path: Path
    options: dict


def corpus(folders: list[Path], work: Path) -> list[Seed]:
    """Every file under `folders` whose format is detected, plus files vibkit writes itself.

    The written ones land in `work`: an MCAP store, RPC III, binary UFF58b, eDAQ ASCII, a plain
    CSV (the head of a ``.csv.gz`` seed, so the text parser is fuzzed, not only gzip), and TDMS
    and MDF4 files (when npTDMS / asammdf are installed) of a small two-channel recording.
    A file whose format is not detected (a README, an XML dump) is left out.
    """
    import gzip

    from .io import delimited, detect_format, load, rpc3, store, uff
    from .recording import Channel, Recording

    out: list[Seed] = []
    work.mkdir(parents=True, exist_ok=True)
    for folder in folders:
        for p in sorted(Path(folder).rglob("*")):
            if not p.is_file() or p.suffix.lower() in (".md", ".toml", ".json", ".xml") or p.name.startswith("."):
                continue
            try:
                fmt = detect_format(p)
            except VibkitError:
                continue
            options: dict = {}
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    load(p, format=fmt)
            except VibkitError as exc:
                if "--fs" in str(exc) or "fs=" in str(exc):
                    options = {"fs": 1000.0}
            if p.suffix == ".gz":
                lines = gzip.decompress(p.read_bytes())[: 200_000].splitlines(keepends=True)
                plain = work / p.name[: -len(".gz")]
                plain.write_bytes(b"".join(lines[:-1]))
                out.append(Seed(fmt, plain, options))
            out.append(Seed(fmt, p, options))
    t = np.arange(2000) / 2000.0
    rec = Recording((Channel("GB_Z", (3.0 * np.sin(2 * np.pi * 97 * t)).astype(np.float32), 2000.0, "m/s^2"),
                     Channel("TACHO", (np.sin(2 * np.pi * 30 * t) > 0).astype(np.int16) * 5, 2000.0, "V",
                             role="tacho")), {"test": "fuzz"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out.append(Seed("mcap", store.write(rec, work / "written.mcap", overwrite=True, block_s=0.25), {}))
        out.append(Seed("rpc3", rpc3.write(rec, work / "written.rsp", overwrite=True), {}))
        out.append(Seed("uff", uff.write(rec, work / "written_b.uff", overwrite=True, binary=True), {}))
        out.append(Seed("edaq-csv", delimited.write_edaq(rec, work / "written_edaq.txt", overwrite=True), {}))
        try:
            from nptdms import ChannelObject, TdmsWriter

            with TdmsWriter(str(work / "written.tdms")) as w:
                w.write_segment([ChannelObject("rig", c.name, c.data, properties={"wf_increment": 1 / c.fs,
                                                                                   "unit_string": c.unit})
                                 for c in rec.channels])
            out.append(Seed("tdms", work / "written.tdms", {}))
        except ImportError:
            pass
        try:
            from asammdf import MDF, Signal

            m = MDF(version="4.10")
            m.append([Signal(c.data, t, name=c.name, unit=c.unit) for c in rec.channels])
            m.save(str(work / "written.mf4"), overwrite=True)
            m.close()
            out.append(Seed("mdf", work / "written.mf4", {}))
        except ImportError:
            pass
    return out


def mutated_copy(src: Path, data: bytes, work: Path) -> Path:
    """Write `data` under `src`'s name into `work` (a WAV's sidecar copied beside it)."""
    dst = work / src.name
    dst.write_bytes(data)
    for suffix in (".toml", ".json"):
        side = src.with_name(src.name + suffix)
        if side.is_file() and not dst.with_name(dst.name + suffix).exists():
            dst.with_name(dst.name + suffix).write_bytes(side.read_bytes())
    return dst


@dataclass(frozen=True, slots=True)
class Trial:
    """One mutated file and what loading it gave (``result`` as :class:`Outcome`, or ``crash`` with
    ``exception`` ``MemoryPeak`` / ``ChangedData`` when the limits of :func:`fuzz_file` were broken)."""

    fmt: str
    seed: str
    kind: str
    result: str
    exception: str
    message: str
    seconds: float
    peak_ratio: float      # tracemalloc peak / file size
    data: bytes = b""      # the mutated bytes, kept for a crash only


def memory_limit(seed_peak: int, size: int) -> int:
    """Largest peak a mutated file may cause: 4x the unmutated load's (or the file's size) + 16 MiB."""
    return 4 * max(seed_peak, size) + (16 << 20)


def same_recording(a: object, b: object) -> bool:
    """Channels (samples, dtype, every field) and metadata of two recordings equal."""
    if a.names != b.names or dict(a.metadata) != dict(b.metadata):  # type: ignore[attr-defined]
        return False
    for x, y in zip(a.channels, b.channels, strict=True):  # type: ignore[attr-defined]
        if (x.fs, x.unit, x.role, x.start_time, x.scale, x.offset, x.first_sample, dict(x.metadata)) != \
                (y.fs, y.unit, y.role, y.start_time, y.scale, y.offset, y.first_sample, dict(y.metadata)):
            return False
        if x.data.dtype != y.data.dtype or not np.array_equal(x.data, y.data, equal_nan=x.data.dtype.kind == "f"):
            return False
    return True


def fuzz_file(seed: Seed, n: int, rng: np.random.Generator, work: Path, *, time_limit_s: float = 5.0,
              budget_s: float | None = None) -> list[Trial]:
    """`n` mutations of `seed` (fewer when `budget_s` seconds run out), each loaded with format
    detection as the CLI does.

    A mutated MCAP that loads must give the original recording (its CRCs and checks must catch
    the damage); every load must stay under :func:`memory_limit` and finish within `time_limit_s`
    or 20x the unmutated load, whichever is longer. A peak over the limit is
    measured a second time before it counts (a loader's first import of a module is not the file's
    doing).
    """
    data = seed.path.read_bytes()
    keep = seed.fmt == "mcap"
    try_load(seed.path, options=seed.options)  # warm up the imports
    base = try_load(seed.path, options=seed.options, keep=keep)
    limit = memory_limit(base.peak_bytes, len(data))
    # a hang is a load that runs far past the unmutated one: at least `time_limit_s`, and 20x the
    # unmutated load on a large file or a loaded machine (the 1 MB ASCII UFF takes 0.5-1.5 s)
    time_limit_s = max(time_limit_s, 20.0 * base.seconds)
    work.mkdir(parents=True, exist_ok=True)
    out: list[Trial] = []
    t_end = time.monotonic() + budget_s if budget_s is not None else math.inf
    for _ in range(n):
        if time.monotonic() > t_end:
            break
        kind, bad = mutate(data, rng)
        path = mutated_copy(seed.path, bad, work)
        o = try_load(path, options=seed.options, time_limit_s=time_limit_s, keep=keep)
        result, exc, msg, peak = o.result, o.exception, o.message, o.peak_bytes
        if result != "crash" and peak > limit:
            peak = min(peak, try_load(path, options=seed.options, time_limit_s=time_limit_s).peak_bytes)
            if peak > limit:
                result, exc, msg = "crash", "MemoryPeak", f"peak {peak / 2**20:.0f} MiB > limit {limit / 2**20:.0f} MiB"
        if result == "ok" and keep and base.recording is not None and not same_recording(o.recording, base.recording):
            result, exc, msg = "crash", "ChangedData", "a mutated MCAP loaded with data or metadata unlike the original"
        out.append(Trial(seed.fmt, seed.path.name, kind, result, exc, msg, o.seconds, peak / max(1, len(data)),
                         bad if result == "crash" else b""))
        path.unlink(missing_ok=True)
    return out
