"""Spectra with explicit scaling: amplitude spectrum (peak/RMS) and PSD (Welch), band RMS.

One-sided spectra are formed once, here: every bin except DC (and Nyquist for even `nperseg`)
carries the power of its negative-frequency twin. Segments of `nperseg` samples step by
``nperseg - round(overlap * nperseg)`` from the first sample (scipy ``welch`` layout), have their
mean removed (``detrend="constant"``), are windowed and transformed, and their powers are averaged
(so an amplitude spectrum of several averages is the RMS over segments of each bin's amplitude).

Scalings (``w`` the window, ``X`` the DFT of the windowed segment):

- ``"peak"``: ``2 |X| / sum(w)`` — a sine of amplitude A reads A (exactly at bin centres;
  within 0.1 % anywhere with the flattop window and the default 2x zero-padding of
  :func:`amplitude_spectrum`: scalloping 0.03 % at a quarter bin);
- ``"rms"``: the peak value / sqrt 2 (A / sqrt 2 for a sine);
- ``"psd"``: ``2 |X|**2 / (fs sum(w**2))`` in unit**2/Hz, whose integral is the mean square.

``enbw_hz = fs sum(w**2) / sum(w)**2`` is the equivalent noise bandwidth; :func:`band_rms` uses it
to integrate an amplitude spectrum (Parseval).

Input is a Channel or an iterable of sample blocks (``McapStore.iter_blocks``) consumed one at a
time, so memory is bounded by a block plus one segment.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError, nearest
from ..recording import Channel
from .stft import Window, as_source, density_unit, iter_frames, window_array

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = ["Peak", "Spectrum", "amplitude_spectrum", "band_rms", "find_peaks", "psd"]

AmplitudeScaling = Literal["peak", "rms"]
Detrend = Literal["constant", "none"]


@dataclass(frozen=True, slots=True, eq=False)
class Spectrum:
    """A one-sided spectrum and every fact needed to read it.

    Attributes
    ----------
    frequency_hz : ndarray, shape (n_freq,)
    amplitude : ndarray, shape (n_freq,)
        Peak or RMS amplitude in the channel's unit, or PSD in unit**2/Hz (see `scaling`).
    unit : str
        ``"m/s^2 peak"``, ``"m/s^2 rms"`` or ``"(m/s^2)^2/Hz"``.
    scaling : str
        ``"peak"``, ``"rms"`` or ``"psd"``.
    window : str
    resolution_hz : float
        Frequency resolution fs / nperseg (the bin spacing :attr:`bin_hz` is finer when the FFT
        is zero-padded).
    enbw_hz : float
        Equivalent noise bandwidth of the window in Hz.
    n_averages : int
        Segments averaged.
    channel : str
    params : Mapping
        nperseg, overlap, detrend, fs, skipped NaN segments...
    """

    frequency_hz: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    unit: str
    scaling: str
    window: str
    resolution_hz: float
    enbw_hz: float
    n_averages: int
    channel: str
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))

    @property
    def bin_hz(self) -> float:
        """Spacing of the frequency bins (resolution_hz / zero-padding factor)."""
        f = self.frequency_hz
        return float(f[1] - f[0]) if f.size > 1 else self.resolution_hz

    @property
    def quantity_unit(self) -> str:
        """The channel's unit without the scaling word (``"m/s^2"``)."""
        return str(self.params.get("channel_unit", self.unit))

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame({"frequency_hz": self.frequency_hz, "amplitude": self.amplitude}).rename(
            columns={"amplitude": f"amplitude [{self.unit}]"})


def _check_common(nperseg: int | None, overlap: float, detrend: str) -> None:
    if nperseg is not None and (isinstance(nperseg, bool) or not isinstance(nperseg, (int, np.integer)) or nperseg < 2):
        raise ParameterError(f"{nperseg=} must be an integer >= 2")
    if not (isinstance(overlap, (int, float)) and 0.0 <= overlap < 1.0):
        raise ParameterError(f"{overlap=} must be in [0, 1)")
    if detrend not in ("constant", "none"):
        raise ParameterError(f"{detrend=} must be 'constant' or 'none'{nearest(str(detrend), ('constant', 'none'))}")


