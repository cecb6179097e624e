"""Steps per strain unit of every finished point of study workspaces, over the sampled
window (past the transient): the numbers behind hpc_lfdem/cost.py's table. From the
snapshots' step and strain (so timeseries_every does not matter); a point's landing
steps of length 0 are counted, as they cost a solve. Prints a table (a row per run), then
the table as cost.STEPS_PER_STRAIN takes it: the mean over the runs (seeds, or the same
point in two workspaces) of each (μ, σ, φ).

    python scripts/steps_per_strain.py runs/pilot runs/flow [--out T]
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from hpc_lfdem import open_run, study


def measure(workdir: str) -> list[tuple]:
    """(μ, σ, φ, N, steps per strain) of each finished point."""
    settings, points = study.open_workspace(workdir)
    out = []
    for p in points:
        if study.point_status(workdir, p, settings) != "finished":
            continue
        with open_run(os.path.join(study.point_dir(workdir, p), "run.h5")) as run:
            snaps = run.snapshots
            g = np.abs(snaps.strains())
            k = int(np.searchsorted(g, settings["transient"]))
            if len(snaps) - k < 2:
                continue
            a, b = snaps[k], snaps[len(snaps) - 1]
            out.append((p.mu, p.stress, p.phi, p.N, (b.step - a.step) / (g[-1] - g[k])))
    return out


def cost_table(rows) -> dict:
    """(μ, σ, N) -> [(φ, mean steps per strain over the runs of that φ), ...] by φ. The
    table of cost.py is one size's (N = 500): other sizes get entries of their own, never
    averaged in. φ is rounded to 6 digits so that a computed φ meets its literal."""
    runs = {}
    for m, s, f, n, x in rows:
        runs.setdefault((m, s, n), {}).setdefault(round(f, 6), []).append(x)
    return {k: [(f, float(np.mean(xs))) for f, xs in sorted(v.items())]
            for k, v in runs.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("workdirs", nargs="+")
    ap.add_argument("--out", help="also write the table here")
    a = ap.parse_args(argv)
    rows = sorted(r for w in a.workdirs for r in measure(w))
    lines = [f"# {' '.join(a.workdirs)}", f"{'mu':>6} {'sigma':>7} {'phi':>7} {'N':>6} "
             f"{'steps/strain':>13}"]
    lines += [f"{m:6g} {s:7g} {f:7.4f} {n:6d} {x:13.0f}" for m, s, f, n, x in rows]
    table = cost_table(rows)
    lines.append("# as cost.STEPS_PER_STRAIN (mean over the runs of a point; its table is "
                 "N = 500's, other sizes are marked):")
    lines += [f"#   ({m!r}, {s!r}): ({', '.join(f'({f:g}, {x:.0f})' for f, x in v)},),"
              + (f"  # N = {n}, not the table's size" if n != 500 else "")
              for (m, s, n), v in table.items()]
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    if a.out:
        with open(a.out, "w", encoding="utf-8") as fh:
            fh.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
