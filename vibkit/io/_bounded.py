"""A binary file whose reads never ask for more than the file holds.

``FileIO.read(n)`` / ``BufferedReader.read(n)`` allocate `n` bytes before reading, so a length
field damaged into 2**40 makes a parser allocate a terabyte before it finds the file is short.
Third-party parsers (npTDMS) get this file instead of a path: a read is clamped to the bytes left,
a seek before the start raises ``ValueError``.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

__all__ = ["BoundedFile"]


class BoundedFile(io.FileIO):
    """``open(path, "rb")`` with reads clamped to the bytes left before the end of the file."""

    def __init__(self, path: str | Path) -> None:
        super().__init__(os.fspath(path), "rb")
        self.size = os.fstat(self.fileno()).st_size

    def read(self, n: int | None = -1) -> bytes:
        left = max(0, self.size - self.tell())
        return super().read(left if n is None or n < 0 or n > left else n)

    def seek(self, offset: int, whence: int = 0) -> int:
        # past the end is allowed (a parser may look for the next segment there and find nothing);
        # before the start is not
        target = offset if whence == 0 else (self.tell() + offset if whence == 1 else self.size + offset)
        if target < 0:
            raise ValueError(f"seek to byte {target}, before the start of the file")
        return super().seek(target)