def _averaged_power(x: Channel | Iterable[NDArray], *, window: str, nperseg: int | None, overlap: float,
                    detrend: str, fs: float | None, unit: str | None, name: str | None,
                    default_nperseg: str, pad: int = 1) -> tuple[NDArray[np.float64], int, int, NDArray[np.float64], object]:
    """Mean |rfft(w * (x - mean))|**2 over segments (float64 accumulation of float32 transforms)."""
    _check_common(nperseg, overlap, detrend)
    # float64 frames for a Channel and for blocks alike, so a channel read whole and the same channel
    # streamed from the store give bit-identical spectra (vibkit.analysis: one number per file and
    # options); a stream still holds only one batch of frames (256 x nperseg x 8 bytes)
    src = as_source(x, fs=fs, unit=unit, name=name, dtype=np.float64)
    if nperseg is None:
        if default_nperseg == "record":
            if src.n is None:
                raise ParameterError("nperseg must be given for block input (the record length is not known)")
            nperseg = src.n
        else:
            nperseg = int(2 ** round(math.log2(max(src.fs, 4))))
            if src.n is not None:
                nperseg = min(nperseg, src.n)
    nperseg = int(nperseg)
    if src.n is not None and nperseg > src.n:
        raise ParameterError(f"{nperseg=} (window) is longer than the record of channel {src.name!r} ({src.n} samples)")
    hop = nperseg - round(overlap * nperseg)
    if hop < 1:
        raise ParameterError(f"{overlap=} leaves no step between segments of {nperseg=}")
    w = window_array(window, nperseg)
    from scipy import fft

    from ._kernels import accumulate_power

    nfft = pad * nperseg
    acc = np.zeros(nfft // 2 + 1, dtype=np.float64)
    n_avg = 0
    n_skip = 0
    for _p0, frames in iter_frames(src, nperseg, hop, 0, dtype=np.float64, batch=256):
        seg = frames - frames.mean(axis=1, keepdims=True) if detrend == "constant" else frames
        bad = ~np.isfinite(seg).all(axis=1)
        if bad.any():
            n_skip += int(bad.sum())
            seg = seg[~bad]
        if seg.shape[0] == 0:
            continue
        spec = fft.rfft(seg * w.astype(seg.dtype), n=nfft, axis=1, overwrite_x=True)
        accumulate_power(spec, acc)
        n_avg += seg.shape[0]
    if n_avg == 0:
        if n_skip:
            raise ParameterError(f"channel {src.name!r}: every one of {n_skip} segments holds NaN samples")
        raise ParameterError(f"channel {src.name!r}: {nperseg=} (window) is longer than the record")
    if n_skip:
        warnings.warn(f"channel {src.name!r}: {n_skip} of {n_skip + n_avg} segments hold NaN samples and were "
                      "left out of the average", stacklevel=3)
    return acc / n_avg, n_avg, n_skip, w, (src, nperseg, hop, nfft)


def frames_dtype(src: object) -> type:
    blocks = getattr(src, "blocks", None)
    if isinstance(blocks, list) and blocks and isinstance(blocks[0], np.ndarray):
        return blocks[0].dtype.type
    return np.float32


def _one_sided(nperseg: int) -> NDArray[np.float64]:
    two = np.full(nperseg // 2 + 1, 2.0)
    two[0] = 1.0
    if nperseg % 2 == 0:
        two[-1] = 1.0
    return two


def amplitude_spectrum(x: Channel | Iterable[NDArray], *, window: Window = "flattop",
                       scaling: AmplitudeScaling = "peak", nperseg: int | None = None, overlap: float = 0.5,
                       detrend: Detrend = "constant", pad: int = 2, fs: float | None = None,
                       unit: str | None = None, name: str | None = None) -> Spectrum:
    """Amplitude spectrum (peak or RMS) of `x`, window amplitude-corrected.

    Parameters
    ----------
    x : Channel or iterable of 1-D arrays
        Samples; blocks need `fs`, `unit`, `name` (and `nperseg`).
    window : str
        ``"flattop"`` (default: amplitude within 0.1 % at any frequency), ``"hann"``, ...
    scaling : {"peak", "rms"}
    nperseg : int or None
        Segment length; None: the whole record (one average).
    overlap : float
        Fraction of overlap between segments, [0, 1).
    detrend : {"constant", "none"}
        Remove each segment's mean.
    pad : int
        Zero-padding factor of the FFT (bin spacing fs / (pad nperseg)). The default 2 puts any
        tone within a quarter bin of a bin centre, where the flattop's scalloping is 0.03 %
        (0.11 % at half a bin); the resolution (ENBW) is unchanged.

    Returns
    -------
    Spectrum
        ``unit`` e.g. ``"m/s^2 peak"``.

    Raises
    ------
    ParameterError
        Bad option, a window longer than the record, every segment NaN.

    Examples
    --------
    >>> from vibkit.testing import sine_channel
    >>> s = amplitude_spectrum(sine_channel(3.0, 123.4, fs=2000.0, duration_s=4.0))
    >>> bool(abs(s.amplitude.max() - 3.0) < 3e-3)
    True
    """
    if scaling not in ("peak", "rms"):
        raise ParameterError(f"{scaling=} must be 'peak' or 'rms' for an amplitude spectrum (use psd() for 'psd')"
                             f"{nearest(str(scaling), ('peak', 'rms'))}")
    if isinstance(pad, bool) or not isinstance(pad, (int, np.integer)) or not 1 <= pad <= 16:
        raise ParameterError(f"{pad=} must be an integer zero-padding factor in 1..16")
    p, n_avg, n_skip, w, (src, nperseg, hop, nfft) = _averaged_power(
        x, window=window, nperseg=nperseg, overlap=overlap, detrend=detrend, fs=fs, unit=unit, name=name,
        default_nperseg="record", pad=int(pad))
    two = _one_sided(nfft)
    amp = np.sqrt(p) * two / np.sum(w)
    if scaling == "rms":
        amp = amp / np.where(two == 2.0, np.sqrt(2.0), 1.0)
    f = np.fft.rfftfreq(nfft, 1.0 / src.fs)
    enbw = src.fs * np.sum(w**2) / np.sum(w) ** 2
    params = {"nperseg": nperseg, "nfft": nfft, "overlap": overlap, "hop": hop, "detrend": detrend, "fs": src.fs,
              "window": window, "scaling": scaling, "skipped_segments": n_skip, "channel_unit": src.unit}
    return Spectrum(f, amp, f"{src.unit} {scaling}", scaling, window, src.fs / nperseg, float(enbw), n_avg,
                    src.name, params)


def psd(x: Channel | Iterable[NDArray], *, window: Window = "hann", nperseg: int | None = None,
        overlap: float = 0.5, detrend: Detrend = "constant", fs: float | None = None, unit: str | None = None,
        name: str | None = None) -> Spectrum:
    """Power spectral density of `x` by Welch's method (density scaling, one-sided).

    Parameters
    ----------
    x : Channel or iterable of 1-D arrays
        Samples; blocks need `fs`, `unit` and `name`.
    window : str
    nperseg : int or None
        Segment length; None: the power of 2 nearest to fs (about 1 Hz resolution), at most the
        record.
    overlap : float
        Fraction of overlap, [0, 1).
    detrend : {"constant", "none"}

    Returns
    -------
    Spectrum
        ``scaling="psd"``, unit e.g. ``"(m/s^2)^2/Hz"``; its integral is the mean square, a sine
        of amplitude A integrates to A**2 / 2.

    Raises
    ------
    ParameterError
        Bad option, a window longer than the record, every segment NaN.
    """
    p, n_avg, n_skip, w, (src, nperseg, hop, _nfft) = _averaged_power(
        x, window=window, nperseg=nperseg, overlap=overlap, detrend=detrend, fs=fs, unit=unit, name=name,
        default_nperseg="fs")
    dens = p * _one_sided(nperseg) / (src.fs * np.sum(w**2))
    f = np.fft.rfftfreq(nperseg, 1.0 / src.fs)
    enbw = src.fs * np.sum(w**2) / np.sum(w) ** 2
    params = {"nperseg": nperseg, "nfft": nperseg, "overlap": overlap, "hop": hop, "detrend": detrend,
              "fs": src.fs, "window": window, "scaling": "psd", "skipped_segments": n_skip, "channel_unit": src.unit}
    return Spectrum(f, dens, density_unit(src.unit), "psd", window, src.fs / nperseg, float(enbw), n_avg,
                    src.name, params)


def band_rms(s: Spectrum, f_lo_hz: float, f_hi_hz: float) -> float:
    """RMS of the signal in the band ``f_lo_hz <= f <= f_hi_hz`` from a spectrum (Parseval).

    From a PSD: sqrt(sum(PSD) * resolution). From an amplitude spectrum: sqrt(sum(A_rms**2) /
    (enbw / resolution)) — a tone spreads over the window's equivalent noise bandwidth. Both agree
    with the time-domain RMS of the (mean-removed) signal over the whole band.

    Raises
    ------
    ParameterError
        When the band is empty or outside 0..fs/2.
    """
    f = s.frequency_hz
    if not (math.isfinite(f_lo_hz) and math.isfinite(f_hi_hz) and f_lo_hz < f_hi_hz):
        raise ParameterError(f"band {f_lo_hz=}, {f_hi_hz=} must be finite with f_lo_hz < f_hi_hz")
    if f_lo_hz < 0 or f_lo_hz > f[-1]:
        raise ParameterError(f"{f_lo_hz=} lies outside the spectrum's 0..{f[-1]:g} Hz")
    band = (f >= f_lo_hz) & (f <= f_hi_hz)
    if not band.any():
        raise ParameterError(f"band {f_lo_hz:g}..{f_hi_hz:g} Hz holds no bin (resolution {s.resolution_hz:g} Hz)")
    df = s.bin_hz
    if s.scaling == "psd":
        return float(np.sqrt(np.sum(s.amplitude[band]) * df))
    a = s.amplitude[band]
    if s.scaling == "peak":
        nfft = int(s.params.get("nfft", s.params.get("nperseg", 2 * (f.size - 1))))  # type: ignore[call-overload]
        edge = (f[band] == 0) | ((nfft % 2 == 0) & np.isclose(f[band], f[-1]))
        a = np.where(edge, a, a / np.sqrt(2.0))
    elif s.scaling != "rms":
        raise ParameterError(f"spectrum scaling={s.scaling!r} is not 'peak', 'rms' or 'psd'")
    return float(np.sqrt(np.sum(a**2) * df / s.enbw_hz))


# -- peaks -----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Peak:
    """A spectral line: position (Hz or order), amplitude at the bin, height over the local floor."""

    position: float
    amplitude: float
    prominence_db: float
    index: int


def find_peaks(position: NDArray[np.float64], amplitude: NDArray[np.float64], *, min_separation_bins: int = 3,
               floor_bins: int | None = None, false_alarm: float = 0.01, max_peaks: int = 30,
               scaling: str = "peak") -> tuple[Peak, ...]:
    """Lines standing out of a spectrum, by statistics rather than a fixed count or level.

    The floor is the running median of the spectrum over `floor_bins` (default: 1/50 of the
    spectrum, at least 31 bins; :mod:`vibkit.dsp.floor`). ``r = log(amplitude / floor)`` is modelled as noise with the
    median and MAD of r; a bin is a line when it is a local maximum (within
    `min_separation_bins`) and r exceeds ``median + z * 1.4826 MAD`` with ``z`` the one-sided
    normal quantile of ``false_alarm / n_bins`` (Bonferroni: on pure noise the chance of any false
    line is about `false_alarm`). The position is refined by a parabola through the log amplitude
    of the peak bin and its neighbours. At most `max_peaks`, largest first.

    Parameters
    ----------
    position, amplitude : ndarray, shape (n,)
        Frequency (or order) axis and the spectrum (amplitude or PSD; PSD is square-rooted).
    scaling : str
        ``"psd"`` when `amplitude` is a power density.

    Returns
    -------
    tuple of Peak
    """
    from scipy.ndimage import maximum_filter1d

    from . import floor as FL

    x = np.asarray(position, np.float64)
    a = np.asarray(amplitude, np.float64)
    if scaling == "psd":
        a = np.sqrt(np.maximum(a, 0.0))
    n = a.size
    if x.shape != a.shape or n < 8:
        return ()
    if not 0.0 < false_alarm < 1.0:
        raise ParameterError(f"{false_alarm=} must be in (0, 1)")
    fb = floor_bins if floor_bins is not None else max(31, n // 50)
    fb = min(fb | 1, (n // 2) * 2 - 1)
    tiny = np.finfo(float).tiny
    # the running median of the power (the shared floor; an odd window's median of a^2 is that of a, squared)
    floor = np.maximum(np.sqrt(FL.running_median((a * a)[None, :], fb, mode="nearest")[0]), tiny)
    r = np.log(np.maximum(a, tiny) / floor)
    ok = np.isfinite(r)
    z = FL.robust_z(r, min_finite=1)
    sep = max(1, int(min_separation_bins))
    is_max = (a == maximum_filter1d(a, size=2 * sep + 1, mode="nearest")) & (z > FL.bonferroni_z(n, false_alarm)) & ok
    idx = np.flatnonzero(is_max)
    idx = idx[np.argsort(a[idx])[::-1]][:max_peaks]
    out = []
    for i in idx:
        pos = x[i]
        if 0 < i < n - 1 and a[i - 1] > 0 and a[i + 1] > 0:
            la, lb, lc = np.log(a[i - 1]), np.log(a[i]), np.log(a[i + 1])
            den = la - 2 * lb + lc
            if den < 0:
                d = 0.5 * (la - lc) / den
                if abs(d) <= 0.5:
                    pos = x[i] + d * (x[i + 1] - x[i])
        out.append(Peak(float(pos), float(amplitude[i]), float(20 * np.log10(a[i] / floor[i])), int(i)))
    return tuple(out)
