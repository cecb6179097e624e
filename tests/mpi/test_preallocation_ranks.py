"""Exact preallocation across ranks: with slab ghosts whose rows belong to another rank (pairs
straddling the slab boundary set blocks in the other rank's rows, which PETSc stashes and
sends), every rank's part of the matrix has no mallocs and as many entries allocated as used,
for SBAIJ, AIJ and BAIJ (PETSc's local info sums the diagonal and off-diagonal parts: a block
counted in the wrong one would leave one over-allocated and make the other malloc); the total
matches the same system on one rank. All collective calls happen before the assertions."""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from hpc_lfdem import scene
from hpc_lfdem.simulation import Simulation

SCENE = ["particles.N=300", "particles.phi=0.7", "box.aspect=4", "run.disp_max=0.005"]

# BAIJ with MUMPS LU (MUMPS Cholesky refuses BAIJ)
OPTIONS = {"sbaij": "", "aij": "",
           "baij": "-ksp_type preonly -pc_type lu -pc_factor_mat_solver_type mumps"}


def info(A):
    i = A.getInfo(PETSc.Mat.InfoType.LOCAL)
    return i["nz_allocated"], i["nz_used"], i["mallocs"]


@pytest.mark.parametrize("mat_type", ["sbaij", "aij", "baij"])
def test_exact_preallocation_two_ranks(mat_type):
    comm = MPI.COMM_WORLD
    opts = f"{OPTIONS[mat_type]} -mat_type {mat_type}"
    sc = scene.load(None, SCENE + [f'solver.options="{opts}"'])
    par, ref = Simulation(sc, comm), Simulation(sc, MPI.COMM_SELF)
    lo, hi = par.row[0], par.row[-1] + 1
    ghost_rows = par.row_all[par.n:]
    foreign = comm.allreduce(int(np.sum((ghost_rows < lo) | (ghost_rows >= hi))))
    seen, rebuilds = [], par.rebuilds
    for _ in range(30):
        par.step()
        seen.append(info(par.solver.A))
    used = comm.allreduce(seen[-1][1])
    for _ in range(30):
        ref.step()
    ref_used = info(ref.solver.A)[1]
    everyone = comm.allgather(seen)
    types = comm.allgather(par.solver.A.getType())
    rebuilt = par.rebuilds - rebuilds
    par.solver.destroy()
    ref.solver.destroy()
    assert types == ["mpi" + mat_type] * comm.size
    assert foreign > 0                     # blocks in rows of the other rank
    assert rebuilt > 0
    for rank_seen in everyone:
        for allocated, used_, mallocs in rank_seen:
            assert mallocs == 0 and allocated == used_ > 0
    assert used == ref_used               # the same unique blocks as on one rank
