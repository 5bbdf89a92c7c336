"""Transfer-path calibration on a reference run: the model's rail-excited broadband, corrected per channel.

The built-in model's broadband (the response to the rail irregularity through the housing and
wheelset modes) can be 10-30 dB off the test article's and shaped differently (an anti-resonance
deeper or elsewhere). :func:`vibkit.compare.compare` absorbs a smooth part of that, but not what is
narrower than its smoothing window; a well-damped mode the model lacks is hidden in exactly that
error. A test engineer removes it the way a rig is calibrated: on a reference run that the model
should explain (a control run of the same vehicle and sensors, without the suspected effect), the
ratio of the measured broadband to the model's rail-excited broadband is taken per channel and
frequency, and the model's rail path is corrected by it (a ``[[transfer]]`` table per channel,
applied by vibkit.model.transfer). Whatever the reference run does not hold then stands out.

Estimator (per channel): Hann frames of `frame_s`; in each frame a running median over
``+-half_width_hz`` removes the lines from the measurement and from the two simulations (full and
rail-only, same seed); the frames are averaged; ``gain_db = 10 log10(P_meas / P_rail)``. Where the
model's own lines stand above its rail part (``P_full > 2 P_rail`` after the median: the lines are
too dense or too smeared for the median), the curve is interpolated from its neighbours, so that no
line of the reference is mistaken for transfer. The medians of the two sides share the same
chi-square bias, which cancels in the ratio.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ..config import ModelConfig, TransferSpec
from ..dsp.speed import SpeedReference
from ..errors import ParameterError
from ..recording import Recording
from . import _kernels as K

__all__ = ["calibrate_transfer", "estimate_transfer", "with_reference"]

log = logging.getLogger(__name__)

LINE_DOMINATED = 2.0  # full/rail power ratio above which a frequency's reference level is the model's lines


def _line_free_psd(x: NDArray, fs: float, nperseg: int, half: int, keep: NDArray[np.bool_]) -> NDArray[np.float64]:
    p, _ = K.frame_psd(x, fs, nperseg, nperseg // 2)
    p = p[: keep.size][keep[: p.shape[0]]]
    if not p.shape[0]:
        return np.full(nperseg // 2 + 1, np.nan)
    return ndimage.median_filter(p.astype(np.float64), size=(1, 2 * half + 1), mode="nearest").mean(axis=0)


def estimate_transfer(rec: Recording, config: ModelConfig, *, speed: SpeedReference | None = None,
                      frame_s: float = 0.2, half_width_hz: float = 20.0, f_min_hz: float = 20.0,
                      seed: int = 0) -> tuple[TransferSpec, ...]:
    """Rail-path corrections of every response channel of `config`, measured on the reference run `rec`.

    Parameters
    ----------
    rec : Recording
        A run the model should explain (same vehicle, sensors and channel names as the runs to diagnose).
    config : ModelConfig
        The model; its own ``[[transfer]]`` tables, if any, are ignored (the curve is of the raw model).
    speed : SpeedReference, optional
        Wheel speed of `rec` (default :func:`vibkit.compare.overlay.speed_of`).
    frame_s : float
        Frame length in s; the curve's resolution is ``1/frame_s``.
    half_width_hz : float
        Half-width of the running median that removes lines (a line narrower than it is ignored).
    f_min_hz : float
        Below it (and above 0.45 fs) the curve is held at its nearest estimated value.

    Returns
    -------
    tuple of TransferSpec
        One per response channel, ``path="rail"``, ``reference`` the recording's source file.

    Raises
    ------
    ParameterError
        The rail irregularity is off in `config` (no broadband path to calibrate); the recording is
        shorter than two frames; a channel whose model is line-dominated at every frequency.
    """
    from ..model.transfer import rail_only
    from .overlay import _frame_speeds, frame_len, response_channels, simulate_like, speed_of

    src = rec.source_name or "reference recording"
    if not config.excitations.rail_irregularity:
        raise ParameterError(f"{src}: [excitations] rail_irregularity is false in the config, so the model has no "
                             "rail path to calibrate")
    if not (frame_s > 0 and half_width_hz > 0):
        raise ParameterError(f"{frame_s=} and {half_width_hz=} must be > 0")
    base = config.replace(transfer=())
    names = response_channels(rec, base)
    if speed is None:
        speed = speed_of(rec, base)
    full = simulate_like(base, rec, speed=speed, seed=seed)
    rail = simulate_like(rail_only(base), rec, speed=speed, seed=seed)
    out = []
    for n in names:
        ch = rec[n]
        nper = frame_len(ch.fs, frame_s)
        if ch.n_samples < 2 * nper:
            raise ParameterError(f"{src}: channel {n!r} lasts {ch.duration:.2f} s, shorter than two {frame_s} s frames")
        freqs = np.fft.rfftfreq(nper, 1.0 / ch.fs)
        half = max(2, round(half_width_hz / (freqs[1] - freqs[0])))
        keep = np.isfinite(_frame_speeds(ch, speed, nper))
        if not keep.any():
            raise ParameterError(f"{src}: channel {n!r}: no frame lies within the speed reference's valid span")
        pm = _line_free_psd(ch.values, ch.fs, nper, half, keep)
        pt = _line_free_psd(full[n].values, ch.fs, nper, half, keep)
        pr = _line_free_psd(rail[n].values, ch.fs, nper, half, keep)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = 10 * np.log10(pm) - 10 * np.log10(pr)
            good = np.isfinite(d) & (pr > 0) & (pt <= LINE_DOMINATED * pr)
        good &= (freqs >= f_min_hz) & (freqs <= 0.45 * ch.fs)
        if good.sum() < 2:
            raise ParameterError(f"{src}: channel {n!r}: the model's lines stand above its rail-excited broadband at "
                                 "every frequency, so the rail path cannot be calibrated on this run")
        gain = np.interp(freqs, freqs[good], d[good])  # held flat beyond the estimated band
        frac = 1.0 - good.sum() / max(1, ((freqs >= f_min_hz) & (freqs <= 0.45 * ch.fs)).sum())
        if frac > 0.25:
            log.warning("%s: channel %s: %.0f %% of the band is line-dominated in the model; the curve is "
                        "interpolated there", src, n, 100 * frac)
        out.append(TransferSpec(n, tuple(np.round(freqs, 4).tolist()), tuple(np.round(gain, 2).tolist()),
                                "rail", src, tuple(m.name for m in base.modes)))
    return tuple(out)


def calibrate_transfer(references: Recording | Sequence[Recording], config: ModelConfig,
                       **options: Any) -> ModelConfig:
    """`config` with its rail paths calibrated on the reference run(s) (curves averaged in dB over runs)."""
    refs = [references] if isinstance(references, Recording) else list(references)
    if not refs:
        raise ParameterError("calibrate_transfer needs at least one reference recording")
    per_run = [estimate_transfer(r, config, **options) for r in refs]
    if len(per_run) == 1:
        return config.replace(transfer=per_run[0])
    specs = []
    for i, first in enumerate(per_run[0]):
        f = np.asarray(first.freq_hz)
        g = np.mean([np.interp(f, run[i].freq_hz, run[i].gain_db) for run in per_run], axis=0)
        specs.append(TransferSpec(first.channel, first.freq_hz, tuple(np.round(g, 2).tolist()), "rail",
                                  ", ".join(run[i].reference for run in per_run), first.modes))
    return config.replace(transfer=tuple(specs))


def with_reference(config: ModelConfig, references: Recording | Sequence[Recording], *,
                   reference_config: ModelConfig | None = None, like: Recording | None = None) -> ModelConfig:
    """`config` with its rail paths calibrated on the reference run(s), ready to compare or diagnose.

    The curves are estimated with `reference_config` (the reference run's own model, default
    `config`; its response channels must include those of `config`) and correct the paths through
    `config`'s known modes (a mode added later is not corrected). With `like` (the run to compare),
    every reference must share its drivetrain and sample rates (:func:`check_recordings`), or the
    curve would not cover the band compared.
    """
    import dataclasses

    from .overlay import check_recordings

    refs = [references] if isinstance(references, Recording) else list(references)
    rcfg = reference_config if reference_config is not None else config
    missing = [ch for ch in config.channels.response if ch not in rcfg.channels.response]
    if missing:
        where = f"reference config {rcfg.source}" if rcfg.source else "the reference config"
        raise ParameterError(f"{where} lacks response channel(s) {', '.join(map(repr, missing))} of the config diagnosed")
    if like is not None:  # the references and the run compared: one drivetrain, the same sample rates
        check_recordings([like, *refs], config)
    check_recordings(refs, rcfg)
    cal = calibrate_transfer(refs, rcfg.replace(transfer=()))
    names = tuple(m.name for m in config.modes)
    return config.replace(transfer=tuple(dataclasses.replace(t, modes=names) for t in cal.transfer
                                         if t.channel in config.channels.response))
