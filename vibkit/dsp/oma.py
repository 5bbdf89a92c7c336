"""Operational modal analysis: covariance-driven stochastic subspace identification (SSI-cov).

Natural frequencies, damping ratios and mode shapes of the housing (and whatever else responds)
from the response channels of a run, without a measured input. The steps:

1. **Periodic part removed first.** A running gearbox drives its housing with order-locked lines
   (mesh harmonics, pinion and wheel orders, wheel polygon orders) that an output-only method
   takes for lightly damped modes. Every candidate line — the mesh harmonics 1-3, pinion orders
   1-2, wheel orders 1-3, the config's polygon and pinion orders, and the significant peaks of the
   wheel-order spectra of the two strongest channels — whose frequency enters the band during the run is extracted
   jointly by the Vold–Kalman filter (:mod:`vibkit.dsp.vold_kalman`) and subtracted.
2. **Band.** The residual is band-passed (zero-phase Butterworth, order 8) and resampled to
   ``2.5 * hi``.
3. **SSI-cov** [1]_ [2]_: output correlations ``R_k`` (FFT, unbiased), the block Toeplitz matrix
   of ``i`` block rows, its SVD; for each model order ``n`` (2, 4, ... `max_order`) the observability
   matrix ``O_n = U_n S_n^(1/2)`` gives ``A = O_up^+ O_down`` and ``C = O_n[:l]``; the eigenvalues of
   ``A`` are the discrete poles ``mu``, ``lambda = fs ln mu``, ``f = |lambda| / 2 pi``,
   ``zeta = -Re(lambda) / |lambda|``, shapes ``C psi``.
4. **Stabilisation diagram.** A pole is stable when the next lower order holds one within 1 % in
   frequency, 10 % in damping and MAC > 0.98. Stable poles are grouped (1 % in frequency, MAC >
   0.9); a group present at two fifths of the model orders or more (at least 4) is a mode: median
   frequency and damping, the shape of its pole nearest the median, normalised to 1 at its largest
   component.
5. **Not a harmonic** (``moves_with_speed``). The residual is cut into windows of increasing
   speed and identified again. A mode is found at its frequency (within 2 %, damping within a factor 3, MAC > 0.8) in windows
   spanning 10 % of speed or more, where an order line would have moved with the speed: it is
   kept, with the ``speed_exponent`` of f against v (0 for a mode, 1 for an order). A pole seen
   only over a narrower speed range (a hold, or a mode excited only while an order sweeps through
   it) is tested against the order lines at that speed: within 1 % of one and damped less than
   0.5 %, it is that line (``moves_with_speed: true``) and rejected. Each mode says which test it
   passed (``why``).

Across runs (:func:`track_modes`) modes are paired by MAC and frequency, and their shift reported
(seed 003: torque moves the housing modes through the mesh and bearing stiffness).

Why not a library: pyOMA2 is not on the package registry; koma-python (MIT) has an SSI-cov but
declares a 3-D GUI stack (pyvista, trame, ipywidgets, pyvistaqt, plotly, scikit-learn) as hard
runtime dependencies; sdypy-EMA identifies from measured FRFs (input and output), not from the
output alone. SSI-cov is ~100 lines of numpy/scipy (docs/oma.md).

References
----------
.. [1] B. Peeters, G. De Roeck, "Reference-based stochastic subspace identification for
   output-only modal analysis", Mechanical Systems and Signal Processing 13(6), 855-878, 1999.
.. [2] R. Brincker, C. Ventura, "Introduction to Operational Modal Analysis", Wiley, 2015, ch. 9.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError, VibkitError
from ..recording import Channel, Recording
from .speed import SpeedReference
from .ssi import StabilisationDiagram, mac, normalise_shape, ssi_cov_poles, stabilised_modes

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from ..config import ModelConfig

__all__ = [
    "IdentifiedMode",
    "OMAResult",
    "StabilisationDiagram",
    "TrackedMode",
    "candidate_orders",
    "identify_modes",
    "mac",
    "operational_analysis",
    "operational_modes",
    "ssi_cov_poles",
    "track_modes",
]

log = logging.getLogger(__name__)

# the harmonic test (step 5)
SPEED_SPAN_MIN = 0.10  # relative speed range the windows must span to test movement
LINE_TOL = 0.01
WINDOW_SPREAD = 0.02  # a window's pole within this of the mode's frequency (and a third to 3 times its
# damping, MAC > 0.8) is the mode
LINE_DAMPING = 0.005


# =================================================================================================
# results
# =================================================================================================
@dataclass(frozen=True, slots=True, eq=False)
class IdentifiedMode:
    """One identified mode.

    Attributes
    ----------
    freq_hz : float
        Undamped natural frequency ``|lambda| / 2 pi``.
    damping_ratio : float
    shape : Mapping[str, complex]
        Mode shape over the response channels, 1 at the largest component.
    moves_with_speed : bool
        True for a pole that follows the speed (an order line, reported only among the rejected).
    why : str
        The test that tells it from a harmonic, with its numbers.
    speed_exponent : float or None
        ``d ln f / d ln v`` over the speed windows (0 for a mode, 1 for an order); None when not tested.
    freq_hz_by_speed : tuple of (speed_kmh, freq_hz)
        The mode's frequency in each speed window where it was found.
    n_stable : int
        Stable poles in its group of the stabilisation diagram.
    freq_std_hz, damping_std : float
        Spread of the group's poles.
    """

    freq_hz: float
    damping_ratio: float
    shape: Mapping[str, complex]
    moves_with_speed: bool
    why: str
    speed_exponent: float | None = None
    freq_hz_by_speed: tuple[tuple[float, float], ...] = ()
    n_stable: int = 0
    freq_std_hz: float = 0.0
    damping_std: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "shape", MappingProxyType(dict(self.shape)))

    def shape_vector(self, channels: Sequence[str]) -> NDArray[np.complex128]:
        return np.array([self.shape.get(c, 0.0) for c in channels], complex)

    def to_json(self) -> dict[str, object]:
        return {"freq_hz": self.freq_hz, "damping_ratio": self.damping_ratio,
                "shape": {k: [float(np.real(v)), float(np.imag(v))] for k, v in self.shape.items()},
                "moves_with_speed": self.moves_with_speed, "why": self.why, "speed_exponent": self.speed_exponent,
                "freq_hz_by_speed": [list(p) for p in self.freq_hz_by_speed], "n_stable": self.n_stable,
                "freq_std_hz": self.freq_std_hz, "damping_std": self.damping_std}


@dataclass(frozen=True, slots=True, eq=False)
class OMAResult:
    """Result of :func:`operational_modes`: the modes, the rejected order-locked poles, the diagram."""

    modes: tuple[IdentifiedMode, ...]
    rejected: tuple[IdentifiedMode, ...]
    stabilisation: StabilisationDiagram
    channels: tuple[str, ...]
    band_hz: tuple[float, float]
    method: str
    removed_orders: tuple[float, ...]  # wheel orders subtracted before identification
    speed_kmh: tuple[float, float] | None
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame([{"freq_hz": m.freq_hz, "damping_ratio": m.damping_ratio,
                              "moves_with_speed": m.moves_with_speed, "why": m.why} for m in self.modes])

    def to_json(self) -> dict[str, object]:
        return {"modes": [m.to_json() for m in self.modes], "band_hz": list(self.band_hz), "method": self.method,
                "channels": list(self.channels), "rejected": [m.to_json() for m in self.rejected],
                "removed_orders": list(self.removed_orders),
                "speed_kmh": list(self.speed_kmh) if self.speed_kmh else None,
                "params": {k: v for k, v in self.params.items() if np.isscalar(v) or isinstance(v, (list, tuple))}}


# =================================================================================================
# preparation: periodic part out, band, resampling
# =================================================================================================
def candidate_orders(config: ModelConfig | None) -> list[float]:
    """Wheel orders of the lines a running drivetrain makes: mesh harmonics 1-3, pinion orders 1-2,
    wheel orders 1-3, and the config's polygon orders and pinion orders."""
    from ..config import SEED_DRIVETRAIN

    dt = config.drivetrain if config is not None else SEED_DRIVETRAIN
    out = [float(h * dt.gear_teeth) for h in (1, 2, 3)] + [dt.ratio, 2 * dt.ratio, 1.0, 2.0, 3.0]
    if config is not None:
        out += [float(o) for o in config.excitations.polygon_orders]
        out += [float(o) * dt.ratio for o in config.excitations.pinion_orders]
        out += [float(h * dt.gear_teeth) for h in config.excitations.mesh_harmonics]
    return sorted(set(round(o, 9) for o in out))


