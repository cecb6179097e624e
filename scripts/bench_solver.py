"""Which PETSc solver for the resistance system? Times one solve of the engine (pair terms,
matrix fill, factorisation or preconditioner set-up, the two right-hand sides) on real
matrices from a sheared run, for several PETSc option sets, and checks each answer against the
first. Prints a table, saves it.

    .venv/bin/python scripts/bench_solver.py [--sizes 500 2000 8000] [--repeats 5]
    mpirun -n 2 .venv/bin/python scripts/bench_solver.py --sizes 8000
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
from mpi4py import MPI

CANDIDATES = {
    "default": "",                # the engine's default: MUMPS Cholesky on an SBAIJ matrix
    "mumps-cholesky": "-ksp_type preonly -pc_type cholesky -pc_factor_mat_solver_type mumps",
    "mumps-cholesky-metis": "-ksp_type preonly -pc_type cholesky "
                            "-pc_factor_mat_solver_type mumps -mat_mumps_icntl_7 5",
    "mumps-cholesky-noscalapack": "-ksp_type preonly -pc_type cholesky "
                                  "-pc_factor_mat_solver_type mumps -mat_mumps_icntl_13 1",
    "mumps-cholesky-scotch": "-ksp_type preonly -pc_type cholesky "
                             "-pc_factor_mat_solver_type mumps -mat_mumps_icntl_7 3",
    "mumps-cholesky-pord": "-ksp_type preonly -pc_type cholesky "
                           "-pc_factor_mat_solver_type mumps -mat_mumps_icntl_7 4",
    "superlu_dist-lu": "-ksp_type preonly -pc_type lu -pc_factor_mat_solver_type superlu_dist",
    "mumps-lu": "-ksp_type preonly -pc_type lu -pc_factor_mat_solver_type mumps",
    "cg-bjacobi-cholesky": "-ksp_type cg -pc_type bjacobi -sub_pc_type cholesky "
                           "-sub_pc_factor_mat_solver_type mumps -ksp_rtol 1e-12",
    "cholmod": "-ksp_type preonly -pc_type cholesky -pc_factor_mat_solver_type cholmod",
    "petsc-cholesky-nd": "-ksp_type preonly -pc_type cholesky -pc_factor_mat_solver_type petsc "
                         "-pc_factor_mat_ordering_type nd",
    "cg-icc": "-ksp_type cg -pc_type icc -ksp_rtol 1e-12",
    "cg-bjacobi-icc": "-ksp_type cg -pc_type bjacobi -sub_pc_type icc -ksp_rtol 1e-12",
    "cg-gamg": "-ksp_type cg -pc_type gamg -ksp_rtol 1e-12",
    "cg-hypre": "-ksp_type cg -pc_type hypre -ksp_rtol 1e-12",
}
SERIAL_ONLY = {"cholmod", "petsc-cholesky-nd", "cg-icc"}


def main() -> None:
    from hpc_lfdem import scene
    from hpc_lfdem.simulation import Simulation
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[500, 2000, 8000])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--warmup-steps", type=int, default=100)
    ap.add_argument("--out", default="bench_results/solver.txt")
    ap.add_argument("--only", nargs="+", help="candidate names to run (default: all)")
    a = ap.parse_args()
    comm = MPI.COMM_WORLD
    lines = [f"# one engine solve (pair terms, fill, factorisation or set-up, 2 right-hand "
             f"sides), median of "
             f"{a.repeats}; ranks={comm.size}",
             f"{'N':>6} {'solver':>22} {'ms/step':>9} {'iters':>6} {'rel.err':>9}"]
    for n in a.sizes:
        sc = scene.load(None, [f"particles.N={n}", "particles.phi=0.76"])
        sim = Simulation(sc, comm)
        for _ in range(a.warmup_steps):
            sim.step()
        ref = None
        for name, opts in CANDIDATES.items():
            if (comm.size > 1 and name in SERIAL_ONLY) or (a.only and name not in a.only):
                continue
            s2 = scene.load(sc.text, [f'solver.options="{opts}"'])
            sim.scene = s2
            from hpc_lfdem.linalg import ResistanceSolver
            sim.solver.destroy()
            sim.solver = ResistanceSolver(comm, opts)
            try:
                sim.rebuild()
                times = []
                for _ in range(a.repeats):
                    t = time.perf_counter()
                    sol = sim.solve()
                    comm.Barrier()
                    times.append(time.perf_counter() - t)
                v = sol.v[:sim.n]
                if ref is None:
                    ref = v
                err = np.abs(v - ref).max() / max(np.abs(ref).max(), 1e-300)
                err = comm.allreduce(err, op=MPI.MAX)
                lines.append(f"{n:6d} {name:>22} {1e3 * np.median(times):9.2f} "
                             f"{sim.solver.iterations:6d} {err:9.1e}  {sim.solver.describe()}")
            except Exception as exc:  # a solver missing from this PETSc build
                lines.append(f"{n:6d} {name:>22} {'failed':>9} ({str(exc).splitlines()[0][:60]})")
            if comm.rank == 0:
                print(lines[-1], flush=True)
    if comm.rank == 0:
        os.makedirs(os.path.dirname(a.out), exist_ok=True)
        with open(a.out, "w") as fh:
            fh.write("\n".join(lines) + "\n")
        print("\n".join(lines[:2]))


if __name__ == "__main__":
    main()
