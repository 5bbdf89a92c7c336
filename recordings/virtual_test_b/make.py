"""Generate virtual test B: ``python3 recordings/virtual_test_b/make.py OUT_DIR [--only CASE ...] [--list]``."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import virtual_test_b as vtb


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out_dir", nargs="?", help="folder to write OUT_DIR/CASE/ into")
    ap.add_argument("--only", nargs="+", metavar="CASE", help="generate only these cases")
    ap.add_argument("--list", action="store_true", help="print case id, physics and key, and exit")
    args = ap.parse_args(argv)
    if args.list:
        print("\n".join(vtb.listing()))
        return 0
    if not args.out_dir:
        ap.error("OUT_DIR is required (or --list)")
    try:
        for cid in args.only or []:
            vtb.case(cid)
    except KeyError as exc:
        ap.error(str(exc.args[0]))
    for c in ([vtb.case(i) for i in args.only] if args.only else vtb.CASES):
        t0 = time.perf_counter()
        folder = vtb.write_case(c, args.out_dir)
        print(f"{folder}  ({time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
