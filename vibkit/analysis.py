"""The one analysis layer: each analysis is one function ``(Recording, config, options) -> result``.

The CLI verbs, ``vibkit report``, ``vibkit batch`` and notebooks call these functions, so the same
file and the same options give the same numbers everywhere (DESIGN.md, CLI section). Every default
lives in one place: the options dataclass of the analysis (``SpectrumOptions()`` is what
``vibkit spectrum`` does without options). Each result has ``to_json()``, the object the verb's
``--json`` prints, and ``headline()``, the few columns ``vibkit batch`` puts in its summary.

The channel and speed choices are made here too (:func:`response_channels`, :func:`speed_for`):
which channels a verb analyses without ``--channel`` is a number-changing choice like any option.

=============  =========================  ==========================
analysis       function                   result
=============  =========================  ==========================
spectrum       :func:`spectrum`           :class:`SpectrumAnalysis`
orders         :func:`orders`             :class:`OrdersAnalysis`
extract        :func:`extract`            :class:`ExtractionAnalysis`
intensity      :func:`intensity`          ``IntensityResult``
polygon        :func:`polygon`            :class:`PolygonAnalysis`
sidebands      :func:`sidebands`          ``SidebandResult``
fatigue        :func:`fatigue`            ``FatigueResult``
modes          :func:`modes`              ``OMAResult``
diagnose       :func:`diagnose`           ``DiagnosisResult``
=============  =========================  ==========================
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .config import ModelConfig
from .diagnostics.fatigue import CAST_ALUMINIUM_E_PA
from .errors import ParameterError
from .recording import Channel, Recording
from .standards import iso_10816_1

__all__ = ["ANALYSES", "DiagnoseOptions", "ExtractOptions", "ExtractionAnalysis", "FatigueOptions", "IntensityOptions",
           "ModesOptions", "OrdersAnalysis", "OrdersOptions", "PolygonAnalysis", "PolygonOptions", "SidebandOptions",
           "SpectrumAnalysis", "SpectrumOptions", "diagnose", "extract", "fatigue", "headline", "intensity", "jsonable",
           "modes", "modes_channels", "orders", "polygon", "response_channels", "sidebands", "spectrum", "spectrum_of",
           "speed_for"]

#: the analyses of :func:`run_analysis` (and ``vibkit batch --analyses``), in the order they run
ANALYSES = ("info", "spectrum", "orders", "extract", "intensity", "polygon", "sidebands", "fatigue", "modes",
            "diagnose")


def jsonable(obj: Any) -> Any:
    """`obj` with numpy scalars/arrays as Python numbers and lists, NaN/inf as None (JSON null)."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if hasattr(obj, "to_json"):
        return jsonable(obj.to_json())
    return obj


# -- shared choices ------------------------------------------------------------------------------
def response_channels(rec: Recording, config: ModelConfig, names: Sequence[str] | None = None) -> list[Channel]:
    """The acceleration channels an order-domain analysis uses: `names`, else the config's
    ``[channels] response``, else the vertical accelerations, else the first acceleration."""
    from .diagnostics.intensity import channel_direction

    if names:
        return [rec.channel(n) for n in names]
    if "channels.response" in config.given_keys and config.channels.response:
        return [rec.channel(n) for n in config.channels.response]
    acc = rec.by_role("acceleration")
    vert = [c for c in acc if channel_direction(c) == "z"]
    if vert or acc:
        return vert or acc[:1]
    raise ParameterError("no acceleration channel (roles: " + ", ".join(f"{c.name}={c.role}" for c in rec) + ")")


def has_speed_channel(rec: Recording, config: ModelConfig) -> bool:
    """The recording has a tacho or speed channel (by the config or by role)."""
    cm = config.channels
    return bool(cm.tacho or cm.speed or rec.by_role("tacho") or rec.by_role("speed"))


