"""The full report: every analysis of a recording as report sections, and the diagnosis.

:func:`report_sections` runs the analyses a test engineer reads on every line test and rig run —
the channels, the speed reference, spectra, STFT with order lines, order spectra, wheel-polygon
orders, mesh sidebands, ISO vibration intensity, fatigue of the housing hotspot — and, when a
:class:`~vibkit.compare.diagnose.DiagnosisResult` is given, the diagnosis with its before/after
overlays and fitted parameters. An analysis that cannot run on this recording (no stress channel,
no speed reference) becomes a section that says why, instead of stopping the report.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..config import ModelConfig
from ..errors import VibkitError
from ..recording import Channel, Recording
from . import modes as _modes
from .html import Section, figure_to_png, render_html
from .limits import limit_lines, limit_rows

__all__ = ["analyses_summary", "report_sections", "write_report_html"]

log = logging.getLogger(__name__)
Progress = Callable[[str], None]


def _fig(plot: Callable[..., Any], *args: Any, size: tuple[float, float] = (9.0, 4.2), **kwargs: Any) -> bytes:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=size, constrained_layout=True)
    plot(*args, ax=ax, **kwargs)
    return figure_to_png(fig)


def _rows(frame: Any, *, max_rows: int = 40) -> list[dict[str, Any]]:
    if frame is None:
        return []
    return [dict(r) for r in frame.head(max_rows).to_dict(orient="records")]


def _failed(title: str, exc: VibkitError) -> Section:
    return Section(title, (f"Not computed for this recording: {exc}",), status="warn")


def _vertical(rec: Recording, names: Sequence[str]) -> list[Channel]:
    from ..diagnostics.intensity import channel_direction

    chans = [rec[n] for n in names if n in rec]
    vert = [c for c in chans if channel_direction(c).lstrip("+-") == "z"]
    return vert or chans[:1]



# -- sections ------------------------------------------------------------------------------------
def _recording_section(rec: Recording) -> Section:
    rows = []
    for ch in rec:
        v = ch.values
        rows.append({"channel": ch.name, "unit": ch.unit, "role": ch.role, "fs [Hz]": ch.fs,
                     "samples": ch.n_samples, "duration [s]": round(ch.duration, 3),
                     "RMS": float(np.sqrt(np.nanmean(v * v))) if v.size else float("nan"),
                     "NaN samples": int(np.count_nonzero(~np.isfinite(v)))})
    meta = [{"key": k, "value": str(v)[:200]} for k, v in rec.metadata.items() if k != "model_config"]
    return Section("Recording", (f"{len(rec)} channels, {rec.duration:.2f} s.",),
                   tables=(("Channels", rows), ("Metadata", meta)))


def _speed_section(speed: Any) -> Section:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9.0, 3.2), constrained_layout=True)
    ax.plot(speed.t, speed.speed_kmh, lw=1.0, color="k")
    for a, b in speed.segments:
        ax.axvspan(a, b, color="tab:green", alpha=0.08)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("vehicle speed [km/h]")
    ax.set_title(f"Speed reference from {speed.source} (shaded: valid segments)", fontsize=9)
    ax.grid(alpha=0.3)
    params = [{"key": k, "value": v} for k, v in speed.params.items() if np.isscalar(v)]
    v = speed.speed_kmh
    return Section("Speed reference",
                   (f"Source: {speed.source}; {v.min():.1f}–{v.max():.1f} km/h; {len(speed.segments)} valid segment(s).",),
                   tables=(("Estimator settings and repairs", params),), figures=(("Vehicle speed", figure_to_png(fig)),))


def _spectra_section(rec: Recording, names: Sequence[str], config: ModelConfig, speed: Any) -> Section:
    from ..analysis import SpectrumOptions, spectrum
    from .spectra import plot_spectrum

    figs, rows = [], []
    for n in names:
        # the analysis layer's spectrum: the numbers of `vibkit spectrum FILE --channel n`
        res = spectrum(rec, config, SpectrumOptions(channel=n))
        s, peaks = res.spectrum, list(res.peaks)
        figs.append((f"{n}: {s.window} amplitude spectrum ({s.scaling}), resolution {s.resolution_hz:.3g} Hz, "
                     f"{s.n_averages} averages", _fig(plot_spectrum, s, peaks=peaks[:10])))
        rows += [{"channel": n, "frequency [Hz]": p.position, f"amplitude [{s.unit}]": p.amplitude}
                 for p in sorted(peaks, key=lambda p: -p.amplitude)[:5]]
    note = ("Whole-record spectra smear everything that follows the speed; the order-domain sections below "
            "separate order-locked components from fixed-frequency ones. Each spectrum is that of "
            "`vibkit spectrum FILE --channel C` (same defaults).")
    return Section("Spectra", (note,), tables=(("Largest peaks", rows),), figures=figs)


def _stft_section(rec: Recording, names: Sequence[str], config: ModelConfig, speed: Any) -> Section:
    from ..dsp.stft import stft
    from .spectra import plot_spectrogram

    dt = config.drivetrain
    lines = [("wheel 20", 20.0), ("pinion 1", dt.ratio), ("mesh 1x", float(dt.gear_teeth)),
             ("mesh 2x", 2.0 * dt.gear_teeth)]
    lines += [(f"polygon {o}", float(o)) for o in config.excitations.polygon_orders if o != 20]
    figs = []
    for n in names[:2]:
        ch = rec[n]
        sg = stft(ch, nperseg=min(4096, max(256, int(2 ** round(np.log2(ch.fs / 4))))))
        figs.append((f"{n}: STFT with the speed trace and order lines f = N·f_wheel(t)",
                     _fig(plot_spectrogram, sg, speed=speed, lines=lines, size=(10.0, 5.0))))
    return Section("STFT with orders", (), figures=figs)


def _orders_section(rec: Recording, names: Sequence[str], config: ModelConfig, speed: Any) -> Section:
    from ..analysis import OrdersOptions, orders
    from .spectra import plot_order_spectrum

    figs, rows = [], []
    for n in names:
        # the analysis layer's orders: the numbers of `vibkit orders FILE --channel n` (wheel, its defaults)
        res = orders(rec, config, OrdersOptions(channel=n, tacholess=True), speed=speed)
        o, peaks = res.spectrum, list(res.peaks)
        figs.append((f"{n}: wheel-order spectrum ({o.window}, {o.scaling}), resolution {o.resolution_orders:.3g} orders, "
                     f"up to order {res.max_order:.4g}", _fig(plot_order_spectrum, o, peaks=peaks[:10])))
        rows += [{"channel": n, "wheel order": p.position, f"amplitude [{o.unit}]": p.amplitude}
                 for p in sorted(peaks, key=lambda p: -p.amplitude)[:6]]
    note = ("Each order spectrum is that of `vibkit orders FILE --channel C` (same defaults: flattop, peak, "
            "orders up to 100 or those reproduced at every speed).")
    return Section("Order spectra (wheel)", (note,), tables=(("Largest order peaks", rows),), figures=figs)


def _result_section(result: Any) -> Section:
    """A diagnostics result's own report section (title, summary, table, figure function)."""
    from .diagnostics import report_section

    sec = report_section(result)
    figs = []
    if sec.get("figure") is not None:
        figs.append((sec["title"], _fig(sec["figure"])))
    return Section(sec["title"], (sec.get("summary", ""),), tables=((sec["title"], _rows(sec.get("table"))),), figures=figs)


