"""Compare two benchmark tables cell by cell: did a change alter any outcome or metric?

    python benchmarks/compare_results.py OLD/results.csv NEW/results.csv [--rtol 1e-6]

Cells are matched by (task, controller, robot, condition, seed). A cell differs when its success
or failure reason changed, or a metric differs by more than ``rtol`` relative (``atol`` absolute
below it). Timing columns (step times, real-time factor, wall time) are never compared: they measure the machine.
Prints one line per difference and a summary; exits 1 if any cell differs or is missing.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys

KEY = ("task", "controller", "robot", "condition", "seed")
SKIP = {"step_us_median", "step_us_p99", "rtf", "wall_time_s", "extra"}
OUTCOME = ("success", "fell", "failure")


def _read(path: str) -> dict[tuple, dict[str, str]]:
    with open(path, newline="") as fh:
        return {tuple(row[k] for k in KEY): row for row in csv.DictReader(fh)}


def _num(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def compare(old: dict, new: dict, rtol: float, atol: float) -> list[str]:
    """One line per difference between the two tables (empty: the same outcomes and metrics)."""
    out = []
    for key in sorted(old.keys() | new.keys()):
        name = "/".join(key)
        if key not in new:
            out.append(f"{name}: missing in the new table")
            continue
        if key not in old:
            out.append(f"{name}: new cell")
            continue
        a, b = old[key], new[key]
        for col in OUTCOME:
            if a.get(col, "") != b.get(col, ""):
                out.append(f"{name}: {col} {a.get(col)!r} -> {b.get(col)!r}")
        for col in sorted(set(a) & set(b) - SKIP - set(KEY) - set(OUTCOME)):
            x, y = _num(a[col]), _num(b[col])
            if x is None or y is None:
                if a[col] != b[col]:
                    out.append(f"{name}: {col} {a[col]!r} -> {b[col]!r}")
                continue
            if math.isnan(x) and math.isnan(y):
                continue
            if not abs(x - y) <= atol + rtol * max(abs(x), abs(y)):
                rel = abs(x - y) / max(abs(x), abs(y), 1e-300)
                out.append(f"{name}: {col} {x:.9g} -> {y:.9g} (rel {rel:.2e})")
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("old")
    p.add_argument("new")
    p.add_argument("--rtol", type=float, default=1e-6)
    p.add_argument("--atol", type=float, default=1e-12)
    args = p.parse_args(argv)
    old, new = _read(args.old), _read(args.new)
    diffs = compare(old, new, args.rtol, args.atol)
    for line in diffs:
        print(line)
    cells = {d.split(":")[0] for d in diffs}
    print(f"{len(old)} cells before, {len(new)} after; {len(cells)} differ (rtol {args.rtol:g})")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