def speed_for(rec: Recording, config: ModelConfig, *, tacholess: bool, channel: str | None = None) -> Any:
    """The wheel-speed reference of an order-domain analysis: from the tacho or speed channel; from
    the mesh order in the vibration only when `tacholess` (else a one-line error says so)."""
    from .dsp.speed import speed_reference

    if not (has_speed_channel(rec, config) or tacholess):
        raise ParameterError("no speed reference: the recording has no tacho or speed channel (role or [channels] tacho/speed "
                             "of --config); pass --tacholess to estimate it from the mesh order")
    return speed_reference(rec, config, vibration_channel=channel)


def _measured_speed(rec: Recording, config: ModelConfig, speed: Any) -> Any:
    """The speed of intensity's classes and fatigue's damage per km: from the tacho or speed channel
    only (`speed` when given, computed otherwise), never an estimate from the vibration; None without one."""
    from .dsp.speed import speed_reference

    if not has_speed_channel(rec, config):
        return None
    return speed if speed is not None else speed_reference(rec, config)


# -- spectrum ------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class SpectrumOptions:
    """Options of :func:`spectrum` (the defaults of ``vibkit spectrum``).

    channel: None takes the first response channel (:func:`response_channels`). nperseg: None is
    the power of 2 nearest fs (about 1 Hz resolution). window: None is flattop for peak/rms and
    hann for psd. fmax_hz: highest frequency kept in the output (and searched for peaks).
    """

    channel: str | None = None
    scaling: Literal["peak", "rms", "psd"] = "peak"
    window: str | None = None
    nperseg: int | None = None
    overlap: float = 0.5
    fmax_hz: float | None = None
    max_peaks: int = 20


@dataclass(frozen=True, slots=True, eq=False)
class SpectrumAnalysis:
    """A spectrum (cut at ``fmax_hz``) and its peaks over the local floor."""

    spectrum: Any  # vibkit.dsp.spectra.Spectrum
    frequency_hz: np.ndarray
    amplitude: np.ndarray
    peaks: tuple[Any, ...]  # vibkit.dsp.spectra.Peak
    options: SpectrumOptions

    def to_json(self) -> dict[str, Any]:
        s = self.spectrum
        return {"channel": s.channel, "unit": s.unit, "scaling": s.scaling, "frequency_hz": self.frequency_hz,
                "amplitude": self.amplitude,
                "peaks": [{"frequency_hz": p.position, "amplitude": p.amplitude, "prominence_db": p.prominence_db}
                          for p in self.peaks],
                "channel_unit": s.quantity_unit, "window": s.window, "resolution_hz": s.resolution_hz,
                "enbw_hz": s.enbw_hz, "n_averages": s.n_averages, "params": dict(s.params)}

    def headline(self) -> dict[str, Any]:
        top = max(self.peaks, key=lambda p: p.amplitude, default=None)
        return {"spectrum_channel": self.spectrum.channel,
                "spectrum_peak_hz": top.position if top else None, "spectrum_peak_amplitude": top.amplitude if top else None}


def spectrum_of(x: Channel | Iterable[Any], options: SpectrumOptions = SpectrumOptions(), *, n_samples: int | None = None,
                fs: float | None = None, unit: str | None = None, name: str | None = None) -> SpectrumAnalysis:
    """:func:`spectrum` of one channel or of a stream of its blocks (``McapStore.iter_blocks``; then
    `n_samples`, `fs`, `unit` and `name` describe it)."""
    from .dsp.spectra import amplitude_spectrum, find_peaks, psd

    o = options
    window = o.window or ("hann" if o.scaling == "psd" else "flattop")
    if isinstance(x, Channel):
        kw: dict[str, Any] = {}
        fs, n, label = x.fs, x.n_samples, x.name
    else:
        if fs is None or n_samples is None:
            raise ParameterError("spectrum_of: a block stream needs n_samples and fs")
        kw = {"fs": fs, "unit": unit, "name": name}
        n, label = n_samples, name
    nperseg = o.nperseg if o.nperseg is not None else min(n, int(2 ** round(math.log2(max(fs, 4)))))
    if nperseg > n:
        raise ParameterError(f"--nperseg {nperseg} (window) is longer than the record of channel {label!r} ({n} samples)")
    if o.scaling == "psd":
        s = psd(x, window=window, nperseg=nperseg, overlap=o.overlap, **kw)  # type: ignore[arg-type]
    else:
        s = amplitude_spectrum(x, window=window, scaling=o.scaling, nperseg=nperseg, overlap=o.overlap, **kw)  # type: ignore[arg-type]
    f, a = s.frequency_hz, s.amplitude
    if o.fmax_hz is not None:
        if not o.fmax_hz > 0:
            raise ParameterError(f"--fmax {o.fmax_hz} must be > 0")
        keep = f <= o.fmax_hz
        f, a = f[keep], a[keep]
    sep = max(2, math.ceil(2 * s.enbw_hz / s.bin_hz))  # a line's main lobe spans ~ 2 ENBW
    peaks = find_peaks(f, a, scaling=s.scaling, min_separation_bins=sep, max_peaks=o.max_peaks)
    return SpectrumAnalysis(s, f, a, tuple(peaks), o)