def _detected_orders(ch: Channel, speed: SpeedReference, max_order: float) -> list[float]:
    """Significant lines of the channel's wheel-order spectrum (blocks of 32 revolutions)."""
    from .orders import order_spectrum
    from .spectra import find_peaks

    spr = max(16, 2 ** math.ceil(math.log2(2 * max_order / 0.8)))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            o = order_spectrum(ch, speed, max_order=max_order, samples_per_rev=spr, window="hann", revs_per_block=32)
    except VibkitError as exc:
        log.info("order spectrum of %s skipped: %s", ch.name, exc)
        return []
    # a line of a 32-revolution block spectrum is one order bin wide; a resonance is many orders wide
    return [p.position for p in find_peaks(o.orders, o.amplitude, min_separation_bins=2, max_peaks=20)
            if p.prominence_db > 10.0]


def _removable(orders: Sequence[float], f_lo: float, f_hi: float, band: tuple[float, float], fs: float,
               bandwidth_hz: float) -> list[float]:
    """Orders whose frequency range [o f_lo, o f_hi] enters the band and stays in [2 B, 0.98 fs/2].

    Earlier orders take precedence: a later one closer than the bandwidth (at the lowest speed) to
    one kept is the same line (a detected peak of a known order)."""
    out: list[float] = []
    for o in orders:
        lo, hi = o * f_lo, o * f_hi
        if hi < band[0] * 0.9 or lo > band[1] * 1.1:
            continue
        if lo < 2 * bandwidth_hz or hi > 0.98 * fs / 2:
            log.info("order %.4g (%.1f-%.1f Hz) not removed: outside [2 B, 0.98 fs/2]", o, lo, hi)
            continue
        # two lines closer than the bandwidth are one for the filter
        if any(abs(o - k) * f_lo < bandwidth_hz for k in out):
            continue
        out.append(o)
    return sorted(out)


