"""Parameters of the drivetrain model: the ``[model]`` table of the config, validated, with defaults.

Every key of ``[model]`` is listed in :data:`MODEL_KEYS` with its default (the seed gearbox of seeds
000-004) and its rule. An unknown key is a :class:`~vibkit.errors.ConfigError` naming the nearest
known key; an impossible value (a negative damping, a zero mass) names the key and the rule.

Derived quantities follow the seeds: the mean mesh stiffness from ISO 6336-1 (``c_γα = c'(0.75 ε_α +
0.25)``, seed 004 eq. 4), the transmission-error amplitudes from the ISO 1328 tolerances quoted in
seed 004 (``e(t) = 0.5 F_p sin(ω_f t) + 0.5 f_i' sin(ω_m t)``), the Hertz contact constant from Zhai
(``G = 4.57 R^-0.149 10^-8`` for a conical tread), and the torque dependence of the mesh and bearing
stiffness from seed 003 Table 3.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from ..config import ModelConfig
from ..errors import ConfigError, nearest

__all__ = [
    "MODEL_KEYS",
    "ModelParams",
    "WheelsetMode",
    "contact_line_ripple",
    "hertz_constant",
    "hertz_force",
    "hertz_stiffness",
    "iso6336_mesh_stiffness",
    "mesh_geometry",
    "model_params",
    "torque_stiffness_factor",
    "transmission_error_tolerances_um",
]

# rule names: "pos" > 0, "nonneg" >= 0 (damping: negative damping is impossible), "ratio" in [0, 1),
# "frac" in [0, 1], "angle" in (0, 90) deg, "any" finite number
_R = {
    "pos": "must be > 0",
    "nonneg": "must be >= 0 (negative values are impossible)",
    "ratio": "must be in [0, 1)",
    "frac": "must be in [0, 1]",
    "angle": "must be in (0, 90) degrees",
    "any": "must be a finite number",
    "poscount": "must be an integer >= 1",
}

#: key -> (default, rule, description with unit). ``None`` default: derived (see the description).
MODEL_KEYS: dict[str, tuple[Any, str, str]] = {
    # torsion: motor rotor - coupling - pinion | mesh | gear + wheelset
    "motor_inertia_kgm2": (5.0, "pos", "motor rotor polar inertia (seed 002: 5 kg m^2)"),
    "coupling_stiffness_nm_per_rad": (
        1.0e6,
        "pos",
        "torsional stiffness of the motor-pinion coupling",
    ),
    "coupling_damping_nms_per_rad": (40.0, "nonneg", "torsional damping of the coupling"),
    "pinion_inertia_kgm2": (0.12, "pos", "pinion + shaft polar inertia"),
    "gear_wheelset_inertia_kgm2": (120.0, "pos", "gear + wheelset polar inertia about the axle"),
    "pinion_mass_kg": (40.0, "pos", "pinion + shaft mass (translation in the line of action)"),
    "gear_mass_kg": (150.0, "pos", "gear wheel mass (translation in the line of action)"),
    "gear_axle_stiffness_n_per_m": (
        2.0e9,
        "pos",
        "gear seat on the axle, along the line of action",
    ),
    "gear_axle_damping_ns_per_m": (2.0e4, "nonneg", "damping of the gear seat"),
    "pinion_bearing_stiffness_n_per_m": (
        8.0e8,
        "pos",
        "pinion bearings (housing), line of action; at the reference torque",
    ),
    "pinion_bearing_damping_ns_per_m": (1.0e4, "nonneg", "damping of the pinion bearings"),
    # gear mesh (ISO 6336-1, seed 004)
    "normal_module_mm": (6.0, "pos", "normal module m_n (seeds 000/001: 6 mm)"),
    "pressure_angle_deg": (20.0, "angle", "normal pressure angle alpha_n"),
    "helix_angle_deg": (18.0, "nonneg", "helix angle beta (0 = spur)"),
    "face_width_mm": (65.0, "pos", "face width b"),
    "addendum_coefficient": (1.0, "pos", "tooth addendum h_a / m_n"),
    "dedendum_coefficient": (1.25, "pos", "basic rack dedendum h_fP / m_n"),
    "mesh_stiffness_n_per_m": (
        None,
        "pos",
        "mean mesh stiffness; default ISO 6336 c_gamma_alpha * b",
    ),
    "mesh_stiffness_ripple": (
        None,
        "frac",
        "Fourier amplitude of k(t) per mesh harmonic, fraction of the mean; default from the "
        "length of the contact lines in the plane of action (eps_alpha, eps_beta): 0.022, 0.0087, "
        "0.0023 for the seed gear",
    ),
    "mesh_damping_ratio": (0.07, "ratio", "mesh damping ratio xi (seed 004: 0.03-0.17)"),
    "te_shaft_um": (
        0.0,
        "nonneg",
        "TE amplitude at each shaft rate (runout; modulated by the mesh ripple it makes mesh "
        "sidebands); 0 = off. Seed 004's tolerance limit 0.5 F_p is 13.7 / 18.9 um (pinion / gear)",
    ),
    "te_mesh_um": (
        None,
        "nonneg",
        "TE amplitude at the 1st mesh harmonic; default 0.5 f_i' (seed 004), /h^2 above",
    ),
    "mesh_backlash_um": (
        None,
        "nonneg",
        "tooth separation: backlash along the line of action (um); the mesh force acts only on the "
        "drive or the coast flank and is zero between them (an unloaded mesh rattles instead of "
        "transmitting its TE); absent = the teeth never separate (a linear mesh spring)",
    ),
    "line_of_action_vertical_cos": (
        0.94,
        "frac",
        "projection of the line of action on the vertical",
    ),
    "reference_torque_nm": (
        1000.0,
        "pos",
        "pinion torque at which the given stiffnesses hold (torque-dependent stiffness)",
    ),
    # gearbox housing: vertical at the axle, pitch about the axle, flexible modes
    "housing_mass_kg": (350.0, "pos", "gearbox housing mass"),
    "housing_pitch_inertia_kgm2": (40.0, "pos", "housing inertia for pitch about the axle"),
    "gear_bearing_stiffness_n_per_m": (
        5.0e8,
        "pos",
        "gear (axle) bearings between housing and axle, at the reference torque",
    ),
    "gear_bearing_damping_ns_per_m": (2.5e4, "nonneg", "damping of the gear bearings"),
    "pinion_offset_m": (0.38, "pos", "distance axle -> pinion along the housing (centre distance)"),
    "housing_modal_mass_kg": (60.0, "pos", "modal mass of each housing mode (unit participation)"),
    "mode_coupling_z": (
        0.3,
        "any",
        "inertial coupling of each housing mode to the housing's vertical motion "
        "(fixed-interface modes, Craig-Bampton); per mode: participation key 'coupling_z'",
    ),
    "mode_coupling_pitch_m": (
        0.1,
        "any",
        "inertial coupling of each housing mode to the housing pitch (m); "
        "per mode: participation key 'coupling_pitch_m'",
    ),
    # C-bracket / suspension link to the bogie
    "c_bracket_offset_m": (
        0.75,
        "pos",
        "distance axle -> C-bracket (suspension link) along the housing",
    ),
    "c_bracket_mass_kg": (20.0, "pos", "C-bracket link mass"),
    "c_bracket_housing_stiffness_n_per_m": (2.0e7, "pos", "rubber joint housing - link"),
    "c_bracket_housing_damping_ns_per_m": (4.0e3, "nonneg", "damping of the housing - link joint"),
    "c_bracket_bogie_stiffness_n_per_m": (5.0e7, "pos", "joint link - bogie frame"),
    "c_bracket_bogie_damping_ns_per_m": (4.0e3, "nonneg", "damping of the link - bogie joint"),
    # wheelset, axle boxes, primary suspension, bogie
    "wheelset_mass_kg": (1800.0, "pos", "wheelset mass (wheels, axle, discs)"),
    "wheelset_roll_inertia_kgm2": (700.0, "pos", "wheelset roll inertia"),
    "contact_half_gauge_m": (0.75, "pos", "lateral distance axle centre -> wheel-rail contact"),
    "gear_lateral_offset_m": (0.4, "any", "lateral position of the gear seat on the axle"),
    "axlebox_mass_kg": (
        60.0,
        "pos",
        "mass of each axle box on its bearing (box body + bearing outer rings and rollers)",
    ),
    "axlebox_lateral_offset_m": (1.0, "pos", "lateral distance axle centre -> axle box"),
    "axlebox_bearing_stiffness_n_per_m": (
        5.0e9,
        "pos",
        "axle-box bearing unit (two rows), vertical; box on bearing at 1.45 kHz",
    ),
    "axlebox_bearing_damping_ns_per_m": (3.0e4, "nonneg", "damping of the axle-box bearing"),
    "primary_stiffness_n_per_m": (1.0e6, "pos", "primary suspension per axle box"),
    "primary_damping_ns_per_m": (1.5e4, "nonneg", "primary damper per axle box"),
    "bogie_mass_kg": (1300.0, "pos", "bogie frame share of this wheelset"),
    "secondary_stiffness_n_per_m": (4.0e5, "pos", "secondary suspension share (car body fixed)"),
    "secondary_damping_ns_per_m": (2.0e4, "nonneg", "secondary damping share"),
    # wheel-rail contact and moving rail support
    "static_wheel_load_n": (70000.0, "pos", "static vertical load per wheel P0"),
    "tread": ("conical", "any", "tread of the Hertz constant: 'conical' or 'worn' (Zhai)"),
    "hertz_constant_m_per_n23": (
        None,
        "pos",
        "Hertz contact constant G; default from the tread and the wheel radius",
    ),
    "rail_mass_kg": (60.0, "pos", "effective rail mass moving with each wheel"),
    "track_stiffness_n_per_m": (
        1.2e8,
        "pos",
        "rail support stiffness (pad + sleeper + ballast) per wheel",
    ),
    "track_damping_ns_per_m": (
        1.6e5,
        "nonneg",
        "rail support damping per wheel: P2 bounce/roll damping ratio 0.17/0.27 (Jenkins' track: "
        "0.28), the rail's P1 mode at ~760 Hz 0.26",
    ),
    "creep_coefficient_n": (
        1.0e7,
        "nonneg",
        "longitudinal creep coefficient f11 per wheel (torsional damping f11 R^2 / v)",
    ),
    "polygon_right_phase_rad": (
        1.0,
        "any",
        "phase of the right wheel's polygon relative to the left",
    ),
    # track irregularity (PSD-shaped random profile, seeded)
    "rail_psd_av": (
        4.0e-8,
        "nonneg",
        "German high-speed PSD level A_v (m^2 rad/m); default a tenth of the low-interference 4.032e-7 (a well-kept HST line)",
    ),
    "rail_roughness_psd": (
        5.0e-9,
        "nonneg",
        "short-wave roughness PSD A_s/Omega^3 level (m^2 (rad/m)^2)",
    ),
    "rail_min_wavelength_m": (0.02, "pos", "shortest irregularity wavelength generated"),
    # motor characteristic and vehicle (seed 002)
    "motor_max_torque_nm": (2000.0, "pos", "constant-torque region limit"),
    "motor_rated_power_kw": (562.0, "pos", "constant-power region (seed 002: 562 kW)"),
    "motor_rated_torque_nm": (1300.0, "pos", "rated torque (seed 004: 1300 N m)"),
    "motor_rated_slip_hz": (
        1.4,
        "nonneg",
        "slip frequency at rated torque (proportional to torque); 0 = none",
    ),
    "vehicle_mass_per_axle_kg": (30000.0, "pos", "train mass per motored axle"),
    "resistance_a_n": (600.0, "nonneg", "basic resistance per motored axle, constant part (N)"),
    "resistance_c_n_per_kmh2": (0.06, "nonneg", "basic resistance, quadratic part (N/(km/h)^2)"),
    "pinion_force_n": (200.0, "nonneg", "default amplitude of each pinion-order force (unbalance)"),
    # outputs
    "sensor_offset_m": (0.2, "any", "default housing sensor position from the axle"),
    "sensor_height_m": (
        0.15,
        "any",
        "default sensor height above the axle (longitudinal pitch response)",
    ),
    "stress_modal_mpa_per_mm": (
        8.0,
        "any",
        "hotspot stress per mm of each housing modal coordinate",
    ),
    "housing_youngs_modulus_pa": (
        75e9,
        "pos",
        "Young's modulus of the housing at its stress channels: a strain gauge's channel (unit strain or um/m, "
        "role stress) gets sigma / E (cast aluminium 75 GPa)",
    ),
    "stress_bracket_mpa_per_kn": (
        0.8,
        "any",
        "hotspot stress per kN of C-bracket force (torque reaction)",
    ),
    "stress_bore_mpa_per_mm": (
        None,
        "any",
        "hotspot stress per mm of mismatch between the housing's two axle bearings (the constraint mode "
        "a bending axle forces on the housing; structure.wheelset_flexible only); default "
        "stress_modal_mpa_per_mm",
    ),
    "stress_coefficients": (
        {},
        "any",
        "per-mode override of stress_modal_mpa_per_mm: { mode name = MPa/mm }",
    ),
    "sensors": ({}, "any", "sensor table: { NAME = { body, position_m, direction, height_m } }"),
    "wheelset_modes": (
        None,
        "any",
        "wheelset bending modes (structure.wheelset_flexible); default seed 000",
    ),
    "wheelset_frame": (
        "fixed",
        "any",
        "frame of the wheelset bending modes (structure.wheelset_flexible only): 'fixed' (vertical modes "
        "in the track frame) or 'rotating' (one plane per mode, carried in the wheelset's rotating body "
        "frame at the mode's phase_rad: the static loads bend it once per revolution, the couplings "
        "through it vary at 2 x the wheel rate)",
    ),
    # integration
    "internal_rate_hz": (
        None,
        "pos",
        "internal integration rate; default >= 8 x the highest mesh frequency",
    ),
    "warmup_s": (0.2, "nonneg", "settling time simulated before the first output sample"),
}

_LIST_KEYS = ("mesh_stiffness_ripple",)  # list-valued keys (default derived)
_WS_KEYS = (
    "name",
    "freq_hz",
    "damping_ratio",
    "modal_mass_kg",
    "left_wheel",
    "right_wheel",
    "gear_seat",
    "left_box",
    "right_box",
    "bore_tilt",
    "phase_rad",
)
_SENSOR_KEYS = ("body", "position_m", "direction", "height_m")
SENSOR_BODIES = ("housing", "axlebox", "wheelset", "bogie", "bracket", "rail")
MODE_COUPLING_KEYS = ("coupling_z", "coupling_pitch_m")

# seed 003 Table 3: stiffness (kN/mm) at 500 / 1000 / 1500 N m
_SEED003_T = np.array([500.0, 1000.0, 1500.0])
_SEED003_MESH = np.array([909.28, 1108.22, 1242.83])
_SEED003_BEARINGS = np.array(
    [  # NU214 X/Y/Z, NU215 X/Y, the pinion and gear bearings of the test gearbox
        [829.49, 926.39, 1001.35],
        [452.04, 605.68, 706.29],
        [218.85, 279.86, 324.86],
        [642.95, 740.98, 846.16],
        [941.71, 1133.82, 1216.26],
    ]
)


@dataclass(frozen=True, slots=True)
class WheelsetMode:
    """A wheelset bending mode in modal coordinates (unit participation at the wheels)."""

    name: str
    freq_hz: float
    damping_ratio: float
    modal_mass_kg: float
    left_wheel: float
    right_wheel: float
    gear_seat: float
    left_box: float
    right_box: float
    bore_tilt: float = 0.0  # wheel-side minus motor-side housing bearing displacement per unit q
    phase_rad: float = 0.0  # [model] wheelset_frame = "rotating": angle of the mode's plane from the
    # vertical at wheel angle 0 (the plane turns with the wheel)


# seed 000 FE: 338, 381, 591 Hz; shapes: symmetric / antisymmetric / 2nd symmetric. bore_tilt: the
# shape's difference between the housing's axle bearings at y = 0.55 and 0.25 m (gear seat 0.4 m +- 0.15 m)
# on the even (odd) polynomial in y through the wheel (0.75 m), gear seat and axle box (1.0 m) values
_SEED000_WHEELSET = (
    WheelsetMode("wheelset-1", 338.0, 0.01, 400.0, 1.0, 1.0, -0.7, 0.3, 0.3, 1.61),
    WheelsetMode("wheelset-2", 381.0, 0.01, 400.0, 1.0, -1.0, 0.4, 0.3, -0.3, 0.51),
    WheelsetMode("wheelset-3", 591.0, 0.01, 300.0, 1.0, 1.0, 0.8, -0.5, -0.5, 0.52),
)


def _check_number(key: str, value: Any, rule: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"[model] {key}={value!r} {_R['any']}")
    v = float(value)
    bad = (
        (rule == "pos" and not v > 0)
        or (rule == "nonneg" and v < 0)
        or (rule == "ratio" and not 0 <= v < 1)
        or (rule == "frac" and not 0 <= v <= 1)
        or (rule == "angle" and not 0 < v < 90)
    )
    if bad:
        raise ConfigError(f"[model] {key}={value!r} {_R[rule]}")
    return v


@dataclass(frozen=True, slots=True)
class ModelParams:
    """The validated ``[model]`` table: every key of :data:`MODEL_KEYS` with its value.

    ``values`` maps key -> value (defaults filled in); ``given`` holds the keys the config set.
    Derived quantities (mesh geometry, ISO mesh stiffness, TE tolerances, Hertz constant) are
    properties, computed from ``values`` and the drivetrain.
    """

    values: Mapping[str, Any]
    given: frozenset[str]
    wheelset_modes: tuple[WheelsetMode, ...]
    sensors: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def __getitem__(self, key: str) -> Any:
        return self.values[key]


def model_params(config: ModelConfig) -> ModelParams:
    """Validate ``config.model`` against :data:`MODEL_KEYS` (defaults for absent keys).

    Raises
    ------
    ConfigError
        An unknown key (naming the nearest known one) or a value breaking its rule.
    """
    raw = dict(config.model or {})
    values: dict[str, Any] = {}
    for key in raw:
        if key not in MODEL_KEYS:
            raise ConfigError(f"[model] unknown key {key!r}{nearest(key, MODEL_KEYS)}")
    for key, (default, rule, _) in MODEL_KEYS.items():
        value = raw.get(key, default)
        if key in ("stress_coefficients", "sensors", "wheelset_modes", "tread", "wheelset_frame"):
            values[key] = value
            continue
        if value is None:
            values[key] = None
        elif isinstance(default, tuple) or key in _LIST_KEYS:
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f"[model] {key}={value!r} must be a list of numbers")
            values[key] = tuple(_check_number(key, v, rule) for v in value)
        else:
            values[key] = _check_number(key, value, rule)
    if values["tread"] not in ("conical", "worn"):
        raise ConfigError(
            f"[model] tread={values['tread']!r} must be 'conical' or 'worn'{nearest(str(values['tread']), ('conical', 'worn'))}"
        )
    if values["wheelset_frame"] not in ("fixed", "rotating"):
        raise ConfigError(
            f"[model] wheelset_frame={values['wheelset_frame']!r} must be 'fixed' or 'rotating'"
            f"{nearest(str(values['wheelset_frame']), ('fixed', 'rotating'))}"
        )
    # stress coefficients per mode name
    sc = values["stress_coefficients"]
    names = [m.name for m in config.modes]
    if not isinstance(sc, Mapping):
        raise ConfigError("[model] stress_coefficients must be a table { mode name = MPa per mm }")
    for k, v in sc.items():
        if k not in names:
            raise ConfigError(
                f"[model] stress_coefficients: no mode {k!r}{nearest(k, names)}; modes: {', '.join(names)}"
            )
        _check_number(f"stress_coefficients.{k}", v, "any")
    values["stress_coefficients"] = MappingProxyType({k: float(v) for k, v in sc.items()})
    # sensors
    sensors_raw = values["sensors"]
    if not isinstance(sensors_raw, Mapping):
        raise ConfigError(
            "[model] sensors must be a table of { NAME = { body, position_m, direction } }"
        )
    sensors: dict[str, Mapping[str, Any]] = {}
    for name, spec in sensors_raw.items():
        if not isinstance(spec, Mapping):
            raise ConfigError(
                f"[model] sensors.{name} must be a table {{ body, position_m, direction }}"
            )
        for k in spec:
            if k not in _SENSOR_KEYS:
                raise ConfigError(
                    f"[model] sensors.{name}: unknown key {k!r}{nearest(k, _SENSOR_KEYS)}"
                )
        body = spec.get("body", "housing")
        if body not in SENSOR_BODIES:
            raise ConfigError(
                f"[model] sensors.{name}: body={body!r} must be one of {SENSOR_BODIES}{nearest(str(body), SENSOR_BODIES)}"
            )
        direction = str(spec.get("direction", "z")).lower().lstrip("+-")
        if direction not in ("x", "y", "z"):
            raise ConfigError(
                f"[model] sensors.{name}: direction={spec.get('direction')!r} must be x, y or z"
            )
        for k in ("position_m", "height_m"):
            if k in spec:
                _check_number(f"sensors.{name}.{k}", spec[k], "any")
        sensors[name] = MappingProxyType(
            {
                "body": body,
                "direction": direction,
                "position_m": float(spec.get("position_m", values["sensor_offset_m"])),
                "height_m": float(spec.get("height_m", values["sensor_height_m"])),
            }
        )
    # wheelset modes
    wraw = values["wheelset_modes"]
    if wraw is None:
        wmodes = _SEED000_WHEELSET
    else:
        if not isinstance(wraw, (list, tuple)):
            raise ConfigError(
                "[model] wheelset_modes must be a list of tables { freq_hz, damping_ratio, ... }"
            )
        wl = []
        for i, m in enumerate(wraw):
            if not isinstance(m, Mapping):
                raise ConfigError(f"[model] wheelset_modes #{i + 1} must be a table")
            for k in m:
                if k not in _WS_KEYS:
                    raise ConfigError(
                        f"[model] wheelset_modes #{i + 1}: unknown key {k!r}{nearest(k, _WS_KEYS)}"
                    )
            if "freq_hz" not in m:
                raise ConfigError(f"[model] wheelset_modes #{i + 1}: missing key 'freq_hz'")
            wl.append(
                WheelsetMode(
                    str(m.get("name", f"wheelset-{i + 1}")),
                    _check_number(f"wheelset_modes #{i + 1} freq_hz", m["freq_hz"], "pos"),
                    _check_number(
                        f"wheelset_modes #{i + 1} damping_ratio",
                        m.get("damping_ratio", 0.01),
                        "ratio",
                    ),
                    _check_number(
                        f"wheelset_modes #{i + 1} modal_mass_kg",
                        m.get("modal_mass_kg", 400.0),
                        "pos",
                    ),
                    *(
                        _check_number(f"wheelset_modes #{i + 1} {k}", m.get(k, d), "any")
                        for k, d in (
                            ("left_wheel", 1.0),
                            ("right_wheel", 1.0),
                            ("gear_seat", 0.0),
                            ("left_box", 0.0),
                            ("right_box", 0.0),
                            ("bore_tilt", 0.0),
                            ("phase_rad", 0.0),
                        )
                    ),
                )
            )
        wmodes = tuple(wl)
    if values["c_bracket_offset_m"] <= values["pinion_offset_m"] * 0.5:
        raise ConfigError(
            f"[model] c_bracket_offset_m={values['c_bracket_offset_m']!r} must be beyond half the pinion offset "
            f"({values['pinion_offset_m'] * 0.5:.3f} m): the link carries the torque reaction"
        )
    return ModelParams(MappingProxyType(values), frozenset(raw), wmodes, MappingProxyType(sensors))


# -- gear geometry, ISO 6336-1 mesh stiffness, ISO 1328 tolerances (seed 004) ---------------------
def mesh_geometry(
    z1: int,
    z2: int,
    *,
    mn_mm: float,
    alpha_n_deg: float,
    beta_deg: float,
    b_mm: float,
    ha: float = 1.0,
) -> dict[str, float]:
    """Pitch and base radii (m), transverse pressure angle and contact ratios of a helical pair.

    ε_α = [√(r_a1² − r_b1²) + √(r_a2² − r_b2²) − a sin α_t] / (π m_t cos α_t); ε_β = b sin β/(π m_n).
    """
    beta = math.radians(beta_deg)
    alpha_t = math.atan(math.tan(math.radians(alpha_n_deg)) / math.cos(beta))
    mt = mn_mm / math.cos(beta)
    r1, r2 = z1 * mt / 2, z2 * mt / 2
    rb1, rb2 = r1 * math.cos(alpha_t), r2 * math.cos(alpha_t)
    ra1, ra2 = r1 + ha * mn_mm, r2 + ha * mn_mm
    a = r1 + r2
    eps_a = (math.sqrt(ra1**2 - rb1**2) + math.sqrt(ra2**2 - rb2**2) - a * math.sin(alpha_t)) / (
        math.pi * mt * math.cos(alpha_t)
    )
    eps_b = b_mm * math.sin(beta) / (math.pi * mn_mm)
    return {
        "r1_m": r1 / 1e3,
        "r2_m": r2 / 1e3,
        "rb1_m": rb1 / 1e3,
        "rb2_m": rb2 / 1e3,
        "alpha_t_rad": alpha_t,
        "eps_alpha": eps_a,
        "eps_beta": eps_b,
        "d1_mm": 2 * r1,
        "d2_mm": 2 * r2,
        "centre_distance_mm": a,
    }


def iso6336_mesh_stiffness(
    z1: int,
    z2: int,
    *,
    mn_mm: float,
    alpha_n_deg: float,
    beta_deg: float,
    b_mm: float,
    hfp: float = 1.25,
    ha: float = 1.0,
) -> float:
    """Mean mesh stiffness (N/m) by ISO 6336-1 method B: c_γα·b, c_γα = c'(0.75 ε_α + 0.25).

    q' = C1 + C2/z_n1 + C3/z_n2 (no profile shift), c'_th = 1/q', c' = c'_th C_M C_R C_B cos β with
    C_M = 0.8, C_R = 1 (solid blanks), C_B = 1 + 0.5 (1.2 − h_fP/m_n) at α_n = 20° (seed 004).
    """
    beta = math.radians(beta_deg)
    zn1, zn2 = z1 / math.cos(beta) ** 3, z2 / math.cos(beta) ** 3
    q = 0.04723 + 0.15551 / zn1 + 0.25791 / zn2
    cb = (1 + 0.5 * (1.2 - hfp)) * (1 - 0.02 * (20.0 - alpha_n_deg))
    c1 = (1.0 / q) * 0.8 * 1.0 * cb * math.cos(beta)  # N/(mm um)
    eps_a = mesh_geometry(
        z1, z2, mn_mm=mn_mm, alpha_n_deg=alpha_n_deg, beta_deg=beta_deg, b_mm=b_mm, ha=ha
    )["eps_alpha"]
    c_ga = c1 * (0.75 * eps_a + 0.25)
    return c_ga * b_mm * 1e6  # N/(mm um) * mm = N/um -> N/m


def transmission_error_tolerances_um(
    d_mm: float, mn_mm: float, eps_gamma: float
) -> tuple[float, float]:
    """(F_p, f_i') in µm for ISO 1328 grade 5, as quoted by seed 004.

    F_p = 0.3 m_n + 1.25 √d + 7; f_i' = K (9 + 0.3 m_n + 3.2 √m_n + 0.34 √d), K = 0.2 (ε_γ + 4)/ε_γ
    for ε_γ < 4 else 0.4.
    """
    fp = 0.3 * mn_mm + 1.25 * math.sqrt(d_mm) + 7.0
    k = 0.2 * (eps_gamma + 4) / eps_gamma if eps_gamma < 4 else 0.4
    fi = k * (9 + 0.3 * mn_mm + 3.2 * math.sqrt(mn_mm) + 0.34 * math.sqrt(d_mm))
    return fp, fi


def contact_line_ripple(
    eps_alpha: float, eps_beta: float, *, harmonics: int = 3
) -> tuple[float, ...]:
    """Fourier amplitudes of the mesh stiffness per mesh harmonic, fractions of the mean.

    The stiffness of a (helical) pair is taken proportional to the total length of the contact
    lines in the plane of action (ISO 6336-1's c_γ per unit contact length): lines inclined at β_b,
    one base pitch apart, cut by the field ε_α (profile) × ε_β (face). Its mean is ε_α ε_β; its
    variation vanishes when ε_β is an integer and is largest for a spur gear (ε_β = 0). Seed gear
    (ε_α 1.634, ε_β 1.066): 2.2 %, 0.87 %, 0.23 % at the 1st-3rd mesh harmonic.
    """
    n = 2048
    t = (np.arange(n) + 0.5) / n  # mesh cycle, in base pitches
    length = np.zeros(n)
    if eps_beta <= 0:  # spur: the number of pairs in contact
        for k in range(-int(eps_alpha) - 2, 3):
            length += ((t + k >= 0) & (t + k <= eps_alpha)).astype(float)
    else:
        for k in range(-int(eps_alpha + eps_beta) - 2, 3):
            lo = np.maximum(0.0, -(t + k))
            hi = np.minimum(eps_beta, eps_alpha - (t + k))
            length += np.clip(hi - lo, 0.0, None)
    c = np.fft.rfft(length) / n
    mean = float(length.mean())
    return tuple(float(2 * abs(c[h]) / mean) for h in range(1, harmonics + 1))


def torque_stiffness_factor(torque_nm: Any, reference_nm: float, *, kind: str = "mesh") -> Any:
    """Stiffness at `torque_nm` relative to the stiffness at `reference_nm` (seed 003 Table 3 trend).

    Linear interpolation of the table in |torque| (500/1000/1500 N m), extrapolated with the end
    slopes and floored at 0.3. ``kind="bearing"`` uses the mean trend of the five bearing entries.
    """
    table = _SEED003_MESH if kind == "mesh" else _SEED003_BEARINGS.mean(axis=0)
    tq = np.abs(np.asarray(torque_nm, dtype=float))

    def k_at(t: Any) -> Any:
        lo = table[0] + (t - _SEED003_T[0]) * (table[1] - table[0]) / (
            _SEED003_T[1] - _SEED003_T[0]
        )
        hi = table[1] + (t - _SEED003_T[1]) * (table[2] - table[1]) / (
            _SEED003_T[2] - _SEED003_T[1]
        )
        return np.where(t < _SEED003_T[1], lo, hi)

    return np.maximum(k_at(tq) / k_at(np.asarray(reference_nm, float)), 0.3)


# -- Hertz contact (Zhai) -----------------------------------------------------------------------------
def hertz_constant(wheel_radius_m: float, tread: str = "conical") -> float:
    """Contact constant G (m/N^(2/3)): 4.57 R^-0.149 10^-8 (conical) or 3.86 R^-0.115 10^-8 (worn)."""
    if tread == "conical":
        return 4.57 * wheel_radius_m ** (-0.149) * 1e-8
    return 3.86 * wheel_radius_m ** (-0.115) * 1e-8


def hertz_force(delta_m: Any, g: float) -> Any:
    """Normal force P = (δ/G)^(3/2) for δ > 0, zero for δ ≤ 0 (contact loss)."""
    d = np.maximum(np.asarray(delta_m, dtype=float), 0.0)
    return (d / g) ** 1.5


def hertz_stiffness(p0_n: float, g: float) -> float:
    """Linearised contact stiffness at the static load: k_H = dP/dδ = 1.5 P0^(1/3) / G."""
    return 1.5 * p0_n ** (1.0 / 3.0) / g


def replace_values(params: ModelParams, **changes: Any) -> ModelParams:
    """A copy of `params` with some values changed (no re-validation; for tests and fitting)."""
    return dataclasses.replace(params, values=MappingProxyType({**params.values, **changes}))