def spectrum(rec: Recording, config: ModelConfig | None = None, options: SpectrumOptions = SpectrumOptions()) -> SpectrumAnalysis:
    """Averaged amplitude spectrum (peak/rms, window amplitude-corrected) or Welch PSD of one channel,
    with the lines that stand out of the local floor (``vibkit spectrum``)."""
    from .config import load_config

    cfg = config if config is not None else load_config(None)
    name = options.channel or response_channels(rec, cfg)[0].name
    return spectrum_of(rec.channel(name), options)


# -- intensity -----------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class IntensityOptions:
    """Options of :func:`intensity` (the defaults of ``vibkit intensity``). channels: None takes the
    config's ``[channels] response`` when it gives one, else every acceleration/velocity channel."""

    channels: tuple[str, ...] | None = None
    machine_class: str = "IV"
    window_s: float = 10.0
    band_hz: tuple[float, float] = iso_10816_1.BAND_HZ
    band_shape: Literal["brickwall", "iso2954"] = "brickwall"
    composite: Literal["mean_square", "mean_value"] = "mean_square"
    speed_class_kmh: float = 50.0


def intensity(rec: Recording, config: ModelConfig, options: IntensityOptions = IntensityOptions(), *,
              speed: Any = None, load: Any = None) -> Any:
    """Velocity r.m.s. per channel, composite vibration intensity and ISO 10816-1 zone (``vibkit
    intensity``). The speed classes use the tacho/speed channel when there is one (never an estimate
    from the vibration); `speed` passes a reference already computed from the same recording;
    `load(name) -> Channel` reads each channel's samples when needed, one at a time (then `rec` need
    only describe the channels: vibration_intensity)."""
    from .diagnostics.intensity import vibration_intensity

    names = list(options.channels) if options.channels else None
    if not names and "channels.response" in config.given_keys:
        names = list(config.channels.response)
    speed = _measured_speed(rec, config, speed)
    return vibration_intensity(rec, channels=names, band_hz=options.band_hz, band_shape=options.band_shape,
                               machine_class=options.machine_class, window_s=options.window_s,  # type: ignore[arg-type]
                               speed=speed, speed_class_kmh=options.speed_class_kmh, composite=options.composite,
                               load=load)


# -- polygon -------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class PolygonOptions:
    """Options of :func:`polygon` (the defaults of ``vibkit polygon``)."""

    channels: tuple[str, ...] | None = None
    max_order: int = 40
    revs_per_block: int = 8
    segment_kmh: float = 25.0
    min_speed_kmh: float = 30.0
    false_alarm: float = 1e-4
    tacholess: bool = False


@dataclass(frozen=True, slots=True, eq=False)
class PolygonAnalysis:
    """Wheel-order spectra of each channel (``results``) and the speed reference they used."""

    results: tuple[Any, ...]  # vibkit.diagnostics.polygon.PolygonResult
    speed: Any

    @property
    def polygon_orders(self) -> list[int]:
        return sorted({o for r in self.results for o in r.polygon_orders})

    def to_json(self) -> dict[str, Any]:
        first = self.results[0].to_json()
        sig = set(self.polygon_orders)
        orders = [{**row, "significant": row["order"] in sig} for row in first["orders"]]
        return {"orders": orders, "speed_kmh": first["speed_kmh"], "channel": first["channel"], "unit": first["unit"],
                "polygon_orders": self.polygon_orders, "channels": [r.to_json() for r in self.results],
                "speed_source": self.speed.source}

    def headline(self) -> dict[str, Any]:
        return {"polygon_orders": " ".join(str(o) for o in self.polygon_orders)}


