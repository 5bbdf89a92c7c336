"""The thread budget of one analysis call (vibkit.dsp.threads): limits nest, the environment is read, results do
not depend on it."""

from __future__ import annotations

import numpy as np
import pytest

from vibkit.dsp.orders import order_spectrum
from vibkit.dsp.threads import limit_threads, max_threads
from vibkit.errors import ParameterError
from vibkit.testing import order_locked, runup_profile


def test_limits_nest_and_the_environment_is_read(monkeypatch) -> None:
    monkeypatch.delenv("VIBKIT_THREADS", raising=False)
    full = max_threads()
    assert full >= 1
    with limit_threads(3):
        assert max_threads() == min(3, 3)
        with limit_threads(1):
            assert max_threads() == 1
        with limit_threads(8):  # an inner block never raises the outer limit
            assert max_threads() == 3
    assert max_threads() == full
    monkeypatch.setenv("VIBKIT_THREADS", "2")
    assert max_threads() == 2
    monkeypatch.setenv("VIBKIT_THREADS", "two")
    with pytest.raises(ParameterError, match="VIBKIT_THREADS='two'"):
        max_threads()
    with pytest.raises(ParameterError, match="must be >= 1"):
        with limit_threads(0):
            pass


def test_an_order_spectrum_is_the_same_on_one_thread() -> None:
    # a whole-record block longer than 2**20 samples goes through the four-step transform, and the resampling
    # runs in several chunks: the two places that use threads
    sp = runup_profile(100.0, 300.0, 240.0)
    ch, _ = order_locked(sp, {20.0: 1.0}, fs=5000.0, noise_rms=0.1)
    many = order_spectrum(ch, sp, max_order=30.0)
    with limit_threads(1):
        one = order_spectrum(ch, sp, max_order=30.0)
    np.testing.assert_allclose(one.amplitude, many.amplitude, rtol=1e-12, atol=1e-12 * float(many.amplitude.max()))


def test_a_batch_runs_each_recording_on_one_thread(monkeypatch) -> None:
    import vibkit.batch as B

    seen = []
    monkeypatch.setattr(B, "_process_recording", lambda *a, **k: seen.append(max_threads()) or {"status": "ok"})
    assert B.process_recording("x.mcap", None, "x", ["info"], None, "fp") == {"status": "ok"}
    assert seen == [1] and max_threads() >= 1


def test_a_limit_holds_for_its_own_thread_only() -> None:
    import threading

    seen = {}

    def other() -> None:
        seen["other"] = max_threads()

    with limit_threads(1):
        th = threading.Thread(target=other)
        th.start()
        th.join()
        assert max_threads() == 1
    assert seen["other"] == max_threads()  # the other thread kept the default
