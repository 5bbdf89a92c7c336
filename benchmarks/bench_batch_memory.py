"""Peak memory of one batch worker on a long, wide recording (issue 15 item 3).

Run once: ``python3 benchmarks/bench_batch_memory.py [--minutes 60] [--channels 32] [--fs 25600]
[--analyses info,intensity,polygon]``.

Writes an MCAP recording block by block (one second at a time, so the benchmark itself never holds
it): a 90 pulse/rev tacho (uint8) and `channels` float32 accelerometers (GB_Z vertical, the others
x/y), on a 100 -> 300 km/h run-up. It then runs the batch's per-recording task
(``vibkit.batch.process_recording``, what a dask worker runs) in a fresh process and reports that
process's peak RSS (``ru_maxrss``). Next to it are the recording's size in float32, one channel's
size, and the task's time.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vibkit.testing import write_runup_mcap


def synthesise(path: Path, minutes: float, n_ch: int, fs: float) -> None:
    names = ["GB_Z"] + [f"CH{k:02d}_{'XY'[k % 2]}" for k in range(1, n_ch)]
    write_runup_mcap(path, minutes=minutes, fs=fs, channels=names, v1_kmh=300.0, noise_rms=0.3, phase_step=0.0,
                     metadata={"test": "memory benchmark"})


_TASK = """
import json, resource, sys, time
from vibkit.batch import _ConfigSpec, process_recording
t0 = time.perf_counter()
row = process_recording(sys.argv[1], sys.argv[2], "run", sys.argv[3].split(","), _ConfigSpec(), "beside-or-seed")
row["task_s"] = time.perf_counter() - t0
row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
print(json.dumps(row))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--channels", type=int, default=32)
    ap.add_argument("--fs", type=float, default=25_600.0)
    ap.add_argument("--analyses", default="info,intensity,polygon")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.mcap"
        t0 = time.perf_counter()
        synthesise(path, args.minutes, args.channels, args.fs)
        n = round(args.minutes * 60 * args.fs)
        print(f"{args.minutes:g} min x {args.channels} ch x {args.fs:g} Hz + tacho: {path.stat().st_size / 1e9:.2f} GB of "
              f"MCAP written in {time.perf_counter() - t0:.0f} s; float32 whole {n * args.channels * 4 / 1e9:.2f} GB, "
              f"one channel {n * 4 / 1e6:.0f} MB (float64 {n * 8 / 1e6:.0f} MB)", flush=True)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).resolve().parents[1]), *sys.path]))
        out = subprocess.run([sys.executable, "-c", _TASK, str(path), str(Path(tmp) / "out"), args.analyses],
                             capture_output=True, text=True, env=env, check=True)
        row = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"worker task ({args.analyses}): {row['task_s']:.0f} s, status {row['status']} {row['error']}, "
              f"channels read {row['channels_read']}, peak RSS {row['peak_rss_mb']:.0f} MB")
    print(f"(this driver's own peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3:.0f} MB)")


if __name__ == "__main__":
    main()
