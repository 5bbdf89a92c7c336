"""Public analytic signal generators for tests, notebooks and benchmarks.

Every generator returns signals whose analysis has a closed-form answer (a sine's amplitude, an
order-locked tone's order, AM sidebands of A*m/2), so tests compare with analytic truth.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .dsp.speed import SpeedReference
from .recording import Channel

__all__ = ["LinearRunup", "am_fm_mesh", "order_locked", "perturb_analysis", "runup_profile", "sine_channel",
           "speed_channel", "tacho_channel", "write_runup_mcap"]


def sine_channel(amplitude: float, freq_hz: float, *, fs: float = 10_000.0, duration_s: float = 10.0,
                 phase_rad: float = 0.0, unit: str = "m/s^2", name: str = "SINE",
                 role: str = "acceleration", noise_rms: float = 0.0, seed: int = 0) -> Channel:
    """A * sin(2 pi f t + phase), optional white noise of RMS `noise_rms`."""
    t = np.arange(round(duration_s * fs)) / fs
    x = amplitude * np.sin(2 * np.pi * freq_hz * t + phase_rad)
    if noise_rms:
        x = x + np.random.default_rng(seed).normal(0.0, noise_rms, t.size)
    return Channel(name, x, fs, unit, role)  # type: ignore[arg-type]


def runup_profile(v0_kmh: float, v1_kmh: float, duration_s: float, *, wheel_radius_m: float = 0.43,
                  shape: str = "smooth", n: int = 2001) -> SpeedReference:
    """A speed profile from `v0_kmh` to `v1_kmh`: ``"linear"`` or ``"smooth"`` (raised cosine)."""
    t = np.linspace(0.0, duration_s, n)
    u = t / duration_s
    w = u if shape == "linear" else 0.5 - 0.5 * np.cos(np.pi * u)
    v = v0_kmh + (v1_kmh - v0_kmh) * w
    return SpeedReference.from_speed_kmh(t, v, wheel_radius_m=wheel_radius_m, source="given")


def order_locked(speed: SpeedReference, orders: dict[float, float], *, fs: float = 10_000.0,
                 phases: dict[float, float] | None = None, noise_rms: float = 0.0, seed: int = 0,
                 name: str = "ACC", unit: str = "m/s^2") -> tuple[Channel, NDArray[np.float64]]:
    """Sum of components ``A_k sin(2 pi k theta(t))`` locked to wheel order k (any real k).

    Returns the channel and the wheel angle theta(t) in revolutions at each sample.
    """
    t = np.arange(speed.t_start, speed.t_end, 1.0 / fs)
    theta = speed.wheel_revs_at(t)
    x = np.zeros_like(t)
    for k, a in orders.items():
        x += a * np.sin(2 * np.pi * k * theta + (phases or {}).get(k, 0.0))
    if noise_rms:
        x += np.random.default_rng(seed).normal(0.0, noise_rms, t.size)
    return Channel(name, x, fs, unit, "acceleration", start_time=speed.t_start), theta


def am_fm_mesh(amplitude: float, mesh_hz: float, *, mod_hz: float, am_index: float = 0.0,
               fm_index: float = 0.0, fs: float = 20_000.0, duration_s: float = 10.0,
               noise_rms: float = 0.0, seed: int = 0) -> Channel:
    """A (1 + m cos 2 pi fs_mod t) cos(2 pi f_m t + beta sin 2 pi fs_mod t).

    AM sidebands are A*m/2 at f_m +- f_mod; FM sidebands are A*J_k(beta) at f_m +- k f_mod.
    """
    t = np.arange(round(duration_s * fs)) / fs
    env = amplitude * (1 + am_index * np.cos(2 * np.pi * mod_hz * t))
    x = env * np.cos(2 * np.pi * mesh_hz * t + fm_index * np.sin(2 * np.pi * mod_hz * t))
    if noise_rms:
        x = x + np.random.default_rng(seed).normal(0.0, noise_rms, t.size)
    return Channel("MESH", x, fs, "m/s^2", "acceleration")


def tacho_channel(speed: SpeedReference, *, pulses_per_rev: int, fs: float = 20_000.0, shaft_order: float = 1.0,
                  missing_fraction: float = 0.0, extra_fraction: float = 0.0, jitter_s: float = 0.0,
                  duty: float = 0.5, high: float = 5.0, low: float = 0.0, noise_rms: float = 0.0,
                  rise_samples: float = 2.0, seed: int = 0, name: str = "TACHO") -> tuple[Channel, NDArray[np.float64]]:
    """A tacho pulse train (trapezoidal pulses) for `speed`, with missing/extra pulses and jitter.

    Pulse n rises at the time the shaft of `shaft_order` has turned n / `pulses_per_rev`
    revolutions (plus Gaussian jitter of `jitter_s`); a fraction `missing_fraction` of pulses is
    left out and `extra_fraction` spurious pulses are added at random times between pulses.
    Returns the channel (unit ``V``, role ``tacho``) and the true rising times of the pulses kept.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(speed.t_start, speed.t_end, 1.0 / fs)
    revs_end = float(speed.wheel_revs_at(speed.t_end)) * shaft_order
    n_p = int(np.floor(revs_end * pulses_per_rev))
    # invert the angle on a fine grid
    tg = np.linspace(speed.t_start, speed.t_end, max(10_000, 20 * n_p))
    rg = speed.wheel_revs_at(tg) * shaft_order * pulses_per_rev
    tp = np.interp(np.arange(1, n_p), rg, tg)
    period = np.diff(np.concatenate([[speed.t_start], tp]))
    tp = tp + rng.normal(0.0, jitter_s, tp.size) if jitter_s else tp
    keep = rng.random(tp.size) >= missing_fraction
    true_t = tp[keep]
    per = period[keep]
    n_extra = round(extra_fraction * tp.size)
    j = rng.integers(0, true_t.size - 1, n_extra) if n_extra else np.zeros(0, int)
    extra_t = true_t[j] + rng.uniform(duty + 0.1, 0.9, n_extra) * (true_t[j + 1] - true_t[j]) if n_extra else np.zeros(0)
    rises = np.concatenate([true_t, extra_t])
    widths = np.concatenate([per * duty, per[j] * 0.1]) if n_extra else per * duty
    order = np.argsort(rises)
    rises, widths = rises[order], widths[order]
    # trapezoidal pulses: level(t) = clip((t - rise)/tr, 0, 1) for the latest rise, falling after width
    tr = rise_samples / fs
    idx = np.searchsorted(rises, t, side="right") - 1
    valid = idx >= 0
    since = np.where(valid, t - rises[np.maximum(idx, 0)], np.inf)
    w = widths[np.maximum(idx, 0)]
    up = np.clip(since / tr, 0.0, 1.0)
    down = np.clip((w + tr - since) / tr, 0.0, 1.0)
    level = np.where(valid, np.minimum(up, down), 0.0)
    x = low + (high - low) * level
    if noise_rms:
        x = x + rng.normal(0.0, noise_rms, x.size)
    # the 50 % crossing of a rise lies half a rise time after its start
    return Channel(name, x, fs, "V", "tacho", start_time=speed.t_start), np.sort(true_t) + 0.5 * tr


