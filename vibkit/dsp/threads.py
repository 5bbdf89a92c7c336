"""How many threads one analysis call may use (order tracking's resampling chunks and its long transforms).

Default: every core (``os.cpu_count()``), or ``VIBKIT_THREADS`` from the environment. A batch runs many
recordings side by side, one per dask worker thread, so it runs each recording's analyses under
``limit_threads(1)``: N workers on N cores then use N threads, not N x N. The results do not depend on the
number of threads (tested in tests/dsp/test_dsp_orders.py).
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterator

from ..errors import ParameterError

__all__ = ["limit_threads", "max_threads"]

_LOCAL = threading.local()  # per calling thread: a dask worker runs several recordings side by side in threads


def max_threads() -> int:
    """Threads an analysis may use now: the innermost ``limit_threads``, else ``VIBKIT_THREADS``, else the cores."""
    limit = getattr(_LOCAL, "limit", None)
    if limit is not None:
        return int(limit)
    env = os.environ.get("VIBKIT_THREADS", "").strip()
    if env:
        try:
            n = int(env)
        except ValueError:
            raise ParameterError(f"VIBKIT_THREADS={env!r} must be a whole number >= 1") from None
        if n < 1:
            raise ParameterError(f"VIBKIT_THREADS={env!r} must be a whole number >= 1")
        return n
    return os.cpu_count() or 1


@contextlib.contextmanager
def limit_threads(n: int) -> Iterator[None]:
    """Within the block, analyses called from this thread use at most `n` threads (an inner block never raises
    an outer limit; other threads keep their own)."""
    if int(n) < 1:
        raise ParameterError(f"limit_threads({n!r}): must be >= 1")
    old = getattr(_LOCAL, "limit", None)
    _LOCAL.limit = int(n) if old is None else min(old, int(n))
    try:
        yield
    finally:
        _LOCAL.limit = old
