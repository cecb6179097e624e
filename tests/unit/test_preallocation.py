"""The resistance matrix is preallocated exactly from its block pattern (issue "Accuracy"):
PETSc reports no mallocs and as many entries allocated as used after every fill, for the
default SBAIJ (upper triangle, in blocks), for AIJ (the whole matrix, in scalars) and for BAIJ
(the whole matrix, in blocks); an entry outside the pattern is an error instead of a silent
malloc."""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI
from petsc4py import PETSc

from hpc_lfdem import scene
from hpc_lfdem.linalg import row_counts
from hpc_lfdem.simulation import Simulation

SCENE = ["particles.N=200", "particles.phi=0.7", "run.disp_max=0.005"]

# BAIJ with MUMPS LU (MUMPS Cholesky refuses BAIJ)
OPTIONS = {"sbaij": "", "aij": "",
           "baij": "-ksp_type preonly -pc_type lu -pc_factor_mat_solver_type mumps"}


def info(A):
    i = A.getInfo(PETSc.Mat.InfoType.LOCAL)
    return i["nz_allocated"], i["nz_used"], i["mallocs"]


@pytest.mark.parametrize("mat_type", ["sbaij", "aij", "baij"])
def test_exact_preallocation_one_rank(mat_type):
    opts = f"{OPTIONS[mat_type]} -mat_type {mat_type}"
    sc = scene.load(None, SCENE + [f'solver.options="{opts}"'])
    sim = Simulation(sc, MPI.COMM_SELF)
    assert sim.solver.A.getType() == "seq" + mat_type
    rebuilds = sim.rebuilds
    for _ in range(30):                 # fills each step, new patterns at the rebuilds
        sim.step()
        allocated, used, mallocs = info(sim.solver.A)
        assert mallocs == 0 and allocated == used > 0
    assert sim.rebuilds > rebuilds
    p = sim.solver.pattern
    blocks = (p.n_blocks + sim.n) // 2 if mat_type == "sbaij" else p.n_blocks
    assert used == 9 * blocks           # one rank, no pair meets two images of one particle
    sim.solver.destroy()


def test_entry_outside_the_pattern_fails():
    sim = Simulation(scene.load(None, SCENE), MPI.COMM_SELF)
    A, p = sim.solver.A, sim.solver.pattern
    far = sorted(set(range(sim.n)) - set(p.cols[p.indptr[0]:p.indptr[1]].tolist()))[-1]
    with pytest.raises(PETSc.Error):
        A.setValuesBlocked([0], [far], np.ones(9), addv=PETSc.InsertMode.ADD_VALUES)
        A.assemble()
    sim.solver.destroy()


def test_row_counts_count_each_block_once():
    rows = np.array([0, 0, 1, 1, 2, 0])      # block (0, 0) is set twice
    cols = np.array([0, 2, 1, 2, 2, 0])
    d, o = row_counts(MPI.COMM_SELF, 3, rows, cols)
    assert d.tolist() == [2, 2, 1] and o.tolist() == [0, 0, 0]
