"""Numba kernels of :mod:`vibkit.dsp` (private; each is tested directly in ``tests/dsp``).

The kernels take and return plain ndarrays; the public functions check inputs and wrap results.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "accumulate_power",
    "bin_sums",
    "bspline_coefficients",
    "bspline_eval_at",
    "cosine_window",
    "cosine_windowed_power",
    "fir_decimate",
    "fourstep_bins",
    "fourstep_twiddle",
    "invert_revs",
    "local_period",
    "resample_revs",
    "ridge_path",
    "scaled_magnitude",
    "schmitt_crossings",
    "schmitt_crossings_block",
    "schmitt_state",
    "whole_periods",
]

_NJIT = {"nogil": True, "cache": True}


def schmitt_crossings(x: NDArray, lo: float, hi: float, mid: float) -> NDArray[np.float64]:
    """Fractional sample indices of rising edges through `mid`, with hysteresis (Schmitt trigger).

    An edge is armed when ``x`` falls below `lo` and fires when it next rises above `hi`; its time
    is the linear interpolation of the last crossing of `mid` between those two events (sub-sample).
    Samples that are NaN disarm the trigger (no edge is invented across them).
    """
    state = schmitt_state()
    return schmitt_crossings_block(x, lo, hi, mid, 0, state)


def schmitt_state() -> NDArray[np.float64]:
    """Initial state of :func:`schmitt_crossings_block`: [armed, last index below mid, x there, x after it]."""
    return np.array([0.0, -1.0, 0.0, 0.0])


@numba.njit(**_NJIT)
def schmitt_crossings_block(x: NDArray, lo: float, hi: float, mid: float, offset: int,
                            state: NDArray[np.float64], scale: float = 1.0, shift: float = 0.0
                            ) -> NDArray[np.float64]:
    """:func:`schmitt_crossings` of one block of a longer signal whose first sample has index `offset`.

    `state` (from :func:`schmitt_state`, updated in place) carries the trigger from one block to the
    next, so the edges of consecutive blocks are those of the whole signal. Indices are absolute
    (``offset + i``); they are exact integers plus the sub-sample fraction. The samples are
    ``x * scale + shift`` in float64 (a scaled integer channel read as stored, without a float64 copy;
    the same values as converting it first).
    """
    n = x.shape[0]
    out = np.empty(n // 2 + 2, dtype=np.float64)
    k = 0
    armed = state[0] != 0.0
    j = np.int64(state[1])
    a = state[2]
    b = state[3]
    for i in range(n):
        v = np.float64(x[i]) * scale + shift
        gi = offset + i
        if v != v:  # NaN
            armed = False
            j = -1
            continue
        if v < mid:
            j = gi
            a = v
        elif j >= 0 and gi == j + 1:
            b = v
        if v < lo:
            armed = True
        elif armed and v > hi:
            if j >= 0:
                frac = (mid - a) / (b - a) if b != a else 0.0
                out[k] = j + frac
                k += 1
            armed = False
    state[0] = 1.0 if armed else 0.0
    state[1] = float(j)
    state[2] = a
    state[3] = b
    return out[:k].copy()  # not a view: the buffer is sized for the worst case


@numba.njit(**_NJIT)
def bin_sums(t: NDArray[np.float64], y: NDArray[np.float64], n_bins: int
             ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Count, sum of ``t - t[0]`` and sum of ``y - y[0]`` in each of `n_bins` equal bins of
    ``t[0]..t[-1]`` (the last closed): what three ``np.bincount`` calls give, in one pass, the same sums
    (added in the same order)."""
    n = t.shape[0]
    cnt = np.zeros(n_bins, dtype=np.float64)
    st = np.zeros(n_bins, dtype=np.float64)
    sy = np.zeros(n_bins, dtype=np.float64)
    t0 = t[0]
    y0 = y[0]
    span = t[n - 1] - t0
    for i in range(n):
        dt = t[i] - t0
        b = min(np.int64(dt / span * n_bins), n_bins - 1)
        cnt[b] += 1.0
        st[b] += dt
        sy[b] += y[i] - y0
    return cnt, st, sy


