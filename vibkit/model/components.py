"""The physics terms of the model: each a component with a switch and its own parameters.

A term turns the operating state (wheel revolutions θ(t) in rev, wheel speed, motor torque) into
the time series the integrator needs: the motor torque with ripple, the mesh stiffness k(t) and
transmission error e(t), the contact irregularities r(t) under each wheel (polygon + track), the
bearing-stiffness factor and the creep damping. Names follow the vocabulary of DESIGN.md.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .assembly import DrivetrainModel
from .params import torque_stiffness_factor

__all__ = [
    "SEED002_RIPPLE",
    "Term",
    "TrackProfile",
    "active_terms",
    "excitation_series",
    "motor_torque_from_speed",
]

log = logging.getLogger(__name__)

#: seed 002: harmonic torque 6X 3.7 %, 12X 2.5 %, 18X 1.9 % of the fundamental (mean) torque
SEED002_RIPPLE = MappingProxyType({6: 0.037, 12: 0.025, 18: 0.019})
DEFAULT_POLYGON_MM = 0.01  # seed 000: the ideal 20th-order polygon of 0.01 mm


@dataclass(frozen=True, slots=True)
class Term:
    """One physics term as simulated: its vocabulary name, whether it is on, its parameters."""

    physics: str
    enabled: bool
    parameters: Mapping[str, Any] = field(default_factory=dict)


def _ripple_fractions(model: DrivetrainModel) -> tuple[tuple[int, float], ...]:
    exc = model.config.excitations
    fr = exc.torque_ripple_fractions
    out = []
    for i, h in enumerate(exc.torque_ripple_harmonics):
        out.append(
            (h, float(fr[i]) if fr is not None else float(SEED002_RIPPLE.get(h, 0.037 * 6 / h)))
        )
    return tuple(out)


def _polygon(model: DrivetrainModel) -> tuple[tuple[int, float, float], ...]:
    exc = model.config.excitations
    amps = exc.polygon_amplitudes_mm
    if exc.polygon_orders and amps is None:
        log.info(
            "polygon_amplitudes_mm absent: simulating %.3f mm per order (seed 000)",
            DEFAULT_POLYGON_MM,
        )
    phases = exc.polygon_phases_rad
    return tuple(
        (
            N,
            (float(amps[i]) if amps is not None else DEFAULT_POLYGON_MM) * 1e-3,
            float(phases[i]) if phases is not None else 0.0,
        )
        for i, N in enumerate(exc.polygon_orders)
    )


def _mesh_te(model: DrivetrainModel) -> tuple[tuple[int, float, float], ...]:
    """(harmonic, TE amplitude m, stiffness ripple fraction) per mesh harmonic."""
    exc = model.config.excitations
    p = model.params
    te1 = p["te_mesh_um"] if p["te_mesh_um"] is not None else 0.5 * model.quantities["fi_um"]
    ripple = model.quantities["mesh_stiffness_ripple"]
    out = []
    for i, h in enumerate(exc.mesh_harmonics):
        a = float(exc.mesh_amplitudes[i]) if exc.mesh_amplitudes is not None else te1 / h**2
        out.append((h, a * 1e-6, float(ripple[h - 1]) if h <= len(ripple) else 0.0))
    return tuple(out)


def active_terms(model: DrivetrainModel) -> tuple[Term, ...]:
    """Every term of the model with its switch and the parameters it will use."""
    cfg = model.config
    exc, st, p = cfg.excitations, cfg.structure, model.params
    te_shaft = p["te_shaft_um"]
    mesh = _mesh_te(model)
    terms = [
        Term(
            "mesh_harmonics",
            bool(exc.mesh_harmonics),
            {
                "harmonics": [h for h, _, _ in mesh],
                "te_um": [a * 1e6 for _, a, _ in mesh],
                "stiffness_ripple": [r for _, _, r in mesh],
                "mean_stiffness_n_per_m": model.quantities["mesh_stiffness_n_per_m"],
                "te_shaft_um": {"pinion": float(te_shaft or 0.0), "gear": float(te_shaft or 0.0)},
            },
        ),
        Term(
            "gear_eccentricity",
            bool(exc.eccentricity),
            {
                "eccentricity": [
                    {"shaft": e.shaft, "am": e.am, "pm": e.pm} for e in exc.eccentricity
                ]
            },
        ),
        Term(
            "wheel_polygonization",
            bool(exc.polygon_orders),
            {
                "orders": [n for n, _, _ in _polygon(model)],
                "amplitudes_mm": [a * 1e3 for _, a, _ in _polygon(model)],
                "phases_rad": [ph for _, _, ph in _polygon(model)],
                "right_phase_rad": p["polygon_right_phase_rad"],
            },
        ),
        Term(
            "contact_loss",
            exc.contact == "hertz",
            {
                "contact": exc.contact,
                "hertz_constant_m_per_n23": model.quantities["hertz_constant_m_per_n23"],
                "static_wheel_load_n": model.quantities["static_wheel_load_n"],
            },
        ),
        Term(
            "track_irregularity",
            exc.rail_irregularity,
            {"rail_psd_av": p["rail_psd_av"], "rail_roughness_psd": p["rail_roughness_psd"]},
        ),
        Term(
            "motor_torque_ripple",
            bool(exc.torque_ripple_harmonics),
            {
                "harmonics": [h for h, _ in _ripple_fractions(model)],
                "fractions": [f for _, f in _ripple_fractions(model)],
                "rated_slip_hz": p["motor_rated_slip_hz"],
            },
        ),
        Term(
            "wheelset_flexibility",
            st.wheelset_flexible,
            {
                "modes": [
                    {"name": m.name, "freq_hz": m.freq_hz, "damping_ratio": m.damping_ratio}
                    for m in p.wheelset_modes
                ],
                "frame": p["wheelset_frame"],
            },
        ),
        Term(
            "torque_dependent_stiffness",
            st.torque_dependent_stiffness,
            {"reference_torque_nm": p["reference_torque_nm"]},
        ),
        Term(
            "structural_mode",
            bool(cfg.modes),
            {
                "modes": [
                    {"name": m.name, "freq_hz": m.freq_hz, "damping_ratio": m.damping_ratio}
                    for m in cfg.modes
                ]
            },
        ),
    ]
    if exc.pinion_orders:
        amps = exc.pinion_amplitudes or (p["pinion_force_n"],) * len(exc.pinion_orders)
        terms.append(
            Term("pinion_orders", True, {"orders": list(exc.pinion_orders), "force_n": list(amps)})
        )
    if exc.eccentricity and not exc.mesh_harmonics:
        warnings.warn(
            "[excitations] eccentricity modulates the mesh excitation, but mesh_harmonics is empty: "
            "the eccentricity has no effect",
            UserWarning,
            stacklevel=3,
        )
    return tuple(terms)


def motor_torque_from_speed(
    t: NDArray[np.float64], wheel_hz: NDArray[np.float64], model: DrivetrainModel
) -> NDArray[np.float64]:
    """Motor torque (N*m) that drives the vehicle along the speed profile, within the motor characteristic.

    Demand T = (m dv/dt + F_res(v)) R / i with F_res = a + c v^2 (v in km/h), clipped to the
    characteristic |T| <= min(T_max, P / ω_pinion) (constant torque, then constant power; seed 002
    eq. 5); braking is electric (the same characteristic, negative).
    """
    p = model.params
    dtr = model.config.drivetrain
    R = dtr.wheel_radius_m
    v = wheel_hz * 2 * np.pi * R  # m/s
    dvdt = np.gradient(v, t) if t.size > 1 else np.zeros_like(v)
    vk = v * 3.6
    f_res = p["resistance_a_n"] * (v > 0.1) + p["resistance_c_n_per_kmh2"] * vk**2
    demand = (p["vehicle_mass_per_axle_kg"] * dvdt + f_res) * R / dtr.ratio
    w_p = np.maximum(2 * np.pi * wheel_hz * dtr.ratio, 1e-6)
    limit = np.minimum(p["motor_max_torque_nm"], p["motor_rated_power_kw"] * 1e3 / w_p)
    return np.clip(demand, -limit, limit)


class TrackProfile:
    """A seeded random vertical rail profile η(x) (m) for each rail, shaped by a PSD.

    S(Ω) = A_v Ω_c² / ((Ω² + Ω_r²)(Ω² + Ω_c²)) + A_s / Ω³ (one-sided, m² per rad/m), German
    high-speed low-interference form (Ω_r = 0.0206, Ω_c = 0.8246 rad/m) plus a short-wave roughness
    term; wavelengths from `min_wavelength_m` to 200 m.

    The profile is made of independent blocks of 2^18 points (spacing λ_min/4) on a grid fixed in
    space, overlapped by half and cross-faded with sin/cos windows (w₁² + w₂² = 1, so the variance is
    the same everywhere). A block depends only on (seed, rail, block index): the same seed gives the
    same rail at the same distance whatever span is simulated, and any length needs only the blocks it
    crosses (memory stays bounded on long runs).
    """

    OMEGA_R = 0.0206
    OMEGA_C = 0.8246
    BLOCK = 2**18

    def __init__(
        self, x0: float, x1: float, *, av: float, a_s: float, min_wavelength_m: float, seed: int
    ) -> None:
        self.dx = min_wavelength_m / 4
        self.seed = int(seed)
        n = self.BLOCK
        om = 2 * np.pi * np.fft.rfftfreq(n, self.dx)
        om_safe = np.where(om > 0, om, 1.0)
        psd = (
            av * self.OMEGA_C**2 / ((om**2 + self.OMEGA_R**2) * (om**2 + self.OMEGA_C**2))
            + a_s / om_safe**3
        )
        psd[(om < 2 * np.pi / 200.0) | (om > 2 * np.pi / min_wavelength_m)] = 0.0
        self.psd_omega = om
        self.psd = psd
        d_om = 2 * np.pi / (n * self.dx)
        # irfft of c_k (complex normal, E|c|^2 = 2 s^2) gives 2 Re(c e^(i..)) / n per bin, variance 4 s^2 / n^2:
        # s = n sqrt(S dOmega / 4) makes the variance of each bin S dOmega (one-sided PSD)
        self._amp = np.sqrt(psd * d_om / 4) * n
        u = (np.arange(n) + 0.5) / n
        self._window = np.sin(np.pi * u)  # block k and k+1 overlap by n/2: sin^2 + cos^2 = 1
        self._cache: dict[tuple[int, int], NDArray[np.float64]] = {}
        self.x_range = (float(x0), float(x1))

    def _block(self, side: int, k: int) -> NDArray[np.float64]:
        key = (side, k)
        if key not in self._cache:
            if len(self._cache) >= 8:
                self._cache.pop(next(iter(self._cache)))
            rng = np.random.default_rng([self.seed, side, k + 2**40, 20251212])
            z = (
                rng.standard_normal(self._amp.size) + 1j * rng.standard_normal(self._amp.size)
            ) * self._amp
            # one zero past the end: block k ends where block k+2 starts (window 0 there)
            self._cache[key] = np.append(np.fft.irfft(z, self.BLOCK) * self._window, 0.0)
        return self._cache[key]

    def at(self, x: NDArray[np.float64], side: int) -> NDArray[np.float64]:
        """η at distances `x` (m) on rail `side` (0 left, 1 right); linear between grid points."""
        g = np.asarray(x, dtype=float) / self.dx  # grid coordinate; block k starts at k * BLOCK/2
        hop = self.BLOCK // 2
        out = np.zeros(g.shape)
        if g.size == 0:
            return out
        k_lo = int(np.floor(g.min() / hop)) - 1
        k_hi = int(np.floor(g.max() / hop))
        grid = np.arange(self.BLOCK + 1)
        for k in range(k_lo, k_hi + 1):
            local = g - k * hop
            inside = (local >= 0) & (local < self.BLOCK)
            if inside.any():
                blk = self._block(side, k)
                out[inside] += np.interp(local[inside], grid, blk)
        return out


@dataclass(frozen=True, slots=True, eq=False)
class Excitation:
    """Time series for one chunk of internal steps (all shape (n,))."""

    U: NDArray[
        np.float64
    ]  # (n, 3): motor torque (with ripple), wheel reaction torque, pinion force
    kmesh: NDArray[np.float64]
    te: NDArray[np.float64]
    rl: NDArray[np.float64]
    rr: NDArray[np.float64]
    kbfac: NDArray[np.float64]
    ccreep: NDArray[np.float64]
    torque: NDArray[np.float64]  # mean motor torque (no ripple)


def excitation_series(
    model: DrivetrainModel,
    t: NDArray[np.float64],
    revs: NDArray[np.float64],
    wheel_hz: NDArray[np.float64],
    torque: NDArray[np.float64],
    track: TrackProfile | None,
    slip_phase: NDArray[np.float64],
) -> Excitation:
    """Every active term evaluated at the internal times `t` (wheel revolutions `revs`)."""
    cfg = model.config
    exc, st, p = cfg.excitations, cfg.structure, model.params
    dtr = cfg.drivetrain
    n = t.size
    ratio = dtr.ratio
    two_pi = 2 * np.pi
    # motor torque and ripple at 6n x the electrical frequency (slip included)
    tm = torque.copy()
    if exc.torque_ripple_harmonics:
        phi_el = two_pi * (dtr.motor_pole_pairs * ratio * revs) + slip_phase
        for h, frac in _ripple_fractions(model):
            tm += frac * np.abs(torque) * np.sin(h * phi_el)
    U = np.empty((n, 3))
    U[:, 0] = tm
    U[:, 1] = -torque * ratio
    U[:, 2] = 0.0
    if exc.pinion_orders:
        amps = exc.pinion_amplitudes or (p["pinion_force_n"],) * len(exc.pinion_orders)
        for o, a in zip(exc.pinion_orders, amps, strict=True):
            U[:, 2] += a * np.sin(two_pi * o * ratio * revs)
    # mesh: k(t) = k_m(T) (1 + A(t) sum eps_h cos h(phi_m + P(t))), e(t) = A(t) sum a_h sin h(phi_m + P) + shaft TE
    km0 = model.quantities["mesh_stiffness_n_per_m"]
    km = np.full(n, km0)
    kbfac = np.ones(n)
    if st.torque_dependent_stiffness:
        km = km0 * torque_stiffness_factor(torque, p["reference_torque_nm"], kind="mesh")
        kbfac = torque_stiffness_factor(torque, p["reference_torque_nm"], kind="bearing")
    te = np.zeros(n)
    kmesh = km.copy()
    if exc.mesh_harmonics:
        am = np.ones(n)
        pm = np.zeros(n)
        for e in exc.eccentricity:
            phs = two_pi * (ratio if e.shaft == "pinion" else 1.0) * revs
            am = am * (1.0 + e.am * np.cos(phs))
            pm = pm + e.pm * np.sin(phs)
        phi_m = two_pi * dtr.gear_teeth * revs + pm
        for h, a, eps in _mesh_te(model):
            te += am * a * np.sin(h * phi_m)
            if eps:
                kmesh += km * am * eps * np.cos(h * phi_m)
        # TE at the shaft rates (runout): off unless [model] te_shaft_um is given
        ts = float(p["te_shaft_um"] or 0.0) * 1e-6
        if ts > 0:
            te += ts * np.sin(two_pi * ratio * revs + 0.3) + ts * np.sin(two_pi * revs + 1.1)
    # contact irregularities: polygon (r = sum A_N sin(N theta + phi_N)) and track
    rl = np.zeros(n)
    rr = np.zeros(n)
    for N, a, ph in _polygon(model):
        rl += a * np.sin(two_pi * N * revs + ph)
        rr += a * np.sin(two_pi * N * revs + ph + p["polygon_right_phase_rad"])
    if track is not None:
        x = two_pi * dtr.wheel_radius_m * revs
        rl += track.at(x, 0)
        rr += track.at(x, 1)
    # creep damping of the wheelset rotation: 2 f11 R^2 / v
    v = np.maximum(two_pi * dtr.wheel_radius_m * wheel_hz, 1.0)
    ccreep = 2 * p["creep_coefficient_n"] * dtr.wheel_radius_m**2 / v
    return Excitation(U, kmesh, te, rl, rr, kbfac, ccreep, torque)
