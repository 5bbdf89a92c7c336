"""Virtual test B: the physics, formulated in the frequency domain by modal superposition.

Independent of vibkit's model (nothing here is taken from vibkit.model or the first virtual test).
The chain, per recording:

1. Operating profile -> wheel angle theta_w(t) (integrated wheel rate), pinion angle
   theta_p = (Z_g / Z_p) theta_w, motor electrical angle theta_e = p theta_p / (1 - s), torque T(t),
   travelled distance x(t).
2. Excitation forces on three paths, synthesised in the time domain from the angles:
   * ``mesh``: dynamic mesh force k_m(T) * TE(t); TE = sum_h e_h(T) cos(h Z_g theta_w + ...),
     amplitude/phase modulated by an eccentric pinion or gear; plus the motor torque ripple
     dT = T sum_n c_n cos(n theta_e) carried into the line of action (dT / r_b times a torsional
     transmissibility);
   * ``pinion``: pinion-shaft lines (order 1 unbalance ~ f_p^2, order 12 slotting ~ torque);
   * ``contact``: wheel-rail force from the roughness r(t) = rail(x(t)) + sum_N a_N cos(N theta_w),
     through the moving-irregularity formula F = -r / (alpha_wheel + alpha_rail + 1/k_H) evaluated
     per frequency (FFT over the whole record; the formula is time-invariant, the speed dependence
     is in r(t)); with ``contact = "hertz"`` the linear force is mapped through the Hertz law
     P = P0 max(0, 1 + F / (1.5 P0))^1.5 (loss of contact clips at zero).
3. Structure: accelerance H_s,path(f) = sum_r -w^2 [R/(jw - l) + R*/(jw - l*)] + residual mass
   line, with complex residues R (complex participation per sensor and per path), modes of the
   housing, the mesh-coupled mode (frequency following the torque-dependent mesh stiffness), the
   wheelset bending modes (contact path, strong at the axle box), bench / suspension modes.
4. Sensor chain: sensitivity error, mounted resonance above the band, white + 1/f noise floor,
   causal elliptic anti-alias filter at the internal rate (2x), decimation, ADC quantisation,
   unit (m/s^2 or g).  Tacho: TTL pulses on the axle with tooth-spacing error and jitter; speed
   channel in km/h at a low rate, delayed and quantised; torque in N*m at a low rate.

Everything is generated over the record plus a pre-roll and a tail, so the circular FFT filtering
wraps only into parts that are cut away.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import signal

TWO_PI = 2.0 * math.pi
G0 = 9.80665
PRE_S = 1.0     # pre-roll (s) generated and discarded
POST_S = 0.5    # tail (s) generated and discarded
R_BASE_M = 0.104  # pinion base radius (m, module 6, 35 teeth, 18 deg helix)
P0_N = 70e3     # static wheel load (N)
M_UNSPRUNG = 950.0  # unsprung mass per contact (kg)
RIGID_WHEELSET_SHARE = 0.15  # participation of the wheelset modes left when the wheelset is rigid
T_REF = 1000.0  # torque the TE amplitudes are quoted at (N*m)


# ------------------------------------------------------------------------------------------------
# specification
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Gear:
    pinion_teeth: int
    gear_teeth: int
    wheel_radius_m: float
    pole_pairs: int = 2
    slip: float = 0.008

    @property
    def ratio(self) -> float:
        return self.gear_teeth / self.pinion_teeth


@dataclass(frozen=True)
class Mode:
    name: str
    freq_hz: float
    zeta: float
    kind: str  # "housing", "mesh", "wheelset", "bench", "suspension"
    mesh_share: float = 0.0  # share of the modal stiffness that is the mesh's
    scale: float = 1.0       # multiplies the participations of the kind's table


@dataclass(frozen=True)
class Sensor:
    name: str
    loc: str            # "gb_v", "gb_l", "axlebox"
    unit: str = "m/s^2"  # or "g"
    direction: str = "+z"


@dataclass(frozen=True)
class Profile:
    """Speed knots (t s, value) joined linearly then smoothed; value km/h (line) or pinion rpm (rig)."""

    kind: str  # "line" or "rig"
    knots: tuple[tuple[float, float], ...]
    torque_knots: tuple[tuple[float, float], ...]
    wander: float = 0.0  # rms of a slow random speed wander (same unit as the knots)


@dataclass(frozen=True)
class Excitation:
    mesh_um: dict = field(default_factory=dict)       # harmonic -> TE amplitude (um) at T_REF
    pinion_n: dict = field(default_factory=dict)      # pinion order -> force amplitude (N) (order 1 at 50 Hz)
    polygon_mm: dict = field(default_factory=dict)    # wheel order -> radial amplitude (mm)
    rail_um: float = 0.0                              # roughness: rms per third octave at 0.1 m (um); 0 = off
    contact: str = "linear"
    eccentricity: tuple = ()                          # ((shaft, am, pm), ...)
    ripple: dict = field(default_factory=dict)        # electrical harmonic -> fraction of the torque
    wheelset_flexible: bool = False
    torque_dependent_stiffness: bool = False


@dataclass(frozen=True)
class Spec:
    """Everything one recording is generated from."""

    gear: Gear
    fs: float
    duration_s: float
    profile: Profile
    sensors: tuple[Sensor, ...]
    modes: tuple[Mode, ...]
    exc: Excitation
    seed: int
    tacho: tuple[str, int] | None = None            # (name, pulses per wheel rev)
    speed: tuple[str, float, float, float] | None = None  # (name, fs, delay s, quantum km/h)
    torque: tuple[str, float] | None = None         # (name, fs)
    adc_bits: int = 16
    gains: dict = field(default_factory=dict)       # (mode name, path, sensor) -> complex; filled by build
    sens_err: dict = field(default_factory=dict)    # sensor -> sensitivity factor
    hidden_modes: tuple[str, ...] = ()              # modes switched off (counterfactual of a mode)

    def without(self, **exc_changes) -> Spec:
        return replace(self, exc=replace(self.exc, **exc_changes))


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------
def mesh_stiffness(torque_nm: float) -> float:
    """Mesh stiffness (N/m) through seed 003's points 909 / 1108 / 1243 kN/mm at 500 / 1000 / 1500 N*m."""
    t = np.array([500.0, 1000.0, 1500.0])
    k = np.array([909.28, 1108.22, 1242.83]) * 1e6
    c = np.polyfit(t, k, 2)
    tq = float(np.clip(abs(torque_nm), 200.0, 2000.0))
    return float(np.polyval(c, tq))


