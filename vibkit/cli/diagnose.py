"""``vibkit diagnose FILE [FILE...] --config M.toml [--json OUT] [--report OUT.html] [--write-config OUT.toml]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._common import (
    add_config,
    add_force,
    add_input,
    add_json,
    add_reference,
    config_from,
    emit_json,
    open_recording,
    references_from,
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("diagnose", help="locate mismatch, name the left-out physics, add it, refit",
                       description="Compare the recording(s) with the model, locate significant mismatch, name the "
                                   "physics the model leaves out, add it, refit, and report the misfit before/after. "
                                   "Several files (same drivetrain and sample rates) give evidence across torque/speed.")
    add_input(p, many=True)
    add_config(p)
    add_json(p)
    p.add_argument("--report", metavar="OUT.html", help="write the full HTML report with the diagnosis (of the first FILE)")
    p.add_argument("--write-config", metavar="OUT.toml", help="write the improved model config")
    p.add_argument("--png", metavar="DIR", help="write before/after and residual-map figures into DIR")
    p.add_argument("--max-terms", type=int, default=3, help="most physics terms to add (default 3)")
    p.add_argument("--alpha", type=float, default=0.01, help="false-alarm probability of a ridge per map")
    add_reference(p)
    p.add_argument("--no-refit-levels", dest="calibrate_levels", action="store_false",
                   help="do not refit the levels of the model's terms (line amplitudes, mode participation) after the findings")
    add_force(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..compare import diagnose
    from ..config import write_config
    from ..io.atomic import check_output

    cfg = config_from(args)
    refs, ref_cfg = references_from(args)
    sources = (tuple(Path(f) for f in (*args.file, *args.reference)) + ((Path(args.config),) if args.config else ())
               + ((Path(args.reference_config),) if args.reference_config else ()))
    for out in (args.write_config, args.report, None if args.json in (None, "-") else args.json):
        if out:  # every output is checked before the (long) diagnosis runs
            check_output(Path(out), overwrite=args.force, sources=sources)
    recs = [open_recording(f, args.format, fs=args.fs) for f in args.file]
    tty = sys.stderr.isatty()

    def say(msg: str) -> None:
        if tty or args.verbose:
            print(f"vibkit diagnose: {msg}", file=sys.stderr)

    res = diagnose(recs, cfg, max_terms=args.max_terms, alpha=args.alpha, calibrate_levels=args.calibrate_levels,
                   reference=refs or None, reference_config=ref_cfg, progress=say)
    if args.write_config:
        write_config(res.config_after, args.write_config, overwrite=args.force)
        print(f"wrote {args.write_config}", file=sys.stderr)
    if args.png:
        import matplotlib.pyplot as plt

        from ..report import compare as figs
        from ._common import output_path, save_figure

        for i, _f in enumerate(res.findings):
            fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
            figs.plot_before_after(res, finding=i, ax=ax)
            save_figure(fig, output_path(args.png, "diagnose_finding", str(i + 1), ".png"), force=args.force)
        for c in res.before[0].channels:
            fig, axes = plt.subplots(2, 1, figsize=(9, 8), constrained_layout=True)
            figs.plot_residual_map(res.before[0], channel=c.channel, kind="order", ax=axes[0])
            figs.plot_residual_map(res.after[0], channel=c.channel, kind="order", ax=axes[1])
            # a channel name comes from the file: output_path keeps it a plain name inside --png
            save_figure(fig, output_path(args.png, "diagnose_residual_", c.channel, ".png"), force=args.force)
    if args.report:
        from ..io.atomic import atomic_write_bytes
        from ..report.full import write_report_html

        html = write_report_html(recs[0], cfg, diagnosis=res, progress=say)
        atomic_write_bytes(Path(args.report), html.encode("utf-8"), overwrite=args.force)
        print(f"wrote {args.report}", file=sys.stderr)
    if args.json is not None:
        emit_json(res.to_json(), args.json, force=args.force)
    else:
        names = ", ".join(args.file)
        if refs:
            print(f"rail transfer paths calibrated on {', '.join(args.reference)}")
        print(f"{names}: misfit {res.misfit_before:.2f} -> {res.misfit_after:.2f} dB^2")
        if not res.findings:
            print("no finding: the model explains the recording within its significance")
            from ..report.limits import limit_lines

            for line in limit_lines():  # what "no finding" leaves open: the weakest effects named
                print(line)
        for i, f in enumerate(res.findings, 1):
            print(f"{i}. {f.physics} {dict(f.parameters)} (misfit after {f.misfit_after:.2f})")
            print(f"   {f.evidence}")
        for f in res.corrections:  # a listed mode retuned: a parameter of the config, not left-out physics
            print(f"corrected: mode {f.parameters['replaces']!r} to {f.parameters.get('freq_hz')} Hz"
                  + (f", damping {f.parameters['damping_ratio']:.3f}" if f.parameters.get("damping_ratio") is not None else "")
                  + f" (misfit after {f.misfit_after:.2f})")
            print(f"   {f.evidence}")
        cal = res.calibration
        if cal is not None and cal.changes:
            print(f"levels refitted ({len(cal.changes)}): misfit {res.misfit_findings:.2f} -> {cal.misfit:.2f} dB^2; "
                  + ", ".join(f"{c['parameter']} " + (f"{c['ratio_db']:+.1f} dB" if c["ratio_db"] is not None else "-> 0")
                              + (" (sign changed)" if c.get("sign_changed") else "") for c in cal.changes))
    return 0