def polygon(rec: Recording, config: ModelConfig, options: PolygonOptions = PolygonOptions(), *,
            speed: Any = None) -> PolygonAnalysis:
    """Wheel polygon orders and amplitudes of the response channels (``vibkit polygon``)."""
    from .diagnostics.polygon import polygon_orders

    o = options
    chans = response_channels(rec, config, o.channels)
    speed = speed if speed is not None else speed_for(rec, config, tacholess=o.tacholess, channel=chans[0].name)
    res = tuple(polygon_orders(c, speed, drivetrain=config.drivetrain, max_order=o.max_order,
                               revs_per_block=o.revs_per_block, segment_kmh=o.segment_kmh,
                               min_speed_kmh=o.min_speed_kmh, false_alarm=o.false_alarm) for c in chans)
    return PolygonAnalysis(res, speed)


# -- sidebands -----------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class SidebandOptions:
    """Options of :func:`sidebands` (the defaults of ``vibkit sidebands``)."""

    channel: str | None = None
    harmonics: tuple[int, ...] = (1, 2, 3)
    max_k: int = 6
    false_alarm: float = 1e-4
    tsa: bool = True
    tacholess: bool = False


def sidebands(rec: Recording, config: ModelConfig, options: SidebandOptions = SidebandOptions(), *,
              speed: Any = None) -> Any:
    """Mesh harmonics and their sideband families on the first response channel (``vibkit sidebands``)."""
    from .diagnostics.sidebands import find_sidebands

    o = options
    ch = response_channels(rec, config, [o.channel] if o.channel else None)[0]
    speed = speed if speed is not None else speed_for(rec, config, tacholess=o.tacholess, channel=ch.name)
    return find_sidebands(ch, speed, drivetrain=config.drivetrain, harmonics=list(o.harmonics), max_k=o.max_k,
                          false_alarm=o.false_alarm, tsa=o.tsa)


# -- fatigue -------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class FatigueOptions:
    """Options of :func:`fatigue` (the defaults of ``vibkit fatigue``)."""

    channel: str | None = None
    sn: str = "cast-al"
    youngs_modulus_gpa: float = CAST_ALUMINIUM_E_PA / 1e9
    goodman_ultimate_mpa: float | None = None
    n_eq: float = 2e6


def stress_channel(rec: Recording, config: ModelConfig, name: str | None = None) -> Channel:
    """`name`, else the config's first ``[channels] stress``, else the one channel of role stress/strain."""
    name = name or (config.channels.stress[0] if config.channels.stress else None)
    if name is None:
        by_role = [c.name for c in rec if c.role in ("stress", "strain")]
        if len(by_role) == 1:
            name = by_role[0]
        elif by_role:
            raise ParameterError(f"several stress/strain channels ({', '.join(by_role)}): choose one with --channel")
    if name is None:
        raise ParameterError("no --channel given, the config has no [channels] stress and no channel has role "
                             "stress or strain; channels: " + ", ".join(rec.names))
    return rec.channel(name)


def fatigue(rec: Recording, config: ModelConfig, options: FatigueOptions = FatigueOptions(), *, speed: Any = None) -> Any:
    """Rainflow, Miner damage and damage-equivalent range of a stress/strain channel (``vibkit fatigue``)."""
    from .diagnostics.fatigue import fatigue_damage
    from .standards.sn_curves import parse_sn

    sn = parse_sn(options.sn)
    ch = stress_channel(rec, config, options.channel)
    speed = _measured_speed(rec, config, speed)
    return fatigue_damage(ch, sn=sn, youngs_modulus_pa=options.youngs_modulus_gpa * 1e9,
                          goodman_ultimate_mpa=options.goodman_ultimate_mpa, speed=speed, n_eq=options.n_eq)


