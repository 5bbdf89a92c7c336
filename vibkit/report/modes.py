"""Operational modes and order extraction in the report: stabilisation diagram, mode table, envelopes.

:func:`plot_stabilisation` draws an :class:`~vibkit.dsp.oma.OMAResult`'s diagram;
:func:`modes_section` and :func:`extraction_section` are the full report's sections (computed
by :func:`vibkit.analysis.modes` and :func:`vibkit.analysis.extract`, the functions of ``vibkit modes`` and
``vibkit orders --extract``: the modes with model orders to 40 and a band around the config's ``[[modes]]``,
``vibkit modes FILE --max-order 40 --band LO HI``). :func:`match_config_modes` pairs identified modes with the
config's ``[[modes]]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .html import Section, figure_to_png

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

    from ..config import ModelConfig
    from ..dsp.oma import IdentifiedMode, OMAResult
    from ..dsp.speed import SpeedReference
    from ..recording import Recording

__all__ = ["extraction_section", "match_config_modes", "modes_section", "plot_stabilisation"]

_STATUS = ((0, "new", "#c7c7c7", "."), (1, "stable f", "#9ecae1", "x"), (2, "stable f, ζ", "#6baed6", "+"),
           (3, "stable f, shape", "#fd8d3c", "+"), (4, "stable", "#d62728", "o"))


def plot_stabilisation(res: OMAResult, *, ax: Axes | None = None) -> Axes:
    """Poles over model order against frequency (colour: stability), the first singular value of
    the residual's cross-spectral matrix behind them, identified modes as lines (rejected dashed)."""
    if ax is None:
        import matplotlib.pyplot as plt

        _fig, ax = plt.subplots(figsize=(10.0, 4.8), constrained_layout=True)
    d = res.stabilisation
    for st, label, color, marker in _STATUS:
        m = d.status == st
        if m.any():
            ax.plot(d.freq_hz[m], d.order[m], marker, ms=3.5 if st == 4 else 2.5, color=color, label=label,
                    mfc="none" if marker == "o" else color, ls="none")
    for mo in res.modes:
        ax.axvline(mo.freq_hz, color="#2ca02c", lw=0.9, alpha=0.8)
    for mo in res.rejected:
        ax.axvline(mo.freq_hz, color="#7f7f7f", lw=0.8, ls="--", alpha=0.8)
    ax.set_xlim(*res.band_hz)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("model order")
    ax.set_title(f"Stabilisation diagram ({res.method}, {len(res.channels)} channels): {len(res.modes)} modes "
                 f"(green), {len(res.rejected)} rejected (grey dashed)", fontsize=9)
    ax.grid(True, alpha=0.25)
    if d.psd.size:
        ax2 = ax.twinx()
        band = (d.psd_freq_hz >= res.band_hz[0]) & (d.psd_freq_hz <= res.band_hz[1])
        ax2.semilogy(d.psd_freq_hz[band], d.psd[band], color="k", lw=0.7, alpha=0.5)
        ax2.set_ylabel("1st singular value of the CSD [normalised units²/Hz]", fontsize=8)
    ax.legend(fontsize=7, loc="upper left", ncols=5)
    return ax


def match_config_modes(modes: Sequence[IdentifiedMode], config: ModelConfig, *, tol: float = 0.15
                       ) -> list[dict[str, Any]]:
    """One row per config ``[[modes]]`` entry: the nearest identified mode within `tol` (relative),
    its frequency difference and, where the config gives participations on >= 2 channels, the MAC."""
    from ..dsp.oma import mac

    rows = []
    for spec in config.modes:
        best = min(modes, key=lambda m: abs(m.freq_hz - spec.freq_hz), default=None)
        if best is None or abs(best.freq_hz - spec.freq_hz) / spec.freq_hz > tol:
            rows.append({"config mode": spec.name, "config f [Hz]": spec.freq_hz, "config ζ": spec.damping_ratio,
                         "measured f [Hz]": None, "Δf [%]": None, "measured ζ": None, "MAC": None,
                         "verdict": f"no measured mode within {tol * 100:g} %"})
            continue
        common = [c for c in spec.participation if c in best.shape]
        mc = (mac(np.array([spec.participation[c] for c in common], complex), best.shape_vector(common))
              if len(common) >= 2 else None)
        df = 100.0 * (best.freq_hz / spec.freq_hz - 1.0)
        verdict = "matches" if abs(df) < 3.0 and (mc is None or mc > 0.8) else "placed wrongly"
        rows.append({"config mode": spec.name, "config f [Hz]": spec.freq_hz, "config ζ": spec.damping_ratio,
                     "measured f [Hz]": round(best.freq_hz, 2), "Δf [%]": round(df, 2),
                     "measured ζ": round(best.damping_ratio, 4), "MAC": None if mc is None else round(mc, 3),
                     "verdict": verdict})
    return rows


