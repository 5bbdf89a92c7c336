"""Measured transfer-path corrections of the model's output (the ``[[transfer]]`` tables of a config).

A model's modal transfer paths are never exactly those of the test article: anti-resonances sit
elsewhere, a mode's peak is lower, the sensor sees a path the model lacks. A test engineer
calibrates them on a reference run the model should explain (vibkit.compare.transfer estimates
the curve). Here the curve is applied: the simulated channel is split by superposition into the
response to the rail irregularity through the modes the curve was measured with (simulated alone
with every deterministic excitation off and only those [[modes]], same seed, so the same rail
profile) and the rest (the lines, and the rail response through modes added since); the rail part
is filtered by the curve, a zero-phase linear-phase FIR made from ``gain_db`` by frequency
sampling; the rail response through modes added since the calibration is left as the model
makes it (the curve's detail belongs to the known modes' anti-resonances, and its level where the
measurement is sensor noise would amplify a new mode's mass-line tail by 30-40 dB)::

    y = (y_total - y_rail_known) + h_curve * y_rail_known

For the linear contact law the split is exact; with the Hertz law (contact loss) the rail part
interacts with the polygon and the split is a first-order approximation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ..config import ConfigError, ModelConfig, TransferSpec
from ..recording import Recording

__all__ = ["apply_transfer", "check_transfer", "fir_from_curve", "rail_only"]


def rail_only(config: ModelConfig, modes: Sequence[str] | None = None) -> ModelConfig:
    """`config` with every deterministic excitation off: only the rail irregularity drives the model.

    `modes`: keep only the [[modes]] of these names (the paths a transfer curve was measured through);
    None keeps every mode, an empty sequence none.
    """
    if modes is not None:
        keep = set(modes)
        config = config.replace(modes=tuple(m for m in config.modes if m.name in keep))
    return config.replace(transfer=()).with_excitations(
        polygon_orders=(), polygon_amplitudes_mm=None, polygon_phases_rad=None, mesh_harmonics=(), mesh_amplitudes=None,
        pinion_orders=(), pinion_amplitudes=None, eccentricity=(), torque_ripple_harmonics=(),
        torque_ripple_fractions=None)


def check_transfer(config: ModelConfig) -> None:
    """Every ``[[transfer]]`` must name a response channel, and the rail must be on for a rail path."""
    resp = set(config.channels.response)
    where = config.source or "config"
    for t in config.transfer:
        if t.channel not in resp:
            raise ConfigError(f"{where} [[transfer]] names channel {t.channel!r}, which is not in [channels] response "
                              f"({', '.join(config.channels.response) or 'empty'})")
        if t.path == "rail" and not config.excitations.rail_irregularity:
            raise ConfigError(f"{where} [[transfer]] {t.channel!r} corrects the rail path, but [excitations] "
                              "rail_irregularity is false")


def fir_from_curve(freq_hz: Sequence[float], gain_db: Sequence[float], fs: float) -> NDArray[np.float64]:
    """Zero-phase FIR (odd length, centred) whose amplitude response follows the curve.

    Frequency sampling on a grid sixteen times finer than the curve's own spacing, Hann-windowed;
    the curve is held flat beyond its ends.
    """
    f = np.asarray(freq_hz, float)
    g = np.asarray(gain_db, float)
    step = float(np.min(np.diff(f))) if f.size > 1 else fs / 64
    nfft = int(2 ** math.ceil(math.log2(max(64.0, 16.0 * fs / max(step, 1e-6)))))
    nfft = min(nfft, 1 << 16)
    grid = np.fft.rfftfreq(nfft, 1.0 / fs)
    amp = 10.0 ** (np.interp(grid, f, g) / 20.0)
    h = np.fft.irfft(amp, nfft)
    h = np.roll(h, nfft // 2)[1:]  # centred at index nfft//2 - 1 of an odd-length kernel
    return h * np.hanning(h.size + 2)[1:-1]


def _filter(x: NDArray, h: NDArray) -> NDArray[np.float64]:
    from scipy.signal import oaconvolve

    return oaconvolve(np.asarray(x, np.float64), h, mode="same")


def apply_transfer(transfer: Sequence[TransferSpec], total: Recording, rail: Recording) -> Recording:
    """`total` with the rail-excited part of each corrected channel filtered by its curve (see the module doc).

    `rail` is the rail-only run through the modes the curves were measured with; the rail response
    through modes added since stays in ``total - rail`` as the model makes it (its level is the added
    mode's own participation, which the diagnosis fits).
    """
    by_name = {t.channel: t for t in transfer}
    out = []
    for ch in total.channels:
        t = by_name.get(ch.name)
        if t is None:
            out.append(ch)
            continue
        r = rail[ch.name].values.astype(np.float64)
        if r.shape != ch.values.shape:
            raise ConfigError(f"[[transfer]] {ch.name!r}: the rail-only simulation has {r.size} samples, "
                              f"the full one {ch.values.size}")
        y = ch.values.astype(np.float64) - r + _filter(r, fir_from_curve(t.freq_hz, t.gain_db, ch.fs))
        out.append(ch.with_values(y.astype(ch.values.dtype, copy=False)))
    return total.with_channels(out)