# -- orders --------------------------------------------------------------------------------------
#: the default highest order of each reference shaft (``vibkit orders`` without --max-order)
ORDERS_DEFAULT_MAX = {"wheel": 100.0, "pinion": 50.0, "mesh": 4.0}


@dataclass(frozen=True, slots=True)
class OrdersOptions:
    """Options of :func:`orders` (the defaults of ``vibkit orders``).

    channel: None takes the first response channel (:func:`response_channels`). max_order: None is
    wheel 100, pinion 50, mesh 4, at most 0.4 fs / top shaft speed (orders reproduced at every
    speed). samples_per_rev: None is the power of 2 passing max_order. revs_per_block: None is the
    whole record in one FFT block. cuts: orders whose amplitude against speed is given (blocks of
    `map_revs` revolutions). order_map: compute the speed-order map too (for a figure; not in the JSON).
    """

    channel: str | None = None
    reference: Literal["wheel", "pinion", "mesh"] = "wheel"
    max_order: float | None = None
    samples_per_rev: int | None = None
    window: str = "flattop"
    scaling: Literal["peak", "rms"] = "peak"
    revs_per_block: int | None = None
    map_revs: int = 32
    cuts: tuple[float, ...] = ()
    max_peaks: int = 20
    order_map: bool = False
    tacholess: bool = False

    def check(self) -> None:
        """Refuse bad values with the verb's one line (before a speed reference is computed)."""
        if self.reference not in ORDERS_DEFAULT_MAX:
            raise ParameterError(f"--reference {self.reference!r} must be one of {', '.join(ORDERS_DEFAULT_MAX)}")
        if self.max_order is not None and not self.max_order > 0:
            raise ParameterError(f"--max-order: max_order={self.max_order!r} must be > 0")
        if self.map_revs is not None and self.map_revs < 1:
            raise ParameterError(f"--map-revs: revs_per_block={self.map_revs!r} must be an integer >= 1")


@dataclass(frozen=True, slots=True, eq=False)
class OrdersAnalysis:
    """An order spectrum of one channel against one shaft, its peaks over the local floor, the order cuts
    and (with ``OrdersOptions.order_map``) the speed-order map; ``map_error`` says why there is no map."""

    spectrum: Any  # vibkit.dsp.orders.OrderSpectrum
    peaks: tuple[Any, ...]  # vibkit.dsp.spectra.Peak
    cuts: tuple[Any, ...]  # vibkit.dsp.orders.OrderCut
    order_map: Any  # vibkit.dsp.orders.OrderMap or None
    map_error: str | None
    reference: str
    shaft_order: float
    max_order: float
    samples_per_rev: int
    upsample: int
    speed: Any
    options: OrdersOptions

    def to_json(self) -> dict[str, Any]:
        o = self.spectrum
        return {"channel": o.channel, "reference": self.reference, "orders": o.orders, "amplitude": o.amplitude,
                "peaks": [{"order": p.position, "amplitude": p.amplitude, "prominence_db": p.prominence_db}
                          for p in self.peaks],
                "speed_kmh": {"min": o.speed_kmh[0], "max": o.speed_kmh[1]},
                "unit": o.unit, "scaling": o.scaling, "window": o.window, "resolution_orders": o.resolution_orders,
                "shaft_order": self.shaft_order, "speed_source": self.speed.source,
                "samples_per_rev": self.samples_per_rev, "upsample": self.upsample,
                "order_passband": o.params["order_passband"],
                "cuts": [{"order": c.order, "bandwidth_orders": c.bandwidth_orders, "speed_kmh": c.speed_kmh,
                          "amplitude": c.amplitude, "blocks": c.counts} for c in self.cuts]}

    def headline(self) -> dict[str, Any]:
        top = max(self.peaks, key=lambda p: p.amplitude, default=None)
        return {"orders_channel": self.spectrum.channel, "orders_peak_order": top.position if top else None,
                "orders_peak_amplitude": top.amplitude if top else None}


