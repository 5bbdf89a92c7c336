"""Compare a recording with the model driven by the recording's own speed (and torque).

The comparison is made on two maps per response channel, both built from the same Hann frames of
measurement and simulation: a speed x frequency map (frames averaged per speed bin: fixed-frequency
content stays sharp) and a speed x order map (each frame's spectrum read at ``order * wheel_hz`` of
that frame, then averaged per speed bin: order-locked content stays sharp while the speed varies).

Statistics of a cell (see docs/diagnose.md): the average of K half-overlapping Hann frames is a
chi-square estimate with nu = 2K / (1 + 2 rho^2) degrees of freedom (Welch), so its level in dB has
standard deviation sigma = (10/ln 10) sqrt(psi'(nu/2)). A residual counts only where
``L_meas - L_ref > z * sqrt(2) * sigma`` with ``L_ref`` the model level (max over a +-0.6 % neighbourhood
on the axis, tolerating a wheel-radius error) or the measured noise floor (running median over
frequency, corrected to a mean), whichever is higher, and z the one-sided normal quantile of a
family-wise false-alarm probability ``alpha`` over all cells of the map (Bonferroni). Before
comparing, one broadband gain per channel (median dB difference over cells where both signals are
significantly above the floor) is applied to the model: an unknown sensor sensitivity cannot make
a finding.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..config import ModelConfig
from ..dsp import floor as FL
from ..dsp.speed import SpeedReference
from ..errors import ParameterError
from ..recording import Channel, Recording
from . import _kernels as K

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = ["ChannelComparison", "Comparison", "Simulator", "check_recordings", "compare", "recompare", "response_channels",
           "simulate_like"]

log = logging.getLogger(__name__)

Simulator = Callable[[ModelConfig, Recording], Recording]

DRIFT_REL = 0.006  # tolerated proportional drift of orders: a 0.5 % wheel-radius error plus margin
NOISE_OCTAVES = 1.0 / 3.0  # half-width of the window of the measured noise floor (20th percentile)


def response_channels(rec: Recording, config: ModelConfig) -> list[str]:
    """Names of the response channels to compare: ``[channels] response``, else acceleration channels."""
    names = list(config.channels.response) or [ch.name for ch in rec.by_role("acceleration")]
    src = rec.source_name or "recording"
    if not names:
        raise ParameterError(f"{src}: no response channel: [channels] response is empty and no channel has role 'acceleration'")
    for n in names:
        if n not in rec:
            from ..errors import nearest

            raise ParameterError(f"{src}: [channels] response names channel {n!r}, which the recording lacks"
                                 f"{nearest(n, rec.names)}; channels: {', '.join(rec.names)}")
    return names


def simulate_like(config: ModelConfig, rec: Recording, *, seed: int = 0, speed: SpeedReference | None = None) -> Recording:
    """The built-in model driven by `rec`'s own speed (and torque channel), sampled like `rec`.

    `speed` is the reference to drive it with (default :func:`speed_of`, the one :func:`compare` uses,
    so that model and measurement put the same order at the same place of the order map).
    """
    from ..model import OperatingProfile, simulate

    names = response_channels(rec, config)
    if not config.channels.response:  # compared channels come from the roles: ask the model for them
        config = config.replace(channels=dataclasses.replace(config.channels, response=tuple(names)))
    profile = OperatingProfile.from_recording(rec, config, speed=speed if speed is not None else speed_of(rec, config))
    fs = max(rec[n].fs for n in names)
    return simulate(config, profile, fs_out=fs, template=rec, seed=seed)


def speed_of(rec: Recording, config: ModelConfig) -> SpeedReference:
    """The recording's wheel-speed reference (tacho > speed channel > vibration; vibkit.dsp.speed).

    A speed channel (train bus, GPS: about 1 km/h resolution, a delay, the rolling radius) puts the
    mesh order one or two order bins off; it is corrected on the mesh line of the response channel
    that tracks it best (:func:`vibkit.dsp.speed.refine_speed`), and kept as it is where no channel
    shows the mesh line confidently.
    """
    from ..dsp import speed as _speed

    ref = _speed.speed_reference(rec, config)
    if ref.source != "speed":
        return ref
    best, best_frac = ref, 0.0
    for name in response_channels(rec, config):
        try:
            r = _speed.refine_speed(ref, rec[name], order=float(config.drivetrain.gear_teeth))
        except ParameterError:
            continue
        frac = r.params["refined_on"]["confident_fraction"] if r is not ref else 0.0
        if frac > best_frac:
            best, best_frac = r, frac
    return best


@dataclass(frozen=True, slots=True, eq=False)
class ChannelComparison:
    """Measurement versus model on one response channel.

    Power maps have shape (n_speed_bins, n_frequencies) or (n_speed_bins, n_orders), in
    ``unit``²/Hz (PSD); the model's maps already carry ``gain``. NaN marks a cell that cannot be
    observed (an order above the frequency range at that speed, a bin without frames).
    """

    channel: str
    unit: str
    gain: float  # amplitude factor applied to the model's lines (measured / model), median dB difference
    speed_edges_kmh: NDArray[np.float64]  # (n_bins + 1,)
    speed_kmh: NDArray[np.float64]  # (n_bins,) mean speed of the frames in each bin
    wheel_hz: NDArray[np.float64]  # (n_bins,)
    n_frames: NDArray[np.int64]  # (n_bins,)
    dof: NDArray[np.float64]  # (n_bins,) chi-square degrees of freedom of each cell's average
    frequency_hz: NDArray[np.float64]  # (n_f,)
    orders: NDArray[np.float64]  # (n_o,) wheel orders
    measured_f: NDArray[np.float64]
    model_f: NDArray[np.float64]
    floor_f: NDArray[np.float64]  # reference of an excess where the model has no line: max(model floor, measured noise floor)
    measured_o: NDArray[np.float64]
    model_o: NDArray[np.float64]
    floor_o: NDArray[np.float64]
    excess_f: NDArray[np.bool_]  # measurement significantly above model and floor
    deficit_f: NDArray[np.bool_]  # model significantly above measurement and floor
    excess_o: NDArray[np.bool_]
    deficit_o: NDArray[np.bool_]
    z_crit: float
    level_spread_db: float  # robust std of the dB difference where both signals stand above the floor (model-level uncertainty)
    misfit: float
    n_misfit_cells: int
    measured_psd: NDArray[np.float64]  # (n_f,) mean over the speed bins, for the overlay
    model_psd: NDArray[np.float64]  # (n_f,)
    n_frames_o: NDArray[np.int64]  # (n_bins,) angle frames per speed bin (order map)
    dof_o: NDArray[np.float64]  # (n_bins,) degrees of freedom of the order map's cells
    wheel_hz_o: NDArray[np.float64]  # (n_bins,) mean wheel Hz of the angle frames per bin
    drift_rel: float  # proportional order drift tolerated (0.006 without a tacho, else 0)
    transfer_db: NDArray[np.float64]  # (n_f,) smooth measured floor over the model's floor (dB, median over bins)
    meas_floor_f: NDArray[np.float64]  # running median of the measurement (the reference of a deficit)
    meas_floor_o: NDArray[np.float64]
    basis: _Measured | None = field(default=None, repr=False)  # the measured maps it was made from (recompare)

    @property
    def sigma_db(self) -> NDArray[np.float64]:
        """(n_bins,) standard deviation in dB of one cell's level in the frequency map."""
        return FL.db_sigma(np.maximum(self.dof, 1.0))

    @property
    def sigma_db_o(self) -> NDArray[np.float64]:
        """(n_bins,) standard deviation in dB of one cell's level in the order map."""
        return FL.db_sigma(np.maximum(self.dof_o, 1.0))

    def residual_db(self, kind: str = "frequency") -> NDArray[np.float64]:
        """Measured minus reference level in dB (reference: model or floor, whichever is higher)."""
        m, s, fl = ((self.measured_f, self.model_f, self.floor_f) if kind == "frequency"
                    else (self.measured_o, self.model_o, self.floor_o))
        with np.errstate(divide="ignore", invalid="ignore"):
            return 10 * np.log10(m) - 10 * np.log10(np.fmax(s, fl))

    def significant_db(self, kind: str = "frequency") -> NDArray[np.float64]:
        """Residual in dB where it is significant (excess > 0, deficit < 0), 0 elsewhere, NaN unobserved."""
        r = self.residual_db(kind)
        ex, de = (self.excess_f, self.deficit_f) if kind == "frequency" else (self.excess_o, self.deficit_o)
        out = np.where(ex | de, r, 0.0)
        return np.where(np.isfinite(r), out, np.nan)

    def order_cut(self, order: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(speed_kmh, measured, model) RMS amplitude in ``unit`` of the band +-half an order step at `order`."""
        i = int(np.argmin(np.abs(self.orders - order)))
        d_o = float(self.orders[1] - self.orders[0]) if self.orders.size > 1 else 1.0
        sl = slice(max(0, i - 2), i + 3)  # +-2 bins: the Hann main lobe
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            m = np.sqrt(np.nansum(self.measured_o[:, sl], axis=1) * d_o / 1.5)  # Hann ENBW 1.5 bins
            s = np.sqrt(np.nansum(self.model_o[:, sl], axis=1) * d_o / 1.5)
        bad = ~np.isfinite(self.measured_o[:, i])
        m[bad] = np.nan
        s[bad] = np.nan
        return self.speed_kmh, m, s


@dataclass(frozen=True, slots=True, eq=False)
class Comparison:
    """A recording, the model driven by its speed, and the per-channel comparison maps."""

    channels: tuple[ChannelComparison, ...]
    misfit: float  # mean squared dB error over the signal cells of every channel (docs/diagnose.md)
    recording: Recording
    simulation: Recording
    config: ModelConfig
    speed: SpeedReference
    mean_torque_nm: float | None
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))

    def channel(self, name: str) -> ChannelComparison:
        for c in self.channels:
            if c.channel == name:
                return c
        raise ParameterError(f"comparison has no channel {name!r}; channels: {', '.join(c.channel for c in self.channels)}")

    @property
    def source(self) -> str:
        return str(self.recording.metadata.get("source_file", "") or "recording")

    def to_frame(self) -> pd.DataFrame:
        """One row per channel: gain, misfit, counts of significant excess/deficit cells."""
        import pandas as pd

        return pd.DataFrame([{
            "channel": c.channel, "gain": c.gain, "misfit_db2": c.misfit, "n_misfit_cells": c.n_misfit_cells,
            "excess_cells_f": int(c.excess_f.sum()), "deficit_cells_f": int(c.deficit_f.sum()),
            "excess_cells_o": int(c.excess_o.sum()), "deficit_cells_o": int(c.deficit_o.sum()),
        } for c in self.channels])


def frame_len(fs: float, frame_s: float) -> int:
    """Samples of a comparison frame of about `frame_s` s: the nearest power of two (at least 16)."""
    return int(2 ** round(math.log2(max(16.0, frame_s * fs))))


def compare(rec: Recording, config: ModelConfig, *, simulation: Recording | None = None,
            simulator: Simulator | None = None, speed: SpeedReference | None = None,
            frame_s: float = 0.2, speed_bin_kmh: float = 10.0, max_speed_bins: int = 24,
            min_frames: int = 6, max_order: float | None = None, revs_per_frame: int = 16,
            alpha: float = 0.01, f_min_hz: float = 20.0, floor_width_hz: float = 250.0,
            transfer_octaves: float = 1.0 / 3.0) -> Comparison:
    """Compare `rec` with the model of `config` driven by `rec`'s own measured speed and torque.

    Parameters
    ----------
    rec : Recording
        The measurement; its response channels are ``config.channels.response``.
    config : ModelConfig
        The model (drivetrain, channel roles, modes, excitations, structure).
    simulation : Recording, optional
        A simulation already made for `rec` (same channel names); made with `simulator` when absent.
    simulator : callable ``(config, rec) -> Recording``, optional
        Default :func:`simulate_like` (vibkit.model driven by the recording's speed and torque).
    speed : SpeedReference, optional
        Wheel speed of `rec`; default from ``vibkit.dsp.speed.speed_reference(rec, config)``.
    frame_s : float
        Frame length in s (rounded to a power of two of samples); resolution ``1/frame_s`` Hz.
    speed_bin_kmh : float
        Target width of a speed bin in km/h; bins with fewer than `min_frames` frames are merged.
    max_order : float, optional
        Highest wheel order of the order map (default: from the data, every order that reaches the
        channel's usable band, below its anti-alias roll-off, at the run's 10th-percentile speed).
    revs_per_frame : int
        Wheel revolutions per frame of the order map (resolution ``1/revs_per_frame`` orders).
    alpha : float
        Family-wise false-alarm probability of one map (Bonferroni over its cells).
    f_min_hz : float
        Lowest frequency compared (below it, sensor and integration effects dominate).
    floor_width_hz : float
        Width of the running median that estimates the measured noise floor.
    transfer_octaves : float
        Half-width (octaves) of the smoothing of the measured floor the model's floor is brought to
        (0: no broadband correction, one gain per channel only).

    Returns
    -------
    Comparison

    Raises
    ------
    ParameterError
        A response channel missing, a recording too short for `frame_s` x `min_frames`, bad options.
    """
    if not (0 < alpha < 0.5):
        raise ParameterError(f"{alpha=} must be in (0, 0.5)")
    if not (frame_s > 0 and speed_bin_kmh > 0):
        raise ParameterError(f"{frame_s=} and {speed_bin_kmh=} must be > 0")
    if isinstance(revs_per_frame, bool) or not isinstance(revs_per_frame, int) or revs_per_frame < 2:
        raise ParameterError(f"{revs_per_frame=} must be an integer >= 2")
    if min_frames < 2:
        raise ParameterError(f"{min_frames=} must be >= 2")
    names = response_channels(rec, config)
    src = rec.source_name or "recording"
    for n in names:
        ch = rec[n]
        need = frame_len(ch.fs, frame_s) / ch.fs * (min_frames + 1) / 2
        if ch.duration < need:
            raise ParameterError(f"{src}: channel {n!r} lasts {ch.duration:.2f} s, too short for {frame_s=} s "
                                 f"(resolution {1 / frame_s:.1f} Hz) with {min_frames=}: needs >= {need:.2f} s")
    if speed is None:
        speed = speed_of(rec, config)
    if simulation is None:
        simulation = _simulate(config, rec, speed, simulator)
    options = dict(frame_s=frame_s, speed_bin_kmh=speed_bin_kmh, max_speed_bins=max_speed_bins, min_frames=min_frames,
                   max_order=max_order, revs_per_frame=revs_per_frame, alpha=alpha, f_min_hz=f_min_hz,
                   floor_width_hz=floor_width_hz, transfer_octaves=transfer_octaves)
    return _assemble(rec, config, simulation, speed, names, options, {})


def _assemble(rec: Recording, config: ModelConfig, simulation: Recording, speed: SpeedReference, names: list[str],
              options: dict[str, Any], measured: Mapping[str, _Measured]) -> Comparison:
    """The comparison of every channel of `names`, reusing the measured maps in `measured` that match."""
    src = rec.source_name or "recording"
    for n in names:
        if n not in simulation:
            raise ParameterError(f"simulation lacks response channel {n!r} of {src}")
    dt = config.drivetrain
    calibrated = {t.channel for t in config.transfer}
    out = []
    for n in names:
        # a channel whose rail path was calibrated on a reference run keeps the model's broadband as it is
        # (filling it up to this recording's own floor would absorb what differs from the reference)
        opts = {**options, "transfer_octaves": 0.0 if n in calibrated else options["transfer_octaves"]}
        mm = measured.get(n)
        if mm is None or mm.options != _measured_key(speed, dt.mesh_order, opts):
            mm = _measured_maps(rec[n], speed, dt.mesh_order, opts, src)
        out.append(_compare_channel(rec[n], mm, simulation[n], speed))
    cells = sum(c.n_misfit_cells for c in out)
    misfit = float(sum(c.misfit * c.n_misfit_cells for c in out) / cells) if cells else 0.0
    torque = None
    if config.channels.torque and config.channels.torque in rec:
        torque = float(np.nanmean(rec[config.channels.torque].values))
    params = dict(**options, noise_octaves=NOISE_OCTAVES, drift_rel=DRIFT_REL if speed.source != "tacho" else 0.0,
                  speed_source=speed.source, channels=tuple(names))
    return Comparison(tuple(out), misfit, rec, simulation, config, speed, torque, params)


_OPTIONS = ("frame_s", "speed_bin_kmh", "max_speed_bins", "min_frames", "max_order", "revs_per_frame", "alpha",
            "f_min_hz", "floor_width_hz", "transfer_octaves")


def _simulate(config: ModelConfig, rec: Recording, speed: SpeedReference, simulator: Simulator | None) -> Recording:
    return simulator(config, rec) if simulator is not None else simulate_like(config, rec, speed=speed)


def recompare(cmp: Comparison, simulation: Recording | None = None, *, config: ModelConfig | None = None,
              channels: tuple[str, ...] | None = None, simulator: Simulator | None = None) -> Comparison:
    """`cmp` made again with another simulation: same recording, speed reference and options.

    `config` defaults to ``cmp.config``; without `simulation` it is simulated as :func:`compare` does
    (`simulator`, default :func:`simulate_like` driven by ``cmp.speed``); `channels` restricts the
    comparison to those response channels (the simulation needs only them). The measured maps of
    `cmp` are reused.
    """
    config = cmp.config if config is None else config
    if simulation is None:
        simulation = _simulate(config, cmp.recording, cmp.speed, simulator)
    if channels is not None:
        config = config.replace(channels=dataclasses.replace(config.channels, response=tuple(channels)))
    names = response_channels(cmp.recording, config)
    measured = {c.channel: c.basis for c in cmp.channels if c.basis is not None}
    return _assemble(cmp.recording, config, simulation, cmp.speed, names, {k: cmp.params[k] for k in _OPTIONS},
                     measured)


def _time_levels(x: Channel, speed: SpeedReference, nperseg: int, edges: NDArray) -> dict[str, Any]:
    """Hann time frames of `x`, binned by speed (`edges`, km/h) and averaged per bin."""
    vals = x.values
    if np.isnan(vals).any():
        warnings.warn(f"channel {x.name!r}: {int(np.isnan(vals).sum())} NaN samples; frames holding them are left out "
                      "of the averages (the samples are kept)", stacklevel=3)
    psd, _ = K.frame_psd(vals, x.fs, nperseg, nperseg // 2)
    freqs = np.fft.rfftfreq(nperseg, 1.0 / x.fs)
    v = _frame_speeds(x, speed, nperseg)[: psd.shape[0]]
    which = _bin_of(v, edges)
    pf, counts = K.bin_average(psd, which, len(edges) - 1)
    used = (which >= 0) & np.all(np.isfinite(psd), axis=1)
    whole = psd[used].astype(np.float64).mean(axis=0) if used.any() else np.full(freqs.size, np.nan)
    return dict(freqs=freqs, pf=pf, counts=counts, whole=whole)


def _bin_of(v: NDArray, edges: NDArray) -> NDArray[np.int64]:
    nb = len(edges) - 1
    which = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, nb - 1)
    return np.where(np.isfinite(v) & (v >= edges[0]) & (v <= edges[-1]), which, -1)


def _angle_frames(x: Channel, speed: SpeedReference, *, spr: int, revs_per_frame: int,
                  n_orders: int) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
    """Order PSD (unit^2 per order) of Hann frames of `revs_per_frame` wheel revolutions and each frame's wheel Hz.

    The channel is resampled at constant wheel angle (vibkit.dsp.orders.angle_resample); frames never
    span a gap of the speed reference.
    """
    spec, fws = _angle_spectra(x, speed, spr=spr, revs_per_frame=revs_per_frame, n_orders=n_orders)
    return (spec.real ** 2 + spec.imag ** 2).astype(np.float32), fws


def _angle_spectra(x: Channel, speed: SpeedReference, *, spr: int, revs_per_frame: int,
                   n_orders: int) -> tuple[NDArray[np.complex64], NDArray[np.float64]]:
    """The frames of :func:`_angle_frames` as spectra (``|X|^2`` their order PSD)."""
    from ..dsp.orders import angle_resample

    sig = angle_resample(x, speed, samples_per_rev=spr, shaft_order=1.0)
    n = revs_per_frame * spr
    rows, fws = [], []
    for seg in np.unique(sig.segment):
        sel = sig.segment == seg
        v = sig.values[sel]
        f = sig.shaft_hz[sel]
        if v.size < n:
            continue
        p, _ = K.frame_spectra(v, float(spr), n, n // 2)  # "fs" = samples per revolution: PSD per order
        rows.append(p[:, :n_orders])
        idx = (np.arange(p.shape[0]) * (n // 2))[:, None] + np.arange(0, n, max(1, n // 64))[None, :]
        fws.append(f[idx].mean(axis=1))
    if not rows:
        return np.empty((0, n_orders), np.complex64), np.empty(0)
    return np.concatenate(rows), np.concatenate(fws)


@dataclass(frozen=True, slots=True, eq=False)
class _Measured:
    """What a channel comparison needs of the measurement alone (reused by :func:`recompare`)."""

    options: tuple  # (speed id, mesh order, the compare options) it was made with
    nperseg: int
    spr: int
    revs_per_frame: int
    n_orders: int
    drift: float
    edges: NDArray[np.float64]
    freqs: NDArray[np.float64]
    orders: NDArray[np.float64]
    which_a: NDArray[np.int64]
    n_angle_frames: int
    fmask: NDArray[np.bool_]
    valid_bin: NDArray[np.bool_]
    bad_o: NDArray[np.bool_]  # (n_bins, n_orders) order cells outside the compared frequency range
    counts: NDArray[np.int64]
    counts_o: NDArray[np.int64]
    dof: NDArray[np.float64]
    dof_o: NDArray[np.float64]
    vb: NDArray[np.float64]
    fw: NDArray[np.float64]
    fw_o: NDArray[np.float64]
    pf: NDArray[np.float64]
    po: NDArray[np.float64]
    half: int
    half_o: int
    sig: NDArray[np.float64]
    sig_o: NDArray[np.float64]
    z_f: float
    z_o: float
    floor_f: NDArray[np.float64]
    floor_o: NDArray[np.float64]
    noise_f: NDArray[np.float64]
    noise_o: NDArray[np.float64]
    smooth_f: NDArray[np.float64]
    smooth_o: NDArray[np.float64]
    whole: NDArray[np.float64]


def _measured_key(speed: SpeedReference, mesh_order: int, options: Mapping[str, Any]) -> tuple:
    return (id(speed), mesh_order, *sorted(options.items()))


def _measured_maps(meas: Channel, speed: SpeedReference, mesh_order: int, opts: Mapping[str, Any],
                   source: str) -> _Measured:
    """The measured side of one channel's comparison with the compare options `opts` (keys `_OPTIONS`)."""
    (frame_s, speed_bin_kmh, max_speed_bins, min_frames, max_order, revs_per_frame, alpha, f_min_hz, floor_width_hz,
     transfer_octaves) = (opts[k] for k in _OPTIONS)
    nperseg = frame_len(meas.fs, frame_s)
    f_max = 0.45 * meas.fs
    drift = DRIFT_REL if speed.source != "tacho" else 0.0  # a radius error moves no tacho-referenced order
    pos = speed.wheel_hz[speed.wheel_hz > 0]
    if max_order is None:
        # the order range comes from the data: every order that reaches the channel's usable band (below the
        # anti-alias roll-off) at the run's lower speeds (10th percentile: a run from standstill would ask for
        # thousands of orders that only its first seconds could show)
        f_max = K.usable_top_hz(meas.values, meas.fs, nperseg)
        fw_lo = max(float(np.percentile(pos, 10)) if pos.size else 1.0, 0.5)
        o_max = f_max / fw_lo
    else:
        fw_min = max(float(np.min(pos)) if pos.size else 1.0, 0.5)
        o_max = min(max_order, f_max / fw_min)
    spr = int(2 ** math.ceil(math.log2(max(64.0, 2.5 * o_max))))
    n_orders = int(o_max * revs_per_frame) + 1
    pa_m, fw_a = _angle_frames(meas, speed, spr=spr, revs_per_frame=revs_per_frame, n_orders=n_orders)
    orders = np.arange(n_orders) / revs_per_frame
    v_a = fw_a * 2 * np.pi * speed.wheel_radius_m * 3.6
    fr_v = _frame_speeds(meas, speed, nperseg)
    ok_v = np.isfinite(fr_v)
    if not ok_v.any():
        raise ParameterError(f"{source}: channel {meas.name!r}: no frame lies within the speed reference's valid span")
    # speed bins: from the angle frames when there are enough (the coarser of the two kinds), else the time frames
    min_a = max(3, min_frames // 2)
    if v_a.size >= min_a:
        edges = K.speed_bins(v_a, width_kmh=speed_bin_kmh, min_frames=min_a, max_bins=max_speed_bins)
        edges[0], edges[-1] = min(edges[0], float(np.nanmin(fr_v))), max(edges[-1], float(np.nanmax(fr_v)))
    else:
        edges = K.speed_bins(fr_v[ok_v], width_kmh=speed_bin_kmh, min_frames=min_frames, max_bins=max_speed_bins)
    nb = len(edges) - 1
    m = _time_levels(meas, speed, nperseg, edges)
    which_a = _bin_of(v_a, edges)
    if v_a.size:
        po_m, counts_o = K.bin_average(pa_m, which_a, nb)
    else:
        po_m, counts_o = np.full((nb, n_orders), np.nan), np.zeros(nb, np.int64)
    freqs = m["freqs"]
    df = freqs[1] - freqs[0]
    counts = m["counts"]
    which_t = _bin_of(fr_v, edges)
    vb = np.array([np.nanmean(fr_v[which_t == b]) if np.any(which_t == b) else np.nan for b in range(nb)])
    fw = vb / (2 * np.pi * speed.wheel_radius_m * 3.6)
    valid_bin = counts >= min_frames
    valid_o = counts_o >= min_a
    dof = FL.welch_dof(counts)
    dof_o = FL.welch_dof(counts_o)
    fmask = (freqs >= f_min_hz) & (freqs <= f_max)
    pf_m = m["pf"].copy()
    pf_m[:, ~fmask] = np.nan
    pf_m[~valid_bin] = np.nan
    fw_o = np.array([np.mean(fw_a[which_a == b]) if np.any(which_a == b) else np.nan for b in range(nb)])
    bad_o = np.ones((nb, n_orders), bool)
    for b in range(nb):
        if valid_o[b]:
            bad_o[b] = (orders * fw_o[b] < f_min_hz) | (orders * np.max(fw_a[which_a == b]) > f_max) | (orders < 0.5)
    po_m[bad_o] = np.nan
    half = max(3, round(floor_width_hz / df / 2))
    fw_typ = float(np.nanmedian(fw_o)) if np.isfinite(fw_o).any() else 30.0
    half_o = max(3, round(floor_width_hz / max(fw_typ, 1.0) * revs_per_frame / 2))
    # the measured floor (running median, robust to lines) and noise floor (its 20th percentile over +-1/3
    # octave, which a resonance or a hump narrower than that cannot lift)
    mfl_f = FL.local_floor(pf_m, np.maximum(dof, 1.0), half_width=half)
    mfl_o = FL.local_floor(po_m, np.maximum(dof_o, 1.0), half_width=half_o)
    with warnings.catch_warnings():  # columns outside [f_min_hz, 0.45 fs] are NaN in every bin
        warnings.simplefilter("ignore", RuntimeWarning)
        whole = np.nanmean(pf_m, axis=0)
    return _Measured(
        options=_measured_key(speed, mesh_order, opts), nperseg=nperseg, spr=spr, revs_per_frame=revs_per_frame, n_orders=n_orders, drift=drift, edges=edges, freqs=freqs,
        orders=orders, which_a=which_a, n_angle_frames=pa_m.shape[0], fmask=fmask, valid_bin=valid_bin, bad_o=bad_o, counts=counts, counts_o=counts_o, dof=dof, dof_o=dof_o, vb=vb, fw=fw, fw_o=fw_o,
        pf=pf_m, po=po_m, half=half, half_o=half_o,
        sig=FL.db_sigma(np.maximum(dof, 1.0))[:, None] * math.sqrt(2.0),
        sig_o=FL.db_sigma(np.maximum(dof_o, 1.0))[:, None] * math.sqrt(2.0),
        z_f=FL.bonferroni_z(int(np.isfinite(pf_m).sum()), alpha), z_o=FL.bonferroni_z(int(np.isfinite(po_m).sum()), alpha),
        floor_f=mfl_f, floor_o=mfl_o,
        noise_f=K.relative_percentile_filter(mfl_f, freqs, NOISE_OCTAVES, df, 20.0),
        noise_o=K.relative_percentile_filter(mfl_o, orders, NOISE_OCTAVES, 1.0 / revs_per_frame, 20.0),
        smooth_f=_smooth_floor(mfl_f, freqs, transfer_octaves, df),
        smooth_o=_smooth_floor(mfl_o, orders, transfer_octaves, 1.0 / revs_per_frame), whole=whole)


def _compare_channel(meas: Channel, mm: _Measured, sim: Channel, speed: SpeedReference) -> ChannelComparison:
    """The model side of one channel's comparison, against the measured maps `mm`."""
    if abs(sim.fs - meas.fs) > 1e-6 * meas.fs:
        sim = _resample_like(sim, meas)
    nb = len(mm.edges) - 1
    pa_s, _ = _angle_frames(sim, speed, spr=mm.spr, revs_per_frame=mm.revs_per_frame, n_orders=mm.n_orders)
    pf_raw = _time_levels(sim, speed, mm.nperseg, mm.edges)["pf"]
    if mm.n_angle_frames:
        po_s, _ = K.bin_average(pa_s[: mm.n_angle_frames], mm.which_a, nb)
    else:
        po_s = np.full((nb, mm.n_orders), np.nan)
    return _compare_maps(meas, mm, pf_raw, po_s)


def combination(cmp: Comparison, channel: str, signals: Sequence[NDArray], *,
                full: bool = True) -> Callable[[Sequence[float]], ChannelComparison]:
    """`channel`'s comparison for any linear combination of `signals`, without framing them again.

    `signals` are model outputs sampled like ``cmp.simulation[channel]``; the returned function maps
    real coefficients ``c`` to the :class:`ChannelComparison` of ``sum c_i signals[i]`` against the
    same measurement, speed and options (frame spectra are linear in the signal, so every speed bin's
    PSD is ``c @ G @ c`` with ``G`` the bin-averaged cross-spectra, computed once). ``full=False``: only
    what the misfit needs (no excess/deficit masks, level spread or transfer curve), for a fit.
    """
    c = cmp.channel(channel)
    mm = c.basis
    if mm is None:
        raise ParameterError(f"the comparison of channel {channel!r} holds no measured maps to reuse")
    meas, like = cmp.recording[channel], cmp.simulation[channel]
    nb = len(mm.edges) - 1
    xs_t, xs_a = [], []
    for v in signals:
        ch = like.with_values(v)
        if abs(ch.fs - meas.fs) > 1e-6 * meas.fs:
            ch = _resample_like(ch, meas)
        xs_t.append(K.frame_spectra(ch.values, ch.fs, mm.nperseg, mm.nperseg // 2)[0])
        xs_a.append(_angle_spectra(ch, cmp.speed, spr=mm.spr, revs_per_frame=mm.revs_per_frame,
                                   n_orders=mm.n_orders)[0][: mm.n_angle_frames])
    which_t = _bin_of(_frame_speeds(meas, cmp.speed, mm.nperseg)[: xs_t[0].shape[0]], mm.edges)
    g_t = K.bin_cross(xs_t, which_t, nb)
    g_a = K.bin_cross(xs_a, mm.which_a, nb) if mm.n_angle_frames else None

    def compare_combination(coef: Sequence[float]) -> ChannelComparison:
        a = np.asarray(coef, float)
        pf = np.einsum("i,ijbm,j->bm", a, g_t, a)
        po = np.einsum("i,ijbm,j->bm", a, g_a, a) if g_a is not None else np.full((nb, mm.n_orders), np.nan)
        return _compare_maps(meas, mm, pf, po, full=full)

    return compare_combination


def _compare_maps(meas: Channel, mm: _Measured, pf_raw: NDArray, po_s: NDArray, *, full: bool = True) -> ChannelComparison:
    """One channel's comparison from the model's bin-averaged maps (time `pf_raw`, order `po_s`).

    ``full=False`` leaves out what the misfit does not need: the excess/deficit masks (all False), the
    level spread (0) and the transfer curve (NaN).
    """
    pf_m, po_m, mfl_f, mfl_o, sig, sig_o, z_f, z_o = mm.pf, mm.po, mm.floor_f, mm.floor_o, mm.sig, mm.sig_o, mm.z_f, mm.z_o
    po_s = po_s.copy()
    pf_s = pf_raw.copy()
    pf_s[:, ~mm.fmask] = np.nan
    pf_s[~mm.valid_bin] = np.nan
    po_s[mm.bad_o] = np.nan
    # the model's floors (running medians, robust to lines)
    sfl_f = FL.local_floor(pf_s, np.maximum(mm.dof, 1.0), half_width=mm.half)
    sfl_o = FL.local_floor(po_s, np.maximum(mm.dof_o, 1.0), half_width=mm.half_o)
    # one broadband gain for the model's lines and resonances: the median dB difference over the cells where
    # both signals stand above their own floors
    with np.errstate(divide="ignore", invalid="ignore"):
        lm0, ls0 = 10 * np.log10(pf_m), 10 * np.log10(pf_s)
        both0 = (lm0 - 10 * np.log10(mfl_f) > z_f * sig) & (ls0 - 10 * np.log10(sfl_f) > z_f * sig)
    if int(both0.sum()) >= 10:
        gain_db = float(np.median((lm0 - ls0)[both0]))
    else:
        log.info("channel %s: fewer than 10 cells where both signals stand above their floors; gain 1", meas.name)
        gain_db = 0.0
    # measured = gain x model + the broadband the model lacks (sensor noise, transfer paths): the missing
    # broadband is added up to the measured floor but never above its smoothing over +-transfer_octaves (a
    # resonance or hump narrower than that stays an excess); lines keep the gain; where the model's floor
    # stands above the measured floor the model is scaled down to it (see _correct)
    g = 10 ** (gain_db / 10)
    pf_s, sfl_f = _correct(pf_s, sfl_f, mm.smooth_f, mfl_f, g)
    po_s, sfl_o = _correct(po_s, sfl_o, mm.smooth_o, mfl_o, g)
    ref_f = np.fmax(sfl_f, mm.noise_f)  # what the measurement is compared with where the model has no line
    ref_o = np.fmax(sfl_o, mm.noise_o)
    mis_f, n_f = _misfit(pf_m, pf_s, ref_f, mfl_f, sig, z_f)
    mis_o, n_o = _misfit(po_m, po_s, ref_o, mfl_o, sig_o, z_o)
    parts = [p for p in ((mis_f, n_f), (mis_o, n_o)) if p[1] > 0]
    misfit = float(np.mean([p[0] for p in parts])) if parts else 0.0
    if full:
        with np.errstate(divide="ignore", invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            curve_db = np.nanmedian(10 * np.log10(mm.smooth_f) - 10 * np.log10(g * FL.local_floor(pf_raw, np.maximum(mm.dof, 1.0), half_width=mm.half)),
                                    axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            lm, ls = 10 * np.log10(pf_m), 10 * np.log10(pf_s)
            both = (lm - 10 * np.log10(mfl_f) > z_f * sig) & (ls - 10 * np.log10(sfl_f) > z_f * sig)
        spread = 0.0
        if int(both.sum()) >= 10:
            dd = (lm - ls)[both]
            mad = 1.4826 * float(np.median(np.abs(dd - np.median(dd))))
            stat = float(np.median(np.broadcast_to(sig, lm.shape)[both]))
            spread = math.sqrt(max(mad**2 - stat**2, 0.0))  # beyond the estimators' own scatter
        ex_f, de_f = _significance(pf_m, pf_s, ref_f, mfl_f, mm.freqs, float(mm.freqs[1] - mm.freqs[0]), sig, z_f, mm.drift)
        ex_o, de_o = _significance(po_m, po_s, ref_o, mfl_o, mm.orders, 1.0 / mm.revs_per_frame, sig_o, z_o, mm.drift)
    else:
        curve_db, spread = np.full(mm.freqs.size, np.nan), 0.0
        ex_f = de_f = np.zeros(pf_m.shape, bool)
        ex_o = de_o = np.zeros(po_m.shape, bool)
    with warnings.catch_warnings():  # columns outside [f_min_hz, 0.45 fs] are NaN in every bin
        warnings.simplefilter("ignore", RuntimeWarning)
        whole_s = np.nanmean(pf_s, axis=0)
    return ChannelComparison(
        channel=meas.name, unit=meas.unit, gain=float(10 ** (gain_db / 20)), speed_edges_kmh=mm.edges,
        speed_kmh=mm.vb, wheel_hz=mm.fw, n_frames=mm.counts, dof=mm.dof, frequency_hz=mm.freqs, orders=mm.orders,
        measured_f=pf_m, model_f=pf_s, floor_f=ref_f, measured_o=po_m, model_o=po_s, floor_o=ref_o,
        excess_f=ex_f, deficit_f=de_f, excess_o=ex_o, deficit_o=de_o, z_crit=max(z_f, z_o), level_spread_db=spread,
        misfit=misfit, n_misfit_cells=n_f + n_o, measured_psd=mm.whole, model_psd=whole_s,
        n_frames_o=mm.counts_o, dof_o=mm.dof_o, wheel_hz_o=mm.fw_o, drift_rel=mm.drift, meas_floor_f=mfl_f, meas_floor_o=mfl_o,
        transfer_db=curve_db, basis=mm)


def _correct(p: NDArray, floor: NDArray, smooth: NDArray, mfloor: NDArray, g: float) -> tuple[NDArray, NDArray]:
    """Model power `p` (and its floor) after gain `g`, with the broadband it lacks added.

    The added broadband is ``max(0, min(smooth, mfloor) - g floor)``: up to the measured floor, but never
    above its smooth version (so a hump narrower than the smoothing window stays an excess). Where the
    model's floor exceeds the local measured floor the model is scaled down to it. A model identical to
    the measurement is left unchanged.
    """
    gp, gf = g * p, g * floor
    ok = np.isfinite(smooth) & np.isfinite(mfloor) & np.isfinite(gf)
    target = np.where(ok, np.fmin(smooth, mfloor), 0.0)
    extra = np.where(ok, np.clip(target - gf, 0.0, None), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        down = np.where(ok & (gf > mfloor), mfloor / gf, 1.0)
    return gp * down + extra, gf * down + extra


def _smooth_floor(mfloor: NDArray, axis: NDArray, octaves: float, step: float) -> NDArray[np.float64]:
    """Median of the measured floor over ``[a 2^-octaves, a 2^octaves]`` along the last axis (NaN kept)."""
    if octaves <= 0:
        return np.full(mfloor.shape, np.nan)  # no broadband correction: the model keeps its own floor
    return K.relative_percentile_filter(mfloor, axis, octaves, step, 50.0)


def _frame_speeds(x: Channel, speed: SpeedReference, nperseg: int) -> NDArray[np.float64]:
    hop = nperseg // 2
    n_frames = 1 + (x.n_samples - nperseg) // hop if x.n_samples >= nperseg else 0
    t = x.start_time + (np.arange(n_frames) * hop + (nperseg - 1) / 2.0) / x.fs
    half = nperseg / (2 * x.fs)
    ok = np.zeros(t.size, bool)
    for a, b in speed.segments:  # a frame must lie inside one valid span (gaps are never bridged)
        ok |= (t - half >= a - 1e-9) & (t + half <= b + 1e-9)
    t0, t1 = np.clip(t - half, speed.t_start, speed.t_end), np.clip(t + half, speed.t_start, speed.t_end)
    with np.errstate(invalid="ignore", divide="ignore"):
        fw = np.where(t1 > t0, (speed.wheel_revs_at(t1) - speed.wheel_revs_at(t0)) / (t1 - t0), np.nan)
    return np.where(ok, fw * 2 * np.pi * speed.wheel_radius_m * 3.6, np.nan)


def _significance(pm: NDArray, ps: NDArray, ref: NDArray, mfloor: NDArray, axis: NDArray, step: float, sig: NDArray,
                  z: float, drift: float) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Excess and deficit masks with drift tolerance (see module docstring)."""
    ps_n = K.relative_max_filter(ps, axis, drift, step)
    pm_n = K.relative_max_filter(pm, axis, drift, step)
    with np.errstate(divide="ignore", invalid="ignore"):
        excess = (10 * np.log10(pm) - 10 * np.log10(np.fmax(ps_n, ref))) > z * sig
        deficit = (10 * np.log10(ps) - 10 * np.log10(np.fmax(pm_n, mfloor))) > z * sig
    fin = np.isfinite(pm) & np.isfinite(ps) & np.isfinite(ref) & np.isfinite(mfloor)
    return excess & fin, deficit & fin


def _misfit(pm: NDArray, ps: NDArray, ref: NDArray, mfloor: NDArray, sig: NDArray, z: float) -> tuple[float, int]:
    """Mean squared dB error beyond the estimators' own scatter, over the signal cells.

    Signal cells: the measurement significantly above the reference floor `ref`, or the model
    significantly above the measured floor. Error of a cell: ``e = L_meas - 10 log10(max(P_model, P_ref))``;
    its expected square when the model is right is the variance of the estimates, ``sigma^2`` per
    estimate (both when the model is the reference, the measurement only when the floor is). The
    misfit is ``max(0, mean(e^2 - expected))``: about 0 for a model that explains the recording.
    """
    s1 = np.broadcast_to((sig / math.sqrt(2.0)) ** 2, pm.shape)  # variance of one estimate (sig holds sqrt(2) sigma)
    with np.errstate(divide="ignore", invalid="ignore"):
        lm, ls = 10 * np.log10(pm), 10 * np.log10(ps)
        signal = (((lm - 10 * np.log10(ref) > z * sig) | (ls - 10 * np.log10(mfloor) > z * sig))
                  & np.isfinite(lm) & np.isfinite(ls) & np.isfinite(ref) & np.isfinite(mfloor))
        e = lm - 10 * np.log10(np.fmax(ps, ref))
        expected = s1 * np.where(ps > ref, 2.0, 1.0)
    n = int(signal.sum())
    return (max(0.0, float(np.mean(e[signal] ** 2 - expected[signal]))) if n else 0.0), n


def _resample_like(sim: Channel, meas: Channel) -> Channel:
    from fractions import Fraction

    from scipy.signal import resample_poly

    fr = Fraction(meas.fs / sim.fs).limit_denominator(1000)
    y = resample_poly(sim.values, fr.numerator, fr.denominator)
    return sim.with_values(y[: meas.n_samples], fs=meas.fs)


def check_recordings(recordings: Sequence[Recording], config: ModelConfig) -> None:
    """Recordings diagnosed together must share drivetrain and sample rates and hold the response channels."""
    if not recordings:
        raise ParameterError("diagnose needs at least one recording")
    names = [str(r.source_name or f"recording #{i + 1}") for i, r in enumerate(recordings)]
    for r in recordings:
        response_channels(r, config)
    ref = recordings[0]
    chans = response_channels(ref, config)
    for r, n in zip(recordings[1:], names[1:], strict=True):
        for ch in chans:
            if abs(r[ch].fs - ref[ch].fs) > 1e-9 * ref[ch].fs:
                raise ParameterError(f"{n}: channel {ch!r} is sampled at {r[ch].fs:g} Hz but {names[0]} at {ref[ch].fs:g} Hz; "
                                     "recordings compared together (runs diagnosed and their references) must share sample rates")
        d0, d1 = ref.metadata.get("drivetrain"), r.metadata.get("drivetrain")
        if d0 is not None and d1 is not None and str(d0) != str(d1):
            raise ParameterError(f"{n}: drivetrain {d1!r} differs from {names[0]}'s {d0!r}; diagnose recordings of one drivetrain")
