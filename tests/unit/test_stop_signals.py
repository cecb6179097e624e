"""Stop signals and kill -9: SIGTERM, SIGINT and SIGUSR1 stop a one-rank run at a step
boundary with a final snapshot and checkpoint, exit code 75 and one message; SIGUSR1 and
SIGTERM sent to mpirun do the same on two ranks (mpirun itself reports 1 after its own
SIGTERM, Open MPI's rule); a run killed with SIGKILL resumes from its last checkpoint with a
time series that has no gap and no duplicate."""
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

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ARGS = ["--quiet", "--set", "particles.N=100", "--set", "particles.phi=0.74",
        "--set", "run.strain=100", "--set", "run.snapshot_every=0.01",
        "--set", "run.checkpoint_strain=0.002"]


def env():
    e = {k: v for k, v in os.environ.items()
         if not k.startswith(("OMPI_", "PMIX_", "PRTE_", "OPAL_", "HYDRA_", "PMI_"))}
    e["OMPI_MCA_rmaps_base_oversubscribe"] = "1"
    if os.getuid() == 0:
        e["OMPI_ALLOW_RUN_AS_ROOT"] = e["OMPI_ALLOW_RUN_AS_ROOT_CONFIRM"] = "1"
    return e


def start(out, launcher=(), extra=()):
    cmd = [*launcher, sys.executable, "-m", "mpi4py", "-m", "hpc_lfdem.cli", "run", "-o",
           str(out), *ARGS, *extra]
    return subprocess.Popen(cmd, cwd=ROOT, env=env(), stdout=subprocess.PIPE,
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


def test_kill_9_then_resume_continues_without_gap(tmp_path):
    out = tmp_path / "run.h5"
    proc = start(out, extra=["--set", "run.max_steps=400"])
    wait_for_checkpoint(proc, out)
    time.sleep(0.5)
    proc.kill()
    proc.communicate(timeout=30)
    res = subprocess.run([sys.executable, "-m", "hpc_lfdem.cli", "run", "--resume", str(out),
                          "--quiet"], cwd=ROOT, env=env(), capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    with h5py.File(out, "r") as f:
        t = f["timeseries/time"][()]
        assert f.attrs["status"] == "finished"
        assert len(t) == 400 and np.all(np.diff(t) > 0)
        assert np.allclose(np.cumsum(f["timeseries/dt"][()]), t, rtol=1e-12)
        steps = [f["snapshots"][k].attrs["step"] for k in sorted(f["snapshots"])]
        assert np.all(np.diff(steps) > 0)