def orders(rec: Recording, config: ModelConfig, options: OrdersOptions = OrdersOptions(), *,
           speed: Any = None) -> OrdersAnalysis:
    """Order spectrum of one channel by computed order tracking, with its significant lines and the
    order cuts (``vibkit orders``); `speed` passes a reference already computed from `rec`."""
    from .dsp.orders import order_cut, order_map, order_spectrum
    from .dsp.spectra import find_peaks

    o = options
    o.check()
    ch = response_channels(rec, config, [o.channel] if o.channel else None)[0]
    speed = speed if speed is not None else speed_for(rec, config, tacholess=o.tacholess, channel=ch.name)
    k = config.drivetrain.shaft_order(o.reference)
    f_shaft = np.concatenate([speed.wheel_hz[(speed.t >= a) & (speed.t <= b)] for a, b in speed.segments]) * k
    f_shaft = f_shaft[f_shaft > 0]
    if not f_shaft.size:
        raise ParameterError(f"{rec.source_name or 'recording'}: the speed reference holds no positive speed")
    f_max = float(f_shaft.max())
    # default: orders reproduced at every speed (cubic interpolation with 2x upsampling is within
    # 0.6 % up to 0.4 fs); upsampling only when the orders asked for need it
    max_order = o.max_order if o.max_order is not None else min(ORDERS_DEFAULT_MAX[o.reference], 0.4 * ch.fs / f_max)
    up = next((u for u in (1, 2, 4) if max_order * f_max <= 0.2 * u * ch.fs), 4)
    spr = o.samples_per_rev or max(16, 2 ** math.ceil(math.log2(2 * max_order / 0.8)))
    spec = order_spectrum(ch, speed, shaft_order=k, max_order=max_order, samples_per_rev=spr, window=o.window,
                          scaling=o.scaling, revs_per_block=o.revs_per_block, upsample=up)
    sep = max(2, math.ceil(2 * spec.enbw_orders / spec.resolution_orders))
    peaks = find_peaks(spec.orders, spec.amplitude, min_separation_bins=sep, max_peaks=o.max_peaks)
    om, map_error = None, None
    if o.order_map:
        try:
            om = order_map(ch, speed, shaft_order=k, max_order=max_order, samples_per_rev=spr,
                           revs_per_block=o.map_revs, upsample=up)
        except ParameterError as exc:  # a record too short for blocks of map-revs: no map, said so
            map_error = str(exc)
    cuts = tuple(order_cut(ch, speed, order=c, shaft_order=k, samples_per_rev=spr, revs_per_block=o.map_revs,
                           upsample=up) for c in o.cuts)
    return OrdersAnalysis(spec, tuple(peaks), cuts, om, map_error, o.reference, k, max_order, spr, up, speed, o)


# -- extract (Vold-Kalman order extraction) ------------------------------------------------------
@dataclass(frozen=True, slots=True)
class ExtractOptions:
    """Options of :func:`extract` (the defaults of ``vibkit orders --extract``).

    orders: the orders of `reference` to extract jointly (required: ``--extract`` of the verb,
    ``--extract-orders`` of ``vibkit batch``). channel: None takes the first response channel.
    fixed_hz: fixed-frequency lines solved with them.
    """

    orders: tuple[float, ...] = ()
    channel: str | None = None
    reference: Literal["wheel", "pinion", "mesh"] = "wheel"
    bandwidth_hz: float = 2.0
    fixed_hz: tuple[float, ...] = ()
    filter_order: int = 2
    tacholess: bool = False

    def check(self) -> None:
        """Refuse bad values with the verb's one line (before a speed reference is computed)."""
        if not self.orders:
            raise ParameterError("--extract: give at least one order")
        for v in self.orders:
            if isinstance(v, bool) or not (isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"--extract: order {v!r} must be a finite number > 0")
        bw = self.bandwidth_hz
        if not (bw is not None and math.isfinite(bw) and bw > 0):
            raise ParameterError(f"--bandwidth-hz: bandwidth_hz={bw!r} must be a finite number > 0")
        if self.reference not in ORDERS_DEFAULT_MAX:
            raise ParameterError(f"--reference {self.reference!r} must be one of {', '.join(ORDERS_DEFAULT_MAX)}")