def hertz_constant(radius_m: float) -> float:
    """Contact constant G (m/N^(2/3)) of a conical tread (Zhai)."""
    return 4.57 * radius_m ** (-0.149) * 1e-8


def hertz_stiffness(radius_m: float, p0: float = P0_N) -> float:
    return 1.5 * p0 ** (1.0 / 3.0) / hertz_constant(radius_m)


def _rng(seed: int, *key: object) -> np.random.Generator:
    """A generator for one item (a tone, a mode...), independent of which other items exist."""
    return np.random.default_rng([seed, *(zlib.crc32(str(k).encode()) for k in key)])


def _phase(seed: int, *key: object) -> float:
    return float(_rng(seed, "phase", *key).uniform(0.0, TWO_PI))


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    if n < 2:
        return x
    k = np.hanning(n + 2)[1:-1]
    k /= k.sum()
    pad = np.concatenate([np.full(n, x[0]), x, np.full(n, x[-1])])
    return signal.fftconvolve(pad, k, mode="same")[n:-n]


def _lowpass_noise(rng: np.random.Generator, n: int, fs: float, fc: float) -> np.ndarray:
    w = rng.standard_normal(n)
    sos = signal.butter(2, fc / (fs / 2), output="sos")
    y = signal.sosfiltfilt(sos, w)
    return y / (np.std(y) + 1e-30)


def mode_frequency(mode: Mode, spec: Spec, torque_nm: float) -> float:
    """Natural frequency of `mode` in a run at `torque_nm` (mesh-coupled modes follow k_m(T))."""
    if spec.exc.torque_dependent_stiffness and mode.mesh_share > 0:
        ratio = mesh_stiffness(torque_nm) / mesh_stiffness(500.0)
        return mode.freq_hz * math.sqrt(1.0 + mode.mesh_share * (ratio - 1.0))
    return mode.freq_hz


