"""Under rate control with run.timeseries_every > 1 the steps whose row is not recorded skip
the pair stresslets (issue "Accuracy"): the recorded rows and the snapshots are bit for bit
those of the same run computing stresses every step, and those of timeseries_every = 1 at the
recorded steps; the stress sums run only for the recorded steps and the snapshots."""
from __future__ import annotations

import h5py
import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import assembly, cli, scene
from hpc_lfdem.simulation import Simulation

EVERY, STEPS = 5, 40
BASE = ["--quiet", "--set", "particles.N=100", "--set", "particles.phi=0.74",
        "--set", 'flow.mode="rate"', "--set", "run.disp_max=0.01",
        "--set", "run.snapshot_every=0.004", "--set", f"run.max_steps={STEPS}"]
VARIANTS = {"explicit": [],
            "midpoint_landing": ['run.integrator="midpoint"', "run.land_every=0.0025"],
            "implicit_step_limit": ['run.scheme="implicit"', 'contact.coulomb_limit="step"']}


def read(path):
    with h5py.File(path, "r") as f:
        ts = {k: f["timeseries"][k][()] for k in f["timeseries"] if k != "wall"}
        snaps = [{k: g[k][()] for k in g} for g in f["snapshots"].values()]
    return ts, snaps


@pytest.fixture(scope="module", params=list(VARIANTS))
def runs(tmp_path_factory, request):
    """{name: (time series, snapshots, pair_stress calls)} for timeseries_every = 1, = EVERY,
    and = EVERY with stresses forced on every step (the behaviour before the skip)."""
    d = tmp_path_factory.mktemp("every")
    mp = pytest.MonkeyPatch()
    calls = [0]
    real_stress, real_step = assembly.pair_stress, Simulation.step

    def counted(*args):
        calls[0] += 1
        return real_stress(*args)

    mp.setattr(assembly, "pair_stress", counted)
    args = BASE + [w for v in VARIANTS[request.param] for w in ("--set", v)]
    out = {}
    for name, every, forced in (("every1", 1, False), ("skip", EVERY, False),
                                ("forced", EVERY, True)):
        if forced:
            mp.setattr(Simulation, "step", lambda self, dt=None, strain_end=None,
                       stresses=True: real_step(self, dt, strain_end, True))
        calls[0] = 0
        path = str(d / f"{name}.h5")
        assert cli.main(["run", "-o", path, *args, "--set",
                         f"run.timeseries_every={every}"]) == 0
        out[name] = (*read(path), calls[0])
    mp.undo()
    out["variant"] = request.param
    return out


def test_recorded_rows_and_snapshots_unchanged(runs):
    ts1, snaps1, _ = runs["every1"]
    for name in ("skip", "forced"):
        ts, snaps, _ = runs[name]
        assert len(ts["strain"]) == STEPS // EVERY
        for k in ts:
            assert np.array_equal(ts[k], ts1[k][::EVERY], equal_nan=True), (name, k)
            assert np.all(np.isfinite(ts[k])) or not k.startswith("stress"), (name, k)
        assert len(snaps) == len(snaps1) > 2
        for a, b in zip(snaps, snaps1):
            for k in a:
                assert np.array_equal(a[k], b[k]), (name, k)


def test_unrecorded_steps_skip_the_stress_sums(runs):
    _, snaps, n_skip = runs["skip"]
    _, _, n_forced = runs["forced"]
    _, _, n_every1 = runs["every1"]
    assert n_forced == n_every1 > 0
    assert 0 < n_skip < n_forced / 2
    if runs["variant"] == "explicit":
        # one solve per step and per snapshot, each with the same sums (one per part)
        per_solve, rest = divmod(n_every1, STEPS + len(snaps))
        assert rest == 0 and n_skip == per_solve * (STEPS // EVERY + len(snaps))


def test_progress_line_before_any_recorded_step(capsys):
    """The progress line shows the last recorded step's viscosity, NaN before the first."""
    sim = Simulation(scene.load(None, ["particles.N=50", 'flow.mode="rate"',
                                       "run.timeseries_every=5", "run.progress_every=0",
                                       "run.max_steps=4"]), MPI.COMM_SELF)
    sim.step()
    sim.step()                     # as after a resume: steps 3 and 4 are not recorded
    assert sim.run(quiet=False) == "finished"
    assert "eta       nan" in capsys.readouterr().out