def _polygon_sections(rec: Recording, names: Sequence[str], config: ModelConfig, speed: Any) -> list[Section]:
    from ..analysis import PolygonOptions, polygon

    # the numbers of `vibkit polygon FILE` (with --tacholess when the speed is estimated)
    res = polygon(rec, config, PolygonOptions(tacholess=True), speed=speed)
    return [_result_section(r) for r in res.results]


def _sideband_sections(rec: Recording, names: Sequence[str], config: ModelConfig, speed: Any) -> list[Section]:
    from ..analysis import SidebandOptions, sidebands

    return [_result_section(sidebands(rec, config, SidebandOptions(tacholess=True), speed=speed))]


def _intensity_section(rec: Recording, names: Sequence[str], config: ModelConfig, speed: Any) -> Section:
    from ..analysis import intensity

    # the numbers of `vibkit intensity FILE` (its channels, 10 s windows, speed classes from a tacho/speed channel)
    return _result_section(intensity(rec, config, speed=speed))


def measured_gauges(rec: Recording, config: ModelConfig) -> list[Channel]:
    """The recording's strain/stress gauges: the config's ``[channels] stress`` that it holds, else
    every channel of role stress or strain (what the fatigue section and ``vibkit demo`` count)."""
    named = [rec[n] for n in config.channels.stress if n in rec.names]
    return named or [c for c in rec if c.role in ("stress", "strain")]


