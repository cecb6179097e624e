"""Simulation.run(strain, writers, quiet): writers of one's own beside a RunWriter get the
same rows and snapshots as the file; a second call and run_cli.resume continue the run loop
as one run (bit for bit); one StopSignals at a time, the caller's when it has one."""
from __future__ import annotations

import os
import signal

import h5py
import numpy as np
from mpi4py import MPI

from hpc_lfdem import run_cli, run_control, scene
from hpc_lfdem.io.runfile import RunWriter
from hpc_lfdem.simulation import Simulation

SETS = ["particles.N=40", "run.snapshot_every=0.01", "run.checkpoint_strain=0.006"]


class Memory:
    """A writer that keeps η and the snapshots' strains in memory."""

    def __init__(self, sim):
        self.sim, self.eta, self.snaps = sim, [], []

    def record(self, sol):
        self.eta.append(sol.stress_total[1] / sol.shear_rate)

    def snapshot(self, sol, reason=""):
        self.snaps.append((self.sim.strain, reason))


def new(*extra):
    return Simulation(scene.load(None, SETS + list(extra)), MPI.COMM_SELF)


def read(path):
    with h5py.File(path, "r") as f:
        ts = {k: f["timeseries"][k][()] for k in f["timeseries"] if k not in ("wall",
                                                                               "imbalance")}
        snaps = [(g.attrs["strain"], g.attrs.get("reason", "")) for g in
                 f["snapshots"].values()]
        return ts, snaps


def test_own_writer_beside_a_run_writer(tmp_path):
    sim = new()
    path = str(tmp_path / "a.h5")
    mem, writer = Memory(sim), RunWriter(path, sim, overwrite=True)
    assert sim.run(strain=0.02, writers=[mem, writer]) == "finished"
    writer.close()
    ts, snaps = read(path)
    assert len(mem.eta) == len(ts["viscosity"]) > 10
    assert np.array_equal(mem.eta, ts["viscosity"])           # the same rows, bit for bit
    assert [s for s, _ in mem.snaps] == [s for s, _ in snaps]
    assert os.path.exists(path + ".ckpt")                      # beside the run file only
    assert writer.status == mem.status == "finished"


def test_second_run_call_continues_the_loop(tmp_path):
    one, two = new(), new()
    a, b = Memory(one), Memory(two)
    one.run(strain=0.03, writers=[a])
    two.run(strain=0.015, writers=[b])
    two.run(strain=0.03, writers=[b])
    assert one.steps == two.steps and one.strain == two.strain
    assert np.array_equal(a.eta, b.eta)
    # the same regular snapshots; the first call's last instant is one more ('end')
    assert [s for s in b.snaps if s[1] != "end"] == [s for s in a.snaps if s[1] != "end"]


def test_resume_from_python_equals_the_uninterrupted_run(tmp_path):
    full, part = str(tmp_path / "full.h5"), str(tmp_path / "part.h5")
    for path, steps in ((full, 60), (part, 30)):
        sim = new(f"run.max_steps={steps}")
        writer = RunWriter(path, sim, overwrite=True)
        assert sim.run(writers=[writer]) == "finished"
        writer.close()
    sim, writer = run_cli.resume(part, ["run.max_steps=60"], comm=MPI.COMM_SELF)
    assert sim.steps == 30 and sim.loop.next_snap > abs(sim.strain)
    assert sim.run(writers=[writer]) == "finished"
    writer.close()
    ta, sa = read(full)
    tb, sb = read(part)
    assert ta.keys() == tb.keys()
    for k in ta:
        assert np.array_equal(ta[k], tb[k]), k
    # the stopped part's last instant stays in its file ('end'), as with --resume
    assert sb == sa[:2] + [sb[2]] + sa[2:] and sb[2][1] == "end"


def test_run_uses_the_callers_stop_signals():
    """Inside the caller's StopSignals (run_cli.main's) a signal caught before the run stops
    it before its first step; without one, run installs its own for the run only."""
    before = signal.getsignal(signal.SIGUSR1)
    sim = new("run.max_steps=3")
    with run_control.StopSignals() as stop:
        os.kill(os.getpid(), signal.SIGUSR1)
        assert stop.received == signal.SIGUSR1
        assert sim.run() == "stopped" and sim.steps == 0
        assert run_control.StopSignals.active is stop
    assert run_control.StopSignals.active is None
    assert signal.getsignal(signal.SIGUSR1) is before
    assert sim.run() == "finished" and sim.steps == 3
    assert run_control.StopSignals.active is None
    assert signal.getsignal(signal.SIGUSR1) is before


def test_resume_of_a_finished_run_from_python_has_nothing_to_do(tmp_path):
    """As `run --resume` on a finished run: NothingToDo, and the file is left as it was (a
    resume would have added a second 'end' snapshot)."""
    import pytest
    path = str(tmp_path / "done.h5")
    sim = new("run.max_steps=30")
    writer = RunWriter(path, sim, overwrite=True)
    assert sim.run(writers=[writer]) == "finished"
    writer.close()
    before = read(path)
    with pytest.raises(run_cli.NothingToDo, match="finished .*nothing to do"):
        run_cli.resume(path, comm=MPI.COMM_SELF)
    after = read(path)
    assert after[1] == before[1]
    assert all(np.array_equal(after[0][k], before[0][k]) for k in before[0])
    sim, writer = run_cli.resume(path, ["run.max_steps=40"], comm=MPI.COMM_SELF)
    assert sim.run(writers=[writer]) == "finished" and sim.steps == 40
    writer.close()
