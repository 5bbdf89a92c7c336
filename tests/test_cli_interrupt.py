"""Ctrl-C during any verb: exit 130, one line on stderr, no partial output (issue 18 item 2)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vibkit.cli import _caused_by_interrupt, main
from vibkit.errors import FormatError

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "recordings" / "demo_linetest"


def _numba_style_interrupt() -> SystemError:
    """What a Ctrl-C inside a numba function looks like when it reaches Python."""
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise SystemError("<numba.core.registry.CPUDispatcher object> returned a result with an exception set") from ki
    except SystemError as exc:
        return exc


@pytest.mark.parametrize("make", [
    _numba_style_interrupt,
    lambda: SystemError("<built-in function f> returned a result with an exception set: KeyboardInterrupt"),
    lambda: FormatError("x.uff: dataset 0 cannot be read"),
])
def test_interrupt_is_recognised_however_it_is_wrapped(make) -> None:
    exc = make()
    if isinstance(exc, FormatError):
        exc.__context__ = KeyboardInterrupt()  # a library turned the interrupt into an error of its own
    assert _caused_by_interrupt(exc)
    assert not _caused_by_interrupt(SystemError("unrelated"))
    assert not _caused_by_interrupt(FormatError("x.uff: bad"))


@pytest.mark.parametrize("exc", [_numba_style_interrupt(), KeyboardInterrupt()])
def test_interrupted_verb_exits_130_with_one_line(exc: BaseException, monkeypatch: pytest.MonkeyPatch,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """Before: the SystemError from numba printed a traceback (exit 1)."""
    from vibkit.cli import info

    def interrupted(args: object) -> int:
        raise exc

    monkeypatch.setattr(info, "run", interrupted)
    assert main(["info", str(DEMO.with_suffix(".mcap"))]) == 130
    out, err = capsys.readouterr()
    assert out == "" and err == "vibkit info: interrupted\n"


def _interrupt_after(argv: list[str], delay_s: float, cwd: Path) -> tuple[int, str]:
    """Run ``vibkit ARGV`` in a subprocess, send SIGINT after `delay_s`; (exit code, stderr)."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    p = subprocess.Popen([sys.executable, "-c", "from vibkit.cli import _entry; _entry()", *argv], cwd=cwd,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    time.sleep(delay_s)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    return p.returncode, err


@pytest.mark.parametrize(("verb", "delay_s"), [("report", 2.0), ("report", 5.0), ("demo", 4.0)])
def test_ctrl_c_in_a_subprocess_leaves_no_file(tmp_path: Path, verb: str, delay_s: float) -> None:
    """SIGINT mid-run (imports, loading, diagnose or the report, as the delay falls): exit 130, one
    line, and the output folder as it was (the demo's ingested MCAP removed, its folder too)."""
    out = tmp_path / "out"
    out.mkdir()
    if verb == "report":
        argv = ["report", str(DEMO.with_suffix(".mcap")), "--config", str(DEMO.with_suffix(".toml")),
                "-o", str(out / "r.html")]
    else:
        argv = ["demo", "--out", str(out / "demo")]
    rc, err = _interrupt_after(argv, delay_s, tmp_path)
    if rc == 0:  # pragma: no cover - the verb finished before the signal (a very fast machine)
        pytest.skip(f"{verb} finished within {delay_s} s")
    assert rc == 130, err
    assert err.splitlines() in ([f"vibkit {verb}: interrupted"], ["vibkit: interrupted"]), err
    assert list(out.rglob("*")) == []
