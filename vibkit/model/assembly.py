"""Degrees of freedom and the linear(ised) matrices M, C, K0 of the traction drivetrain.

DOFs (SI; displacements about the static equilibrium under gravity, angles in rad):

====  ===========  ===========================================================
 #    name         meaning
====  ===========  ===========================================================
 0    theta_m      motor rotor torsion (motor frame-mounted on the bogie)
 1    theta_p      pinion torsion
 2    x_p          pinion translation along the line of action (LOA)
 3    x_g          gear translation along the LOA
 4    theta_g      gear + wheelset rotation (about the axle)
 5    z_w          wheelset vertical
 6    phi_w        wheelset roll
 7    z_h          gearbox housing vertical at the axle
 8    beta_h       gearbox housing pitch about the axle
 9    z_c          C-bracket / suspension link
10,11 z_abL/R      axle boxes (left, right)
12    z_b          bogie frame (share of this wheelset); the car body is fixed
13,14 z_rL/R       moving rail support under each wheel
15..  q_<mode>     housing flexible modes ([[modes]]), modal coordinates (m at unit participation)
 ..   q_<ws mode>  wheelset bending modes (structure.wheelset_flexible)
====  ===========  ===========================================================

Every connection is a spring-damper on a coordinate ``u = J x`` (``J`` a row vector), added as
``k J^T J`` to K0 and ``c J^T J`` to C. The mesh uses ``u = r_bp θ_p − r_bg θ_g + x_p − x_g`` (the
compression along the LOA), each contact ``u = z_wheel − z_rail``.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from ..config import ModelConfig, ModeSpec
from ..errors import ConfigError, nearest
from .params import (
    MODE_COUPLING_KEYS,
    ModelParams,
    contact_line_ripple,
    hertz_constant,
    hertz_stiffness,
    iso6336_mesh_stiffness,
    mesh_geometry,
    model_params,
    transmission_error_tolerances_um,
)
from .rotating import CONNECTIONS, RotatingWheelset, line_of_action_angle, static_preload

__all__ = ["DrivetrainModel", "Sensor", "build_model", "sensor_for"]

log = logging.getLogger(__name__)

_BASE_DOFS = (
    "theta_m",
    "theta_p",
    "x_p",
    "x_g",
    "theta_g",
    "z_w",
    "phi_w",
    "z_h",
    "beta_h",
    "z_c",
    "z_abL",
    "z_abR",
    "z_b",
    "z_rL",
    "z_rR",
)
# default participation of a housing mode at a housing sensor, by direction
_DIR_PARTICIPATION = {"z": 1.0, "y": 0.6, "x": 0.4}
_PREFIX_BODY = (
    ("GB", "housing"),
    ("GEAR", "housing"),
    ("HOUS", "housing"),
    ("AB", "axlebox"),
    ("AXLE", "axlebox"),
    ("WS", "wheelset"),
    ("WHEEL", "wheelset"),
    ("BF", "bogie"),
    ("BOG", "bogie"),
    ("FRAME", "bogie"),
    ("MOT", "bogie"),
    ("CB", "bracket"),
    ("BRACKET", "bracket"),
    ("RAIL", "rail"),
)


@dataclass(frozen=True, slots=True)
class Sensor:
    """Where a response channel sits in the model."""

    name: str
    body: str
    direction: str
    position_m: float
    height_m: float


def sensor_for(name: str, params: ModelParams, *, direction_hint: str = "") -> Sensor:
    """The model sensor of channel `name`: the ``[model.sensors]`` table, else name prefix and suffix.

    Body from the prefix (GB housing, AB axle box, WS wheelset, BF/BOG bogie, CB C-bracket, RAIL);
    direction from the suffix ``_X/_Y/_Z`` (or `direction_hint`, the channel's own direction).
    """
    if name in params.sensors:
        s = params.sensors[name]
        return Sensor(name, s["body"], s["direction"], s["position_m"], s["height_m"])
    up = name.upper()
    body = next((b for p, b in _PREFIX_BODY if up.startswith(p)), None)
    if body is None:
        log.warning(
            "channel %r: body not known from its name; modelled on the gearbox housing "
            "(give [model.sensors.%s] body = ...)",
            name,
            name,
        )
        body = "housing"
    m = re.search(r"[_\-\s.]?([XYZ])[+-]?$", up)
    direction = m.group(1).lower() if m else direction_hint.lower().lstrip("+-")[:1]
    if direction not in ("x", "y", "z"):
        log.warning("channel %r: direction not known from its name; taken as vertical (z)", name)
        direction = "z"
    pos = params["sensor_offset_m"] if body == "housing" else params["axlebox_lateral_offset_m"]
    return Sensor(name, body, direction, float(pos), float(params["sensor_height_m"]))


@dataclass(frozen=True, slots=True, eq=False)
class DrivetrainModel:
    """The assembled linear(ised) system and the coordinate vectors of the nonlinear terms."""

    dofs: tuple[str, ...]
    M: NDArray[np.float64]
    C: NDArray[np.float64]
    K: NDArray[np.float64]
    w_mesh: NDArray[np.float64]  # mesh compression coordinate
    j_contact_l: NDArray[np.float64]  # z_wheel,L - z_rail,L
    j_contact_r: NDArray[np.float64]
    j_pinion_bearing: NDArray[np.float64]
    j_gear_bearing: NDArray[np.float64]
    j_bracket: NDArray[np.float64]  # housing - link at the C-bracket (force = k * u)
    B: NDArray[np.float64]  # (ndof, 3): motor torque, wheel torque, pinion force
    quantities: Mapping[str, float]  # every derived number used (stiffnesses, radii, G, ...)
    params: ModelParams
    config: ModelConfig
    mode_names: tuple[str, ...] = ()
    wheelset_mode_names: tuple[str, ...] = ()
    notes: tuple[str, ...] = field(default_factory=tuple)
    #: ``[model] wheelset_frame = "rotating"``: the wheelset modes' rotating couplings (K holds their rotation
    #: average; the rows above hold only their fixed parts); None in the fixed frame
    rotating: RotatingWheelset | None = None

    @property
    def ndof(self) -> int:
        return len(self.dofs)

    def index(self, dof: str) -> int:
        if dof not in self.dofs:
            raise ConfigError(f"no DOF {dof!r}{nearest(dof, self.dofs)}")
        return self.dofs.index(dof)

    def natural_frequencies_hz(self) -> NDArray[np.float64]:
        """Undamped natural frequencies of (M, K0), ascending (rigid-body modes give ~0)."""
        from scipy.linalg import eigh

        lam = eigh(self.K, self.M, eigvals_only=True)
        return np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi)

    def sensor_rows(self, sensor: Sensor) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(row on accelerations, row on displacements) giving the sensor's acceleration (m/s^2)."""
        n = self.ndof
        row = np.zeros(n)
        i = self.index
        cfg = self.config
        d = sensor.direction
        if sensor.body == "housing":
            if d == "z":
                row[i("z_h")] = 1.0
                row[i("beta_h")] = sensor.position_m
            elif d == "x":
                row[i("beta_h")] = sensor.height_m
            else:
                row[i("phi_w")] = sensor.height_m
        elif sensor.body == "axlebox":
            side = "z_abL" if sensor.position_m >= 0 else "z_abR"
            if d == "z":
                row[i(side)] = 1.0
            elif d == "y":
                row[i("phi_w")] = sensor.height_m
            else:
                log.warning(
                    "channel %r: longitudinal (x) motion of the axle box is not modelled; its "
                    "signal holds only the modes given for it",
                    sensor.name,
                )
        elif sensor.body == "wheelset":
            if d == "z":
                row[i("z_w")] = 1.0
                row[i("phi_w")] = sensor.position_m
            elif d == "y":
                row[i("phi_w")] = sensor.height_m
            else:
                row[i("theta_g")] = cfg.drivetrain.wheel_radius_m
        else:
            dof = {"bogie": "z_b", "bracket": "z_c", "rail": "z_rL"}[sensor.body]
            if d == "z":
                row[i(dof)] = 1.0
            else:
                log.warning(
                    "channel %r: %s motion of the %s is not modelled; its signal holds only "
                    "the modes given for it",
                    sensor.name,
                    d,
                    sensor.body,
                )
        for mode in cfg.modes:
            row[i(f"q_{mode.name}")] += mode_participation(mode, sensor)
        return row, np.zeros(n)

    def stress_row(self, name: str) -> NDArray[np.float64]:
        """Row on displacements giving the hotspot stress (MPa) of stress channel `name`.

        σ = Σ_j s_j q_j + s_b F_bracket: s_j = the mode's participation entry for `name` (MPa/mm) or
        ``stress_coefficients`` / ``stress_modal_mpa_per_mm``; F_bracket the force of the C-bracket
        link on the housing (kN, positive upwards: traction torque loads it positive).
        """
        p = self.params
        row = np.zeros(self.ndof)
        for mode in self.config.modes:
            row[self.index(f"q_{mode.name}")] += stress_coefficient(mode, name, p) * 1e3  # MPa/mm -> MPa/m
        # the bending axle forces the housing through its two axle bearings (the constraint mode of the
        # interface the fixed-interface housing modes leave out): stress per mm of bore mismatch
        if self.rotating is None:
            for m in p.wheelset_modes if self.wheelset_mode_names else ():
                row[self.index(f"q_{m.name}")] += _bore_stress(p) * 1e3 * m.bore_tilt  # MPa/mm -> MPa/m
        # F_bracket: the force of the link on the housing, positive upwards (traction loads it positive)
        row -= (
            p["stress_bracket_mpa_per_kn"]
            * 1e-3
            * p["c_bracket_housing_stiffness_n_per_m"]
            * self.j_bracket
        )
        return row

    def stress_row_rotating(self, name: str) -> NDArray[np.float64]:
        """Rotating frame: stress (MPa) per m of each wheelset mode's coordinate, times cos(θ + a_m) at run time.

        The housing's bore mismatch is the vertical component of the mode's bending, ``bore_tilt q cos(θ + a)``.
        Zero-length in the fixed frame (the bore term is then part of :meth:`stress_row`).
        """
        if self.rotating is None:
            return np.zeros(0)
        return _bore_stress(self.params) * 1e3 * self.rotating.bore_tilt


def _bore_stress(p: ModelParams) -> float:
    """stress_bore_mpa_per_mm, default stress_modal_mpa_per_mm."""
    s_bore = p["stress_bore_mpa_per_mm"]
    return float(p["stress_modal_mpa_per_mm"] if s_bore is None else s_bore)


def mode_participation(mode: ModeSpec, sensor: Sensor) -> float:
    """A mode's participation at `sensor`: the [[modes]] entry, else 1.0 z / 0.6 y / 0.4 x on the housing, else 0."""
    if sensor.name in mode.participation:
        return float(mode.participation[sensor.name])
    return _DIR_PARTICIPATION[sensor.direction] if sensor.body == "housing" else 0.0


def stress_coefficient(mode: ModeSpec, name: str, params: ModelParams) -> float:
    """A mode's stress at stress channel `name` (MPa per mm of modal coordinate): [[modes]] entry, else
    ``stress_coefficients.<mode>``, else ``stress_modal_mpa_per_mm``."""
    return float(mode.participation.get(
        name, params["stress_coefficients"].get(mode.name, params["stress_modal_mpa_per_mm"])))


def _check_modes(config: ModelConfig) -> None:
    known = set(config.channels.response) | set(config.channels.stress) | set(MODE_COUPLING_KEYS)
    names = set()
    for m in config.modes:
        if m.name in names:
            raise ConfigError(f"[[modes]] name {m.name!r} appears twice")
        names.add(m.name)
        for k in m.participation:
            if k not in known:
                raise ConfigError(
                    f"[[modes]] {m.name!r}: participation names {k!r}, which is neither a response or "
                    f"stress channel nor one of {MODE_COUPLING_KEYS}{nearest(k, known)}"
                )


def _tune_housing_modes(M: NDArray, K: NDArray, idx: list[int], freqs: list[float]) -> None:
    """Scale each housing mode's modal stiffness so that the ASSEMBLED system has a mode at the given
    freq_hz (the analyst's [[modes]] are in-situ frequencies; the inertial coupling shifts them by a few %).

    The assembled mode of housing mode j is the eigenvector with the largest share of q_j; its frequency
    is moved to the target by K_jj *= (f_target / f)^2, three passes (converges to < 0.01 %).
    """
    from scipy.linalg import eigh

    if not idx:
        return
    for _ in range(4):
        lam, vec = eigh(K, M)
        f = np.sqrt(np.clip(lam, 0, None)) / (2 * np.pi)
        share = np.abs(vec) * np.sqrt(np.diag(M))[:, None]
        share /= np.linalg.norm(share, axis=0, keepdims=True)
        used: set[int] = set()
        # strongest ownership first, each assembled mode claimed by one housing mode only
        for k, target in sorted(
            zip(idx, freqs, strict=True), key=lambda kt: -float(share[kt[0]].max())
        ):
            order = [int(j) for j in np.argsort(-share[k]) if int(j) not in used]
            if not order:
                continue
            mode = order[0]
            used.add(mode)
            if f[mode] > 0:
                K[k, k] *= (target / f[mode]) ** 2


def build_model(config: ModelConfig, params: ModelParams | None = None) -> DrivetrainModel:
    """Assemble M, C, K0 of the drivetrain for `config` (``[model]`` validated when `params` is None)."""
    p = model_params(config) if params is None else params
    _check_modes(config)
    # modes driven one way by the contact force are not degrees of freedom (vibkit.model.simulate adds them)
    config = config.replace(modes=tuple(m for m in config.modes if m.drive == "coupled"))
    dt_ = config.drivetrain
    geo = mesh_geometry(
        dt_.pinion_teeth,
        dt_.gear_teeth,
        mn_mm=p["normal_module_mm"],
        alpha_n_deg=p["pressure_angle_deg"],
        beta_deg=p["helix_angle_deg"],
        b_mm=p["face_width_mm"],
        ha=p["addendum_coefficient"],
    )
    if not (geo["eps_alpha"] > 0.5 and math.isfinite(geo["eps_alpha"])):
        raise ConfigError(
            f"[model] gear geometry gives a transverse contact ratio {geo['eps_alpha']:.2f} <= 0.5: "
            "check normal_module_mm, pressure_angle_deg, addendum_coefficient and the teeth"
        )
    k_iso = iso6336_mesh_stiffness(
        dt_.pinion_teeth,
        dt_.gear_teeth,
        mn_mm=p["normal_module_mm"],
        alpha_n_deg=p["pressure_angle_deg"],
        beta_deg=p["helix_angle_deg"],
        b_mm=p["face_width_mm"],
        hfp=p["dedendum_coefficient"],
        ha=p["addendum_coefficient"],
    )
    km = p["mesh_stiffness_n_per_m"] or k_iso
    eps_g = geo["eps_alpha"] + geo["eps_beta"]
    fp1, fi1 = transmission_error_tolerances_um(geo["d1_mm"], p["normal_module_mm"], eps_g)
    fp2, _ = transmission_error_tolerances_um(geo["d2_mm"], p["normal_module_mm"], eps_g)
    rbp, rbg = geo["rb1_m"], geo["rb2_m"]
    R = dt_.wheel_radius_m
    G = p["hertz_constant_m_per_n23"] or hertz_constant(R, p["tread"])
    P0 = p["static_wheel_load_n"]
    kh = hertz_stiffness(P0, G)

    dofs = list(_BASE_DOFS) + [f"q_{m.name}" for m in config.modes]
    wmodes = p.wheelset_modes if config.structure.wheelset_flexible else ()
    rotating = bool(wmodes) and p["wheelset_frame"] == "rotating"
    dofs += [f"q_{m.name}" for m in wmodes]
    n = len(dofs)
    ix = {d: k for k, d in enumerate(dofs)}
    M = np.zeros((n, n))
    C = np.zeros((n, n))
    K = np.zeros((n, n))

    def e(name: str, scale: float = 1.0) -> NDArray[np.float64]:
        v = np.zeros(n)
        v[ix[name]] = scale
        return v

    def housing_point(s: float, point: str) -> NDArray[np.float64]:
        # the housing modes are fixed-interface modes (seed 000/001 FE with the bearing bores and the
        # C-bracket constrained): zero at the connection points, coupled to the housing by inertia
        return e("z_h") + e("beta_h", s)

    def wheelset_point(y: float, shape: str) -> NDArray[np.float64]:
        # rotating frame: the modes' part of the row turns with the wheel (collected in rot_rows)
        v = e("z_w") + e("phi_w", y)
        for m in wmodes if not rotating else ():
            v[ix[f"q_{m.name}"]] += getattr(m, shape)
        return v

    rot_rows: dict[str, tuple[NDArray[np.float64], NDArray[np.float64], float, float, float]] = {}

    def rotating_row(conn: str, j0: NDArray[np.float64], shape: str, sign: float, k: float, c: float = 0.0,
                     alpha: float = 0.0) -> None:
        # the connection's fixed row j0, its modes' shapes (sign: + wheel side of u, - the other), its
        # stiffness/damping: the rotation average sign^2 phi phi cos(a_m - a_n)/2 goes into K0 and C
        rot_rows[conn] = (j0, np.array([sign * getattr(m, shape) for m in wmodes]), alpha, k, c)

    def spring(j: NDArray[np.float64], k: float, c: float = 0.0) -> None:
        K[:, :] += k * np.outer(j, j)
        C[:, :] += c * np.outer(j, j)

    # masses
    for name, mass in (
        ("theta_m", p["motor_inertia_kgm2"]),
        ("theta_p", p["pinion_inertia_kgm2"]),
        ("x_p", p["pinion_mass_kg"]),
        ("x_g", p["gear_mass_kg"]),
        ("theta_g", p["gear_wheelset_inertia_kgm2"]),
        ("z_w", p["wheelset_mass_kg"]),
        ("phi_w", p["wheelset_roll_inertia_kgm2"]),
        ("z_h", p["housing_mass_kg"]),
        ("beta_h", p["housing_pitch_inertia_kgm2"]),
        ("z_c", p["c_bracket_mass_kg"]),
        ("z_abL", p["axlebox_mass_kg"]),
        ("z_abR", p["axlebox_mass_kg"]),
        ("z_b", p["bogie_mass_kg"]),
        ("z_rL", p["rail_mass_kg"]),
        ("z_rR", p["rail_mass_kg"]),
    ):
        M[ix[name], ix[name]] = mass
    for m in config.modes:
        k = ix[f"q_{m.name}"]
        mm = p["housing_modal_mass_kg"]
        w0 = 2 * np.pi * m.freq_hz
        M[k, k] = mm
        for dof, key in (("z_h", "coupling_z"), ("beta_h", "coupling_pitch_m")):
            lk = float(m.participation.get(key, p[f"mode_{key}"])) * mm
            M[k, ix[dof]] += lk
            M[ix[dof], k] += lk
        K[k, k] += mm * w0 * w0
        C[k, k] += 2 * m.damping_ratio * mm * w0
    for m in wmodes:
        k = ix[f"q_{m.name}"]
        w0 = 2 * np.pi * m.freq_hz
        M[k, k] = m.modal_mass_kg
        K[k, k] += m.modal_mass_kg * w0 * w0
        C[k, k] += 2 * m.damping_ratio * m.modal_mass_kg * w0

    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise ConfigError(
            "[model] the housing-mode inertial coupling (mode_coupling_z, mode_coupling_pitch_m) is too "
            "large for housing_mass_kg / housing_pitch_inertia_kgm2: the mass matrix is not positive "
            "definite"
        ) from None
    cl = p["line_of_action_vertical_cos"]
    # torsion and mesh
    spring(
        e("theta_m") - e("theta_p"),
        p["coupling_stiffness_nm_per_rad"],
        p["coupling_damping_nms_per_rad"],
    )
    w_mesh = e("theta_p", rbp) - e("theta_g", rbg) + e("x_p") - e("x_g")
    jp, jg = p["pinion_inertia_kgm2"], p["gear_wheelset_inertia_kgm2"]
    m_eq = jp * jg / (jp * rbg**2 + jg * rbp**2)
    c_mesh = 2 * p["mesh_damping_ratio"] * math.sqrt(km * m_eq)
    spring(w_mesh, km, c_mesh)
    gear_seat = wheelset_point(p["gear_lateral_offset_m"], "gear_seat")
    spring(
        e("x_g") - cl * gear_seat, p["gear_axle_stiffness_n_per_m"], p["gear_axle_damping_ns_per_m"]
    )
    if rotating:  # along the line of action: c_L cos(theta + a) + s_L sin(theta + a) = cos(theta + a - alpha_L)
        rotating_row("gear_seat", e("x_g") - cl * gear_seat, "gear_seat", -1.0, p["gear_axle_stiffness_n_per_m"],
                     p["gear_axle_damping_ns_per_m"], line_of_action_angle(cl))
    j_pb = e("x_p") - cl * housing_point(p["pinion_offset_m"], "pinion_bearing")
    spring(j_pb, p["pinion_bearing_stiffness_n_per_m"], p["pinion_bearing_damping_ns_per_m"])
    # housing on the axle, C-bracket to the bogie
    j_gb = housing_point(0.0, "gear_bearing") - gear_seat
    spring(j_gb, p["gear_bearing_stiffness_n_per_m"], p["gear_bearing_damping_ns_per_m"])
    if rotating:
        rotating_row("gear_bearing", j_gb, "gear_seat", -1.0, p["gear_bearing_stiffness_n_per_m"],
                     p["gear_bearing_damping_ns_per_m"])
    j_cb = housing_point(p["c_bracket_offset_m"], "c_bracket") - e("z_c")
    spring(j_cb, p["c_bracket_housing_stiffness_n_per_m"], p["c_bracket_housing_damping_ns_per_m"])
    spring(
        e("z_c") - e("z_b"),
        p["c_bracket_bogie_stiffness_n_per_m"],
        p["c_bracket_bogie_damping_ns_per_m"],
    )
    # axle boxes, primary and secondary suspension
    yab = p["axlebox_lateral_offset_m"]
    kab, cab = p["axlebox_bearing_stiffness_n_per_m"], p["axlebox_bearing_damping_ns_per_m"]
    for conn, side, y_box, shape in (("axlebox_l", "z_abL", yab, "left_box"), ("axlebox_r", "z_abR", -yab, "right_box")):
        j_ab = e(side) - wheelset_point(y_box, shape)
        spring(j_ab, kab, cab)
        if rotating:
            rotating_row(conn, j_ab, shape, -1.0, kab, cab)
    for side in ("z_abL", "z_abR"):
        spring(e(side) - e("z_b"), p["primary_stiffness_n_per_m"], p["primary_damping_ns_per_m"])
    spring(e("z_b"), p["secondary_stiffness_n_per_m"], p["secondary_damping_ns_per_m"])
    # rails and (linearised) contacts
    for side in ("z_rL", "z_rR"):
        spring(e(side), p["track_stiffness_n_per_m"], p["track_damping_ns_per_m"])
    b = p["contact_half_gauge_m"]
    j_cl = wheelset_point(b, "left_wheel") - e("z_rL")
    j_cr = wheelset_point(-b, "right_wheel") - e("z_rR")
    spring(j_cl, kh)
    spring(j_cr, kh)
    rot = None
    if rotating:
        rotating_row("contact_l", j_cl, "left_wheel", 1.0, kh)
        rotating_row("contact_r", j_cr, "right_wheel", 1.0, kh)
        rot = _rotating_wheelset(rot_rows, wmodes, [ix[f"q_{m.name}"] for m in wmodes], p)
        for c in range(len(CONNECTIONS)):
            pm = rot.embedded_mean(c, n)
            K[:, :] += rot.stiffness[c] * pm
            C[:, :] += rot.damping[c] * pm
    _tune_housing_modes(
        M, K, [ix[f"q_{m.name}"] for m in config.modes], [m.freq_hz for m in config.modes]
    )
    # inputs: motor torque on theta_m, wheel reaction torque on theta_g, pinion force on x_p
    B = np.stack([e("theta_m"), e("theta_g"), e("x_p")], axis=1)
    quantities = {
        "mesh_stiffness_n_per_m": km,
        "mesh_stiffness_iso6336_n_per_m": k_iso,
        "mesh_damping_ns_per_m": c_mesh,
        "mesh_equivalent_mass_kg": m_eq,
        "pinion_base_radius_m": rbp,
        "gear_base_radius_m": rbg,
        "mesh_stiffness_ripple": tuple(p["mesh_stiffness_ripple"])
        if p["mesh_stiffness_ripple"] is not None
        else contact_line_ripple(geo["eps_alpha"], geo["eps_beta"]),
        "eps_alpha": geo["eps_alpha"],
        "eps_beta": geo["eps_beta"],
        "centre_distance_mm": geo["centre_distance_mm"],
        "fp_pinion_um": fp1,
        "fp_gear_um": fp2,
        "fi_um": fi1,
        "hertz_constant_m_per_n23": G,
        "hertz_stiffness_n_per_m": kh,
        "static_compression_m": G * P0 ** (2.0 / 3.0),
        "static_wheel_load_n": P0,
    }
    return DrivetrainModel(
        tuple(dofs),
        M,
        C,
        K,
        w_mesh,
        j_cl,
        j_cr,
        j_pb,
        j_gb,
        j_cb,
        B,
        MappingProxyType(quantities),
        p,
        config,
        tuple(m.name for m in config.modes),
        tuple(m.name for m in wmodes),
        rotating=rot,
    )


def _rotating_wheelset(rows: Mapping[str, tuple], wmodes: tuple, index: list[int], p: ModelParams) -> RotatingWheelset:
    """The rotating couplings in the order of :data:`vibkit.model.rotating.CONNECTIONS`."""
    j0, phi, alpha, k, c = zip(*(rows[name] for name in CONNECTIONS), strict=True)
    preload, _ = static_preload(p, wmodes)
    return RotatingWheelset(
        np.array(index, dtype=np.int64),
        np.array([m.phase_rad for m in wmodes]),
        np.array([m.modal_mass_kg for m in wmodes]),
        preload,
        np.array(j0),
        np.array(phi),
        np.array(alpha),
        np.array(k),
        np.array(c),
        np.array([name == "gear_bearing" for name in CONNECTIONS], dtype=np.int64),
        np.array([m.bore_tilt for m in wmodes]),
    )