@numba.njit(**_NJIT)
def local_period(d: NDArray[np.float64], win: int) -> NDArray[np.float64]:
    """At each interval ``d[i]``: the mean of the intervals ``d[j]``, j within ``i +- win // 2`` (clipped
    to the record), that lie within 0.6..1.4 of their own running median ``p0[j]`` (`win` odd, edges
    repeated, as ``scipy.ndimage.median_filter(d, win, mode="nearest")``); ``p0[i]`` where none does.

    A sorted window (each step drops the leaving interval and inserts the entering one), then each
    mean summed from its own `win` terms (not as a difference of running sums over the record, whose
    rounding grows with it): temporaries of 9 bytes an interval.
    """
    n = d.shape[0]
    h = win // 2
    out = np.empty(n, dtype=np.float64)  # the running median first
    if n == 0:
        return out
    w = np.empty(win, dtype=np.float64)  # the window, sorted
    for k in range(win):  # window of i = 0: d[0] repeated h + 1 times, then d[1..h] (clipped)
        w[k] = d[min(max(k - h, 0), n - 1)]
    w.sort()
    out[0] = w[h]
    for i in range(1, n):  # slide: d[clip(i - h - 1)] leaves, d[clip(i + h)] enters
        leaving = d[min(max(i - h - 1, 0), n - 1)]
        entering = d[min(i + h, n - 1)]
        if leaving != entering:
            k = 0
            while k < win - 1 and w[k] != leaving:  # bounded: never past the window, whatever d holds
                k += 1
            while k > 0 and w[k - 1] > entering:
                w[k] = w[k - 1]
                k -= 1
            while k < win - 1 and w[k + 1] < entering:
                w[k] = w[k + 1]
                k += 1
            w[k] = entering
        out[i] = w[h]
    # whole periods: within 0.6..1.4 of their own median
    g = np.empty(n + 2 * h, dtype=np.float64)  # d where whole, else 0; h zeros each side (clipped window)
    c = np.zeros(n + 2 * h, dtype=np.int8)
    g[:h] = 0.0
    g[n + h:] = 0.0
    for j in range(n):
        v = d[j]
        ok = v > 0.6 * out[j] and v < 1.4 * out[j]
        g[h + j] = v if ok else 0.0
        c[h + j] = 1 if ok else 0
    for i in range(n):
        gi = g[i:i + win]
        ci = c[i:i + win]
        acc = 0.0
        cnt = 0
        for k in range(win):
            acc += gi[k]
            cnt += ci[k]
        if cnt > 0:
            out[i] = acc / cnt
    return out


@numba.njit(**_NJIT)
def whole_periods(edges: NDArray[np.float64], period: NDArray[np.float64], max_missing: int
                  ) -> tuple[NDArray[np.int64], int]:
    """Periods in each interval between consecutive `edges`, ``max(1, rint(d / period))`` (``d`` the
    interval), and the missing pulses they imply outside gaps (intervals of more than ``max_missing + 1``
    periods): the numpy passes' values without their four temporaries over the pulses."""
    n = edges.shape[0] - 1
    n_per = np.empty(max(n, 0), dtype=np.int64)
    missing = 0
    for i in range(n):
        c = max(1, np.int64(np.rint((edges[i + 1] - edges[i]) / period[i])))
        n_per[i] = c
        if c <= max_missing + 1:
            missing += c - 1
    return n_per, missing


