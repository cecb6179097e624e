"""Cost per step of each kind of scene (the example scenes of scenes/): terms a scene leaves
out cost nothing, so a frictionless or lubrication-free run is cheaper per step.

    python scripts/bench_kinds.py [--n 2000] [--steps 200] [--blocks 5] [--out FILE]

One rank, one BLAS thread. Each scene warms up for 50 steps, then its steps are timed in
blocks taken in turn over the scenes; the table gives the median ms per step over the blocks,
the solve's share and the pairs listed per particle."""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

from mpi4py import MPI

from hpc_lfdem import scene
from hpc_lfdem.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
KINDS = {"paper (lubrication, friction, repulsion)": "paper_N500.toml",
         "frictionless (mu = 0)": "frictionless.toml",
         "contact only (no lubrication)": "contact_only.toml"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=200, help="steps per block")
    ap.add_argument("--blocks", type=int, default=5)
    ap.add_argument("--warm", type=int, default=50)
    ap.add_argument("--out", default=str(ROOT / "bench_results" / "kinds.txt"))
    a = ap.parse_args(argv)
    sims, times, solve = {}, {}, {}
    for name, file in KINDS.items():
        text = (ROOT / "scenes" / file).read_text()
        sims[name] = Simulation(scene.load(text, [f"particles.N={a.n}"]), MPI.COMM_SELF)
        for _ in range(a.warm):
            sims[name].step()
        times[name], solve[name] = [], []
    for _ in range(a.blocks):
        for name, sim in sims.items():
            sim.timers.clear()
            t = time.perf_counter()
            for _ in range(a.steps):
                sim.step()
            w = time.perf_counter() - t
            times[name].append(1e3 * w / a.steps)
            solve[name].append(sim.timers["solve"] / w)
    load = os.getloadavg()[0]
    lines = [f"# bench_kinds N = {a.n}, {a.blocks} blocks of {a.steps} steps, one rank, "
             f"load average {load:.2f}",
             f"{'scene':<42} {'ms/step':>8} {'solve':>6} {'pairs/particle':>15}"]
    for name, sim in sims.items():
        lines.append(f"{name:<42} {statistics.median(times[name]):8.2f} "
                     f"{statistics.median(solve[name]):6.0%} {len(sim.pi) / sim.n:15.2f}")
    text = "\n".join(lines)
    print(text)
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as fh:
        fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
