"""Under rate control the solves whose stresses are not used skip the pair stresslets (issue
"Accuracy"): the steps whose row is not recorded (run.timeseries_every > 1), the solves made
for a snapshot, the midpoint's predictor, the step of length 0 after a landing. The recorded
rows and the snapshots are bit for bit those of the same run computing the stresses of every
solve, and those of timeseries_every = 1 at the recorded steps; the stress sums run only for
the recorded steps' solutions. Under stress control (the stresses set γ̇) nothing is skipped."""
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
VARIANTS = {"explicit": ["run.land_snapshots=false"],
            "midpoint_landing": ['run.integrator="midpoint"', "run.land_every=0.0025"],
            "implicit_step_limit": ['run.scheme="implicit"', 'contact.coulomb_limit="step"']}


def read(path):
    with h5py.File(path, "r") as f:
        ts = {k: f["timeseries"][k][()] for k in f["timeseries"] if k != "wall"}
        snaps = [{k: g[k][()] for k in g} for g in f["snapshots"].values()]
    return ts, snaps


def count_stress_sums(mp):
    """Counts the calls of assembly.pair_stress (one per velocity part of a solve)."""
    calls = [0]
    real = assembly.pair_stress

    def counted(*args):
        calls[0] += 1
        return real(*args)

    mp.setattr(assembly, "pair_stress", counted)
    return calls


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


@pytest.fixture(scope="module", params=list(VARIANTS))
def runs(tmp_path_factory, request):
    """{name: (time series, snapshots, pair_stress calls)} for timeseries_every = 1, = EVERY,
    and = EVERY with the stresses of every solve computed (the behaviour before the skips)."""
    d = tmp_path_factory.mktemp("every")
    mp = pytest.MonkeyPatch()
    calls = count_stress_sums(mp)
    args = BASE + [w for v in VARIANTS[request.param] for w in ("--set", v)]
    out = {}
    for name, every, forced in (("every1", 1, False), ("skip", EVERY, False),
                                ("forced", EVERY, True)):
        if forced:
            force_stresses(mp)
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


def test_only_the_recorded_solutions_compute_stresses(runs):
    _, snaps, n_skip = runs["skip"]
    _, _, n_forced = runs["forced"]
    _, _, n_every1 = runs["every1"]
    assert 0 < n_skip < n_every1 / 2 and n_every1 < n_forced
    if runs["variant"] != "implicit_step_limit":    # (there: sums per Coulomb round)
        # the same sums (one per part) for each recorded step's solution, none for the
        # snapshots, the midpoint's predictors and the steps of length 0 after a landing
        per_solve, rest = divmod(n_skip, STEPS // EVERY)
        assert rest == 0 and 1 <= per_solve <= 3 and n_every1 == per_solve * STEPS
    if runs["variant"] == "explicit":     # before: one solve per step and per snapshot
        assert n_forced == per_solve * (STEPS + len(snaps))
    if runs["variant"] == "midpoint_landing":   # before: two per step, landing, snapshot
        assert n_forced > per_solve * (2 * STEPS + len(snaps))


def test_stress_control_computes_every_solves_stresses(tmp_path):
    """Under stress control every solve's stresses set its shear rate: none is skipped (the
    midpoint's predictor and the snapshots included), whatever run.timeseries_every."""
    args = [a if a != 'flow.mode="rate"' else 'flow.mode="stress"' for a in BASE]
    args += ["--set", 'run.integrator="midpoint"', "--set", "run.timeseries_every=5"]
    mp = pytest.MonkeyPatch()
    calls = count_stress_sums(mp)
    counts, tables = [], []
    for forced in (False, True):
        if forced:
            force_stresses(mp)
        calls[0] = 0
        path = str(tmp_path / f"stress{forced}.h5")
        assert cli.main(["run", "-o", path, *args]) == 0
        counts.append(calls[0])
        tables.append(read(path))
    mp.undo()
    assert counts[0] == counts[1] > 0
    assert len(tables[0][0]["strain"]) == STEPS     # every row recorded


def test_progress_line_before_any_recorded_step(capsys):
    """The progress line shows the last recorded step's viscosity, NaN before the first."""
    sim = Simulation(scene.load(None, ["particles.N=50", 'flow.mode="rate"',
                                       "run.timeseries_every=5", "run.progress_every=0",
                                       "run.max_steps=4"]), MPI.COMM_SELF)
    sim.step()
    sim.step()                     # as after a resume: steps 3 and 4 are not recorded
    assert sim.run(quiet=False) == "finished"
    assert "eta       nan" in capsys.readouterr().out
