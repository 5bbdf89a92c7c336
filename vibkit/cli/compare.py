"""``vibkit compare FILE --config M.toml [--json] [--png DIR]``: the model driven by the recording's speed, overlaid."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ._common import (
    add_config,
    add_force,
    add_input,
    add_json,
    add_reference,
    config_from,
    emit_json,
    open_recording,
    output_path,
    references_from,
    save_figure,
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare", help="overlay of simulation and measurement, residual maps",
                       description="Drive the built-in model with the recording's own speed (and torque) and compare "
                                   "per response channel: spectra, speed x frequency and speed x order residual maps "
                                   "(significant cells only), order cuts.")
    add_input(p)
    add_config(p)
    add_json(p)
    p.add_argument("--png", metavar="DIR", help="write the figures (overlay, residual maps) as PNG files into DIR")
    p.add_argument("--frame-s", type=float, default=0.2, help="frame length in s (frequency resolution 1/frame)")
    p.add_argument("--alpha", type=float, default=0.01, help="family-wise false-alarm probability per map")
    add_reference(p)
    add_force(p)
    p.set_defaults(func=run)


def comparison_json(cmp: Any, components: Any) -> dict[str, Any]:
    v = cmp.speed.speed_kmh
    return {
        "misfit": cmp.misfit,
        "speed_kmh": {"min": float(v.min()), "max": float(v.max())},
        "channels": [{"name": c.channel, "unit": c.unit, "gain": c.gain, "misfit": c.misfit,
                      "level_spread_db": c.level_spread_db, "excess_cells": int(c.excess_f.sum() + c.excess_o.sum()),
                      "deficit_cells": int(c.deficit_f.sum() + c.deficit_o.sum())} for c in cmp.channels],
        "components": [{"kind": m.kind, "sign": m.sign, "order": m.order, "frequency_hz": m.frequency_hz,
                        "excess_db": m.excess_db, "z": m.z, "width_hz": m.width_hz,
                        "speed_kmh": {"min": m.speed_kmh[0], "max": m.speed_kmh[1]},
                        "channels": list(m.channels), "description": m.describe()} for m in components],
    }


def write_figures(cmp: Any, out_dir: Path, *, force: bool) -> list[Path]:
    import matplotlib.pyplot as plt

    from ..report import compare as figs

    written = []
    for c in cmp.channels:
        fig, axes = plt.subplots(3, 1, figsize=(9, 12), constrained_layout=True)
        figs.plot_overlay_spectrum(cmp, channel=c.channel, ax=axes[0])
        figs.plot_residual_map(cmp, channel=c.channel, kind="frequency", ax=axes[1])
        figs.plot_residual_map(cmp, channel=c.channel, kind="order", ax=axes[2])
        written.append(save_figure(fig, output_path(out_dir, "compare_", c.channel, ".png"), force=force))
    return written


def run(args: argparse.Namespace) -> int:
    from ..compare import compare, locate
    from ..io.atomic import check_output

    if args.json not in (None, "-"):  # checked before the comparison runs
        check_output(Path(args.json), overwrite=args.force,
                     sources=(Path(args.file),) + ((Path(args.config),) if args.config else ()))
    rec = open_recording(args.file, args.format, fs=args.fs)
    cfg = config_from(args)
    refs, ref_cfg = references_from(args)
    if refs:
        from ..compare import with_reference

        cfg = with_reference(cfg, refs, reference_config=ref_cfg, like=rec)
        print(f"rail transfer paths calibrated on {', '.join(args.reference)}", file=sys.stderr)
    cmp = compare(rec, cfg, frame_s=args.frame_s, alpha=args.alpha)
    comps = locate(cmp, alpha=args.alpha)
    if args.png:
        out = Path(args.png)
        for p in write_figures(cmp, out, force=args.force):
            print(f"wrote {p}", file=sys.stderr)
    if args.json is not None:
        emit_json(comparison_json(cmp, comps), args.json, force=args.force)
    else:
        print(f"{args.file}: misfit {cmp.misfit:.2f} dB^2 over the signal cells")
        for c in cmp.channels:
            print(f"  {c.channel}: model gain {c.gain:.3f}, misfit {c.misfit:.2f} dB^2, "
                  f"{int(c.excess_f.sum() + c.excess_o.sum())} excess / {int(c.deficit_f.sum() + c.deficit_o.sum())} deficit cells")
        if comps:
            print("mismatch components (strongest first):")
            for m in comps[:10]:
                print(f"  {m.describe()}")
        else:
            print("no significant mismatch component")
    return 0
