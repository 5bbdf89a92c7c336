"""How many threads one analysis call may use (order tracking's resampling chunks and its long transforms).

Default: every core (``os.cpu_count()``), or ``VIBKIT_THREADS`` from the environment. A batch runs many
recordings side by side, one per dask worker thread, so it runs each recording's analyses under
``limit_threads(1)``: N workers on N cores then use N threads, not N x N. The results do not depend on the
number of threads (tested in tests/dsp/test_dsp_orders.py).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from ..errors import ParameterError

__all__ = ["limit_threads", "max_threads"]

_LIMIT: int | None = None


def max_threads() -> int:
    """Threads an analysis may use now: the innermost ``limit_threads``, else ``VIBKIT_THREADS``, else the cores."""
    if _LIMIT is not None:
        return _LIMIT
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
    """Within the block, analyses use at most `n` threads (process-wide: every thread of the process sees it)."""
    global _LIMIT
    if int(n) < 1:
        raise ParameterError(f"limit_threads({n!r}): must be >= 1")
    old, _LIMIT = _LIMIT, int(n) if _LIMIT is None else min(_LIMIT, int(n))
    try:
        yield
    finally:
        _LIMIT = old
