"""Computed order tracking: angle-domain resampling, order spectrum, order maps and cuts.

:func:`angle_resample` turns a time signal into samples at constant shaft-angle increments
(`samples_per_rev` per revolution of the shaft of `shaft_order` wheel orders), segment by segment
of the :class:`~vibkit.dsp.speed.SpeedReference` (gaps are never bridged):

1. the signal is first resampled at ``m * samples_per_rev`` per revolution, with the smallest
   integer ``m <= 8`` for which ``(m - 1/2) * samples_per_rev * f_min >= fs / 2``: whatever the
   signal holds below fs/2 then folds, at every speed of the segment, only to orders above
   ``samples_per_rev / 2``, which step 3 removes. When ``m`` would exceed 8 (a very wide speed
   range), a zero-delay Kaiser low-pass at ``(m - 1/2) * samples_per_rev * f_min`` is applied in
   time first. Each chunk of 2**20 angle samples takes the ``m`` of its own slowest speed (at most
   the segment's);
2. the sample time of each target angle comes from the exact inverse of the reference's integrated
   (piecewise-linear) rotation frequency; the signal is interpolated there with a local cubic
   B-spline (interpolating, O(n), 4 coefficients per point) — never ``np.interp``, never a global
   spline object;
3. anti-aliasing in the order domain: a linear-phase Kaiser FIR over angle samples (pass band
   0.8 x, stop band 1.0 x the order Nyquist ``samples_per_rev / 2``, 70 dB) followed by
   decimation by ``m``. Being in the angle domain, the filter follows the speed: every order up
   to ``0.8 * samples_per_rev / 2`` passes (ripple < 0.1 %) at every speed
   (``params["order_passband"]``, lowered only by the time Nyquist ``fs / (2 f_max)``);
   everything above ``samples_per_rev / 2`` is removed.

Order spectra, speed-order maps and order cuts are FFTs of blocks of whole revolutions of the
angle signal, scaled exactly as :mod:`vibkit.dsp.spectra` (``"peak"``/``"rms"``).
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError, nearest
from ..recording import Channel
from .speed import SpeedReference
from .stft import Window, stft, window_array
from .threads import max_threads

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = ["AngleSignal", "OrderCut", "OrderMap", "OrderSpectrum", "SpeedFrequencyMap", "angle_resample",
           "order_cut", "order_map", "order_spectrum", "speed_frequency_map"]

OrderScaling = Literal["peak", "rms"]
_KMH = 2 * np.pi * 3.6
_CHUNK = 1 << 20  # angle samples per kernel call (bounds the temporaries)


def _frozen(d: Mapping[str, object]) -> Mapping[str, object]:
    return MappingProxyType(dict(d))


# =================================================================================================
# angle resampling
# =================================================================================================
@dataclass(frozen=True, slots=True, eq=False)
class AngleSignal:
    """A signal sampled at constant angle increments of one shaft.

    Attributes
    ----------
    revs : ndarray, shape (n,)
        Shaft angle in revolutions (since the speed reference's start) of each sample.
    values : ndarray, shape (n,)
        Samples in `unit`.
    samples_per_rev : int
    shaft_order : float
        The shaft's rotation in wheel orders.
    shaft_hz : ndarray, shape (n,)
        Shaft rotation frequency at each sample, in rev/s.
    unit, channel : str
    segment : ndarray, shape (n,), int
        Index of the valid speed segment each sample belongs to (the angle jumps between segments).
    params : Mapping
    """

    revs: NDArray[np.float64]
    values: NDArray[np.float64]
    samples_per_rev: int
    shaft_order: float
    shaft_hz: NDArray[np.float64]
    unit: str
    channel: str
    segment: NDArray[np.int32]
    wheel_radius_m: float = 0.43
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _frozen(self.params))

    @property
    def n_revs(self) -> float:
        return self.revs.size / self.samples_per_rev

    @property
    def speed_kmh(self) -> NDArray[np.float64]:
        """Vehicle speed at each sample."""
        return self.shaft_hz / self.shaft_order * _KMH * self.wheel_radius_m

    def segment_slices(self) -> list[slice]:
        """Slices of the samples of each segment."""
        if self.segment.size == 0:
            return []
        cut = np.flatnonzero(np.diff(self.segment)) + 1
        b = np.concatenate([[0], cut, [self.segment.size]])
        return [slice(int(i), int(j)) for i, j in itertools.pairwise(b)]


def _check_int(name: str, v: object, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
        raise ParameterError(f"{name}={v!r} must be an integer >= {lo}")
    return int(v)


def _check_pos(name: str, v: float) -> float:
    if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0):
        raise ParameterError(f"{name}={v!r} must be a finite number > 0")
    return float(v)


def _aa_filter(x: NDArray[np.float64], fs: float, stop_hz: float) -> tuple[NDArray[np.float64], int]:
    """Zero-delay Kaiser low-pass: pass band to 0.8 `stop_hz`, >= 80 dB from `stop_hz`."""
    from scipy.signal import firwin, kaiserord, oaconvolve

    width = 0.2 * stop_hz / (fs / 2)
    numtaps, beta = kaiserord(80.0, width)
    numtaps |= 1  # odd: integer delay
    if numtaps >= x.size:
        return x, 0
    h = firwin(numtaps, 0.9 * stop_hz, window=("kaiser", beta), fs=fs)
    y = oaconvolve(x, h, mode="same")
    return y, numtaps


def _order_filter(m: int) -> NDArray[np.float64]:
    """Order-domain low-pass for decimation by m: pass 0.8, stop 1.0 of the decimated Nyquist,
    70 dB; odd length with (numtaps - 1) a multiple of 2 m (zero delay after decimation)."""
    from scipy.signal import firwin, kaiserord

    numtaps, beta = kaiserord(70.0, 0.2 / m)  # transition width relative to the input Nyquist
    numtaps = 2 * m * math.ceil((numtaps - 1) / (2 * m)) + 1
    return firwin(numtaps, 0.9 / m, window=("kaiser", beta))


def _chunk_oversampling(fs_content: float, ts: NDArray, fs_: NDArray, cum: NDArray, r0: float, k_lo: int, k_hi: int,
                        spr: int, m: int) -> int:
    """The smallest oversampling <= `m` whose folding stays above spr/2 at the slowest speed of angle samples
    k_lo..k_hi (rule of the module docstring, step 1, for that stretch alone); 1 where the shaft turns so
    fast that ``spr * f >= fs``: the signal holds no order above spr/2 there, nothing can fold."""
    if m == 1:
        return 1
    i0 = max(0, int(np.searchsorted(cum, k_lo / spr - r0, side="right")) - 1)
    i1 = min(cum.size - 1, int(np.searchsorted(cum, k_hi / spr - r0, side="right")))
    f_lo = float(fs_[i0:i1 + 1].min())  # the bracketing reference points: a lower bound of the stretch's speed
    return int(min(m, max(1, math.ceil(fs_content / (2 * spr * f_lo) + 0.5))))


def _resample_segment(coef: NDArray[np.float64], t_first: float, fs_eff: float, ts: NDArray, fs_: NDArray,
                      cum: NDArray, r0: float, k0: int, n_out: int, spr: int, m: int, fs_content: float
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """Angle samples k0..k0+n_out-1 (1/spr rev apart); with m > 1 resampled at m spr and
    low-passed + decimated in the order domain, chunk by chunk (memory bounded).

    Each chunk takes the oversampling its own slowest speed needs (:func:`_chunk_oversampling`, at most
    `m`): on a run-up from 100 to 320 km/h at 10 kHz and 256/rev the first chunks need 3, the rest 2,
    and none where ``spr * f >= fs``; the pass band is the same (the order filter's ripple is < 0.03 %).
    The chunks are independent (each reads its own margin of the filter's half length) and the kernels
    release the GIL: they run on up to 4 threads, each writing its own slice (an hour: 0.7 -> 0.4 s on
    2 cores; the same values whatever the number of threads)."""
    from concurrent.futures import ThreadPoolExecutor

    from ._kernels import fir_decimate, resample_revs

    vals = np.empty(n_out)
    hz = np.empty(n_out)
    filters = {mc: _order_filter(mc) for mc in range(2, m + 1)}

    def chunk(c0: int) -> None:
        c1 = min(n_out, c0 + _CHUNK // m)
        mc = _chunk_oversampling(fs_content, ts, fs_, cum, r0, k0 + c0, k0 + c1 - 1, spr, m)
        if mc == 1:
            vals[c0:c1], hz[c0:c1] = resample_revs(coef, t_first, fs_eff, ts, fs_, cum, k0 + c0, c1 - c0, 1.0 / spr, r0)
            return
        h = filters[mc]
        d = (h.size - 1) // 2
        jmin, jmax = mc * k0, mc * (k0 + n_out - 1)
        j_lo, j_hi = mc * (k0 + c0) - d, mc * (k0 + c1 - 1) + d
        a, b = max(j_lo, jmin), min(j_hi, jmax)
        v, f = resample_revs(coef, t_first, fs_eff, ts, fs_, cum, a, b - a + 1, 1.0 / (spr * mc), r0)
        hz[c0:c1] = f[mc * (k0 + c0) - a::mc][: c1 - c0]
        if a > j_lo or b < j_hi:  # segment ends: mirror
            v = np.pad(v, (a - j_lo, j_hi - b), mode="reflect")
        # y[k] = sum_i h[i] v[(q0 + k) m - i], centred on hi-rate index m (k0 + c0 + k)
        vals[c0:c1] = fir_decimate(v, h, mc, 2 * d // mc, c1 - c0)

    starts = range(0, n_out, _CHUNK // m)
    threads = min(4, max_threads(), len(starts))
    if threads > 1:
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(chunk, starts))  # list(): a chunk's exception is raised here
    else:
        for c0 in starts:
            chunk(c0)
    return vals, hz, int(filters[m].size) if m > 1 else 0


def _valid_spans(speed: SpeedReference, shaft_order: float, f_floor: float,
                 t_lo: float, t_hi: float) -> list[tuple[NDArray, NDArray]]:
    """Reference points (t, shaft_hz) of each valid span inside [t_lo, t_hi] with speed > floor."""
    spans = []
    for s0, s1 in speed.segments:
        a, b = max(s0, t_lo), min(s1, t_hi)
        if b <= a:
            continue
        m = (speed.t >= a) & (speed.t <= b)
        t = speed.t[m]
        f = speed.wheel_hz[m] * shaft_order
        # include exact span ends
        if t.size == 0 or t[0] > a:
            t = np.concatenate([[a], t])
            f = np.concatenate([[speed.wheel_hz_at(a) * shaft_order], f])
        if t[-1] < b:
            t = np.concatenate([t, [b]])
            f = np.concatenate([f, [speed.wheel_hz_at(b) * shaft_order]])
        ok = f > f_floor
        from .speed import _runs

        for i, j in _runs(ok):
            if j - i >= 2:
                spans.append((t[i:j], f[i:j]))
    return spans


def angle_resample(x: Channel, speed: SpeedReference, *, samples_per_rev: int = 256, shaft_order: float = 1.0,
                   anti_alias: bool = True, min_speed_kmh: float = 2.0, upsample: int = 1) -> AngleSignal:
    """Resample `x` at constant angle increments of a shaft (computed order tracking).

    Parameters
    ----------
    x : Channel
        Time signal.
    speed : SpeedReference
        Wheel rotation over time; only its valid segments are used.
    samples_per_rev : int
        Angle samples per revolution of the shaft (orders up to samples_per_rev / 2).
    shaft_order : float
        The shaft whose revolutions count, in wheel orders (1 wheel, gear ratio pinion,
        gear teeth mesh).
    anti_alias : bool
        Apply the low-pass matched to each segment's lowest speed (see the module docstring).
    min_speed_kmh : float
        Stretches slower than this (standstill) are left out.
    upsample : int
        Time-domain upsampling factor (1..4, polyphase Kaiser FIR) before the cubic interpolation,
        whose amplitude droop is < 0.6 % below 0.2 fs but 1.7 % at 0.25 fs and 17 % at 0.4 fs;
        ``upsample=2`` keeps content up to 0.4 fs within 0.6 %.

    Returns
    -------
    AngleSignal
        ``params["order_passband"]``: orders reproduced within ~0.6 % at every speed.

    Raises
    ------
    ParameterError
        Bad parameters, or no overlap between the signal and the valid speed segments.
    """
    spr = _check_int("samples_per_rev", samples_per_rev, 4)
    shaft_order = _check_pos("shaft_order", shaft_order)
    up = _check_int("upsample", upsample, 1)
    if up > 4:
        raise ParameterError(f"{upsample=} must be 1..4")
    if not isinstance(x, Channel):
        raise ParameterError(f"x must be a Channel, got {type(x).__name__}")
    if not isinstance(speed, SpeedReference):
        raise ParameterError(f"speed must be a SpeedReference, got {type(speed).__name__}")
    from scipy.ndimage import spline_filter1d

    from ._kernels import bspline_coefficients

    f_floor = min_speed_kmh / (_KMH * speed.wheel_radius_m) * shaft_order
    spans = _valid_spans(speed, shaft_order, f_floor, x.start_time, x.end_time - 1.0 / x.fs)
    if not spans:
        raise ParameterError(
            f"channel {x.name!r} ({x.start_time:.3f}-{x.end_time:.3f} s) does not overlap the valid segments of "
            f"the speed reference {list(speed.segments)[:3]} above {min_speed_kmh:g} km/h")
    # absolute revolutions of the reference (continuous within a segment)
    values_all = x.data if (not x.is_scaled and x.data.dtype.kind == "f") else x.values
    n_nan = int(np.count_nonzero(np.isnan(values_all)))
    if n_nan:
        warnings.warn(f"channel {x.name!r}: {n_nan} NaN samples; angle samples near them are NaN", stacklevel=2)
    out_r, out_v, out_f, out_s = [], [], [], []
    seg_info = []
    for ts, fs_ in spans:
        i0 = max(0, math.ceil((ts[0] - x.start_time) * x.fs - 1e-9))
        i1 = min(x.n_samples, math.floor((ts[-1] - x.start_time) * x.fs + 1e-9) + 1)
        if i1 - i0 < 8:
            continue
        seg = values_all[i0:i1]
        nan_runs: list[tuple[int, int]] = []
        if n_nan and np.isnan(seg).any():  # zeros through the filters, NaN again around them below
            from .speed import _runs

            nan_runs = _runs(np.isnan(seg))
            seg = np.where(np.isnan(seg), 0.0, seg)
        f_min, f_max = float(fs_.min()), float(fs_.max())
        # oversampling m: content up to fs/2 resampled at m spr f_min per second folds to orders
        # above spr/2 (removed by the order-domain filter) iff (m - 1/2) spr f_min >= fs/2
        m = 1
        if anti_alias:
            m = int(min(8, max(1, math.ceil(x.fs / (2 * spr * f_min) + 0.5))))
        taps = 0
        # content above stop_hz would fold into the kept orders (only when m hit its cap)
        stop_hz = (m - 0.5) * spr * f_min if m > 1 else spr / 2 * f_min
        if anti_alias and stop_hz < 0.5 * x.fs:
            seg, taps = _aa_filter(seg, x.fs, stop_hz)
        if up > 1:
            from scipy.signal import resample_poly

            seg = resample_poly(seg, up, 1, window=("kaiser", 8.0))
        coef = (bspline_coefficients(seg) if seg.size >= 64
                else spline_filter1d(seg, order=3, mode="mirror", output=np.float64))
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (fs_[1:] + fs_[:-1]) * np.diff(ts))])
        r0 = float(speed.wheel_revs_at(ts[0]) * shaft_order)  # absolute angle of the span start
        t_first, t_last = x.start_time + i0 / x.fs, x.start_time + (i1 - 1) / x.fs
        ra = _revs_at(ts, fs_, cum, t_first) + r0
        rb = _revs_at(ts, fs_, cum, t_last) + r0
        k0, k1 = math.ceil(ra * spr - 1e-9), math.floor(rb * spr + 1e-9)
        if k1 - k0 < 4:
            continue
        n_out = k1 - k0 + 1
        vals, hz, order_taps = _resample_segment(coef, t_first, x.fs * up, ts, fs_, cum, r0, k0, n_out, spr, m,
                                                    x.fs)
        if nan_runs:
            # samples within the filters' reach of a NaN are NaN (time FIR half-length + spline
            # prefilter decay 0.27^k to 1e-6 in 11 samples; the order FIR's reach in revolutions)
            reach_s = (taps // 2 + 12) / x.fs
            reach_rev = (order_taps // 2 + 2) / (m * spr)
            for a_, b_ in nan_runs:
                ta, tb = t_first + a_ / x.fs - reach_s, t_first + (b_ - 1) / x.fs + reach_s
                ra_ = _revs_at(ts, fs_, cum, max(ta, float(ts[0]))) + r0 - reach_rev
                rb_ = _revs_at(ts, fs_, cum, min(tb, float(ts[-1]))) + r0 + reach_rev
                q0, q1 = max(0, math.floor(ra_ * spr) - k0), min(n_out, math.ceil(rb_ * spr) - k0 + 1)
                vals[q0:q1] = np.nan
        revs = np.arange(k0, k0 + n_out, dtype=np.float64)
        revs /= spr  # in place: a 2e7-sample segment's second array is 0.1 s of fresh pages
        out_r.append(revs)
        out_v.append(vals)
        out_f.append(hz)
        out_s.append(np.full(n_out, len(seg_info), np.int32))
        passband = spr / 2 * (0.8 if (m > 1 or taps) else 1.0)
        aliasing = (not anti_alias) and spr * f_min < x.fs  # content above spr f_min / 2 may fold
        if taps:  # time pre-filter at the lowest speed's angular Nyquist (m capped)
            passband = min(passband, 0.8 * stop_hz / f_max)
        passband = min(passband, (0.2 * up if up > 1 else 0.2) * x.fs / f_max, 0.45 * x.fs / f_max)
        seg_info.append({"t0": float(ts[0]), "t1": float(ts[-1]), "shaft_hz_min": f_min, "shaft_hz_max": f_max,
                         "oversampling": m, "time_filter_stop_hz": stop_hz if taps else None,
                         "time_filter_taps": taps, "order_filter_taps": order_taps,
                         "order_passband": float(passband), "aliasing_possible": bool(aliasing)})
    if not out_r:
        raise ParameterError(f"channel {x.name!r}: no speed segment spans 4 angle samples ({spr=})")
    def cat(parts: list[NDArray]) -> NDArray:
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    params = {"samples_per_rev": spr, "shaft_order": shaft_order, "anti_alias": anti_alias,
              "min_speed_kmh": min_speed_kmh, "upsample": up, "interpolation": "cubic B-spline (local)",
              "segments": seg_info,
              "order_passband": min(s["order_passband"] for s in seg_info), "nan_samples": n_nan,
              "speed_source": speed.source}
    return AngleSignal(cat(out_r), cat(out_v), spr, shaft_order, cat(out_f), x.unit, x.name, cat(out_s),
                       speed.wheel_radius_m, params)


def _revs_at(t: NDArray, f: NDArray, cum: NDArray, tq: float) -> float:
    i = int(np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2))
    dt = tq - t[i]
    s = (f[i + 1] - f[i]) / (t[i + 1] - t[i])
    return float(cum[i] + f[i] * dt + 0.5 * s * dt * dt)


# =================================================================================================
# block spectra in the angle domain
# =================================================================================================
def _check_window(window: str) -> None:
    from .stft import WINDOWS

    if window not in WINDOWS:
        raise ParameterError(f"{window=} is not one of {WINDOWS}{nearest(str(window), WINDOWS)}")


def _check_orders(x: Channel, speed: SpeedReference, max_order: float, spr: int, shaft_order: float) -> None:
    """Raise for orders that cannot exist; warn for orders attenuated at the top speed."""
    nyq_angle = spr / 2
    if max_order > nyq_angle:
        raise ParameterError(f"{max_order=} exceeds the Nyquist order {nyq_angle:g} of samples_per_rev={spr}")
    f = np.concatenate([speed.wheel_hz[(speed.t >= a) & (speed.t <= b)] for a, b in speed.segments]) * shaft_order
    f = f[f > 0]
    if f.size:
        nyq_low = x.fs / 2 / f.min()
        if max_order > nyq_low:
            v = f.min() / shaft_order * _KMH * speed.wheel_radius_m
            raise ParameterError(
                f"{max_order=} exceeds the Nyquist order {nyq_low:.1f} at the lowest speed ({v:.1f} km/h) of "
                f"channel {x.name!r} (fs={x.fs:g} Hz): that order is never recorded")


_FAST_FFT_ABOVE = 1 << 20  # one whole-record block longer than this is cut to a fast FFT length


def _fast_revs(n_revs: int, spr: int) -> int:
    """The largest number of revolutions <= `n_revs` whose block (``revs * spr`` samples) has a fast FFT
    length (no prime factor above 11): an hour at 256/rev is ~2e7 samples, whose FFT took 50 s when the
    length held a large prime and takes 1.3 s when it does not. At 1e4 revolutions and more the
    11-smooth numbers lie within 0.6 % of one another (0.15 % at 8e4), so at most that much of the
    record's end is left out."""
    def smooth(m: int) -> bool:
        for p in (2, 3, 5, 7, 11):
            while m % p == 0:
                m //= p
        return m == 1

    m = n_revs
    while m > 1 and not smooth(m * spr):
        m -= 1
    return m


def _blocks(a: AngleSignal, revs_per_block: int | None, overlap: float) -> tuple[int, list[tuple[int, int]]]:
    """Block length (samples) and [start, stop) of each block, inside segments."""
    spr = a.samples_per_rev
    slices = a.segment_slices()
    lens = [s.stop - s.start for s in slices]
    if revs_per_block is None:
        L = (max(lens) // spr) * spr
        if L > _FAST_FFT_ABOVE:
            L = _fast_revs(L // spr, spr) * spr
    else:
        L = revs_per_block * spr
    if L < spr:
        raise ParameterError(f"the angle signal holds fewer revolutions ({max(lens) / spr:.2f}) than one block")
    step = max(1, L - round(overlap * L))
    out = []
    for s in slices:
        n = s.stop - s.start
        if n < L:
            continue
        for b0 in range(s.start, s.stop - L + 1, step):
            out.append((b0, b0 + L))
    if not out:
        longest = max(lens) / spr
        raise ParameterError(f"{revs_per_block=} is longer than the longest speed segment ({longest:.1f} revolutions)")
    return L, out


def _fourstep_split(L: int) -> int | None:
    """The even divisor of `L` nearest below sqrt(L) (rows of the four-step transform), None if under 64."""
    for n1 in range(math.isqrt(L), 63, -1):
        if L % n1 == 0 and n1 % 2 == 0:
            return n1
    return None


def _rfft_bins(x: NDArray[np.float64], n_out: int) -> NDArray[np.complex128]:
    """Bins 0..n_out-1 of ``scipy.fft.rfft(x)``; a long `x` by the four-step algorithm.

    With ``L = N1 N2`` and x read as N1 rows of N2: real transforms down the columns, the twiddle
    factors, complex transforms along the rows, of which only ``N1 / 2 + 1`` are needed (the rest
    are their conjugates, the input being real), and the kept bins gathered in order. Each stage is
    a batch of short transforms that stays in cache and runs on every core (``threads.max_threads()``): an
    hour's 2e7-point block took 0.9 s as one rfft, 0.45 s this way on one core and 0.3 s on two; the
    same bins to 1e-15 of the largest."""
    from scipy import fft

    from ._kernels import fourstep_bins, fourstep_twiddle

    L = x.size
    n1 = _fourstep_split(L) if L > _FAST_FFT_ABOVE else None
    if n1 is None or L // n1 < 64:
        return fft.rfft(x)[:n_out]
    A = fft.rfft(x.reshape(n1, L // n1), axis=0, workers=max_threads())
    fourstep_twiddle(A, L)
    C = fft.fft(A, axis=1, workers=max_threads(), overwrite_x=True)
    del A
    return fourstep_bins(C, n1, n_out)


def _cosine_terms(window: str, L: int) -> tuple[float, ...] | None:
    """The general-cosine coefficients of `window` (``w = sum a_k cos(k x)``, x from -pi, periodic), or
    None for a window that is not one or a block too short for its terms to stay apart (L <= 2 K)."""
    from .stft import _COSINE_TERMS

    a = (1.0,) if window == "boxcar" else _COSINE_TERMS.get(window)
    return a if a is not None and L > 2 * (len(a) - 1) else None


def _block_powers(a: AngleSignal, L: int, blocks: list[tuple[int, int]], window: str, scaling: str,
                  max_order: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                                              float, int]:
    """Squared scaled amplitude per block (n_blocks, n_orders), block mean speeds, ENBW in orders.

    A general-cosine window (every one of :data:`~vibkit.dsp.stft.WINDOWS`) is applied to the kept bins of
    the block's transform (:func:`._kernels.cosine_windowed_power`) and the mean taken out of bin 0, instead of
    multiplying the samples: an hour's whole-record block is transformed where it lies, without the copy,
    the window's 2e7 points or the products (0.6 s of the 1.8 s this took; the same spectrum to rounding).
    Its sums are in closed form: ``sum w = L a_0``, ``sum w**2 = L (a_0**2 + sum_k a_k**2 / 2)``."""
    from scipy import fft

    from ._kernels import cosine_windowed_power

    spr = a.samples_per_rev
    # the kept orders only (rfftfreq of a whole-record block is 1e7 values, of which max_order's few are kept)
    n_keep = min(L // 2 + 1, int(np.floor((max_order + 1e-9) * L / spr)) + 1)
    orders = np.arange(n_keep) * (1.0 / (L * (1.0 / spr)))  # as np.fft.rfftfreq
    while n_keep > 1 and orders[-1] > max_order + 1e-9:
        n_keep -= 1
        orders = orders[:n_keep]
    terms = _cosine_terms(window, L)
    if terms is None:
        w = window_array(window, L)
        w_sum, w2_sum = float(w.sum()), float(np.sum(w**2))
    else:
        w_sum = L * terms[0]
        w2_sum = L * (terms[0] ** 2 + 0.5 * sum(t * t for t in terms[1:]))
    two = np.full(n_keep, 2.0)
    two[0] = 1.0
    if L % 2 == 0 and n_keep == L // 2 + 1:
        two[-1] = 1.0
    scale = two / w_sum
    if scaling == "rms":
        scale = scale / np.where(two == 2.0, np.sqrt(2.0), 1.0)
    scale2 = scale**2
    pw = np.empty((len(blocks), n_keep))
    spd = np.empty(len(blocks))
    k_kmh = _KMH * a.wheel_radius_m / a.shaft_order  # speed_kmh is a computed property: not per block
    for j0 in range(0, len(blocks), 256):
        chunk = blocks[j0:j0 + 256]
        if terms is not None and len(chunk) == 1:  # one block (the whole record): transformed in place
            seg = a.values[chunk[0][0]:chunk[0][1]][None, :]
        else:
            seg = np.stack([a.values[b0:b1] for b0, b1 in chunk])
        mean = seg.mean(axis=1)
        p = pw[j0:j0 + len(chunk)]
        if terms is None:
            seg -= mean[:, None]
            seg *= w
            X = fft.rfft(seg, axis=1, overwrite_x=True)[:, :n_keep]
            np.multiply(X.real, X.real, out=p)
            p += X.imag * X.imag
            p *= scale2
        elif len(chunk) == 1 and n_keep + len(terms) <= L // 2:  # the window reaches K bins past the kept
            X = _rfft_bins(seg[0], n_keep + len(terms))[None, :]
            X[:, 0] -= mean * L  # the DFT of x - mean
            cosine_windowed_power(X, np.asarray(terms), L, scale2, p)
        else:
            X = fft.rfft(seg, axis=1)
            X[:, 0] -= mean * L  # the DFT of x - mean
            cosine_windowed_power(X, np.asarray(terms), L, scale2, p)
        del seg, X
        spd[j0:j0 + len(chunk)] = [a.shaft_hz[b0:b1].mean() * k_kmh for b0, b1 in chunk]
    bad = ~np.isfinite(pw).all(axis=1)
    n_nan = int(bad.sum())
    enbw_orders = spr * w2_sum / w_sum**2
    return orders, pw, spd, float(enbw_orders), n_nan


# =================================================================================================
# results
# =================================================================================================
@dataclass(frozen=True, slots=True, eq=False)
class OrderSpectrum:
    """Amplitude against order of one shaft.

    Attributes
    ----------
    orders : ndarray, shape (n_orders,)
        In orders of the shaft (``params["shaft_order"]`` wheel orders per shaft order).
    amplitude : ndarray, shape (n_orders,)
        In `unit` per `scaling`.
    unit : str
        ``"m/s^2 peak"`` / ``"m/s^2 rms"``.
    channel, scaling, window : str
    resolution_orders : float
        Bin spacing 1 / revolutions per block.
    enbw_orders : float
    n_averages : int
    speed_kmh : (float, float)
        Vehicle speed range covered.
    params : Mapping
    """

    orders: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    unit: str
    channel: str
    scaling: str
    window: str
    resolution_orders: float
    enbw_orders: float
    n_averages: int
    speed_kmh: tuple[float, float]
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _frozen(self.params))

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame({"order": self.orders, f"amplitude [{self.unit}]": self.amplitude})


@dataclass(frozen=True, slots=True, eq=False)
class OrderMap:
    """Speed-order map: amplitude (n_bins, n_orders), averaged over the blocks in each speed bin."""

    speed_kmh: NDArray[np.float64]  # (n_bins,) bin centres
    speed_edges_kmh: NDArray[np.float64]  # (n_bins + 1,)
    orders: NDArray[np.float64]  # (n_orders,)
    amplitude: NDArray[np.float64]  # (n_bins, n_orders), NaN where a bin holds no block
    counts: NDArray[np.int64]  # (n_bins,) blocks per bin
    unit: str
    channel: str
    scaling: str
    window: str
    resolution_orders: float
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _frozen(self.params))

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        ss, oo = np.meshgrid(self.speed_kmh, self.orders, indexing="ij")
        return pd.DataFrame({"speed_kmh": ss.ravel(), "order": oo.ravel(), "amplitude": self.amplitude.ravel()})


@dataclass(frozen=True, slots=True, eq=False)
class OrderCut:
    """Amplitude of one order against speed, integrated over a stated order bandwidth."""

    order: float
    bandwidth_orders: float
    speed_kmh: NDArray[np.float64]  # (n_bins,) bin centres
    amplitude: NDArray[np.float64]  # (n_bins,), NaN where empty
    counts: NDArray[np.int64]
    block_speed_kmh: NDArray[np.float64]  # (n_blocks,) every block, unbinned
    block_amplitude: NDArray[np.float64]
    unit: str
    channel: str
    scaling: str
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _frozen(self.params))

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame({"speed_kmh": self.speed_kmh, f"amplitude [{self.unit}]": self.amplitude,
                             "blocks": self.counts})


@dataclass(frozen=True, slots=True, eq=False)
class SpeedFrequencyMap:
    """STFT frames averaged per speed bin: amplitude (n_bins, n_freq)."""

    speed_kmh: NDArray[np.float64]
    speed_edges_kmh: NDArray[np.float64]
    frequency_hz: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    counts: NDArray[np.int64]
    unit: str
    channel: str
    scaling: str
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _frozen(self.params))

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        ss, ff = np.meshgrid(self.speed_kmh, self.frequency_hz, indexing="ij")
        return pd.DataFrame({"speed_kmh": ss.ravel(), "frequency_hz": ff.ravel(), "amplitude": self.amplitude.ravel()})


# =================================================================================================
# public analyses
# =================================================================================================
def _common_checks(window: str, scaling: str, max_order: float, overlap: float) -> None:
    _check_window(window)
    if scaling not in ("peak", "rms"):
        raise ParameterError(f"{scaling=} must be 'peak' or 'rms'{nearest(str(scaling), ('peak', 'rms'))}")
    _check_pos("max_order", max_order)
    if not 0.0 <= overlap < 1.0:
        raise ParameterError(f"{overlap=} must be in [0, 1)")


def _warn_passband(a: AngleSignal, max_order: float) -> None:
    pb = float(a.params["order_passband"])  # type: ignore[arg-type]
    if max_order > pb * 1.0001:
        warnings.warn(
            f"channel {a.channel!r}: orders above {pb:.1f} are attenuated at the top speed (anti-alias filter, "
            f"cubic interpolation above 0.2 fs, or fs/2); raise samples_per_rev (now {a.samples_per_rev}) or "
            f"upsample (now {a.params['upsample']}) to pass max_order={max_order:g}",
            stacklevel=3)


def order_spectrum(x: Channel, speed: SpeedReference, *, shaft_order: float = 1.0, max_order: float = 50.0,
                   samples_per_rev: int = 256, window: Window = "flattop", scaling: OrderScaling = "peak",
                   revs_per_block: int | None = None, overlap: float = 0.5, upsample: int = 1) -> OrderSpectrum:
    """Order spectrum of `x` by computed order tracking.

    Parameters
    ----------
    x : Channel
    speed : SpeedReference
    shaft_order : float
        Reference shaft in wheel orders (1 wheel, ratio pinion, teeth mesh); orders are counted
        per revolution of that shaft.
    max_order : float
        Highest order returned (<= samples_per_rev / 2).
    samples_per_rev : int
    window : str
        ``"flattop"`` (amplitude within 0.1 % between bins), ``"hann"``...
    scaling : {"peak", "rms"}
    revs_per_block : int or None
        Revolutions per FFT block (resolution 1 / revs_per_block orders); None: the whole longest
        segment in one block (a block of more than 2**20 samples is cut to the largest number of
        revolutions with a fast FFT length, < 0.6 % shorter: ``params["revs_per_block"]``).
    overlap : float
        Block overlap when averaging.

    Returns
    -------
    OrderSpectrum

    Raises
    ------
    ParameterError
        max_order above the angle Nyquist order or above the Nyquist order at the lowest speed,
        bad options, blocks longer than the record.
    """
    spr = _check_int("samples_per_rev", samples_per_rev, 4)
    _common_checks(window, scaling, max_order, overlap)
    if revs_per_block is not None:
        revs_per_block = _check_int("revs_per_block", revs_per_block, 1)
    shaft_order = _check_pos("shaft_order", shaft_order)
    _check_orders(x, speed, max_order, spr, shaft_order)
    a = angle_resample(x, speed, samples_per_rev=spr, shaft_order=shaft_order, upsample=upsample)
    L, blocks = _blocks(a, revs_per_block, overlap)
    _warn_passband(a, max_order)
    orders, pw, _spd, enbw, n_nan = _block_powers(a, L, blocks, window, scaling, max_order)
    ok = np.isfinite(pw).all(axis=1)
    if not ok.any():
        raise ParameterError(f"channel {x.name!r}: every block holds NaN samples; give revs_per_block to average "
                             "the blocks clear of the NaN stretches")
    amp = np.sqrt(pw[ok].mean(axis=0))
    v = np.array([a.shaft_hz.min(), a.shaft_hz.max()]) / a.shaft_order * _KMH * a.wheel_radius_m  # = a.speed_kmh's
    params = {"shaft_order": shaft_order, "samples_per_rev": spr, "max_order": max_order, "window": window,
              "scaling": scaling, "revs_per_block": L // spr, "overlap": overlap, "nan_blocks": n_nan,
              "order_passband": a.params["order_passband"], "speed_source": speed.source,
              "segments": a.params["segments"]}
    return OrderSpectrum(orders, amp, f"{x.unit} {scaling}", x.name, scaling, window, spr / L, enbw,
                         int(ok.sum()), (float(v.min()), float(v.max())), params)


def _speed_edges(speed_bins_kmh: int | ArrayLike | None, v: NDArray[np.float64]) -> NDArray[np.float64]:
    if speed_bins_kmh is None:
        lo, hi = math.floor(v.min() / 5) * 5, math.ceil(v.max() / 5) * 5
        if hi <= lo:
            hi = lo + 5
        return np.arange(lo, hi + 2.5, 5.0)
    if isinstance(speed_bins_kmh, (int, np.integer)) and not isinstance(speed_bins_kmh, bool):
        if speed_bins_kmh < 1:
            raise ParameterError(f"{speed_bins_kmh=} must be >= 1 bins or an array of edges")
        return np.linspace(v.min(), v.max() + 1e-9, int(speed_bins_kmh) + 1)
    e = np.asarray(speed_bins_kmh, float)
    if e.ndim != 1 or e.size < 2 or np.any(np.diff(e) <= 0):
        raise ParameterError(f"speed_bins_kmh={speed_bins_kmh!r} must be increasing bin edges (>= 2 values)")
    return e


def _bin_power(values: NDArray[np.float64], spd: NDArray[np.float64], edges: NDArray[np.float64]
               ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Mean of `values` rows (power) per speed bin; NaN for empty bins."""
    idx = np.searchsorted(edges, spd, side="right") - 1
    inside = (idx >= 0) & (idx < edges.size - 1) & np.isfinite(values).all(axis=-1 if values.ndim > 1 else 0)
    nb = edges.size - 1
    counts = np.bincount(idx[inside], minlength=nb).astype(np.int64)
    shape = (nb, *values.shape[1:])
    acc = np.zeros(shape)
    np.add.at(acc, idx[inside], values[inside])
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = acc / np.where(counts > 0, counts, 1).reshape((nb,) + (1,) * (values.ndim - 1))
    mean[counts == 0] = np.nan
    return mean, counts


def order_map(x: Channel, speed: SpeedReference, *, shaft_order: float = 1.0, max_order: float = 50.0,
              samples_per_rev: int = 256, revs_per_block: int = 32, overlap: float = 0.5,
              speed_bins_kmh: int | Sequence[float] | None = None, window: Window = "hann",
              scaling: OrderScaling = "peak", upsample: int = 1) -> OrderMap:
    """Speed-order map: order spectra of blocks of `revs_per_block` revolutions, power-averaged per
    speed bin (default bins 5 km/h wide).

    Returns
    -------
    OrderMap
        ``amplitude[i, j]`` at ``speed_kmh[i]`` and ``orders[j]``; NaN for empty bins.

    Raises
    ------
    ParameterError
        As :func:`order_spectrum`; bad bin edges.
    """
    spr = _check_int("samples_per_rev", samples_per_rev, 4)
    _common_checks(window, scaling, max_order, overlap)
    rpb = _check_int("revs_per_block", revs_per_block, 1)
    shaft_order = _check_pos("shaft_order", shaft_order)
    _check_orders(x, speed, max_order, spr, shaft_order)
    a = angle_resample(x, speed, samples_per_rev=spr, shaft_order=shaft_order, upsample=upsample)
    L, blocks = _blocks(a, rpb, overlap)
    _warn_passband(a, max_order)
    orders, pw, spd, enbw, n_nan = _block_powers(a, L, blocks, window, scaling, max_order)
    edges = _speed_edges(speed_bins_kmh, spd)
    mean, counts = _bin_power(pw, spd, edges)
    params = {"shaft_order": shaft_order, "samples_per_rev": spr, "max_order": max_order, "revs_per_block": rpb,
              "overlap": overlap, "window": window, "scaling": scaling, "n_blocks": len(blocks),
              "nan_blocks": n_nan, "order_passband": a.params["order_passband"], "enbw_orders": enbw}
    return OrderMap(0.5 * (edges[1:] + edges[:-1]), edges, orders, np.sqrt(mean), counts, f"{x.unit} {scaling}",
                    x.name, scaling, window, 1.0 / rpb, params)


def order_cut(x: Channel, speed: SpeedReference, *, order: float, bandwidth_orders: float | None = None,
              shaft_order: float = 1.0, samples_per_rev: int = 256, revs_per_block: int = 32, overlap: float = 0.5,
              speed_bins_kmh: int | Sequence[float] | None = None, window: Window = "hann",
              scaling: OrderScaling = "peak", upsample: int = 1) -> OrderCut:
    """Amplitude of `order` against speed.

    Each block's power within ``order +- bandwidth_orders / 2`` is integrated and divided by the
    window's ENBW (so a tone of amplitude A reads A whatever the window and its exact position),
    then power-averaged per speed bin.

    Parameters
    ----------
    order : float
        Order of the reference shaft.
    bandwidth_orders : float or None
        Integration band in orders; None: 4 bins (4 / revs_per_block), enough for the Hann or
        flattop main lobe to be inside for any tone position.

    Returns
    -------
    OrderCut
        ``bandwidth_orders`` states the band used.

    Raises
    ------
    ParameterError
        As :func:`order_spectrum`; a bandwidth narrower than one bin.
    """
    order = _check_pos("order", order)
    rpb = _check_int("revs_per_block", revs_per_block, 1)
    spr = _check_int("samples_per_rev", samples_per_rev, 4)
    _common_checks(window, scaling, order, overlap)
    res = 1.0 / rpb
    wide = {"flattop": 6.0, "blackmanharris": 5.0, "blackman": 4.0}.get(window, 4.0)
    bw = wide * res if bandwidth_orders is None else _check_pos("bandwidth_orders", bandwidth_orders)
    if bw < res:
        raise ParameterError(f"{bandwidth_orders=} is narrower than one bin (1/revs_per_block = {res:g} orders)")
    shaft_order = _check_pos("shaft_order", shaft_order)
    max_order = order + bw / 2 + 2 * res
    _check_orders(x, speed, min(max_order, spr / 2), spr, shaft_order)
    if max_order > spr / 2:
        raise ParameterError(f"{order=} + bandwidth/2 exceeds the Nyquist order {spr / 2:g} of samples_per_rev={spr}")
    a = angle_resample(x, speed, samples_per_rev=spr, shaft_order=shaft_order, upsample=upsample)
    L, blocks = _blocks(a, rpb, overlap)
    _warn_passband(a, order)
    orders, pw, spd, enbw, _n_nan = _block_powers(a, L, blocks, window, scaling, max_order)
    band = np.abs(orders - order) <= bw / 2 + 1e-12
    enbw_bins = enbw * rpb  # ENBW in bins (bin spacing 1 / rpb orders)
    p_band = pw[:, band].sum(axis=1) / enbw_bins
    edges = _speed_edges(speed_bins_kmh, spd)
    mean, counts = _bin_power(p_band, spd, edges)
    params = {"shaft_order": shaft_order, "samples_per_rev": spr, "revs_per_block": rpb, "overlap": overlap,
              "window": window, "scaling": scaling, "bandwidth_orders": bw, "bins_in_band": int(band.sum()),
              "order_passband": a.params["order_passband"]}
    return OrderCut(order, bw, 0.5 * (edges[1:] + edges[:-1]), np.sqrt(mean), counts, spd, np.sqrt(p_band),
                    f"{x.unit} {scaling}", x.name, scaling, params)


def speed_frequency_map(x: Channel, speed: SpeedReference, *, speed_bins_kmh: int | Sequence[float] | None = None,
                        window: Window = "hann", nperseg: int | None = None, hop: int | None = None,
                        scaling: OrderScaling = "peak", max_frequency_hz: float | None = None) -> SpeedFrequencyMap:
    """Speed-frequency map ("rpm map"): STFT frames power-averaged per speed bin.

    Frames whose centre lies outside the valid segments of `speed` are left out (counted in
    ``params["frames_outside"]``).

    Returns
    -------
    SpeedFrequencyMap
        amplitude (n_bins, n_freq) in `unit`; NaN for empty bins.
    """
    if scaling not in ("peak", "rms"):
        raise ParameterError(f"{scaling=} must be 'peak' or 'rms'")
    sg = stft(x, window=window, nperseg=nperseg, hop=hop, scaling=scaling)
    inside = np.zeros(sg.t.size, bool)
    for a, b in speed.segments:
        inside |= (sg.t >= a) & (sg.t <= b)
    if not inside.any():
        raise ParameterError(f"channel {x.name!r}: no STFT frame lies inside the speed reference's valid segments")
    v = speed.speed_kmh_at(sg.t[inside])
    f = sg.frequency_hz
    fk = f <= (max_frequency_hz if max_frequency_hz is not None else f[-1])
    pw = np.asarray(sg.amplitude[fk][:, inside], np.float64).T ** 2
    edges = _speed_edges(speed_bins_kmh, v)
    mean, counts = _bin_power(pw, v, edges)
    params = {"window": window, "nperseg": sg.nperseg, "hop": sg.hop, "scaling": scaling,
              "frames_outside": int((~inside).sum()), "resolution_hz": sg.resolution_hz}
    return SpeedFrequencyMap(0.5 * (edges[1:] + edges[:-1]), edges, f[fk], np.sqrt(mean), counts, sg.unit, x.name,
                             scaling, params)
