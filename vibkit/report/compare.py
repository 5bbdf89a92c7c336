"""Figures of model versus measurement: overlays, residual maps, order cuts, before/after of a diagnosis.

Each function takes ``ax=None`` (a new figure when None) and returns the Axes; matplotlib is imported
inside the functions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["plot_before_after", "plot_order_cut", "plot_overlay_spectrum", "plot_residual_map", "plot_structure",
           "plot_time_traces", "plot_transfer"]


def _ax(ax: Any, figsize: tuple[float, float] = (8.0, 4.5)) -> Any:
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, ax = plt.subplots(figsize=figsize, constrained_layout=True)
    return ax


def _channel(comparison: Any, channel: str | None) -> Any:
    if hasattr(comparison, "channels") and not hasattr(comparison, "measured_f"):
        return comparison.channel(channel) if channel else comparison.channels[0]
    return comparison


def _db(p: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return 10 * np.log10(p)


def plot_residual_map(comparison: Any, *, channel: str | None = None, kind: str = "frequency", ax: Any = None,
                      config: Any = None, vmax_db: float | None = None) -> Any:
    """Significant residual (measured minus model, dB) over speed x frequency or speed x order.

    Cells that are not significant are white, unobservable ones grey; red: the measurement holds
    more than the model, blue: less. Mesh harmonics (and the config's polygon orders) are marked.
    """
    c = _channel(comparison, channel)
    cfg = config if config is not None else getattr(comparison, "config", None)
    ax = _ax(ax)
    r = c.significant_db(kind)
    y = c.frequency_hz if kind == "frequency" else c.orders
    nz = np.abs(r[np.isfinite(r) & (r != 0)])
    vmax = vmax_db or (max(6.0, float(np.percentile(nz, 98))) if nz.size else 6.0)
    ax.set_facecolor("0.85")
    mesh = ax.pcolormesh(c.speed_edges_kmh, _edges(y), np.ma.masked_invalid(r).T, cmap="RdBu_r", vmin=-vmax, vmax=vmax,
                         shading="flat")
    ax.figure.colorbar(mesh, ax=ax, label="significant residual (dB, measured - model)")
    ax.set_xlabel("speed (km/h)")
    if kind == "frequency":
        ax.set_ylabel("frequency (Hz)")
        if cfg is not None:
            v = np.linspace(c.speed_edges_kmh[0], c.speed_edges_kmh[-1], 50)
            fw = cfg.drivetrain.wheel_hz(v)
            for h in cfg.excitations.mesh_harmonics:
                ax.plot(v, h * cfg.drivetrain.mesh_order * fw, "k--", lw=0.8)
            for m in cfg.modes:
                ax.axhline(m.freq_hz, color="k", ls=":", lw=0.8)
        ax.set_ylim(y[0], y[-1])
    else:
        ax.set_ylabel("wheel order")
        if cfg is not None:
            for h in cfg.excitations.mesh_harmonics:
                ax.axhline(h * cfg.drivetrain.mesh_order, color="k", ls="--", lw=0.8)
            for n in cfg.excitations.polygon_orders:
                ax.axhline(n, color="k", ls=":", lw=0.8)
    ax.set_title(f"{c.channel}: residual over speed x {'frequency' if kind == 'frequency' else 'wheel order'} "
                 f"(model gain {c.gain:.2f}, misfit {c.misfit:.1f} dB²)")
    return ax


def _edges(x: np.ndarray) -> np.ndarray:
    d = np.diff(x)
    return np.concatenate([[x[0] - d[0] / 2], x[:-1] + d / 2, [x[-1] + d[-1] / 2]])


def plot_overlay_spectrum(comparison: Any, *, channel: str | None = None, ax: Any = None, config: Any = None) -> Any:
    """Whole-record PSD of measurement and model (with its gain), modes marked."""
    c = _channel(comparison, channel)
    cfg = config if config is not None else getattr(comparison, "config", None)
    ax = _ax(ax)
    ax.plot(c.frequency_hz, _db(c.measured_psd), lw=0.8, label="measured")
    ax.plot(c.frequency_hz, _db(c.model_psd), lw=0.8, label=f"model x {c.gain:.2f}")
    if cfg is not None:
        for m in cfg.modes:
            ax.axvline(m.freq_hz, color="k", ls=":", lw=0.7)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(f"PSD (dB re 1 ({c.unit})²/Hz)")
    ax.set_title(f"{c.channel}: whole-record spectrum, measured and model")
    ax.legend()
    return ax


def plot_order_cut(comparison: Any, order: float, *, channel: str | None = None, ax: Any = None) -> Any:
    """RMS of one wheel order over speed, measured and model."""
    c = _channel(comparison, channel)
    ax = _ax(ax)
    v, m, s = c.order_cut(order)
    ax.plot(v, m, "o-", label="measured")
    ax.plot(v, s, "s--", label="model")
    ax.set_yscale("log")
    ax.set_xlabel("speed (km/h)")
    ax.set_ylabel(f"order {order:g} RMS ({c.unit})")
    ax.set_title(f"{c.channel}: order cut at wheel order {order:g}")
    ax.legend()
    return ax


def plot_time_traces(comparison: Any, *, channel: str | None = None, t0: float | None = None, span_s: float = 0.1,
                     ax: Any = None) -> Any:
    """A short window of the measured and the simulated time signal (model scaled by its gain)."""
    c = _channel(comparison, channel)
    ax = _ax(ax)
    meas = comparison.recording[c.channel]
    sim = comparison.simulation[c.channel]
    start = t0 if t0 is not None else meas.start_time + 0.5 * meas.duration
    a, b = meas.slice_time(start, start + span_s), sim.slice_time(start, start + span_s)
    ax.plot(a.time, a.values, lw=0.8, label="measured")
    ax.plot(b.time, b.values * c.gain, lw=0.8, label=f"model x {c.gain:.2f}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{c.channel} ({c.unit})")
    ax.legend()
    return ax


def plot_before_after(result: Any, *, finding: int = 0, channel: str | None = None, recording: int = 0,
                      ax: Any = None) -> Any:
    """Measured level at a finding's location against the model before and after the diagnosis.

    An order-locked finding shows its order cut over speed; a fixed-frequency finding the spectrum
    (mean over speed bins) around its frequency.
    """
    ax = _ax(ax)
    if not result.findings:
        c = _channel(result.before[recording], channel)
        ax.plot(c.frequency_hz, _db(c.measured_psd), lw=0.8, label="measured")
        ax.plot(c.frequency_hz, _db(c.model_psd), lw=0.8, label="model")
        ax.set_title("no finding: the model explains the recording")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(f"PSD (dB re 1 ({c.unit})²/Hz)")
        ax.legend()
        return ax
    f = result.findings[finding]
    comp = f.component
    ch = channel or comp.channels[0]
    cb = result.before[recording].channel(ch)
    ca = result.after[recording].channel(ch)
    if comp.kind == "order":
        v, m, s0 = cb.order_cut(comp.order)
        _, _, s1 = ca.order_cut(comp.order)
        ax.plot(v, m, "o-", color="k", label="measured")
        ax.plot(v, s0, "s--", color="tab:red", label=f"model before (misfit {result.misfit_before:.1f} dB²)")
        ax.plot(v, s1, "^-", color="tab:green", label=f"model after (misfit {f.misfit_after:.1f} dB²)")
        ax.set_yscale("log")
        ax.set_xlabel("speed (km/h)")
        ax.set_ylabel(f"wheel order {comp.order:.2f} RMS ({cb.unit})")
    else:
        fq = cb.frequency_hz
        sel = (fq > 0.6 * comp.frequency_hz) & (fq < 1.4 * comp.frequency_hz)
        ax.plot(fq[sel], _db(np.nanmean(cb.measured_f[:, sel], axis=0)), color="k", label="measured")
        ax.plot(fq[sel], _db(np.nanmean(cb.model_f[:, sel], axis=0)), "--", color="tab:red",
                label=f"model before (misfit {result.misfit_before:.1f} dB²)")
        ax.plot(fq[sel], _db(np.nanmean(ca.model_f[:, sel], axis=0)), color="tab:green",
                label=f"model after (misfit {f.misfit_after:.1f} dB²)")
        ax.axvline(comp.frequency_hz, color="0.5", ls=":")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(f"PSD (dB re 1 ({cb.unit})²/Hz)")
    ax.set_title(f"{ch}: {f.physics} {dict(f.parameters)}"[:110])
    ax.legend(fontsize=8)
    return ax


def plot_transfer(config: Any, *, ax: Any = None) -> Any:
    """The ``[[transfer]]`` curves of `config`: correction of the model's rail path per channel (dB over Hz)."""
    ax = _ax(ax)
    if not config.transfer:
        raise ValueError("the config has no [[transfer]] curves")
    for t in config.transfer:
        ax.plot(t.freq_hz, t.gain_db, lw=1.0, label=t.channel)
    ax.axhline(0.0, color="0.5", lw=0.6)
    refs = sorted({t.reference for t in config.transfer if t.reference})
    ax.set(xlabel="frequency (Hz)", ylabel="rail-path correction (dB)",
           title="Rail transfer paths calibrated on " + (", ".join(refs) if refs else "a reference run"))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return ax


_FEATURE_STYLE = {"model": ("tab:green", "v", "explained by the model"),
                  "mode": ("tab:blue", "v", "a mode of the config (its level or place)"),
                  "": ("tab:red", "o", "the model lacks it")}


def plot_structure(comparison: Any, features: Any, *, channel: str | None = None, kind: str = "order",
                   ax: Any = None) -> Any:
    """The measurement's lines and resonances over its spectrum (speed-bin mean), marked by what explains them.

    `features`: :func:`vibkit.compare.structure.structure_features` of the comparison (or
    ``DiagnosisResult.features``). ``kind`` "order": the order spectrum with its order lines;
    "frequency": the frequency spectrum with fixed lines and resonances (a bar over a resonance's band).
    Red: a feature the model lacks (a mismatch component whatever the level), green: the model has it,
    blue: a mode of the config explains it.
    """
    import warnings

    c = _channel(comparison, channel)
    ax = _ax(ax, (10.0, 4.2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if kind == "order":
            x, m, s = c.orders, np.nanmean(c.measured_o, axis=0), np.nanmean(c.model_o, axis=0)
        else:
            x, m, s = c.frequency_hz, np.nanmean(c.measured_f, axis=0), np.nanmean(c.model_f, axis=0)
    ax.plot(x, _db(m), lw=0.7, color="0.2", label="measured")
    ax.plot(x, _db(s), lw=0.7, color="tab:orange", alpha=0.8, label="model (gain and broadband corrected)")
    seen = set()
    lm = _db(m)
    for f in features:
        if f.kind != kind:
            continue
        key = "mode" if f.explained_by.startswith("mode ") else f.explained_by
        color, marker, label = _FEATURE_STYLE[key]
        i = int(np.argmin(np.abs(x - f.location)))
        y = float(np.nanmax(lm[max(0, i - 2): i + 3])) if np.isfinite(lm[max(0, i - 2): i + 3]).any() else np.nan
        if f.shape == "resonance":
            ax.plot([f.location - f.width_hz / 2, f.location + f.width_hz / 2], [y + 3, y + 3], color=color, lw=3,
                    label=None if key in seen else label)
        else:
            ax.plot([f.location], [y + 3], marker=marker, color=color, ls="none",
                    label=None if key in seen else label)
        if not f.explained_by:
            ax.annotate(f"{f.location:.2f}" if kind == "order" else f"{f.location:.0f} Hz", (f.location, y + 4),
                        fontsize=7, color=color, ha="center", va="bottom")
        seen.add(key)
    ax.set_xlabel("wheel order" if kind == "order" else "frequency (Hz)")
    ax.set_ylabel(f"PSD (dB re 1 ({c.unit})²/{'order' if kind == 'order' else 'Hz'})")
    ax.set_title(f"{c.channel}: measured lines and resonances, and what explains them")
    ax.legend(fontsize=8, loc="upper right")
    return ax
