"""Short-time Fourier transform with scipy's ``ShortTimeFFT`` conventions, streaming and float32.

Frame ``p`` is centred at sample ``p * hop`` (time ``start_time + p * hop / fs``) and covers
samples ``p * hop - nperseg // 2 ... + nperseg``, exactly as :class:`scipy.signal.ShortTimeFFT`;
only frames that lie wholly inside the record are returned (no zero-padded border frames).
Scaling is scipy's ``fft_mode="onesided2X"`` with ``scale_to="magnitude"`` (``"peak"``: a sine of
amplitude A gives A) or ``scale_to="psd"`` (``|S|**2`` is a power spectral density); ``"rms"`` is
``"peak"`` / sqrt 2 off the DC and Nyquist bins.

The kernel takes strided float32 views of the samples (no copy), windows and transforms a batch of
frames at a time with ``scipy.fft.rfft`` in single precision, so memory is the output plus one
batch; an iterable of sample blocks (the MCAP store's) is consumed block by block.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Literal, get_args

import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from ..errors import ParameterError, nearest
from ..recording import Channel

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = ["WINDOWS", "Spectrogram", "Window", "stft"]

Window = Literal["hann", "flattop", "hamming", "blackman", "blackmanharris", "boxcar"]
WINDOWS: tuple[str, ...] = get_args(Window)
StftScaling = Literal["peak", "rms", "psd"]
_BATCH = 512  # frames per rfft call (a batch stays in cache)
_BATCH_SAMPLES = 1 << 18  # at most this many samples per batch (long frames: fewer frames)


def window_array(window: str, nperseg: int) -> NDArray[np.float64]:
    """Periodic (DFT-even) window of `nperseg` points, as scipy's spectral functions use."""
    if window not in WINDOWS:
        raise ParameterError(f"{window=} is not one of {WINDOWS}{nearest(str(window), WINDOWS)}")
    if nperseg > _LONG_WINDOW and window in _COSINE_TERMS:
        return _cosine_window(_COSINE_TERMS[window], nperseg)
    from scipy.signal import get_window

    return np.asarray(get_window(window, nperseg, fftbins=True), dtype=np.float64)


_LONG_WINDOW = 1 << 16
# scipy.signal.windows' general-cosine coefficients (w = sum a_k cos(k x), x from -pi)
_COSINE_TERMS: dict[str, tuple[float, ...]] = {
    "hann": (0.5, 0.5), "hamming": (0.54, 0.46), "blackman": (0.42, 0.50, 0.08),
    "blackmanharris": (0.35875, 0.48829, 0.14128, 0.01168),
    "flattop": (0.21557895, 0.41663158, 0.277263158, 0.083578947, 0.006947368),
}


def _cosine_window(a: tuple[float, ...], n: int) -> NDArray[np.float64]:
    """A periodic general-cosine window, one cosine a point (:func:`._kernels.cosine_window`): a
    whole-record flattop of 2e7 points took 3.5 s in scipy and 1.5 s as numpy passes; within 1e-14 of
    scipy's."""
    from ._kernels import cosine_window

    return cosine_window(np.asarray(a, dtype=np.float64), int(n))


def density_unit(unit: str) -> str:
    """``"(m/s^2)^2/Hz"`` for ``"m/s^2"``, ``"g^2/Hz"`` for ``"g"``."""
    simple = unit and all(c.isalnum() or c == "_" for c in unit)
    return f"{unit}^2/Hz" if simple else f"({unit})^2/Hz"


@dataclass(frozen=True, slots=True)
class _Source:
    """Samples to transform: one array or an iterable of blocks, with their sampling facts."""

    blocks: Iterable[NDArray]
    fs: float
    unit: str
    name: str
    start_time: float
    n: int | None  # total samples when known


