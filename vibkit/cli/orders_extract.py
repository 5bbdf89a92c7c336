"""``vibkit orders FILE --channel C --extract ORDER[,ORDER...]``: Vold–Kalman order extraction.

A helper of the ``orders`` verb (not a verb of its own): the envelopes of the given orders of the
``--reference`` shaft, solved jointly, over time and speed; JSON ``extracted`` and a figure.
"""

from __future__ import annotations

import argparse
import math
import sys

from ..analysis import ExtractOptions, extract
from ..config import ModelConfig
from ..dsp.speed import SpeedReference
from ..errors import ParameterError
from ..recording import Recording
from ._common import emit_json, save_figure

__all__ = ["extract_options", "parse_orders", "run_extract"]


def parse_orders(text: str, *, option: str = "--extract") -> list[float]:
    """``"20,20.5"`` -> [20.0, 20.5]; a bad item is refused naming `option`."""
    out = []
    for item in str(text).split(","):
        item = item.strip()
        try:
            v = float(item)
        except ValueError:
            raise ParameterError(f"{option}: {item!r} is not a number (give ORDER[,ORDER...], e.g. 20,20.5)") from None
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(f"{option}: order {item!r} must be a finite number > 0")
        out.append(v)
    if not out:
        raise ParameterError(f"{option}: give at least one order")
    return out


def extract_options(args: argparse.Namespace) -> ExtractOptions:
    """The analysis options of ``vibkit orders --extract`` (a bad item refused naming --extract)."""
    return ExtractOptions(orders=tuple(parse_orders(args.extract)), channel=args.channel, reference=args.reference,
                          bandwidth_hz=args.bandwidth_hz, fixed_hz=tuple(args.fixed_hz or ()),
                          tacholess=args.tacholess)


def run_extract(args: argparse.Namespace, rec: Recording, cfg: ModelConfig, speed: SpeedReference) -> int:
    res = extract(rec, cfg, extract_options(args), speed=speed)
    e, shaft_order = res.extraction, res.shaft_order
    if args.png:
        import matplotlib.pyplot as plt

        from ..report.extraction import plot_extraction

        fig, axes = plt.subplots(2, 1, figsize=(9.0, 7.0), constrained_layout=True)
        plot_extraction(e, ax=axes[0], x="time")
        plot_extraction(e, ax=axes[1], x="speed")
        save_figure(fig, args.png, force=args.force)
    if args.json:
        emit_json(res.to_json(), args.json, force=args.force)
    if args.json != "-":
        w = sys.stdout.write
        w(f"{e.channel}: Vold-Kalman extraction ({args.reference}, {shaft_order:.4g} wheel orders per revolution), "
          f"bandwidth {e.bandwidth_hz:g} Hz (-3 dB), time constant {e.time_constant_s:.3g} s, speed from "
          f"{speed.source} [{e.unit} peak]\n")
        import numpy as np

        for c in e.components:
            a = c.amplitude[np.isfinite(c.amplitude)]
            w(f"  {c.label}: envelope min {a.min():.4g}, median {np.median(a):.4g}, max {a.max():.4g}\n")
    return 0
