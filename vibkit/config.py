"""The model/drivetrain config (TOML) of DESIGN.md: dataclasses, loading, validation, writing.

Every table and key is checked: an unknown key is an error naming the key and the nearest known one
(a typo must never fall back to a default silently), and an impossible value is an error naming the
key and the rule. Keys absent from ``[drivetrain]`` take the seed gearbox's values (seeds 000/001:
35/85 teeth, R = 0.43 m); ``[excitations]`` and ``[structure]`` say exactly what the model includes
(a key left out is OFF), so ``diagnose`` can add what is missing and write the config back out.

The ``[model]`` table (masses, stiffnesses, damping of the dynamics model) is kept as a mapping
here and validated by :mod:`vibkit.model` (which owns those parameters).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from .errors import ConfigError, nearest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "SEED_DRIVETRAIN",
    "ChannelMap",
    "Drivetrain",
    "Eccentricity",
    "Excitations",
    "ModeSpec",
    "ModelConfig",
    "Structure",
    "TransferSpec",
    "dumps_config",
    "load_config",
    "parse_config",
    "write_config",
]


@dataclass(frozen=True, slots=True)
class Drivetrain:
    """Gear pair and wheel of one traction drivetrain (pinion on the motor, gear on the axle)."""

    pinion_teeth: int = 35
    gear_teeth: int = 85
    wheel_radius_m: float = 0.43
    motor_pole_pairs: int = 2
    motor_slip: float = 0.0  # slip of the asynchronous motor (f_el = p * f_pinion / (1 - s))

    def __post_init__(self) -> None:
        for key in ("pinion_teeth", "gear_teeth", "motor_pole_pairs"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"[drivetrain] {key}={v!r} must be an integer >= 1")
        if not (isinstance(self.wheel_radius_m, (int, float)) and 0.1 <= self.wheel_radius_m <= 2.0):
            raise ConfigError(f"[drivetrain] wheel_radius_m={self.wheel_radius_m!r} must be a number between 0.1 and 2 m")
        if not (0.0 <= self.motor_slip < 0.5):
            raise ConfigError(f"[drivetrain] motor_slip={self.motor_slip!r} must be in [0, 0.5)")

    @property
    def ratio(self) -> float:
        """Gear ratio gear_teeth / pinion_teeth (pinion turns per wheel turn)."""
        return self.gear_teeth / self.pinion_teeth

    @property
    def mesh_order(self) -> int:
        """Mesh frequency in wheel orders (= gear teeth, the gear sits on the axle)."""
        return self.gear_teeth

    def wheel_hz(self, speed_kmh: Any) -> Any:
        """Wheel (axle) rotation frequency in Hz for a vehicle speed in km/h: v / (2 pi R)."""
        return (speed_kmh / 3.6) / (2 * math.pi * self.wheel_radius_m)

    def speed_kmh(self, wheel_hz: Any) -> Any:
        """Vehicle speed in km/h for a wheel rotation frequency in Hz."""
        return wheel_hz * 2 * math.pi * self.wheel_radius_m * 3.6

    def pinion_hz(self, wheel_hz: Any) -> Any:
        return wheel_hz * self.ratio

    def mesh_hz(self, wheel_hz: Any) -> Any:
        return wheel_hz * self.gear_teeth

    def electrical_hz(self, wheel_hz: Any) -> Any:
        """Motor electrical (stator) frequency: pole pairs x pinion speed / (1 - slip)."""
        return self.motor_pole_pairs * self.pinion_hz(wheel_hz) / (1.0 - self.motor_slip)

    def shaft_order(self, shaft: str) -> float:
        """Rotation of `shaft` in wheel orders: wheel 1, pinion ratio, mesh gear_teeth."""
        table = {"wheel": 1.0, "gear": 1.0, "pinion": self.ratio, "motor": self.ratio, "mesh": float(self.gear_teeth)}
        if shaft not in table:
            raise ConfigError(f"shaft={shaft!r} must be one of {sorted(table)}{nearest(shaft, table)}")
        return table[shaft]


SEED_DRIVETRAIN = Drivetrain()


@dataclass(frozen=True, slots=True)
class ChannelMap:
    """Which recorded channel plays which part."""

    tacho: str | None = None
    tacho_pulses_per_rev: int = 1
    speed: str | None = None
    speed_delay_s: float = 0.0  # the speed channel lags the vibration by this much (GPS/train bus)
    torque: str | None = None
    response: tuple[str, ...] = ()
    stress: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.tacho_pulses_per_rev < 1:
            raise ConfigError(f"[channels] tacho_pulses_per_rev={self.tacho_pulses_per_rev!r} must be an integer >= 1")
        if not (0.0 <= self.speed_delay_s < 60.0):
            raise ConfigError(f"[channels] speed_delay_s={self.speed_delay_s!r} must be in [0, 60) s")

    def roles(self) -> dict[str, tuple[str, str]]:
        """Channel name -> (the [channels] key that names it, the role it plays): tacho, speed, torque, stress.

        A ``stress`` channel measured in strain keeps the role ``strain`` (the caller checks the unit).
        """
        out = {name: (key, key) for key in ("tacho", "speed", "torque") if (name := getattr(self, key))}
        out.update({name: ("stress", "stress") for name in self.stress})
        return out


@dataclass(frozen=True, slots=True)
class ModeSpec:
    """A structural mode the analyst knows (housing, wheelset, rig)."""

    name: str
    freq_hz: float
    damping_ratio: float = 0.02
    # participation of the mode at each response channel (modal displacement per unit modal coordinate);
    # absent channels take the model's default participation
    participation: Mapping[str, float] = field(default_factory=dict)
    # "coupled": a degree of freedom of the assembled drivetrain (inertially coupled to the housing);
    # "contact": driven one way by the dynamic wheel-rail force, not feeding back (vibkit.model.simulate)
    drive: Literal["coupled", "contact"] = "coupled"
    # share (0-1) of the mode's modal stiffness that is the gear mesh's: with [structure]
    # torque_dependent_stiffness its frequency follows the mesh stiffness at the run's mean torque,
    # f = freq_hz sqrt(1 + mesh_share (k(T) / k(T_ref) - 1)); freq_hz holds at the reference torque
    mesh_share: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.mesh_share, bool) or not (isinstance(self.mesh_share, (int, float)) and 0.0 <= self.mesh_share <= 1.0):
            raise ConfigError(f"[[modes]] {self.name!r}: mesh_share={self.mesh_share!r} must be in [0, 1]")
        if self.drive not in ("coupled", "contact"):
            raise ConfigError(f"[[modes]] {self.name!r}: drive={self.drive!r} must be 'coupled' or 'contact'")
        if not (self.freq_hz > 0 and math.isfinite(self.freq_hz)):
            raise ConfigError(f"[[modes]] {self.name!r}: freq_hz={self.freq_hz!r} must be > 0")
        if not (0.0 <= self.damping_ratio < 1.0):
            raise ConfigError(f"[[modes]] {self.name!r}: damping_ratio={self.damping_ratio!r} must be in [0, 1) (negative damping is impossible)")


@dataclass(frozen=True, slots=True)
class Eccentricity:
    shaft: Literal["pinion", "gear"]
    am: float = 0.0  # amplitude-modulation index of the mesh at the shaft rate
    pm: float = 0.0  # phase-modulation index (rad)

    def __post_init__(self) -> None:
        if self.shaft not in ("pinion", "gear"):
            raise ConfigError(f"[excitations] eccentricity shaft={self.shaft!r} must be 'pinion' or 'gear'")
        if not (0.0 <= self.am < 1.0):
            raise ConfigError(f"[excitations] eccentricity am={self.am!r} must be in [0, 1)")


@dataclass(frozen=True, slots=True)
class Excitations:
    """What the model includes; every key left out is OFF."""

    polygon_orders: tuple[int, ...] = ()
    polygon_amplitudes_mm: tuple[float, ...] | None = None  # fitted when absent
    polygon_phases_rad: tuple[float, ...] | None = None
    mesh_harmonics: tuple[int, ...] = ()
    mesh_amplitudes: tuple[float, ...] | None = None  # transmission-error amplitude per harmonic (um)
    pinion_orders: tuple[float, ...] = ()
    pinion_amplitudes: tuple[float, ...] | None = None
    rail_irregularity: bool = False
    contact: Literal["linear", "hertz"] = "linear"
    eccentricity: tuple[Eccentricity, ...] = ()
    torque_ripple_harmonics: tuple[int, ...] = ()
    torque_ripple_fractions: tuple[float, ...] | None = None  # of the mean torque, per harmonic

    def __post_init__(self) -> None:
        if self.contact not in ("linear", "hertz"):
            raise ConfigError(f"[excitations] contact={self.contact!r} must be 'linear' or 'hertz'")
        for key in ("polygon_orders", "mesh_harmonics", "torque_ripple_harmonics"):
            for v in getattr(self, key):
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise ConfigError(f"[excitations] {key} holds {v!r}: each must be an integer >= 1")
        for v in self.pinion_orders:
            if not v > 0:
                raise ConfigError(f"[excitations] pinion_orders holds {v!r}: each must be > 0")
        for key, ref in (("polygon_amplitudes_mm", "polygon_orders"), ("polygon_phases_rad", "polygon_orders"),
                         ("mesh_amplitudes", "mesh_harmonics"), ("pinion_amplitudes", "pinion_orders"),
                         ("torque_ripple_fractions", "torque_ripple_harmonics")):
            vals = getattr(self, key)
            if vals is not None and len(vals) != len(getattr(self, ref)):
                raise ConfigError(f"[excitations] {key} has {len(vals)} values but {ref} has {len(getattr(self, ref))}")
            if vals is not None and key != "polygon_phases_rad" and any(v < 0 for v in vals):
                raise ConfigError(f"[excitations] {key}={list(vals)!r}: amplitudes must be >= 0")


@dataclass(frozen=True, slots=True)
class Structure:
    wheelset_flexible: bool = False
    torque_dependent_stiffness: bool = False


@dataclass(frozen=True, slots=True)
class TransferSpec:
    """A measured correction of one response channel's transfer path, applied to the model's output.

    ``gain_db`` at ``freq_hz`` (linear interpolation, held flat beyond the ends) multiplies the
    amplitude of the part of the simulated channel that `path` excites; ``path = "rail"``: the
    broadband response to the rail irregularity (vibkit.compare.transfer) through the [[modes]] named
    in `modes` (those the curve was measured with; empty: every mode), so that a mode added later is
    not distorted by a correction measured without it. `reference` names the recording it came from.
    """

    channel: str
    freq_hz: tuple[float, ...]
    gain_db: tuple[float, ...]
    path: Literal["rail"] = "rail"
    reference: str = ""
    modes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        where = f"[[transfer]] {self.channel!r}"
        if not isinstance(self.channel, str) or not self.channel:
            raise ConfigError(f"[[transfer]]: channel={self.channel!r} must name a response channel")
        if self.path != "rail":
            raise ConfigError(f"{where}: path={self.path!r} must be 'rail' (the rail-excited broadband)")
        f, g = tuple(self.freq_hz), tuple(self.gain_db)
        if len(f) < 2 or len(f) != len(g):
            raise ConfigError(f"{where}: freq_hz and gain_db must be lists of equal length >= 2 "
                              f"(got {len(f)} and {len(g)})")
        for name, vals in (("freq_hz", f), ("gain_db", g)):
            for v in vals:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ConfigError(f"{where}: {name} holds {v!r}; every value must be a finite number")
        if f[0] < 0 or any(b <= a for a, b in itertools.pairwise(f)):
            raise ConfigError(f"{where}: freq_hz must be >= 0 and strictly increasing")
        object.__setattr__(self, "freq_hz", tuple(float(v) for v in f))
        object.__setattr__(self, "gain_db", tuple(float(v) for v in g))
        if isinstance(self.modes, str) or not all(isinstance(m, str) for m in self.modes):
            raise ConfigError(f"{where}: modes must be a list of [[modes]] names")
        object.__setattr__(self, "modes", tuple(self.modes))


@dataclass(frozen=True, slots=True)
class ModelConfig:
    """A whole config file: drivetrain, channel roles, known modes, excitations, structure, model."""

    drivetrain: Drivetrain = field(default_factory=Drivetrain)
    channels: ChannelMap = field(default_factory=ChannelMap)
    modes: tuple[ModeSpec, ...] = ()
    excitations: Excitations = field(default_factory=Excitations)
    structure: Structure = field(default_factory=Structure)
    model: Mapping[str, Any] = field(default_factory=dict)  # validated by vibkit.model
    transfer: tuple[TransferSpec, ...] = ()  # measured transfer-path corrections (vibkit.compare.transfer)
    source: str = ""  # file it was loaded from (not written back)
    # "table.key" of every key the file gave explicitly (an analysis that needs e.g. the teeth counts
    # can insist that they were given rather than defaulted); not written back
    given_keys: frozenset[str] = frozenset()

    def replace(self, **changes: Any) -> ModelConfig:
        return dataclasses.replace(self, **changes)

    def with_excitations(self, **changes: Any) -> ModelConfig:
        return dataclasses.replace(self, excitations=dataclasses.replace(self.excitations, **changes))

    def with_structure(self, **changes: Any) -> ModelConfig:
        return dataclasses.replace(self, structure=dataclasses.replace(self.structure, **changes))


# -- parsing ---------------------------------------------------------------------------------------
_TOP = ("drivetrain", "channels", "modes", "excitations", "structure", "model", "transfer")


def _build(cls: type, table: Mapping[str, Any], where: str) -> Any:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a table, got {type(table).__name__}")
    names = [f.name for f in dataclasses.fields(cls) if f.name not in ("source", "given_keys")]
    kwargs: dict[str, Any] = {}
    for key, value in table.items():
        if key not in names:
            raise ConfigError(f"{where}: unknown key {key!r}{nearest(key, names)}")
        if isinstance(value, list):
            value = tuple(value)
        kwargs[key] = value
    types = {f.name: f.type for f in dataclasses.fields(cls)}
    for key, value in kwargs.items():
        t = str(types[key])
        if t.startswith("float") and isinstance(value, int) and not isinstance(value, bool):
            kwargs[key] = float(value)
        if "bool" == t and not isinstance(value, bool):
            raise ConfigError(f"{where}: {key}={value!r} must be true or false")
    try:
        return cls(**kwargs)
    except TypeError as exc:  # a value of the wrong type reached a comparison
        raise ConfigError(f"{where}: {exc}") from None


def parse_config(data: Mapping[str, Any], *, source: str = "") -> ModelConfig:
    """Validate a parsed TOML mapping into a :class:`ModelConfig`.

    Every error names `source` (the file) as well as the table and key.
    """
    try:
        return _parse_config(data, source)
    except ConfigError as exc:
        if source and not str(exc).startswith(source):
            raise ConfigError(f"{source}: {exc}") from None
        raise


def _parse_config(data: Mapping[str, Any], source: str) -> ModelConfig:
    where = source or "config"
    for key in data:
        if key not in _TOP:
            raise ConfigError(f"{where}: unknown table [{key}]{nearest(key, _TOP)}")
    drivetrain = _build(Drivetrain, data.get("drivetrain", {}), f"{where} [drivetrain]")
    channels = dict(data.get("channels", {}))
    for key in ("response", "stress"):
        if isinstance(channels.get(key), str):
            channels[key] = [channels[key]]
    chmap = _build(ChannelMap, channels, f"{where} [channels]")
    modes_raw = data.get("modes", [])
    if not isinstance(modes_raw, list):
        raise ConfigError(f"{where}: modes must be an array of tables [[modes]]")
    modes = []
    for i, m in enumerate(modes_raw):
        m = dict(m)
        m.setdefault("name", f"mode-{i + 1}")
        if "freq_hz" not in m:
            raise ConfigError(f"{where} [[modes]] #{i + 1} ({m['name']!r}): missing key 'freq_hz'")
        if "participation" in m and not isinstance(m["participation"], Mapping):
            raise ConfigError(f"{where} [[modes]] {m['name']!r}: participation must be a table of channel = value")
        modes.append(_build(ModeSpec, m, f"{where} [[modes]] {m['name']!r}"))
    exc = dict(data.get("excitations", {}))
    ecc = exc.get("eccentricity", [])
    if not isinstance(ecc, list):
        raise ConfigError(f"{where} [excitations]: eccentricity must be a list of {{ shaft, am, pm }} tables")
    exc["eccentricity"] = [_build(Eccentricity, e, f"{where} [excitations] eccentricity") for e in ecc]
    excitations = _build(Excitations, exc, f"{where} [excitations]")
    structure = _build(Structure, data.get("structure", {}), f"{where} [structure]")
    model = data.get("model", {})
    if not isinstance(model, Mapping):
        raise ConfigError(f"{where}: [model] must be a table")
    transfer_raw = data.get("transfer", [])
    if not isinstance(transfer_raw, list):
        raise ConfigError(f"{where}: transfer must be an array of tables [[transfer]]")
    transfer = []
    for i, t in enumerate(transfer_raw):
        if not isinstance(t, Mapping) or "channel" not in t:
            raise ConfigError(f"{where} [[transfer]] #{i + 1}: missing key 'channel'")
        tw = f"{where} [[transfer]] {t['channel']!r}"
        for key in ("freq_hz", "gain_db", "modes"):
            if key not in t and key != "modes":
                raise ConfigError(f"{tw}: missing key {key!r}")
            if key in t and not isinstance(t[key], list):
                raise ConfigError(f"{tw}: {key} must be a list of " + ("[[modes]] names" if key == "modes" else "numbers"))
        transfer.append(_build(TransferSpec, t, tw))
    seen = [t.channel for t in transfer]
    for ch in seen:
        if seen.count(ch) > 1:
            raise ConfigError(f"{where} [[transfer]]: channel {ch!r} appears {seen.count(ch)} times; give one curve per channel")
    given = frozenset(f"{t}.{k}" for t in ("drivetrain", "channels", "excitations", "structure", "model")
                      for k in data.get(t, {}))
    return ModelConfig(drivetrain, chmap, tuple(modes), excitations, structure, dict(model), tuple(transfer), source, given)


def load_config(path: str | Path | None = None) -> ModelConfig:
    """Load a TOML config; ``None`` gives the seed gearbox's defaults with nothing switched on."""
    if path is None:
        return ModelConfig()
    p = Path(path)
    try:
        text = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{p}: config file not found") from None
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return parse_config(data, source=str(p))


