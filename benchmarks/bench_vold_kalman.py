"""Speed of Vold–Kalman order extraction on a long record, against a plain order-tracking pass.

Run once: ``python3 benchmarks/bench_vold_kalman.py [--hours 1.0] [--bandwidth-hz 2]``. Prints one table.

The record: ``--hours`` of a 10 kHz channel holding wheel order 20 (amplitude 1) plus white noise
(RMS 0.5) over a 100 -> 350 km/h run-up. Timed in the same run:

1. ``extract_orders`` of order 20 (one order: the banded matrix is factored once and every block
   of 2^18 samples is two triangular solves), envelope error against the true amplitude;
2. ``extract_orders`` of two orders jointly (20 and 20.5: the complex Hermitian band system is
   built, factored and solved block by block by the compiled kernel, vibkit.dsp._vold_kalman_kernel);
3. the plain order-tracking pass it replaces: ``angle_resample`` (computed order tracking, 64
   samples/rev, anti-aliasing on) of the same channel;
4. one block of the two-order solve (2^18 samples + the overlap) by the compiled kernel and by LAPACK
   (``scipy.linalg.solveh_banded`` on the same band, what the kernel replaced), and their ratio.

Target (issue 16): one order over 1 h x 10 kHz in under 10 s.
"""

from __future__ import annotations

import argparse
import gc
import time

import numpy as np

from vibkit.dsp.orders import angle_resample
from vibkit.dsp.vold_kalman import extract_orders
from vibkit.recording import Channel
from vibkit.testing import runup_profile

FS = 10_000.0


def _one_block(x: np.ndarray, sp: object, bandwidth_hz: float, t_cot: float) -> tuple[str, float, str]:
    """One block of the two-order solve: compiled kernel against LAPACK on the same band (best of 3 each)."""
    from scipy.linalg import solveh_banded

    from vibkit.dsp import vold_kalman as vk
    from vibkit.dsp._vold_kalman_kernel import joint_envelopes

    ov = int(np.ceil(10 * vk.time_constant_s(bandwidth_hz) * FS))
    n = (1 << 18) + 2 * ov
    t = np.arange(n) / FS
    revs = sp.wheel_revs_at(t)  # type: ignore[attr-defined]
    cyc = np.vstack([20.0 * revs, 20.5 * revs])
    r2 = vk.weighting(bandwidth_hz, FS) ** 2
    frac = cyc - np.floor(cyc)
    work: dict = {}
    joint_envelopes(x[:n], frac, r2, vk._difference_coefficients(2), work)  # compiled, work arrays touched
    t_k = t_l = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        a = joint_envelopes(x[:n], frac, r2, vk._difference_coefficients(2), work)
        t_k = min(t_k, time.perf_counter() - t0)
        t0 = time.perf_counter()
        rhs = (np.exp(-2j * np.pi * frac) * x[None, :n]).T.reshape(-1)
        b = solveh_banded(vk._band_upper(n, 2, r2, frac), rhs, check_finite=False).reshape(n, 2).T
        t_l = min(t_l, time.perf_counter() - t0)
    diff = np.abs(a - b).max() / np.abs(b).max()
    return ("one 2-order block: kernel", t_k, f"LAPACK {t_l:.3f} s, {t_l / t_k:.2f}x; relative difference {diff:.1e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--bandwidth-hz", type=float, default=2.0)
    args = ap.parse_args()
    dur = args.hours * 3600.0
    sp = runup_profile(100.0, 350.0, dur, n=20_001)
    n = round(dur * FS)
    x = np.empty(n)
    rng = np.random.default_rng(0)
    step = 1 << 22
    for i0 in range(0, n, step):  # built in pieces: the phase array of a whole hour is not needed
        t = np.arange(i0, min(n, i0 + step)) / FS
        x[i0:i0 + t.size] = np.cos(2 * np.pi * 20.0 * sp.wheel_revs_at(t)) + 0.5 * rng.normal(size=t.size)
    ch = Channel("GB_Z", x, FS, "m/s^2", "acceleration")
    rows = []
    gc.collect()
    t0 = time.perf_counter()
    e = extract_orders(ch, sp, [20.0], bandwidth_hz=args.bandwidth_hz)
    t_one = time.perf_counter() - t0
    a = e.components[0].amplitude
    inner = slice(len(a) // 100, -len(a) // 100)
    rows.append(("VK, 1 order", t_one, f"envelope error max {np.abs(a[inner] - 1).max() * 100:.2f} %"))
    gc.collect()
    t0 = time.perf_counter()
    extract_orders(ch, sp, [20.0, 20.5], bandwidth_hz=args.bandwidth_hz)
    t_two = time.perf_counter() - t0
    rows.append(("VK, 2 orders jointly", t_two, ""))
    gc.collect()
    t0 = time.perf_counter()
    ang = angle_resample(ch, sp, samples_per_rev=64)
    t_cot = time.perf_counter() - t0
    rows.append(("angle_resample (COT), 64/rev", t_cot, f"{ang.values.size} angle samples"))
    rows.append(_one_block(x, sp, args.bandwidth_hz, t_cot))
    print(f"{args.hours:g} h x {FS / 1e3:g} kHz = {n / 1e6:.1f} M samples, bandwidth {args.bandwidth_hz:g} Hz "
          f"(time constant {e.time_constant_s:.3g} s)")
    print(f"{'pass':32s} {'seconds':>8s} {'/ COT':>7s}  note")
    for name, sec, note in rows:
        print(f"{name:32s} {sec:8.2f} {sec / t_cot:7.2f}  {note}")
    print(f"target: 1 order < 10 s per hour: {'met' if t_one / args.hours < 10 else 'NOT met'}")


if __name__ == "__main__":
    main()
