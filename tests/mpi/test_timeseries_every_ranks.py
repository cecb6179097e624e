"""Skipping the stress sums of the rate-controlled solves whose stresses are not used (the
unrecorded steps, the snapshots' solves, the midpoint's predictor, the step of length 0 after
a landing) is collective: on this job's ranks a run with run.timeseries_every = 5 records, bit
for bit, the rows of the run with timeseries_every = 1 at its steps and of the same run
computing every solve's stresses, and the same snapshots. CG, a deterministic solver, so that
runs on 2 ranks can be compared bit for bit (MUMPS on 2 ranks is not, see
test_resume_ranks.py)."""
from __future__ import annotations

import os

import h5py
import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import cli
from hpc_lfdem.simulation import Simulation

EVERY, STEPS = 5, 30
ARGS = ["--quiet", "--set", "particles.N=200", "--set", 'flow.mode="rate"',
        "--set", "run.disp_max=0.01", "--set", "run.snapshot_every=0.004",
        "--set", f"run.max_steps={STEPS}",
        "--set", 'solver.options="-ksp_type cg -pc_type jacobi -ksp_rtol 1e-13"']
VARIANTS = {"explicit": [],
            "midpoint_landing": ['run.integrator="midpoint"', "run.land_every=0.0025"]}


def read(path):
    with h5py.File(path, "r") as f:
        ts = {k: f["timeseries"][k][()] for k in f["timeseries"] if k != "wall"}
        snaps = [{k: g[k][()] for k in g} for g in f["snapshots"].values()]
        ranks = int(f["provenance"].attrs["ranks"])
    return ts, snaps, ranks


def force_stresses(mp):
    """Every solve computes its stresses: the path without any skip."""
    real = Simulation._stresses

    def always(self, *args):
        skip, self.skip_stresses = self.skip_stresses, False
        try:
            return real(self, *args)
        finally:
            self.skip_stresses = skip

    mp.setattr(Simulation, "_stresses", always)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_rows_and_snapshots_match_every_step_run(tmp_path_factory, variant):
    comm = MPI.COMM_WORLD
    d = comm.bcast(str(tmp_path_factory.mktemp("every")) if comm.rank == 0 else None, root=0)
    args = ARGS + [w for v in VARIANTS[variant] for w in ("--set", v)]
    runs = (("every1", 1, False), ("skip", EVERY, False), ("forced", EVERY, True))
    paths = [os.path.join(d, f"{name}.h5") for name, _, _ in runs]
    codes = []
    mp = pytest.MonkeyPatch()
    for p, (_, every, forced) in zip(paths, runs):
        if forced:
            force_stresses(mp)
        codes.append(cli.main(["run", "-o", p, *args, "--set", f"run.timeseries_every={every}"]))
    mp.undo()
    comm.Barrier()
    got = comm.bcast([read(p) for p in paths] if comm.rank == 0 else None, root=0)
    assert codes == [0, 0, 0]
    (ts1, snaps1, r1), *others = got
    assert r1 == comm.size
    for ts5, snaps5, r5 in others:
        assert r5 == comm.size
        assert len(ts5["strain"]) == STEPS // EVERY
        for k in ts1:
            assert np.array_equal(ts5[k], ts1[k][::EVERY], equal_nan=True), k
        assert len(snaps5) == len(snaps1) > 2
        for a, b in zip(snaps5, snaps1):
            for k in a:
                assert np.array_equal(a[k], b[k]), k
