"""MTS RPC III time-history files (``.rsp``, ``.drv``, ``.tim``...): reader and writer.

Layout (MTS "RPC File Formats"): 512-byte blocks. The header is a run of 128-byte records
(32-byte key + 96-byte value, NUL padded), four per block; the first three records are
``FORMAT``, ``NUM_HEADER_BLOCKS`` and ``NUM_PARAMS``. Data start at ``NUM_HEADER_BLOCKS * 512``,
demultiplexed in groups: for each group, for each channel, ``PTS_PER_GROUP`` samples (int16 for
``SHORT_INTEGER``, float32 for ``FLOATING_POINT``). The last group is padded; a reader keeps
``FRAMES * PTS_PER_FRAME`` samples, or the true length in the ``SAMPLES`` key that vibkit's
writer (like the ``rpc3-file`` package) adds when the length is not a whole number of frames.

Every header key is kept: recording-level keys in ``Recording.metadata`` as ``rpc3:<KEY>``,
per-channel keys (``DESC.CHAN_n``, ``SCALE.CHAN_n``, ``NCODE_STAT1_CHAN_n``...) in that channel's
``Channel.metadata`` as ``rpc3:<KEY without _n>`` (``rpc3:DESC.CHAN``), so :func:`write`
reproduces them (RPC III -> Recording -> RPC III -> Recording is lossless).
"""

from __future__ import annotations

import contextlib
import math
import mmap
import re
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .. import units
from ..errors import FormatError, ParameterError
from ..recording import Channel, Recording
from .atomic import atomic_output

__all__ = ["FORMAT", "RATE_KEY", "TRUE_LENGTH_KEY", "read", "sniff", "write"]

FORMAT = "rpc3"
TRUE_LENGTH_KEY = "SAMPLES"  # the true-length key of the rpc3-file package, honoured on read
# exact fs when no double DELTA_T has 1/DELTA_T == fs (vibkit's writer adds it only then)
RATE_KEY = "SAMPLE_RATE_HZ"
_BLOCK = 512
_REC = 128
_KEY = 32
_VAL = 96
_MAX_PARAMS = 1024
_DEFAULT_INT_FULL_SCALE = 32752
_BYTE_ORDER = {"BINARY": "<", "BINARY_IEEE_LITTLE_END": "<", "BINARY_IEEE_BIG_END": ">"}
_DATA_TYPES = {"SHORT_INTEGER": "i2", "FLOATING_POINT": "f4"}
_CHAN_KEY = re.compile(r"^(?!PART\.)(.*CHAN)_(\d+)$")
# keys the writer computes from the data (any value in metadata is replaced)
_LAYOUT_KEYS = (
    "FORMAT",
    "NUM_HEADER_BLOCKS",
    "NUM_PARAMS",
    "DATA_TYPE",
    "DELTA_T",
    "CHANNELS",
    "PTS_PER_FRAME",
    "PTS_PER_GROUP",
    "FRAMES",
    TRUE_LENGTH_KEY,
    RATE_KEY,
)


def sniff(head: bytes, path: Path) -> bool:
    """True when the first three header records are FORMAT, NUM_HEADER_BLOCKS, NUM_PARAMS."""
    if len(head) < 3 * _REC:
        return False
    keys = [head[i * _REC : i * _REC + _KEY].split(b"\0", 1)[0].strip() for i in range(3)]
    return keys == [b"FORMAT", b"NUM_HEADER_BLOCKS", b"NUM_PARAMS"]


# ---------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------
def _text(raw: bytes) -> str:
    raw = raw.split(b"\0", 1)[0]
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _int(
    header: Mapping[str, str],
    key: str,
    path: Path,
    *,
    default: int | None = None,
    minimum: int | None = None,
) -> int:
    if key not in header:
        if default is None:
            raise FormatError(f"{path}: RPC III header has no {key} key")
        return default
    try:
        value = int(float(header[key].strip()))
    except (ValueError, OverflowError):  # OverflowError: 'inf' or '1e999'
        raise FormatError(
            f"{path}: RPC III header {key}={header[key].strip()!r} is not an integer"
        ) from None
    if minimum is not None and value < minimum:
        raise FormatError(f"{path}: RPC III header {key}={value} must be >= {minimum}")
    return value


