"""`run --resume` on two ranks: bit for bit against the uninterrupted two-rank run (with an
iterative solver: parallel MUMPS itself is not bitwise reproducible from run to run, see
docs/format.md), and a one-rank checkpoint continued on two ranks agrees with the
uninterrupted one-rank run to round-off."""
from __future__ import annotations

import os
import subprocess
import sys

import h5py
import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import cli

BASE = ["--quiet", "--set", "particles.N=150", "--set", "particles.phi=0.74",
        "--set", "run.disp_max=0.01", "--set", "run.snapshot_every=0.004",
        "--set", "run.checkpoint_strain=0.003"]
CG = ["--set", 'solver.options="-ksp_type cg -pc_type jacobi -ksp_rtol 1e-13"']


def one_rank_env():
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("OMPI_", "PMIX_", "PRTE_", "OPAL_", "HYDRA_", "PMI_"))}
    for k in ("OMPI_ALLOW_RUN_AS_ROOT", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM"):
        if k in os.environ:
            env[k] = os.environ[k]
    return env


def tmpdir(factory):
    comm = MPI.COMM_WORLD
    return comm.bcast(str(factory.mktemp("rr")) if comm.rank == 0 else None, root=0)


def series(path):
    with h5py.File(path, "r") as f:
        return {k: f["timeseries"][k][()] for k in f["timeseries"]}


def test_two_rank_resume_is_bitwise(tmp_path_factory):
    comm = MPI.COMM_WORLD
    d = tmpdir(tmp_path_factory)
    full, part = os.path.join(d, "full.h5"), os.path.join(d, "part.h5")
    assert cli.main(["run", "-o", full, *BASE, *CG, "--set", "run.max_steps=60"]) == 0
    assert cli.main(["run", "-o", part, *BASE, *CG, "--set", "run.max_steps=30"]) == 0
    assert cli.main(["run", "--resume", part, "--quiet", "--set", "run.max_steps=60"]) == 0
    comm.Barrier()
    if comm.rank == 0:
        a, b = series(full), series(part)
        for k in a:
            assert a[k].shape == (60,), k
            if k != "wall":                  # the clock
                assert np.array_equal(a[k], b[k], equal_nan=True), k


def test_one_rank_checkpoint_continues_on_two(tmp_path_factory):
    """Another rank count continues the same physics: same steps, strain to round-off."""
    comm = MPI.COMM_WORLD
    d = tmpdir(tmp_path_factory)
    full, part = os.path.join(d, "full1.h5"), os.path.join(d, "part1.h5")
    err = None
    if comm.rank == 0:
        for out, steps in ((full, 50), (part, 25)):
            cmd = [sys.executable, "-m", "hpc_lfdem.cli", "run", "-o", out, *BASE,
                   "--set", f"run.max_steps={steps}"]
            res = subprocess.run(cmd, env=one_rank_env(), capture_output=True, text=True,
                                 timeout=300)
            if res.returncode != 0:
                err = res.stderr
    err = comm.bcast(err, root=0)
    if err:
        pytest.fail(err)
    assert cli.main(["run", "--resume", part, "--quiet", "--set", "run.max_steps=50"]) == 0
    comm.Barrier()
    if comm.rank == 0:
        a, b = series(full), series(part)
        assert a["strain"].shape == b["strain"].shape == (50,)
        assert np.array_equal(a["strain"][:25], b["strain"][:25])
        for k in ("strain", "time", "shear_rate", "stress_total", "n_contacts"):
            assert np.allclose(a[k], b[k], rtol=1e-7, atol=1e-12), k


def test_bad_resume_scene_exits_2_on_every_rank(tmp_path_factory, capsys):
    d = tmpdir(tmp_path_factory)
    p = os.path.join(d, "s.h5")
    assert cli.main(["run", "-o", p, *BASE, "--set", "run.max_steps=5"]) == 0
    assert cli.main(["run", "--resume", p, "--quiet", "--set", "particles.seed=9"]) == 2