def _mode_rows(modes: Sequence[IdentifiedMode]) -> list[dict[str, Any]]:
    return [{"f [Hz]": round(m.freq_hz, 2), "ζ [%]": round(100 * m.damping_ratio, 3),
             "moves with speed": m.moves_with_speed, "why": m.why, "stable poles": m.n_stable,
             "shape": ", ".join(f"{k} {abs(v):.2f}∠{math.degrees(np.angle(v)):.0f}°" for k, v in m.shape.items())}
            for m in modes]


def modes_section(rec: Recording, config: ModelConfig, speed: SpeedReference | None = None,
                  *, band: tuple[float, float] | None = None) -> Section:
    """The report's operational-modes section (``vibkit modes`` with its defaults)."""
    import matplotlib.pyplot as plt

    from ..analysis import ModesOptions, modes

    if band is None and config.modes:  # around the modes the analyst knows
        fs = min(c.fs for c in rec if c.role == "acceleration") if rec.by_role("acceleration") else None
        lo = 0.5 * min(m.freq_hz for m in config.modes)
        hi = 1.3 * max(m.freq_hz for m in config.modes)
        if fs is not None and hi > 0.4 * fs:
            hi = 0.4 * fs
        band = (lo, hi) if hi > 1.2 * lo else None
    # model orders to 40 (a report section costs seconds); the lines found in the order spectra are
    # removed too (a polygon order the config does not name would otherwise be taken for a mode)
    res = modes(rec, config, ModesOptions(band_hz=band, max_order=40, tacholess=True), speed=speed)
    fig, ax = plt.subplots(figsize=(10.0, 4.8), constrained_layout=True)
    plot_stabilisation(res, ax=ax)
    paras = [f"Covariance-driven stochastic subspace identification over {', '.join(res.channels)} in "
             f"{res.band_hz[0]:.0f}–{res.band_hz[1]:.0f} Hz (docs/oma.md). "
             + (f"The order-locked lines of wheel orders {', '.join(f'{o:.4g}' for o in res.removed_orders)} were "
                "removed first (Vold–Kalman)." if res.removed_orders else "No order line was removed"
                + ("." if res.speed_kmh else " (no speed reference).")),
             "A mode is reported when its frequency does not move with the speed; the poles that follow the "
             "speed, or wander between speed windows, are listed as rejected."]
    tables = [("Identified modes", _mode_rows(res.modes))]
    if config.modes:
        tables.append(("Config [[modes]] against the measured modes (MAC where the config gives participations)",
                       match_config_modes(res.modes, config)))
    if res.rejected:
        tables.append(("Rejected poles (order lines, inconsistent)", _mode_rows(res.rejected)))
    return Section("Operational modes", paras, tables=tables,
                   figures=(("Stabilisation diagram", figure_to_png(fig)),),
                   status="ok" if res.modes else "warn")


def extraction_section(rec: Recording, names: Sequence[str], config: ModelConfig, speed: SpeedReference,
                       *, bandwidth_hz: float = 2.0) -> Section:
    """Envelopes of the mesh order and the config's polygon orders on the first response channel."""
    import matplotlib.pyplot as plt

    from ..analysis import ExtractOptions, extract
    from .extraction import plot_extraction

    ch = rec[names[0]]
    dt = config.drivetrain
    f_top = float(speed.wheel_hz.max())
    cand = [float(dt.gear_teeth)] + [float(o) for o in config.excitations.polygon_orders] + [20.0]
    orders = sorted({o for o in cand if o * f_top < 0.45 * ch.fs})
    # the analysis layer's extraction: `vibkit orders FILE --channel C --extract ORDERS --bandwidth-hz B`
    e = extract(rec, config, ExtractOptions(orders=tuple(orders), channel=ch.name, bandwidth_hz=bandwidth_hz,
                                            tacholess=True), speed=speed).extraction
    fig, axes = plt.subplots(2, 1, figsize=(9.0, 6.4), constrained_layout=True)
    plot_extraction(e, ax=axes[0], x="time")
    plot_extraction(e, ax=axes[1], x="speed")
    return Section("Order extraction (Vold–Kalman)",
                   (f"Wheel orders {', '.join(f'{o:g}' for o in orders)} of {ch.name}, extracted jointly with a "
                    f"{e.bandwidth_hz:g} Hz (-3 dB) band, time constant {e.time_constant_s:.3g} s (docs/oma.md).",),
                   figures=((f"{ch.name}: order envelopes against time and speed", figure_to_png(fig)),))
