"""Loaders, writers and the MCAP store: the only code in vibkit that touches files.

Each format is one module with ``FORMAT`` (its ``--format`` name), ``sniff(head, path) -> bool``
(detection by content, not only by extension) and ``read(path, **options) -> Recording``; writers
add ``write(recording, path, *, overwrite=False)``. :func:`load` picks the loader.
"""

from __future__ import annotations

import hashlib
import importlib
import re
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any

from ..errors import FormatError, ParameterError, nearest
from ..recording import Recording

__all__ = ["FORMATS", "detect_format", "file_sha256", "load", "loader", "safe_name", "safe_names"]

# --format name -> module (import is lazy so optional extras stay optional)
FORMATS: dict[str, str] = {
    "mcap": "vibkit.io.store",
    "sie": "vibkit.io.sie",
    "uff": "vibkit.io.uff",
    "rpc3": "vibkit.io.rpc3",
    "edaq-csv": "vibkit.io.delimited",
    "csv": "vibkit.io.delimited",
    "wav": "vibkit.io.wav",
    "tdms": "vibkit.io.tdms",
    "mdf": "vibkit.io.mdf",
}
# sniff order: the most specific signatures first, generic text last
_SNIFF_ORDER = ("mcap", "sie", "rpc3", "uff", "wav", "tdms", "mdf", "edaq-csv", "csv")
# a module serving two format names has one sniff function per name
_SNIFF_FUNC = {"edaq-csv": "sniff_edaq"}
_HEAD_BYTES = 64 * 1024


def loader(fmt: str) -> ModuleType:
    """The module that reads `fmt`."""
    if fmt not in FORMATS:
        raise ParameterError(f"--format {fmt!r} is not known{nearest(fmt, FORMATS)}; known: {', '.join(FORMATS)}")
    return importlib.import_module(FORMATS[fmt])


def _head(path: Path) -> bytes:
    try:
        with path.open("rb") as fh:
            return fh.read(_HEAD_BYTES)
    except FileNotFoundError:
        raise FormatError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise FormatError(f"{path}: is a directory, not a recording file") from None


def detect_format(path: str | Path) -> str:
    """Format of `path` judged by its content (the extension only breaks ties between text formats)."""
    path = Path(path)
    head = _head(path)
    if not head:
        raise FormatError(f"{path}: file is empty")
    for fmt in _SNIFF_ORDER:
        try:
            mod = loader(fmt)
        except ImportError:
            continue
        if getattr(mod, _SNIFF_FUNC.get(fmt, "sniff"))(head, path):
            return fmt
    raise FormatError(f"{path}: unknown format (not SIE, RPC III, UFF58, WAV, TDMS, MDF4, MCAP or delimited text)")


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")


def safe_name(name: str) -> str:
    """`name` with what a file may not put into a channel name replaced by ``_``.

    Control characters (a terminal escape, a newline that would split a one-line message) and
    bidirectional overrides become ``_``; a path component ``..`` or ``.`` becomes ``_`` and a
    leading ``/`` is dropped, so a name can never lead a figure or JSON written under it out of
    its folder. Any other name, ``/`` inside it included (TDMS ``group/channel``), is kept.
    """
    out = _CONTROL.sub("_", name)
    parts = re.split(r"([/\\])", out)
    out = "".join("_" if p in ("..", ".") else p for p in parts).lstrip("/\\")
    return out or "_"


def safe_names(rec: Recording, path: Path) -> Recording:
    """`rec` with every channel name passed through :func:`safe_name` (a warning names each change)."""
    if all(safe_name(ch.name) == ch.name for ch in rec.channels):
        return rec
    taken = {ch.name for ch in rec.channels}
    chans = []
    for ch in rec.channels:
        new = safe_name(ch.name)
        if new != ch.name:
            base, k = new, 2
            while new in taken:
                new, k = f"{base}_{k}", k + 1
            taken.add(new)
            warnings.warn(f"{path.name}: channel name {ch.name!r} holds control characters or path components; "
                          f"read as {new!r}", UserWarning, stacklevel=3)
            ch = ch.replace(name=new)
        chans.append(ch)
    return Recording(tuple(chans), rec.metadata)


def load(path: str | Path, *, format: str = "auto", **options: Any) -> Recording:
    """Read any supported file into a :class:`Recording`.

    The recording's metadata gets ``source_file``, ``source_sha256`` and ``source_format``
    (an MCAP file keeps the ones of the vendor file it was ingested from), and ``opened_file``, the
    name of the file read here (what error messages name: :attr:`Recording.source_name`).
    """
    path = Path(path)
    fmt = detect_format(path) if format == "auto" else format
    mod = loader(fmt)
    reader = getattr(mod, "read_edaq" if fmt == "edaq-csv" else "read")
    rec: Recording = reader(path, **options)
    rec = safe_names(rec, path)
    if fmt != "mcap":
        rec = rec.with_metadata(source_file=path.name, source_sha256=file_sha256(path), source_format=fmt)
    return rec.with_metadata(opened_file=path.name)