@dataclass(frozen=True, slots=True, eq=False)
class ExtractionAnalysis:
    """Vold–Kalman envelopes of the orders of one channel (``extraction``) with the shaft and speed used."""

    extraction: Any  # vibkit.dsp.vold_kalman.OrderExtraction
    reference: str
    shaft_order: float
    speed: Any
    options: ExtractOptions

    def to_json(self) -> dict[str, Any]:
        e = self.extraction
        return {"extracted": [{"order": c.order, "frequency_hz": c.frequency_hz, "reference": c.reference,
                               "time_s": c.time_s, "amplitude": c.amplitude, "phase_deg": c.phase_deg,
                               "speed_kmh": c.speed_kmh} for c in e.components],
                "bandwidth_hz": e.bandwidth_hz, "time_constant_s": e.time_constant_s, "filter_order": e.filter_order,
                "channel": e.channel, "unit": e.unit, "scaling": "peak", "shaft_order": self.shaft_order,
                "output_rate_hz": e.params["output_rate_hz"], "speed_source": self.speed.source}

    def headline(self) -> dict[str, Any]:
        """``extract_channel`` and, per component, its envelope's median and maximum
        (``extract_o20_median``, ``extract_o20_max``; a fixed line ``extract_578hz_max``)."""
        out: dict[str, Any] = {"extract_channel": self.extraction.channel}
        for c in self.extraction.components:
            name = f"o{c.order:g}" if c.order is not None else f"{c.frequency_hz:g}hz"
            a = c.amplitude[np.isfinite(c.amplitude)]
            out[f"extract_{name}_median"] = float(np.median(a)) if a.size else None
            out[f"extract_{name}_max"] = float(a.max()) if a.size else None
        return out


def extract(rec: Recording, config: ModelConfig, options: ExtractOptions, *, speed: Any = None) -> ExtractionAnalysis:
    """Envelopes of the given orders (and fixed lines) of one channel, extracted jointly by the
    Vold–Kalman filter (``vibkit orders --extract``)."""
    from .dsp.vold_kalman import extract_orders

    o = options
    o.check()
    ch = response_channels(rec, config, [o.channel] if o.channel else None)[0]
    speed = speed if speed is not None else speed_for(rec, config, tacholess=o.tacholess, channel=ch.name)
    k = config.drivetrain.shaft_order(o.reference)
    try:
        e = extract_orders(ch, speed, list(o.orders), shaft_order=k, reference=o.reference, bandwidth_hz=o.bandwidth_hz,
                           filter_order=o.filter_order, fixed_hz=tuple(o.fixed_hz))
    except ParameterError as exc:  # name the option the user gave
        msg = str(exc)
        if "bandwidth_hz" in msg and "--bandwidth-hz" not in msg:
            msg = msg.replace("bandwidth_hz=", "--bandwidth-hz ")
        elif "order" in msg and "Nyquist" in msg:
            msg = f"--extract: {msg}"
        raise ParameterError(msg) from None
    return ExtractionAnalysis(e, o.reference, k, speed, o)


# -- modes (operational modal analysis) ----------------------------------------------------------
@dataclass(frozen=True, slots=True)
class ModesOptions:
    """Options of :func:`modes` (the defaults of ``vibkit modes`` on one file).

    band_hz: None is max(5, fs/200) to 0.4 fs. channels: None takes the config's ``[channels]
    response``, else every acceleration channel. use_speed: False identifies without a speed
    reference (``--no-speed``: no order line removed, movement not tested); without a tacho or speed
    channel there is none either, unless `tacholess` estimates it from the vibration.
    """

    band_hz: tuple[float, float] | None = None
    channels: tuple[str, ...] | None = None
    max_order: int = 60
    use_speed: bool = True
    tacholess: bool = False

    def check(self) -> None:
        """Refuse bad values with the verb's one line."""
        if self.band_hz is not None:
            lo, hi = self.band_hz
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise ParameterError(f"--band {lo:g} {hi:g}: need 0 < LO < HI (Hz)")
        if self.max_order < 4:
            raise ParameterError(f"--max-order: max_order={self.max_order!r} must be an integer >= 4")