def as_source(x: Channel | Iterable[NDArray], *, fs: float | None, unit: str | None, name: str | None,
              start_time: float = 0.0, dtype: type = np.float32, n_samples: int | None = None) -> _Source:
    """Normalise a Channel or an iterable of blocks (with fs/unit/name given) to a :class:`_Source`."""
    if isinstance(x, Channel):
        if fs is not None and float(fs) != x.fs:
            raise ParameterError(f"{fs=} contradicts channel {x.name!r} fs={x.fs:g}; leave fs out for a Channel")
        return _Source([x.values_as(dtype)], x.fs, unit or x.unit, name or x.name, x.start_time, x.n_samples)
    if isinstance(x, np.ndarray):
        raise ParameterError("give a Channel, or an iterable of sample blocks with fs=, unit=, name=")
    if fs is None or not (math.isfinite(float(fs)) and float(fs) > 0):
        raise ParameterError(f"{fs=} must be given (> 0) when samples come as blocks")
    if unit is None or name is None:
        raise ParameterError(f"{unit=} and {name=} must be given when samples come as blocks")
    return _Source(x, float(fs), unit, name, float(start_time), None if n_samples is None else int(n_samples))


def _block_values(b: object, dtype: type) -> NDArray:
    raw = getattr(b, "data", None)
    if (isinstance(raw, np.ndarray) and raw.dtype.kind == "f" and getattr(b, "scale", None) == 1.0
            and getattr(b, "offset", None) == 0.0):
        v: object = raw  # the store's unscaled float samples: no float64 round trip
    else:
        v = getattr(b, "values", b)
        v = v() if callable(v) else v
    a = np.asarray(v)
    if a.ndim != 1:
        raise ParameterError(f"sample blocks must be 1-D, got shape {a.shape}")
    return a.astype(dtype, copy=False)


def iter_frames(src: _Source, nperseg: int, hop: int, first: int, *, dtype: type = np.float32,
                batch: int = _BATCH) -> Iterator[tuple[int, NDArray]]:
    """Yield ``(p0, frames)``: batches of whole frames (2-D strided views, rows of `nperseg`
    samples) starting at samples ``first + p * hop``, and the index p0 of the batch's first frame.

    Memory is bounded by one block (or one batch of frames) plus one frame whatever the length.
    """
    buf = np.empty(0, dtype=dtype)
    buf_start = 0  # global index of buf[0]
    p = 0
    # small blocks (the store's are ~1 s) are gathered until a whole batch of frames fits, so the
    # per-call overhead is paid once per batch; memory stays bounded by ~one batch
    want = nperseg + batch * hop

    def gathered() -> Iterator[NDArray]:
        pend: list[NDArray] = []
        n = 0
        for blk in src.blocks:
            v = _block_values(blk, dtype)
            pend.append(v)
            n += v.size
            if n >= want:
                yield pend[0] if len(pend) == 1 else np.concatenate(pend)
                pend, n = [], 0
        if pend:
            yield pend[0] if len(pend) == 1 else np.concatenate(pend)

    # batches hold frames [k batch, (k + 1) batch) whatever the block layout (a partial batch only at the
    # end), so a channel read whole and the same channel streamed from the store give bit-identical
    # results (the FFT of a batch of rows is not bitwise that of the rows in other batches)
    chunks = gathered()
    ahead = next(chunks, None)
    while ahead is not None:
        a, ahead = ahead, next(chunks, None)
        last = ahead is None
        if buf.size:
            a = np.concatenate([buf, a])
        else:
            a = np.ascontiguousarray(a)
        a_start = buf_start
        s0 = first + p * hop - a_start  # local start of the next frame (>= 0: buf starts there)
        while s0 + nperseg <= a.size:
            n_fit = (a.size - s0 - nperseg) // hop + 1
            room = batch - p % batch
            if n_fit < room and not last:
                break  # the rest of this batch comes with the next block
            n_b = min(n_fit, room)
            st = a.strides[0]
            frames = as_strided(a[s0:], shape=(n_b, nperseg), strides=(hop * st, st), writeable=False)
            yield p, frames
            p += n_b
            s0 += n_b * hop
        nxt = first + p * hop - a_start  # local index of the next frame's first sample
        keep_from = min(max(nxt, 0), a.size)
        buf = a[keep_from:].copy()
        buf_start = a_start + keep_from


def _scale_vector(window: NDArray[np.float64], nperseg: int, fs: float, scaling: str) -> NDArray[np.float64]:
    """Per-bin factor on |rfft(w * x)| for the one-sided spectrum of `scaling`."""
    n_freq = nperseg // 2 + 1
    two = np.full(n_freq, 2.0)
    two[0] = 1.0
    if nperseg % 2 == 0:
        two[-1] = 1.0
    if scaling == "psd":
        return np.sqrt(two / (fs * np.sum(window**2)))
    peak = two / np.sum(window)
    if scaling == "rms":
        return peak / np.where(two == 2.0, np.sqrt(2.0), 1.0)
    return peak


