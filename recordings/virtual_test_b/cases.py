"""The cases of virtual test B: what each recording holds, what its config leaves out.

A case is a :class:`Case`: the physics of every run (:class:`~physics.Spec`), the one effect its
config leaves out (``physics`` / ``key``), and how the effect is removed for the config and for the
counterfactual recording (:func:`without_effect`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .physics import Excitation, Gear, Mode, Profile, Sensor, Spec, mode_frequency

# ------------------------------------------------------------------------------------------------
# drivetrains and structures
# ------------------------------------------------------------------------------------------------
GEAR_A = dict(pinion_teeth=35, gear_teeth=85, pole_pairs=2, slip=0.008)   # the seed gearbox
GEAR_B = dict(pinion_teeth=29, gear_teeth=71, pole_pairs=3, slip=0.011)   # a second drivetrain

MODES_A = (
    Mode("gearbox_suspension", 31.0, 0.06, "suspension"),
    Mode("housing_1", 405.0, 0.02, "housing"),
    Mode("housing_2", 578.0, 0.015, "housing"),
    Mode("housing_3", 927.0, 0.025, "housing"),
    Mode("housing_4", 1149.0, 0.02, "housing"),
    Mode("housing_5", 1432.0, 0.015, "housing"),
    Mode("mesh_coupled", 1811.0, 0.012, "mesh", mesh_share=0.186),
    Mode("housing_6", 2310.0, 0.02, "housing"),
)
WHEELSET_A = (
    Mode("wheelset_bending_1", 338.0, 0.02, "wheelset"),
    Mode("wheelset_bending_2", 381.0, 0.025, "wheelset"),
    Mode("wheelset_bending_3", 591.0, 0.02, "wheelset"),
)
MODES_B = (
    Mode("gearbox_suspension", 27.0, 0.07, "suspension"),
    Mode("housing_1", 452.0, 0.02, "housing"),
    Mode("housing_2", 641.0, 0.018, "housing"),
    Mode("housing_3", 1012.0, 0.022, "housing"),
    Mode("housing_4", 1290.0, 0.02, "housing"),
    Mode("mesh_coupled", 1663.0, 0.014, "mesh", mesh_share=0.2),
    Mode("housing_5", 2148.0, 0.02, "housing"),
)
WHEELSET_B = (
    Mode("wheelset_bending_1", 312.0, 0.02, "wheelset"),
    Mode("wheelset_bending_2", 418.0, 0.022, "wheelset"),
    Mode("wheelset_bending_3", 566.0, 0.02, "wheelset"),
)
RIG_A = (*tuple(m for m in MODES_A if m.kind != "suspension"), Mode("bench_1", 17.5, 0.05, "bench"))
RIG_B = (*tuple(m for m in MODES_B if m.kind != "suspension"), Mode("bench_1", 52.0, 0.04, "bench"))

S_STD = (Sensor("GB_Z", "gb_v"), Sensor("GB_Y", "gb_l", direction="+y"), Sensor("AB_Z", "axlebox"))


def _named(names: tuple[str, str, str], unit: str = "m/s^2") -> tuple[Sensor, ...]:
    return (Sensor(names[0], "gb_v", unit), Sensor(names[1], "gb_l", unit, "+y"), Sensor(names[2], "axlebox", unit))


MESH = {1: 1.0, 2: 0.35}
PINION = {1: 60.0, 12: 110.0}


@dataclass(frozen=True)
class Case:
    case_id: str
    description: str
    physics: str
    key: dict
    tolerance: dict
    spec: Spec                                   # the recording's physics (everything in it)
    runs: tuple[tuple[str, float], ...] = ()     # (file name, torque N*m) for multi-run cases
    config_lists: tuple[str, ...] = ()           # modes the config lists although the effect is off
    concealment: str = ""
    drivetrain: str = "A"
    profile_text: str = ""

    @property
    def files(self) -> tuple[str, ...]:
        return tuple(f for f, _ in self.runs) if self.runs else ("recording.uff",)


def run_specs(case: Case, spec: Spec | None = None) -> list[tuple[str, Spec]]:
    """(file name, spec) of every recording of `case` (two for a torque pair)."""
    spec = case.spec if spec is None else spec
    if not case.runs:
        return [("recording.uff", spec)]
    out = []
    for fname, tq in case.runs:
        prof = replace(spec.profile, torque_knots=tuple((t, tq) for t, _ in spec.profile.torque_knots))
        out.append((fname, replace(spec, profile=prof)))
    return out


def without_effect(case: Case) -> Spec:
    """The case's physics with the left-out effect removed (the config's physics, the counterfactual)."""
    s, e, key = case.spec, case.spec.exc, case.key
    p = case.physics
    if p == "none":
        return s
    if p == "wheel_polygonization":
        return s.without(polygon_mm={o: a for o, a in e.polygon_mm.items() if o not in key["orders"]})
    if p == "structural_mode":
        hidden = tuple(m.name for m in s.modes if abs(m.freq_hz - key["freq_hz"]) < 1e-6)
        assert hidden, case.case_id
        return replace(s, hidden_modes=s.hidden_modes + hidden)
    if p == "wheelset_flexibility":
        return s.without(wheelset_flexible=False)
    if p == "gear_eccentricity":
        return s.without(eccentricity=tuple(x for x in e.eccentricity if x[0] != key["shaft"]))
    if p == "mesh_harmonics":
        return s.without(mesh_um={h: a for h, a in e.mesh_um.items() if h != key["harmonic"]})
    if p == "motor_torque_ripple":
        return s.without(ripple={n: c for n, c in e.ripple.items() if n != key["harmonic"]})
    if p == "torque_dependent_stiffness":
        return s.without(torque_dependent_stiffness=False)
    if p == "contact_loss":
        return s.without(contact="linear")
    raise ValueError(f"unknown physics {p!r}")


def _shift_pct(modes, t_lo: float, t_hi: float) -> float:
    """Resonance shift (%) of the mesh-coupled mode between runs at t_lo and t_hi N*m."""
    m = next(x for x in modes if x.mesh_share > 0)
    probe = Spec(_gear("A", 0.43), 1.0, 1.0, _rig([(0, 0.0)], 0.0), (), (m,),
                 Excitation(torque_dependent_stiffness=True), seed=0)
    return round(100.0 * (mode_frequency(m, probe, t_hi) / mode_frequency(m, probe, t_lo) - 1.0), 2)


def _gear(kind: str, radius: float) -> Gear:
    return Gear(wheel_radius_m=radius, **(GEAR_A if kind == "A" else GEAR_B))


def _line(knots, torque, wander=0.0) -> Profile:
    return Profile("line", tuple(knots), ((-5.0, torque), (60.0, torque)), wander)


def _ramp(v0: float, v1: float, duration: float) -> list[tuple[float, float]]:
    """A constant-rate ramp v0 -> v1 over the record, continued beyond both ends (no dwell at the ends)."""
    r = (v1 - v0) / duration
    return [(-3.0, v0 - 3.0 * r), (duration + 3.0, v1 + 3.0 * r)]


def _rig(knots, torque) -> Profile:
    return Profile("rig", tuple(knots), ((-5.0, torque), (60.0, torque)))


def all_cases() -> tuple[Case, ...]:
    cases = []

    # 1 -- control, cruise, seed gearbox, flexible wheelset known ---------------------------------
    cases.append(Case(
        "b01_control_cruise", "Control: 300 km/h cruise; the config holds everything in the recording "
        "(polygon orders 6 and 20, mesh 1-2, pinion orders 1 and 12, rail roughness, flexible wheelset).",
        "none", {}, {},
        Spec(_gear("A", 0.43), 25600.0, 6.0, _line([(-5, 300.0), (60, 300.0)], 650.0, wander=0.3),
             S_STD, MODES_A + WHEELSET_A,
             Excitation(mesh_um=MESH, pinion_n=PINION, polygon_mm={6: 0.02, 20: 0.012}, rail_um=1.0,
                        wheelset_flexible=True),
             seed=1101, tacho=("TACHO", 90), speed=("SPEED", 10.0, 0.2, 0.1)),
        concealment="nothing is missing", profile_text="cruise 300 km/h"))

    # 2 -- control, traction run-up, accelerations in g -------------------------------------------
    cases.append(Case(
        "b02_control_runup", "Control: traction run-up 160 -> 250 km/h, accelerations in g; nothing missing.",
        "none", {}, {},
        Spec(_gear("A", 0.445), 12800.0, 8.0, _line(_ramp(160.0, 250.0, 8.0), 1400.0),
             _named(("GBX_ACC_V", "GBX_ACC_L", "AXLEBOX_L_Z"), "g"), MODES_A,
             Excitation(mesh_um=MESH, pinion_n=PINION, polygon_mm={20: 0.008}, rail_um=0.8),
             seed=1202, tacho=("AXLE_ENC", 60)),
        concealment="nothing is missing", profile_text="traction run-up 160 -> 250 km/h"))

    # 3 -- control, rig run-up with holds, second drivetrain, known torque ripple -------------------
    cases.append(Case(
        "b03_control_rig_b", "Control: rig run-up 1200 -> 3600 rpm (pinion) with holds, drivetrain 29/71 "
        "(3 pole pairs), torque ripple 6th harmonic and a 52 Hz bench mode known; nothing missing.",
        "none", {}, {},
        Spec(_gear("B", 0.42), 10240.0, 8.0,
             _rig([(-5, 1200.0), (0.3, 1200.0), (2.3, 2000.0), (3.8, 2000.0), (6.6, 3600.0), (60, 3600.0)], 900.0),
             (Sensor("GEARBOX_V", "gb_v"), Sensor("GEARBOX_H", "gb_l", direction="+y")), RIG_B,
             Excitation(mesh_um=MESH, pinion_n=PINION, ripple={6: 0.03}),
             seed=1303, tacho=("PULSES", 60), torque=("TQ_IN", 1024.0)),
        drivetrain="B", concealment="nothing is missing", profile_text="rig run-up 1200 -> 3600 rpm, holds at 2000 and 3600 rpm"))

    # 4 -- polygon orders 17 and 24 (a few um) in a run-up -----------------------------------------
    cases.append(Case(
        "b04_polygon_runup", "Wheel polygon orders 17 and 24 (3.0 / 2.0 um) in a 200 -> 290 km/h run-up; "
        "the config knows only the 20th order.",
        "wheel_polygonization", {"orders": [17, 24]}, {"orders": 0},
        Spec(_gear("A", 0.46), 25600.0, 6.0, _line(_ramp(200.0, 290.0, 6.0), 1300.0),
             S_STD, MODES_A,
             Excitation(mesh_um=MESH, pinion_n=PINION, polygon_mm={17: 0.003, 20: 0.01, 24: 0.002}, rail_um=1.0),
             seed=1404, tacho=("TACHO", 100)),
        concealment="a few um: their lines smear over 350-800 Hz in the run-up and stay under the rail "
                    "broadband and the known 20th order in the averaged spectrum",
        profile_text="traction run-up 200 -> 290 km/h"))

    # 5 -- a 45 Hz bench mode on a rig --------------------------------------------------------------
    cases.append(Case(
        "b05_bench_mode_45hz", "Rig run-up 800 -> 3000 rpm (pinion) with a hold at 1800 rpm; a 45 Hz bench mode "
        "that the config does not have.",
        "structural_mode", {"freq_hz": 45.0}, {"freq_hz": 1.1},
        Spec(_gear("A", 0.43), 5120.0, 8.0,
             _rig([(-5, 800.0), (0.3, 800.0), (3.0, 1800.0), (4.6, 1800.0), (7.7, 3000.0), (60, 3000.0)], 700.0),
             (Sensor("GB_V", "gb_v"), Sensor("GB_L", "gb_l", direction="+y")),
             (*RIG_A, Mode("bench_2", 45.0, 0.035, "bench", scale=0.3)),
             Excitation(mesh_um=MESH, pinion_n=PINION),
             seed=1505, tacho=("TACHO", 30), torque=("TORQUE", 512.0)),
        concealment="the pinion 1x line sweeps through it only briefly; at 45 Hz the acceleration is tens of dB "
                    "below the mesh lines, no averaged-spectrum peak",
        profile_text="rig run-up 800 -> 3000 rpm, hold at 1800 rpm"))

    # 6 -- a 2.06 kHz housing mode under the smeared mesh line --------------------------------------
    cases.append(Case(
        "b06_housing_mode_2060hz", "A 2060 Hz housing mode, not in the config, crossed by the mesh line in a "
        "190 -> 290 km/h run-up.",
        "structural_mode", {"freq_hz": 2060.0}, {"freq_hz": 51.5},
        Spec(_gear("A", 0.44), 12800.0, 8.0, _line(_ramp(190.0, 290.0, 8.0), 1500.0),
             _named(("GBX_ACC_V", "GBX_ACC_L", "AXLEBOX_L_Z")),
             (*MODES_A, Mode("housing_x", 2060.0, 0.03, "housing", scale=0.6)),
             Excitation(mesh_um=MESH, pinion_n=PINION, polygon_mm={20: 0.01}, rail_um=0.8),
             seed=1606, tacho=("TACHO", 90)),
        concealment="it lies inside the 1630-2500 Hz band the mesh line smears over, between the known "
                    "1811 and 2310 Hz modes; the averaged spectrum shows no peak of its own",
        profile_text="traction run-up 190 -> 290 km/h"))

    # 7 -- wheelset flexibility ---------------------------------------------------------------------
    cases.append(Case(
        "b07_wheelset_flex", "A flexible wheelset (bending modes 338 / 381 / 591 Hz driven by the wheel-rail "
        "force, strong at the axle boxes) that the config takes as rigid; braking 290 -> 250 km/h.",
        "wheelset_flexibility", {}, {},
        Spec(_gear("A", 0.435), 10240.0, 8.0, _line(_ramp(290.0, 250.0, 8.0), -900.0),
             (Sensor("GB_Z", "gb_v"), Sensor("AXLEBOX_L_Z", "axlebox"), Sensor("AXLEBOX_R_Z", "axlebox")),
             MODES_A + WHEELSET_A,
             Excitation(mesh_um=MESH, pinion_n=PINION, polygon_mm={20: 0.01}, rail_um=1.2, wheelset_flexible=True),
             seed=1707, tacho=("TACHO", 60), speed=("SPEED", 10.0, 0.2, 0.1)),
        config_lists=("wheelset_bending_1", "wheelset_bending_2", "wheelset_bending_3"),
        concealment="broadband humps of the rail-driven response, below the mesh, pinion and polygon lines "
                    "of the averaged spectrum",
        profile_text="braking 290 -> 250 km/h"))

    # 8 -- gear (wheel-axle) eccentricity, second drivetrain ----------------------------------------
    cases.append(Case(
        "b08_gear_eccentricity_b", "An eccentric gear (wheel axle): mesh AM 0.12 / PM 0.08 rad at the axle "
        "rate, drivetrain 29/71; 240 km/h cruise.",
        "gear_eccentricity", {"shaft": "gear"}, {},
        Spec(_gear("B", 0.42), 25600.0, 6.0, _line([(-5, 240.0), (60, 240.0)], 800.0, wander=0.5),
             S_STD, MODES_B,
             Excitation(mesh_um=MESH, pinion_n=PINION, polygon_mm={22: 0.01}, rail_um=1.0,
                        eccentricity=(("gear", 0.12, 0.08),)),
             seed=1808, tacho=("TACHO", 80)),
        drivetrain="B",
        concealment="first sidebands ~20 dB under the mesh line at +-25 Hz, inside its speed-wander smear; "
                    "not among the averaged spectrum's largest peaks",
        profile_text="cruise 240 km/h"))

    # 9 -- a third mesh harmonic --------------------------------------------------------------------
    cases.append(Case(
        "b09_mesh_third_harmonic", "A third mesh harmonic (the config lists 1 and 2) in a 150 -> 230 km/h run-up.",
        "mesh_harmonics", {"harmonic": 3}, {"harmonic": 0},
        Spec(_gear("A", 0.45), 25600.0, 6.0, _line(_ramp(150.0, 230.0, 6.0), 1200.0),
             S_STD, MODES_A,
             Excitation(mesh_um={1: 1.0, 2: 0.35, 3: 0.12}, pinion_n=PINION, polygon_mm={20: 0.01}, rail_um=1.0),
             seed=1909, tacho=("TACHO", 90)),
        concealment="smeared over 3.6-5.5 kHz, above every mode, a broad low hump in the averaged spectrum",
        profile_text="traction run-up 150 -> 230 km/h"))

    # 10 -- torque ripple 6th harmonic next to pinion order 12 --------------------------------------
    cases.append(Case(
        "b10_torque_ripple_6", "Motor torque ripple at 6 x the electrical frequency (12.1 pinion orders, next "
        "to the known pinion order 12); the config has the 12th harmonic only; run-up 140 -> 220 km/h.",
        "motor_torque_ripple", {"harmonic": 6}, {"harmonic": 0},
        Spec(_gear("A", 0.44), 10240.0, 8.0, _line(_ramp(140.0, 220.0, 8.0), 1500.0),
             _named(("GBX_ACC_V", "GBX_ACC_L", "AXLEBOX_L_Z"), "g"), MODES_A,
             Excitation(mesh_um=MESH, pinion_n=PINION, polygon_mm={20: 0.01}, rail_um=0.8,
                        ripple={6: 0.015, 12: 0.025}),
             seed=2010, tacho=("AXLE_ENC", 60)),
        concealment="its line runs 1 % above the pinion-12 line and smears with it in the run-up",
        profile_text="traction run-up 140 -> 220 km/h"))

    # 11 -- torque-dependent mesh stiffness (two rig runs) ------------------------------------------
    cases.append(Case(
        "b11_torque_stiffness", "Two rig run-ups 2500 -> 3900 rpm at 500 and 1500 N*m; the mesh-coupled mode "
        "moves 1811 -> 1872 Hz with the mesh stiffness (909 -> 1243 kN/mm); the config takes the stiffness "
        "as constant.",
        "torque_dependent_stiffness", {"shift_pct": _shift_pct(MODES_A, 500.0, 1500.0)}, {"shift_pct": 1.2},
        Spec(_gear("A", 0.43), 12800.0, 8.0,
             _rig([(-5, 2500.0), (0.3, 2500.0), (7.7, 3900.0), (60, 3900.0)], 500.0),
             (Sensor("GB_Z", "gb_v"), Sensor("GB_Y", "gb_l", direction="+y")),
             RIG_A, Excitation(mesh_um=MESH, pinion_n=PINION, torque_dependent_stiffness=True),
             seed=2111, tacho=("TACHO", 60), torque=("TORQUE", 1280.0)),
        runs=(("recording_500nm.uff", 500.0), ("recording_1500nm.uff", 1500.0)),
        concealment="each run alone shows the mode within 2 % of the config's frequency; only the pair shows "
                    "the shift",
        profile_text="two rig run-ups 2500 -> 3900 rpm at 500 / 1500 N*m"))

    # 12 -- contact loss: a 24th-order polygon on rough rail ---------------------------------------
    cases.append(Case(
        "b12_contact_loss", "A 25 um 24th-order polygon (known) on rough rail, near the wheel-rail resonance: "
        "the contact force, through the Hertz law, drops to zero now and then (loss of contact) and gains "
        "harmonics at orders 48, 72; the config has a linear contact; braking 288 -> 250 km/h.",
        "contact_loss", {"polygon_order": 24}, {},
        Spec(_gear("A", 0.43), 10240.0, 8.0, _line(_ramp(288.0, 250.0, 8.0), -700.0),
             S_STD[:2], MODES_A,
             Excitation(mesh_um=MESH, pinion_n=PINION, polygon_mm={24: 0.025}, rail_um=3.0, contact="hertz"),
             seed=2212, tacho=("TACHO", 60), speed=("SPEED", 10.0, 0.2, 0.1)),
        concealment="the 2N line smears over 1420 -> 1230 Hz (its top edge under the known 1432 Hz mode), "
                    "3N is weak, both >= 15 dB under the polygon line and under the rough-rail broadband",
        profile_text="braking 288 -> 250 km/h"))

    # 13 -- control, second drivetrain, speed channel only ------------------------------------------
    cases.append(Case(
        "b13_control_cruise_b", "Control: drivetrain 29/71, 200 km/h cruise, speed from the train bus only "
        "(km/h, 20 Hz, 0.25 s late), accelerations in g, a known pinion eccentricity and flexible wheelset; "
        "nothing missing.",
        "none", {}, {},
        Spec(_gear("B", 0.42), 10240.0, 8.0, _line([(-5, 200.0), (60, 200.0)], 500.0, wander=0.3),
             _named(("ACC_GBX_Z", "ACC_GBX_Y", "ACC_AXB_Z"), "g"), MODES_B + WHEELSET_B,
             Excitation(mesh_um=MESH, pinion_n=PINION, polygon_mm={22: 0.01}, rail_um=1.0,
                        eccentricity=(("pinion", 0.05, 0.04),), wheelset_flexible=True),
             seed=2313, speed=("V_TRAIN", 20.0, 0.25, 0.5), adc_bits=24),
        drivetrain="B", concealment="nothing is missing", profile_text="cruise 200 km/h"))
    return tuple(cases)
