"""kill -9 during `hpc-lfdem rigidity RUN.h5` leaves the run file as it was or with the new
/rigidity complete. The results are written in one journaled session at the end
(rigidity/store.merge), so the kills aim there: at a random moment between the file's first
change (the session reserves its space first) and the end of the process, as a run that is
not killed measures it, or at a random moment before (the analysis:
the file must then be byte for byte what it was; between the timings measured and the load,
some kills land after the session: complete). After a kill the file opens with plain
h5py (or, when the kill came after the journal's rename, `journal.recover` completes it),
and the next `rigidity` gives the results of a run that was not killed. A few kills by
default, forty in the slow set."""
from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from hpc_lfdem.io import journal
from hpc_lfdem.rigidity.synthetic import thinned_lattice, write_run_file

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def env():
    e = {k: v for k, v in os.environ.items()
         if not k.startswith(("OMPI_", "PMIX_", "PRTE_", "OPAL_", "HYDRA_", "PMI_"))}
    e["PYTHONPATH"] = ROOT + os.pathsep + e.get("PYTHONPATH", "")
    return e


def make_run_file(path):
    """120 snapshots of a thinned 900-particle lattice, and an earlier /rigidity to replace."""
    write_run_file(path, *thinned_lattice(30, 30, 120, 0.75, [1, 2, 3], [0.1, 0.6, 0.3], seed=1))
    with h5py.File(path, "a") as f:
        f.create_group("rigidity").attrs["old"] = 1


def start(path):
    return subprocess.Popen([sys.executable, "-m", "hpc_lfdem.cli", "rigidity", path],
                            cwd=ROOT, env=env(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def results(path):
    """/rigidity as {dataset path: array} plus its attrs, or None for the old one."""
    with h5py.File(path, "r") as f:
        g = f["rigidity"]
        if g.attrs.get("old") == 1:
            return None
        out = {}
        g.visititems(lambda k, v: out.__setitem__(k, v[()]) if isinstance(v, h5py.Dataset)
                     else out.__setitem__(k + "@", dict(v.attrs)))
        out["@"] = dict(g.attrs)
        return out


def same(a, b):
    return a.keys() == b.keys() and all(
        a[k] == b[k] if k.endswith("@") else np.array_equal(a[k], b[k]) for k in a)


def kill_chain(tmp_path, kills, seed):
    orig = str(tmp_path / "orig.h5")
    make_run_file(orig)
    with open(orig, "rb") as fh:
        before = fh.read()
    # the reference: a run that is not killed; when its file first changes, when it ends
    ref = str(tmp_path / "ref.h5")
    shutil.copy(orig, ref)
    t0, proc, changed = time.time(), start(ref), None
    while proc.poll() is None:
        if changed is None and os.path.getsize(ref) != len(before):
            changed = time.time() - t0
        time.sleep(0.0005)
    assert proc.returncode == 0 and changed is not None, proc.communicate()
    window = time.time() - t0 - changed         # the write session, then the exit
    want = results(ref)
    rng = random.Random(seed)
    # untouched: killed before the session; cut: inside it, before the journal's rename
    # (the file longer by the space reserved, its old bytes the same); complete: after
    seen = {"untouched": 0, "cut": 0, "complete": 0, "journal replayed": 0}
    path = str(tmp_path / "run.h5")
    for k in range(kills):
        shutil.copy(orig, path)
        in_merge = k % 4 != 3                  # most kills in the write session
        proc, t0 = start(path), time.time()
        at = rng.uniform(0.0, min(window, 0.4)) if in_merge else rng.uniform(0.0, 0.5 * changed)
        mark = None
        while proc.poll() is None:
            now = time.time()
            if in_merge and mark is None and os.path.getsize(path) != len(before):
                mark = now
            base = mark if in_merge else t0
            if base is not None and now >= base + at:
                proc.send_signal(signal.SIGKILL)
                break
            time.sleep(0.0005)
        proc.wait()
        if os.path.exists(path + journal.SUFFIX):    # cut after the journal's rename
            assert journal.recover(path)
            got = results(path)
            assert same(got, want), k
            seen["journal replayed"] += 1
        else:
            got = results(path)                      # opens with plain h5py
            if got is None:                          # as it was: every byte of it
                with open(path, "rb") as fh:
                    assert fh.read(len(before)) == before, k
                seen["untouched" if os.path.getsize(path) == len(before) else "cut"] += 1
            else:
                assert same(got, want), k
                seen["complete"] += 1
        if k == kills - 1 or got is None:           # the next rigidity finishes the job
            p = start(path)
            p.communicate()
            assert p.returncode == 0 and same(results(path), want), k
    return seen


def test_a_few_kills_during_rigidity(tmp_path):
    seen = kill_chain(tmp_path, kills=4, seed=3)
    print(seen)
    assert sum(seen.values()) == 4


@pytest.mark.slow
def test_forty_kills_during_rigidity(tmp_path):
    seen = kill_chain(tmp_path, kills=40, seed=11)
    print(seen)
    assert seen["cut"] >= 1 and seen["untouched"] >= 1 and seen["complete"] >= 1, seen
