"""Operating profiles that drive the model: wheel speed and motor torque over time."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config import ModelConfig
from ..dsp.speed import SpeedReference
from ..errors import ParameterError
from ..recording import Channel, Recording
from ..units import conversion_factor

__all__ = ["QUASI_STATIC_TORQUE_HZ", "OperatingProfile"]

# the motor torque that drives the model from a torque-shaft channel: its part below this (traction
# control acts over seconds; the drivetrain's first torsional mode lies above 5 Hz)
QUASI_STATIC_TORQUE_HZ = 2.0

ProfileKind = Literal["traction-cruise-coast-braking", "constant", "run-up"]


@dataclass(frozen=True, slots=True, eq=False)
class OperatingProfile:
    """Wheel (axle) speed and motor torque over time.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Times in s, strictly increasing (relative to the recording's start).
    wheel_hz : ndarray, shape (n,)
        Axle rotation frequency in rev/s (>= 0).
    torque_nm : ndarray, shape (n,) or None
        Motor (pinion) torque in N*m; ``None``: derived at simulation time from the config's motor
        characteristic (constant torque / constant power) and the vehicle's running resistance.
    wheel_radius_m : float
        Rolling radius used to convert to vehicle speed and distance.
    """

    t: NDArray[np.float64]
    wheel_hz: NDArray[np.float64]
    torque_nm: NDArray[np.float64] | None
    wheel_radius_m: float
    _cum_revs: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        f = np.asarray(self.wheel_hz, dtype=np.float64)
        if t.ndim != 1 or t.shape != f.shape or t.size < 2:
            raise ParameterError(
                f"OperatingProfile: t and wheel_hz must be 1-D of equal length >= 2, got {t.shape} and {f.shape}"
            )
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ParameterError("OperatingProfile: t must be finite and strictly increasing")
        if not np.all(np.isfinite(f)) or np.any(f < 0):
            raise ParameterError(
                "OperatingProfile: wheel_hz must be finite and >= 0 (NaN speed samples must be "
                "repaired or cut before simulating)"
            )
        tq = None
        if self.torque_nm is not None:
            tq = np.broadcast_to(np.asarray(self.torque_nm, dtype=np.float64), t.shape).copy()
            if not np.all(np.isfinite(tq)):
                raise ParameterError("OperatingProfile: torque_nm holds NaN or inf")
            tq.flags.writeable = False
        if not (math.isfinite(self.wheel_radius_m) and 0.1 <= self.wheel_radius_m <= 2.0):
            raise ParameterError(
                f"OperatingProfile: wheel_radius_m={self.wheel_radius_m!r} must be between 0.1 and 2 m"
            )
        t.flags.writeable = False
        f.flags.writeable = False
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "wheel_hz", f)
        object.__setattr__(self, "torque_nm", tq)
        object.__setattr__(self, "wheel_radius_m", float(self.wheel_radius_m))
        object.__setattr__(
            self,
            "_cum_revs",
            np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))]),
        )

    # -- constructors --------------------------------------------------------------------------------
    @classmethod
    def from_speed(
        cls, speed: SpeedReference, *, torque: Channel | float | None = None,
        torque_lowpass_hz: float | None = QUASI_STATIC_TORQUE_HZ,
    ) -> OperatingProfile:
        """Profile from a measured speed reference and optionally a torque channel or a constant.

        A torque channel is low-pass filtered (zero-phase Butterworth, order 4) before it is sampled on
        the speed reference's time grid: at `torque_lowpass_hz` (default ``QUASI_STATIC_TORQUE_HZ``, its
        quasi-static part: above it a torque shaft measures the drivetrain's own torsional response,
        which the model computes, and the sensor's noise, which would shake the model's suspension
        modes), and never above 0.4 x the grid's sampling rate (sampling a noisy signal on a coarse
        grid aliases its noise into the input). ``None``: the grid's limit only.
        """
        if torque_lowpass_hz is not None and not torque_lowpass_hz > 0:
            raise ParameterError(f"{torque_lowpass_hz=} must be > 0")
        t = speed.t
        if torque is None:
            tq = None
        elif isinstance(torque, Channel):
            factor = conversion_factor(torque.unit, "N*m")
            vals = torque.values * factor
            good = np.isfinite(vals)
            if not good.any():
                raise ParameterError(f"torque channel {torque.name!r} holds no finite sample")
            tt = torque.time
            vals = np.interp(tt, tt[good], vals[good])  # gaps bridged before filtering
            grid_fs = (t.size - 1) / (t[-1] - t[0]) if t.size > 1 and t[-1] > t[0] else torque.fs
            cut = min(0.4 * grid_fs, torque_lowpass_hz if torque_lowpass_hz is not None else math.inf)
            # (a record shorter than two periods of the cut-off would only have its ends smeared)
            if cut < 0.45 * torque.fs and cut * (tt[-1] - tt[0]) >= 2.0:
                from scipy import signal

                sos = signal.butter(4, cut, fs=torque.fs, output="sos")
                vals = signal.sosfiltfilt(sos, vals, padlen=min(vals.size - 1, int(3 * torque.fs / cut)))
            tq = np.interp(t, tt, vals)
        else:
            tq = np.full(t.shape, float(torque))
        return cls(t, speed.wheel_hz, tq, speed.wheel_radius_m)

    @classmethod
    def synthetic(
        cls,
        *,
        duration_s: float,
        v_max_kmh: float = 300.0,
        kind: ProfileKind = "traction-cruise-coast-braking",
        torque_nm: float | None = None,
        wheel_radius_m: float = 0.43,
        v_start_kmh: float | None = None,
    ) -> OperatingProfile:
        """A synthetic line-test profile.

        ``"traction-cruise-coast-braking"``: 40 % traction from `v_start_kmh` (default v_max/3) to
        `v_max_kmh` (raised cosine), 30 % cruise, 10 % coasting (−2 % of v_max), 20 % braking back to
        the start speed. ``"constant"``: `v_max_kmh` throughout. ``"run-up"``: linear from
        `v_start_kmh` (default 0) to `v_max_kmh`. `torque_nm` None derives the motor torque from the
        motor characteristic at simulation time.
        """
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ParameterError(f"{duration_s=} must be > 0 s")
        if not (math.isfinite(v_max_kmh) and 0 < v_max_kmh <= 500):
            raise ParameterError(f"{v_max_kmh=} must be in (0, 500] km/h")
        kinds = ("traction-cruise-coast-braking", "constant", "run-up")
        if kind not in kinds:
            from ..errors import nearest

            raise ParameterError(f"{kind=} must be one of {kinds}{nearest(str(kind), kinds)}")
        n = max(2001, int(duration_s * 100) + 1)
        t = np.linspace(0.0, duration_s, n)
        if kind == "constant":
            v = np.full(n, v_max_kmh)
        elif kind == "run-up":
            v0 = 0.0 if v_start_kmh is None else v_start_kmh
            v = v0 + (v_max_kmh - v0) * t / duration_s
        else:
            v0 = v_max_kmh / 3 if v_start_kmh is None else v_start_kmh
            u = t / duration_s
            v = np.empty(n)
            ramp = lambda x: 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0, 1))  # noqa: E731
            v_coast = v_max_kmh * 0.98
            m1, m2, m3 = 0.4, 0.7, 0.8
            v = np.where(u < m1, v0 + (v_max_kmh - v0) * ramp(u / m1), v_max_kmh)
            v = np.where(
                (u >= m2) & (u < m3), v_max_kmh + (v_coast - v_max_kmh) * (u - m2) / (m3 - m2), v
            )
            v = np.where(u >= m3, v_coast + (v0 - v_coast) * ramp((u - m3) / (1 - m3)), v)
        if v_start_kmh is not None and not (0 <= v_start_kmh <= 500):
            raise ParameterError(f"{v_start_kmh=} must be in [0, 500] km/h")
        f = v / 3.6 / (2 * np.pi * wheel_radius_m)
        tq = None if torque_nm is None else np.full(n, float(torque_nm))
        return cls(t, f, tq, wheel_radius_m)

    @classmethod
    def from_recording(cls, rec: Recording, config: ModelConfig, *, speed: SpeedReference | None = None) -> OperatingProfile:
        """Profile from a recording's speed reference (tacho or speed channel) and torque channel.

        `speed`: the reference to use instead of ``vibkit.dsp.speed.speed_reference(rec, config)``.
        """
        if speed is None:
            speed = _speed_reference(rec, config)
        torque = None
        if config.channels.torque and config.channels.torque in rec:
            torque = rec.channel(config.channels.torque)
        return cls.from_speed(speed, torque=torque)

    # -- derived -------------------------------------------------------------------------------------
    @property
    def speed_kmh(self) -> NDArray[np.float64]:
        return self.wheel_hz * 2 * np.pi * self.wheel_radius_m * 3.6

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def wheel_hz_at(self, t: ArrayLike) -> NDArray[np.float64]:
        return np.interp(np.asarray(t, float), self.t, self.wheel_hz)

    def wheel_revs_at(self, t: ArrayLike) -> NDArray[np.float64]:
        """Axle revolutions since ``t[0]`` (exact integral of the piecewise-linear speed; constant
        speed extrapolation outside the profile)."""
        tq = np.asarray(t, float)
        cum = self._cum_revs
        i = np.clip(np.searchsorted(self.t, tq, side="right") - 1, 0, self.t.size - 2)
        dt = tq - self.t[i]
        slope = (self.wheel_hz[i + 1] - self.wheel_hz[i]) / (self.t[i + 1] - self.t[i])
        out = cum[i] + self.wheel_hz[i] * dt + 0.5 * slope * dt * dt
        before = tq < self.t[0]
        if before.any():
            out = np.where(before, (tq - self.t[0]) * self.wheel_hz[0], out)
        after = tq > self.t[-1]
        if after.any():
            out = np.where(after, cum[-1] + (tq - self.t[-1]) * self.wheel_hz[-1], out)
        return out

    def speed_reference(self) -> SpeedReference:
        return SpeedReference.from_profile(
            self.t, self.wheel_hz, wheel_radius_m=self.wheel_radius_m, source="given"
        )

    def __repr__(self) -> str:
        v = self.speed_kmh
        tq = (
            "from motor characteristic"
            if self.torque_nm is None
            else f"{self.torque_nm.min():.0f}-{self.torque_nm.max():.0f} N*m"
        )
        return f"OperatingProfile({self.t[0]:.2f}-{self.t[-1]:.2f} s, {v.min():.1f}-{v.max():.1f} km/h, torque {tq})"


def _speed_reference(rec: Recording, config: ModelConfig) -> SpeedReference:
    """Speed reference of `rec`: vibkit.dsp.speed.speed_reference when present, else a private one."""
    from ..dsp import speed as _speed

    fn = getattr(_speed, "speed_reference", None)
    if fn is not None:
        return fn(rec, config)
    return _fallback_speed_reference(rec, config)


def _fallback_speed_reference(rec: Recording, config: ModelConfig) -> SpeedReference:
    R = config.drivetrain.wheel_radius_m
    ch = config.channels
    if ch.speed and ch.speed in rec:
        s = rec.channel(ch.speed)
        v = s.values * conversion_factor(s.unit, "km/h") if s.unit not in ("", "1") else s.values
        good = np.isfinite(v)
        return SpeedReference.from_speed_kmh(
            s.time[good] - ch.speed_delay_s,
            np.clip(v[good], 0, None),
            wheel_radius_m=R,
            source="speed",
        )
    if ch.tacho and ch.tacho in rec:
        s = rec.channel(ch.tacho)
        x = s.values
        good = np.isfinite(x)
        lo, hi = np.percentile(x[good], [5, 95])
        if not hi > lo:
            raise ParameterError(
                f"tacho channel {s.name!r} is flat: no pulses to derive the speed from"
            )
        thr = 0.5 * (lo + hi)
        b = x > thr
        k = np.flatnonzero(~b[:-1] & b[1:])
        if k.size < 3:
            raise ParameterError(f"tacho channel {s.name!r} has fewer than 3 pulses")
        # sub-sample edge times by linear interpolation of the threshold crossing
        frac = (thr - x[k]) / (x[k + 1] - x[k])
        te = s.start_time + (k + frac) / s.fs
        f = 1.0 / np.diff(te) / ch.tacho_pulses_per_rev
        tm = 0.5 * (te[1:] + te[:-1])
        return SpeedReference.from_profile(tm, f, wheel_radius_m=R, source="tacho")
    raise ParameterError(
        f"recording has neither the speed channel {ch.speed!r} nor the tacho channel {ch.tacho!r} "
        "named in [channels]; cannot build the operating profile"
    )