def _fatigue_sections(rec: Recording, config: ModelConfig, speed: Any, diagnosis: Any) -> list[Section]:
    from ..diagnostics.fatigue import fatigue_damage

    stress = measured_gauges(rec, config)
    note = ""
    if not stress:
        # no measured stress: the housing hotspot stress of the (improved) model driven by this run
        from ..model import OperatingProfile, simulate

        cfg = diagnosis.config_after if diagnosis is not None else config
        hotspot = cfg.channels.stress or ("HOUSING_HOTSPOT",)
        cfg = cfg.replace(channels=dataclasses.replace(cfg.channels, stress=tuple(hotspot)))
        sim = simulate(cfg, OperatingProfile.from_recording(rec, cfg), fs_out=min(10_000.0, max(c.fs for c in rec)))
        stress = [sim[n] for n in hotspot]
        note = ("The recording has no stress or strain channel: fatigue is computed on the simulated dynamic "
                "stress at the housing hotspot of the " + ("improved " if diagnosis is not None else "") +
                "model driven by this run's speed (modal stress coefficients).")
    from ..analysis import FatigueOptions, fatigue

    out = []
    for ch in stress:
        # a measured gauge: the numbers of `vibkit fatigue FILE --channel C` (vibkit.analysis)
        res = fatigue(rec, config, FatigueOptions(channel=ch.name), speed=speed) if not note else fatigue_damage(ch, speed=speed)
        sec = _result_section(res)
        out.append(dataclasses.replace(sec, paragraphs=(*sec.paragraphs, note) if note else sec.paragraphs))
    return out


def _diagnosis_sections(diagnosis: Any) -> list[Section]:
    from .compare import plot_before_after, plot_residual_map, plot_structure, plot_transfer

    res = diagnosis
    paras = [f"Misfit (mean squared dB error over the significant cells, see docs/diagnose.md): "
             f"{res.misfit_before:.3g} before → {res.misfit_after:.3g} after; {res.n_simulations} simulations."]
    limits: list[dict[str, Any]] = []
    if not res.findings:
        paras.append("The model explains the recording: no significant mismatch is left.")
        limits = limit_rows()
        if limits:
            paras.append("Nothing found above these limits: the weakest effect of each physics the diagnosis still "
                         "names first, measured on the virtual test by sweeping the effect's amplitude (docs/diagnose.md "
                         "section 8d). An effect weaker than its limit can be in this recording and give no finding.")
    rows = [{"#": i + 1, "physics": f.physics, "parameters": dict(f.parameters), "misfit after": f.misfit_after,
             "evidence": f.evidence} for i, f in enumerate(res.findings)]
    figs = []
    for kind in ("order", "frequency"):
        try:
            figs.append((f"Residual map (measured − model, dB) over speed × {kind}; only significant cells coloured",
                         _fig(plot_residual_map, res.before[0], kind=kind, size=(10.0, 4.6))))
        except VibkitError as exc:  # a map that the comparison did not compute
            log.info("residual map %s skipped: %s", kind, exc)
    feats = tuple(getattr(res, "features", ()))
    if feats:
        for kind in ("order", "frequency"):
            chans = [x.channel for x in feats if x.kind == kind and not x.explained_by] or [res.before[0].channels[0].channel]
            figs.append((f"Structure ({kind}): the measurement's {'order lines' if kind == 'order' else 'fixed lines and resonances'}"
                         " on " + chans[0] + "; red: the model lacks it (a mismatch component whatever the level)",
                         _fig(plot_structure, res.before[0], feats, channel=chans[0], kind=kind, size=(10.0, 4.2))))
    structure = [{"kind": x.kind, "shape": x.shape, "at": round(x.location, 3), "Hz": round(x.frequency_hz, 1),
                  "channel": x.channel, "Z": round(x.z, 1), "prominence (dB)": round(x.prominence_db, 1),
                  "explained by": x.explained_by or "nothing: the model lacks it"} for x in feats]
    for i, f in enumerate(res.findings):
        figs.append((f"Finding {i + 1} ({f.physics}): measurement vs model before and after",
                     _fig(plot_before_after, res, finding=i)))
    refs = res.params.get("reference", ()) if hasattr(res, "params") else ()
    if refs and res.config_before.transfer:
        paras.insert(1, f"The model's rail transfer paths were first calibrated on the reference run(s) {', '.join(refs)} "
                        "(a run the model should explain): the misfits above are of the calibrated model, and the improved "
                        "config keeps the curves as [[transfer]] tables.")
        figs.insert(0, ("Rail-path correction per channel measured on the reference run",
                        _fig(plot_transfer, res.config_before, size=(9.0, 4.0))))
    unexplained = [{"component": m.describe()} for m in res.unexplained]
    cal = getattr(res, "calibration", None)
    corrections = [{"mode": f.parameters.get("replaces"), "frequency (Hz)": f.parameters.get("freq_hz"),
                    "damping ratio": f.parameters.get("damping_ratio"), "misfit after": f.misfit_after,
                    "evidence": f.evidence} for f in getattr(res, "corrections", ())]
    if corrections:
        paras.append(f"{len(corrections)} mode(s) of the config were moved to where the measurement places them "
                     "(accepted by the same rule as a finding): a correction of a listed term's parameters, not "
                     "physics the config left out.")
    levels = []
    if cal is not None and cal.changes:
        paras.append(f"After the findings, the levels of the model's terms (line amplitudes, mode participation per "
                     f"channel) were refitted: misfit {res.misfit_findings:.3g} → {cal.misfit:.3g}. The findings were "
                     "judged before this refit, on the model as given.")
        levels = [{"parameter": c["parameter"], "before": c["before"], "after": c["after"], "change (dB)": c["ratio_db"],
                   "sign changed": "yes" if c.get("sign_changed") else ""}
                  for c in cal.changes]
    return [Section("Diagnosis: model versus measurement", paras,
                    tables=(("Findings (ordered by evidence)", rows),
                            *((("Detection limits: nothing found above these limits (virtual test, "
                                "docs/diagnose.md section 8d)", limits),) if limits else ()),
                            ("Listed modes retuned (corrections, not findings)", corrections),
                            ("Structure: the measurement's lines and resonances and what explains them", structure),
                            ("Levels refitted", levels),
                            ("Level differences left (reported, not named: a level is no evidence of missing "
                             "physics)", unexplained)),
                    figures=figs, status="ok" if not res.unexplained else "warn"),
            Section("Improved model config", ("Load it with --config to reproduce misfit_after.",), code=res.model_config)]


