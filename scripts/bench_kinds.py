"""Cost per step of each kind of scene (the example scenes of scenes/): terms a scene leaves
out cost nothing, so a scene pays only for what it has.

    python scripts/bench_kinds.py [--n 2000] [--steps 200] [--blocks 5] [--out FILE]

One rank, one BLAS thread. Each scene warms up for `--warm` steps, then its steps are timed in
blocks taken in turn over the scenes, so that a change of machine load falls on all of them;
the table gives the medians over the blocks of the wall and CPU ms per step, the CPU time
relative to the paper's scene, the solve's share, the pairs listed and the pairs with matrix
blocks per particle, and the floating-point operations of the last factorisation (MUMPS'
count: what the pattern costs, whatever the load). The last row is the contact-only scene
with blocks for every listed pair, as before repelling pairs lost theirs (the same run, for
the ratio)."""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from mpi4py import MPI

from hpc_lfdem import scene
from hpc_lfdem.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]


class EveryPair(Simulation):
    """Matrix blocks for every listed pair, zero ones included (the earlier pattern)."""

    def matrix_pairs(self):
        return np.ones(len(self.pi), bool)


PAPER = "paper (lubrication, friction, repulsion)"
KINDS = {PAPER: ("paper_N500.toml", Simulation),
         "frictionless (mu = 0)": ("frictionless.toml", Simulation),
         "contact only (no lubrication)": ("contact_only.toml", Simulation),
         "contact only, blocks for every pair": ("contact_only.toml", EveryPair)}


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return "load average %.2f, %.2f, %.2f" % os.getloadavg()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=200, help="steps per block")
    ap.add_argument("--blocks", type=int, default=5)
    ap.add_argument("--warm", type=int, default=50)
    ap.add_argument("--out", default=str(ROOT / "bench_results" / "kinds.txt"))
    a = ap.parse_args(argv)
    before = uptime()
    sims, wall, cpu, solve = {}, {}, {}, {}
    for name, (file, kind) in KINDS.items():
        text = (ROOT / "scenes" / file).read_text()
        sims[name] = kind(scene.load(text, [f"particles.N={a.n}"]), MPI.COMM_SELF)
        for _ in range(a.warm):
            sims[name].step()
        wall[name], cpu[name], solve[name] = [], [], []
    for _ in range(a.blocks):
        for name, sim in sims.items():
            sim.timers.clear()
            t, c = time.perf_counter(), time.process_time()
            for _ in range(a.steps):
                sim.step()
            w, c = time.perf_counter() - t, time.process_time() - c
            wall[name].append(1e3 * w / a.steps)
            cpu[name].append(1e3 * c / a.steps)
            solve[name].append(sim.timers["solve"] / w)
    med = {name: statistics.median(cpu[name]) for name in sims}
    lines = [f"# bench_kinds N = {a.n}, {a.blocks} blocks of {a.steps} steps (after {a.warm}), "
             "one rank, one thread; medians over the blocks",
             f"# uptime before: {before}", f"# uptime after:  {uptime()}",
             f"{'scene':<42} {'wall ms':>8} {'CPU ms':>7} {'CPU/paper':>9} {'solve':>6} "
             f"{'pairs/p':>8} {'blocks/p':>8} {'factor Mflop':>12}"]
    for name, sim in sims.items():
        lines.append(f"{name:<42} {statistics.median(wall[name]):8.2f} {med[name]:7.2f} "
                     f"{med[name] / med[PAPER]:9.2f} {statistics.median(solve[name]):6.0%} "
                     f"{len(sim.pi) / sim.n:8.2f} {len(sim.matrix) / sim.n:8.2f} "
                     f"{sim.solver.factor_stats().get('flops', float('nan')) / 1e6:12.1f}")
    text = "\n".join(lines)
    print(text)
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as fh:
        fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
