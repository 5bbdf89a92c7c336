"""Vold–Kalman order extraction (second generation), several orders jointly.

The second-generation Vold–Kalman filter [1]_ [2]_ writes a measured signal ``y(n)`` as a sum of
components whose carriers are known from the speed reference and whose complex envelopes
``a_k(n)`` are unknown but smooth:

* data equation:        ``y(n) = sum_k a_k(n) c_k(n) + eta(n)``,  ``c_k(n) = exp(j theta_k(n))``
* structural equation:  ``nabla^p a_k(n) = eps_k(n)``  (the p-th difference of each envelope is small)

with ``theta_k(n) = 2 pi * order_k * (shaft revolutions at sample n)`` (or ``2 pi f t`` for a
fixed-frequency line solved with them). Minimising ``sum_k r^2 |A_p a_k|^2 + |y - sum_k C_k a_k|^2``
gives the normal equations ([2]_, eq. 12)

    ``(r^2 A_p^T A_p + I) a_k + sum_{l != k} C_k^H C_l a_l = C_k^H y``,   k = 1..K

``A_p`` is the p-th difference matrix and ``C_k = diag(c_k)``. The unknowns are interleaved sample
by sample, so the ``K n`` system is Hermitian, positive definite and banded with ``K p``
super-diagonals: it is solved by banded Cholesky, O(n K^2 p^2) in time and O(n K p) in memory.
With one component the matrix is real and the same for every block of a record: it is factored
once (:func:`scipy.linalg.cholesky_banded`) and every block is a pair of triangular solves. With
several, the matrix depends on the carriers' phases and is factored block by block, by a compiled
kernel that builds, factors and solves the band in one pass (``_vold_kalman_kernel``: LAPACK's
``?pbsv`` through :func:`scipy.linalg.solveh_banded` gives the same solution, to rounding, 2x slower,
its time going to per-column call overhead at ``K p = 4`` super-diagonals). The system is the sparse
matrix :func:`normal_matrix` returns (scipy.sparse), written in band storage.

Components solved jointly are separated even where their frequencies cross (the crossing order and
a resonance or an electrical line; two close orders): what one does not explain is left to the others.

Bandwidth. Away from the other components, the envelope of component k is the baseband signal
``y c_k^*`` low-passed by ``H(f) = 1 / (1 + r^2 (2 sin(pi f / fs))^(2p))`` (zero phase). The
weighting for a -3 dB (amplitude 1/sqrt 2) *full* bandwidth ``B`` Hz around the order ([2]_, eq. 16) is

    ``r^2 = (sqrt(2) - 1) / (2 sin(pi B / (2 fs)))^(2p)``.

The filter's time constant — the decay time of the slowest pole of ``H`` in continuous time, the
envelope's memory — is ``tau = 1 / (omega_0 sin(pi / (2 p)))`` with
``omega_0 = pi B (sqrt 2 - 1)^(-1/(2p))``: ``tau = 0.205 / B`` for p = 1, ``0.361 / B`` for
p = 2 (the default), ``0.550 / B`` for p = 3. A narrower band separates closer components but
follows amplitude changes more slowly.

Streaming. Long records are solved in blocks (default 2^18 samples) extended by an overlap of
``10 tau`` on each side whose solution is thrown away (the influence of a block end decays as
``exp(-t / tau)``: 5e-5 after 10 tau). Only the first and last ~3 tau of each valid speed segment
carry the filter's end effect.

The complex formulation ([2]_) treats the negative-frequency image of each real component as
noise; it sits 2 f_k away in baseband and is attenuated by ``H(2 f_k)``: orders below ~2 B Hz are
refused.

References
----------
.. [1] H. Vold, J. Leuridan, "High resolution order tracking at extreme slew rates, using Kalman
   tracking filters", SAE Technical Paper 931288, 1993.
.. [2] J. Tůma, "Setting the passband width in the Vold-Kalman order tracking filter", Proc. 12th
   International Congress on Sound and Vibration (ICSV12), Lisbon, 2005; and J. Tůma, "Vehicle
   gearbox noise and vibration: measurement, signal analysis, signal processing and noise reduction
   measures", Wiley, 2014, ch. 9.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from ..recording import Channel
from .speed import SpeedReference

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd
    import scipy.sparse

__all__ = ["ExtractedComponent", "OrderExtraction", "extract_orders", "normal_matrix", "remove_orders",
           "time_constant_s", "vold_kalman_envelopes", "weighting"]

_KMH = 2 * np.pi * 3.6
_OVERLAP_TAU = 10.0
_DEFAULT_BLOCK = 1 << 18

PhaseFn = Callable[[int, int], NDArray[np.float64]]  # (i0, i1) -> cycles, shape (K, i1 - i0)


# =================================================================================================
# the filter's constants
# =================================================================================================
def _check_p(filter_order: int) -> int:
    if isinstance(filter_order, bool) or not isinstance(filter_order, (int, np.integer)) or not 1 <= filter_order <= 4:
        raise ParameterError(f"{filter_order=} must be an integer 1..4 (the order of the structural difference equation)")
    return int(filter_order)


def _check_bandwidth(bandwidth_hz: float, fs: float) -> float:
    if not (isinstance(bandwidth_hz, (int, float, np.floating)) and math.isfinite(bandwidth_hz) and bandwidth_hz > 0):
        raise ParameterError(f"{bandwidth_hz=} must be a finite number > 0 (Hz)")
    if bandwidth_hz >= fs / 4:
        raise ParameterError(f"{bandwidth_hz=} must be below fs/4 = {fs / 4:g} Hz")
    return float(bandwidth_hz)


def weighting(bandwidth_hz: float, fs: float, *, filter_order: int = 2) -> float:
    """Weighting factor ``r`` of the structural equation for a -3 dB full bandwidth `bandwidth_hz`.

    ``r^2 = (sqrt 2 - 1) / (2 sin(pi B / (2 fs)))^(2p)`` (module docstring); the envelope filter is
    then ``1/sqrt 2`` at ``+-B/2`` from the component's frequency.
    """
    p = _check_p(filter_order)
    b = _check_bandwidth(bandwidth_hz, fs)
    return float(math.sqrt((math.sqrt(2.0) - 1.0) / (2.0 * math.sin(math.pi * b / (2.0 * fs))) ** (2 * p)))


def time_constant_s(bandwidth_hz: float, *, filter_order: int = 2) -> float:
    """Time constant of the envelope filter: ``1 / (omega_0 sin(pi / 2p))``, ``omega_0 = pi B (sqrt 2 - 1)^(-1/2p)``."""
    p = _check_p(filter_order)
    if not (math.isfinite(bandwidth_hz) and bandwidth_hz > 0):
        raise ParameterError(f"{bandwidth_hz=} must be a finite number > 0 (Hz)")
    w0 = math.pi * bandwidth_hz * (math.sqrt(2.0) - 1.0) ** (-1.0 / (2 * p))
    return 1.0 / (w0 * math.sin(math.pi / (2 * p)))


def _difference_coefficients(p: int) -> NDArray[np.float64]:
    """Row of the p-th difference matrix: (-1)^(p-s) binom(p, s)."""
    return np.array([(-1.0) ** (p - s) * math.comb(p, s) for s in range(p + 1)])


def _ata_diagonals(n: int, p: int) -> NDArray[np.float64]:
    """Diagonals 0..p of ``A_p^T A_p`` (n x n): row d holds entries (i, i + d), i = 0..n-1-d (zero padded)."""
    c = _difference_coefficients(p)
    out = np.zeros((p + 1, n))
    m = n - p  # rows of A_p
    for d in range(p + 1):
        for s in range(p + 1 - d):
            # (A^T A)[i, i+d] += c_s c_{s+d} for the rows r = i - s in [0, m)
            out[d, s:s + m] += c[s] * c[s + d]
    return out


def normal_matrix(cycles: NDArray[np.float64], r: float, *, filter_order: int = 2) -> scipy.sparse.csr_matrix:
    """The normal-equation matrix (K n x K n, unknowns interleaved by sample) as a scipy.sparse matrix.

    For checks and small problems; :func:`vold_kalman_envelopes` solves the same system in band storage.

    Parameters
    ----------
    cycles : ndarray, shape (K, n)
        Carrier phase of each component in cycles (``theta / 2 pi``).
    r : float
        Weighting factor (:func:`weighting`).
    """
    import scipy.sparse as sp

    p = _check_p(filter_order)
    cyc = np.atleast_2d(np.asarray(cycles, float))
    k_, n = cyc.shape
    ata = sp.diags([_ata_diagonals(n, p)[d, : n - d] for d in range(p + 1)], list(range(p + 1)), shape=(n, n))
    ata = ata + sp.triu(ata, 1).T
    m = sp.kron(r * r * ata + sp.identity(n), sp.identity(k_), format="lil")
    c = np.exp(2j * np.pi * cyc)
    m = m.tocsr().astype(complex)
    rows, cols, vals = [], [], []
    for k in range(k_):
        for l_ in range(k_):
            if k != l_:
                rows.append(np.arange(n) * k_ + k)
                cols.append(np.arange(n) * k_ + l_)
                vals.append(np.conj(c[k]) * c[l_])
    if rows:
        m = m + sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=m.shape)
    return m.tocsr()


# =================================================================================================
# the kernel: one block, then the stream
# =================================================================================================
def _band_upper(n: int, p: int, r2: float, cyc: NDArray[np.float64]) -> NDArray[np.complex128]:
    """Upper band storage (u + 1, K n) of the joint normal matrix, u = K p (solveh_banded layout:
    ``ab[u + i - j, j] = M[i, j]`` for i <= j)."""
    k_ = cyc.shape[0]
    u = k_ * p
    ab = np.zeros((u + 1, k_ * n), complex)
    diag = _ata_diagonals(n, p) * r2
    diag[0] += 1.0
    for d in range(p + 1):
        # structural part: M[(i, k), (i + d, k)] at column j = (i + d) K + k, row offset d K
        row = u - d * k_
        for k in range(k_):
            ab[row, (np.arange(d, n) * k_ + k)] = diag[d, : n - d]
    if k_ > 1:
        c = np.exp(2j * np.pi * cyc)
        for k in range(k_):
            for l_ in range(k + 1, k_):
                # M[(i, k), (i, l)] = conj(c_k) c_l, column i K + l, offset l - k
                ab[u - (l_ - k), np.arange(n) * k_ + l_] = np.conj(c[k]) * c[l_]
    return ab


def _solve_block(y: NDArray[np.float64], cyc: NDArray[np.float64], r2: float, p: int,
                 cache: dict[str, object]) -> NDArray[np.complex128]:
    """Complex envelopes (K, n) of one block; (m, K, n) when `y` holds m signals (m, n) of the same phases."""
    from scipy.linalg import cho_solve_banded, cholesky_banded

    from ._vold_kalman_kernel import joint_envelopes

    k_, n = cyc.shape
    if k_ == 1:
        # real matrix, independent of the phases: factor once per block length
        key = f"chol{n}"
        if key not in cache:
            ab = _band_upper(n, p, r2, np.zeros((1, n))).real.copy()
            for old in [k for k in cache if k.startswith("chol")]:
                del cache[old]
            cache[key] = cholesky_banded(ab, check_finite=False)
        cb = cache[key]
        ph = 2 * np.pi * (cyc[0] - np.floor(cyc[0]))
        yy = np.atleast_2d(y)
        rhs = np.empty((n, 2 * yy.shape[0]))
        rhs[:, 0::2] = (yy * np.cos(ph)).T
        rhs[:, 1::2] = (-yy * np.sin(ph)).T
        sol = cho_solve_banded((cb, False), rhs, check_finite=False)  # type: ignore[arg-type]
        env = (sol[:, 0::2] + 1j * sol[:, 1::2]).T[:, None, :]  # (m, 1, n)
        return env[0] if y.ndim == 1 else env
    # complex Hermitian band, factored per block: built, factored and solved in one compiled pass
    # (solveh_banded on _band_upper gives the same solution 2-3x slower: LAPACK's per-column call overhead)
    work = cache.setdefault("joint", {})
    return joint_envelopes(y, cyc - np.floor(cyc), r2, _difference_coefficients(p), work)  # type: ignore[arg-type]


def vold_kalman_envelopes(y: NDArray[np.float64], cycles: NDArray[np.float64] | PhaseFn, fs: float, *,
                          bandwidth_hz: float, filter_order: int = 2, block: int = _DEFAULT_BLOCK,
                          sink: Callable[[int, int, NDArray[np.complex128]], None] | None = None,
                          n_components: int | None = None) -> NDArray[np.complex128] | None:
    """Joint second-generation Vold–Kalman envelopes of the components whose phases are `cycles`.

    Parameters
    ----------
    y : ndarray, shape (n,) or (m, n)
        Signal, no NaN; m signals of one time base (channels recorded together) share each block's
        factorisation, and the envelopes are then (m, K, n).
    cycles : ndarray, shape (K, n), or callable
        Carrier phase of each component in cycles at each sample, or a function ``(i0, i1) ->
        ndarray (K, i1 - i0)`` giving it block by block (so a long record never holds it whole).
    fs : float
        Sample rate in Hz.
    bandwidth_hz : float
        -3 dB full bandwidth of each component (:func:`weighting`).
    filter_order : int
        Order p of the structural equation (2: envelopes locally linear are passed exactly).
    block : int
        Samples solved per block (besides the overlap of 10 time constants each side).
    sink : callable or None
        ``sink(i0, i1, env)`` receives the envelopes (K, i1 - i0) of samples i0..i1-1 in order;
        nothing is returned then (memory bounded by the block).
    n_components : int or None
        K, needed only when `cycles` is a callable.

    Returns
    -------
    ndarray, shape (K, n) (or (m, K, n)), complex, or None with a `sink`
        Envelopes ``a_k``; the real component is ``2 Re(a_k exp(j 2 pi cycles_k))``, its peak
        amplitude ``2 |a_k|``.
    """
    p = _check_p(filter_order)
    r = weighting(bandwidth_hz, fs, filter_order=p)
    r2 = r * r
    y = np.asarray(y, np.float64)
    n = y.shape[-1]
    if callable(cycles):
        if n_components is None:
            raise ParameterError("n_components must be given with a phase function")
        k_ = int(n_components)
        phase_fn: PhaseFn = cycles
    else:
        cyc_all = np.atleast_2d(np.asarray(cycles, np.float64))
        if cyc_all.shape[1] != n:
            raise ParameterError(f"cycles has {cyc_all.shape[1]} samples, y has {n}")
        k_ = cyc_all.shape[0]

        def phase_fn(i0: int, i1: int) -> NDArray[np.float64]:
            return cyc_all[:, i0:i1]
    if isinstance(block, bool) or not isinstance(block, (int, np.integer)) or block < 16:
        raise ParameterError(f"{block=} must be an integer >= 16 samples")
    ov = math.ceil(_OVERLAP_TAU * time_constant_s(bandwidth_hz, filter_order=p) * fs)
    out = None if sink is not None else np.empty((*y.shape[:-1], k_, n), complex)
    cache: dict[str, object] = {}
    step = max(int(block), 1)
    if n <= step + 2 * ov:  # one block
        step = n
    for b0 in range(0, n, step):
        b1 = min(n, b0 + step)
        e0, e1 = max(0, b0 - ov), min(n, b1 + ov)
        env = _solve_block(y[..., e0:e1], phase_fn(e0, e1), r2, p, cache)[..., b0 - e0: b1 - e0]
        if out is not None:
            out[..., b0:b1] = env
        else:
            sink(b0, b1, env)  # type: ignore[misc]
    return out


# =================================================================================================
# results
# =================================================================================================
@dataclass(frozen=True, slots=True, eq=False)
class ExtractedComponent:
    """Envelope of one extracted order (or fixed-frequency line) over time.

    Attributes
    ----------
    order : float or None
        Order of the reference shaft; None for a fixed-frequency line.
    frequency_hz : float or None
        The fixed line's frequency; None for an order.
    reference : str
        ``"wheel"``, ``"pinion"``, ``"mesh"`` (or ``"fixed"``).
    time_s : ndarray, shape (m,)
        Times of the envelope samples (decimated to `params["output_rate_hz"]`).
    amplitude : ndarray, shape (m,)
        Peak amplitude ``2 |a|`` in `unit`; NaN outside the valid speed segments.
    phase_deg : ndarray, shape (m,)
        Phase of the component against its carrier (cosine reference), degrees.
    speed_kmh : ndarray, shape (m,)
        Vehicle speed at `time_s`.
    """

    order: float | None
    frequency_hz: float | None
    reference: str
    time_s: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    phase_deg: NDArray[np.float64]
    speed_kmh: NDArray[np.float64]

    @property
    def label(self) -> str:
        return f"{self.reference} order {self.order:g}" if self.order is not None else f"{self.frequency_hz:g} Hz line"


@dataclass(frozen=True, slots=True, eq=False)
class OrderExtraction:
    """Vold–Kalman extraction of one channel: one :class:`ExtractedComponent` per order / line.

    ``bandwidth_hz`` is the -3 dB full bandwidth of every component, ``time_constant_s`` its
    envelope memory (module docstring), ``unit`` the channel's (amplitudes peak).
    """

    components: tuple[ExtractedComponent, ...]
    channel: str
    unit: str
    bandwidth_hz: float
    time_constant_s: float
    filter_order: int
    params: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        return pd.concat([pd.DataFrame({"component": c.label, "time_s": c.time_s, "speed_kmh": c.speed_kmh,
                                        f"amplitude [{self.unit} peak]": c.amplitude, "phase_deg": c.phase_deg})
                          for c in self.components], ignore_index=True)


# =================================================================================================
# public analyses
# =================================================================================================
def _spans(x: Channel, speed: SpeedReference) -> list[tuple[int, int]]:
    """Sample ranges of `x` inside the valid segments of `speed`."""
    out = []
    for a, b in speed.segments:
        i0 = max(0, math.ceil((a - x.start_time) * x.fs - 1e-9))
        i1 = min(x.n_samples, math.floor((b - x.start_time) * x.fs + 1e-9) + 1)
        if i1 - i0 >= 16:
            out.append((i0, i1))
    return out


def _check_components(x: Channel, speed: SpeedReference, orders: Sequence[float], shaft_order: float,
                      fixed_hz: Sequence[float], bandwidth_hz: float, spans: list[tuple[int, int]],
                      p: int) -> None:
    nyq = x.fs / 2
    f_wheel = np.concatenate([speed.wheel_hz_at(x.start_time + np.array([i0, i1 - 1]) / x.fs) for i0, i1 in spans]
                             + [speed.wheel_hz[(speed.t >= x.start_time) & (speed.t <= x.end_time)]])
    f_top, f_low = float(f_wheel.max()), float(f_wheel.min())
    for o in orders:
        if not (math.isfinite(o) and o > 0):
            raise ParameterError(f"order={o!r} must be a finite number > 0")
        if o * shaft_order * f_top >= nyq:
            raise ParameterError(f"channel {x.name!r}: order {o:g} reaches {o * shaft_order * f_top:.1f} Hz during the "
                                 f"run, above the Nyquist frequency {nyq:g} Hz")
        if o * shaft_order * f_low < bandwidth_hz:
            raise ParameterError(f"channel {x.name!r}: order {o:g} falls to {o * shaft_order * f_low:.2f} Hz, below "
                                 f"bandwidth_hz={bandwidth_hz:g}; narrow the band or leave out the slow stretch")
    for f in fixed_hz:
        if not (math.isfinite(f) and bandwidth_hz <= f < nyq):
            raise ParameterError(f"fixed_hz={f!r} must lie in [bandwidth_hz, fs/2) = [{bandwidth_hz:g}, {nyq:g}) Hz")
    tau = time_constant_s(bandwidth_hz, filter_order=p)
    longest = max(i1 - i0 for i0, i1 in spans) / x.fs
    if longest < 8 * tau:
        raise ParameterError(f"channel {x.name!r}: the longest valid stretch ({longest:.3g} s) is shorter than 8 time "
                             f"constants ({8 * tau:.3g} s) of bandwidth_hz={bandwidth_hz:g}; widen the band")


def _phase_fn(x: Channel, speed: SpeedReference, i_start: int, orders: Sequence[float], shaft_order: float,
              fixed_hz: Sequence[float]) -> PhaseFn:
    mult = np.asarray(orders, float) * shaft_order
    fx = np.asarray(fixed_hz, float)

    def fn(i0: int, i1: int) -> NDArray[np.float64]:
        t = x.start_time + (i_start + np.arange(i0, i1)) / x.fs
        out = np.empty((mult.size + fx.size, t.size))
        if mult.size:
            revs = speed.wheel_revs_at(t)
            for k, m in enumerate(mult):
                out[k] = revs * m
        for k, f in enumerate(fx):
            out[mult.size + k] = f * t
        return out

    return fn


def _prepare(x: Channel, speed: SpeedReference, orders: Sequence[float] | float, shaft_order: float,
             fixed_hz: Sequence[float], bandwidth_hz: float, filter_order: int
             ) -> tuple[list[float], list[float], list[tuple[int, int]], NDArray[np.float64], int]:
    if not isinstance(x, Channel):
        raise ParameterError(f"x must be a Channel, got {type(x).__name__}")
    if not isinstance(speed, SpeedReference):
        raise ParameterError(f"speed must be a SpeedReference, got {type(speed).__name__}")
    p = _check_p(filter_order)
    _check_bandwidth(bandwidth_hz, x.fs)
    ords = [float(orders)] if isinstance(orders, (int, float, np.floating)) else [float(o) for o in orders]
    fixed = [float(f) for f in fixed_hz]
    if not ords and not fixed:
        raise ParameterError("orders: give at least one order (or a fixed_hz line) to extract")
    if not (math.isfinite(shaft_order) and shaft_order > 0):
        raise ParameterError(f"{shaft_order=} must be a finite number > 0")
    spans = _spans(x, speed)
    if not spans:
        raise ParameterError(f"channel {x.name!r} ({x.start_time:.3f}-{x.end_time:.3f} s) does not overlap the valid "
                             f"segments of the speed reference {list(speed.segments)[:3]}")
    _check_components(x, speed, ords, shaft_order, fixed, bandwidth_hz, spans, p)
    y = x.values
    if np.isnan(y).any():
        raise ParameterError(f"channel {x.name!r}: {int(np.isnan(y).sum())} NaN samples; the Vold–Kalman filter "
                             "needs a gap-free record (cut the stretch out first)")
    return ords, fixed, spans, y, p


def extract_orders(x: Channel, speed: SpeedReference, orders: Sequence[float] | float, *,
                   shaft_order: float = 1.0, reference: str = "wheel", bandwidth_hz: float = 2.0,
                   filter_order: int = 2, fixed_hz: Sequence[float] = (), output_rate_hz: float | None = None,
                   block: int = _DEFAULT_BLOCK) -> OrderExtraction:
    """Envelopes of `orders` of a shaft (and of fixed-frequency lines), extracted jointly.

    Parameters
    ----------
    x : Channel
    speed : SpeedReference
        Wheel rotation; only its valid segments are used (each solved on its own).
    orders : float or sequence of float
        Orders of the reference shaft to extract.
    shaft_order : float
        The reference shaft's rotation in wheel orders (1 wheel, ratio pinion, gear teeth mesh).
    reference : str
        Name of that shaft, carried into the result.
    bandwidth_hz : float
        -3 dB full bandwidth of every component (time constant :func:`time_constant_s`).
    filter_order : int
        p of the structural equation (1..4; 2 passes linear envelope changes exactly).
    fixed_hz : sequence of float
        Fixed-frequency lines (a resonance, an electrical line) solved jointly with the orders, so
        that an order crossing them is not disturbed.
    output_rate_hz : float or None
        Rate of the returned envelope samples; None: ``max(20 B, 10)`` Hz, at most fs.
    block : int
        Samples per solved block (memory bound).

    Returns
    -------
    OrderExtraction

    Raises
    ------
    ParameterError
        No overlap with the speed reference; an order above Nyquist or below the bandwidth at some
        speed; a valid stretch shorter than 8 time constants; NaN samples; bad options.

    Examples
    --------
    >>> from vibkit.testing import order_locked, runup_profile
    >>> sp = runup_profile(60, 120, 10.0)
    >>> x, _ = order_locked(sp, {20.0: 1.5}, fs=2000.0)
    >>> e = extract_orders(x, sp, [20.0], bandwidth_hz=2.0)
    >>> bool(abs(np.median(e.components[0].amplitude) - 1.5) < 0.01)
    True
    """
    ords, fixed, spans, y, p = _prepare(x, speed, orders, shaft_order, fixed_hz, bandwidth_hz, filter_order)
    rate = output_rate_hz if output_rate_hz is not None else max(20.0 * bandwidth_hz, 10.0)
    if not (math.isfinite(rate) and rate > 0):
        raise ParameterError(f"{output_rate_hz=} must be a finite number > 0 (Hz)")
    dec = max(1, round(x.fs / rate))
    k_ = len(ords) + len(fixed)
    idx_all, env_all = [], []
    for i0, i1 in spans:
        keep_idx: list[NDArray[np.int64]] = []
        keep_env: list[NDArray[np.complex128]] = []

        def sink(b0: int, b1: int, env: NDArray[np.complex128], i0: int = i0,
                 keep_idx: list = keep_idx, keep_env: list = keep_env) -> None:
            first = (-(i0 + b0)) % dec  # absolute sample index a multiple of dec
            sel = np.arange(first, b1 - b0, dec)
            keep_idx.append(i0 + b0 + sel)
            keep_env.append(env[:, sel])

        vold_kalman_envelopes(y[i0:i1], _phase_fn(x, speed, i0, ords, shaft_order, fixed), x.fs,
                              bandwidth_hz=bandwidth_hz, filter_order=p, block=block, sink=sink, n_components=k_)
        idx_all.append(np.concatenate(keep_idx))
        env_all.append(np.concatenate(keep_env, axis=1))
        if len(spans) > 1:  # a NaN sample between segments: lines break in plots
            idx_all.append(np.array([-1]))
            env_all.append(np.full((k_, 1), np.nan + 0j))
    idx = np.concatenate(idx_all)[: -1 if len(spans) > 1 else None]
    env = np.concatenate(env_all, axis=1)[:, : idx.size]
    t = np.where(idx >= 0, x.start_time + idx / x.fs, np.nan)
    tt = np.where(np.isfinite(t), t, speed.t_start)
    v = np.where(np.isfinite(t), speed.speed_kmh_at(tt), np.nan)
    comps = []
    for k in range(k_):
        a = env[k]
        o = ords[k] if k < len(ords) else None
        comps.append(ExtractedComponent(o, None if o is not None else fixed[k - len(ords)],
                                        reference if o is not None else "fixed", t, 2.0 * np.abs(a),
                                        np.degrees(np.angle(a)), v))
    tau = time_constant_s(bandwidth_hz, filter_order=p)
    params = {"orders": ords, "shaft_order": shaft_order, "fixed_hz": fixed, "bandwidth_hz": bandwidth_hz,
              "filter_order": p, "weighting_r": weighting(bandwidth_hz, x.fs, filter_order=p),
              "output_rate_hz": x.fs / dec, "block": block, "overlap_s": _OVERLAP_TAU * tau,
              "segments": [(x.start_time + i0 / x.fs, x.start_time + (i1 - 1) / x.fs) for i0, i1 in spans],
              "speed_source": speed.source}
    return OrderExtraction(tuple(comps), x.name, x.unit, float(bandwidth_hz), tau, p, params)


def remove_orders(x: Channel | Sequence[Channel], speed: SpeedReference, orders: Sequence[float], *,
                  shaft_order: float = 1.0, bandwidth_hz: float = 2.0, filter_order: int = 2,
                  fixed_hz: Sequence[float] = (), block: int = _DEFAULT_BLOCK) -> Channel | list[Channel]:
    """`x` with the jointly extracted order waveforms ``2 Re(a_k c_k)`` subtracted (the residual).

    Samples outside the valid speed segments are left unchanged. Same parameters and errors as
    :func:`extract_orders`; the channel keeps its name, unit and rate. `x` may be several channels
    recorded together (one rate, start and length): the filter's matrix depends only on the phases,
    so each block is factored once for all of them, and a list of residuals is returned (their
    start times may differ by less than half a sample; the phases are those of the first).
    """
    chans = [x] if isinstance(x, Channel) else list(x)
    if not chans:
        raise ParameterError("remove_orders: no channel given")
    c0 = chans[0]
    for c in chans[1:]:
        if not isinstance(c, Channel) or (c.fs, c.n_samples) != (c0.fs, c0.n_samples) or \
                abs(c.start_time - c0.start_time) > 0.5 / c0.fs:
            raise ParameterError(f"channel {getattr(c, 'name', c)!r}: not on the time base of {c0.name!r} "
                                 f"({c0.fs:g} Hz, {c0.n_samples} samples from {c0.start_time:g} s)")
    ords, fixed, spans, _, p = _prepare(c0, speed, orders, shaft_order, fixed_hz, bandwidth_hz, filter_order)
    ys = []
    for c in chans:
        if np.isnan(c.values).any():
            raise ParameterError(f"channel {c.name!r}: {int(np.isnan(c.values).sum())} NaN samples; the Vold–Kalman "
                                 "filter needs a gap-free record (cut the stretch out first)")
        ys.append(np.asarray(c.values, np.float64))
    y = np.vstack(ys)
    res = y.copy()
    k_ = len(ords) + len(fixed)
    for i0, i1 in spans:
        fn = _phase_fn(c0, speed, i0, ords, shaft_order, fixed)

        def sink(b0: int, b1: int, env: NDArray[np.complex128], i0: int = i0, fn: PhaseFn = fn) -> None:
            cyc = fn(b0, b1)
            rot = np.exp(2j * np.pi * (cyc - np.floor(cyc)))  # (K, b)
            res[:, i0 + b0: i0 + b1] -= 2.0 * np.real(env * rot[None]).sum(axis=1)

        vold_kalman_envelopes(y[:, i0:i1], fn, c0.fs, bandwidth_hz=bandwidth_hz, filter_order=p, block=block,
                              sink=sink, n_components=k_)
    out = [c.with_values(r) for c, r in zip(chans, res, strict=True)]
    return out[0] if isinstance(x, Channel) else out
