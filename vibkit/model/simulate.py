"""Run the drivetrain model along an operating profile; return a Recording like a measured one."""

from __future__ import annotations

import dataclasses
import logging
import math
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import resample_poly

from ..config import ModelConfig, dumps_config
from ..errors import ConfigError, ParameterError, VibkitError
from ..recording import Channel, Recording
from ..units import conversion_factor, quantity
from .assembly import DrivetrainModel, Sensor, build_model, sensor_for
from .components import (
    Excitation,
    Term,
    TrackProfile,
    active_terms,
    excitation_series,
    motor_torque_from_speed,
)
from .integrator import TERM_NAMES, newmark_chunk, newmark_matrices, no_rotation
from .params import ModelParams, model_params, torque_stiffness_factor
from .profiles import OperatingProfile

__all__ = ["ModelResponse", "SimulationError", "modes_at_torque", "run_model", "simulate"]

log = logging.getLogger(__name__)

_MAX_HOLD_S = 1.0  # the profile may stop this short of the outputs (end values held)
_PAD = 96  # output periods simulated beyond each end, so the anti-aliasing filter has no edge


class SimulationError(VibkitError):
    """The integration went unstable (non-finite, diverged or not converged): names step and term."""


@dataclass(frozen=True, slots=True, eq=False)
class OutputSpec:
    """One output channel: what it measures and where its samples are."""

    name: str
    kind: str  # "acceleration" | "stress" | "tacho" | "speed" | "torque"
    fs: float
    start_time: float
    n_samples: int
    unit: str
    sensor: Sensor | None = None
    template: Channel | None = None


@dataclass(frozen=True, slots=True, eq=False)
class ModelResponse:
    """The model's response at the internal rate (before resampling to the output rates).

    Attributes
    ----------
    t0, fs_internal : float
        Time of the first internal sample (s, warm-up included) and the internal rate (Hz).
    names : tuple of str
        Response (m/s^2) and stress (MPa) channels, the columns of `y`.
    y : ndarray, shape (n, len(names)), float32
    contact_force_n : ndarray, shape (n, 2)
        Total wheel-rail normal force, left and right (N; 0 = contact lost).
    mesh_force_n : ndarray, shape (n,)
        Dynamic mesh force along the line of action (N).
    wheel_revs, torque_nm : ndarray, shape (n,)
        Wheel revolutions and mean motor torque at the internal times.
    model : DrivetrainModel
    terms : tuple of Term
    params : Mapping
        Every setting used (seed, internal rate, warm-up, the derived model quantities).
    """

    t0: float
    fs_internal: float
    names: tuple[str, ...]
    y: NDArray[np.float32]
    contact_force_n: NDArray[np.float32]
    mesh_force_n: NDArray[np.float32]
    wheel_revs: NDArray[np.float64]
    torque_nm: NDArray[np.float64]
    model: DrivetrainModel
    terms: tuple[Term, ...]
    params: Mapping[str, Any] = field(default_factory=dict)

    @property
    def t(self) -> NDArray[np.float64]:
        return self.t0 + np.arange(self.y.shape[0]) / self.fs_internal

    def channel(self, name: str) -> NDArray[np.float32]:
        if name not in self.names:
            raise ParameterError(f"no model output {name!r}; outputs: {', '.join(self.names)}")
        return self.y[:, self.names.index(name)]

    @property
    def min_contact_force_n(self) -> float:
        return float(self.contact_force_n.min()) if self.contact_force_n.size else math.nan

    @property
    def contact_loss_fraction(self) -> float:
        """Fraction of internal steps with either wheel off the rail."""
        if not self.contact_force_n.size:
            return 0.0
        return float(np.mean(np.any(self.contact_force_n <= 0.0, axis=1)))


def internal_rate(model: DrivetrainModel, profile: OperatingProfile, fs_out: float) -> float:
    """Internal rate: an integer multiple of `fs_out`, >= 8 x the highest mesh frequency, 4 x the
    highest excitation harmonic, 8 x the highest mode within the output band and 2 x `fs_out` (or
    [model] internal_rate_hz); a [[modes]] entry above its Nyquist frequency is a ConfigError."""
    cfg = model.config
    exc = cfg.excitations
    fw = float(profile.wheel_hz.max())
    dtr = cfg.drivetrain
    f_mesh = dtr.gear_teeth * fw
    tops = [
        f_mesh * max(exc.mesh_harmonics or (1,)),
        max(exc.polygon_orders or (0,)) * fw,
        max(exc.torque_ripple_harmonics or (0,)) * dtr.motor_pole_pairs * dtr.ratio * fw * 1.05,
    ]
    modes = [m.freq_hz for m in cfg.modes] + (
        [m.freq_hz for m in model.params.wheelset_modes] if cfg.structure.wheelset_flexible else []
    )
    nat_top = float(
        np.sqrt(
            model.quantities["mesh_stiffness_n_per_m"] / model.quantities["mesh_equivalent_mass_kg"]
        )
        / (2 * np.pi)
    )
    given = model.params["internal_rate_hz"]
    if given is not None:
        fs_int = float(given)
        if fs_int < fs_out:
            raise ConfigError(
                f"[model] internal_rate_hz={given!r} is below the output rate {fs_out:g} Hz"
            )
        ratio = fs_int / fs_out
        if abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(
                f"[model] internal_rate_hz={given!r} must be an integer multiple of the output rate {fs_out:g} Hz"
            )
    else:
        # modes above the output band do not raise the rate (they are then checked against its Nyquist)
        need = max(
            8 * f_mesh,
            4 * max(tops),
            8 * min(max(modes or [0.0]), fs_out / 2),
            2 * fs_out,
            2 * nat_top,
            8000.0,
        )
        fs_int = fs_out * math.ceil(need / fs_out - 1e-9)
    for m in cfg.modes:
        if m.freq_hz >= fs_int / 2:
            raise ConfigError(
                f"[[modes]] {m.name!r}: freq_hz={m.freq_hz!r} is above the internal Nyquist frequency "
                f"{fs_int / 2:g} Hz (internal rate {fs_int:g} Hz)"
            )
    return fs_int


