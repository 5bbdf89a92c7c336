"""The one in-memory form of a recording, measured or simulated.

A :class:`Recording` is a tuple of :class:`Channel` plus metadata. Channels keep the samples in the
dtype the source stored them in (int16 counts from an eDAQ or RPC III file stay int16, with their
``scale`` and ``offset``); :attr:`Channel.values` gives engineering values. Channels of one
recording may have different sample rates and start times.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal, get_args

import numpy as np
from numpy.typing import NDArray

from .errors import ParameterError, nearest

__all__ = ["ROLES", "Channel", "Recording", "Role"]

Role = Literal["acceleration", "velocity", "strain", "stress", "tacho", "speed", "torque", "other"]
ROLES: tuple[str, ...] = get_args(Role)


def _frozen_mapping(m: Mapping[str, object] | None) -> Mapping[str, object]:
    return MappingProxyType(dict(m or {}))


@dataclass(frozen=True, slots=True, eq=False)
class Channel:
    """One sampled signal.

    Parameters
    ----------
    name : str
        Channel name as the user labelled it (``"GB_Z"``).
    data : ndarray, shape (n,)
        Samples as stored by the source (float32, float64, or integer counts). Read-only.
    fs : float
        Sample rate in Hz.
    unit : str
        Unit of the engineering value (canonical spelling of :mod:`vibkit.units`, or verbatim).
    role : Role
        What the channel measures for vibkit's pipelines.
    start_time : float
        Time of the first sample in s, relative to the recording's start.
    scale, offset : float
        Engineering value = ``data * scale + offset`` (integer sources keep their counts).
    first_sample : int
        Index of the first sample in the source's sample count (continuity is tracked by index).
    location, direction : str
        Sensor position (``"gearbox housing, motor side"``) and axis (``"x"``, ``"+z"``, ...).
    calibration : Mapping
        Sensor calibration facts (``sensitivity_mV_per_g``, ``sensor``, ``serial``...).
    metadata : Mapping
        Source tags kept verbatim (``somat:*``, ``DESC.CHAN_n``...).
    """

    name: str
    data: NDArray
    fs: float
    unit: str
    role: Role = "other"
    start_time: float = 0.0
    scale: float = 1.0
    offset: float = 0.0
    first_sample: int = 0
    location: str = ""
    direction: str = ""
    calibration: Mapping[str, object] = field(default_factory=dict)
    metadata: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError(f"channel name {self.name!r} must be a non-empty string")
        data = np.asarray(self.data)
        if data.ndim != 1:
            raise ParameterError(f"channel {self.name!r}: data must be 1-D, got shape {data.shape}")
        if data.dtype.kind not in "iuf":
            raise ParameterError(f"channel {self.name!r}: data dtype {data.dtype} is not integer or float")
        if data.flags.writeable:
            data = data.view()
            data.flags.writeable = False
        fs = float(self.fs)
        if not (math.isfinite(fs) and fs > 0):
            raise ParameterError(f"channel {self.name!r}: fs={self.fs!r} must be a finite number > 0")
        if self.role not in ROLES:
            raise ParameterError(f"channel {self.name!r}: role={self.role!r} is not one of {ROLES}{nearest(str(self.role), ROLES)}")
        if not (math.isfinite(self.scale) and self.scale != 0):
            raise ParameterError(f"channel {self.name!r}: scale={self.scale!r} must be finite and non-zero")
        object.__setattr__(self, "data", data)
        object.__setattr__(self, "fs", fs)
        object.__setattr__(self, "start_time", float(self.start_time))
        object.__setattr__(self, "scale", float(self.scale))
        object.__setattr__(self, "offset", float(self.offset))
        object.__setattr__(self, "first_sample", int(self.first_sample))
        object.__setattr__(self, "calibration", _frozen_mapping(self.calibration))
        object.__setattr__(self, "metadata", _frozen_mapping(self.metadata))

    # -- derived -------------------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        return int(self.data.shape[0])

    @property
    def duration(self) -> float:
        """Length in s (n_samples / fs)."""
        return self.n_samples / self.fs

    @property
    def dt(self) -> float:
        return 1.0 / self.fs

    @property
    def is_scaled(self) -> bool:
        return self.scale != 1.0 or self.offset != 0.0

    @property
    def values(self) -> NDArray[np.float64]:
        """Engineering values ``data * scale + offset`` as float64 (a new array)."""
        out = self.data.astype(np.float64)
        if self.is_scaled:
            out *= self.scale
            out += self.offset
        return out

    def values_as(self, dtype: type = np.float64) -> NDArray:
        """Engineering values in `dtype` (float32 saves memory on long records)."""
        if not self.is_scaled and self.data.dtype == np.dtype(dtype):
            return self.data
        out = self.data.astype(dtype)
        if self.is_scaled:
            out *= dtype(self.scale)
            out += dtype(self.offset)
        return out

    @property
    def time(self) -> NDArray[np.float64]:
        """Sample times in s relative to the recording's start."""
        return self.start_time + np.arange(self.n_samples) / self.fs

    @property
    def end_time(self) -> float:
        return self.start_time + self.duration

    def replace(self, **changes: object) -> Channel:
        """A copy with some fields changed (``data``, ``unit``...)."""
        return dataclasses.replace(self, **changes)

    def with_values(self, values: NDArray, *, unit: str | None = None, **changes: object) -> Channel:
        """A copy holding engineering `values` (float) with scale 1 and offset 0."""
        return dataclasses.replace(
            self, data=np.asarray(values), scale=1.0, offset=0.0,
            unit=self.unit if unit is None else unit, **changes,
        )

    def slice_time(self, t0: float | None = None, t1: float | None = None) -> Channel:
        """Samples with ``t0 <= t < t1`` (times relative to the recording's start)."""
        i0 = 0 if t0 is None else max(0, math.ceil((t0 - self.start_time) * self.fs - 1e-9))
        i1 = self.n_samples if t1 is None else min(self.n_samples, math.ceil((t1 - self.start_time) * self.fs - 1e-9))
        i1 = max(i0, i1)
        return dataclasses.replace(
            self, data=self.data[i0:i1], start_time=self.start_time + i0 / self.fs,
            first_sample=self.first_sample + i0,
        )

    def identical(self, other: Channel) -> bool:
        """True when samples (dtype included) and every metadata field are equal."""
        if not isinstance(other, Channel):
            return False
        for f in dataclasses.fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if f.name == "data":
                if a.dtype != b.dtype or a.shape != b.shape or not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                    return False
            elif isinstance(a, Mapping):
                if dict(a) != dict(b):
                    return False
            elif a != b:
                return False
        return True

    def __repr__(self) -> str:
        return (f"Channel({self.name!r}, n={self.n_samples}, fs={self.fs:g} Hz, unit={self.unit!r}, "
                f"role={self.role!r}, dtype={self.data.dtype})")