# ------------------------------------------------------------------------------------------------
# kinematics
# ------------------------------------------------------------------------------------------------
@dataclass
class Kinematics:
    t: np.ndarray        # internal time axis (s), starts at -PRE_S
    fs: float            # internal rate
    f_w: np.ndarray      # wheel rate (Hz)
    theta_w: np.ndarray  # wheel angle (rad)
    theta_p: np.ndarray
    theta_e: np.ndarray
    torque: np.ndarray   # N*m
    x: np.ndarray        # distance (m) (line) or zeros (rig)
    v_kmh: np.ndarray


def kinematics(spec: Spec, rng: np.random.Generator) -> Kinematics:
    fs = 2.0 * spec.fs
    n = round((PRE_S + spec.duration_s + POST_S) * fs)
    t = np.arange(n) / fs - PRE_S
    kt, kv = np.array(spec.profile.knots).T
    val = np.interp(t, kt, kv)
    val = _smooth(val, int(0.6 * fs))
    if spec.profile.wander > 0:
        val = val + spec.profile.wander * _lowpass_noise(rng, n, fs, 0.4)
    g = spec.gear
    if spec.profile.kind == "line":
        v_kmh = val
        f_w = (v_kmh / 3.6) / (TWO_PI * g.wheel_radius_m)
    else:
        f_w = (val / 60.0) / g.ratio
        v_kmh = f_w * TWO_PI * g.wheel_radius_m * 3.6
    tt, tv = np.array(spec.profile.torque_knots).T
    torque = _smooth(np.interp(t, tt, tv), int(0.3 * fs))
    theta_w = TWO_PI * np.concatenate([[0.0], np.cumsum(0.5 * (f_w[1:] + f_w[:-1]) / fs)])
    theta_w += rng.uniform(0, TWO_PI)
    theta_p = g.ratio * theta_w
    theta_e = g.pole_pairs * theta_p / (1.0 - g.slip)
    x = (theta_w / TWO_PI) * TWO_PI * g.wheel_radius_m if spec.profile.kind == "line" else np.zeros(n)
    return Kinematics(t, fs, f_w, theta_w, theta_p, theta_e, torque, x, v_kmh)


# ------------------------------------------------------------------------------------------------
# forces
# ------------------------------------------------------------------------------------------------
def _band_ok(freq: np.ndarray, fs_int: float) -> np.ndarray:
    """Weight that fades a tone out before the internal Nyquist (no aliasing at synthesis)."""
    return np.clip((0.47 * fs_int - freq) / (0.05 * fs_int), 0.0, 1.0)


def mesh_force(spec: Spec, k: Kinematics) -> np.ndarray:
    g, e = spec.gear, spec.exc
    f = np.zeros_like(k.t)
    tq = np.abs(k.torque)
    km = np.array([mesh_stiffness(v) for v in np.linspace(tq.min(), tq.max(), 32)])
    km_t = np.interp(tq, np.linspace(tq.min(), tq.max(), 32), km) if tq.max() > tq.min() else np.full_like(tq, km[0])
    level = (0.35 + 0.65 * tq / T_REF)  # TE grows with load
    am = np.ones_like(k.t)
    pm = np.zeros_like(k.t)
    for shaft, a, p in e.eccentricity:
        th = k.theta_w if shaft == "gear" else k.theta_p
        ph = _phase(spec.seed, "ecc", shaft)
        am = am * (1.0 + a * np.cos(th + ph))
        pm = pm + p * np.sin(th + ph + 0.7)
    for h, um in sorted(e.mesh_um.items()):
        fh = h * g.gear_teeth * k.f_w
        ph = _phase(spec.seed, "mesh", h)
        f += km_t * um * 1e-6 * level * am * _band_ok(fh, k.fs) * np.cos(h * g.gear_teeth * k.theta_w + h * pm + ph)
    for n_h, frac in sorted(e.ripple.items()):
        fe = n_h * g.pole_pairs * g.ratio * k.f_w / (1.0 - g.slip)
        ph = _phase(spec.seed, "ripple", n_h)
        # torsional transmissibility of the rotor-pinion-gear chain into the mesh (above the
        # torsional resonance only the gear-side share of the inertia passes)
        f += 0.55 * frac * tq / R_BASE_M * _band_ok(fe, k.fs) * np.cos(n_h * k.theta_e + ph)
    return f