def stft_kernel(frames: NDArray, window32: NDArray[np.float32], scale32: NDArray[np.float32],
                *, square: bool, out: NDArray[np.float32] | None = None, cols: slice = slice(None)) -> NDArray[np.float32]:
    """Scaled one-sided |rfft| (or its square) of each row of `frames`, float32, shape (n, n_cols).

    `cols` selects frequency bins; `out` (shape (n, n_cols)) receives the result in place, so a map
    is written where it is kept, without an intermediate copy."""
    from scipy import fft

    from ._kernels import scaled_magnitude

    spec = fft.rfft(frames * window32, axis=1, overwrite_x=True)[:, cols]
    if out is None:
        out = np.empty(spec.shape, dtype=np.float32)
    scaled_magnitude(spec, scale32[cols], square, out)
    return out


def _batch_frames(nperseg: int) -> int:
    """Frames per rfft call: `_BATCH`, fewer for long frames, so one batch (its windowed copy and its
    spectrum) stays about 1 MB of samples (at nperseg 4096 a batch of 512 frames was 8 MB and the
    transform ran out of cache: 1.9x scipy instead of 2.6x)."""
    return max(8, min(_BATCH, _BATCH_SAMPLES // nperseg))


def _stft_map(src: _Source, window: str, nperseg: int, hop: int, scaling: str, *,
              cols: slice = slice(None)) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float32], int, int]:
    """(frame times, frequencies, map (n_frames, n_cols) float32, NaN frames, index of the first frame) of
    `src`'s whole frames.

    The kernel of :func:`stft`; `cols` keeps a band of bins only (a tracker that searches one band of a
    3 h record then holds that band, not the whole map)."""
    w = window_array(window, nperseg)
    scale = _scale_vector(w, nperseg, src.fs, scaling)
    w32, s32 = w.astype(np.float32), scale.astype(np.float32)
    mid = nperseg // 2
    p_lo = -(-mid // hop)  # first frame wholly inside: p*hop - mid >= 0
    first = p_lo * hop - mid
    f = np.fft.rfftfreq(nperseg, 1.0 / src.fs)[cols]
    n_cols = f.size
    n_expected = (src.n - first - nperseg) // hop + 1 if src.n is not None and src.n >= first + nperseg else None
    full = np.empty((n_expected, n_cols), np.float32) if n_expected is not None else None
    chunks = []
    n_nan = 0
    n_frames = 0
    square = scaling == "psd"
    for p0, frames in iter_frames(src, nperseg, hop, first, batch=_batch_frames(nperseg)):
        n_b = frames.shape[0]
        if full is not None and p0 + n_b <= full.shape[0]:
            out = stft_kernel(frames, w32, s32, square=square, out=full[p0:p0 + n_b], cols=cols)
        else:
            out = stft_kernel(frames, w32, s32, square=square, cols=cols)
            chunks.append(out)
        n_frames = p0 + n_b
        n_nan += int(np.isnan(out[:, 0]).sum())
    if n_frames == 0:
        raise ParameterError(f"channel {src.name!r}: {nperseg=} (window) is longer than the record")
    if full is not None and not chunks:
        amp = full[:n_frames]
    else:  # the hint was short or absent
        parts = ([full[:n_frames - sum(c.shape[0] for c in chunks)]] if full is not None else []) + chunks
        amp = np.concatenate(parts, axis=0) if len(parts) > 1 else parts[0]
    t = src.start_time + (p_lo + np.arange(n_frames)) * hop / src.fs
    return t, f, amp, n_nan, p_lo


@dataclass(frozen=True, slots=True, eq=False)
class Spectrogram:
    """An STFT magnitude (or PSD) map.

    Attributes
    ----------
    t : ndarray, shape (n_frames,)
        Frame centre times in s (relative to the recording's start).
    frequency_hz : ndarray, shape (n_freq,)
    amplitude : ndarray, shape (n_freq, n_frames), float32
        ``|S|`` in `unit` (``"peak"``/``"rms"``) or ``|S|**2`` (``"psd"``).
    unit : str
        ``"m/s^2 peak"``, ``"m/s^2 rms"`` or ``"(m/s^2)^2/Hz"``.
    scaling, window : str
    nperseg, hop : int
    fs : float
    channel : str
    params : Mapping
    """

    t: NDArray[np.float64]
    frequency_hz: NDArray[np.float64]
    amplitude: NDArray[np.float32]
    unit: str
    scaling: str
    window: str
    nperseg: int
    hop: int
    fs: float
    channel: str
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))

    @property
    def resolution_hz(self) -> float:
        return self.fs / self.nperseg

    @property
    def hop_s(self) -> float:
        return self.hop / self.fs

    def to_frame(self) -> pd.DataFrame:
        """Long table (t_s, frequency_hz, amplitude) — for small maps; large maps stay arrays."""
        import pandas as pd

        tt, ff = np.meshgrid(self.t, self.frequency_hz)
        return pd.DataFrame({"t_s": tt.ravel(), "frequency_hz": ff.ravel(),
                             "amplitude": np.asarray(self.amplitude, np.float64).ravel()})


