"""``vibkit modes FILE [FILE...] [--config M.toml] [--band LO HI]``: operational modal analysis.

One file: the modes of the run (SSI-cov after the order lines are removed), with the stabilisation
diagram as ``--png``. Several files (runs at several torques): the modes of each and the same
modes tracked across them, with their frequency shift (keys ``runs`` and ``tracked``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..analysis import ModesOptions, modes, modes_channels, modes_speed_wanted
from ..config import ModelConfig
from ..errors import ParameterError
from ..io.atomic import check_output
from ..recording import Recording
from ._common import (
    add_config,
    add_figure,
    add_force,
    add_input,
    add_json,
    config_from,
    emit_json,
    open_recording,
    save_figure,
)
from .polygon import add_speed_args


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("modes", help="operational modal analysis: natural frequencies, damping, mode shapes",
                       description="Covariance-driven stochastic subspace identification of the response channels "
                                   "([channels] response, else the acceleration channels) after the order-locked "
                                   "lines are removed (Vold-Kalman); each mode says why it is not a harmonic. With "
                                   "several files (runs at several torques) the same modes are tracked and their "
                                   "shift reported.")
    add_input(p, many=True)
    add_config(p)
    add_speed_args(p)
    p.add_argument("--band", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="frequency band in Hz (default: max(5, fs/200) to 0.4 fs)")
    p.add_argument("--channels", nargs="+", metavar="C", default=None, help="response channels (default: the config's)")
    p.add_argument("--max-order", type=int, default=60, metavar="N", help="largest model order (default 60)")
    p.add_argument("--no-speed", action="store_true",
                   help="identify without a speed reference (no order line removed, movement not tested)")
    add_json(p)
    add_figure(p)
    add_force(p)
    p.set_defaults(func=run)


def _torque_nm(rec: Recording, cfg: ModelConfig) -> float | None:
    """Mean of the torque channel ([channels] torque, else a channel of role torque), else metadata torque_nm."""
    name = cfg.channels.torque if cfg.channels.torque and cfg.channels.torque in rec else None
    if name is None:
        tq = rec.by_role("torque")
        name = tq[0].name if tq else None
    if name is not None:
        v = rec[name].values
        v = v[np.isfinite(v)]
        if v.size:
            return float(np.mean(v))
    meta = rec.metadata.get("torque_nm")
    try:
        return float(meta) if meta is not None else None  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None


def options_from(args: argparse.Namespace) -> ModesOptions:
    """The analysis options of ``vibkit modes`` (the same for every file)."""
    return ModesOptions(band_hz=tuple(args.band) if args.band else None,  # type: ignore[arg-type]
                        channels=tuple(args.channels) if args.channels else None, max_order=args.max_order,
                        use_speed=not args.no_speed, tacholess=args.tacholess)


def _speed(rec: Recording, cfg: ModelConfig, opts: ModesOptions):  # type: ignore[no-untyped-def]
    """The speed reference :func:`vibkit.analysis.modes` will use (said on stderr), or None (a warning
    when the recording has none to give)."""
    from ..dsp.speed import speed_reference
    from ._common import announce_speed

    if not opts.use_speed:
        return None
    names = modes_channels(rec, cfg, opts.channels)
    if modes_speed_wanted(rec, cfg, opts):
        announce_speed(rec, cfg, vibration_channel=names[0] if names else None)
        return speed_reference(rec, cfg, vibration_channel=names[0] if names else None)
    sys.stderr.write(f"vibkit modes: warning: {rec.source_name or 'recording'}: no tacho or speed channel: order lines "
                     "are not removed and movement with speed is not tested (--tacholess estimates the speed)\n")
    return None


def run(args: argparse.Namespace) -> int:
    from ..dsp.oma import track_modes

    for target in (args.json, args.png):
        if target and target != "-":
            check_output(Path(target), overwrite=args.force, sources=tuple(Path(f) for f in args.file))
    opts = options_from(args)
    opts.check()
    cfg = config_from(args)
    results, torques = [], []
    for f in args.file:
        rec = open_recording(f, args.format, fs=args.fs)
        speed = _speed(rec, cfg, opts)
        try:
            res = modes(rec, cfg, opts, speed=speed)
        except ParameterError as exc:
            raise ParameterError(f"{f}: {exc}" if not str(exc).startswith(str(f)) else str(exc)) from None
        results.append(res)
        torques.append(_torque_nm(rec, cfg))
    labels = [f"{t:.0f} N*m" if t is not None else Path(f).stem for f, t in zip(args.file, torques, strict=True)]
    if len(set(labels)) < len(labels):
        labels = [f"{lab} ({Path(f).name})" for lab, f in zip(labels, args.file, strict=True)]
    tracked = track_modes([r.modes for r in results], labels=labels) if len(results) > 1 else []
    if args.png:
        import matplotlib.pyplot as plt

        from ..report.modes import plot_stabilisation

        fig, axes = plt.subplots(len(results), 1, figsize=(10.0, 4.6 * len(results)), constrained_layout=True,
                                 squeeze=False)
        for ax, res, lab in zip(axes[:, 0], results, labels, strict=True):
            plot_stabilisation(res, ax=ax)
            if len(results) > 1:
                ax.set_title(f"{lab}: " + ax.get_title(), fontsize=9)
        save_figure(fig, args.png, force=args.force)
    if args.json:
        out = results[0].to_json()
        if len(results) > 1:
            out["runs"] = [{"file": f, "label": lab, "torque_nm": t, **r.to_json()}
                           for f, lab, t, r in zip(args.file, labels, torques, results, strict=True)]
            out["tracked"] = []
            for tm in tracked:
                d = tm.to_json()
                if all(t is not None for t in torques):
                    d["freq_hz_by_torque"] = {f"{t:g}": fr for t, fr in zip(torques, tm.freq_hz, strict=True)}
                out["tracked"].append(d)
        emit_json(out, args.json, force=args.force)
    if args.json != "-":
        w = sys.stdout.write
        for lab, res in zip(labels, results, strict=True):
            w(f"{lab}: {len(res.modes)} modes in {res.band_hz[0]:.0f}-{res.band_hz[1]:.0f} Hz ({res.method}, channels "
              f"{', '.join(res.channels)}); {len(res.rejected)} poles rejected; removed wheel orders "
              f"{', '.join(f'{o:.4g}' for o in res.removed_orders) or 'none'}\n")
            for m in res.modes:
                w(f"  {m.freq_hz:9.2f} Hz  zeta {100 * m.damping_ratio:5.2f} %  {m.why}\n")
        for tm in tracked:
            fr = ", ".join(f"{lab} {f:.2f} Hz" if f is not None else f"{lab} -" for lab, f in zip(labels, tm.freq_hz, strict=True))
            sh = f"shift {tm.shift_pct:+.2f} %" if tm.shift_pct is not None else "not found in every run"
            w(f"  tracked: {fr}: {sh}\n")
    return 0
