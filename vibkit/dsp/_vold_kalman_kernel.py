"""Compiled kernel of the joint Vold–Kalman solve (numba): one block, built, factored and solved in place.

:func:`joint_envelopes` solves the normal equations of :mod:`vibkit.dsp.vold_kalman` for one block
without forming the band in Python: the matrix ``r^2 A_p^T A_p (x) I_K + I + sum_{k != l} C_k^H C_l``
(unknowns interleaved by sample, ``K p`` sub-diagonals) is written into lower band storage, factored
by banded Cholesky (``A = L L^H``, the algorithm of LAPACK ``?pbtf2`` with ``uplo = 'L'``) and the
right-hand side ``C_k^H y`` is solved by the two triangular sweeps, all in one compiled pass.

Why not LAPACK (``solveh_banded``): with ``K p = 4`` sub-diagonals LAPACK takes its unblocked path,
several BLAS calls of length 4 per column; the call overhead, not the arithmetic, was 90 % of the
time (0.09 s per block of 3e5 samples x 2 components). Here a column costs its ~(K p)^2 / 2 complex
multiply-adds and nothing else.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["joint_envelopes"]


def joint_envelopes(y: NDArray[np.float64], frac: NDArray[np.float64], r2: float, coeffs: NDArray[np.float64],
                    work: dict[str, NDArray[np.complex128]] | None = None) -> NDArray[np.complex128]:
    """Complex envelopes (K, n) of one block, or (m, K, n) for m signals of the same phases.

    Parameters
    ----------
    y : ndarray, shape (n,) or (m, n)
        The block's samples; several signals (channels recorded together) share one factorisation.
    frac : ndarray, shape (K, n)
        Carrier phase of each component in cycles, reduced to [0, 1) (``cycles - floor(cycles)``).
    r2 : float
        Squared weighting ``r^2`` of the structural equation.
    coeffs : ndarray, shape (p + 1,)
        Row of the p-th difference matrix.
    work : dict or None
        Work arrays kept between the blocks of a record (``band``, ``rhs``): memory touched for the
        first time costs a page fault per 4 kB, as much as the whole solve, so a stream reuses it.
    """
    yy = np.atleast_2d(np.asarray(y, np.float64))
    m_ = yy.shape[0]
    k_, n = frac.shape
    big, width = k_ * n, k_ * (coeffs.size - 1) + 1
    work = {} if work is None else work
    band, rhs = work.get("band"), work.get("rhs")
    if band is None or rhs is None or band.shape[0] < big or band.shape[1] != width or rhs.shape[1] != m_:
        band = work["band"] = np.empty((big, width), np.complex128)
        rhs = work["rhs"] = np.empty((big, m_), np.complex128)
    out = np.empty((m_, k_, n), np.complex128)
    _solve(np.ascontiguousarray(yy), np.ascontiguousarray(frac, np.float64), float(r2),
           np.ascontiguousarray(coeffs, np.float64), band, rhs, out)
    return out[0] if np.ndim(y) == 1 else out


@numba.njit(cache=True, nogil=True)
def _solve(y: NDArray[np.float64], frac: NDArray[np.float64], r2: float, coeffs: NDArray[np.float64],
           band: NDArray[np.complex128], b: NDArray[np.complex128], out: NDArray[np.complex128]) -> None:  # pragma: no cover
    """Build, factor and solve in one pass; the solution in `out` (m, K, n) for the m rows of `y`."""
    k_, n = frac.shape
    m_ = y.shape[0]
    p = coeffs.size - 1
    kd = k_ * p
    big = k_ * n
    c = np.empty(k_, np.complex128)
    for i in range(min(p, n)):
        _fill(i, frac, y, r2, coeffs, band, b, c)
    for i in range(n):
        # the columns of sample i + p are written before those of sample i are factored: the factor's
        # updates reach kd = K p columns ahead, and nothing is added to them before
        if i + p < n:
            _fill(i + p, frac, y, r2, coeffs, band, b, c)
        for j in range(i * k_, (i + 1) * k_):
            # column j of the Cholesky factor A = L L^H (right-looking) and the forward sweep L z = b
            ljj = math.sqrt(band[j, 0].real)
            band[j, 0] = ljj
            m = min(kd, big - 1 - j)
            inv = 1.0 / ljj
            for d in range(1, m + 1):
                band[j, d] *= inv
            for e in range(1, m + 1):
                le = band[j, e].conjugate()
                col = j + e
                for d in range(e, m + 1):
                    band[col, d - e] -= band[j, d] * le
            for r in range(m_):
                zj = b[j, r] * inv
                b[j, r] = zj
                for d in range(1, m + 1):
                    b[j + d, r] -= band[j, d] * zj
    # L^H x = z
    for j in range(big - 1, -1, -1):
        m = min(kd, big - 1 - j)
        for r in range(m_):
            s = b[j, r]
            for d in range(1, m + 1):
                s -= band[j, d].conjugate() * b[j + d, r]
            b[j, r] = s / band[j, 0].real
            out[r, j % k_, j // k_] = b[j, r]


@numba.njit(cache=True, nogil=True)
def _fill(i: int, frac: NDArray[np.float64], y: NDArray[np.float64], r2: float, coeffs: NDArray[np.float64],
          band: NDArray[np.complex128], b: NDArray[np.complex128], c: NDArray[np.complex128]) -> None:  # pragma: no cover
    """Columns i K .. i K + K - 1 of the lower band and the right-hand sides ``C_k^H y_r`` at sample i."""
    k_, n = frac.shape
    p = coeffs.size - 1
    m = n - p  # rows of A_p
    two_pi = 2.0 * math.pi
    for k in range(k_):
        ph = two_pi * frac[k, i]
        c[k] = complex(math.cos(ph), math.sin(ph))
    for k in range(k_):
        j = i * k_ + k
        for r in range(y.shape[0]):
            b[j, r] = c[k].conjugate() * y[r, i]
        for d in range(band.shape[1]):
            band[j, d] = 0.0
        for d in range(p + 1):
            if i + d < n:  # the same component at sample i + d (offset d K): (r^2 A_p^T A_p + I)[i, i + d]
                acc = 0.0
                for s in range(p + 1 - d):
                    if 0 <= i - s < m:  # the rows of A_p that hold both i and i + d
                        acc += coeffs[s] * coeffs[s + d]
                band[j, d * k_] = r2 * acc + (1.0 if d == 0 else 0.0)
        for l_ in range(k + 1, k_):  # M[(i, l), (i, k)] = conj(c_l) c_k
            band[j, l_ - k] = c[l_].conjugate() * c[k]