@dataclass(frozen=True, slots=True, eq=False)
class Recording:
    """Channels of one test run with the run's metadata.

    ``metadata`` holds string facts: ``source_file``, ``source_sha256``, ``source_format``,
    ``start_time`` (ISO 8601, absolute start when known), ``test``, ``vehicle``, ``drivetrain``...
    """

    channels: tuple[Channel, ...]
    metadata: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self) -> None:
        chans = tuple(self.channels)
        seen: set[str] = set()
        for ch in chans:
            if not isinstance(ch, Channel):
                raise ParameterError(f"Recording.channels must hold Channel objects, got {type(ch).__name__}")
            if ch.name in seen:
                raise ParameterError(f"channel name {ch.name!r} appears twice in one recording")
            seen.add(ch.name)
        object.__setattr__(self, "channels", chans)
        object.__setattr__(self, "metadata", _frozen_mapping(self.metadata))

    @property
    def names(self) -> list[str]:
        return [ch.name for ch in self.channels]

    def __len__(self) -> int:
        return len(self.channels)

    def __iter__(self) -> Iterator[Channel]:
        return iter(self.channels)

    def __contains__(self, name: object) -> bool:
        return any(ch.name == name for ch in self.channels)

    def __getitem__(self, name: str) -> Channel:
        return self.channel(name)

    def channel(self, name: str) -> Channel:
        """The channel called `name`; a ParameterError names the closest existing one."""
        for ch in self.channels:
            if ch.name == name:
                return ch
        source = self.source_name
        where = f" in {source}" if source else ""
        raise ParameterError(f"no channel {name!r}{where}{nearest(name, self.names)}; channels: {', '.join(self.names)}")

    def by_role(self, role: Role) -> list[Channel]:
        return [ch for ch in self.channels if ch.role == role]

    @property
    def source_name(self) -> str:
        """The file this recording was opened from (``opened_file``), else its vendor ``source_file``, else ""."""
        return str(self.metadata.get("opened_file", "") or self.metadata.get("source_file", "") or "")

    @property
    def duration(self) -> float:
        """Span in s from the earliest channel start to the latest channel end."""
        if not self.channels:
            return 0.0
        return max(ch.end_time for ch in self.channels) - min(ch.start_time for ch in self.channels)

    def select(self, names: Sequence[str]) -> Recording:
        return Recording(tuple(self.channel(n) for n in names), self.metadata)

    def replace(self, **changes: object) -> Recording:
        return dataclasses.replace(self, **changes)

    def with_channels(self, channels: Sequence[Channel]) -> Recording:
        return dataclasses.replace(self, channels=tuple(channels))

    def with_metadata(self, **items: object) -> Recording:
        return dataclasses.replace(self, metadata={**self.metadata, **items})

    def slice_time(self, t0: float | None = None, t1: float | None = None) -> Recording:
        return self.with_channels([ch.slice_time(t0, t1) for ch in self.channels])

    def identical(self, other: Recording) -> bool:
        """True when metadata and every channel (samples, dtype and fields) are equal.

        ``opened_file`` (where this copy was read from) is not content and is not compared.
        """
        def meta(r: Recording) -> dict[str, object]:
            return {k: v for k, v in r.metadata.items() if k != "opened_file"}

        return (isinstance(other, Recording) and meta(self) == meta(other)
                and len(self) == len(other)
                and all(a.identical(b) for a, b in zip(self.channels, other.channels, strict=True)))

    def __repr__(self) -> str:
        inner = ", ".join(self.names)
        return f"Recording({len(self)} channels: {inner}; {self.duration:.3f} s)"
