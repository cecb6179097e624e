"""run.land_every and run.land_snapshots, LF-DEM's output protocol in the run loop: every
multiple of land_every and every snapshot strain is landed on (a time-series row at that strain exactly), snapshots sit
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


def test_by_default_only_the_snapshots_land(tmp_path):
    """run.land_snapshots (default): steps end on the snapshot strains (LF-DEM's configuration
    output) and on no other multiple of 0.002; with it off, on none (the snapshots come after
    the step that passes their strain); the implicit scheme never lands."""
    only_grid = [s for s in np.arange(1, 11) * 0.002 if abs(s / 0.003 - round(s / 0.003)) > 1e-6]
    snap_strains = np.arange(1, 7) * 0.003
    q = str(tmp_path / "q.h5")
    assert cli.main(["run", "-o", q, *BASE]) == 0
    strain, snaps = _read(q)
    for s in snap_strains:
        assert np.min(np.abs(strain - s)) < 1e-15, s
    assert np.max(np.abs(snaps - np.round(snaps / 0.003) * 0.003)[:-1]) < 1e-15
    assert min(np.min(np.abs(strain - s)) for s in only_grid) > 1e-9
    for extra, name in ((["--set", "run.land_snapshots=false"], "off.h5"),
                        (["--set", "run.scheme=implicit"], "implicit.h5")):
        r = str(tmp_path / name)
        assert cli.main(["run", "-o", r, *BASE, *extra]) == 0
        strain, snaps = _read(r)
        assert min(np.min(np.abs(strain - s)) for s in snap_strains) > 1e-9, name
        assert min(np.min(np.abs(snaps - s)) for s in snap_strains[:-1]) > 1e-9, name


def test_a_checkpoint_without_the_key_resumes_as_it_ran(tmp_path):
    """A run file written before run.land_snapshots existed (its stored scene lacks the key)
    resumes without landing on its snapshots, and the resume is not refused."""
    p, q = str(tmp_path / "old.h5"), str(tmp_path / "ref.h5")
    off = ["--set", "run.land_snapshots=false"]
    assert cli.main(["run", "-o", q, *BASE, *off]) == 0
    assert cli.main(["run", "-o", p, *BASE, *off, "--set", "run.strain=0.011"]) == 0
    from hpc_lfdem.io import checkpoint
    used, ck = checkpoint.latest(p)
    assert "run.land_snapshots" in ck["scene"]
    with h5py.File(used, "r+") as f:          # as an older version wrote it
        del f.attrs["scene.run.land_snapshots"]
        f.attrs["scene_text"] = "\n".join(x for x in str(f.attrs["scene_text"]).splitlines()
                                          if not x.startswith("land_snapshots"))
    used, ck = checkpoint.latest(p)
    assert "run.land_snapshots" not in ck["scene"] and "land_snapshots" not in ck["scene_text"]
    assert cli.main(["run", "--resume", p, "--quiet", "--set", "run.strain=0.02"]) == 0
    assert np.array_equal(_read(p)[0], _read(q)[0])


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


@pytest.mark.parametrize("land", [["--set", "run.land_every=0.002"], []],
                         ids=["land_every", "snapshots_only"])
def test_snapshot_states_are_the_landing_steps(tmp_path, land):
    """The step of length 0 re-tests the Coulomb limit at round-off; the states kept are the
    landing step's, so a snapshot's sliding contacts are those at the limit (LF-DEM's int
    files print about 2 in 3 of them non-sliding). σ = 10: many contacts slide."""
    p = str(tmp_path / "s.h5")
    assert cli.main(["run", "-o", p, *BASE, *land,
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


def test_a_finished_run_that_landed_on_its_end_has_nothing_left(tmp_path, capsys):
    """next_snap grows by repeated addition (0.1 ten times is 0.9999999999999999): a run to
    strain 1 lands there and is finished; a plain --resume does nothing, writes nothing."""
    p = str(tmp_path / "e.h5")
    args = ["--quiet", "--set", "particles.N=60", "--set", "particles.phi=0.74",
            "--set", "run.snapshot_every=0.01", "--set", "run.strain=0.1"]
    assert cli.main(["run", "-o", p, *args]) == 0
    strain, snaps = _read(p)
    assert abs(strain[-1] - 0.1) < 1e-8
    assert cli.main(["run", "--resume", p, "--quiet"]) == 0
    assert "nothing to do" in capsys.readouterr().err
    assert np.array_equal(_read(p)[1], snaps)
