"""Atomic output: write to a temp file beside the target, then rename over it.

An interrupted write leaves no half file behind, and an existing output is never replaced unless
the caller says so (``overwrite=True``, the CLI's ``--force``).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from ..errors import ParameterError

__all__ = ["atomic_output", "atomic_write_bytes", "check_output"]


def check_output(path: Path, *, overwrite: bool, sources: tuple[Path, ...] = ()) -> None:
    """Refuse an output that exists (unless `overwrite`) or that is one of the `sources`."""
    for src in sources:
        with contextlib.suppress(OSError):
            if path.resolve() == Path(src).resolve():
                raise ParameterError(f"{path}: output would overwrite its source file")
    if path.exists() and not overwrite:
        raise ParameterError(f"{path}: output exists; use --force to overwrite")


@contextlib.contextmanager
def atomic_output(path: str | Path, *, overwrite: bool = False,
                  sources: tuple[Path, ...] = ()) -> Iterator[BinaryIO]:
    """Open a temp file beside `path` for binary writing; rename it to `path` on success."""
    path = Path(path)
    check_output(path, overwrite=overwrite, sources=sources)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:  # from here on an interrupt (Ctrl-C) or an error removes the temp file
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; an output gets the usual permissions
        with os.fdopen(fd, "wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | Path, data: bytes, *, overwrite: bool = False) -> Path:
    with atomic_output(path, overwrite=overwrite) as fh:
        fh.write(data)
    return Path(path)
