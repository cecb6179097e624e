"""jobs/run.sbatch as a restart chain, driven locally: a fake `sbatch` on PATH queues the
job, a fake `srun` runs the command, and the driver runs each queued job and sends it USR1
(as SLURM's --signal=B:USR1@300 does) once the job has written a checkpoint of its own, so
that every job does some work and none finishes the run alone, however fast the machine. The
chain resubmits itself until the run is finished, and the run file then holds the
uninterrupted time series. Also with `mpirun -n 2` as the launcher (SRUN=mpirun ...):
mpirun forwards the shell's SIGUSR1 to both ranks and reports their code, 75, as srun does."""
from __future__ import annotations

import os
import shutil
import signal
import stat
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _exe(path, text):
    path.write_text(text)
    path.chmod(path.stat().st_mode | stat.S_IEXEC)


@pytest.mark.parametrize("launcher,steps", [
    ("", 600),                                    # the fake srun: one rank
    # mpirun as the launcher: the batch shell's SIGUSR1 is forwarded to both ranks
    pytest.param("mpirun -n 2 --oversubscribe", 300, marks=pytest.mark.skipif(
        shutil.which("mpirun") is None, reason="no mpirun")),
])
def test_chain_resubmits_until_finished(tmp_path, launcher, steps):
    bin_ = tmp_path / "bin"
    bin_.mkdir()
    queue = tmp_path / "queue"
    # sbatch: remember the command line (options dropped), print a job id
    _exe(bin_ / "sbatch", f'#!/bin/bash\nargs=()\nfor a in "$@"; do case "$a" in --*) ;; '
         f'*) args+=("$a");; esac; done\nprintf "%q " "${{args[@]}}" >> {queue}\n'
         f'echo >> {queue}\necho "Submitted batch job $RANDOM"\n')
    _exe(bin_ / "srun", '#!/bin/bash\nwhile [[ "$1" == --* ]]; do shift; done\nexec "$@"\n')
    scene = tmp_path / "chain.toml"
    scene.write_text("[particles]\nN = 100\nphi = 0.74\n[run]\nstrain = 100\n"
                     f"max_steps = {steps}\nsnapshot_every = 0.01\ncheckpoint_strain = 0.03\n"
                     "[contact]\n[repulsion]\n[lubrication]\n")
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("OMPI_", "PMIX_", "PRTE_", "OPAL_", "HYDRA_", "PMI_"))}
    env.update(PATH=f"{bin_}:{env['PATH']}", PYTHON=sys.executable,
               OUTDIR=str(tmp_path / "out"), SLURM_JOB_NAME="chain", SLURM_NTASKS="1",
               SLURM_JOB_NUM_NODES="1", CHAIN_SCRIPT=os.path.join(ROOT, "jobs/run.sbatch"),
               PYTHONPATH=ROOT)
    if launcher:
        env.update(SRUN=launcher, SLURM_NTASKS="2", OMPI_MCA_rmaps_base_oversubscribe="1")
        if os.getuid() == 0:
            env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    subprocess.run(["sbatch", "jobs/run.sbatch", str(scene)], cwd=ROOT, env=env, check=True,
                   capture_output=True)
    jobs, codes = 0, []
    while queue.read_text().strip() and jobs < 12:
        lines = queue.read_text().strip().splitlines()
        queue.write_text("\n".join(lines[1:]) + ("\n" if len(lines) > 1 else ""))
        jobs += 1
        env["SLURM_JOB_ID"] = str(1000 + jobs)
        proc = subprocess.Popen(["bash", "-c", "exec bash " + lines[0]], cwd=ROOT, env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        ckpt = tmp_path / "out" / "run.h5.ckpt"
        t0 = time.time()
        while proc.poll() is None and time.time() < t0 + 120:
            if ckpt.exists() and ckpt.stat().st_mtime > t0 + 0.2:   # this job's checkpoint
                proc.send_signal(signal.SIGUSR1)     # the batch shell gets the 'time limit'
                break
            time.sleep(0.05)
        out, _ = proc.communicate(timeout=120)
        codes.append(proc.returncode)
        assert proc.returncode == 0, out
        if "chain: resubmitting" in out:          # stopped by the signal: the ranks' code
            assert "run exited with 75" in out, out
    run = tmp_path / "out" / "run.h5"
    assert jobs >= 2, "the run finished in the first job: raise max_steps"
    with h5py.File(run, "r") as f:
        assert f.attrs["status"] == "finished"
        t = f["timeseries/time"][()]
        assert len(t) == steps and np.all(np.diff(t) > 0)
        assert int(f["provenance"].attrs["resumes"]) == jobs - 1