def pinion_force(spec: Spec, k: Kinematics) -> np.ndarray:
    g = spec.gear
    f = np.zeros_like(k.t)
    f_p = g.ratio * k.f_w
    for order, amp in sorted(spec.exc.pinion_n.items()):
        ph = _phase(spec.seed, "pinion", order)
        if abs(order - 1.0) < 1e-9:
            a = amp * (f_p / 50.0) ** 2  # unbalance
        else:
            a = amp * (0.4 + 0.6 * np.abs(k.torque) / T_REF)
        f += a * _band_ok(order * f_p, k.fs) * np.cos(order * k.theta_p + ph)
    return f


def rail_roughness(spec: Spec, k: Kinematics) -> np.ndarray:
    """Rail roughness (m) met at the contact: a spatial random profile sampled at x(t)."""
    if spec.exc.rail_um <= 0 or spec.profile.kind != "line":
        return np.zeros_like(k.t)
    v = np.gradient(k.x) * k.fs
    dx = max(float(v.min()), 5.0) / k.fs
    length = float(k.x[-1] - k.x[0]) + 2.0
    m = int(2 ** math.ceil(math.log2(length / dx)))
    kap = np.fft.rfftfreq(m, dx)  # cycles/m
    k0 = 10.0
    s0 = (spec.exc.rail_um * 1e-6) ** 2 / (0.23 * k0)
    psd = s0 * (np.maximum(kap, 0.5) / k0) ** -3.0
    psd[0] = 0.0
    rng = _rng(spec.seed, "rail")
    spec_c = (rng.standard_normal(kap.size) + 1j * rng.standard_normal(kap.size)) * np.sqrt(psd * m / (2 * dx))
    prof = np.fft.irfft(spec_c, m)
    xs = np.arange(m) * dx
    return np.interp(k.x - k.x[0], xs, prof)


def contact_receptances(spec: Spec, freq: np.ndarray) -> np.ndarray:
    """alpha_wheel + alpha_rail + alpha_contact (m/N) seen by the roughness at the contact."""
    w = TWO_PI * np.maximum(freq, 0.5)
    jw = 1j * w
    alpha_w = -1.0 / (M_UNSPRUNG * w ** 2)
    if spec.exc.wheelset_flexible:
        for m in spec.modes:
            if m.kind == "wheelset" and m.name not in spec.hidden_modes:
                wr = TWO_PI * m.freq_hz
                alpha_w = alpha_w + (1.0 / 4000.0) / (wr ** 2 - w ** 2 + 2j * m.zeta * wr * w)
    # rail: a mass on pad/ballast stiffness (P2 region) with a light high-frequency effective mass
    k_t, m_t, c_t = 1.1e8, 65.0, 2.0e5
    alpha_r = 1.0 / (k_t + c_t * jw - m_t * w ** 2)
    alpha_c = 1.0 / hertz_stiffness(spec.gear.wheel_radius_m)
    return alpha_w + alpha_r + alpha_c


def contact_force(spec: Spec, k: Kinematics) -> np.ndarray:
    e = spec.exc
    r = rail_roughness(spec, k)
    for order, mm in sorted(e.polygon_mm.items()):
        ph = _phase(spec.seed, "polygon", order)
        r = r + mm * 1e-3 * _band_ok(order * k.f_w, k.fs) * np.cos(order * k.theta_w + ph)
    if spec.profile.kind != "line" or not np.any(r):
        return np.zeros_like(k.t)
    n = r.size
    freq = np.fft.rfftfreq(n, 1.0 / k.fs)
    f_lin = np.fft.irfft(np.fft.rfft(r) * (-1.0 / contact_receptances(spec, freq)), n)
    if e.contact == "hertz":
        p = P0_N * np.maximum(0.0, 1.0 + f_lin / (1.5 * P0_N)) ** 1.5
        return p - P0_N
    return f_lin


# ------------------------------------------------------------------------------------------------
# structure
# ------------------------------------------------------------------------------------------------
PATHS = ("mesh", "pinion", "contact")

