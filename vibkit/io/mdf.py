"""ASAM MDF 3/4 (``.mf4``, ``.mdf``: Vector, ETAS, HBM, CAN loggers) via asammdf (extra ``vibkit[mdf]``).

Every numeric 1-D signal with uniform timestamps becomes a Channel: fs = 1/median(dt)
(snapped to an integer when within 1e-9), start time = first timestamp, unit from
``Signal.unit``. A signal whose steps deviate from the median by more than 1 % is an error naming
it (vibkit needs evenly sampled data; resample it in the logger's tool). Signals with fewer than
two samples, and text or array signals, are not channels: they are listed in
``Recording.metadata["mdf:skipped"]`` with a warning.
"""

from __future__ import annotations

import contextlib
import gc
import io
import json
import logging
import struct
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .. import units as _units
from ..errors import FormatError
from ..recording import Channel, Recording

__all__ = ["FORMAT", "read", "sniff"]

FORMAT = "mdf"


def sniff(head: bytes, path: Path) -> bool:
    """True for an MDF identification block (``MDF     `` or unfinalised ``UnFinMF ``)."""
    return head[:8] in (b"MDF     ", b"UnFinMF ")


def _asammdf():  # -> the asammdf module
    try:
        import asammdf
    except ImportError:
        raise FormatError("reading MDF needs asammdf: install vibkit[mdf] (pip install asammdf)") from None
    return asammdf


@contextlib.contextmanager
def _quiet_asammdf() -> Iterator[None]:
    """Mute what asammdf says about a damaged file on its own: "Exception ignored in __del__"
    tracebacks of a half-built object, ERROR log lines and block dumps printed on stdout (vibkit
    reports the failure as one FormatError)."""
    hook = sys.unraisablehook
    sys.unraisablehook = lambda unraisable: None
    log = logging.getLogger("asammdf")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    finally:
        sys.unraisablehook = hook
        log.setLevel(level)


# deflate (the DZ blocks of MDF 4.1+) expands at most about 1032-fold
_MAX_DEFLATE_RATIO = 1032


def _check_sizes(mdf: object, size: int, where: str) -> None:
    """Each channel group's record count x record size fits in the data blocks the file holds.

    Before asammdf allocates the samples: a cycle count damaged into 10**12 is an error, not a
    terabyte. A raw block is bounded by the file's size, a deflate (DZ) block by 1032x its
    compressed size.
    """
    for i, g in enumerate(getattr(mdf, "groups", [])):
        cg = g.channel_group
        record = int(getattr(cg, "samples_byte_nr", 0)) + int(getattr(cg, "invalidation_bytes_nr", 0))
        claimed = int(getattr(cg, "cycles_nr", 0)) * record
        if claimed <= size:
            continue
        held = 0
        for b in getattr(g, "data_blocks", None) or []:
            comp = int(getattr(b, "compressed_size", size))
            orig = int(getattr(b, "original_size", comp))
            held += min(orig, size if orig == comp else _MAX_DEFLATE_RATIO * comp)
        if claimed > held:
            raise FormatError(f"{where}: not a readable MDF file (channel group {i} claims {cg.cycles_nr} records of "
                              f"{record} bytes, its data blocks hold at most {held} bytes: damaged)")


