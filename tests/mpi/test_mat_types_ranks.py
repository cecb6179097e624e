"""The matrix types solver.options may give, on two ranks (issue "Accuracy"): the
combinations MUMPS takes, MPIBAIJ included (PETSc 3.18's MPIBAIJ rejects MAT_SPD, which the
solver therefore does not set on it), give the velocities of the default to round-off; those
refused stop every rank with exit code 2 and one line before any work, also the one refused
only on several ranks (PETSc's Cholesky on BAIJ falls to MUMPS there)."""
from __future__ import annotations

import os

import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import cli
from hpc_lfdem import scene as scene_mod
from hpc_lfdem.simulation import Simulation

SCENE = ["particles.N=300", "particles.phi=0.76", "box.aspect=4", "run.disp_max=0.005"]
LU = "-ksp_type preonly -pc_type lu -pc_factor_mat_solver_type mumps"
WORKS = {"-mat_type aij": "aij", LU: "aij", LU + " -mat_type baij": "baij",
         "-ksp_type cg -pc_type jacobi -ksp_rtol 1e-13 -ksp_max_it 20000 -mat_type baij":
         "baij"}


def velocities(opts, comm):
    sim = Simulation(scene_mod.load(None, SCENE + [f'solver.options="{opts}"']), comm)
    for _ in range(3):
        sim.step()
    sol = sim.solve()
    kinds = comm.allgather(sim.solver.A.getType())
    v = np.concatenate(comm.allgather(sol.v[:sim.n]))
    gid = np.concatenate(comm.allgather(sim.gid[:sim.n]))
    sim.solver.destroy()
    return v[np.argsort(gid)], kinds


@pytest.fixture(scope="module")
def default():
    return velocities("", MPI.COMM_WORLD)


@pytest.mark.parametrize("opts", list(WORKS))
def test_supported_combination_gives_the_default_velocities(default, opts):
    v, kinds = velocities(opts, MPI.COMM_WORLD)
    assert kinds == ["mpi" + WORKS[opts]] * 2
    ref = default[0]
    assert np.abs(v - ref).max() <= 1e-10 * np.abs(ref).max(), opts


@pytest.mark.parametrize("opts, words", [
    ("-mat_type baij", "-mat_type baij does not work with the default solver"),
    ("-ksp_type preonly -pc_type cholesky -mat_type baij", "Cannot use PETSc BAIJ matrices")])
def test_refused_on_every_rank_before_any_work(tmp_path_factory, capsys, opts, words):
    comm = MPI.COMM_WORLD
    d = comm.bcast(str(tmp_path_factory.mktemp("mat")) if comm.rank == 0 else None, root=0)
    out = os.path.join(d, "sub", "x.h5")
    code = cli.main(["run", "-o", out, "--quiet", *sum((["--set", s] for s in SCENE), []),
                     "--set", f'solver.options="{opts}"'])
    assert comm.allgather(code) == [2, 2]
    err = capsys.readouterr().err
    if comm.rank == 0:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and "Traceback" not in err and words in lines[0], lines
    assert not os.path.exists(os.path.dirname(out))
