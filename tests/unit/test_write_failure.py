"""A failing write (full disk, quota) stops the run with exit 74 and one message naming the
file and the cause (ENOSPC), on every rank, and the run file still opens with everything up
to its last completed write: injected failures (before a session and in the middle of one),
two ranks, and a real 3 MB tmpfs when this process may mount one."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import uuid

import h5py
import pytest

from launch import child_env

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ARGS = ["--quiet", "--set", "particles.N=100", "--set", "particles.phi=0.74",
        "--set", "run.max_steps=300", "--set", "run.snapshot_every=0.003"]

# the child patches the writer, then runs the real entry point
INJECT = """
import errno, sys
from hpc_lfdem.io import runfile
mode, after = sys.argv[1], int(sys.argv[2])
calls = [0]
if mode == "reserve":
    real = runfile._reserve
    def fake(path, nbytes):
        calls[0] += 1
        if calls[0] > after:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, nbytes)
    runfile._reserve = fake
else:
    real = runfile.RunWriter._write_rows
    def fake(self, f):
        calls[0] += 1
        real(self, f)
        if calls[0] > after:
            f.flush()                       # part of the session reaches the disk
            raise OSError(errno.ENOSPC, "No space left on device")
    runfile.RunWriter._write_rows = fake
sys.argv = ["hpc-lfdem"] + sys.argv[3:]
from hpc_lfdem import cli
cli.entry()
"""


def check_readable(out, min_rows=1):
    with h5py.File(out, "r") as f:
        n = f["timeseries/strain"].shape[0]
        assert n >= min_rows
        for k in f["timeseries"]:
            assert f["timeseries"][k].shape == (n,)
            f["timeseries"][k][()]
        for name in f["snapshots"]:
            f["snapshots"][name]["position"][()]
        return n, len(f["snapshots"])


@pytest.mark.parametrize("mode", ["reserve", "session"])
def test_injected_enospc_stops_with_74_and_keeps_the_file(tmp_path, mode):
    out = tmp_path / "run.h5"
    p = subprocess.run([sys.executable, "-c", INJECT, mode, "3", "run", "-o", str(out), *ARGS],
                       cwd=ROOT, env=child_env(), capture_output=True, text=True, timeout=180)
    assert p.returncode == 74, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in p.stderr
    assert str(out) in lines[0] and "ENOSPC" in lines[0]
    n, snaps = check_readable(out)
    assert snaps >= 2


@pytest.mark.skipif(shutil.which("mpirun") is None, reason="no mpirun")
def test_injected_enospc_two_ranks_every_rank_exits(tmp_path):
    out = tmp_path / "run.h5"
    p = subprocess.run(["mpirun", "-n", "2", "--oversubscribe", sys.executable, "-c", INJECT,
                        "session", "3", "run", "-o", str(out), *ARGS], cwd=ROOT, env=child_env(),
                       capture_output=True, text=True, timeout=240)
    assert p.returncode == 74, p.stderr
    assert "ENOSPC" in p.stderr and "MPI_ABORT" not in p.stderr
    check_readable(out)


def _mount_tmpfs(where, size="3m"):
    if os.getuid() != 0 or shutil.which("mount") is None:
        return False
    os.makedirs(where, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                       capture_output=True)
    return r.returncode == 0


def test_real_full_tmpfs(tmp_path):
    where = tmp_path / f"tmpfs-{uuid.uuid4().hex[:6]}"
    if not _mount_tmpfs(where):
        pytest.skip("cannot mount a tmpfs here (needs root and mount rights)")
    try:
        out = where / "run.h5"
        p = subprocess.run([sys.executable, "-m", "hpc_lfdem.cli", "run", "-o", str(out),
                            "--quiet", "--set", "particles.N=400",
                            "--set", "run.snapshot_every=0.0005",
                            "--set", "run.checkpoint_strain=0.01",
                            "--set", "run.max_steps=5000"],
                           cwd=ROOT, env=child_env(), capture_output=True, text=True, timeout=600)
        assert p.returncode == 74, p.stderr[-2000:]
        assert "ENOSPC" in p.stderr and "Traceback" not in p.stderr
        assert "Segmentation" not in p.stderr
        check_readable(out)
    finally:
        subprocess.run(["umount", str(where)], capture_output=True)