def speed_channel(speed: SpeedReference, *, fs: float = 10.0, step_kmh: float = 1.0, delay_s: float = 0.0,
                  unit: str = "km/h", name: str = "SPEED") -> Channel:
    """A GPS/train-bus-like speed channel: sampled at `fs`, quantised to `step_kmh`, lagging by `delay_s`.

    Sample i (time t_i) reads the true speed at t_i - delay_s, rounded to the step.
    """
    t = np.arange(speed.t_start + delay_s, speed.t_end, 1.0 / fs)
    v = speed.speed_kmh_at(t - delay_s)
    if step_kmh:
        v = np.round(v / step_kmh) * step_kmh
    if unit != "km/h":
        from .units import conversion_factor

        v = v * conversion_factor("km/h", unit)
    return Channel(name, v, fs, unit, "speed", start_time=speed.t_start + delay_s)


class LinearRunup:
    """A run-up of constant acceleration whose wheel angle is known in closed form, for records of hours.

    ``f(t) = f0 + a t`` (rev/s) and ``theta(t) = f0 t + a t^2 / 2`` (rev); the generators below write
    a channel block by block (`block` samples at a time, float64 only within a block), so a 3 h record
    at 10 kHz costs its own bytes (uint8 tacho, float32 vibration) and nothing more.

    Parameters
    ----------
    v0_kmh, v1_kmh : float
        Speeds at t = 0 and t = `duration_s`.
    duration_s : float
    wheel_radius_m : float
    """

    def __init__(self, v0_kmh: float, v1_kmh: float, duration_s: float, *, wheel_radius_m: float = 0.43) -> None:
        self.duration_s = float(duration_s)
        self.wheel_radius_m = float(wheel_radius_m)
        self.f0 = v0_kmh / 3.6 / (2 * np.pi * wheel_radius_m)
        self.f1 = v1_kmh / 3.6 / (2 * np.pi * wheel_radius_m)
        self.accel = (self.f1 - self.f0) / self.duration_s

    def wheel_hz_at(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.f0 + self.accel * np.asarray(t, np.float64)

    def revs_at(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        t = np.asarray(t, np.float64)
        return self.f0 * t + 0.5 * self.accel * t * t

    def speed(self, n: int = 2001) -> SpeedReference:
        t = np.linspace(0.0, self.duration_s, n)
        return SpeedReference.from_profile(t, self.wheel_hz_at(t), wheel_radius_m=self.wheel_radius_m)

    def _fill(self, fs: float, dtype: type, block: int, fn) -> NDArray:  # type: ignore[no-untyped-def]
        n = round(self.duration_s * fs)
        out = np.empty(n, dtype)
        for s in range(0, n, block):
            t = np.arange(s, min(n, s + block), dtype=np.float64) / fs
            out[s:s + t.size] = fn(t)
        return out

    def tacho(self, *, pulses_per_rev: int, fs: float = 10_000.0, block: int = 1 << 20,
              name: str = "TACHO") -> Channel:
        """A sample-quantised square-wave tacho (0/1 counts as uint8, scaled to 0/5 V, duty 0.5):
        the pulse train of a digital input, whose edges fall on the sample grid."""
        def level(t: NDArray[np.float64]) -> NDArray:
            return (np.mod(self.revs_at(t) * pulses_per_rev, 1.0) < 0.5).astype(np.uint8)
        return Channel(name, self._fill(fs, np.uint8, block, level), fs, "V", "tacho", scale=5.0,
                       metadata={"pulses_per_rev": int(pulses_per_rev)})

    def speed_channel(self, *, fs: float = 10.0, step_kmh: float = 0.0, delay_s: float = 0.0,
                      block: int = 1 << 20, name: str = "SPEED") -> Channel:
        """Vehicle speed in km/h as a train bus or GPS gives it: sampled at `fs`, rounded to steps of
        `step_kmh` (0: not rounded) and lagging the wheel by `delay_s` (the sample at t holds the
        speed at t - delay_s, the speed at 0 before that)."""
        kmh_per_hz = 2 * np.pi * self.wheel_radius_m * 3.6

        def v(t: NDArray[np.float64]) -> NDArray:
            kmh = self.wheel_hz_at(np.maximum(t - delay_s, 0.0)) * kmh_per_hz
            return np.round(kmh / step_kmh) * step_kmh if step_kmh > 0 else kmh
        return Channel(name, self._fill(fs, np.float64, block, v), fs, "km/h", "speed")

    def order_locked(self, orders: dict[float, float], *, fs: float = 2048.0, block: int = 1 << 20,
                     name: str = "ACC", unit: str = "m/s^2", role: str = "acceleration") -> Channel:
        """``sum A_k sin(2 pi k theta(t))`` as float32, written block by block."""
        def x(t: NDArray[np.float64]) -> NDArray:
            th = self.revs_at(t)
            return sum(a * np.sin(2 * np.pi * np.mod(k * th, 1.0)) for k, a in orders.items())
        return Channel(name, self._fill(fs, np.float32, block, x), fs, unit, role)  # type: ignore[arg-type]


def write_runup_mcap(path, *, minutes: float, fs: float = 10_000.0, channels=("GB_Z", "GB_Y", "AB_Z"),
                     v0_kmh: float = 100.0, v1_kmh: float = 250.0, seed: int = 0, noise_rms: float = 0.2,
                     phase_step: float = 1.0, metadata=None) -> None:
    """A linear run-up written to MCAP one second at a time (never the whole record in memory).

    A 90 pulse/rev axle tacho (uint8, 5 V) and, per acceleration channel k, wheel order 20 (amplitude 1)
    plus the mesh order 85 (amplitude 0.5, phase ``k * phase_step``) plus Gaussian noise of `noise_rms`;
    the channel's direction is its name's last letter. For the batch benchmarks' campaigns.
    """
    from .io.store import McapRecordingWriter

    run = LinearRunup(v0_kmh, v1_kmh, minutes * 60.0)
    rng = np.random.default_rng(seed)
    names = tuple(channels)
    with McapRecordingWriter(path, metadata=dict(metadata or {})) as w:
        w.add_channel("TACHO", fs=fs, unit="V", role="tacho", dtype="uint8", scale=5.0,
                      metadata={"pulses_per_rev": 90})
        for n in names:
            w.add_channel(n, fs=fs, unit="m/s^2", role="acceleration", direction=n[-1].lower())
        for s in range(round(minutes * 60)):
            t = s + np.arange(round(fs)) / fs
            th = run.revs_at(t)
            w.write_block("TACHO", (np.mod(th * 90, 1.0) < 0.5).astype(np.uint8))
            for k, n in enumerate(names):
                x = (np.sin(2 * np.pi * 20 * th) + 0.5 * np.sin(2 * np.pi * 85 * th + k * phase_step)
                     + rng.normal(0, noise_rms, t.size))
                w.write_block(n, x.astype(np.float32))


def perturb_analysis(config, recordings, rng: np.random.Generator):
    """(config, recordings) as an analyst who is off would have them: one random draw of issue 14's perturbations.

    Independently per mode and channel: each participation x 10^(U(-10, 10)/20) (+-10 dB; one the config
    leaves out starts from the model's default, so a zero stays zero), damping ratio x 2^U(-1, 1), mode
    frequency x (1 + U(-3, 3) %); every response channel's sensitivity x 2^U(-1, 1) (applied to the
    recordings' scale, so the samples are untouched); the wheel radius x (1 + U(-0.5, 0.5) %). The diagnosis
    must give the same first finding on (nearly) every draw (docs/diagnose.md section 8c).
    """
    import dataclasses

    from .compare.terms import default_participation

    modes = []
    for m in config.modes:
        part = {ch: float(m.participation.get(ch, default_participation(config, ch))) * 10 ** (rng.uniform(-10, 10) / 20)
                for ch in config.channels.response}
        modes.append(dataclasses.replace(m, freq_hz=m.freq_hz * (1 + rng.uniform(-0.03, 0.03)),
                                         damping_ratio=min(0.5, m.damping_ratio * 2 ** rng.uniform(-1, 1)),
                                         participation=part))
    dt = dataclasses.replace(config.drivetrain,
                             wheel_radius_m=config.drivetrain.wheel_radius_m * (1 + rng.uniform(-0.005, 0.005)))
    cfg = config.replace(modes=tuple(modes), drivetrain=dt)
    gains = {ch: 2 ** rng.uniform(-1, 1) for ch in config.channels.response}
    recs = [r.with_channels([c.replace(scale=c.scale * gains[c.name]) if c.name in gains else c for c in r])
            for r in recordings]
    return cfg, recs
