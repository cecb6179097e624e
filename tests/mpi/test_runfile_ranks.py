"""The run file does not depend on the number of ranks: `hpc-lfdem run` on one rank (a
subprocess started by rank 0, outside this MPI job) and on this job's ranks (in-process, the
same entry point) write the same snapshots and time series."""
from __future__ import annotations

import os
import subprocess
import sys

import h5py
import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import box, cli

ARGS = ["--set", "run.max_steps=30", "--set", "run.snapshot_every=0.001", "--quiet"]
TOL = 1e-9


def one_rank_env():
    """The environment without this MPI job's launcher variables, so the child Python starts
    as an MPI singleton instead of trying to join the job."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("OMPI_", "PMIX_", "PRTE_", "OPAL_", "HYDRA_", "PMI_"))}
    env["OMPI_MCA_rmaps_base_oversubscribe"] = "1"
    for k in ("OMPI_ALLOW_RUN_AS_ROOT", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM"):
        if k in os.environ:
            env[k] = os.environ[k]
    return env


def read(path):
    with h5py.File(path, "r") as f:
        snaps = {name: {k: g[k][()] for k in g} | {"attrs": dict(g.attrs)}
                 for name, g in f["snapshots"].items()}
        ts = {k: f["timeseries"][k][()] for k in f["timeseries"]}
        return {"snaps": snaps, "ts": ts, "ranks": int(f["provenance"].attrs["ranks"]),
                "box": (f["box"].attrs["Lx"], f["box"].attrs["Ly"])}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    comm = MPI.COMM_WORLD
    d = str(tmp_path_factory.mktemp("ranks")) if comm.rank == 0 else None
    d = comm.bcast(d, root=0)
    one, many = os.path.join(d, "one.h5"), os.path.join(d, "many.h5")
    err = None
    if comm.rank == 0:
        cmd = [sys.executable, "-m", "hpc_lfdem.cli", "run", "-o", one] + ARGS
        res = subprocess.run(cmd, env=one_rank_env(), capture_output=True, text=True,
                             timeout=300)
        if res.returncode != 0:
            err = f"1-rank run failed ({res.returncode}):\n{res.stdout}\n{res.stderr}"
    err = comm.bcast(err, root=0)
    if err:
        pytest.fail(err)
    assert cli.main(["run", "-o", many] + ARGS) == 0
    comm.Barrier()
    return comm.bcast((read(one), read(many)) if comm.rank == 0 else None, root=0)


def test_same_snapshots_any_rank_count(files):
    one, many = files
    assert one["ranks"] == 1 and many["ranks"] == MPI.COMM_WORLD.size
    assert sorted(one["snaps"]) == sorted(many["snaps"])
    assert len(one["snaps"]) >= 5
    lx, ly = one["box"]
    for name, a in one["snaps"].items():
        b = many["snaps"][name]
        assert a["attrs"]["step"] == b["attrs"]["step"]
        shift = a["attrs"]["shear_shift"]
        assert abs(shift - b["attrs"]["shear_shift"]) <= TOL * lx
        d = box.displacement(a["position"], b["position"], lx, ly, shift)
        assert np.abs(d).max() <= TOL, name
        np.testing.assert_array_equal(a["radius"], b["radius"])
        vel = np.column_stack([a["velocity"], a["omega"]])
        velb = np.column_stack([b["velocity"], b["omega"]])
        assert np.linalg.norm(vel - velb) <= TOL * np.linalg.norm(vel), name
        np.testing.assert_array_equal(a["contact_i"], b["contact_i"])
        np.testing.assert_array_equal(a["contact_j"], b["contact_j"])
        np.testing.assert_array_equal(a["contact_state"], b["contact_state"])
        for k in ("force_normal", "force_tangential"):
            scale = max(np.abs(a[k]).max(initial=0.0), 1e-300)
            assert np.abs(a[k] - b[k]).max(initial=0.0) <= TOL * scale, (name, k)


def test_same_timeseries_any_rank_count(files):
    one, many = files
    assert sorted(one["ts"]) == sorted(many["ts"])
    for k, a in one["ts"].items():
        b = many["ts"][k]
        assert a.shape == b.shape == (30,), k
        if k in ("imbalance", "solver_iterations", "solver_residual", "wall"):
            continue                       # the decomposition, the solver, the clock
        if k in ("n_contacts", "n_sliding"):
            np.testing.assert_array_equal(a, b)
        else:
            np.testing.assert_allclose(b, a, rtol=TOL, atol=0, err_msg=k)
