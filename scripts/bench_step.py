"""Cost per step and per strain unit of the engine at φ = 0.76, σ = 100, μ = 1 (the default
physics: tangential lubrication, contacts kn = 1e4, repulsion), for a range of N.

For each N: a warm-up (numba compilation, first factorisation, the start-up transient), then
a measured window of steps. Reports seconds per step (median over blocks of steps), steps per
strain unit over the window, seconds per strain unit, and the share of time in neighbour
search (rebuilds: migration, ghosts, pair list, matrix pattern), assembly (pair loop, matrix
fill, right-hand sides), solve (factorisation + 2 solves) and the rest (stresses, integrator).
Prints a table, saves it (bench_results/step.txt) and fits the growth of cost with N.

    .venv/bin/python scripts/bench_step.py [--sizes 250 500 1000 2000 4000 8000]
"""
from __future__ import annotations

import argparse
import os
import time

# one core per rank: threaded BLAS inside MUMPS would use the other core ("one core" in the
# issue's LF-DEM reference), so pin before numpy and PETSc load their libraries
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from mpi4py import MPI  # noqa: E402


class Case:
    """One N: a simulation warmed up, then measured in blocks of steps."""

    def __init__(self, n: int, warm_strain: float, extra: list[str], comm):
        from hpc_lfdem import scene
        from hpc_lfdem.simulation import Simulation
        sc = scene.load(None, [f"particles.N={n}", "particles.phi=0.76", "flow.stress=100.0",
                               "contact.mu=1.0", "run.disp_max=2e-3"] + extra)
        self.n, self.sim = n, Simulation(sc, comm)
        while self.sim.strain < warm_strain:
            self.sim.step()
        self.sim.timers.clear()
        self.strain0, self.steps, self.seconds, self.per_block = self.sim.strain, 0, 0.0, []

    def block(self, steps: int) -> None:
        t = time.perf_counter()
        for _ in range(steps):
            self.sim.step()
        dt = time.perf_counter() - t
        self.per_block.append(dt / steps)
        self.steps += steps
        self.seconds += dt

    def row(self) -> tuple[float, float, dict[str, float], str]:
        sim = self.sim
        spu = self.steps / max(sim.strain - self.strain0, 1e-300)
        share = {k: sim.timers[k] / self.seconds for k in ("neighbours", "assembly", "solve")}
        share["other"] = 1.0 - sum(share.values())
        return float(np.median(self.per_block)), spu, share, sim.solver.describe()


def slope(ns: list[int], costs: list[float]) -> float:
    return float(np.polyfit(np.log(ns), np.log(costs), 1)[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[250, 500, 1000, 2000, 4000, 8000])
    ap.add_argument("--steps", type=int, default=600, help="measured steps per size")
    ap.add_argument("--blocks", type=int, default=6, help="median over this many blocks")
    ap.add_argument("--warm-strain", type=float, default=0.02)
    ap.add_argument("--set", action="append", default=[], help="extra scene overrides")
    ap.add_argument("--out", default="bench_results/step.txt")
    a = ap.parse_args()
    comm = MPI.COMM_WORLD
    cases = [Case(n, a.warm_strain, a.set, comm) for n in a.sizes]
    # Blocks are interleaved over the sizes (round robin), so a slow spell of the shared
    # machine hits every size alike instead of one size's whole measurement.
    for _ in range(a.blocks):
        for c in cases:
            c.block(a.steps // a.blocks)
    head = (f"{'N':>6} {'ms/step':>9} {'steps/strain':>12} {'s/strain':>9} "
            f"{'neigh%':>7} {'assem%':>7} {'solve%':>7} {'other%':>7}  solver")
    rows = [head]
    for c in cases:
        sps, spu, sh, solver = c.row()
        rows.append(f"{c.n:6d} {1e3 * sps:9.2f} {spu:12.0f} {sps * spu:9.1f} "
                    f"{100 * sh['neighbours']:7.1f} {100 * sh['assembly']:7.1f} "
                    f"{100 * sh['solve']:7.1f} {100 * sh['other']:7.1f}  {solver}")
    big = [c for c in cases if c.n >= 1000]
    if len(big) > 1:
        ns = [c.n for c in big]
        med = slope(ns, [float(np.median(c.per_block)) for c in big])
        per_round = [slope(ns, [c.per_block[k] for c in big]) for k in range(a.blocks)]
        rows.append(f"# cost per step ~ N^{med:.2f} for N >= {ns[0]} (medians); block by "
                    f"block {min(per_round):.2f}-{max(per_round):.2f}")
    rows.insert(0, "# bench_step: phi=0.76 sigma=100 mu=1 kn=1e4 disp_max=2e-3, "
                   f"ranks={comm.size}, warm-up to strain {a.warm_strain}, {a.steps} measured "
                   f"steps per size in {a.blocks} blocks interleaved over sizes, median")
    if comm.rank == 0:
        print("\n".join(rows), flush=True)
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        with open(a.out, "w") as fh:
            fh.write("\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
