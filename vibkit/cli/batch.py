"""``vibkit batch PATH... -o OUT_DIR [--config M.toml] [--analyses ...] [--workers N] [--scheduler ADDRESS]``."""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path
from typing import Any

from ..analysis import ANALYSES
from ..errors import ParameterError
from ._common import add_force, emit_json

SCHEDULER_TIMEOUT_S = 10.0


def add_parser(sub: argparse._SubParsersAction) -> None:
    from ..batch import DEFAULT_ANALYSES

    p = sub.add_parser("batch", help="many recordings through the analyses on dask.distributed",
                       description="Every recording under PATH (files, folders searched recursively, globs) through the "
                                   "named analyses, one dask task per recording: OUT_DIR/summary.parquet and summary.csv "
                                   "(one row per recording) and OUT_DIR/<stem>/<analysis>.json, the JSON of the single-file "
                                   "verb. A rerun skips the recordings whose results exist for the same file (sha256), "
                                   "config and analyses. docs/batch.md says how to run it on a cluster.")
    p.add_argument("paths", nargs="+", metavar="PATH", help="recording files, folders or globs")
    p.add_argument("-o", "--out", required=True, metavar="OUT_DIR", help="folder of the results")
    p.add_argument("--config", metavar="M.toml",
                   help="config of every recording (default: NAME.toml beside each recording, else the seed gearbox)")
    p.add_argument("--analyses", default=",".join(DEFAULT_ANALYSES), metavar="A,B,...",
                   help=f"comma-separated, of {','.join(ANALYSES)} (default {','.join(DEFAULT_ANALYSES)})")
    p.add_argument("--extract-orders", default=None, metavar="ORDER[,ORDER...]",
                   help="the wheel orders the extract analysis extracts jointly (Vold-Kalman, 2 Hz band, on the first "
                        "response channel; as vibkit orders --extract); required with --analyses ...,extract")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="workers of the local cluster (default: the machine's cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing dask cluster (tcp://host:8786) instead of a local one")
    p.add_argument("--json", nargs="?", const="-", default=None, metavar="OUT",
                   help='print {"summary", "n_ok", "n_error", "seconds"} as JSON (or write it to OUT)')
    add_force(p)
    p.set_defaults(func=run)


def _options(args: argparse.Namespace, names: tuple[str, ...]) -> dict[str, Any]:
    """The analyses' options the command line gives: ``--extract-orders`` for extract."""
    if args.extract_orders is None:
        return {}
    if "extract" not in names:
        raise ParameterError("--extract-orders is an option of the extract analysis: add extract to --analyses")
    from ..analysis import ExtractOptions
    from .orders_extract import parse_orders

    return {"extract": ExtractOptions(orders=tuple(parse_orders(args.extract_orders, option="--extract-orders")))}


def connect(address: str) -> Any:
    """A dask Client of the scheduler at `address`; one-line error when it does not answer within 10 s."""
    from dask.distributed import Client

    try:
        return Client(address, timeout=f"{SCHEDULER_TIMEOUT_S:g}s")
    except (OSError, TimeoutError) as exc:
        raise ParameterError(f"--scheduler {address}: no dask scheduler answers within {SCHEDULER_TIMEOUT_S:g} s "
                             f"({type(exc).__name__})") from None
    except ValueError as exc:
        raise ParameterError(f"--scheduler {address}: not a scheduler address ({exc})") from None


def run(args: argparse.Namespace) -> int:
    from .. import batch

    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers {args.workers} must be >= 1")
    if args.workers is not None and args.scheduler:
        raise ParameterError("--workers sets the size of a local cluster; the cluster of --scheduler has its own workers")
    names = batch.parse_analyses(args.analyses)
    options = batch.check_options(names, _options(args, names))
    files = batch.expand_paths(args.paths)  # refused before a cluster starts
    out = Path(args.out)
    batch.check_out_dir(out, args.config, force=args.force)
    import distributed  # noqa: F401 - its import configures its loggers; quieten them after

    for name in ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.worker", "distributed.core"):
        logging.getLogger(name).setLevel(logging.ERROR)
    t0 = time.monotonic()
    client = cluster = None
    if args.scheduler:
        client = connect(args.scheduler)
    else:
        import os

        from dask.distributed import Client, LocalCluster

        n = max(1, min(args.workers or (os.cpu_count() or 1), len(files)))
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
        client = Client(cluster)
    try:
        print(f"vibkit batch: {len(files)} recordings, analyses {','.join(names)}, "
              f"{len(client.scheduler_info().get('workers', {}))} workers; dashboard {client.dashboard_link}",
              file=sys.stderr)
        bar = _bar(len(files))
        failed = [0]

        def progress(row: dict[str, Any], done: int, total: int) -> None:
            failed[0] += row["status"] != "ok"
            if bar is not None:
                bar.set_postfix_str(f"failed {failed[0]}", refresh=False)
                bar.update(1)
            elif row["status"] != "ok":
                print(f"vibkit batch: {row['file']}: {row['error']}", file=sys.stderr)

        try:
            df = batch.run(files, args.config, names, client, out_dir=out, force=args.force, progress=progress,
                           options=options)
        finally:
            if bar is not None:
                bar.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    n_err = int((df["status"] != "ok").sum())
    n_skip = int(df["skipped"].sum())
    secs = round(time.monotonic() - t0, 3)
    summary = out / "summary.parquet"
    if args.json is not None:
        emit_json({"summary": str(summary), "n_ok": len(df) - n_err, "n_error": n_err, "seconds": secs,
                   "n_skipped": n_skip, "csv": str(out / "summary.csv")}, args.json, force=True)
    if args.json != "-":
        print(f"{len(df)} recordings: {len(df) - n_err} ok ({n_skip} already done), {n_err} failed, {secs:.1f} s; "
              f"summary {summary}")
        for r in df[df["status"] != "ok"].itertuples():
            print(f"  error {r.file}: {r.error}")
    return 0


def _bar(total: int) -> Any:
    """A tqdm bar (recordings done, failed, ETA) on a terminal; None otherwise."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="rec", desc="vibkit batch", file=sys.stderr, dynamic_ncols=True)
