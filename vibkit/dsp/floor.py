"""The noise floor of a spectrum and the significance of what stands out of it, written once.

Every detector in vibkit (``dsp.spectra.find_peaks``, the polygon and sideband diagnostics, the
structure and level stages of ``compare``) asks the same question: is this cell a line, or the noise
floor around it? They share these pieces:

* **Degrees of freedom.** One bin of an average of K Hann-windowed, 50 %-overlapped periodograms of
  Gaussian noise is a scaled chi-square with ``nu = 2K / (1 + 2 rho^2 (K-1)/K)`` degrees of freedom,
  rho = 0.1667 the correlation of half-overlapping Hann frames (Welch 1967) — :func:`welch_dof`.
* **The floor** is the median of the neighbouring cells (robust: most neighbours hold no line), with
  ±`guard` cells around the tested one left out so that the line and its window lobes do not raise
  it — :func:`local_floor`, :func:`side_medians`. A median of chi-square(nu)/nu cells lies below
  their mean by ``chi2.ppf(0.5, nu) / nu`` — :func:`median_to_mean` converts it.
* **The threshold** for a false-alarm probability p per cell is ``floor * chi2.isf(p, nu) / nu``
  when nu is known (:func:`threshold_factor`), and ``median + z MAD`` of the cells' own log ratio
  when it is not (a single spectrum of unknown averaging: :func:`robust_z`), z the Bonferroni
  quantile over the cells tested (:func:`bonferroni_z`). Averages of cells with different floors
  use Satterthwaite's effective degrees of freedom (:func:`satterthwaite`).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage, special, stats

__all__ = ["HANN_50_CORR", "LOG10_DB", "bonferroni_z", "components", "db_sigma", "local_floor", "median_to_mean",
           "robust_z", "running_median", "satterthwaite", "side_medians", "threshold_factor", "welch_dof"]

LOG10_DB = 10.0 / math.log(10.0)  # dB per neper of power
HANN_50_CORR = 0.1667  # correlation of Hann-windowed half-overlapping frames (Welch 1967)


def welch_dof(n_frames: NDArray | int) -> NDArray[np.float64]:
    """Equivalent chi-square degrees of freedom of an average of `n_frames` half-overlapping Hann frames."""
    k = np.asarray(n_frames, dtype=np.float64)
    # Welch (1967): var of the average = (1/K) [1 + 2 (K-1)/K rho^2] for 50 % overlap
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(k > 0, 2.0 * k / (1.0 + 2.0 * HANN_50_CORR**2 * np.maximum(k - 1, 0) / np.maximum(k, 1)), 0.0)


def median_to_mean(dof: NDArray | float) -> NDArray[np.float64]:
    """Mean / median of a chi-square(`dof`)/`dof` variable: the factor that turns a median floor into a mean one."""
    d = np.maximum(np.asarray(dof, dtype=np.float64), 1e-3)
    return d / stats.chi2.ppf(0.5, d)


def db_sigma(dof: NDArray | float) -> NDArray[np.float64]:
    """Standard deviation in dB of 10 log10 of a chi-square(dof)/dof power estimate: (10/ln10) sqrt(psi'(dof/2))."""
    d = np.maximum(np.asarray(dof, dtype=np.float64), 1e-9)
    return LOG10_DB * np.sqrt(special.polygamma(1, d / 2.0))


def threshold_factor(dof: NDArray | float, p_fa: float) -> NDArray[np.float64]:
    """Ratio threshold / mean floor for a false-alarm probability `p_fa` per cell of a chi-square(dof)/dof power."""
    d = np.asarray(dof, float)
    return stats.chi2.isf(p_fa, d) / d


def bonferroni_z(n_tests: int, alpha: float) -> float:
    """One-sided normal quantile for a family-wise false-alarm probability `alpha` over `n_tests` cells."""
    return float(stats.norm.isf(alpha / max(1, int(n_tests))))


def robust_z(values: NDArray, *, min_finite: int = 10) -> NDArray[np.float64]:
    """`values` standardised by their own median and MAD (most cells hold no line, so they are the null)."""
    z = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(z)
    if ok.sum() < min_finite:
        return np.full(z.shape, np.nan)
    med = float(np.median(z[ok]))
    mad = 1.4826 * float(np.median(np.abs(z[ok] - med)))
    return (z - med) / max(mad, 1e-9)


def running_median(values: NDArray, size: int, *, mode: str = "mirror", min_finite: int = 1) -> NDArray[np.float64]:
    """Running median of each row of `values` (n_rows, n) over `size` columns; NaN cells stay NaN.

    NaN cells enter the window as the row's median (so they neither raise nor lower it); a row with
    fewer than `min_finite` finite cells is NaN throughout. `mode` is ``scipy.ndimage``'s edge rule.
    """
    v = np.asarray(values, dtype=np.float64)
    out = np.full(v.shape, np.nan)
    for b in range(v.shape[0]):
        ok = np.isfinite(v[b])
        if ok.sum() < max(1, min_finite):
            continue
        filled = np.where(ok, v[b], np.median(v[b, ok]))
        out[b] = np.where(ok, ndimage.median_filter(filled, size=size, mode=mode), np.nan)
    return out


def _ring_stack(v: NDArray, offsets: range, pad: int) -> NDArray[np.float64]:
    padded = np.pad(v, ((0, 0), (pad, pad)), constant_values=np.nan)
    n = v.shape[1]
    return np.stack([padded[:, pad + o: pad + o + n] for o in offsets])


def _nanmedian0(stack: NDArray) -> NDArray[np.float64]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(stack, axis=0) if np.isnan(stack).any() else np.median(stack, axis=0)


def side_medians(values: NDArray, *, guard: int, ring: int, min_finite: int | None = None
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Medians of the `ring` cells left and right of each cell of `values` (n_rows, n), beyond ±`guard` cells.

    A side with fewer than `min_finite` (default half the ring) finite cells is NaN (the ends of the axis).
    """
    v = np.asarray(values, dtype=np.float64)
    need = (ring + 1) // 2 if min_finite is None else min_finite
    pad = guard + ring
    out = []
    for offs in (range(-guard - ring, -guard), range(guard + 1, guard + ring + 1)):
        stack = _ring_stack(v, offs, pad)
        med = _nanmedian0(stack)
        med[np.sum(np.isfinite(stack), axis=0) < need] = np.nan
        out.append(med)
    return out[0], out[1]


def local_floor(power: NDArray, dof: NDArray | float, *, half_width: int, guard: int | None = None,
                mode: str = "mirror", min_finite: int = 1) -> NDArray[np.float64]:
    """Mean noise power of each cell of `power` (n, or n_rows × n) from the median of its neighbours.

    The median is over ±`half_width` cells; with `guard` the ±`guard` cells about the tested one are
    left out (a line's own power and window lobes), and at the axis ends, where fewer than 4 cells
    remain, the window widens on the side that has them. Without `guard` it is the plain running
    median (``scipy.ndimage`` edge rule `mode`), the cheaper choice when lines are narrow beside the
    window. The median is scaled to the mean by :func:`median_to_mean` of `dof` (scalar or per row).
    """
    p = np.asarray(power, dtype=np.float64)
    one = p.ndim == 1
    p2 = p[None, :] if one else p
    d = np.broadcast_to(np.asarray(dof, dtype=np.float64).reshape(-1) if np.ndim(dof) else np.asarray([dof], float),
                        (p2.shape[0],))
    if guard is None:
        med = running_median(p2, 2 * int(half_width) + 1, mode=mode, min_finite=min_finite)
    else:
        ring = max(1, int(half_width) - int(guard))
        med = _pooled_ring_median(p2, int(guard), ring)
        short = np.isnan(med) & np.isfinite(p2)
        if short.any():  # at the axis ends: widen one-sidedly
            wide = _pooled_ring_median(p2, int(guard), ring + int(half_width))
            med[short] = wide[short]
    out = med * median_to_mean(d)[:, None]
    return out[0] if one else out


def _pooled_ring_median(p: NDArray, guard: int, ring: int) -> NDArray[np.float64]:
    offs = [*range(-guard - ring, -guard), *range(guard + 1, guard + ring + 1)]
    pad = guard + ring
    n = p.shape[1]
    out = np.empty(p.shape)
    step = max(1, 4_000_000 // max(1, len(offs) * p.shape[0]))  # bound the stacked copy's memory
    padded = np.pad(p, ((0, 0), (pad, pad)), constant_values=np.nan)
    for a in range(0, n, step):
        b = min(n, a + step)
        stack = np.stack([padded[:, pad + o + a: pad + o + b] for o in offs])
        med = _nanmedian0(stack)
        med[np.sum(np.isfinite(stack), axis=0) < 4] = np.nan
        out[:, a:b] = med
    return out


def satterthwaite(weights: NDArray[np.float64], floors: NDArray[np.float64], nus: NDArray[np.float64]) -> NDArray[np.float64]:
    """Effective dof of sum_s w_s P_s with P_s ~ F_s chi2(nu_s)/nu_s; arrays (n_seg, n_bins)."""
    w = weights[:, None] if weights.ndim == 1 else weights
    nu = nus[:, None] if nus.ndim == 1 else nus
    mean = np.nansum(w * floors, axis=0)
    var = np.nansum((w * floors) ** 2 * 2.0 / nu, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return 2.0 * mean**2 / var


def components(sig: NDArray[np.bool_], power: NDArray[np.float64]) -> list[int]:
    """Peak cell of each run of adjacent significant cells."""
    out = []
    m = np.concatenate([[False], sig, [False]])
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    for a, b in zip(d[::2], d[1::2], strict=True):
        out.append(int(a + np.argmax(power[a:b])))
    return out
