"""WAV (RIFF/WAVE, also RF64 when scipy reads it): B&K, Head acoustics, sound-card recordings.

WAV carries no engineering unit or sensitivity (vendor chunks are not standard), so the samples
are kept as stored (integer counts stay integers) and the caller gives the calibration, or a
sidecar file ``<file>.wav.toml`` / ``<file>.wav.json`` next to the recording does::

    # rec.wav.toml
    names = ["GB_Z", "GB_Y"]                     # by position
    units = "m/s^2"                              # one for all, a list, or a table by name
    calibration = { GB_Z = 490.5, GB_Y = 490.5 } # EU at digital full scale (see below)
    calibration_per = "full_scale"               # or "count"

Calibration convention: ``calibration_per="full_scale"`` (default) gives the engineering value
of a sample at digital full scale, i.e. of 1.0 for float WAV and of 2**(bits-1) counts for
integer WAV (32768 for int16); ``"count"`` gives the engineering value of one count (LSB).
Without a calibration a channel has unit ``"1"`` (fraction of full scale) and a warning says so.
"""

from __future__ import annotations

import json
import math
import struct
import sys
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal

import numpy as np

from .. import units as _units
from ..errors import FormatError, ParameterError, nearest
from ..recording import Channel, Recording

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["FORMAT", "read", "sniff"]

FORMAT = "wav"

CalibrationPer = Literal["full_scale", "count"]


def sniff(head: bytes, path: Path) -> bool:
    """True for a RIFF/WAVE or RF64/WAVE header."""
    return len(head) >= 12 and head[:4] in (b"RIFF", b"RF64", b"RIFX") and head[8:12] == b"WAVE"


_SIDECAR_KEYS = ("names", "units", "calibration", "calibration_per")


def _sidecar(path: Path) -> tuple[dict[str, object], Path | None]:
    for suffix in (".toml", ".json"):
        side = path.with_name(path.name + suffix)
        if not side.is_file():
            continue
        try:
            text = side.read_text(encoding="utf-8")
            data = tomllib.loads(text) if suffix == ".toml" else json.loads(text)
        except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise FormatError(f"{side}: sidecar cannot be parsed ({exc})") from None
        if not isinstance(data, dict):
            raise FormatError(f"{side}: sidecar must hold a table of {', '.join(_SIDECAR_KEYS)}")
        for key in data:
            if key not in _SIDECAR_KEYS:
                raise FormatError(f"{side}: unknown key {key!r}{nearest(key, _SIDECAR_KEYS)}; "
                                  f"known: {', '.join(_SIDECAR_KEYS)}")
        names = data.get("names")
        if names is not None and not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
            raise FormatError(f"{side}: names must be a list of strings, got {names!r}")
        return data, side
    return {}, None


def _per_channel(value: object, names: Sequence[str], what: str, where: str) -> list[object]:
    """A per-channel list from a scalar, a list by position, or a mapping by name."""
    n = len(names)
    if value is None:
        return [None] * n
    if isinstance(value, Mapping):
        unknown = [k for k in value if k not in names]
        if unknown:
            raise ParameterError(f"{what} names no channel {unknown[0]!r} of {where}; channels: {', '.join(names)}")
        return [value.get(nm) for nm in names]
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ParameterError(f"{what} has {len(value)} entries but {where} has {n} channels")
        return list(value)
    return [value] * n