def _float(header: Mapping[str, str], key: str, path: Path) -> float:
    try:
        return float(header[key].strip())
    except KeyError:
        raise FormatError(f"{path}: RPC III header has no {key} key") from None
    except ValueError:
        raise FormatError(f"{path}: RPC III header {key}={header[key]!r} is not a number") from None


def _read_header(buf: bytes, path: Path) -> dict[str, str]:
    if len(buf) < 3 * _REC:
        raise FormatError(
            f"{path}: truncated RPC III file: {len(buf)} bytes, less than the 3 required "
            f"header records"
        )
    first = [
        (
            _text(buf[i * _REC : i * _REC + _KEY]).strip(),
            _text(buf[i * _REC + _KEY : (i + 1) * _REC]),
        )
        for i in range(3)
    ]
    if [k for k, _ in first] != ["FORMAT", "NUM_HEADER_BLOCKS", "NUM_PARAMS"]:
        raise FormatError(
            f"{path}: not an RPC III file: the first header keys are "
            f"{[k for k, _ in first]}, not FORMAT, NUM_HEADER_BLOCKS, NUM_PARAMS"
        )
    head = dict(first)
    n_blocks = _int(head, "NUM_HEADER_BLOCKS", path, minimum=1)
    n_params = _int(head, "NUM_PARAMS", path, minimum=3)
    if n_params > _MAX_PARAMS:
        raise FormatError(
            f"{path}: RPC III NUM_PARAMS={n_params} exceeds the format's limit of {_MAX_PARAMS}"
        )
    if n_params > 4 * n_blocks:
        raise FormatError(
            f"{path}: RPC III NUM_PARAMS={n_params} does not fit in NUM_HEADER_BLOCKS={n_blocks} "
            f"(at most {4 * n_blocks} records)"
        )
    if len(buf) < n_blocks * _BLOCK:
        raise FormatError(
            f"{path}: truncated RPC III file: header says {n_blocks} header blocks "
            f"({n_blocks * _BLOCK} bytes), file has {len(buf)} bytes"
        )
    header: dict[str, str] = {}
    for i in range(n_params):
        rec = buf[i * _REC : (i + 1) * _REC]
        key = _text(rec[:_KEY]).strip()
        if not key:
            raise FormatError(
                f"{path}: RPC III header record {i + 1} is empty, but NUM_PARAMS={n_params} "
                f"says it holds a parameter"
            )
        if key in header:
            raise FormatError(f"{path}: RPC III header key {key!r} appears twice (record {i + 1})")
        header[key] = _text(rec[_KEY:])
    return header


def read(path: str | Path) -> Recording:
    """Read an MTS RPC III time-history file.

    Parameters
    ----------
    path : str or Path
        The file (FORMAT BINARY, BINARY_IEEE_LITTLE_END or BINARY_IEEE_BIG_END).

    Returns
    -------
    Recording
        One Channel per RPC channel, named by ``DESC.CHAN_n`` (``CHAN_n`` when empty): int16 counts
        with ``scale = SCALE.CHAN_n`` for SHORT_INTEGER files, float32 values for FLOATING_POINT;
        ``fs = 1 / DELTA_T``; unit from ``UNITS.CHAN_n`` via :mod:`vibkit.units`. Every header key
        is kept in metadata (see the module docstring).

    Raises
    ------
    FormatError
        An ASCII file, a truncated file or header, NUM_PARAMS larger than the header, an unknown
        FORMAT or DATA_TYPE, CHANNELS < 1, or data size that disagrees with the header.
    """
    path = Path(path)
    with _mapped(path) as buf:
        return _read(path, buf)


@contextlib.contextmanager
def _mapped(path: Path) -> Iterator[bytes]:
    """The file's bytes, memory-mapped read-only (an empty file maps to b"")."""
    try:
        fh = path.open("rb")
    except FileNotFoundError:
        raise FormatError(f"{path}: file not found") from None
    with fh:
        if path.stat().st_size == 0:
            yield b""
            return
        mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
    try:
        yield mm  # type: ignore[misc]
    finally:
        with contextlib.suppress(
            BufferError
        ):  # a view still alive (an exception's frame): GC closes it
            mm.close()


