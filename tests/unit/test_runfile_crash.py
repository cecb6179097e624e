"""A run stopped by the batch system (SIGTERM) keeps everything it wrote: the file opens, every
snapshot in /snapshots is complete, and the time series is readable; it exits 75 (stopped,
resumable: run_control.py)."""
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_sigterm_mid_run_leaves_a_complete_file(tmp_path):
    out = tmp_path / "run.h5"
    cmd = [sys.executable, "-m", "hpc_lfdem.cli", "run", "-o", str(out), "--quiet",
           "--set", "particles.N=200", "--set", "run.strain=100",
           "--set", "run.snapshot_every=0.002"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.time() + 120
    while time.time() < deadline and (not out.exists() or out.stat().st_size < 200_000):
        time.sleep(0.2)       # until several snapshots are on disk
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 75, err
    assert "stopped by SIGTERM" in err and "Traceback" not in err
    with h5py.File(out, "r") as f:
        snaps = sorted(f["snapshots"])
        assert len(snaps) >= 2
        strains = []
        for name in snaps:
            g = f["snapshots"][name]
            assert g["position"].shape == (200, 2) and g["radius"].shape == (200,)
            m = g["contact_i"].shape[0]
            for k in ("contact_j", "contact_state", "force_normal", "force_tangential"):
                assert g[k].shape == (m,)
            strains.append(g.attrs["strain"])
        assert np.all(np.diff(strains) > 0)
        n = f["timeseries/strain"].shape[0]
        assert n > 0 and f["timeseries/viscosity"].shape == (n,)