@numba.njit(**_NJIT)
def invert_revs(ref_t: NDArray[np.float64], ref_f: NDArray[np.float64], ref_cum: NDArray[np.float64],
                revs: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Times at which a piecewise-linear rotation frequency has turned through `revs` revolutions.

    ``ref_cum[i]`` is the exact integral of ``ref_f`` from ``ref_t[0]`` to ``ref_t[i]``; within
    each interval the revolutions are quadratic in time and are inverted in closed form (stable
    root). `revs` must be increasing and ``ref_f > 0``. Returns times and the frequency there.
    """
    m = ref_t.shape[0]
    n = revs.shape[0]
    t_out = np.empty(n, dtype=np.float64)
    f_out = np.empty(n, dtype=np.float64)
    i = 0
    for k in range(n):
        r = revs[k]
        while i < m - 2 and ref_cum[i + 1] <= r:
            i += 1
        f0 = ref_f[i]
        dt_i = ref_t[i + 1] - ref_t[i]
        s = (ref_f[i + 1] - f0) / dt_i
        dr = r - ref_cum[i]
        disc = f0 * f0 + 2.0 * s * dr
        if disc < 0.0:
            disc = 0.0
        den = f0 + np.sqrt(disc)
        dt = 2.0 * dr / den if den > 0.0 else 0.0
        t_out[k] = ref_t[i] + dt
        f_out[k] = f0 + s * dt
    return t_out, f_out


@numba.njit(**_NJIT)
def _bspline_at(coef: NDArray[np.float64], x: float) -> float:
    n = coef.shape[0]
    i = int(np.floor(x))
    s = x - i
    s2 = s * s
    s3 = s2 * s
    w0 = (1.0 - s) ** 3 / 6.0
    w1 = (4.0 - 6.0 * s2 + 3.0 * s3) / 6.0
    w2 = (1.0 + 3.0 * s + 3.0 * s2 - 3.0 * s3) / 6.0
    w3 = s3 / 6.0
    if i >= 1 and i + 2 < n:  # fast path, no boundary
        # unsigned indices: a signed one carries numba's negative-index wrap-around test on each load
        # (this path took 2.6x the time); the same values
        j = np.uint64(i - 1)
        return (w0 * coef[j] + w1 * coef[j + np.uint64(1)] + w2 * coef[j + np.uint64(2)]
                + w3 * coef[j + np.uint64(3)])
    acc = 0.0
    period = 2 * (n - 1) if n > 1 else 1
    for j, w in ((i - 1, w0), (i, w1), (i + 1, w2), (i + 2, w3)):
        jj = 0
        if n > 1:
            jj = j % period
            if jj < 0:
                jj += period
            if jj >= n:
                jj = period - jj
        acc += w * coef[jj]
    return acc


@numba.njit(**_NJIT)
def bspline_eval_at(coef: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cubic B-spline interpolation at fractional sample indices `u` (local, 4 coefficients each).

    `coef` are the interpolating B-spline coefficients of the signal
    (``scipy.ndimage.spline_filter1d(x, order=3, mode="mirror")``), so the result passes exactly
    through the samples; indices beyond the ends are mirrored.
    """
    out = np.empty(u.shape[0], dtype=np.float64)
    for k in range(u.shape[0]):
        out[k] = _bspline_at(coef, u[k])
    return out


@numba.njit(**_NJIT)
def ridge_path(score: NDArray[np.float64], jump: int) -> NDArray[np.int64]:
    """Bin index per frame of the path through ``score[frame, bin]`` with the largest sum whose
    bin changes by at most `jump` between consecutive frames (Viterbi, O(frames * bins * jump))."""
    nt, nb = score.shape
    acc = np.empty(nb, dtype=np.float64)  # sums in float64 whatever the score's type (float32 maps)
    for b in range(nb):
        acc[b] = score[0, b]
    back = np.zeros((nt, nb), dtype=np.int32)
    new = np.empty(nb, dtype=np.float64)
    for t in range(1, nt):
        for b in range(nb):
            lo = max(0, b - jump)
            hi = min(nb - 1, b + jump)
            best = acc[lo]
            arg = lo
            for j in range(lo + 1, hi + 1):
                if acc[j] > best:
                    best = acc[j]
                    arg = j
            new[b] = best + score[t, b]
            back[t, b] = arg
        acc[:] = new
    path = np.empty(nt, dtype=np.int64)
    path[nt - 1] = int(np.argmax(acc))
    for t in range(nt - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path


@numba.njit(**_NJIT)
def resample_revs(coef: NDArray[np.float64], t_first: float, fs: float, ref_t: NDArray[np.float64],
                  ref_f: NDArray[np.float64], ref_cum: NDArray[np.float64], j0: int, n: int, step: float,
                  r0: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Values at the angles ``(j0 + q) * step`` revolutions (q = 0..n-1), fused inversion + B-spline.

    The angle relative to the reference start is ``(j0 + q) * step - r0``; its time comes from the
    closed-form inverse of the piecewise-linear frequency's integral (as :func:`invert_revs`), the
    value from the cubic B-spline `coef` of samples starting at `t_first` (rate `fs`). Also returns
    the rotation frequency at each angle.

    Two passes, the same arithmetic as one: the sample positions of each reference interval's run of
    angles (~100) in a branch-free loop that vectorises (sqrt and division are exact in SIMD too), then
    the B-spline at each position; fused in one loop with the interval search, neither vectorised
    (an hour at 2 spr: 0.9 s, 0.5 s in two passes, identical values).
    """
    m = ref_t.shape[0]
    vals = np.empty(n, dtype=np.float64)  # sample positions first, then the values there
    hz = np.empty(n, dtype=np.float64)
    # the reference interval's start, frequency and slope are loaded (and the slope divided) once per
    # interval, not once per angle sample
    i = 0
    f0 = ref_f[0]
    s = (ref_f[1] - f0) / (ref_t[1] - ref_t[0])
    c0 = ref_cum[0]
    t0 = ref_t[0]
    c_next = ref_cum[1] if m > 2 else np.inf
    q = 0
    while q < n:
        r = max((j0 + q) * step - r0, 0.0)
        if c_next <= r:
            while i < m - 2 and ref_cum[i + 1] <= r:
                i += 1
            f0 = ref_f[i]
            s = (ref_f[i + 1] - f0) / (ref_t[i + 1] - ref_t[i])
            c0 = ref_cum[i]
            t0 = ref_t[i]
            c_next = ref_cum[i + 1] if i < m - 2 else np.inf
        # angles q..qe-1 lie in this interval (r < c_next; r increases with q): estimated, then exact
        qe = n
        if c_next != np.inf:
            qe = min(n, max(q + 1, int((c_next + r0) / step) - j0))
            while qe < n and max((j0 + qe) * step - r0, 0.0) < c_next:
                qe += 1
            while qe > q + 1 and max((j0 + qe - 1) * step - r0, 0.0) >= c_next:
                qe -= 1
        # slices: indexing by q + p (signed) would carry numba's wrap-around test and not vectorise
        hv = hz[q:qe]
        uv = vals[q:qe]
        jq = j0 + q
        for p in range(qe - q):
            rp = (jq + p) * step - r0
            rp = rp if rp > 0.0 else 0.0
            dr = rp - c0
            disc = f0 * f0 + 2.0 * s * dr
            disc = disc if disc > 0.0 else 0.0
            den = f0 + np.sqrt(disc)
            dt = 2.0 * dr / den if den > 0.0 else 0.0
            hv[p] = f0 + s * dt
            uv[p] = (t0 + dt - t_first) * fs
        q = qe
    for q in range(n):
        vals[q] = _bspline_at(coef, vals[q])
    return vals, hz


@numba.njit(**_NJIT)
def _bspline_coefficients_serial(x: NDArray) -> NDArray[np.float64]:
    """:func:`bspline_coefficients` in one causal and one anti-causal pass (short signals; the reference
    of the 4-lane form)."""
    n = x.shape[0]
    c = np.empty(n, dtype=np.float64)
    if n == 1:
        c[0] = x[0]
        return c
    z = np.sqrt(3.0) - 2.0
    # causal initialisation for mirror-symmetric extension (truncated geometric sum)
    horizon = min(n, 40)
    zk = z
    s = float(x[0])
    for k in range(1, horizon):
        s += zk * x[k]
        zk *= z
    c[0] = s
    # the previous coefficient carried in a register and the gain 6 applied on the way back: the same
    # operations as three passes over c (an hour at 10 kHz: 0.32 -> 0.24 s), the same values
    prev = s
    for k in range(1, n):
        prev = x[k] + z * prev
        c[k] = prev
    prev = (z / (z * z - 1.0)) * (z * c[n - 2] + c[n - 1])
    c[n - 1] = 6.0 * prev
    for k in range(n - 1):
        kk = n - 2 - k
        prev = z * (prev - c[kk])
        c[kk] = 6.0 * prev
    return c


@numba.njit(**_NJIT)
def bspline_coefficients(x: NDArray) -> NDArray[np.float64]:
    """Interpolating cubic B-spline coefficients of `x` (mirror boundaries), O(n), float64.

    The inverse of the B-spline's sampled kernel (1, 4, 1)/6 as a causal and an anti-causal
    first-order recursion with pole ``z = sqrt(3) - 2`` (Unser 1999); equals
    ``scipy.ndimage.spline_filter1d(x, order=3, mode="mirror")`` to rounding.

    Each recursion waits on the previous step, so a long signal runs as 4 interleaved lanes (quarters),
    each started from the 40 samples before it (``|z|**40 = 1e-23``: below the rounding of the first
    value it feeds): 4 independent chains in flight instead of one, 0.33 -> 0.19 s for an hour at
    10 kHz, the same coefficients (bit for bit where measured) as :func:`_bspline_coefficients_serial`.
    """
    n = x.shape[0]
    W = 40
    if n < 1024:
        return _bspline_coefficients_serial(x)
    c = np.empty(n, dtype=np.float64)
    z = np.sqrt(3.0) - 2.0
    B = (n - 1) // 4  # lane 3 holds at least B + 1: its end condition lies beyond the interleaved part
    xa, xb, xc, xd = x[0:B], x[B:2 * B], x[2 * B:3 * B], x[3 * B:]
    ca, cb, cc, cd = c[0:B], c[B:2 * B], c[2 * B:3 * B], c[3 * B:]
    # causal: lane 0 from the mirror initialisation, lanes 1..3 warmed up over the W samples before them
    zk = z
    p0 = float(x[0])
    for k in range(1, W):
        p0 += zk * x[k]
        zk *= z
    p1 = 0.0
    p2 = 0.0
    p3 = 0.0
    for k in range(W):
        p1 = x[B - W + k] + z * p1
        p2 = x[2 * B - W + k] + z * p2
        p3 = x[3 * B - W + k] + z * p3
    ca[0] = p0
    p1 = xb[0] + z * p1
    p2 = xc[0] + z * p2
    p3 = xd[0] + z * p3
    cb[0] = p1
    cc[0] = p2
    cd[0] = p3
    for k in range(1, B):
        p0 = xa[k] + z * p0
        p1 = xb[k] + z * p1
        p2 = xc[k] + z * p2
        p3 = xd[k] + z * p3
        ca[k] = p0
        cb[k] = p1
        cc[k] = p2
        cd[k] = p3
    for k in range(B, cd.shape[0]):
        p3 = xd[k] + z * p3
        cd[k] = p3
    # anti-causal: lanes 0..2 warmed up over the W causal values after them (read before any is
    # overwritten), lane 3 from the mirror end condition through its tail beyond B
    q0 = 0.0
    q1 = 0.0
    q2 = 0.0
    for k in range(W - 1, -1, -1):
        q0 = z * (q0 - cb[k])
        q1 = z * (q1 - cc[k])
        q2 = z * (q2 - cd[k])
    m3 = cd.shape[0]
    q3 = (z / (z * z - 1.0)) * (z * cd[m3 - 2] + cd[m3 - 1])
    cd[m3 - 1] = 6.0 * q3
    for k in range(m3 - 2, B - 1, -1):
        q3 = z * (q3 - cd[k])
        cd[k] = 6.0 * q3
    for k in range(B - 1, -1, -1):
        q0 = z * (q0 - ca[k])
        q1 = z * (q1 - cb[k])
        q2 = z * (q2 - cc[k])
        q3 = z * (q3 - cd[k])
        ca[k] = 6.0 * q0
        cb[k] = 6.0 * q1
        cc[k] = 6.0 * q2
        cd[k] = 6.0 * q3
    return c


@numba.njit(nogil=True, cache=True, fastmath=True)
def fir_decimate(v: NDArray[np.float64], h: NDArray[np.float64], m: int, q0: int, n: int) -> NDArray[np.float64]:
    """``y[k] = sum_i h[i] v[(q0 + k) m - i]`` for k = 0..n-1 (indices inside `v` required).

    Only the kept outputs are computed, each one contiguous dot product over a slice of `v`. Indexing
    through the slice matters: ``v[base + i]`` with a signed `base` carries numba's negative-index
    wrap-around test on every load, which kept the loop from vectorising (an hour's order filter at 2 spr:
    0.95 s; 0.2 s through the slice; sums in another order, the same to 1e-15). The taps are not paired
    by symmetry: the pairs' reversed loads cost more than the products they save."""
    y = np.empty(n, dtype=np.float64)
    nt = h.shape[0]
    hr = h[::-1].copy()
    for k in range(n):
        base = (q0 + k) * m - (nt - 1)
        w = v[base:base + nt]
        acc = 0.0
        for i in range(nt):
            acc += hr[i] * w[i]
        y[k] = acc
    return y


@numba.njit(nogil=True, cache=True)
def cosine_window(a: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Periodic general-cosine window ``sum_k a[k] cos(k x)``, x = -pi + 2 pi j / n (j = 0..n-1).

    One cosine a point, the higher terms by the Chebyshev recurrence cos(k x) = 2 cos x cos((k-1) x)
    - cos((k-2) x) in registers, and the second half mirrored (w[n - j] = w[j])."""
    w = np.empty(n, dtype=np.float64)
    h = n // 2
    dx = 2.0 * np.pi / n
    for j in range(h + 1):
        c = np.cos(-np.pi + j * dx)
        t_prev = 1.0
        t_cur = c
        acc = a[0]
        for k in range(1, a.shape[0]):
            acc += a[k] * t_cur
            t_next = 2.0 * c * t_cur - t_prev
            t_prev = t_cur
            t_cur = t_next
        w[j] = acc
    for j in range(h + 1, n):
        w[j] = w[n - j]
    return w


@numba.njit(nogil=True, cache=True)
def cosine_windowed_power(X: NDArray[np.complex128], a: NDArray[np.float64], L: int, scale2: NDArray[np.float64],
                          out: NDArray[np.float64]) -> None:
    """``out[r, n] = scale2[n] |Y[r, n]|**2`` for the bins n < ``out.shape[1]`` of the DFT of ``x * w``, from
    the rfft rows `X` of the length-`L` blocks ``x``, `w` the periodic general-cosine window
    ``sum_k a[k] cos(k (-pi + 2 pi j / L))``.

    ``cos(k x_j) = (-1)^k cos(2 pi k j / L)``, so the window shifts the spectrum by +-k bins:
    ``Y[n] = a_0 X[n] + sum_k (-1)^k a_k / 2 (X[n - k] + X[n + k])``, bins below 0 and above L/2 by
    conjugate symmetry (L > 2 K required)."""
    rows, nk = out.shape
    K = a.shape[0] - 1
    c = np.empty(K + 1)
    c[0] = a[0]
    for k in range(1, K + 1):
        c[k] = (-1.0) ** k * a[k] / 2.0
    half = L // 2
    for r in range(rows):
        x = X[r]
        o = out[r]
        for n in range(nk):
            acc = c[0] * x[np.uint64(n)]
            if n >= K and n + K <= half:  # inside: no symmetry needed
                for k in range(1, K + 1):
                    acc += c[k] * (x[np.uint64(n - k)] + x[np.uint64(n + k)])
            else:
                for k in range(1, K + 1):
                    for i in (n - k, n + k):
                        j = i % L
                        acc += c[k] * (np.conj(x[L - j]) if j > half else x[j])
            o[n] = (acc.real * acc.real + acc.imag * acc.imag) * scale2[n]


@numba.njit(**_NJIT)
def fourstep_twiddle(A: NDArray[np.complex128], N: int) -> None:
    """``A[k1, n2] *= exp(-2 pi i n2 k1 / N)`` in place (the four-step FFT's twiddle factors).

    Each factor is the product of two tabulated ones, ``k1 = 64 b + a``: ``W^(n2 a) W^(64 b n2)``, whose
    phases are reduced exactly in integers (``(a n2) mod N``) before the cosine and sine: 2 roundings
    a factor instead of one sincos per element (1e7 of them for an hour's block)."""
    rows, N2 = A.shape
    B = 64
    nh = (rows + B - 1) // B
    lo = np.empty((B, N2), dtype=np.complex128)
    hi = np.empty((nh, N2), dtype=np.complex128)
    for a in range(B):
        for n2 in range(N2):
            ph = -2.0 * np.pi * ((a * n2) % N) / N
            lo[a, n2] = complex(np.cos(ph), np.sin(ph))
    for b in range(nh):
        for n2 in range(N2):
            ph = -2.0 * np.pi * ((b * B * n2) % N) / N
            hi[b, n2] = complex(np.cos(ph), np.sin(ph))
    for k1 in range(rows):
        tl = lo[k1 % B]
        th = hi[k1 // B]
        row = A[k1]
        for n2 in range(N2):
            row[n2] *= tl[n2] * th[n2]


@numba.njit(**_NJIT)
def fourstep_bins(C: NDArray[np.complex128], N1: int, n_out: int) -> NDArray[np.complex128]:
    """Bins 0..n_out-1, in order, of the real DFT whose four-step rows are `C`: ``X[k1 + N1 k2] = C[k1, k2]``
    for ``k1 <= N1 / 2`` and, the input being real, ``conj(C[N1 - k1, N2 - 1 - k2])`` above."""
    N2 = C.shape[1]
    out = np.empty(n_out, dtype=np.complex128)
    h = N1 // 2
    n_k2 = (n_out + N1 - 1) // N1
    T = 16  # a tile of 16 k2 (columns of C) for all k1: each row's 16 values are read together
    for t0 in range(0, n_k2, T):
        t1 = min(n_k2, t0 + T)
        for k1 in range(N1):
            for k2 in range(t0, t1):
                k = k1 + N1 * k2
                if k < n_out:
                    out[k] = C[k1, k2] if k1 <= h else np.conj(C[N1 - k1, N2 - 1 - k2])
    return out


@numba.njit(nogil=True, cache=True, fastmath=True)
def scaled_magnitude(spec: NDArray[np.complex64], scale: NDArray[np.float32], square: bool,
                     out: NDArray[np.float32]) -> None:
    """``out = (|spec| * scale)`` or its square, row by row (float32, no temporaries)."""
    n, m = spec.shape
    for i in range(n):
        for j in range(m):
            v = spec[i, j]
            p = v.real * v.real + v.imag * v.imag
            if square:
                out[i, j] = p * (scale[j] * scale[j])
            else:
                out[i, j] = np.sqrt(p) * scale[j]


@numba.njit(nogil=True, cache=True)
def accumulate_power(spec: NDArray, acc: NDArray[np.float64]) -> None:
    """``acc += sum over rows of |spec|**2`` (accumulated in float64)."""
    n, m = spec.shape
    for i in range(n):
        for j in range(m):
            v = spec[i, j]
            acc[j] += float(v.real) * float(v.real) + float(v.imag) * float(v.imag)