def modes_channels(rec: Recording, config: ModelConfig, names: Sequence[str] | None = None) -> list[str]:
    """The response channels of :func:`modes`: `names`, else the config's ``[channels] response``, else
    every acceleration channel (mode shapes over all of them, not only the verticals)."""
    return list(names) if names else (list(config.channels.response) or [c.name for c in rec.by_role("acceleration")])


def modes_speed_wanted(rec: Recording, config: ModelConfig, options: ModesOptions) -> bool:
    """:func:`modes` uses a speed reference: asked for, and a tacho/speed channel (or ``tacholess``)."""
    return options.use_speed and (has_speed_channel(rec, config) or options.tacholess)


def modes(rec: Recording, config: ModelConfig, options: ModesOptions = ModesOptions(), *, speed: Any = None) -> Any:
    """Natural frequencies, damping ratios and mode shapes of one run by SSI-cov after the order lines
    are removed (``vibkit modes FILE``); a ``vibkit.dsp.oma.OMAResult``. `speed` passes a reference
    already computed from `rec` (used only when :func:`modes_speed_wanted`)."""
    from .dsp.oma import operational_analysis
    from .dsp.speed import speed_reference

    o = options
    o.check()
    names = modes_channels(rec, config, o.channels)
    if modes_speed_wanted(rec, config, o):
        if speed is None:
            speed = speed_reference(rec, config, vibration_channel=names[0] if names else None)
    else:
        speed = None
    return operational_analysis(rec, config, o.band_hz, channels=names, speed=speed, max_order=o.max_order,
                                use_speed=False)


# -- diagnose ------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class DiagnoseOptions:
    """Options of :func:`diagnose` (the defaults of ``vibkit diagnose``)."""

    max_terms: int = 3
    alpha: float = 0.01
    calibrate_levels: bool = True
    extra: Mapping[str, Any] = field(default_factory=dict)


def diagnose(rec: Recording | Sequence[Recording], config: ModelConfig, options: DiagnoseOptions = DiagnoseOptions()) -> Any:
    """Locate model-measurement mismatch, name the left-out physics, add it, refit (``vibkit diagnose``)."""
    from .compare import diagnose as _diagnose

    recs = [rec] if isinstance(rec, Recording) else list(rec)
    return _diagnose(recs, config, max_terms=options.max_terms, alpha=options.alpha,
                     calibrate_levels=options.calibrate_levels, **dict(options.extra))


# -- batch summary columns -------------------------------------------------------------------------
def headline(analysis: str, result: Any) -> dict[str, Any]:
    """The summary columns of one analysis's result (``vibkit batch``), named ``<analysis>_<what>``."""
    if hasattr(result, "headline"):
        return dict(result.headline())
    if analysis == "info":
        return {"duration_s": result["duration_s"], "n_channels": len(result["channels"])}
    if analysis == "intensity":
        return {"intensity_vi_mm_s": result.vibration_intensity_mm_s, "intensity_iso_max_mm_s": result.iso_max_mm_s,
                "intensity_zone": result.zone}
    if analysis == "sidebands":
        return {"sidebands_significant": sum(1 for f in result.families if f.significant)}
    if analysis == "fatigue":
        return {"fatigue_channel": result.channel, "fatigue_damage": result.damage,
                "fatigue_equivalent_range_mpa": result.equivalent_range_mpa}
    if analysis == "modes":
        return {"modes_n": len(result.modes), "modes_freq_hz": " ".join(f"{m.freq_hz:.2f}" for m in result.modes),
                "modes_removed_orders": " ".join(f"{o:.4g}" for o in result.removed_orders)}
    if analysis == "diagnose":
        return {"diagnose_misfit_before": result.misfit_before, "diagnose_misfit_after": result.misfit_after,
                "diagnose_findings": " ".join(f.physics for f in result.findings),
                "diagnose_corrections": " ".join(str(f.parameters.get("replaces")) for f in result.corrections)}
    return {}