def read(path: str | Path, *, calibration: float | Sequence[float] | Mapping[str, float] | None = None,
         calibration_per: CalibrationPer | None = None, units: str | Sequence[str] | Mapping[str, str] | None = None,
         names: Sequence[str] | None = None) -> Recording:
    """Read a WAV file; samples kept as stored (int16/int24/int32 counts, float32/float64).

    Parameters
    ----------
    path : str or Path
        ``.wav`` file (PCM 8/16/24/32 bit or IEEE float).
    calibration : float, sequence or mapping, optional
        Engineering value per full scale (or per count, see `calibration_per`): one for all
        channels, one per channel by position, or by channel name. Overrides the sidecar.
    calibration_per : {"full_scale", "count"}, optional
        What `calibration` is relative to (default ``"full_scale"``, or the sidecar's).
    units : str, sequence or mapping, optional
        Engineering unit of the calibrated channels.
    names : sequence of str, optional
        Channel names by position (default ``ch1``, ``ch2``...).

    Returns
    -------
    Recording
        Channels with ``scale = calibration / full_scale_counts`` (or ``calibration`` per count),
        so ``Channel.values`` are engineering values; 24-bit data is kept as int32 counts in the
        24-bit range. Metadata ``wav:bits``, ``wav:sample_format`` and ``wav:sidecar``.

    Raises
    ------
    FormatError
        A file scipy cannot read as WAV, or a broken sidecar.
    ParameterError
        Options that do not fit the channels (counts, unknown names, non-positive calibration).
    """
    from scipy.io import wavfile

    path = Path(path)
    where = str(path)
    _check_riff(path)
    try:
        fs, data = wavfile.read(path, mmap=False)
    # scipy 1.17 raises UnboundLocalError on some junk, struct.error on a cut fmt chunk and
    # ZeroDivisionError on a zero block align that _check_riff did not see (RF64)
    except (ValueError, OSError, EOFError, UnboundLocalError, struct.error, ZeroDivisionError) as exc:
        raise FormatError(f"{where}: not a readable WAV file ({type(exc).__name__}: {exc})") from None
    if data.ndim == 1:
        data = data[:, None]
    n_ch = data.shape[1]
    bits = _bits(path, data)
    side, side_path = _sidecar(path)
    names = list(names if names is not None else side.get("names") or [f"ch{i + 1}" for i in range(n_ch)])  # type: ignore[arg-type]
    if len(names) != n_ch:
        raise ParameterError(f"names has {len(names)} entries but {where} has {n_ch} channels")
    if len(set(names)) != n_ch:
        raise ParameterError(f"names {names} repeat a name")
    per = calibration_per or side.get("calibration_per") or "full_scale"
    if per not in ("full_scale", "count"):
        raise ParameterError(f"calibration_per={per!r} is not 'full_scale' or 'count'")
    cals = _per_channel(calibration if calibration is not None else side.get("calibration"), names, "calibration", where)
    unit_list = _per_channel(units if units is not None else side.get("units"), names, "units", where)
    kind = data.dtype.kind
    if kind == "f":
        full_scale, offset_counts = 1.0, 0.0
    elif kind == "u":  # 8-bit PCM is unsigned with the zero at 128
        full_scale, offset_counts = 128.0, 128.0
    else:
        if bits == 24 and data.dtype == np.int32:
            data = data >> 8  # scipy left-justifies 24-bit samples in int32; keep the true counts
        full_scale, offset_counts = float(2 ** (bits - 1)), 0.0
    chans = []
    uncalibrated = []
    for i, name in enumerate(names):
        cal, unit_text = cals[i], unit_list[i]
        if cal is None:
            per_count = 1.0 / full_scale
            unit = "1"
            uncalibrated.append(name)
            if unit_text:
                raise ParameterError(f"channel {name!r} of {where}: units={unit_text!r} given without a calibration")
        else:
            c = float(cal)  # type: ignore[arg-type]
            if not (math.isfinite(c) and c != 0):
                raise ParameterError(f"calibration={cal!r} for channel {name!r} must be finite and non-zero")
            per_count = c if per == "count" else c / full_scale
            unit = _units.canonical(str(unit_text), source=f"{path.name} channel {name!r}") if unit_text else "1"
        col = np.ascontiguousarray(data[:, i])
        if kind == "f":
            bad = int(np.count_nonzero(~np.isfinite(col)))
            if bad:
                warnings.warn(f"{where}: channel {name!r} holds {bad} NaN/inf samples (kept)", UserWarning, stacklevel=2)
        meta = {"wav:bits": str(bits), "wav:sample_format": "float" if kind == "f" else "pcm",
                "wav:channel_index": str(i)}
        if cal is not None:
            meta["wav:calibration"] = repr(float(cal))  # type: ignore[arg-type]
            meta["wav:calibration_per"] = per
        chans.append(Channel(name, col, float(fs), unit, role=_units.role_for_unit(unit),  # type: ignore[arg-type]
                             scale=per_count, offset=-offset_counts * per_count, metadata=meta))
    if uncalibrated:
        warnings.warn(f"{where}: no calibration for channel(s) {', '.join(uncalibrated)}: values are fractions "
                      "of full scale, unit '1' (pass calibration=... or a sidecar .wav.toml)",
                      UserWarning, stacklevel=2)
    meta_rec: dict[str, object] = {}
    if side_path is not None:
        meta_rec["wav:sidecar"] = side_path.name
    return Recording(tuple(chans), meta_rec)