def _remainder(
    model: DrivetrainModel,
    x: NDArray,
    v: NDArray,
    ex: Excitation,
    s: int,
    hertz: bool,
    tds: bool,
    c0: float,
    i_creep: int,
    separate: bool = True,
    theta: float = 0.0,
    omega: float = 0.0,
) -> NDArray[np.float64]:
    """Python mirror of the kernel's remainder force h(x, v, t_s) (consistent initial accelerations).

    `theta`, `omega`: wheel angle (rad) and speed (rad/s) at step `s` (rotating wheelset modes only).
    """
    q = model.quantities
    um = model.w_mesh @ x
    h = model.w_mesh * (-(ex.kmesh[s] - q["mesh_stiffness_n_per_m"]) * um + ex.kmesh[s] * ex.te[s])
    bl = model.params["mesh_backlash_um"]
    if bl is not None and separate:  # teeth separate: the flank force only (the kernel's rule)
        dm = um - ex.te[s]
        fel = ex.kmesh[s] * (dm if dm > 0 else dm + bl * 1e-6) if (dm > 0 or dm < -bl * 1e-6) else 0.0
        h = model.w_mesh * (q["mesh_stiffness_n_per_m"] * um - fel)
    kh, p0, g, d0 = (
        q["hertz_stiffness_n_per_m"],
        q["static_wheel_load_n"],
        q["hertz_constant_m_per_n23"],
        q["static_compression_m"],
    )
    rot = model.rotating
    for c, (j, r) in enumerate(((model.j_contact_l, ex.rl[s]), (model.j_contact_r, ex.rr[s]))):
        if rot is not None:  # the full row turns: J(t) (F - P0) + k_H (J0 J0^T + P_c) x (K0's part added back)
            jt = rot.rows_at(theta)[c]
            u = jt @ x
            f = ((d0 + r - u) / g) ** 1.5 if hertz and d0 + r - u > 0 else (0.0 if hertz else p0 + kh * (r - u))
            h = h + jt * (f - p0) + kh * (j * (j @ x) + rot.embedded_mean(c, x.size) @ x)
            continue
        u = j @ x
        if hertz:
            d = d0 + r - u
            h = h + j * (((d / g) ** 1.5 if d > 0 else 0.0) - p0 + kh * u)
        else:
            h = h + j * kh * r
    if tds:
        p = model.params
        h = h - model.j_pinion_bearing * (ex.kbfac[s] - 1) * p[
            "pinion_bearing_stiffness_n_per_m"
        ] * (model.j_pinion_bearing @ x)
        h = h - model.j_gear_bearing * (ex.kbfac[s] - 1) * p["gear_bearing_stiffness_n_per_m"] * (
            model.j_gear_bearing @ x
        )
    h[i_creep] -= (ex.ccreep[s] - c0) * v[i_creep]
    if rot is not None:
        h = h + rot.linear_remainder(x, v, theta, omega, float(ex.kbfac[s]) if tds else 1.0)
    return h


