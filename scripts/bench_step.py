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


def measure(n: int, warm_strain: float, steps: int, blocks: int, extra: list[str], comm):
    from hpc_lfdem import scene
    from hpc_lfdem.simulation import Simulation
    sc = scene.load(None, [f"particles.N={n}", "particles.phi=0.76", "flow.stress=100.0",
                           "contact.mu=1.0", "run.disp_max=2e-3"] + extra)
    sim = Simulation(sc, comm)
    while sim.strain < warm_strain:
        sim.step()
    sim.timers.clear()
    g0, per_block = sim.strain, []
    t_all = time.perf_counter()
    for _ in range(blocks):
        t = time.perf_counter()
        for _ in range(steps // blocks):
            sim.step()
        per_block.append((time.perf_counter() - t) / (steps // blocks))
    total = time.perf_counter() - t_all
    nsteps = blocks * (steps // blocks)
    spu = nsteps / max(sim.strain - g0, 1e-300)
    share = {k: sim.timers[k] / total for k in ("neighbours", "assembly", "solve")}
    share["other"] = 1.0 - sum(share.values())
    return float(np.median(per_block)), spu, share, sim.solver.describe()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[250, 500, 1000, 2000, 4000, 8000])
    ap.add_argument("--steps", type=int, default=300, help="measured steps per size")
    ap.add_argument("--blocks", type=int, default=5, help="median over this many blocks")
    ap.add_argument("--warm-strain", type=float, default=0.02)
    ap.add_argument("--set", action="append", default=[], help="extra scene overrides")
    ap.add_argument("--out", default="bench_results/step.txt")
    a = ap.parse_args()
    comm = MPI.COMM_WORLD
    head = (f"{'N':>6} {'ms/step':>9} {'steps/strain':>12} {'s/strain':>9} "
            f"{'neigh%':>7} {'assem%':>7} {'solve%':>7} {'other%':>7}  solver")
    rows, ns, costs = [head], [], []
    if comm.rank == 0:
        print(head, flush=True)
    for n in a.sizes:
        sps, spu, sh, solver = measure(n, a.warm_strain, a.steps, a.blocks, a.set, comm)
        row = (f"{n:6d} {1e3 * sps:9.2f} {spu:12.0f} {sps * spu:9.1f} "
               f"{100 * sh['neighbours']:7.1f} {100 * sh['assembly']:7.1f} "
               f"{100 * sh['solve']:7.1f} {100 * sh['other']:7.1f}  {solver}")
        rows.append(row)
        ns.append(n)
        costs.append(sps)
        if comm.rank == 0:
            print(row, flush=True)
    if len(ns) > 1:
        big = [k for k, n in enumerate(ns) if n >= 1000] or list(range(len(ns)))
        if len(big) > 1:
            slope = np.polyfit(np.log([ns[k] for k in big]), np.log([costs[k] for k in big]), 1)[0]
            rows.append(f"# cost per step ~ N^{slope:.2f} for N >= {ns[big[0]]}")
    rows.insert(0, "# bench_step: phi=0.76 sigma=100 mu=1 kn=1e4 disp_max=2e-3, "
                   f"ranks={comm.size}, "
                   f"warm-up to strain {a.warm_strain}, {a.steps} measured steps, "
                   f"median of {a.blocks} blocks")
    if comm.rank == 0:
        print(rows[-1])
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        with open(a.out, "w") as fh:
            fh.write("\n".join(rows) + "\n")


if __name__ == "__main__":
    main()
