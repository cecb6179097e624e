"""Stop signals and kill -9: SIGTERM, SIGINT and SIGUSR1 stop a one-rank run at a step
boundary with a final snapshot and checkpoint, exit code 75 and one message; SIGUSR1 and
SIGTERM sent to mpirun do the same on two ranks (mpirun itself reports 1 after its own
SIGTERM, Open MPI's rule); a signal during the set-up stops the run before its first step,
with the same code and a run file that --resume continues (kill -9: test_kill_9.py)."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from hpc_lfdem.run_control import STOP_SIGNALS as STOP
from launch import child_env

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ARGS = ["--quiet", "--set", "particles.N=100", "--set", "particles.phi=0.74",
        "--set", "run.strain=100", "--set", "run.snapshot_every=0.01",
        "--set", "run.checkpoint_strain=0.002"]


def start(out, launcher=(), extra=()):
    cmd = [*launcher, sys.executable, "-m", "mpi4py", "-m", "hpc_lfdem.cli", "run", "-o",
           str(out), *ARGS, *extra]
    return subprocess.Popen(cmd, cwd=ROOT, env=child_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for_checkpoint(proc, out, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline and not os.path.exists(str(out) + ".ckpt.prev"):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    assert os.path.exists(str(out) + ".ckpt.prev")


def check_stopped(out):
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "stopped"
        last = f["snapshots"][sorted(f["snapshots"])[-1]]
        n = f["timeseries/strain"].shape[0]
        assert last.attrs["step"] == n             # the final snapshot is of the last step
    from hpc_lfdem.io import checkpoint
    _, ck = checkpoint.latest(str(out))
    assert ck["scalars"]["steps"] == n and ck["run"]["outcome"] == "stopped"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGUSR1])
def test_signal_stops_one_rank_with_code_75(tmp_path, sig):
    out = tmp_path / "run.h5"
    proc = start(out)
    wait_for_checkpoint(proc, out)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 75, err
    assert "Traceback" not in err and f"stopped by {signal.Signals(sig).name}" in err
    check_stopped(out)


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="no mpirun")
@pytest.mark.parametrize("sig", [signal.SIGUSR1, signal.SIGTERM])
def test_signal_to_mpirun_stops_two_ranks(tmp_path, sig):
    out = tmp_path / "run.h5"
    proc = start(out, launcher=("mpirun", "-n", "2", "--oversubscribe"))
    wait_for_checkpoint(proc, out, timeout=180)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=90)
    # mpirun forwards SIGUSR1 and reports the ranks' code; after its own SIGTERM it
    # reports 1 whatever the ranks did, so the status in the run file is what counts
    assert proc.returncode == (75 if sig == signal.SIGUSR1 else 1), err
    assert "MPI_ABORT" not in err and "Traceback" not in err
    assert f"stopped by {signal.Signals(sig).name}" in err
    check_stopped(out)


def caught(pid, sig):
    """True when process `pid` has a handler for `sig` (Linux: SigCgt in /proc)."""
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (sig - 1) & 1)
    return False


def children(pid):
    out = []
    for d in os.listdir("/proc"):
        try:
            with open(f"/proc/{d}/stat") as fh:
                if d.isdigit() and int(fh.read().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d))
        except (OSError, ValueError, IndexError):
            pass
    return out


def signal_in_setup(proc, out, sig, ranks=()):
    """Send `sig` to proc once its ranks (proc itself, or `ranks()`) catch every stop signal,
    i.e. as soon as `run` has begun, while the set-up still runs (no run file yet). (The
    handlers go in one after another: waiting for SIGTERM's alone raced with SIGUSR1's.)"""
    deadline = time.time() + 120
    while time.time() < deadline:
        assert proc.poll() is None, proc.communicate()
        pids = ranks() if ranks else [proc.pid]
        if pids and all(caught(p, s) for p in pids for s in STOP):
            break
        time.sleep(0.005)
    assert not os.path.exists(out), "the set-up was over before the signal"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 75, err
    assert "Traceback" not in err and "MPI_ABORT" not in err
    assert (f"stopped by {signal.Signals(sig).name} during the set-up, before the first "
            "step") in err
    with h5py.File(out, "r") as f:                # a run file --resume takes
        assert f.attrs["status"] == "stopped" and f["timeseries/strain"].shape == (0,)
        assert [f["snapshots"][k].attrs["step"] for k in f["snapshots"]] == [0]
    from hpc_lfdem.io import checkpoint
    _, ck = checkpoint.latest(str(out))
    assert ck["scalars"]["steps"] == 0 and ck["run"]["outcome"] == "stopped"


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs /proc")
def test_sigint_during_setup_stops_before_the_first_step_and_resumes(tmp_path):
    """SIGINT (Ctrl-C) while the set-up runs: no traceback, exit 75, a run file at step 0
    with its checkpoint; the resumed run equals the uninterrupted one bit for bit."""
    out, ref = tmp_path / "run.h5", tmp_path / "ref.h5"
    steps = ["--set", "run.max_steps=30"]
    signal_in_setup(start(out, extra=steps), out, signal.SIGINT)
    res = subprocess.run([sys.executable, "-m", "hpc_lfdem.cli", "run", "--resume", str(out),
                          "--quiet"], cwd=ROOT, env=child_env(), capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    p = start(ref, extra=steps)
    assert p.wait(timeout=300) == 0, p.communicate()
    with h5py.File(out, "r") as a, h5py.File(ref, "r") as b:
        assert a["timeseries/strain"].shape == (30,)
        for k in a["timeseries"]:
            if k != "wall":
                assert np.array_equal(a["timeseries"][k][()], b["timeseries"][k][()],
                                      equal_nan=True), k
        assert sorted(a["snapshots"]) == sorted(b["snapshots"])
        for s in b["snapshots"]:
            for k in ("position", "velocity", "contact_i", "force_tangential"):
                assert np.array_equal(a["snapshots"][s][k][()], b["snapshots"][s][k][()])


@pytest.mark.skipif(shutil.which("mpirun") is None or not os.path.exists("/proc/self/status"),
                    reason="needs mpirun and /proc")
def test_sigusr1_to_mpirun_during_setup_two_ranks(tmp_path):
    out = tmp_path / "run.h5"
    proc = start(out, launcher=("mpirun", "-n", "2", "--oversubscribe"))
    signal_in_setup(proc, out, signal.SIGUSR1, ranks=lambda: ranks_of(proc.pid, 2))


def ranks_of(pid, n):
    """The n rank processes of mpirun `pid`, once each runs Python (between fork and exec a
    child still has mpirun's command line and its handlers, which catch the stop signals:
    taking it for a rank raced), else []."""
    found = []
    for c in children(pid):
        try:
            exe = os.readlink(f"/proc/{c}/exe")
            cmd = open(f"/proc/{c}/cmdline").read()
        except OSError:
            continue
        if "python" in os.path.basename(exe) and "hpc_lfdem" in cmd:
            found.append(c)
    return found if len(found) == n else []