def run_model(
    config: ModelConfig,
    profile: OperatingProfile,
    *,
    fs_out: float = 10_000.0,
    t_start: float | None = None,
    t_end: float | None = None,
    seed: int = 0,
    sensors: tuple[Sensor, ...] | None = None,
    stress: tuple[str, ...] | None = None,
    progress: Callable[[float], None] | None = None,
    pad_s: float = 0.0,
    model: DrivetrainModel | None = None,
) -> ModelResponse:
    """Integrate the model from `t_start` to `t_end` (default: the profile's span) at the internal rate.

    Parameters
    ----------
    config : ModelConfig
        Drivetrain, modes, excitations, structure and ``[model]`` parameters.
    profile : OperatingProfile
        Speed and torque over time.
    fs_out : float
        Output rate the internal rate is a multiple of (Hz).
    t_start, t_end : float, optional
        Span to integrate (s); a warm-up of ``[model] warmup_s`` is simulated before `t_start`.
    seed : int
        Seed of the random track irregularity.
    sensors, stress : optional
        Sensors and stress channels to observe; default from ``config.channels``.
    progress : callable, optional
        Called with the fraction done (0..1) after each second of simulated time.
    pad_s : float
        Extra time simulated after `t_end` (for the resampling filter).
    model : DrivetrainModel, optional
        A prebuilt model of `config` (saves the assembly in loops).

    Returns
    -------
    ModelResponse

    Raises
    ------
    SimulationError
        When the integration goes unstable; names the step, its time and the term.
    """
    if not isinstance(config, ModelConfig):
        raise ParameterError(f"config must be a ModelConfig, got {type(config).__name__}")
    if not isinstance(profile, OperatingProfile):
        raise ParameterError(f"profile must be an OperatingProfile, got {type(profile).__name__}")
    if not (math.isfinite(fs_out) and fs_out > 0):
        raise ParameterError(f"{fs_out=} must be a finite rate > 0 Hz")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"{seed=} must be an integer >= 0")
    model = build_model(config, model_params(config)) if model is None else model
    p = model.params
    cfg = model.config
    exc = cfg.excitations
    if abs(profile.wheel_radius_m - cfg.drivetrain.wheel_radius_m) > 1e-6:
        log.info(
            "profile wheel radius %.4f m differs from [drivetrain] wheel_radius_m %.4f m; the model uses the config's",
            profile.wheel_radius_m,
            cfg.drivetrain.wheel_radius_m,
        )
    t_start = float(profile.t[0]) if t_start is None else float(t_start)
    t_end = float(profile.t[-1]) if t_end is None else float(t_end)
    if not t_end > t_start:
        raise ParameterError(f"{t_end=} must be after {t_start=}")
    fs_int = internal_rate(model, profile, fs_out)
    dt = 1.0 / fs_int
    n_warm = math.ceil(p["warmup_s"] * fs_int)
    n_main = math.ceil((t_end - t_start + pad_s) * fs_int) + 1
    n_total = n_warm + n_main
    t0 = t_start - n_warm * dt
    sensors = tuple(sensor_for(n, p) for n in cfg.channels.response) if sensors is None else sensors
    stress = tuple(cfg.channels.stress) if stress is None else stress
    names = tuple(s.name for s in sensors) + tuple(stress)
    n = model.ndof
    Oa = np.zeros((len(names), n))
    Ov = np.zeros((len(names), n))
    Ox = np.zeros((len(names), n))
    for k, s in enumerate(sensors):
        Oa[k], Ox[k] = model.sensor_rows(s)
    rot = model.rotating
    Orot = np.zeros((len(names), 0 if rot is None else rot.n_modes))
    for k, name in enumerate(stress, start=len(sensors)):
        Ox[k] = model.stress_row(name)
        if rot is not None:
            Orot[k] = model.stress_row_rotating(name)
    # torque along the profile (from the motor characteristic when the profile has none)
    prof_torque = (
        profile.torque_nm
        if profile.torque_nm is not None
        else motor_torque_from_speed(profile.t, profile.wheel_hz, model)
    )
    slip_hz = _slip_hz(model, profile.wheel_hz, prof_torque)
    slip_cum = np.concatenate(
        [[0.0], np.cumsum(0.5 * (slip_hz[1:] + slip_hz[:-1]) * np.diff(profile.t))]
    )
    # track
    track = None
    if exc.rail_irregularity:
        R = cfg.drivetrain.wheel_radius_m
        x_lo = 2 * np.pi * R * float(profile.wheel_revs_at(np.array([t0]))[0])
        x_hi = 2 * np.pi * R * float(profile.wheel_revs_at(np.array([t0 + n_total * dt]))[0])
        track = TrackProfile(
            x_lo - 1.0,
            x_hi + 1.0,
            av=p["rail_psd_av"],
            a_s=p["rail_roughness_psd"],
            min_wavelength_m=p["rail_min_wavelength_m"],
            seed=int(seed),
        )
    # constant part of the creep damping in C (mean speed), the rest iterated
    i_creep = model.index("theta_g")
    v_mean = max(float(np.mean(profile.wheel_hz)) * 2 * np.pi * cfg.drivetrain.wheel_radius_m, 1.0)
    c0 = 2 * p["creep_coefficient_n"] * cfg.drivetrain.wheel_radius_m**2 / v_mean
    C = model.C.copy()
    C[i_creep, i_creep] += c0
    A, P, Q, Rm = newmark_matrices(model.M, C, model.K, dt)
    AB = A @ model.B
    Aw, Ajl, Ajr, Ajpb, Ajgb = (
        A @ j
        for j in (
            model.w_mesh,
            model.j_contact_l,
            model.j_contact_r,
            model.j_pinion_bearing,
            model.j_gear_bearing,
        )
    )
    rot_args = None if rot is None else rot.kernel_arrays(A)
    q = model.quantities
    hertz = exc.contact == "hertz"
    tds = cfg.structure.torque_dependent_stiffness
    iterate = True  # mesh ripple, Hertz, bearings and creep all depend on the state
    backlash = -1.0 if p["mesh_backlash_um"] is None else p["mesh_backlash_um"] * 1e-6
    y = np.empty((n_total, len(names)), dtype=np.float32)
    fint = np.empty((n_total, 3), dtype=np.float32)
    revs_all = np.empty(n_total)
    torque_all = np.empty(n_total)
    chunk = int(fs_int)  # one second per call
    x = v = a = None
    y_buf = np.empty((chunk, len(names)))
    f_buf = np.empty((chunk, 3))
    for c_start in range(0, n_total, chunk):
        c_n = min(chunk, n_total - c_start)
        tt = t0 + (c_start + np.arange(c_n)) * dt
        revs = profile.wheel_revs_at(tt)
        fw = profile.wheel_hz_at(tt)
        tq = np.interp(tt, profile.t, prof_torque)
        slip_phase = 2 * np.pi * _interp_extrap(tt, profile.t, slip_cum, slip_hz)
        ex = excitation_series(model, tt, revs, fw, tq, track, slip_phase)
        revs_all[c_start : c_start + c_n] = revs
        torque_all[c_start : c_start + c_n] = tq
        theta = 2 * np.pi * revs
        omega = 2 * np.pi * fw
        if x is None:
            x, v, a = _initial_state(model, ex, C, hertz, tds, c0, i_creep, float(theta[0]), float(omega[0]))
        rot_chunk = (
            no_rotation(n, len(names), c_n) if rot_args is None else (*rot_args, theta, omega, Orot)
        )
        status, step, term = newmark_chunk(
            A,
            P,
            Q,
            Rm,
            AB,
            ex.U,
            x,
            v,
            a,
            dt,
            Aw,
            Ajl,
            Ajr,
            Ajpb,
            Ajgb,
            model.w_mesh,
            q["mesh_stiffness_n_per_m"],
            ex.kmesh,
            ex.te,
            q["mesh_damping_ns_per_m"],
            model.j_contact_l,
            model.j_contact_r,
            ex.rl,
            ex.rr,
            hertz,
            q["hertz_constant_m_per_n23"],
            q["static_wheel_load_n"],
            q["static_compression_m"],
            q["hertz_stiffness_n_per_m"],
            model.j_pinion_bearing,
            p["pinion_bearing_stiffness_n_per_m"],
            model.j_gear_bearing,
            p["gear_bearing_stiffness_n_per_m"],
            ex.kbfac,
            tds,
            i_creep,
            c0,
            ex.ccreep,
            Oa,
            Ov,
            Ox,
            y_buf[:c_n],
            f_buf[:c_n],
            iterate,
            1e-10,
            50,
            backlash,
            *rot_chunk,
        )
        if status != 0:
            k = c_start + step
            what = {
                1: "the state became non-finite",
                2: "the implicit step did not converge",
                3: "the state diverged (beyond 1 m or 1 rad)",
            }[status]
            raise SimulationError(
                f"simulation unstable at step {k} (t={t0 + k * dt:.6f} s, internal rate {fs_int:g} Hz): "
                f"{what}; largest term: {TERM_NAMES[term]}"
            )
        y[c_start : c_start + c_n] = y_buf[:c_n]
        fint[c_start : c_start + c_n] = f_buf[:c_n]
        if progress is not None:
            progress(min(1.0, (c_start + c_n) / n_total))
    contact_modes = [m for m in config.modes if m.drive == "contact"]
    if contact_modes:
        _add_contact_modes(y, fint[:, :2], fs_int, contact_modes, sensors, stress, model)
    if not np.all(np.isfinite(y)):
        raise SimulationError(
            "simulation produced non-finite outputs (float32 overflow): a response beyond 3e38"
        )
    terms = active_terms(model)
    params = {
        "seed": int(seed),
        "fs_internal_hz": fs_int,
        "fs_out_hz": fs_out,
        "warmup_s": n_warm * dt,
        "t_start": t_start,
        "t_end": t_end,
        "scheme": "Newmark average acceleration, fixed step, "
        "implicit linear part + iterated remainder",
        "dt_s": dt,
        "quantities": dict(q),
        "terms_on": [tm.physics for tm in terms if tm.enabled],
    }
    return ModelResponse(
        t0,
        fs_int,
        names,
        y,
        fint[:, :2].copy(),
        fint[:, 2].copy(),
        revs_all,
        torque_all,
        model,
        terms,
        MappingProxyType(params),
    )


