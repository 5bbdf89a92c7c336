#!/usr/bin/env python3
"""The diagnosis against recordings it was not developed on: first finding vs the expected answer.

    python3 benchmarks/validate_diagnosis.py [CASE_DIR_OR_ROOT ...] [--generate-b DIR] [--workers N] [--md OUT.md]

Each case folder holds ``config.toml``, ``truth.json`` (``expected: {physics, key, tolerance}``, optional
``recordings: [...]``) and the recording(s) (``recording.uff`` by default) — the layout of the outside
validation set (``../shared/validation``) and of virtual test B (``recordings/virtual_test_b``, written
with ``--generate-b DIR``). For every case it runs ``vibkit.compare.diagnose`` with the case's config
as an analyst would start from, and prints one row: the expected physics and key, the first finding and
its key, whether it is right (physics and key within the truth's tolerance; a control must give no
finding), the misfit before and after, and the time. Nothing here sets a threshold: it only reports.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _case_dirs(paths: list[Path]) -> list[Path]:
    out = []
    for p in paths:
        if (p / "truth.json").exists():
            out.append(p)
        else:
            out.extend(sorted(d for d in p.iterdir() if (d / "truth.json").exists()))
    return out


def _key_ok(physics: str, got: dict, key: dict, tol: dict) -> bool:
    if physics == "wheel_polygonization":
        return sorted(int(o) for o in got.get("orders", [])) == sorted(int(o) for o in key["orders"])
    if physics == "structural_mode":
        return abs(float(got.get("freq_hz", float("nan"))) - float(key["freq_hz"])) <= float(tol.get("freq_hz", 0.0))
    if physics == "mesh_harmonics":
        return int(key["harmonic"]) in [int(h) for h in got.get("harmonics", [])]
    if physics == "motor_torque_ripple":
        return int(got.get("harmonic", -1)) == int(key["harmonic"])
    if physics == "gear_eccentricity":
        return got.get("shaft") == key["shaft"]
    if physics == "contact_loss":
        return int(got.get("polygon_order", -1)) == int(key["polygon_order"])
    if physics == "torque_dependent_stiffness":
        peaks = sorted(float(v) for v in (got.get("peaks_hz") or {}).values())
        if len(peaks) < 2 or "shift_pct" not in key:
            return len(peaks) >= 2
        shift = 100.0 * (peaks[-1] - peaks[0]) / peaks[0]
        return abs(shift - float(key["shift_pct"])) <= float(tol.get("shift_pct", 0.0))
    return True  # wheelset_flexibility and the like: the physics is the key


def _key_text(physics: str, p: dict) -> str:
    keys = {"wheel_polygonization": "orders", "structural_mode": "freq_hz", "mesh_harmonics": "harmonics",
            "motor_torque_ripple": "harmonic", "gear_eccentricity": "shaft", "contact_loss": "polygon_order",
            "torque_dependent_stiffness": "peaks_hz"}
    k = keys.get(physics)
    return f"{k}={p.get(k)}" if k and k in p else ""


def run_case(case: Path) -> dict:
    import warnings

    from vibkit.compare import diagnose
    from vibkit.config import load_config
    from vibkit.io import load

    truth = json.loads((case / "truth.json").read_text())
    exp = truth["expected"]
    files = truth.get("recordings", ["recording.uff"])
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            recs = [load(case / f) for f in files]
            res = diagnose(recs, load_config(case / "config.toml"))
    except Exception as exc:  # a case that cannot run is a row with its error
        return {"case": case.name, "expected": exp["physics"], "error": f"{type(exc).__name__}: {exc}"}
    first = res.findings[0] if res.findings else None
    got = first.physics if first else "none"
    params = dict(first.parameters) if first else {}
    if exp["physics"] == "none":
        ok = first is None
    else:
        ok = got == exp["physics"] and _key_ok(got, params, exp.get("key", {}), exp.get("tolerance", {}))
    return {"case": case.name, "expected": exp["physics"], "expected_key": exp.get("key", {}), "first": got,
            "first_key": _key_text(got, params), "others": [f.physics for f in res.findings[1:]], "ok": ok,
            "misfit_before": res.misfit_before, "misfit_after": res.misfit_after,
            "seconds": time.perf_counter() - t0}


def table(rows: list[dict]) -> str:
    lines = ["| case | expected | first finding | key | right | then | misfit before -> after | s |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['case']} | {r['expected']} | error: {r['error']} | | no | | | |")
            continue
        key = json.dumps(r["expected_key"]) if r["expected_key"] else ""
        lines.append(f"| {r['case']} | {r['expected']} {key} | {r['first']} | {r['first_key']} | "
                     f"{'yes' if r['ok'] else '**no**'} | {', '.join(r['others'])} | "
                     f"{r['misfit_before']:.1f} -> {r['misfit_after']:.1f} | {r['seconds']:.0f} |")
    n_ok = sum(1 for r in rows if r.get("ok"))
    lines.append(f"\n{n_ok} of {len(rows)} right.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="*", type=Path, help="case folders or folders of case folders")
    ap.add_argument("--generate-b", type=Path, metavar="DIR", help="write virtual test B's cases there and add them")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--md", type=Path, help="also write the table to this file")
    args = ap.parse_args(argv)
    paths = list(args.paths)
    if args.generate_b is not None:
        pkg = ROOT / "recordings" / "virtual_test_b"
        spec = importlib.util.spec_from_file_location("virtual_test_b", pkg / "__init__.py",
                                                      submodule_search_locations=[str(pkg)])
        mod = importlib.util.module_from_spec(spec)
        sys.modules["virtual_test_b"] = mod
        spec.loader.exec_module(mod)
        mod.generate(args.generate_b)
        paths.append(args.generate_b)
    cases = _case_dirs(paths)
    if not cases:
        ap.error("no case folder (with truth.json) given")
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        rows = list(pool.map(run_case, cases))
    out = table(rows)
    print(out)
    if args.md is not None:
        write_text_atomic(args.md, out + "\n")
    return 0


def write_text_atomic(path: Path, text: str) -> None:
    """`text` into `path` through a temporary file and a rename (never a half-written table)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


if __name__ == "__main__":
    raise SystemExit(main())
