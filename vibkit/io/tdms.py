"""NI TDMS (LabVIEW, NI DAQ test rigs) via npTDMS (optional extra ``vibkit[tdms]``).

Every waveform channel (one with a ``wf_increment`` property) becomes a Channel: fs =
1/``wf_increment``, start time ``wf_start_offset``, unit from ``unit_string``; named ``channel``
when the name is unique in the file, else ``group/channel``. Properties are kept as strings in
``metadata["tdms:<property>"]``; the first ``wf_start_time`` gives ``Recording.metadata["start_time"]``.
"""

from __future__ import annotations

import contextlib
import logging
import math
import struct
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .. import units as _units
from ..errors import FormatError
from ..recording import Channel, Recording
from ._bounded import BoundedFile

__all__ = ["FORMAT", "read", "sniff"]

FORMAT = "tdms"


def sniff(head: bytes, path: Path) -> bool:
    """True for a TDMS segment lead-in (``TDSm``)."""
    return head[:4] == b"TDSm"


def _nptdms():  # -> the nptdms module
    try:
        import nptdms
    except ImportError:
        raise FormatError("reading TDMS needs npTDMS: install vibkit[tdms] (pip install npTDMS)") from None
    return nptdms


def _iso(value: object) -> str:
    if isinstance(value, np.datetime64):
        return str(np.datetime_as_string(value, unit="us"))
    return str(value)


class _Collect(logging.Handler):
    def __init__(self, into: list[str]) -> None:
        super().__init__(logging.WARNING)
        self.into = into

    def emit(self, record: logging.LogRecord) -> None:
        self.into.append(record.getMessage())


@contextlib.contextmanager
def _nptdms_log() -> Iterator[list[str]]:
    """npTDMS's own warnings (a cut last segment...) collected instead of logged line by line."""
    said: list[str] = []
    handler = _Collect(said)
    # npTDMS gives each of its module loggers a handler of its own: swap them all for the collector
    logs = [logging.getLogger(n) for n in list(logging.root.manager.loggerDict) if n.split(".")[0] == "nptdms"]
    saved = [(log, log.handlers, log.propagate) for log in logs]
    for log in logs:
        log.handlers = [handler]
        log.propagate = False
    try:
        yield said
    finally:
        for log, handlers, propagate in saved:
            log.handlers = handlers
            log.propagate = propagate


def read(path: str | Path) -> Recording:
    """Read every waveform channel of a TDMS file.

    Parameters
    ----------
    path : str or Path
        ``.tdms`` file (a ``.tdms_index`` beside it is not needed and not read).

    Returns
    -------
    Recording
        One channel per TDMS channel, samples in the stored dtype (scaled by npTDMS when the
        file carries DAQmx/NI scaling).

    Raises
    ------
    FormatError
        npTDMS missing, an unreadable file, a channel without ``wf_increment`` (not a waveform),
        or no channels.
    """
    nptdms = _nptdms()
    path = Path(path)
    where = str(path)
    try:
        fh = BoundedFile(path)
    except OSError as exc:
        raise FormatError(f"{where}: cannot be opened ({exc.strerror})") from None
    with fh, _nptdms_log() as said:
        try:
            # metadata first: the channel lengths the segments claim are checked against the file's
            # size before npTDMS allocates them (TDMS stores samples uncompressed)
            f = nptdms.TdmsFile.open(fh)
            entries = [(g, c) for g in f.groups() for c in g.channels()]
            claimed = sum(len(c) * (c.dtype.itemsize if c.dtype is not None and c.dtype.kind in "iuf" else 1)
                          for _, c in entries)
            if claimed > fh.size:
                raise FormatError(f"{where}: not a readable TDMS file (its segments claim {claimed} bytes of samples, "
                                  f"the file holds {fh.size}: damaged)")
            data_of = {(g.name, c.name): np.asarray(c[:]) for g, c in entries}
        # struct.error: a cut segment; NotImplementedError: a damaged data type code; OverflowError,
        # IndexError, TypeError: counts and offsets damaged beyond what npTDMS checks
        except (ValueError, OSError, EOFError, KeyError, IndexError, TypeError, OverflowError, struct.error,
                NotImplementedError) as exc:
            raise FormatError(f"{where}: not a readable TDMS file ({type(exc).__name__}: {exc})") from None
    if not entries:
        raise FormatError(f"{where}: TDMS file holds no channels")
    if said:  # npTDMS read a cut or inconsistent segment as far as it could: one warning, not its log lines
        warnings.warn(f"{where}: npTDMS: {said[0]}" + (f" (and {len(said) - 1} more)" if len(said) > 1 else ""),
                      UserWarning, stacklevel=2)
    counts: dict[str, int] = {}
    for _, c in entries:
        counts[c.name] = counts.get(c.name, 0) + 1
    chans = []
    start_iso = None
    for g, c in entries:
        full = f"{g.name}/{c.name}"
        props = dict(c.properties)
        inc = props.get("wf_increment")
        if inc is None:
            raise FormatError(f"{where}: channel {full!r} has no wf_increment property (not a waveform); "
                              "vibkit needs evenly sampled channels")
        inc = float(inc)
        if not (math.isfinite(inc) and inc > 0 and math.isfinite(1.0 / inc)):
            raise FormatError(f"{where}: channel {full!r}: wf_increment={inc!r} must be > 0")
        name = c.name if counts[c.name] == 1 else full
        data = data_of[(g.name, c.name)]
        if data.dtype.kind not in "iuf":
            raise FormatError(f"{where}: channel {full!r} holds {data.dtype} data, not numbers")
        if data.dtype.kind == "f":
            bad = int(np.count_nonzero(~np.isfinite(data)))
            if bad:
                warnings.warn(f"{where}: channel {name!r} holds {bad} NaN/inf samples (kept)", UserWarning, stacklevel=2)
        unit_text = str(props.get("unit_string", "")).strip()
        if unit_text:
            unit = _units.canonical(unit_text, source=f"{path.name} channel {full!r}")
        else:
            warnings.warn(f"{where}: channel {full!r} has no unit_string: unit '1'", UserWarning, stacklevel=2)
            unit = "1"
        fs = 1.0 / inc
        if abs(fs - round(fs)) <= 1e-9 * fs:
            fs = float(round(fs))
        meta = {f"tdms:{k}": _iso(v) for k, v in props.items()}
        meta["tdms:group"] = g.name
        meta["tdms:channel"] = c.name
        if start_iso is None and "wf_start_time" in props:
            start_iso = _iso(props["wf_start_time"])
        chans.append(Channel(name, data, fs, unit, role=_units.role_for_unit(unit),  # type: ignore[arg-type]
                             start_time=float(props.get("wf_start_offset", 0.0)), metadata=meta))
    meta_rec: dict[str, object] = {f"tdms:{k}": _iso(v) for k, v in f.properties.items()}
    if start_iso:
        meta_rec["start_time"] = start_iso
    return Recording(tuple(chans), meta_rec)