def contact_mode_sos(freq_hz: float, damping_ratio: float, modal_mass_kg: float,
                     fs: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Digital second-order sections (displacement, acceleration) of ``m q'' + 2 zeta w m q' + w^2 m q = F``.

    First-order-hold discretisation (the force piecewise linear between internal steps): about 1 %
    below the continuous response in magnitude and within 0.02 rad in phase around the mode at 18
    samples per period (tested against the closed form).
    """
    from scipy.signal import cont2discrete, tf2sos

    w = 2 * np.pi * freq_hz
    den = [1.0, 2 * damping_ratio * w, w * w]
    out = []
    for num in ([1.0 / modal_mass_kg], [1.0 / modal_mass_kg, 0.0, 0.0]):
        b, a, _ = cont2discrete((num, den), 1.0 / fs, method="foh")
        out.append(tf2sos(np.atleast_1d(np.squeeze(b)), a))
    return out[0], out[1]


def _add_contact_modes(y: NDArray, contact: NDArray, fs: float, modes: list, sensors: tuple[Sensor, ...],
                       stress: tuple[str, ...], model: DrivetrainModel) -> None:
    """Add the response of [[modes]] with ``drive = "contact"`` to the outputs `y` (in place).

    Each is a single-degree-of-freedom filter of the dynamic wheel-rail force (both wheels, the
    static load removed) with the housing modal mass: one-way, it does not act back on the
    drivetrain (a light structure seen through its own input). Channel output: participation x modal
    acceleration (housing default 1.0 z, 0.6 y, 0.4 x, else 0); stress: the stress coefficient
    (MPa/mm) x modal displacement, as for the coupled modes.
    """
    from scipy.signal import sosfilt

    from .assembly import mode_participation, stress_coefficient

    p = model.params
    f_dyn = contact.astype(np.float64).sum(axis=1) - 2.0 * model.quantities["static_wheel_load_n"]
    for m in modes:
        if m.freq_hz >= 0.45 * fs:
            raise ConfigError(f"[[modes]] {m.name!r}: freq_hz={m.freq_hz!r} is above 0.45 x the internal rate {fs:g} Hz")
        sos_q, sos_a = contact_mode_sos(m.freq_hz, m.damping_ratio, p["housing_modal_mass_kg"], fs)
        acc = None
        for k, s in enumerate(sensors):
            phi = mode_participation(m, s)
            if phi:
                acc = sosfilt(sos_a, f_dyn) if acc is None else acc
                y[:, k] += (phi * acc).astype(y.dtype)
        if stress:
            q = sosfilt(sos_q, f_dyn)
            for k, name in enumerate(stress, start=len(sensors)):
                y[:, k] += (stress_coefficient(m, name, p) * 1e3 * q).astype(y.dtype)


def _interp_extrap(t: NDArray, tp: NDArray, yp: NDArray, slope: NDArray) -> NDArray:
    out = np.interp(t, tp, yp)
    out = np.where(t < tp[0], yp[0] + (t - tp[0]) * slope[0], out)
    return np.where(t > tp[-1], yp[-1] + (t - tp[-1]) * slope[-1], out)


def _slip_hz(model: DrivetrainModel, wheel_hz: NDArray, torque: NDArray) -> NDArray[np.float64]:
    """Slip frequency (Hz) added to p x pinion rate: from [drivetrain] motor_slip when given, else
    proportional to torque (rated slip frequency at rated torque; negative when braking)."""
    dtr = model.config.drivetrain
    if dtr.motor_slip > 0:
        return dtr.motor_pole_pairs * dtr.ratio * wheel_hz * dtr.motor_slip / (1 - dtr.motor_slip)
    p = model.params
    return p["motor_rated_slip_hz"] * torque / p["motor_rated_torque_nm"]


def _initial_state(
    model: DrivetrainModel,
    ex: Excitation,
    C: NDArray,
    hertz: bool,
    tds: bool,
    c0: float,
    i_creep: int,
    theta: float = 0.0,
    omega: float = 0.0,
) -> tuple[NDArray, NDArray, NDArray]:
    """Static equilibrium under the first step's mean loads and the consistent acceleration.

    Rotating wheelset modes: the quasi-static state at wheel angle `theta` under the stiffness of that angle
    and the preload, with the velocity of the quasi-static solution turning at `omega` (rad/s).
    """
    f0 = model.B @ np.array([ex.torque[0], -ex.torque[0] * model.config.drivetrain.ratio, 0.0])
    v0 = np.zeros(model.ndof)
    rot = model.rotating

    def static(th: float) -> NDArray[np.float64]:
        # quasi-static response to the first step's contact irregularity and transmission error too
        f = f0 + _remainder(model, np.zeros(model.ndof), v0, ex, 0, False, False, c0, i_creep, separate=False,
                            theta=th, omega=omega)
        k = model.K if rot is None else model.K + rot.stiffness_at(th, omega)
        return np.linalg.lstsq(k, f, rcond=None)[0]

    x0 = static(theta)
    if rot is not None:
        eps = 1e-4
        v0 = omega * (static(theta + eps) - static(theta - eps)) / (2 * eps)
    h0 = _remainder(model, x0, v0, ex, 0, hertz, tds, c0, i_creep, theta=theta, omega=omega)
    a0 = np.linalg.solve(model.M, model.B @ ex.U[0] + h0 - model.K @ x0 - C @ v0)
    return x0, v0, a0


# -- simulate: the Recording ---------------------------------------------------------------------------
def _output_specs(
    config: ModelConfig,
    profile: OperatingProfile,
    fs_out: float,
    template: Recording | None,
    params: Any,
) -> list[OutputSpec]:
    ch = config.channels
    wanted: list[tuple[str, str]] = [(n, "acceleration") for n in ch.response] + [
        (n, "stress") for n in ch.stress
    ]
    if ch.tacho:
        wanted.append((ch.tacho, "tacho"))
    if ch.speed:
        wanted.append((ch.speed, "speed"))
    if not ch.tacho and not ch.speed:
        wanted.append(("SPEED", "speed"))
    if ch.torque:
        wanted.append((ch.torque, "torque"))
    seen: set[str] = set()
    canonical_unit = {
        "acceleration": "m/s^2",
        "stress": "MPa",
        "tacho": "V",
        "speed": "km/h",
        "torque": "N*m",
    }
    n_default = math.floor(profile.duration * fs_out + 1e-9)
    specs = []
    for name, kind in wanted:
        if name in seen:
            raise ConfigError(
                f"[channels] channel {name!r} is named twice (as {kind} and another part)"
            )
        seen.add(name)
        tmpl = template.channel(name) if template is not None and name in template else None
        if tmpl is not None:
            unit = tmpl.unit
            if kind == "stress" and quantity(unit) == "strain":
                pass  # a strain gauge: the model's stress over the housing's Young's modulus (simulate)
            elif kind != "tacho":
                try:
                    conversion_factor(canonical_unit[kind], unit)
                except ParameterError as exc:
                    raise ParameterError(
                        f"template channel {name!r}: unit {unit!r} cannot hold the model's {kind} "
                        f"({canonical_unit[kind]}): {exc}"
                    ) from None
            spec = OutputSpec(
                name, kind, tmpl.fs, tmpl.start_time, tmpl.n_samples, unit, None, tmpl
            )
        elif kind == "tacho":
            # at least 10 samples per pulse at top speed (the pulses stay resolvable by any tacho reader)
            rate = config.channels.tacho_pulses_per_rev * float(profile.wheel_hz.max())
            k = max(1, math.ceil(10 * rate / fs_out - 1e-9))
            spec = OutputSpec(
                name, kind, fs_out * k, float(profile.t[0]), n_default * k, canonical_unit[kind]
            )
        else:
            spec = OutputSpec(
                name, kind, fs_out, float(profile.t[0]), n_default, canonical_unit[kind]
            )
        if kind == "acceleration":
            hint = spec.template.direction if spec.template is not None else ""
            spec = OutputSpec(
                spec.name,
                kind,
                spec.fs,
                spec.start_time,
                spec.n_samples,
                spec.unit,
                sensor_for(name, params, direction_hint=hint),
                spec.template,
            )
        specs.append(spec)
    return specs


def _resample(y: NDArray, t0: float, fs_int: float, spec: OutputSpec) -> NDArray[np.float64]:
    """Band-limited resampling of an internal-rate signal onto the spec's sample times."""
    fr = Fraction(spec.fs / fs_int).limit_denominator(4000)
    up, down = fr.numerator, fr.denominator
    if abs(up / down - spec.fs / fs_int) > 1e-9 * spec.fs / fs_int:
        log.warning(
            "channel %r: rate %g Hz approximated as %d/%d of the internal rate",
            spec.name,
            spec.fs,
            up,
            down,
        )
    pad_out = _PAD
    t_first = spec.start_time - pad_out / spec.fs
    i0 = round((t_first - t0) * fs_int)
    n_need_in = math.ceil((spec.n_samples + 2 * pad_out) * fs_int / spec.fs) + down
    seg = np.asarray(y[max(i0, 0) : i0 + n_need_in], dtype=np.float64)
    if i0 < 0:
        seg = np.concatenate([np.full(-i0, seg[0]), seg])
    out = resample_poly(seg, up, down, padtype="line")
    out = out[pad_out : pad_out + spec.n_samples]
    if out.size < spec.n_samples:
        raise ParameterError(
            f"channel {spec.name!r}: simulation shorter than the template channel "
            f"({out.size} of {spec.n_samples} samples); the profile must cover it"
        )
    return out


def _tacho(profile: OperatingProfile, spec: OutputSpec, ppr: int) -> NDArray[np.float64]:
    """Box-filtered 0/5 V square wave, `ppr` pulses per wheel revolution (sub-sample edges kept)."""
    t = spec.start_time + np.arange(spec.n_samples) / spec.fs
    half = 0.5 / spec.fs
    ph1 = ppr * profile.wheel_revs_at(t - half)
    ph2 = ppr * profile.wheel_revs_at(t + half)

    def integral(ph: NDArray) -> NDArray:
        fl = np.floor(ph)
        return 0.5 * fl + np.minimum(ph - fl, 0.5)

    dph = ph2 - ph1
    frac = ph1 - np.floor(ph1)
    level = np.where(
        dph > 1e-12,
        (integral(ph2) - integral(ph1)) / np.where(dph > 1e-12, dph, 1.0),
        (frac < 0.5).astype(float),
    )
    return 5.0 * level


def modes_at_torque(config: ModelConfig, profile: OperatingProfile, params: ModelParams | None = None) -> ModelConfig:
    """`config` with the frequency of each mode that has a ``mesh_share`` set to the profile's mean torque.

    Only with ``[structure] torque_dependent_stiffness``: ``f = freq_hz sqrt(1 + s (k(T)/k(T_ref) - 1))``
    with the seed-003 mesh-stiffness trend ``k`` (vibkit.model.params.torque_stiffness_factor), ``T`` the
    mean |torque| of the profile (the motor characteristic's when it has none) and ``T_ref`` the
    model's ``reference_torque_nm``. A run whose torque changes keeps one frequency (its mean's).
    """
    if not config.structure.torque_dependent_stiffness or not any(m.mesh_share > 0 for m in config.modes):
        return config
    p = model_params(config) if params is None else params
    if profile.torque_nm is not None:
        t_mean = float(np.mean(np.abs(profile.torque_nm)))
    else:
        t_mean = float(np.mean(np.abs(motor_torque_from_speed(profile.t, profile.wheel_hz, build_model(config, p)))))
    kfac = float(torque_stiffness_factor(t_mean, p["reference_torque_nm"], kind="mesh"))
    modes = tuple(dataclasses.replace(m, freq_hz=m.freq_hz * math.sqrt(max(1.0 + m.mesh_share * (kfac - 1.0), 0.01)))
                  if m.mesh_share > 0 else m for m in config.modes)
    return config.replace(modes=modes)


def simulate(
    config: ModelConfig,
    profile: OperatingProfile,
    *,
    fs_out: float = 10_000.0,
    template: Recording | None = None,
    seed: int = 0,
    progress: Callable[[float], None] | None = None,
) -> Recording:
    """Simulate the drivetrain along `profile`; return a Recording that every verb reads.

    Channels: the responses of ``config.channels.response`` (accelerations, m/s^2, role
    acceleration, direction from the name suffix or ``[model.sensors]``), the hotspot stresses of
    ``config.channels.stress`` (MPa, role stress, by modal stress coefficients), and the profile's
    reference under the config's names: tacho (0/5 V, ``tacho_pulses_per_rev`` per wheel turn, box-filtered
    so edges keep their sub-sample time; sampled at an integer multiple of `fs_out` giving >= 10 samples
    per pulse at top speed unless a template channel fixes its rate),
    speed (km/h; ``SPEED`` when the config names neither) and torque (N*m, the mean motor torque).

    Parameters
    ----------
    config : ModelConfig
        The model config (``[excitations]`` and ``[structure]`` switch the terms on).
    profile : OperatingProfile
        Speed and torque over time (e.g. :meth:`OperatingProfile.from_recording`).
    fs_out : float
        Output sample rate in Hz (channels without a template channel).
    template : Recording, optional
        A recording to match: channels of the same name take its units, rates, start times and
        lengths (the profile must cover them).
    seed : int
        Seed of the random track irregularity (same seed, same output).
    progress : callable, optional
        Called with the fraction done (0..1).

    Returns
    -------
    Recording
        ``metadata``: ``source_format="vibkit-model"``, ``model_config`` (TOML text), ``seed``,
        ``model_fs_internal_hz``, ``model_terms``, ``model_min_contact_force_n``,
        ``model_contact_loss_fraction``.

    Raises
    ------
    ConfigError
        Unknown ``[model]`` key or impossible value; a mode above the internal Nyquist frequency.
    SimulationError
        The integration went unstable (names the step and the term); never NaN in the output.

    Examples
    --------
    >>> from vibkit.config import load_config
    >>> prof = OperatingProfile.synthetic(duration_s=0.2, kind="constant", v_max_kmh=200.0)
    >>> rec = simulate(load_config(), prof, fs_out=5000.0)
    >>> rec.metadata["source_format"]
    'vibkit-model'
    """
    if not isinstance(config, ModelConfig):
        raise ParameterError(f"config must be a ModelConfig, got {type(config).__name__}")
    if not isinstance(profile, OperatingProfile):
        raise ParameterError(f"profile must be an OperatingProfile, got {type(profile).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"{seed=} must be an integer >= 0")
    if template is not None and not isinstance(template, Recording):
        raise ParameterError(f"template must be a Recording, got {type(template).__name__}")
    if not (isinstance(fs_out, (int, float)) and math.isfinite(fs_out) and fs_out > 0):
        raise ParameterError(f"{fs_out=} must be a finite rate > 0 Hz")
    if config.transfer:
        return _simulate_with_transfer(config, profile, fs_out=fs_out, template=template, seed=seed, progress=progress)
    params = model_params(config)
    model = build_model(modes_at_torque(config, profile, params), params)
    specs = _output_specs(config, profile, float(fs_out), template, params)
    sig_specs = [s for s in specs if s.kind in ("acceleration", "stress")]
    if template is not None and sig_specs:
        fs_main = max(s.fs for s in sig_specs)
    else:
        fs_main = float(fs_out)
    t_lo = min(s.start_time for s in specs)
    t_hi = max(s.start_time + s.n_samples / s.fs for s in specs)
    gap = max(profile.t[0] - t_lo, t_hi - profile.t[-1], 0.0)
    if gap > _MAX_HOLD_S:
        raise ParameterError(
            f"the profile spans {profile.t[0]:.3f}-{profile.t[-1]:.3f} s but the output channels span "
            f"{t_lo:.3f}-{t_hi:.3f} s; the profile must cover every output channel (within {_MAX_HOLD_S:g} s)"
        )
    if gap > 0.1:
        warnings.warn(
            f"the profile ends {gap:.2f} s short of the output channels; its end speed and torque are held there",
            UserWarning,
            stacklevel=2,
        )
    sensors = tuple(s.sensor for s in specs if s.kind == "acceleration")
    stress = tuple(s.name for s in specs if s.kind == "stress")
    resp = None
    if sig_specs:
        resp = run_model(
            config,
            profile,
            fs_out=fs_main,
            t_start=t_lo,
            t_end=t_hi,
            seed=seed,
            sensors=sensors,
            stress=stress,
            progress=progress,
            pad_s=(_PAD + 2) / min(s.fs for s in sig_specs),
            model=model,
        )
    torque_prof = (
        profile.torque_nm
        if profile.torque_nm is not None
        else motor_torque_from_speed(profile.t, profile.wheel_hz, model)
    )
    channels = []
    for s in specs:
        t = s.start_time + np.arange(s.n_samples) / s.fs
        if s.kind in ("acceleration", "stress") and resp is not None:
            vals = _resample(resp.channel(s.name), resp.t0, resp.fs_internal, s)
            canon = "m/s^2" if s.kind == "acceleration" else "MPa"
        elif s.kind == "tacho":
            vals = _tacho(profile, s, config.channels.tacho_pulses_per_rev)
            canon = s.unit
        elif s.kind == "speed":
            vals = profile.wheel_hz_at(t) * 2 * np.pi * config.drivetrain.wheel_radius_m * 3.6
            canon = "km/h"
        else:
            vals = np.interp(t, profile.t, torque_prof)
            canon = "N*m"
        if s.kind == "stress" and quantity(s.unit) == "strain":
            # sigma = E eps at a uniaxial gauge: MPa -> strain, then the gauge's unit (um/m...)
            vals = vals * (1e6 / float(params["housing_youngs_modulus_pa"])) * conversion_factor("strain", s.unit)
        elif s.unit != canon:
            vals = vals * conversion_factor(canon, s.unit)
        if not np.all(np.isfinite(vals)):
            raise SimulationError(f"channel {s.name!r}: non-finite samples after resampling")
        direction = (
            s.sensor.direction
            if s.sensor is not None
            else (s.template.direction if s.template is not None else "")
        )
        location = (
            s.sensor.body
            if s.sensor is not None
            else (s.template.location if s.template is not None else "")
        )
        channels.append(
            Channel(
                s.name,
                vals,
                s.fs,
                s.unit,
                s.kind,
                start_time=s.start_time,  # type: ignore[arg-type]
                location=location,
                direction=direction,
                metadata={"model:quantity": s.kind,
                          **({"pulses_per_rev": config.channels.tacho_pulses_per_rev} if s.kind == "tacho" else {})},
            )
        )
    meta: dict[str, object] = {
        "source_format": "vibkit-model",
        "model_config": dumps_config(config),
        "seed": int(seed),
        "test": "vibkit model simulation",
    }
    if template is not None:
        meta["template_source_file"] = str(template.metadata.get("source_file", ""))
    if resp is not None:
        meta.update(
            {
                "model_fs_internal_hz": resp.fs_internal,
                "model_terms": ",".join(resp.params["terms_on"]),
                "model_min_contact_force_n": resp.min_contact_force_n,
                "model_contact_loss_fraction": resp.contact_loss_fraction,
            }
        )
    return Recording(tuple(channels), meta)


def _simulate_with_transfer(config: ModelConfig, profile: OperatingProfile, *, fs_out: float, template: Recording | None,
                            seed: int, progress: Callable[[float], None] | None) -> Recording:
    """The model with its ``[[transfer]]`` corrections: full and rail-only runs, superposed (vibkit.model.transfer)."""
    from .transfer import apply_transfer, check_transfer, rail_only

    check_transfer(config)
    base = config.replace(transfer=())

    def part(lo: float) -> Callable[[float], None] | None:
        return None if progress is None else (lambda f: progress(lo + 0.5 * f))

    full = simulate(base, profile, fs_out=fs_out, template=template, seed=seed, progress=part(0.0))
    through = sorted({m for t in config.transfer for m in t.modes})
    names = {x.name for x in base.modes}
    missing = [m for m in through if m not in names]
    if missing:
        log.info("[[transfer]] was measured through mode(s) %s, which the config no longer has", ", ".join(missing))
    # a curve measured with every mode (``modes`` empty) keeps them all; else the modes it was measured through
    # that the config still has (none left: the rail path alone)
    keep = None if any(not t.modes for t in config.transfer) else [m for m in through if m in names]
    rail = simulate(rail_only(base, keep), profile, fs_out=fs_out, template=template, seed=seed, progress=part(0.5))
    out = apply_transfer(config.transfer, full, rail)
    refs = sorted({t.reference for t in config.transfer if t.reference})
    return out.with_metadata(model_config=dumps_config(config),
                             model_transfer=",".join(t.channel for t in config.transfer)
                             + (f" (from {', '.join(refs)})" if refs else ""))