def _band_resample(y: NDArray[np.float64], fs: float, band: tuple[float, float]) -> tuple[NDArray[np.float64], float]:
    from fractions import Fraction

    from scipy.signal import butter, resample_poly, sosfiltfilt

    target = min(fs, 2.5 * band[1])
    frac = Fraction(target / fs).limit_denominator(64)
    if frac >= 1:
        frac = Fraction(1)
    if frac < 1:
        y = resample_poly(y, frac.numerator, frac.denominator, axis=-1)
    fs2 = fs * frac.numerator / frac.denominator
    lo = band[0] / (fs2 / 2)
    hi = min(band[1] * 1.05 / (fs2 / 2), 0.95)
    sos = butter(8, [lo * 0.95, hi], btype="band", output="sos") if lo > 1e-4 else butter(8, hi, output="sos")
    return sosfiltfilt(sos, y, axis=-1), fs2


def _check_band(band: tuple[float, float] | None, fs: float, where: str) -> tuple[float, float]:
    if band is None:
        return (max(5.0, fs / 200.0), 0.4 * fs)
    lo, hi = (float(band[0]), float(band[1]))
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ParameterError(f"--band {lo:g} {hi:g}: need 0 < LO < HI (Hz)")
    if hi > 0.45 * fs:
        raise ParameterError(f"--band {lo:g} {hi:g}: HI is above the usable band of {where} (0.45 fs = {0.45 * fs:g} Hz)")
    if hi / lo < 1.2:
        raise ParameterError(f"--band {lo:g} {hi:g}: too narrow (HI / LO must be at least 1.2)")
    return lo, hi


