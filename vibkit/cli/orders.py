"""``vibkit orders FILE --channel C --reference wheel|pinion|mesh``: order spectrum, map and cuts."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ..analysis import OrdersOptions, orders
from ..config import ModelConfig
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
from .intensity import check_outputs
from .polygon import add_speed_args, wheel_speed


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("orders", help="order spectrum, order map, order cuts",
                       description="Computed order tracking of one channel against the wheel, pinion or mesh shaft: the "
                                   "order spectrum with its significant lines, the speed-order map and, with --cut, the "
                                   "amplitude of chosen orders against speed.")
    add_input(p)
    add_config(p)
    add_speed_args(p)
    p.add_argument("--channel", required=True, metavar="C", help="channel name")
    p.add_argument("--reference", choices=("wheel", "pinion", "mesh"), default="wheel",
                   help="shaft whose revolutions count (default wheel)")
    p.add_argument("--max-order", type=float, default=None,
                   help="highest order (default wheel 100, pinion 50, mesh 4, at most 0.4 fs / top shaft speed)")
    p.add_argument("--samples-per-rev", type=int, default=None, metavar="N",
                   help="angle samples per revolution (default: power of 2 passing max-order)")
    p.add_argument("--window", choices=("flattop", "hann", "blackmanharris", "hamming", "blackman", "boxcar"),
                   default="flattop", help="window (default flattop: amplitudes within 0.1 %%)")
    p.add_argument("--scaling", choices=("peak", "rms"), default="peak")
    p.add_argument("--revs-per-block", type=int, default=None, metavar="N",
                   help="revolutions per FFT block (default: the whole record in one block)")
    p.add_argument("--map-revs", type=int, default=32, metavar="N", help="revolutions per block of the order map (32)")
    p.add_argument("--cut", type=float, nargs="+", default=None, metavar="ORDER", help="order cuts against speed")
    p.add_argument("--max-peaks", type=int, default=20)
    p.add_argument("--extract", metavar="ORDER[,ORDER...]", default=None,
                   help="Vold-Kalman extraction of these orders of --reference, jointly (envelopes over time and speed "
                        "instead of the order spectrum)")
    p.add_argument("--bandwidth-hz", type=float, default=2.0, metavar="B",
                   help="with --extract: -3 dB bandwidth of each order in Hz (default 2; time constant 0.361/B s)")
    p.add_argument("--fixed-hz", type=float, nargs="+", default=(), metavar="HZ",
                   help="with --extract: fixed-frequency lines (a resonance, an electrical line) solved jointly")
    add_json(p)
    add_figure(p)
    add_force(p)
    p.set_defaults(func=run)


def _lines(cfg: ModelConfig, reference: str, max_order: float) -> list[tuple[str, float]]:
    """Mesh harmonics and the other shaft's first order, in orders of the reference shaft."""
    dt = cfg.drivetrain
    k = dt.shaft_order(reference)
    out = [(f"{h}x mesh", h * dt.gear_teeth / k) for h in (1, 2, 3)]
    if reference != "pinion":
        out.append(("pinion 1x", dt.ratio / k))
    if reference != "wheel":
        out.append(("wheel 1x", 1.0 / k))
    return [(n, o) for n, o in out if o <= max_order]


def options_from(args: argparse.Namespace) -> OrdersOptions:
    """The analysis options of ``vibkit orders`` (without --extract)."""
    return OrdersOptions(channel=args.channel, reference=args.reference, max_order=args.max_order,
                         samples_per_rev=args.samples_per_rev, window=args.window, scaling=args.scaling,
                         revs_per_block=args.revs_per_block, map_revs=args.map_revs, cuts=tuple(args.cut or ()),
                         max_peaks=args.max_peaks, order_map=bool(args.png), tacholess=args.tacholess)


def run(args: argparse.Namespace) -> int:
    check_outputs(args)
    opts = options_from(args)
    opts.check()
    if args.extract is not None:  # a bad --extract is refused before the speed is computed
        from .orders_extract import extract_options, run_extract

        extract_options(args).check()
    cfg = config_from(args)
    rec = open_recording(args.file, args.format, fs=args.fs)
    ch = rec.channel(args.channel)
    speed = wheel_speed(rec, cfg, tacholess=args.tacholess, channel=ch.name)
    if args.extract is not None:
        return run_extract(args, rec, cfg, speed)
    res = orders(rec, cfg, opts, speed=speed)
    o, peaks, om, cuts, k = res.spectrum, list(res.peaks), res.order_map, res.cuts, res.shaft_order
    max_order = res.max_order
    if res.map_error is not None:
        sys.stderr.write(f"vibkit orders: warning: no order map: {res.map_error}\n")
    lines = _lines(cfg, args.reference, max_order)
    if args.png:
        import matplotlib.pyplot as plt

        from ..report.spectra import plot_order_cut, plot_order_map, plot_order_spectrum

        n = 1 + (om is not None) + len(cuts)
        fig, axes = plt.subplots(n, 1, figsize=(9.0, 3.6 * n), constrained_layout=True, squeeze=False)
        plot_order_spectrum(o, ax=axes[0, 0], peaks=peaks[:10], lines=lines, reference=args.reference)
        i = 1
        if om is not None:
            plot_order_map(om, ax=axes[i, 0], lines=lines, reference=args.reference)
            i += 1
        for c in cuts:
            plot_order_cut(c, ax=axes[i, 0], reference=args.reference)
            i += 1
        save_figure(fig, args.png, force=args.force)
    if args.json:
        emit_json(res.to_json(), args.json, force=args.force)
    if args.json != "-":
        w = sys.stdout.write
        w(f"{o.channel}: order spectrum ({args.reference}, {k:.4g} wheel orders per revolution) [{o.unit}], "
          f"{o.speed_kmh[0]:.0f}-{o.speed_kmh[1]:.0f} km/h, speed from {speed.source}, resolution "
          f"{o.resolution_orders:.3g} orders\n")
        for p in peaks[:10]:
            w(f"  order {p.position:9.3f}  {p.amplitude:.4g}  (+{p.prominence_db:.1f} dB)\n")
        for c in cuts:
            w(f"  cut order {c.order:g} (+-{c.bandwidth_orders / 2:.3g}): " + ", ".join(
                f"{v:.0f} km/h {a:.3g}" for v, a in zip(c.speed_kmh, c.amplitude, strict=True) if np.isfinite(a)) + "\n")
    return 0