#: participation magnitude (1/kg) by mode kind, path and sensor location
_BASE = {
    "housing":    {"mesh": {"gb_v": 2.2e-3, "gb_l": 1.6e-3, "axlebox": 0.3e-3},
                   "pinion": {"gb_v": 1.6e-3, "gb_l": 2.0e-3, "axlebox": 0.2e-3},
                   "contact": {"gb_v": 0.06e-3, "gb_l": 0.04e-3, "axlebox": 0.15e-3}},
    "mesh":       {"mesh": {"gb_v": 2.6e-3, "gb_l": 1.8e-3, "axlebox": 0.4e-3},
                   "pinion": {"gb_v": 0.5e-3, "gb_l": 0.5e-3, "axlebox": 0.1e-3},
                   "contact": {"gb_v": 0.05e-3, "gb_l": 0.04e-3, "axlebox": 0.1e-3}},
    "wheelset":   {"mesh": {"gb_v": 0.06e-3, "gb_l": 0.05e-3, "axlebox": 0.15e-3},
                   "pinion": {"gb_v": 0.02e-3, "gb_l": 0.02e-3, "axlebox": 0.03e-3},
                   "contact": {"gb_v": 0.06e-3, "gb_l": 0.05e-3, "axlebox": 0.25e-3}},
    "bench":      {"mesh": {"gb_v": 0.6e-3, "gb_l": 0.8e-3, "axlebox": 0.3e-3},
                   "pinion": {"gb_v": 2.5e-3, "gb_l": 3.5e-3, "axlebox": 0.5e-3},
                   "contact": {"gb_v": 0.5e-3, "gb_l": 0.5e-3, "axlebox": 0.5e-3}},
    "suspension": {"mesh": {"gb_v": 0.3e-3, "gb_l": 0.3e-3, "axlebox": 0.2e-3},
                   "pinion": {"gb_v": 0.8e-3, "gb_l": 0.8e-3, "axlebox": 0.3e-3},
                   "contact": {"gb_v": 0.15e-3, "gb_l": 0.1e-3, "axlebox": 0.3e-3}},
}
#: residual (mass-line) accelerance (1/kg) by path and location
_RESIDUAL = {"mesh": {"gb_v": 1.2e-4, "gb_l": 0.8e-4, "axlebox": 0.2e-4},
             "pinion": {"gb_v": 1.0e-4, "gb_l": 1.2e-4, "axlebox": 0.1e-4},
             "contact": {"gb_v": 0.2e-4, "gb_l": 0.15e-4, "axlebox": 1.0 / M_UNSPRUNG}}


def draw_gains(spec: Spec) -> dict:
    """Complex participations (residues) per (mode, path, sensor): the base table times a random
    factor 0.6-1.4 and a phase within +-0.5 rad (complex, non-proportional damping)."""
    gains = {}
    for m in spec.modes:
        rng = _rng(spec.seed, "mode", m.name)
        for path in PATHS:
            for s in spec.sensors:
                mag = m.scale * _BASE[m.kind][path][s.loc] * rng.uniform(0.6, 1.4)
                gains[(m.name, path, s.name)] = mag * np.exp(1j * rng.uniform(-0.5, 0.5)) * rng.choice([-1.0, 1.0])
    return gains


def accelerance(spec: Spec, path: str, sensor: Sensor, freq: np.ndarray, torque_nm: float) -> np.ndarray:
    w = TWO_PI * freq
    jw = 1j * w
    h = np.full(freq.shape, _RESIDUAL[path][sensor.loc], dtype=complex)
    for m in spec.modes:
        if m.name in spec.hidden_modes:
            continue
        gain = spec.gains[(m.name, path, sensor.name)]
        if m.kind == "wheelset" and not spec.exc.wheelset_flexible:
            # a rigid wheelset: the modes stay as modes of the axle-box / bogie structure, weakly
            # excited; a flexible one bends under the wheel-rail force (and feeds the contact receptance)
            gain = gain * RIGID_WHEELSET_SHARE
        wr = TWO_PI * mode_frequency(m, spec, torque_nm)
        wd = wr * math.sqrt(1 - m.zeta ** 2)
        lam = -m.zeta * wr + 1j * wd
        res = gain / (2j * wd)
        h += -(w ** 2) * (res / (jw - lam) + np.conj(res) / (jw - np.conj(lam)))
    return h


def mount_response(freq: np.ndarray, f_mount: float, q: float = 25.0) -> np.ndarray:
    """Accelerometer mounted resonance (base-excited 1-dof, flat below)."""
    r = freq / f_mount
    return 1.0 / (1.0 - r ** 2 + 1j * r / q)


# ------------------------------------------------------------------------------------------------
# the recording
# ------------------------------------------------------------------------------------------------
@dataclass
class Signals:
    fs: float
    accel: dict          # sensor name -> (values in the sensor's unit, float32)
    tacho: np.ndarray | None
    speed: np.ndarray | None
    torque: np.ndarray | None
    wheel_hz: np.ndarray  # at the output rate, over the record (for tests)
    torque_mean: float