# =================================================================================================
# public analyses
# =================================================================================================
def operational_modes(channels: Sequence[Channel], speed: SpeedReference | None = None, *,
                      band_hz: tuple[float, float] | None = None, orders: Sequence[float] = (),
                      detect_orders: bool = True, remove: bool = True, bandwidth_hz: float = 2.0, max_order: int = 60,
                      block_rows: int | None = None, n_windows: int = 3) -> OMAResult:
    """Modes of the structure from the response `channels` of one run (SSI-cov, module docstring).

    Parameters
    ----------
    channels : sequence of Channel
        At least two response channels of one sample rate, recorded together.
    speed : SpeedReference or None
        Wheel rotation; None: no order line is removed and movement with speed is not tested.
    band_hz : (lo, hi) or None
        Band analysed; None: ``(max(5, fs/200), 0.4 fs)``.
    orders : sequence of float
        Wheel orders to remove (besides the detected ones); :func:`candidate_orders` gives the
        drivetrain's.
    detect_orders : bool
        Also remove the significant lines of the wheel-order spectra of the two strongest channels.
    remove : bool
        Remove the order lines (False: they only serve the harmonic test, step 5).
    bandwidth_hz : float
        Vold–Kalman bandwidth of the removal.
    max_order : int
        Largest model order of the stabilisation diagram (even).
    block_rows : int or None
        Block rows ``i``; None: enough for the largest order and for the band's
        lowest frequency (lags to one period of it), at most 60 (or what the largest order needs).
    n_windows : int
        Speed windows of the harmonic test.

    Returns
    -------
    OMAResult

    Raises
    ------
    ParameterError
        Fewer than two channels; channels of different sample rates; a band outside the usable
        band; a record too short for the block rows.
    """
    chans = list(channels)
    if len(chans) < 2:
        raise ParameterError(f"mode shapes need at least two response channels, got {len(chans)}"
                             + (f" ({chans[0].name!r})" if chans else "") + ": give [channels] response in --config")
    fs = chans[0].fs
    for c in chans[1:]:
        if c.fs != fs:
            raise ParameterError(f"channel {c.name!r} is sampled at {c.fs:g} Hz, channel {chans[0].name!r} at {fs:g} Hz: "
                                 "the response channels of modes must share a sample rate")
    band = _check_band(band_hz, fs, f"channel {chans[0].name!r}")
    if isinstance(max_order, bool) or max_order < 4:
        raise ParameterError(f"{max_order=} must be an integer >= 4")
    max_order = int(max_order) // 2 * 2
    t0 = max(c.start_time for c in chans)
    t1 = min(c.end_time for c in chans)
    if t1 - t0 <= 0:
        raise ParameterError("the response channels do not overlap in time")
    chans = [c.slice_time(t0, t1) for c in chans]
    n = min(c.n_samples for c in chans)
    removed: list[float] = []
    cand = list(orders)
    v_range = None
    if speed is not None:
        mask = (speed.t >= t0) & (speed.t <= t1)
        f_w = speed.wheel_hz[mask] if mask.sum() >= 2 else speed.wheel_hz_at(np.array([t0, t1]))
        f_lo, f_hi = float(f_w.min()), float(f_w.max())
        v_range = (float(f_lo * 2 * np.pi * speed.wheel_radius_m * 3.6), float(f_hi * 2 * np.pi * speed.wheel_radius_m * 3.6))
        if detect_orders and f_hi > 0:  # on the two strongest channels (one order spectrum each)
            for c in sorted(chans, key=lambda c: -float(np.nanstd(c.values)))[:2]:
                cand += _detected_orders(c, speed, min(0.4 * fs / f_hi, 1.1 * band[1] / max(f_hi, 1e-9)))
        if f_lo > 0 and remove:
            removed = _removable(cand, f_lo, f_hi, band, fs, bandwidth_hz)
        if removed:
            from .vold_kalman import remove_orders

            # one factorisation per block for every channel (the filter's matrix depends on the phases only)
            chans = remove_orders([c if c.n_samples == n else c.with_values(c.values[:n]) for c in chans], speed,
                                  removed, bandwidth_hz=bandwidth_hz)
    names = tuple(c.name for c in chans)
    y = np.vstack([c.values[:n] for c in chans])
    if not np.isfinite(y).all():
        raise ParameterError(f"channels {', '.join(names)}: NaN samples; cut the stretch out first")
    y = y - y.mean(axis=1, keepdims=True)
    yb, fs2 = _band_resample(y, fs, band)
    edge = min(yb.shape[1] // 20, round(0.2 * fs2))  # filter transients at the ends
    yb = yb[:, edge: yb.shape[1] - edge]
    yb = yb / yb.std(axis=1, keepdims=True)  # channels weighted alike (shapes rescaled below)
    scale = np.array([np.std(c.values[:n]) for c in chans])
    l_ = len(chans)
    i = block_rows or int(min(max(60, math.ceil(max_order / l_) + 2), max(math.ceil(max_order / l_) + 2, math.ceil(fs2 / band[0]))))
    found, diag = stabilised_modes(yb, fs2, band, max_order=max_order, block_rows=i)
    from scipy.signal import csd

    nper = min(yb.shape[1], 2 ** int(math.log2(max(64, fs2))))
    fpsd, pxx = csd(yb[:, None, :], yb[None, :, :], fs=fs2, nperseg=nper, axis=-1)
    sv = np.linalg.svd(np.moveaxis(pxx, -1, 0), compute_uv=False)[:, 0]
    diag = StabilisationDiagram(diag.order, diag.freq_hz, diag.damping_ratio, diag.status, fpsd, sv)
    windows = _window_modes(yb, fs2, t0 + edge / fs2, speed, band, max_order, i, n_windows) if speed is not None else []
    modes, rejected = [], []
    for m in found:
        shape_raw = m["phi"] * scale  # back to the channels' units (up to one complex factor)
        shape = {nm: complex(v) for nm, v in zip(names, normalise_shape(shape_raw), strict=True)}
        moves, why, expo, by_speed = _harmonic_test(m, windows, speed, cand, v_range)
        im = IdentifiedMode(m["f"], m["z"], shape, moves, why, expo, by_speed, m["n"], m["f_std"], m["z_std"])
        (rejected if moves else modes).append(im)
    params = {"block_rows": i, "max_order": max_order, "fs_identification": fs2, "bandwidth_hz": bandwidth_hz,
              "n_windows": len(windows), "samples": int(yb.shape[1])}
    return OMAResult(tuple(modes), tuple(rejected), diag, names, band, "ssi-cov", tuple(removed), v_range, params)


def _window_modes(yb: NDArray[np.float64], fs2: float, t_first: float, speed: SpeedReference,
                  band: tuple[float, float], max_order: int, block_rows: int, n_windows: int
                  ) -> list[tuple[tuple[float, float, float], list[dict[str, object]]]]:
    """((mean, min, max speed), modes) of each time window of the residual."""
    n = yb.shape[1]
    w = n // max(1, n_windows)
    out = []
    if w < 40 * block_rows:
        return out
    for k in range(n_windows):
        seg = yb[:, k * w:(k + 1) * w]
        tt = t_first + (k * w + np.arange(0, w, max(1, w // 200))) / fs2
        vv = speed.speed_kmh_at(tt)
        try:
            got, _ = stabilised_modes(seg, fs2, band, max_order=max_order, block_rows=block_rows)
        except (VibkitError, np.linalg.LinAlgError) as exc:  # a window too short or too poor: left out
            log.info("speed window %d left out: %s", k, exc)
            continue
        out.append(((float(np.mean(vv)), float(vv.min()), float(vv.max())), got))
    return out


def _harmonic_test(m: dict[str, object], windows: list[tuple[tuple[float, float, float], list[dict[str, object]]]],
                   speed: SpeedReference | None, orders: Sequence[float], v_range: tuple[float, float] | None
                   ) -> tuple[bool, str, float | None, tuple[tuple[float, float], ...]]:
    """(moves_with_speed, why, speed exponent, (speed, freq) per window) of one mode (module docstring, step 5)."""
    f0 = float(m["f"])  # type: ignore[arg-type]
    z0 = float(m["z"])  # type: ignore[arg-type]
    if speed is None or v_range is None:
        return False, "no speed reference: order lines not removed and movement with speed not tested", None, ()
    def same_damping(z: float) -> bool:  # within a factor 3, or both below an order line's
        return (1 / 3 < z / max(z0, 1e-12) < 3) or (z < LINE_DAMPING and z0 < LINE_DAMPING)

    pts, ranges = [], []
    for (v, v_lo, v_hi), ms in windows:
        near = [q for q in ms if abs(float(q["f"]) - f0) / f0 < WINDOW_SPREAD  # type: ignore[arg-type]
                and same_damping(float(q["z"]))  # type: ignore[arg-type]
                and mac(q["phi"], m["phi"]) > 0.8]  # type: ignore[arg-type]
        if near:
            best = min(near, key=lambda q: abs(float(q["f"]) - f0))  # type: ignore[arg-type]
            pts.append((v, float(best["f"])))  # type: ignore[arg-type]
            ranges.append((v_lo, v_hi))
    vs = np.array([p[0] for p in pts])
    if len(pts) >= 2 and (vs.max() - vs.min()) / vs.mean() >= SPEED_SPAN_MIN:
        fr = np.array([p[1] for p in pts])
        expo = float(np.polyfit(np.log(vs), np.log(fr), 1)[0])
        spread = (fr.max() - fr.min()) / f0 * 100
        dv = (vs.max() - vs.min()) / vs.min() * 100
        return (False, f"stays at {f0:.1f} Hz (spread {spread:.2f} %) over {len(pts)} windows of {vs.min():.0f}-"
                       f"{vs.max():.0f} km/h, where an order line would move {dv:.0f} % (f ~ v^{expo:.2f})",
                expo, tuple(pts))
    # not seen over a speed range wide enough to tell by movement: does an order line pass its
    # frequency (within 1 %) in every window where it was seen (in the whole run when in none)?
    ranges = ranges or [v_range]
    kmh = 2 * np.pi * speed.wheel_radius_m * 3.6

    def on_line(o: float) -> bool:
        return all(o * lo / kmh * (1 - LINE_TOL) <= f0 <= o * hi / kmh * (1 + LINE_TOL) for lo, hi in ranges)

    near_o = [o for o in orders if on_line(o)]
    where = (f"seen in {len(pts)} speed window(s) of {min(r[0] for r in ranges):.0f}-{max(r[1] for r in ranges):.0f}"
             " km/h only" if pts else f"not seen in the speed windows ({v_range[0]:.0f}-{v_range[1]:.0f} km/h)")
    if near_o and z0 < LINE_DAMPING:
        return (True, f"{where}, on the line of wheel order {near_o[0]:g} there, with damping {z0 * 100:.2f} %: an "
                      "order line", None, tuple(pts))
    if near_o:
        return (False, f"{where}, near wheel order {near_o[0]:g} but damped {z0 * 100:.1f} % (an order line is "
                       f"not): movement not tested", None, tuple(pts))
    return (False, f"{where}: movement not tested; no order line of the drivetrain within {LINE_TOL * 100:g} % there",
            None, tuple(pts))


def identify_modes(recording: Recording, config: ModelConfig | None = None, band: tuple[float, float] | None = None,
                   *, channels: Sequence[str] | None = None, speed: SpeedReference | None = None,
                   max_order: int = 60) -> list[IdentifiedMode]:
    """The modes of `recording` (moves_with_speed False only): :func:`operational_analysis` made simple.

    For the diagnosis: response channels from ``[channels] response`` (else the acceleration
    channels), speed from the config's tacho/speed channel when there is one, order lines of the
    drivetrain removed.
    """
    return list(operational_analysis(recording, config, band, channels=channels, speed=speed,
                                     max_order=max_order).modes)


def operational_analysis(recording: Recording, config: ModelConfig | None = None,
                         band: tuple[float, float] | None = None, *, channels: Sequence[str] | None = None,
                         speed: SpeedReference | None = None, max_order: int = 60,
                         use_speed: bool = True, **options: object) -> OMAResult:
    """:func:`operational_modes` on a Recording with its config (channels, speed, drivetrain orders).

    `options` go to :func:`operational_modes` (``detect_orders``, ``n_windows``, ``block_rows``...).
    """
    from ..config import ModelConfig as _MC

    cfg = config if config is not None else _MC()
    names = list(channels) if channels else (list(cfg.channels.response)
                                             or [c.name for c in recording.by_role("acceleration")])
    src = recording.source_name or "recording"
    for nm in names:
        if nm not in recording:
            from ..errors import nearest

            raise ParameterError(f"{src}: response channel {nm!r} is not in the recording{nearest(nm, recording.names)}")
    if len(names) < 2:
        raise ParameterError(f"{src}: mode shapes need at least two response channels, found "
                             f"{names or 'none'} ([channels] response of --config, or channels with role 'acceleration')")
    if speed is None and use_speed:
        from .speed import speed_reference

        cm = cfg.channels
        if cm.tacho or cm.speed or recording.by_role("tacho") or recording.by_role("speed"):
            speed = speed_reference(recording, cfg)
    return operational_modes([recording[n] for n in names], speed, band_hz=band, orders=candidate_orders(cfg),
                             max_order=max_order, **options)  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True, eq=False)
class TrackedMode:
    """One mode followed across runs: its frequency and damping in each run (None where not found),
    its MAC to the first run's shape, and the frequency shift from the first to the last run found."""

    freq_hz: tuple[float | None, ...]
    damping_ratio: tuple[float | None, ...]
    mac: tuple[float | None, ...]
    shift_pct: float | None
    labels: tuple[str, ...]

    def to_json(self) -> dict[str, object]:
        return {"freq_hz_by_run": dict(zip(self.labels, self.freq_hz, strict=True)),
                "damping_ratio_by_run": dict(zip(self.labels, self.damping_ratio, strict=True)),
                "mac_to_first": dict(zip(self.labels, self.mac, strict=True)), "shift_pct": self.shift_pct}


def track_modes(runs: Sequence[Sequence[IdentifiedMode]], *, labels: Sequence[str] | None = None,
                max_shift: float = 0.15, min_mac: float = 0.8) -> list[TrackedMode]:
    """The same modes across runs (torques, speeds): each mode of the first run paired in every other
    run with the mode of MAC > `min_mac` and frequency within `max_shift` (relative) that has the
    highest ``MAC - |df| / f``; each run's mode is used once. ``shift_pct`` is ``100 (f_last / f_first - 1)``.

    Shapes are compared over the channels the two modes share.
    """
    labs = tuple(labels) if labels is not None else tuple(f"run {k + 1}" for k in range(len(runs)))
    if len(labs) != len(runs):
        raise ParameterError(f"labels has {len(labs)} entries for {len(runs)} runs")
    if not runs:
        return []
    used: list[set[int]] = [set() for _ in runs]
    out = []
    for m0 in runs[0]:
        fr: list[float | None] = [m0.freq_hz]
        zr: list[float | None] = [m0.damping_ratio]
        mr: list[float | None] = [1.0]
        for k in range(1, len(runs)):
            best, score = None, -np.inf
            for j, m in enumerate(runs[k]):
                if j in used[k]:
                    continue
                common = [c for c in m0.shape if c in m.shape]
                mc = mac(m0.shape_vector(common), m.shape_vector(common)) if len(common) >= 2 else 1.0
                df = abs(m.freq_hz - m0.freq_hz) / m0.freq_hz
                if mc > min_mac and df < max_shift and mc - df > score:
                    best, score = j, mc - df
            if best is None:
                fr.append(None)
                zr.append(None)
                mr.append(None)
            else:
                used[k].add(best)
                m = runs[k][best]
                common = [c for c in m0.shape if c in m.shape]
                fr.append(m.freq_hz)
                zr.append(m.damping_ratio)
                mr.append(mac(m0.shape_vector(common), m.shape_vector(common)) if len(common) >= 2 else None)
        last = next((f for f in reversed(fr) if f is not None), None)
        shift = 100.0 * (last / m0.freq_hz - 1.0) if last is not None and len([f for f in fr if f]) > 1 else None
        out.append(TrackedMode(tuple(fr), tuple(zr), tuple(mr), shift, labs))
    return out
