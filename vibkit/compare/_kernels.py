"""ndarray kernels of compare: framed PSDs, speed binning, order resampling of spectra, statistics.

Everything here works on plain arrays (time last) and is tested directly in tests/compare. The noise floor
and the significance statistics are :mod:`vibkit.dsp.floor`'s, shared with every other detector.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage


def frame_spectra(x: NDArray, fs: float, nperseg: int, hop: int) -> tuple[NDArray[np.complex64], NDArray[np.float64]]:
    """One-sided spectrum of every Hann-windowed (mean-removed) frame of `x`, scaled so that ``|X|^2`` is its PSD.

    Returns ``(spectra, centre_index)``: shape (n_frames, nperseg // 2 + 1), unit/sqrt(Hz) (complex64),
    and each frame's centre as a (fractional) sample index. NaN samples make their frame NaN. Linear in
    `x`: the cross-spectra of several signals' frames give the PSD of any combination of them.
    """
    x = np.asarray(x, dtype=np.float32)
    n_frames = 1 + (x.size - nperseg) // hop if x.size >= nperseg else 0
    nf = nperseg // 2 + 1
    if n_frames <= 0:
        return np.empty((0, nf), np.complex64), np.empty(0)
    frames = np.lib.stride_tricks.as_strided(x, shape=(n_frames, nperseg), strides=(x.strides[0] * hop, x.strides[0]),
                                             writeable=False)
    w = np.hanning(nperseg + 2)[1:-1].astype(np.float32)  # periodic-free Hann without zero end points
    col = np.full(nf, 2.0 / (fs * float(np.sum(w.astype(np.float64) ** 2))))
    col[0] *= 0.5
    if nperseg % 2 == 0:
        col[-1] *= 0.5
    col = np.sqrt(col).astype(np.float32)
    out = np.empty((n_frames, nf), np.complex64)
    step = max(1, 2_000_000 // nperseg)
    for i in range(0, n_frames, step):
        blk = frames[i:i + step]
        blk = blk - blk.mean(axis=1, keepdims=True)
        out[i:i + step] = np.fft.rfft(blk * w, axis=1) * col
    centre = np.arange(n_frames) * hop + (nperseg - 1) / 2.0
    return out, centre


def frame_psd(x: NDArray, fs: float, nperseg: int, hop: int) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
    """One-sided PSD of every Hann-windowed frame of `x` (``|frame_spectra|^2``).

    Returns ``(psd, centre_index)``: psd shape (n_frames, nperseg // 2 + 1) in unit²/Hz (float32),
    and each frame's centre as a (fractional) sample index. NaN samples make their frame NaN.
    """
    spec, centre = frame_spectra(x, fs, nperseg, hop)
    return (spec.real ** 2 + spec.imag ** 2).astype(np.float32), centre


def bin_cross(spectra: list[NDArray], which: NDArray[np.int64], n_bins: int) -> NDArray[np.float64]:
    """Per-bin mean cross-spectra ``Re(X_i conj X_j)`` of signals' frames: shape (k, k, n_bins, m).

    ``c @ G @ c`` (over the first two axes) is the bin-averaged PSD of the combination ``sum c_i x_i``
    (real `c`), as :func:`bin_average` of that combination's frame PSDs gives it.
    """
    k = len(spectra)
    out = np.empty((k, k, n_bins, spectra[0].shape[1]))
    for i in range(k):
        for j in range(i, k):
            g = spectra[i].real * spectra[j].real + spectra[i].imag * spectra[j].imag
            out[i, j] = out[j, i] = bin_average(g, which, n_bins)[0]
    return out








def speed_bins(speed_kmh: NDArray, *, width_kmh: float, min_frames: int, max_bins: int) -> NDArray[np.float64]:
    """Bin edges in km/h covering `speed_kmh` with bins of about `width_kmh` holding >= `min_frames` frames.

    Sparse bins are merged with a neighbour (so each cell's average has known degrees of freedom).
    """
    v = np.asarray(speed_kmh, float)
    lo, hi = float(np.min(v)), float(np.max(v))
    n = int(np.clip(math.ceil((hi - lo) / width_kmh), 1, max_bins))
    edges = list(np.linspace(lo, hi + 1e-9, n + 1))
    while len(edges) > 2:
        counts = np.histogram(v, bins=edges)[0]
        i = int(np.argmin(counts))
        if counts[i] >= min_frames:
            break
        # merge the sparse bin with its smaller neighbour: drop the shared edge
        if i == 0:
            del edges[1]
        elif i == len(counts) - 1:
            del edges[-2]
        else:
            del edges[i if counts[i - 1] <= counts[i + 1] else i + 1]
    return np.asarray(edges)


def bin_average(values: NDArray, which: NDArray[np.int64], n_bins: int) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Mean of rows of `values` (n_frames, m) per bin index `which` (-1 = excluded); NaN rows are skipped."""
    m = values.shape[1]
    out = np.full((n_bins, m), np.nan)
    counts = np.zeros(n_bins, np.int64)
    for b in range(n_bins):
        rows = values[which == b]
        if rows.size:
            ok = np.all(np.isfinite(rows), axis=1)
            if ok.any():
                out[b] = rows[ok].astype(np.float64).mean(axis=0)
                counts[b] = int(ok.sum())
    return out, counts


def spectra_to_orders(psd: NDArray, freqs: NDArray, wheel_hz: NDArray, orders: NDArray, f_max: float) -> NDArray[np.float32]:
    """Resample each frame's PSD (n_frames, nf) onto the order axis: P(o * wheel_hz[frame]); NaN above `f_max`."""
    out = np.full((psd.shape[0], orders.size), np.nan, np.float32)
    for i in range(psd.shape[0]):
        fw = wheel_hz[i]
        if not (fw > 0):
            continue
        fq = orders * fw
        ok = fq <= f_max
        out[i, ok] = np.interp(fq[ok], freqs, psd[i])
    return out






def relative_max_filter(power: NDArray, axis_values: NDArray, rel: float, step: float) -> NDArray[np.float64]:
    """Max of `power` (n_bins, n) over a neighbourhood of +-max(1 column, rel * axis value) along the last axis.

    Used to tolerate a proportional drift of the axis (a wheel-radius error scales every order and
    every order-locked frequency by the same factor).
    """
    out = np.array(power, dtype=np.float64)
    filled = np.where(np.isfinite(out), out, -np.inf)
    half = np.maximum(1, np.ceil(rel * np.abs(axis_values) / step)).astype(int)
    for h in np.unique(half):
        cols = half == h
        mx = ndimage.maximum_filter1d(filled, size=2 * int(h) + 1, axis=-1, mode="nearest")
        out[:, cols] = mx[:, cols]
    out[~np.isfinite(out)] = np.nan
    return out


def relative_percentile_filter(power: NDArray, axis_values: NDArray, octaves: float, step: float,
                               q: float) -> NDArray[np.float64]:
    """`q`-th percentile of `power` (n_bins, n) over the window ``[a 2^-octaves, a 2^octaves]`` around each axis value a.

    NaN cells are ignored; the window widths are grouped (within 12 %) to keep the cost low.
    """
    x = np.asarray(power, dtype=np.float64)
    out = np.full(x.shape, np.nan)
    a = np.abs(np.asarray(axis_values, float))
    half = np.maximum(1, np.round(a * (2.0**octaves - 1.0) / step)).astype(int)
    groups = np.unique(np.round(np.log(half) / np.log(1.12)))
    for gk in groups:
        cols = np.round(np.log(half) / np.log(1.12)) == gk
        h = int(np.max(half[cols]))
        for b in range(x.shape[0]):
            row = x[b]
            if not np.isfinite(row).any():
                continue
            lo_fill = np.where(np.isfinite(row), row, np.nanmax(row))  # NaN never lowers the percentile
            pf = ndimage.percentile_filter(lo_fill, q, size=2 * h + 1, mode="mirror")
            out[b, cols] = pf[cols]
    out[~np.isfinite(x)] = np.nan
    return out


def usable_top_hz(values: NDArray, fs: float, nperseg: int, *, drop_db: float = 20.0,
                  max_frames: int = 2000) -> float:
    """Top of a channel's usable band: 0.45 fs, or lower where its anti-alias filter's roll-off shows.

    The level is the median over the record's Hann frames of each frequency's power (a line swept by a run-up
    is in a few frames only; the filter acts on all), smoothed by a running median over 1/12 octave of 0.3 fs
    (fixed lines removed). The roll-off is where that level falls `drop_db` below its median over 0.1-0.3 fs
    and stays below it up to 0.45 fs; it is looked for above 0.2 fs only (below that a falling spectrum is
    the structure's, not the filter's).
    """
    top = 0.45 * fs
    x = np.asarray(values, dtype=np.float64)
    if x.size < 4 * nperseg or not np.isfinite(x).all():
        return top
    hop = max(nperseg // 2, (x.size - nperseg) // max_frames + 1)
    p, _ = frame_psd(x, fs, nperseg, hop)
    f = np.fft.rfftfreq(nperseg, 1.0 / fs)
    lv = 10 * np.log10(np.maximum(np.median(p, axis=0), np.finfo(np.float32).tiny))
    half = max(1, round(0.06 * 0.3 * fs / (f[1] - f[0])))
    lv = ndimage.median_filter(lv, size=2 * half + 1, mode="nearest")
    mid = (f >= 0.1 * fs) & (f <= 0.3 * fs)
    below = lv < float(np.median(lv[mid])) - drop_db
    idx = np.flatnonzero((f >= 0.2 * fs) & (f <= top))
    # the lowest frequency from which every bin up to the top stays below
    tail = np.flip(np.cumprod(np.flip(below[idx]).astype(np.int64))).astype(bool)
    return float(f[idx][int(np.argmax(tail))]) if tail.any() else top


def sdof_power(f: NDArray, fn: float, zeta: float) -> NDArray[np.float64]:
    """``|H|^2 = 1 / ((1 - r^2)^2 + (2 zeta r)^2)``, ``r = f / fn``: the power response of a single-degree-of-freedom
    resonance (1 at low frequency, ``1 / (2 zeta)^2`` at fn), the one resonance shape the fits and detectors use."""
    r = np.asarray(f, dtype=np.float64) / fn
    return 1.0 / ((1 - r * r) ** 2 + (2 * zeta * r) ** 2)