def stft(x: Channel | Iterable[NDArray], *, window: Window = "hann", nperseg: int | None = None,
         hop: int | None = None, scaling: StftScaling = "peak", fs: float | None = None, unit: str | None = None,
         name: str | None = None, start_time: float = 0.0, n_samples: int | None = None) -> Spectrogram:
    """Short-time Fourier transform magnitude of `x` (scipy ``ShortTimeFFT`` conventions).

    Parameters
    ----------
    x : Channel or iterable of 1-D arrays
        Samples; blocks (e.g. ``McapStore.iter_blocks(name)``, objects with ``.values`` or
        arrays) are consumed one at a time, and then `fs`, `unit` and `name` must be given.
    window : str
        Window name (periodic form).
    nperseg : int or None
        Frame length in samples; None: the power of 2 nearest to fs / 4 (0.25 s).
    hop : int or None
        Frame step in samples; None: nperseg // 4.
    scaling : {"peak", "rms", "psd"}
        See the module docstring.
    fs, unit, name, start_time
        Sampling facts of block input (ignored for a Channel except as a check).
    n_samples : int or None
        Total samples of block input when known (the store's ``info(name).n_samples``): the output
        is then allocated once, so peak memory is the output plus one batch.

    Returns
    -------
    Spectrogram
        Amplitude as float32, shape (n_freq, n_frames).

    Raises
    ------
    ParameterError
        Bad window/nperseg/hop/scaling, a frame longer than the record, or no sample blocks.
    """
    src = as_source(x, fs=fs, unit=unit, name=name, start_time=start_time, n_samples=n_samples)
    if scaling not in get_args(StftScaling):
        raise ParameterError(f"{scaling=} is not one of {get_args(StftScaling)}{nearest(str(scaling), get_args(StftScaling))}")
    if nperseg is None:
        nperseg = int(2 ** round(math.log2(max(src.fs / 4, 4))))
        if src.n is not None:
            nperseg = min(nperseg, src.n)
    if isinstance(nperseg, bool) or not isinstance(nperseg, (int, np.integer)) or nperseg < 2:
        raise ParameterError(f"{nperseg=} must be an integer >= 2")
    nperseg = int(nperseg)
    hop = max(1, nperseg // 4) if hop is None else hop
    if isinstance(hop, bool) or not isinstance(hop, (int, np.integer)) or hop < 1:
        raise ParameterError(f"Parameter {hop=} is not an integer >= 1")
    hop = int(hop)
    if src.n is not None and nperseg > src.n:
        raise ParameterError(f"{nperseg=} (window) is longer than the record of channel {src.name!r} ({src.n} samples)")
    t, f, amp, n_nan, p_lo = _stft_map(src, window, nperseg, hop, scaling)
    if n_nan:
        import warnings

        warnings.warn(f"channel {src.name!r}: {n_nan} STFT frames hold NaN samples (kept as NaN)", stacklevel=2)
    u = density_unit(src.unit) if scaling == "psd" else f"{src.unit} {scaling}"
    params = {"window": window, "nperseg": nperseg, "hop": hop, "scaling": scaling, "fs": src.fs,
              "first_frame": int(p_lo), "nan_frames": n_nan, "convention": "scipy.signal.ShortTimeFFT onesided2X"}
    return Spectrogram(t, f, amp.T, u, scaling, window, nperseg, hop, src.fs, src.name, params)
