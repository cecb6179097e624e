"""Pool tables of scripts/compare_lfdem.py over independent configurations of one state point.

    python scripts/pool_lfdem.py TABLE1 TABLE2 [...] [--out POOLED]

Each table compares one configuration in both codes. For each observable and each code the
pooled value is the mean x̄ of the n runs' values, with two errors:
- 'runs': s/√n, s the standard deviation of the n values (the spread between trajectories,
  which is what a state point's error is; n − 1 degrees of freedom);
- 'blocks': √(Σ se²)/n from each run's block errors (what the single tables assume).
diff/σ uses, per code, the larger of the two (with n = 2 the run spread has one degree of
freedom and may come out small by chance). Rows without an error in every table are left out.
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np


def parse_value(text: str) -> tuple[float, float]:
    text = text.strip()
    if "±" in text:
        v, e = text.split("±")
        return float(v), float(e)
    try:
        return float(text), math.nan
    except ValueError:
        return math.nan, math.nan


def read_table(path: str) -> dict[str, tuple[tuple[float, float], tuple[float, float]]]:
    """observable -> ((ours, se), (LF-DEM, se)) from compare_lfdem's fixed-width table."""
    rows = {}
    with open(path) as fh:
        for line in fh:
            if line.startswith("#") or line.startswith("observable") or not line.strip():
                continue
            name, rest = line[:22].strip(), line[22:]
            rows[name] = (parse_value(rest[:22]), parse_value(rest[22:44]))
    return rows


def pool(values: list[tuple[float, float]]) -> tuple[float, float, float]:
    """(mean, runs error, blocks error) of [(value, se), ...]."""
    x = np.array([v for v, _ in values])
    se = np.array([e for _, e in values])
    n = len(x)
    runs = float(np.std(x, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return float(x.mean()), runs, float(math.sqrt(np.sum(se**2)) / n)


def pooled_rows(tables: list[dict]) -> list[tuple]:
    out = []
    for key in tables[0]:
        if not all(key in t for t in tables):
            continue
        ours = [t[key][0] for t in tables]
        ref = [t[key][1] for t in tables]
        if any(math.isnan(v) or math.isnan(e) for v, e in ours + ref):
            continue
        mo, ro, bo = pool(ours)
        ml, rl, bl = pool(ref)
        err = math.hypot(max(ro, bo), max(rl, bl))
        out.append((key, (mo, ro, bo), (ml, rl, bl), (mo - ml) / err if err > 0 else math.nan))
    return out


def fmt(m: float, r: float, b: float) -> str:
    return f"{m:.4g} ± {r:.2g} | {b:.2g}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("tables", nargs="+")
    ap.add_argument("--out")
    a = ap.parse_args(argv)
    if len(a.tables) < 2:
        ap.error("give at least two tables (independent configurations)")
    tables = [read_table(p) for p in a.tables]
    lines = [f"# pooled over {len(tables)} configurations: " + ", ".join(a.tables),
             "# value ± runs error (s/√n) | blocks error (√Σse²/n); diff/σ with the larger "
             "error per code",
             f"{'observable':<22} {'hpc_lfdem':>28} {'LF-DEM':>28} {'diff/σ':>7}"]
    for key, o, r, d in pooled_rows(tables):
        lines.append(f"{key:<22} {fmt(*o):>28} {fmt(*r):>28} {d:+7.1f}")
    text = "\n".join(lines)
    print(text)
    if a.out:
        with open(a.out, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
