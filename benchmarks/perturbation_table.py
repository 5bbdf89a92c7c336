#!/usr/bin/env python3
"""Does the first finding survive an analyst's config that is off? Eight random perturbations per case.

    python3 benchmarks/perturbation_table.py CASE_DIR [CASE_DIR ...] [--n 8] [--seed 0] [--workers 2] [--md OUT.md]

Case folders as in ``validate_diagnosis.py`` (config.toml, truth.json, recording(s)). Each perturbation
draws, independently per mode and channel: the mode participations x 10^(U(-10, 10)/20) (+-10 dB; a
participation the config leaves out starts from the model's default), damping ratios x 2^U(-1, 1)
(x0.5-2), mode frequencies x (1 + U(-3, 3) %), every acceleration channel's sensitivity x 2^U(-1, 1)
(x0.5-2, applied to the recording) and the wheel radius x (1 + U(-0.5, 0.5) %). The rule of issue 14:
the first finding stays right in at least 7 of 8 (a control: no finding in all 8). Prints one row per
case: the expected physics, how many perturbations kept it first, and what the others gave.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from validate_diagnosis import _case_dirs, _key_ok, write_text_atomic


def perturb(config, rec_list, rng):
    """(config, recordings) with one random draw of the perturbations of the module docstring."""
    from vibkit.testing import perturb_analysis

    return perturb_analysis(config, rec_list, rng)


def run_one(args: tuple[Path, int, int]) -> dict:
    import warnings

    from vibkit.compare import diagnose
    from vibkit.config import load_config
    from vibkit.io import load

    case, seed, k = args
    truth = json.loads((case / "truth.json").read_text())["expected"]
    rng = np.random.default_rng([seed, k])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        recs = [load(case / f) for f in json.loads((case / "truth.json").read_text()).get("recordings", ["recording.uff"])]
        cfg, recs = perturb(load_config(case / "config.toml"), recs, rng)
        try:
            res = diagnose(recs, cfg)
        except Exception as exc:  # a perturbation the model refuses is a row with its error
            return {"case": case.name, "k": k, "first": f"error: {exc}", "ok": False}
    first = res.findings[0] if res.findings else None
    got = first.physics if first else "none"
    if truth["physics"] == "none":
        ok = first is None
    else:
        ok = got == truth["physics"] and _key_ok(got, dict(first.parameters), truth.get("key", {}), truth.get("tolerance", {}))
    short = {k_: v for k_, v in dict(first.parameters).items() if k_ in ("freq_hz", "replaces", "orders", "harmonic",
                                                                       "harmonics", "shaft", "mode")} if first else {}
    return {"case": case.name, "k": k, "first": got, "ok": ok, "expected": truth["physics"],
            "detail": got + (" " + json.dumps(short, default=str) if short else "")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="+", type=Path)
    ap.add_argument("--n", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--md", type=Path)
    args = ap.parse_args(argv)
    cases = _case_dirs(args.paths)
    jobs = [(c, args.seed, k) for c in cases for k in range(args.n)]
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        rows = list(pool.map(run_one, jobs))
    lines = ["| case | expected | kept first (of n) | rule (>= 7/8; control 8/8) | the others gave |", "|---|---|---|---|---|"]
    for c in cases:
        mine = [r for r in rows if r["case"] == c.name]
        n_ok = sum(r["ok"] for r in mine)
        need = len(mine) if mine and mine[0].get("expected") == "none" else int(np.ceil(7 / 8 * len(mine)))
        others = "; ".join(r.get("detail", r["first"]) for r in mine if not r["ok"])
        lines.append(f"| {c.name} | {mine[0].get('expected', '?') if mine else '?'} | {n_ok}/{len(mine)} | "
                     f"{'holds' if n_ok >= need else '**fails**'} | {others} |")
    out = "\n".join(lines)
    print(out)
    if args.md is not None:
        write_text_atomic(args.md, out + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