def _check_riff(path: Path) -> None:
    """The RIFF chunk sizes fit in the file and the fmt chunk describes samples (before scipy reads it).

    A damaged header would otherwise give scipy's ``struct.error`` / ``ZeroDivisionError``, or a
    data size that makes it allocate more than the file holds.
    """
    where = str(path)
    size = path.stat().st_size
    with path.open("rb") as fh:
        head = fh.read(12)
        if len(head) < 12:
            raise FormatError(f"{where}: not a readable WAV file (RIFF header cut short at {len(head)} bytes)")
        big = head[:4] == b"RIFX"
        rf64 = head[:4] == b"RF64"
        order = "big" if big else "little"
        pos, fmt_seen = 12, False
        while pos + 8 <= size:
            fh.seek(pos)
            chunk = fh.read(8)
            cid, n = chunk[:4], int.from_bytes(chunk[4:8], order)
            if rf64 and n == 0xFFFFFFFF:
                return  # the true size is in the ds64 chunk, which scipy checks
            if cid == b"fmt ":
                if n < 16 or pos + 8 + 16 > size:
                    raise FormatError(f"{where}: not a readable WAV file (fmt chunk of {n} bytes, at least 16 needed)")
                f = fh.read(16)
                channels = int.from_bytes(f[2:4], order)
                rate = int.from_bytes(f[4:8], order)
                align = int.from_bytes(f[12:14], order)
                bits = int.from_bytes(f[14:16], order)
                if channels < 1 or rate < 1 or bits < 1 or align < 1:
                    raise FormatError(f"{where}: not a readable WAV file (fmt chunk says {channels} channels, "
                                      f"{rate} Hz, {bits} bits, block align {align}; each must be >= 1)")
                fmt_seen = True
            elif cid == b"data":
                if not fmt_seen:
                    raise FormatError(f"{where}: not a readable WAV file (data chunk before the fmt chunk)")
                if pos + 8 + n > size:
                    raise FormatError(f"{where}: not a readable WAV file (data chunk of {n} bytes at byte {pos}, "
                                      f"but the file ends at {size}: cut short or damaged)")
                return
            pos += 8 + n + (n & 1)
    raise FormatError(f"{where}: not a readable WAV file (no fmt and data chunk)")


def _bits(path: Path, data: np.ndarray) -> int:
    """Bits per sample from the fmt chunk (24-bit data comes back from scipy as int32)."""
    with path.open("rb") as fh:
        head = fh.read(4096)
    pos = 12
    while pos + 8 <= len(head):
        cid, size = head[pos:pos + 4], int.from_bytes(head[pos + 4:pos + 8], "little")
        if cid == b"fmt " and pos + 24 <= len(head):
            return int.from_bytes(head[pos + 22:pos + 24], "little")
        pos += 8 + size + (size & 1)
    return data.dtype.itemsize * 8