def _range(peak: float) -> float:
    for r in (1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000):
        if peak * 1.3 <= r:
            return float(r)
    return 10000.0


def synthesise(spec: Spec) -> Signals:
    rng_noise = _rng(spec.seed, "noise")
    rng_tacho = _rng(spec.seed, "tacho")
    if not spec.gains:
        spec = replace(spec, gains=draw_gains(spec))
    if not spec.sens_err:
        spec = replace(spec, sens_err={s.name: float(_rng(spec.seed, "sens", s.name).uniform(0.9, 1.1)) for s in spec.sensors})
    k = kinematics(spec, _rng(spec.seed, "profile"))
    forces = {"mesh": mesh_force(spec, k), "pinion": pinion_force(spec, k), "contact": contact_force(spec, k)}
    n = k.t.size
    freq = np.fft.rfftfreq(n, 1.0 / k.fs)
    spectra = {p: np.fft.rfft(f) for p, f in forces.items()}
    keep = (k.t >= 0.0) & (k.t < spec.duration_s)
    i0 = int(np.argmax(keep))
    n_out = round(spec.duration_s * spec.fs)
    torque_mean = float(np.mean(np.abs(k.torque[keep])))
    f_mount = 0.85 * k.fs / 2.0
    aa = signal.ellip(8, 0.1, 90, 0.45 * spec.fs / (k.fs / 2.0), output="sos")
    accel = {}
    for s in spec.sensors:
        y = np.zeros(freq.size, dtype=complex)
        for p in PATHS:
            if not np.any(forces[p]):
                continue
            y += spectra[p] * accelerance(spec, p, s, freq, torque_mean)
        y *= mount_response(freq, f_mount * _rng(spec.seed, "mount", s.name).uniform(0.95, 1.05)) * spec.sens_err[s.name]
        a = np.fft.irfft(y, n)
        # noise floor: white (sensor + amplifier) plus a 1/f part
        white = 0.004 * math.sqrt(k.fs / 2.0) * rng_noise.standard_normal(n)
        pink = _lowpass_noise(rng_noise, n, k.fs, 15.0) * 0.01
        a = a + white + pink
        a = signal.sosfilt(aa, a)
        a = a[i0: i0 + 2 * n_out: 2]
        if s.unit == "g":
            a = a / G0
        rng_ = _range(float(np.max(np.abs(a))))
        lsb = 2.0 * rng_ / 2 ** spec.adc_bits
        accel[s.name] = (np.round(a / lsb) * lsb).astype(np.float32)
    tacho = None
    if spec.tacho:
        _, ppr = spec.tacho
        pitch_err = rng_tacho.normal(0.0, 0.002, ppr)  # tooth-spacing error (fraction of a pitch)
        u = k.theta_w * ppr / TWO_PI
        tooth = np.floor(u).astype(np.int64) % ppr
        u = u + pitch_err[tooth] + rng_tacho.normal(0.0, 0.002, n)
        phase = np.sin(TWO_PI * u)
        v = 5.0 / (1.0 + np.exp(-np.clip(6.0 * phase, -50, 50)))  # TTL with finite edges
        v = v[i0: i0 + 2 * n_out: 2] + rng_tacho.normal(0.0, 0.01, n_out)
        tacho = (np.round(v / (10.0 / 4096)) * (10.0 / 4096)).astype(np.float32)
    speed = None
    if spec.speed:
        _, fs_v, delay, quantum = spec.speed
        tv = np.arange(round(spec.duration_s * fs_v)) / fs_v
        sv = np.interp(tv - delay, k.t, k.v_kmh) + rng_tacho.normal(0.0, 0.05, tv.size)
        speed = (np.round(sv / quantum) * quantum).astype(np.float32)
    torque = None
    if spec.torque:
        _, fs_t = spec.torque
        tt = np.arange(round(spec.duration_s * fs_t)) / fs_t
        torque = (np.interp(tt, k.t, k.torque) + rng_tacho.normal(0.0, 3.0, tt.size)).astype(np.float32)
    wheel_hz = k.f_w[i0: i0 + 2 * n_out: 2].copy()
    return Signals(spec.fs, accel, tacho, speed, torque, wheel_hz, torque_mean)