def _read(path: Path, buf: bytes) -> Recording:
    header = _read_header(buf, path)

    fmt = header["FORMAT"].strip().upper()
    if fmt == "ASCII":
        raise FormatError(
            f"{path}: RPC III FORMAT=ASCII is not supported (only BINARY, "
            f"BINARY_IEEE_LITTLE_END, BINARY_IEEE_BIG_END)"
        )
    if fmt not in _BYTE_ORDER:
        raise FormatError(
            f"{path}: RPC III FORMAT={header['FORMAT']!r} is not one of {', '.join(_BYTE_ORDER)}"
        )
    file_type = header.get("FILE_TYPE", "TIME_HISTORY").strip().upper()
    if file_type != "TIME_HISTORY":
        raise FormatError(
            f"{path}: RPC III FILE_TYPE={file_type!r} is not supported (only TIME_HISTORY)"
        )
    data_type = header.get("DATA_TYPE", "SHORT_INTEGER").strip().upper()
    if data_type not in _DATA_TYPES:
        raise FormatError(
            f"{path}: RPC III DATA_TYPE={header['DATA_TYPE']!r} is not one of "
            f"{', '.join(_DATA_TYPES)}"
        )
    n_ch = _int(header, "CHANNELS", path)
    if n_ch < 1:
        raise FormatError(f"{path}: RPC III CHANNELS={n_ch} must be >= 1")
    ppf = _int(header, "PTS_PER_FRAME", path, minimum=1)
    ppg = _int(header, "PTS_PER_GROUP", path, minimum=1)
    frames = _int(header, "FRAMES", path, minimum=0)
    if ppg % ppf:
        raise FormatError(
            f"{path}: RPC III PTS_PER_GROUP={ppg} is not a multiple of PTS_PER_FRAME={ppf}"
        )
    dt = _float(header, "DELTA_T", path)
    if not (math.isfinite(dt) and dt > 0):
        raise FormatError(
            f"{path}: RPC III DELTA_T={header['DELTA_T']!r} must be a finite number > 0"
        )
    half = _int(header, "HALF_FRAMES", path, default=0)
    if half not in (0, 1):
        raise FormatError(f"{path}: RPC III HALF_FRAMES={header['HALF_FRAMES']!r} must be 0 or 1")
    if half:
        warnings.warn(
            f"{path}: RPC III HALF_FRAMES=1: the half frames added at the start and end are "
            f"kept as samples (all FRAMES x PTS_PER_FRAME points are read)",
            UserWarning,
            stacklevel=3,
        )

    n_points = frames * ppf
    if TRUE_LENGTH_KEY in header:
        n_true = _int(header, TRUE_LENGTH_KEY, path, minimum=0)
        if n_true > n_points:
            raise FormatError(
                f"{path}: RPC III {TRUE_LENGTH_KEY}={n_true} exceeds FRAMES={frames} "
                f"x PTS_PER_FRAME={ppf} = {n_points} points"
            )
        n_points = n_true
    n_groups = -(-frames * ppf // ppg)
    dtype = np.dtype(_BYTE_ORDER[fmt] + _DATA_TYPES[data_type])
    start = _int(header, "NUM_HEADER_BLOCKS", path) * _BLOCK
    expected = n_groups * n_ch * ppg * dtype.itemsize
    have = len(buf) - start
    if have < expected:
        raise FormatError(
            f"{path}: RPC III header says {expected} bytes of data ({n_groups} groups x "
            f"{n_ch} channels x {ppg} points x {dtype.itemsize} bytes), file has {have}"
        )
    if have > expected:
        warnings.warn(
            f"{path}: {have - expected} bytes after the last RPC III data group are ignored",
            UserWarning,
            stacklevel=3,
        )

    raw = np.frombuffer(buf, dtype=dtype, count=n_groups * n_ch * ppg, offset=start)
    # [group][channel][point] -> [channel][group*point]
    demux = raw.reshape(n_groups, n_ch, ppg).transpose(1, 0, 2).reshape(n_ch, n_groups * ppg)
    native = dtype.newbyteorder("=")

    per_chan: dict[int, dict[str, str]] = {n: {} for n in range(1, n_ch + 1)}
    rec_meta: dict[str, object] = {}
    for key, value in header.items():
        m = _CHAN_KEY.match(key)
        if m and 1 <= int(m.group(2)) <= n_ch:
            per_chan[int(m.group(2))][f"rpc3:{m.group(1)}"] = value
        else:
            rec_meta[f"rpc3:{key}"] = value

    fs = 1.0 / dt
    if RATE_KEY in header:
        exact = _float(header, RATE_KEY, path)
        if math.isfinite(exact) and exact > 0 and math.isclose(exact, fs, rel_tol=1e-9):
            fs = exact
        else:
            warnings.warn(
                f"{path}: RPC III {RATE_KEY}={header[RATE_KEY]!r} disagrees with DELTA_T="
                f"{header['DELTA_T']!r}; using 1/DELTA_T",
                UserWarning,
                stacklevel=3,
            )
    names = _channel_names(per_chan, path)
    channels: list[Channel] = []
    for n in range(1, n_ch + 1):
        meta = per_chan[n]
        name = names[n]
        data = np.array(
            demux[n - 1, :n_points], dtype=native, copy=True
        )  # never a view of the file
        if data.dtype.kind == "f" and (n_nan := int(np.count_nonzero(np.isnan(data)))):
            warnings.warn(
                f"{path.name} channel {name!r}: {n_nan} of {data.size} samples are NaN (kept)",
                UserWarning,
                stacklevel=3,
            )
        scale = 1.0
        if data_type == "SHORT_INTEGER":
            text = meta.get("rpc3:SCALE.CHAN", "1")
            try:
                scale = float(text.strip())
            except ValueError:
                raise FormatError(
                    f"{path}: RPC III SCALE.CHAN_{n}={text!r} is not a number"
                ) from None
            if not (math.isfinite(scale) and scale != 0):
                raise FormatError(
                    f"{path}: RPC III SCALE.CHAN_{n}={text!r} must be finite and non-zero"
                )
        unit = units.canonical(
            meta.get("rpc3:UNITS.CHAN", "").strip(), source=f"{path.name} channel {name!r}"
        )
        channels.append(
            Channel(
                name=name,
                data=data,
                fs=fs,
                unit=unit,
                role=units.role_for_unit(unit),  # type: ignore[arg-type]
                scale=scale,
                metadata={"rpc3:channel": str(n), **meta},
            )
        )
    return Recording(tuple(channels), rec_meta)


def _channel_names(per_chan: Mapping[int, Mapping[str, str]], path: Path) -> dict[int, str]:
    names = {n: m.get("rpc3:DESC.CHAN", "").strip() or f"CHAN_{n}" for n, m in per_chan.items()}
    counts: dict[str, int] = {}
    for name in names.values():
        counts[name] = counts.get(name, 0) + 1
    dups = sorted({name for name, c in counts.items() if c > 1})
    if dups:
        names = {n: f"{name}#{n}" if counts[name] > 1 else name for n, name in names.items()}
        warnings.warn(
            f"{path.name}: RPC III channel descriptions {dups} appear more than once; "
            f"those channels are named '<DESC>#<n>'",
            UserWarning,
            stacklevel=4,
        )
    return names


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------
def _float_text(value: float, kept: str | None) -> str:
    """`kept` (the file's own spelling) when it parses to `value`, else an exact E-format."""
    if kept is not None:
        try:
            if float(kept.strip()) == value:
                return kept
        except ValueError:
            pass
    return f"{value:.16E}"


def _record(key: str, value: str, where: str) -> bytes:
    k, v = key.encode("utf-8"), value.encode("utf-8")
    if len(k) > _KEY:
        raise ParameterError(f"RPC III key {key!r} ({where}) is longer than {_KEY} bytes")
    if len(v) > _VAL:
        raise ParameterError(
            f"RPC III value of {key} ({where}) is {len(v)} bytes, more than {_VAL}: {value[:40]!r}..."
        )
    return k.ljust(_KEY, b"\0") + v.ljust(_VAL, b"\0")


def _counts(ch: Channel, int_full_scale: int) -> tuple[NDArray[np.int16], float]:
    """int16 counts and SCALE of a channel: its own counts when they fit, else quantized values."""
    if ch.data.dtype.kind in "iu" and ch.offset == 0.0:
        lo, hi = np.iinfo(np.int16).min, np.iinfo(np.int16).max
        if ch.n_samples == 0 or (int(ch.data.min()) >= lo and int(ch.data.max()) <= hi):
            return ch.data.astype(np.int16), ch.scale
    values = ch.values
    if not np.all(np.isfinite(values)):
        raise ParameterError(
            f"channel {ch.name!r}: NaN/inf samples cannot be written as RPC III "
            f"SHORT_INTEGER; use data_type='floating_point'"
        )
    peak = float(np.max(np.abs(values))) if ch.n_samples else 0.0
    scale = peak / int_full_scale if peak > 0 else 1.0
    counts = np.clip(np.rint(values / scale), -int_full_scale, int_full_scale).astype(np.int16)
    return counts, scale


def write(
    rec: Recording,
    path: str | Path,
    *,
    overwrite: bool = False,
    data_type: Literal["auto", "short_integer", "floating_point"] = "auto",
    pts_per_frame: int | None = None,
    frames_per_group: int | None = None,
) -> Path:
    """Write `rec` as an MTS RPC III time-history file (little-endian, ``FORMAT=BINARY``).

    Parameters
    ----------
    rec : Recording
        Channels of one sample rate and one length.
    path : str or Path
        Output file; written atomically, never over an existing file unless `overwrite`.
    overwrite : bool
        Replace an existing `path`.
    data_type : {"auto", "short_integer", "floating_point"}
        ``"auto"``: SHORT_INTEGER when every channel holds integer counts that fit int16 with
        offset 0 (counts and ``scale`` kept), else FLOATING_POINT (float32 engineering values).
        ``"short_integer"`` quantizes float channels with ``SCALE = max|x| / INT_FULL_SCALE``.
    pts_per_frame, frames_per_group : int, optional
        Frame size (power of 2, default the recording's ``rpc3:PTS_PER_FRAME`` or 1024) and
        frames per group (default from ``rpc3:PTS_PER_GROUP`` or 2 frames, at least 2048 points).

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    ParameterError
        No channels, channels of different fs or length, a bad option, a key or value too long
        for a header record, or NaN samples for SHORT_INTEGER.
    """
    path = Path(path)
    if data_type not in ("auto", "short_integer", "floating_point"):
        raise ParameterError(
            f"{data_type=} is not one of 'auto', 'short_integer', 'floating_point'"
        )
    chans = list(rec.channels)
    if not chans:
        raise ParameterError(f"{path}: cannot write an RPC III file without channels")
    ref = chans[0]
    for ch in chans[1:]:
        if ch.fs != ref.fs:
            raise ParameterError(
                f"channel {ch.name!r}: fs={ch.fs:g} Hz differs from {ref.name!r} "
                f"({ref.fs:g} Hz); RPC III needs one sample rate for all channels"
            )
        if ch.n_samples != ref.n_samples:
            raise ParameterError(
                f"channel {ch.name!r}: {ch.n_samples} samples differ from {ref.name!r} "
                f"({ref.n_samples}); RPC III needs one length for all channels"
            )
    meta = rec.metadata
    ppf = (
        pts_per_frame if pts_per_frame is not None else _meta_int(meta, "rpc3:PTS_PER_FRAME", 1024)
    )
    if not (isinstance(ppf, int) and ppf >= 1 and ppf & (ppf - 1) == 0):
        raise ParameterError(f"pts_per_frame={ppf!r} must be a power of 2")
    if frames_per_group is None:
        ppg_kept = _meta_int(meta, "rpc3:PTS_PER_GROUP", 0)
        fpg = ppg_kept // ppf if ppg_kept and ppg_kept % ppf == 0 else max(1, 2048 // ppf)
    else:
        fpg = frames_per_group
    if not (isinstance(fpg, int) and fpg >= 1 and fpg & (fpg - 1) == 0):
        raise ParameterError(f"frames_per_group={fpg!r} must be a power of 2")
    ppg = ppf * fpg
    ifs = _meta_int(meta, "rpc3:INT_FULL_SCALE", _DEFAULT_INT_FULL_SCALE)

    if data_type == "auto":
        short = all(
            ch.data.dtype.kind in "iu" and ch.offset == 0.0 and _fits_int16(ch) for ch in chans
        )
    else:
        short = data_type == "short_integer"
    n = ref.n_samples
    frames = -(-n // ppf)
    n_groups = -(-frames // fpg)
    padded = n_groups * ppg

    fmt = _meta_str(meta, "rpc3:FORMAT")
    fmt = fmt if fmt is not None and fmt.strip().upper() in _BYTE_ORDER else "BINARY"
    order = _BYTE_ORDER[fmt.strip().upper()]
    block = np.zeros((len(chans), padded), dtype=order + ("i2" if short else "f4"))
    scales: list[float] = []
    for i, ch in enumerate(chans):
        if short:
            counts, scale = _counts(ch, ifs)
            block[i, :n] = counts
            scales.append(scale)
        else:
            plain = ch.data.dtype == np.float32 and not ch.is_scaled
            block[i, :n] = ch.data if plain else ch.values.astype(np.float32)
            scales.append(1.0)
    # [channel][group*point] -> [group][channel][point]
    data = block.reshape(len(chans), n_groups, ppg).transpose(1, 0, 2).tobytes()

    # a key the source RPC file did not have (it took the format's default) is not added
    from_rpc = "rpc3:FORMAT" in meta
    keys: dict[str, str] = {}
    keys["FORMAT"] = fmt
    keys["NUM_HEADER_BLOCKS"] = ""  # filled below
    keys["NUM_PARAMS"] = ""
    if not from_rpc or "rpc3:FILE_TYPE" in meta:
        keys["FILE_TYPE"] = _kept(meta, "rpc3:FILE_TYPE", "TIME_HISTORY")
    if not (short and from_rpc and "rpc3:DATA_TYPE" not in meta):
        keys["DATA_TYPE"] = _kept(
            meta, "rpc3:DATA_TYPE", "SHORT_INTEGER" if short else "FLOATING_POINT"
        )
    delta_t = _float_text(1.0 / ref.fs, _meta_str(meta, "rpc3:DELTA_T"))
    if 1.0 / float(delta_t) != ref.fs:  # 1/(1/fs) is not always fs: store what reads back as fs
        delta_t = _exact_delta_t(ref.fs)
    keys["DELTA_T"] = delta_t
    if 1.0 / float(delta_t) != ref.fs:  # no such DELTA_T exists: keep fs itself too
        keys[RATE_KEY] = repr(float(ref.fs))
    keys["CHANNELS"] = _kept(meta, "rpc3:CHANNELS", len(chans))
    keys["PTS_PER_FRAME"] = _kept(meta, "rpc3:PTS_PER_FRAME", ppf)
    keys["PTS_PER_GROUP"] = _kept(meta, "rpc3:PTS_PER_GROUP", ppg)
    keys["FRAMES"] = _kept(meta, "rpc3:FRAMES", frames)
    if n != frames * ppf:
        keys[TRUE_LENGTH_KEY] = str(n)
    for k, v in meta.items():
        if k.startswith("rpc3:") and k[5:] not in _LAYOUT_KEYS and k[5:] not in keys:
            keys[k[5:]] = str(v)
    for i, ch in enumerate(chans, start=1):
        cm = ch.metadata
        for k, v in cm.items():
            if k.startswith("rpc3:") and k.endswith("CHAN"):
                keys[f"{k[5:]}_{i}"] = str(v)
        keys[f"DESC.CHAN_{i}"] = _desc(ch)
        kept_unit = _meta_str(cm, "rpc3:UNITS.CHAN")
        keys[f"UNITS.CHAN_{i}"] = (
            kept_unit if kept_unit is not None and _same_unit(kept_unit, ch.unit) else ch.unit
        )
        # float files carry SCALE 1 (readers apply SCALE to SHORT_INTEGER data only)
        keys[f"SCALE.CHAN_{i}"] = _float_text(scales[i - 1], _meta_str(cm, "rpc3:SCALE.CHAN"))
        if f"UPPER_LIMIT.CHAN_{i}" not in keys or f"LOWER_LIMIT.CHAN_{i}" not in keys:
            # not kept from a source file: the data's range in engineering units (as rpc3-file does)
            finite = ch.values[np.isfinite(ch.values)] if ch.n_samples else np.zeros(1)
            finite = finite if finite.size else np.zeros(1)
            keys.setdefault(f"UPPER_LIMIT.CHAN_{i}", f"{float(finite.max()):.7E}")
            keys.setdefault(f"LOWER_LIMIT.CHAN_{i}", f"{float(finite.min()):.7E}")
    n_params = len(keys)
    if n_params > _MAX_PARAMS:
        raise ParameterError(
            f"{path}: {n_params} RPC III header parameters exceed the format's limit of {_MAX_PARAMS}"
        )
    n_blocks = max(-(-n_params // 4), _meta_int(meta, "rpc3:NUM_HEADER_BLOCKS", 0))
    keys["NUM_HEADER_BLOCKS"] = _kept(meta, "rpc3:NUM_HEADER_BLOCKS", n_blocks)
    keys["NUM_PARAMS"] = _kept(meta, "rpc3:NUM_PARAMS", n_params)
    head = b"".join(
        _record(k, v, f"channel {k.rsplit('_', 1)[-1]}" if "CHAN_" in k else "recording")
        for k, v in keys.items()
    )
    head = head.ljust(n_blocks * _BLOCK, b"\0")

    with atomic_output(path, overwrite=overwrite) as fh:
        fh.write(head)
        fh.write(data)
    return path


def _kept(meta: Mapping[str, object], key: str, value: int | str) -> str:
    """The source file's spelling of `key` when it means `value`, else ``str(value)``."""
    kept = _meta_str(meta, key)
    if kept is not None:
        if isinstance(value, str) and kept.strip().upper() == value:
            return kept
        if isinstance(value, int):
            try:
                if int(kept.strip()) == value:
                    return kept
            except ValueError:
                pass
    return str(value)


def _fits_int16(ch: Channel) -> bool:
    if ch.n_samples == 0:
        return True
    return int(ch.data.min()) >= -32768 and int(ch.data.max()) <= 32767


def _exact_delta_t(fs: float) -> str:
    """A DELTA_T text whose reciprocal is exactly `fs` (searching the neighbours of 1/fs), else
    the nearest DELTA_T (the writer then adds RATE_KEY)."""
    dt = 1.0 / fs
    for cand in (dt, np.nextafter(dt, 0.0), np.nextafter(dt, 1.0)):
        if 1.0 / float(cand) == fs:
            return f"{float(cand):.16E}"
    return f"{dt:.16E}"


def _desc(ch: Channel) -> str:
    kept = _meta_str(ch.metadata, "rpc3:DESC.CHAN")
    n = _meta_str(ch.metadata, "rpc3:channel")
    if kept is not None and ch.name in (
        kept.strip(),
        f"{kept.strip()}#{n}",
        f"CHAN_{n}" if not kept.strip() else None,
    ):
        return kept
    return ch.name


def _same_unit(a: str, b: str) -> bool:
    if a.strip() == b:
        return True
    found = units.lookup(a)
    return found is not None and found.symbol == b


def _meta_str(meta: Mapping[str, object], key: str) -> str | None:
    v = meta.get(key)
    return v if isinstance(v, str) else None


def _meta_int(meta: Mapping[str, object], key: str, default: int) -> int:
    v = meta.get(key)
    try:
        return int(float(str(v).strip())) if v is not None else default
    except ValueError:
        return default