def read(path: str | Path) -> Recording:
    """Read every uniformly sampled numeric signal of an MDF file.

    Parameters
    ----------
    path : str or Path
        ``.mf4`` / ``.mdf`` file.

    Returns
    -------
    Recording
        One channel per signal (physical values as asammdf converts them), named as in the file;
        a name that occurs in several channel groups gets `` (group N)``. Metadata
        ``mdf:group``, ``mdf:comment``; recording ``start_time`` (ISO 8601).

    Raises
    ------
    FormatError
        asammdf missing, an unreadable file, a non-uniformly sampled signal, or no signals.
    """
    asammdf = _asammdf()
    path = Path(path)
    where = str(path)
    # what asammdf raises on a damaged file: OverflowError and IndexError for counts and offsets
    # beyond what it checks, MdfException for inconsistent blocks
    errors = (ValueError, OSError, EOFError, KeyError, IndexError, TypeError, OverflowError, ZeroDivisionError,
              struct.error, asammdf.blocks.utils.MdfException)
    failure = ""
    with _quiet_asammdf():
        try:
            mdf = asammdf.MDF(path)
            try:
                _check_sizes(mdf, path.stat().st_size, where)
                signals = list(mdf.iter_channels(skip_master=True))
                start = mdf.start_time
            finally:
                mdf.close()
        except errors as exc:
            failure = f"{type(exc).__name__}: {exc}"[:300]
        if failure:  # collect the half-built MDF object now, while its destructor's noise is muted
            gc.collect()
    if failure:
        raise FormatError(f"{where}: not a readable MDF file ({failure})")
    counts: dict[str, int] = {}
    for s in signals:
        counts[s.name] = counts.get(s.name, 0) + 1
    chans, skipped = [], []
    for s in signals:
        group = int(getattr(s, "group_index", -1))
        name = s.name if counts[s.name] == 1 else f"{s.name} (group {group})"
        samples = np.asarray(s.samples)
        ts = np.asarray(s.timestamps, dtype=np.float64)
        if samples.ndim != 1 or samples.dtype.kind not in "iuf":
            skipped.append({"name": name, "reason": f"{samples.dtype} samples of shape {samples.shape[1:]}"})
            continue
        if samples.size < 2:
            skipped.append({"name": name, "reason": f"{samples.size} sample(s)"})
            continue
        dt = np.diff(ts)
        med = float(np.median(dt))
        if not med > 0:
            raise FormatError(f"{where}: signal {name!r} has non-increasing timestamps")
        dev = float(np.max(np.abs(dt - med))) / med
        if dev > 0.01:
            k = int(np.argmax(np.abs(dt - med)))
            raise FormatError(f"{where}: signal {name!r} is not uniformly sampled (step {dt[k]:.6g} s at "
                              f"t={ts[k]:.6g} s vs median {med:.6g} s, {dev:.1%} > 1 %)")
        fs = 1.0 / med
        if not np.isfinite(fs):
            raise FormatError(f"{where}: signal {name!r} has a time step of {med!r} s (no finite sample rate)")
        if abs(fs - round(fs)) <= 1e-9 * fs:
            fs = float(round(fs))
        if samples.dtype.kind == "f":
            bad = int(np.count_nonzero(~np.isfinite(samples)))
            if bad:
                warnings.warn(f"{where}: channel {name!r} holds {bad} NaN/inf samples (kept)", UserWarning, stacklevel=2)
        unit_text = (s.unit or "").strip()
        if unit_text:
            unit = _units.canonical(unit_text, source=f"{path.name} signal {name!r}")
        else:
            warnings.warn(f"{where}: signal {name!r} has no unit: unit '1'", UserWarning, stacklevel=2)
            unit = "1"
        meta = {"mdf:group": str(group), "mdf:channel_index": str(getattr(s, "channel_index", "")),
                "mdf:name": s.name, "mdf:comment": str(s.comment or "")}
        chans.append(Channel(name, np.ascontiguousarray(samples), fs, unit,
                             role=_units.role_for_unit(unit), start_time=float(ts[0]), metadata=meta))  # type: ignore[arg-type]
    if skipped:
        warnings.warn(f"{where}: {len(skipped)} signal(s) are not channels: "
                      + ", ".join(f"{d['name']} ({d['reason']})" for d in skipped), UserWarning, stacklevel=2)
    if not chans:
        raise FormatError(f"{where}: no uniformly sampled numeric signal")
    meta_rec: dict[str, object] = {}
    if start is not None:
        meta_rec["start_time"] = start.isoformat()
    if skipped:
        meta_rec["mdf:skipped"] = json.dumps(skipped)
    return Recording(tuple(chans), meta_rec)
