"""Throughput of ``vibkit batch`` on this machine: 1 and 2 workers, per-recording cost, scheduler overhead.

Run once: ``python3 benchmarks/bench_batch.py [--recordings 8] [--minutes 2] [--analyses info,intensity,polygon]``.

Synthesises `recordings` MCAP files (a tacho at 10 kHz and three accelerometers at 10 kHz, a
100 -> 250 km/h run-up of `minutes`), then runs the batch (vibkit.batch.run) on a LocalCluster of 1
and of 2 worker processes (one thread each) and prints, per cluster size: the wall time, the sum of
the per-recording times the workers measured (summary column ``seconds``), the throughput, the
speed-up and the overhead (wall - sum / workers: cluster start, scheduling, result transfer).
A second run on the same OUT_DIR measures the resume (every recording skipped). The numbers feed
the throughput model of docs/batch.md.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

from vibkit import batch
from vibkit.testing import write_runup_mcap


def synthesise(path: Path, minutes: float, seed: int) -> None:
    """A run-up written block by block (one second at a time): never the whole record in memory."""
    write_runup_mcap(path, minutes=minutes, seed=seed, metadata={"test": path.stem})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", type=int, default=8)
    ap.add_argument("--minutes", type=float, default=2.0)
    ap.add_argument("--analyses", default="info,intensity,polygon")
    args = ap.parse_args()
    from dask.distributed import Client, LocalCluster

    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "campaign"
        src.mkdir()
        t0 = time.perf_counter()
        for i in range(args.recordings):
            synthesise(src / f"run_{i:03d}.mcap", args.minutes, i)
        size = sum(p.stat().st_size for p in src.iterdir()) / 1e6
        print(f"{args.recordings} recordings of {args.minutes:g} min, 4 channels at 10 kHz ({size:.0f} MB of MCAP), "
              f"synthesised in {time.perf_counter() - t0:.1f} s; analyses {args.analyses}")
        base = None
        for n in (1, 2):
            t_c = time.perf_counter()
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0")
            client = Client(cluster)
            t_start = time.perf_counter() - t_c
            out = Path(tmp) / f"out{n}"
            t1 = time.perf_counter()
            df = batch.run([src], None, args.analyses, client, out_dir=out)
            wall = time.perf_counter() - t1
            t2 = time.perf_counter()
            again = batch.run([src], None, args.analyses, client, out_dir=out)
            resume = time.perf_counter() - t2
            rss = max(w["metrics"].get("memory", 0) for w in client.scheduler_info()["workers"].values()) / 1e6
            client.close()
            cluster.close()
            work = float(df["seconds"].sum())
            base = base or wall
            assert (df["status"] == "ok").all(), df["error"].tolist()
            assert again["skipped"].all()
            print(f"{n} worker(s): cluster start {t_start:5.1f} s, batch {wall:6.1f} s "
                  f"({args.recordings / wall * 3600:6.0f} recordings/h), per recording {work / len(df):5.2f} s of work, "
                  f"speed-up {base / wall:4.2f}x, overhead {wall - work / n:5.1f} s, resume {resume:4.1f} s, "
                  f"worker memory now {rss:5.0f} MB")
    print(f"driver peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3:.0f} MB")


if __name__ == "__main__":
    main()