# -- writing ---------------------------------------------------------------------------------------
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v) or math.isinf(v):
            raise ConfigError(f"cannot write non-finite value {v!r} to TOML")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if dataclasses.is_dataclass(v):
        v = dataclasses.asdict(v)
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {_toml_value(x)}" for k, x in v.items() if x is not None) + " }"
    if isinstance(v, Sequence):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if hasattr(v, "item"):  # numpy scalar
        return _toml_value(v.item())
    raise ConfigError(f"cannot write {type(v).__name__} value {v!r} to TOML")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _toml_value(k)


def _table_lines(name: str, obj: Any) -> list[str]:
    items = dataclasses.asdict(obj) if dataclasses.is_dataclass(obj) else dict(obj)
    lines = [f"[{name}]"]
    for k, v in items.items():
        if v is None:
            continue
        lines.append(f"{_key(k)} = {_toml_value(v)}")
    return lines


def dumps_config(cfg: ModelConfig) -> str:
    """TOML text of `cfg` that :func:`parse_config` reads back to an equal config."""
    out = ["# vibkit model config", ""]
    out += [*_table_lines("drivetrain", cfg.drivetrain), ""]
    out += [*_table_lines("channels", cfg.channels), ""]
    for m in cfg.modes:
        out.append("[[modes]]")
        for k, v in dataclasses.asdict(m).items():
            if (k == "participation" and not v) or (k == "drive" and v == "coupled") or (k == "mesh_share" and v == 0.0):
                continue
            out.append(f"{_key(k)} = {_toml_value(v)}")
        out.append("")
    out += [*_table_lines("excitations", cfg.excitations), ""]
    out += [*_table_lines("structure", cfg.structure), ""]
    if cfg.model:
        scalars = {k: v for k, v in cfg.model.items() if not isinstance(v, Mapping)}
        out += [*_table_lines("model", scalars), ""]
        for k, v in cfg.model.items():
            if isinstance(v, Mapping):
                out += [*_table_lines(f"model.{k}", v), ""]
    for t in cfg.transfer:
        out.append("[[transfer]]")
        for k, v in dataclasses.asdict(t).items():
            out.append(f"{_key(k)} = {_toml_value(v)}")
        out.append("")
    return "\n".join(out)


def write_config(cfg: ModelConfig, path: str | Path, *, overwrite: bool = False) -> Path:
    """Write `cfg` as TOML atomically (temp file, then rename); never overwrite unless asked."""
    from .io.atomic import atomic_write_bytes  # the one place that writes files

    return atomic_write_bytes(Path(path), dumps_config(cfg).encode("utf-8"), overwrite=overwrite)
