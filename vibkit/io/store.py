"""The MCAP store: one topic per channel, blocks of raw samples, one channel per chunk.

Layout (documented byte by byte in ``docs/mcap-schema.md``):

* topic ``/vibkit/<channel name>``, ``message_encoding="application/x-vibkit-block"``, no schema;
  each message is one block of samples (default 1 s): a 24-byte header (magic ``VKB1``, dtype code,
  first-sample index u64, sample count u32) followed by the raw little-endian samples, in the dtype
  the source stored (int16 counts stay int16; ``scale``/``offset`` are in the channel metadata).
  ``log_time`` is the block's first sample time in ns (absolute when the recording's ``start_time``
  is known, else from 0). Continuity is checked by sample index, never by timestamps.
* topic ``/vibkit/<channel name>/rms``: JSON (jsonschema ``vibkit.BlockLevel``) at about 10 Hz with
  the RMS and peak of the engineering values (and ``speed_kmh`` for a speed channel), for Foxglove.
* every chunk holds messages of ONE channel, so reading one channel never decompresses another's;
  the chunk compression is chosen per channel by a trial on its first chunk (``"auto"``: zstd if it
  saves >= 15 % -- integer counts and quantised or smooth signals --, else lz4 if it saves >= 10 %,
  else none -- float noise hardly compresses and reads fastest uncompressed).
* metadata record ``recording`` (the recording's metadata) and ``vibkit`` (store version, time
  origin, per-channel sample and NaN counts); the vendor file as an attachment when asked.

Writing goes to a temp file renamed on success (:func:`vibkit.io.atomic.atomic_output`): an
interrupted write leaves no file. :class:`McapRecordingWriter` streams (no need to hold a recording
whole); :class:`McapStore` reads time windows of single channels through the summary's chunk
indexes without loading the file.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import logging
import math
import os
import struct
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import IO, Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import FormatError, ParameterError, nearest
from ..recording import Channel, Recording
from ..units import conversion_factor, lookup
from .atomic import atomic_output

__all__ = [
    "BLOCK_ENCODING",
    "FORMAT",
    "MAGIC",
    "Block",
    "ChannelInfo",
    "Levels",
    "McapRecordingWriter",
    "McapStore",
    "RecordingStream",
    "StoreStats",
    "open_stream",
    "read",
    "sniff",
    "write",
]

log = logging.getLogger(__name__)

FORMAT = "mcap"
MAGIC = b"\x89MCAP0\r\n"
BLOCK_ENCODING = "application/x-vibkit-block"
LEVEL_SCHEMA_NAME = "vibkit.BlockLevel"
STORE_VERSION = "1"
TOPIC_PREFIX = "/vibkit/"
LEVEL_SUFFIX = "/rms"

Compression = Literal["auto", "none", "lz4", "zstd"]
_COMPRESSIONS = ("auto", "none", "lz4", "zstd")

# block payload header: magic, dtype code, 3 pad bytes, first sample index, sample count, 4 pad bytes
_HEADER = struct.Struct("<4sB3xQI4x")
# a channel record (no messages) whose metadata "crc32" is the CRC-32 (8 hex digits) of the metadata
# records, in file order
METADATA_CRC_TOPIC = "/vibkit/.metadata_crc32"
METADATA_CRC_ENCODING = "vibkit-crc32"
_BLOCK_MAGIC = b"VKB1"
HEADER_SIZE = _HEADER.size  # 24: samples start 8-byte aligned
_DTYPE_CODES: dict[str, int] = {
    "|i1": 1, "|u1": 2, "<i2": 3, "<u2": 4, "<i4": 5, "<u4": 6, "<i8": 7, "<u8": 8,
    "<f4": 9, "<f8": 10, "<f2": 11,
}
_CODE_DTYPES = {v: np.dtype(k) for k, v in _DTYPE_CODES.items()}
# auto compression, by a trial on each channel's first chunk (measurements in docs/mcap-schema.md):
# zstd reads 2-3x slower than uncompressed chunks, so it must save >= 15 %; lz4 reads nearly as fast
# as none and is kept when it saves >= 10 %; float noise saves neither and is stored uncompressed.
_ZSTD_KEEP_RATIO = 0.85
_LZ4_KEEP_RATIO = 0.90
_MAX_BLOCK_SAMPLES = 2**32 - 1
_LEVEL_SCHEMA = {
    "title": LEVEL_SCHEMA_NAME,
    "description": "Level of a vibkit channel over ~0.1 s: RMS and peak |x| of the engineering "
                   "values (NaN samples ignored and counted), and the mean speed in km/h for a "
                   "speed channel.",
    "type": "object",
    "properties": {
        "rms": {"type": ["number", "null"]},
        "peak": {"type": ["number", "null"]},
        "nan_count": {"type": "integer"},
        "speed_kmh": {"type": ["number", "null"]},
    },
    "required": ["rms", "peak", "nan_count"],
}
_JSON_KEYS = "_vibkit_json"  # in the "recording" record: the keys whose values are JSON-encoded


def _le_str(dtype: np.dtype) -> str:
    return np.dtype(dtype).newbyteorder("<").str if np.dtype(dtype).itemsize > 1 else np.dtype(dtype).str


# ---------------------------------------------------------------------------------------------
# detection
# ---------------------------------------------------------------------------------------------
def sniff(head: bytes, path: Path | None = None) -> bool:
    """True when `head` starts with the MCAP magic ``\\x89MCAP0\\r\\n``."""
    return head.startswith(MAGIC)


# ---------------------------------------------------------------------------------------------
# small helpers
# ---------------------------------------------------------------------------------------------
def _origin_ns(metadata: Mapping[str, object]) -> int:
    """Absolute time of the recording's start in ns since the Unix epoch (0 when unknown).

    ``metadata["start_time"]`` is ISO 8601; a time without a zone is taken as UTC.
    """
    text = metadata.get("start_time")
    if not isinstance(text, str) or not text.strip():
        return 0
    try:
        when = _dt.datetime.fromisoformat(text.strip())
    except ValueError:
        log.info("start_time %r is not ISO 8601: log times count from 0", text)
        return 0
    if when.tzinfo is None:
        when = when.replace(tzinfo=_dt.timezone.utc)
    epoch = _dt.datetime(1970, 1, 1, tzinfo=_dt.timezone.utc)
    ns = (when - epoch) // _dt.timedelta(microseconds=1) * 1000
    return max(int(ns), 0)


def _to_json(value: object, *, what: str) -> str:
    def default(o: object) -> object:
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        raise ParameterError(f"{what}: value of type {type(o).__name__} cannot be stored in MCAP (JSON)")

    return json.dumps(value, default=default, allow_nan=True, ensure_ascii=False)


def _encode_mapping(m: Mapping[str, object], *, what: str) -> dict[str, str]:
    """String values verbatim, the rest JSON with their keys listed under ``_vibkit_json``."""
    out: dict[str, str] = {}
    json_keys: list[str] = []
    for k, v in m.items():
        if k == _JSON_KEYS:
            raise ParameterError(f"{what}: key {_JSON_KEYS!r} is reserved by the vibkit store")
        if isinstance(v, str):
            out[str(k)] = v
        else:
            out[str(k)] = _to_json(v, what=f"{what} key {k!r}")
            json_keys.append(str(k))
    if json_keys:
        out[_JSON_KEYS] = json.dumps(json_keys)
    return out


def _decode_mapping(m: Mapping[str, str]) -> dict[str, object]:
    json_keys = set(json.loads(m.get(_JSON_KEYS, "[]")))
    return {k: (json.loads(v) if k in json_keys else v) for k, v in m.items() if k != _JSON_KEYS}


def _choose_compression(sample: bytes) -> str:
    """Chunk compression for a channel whose first chunk of samples is `sample` (``"auto"``)."""
    if not sample:
        return "none"
    import lz4.frame
    import zstandard

    if len(zstandard.ZstdCompressor(level=_ZSTD_LEVEL).compress(sample)) <= _ZSTD_KEEP_RATIO * len(sample):
        return "zstd"
    if len(lz4.frame.compress(sample)) <= _LZ4_KEEP_RATIO * len(sample):
        return "lz4"
    return "none"


def _record(obj: Any) -> bytes:
    """The bytes of one mcap record (``mcap.records.*``)."""
    from mcap.data_stream import RecordBuilder

    rb = RecordBuilder()
    obj.write(rb)
    return rb.end()


_MSG_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel id, sequence, log time, publish time
_CHUNK_HEAD = struct.Struct("<BQQQQI")  # opcode, record length, start, end, uncompressed size, crc
_ZSTD_LEVEL = 1  # 5x faster than mcap's level 3 for ~6 % larger chunks (docs/mcap-schema.md)


class _McapFile:
    """A minimal MCAP writer (spec v0) built on ``mcap.records``, with one compression per chunk.

    The ``mcap`` library's ``Writer`` applies one compression (zstd at level 3) to every chunk and
    closes chunks by size; vibkit needs a chunk per channel with a compression chosen per channel,
    so it writes the chunk, message-index and summary records itself (layout as ``mcap.writer``:
    chunk indexes, message indexes, statistics, summary offsets and CRCs).
    """

    def __init__(self, fh: IO[bytes], library: str) -> None:
        from mcap.records import Header, Statistics

        self._fh = fh
        self._schemas: dict[int, Any] = {}
        self._channels: dict[int, Any] = {}
        self._pending_records: list[bytes] = []  # schema/channel records for the next chunk
        self._chunk_indexes: list[Any] = []
        self._attachment_indexes: list[Any] = []
        self._metadata_indexes: list[Any] = []
        self._metadata_crc = 0  # CRC-32 of the metadata records, in file order (see finish)
        self._stats = Statistics(attachment_count=0, channel_count=0, channel_message_counts={}, chunk_count=0,
                                 message_count=0, metadata_count=0, message_start_time=0, message_end_time=0,
                                 schema_count=0)
        fh.write(MAGIC)
        fh.write(_record(Header(profile="", library=library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        from mcap.records import Schema

        sid = len(self._schemas) + 1
        self._schemas[sid] = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._stats.schema_count += 1
        self._pending_records.append(_record(self._schemas[sid]))
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str]) -> int:
        from mcap.records import Channel as McapChannel

        cid = len(self._channels) + 1
        self._channels[cid] = McapChannel(id=cid, topic=topic, message_encoding=message_encoding,
                                          schema_id=schema_id, metadata=metadata)
        self._stats.channel_count += 1
        self._pending_records.append(_record(self._channels[cid]))
        return cid

    def write_chunk(self, channel_id: int, messages: Sequence[tuple[int, bytes]], first_seq: int,
                    compression: str) -> None:
        """One chunk holding `messages` ``(log_time, data)`` of one channel, then its message index."""
        import zlib

        from mcap.records import ChunkIndex, MessageIndex

        if not messages:
            return
        parts = list(self._pending_records)
        self._pending_records.clear()
        offset = sum(len(p) for p in parts)
        index = []
        for k, (log_time, data) in enumerate(messages):
            head = _MSG_HEAD.pack(0x05, 22 + len(data), channel_id, (first_seq + k) % 2**32, log_time, log_time)
            index.append((log_time, offset))
            parts.append(head)
            parts.append(data)
            offset += len(head) + len(data)
        records = b"".join(parts)
        if compression == "zstd":
            import zstandard

            payload = zstandard.ZstdCompressor(level=_ZSTD_LEVEL).compress(records)
            name = "zstd"
        elif compression == "lz4":
            import lz4.frame

            payload, name = lz4.frame.compress(records), "lz4"
        else:
            payload, name = records, ""
        start, end = min(t for t, _ in messages), max(t for t, _ in messages)
        name_b = name.encode()
        body_len = 8 + 8 + 8 + 4 + 4 + len(name_b) + 8 + len(payload)
        chunk_start = self._fh.tell()
        self._fh.write(_CHUNK_HEAD.pack(0x06, body_len, start, end, len(records), zlib.crc32(records)))
        self._fh.write(struct.pack("<I", len(name_b)) + name_b + struct.pack("<Q", len(payload)))
        self._fh.write(payload)
        chunk_len = 9 + body_len
        mi_start = self._fh.tell()
        mi = _record(MessageIndex(channel_id=channel_id, records=index))
        self._fh.write(mi)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_start, chunk_length=chunk_len,
            message_index_offsets={channel_id: mi_start}, message_index_length=len(mi), compression=name,
            compressed_size=len(payload), uncompressed_size=len(records)))
        st = self._stats
        st.message_start_time = start if st.message_count == 0 else min(st.message_start_time, start)
        st.message_end_time = max(st.message_end_time, end)
        st.message_count += len(messages)
        st.channel_message_counts[channel_id] = st.channel_message_counts.get(channel_id, 0) + len(messages)
        st.chunk_count += 1

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        import zlib

        from mcap.records import Metadata, MetadataIndex

        offset = self._fh.tell()
        rec = _record(Metadata(name=name, metadata=data))
        self._fh.write(rec)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(rec), name=name))
        self._stats.metadata_count += 1
        self._metadata_crc = zlib.crc32(rec, self._metadata_crc)

    def add_attachment(self, *, name: str, media_type: str, path: Path, log_time: int) -> None:
        """Copy the file `path` into an attachment record in 1 MiB pieces (never whole in memory)."""
        import zlib

        from mcap.records import AttachmentIndex

        size = path.stat().st_size
        head = (struct.pack("<QQ", log_time, 0) + struct.pack("<I", len(name.encode())) + name.encode()
                + struct.pack("<I", len(media_type.encode())) + media_type.encode() + struct.pack("<Q", size))
        offset = self._fh.tell()
        self._fh.write(struct.pack("<BQ", 0x09, len(head) + size + 4))
        self._fh.write(head)
        crc = zlib.crc32(head)
        copied = 0
        with path.open("rb") as src:
            for piece in iter(lambda: src.read(1 << 20), b""):
                self._fh.write(piece)
                crc = zlib.crc32(piece, crc)
                copied += len(piece)
        if copied != size:
            raise FormatError(f"{path}: changed size while being attached ({size} -> {copied} bytes)")
        self._fh.write(struct.pack("<I", crc))
        self._attachment_indexes.append(AttachmentIndex(offset=offset, length=9 + len(head) + size + 4,
                                                        create_time=0, log_time=log_time, data_size=size,
                                                        name=name, media_type=media_type))
        self._stats.attachment_count += 1

    def finish(self) -> None:
        """Data end, the summary (schemas, channels, statistics, indexes, offsets), footer, magic."""
        import zlib

        from mcap.records import DataEnd, Footer, SummaryOffset

        self._pending_records.clear()  # channels without messages are in the summary
        if self._metadata_indexes:
            # metadata records carry no CRC of their own and the footer's CRC covers the summary
            # only: their CRC-32 goes into the metadata of one more channel record (no messages,
            # an encoding vibkit's reader skips), written here and repeated in the summary, whose
            # copy the footer's CRC protects (METADATA_CRC_TOPIC; docs/mcap-schema.md)
            from mcap.records import Channel as McapChannel

            cid = len(self._channels) + 1
            self._channels[cid] = McapChannel(id=cid, topic=METADATA_CRC_TOPIC, message_encoding=METADATA_CRC_ENCODING,
                                              schema_id=0, metadata={"crc32": f"{self._metadata_crc:08x}"})
            self._stats.channel_count += 1
            self._fh.write(_record(self._channels[cid]))
        self._fh.write(_record(DataEnd(data_section_crc=0)))
        summary_start = self._fh.tell()
        groups = [(0x03, list(self._schemas.values())), (0x04, list(self._channels.values())),
                  (0x0B, [self._stats]), (0x08, self._chunk_indexes), (0x0A, self._attachment_indexes),
                  (0x0D, self._metadata_indexes)]
        parts: list[bytes] = []
        offsets = []
        pos = summary_start
        for opcode, recs in groups:
            data = b"".join(_record(r) for r in recs)
            if data:
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=pos, group_length=len(data)))
            parts.append(data)
            pos += len(data)
        summary_offset_start = pos
        parts.extend(_record(o) for o in offsets)
        summary = b"".join(parts)
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", 0x02, 8 + 8 + 4, summary_start, summary_offset_start), crc)
        self._fh.write(summary)
        self._fh.write(_record(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                      summary_crc=crc)))
        self._fh.write(MAGIC)


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------
@dataclass
class _ChannelState:
    template: Channel  # fields of the channel (data is an empty array of the stored dtype)
    topic: str
    block_samples: int
    level_samples: int
    compression: str  # requested: auto|none|lz4|zstd; resolved at the first chunk
    speed_factor: float | None  # unit -> km/h for a speed channel's level topic
    n_written: int = 0
    nan_count: int = 0
    inf_count: int = 0
    carry: NDArray | None = None
    pending: list[tuple[int, bytes]] = field(default_factory=list)
    pending_bytes: int = 0
    levels: list[tuple[int, bytes]] = field(default_factory=list)
    levels_bytes: int = 0
    channel_id: int = 0
    level_channel_id: int = 0
    seq: int = 0
    level_seq: int = 0
    closed: bool = False


class McapRecordingWriter:
    """Write a recording to MCAP channel by channel, block by block (streaming).

    Use as a context manager: on a clean exit the file is finished and renamed into place; on an
    exception nothing is left behind (no output, no temp file).

    Parameters
    ----------
    path : path-like
        Output ``.mcap`` file.
    metadata : Mapping
        Recording metadata (``start_time`` ISO 8601 sets the absolute log times). More can be added
        with :meth:`update_metadata` before :meth:`finish`.
    overwrite : bool
        Replace an existing `path` (the CLI's ``--force``).
    block_s : float
        Samples per message = ``round(block_s * fs)`` (at least 1), in s.
    compression : {"auto", "none", "lz4", "zstd"}
        Chunk compression for all channels, or ``"auto"`` per channel by a trial on its first
        chunk: zstd if it saves >= 15 %, else lz4 if it saves >= 10 %, else none.
    chunk_bytes : int
        Uncompressed size at which a channel's chunk is closed, in bytes.
    levels_hz : float or None
        Rate of the ``/rms`` level topic per channel (None: no level topic).
    sources : tuple of Path
        Files the output must not replace (the inputs).

    Examples
    --------
    >>> with McapRecordingWriter(path, metadata={"test": "run 1"}) as w:  # doctest: +SKIP
    ...     w.add_channel("GB_Z", fs=25600.0, unit="m/s^2", dtype="float32", role="acceleration")
    ...     for block in blocks:
    ...         w.write_block("GB_Z", block)
    """

    def __init__(self, path: str | Path, *, metadata: Mapping[str, object] | None = None,
                 overwrite: bool = False, block_s: float = 1.0, compression: Compression = "auto",
                 chunk_bytes: int = 1 << 20, levels_hz: float | None = 10.0,
                 sources: tuple[Path, ...] = ()) -> None:
        if not (isinstance(block_s, (int, float)) and math.isfinite(block_s) and block_s > 0):
            raise ParameterError(f"{block_s=} must be a finite number of seconds > 0")
        if compression not in _COMPRESSIONS:
            raise ParameterError(f"{compression=} is not one of {_COMPRESSIONS}{nearest(str(compression), _COMPRESSIONS)}")
        if not (isinstance(chunk_bytes, int) and chunk_bytes >= 1024):
            raise ParameterError(f"{chunk_bytes=} must be an integer >= 1024")
        if levels_hz is not None and not (math.isfinite(levels_hz) and levels_hz > 0):
            raise ParameterError(f"{levels_hz=} must be a finite rate in Hz > 0, or None")
        self.path = Path(path)
        # ``opened_file`` says where an in-memory copy was read from, not what it holds: never stored
        self._metadata: dict[str, object] = {k: v for k, v in (metadata or {}).items() if k != "opened_file"}
        self._block_s = float(block_s)
        self._compression = compression
        self._chunk_bytes = chunk_bytes
        self._levels_hz = levels_hz
        self._origin = _origin_ns(self._metadata)
        self._channels: dict[str, _ChannelState] = {}
        self._attachments: list[tuple[str, Path]] = []
        self._level_schema_id = 0
        self._finished = False
        self._stack = contextlib.ExitStack()
        fh = self._stack.enter_context(atomic_output(self.path, overwrite=overwrite, sources=tuple(sources)))
        try:
            from .. import __version__

            self._writer = _McapFile(fh, library=f"vibkit/{__version__}")
        except BaseException:
            self._stack.close()
            raise

    # -- context manager --------------------------------------------------------------------
    def __enter__(self) -> McapRecordingWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            if not self._finished:
                self.finish()
        else:
            self.abort(exc_type, exc, tb)

    def abort(self, exc_type: Any = None, exc: Any = None, tb: Any = None) -> None:
        """Give up: remove the temp file; no output is written."""
        if self._finished:
            return
        self._finished = True
        if exc_type is None:
            exc_type, exc = RuntimeError, RuntimeError("MCAP write aborted")
        with contextlib.suppress(BaseException):
            self._stack.__exit__(exc_type, exc, tb)

    # -- channels ---------------------------------------------------------------------------
    def add_channel(self, name: str, *, fs: float, unit: str, dtype: Any = "float32",
                    role: str = "other", start_time: float = 0.0, scale: float = 1.0,
                    offset: float = 0.0, first_sample: int = 0, location: str = "",
                    direction: str = "", calibration: Mapping[str, object] | None = None,
                    metadata: Mapping[str, object] | None = None) -> None:
        """Declare a channel (fields as in :class:`vibkit.recording.Channel`; `dtype` of the samples)."""
        self._check_open()
        try:
            dt = np.dtype(dtype)
        except TypeError:
            raise ParameterError(f"channel {name!r}: {dtype=} is not a numpy dtype") from None
        template = Channel(name, np.empty(0, dt), fs, unit, role,  # type: ignore[arg-type]
                           start_time=start_time, scale=scale, offset=offset,
                           first_sample=first_sample, location=location, direction=direction,
                           calibration=calibration or {}, metadata=metadata or {})
        self.add_channel_like(template)

    def add_channel_like(self, channel: Channel) -> None:
        """Declare a channel with the fields (and dtype) of `channel`; its samples are not written."""
        self._check_open()
        name = channel.name
        if name in self._channels:
            raise ParameterError(f"channel {name!r} added twice to {self.path}")
        if _le_str(channel.data.dtype) not in _DTYPE_CODES:
            raise ParameterError(f"channel {name!r}: dtype {channel.data.dtype} cannot be stored (integer or float of 1-8 bytes)")
        if channel.first_sample < 0:
            raise ParameterError(f"channel {name!r}: first_sample={channel.first_sample} must be >= 0")
        if self._origin + round(channel.start_time * 1e9) < 0:
            raise ParameterError(f"channel {name!r}: start_time={channel.start_time!r} s is before the recording's start "
                                 "(must be >= 0 when the recording has no absolute start_time)")
        topic = TOPIC_PREFIX + name
        for other in self._channels:
            if topic == TOPIC_PREFIX + other + LEVEL_SUFFIX or TOPIC_PREFIX + other == topic + LEVEL_SUFFIX:
                raise ParameterError(f"channel names {other!r} and {name!r} clash with the level topic "
                                     f"{topic if topic.endswith(LEVEL_SUFFIX) else topic + LEVEL_SUFFIX}")
        block = max(1, min(_MAX_BLOCK_SAMPLES, round(self._block_s * channel.fs)))
        level = max(1, round(channel.fs / self._levels_hz)) if self._levels_hz else 0
        speed_factor = None
        if channel.role == "speed" and lookup(channel.unit) is not None:
            with contextlib.suppress(ParameterError):
                speed_factor = conversion_factor(channel.unit, "km/h")
        fields = {k: getattr(channel, k) for k in ("fs", "unit", "role", "start_time", "scale", "offset",
                                                   "first_sample", "location", "direction",
                                                   "calibration", "metadata")}
        template = Channel(name, np.empty(0, channel.data.dtype), **fields)  # type: ignore[arg-type]
        _to_json(dict(template.calibration), what=f"channel {name!r} calibration")
        _to_json(dict(template.metadata), what=f"channel {name!r} metadata")
        self._channels[name] = _ChannelState(template, topic, block, level, self._compression, speed_factor)

    def _check_open(self) -> None:
        if self._finished:
            raise ParameterError(f"{self.path}: writer already finished or aborted")

    def _state(self, name: str) -> _ChannelState:
        self._check_open()
        st = self._channels.get(name)
        if st is None:
            raise ParameterError(f"channel {name!r} was not added to {self.path}{nearest(name, self._channels)}")
        if st.closed:
            raise ParameterError(f"channel {name!r} of {self.path} is already closed")
        return st

    def block_samples(self, name: str) -> int:
        """Samples per message of channel `name` (``round(block_s * fs)``, at least 1)."""
        st = self._channels.get(name)
        if st is None:
            raise ParameterError(f"channel {name!r} was not added to {self.path}{nearest(name, self._channels)}")
        return st.block_samples

    def update_metadata(self, **items: object) -> None:
        """Add or replace recording metadata (written at :meth:`finish`; ``start_time`` is fixed)."""
        self._check_open()
        if "start_time" in items and _origin_ns(items) != self._origin:
            raise ParameterError("start_time cannot change after the writer was opened (it sets the log times)")
        self._metadata.update(items)

    def attach(self, path: str | Path, *, name: str | None = None) -> None:
        """Store the file `path` (the original vendor file) as an MCAP attachment (copied at :meth:`finish`)."""
        self._check_open()
        p = Path(path)
        if not p.is_file():
            raise FormatError(f"{p}: cannot read the file to attach (not a file)")
        self._attachments.append((name or p.name, p))

    # -- samples ----------------------------------------------------------------------------
    def write_block(self, name: str, samples: NDArray) -> None:
        """Append `samples` (any length, the channel's dtype) to channel `name`.

        Samples are re-blocked into messages of ``block_samples``; the last, shorter block is
        written by :meth:`close_channel` or :meth:`finish`.
        """
        st = self._state(name)
        a = np.asarray(samples)
        dt = st.template.data.dtype
        if a.ndim != 1:
            raise ParameterError(f"channel {name!r}: samples must be 1-D, got shape {a.shape}")
        if a.dtype != dt:
            if a.dtype.kind == dt.kind and a.dtype.itemsize == dt.itemsize:
                a = a.astype(dt)  # byte order only
            else:
                raise ParameterError(f"channel {name!r}: samples of dtype {a.dtype} do not match the channel's dtype {dt}")
        if st.carry is not None and st.carry.size:
            a = np.concatenate([st.carry, a])
            st.carry = None
        bs = st.block_samples
        n_full = a.size // bs * bs
        for k in range(0, n_full, bs):
            self._emit(st, a[k:k + bs])
        if n_full < a.size:
            st.carry = a[n_full:].copy()

    def close_channel(self, name: str) -> None:
        """Write the channel's last (short) block and close its chunk; no more samples for it."""
        st = self._state(name)
        if st.carry is not None and st.carry.size:
            self._emit(st, st.carry)
            st.carry = None
        self._flush_chunk(st)
        self._flush_levels(st)
        st.closed = True

    def _log_time(self, st: _ChannelState, k: int) -> int:
        ch = st.template
        return self._origin + round((ch.start_time + k / ch.fs) * 1e9)

    def _emit(self, st: _ChannelState, block: NDArray) -> None:
        ch = st.template
        dt = ch.data.dtype
        le = block if dt.byteorder != ">" else block.astype(dt.newbyteorder("<"))
        n = int(block.size)
        if dt.kind == "f":
            bad = ~np.isfinite(block)
            n_bad = int(np.count_nonzero(bad))
            if n_bad:
                n_nan = int(np.count_nonzero(np.isnan(block)))
                st.nan_count += n_nan
                st.inf_count += n_bad - n_nan
        head = _HEADER.pack(_BLOCK_MAGIC, _DTYPE_CODES[_le_str(dt)], ch.first_sample + st.n_written, n)
        payload = head + le.tobytes()
        st.pending.append((self._log_time(st, st.n_written), payload))
        st.pending_bytes += len(payload) + 40
        if st.level_samples:
            self._levels(st, block)
        st.n_written += n
        if st.pending_bytes >= self._chunk_bytes:
            self._flush_chunk(st)

    def _levels(self, st: _ChannelState, block: NDArray) -> None:
        """Append level messages (RMS, peak, NaN count; mean km/h of a speed channel) of `block`."""
        ch = st.template
        if block.dtype.kind == "f" and block.dtype.itemsize >= 4 and not ch.is_scaled:
            x = block  # float32/64 engineering values as they are (sums below accumulate in float64)
        else:
            x = block.astype(np.float64)
            if ch.is_scaled:
                x *= ch.scale
                x += ch.offset
        m = st.level_samples
        n_sub = -(-x.size // m)
        pad = n_sub * m - x.size
        if pad:  # a short last sub-block: pad with NaN, which the nan-statistics below ignore
            x = np.concatenate([x, np.full(pad, np.nan, dtype=x.dtype)])
        sub = x.reshape(n_sub, m)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN sub-block gives null
            rms = np.sqrt(np.einsum("ij,ij->i", sub, sub, dtype=np.float64) / m)
            peak = np.maximum(sub.max(axis=1), -sub.min(axis=1)).astype(np.float64)
            mean = sub.mean(axis=1, dtype=np.float64) if st.speed_factor is not None else None
            nans = np.zeros(n_sub, dtype=np.int64)
            bad = np.flatnonzero(np.isnan(rms) | np.isnan(peak))  # rows holding NaN (or the padded row)
            for j in bad:  # rare: NaN samples are ignored and counted
                row = sub[j]
                isn = np.isnan(row)
                nans[j] = int(np.count_nonzero(isn)) - (pad if j == n_sub - 1 else 0)
                rms[j] = np.sqrt(np.nanmean(row.astype(np.float64) ** 2))
                peak[j] = np.nanmax(np.abs(row)) if not isn.all() else np.nan
                if mean is not None:
                    mean[j] = np.nanmean(row, dtype=np.float64)

        def num(v: float) -> str:
            return repr(v) if math.isfinite(v) else "null"

        k0 = st.n_written
        t0 = ch.start_time
        fs = ch.fs
        times = [self._origin + round((t0 + (k0 + j * m) / fs) * 1e9) for j in range(n_sub)]
        cols = [rms, peak] if mean is None else [rms, peak, mean * st.speed_factor]
        if all(np.isfinite(c).all() for c in cols):  # the common case: plain repr, no null checks
            if mean is None:
                texts = [f'{{"rms":{r!r},"peak":{p!r},"nan_count":{c}}}'
                         for r, p, c in zip(rms.tolist(), peak.tolist(), nans.tolist(), strict=True)]
            else:
                texts = [f'{{"rms":{r!r},"peak":{p!r},"nan_count":{c},"speed_kmh":{v!r}}}'
                         for r, p, c, v in zip(rms.tolist(), peak.tolist(), nans.tolist(), cols[2].tolist(), strict=True)]
        else:
            extra = cols[2].tolist() if mean is not None else None
            texts = []
            for j, (r, p, c) in enumerate(zip(rms.tolist(), peak.tolist(), nans.tolist(), strict=True)):
                text = f'{{"rms":{num(r)},"peak":{num(p)},"nan_count":{c}'
                if extra is not None:
                    text += f',"speed_kmh":{num(extra[j])}'
                texts.append(text + "}")
        for t, text in zip(times, texts, strict=True):
            data = text.encode()
            st.levels.append((t, data))
            st.levels_bytes += len(data) + 40
        if st.levels_bytes >= self._chunk_bytes:
            self._flush_levels(st)

    def _register(self, st: _ChannelState, sample_payload: bytes) -> None:
        ch = st.template
        comp = st.compression
        if comp == "auto":
            comp = _choose_compression(sample_payload)
        st.compression = comp
        meta = {
            "name": ch.name,
            "unit": ch.unit,
            "fs": repr(ch.fs),
            "role": ch.role,
            "dtype": ch.data.dtype.str,
            "scale": repr(ch.scale),
            "offset": repr(ch.offset),
            "start_time": repr(ch.start_time),
            "first_sample": str(ch.first_sample),
            "location": ch.location,
            "direction": ch.direction,
            "calibration": _to_json(dict(ch.calibration), what=f"channel {ch.name!r} calibration"),
            "metadata": _to_json(dict(ch.metadata), what=f"channel {ch.name!r} metadata"),
            "block_samples": str(st.block_samples),
            "compression": comp,
            "order": str(list(self._channels).index(ch.name)),
        }
        st.channel_id = self._writer.register_channel(st.topic, BLOCK_ENCODING, 0, meta)

    def _flush_chunk(self, st: _ChannelState) -> None:
        if not st.channel_id:
            self._register(st, b"".join(p[HEADER_SIZE:] for _, p in st.pending))
        if not st.pending:
            return
        self._writer.write_chunk(st.channel_id, st.pending, st.seq, st.compression)
        st.seq += len(st.pending)
        st.pending.clear()
        st.pending_bytes = 0

    def _flush_levels(self, st: _ChannelState) -> None:
        if not st.levels:
            return
        if not self._level_schema_id:
            self._level_schema_id = self._writer.register_schema(
                LEVEL_SCHEMA_NAME, "jsonschema", json.dumps(_LEVEL_SCHEMA).encode())
        if not st.level_channel_id:
            st.level_channel_id = self._writer.register_channel(
                st.topic + LEVEL_SUFFIX, "json", self._level_schema_id,
                {"name": st.template.name, "unit": st.template.unit, "rate_hz": repr(self._levels_hz)})
        self._writer.write_chunk(st.level_channel_id, st.levels, st.level_seq, "zstd")
        st.level_seq += len(st.levels)
        st.levels.clear()
        st.levels_bytes = 0

    # -- finishing --------------------------------------------------------------------------
    def finish(self) -> Path:
        """Write the last blocks, metadata, attachments and the summary; rename into place."""
        self._check_open()
        try:
            for name, st in self._channels.items():
                if not st.closed:
                    self.close_channel(name)
                if not st.channel_id:  # a channel without samples
                    self._register(st, b"")
            self._writer.add_metadata("recording", _encode_mapping(self._metadata, what="recording metadata"))
            index = {name: {"n_samples": st.n_written, "nan_count": st.nan_count, "inf_count": st.inf_count}
                     for name, st in self._channels.items()}
            self._writer.add_metadata("vibkit", {
                "store_version": STORE_VERSION,
                "time_origin_ns": str(self._origin),
                "block_s": repr(self._block_s),
                "channels": json.dumps(index),
            })
            for name, src in self._attachments:
                try:
                    self._writer.add_attachment(name=name, media_type="application/octet-stream", path=src,
                                                log_time=self._origin)
                except OSError as exc:
                    raise FormatError(f"{src}: cannot read the file to attach ({exc.strerror})") from None
            self._writer.finish()
        except BaseException as exc:
            self.abort(type(exc), exc, exc.__traceback__)
            raise
        self._finished = True
        self._stack.close()  # renames the temp file into place
        for name, st in self._channels.items():
            if st.nan_count or st.inf_count:
                warnings.warn(f"{self.path}: channel {name!r}: {st.nan_count} NaN and {st.inf_count} inf samples kept",
                              UserWarning, stacklevel=2)
        return self.path


def write(rec: Recording, path: str | Path, *, overwrite: bool = False, block_s: float = 1.0,
          compression: Compression = "auto", attach_source: Path | None = None,
          progress: Callable[[Iterable[Any], int], Iterable[Any]] | None = None,
          chunk_bytes: int = 1 << 20, levels_hz: float | None = 10.0) -> Path:
    """Write `rec` to the MCAP store `path` atomically.

    Parameters
    ----------
    rec : Recording
        Channels are written one after the other (one channel per chunk), samples in their dtype.
    path : path-like
        Output file; refused when it exists unless `overwrite`.
    block_s : float
        Message length in s (``round(block_s * fs)`` samples).
    compression : {"auto", "none", "lz4", "zstd"}
        See :class:`McapRecordingWriter`.
    attach_source : Path, optional
        A file (the vendor original) stored as an attachment.
    progress : callable, optional
        ``progress(iterable, total)`` wraps the iteration over blocks (a progress bar).
    chunk_bytes, levels_hz
        See :class:`McapRecordingWriter`.

    Returns
    -------
    Path
        `path`.
    """
    if not isinstance(rec, Recording):
        raise ParameterError(f"rec must be a Recording, got {type(rec).__name__}")
    sources = (Path(attach_source),) if attach_source is not None else ()
    with McapRecordingWriter(path, metadata=rec.metadata, overwrite=overwrite, block_s=block_s,
                             compression=compression, chunk_bytes=chunk_bytes, levels_hz=levels_hz,
                             sources=sources) as w:
        for ch in rec.channels:
            w.add_channel_like(ch)
        steps = [(ch.name, ch.data, k, w.block_samples(ch.name))
                 for ch in rec.channels
                 for k in range(0, ch.n_samples, w.block_samples(ch.name))]
        it: Iterable[Any] = progress(steps, len(steps)) if progress is not None else steps
        for name, data, k, bs in it:
            w.write_block(name, data[k:k + bs])
        if attach_source is not None:
            w.attach(attach_source)
    return Path(path)


# ---------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class ChannelInfo:
    """What the store knows about one channel without reading its samples."""

    name: str
    unit: str
    fs: float  # Hz
    role: str
    dtype: str  # numpy dtype string of the stored samples ("<i2", "<f4"...)
    n_samples: int
    start_time: float  # s, relative to the recording's start
    scale: float
    offset: float
    first_sample: int
    location: str
    direction: str
    calibration: Mapping[str, object]
    metadata: Mapping[str, object]
    nan_count: int
    inf_count: int
    block_samples: int
    compression: str
    topic: str
    channel_id: int

    @property
    def duration(self) -> float:
        """n_samples / fs in s."""
        return self.n_samples / self.fs

    @property
    def end_time(self) -> float:
        return self.start_time + self.duration


@dataclass(frozen=True, slots=True)
class Block:
    """One stored block of samples of one channel."""

    channel: str
    first_sample: int  # index in the source's sample count
    start_time: float  # time of the first sample, s relative to the recording's start
    data: NDArray  # samples in the stored dtype, shape (n,)
    scale: float
    offset: float

    @property
    def n_samples(self) -> int:
        return int(self.data.shape[0])

    @property
    def values(self) -> NDArray[np.float64]:
        """Engineering values ``data * scale + offset`` as float64."""
        out = self.data.astype(np.float64)
        if self.scale != 1.0 or self.offset != 0.0:
            out *= self.scale
            out += self.offset
        return out


@dataclass(frozen=True, slots=True)
class Levels:
    """The ~10 Hz level topic of one channel: RMS and peak |x| per sub-block (engineering values)."""

    channel: str
    unit: str
    time: NDArray[np.float64]  # (n,), s relative to the recording's start (first sample of each sub-block)
    rms: NDArray[np.float64]  # (n,), in `unit`; NaN where a sub-block held only NaN
    peak: NDArray[np.float64]  # (n,), in `unit`
    nan_count: NDArray[np.int64]  # (n,)
    speed_kmh: NDArray[np.float64] | None  # (n,), mean speed of a speed channel, else None
    params: Mapping[str, object]

    def to_frame(self) -> Any:
        import pandas as pd

        cols: dict[str, Any] = {"time_s": self.time, "rms": self.rms, "peak": self.peak, "nan_count": self.nan_count}
        if self.speed_kmh is not None:
            cols["speed_kmh"] = self.speed_kmh
        return pd.DataFrame(cols)


@dataclass(frozen=True, slots=True)
class StoreStats:
    """Work done by a :class:`McapStore` so far."""

    chunks_decompressed: int
    bytes_read: int
    messages: int


class _CountingFile:
    """A seekable binary file that counts the bytes read through it.

    A read never asks for more than the bytes left before the end of the file, so a record length
    damaged into 2**63 cannot make Python allocate that much (``FileIO.read(n)`` allocates `n`
    bytes first), and a seek outside ``[0, size]`` is a :class:`FormatError`-worthy ``ValueError``.
    """

    def __init__(self, fh: IO[bytes]) -> None:
        self._fh = fh
        self.bytes_read = 0
        self.size = os.fstat(fh.fileno()).st_size

    def read(self, n: int = -1) -> bytes:
        left = max(0, self.size - self._fh.tell())
        data = self._fh.read(left if n is None or n < 0 or n > left else n)
        self.bytes_read += len(data)
        return data

    def seek(self, offset: int, whence: int = 0) -> int:
        target = offset if whence == 0 else (self._fh.tell() + offset if whence == 1 else self.size + offset)
        if not 0 <= target <= self.size:
            raise ValueError(f"seek to byte {target} outside the file ({self.size} bytes)")
        return self._fh.seek(target)

    def tell(self) -> int:
        return self._fh.tell()

    def seekable(self) -> bool:
        return True

    def close(self) -> None:
        self._fh.close()


def _decompress(codec: str, raw: bytes, usize: int, where: str) -> bytes:
    """Records of a chunk: `raw` as stored, decompressed by its `codec` ("", "lz4", "zstd").

    `where` opens every error message (it names the file, channel and chunk; the caller closes the parenthesis).
    """
    import lz4.frame
    import zstandard

    # decompressed piece by piece: memory grows with what the frame really holds, never with a
    # size field (the chunk's or the frame's own content size) that damage may have made huge
    step = 1 << 20
    try:
        if codec == "":
            out = bytes(raw)
        elif codec == "lz4":
            dec = lz4.frame.LZ4FrameDecompressor()
            parts, n, data = [], 0, bytes(raw)
            while not dec.eof and n <= usize:
                piece = dec.decompress(data, max_length=step)
                data = b""
                if not piece:  # the frame is cut short (or empty)
                    break
                parts.append(piece)
                n += len(piece)
            out = b"".join(parts)
        elif codec == "zstd":
            parts, n = [], 0
            with zstandard.ZstdDecompressor().stream_reader(bytes(raw), read_across_frames=False) as r:
                while n <= usize:
                    piece = r.read(step)
                    if not piece:
                        break
                    parts.append(piece)
                    n += len(piece)
            out = b"".join(parts)
        else:
            raise FormatError(f"{where} has unknown compression {codec!r})")
    except (RuntimeError, ValueError, zstandard.ZstdError) as exc:  # what lz4 and zstandard raise on a damaged frame
        raise FormatError(f"{where} does not decompress: {type(exc).__name__}: {exc})") from None
    if len(out) != usize:
        more = "more than " if len(out) > usize else ""
        raise FormatError(f"{where} decompresses to {more}{len(out)} bytes, its header says {usize})")
    return out


def _mcap_errors() -> tuple[type[BaseException], ...]:
    from mcap.exceptions import McapError

    # OverflowError: an offset or length damaged past what a C integer holds
    return (McapError, struct.error, UnicodeDecodeError, ValueError, KeyError, EOFError, OverflowError)


class McapStore:
    """Read a vibkit MCAP file lazily: channel infos, metadata, and time windows of channels.

    Parameters
    ----------
    path : path-like
        The ``.mcap`` file.
    validate_crcs : bool
        Check each chunk's CRC while reading (the file's integrity), default True.

    Examples
    --------
    >>> with McapStore("run.mcap") as st:  # doctest: +SKIP
    ...     gb = st.read_channel("GB_Z", t0=100.0, t1=110.0)
    """

    def __init__(self, path: str | Path, *, validate_crcs: bool = True) -> None:
        self.path = Path(path)
        try:
            fh = self.path.open("rb")
        except FileNotFoundError:
            raise FormatError(f"{self.path}: file not found") from None
        except IsADirectoryError:
            raise FormatError(f"{self.path}: is a directory, not an MCAP file") from None
        self._file = _CountingFile(fh)
        self._validate = validate_crcs
        self._chunks = 0
        self._messages = 0
        try:
            self._open()
        except BaseException:
            self._file.close()
            raise

    def _open(self) -> None:
        from mcap.reader import SeekingReader

        head = self._file.read(len(MAGIC))
        self._file.seek(0)
        if head != MAGIC:
            raise FormatError(f"{self.path}: not an MCAP file (no MCAP magic at the start)")
        try:
            self._reader = SeekingReader(self._file, validate_crcs=self._validate)  # type: ignore[arg-type]
            summary = self._reader.get_summary()
        except _mcap_errors() as exc:
            raise FormatError(f"{self.path}: truncated or corrupted MCAP file (no valid footer/summary: {exc})") from None
        if summary is None:
            raise FormatError(f"{self.path}: MCAP file has no summary section (not written by vibkit, or unfinished)")
        self._check_summary_crc()
        self._summary = summary
        try:
            records = {m.name: m.metadata for m in self._reader.iter_metadata()}
        except _mcap_errors() as exc:
            raise FormatError(f"{self.path}: corrupted metadata record ({exc})") from None
        self._check_metadata_crc(summary)
        if "vibkit" not in records:
            raise FormatError(f"{self.path}: MCAP file has no 'vibkit' metadata record (not a vibkit store)")
        store = records["vibkit"]
        try:
            self._origin = int(store.get("time_origin_ns", "0"))
            index = json.loads(store.get("channels", "{}"))
            self._metadata = MappingProxyType(_decode_mapping(records.get("recording", {})))
        except (ValueError, TypeError) as exc:
            raise FormatError(f"{self.path}: 'vibkit' metadata record is corrupted ({exc})") from None
        infos: list[tuple[int, ChannelInfo]] = []
        for cid, mch in summary.channels.items():
            if mch.message_encoding != BLOCK_ENCODING:
                continue
            m = mch.metadata
            name = m.get("name", mch.topic[len(TOPIC_PREFIX):])
            try:
                counts = index[name]
                info = ChannelInfo(
                    name=name, unit=m["unit"], fs=float(m["fs"]), role=m["role"], dtype=m["dtype"],
                    n_samples=int(counts["n_samples"]), start_time=float(m["start_time"]),
                    scale=float(m["scale"]), offset=float(m["offset"]),
                    first_sample=int(m["first_sample"]), location=m.get("location", ""),
                    direction=m.get("direction", ""),
                    calibration=MappingProxyType(json.loads(m.get("calibration", "{}"))),
                    metadata=MappingProxyType(json.loads(m.get("metadata", "{}"))),
                    nan_count=int(counts.get("nan_count", 0)), inf_count=int(counts.get("inf_count", 0)),
                    block_samples=int(m["block_samples"]), compression=m.get("compression", ""),
                    topic=mch.topic, channel_id=cid)
                np.dtype(info.dtype)
            except (KeyError, ValueError, TypeError) as exc:
                raise FormatError(f"{self.path}: channel {name!r}: metadata key {exc} missing or invalid") from None
            infos.append((int(m.get("order", cid)), info))
        infos.sort(key=lambda oi: oi[0])
        self._infos = tuple(i for _, i in infos)
        self._by_name = {i.name: i for i in self._infos}

    def _check_metadata_crc(self, summary: Any) -> None:
        """The metadata records against the CRC the summary's channel records hold (files since
        issue 18; an older file has none and is read as before)."""
        import zlib

        said = {m.metadata.get("crc32") for m in summary.channels.values() if m.topic == METADATA_CRC_TOPIC}
        if not said:
            return
        crc = 0
        for mi in sorted(summary.metadata_indexes, key=lambda m: m.offset):
            self._file.seek(mi.offset)
            crc = zlib.crc32(self._file.read(mi.length), crc)
        if said != {f"{crc:08x}"}:
            raise FormatError(f"{self.path}: corrupted metadata records (CRC {crc:08x}, the summary says "
                              f"{', '.join(sorted(said))})")

    def _check_summary_crc(self) -> None:
        """The footer's CRC over the summary section (the indexes every read relies on)."""
        import zlib

        footer_at = self._file.seek(-(8 + 29), 2)
        footer = self._file.read(29)
        opcode, _length, start, _offsets_start, crc = struct.unpack("<BQQQI", footer)
        if opcode != 0x02 or crc == 0 or start == 0:
            return
        self._file.seek(start)
        data = self._file.read(footer_at - start)
        calc = zlib.crc32(data)
        calc = zlib.crc32(footer[:25], calc)
        if calc != crc:
            raise FormatError(f"{self.path}: corrupted MCAP summary (CRC {calc:#010x}, footer says {crc:#010x})")

    # -- context manager --------------------------------------------------------------------
    def __enter__(self) -> McapStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._file.close()

    # -- what is in it ----------------------------------------------------------------------
    @property
    def channels(self) -> tuple[ChannelInfo, ...]:
        return self._infos

    @property
    def names(self) -> list[str]:
        return [i.name for i in self._infos]

    def info(self, name: str) -> ChannelInfo:
        """The :class:`ChannelInfo` of `name`; a ParameterError names the nearest channel."""
        found = self._by_name.get(name)
        if found is None:
            raise ParameterError(f"no channel {name!r} in {self.path}{nearest(name, self._by_name)}; "
                                 f"channels: {', '.join(self._by_name)}")
        return found

    @property
    def metadata(self) -> Mapping[str, object]:
        return self._metadata

    @property
    def duration(self) -> float:
        """Span in s from the earliest channel start to the latest channel end."""
        if not self._infos:
            return 0.0
        return max(i.end_time for i in self._infos) - min(i.start_time for i in self._infos)

    @property
    def stats(self) -> StoreStats:
        return StoreStats(self._chunks, self._file.bytes_read, self._messages)

    @property
    def attachments(self) -> list[str]:
        """Names of the attached files."""
        return [a.name for a in self._summary.attachment_indexes]

    def attachment(self, name: str) -> bytes:
        """The bytes of the attached file `name`."""
        for a in self._reader.iter_attachments():
            if a.name == name:
                return bytes(a.data)
        raise ParameterError(f"no attachment {name!r} in {self.path}{nearest(name, self.attachments)}")

    # -- samples ----------------------------------------------------------------------------
    def _window(self, info: ChannelInfo, t0: float | None, t1: float | None) -> tuple[int, int]:
        """Sample range [i0, i1) relative to the channel's first sample (as Channel.slice_time)."""
        for label, v in (("t0", t0), ("t1", t1)):
            if v is not None and not math.isfinite(v):
                raise ParameterError(f"{label}={v!r} must be a finite time in s")
        if t0 is not None and t1 is not None and t1 < t0:
            raise ParameterError(f"t1={t1!r} is before t0={t0!r}")
        n = info.n_samples
        i0 = 0 if t0 is None else max(0, math.ceil((t0 - info.start_time) * info.fs - 1e-9))
        i1 = n if t1 is None else min(n, math.ceil((t1 - info.start_time) * info.fs - 1e-9))
        return i0, max(i0, i1)

    def _log_time(self, info: ChannelInfo, k: int) -> int:
        return self._origin + round((info.start_time + k / info.fs) * 1e9)

    def _matching_chunks(self, ids: set[int], start: int | None, end: int | None) -> int:
        n = 0
        for ci in self._summary.chunk_indexes:
            if start is not None and ci.message_end_time < start:
                continue
            if end is not None and ci.message_start_time >= end:
                continue
            if ids & set(ci.message_index_offsets):
                n += 1
        return n

    def iter_blocks(self, names: str | Sequence[str], *, t0: float | None = None,
                    t1: float | None = None) -> Iterator[Block]:
        """Blocks of the channels `names` with samples in ``t0 <= t < t1`` (s), in time order.

        Only the chunks of these channels overlapping the window are read and decompressed. The
        first and last block are trimmed to the window. Raises FormatError on a gap or overlap in
        a channel's sample indexes.
        """
        names = [names] if isinstance(names, str) else list(names)
        infos = [self.info(n) for n in names]
        if len({i.name for i in infos}) != len(infos):
            raise ParameterError(f"channel names repeated in {names}")
        ranges = {i.channel_id: self._window(i, t0, t1) for i in infos}
        by_id = {i.channel_id: i for i in infos}
        wanted = [i for i in infos if ranges[i.channel_id][1] > ranges[i.channel_id][0]]
        if not wanted:
            return
        start = min(self._log_time(i, max(0, ranges[i.channel_id][0] - i.block_samples)) for i in wanted)
        end = max(self._log_time(i, ranges[i.channel_id][1]) for i in wanted) + 1
        start = max(0, start - 1)
        whole = t0 is None and t1 is None
        ids = {i.channel_id for i in wanted}
        self._chunks += self._matching_chunks(ids, start, end)
        expected: dict[int, int | None] = {cid: None for cid in ids}
        done: dict[int, int] = dict.fromkeys(ids, 0)
        try:
            if len(wanted) == 1:  # one channel: its own chunks, in file (= time) order, without copies
                pairs: Iterable[tuple[int, Any]] = self._channel_payloads(wanted[0], start, end)
            else:
                pairs = ((mch.id, msg.data) for _schema, mch, msg in self._reader.iter_messages(
                    topics=[i.topic for i in wanted], starting_at=start, ending_before=end, log_time_order=True))
            for cid, payload in pairs:
                if cid not in ids:
                    continue
                info = by_id[cid]
                self._messages += 1
                first, data = self._decode(info, payload)
                prev = expected[cid]
                if prev is None:
                    if whole and first != info.first_sample:
                        raise FormatError(f"{self.path}: channel {info.name!r}: first block starts at sample "
                                          f"{first}, expected {info.first_sample}")
                elif first != prev:
                    kind = "gap" if first > prev else "overlap"
                    raise FormatError(f"{self.path}: channel {info.name!r}: {kind} in samples at index {prev} "
                                      f"(next block starts at {first})")
                expected[cid] = first + data.size
                i0, i1 = ranges[cid]
                a0, a1 = info.first_sample + i0, info.first_sample + i1
                lo, hi = max(first, a0), min(first + data.size, a1)
                if hi <= lo:
                    continue
                piece = data[lo - first: hi - first]
                done[cid] += piece.size
                yield Block(info.name, lo, info.start_time + (lo - info.first_sample) / info.fs,
                            piece, info.scale, info.offset)
        except _mcap_errors() as exc:
            raise FormatError(f"{self.path}: corrupted chunk while reading {', '.join(names)} ({type(exc).__name__}: {exc})") from None
        for cid in ids:
            i0, i1 = ranges[cid]
            if done[cid] != i1 - i0:
                info = by_id[cid]
                at = expected[cid] if expected[cid] is not None else info.first_sample + i0
                raise FormatError(f"{self.path}: channel {info.name!r}: samples missing from index {at} "
                                  f"({done[cid]} of {i1 - i0} found)")

    def _channel_payloads(self, info: ChannelInfo, start: int, end: int) -> Iterator[tuple[int, memoryview]]:
        """(channel id, payload) of one channel's messages with ``start <= log_time < end``, read from
        its chunks directly (one channel per chunk): no per-message copy, CRCs checked as the mcap
        reader checks them."""
        import zlib

        cid = info.channel_id
        chunks = sorted((ci for ci in self._summary.chunk_indexes if cid in ci.message_index_offsets
                         and ci.message_end_time >= start and ci.message_start_time < end),
                        key=lambda ci: ci.chunk_start_offset)
        for ci in chunks:
            where = f"{self.path}: corrupted chunk while reading {info.name} (chunk at byte {ci.chunk_start_offset}"
            self._file.seek(ci.chunk_start_offset)
            head = self._file.read(_CHUNK_HEAD.size)
            if len(head) < _CHUNK_HEAD.size:
                raise FormatError(f"{where} is cut short)")
            op, length, _t0, _t1, usize, crc = _CHUNK_HEAD.unpack(head)
            body = self._file.read(length - (_CHUNK_HEAD.size - 9))
            if op != 0x06 or len(body) != length - (_CHUNK_HEAD.size - 9):
                raise FormatError(f"{where} is not a complete chunk record)")
            (n_name,) = struct.unpack_from("<I", body)
            codec = bytes(body[4:4 + n_name]).decode()
            (n_rec,) = struct.unpack_from("<Q", body, 4 + n_name)
            raw = body[12 + n_name:12 + n_name + n_rec]
            data = _decompress(codec, raw, usize, where)
            if self._validate and crc != 0 and zlib.crc32(data) != crc:
                raise FormatError(f"{where} fails its CRC check)")
            mv = memoryview(data)
            pos = 0
            while pos + 9 <= len(data):
                rop = data[pos]
                (rlen,) = struct.unpack_from("<Q", data, pos + 1)
                c0, c1 = pos + 9, pos + 9 + rlen
                if rop == 0x05:  # message: channel id u16, sequence u32, log time u64, publish time u64, data
                    mcid, _seq, log_time = struct.unpack_from("<HIQ", data, c0)
                    if mcid == cid and start <= log_time < end:
                        yield mcid, mv[c0 + 22:c1]
                pos = c1

    def _decode(self, info: ChannelInfo, payload: bytes) -> tuple[int, NDArray]:
        if len(payload) < HEADER_SIZE:
            raise FormatError(f"{self.path}: channel {info.name!r}: block of {len(payload)} bytes is shorter than its header")
        magic, code, first, n = _HEADER.unpack_from(payload)
        if magic != _BLOCK_MAGIC:
            raise FormatError(f"{self.path}: channel {info.name!r}: block header magic {magic!r} is not {_BLOCK_MAGIC!r}")
        dt = _CODE_DTYPES.get(code)
        stored = np.dtype(info.dtype)
        if dt is None or _le_str(stored) != dt.str:
            raise FormatError(f"{self.path}: channel {info.name!r}: block dtype code {code} does not match "
                              f"the channel dtype {info.dtype}")
        if len(payload) != HEADER_SIZE + n * dt.itemsize:
            raise FormatError(f"{self.path}: channel {info.name!r}: block at sample {first} holds "
                              f"{len(payload) - HEADER_SIZE} bytes, header says {n} samples of {dt}")
        data = np.frombuffer(payload, dtype=dt, count=n, offset=HEADER_SIZE)
        if stored.byteorder == ">":
            data = data.astype(stored)
        return first, data

    def levels(self, name: str, *, t0: float | None = None, t1: float | None = None) -> Levels:
        """The level topic (``/vibkit/<name>/rms``) of channel `name` with ``t0 <= t < t1`` (s).

        A quick overview of a long recording: it reads a few kB per minute instead of the samples.
        """
        info = self.info(name)
        topic = info.topic + LEVEL_SUFFIX
        if not any(c.topic == topic for c in self._summary.channels.values()):
            raise ParameterError(f"{self.path}: channel {name!r} has no level topic {topic} (written with levels_hz=None)")
        for label, v in (("t0", t0), ("t1", t1)):
            if v is not None and not math.isfinite(v):
                raise ParameterError(f"{label}={v!r} must be a finite time in s")
        start = None if t0 is None else max(0, self._origin + round(t0 * 1e9))
        end = None if t1 is None else max(0, self._origin + round(t1 * 1e9))
        if start is not None and end is not None and end < start:
            raise ParameterError(f"t1={t1!r} is before t0={t0!r}")
        ids = {c.id for c in self._summary.channels.values() if c.topic == topic}
        self._chunks += self._matching_chunks(ids, start, end)
        rows = []
        try:
            for _s, _c, msg in self._reader.iter_messages(topics=[topic], starting_at=start, ending_before=end,
                                                          log_time_order=False):
                self._messages += 1
                d = json.loads(msg.data)
                rows.append(((msg.log_time - self._origin) / 1e9, d.get("rms"), d.get("peak"),
                             d.get("nan_count", 0), d.get("speed_kmh")))
        except (*_mcap_errors(), json.JSONDecodeError) as exc:
            raise FormatError(f"{self.path}: corrupted level topic {topic} ({type(exc).__name__}: {exc})") from None

        def col(i: int) -> NDArray[np.float64]:
            return np.array([np.nan if r[i] is None else r[i] for r in rows], dtype=np.float64)

        has_speed = bool(rows) and any(r[4] is not None for r in rows)
        return Levels(name, info.unit, col(0), col(1), col(2), np.array([r[3] for r in rows], dtype=np.int64),
                      col(4) if has_speed else None, MappingProxyType({"t0": t0, "t1": t1, "topic": topic}))

    def read_channel(self, name: str, *, t0: float | None = None, t1: float | None = None) -> Channel:
        """Channel `name` (samples with ``t0 <= t < t1`` in s), every field as written."""
        info = self.info(name)
        i0, i1 = self._window(info, t0, t1)
        dtype = np.dtype(info.dtype)
        if (i1 - i0) * dtype.itemsize <= 4 * self._file.size + (1 << 20):
            out = np.empty(i1 - i0, dtype=dtype)
            pos = 0
            for b in self.iter_blocks(name, t0=t0, t1=t1):
                out[pos:pos + b.n_samples] = b.data
                pos += b.n_samples
        else:
            # more samples than the file's size makes plausible (a channel compressed very well, or
            # an n_samples damaged into 10**12): gather the blocks the file really holds, so memory
            # follows the data; iter_blocks raises when they are fewer than n_samples says
            out = np.concatenate([b.data for b in self.iter_blocks(name, t0=t0, t1=t1)] or [np.empty(0, dtype)])
        return self._channel(info, out, i0)

    @staticmethod
    def _channel(info: ChannelInfo, data: NDArray, i0: int) -> Channel:
        """The Channel of `info` holding `data`, which starts at sample `i0` of the channel."""
        return Channel(info.name, data, info.fs, info.unit, info.role,  # type: ignore[arg-type]
                       start_time=info.start_time + i0 / info.fs,
                       scale=info.scale, offset=info.offset, first_sample=info.first_sample + i0,
                       location=info.location, direction=info.direction,
                       calibration=dict(info.calibration), metadata=dict(info.metadata))

    def read(self, channels: Sequence[str] | None = None, *, t0: float | None = None,
             t1: float | None = None) -> Recording:
        """The recording (or the `channels` named), optionally the window ``t0 <= t < t1`` in s."""
        names = self.names if channels is None else list(channels)
        return Recording(tuple(self.read_channel(n, t0=t0, t1=t1) for n in names), self._metadata)

    def __repr__(self) -> str:
        return f"McapStore({str(self.path)!r}: {len(self._infos)} channels, {self.duration:.3f} s)"


@dataclass(frozen=True, slots=True)
class RecordingStream:
    """A recording delivered block by block (the streaming side of a loader).

    ``channels`` are templates (every field, zero samples, the stored dtype); ``blocks`` yields
    ``(channel name, samples)`` in any interleaving, each channel's samples in order; ``n_blocks``
    is the number of items ``blocks`` yields (for a progress bar).
    """

    metadata: Mapping[str, object]
    channels: tuple[Channel, ...]
    blocks: Iterator[tuple[str, NDArray]]
    n_blocks: int


@contextlib.contextmanager
def open_stream(path: str | Path) -> Iterator[RecordingStream]:
    """Stream a vibkit MCAP file channel by channel, block by block, without loading it.

    The optional loader protocol ``open_stream(path, **options)`` that ``vibkit ingest`` uses to
    copy a long recording with bounded memory (a loader without it is read whole).
    """
    with McapStore(path) as st:
        templates = tuple(st._channel(st.info(n), np.empty(0, np.dtype(st.info(n).dtype)), 0) for n in st.names)

        def blocks() -> Iterator[tuple[str, NDArray]]:
            for name in st.names:
                for b in st.iter_blocks(name):
                    yield name, b.data

        n = sum(len(range(0, i.n_samples, i.block_samples)) for i in st.channels)
        yield RecordingStream(st.metadata, templates, blocks(), n)


def read(path: str | Path, *, channels: Sequence[str] | None = None, t0: float | None = None,
         t1: float | None = None) -> Recording:
    """Read a vibkit MCAP store (all channels, or `channels`; the window ``t0 <= t < t1`` in s)."""
    with McapStore(path) as st:
        return st.read(channels, t0=t0, t1=t1)