def report_sections(rec: Recording, config: ModelConfig, *, diagnosis: Any = None,
                    progress: Progress | None = None) -> list[Section]:
    """Every analysis of `rec` as report sections (an analysis that cannot run says why)."""
    from ..dsp.speed import speed_reference

    say = progress or (lambda _msg: None)
    from ..compare.overlay import response_channels

    names = response_channels(rec, config)  # the config's response channels (an absent one is an error), else accelerations
    sections = [_recording_section(rec)]
    speed = None
    try:
        speed = speed_reference(rec, config)
        sections.append(_speed_section(speed))
    except VibkitError as exc:
        sections.append(_failed("Speed reference", exc))
    steps: list[tuple[str, Callable[[], Section | list[Section]]]] = [
        ("spectra", lambda: _spectra_section(rec, names, config, speed)),
        ("STFT", lambda: _stft_section(rec, names, config, speed)),
    ]
    if speed is not None:
        steps += [("order spectra", lambda: _orders_section(rec, names, config, speed)),
                  ("polygon orders", lambda: _polygon_sections(rec, names, config, speed)),
                  ("sidebands", lambda: _sideband_sections(rec, names, config, speed)),
                  ("order extraction", lambda: _modes.extraction_section(rec, names, config, speed))]
    steps.append(("operational modes", lambda: _modes.modes_section(rec, config, speed)))
    steps += [("vibration intensity", lambda: _intensity_section(rec, names, config, speed)),
              ("fatigue", lambda: _fatigue_sections(rec, config, speed, diagnosis))]
    for title, build in steps:
        say(title)
        try:
            got = build()
        except VibkitError as exc:
            got = _failed(title.capitalize(), exc)
        sections.extend(got if isinstance(got, list) else [got])
    if diagnosis is not None:
        say("diagnosis figures")
        sections.extend(_diagnosis_sections(diagnosis))
    return sections


def write_report_html(rec: Recording, config: ModelConfig, *, diagnosis: Any = None,
                      progress: Progress | None = None) -> str:
    """The whole report as one self-contained HTML string."""
    title = f"vibkit report — {rec.metadata.get('source_file', 'recording')}"
    sub = f"config: {config.source or 'seed gearbox defaults'}"
    return render_html(title, report_sections(rec, config, diagnosis=diagnosis, progress=progress), subtitle=sub)


def fatigue_summary(rec: Recording, config: ModelConfig) -> list[str]:
    """One line per measured gauge (:func:`measured_gauges`): Miner damage on the default S-N curve,
    as the report's fatigue section computes it, and the life at the record's duty."""
    from ..diagnostics.fatigue import fatigue_damage

    lines = []
    for ch in measured_gauges(rec, config):
        r = fatigue_damage(ch)
        life = f"life {r.life_hours:.3g} h at this duty" if r.damage > 0 else "no range above the cut-off"
        lines.append(f"fatigue {ch.name}: Miner damage {r.damage:.3g} on {r.sn_curve.name} ({life})")
    return lines


def analyses_summary(diagnosis: Any) -> list[str]:
    """Short lines for the CLI summary of a diagnosis."""
    lines = [f"misfit {diagnosis.misfit_before:.3g} -> {diagnosis.misfit_after:.3g}"]
    for i, f in enumerate(diagnosis.findings):
        params = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in f.parameters.items())
        lines.append(f"finding {i + 1}: {f.physics} ({params})")
    for f in getattr(diagnosis, "corrections", ()):
        lines.append(f"corrected: mode {f.parameters.get('replaces')} to {f.parameters.get('freq_hz')} Hz")
    if not diagnosis.findings:
        lines.append("no finding: the model explains the recording")
        lines.extend(limit_lines())
    return lines
