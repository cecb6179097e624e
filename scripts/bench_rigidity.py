"""Benchmark the rigid-cluster analysis: milliseconds per snapshot against N.

Without --run, contact networks are generated (docs/rigidity.md, "Benchmark"): the engine's
random bidisperse packing (radii 1 and 1.4, equal area fractions, overlaps relaxed) at area
fraction --phi in a periodic square box; the --z * N / 2 pairs with the smallest gaps are the
contacts, each one sliding with probability --sliding. With --run RUN.h5, the contact
networks of that run file's snapshots are used instead.

    python scripts/bench_rigidity.py [--sizes 750 1000 ...] [--repeats 5] [--run RUN.h5 ...]
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from hpc_lfdem.rigidity import rigid_clusters
from hpc_lfdem.rigidity.clusters import bonds_from_state
from hpc_lfdem.rigidity.synthetic import packing_network


def networks_from_runs(paths):
    import h5py

    for path in paths:
        with h5py.File(path, "r") as f:
            for name in sorted(f["snapshots"]):
                g = f["snapshots"][name]
                state = g["contact_state"][()]
                yield (g["position"].shape[0], g["contact_i"][()], g["contact_j"][()],
                       bonds_from_state(state))


def time_one(n, i, j, sliding=None, bonds=None, repeats=5):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = rigid_clusters(n, i, j, sliding, bonds=bonds)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times)), r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[750, 1000, 2000, 4000, 8000])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=3, help="generated networks per size")
    ap.add_argument("--phi", type=float, default=0.79)
    ap.add_argument("--z", type=float, default=4.0, help="contacts per particle")
    ap.add_argument("--sliding", type=float, default=0.3)
    ap.add_argument("--run", nargs="+", help="run files whose snapshots to time instead")
    ap.add_argument("--out", default="bench_results/rigidity.txt")
    args = ap.parse_args(argv)
    rigid_clusters(3, [0, 1, 0], [1, 2, 2], [False] * 3)  # compile / load cache
    lines = [f"# rigid_clusters, median of {args.repeats} repeats, one core",
             f"{'N':>6} {'M':>7} {'ms':>9} {'ms/1000N':>9} {'largest':>8} {'m_rig':>6} "
             f"{'n_red':>6}"]
    rows = []
    if args.run:
        lines[0] += "; contact networks of the run files' snapshots, median over snapshots"
        per_n: dict[int, list] = {}
        for n, i, j, bonds in networks_from_runs(args.run):
            ms, r = time_one(n, i, j, bonds=bonds, repeats=args.repeats)
            per_n.setdefault(n, []).append((n, i.size, ms, r))
        for n in sorted(per_n):
            per = sorted(per_n[n], key=lambda t: t[2])
            rows.append(per[len(per) // 2])
    else:
        lines[0] += (f"; generated: phi={args.phi} z={args.z} sliding={args.sliding}, "
                     f"median over {args.seeds} networks")
        for n in args.sizes:
            per = []
            for s in range(args.seeds):
                i, j, sl = packing_network(n, args.phi, args.z, args.sliding, seed=s)
                per.append((n, i.size) + time_one(n, i, j, sl, repeats=args.repeats))
            per.sort(key=lambda t: t[2])
            rows.append(per[len(per) // 2])
    for n, m, ms, r in rows:
        lines.append(f"{n:>6} {m:>7} {ms:>9.2f} {ms / n * 1000:>9.2f} {r.largest:>8} "
                     f"{r.m_rig:>6.3f} {r.n_redundant:>6}")
    if len(rows) >= 2:
        ns = np.array([t[0] for t in rows], float)
        ms = np.array([t[2] for t in rows])
        slope = np.polyfit(np.log(ns), np.log(ms), 1)[0]
        lines.append(f"# scaling: time ~ N^{slope:.2f}")
    text = "\n".join(lines)
    print(text)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        f.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
