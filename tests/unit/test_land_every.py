"""run.land_every, LF-DEM's output protocol in the run loop: every multiple of land_every and
every snapshot strain is landed on (a time-series row at that strain exactly), snapshots sit
on their strains, and the scene refuses the protocol with the implicit scheme. Step by step
against LF-DEM: tests/unit/test_lfdem_time_step.py."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from mpi4py import MPI

from hpc_lfdem import cli, scene
from hpc_lfdem.simulation import Simulation

BASE = ["--quiet", "--set", "particles.N=100", "--set", "particles.phi=0.74",
        "--set", "run.snapshot_every=0.003", "--set", "run.strain=0.02"]


def _read(path):
    with h5py.File(path, "r") as f:
        strain = f["timeseries/strain"][()]
        snaps = sorted(float(g.attrs["strain"]) for g in f["snapshots"].values())
        return strain, np.array(snaps)


def test_rows_and_snapshots_land_on_their_strains(tmp_path):
    p = str(tmp_path / "r.h5")
    assert cli.main(["run", "-o", p, *BASE, "--set", "run.land_every=0.002"]) == 0
    strain, snaps = _read(p)
    want = np.union1d(np.arange(1, 11) * 0.002, np.arange(1, 7) * 0.003)
    for s in want:        # each one the end of a step (Euler: set exactly, not rounded)
        assert np.min(np.abs(strain - s)) < 1e-15, s
    assert np.all(np.diff(strain) > 0) and strain[-1] == pytest.approx(0.02, abs=1e-15)
    assert np.max(np.abs(snaps - np.round(snaps / 0.003) * 0.003)[:-1]) < 1e-15
    # and without the protocol a step ends on no multiple (the snapshots come after)
    q = str(tmp_path / "q.h5")
    assert cli.main(["run", "-o", q, *BASE]) == 0
    plain, _ = _read(q)
    assert min(np.min(np.abs(plain - s)) for s in want) > 1e-9


def test_midpoint_lands_without_a_second_try(tmp_path):
    """The corrector's γ̇ is not the one the step was shortened with; the strain is set to the
    output strain, so the next step goes on to the next output instead of a tiny step to
    this one."""
    p = str(tmp_path / "m.h5")
    assert cli.main(["run", "-o", p, *BASE, "--set", "run.land_every=0.002",
                     "--set", "run.integrator=midpoint"]) == 0
    strain, snaps = _read(p)
    for s in np.arange(1, 11) * 0.002:
        assert np.min(np.abs(strain - s)) < 1e-15, s
    assert np.min(np.diff(strain)) > 1e-5        # a full step is ~1e-3 here
    assert np.max(np.abs(snaps - np.round(snaps / 0.003) * 0.003)[:-1]) < 1e-15


def test_implicit_scheme_refuses_land_every():
    with pytest.raises(scene.SceneError, match="run.land_every needs run.scheme"):
        scene.load(None, ["run.land_every=0.002", "run.scheme=implicit"])
    sim = Simulation(scene.load(None, ["particles.N=60", "run.scheme=implicit"]),
                     MPI.COMM_SELF)
    with pytest.raises(ValueError, match="strain_end"):
        sim.step(strain_end=0.001)


def test_a_run_extended_past_its_end_takes_the_same_steps(tmp_path):
    """The end strain is not an output: a run to 0.011 continued to 0.02 equals one to 0.02
    (0.011 is no multiple of land_every = 0.002 nor of the snapshot interval 0.003)."""
    a, b = str(tmp_path / "a.h5"), str(tmp_path / "b.h5")
    land = ["--set", "run.land_every=0.002"]
    assert cli.main(["run", "-o", a, *BASE, *land]) == 0
    assert cli.main(["run", "-o", b, *BASE, *land, "--set", "run.strain=0.011"]) == 0
    assert cli.main(["run", "--resume", b, "--quiet", "--set", "run.strain=0.02"]) == 0
    sa, sb = _read(a)[0], _read(b)[0]
    assert np.array_equal(sa, sb)


def test_snapshot_states_are_the_landing_steps(tmp_path):
    """The step of length 0 re-tests the Coulomb limit at round-off; the states kept are the
    landing step's, so a snapshot's sliding contacts are those at the limit (LF-DEM's int
    files print about 2 in 3 of them non-sliding). σ = 10: many contacts slide."""
    p = str(tmp_path / "s.h5")
    assert cli.main(["run", "-o", p, *BASE, "--set", "run.land_every=0.002",
                     "--set", "flow.stress=10", "--set", "particles.phi=0.78"]) == 0
    at_limit = printed = 0
    with h5py.File(p, "r") as f:
        for g in f["snapshots"].values():
            st = g["contact_state"][()]
            lim = np.abs(g["force_tangential"][()]) >= (1 - 1e-9) * g["force_normal"][()]
            assert np.array_equal(st == 3, lim & (st >= 2))
            at_limit += int(np.sum(lim))
            printed += int(np.sum(st == 3))
    assert at_limit > 20 and printed == at_limit
