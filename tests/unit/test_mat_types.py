"""The matrix types solver.options may give (aij, sbaij, baij), with MUMPS Cholesky (the
default) and MUMPS LU (issue "Accuracy"): the combinations MUMPS takes give the default's
velocities to round-off; the two it refuses (BAIJ with Cholesky, SBAIJ with LU) are refused
by the preflight, before any work, with one line naming -mat_type and the allowed
combinations. Two ranks: tests/mpi/test_mat_types_ranks.py."""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import cli, preflight
from hpc_lfdem import scene as scene_mod
from hpc_lfdem.linalg import OptionsError, ResistanceSolver
from hpc_lfdem.simulation import Simulation

SCENE = ["particles.N=200", "particles.phi=0.76", "run.disp_max=0.005"]
LU = "-ksp_type preonly -pc_type lu -pc_factor_mat_solver_type mumps"
CHOL = "-ksp_type preonly -pc_type cholesky -pc_factor_mat_solver_type mumps"
WORKS = {                      # options: the matrix type the run gets
    "-mat_type sbaij": "sbaij", "-mat_type aij": "aij",
    CHOL + " -mat_type sbaij": "sbaij", CHOL + " -mat_type aij": "aij",
    LU: "aij", LU + " -mat_type aij": "aij", LU + " -mat_type baij": "baij",
}
REFUSED = {"-mat_type baij": "baij", CHOL + " -mat_type baij": "baij",
           LU + " -mat_type sbaij": "sbaij"}


def velocities(opts, comm=MPI.COMM_SELF, steps=3):
    sim = Simulation(scene_mod.load(None, SCENE + [f'solver.options="{opts}"']), comm)
    for _ in range(steps):
        sim.step()
    sol = sim.solve()
    kind = sim.solver.A.getType()
    v = np.concatenate(comm.allgather(sol.v[:sim.n]))
    gid = np.concatenate(comm.allgather(sim.gid[:sim.n]))
    sim.solver.destroy()
    return v[np.argsort(gid)], kind


@pytest.fixture(scope="module")
def default():
    return velocities("")


@pytest.mark.parametrize("opts", list(WORKS))
def test_supported_combination_gives_the_default_velocities(default, opts):
    v, kind = velocities(opts)
    assert kind == "seq" + WORKS[opts]
    ref = default[0]
    # Cholesky on another storage: the same factorisation; LU: another, to round-off
    # (measured 2e-12 of max|v| at this packing)
    assert np.abs(v - ref).max() <= 1e-10 * np.abs(ref).max(), opts
    preflight.check_solver(opts, ranks=1)
    preflight.check_solver(opts, ranks=2)


@pytest.mark.parametrize("opts", list(REFUSED))
def test_unsupported_combination_is_refused_by_name(opts):
    with pytest.raises(OptionsError, match=f"-mat_type {REFUSED[opts]} does not work"):
        ResistanceSolver(MPI.COMM_SELF, opts)
    for ranks in (1, 2):
        with pytest.raises(preflight.InputError) as exc:
            preflight.check_solver(opts, ranks)
        msg = str(exc.value)
        assert msg.startswith("solver.options = ") and "allowed with MUMPS" in msg
        assert "-pc_type cholesky with -mat_type sbaij (the default) or aij" in msg
        assert "-pc_type lu with -mat_type aij or baij" in msg


def test_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "out" / "x.h5"
    assert cli.main(["run", "-o", str(out), "--quiet", "--set", "particles.N=100",
                     "--set", 'solver.options="-mat_type baij"']) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert "-mat_type baij does not work with the default solver, MUMPS Cholesky" in err[0]
    assert not (tmp_path / "out").exists()


def test_preflight_checks_the_matrix_type_of_several_ranks():
    """PETSc's own Cholesky takes SeqBAIJ; on several ranks the factorisation falls to MUMPS,
    which refuses BAIJ: the preflight for a two-rank run says so before any work."""
    opts = "-ksp_type preonly -pc_type cholesky -mat_type baij"
    preflight.check_solver(opts, ranks=1)
    with pytest.raises(preflight.InputError, match="Cannot use PETSc BAIJ matrices"):
        preflight.check_solver(opts, ranks=2)
