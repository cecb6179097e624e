"""kill -9 at random moments, then `run --resume`, many times over: does the run file survive
and does the chain end with the uninterrupted run?

One reference run to --steps steps, then a chain on the same scene: start the run, SIGKILL it
at a random moment, check the run file, resume, SIGKILL again, ..., --kills times, then let
the last resume finish. A kill comes, with probability --setup, at a random moment of the
start-up (imports, set-up, before the run file changes), else at a random moment within
--window seconds after the run file first changed (the resume's cut-back or the new file),
so the machine's speed does not decide where kills land. Snapshots are written every step,
so write sessions are frequent and many kills land inside one. After each kill:
  opens    the run file opens with plain h5py (before anything repairs it)
  prefix   every time-series row and every snapshot in it equals the reference's, bit for bit
           (one rank: a resume is bitwise), and it holds at least the checkpoint's rows
At the end the run file must equal the reference (time series without gap or duplicate).
A kill before the first checkpoint restarts the run with --overwrite (nothing to resume).

    python scripts/kill_chain.py --kills 100 --out /tmp/kills   # prints one line per kill
Exit code 0 when every check held, 1 otherwise."""
from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time

import h5py
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)                 # this checkout's hpc_lfdem, as the runs use
SNAP_KEYS = ("position", "radius", "velocity", "omega", "contact_i", "contact_j",
             "contact_state", "force_normal", "force_tangential")


def scene_args(steps: int) -> list[str]:
    return ["--quiet", "--set", "particles.N=100", "--set", "particles.phi=0.74",
            "--set", "run.strain=100", "--set", f"run.max_steps={steps}",
            "--set", "run.snapshot_every=1e-9", "--set", "run.checkpoint_strain=0.001",
            "--set", "run.checkpoint_seconds=0"]


def env() -> dict:
    e = {k: v for k, v in os.environ.items()
         if not k.startswith(("OMPI_", "PMIX_", "PRTE_", "OPAL_", "HYDRA_", "PMI_"))}
    e["PYTHONPATH"] = ROOT + os.pathsep + e.get("PYTHONPATH", "")
    return e


def command(args: list[str]) -> list[str]:
    return [sys.executable, "-m", "hpc_lfdem.cli", "run", *args]


def read(path: str) -> tuple[dict, dict]:
    """(time series without the clock, snapshots by name) of a run file."""
    with h5py.File(path, "r") as f:
        ts = {k: f["timeseries"][k][()] for k in f["timeseries"] if k != "wall"}
        snaps = {}
        for name, g in f["snapshots"].items():
            snaps[name] = {k: g[k][()] for k in SNAP_KEYS}
            snaps[name].update({a: g.attrs[a] for a in ("strain", "time", "step")})
        return ts, snaps


def check_prefix(path: str, ref: tuple[dict, dict], need_rows: int) -> str:
    """'' when the run file holds a bitwise prefix of the reference, else what is wrong."""
    try:
        ts, snaps = read(path)
    except Exception as exc:                        # noqa: BLE001 - that is the finding
        return f"does not open: {type(exc).__name__}: {str(exc)[:120]}"
    rts, rsnaps = ref
    n = {len(v) for v in ts.values()}
    if len(n) != 1:
        return f"time-series columns of unequal length {sorted(n)}"
    n = n.pop()
    if n < need_rows:
        return f"{n} rows, its checkpoint has {need_rows}"
    for k, v in ts.items():
        if not np.array_equal(v, rts[k][:n], equal_nan=True):
            return f"time series {k} differs from the reference"
    for name, s in snaps.items():
        r = rsnaps.get(name)
        if r is None or any(not np.array_equal(s[k], r[k]) for k in s):
            return f"snapshot {name} differs from the reference"
    return ""


def checkpoint_rows(path: str) -> int:
    from hpc_lfdem.io import checkpoint
    try:
        return int(checkpoint.latest(path)[1]["run"]["n_rows"])
    except checkpoint.CheckpointError:
        return -1                                   # none yet


def _stamp(path: str):
    try:
        st = os.stat(path)
        return st.st_mtime_ns, st.st_size
    except FileNotFoundError:
        return None


def kill_moment(proc, path, rng, a):
    """Wait for the moment to kill: ('set-up' | 'writing', seconds), or (None, 0) when the
    run ended first."""
    t0, before = time.time(), _stamp(path)
    if rng.random() < a.setup:                     # during the start-up
        delay = rng.uniform(0.0, 3.0)
        while time.time() < t0 + delay:
            if proc.poll() is not None:
                return None, 0.0
            if _stamp(path) != before:
                return "set-up (ended)", time.time() - t0
            time.sleep(0.002)
        return "set-up", delay
    while _stamp(path) == before:                 # until this process writes
        if proc.poll() is not None:
            return None, 0.0
        time.sleep(0.002)
    delay = rng.uniform(0.0, a.window)
    try:
        proc.wait(timeout=delay)
        return None, 0.0
    except subprocess.TimeoutExpired:
        return "writing", delay


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--out", default="kill_chain")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--window", type=float, default=1.0)
    ap.add_argument("--setup", type=float, default=0.2)
    a = ap.parse_args(argv)
    rng = random.Random(a.seed)
    os.makedirs(a.out, exist_ok=True)
    ref_path, path = os.path.join(a.out, "ref.h5"), os.path.join(a.out, "run.h5")
    base = scene_args(a.steps)
    if not os.path.exists(ref_path) or checkpoint_rows(ref_path) != a.steps:
        subprocess.run(command(["-o", ref_path, "--overwrite", *base]), env=env(),
                       check=True, cwd=ROOT)
    ref = read(ref_path)
    for p in (path, path + ".ckpt", path + ".ckpt.prev"):
        if os.path.exists(p):
            os.remove(p)
    bad = unopenable = pending = 0
    kills = 0
    while True:
        rows = checkpoint_rows(path)
        args = (["--resume", path, "--quiet"] if rows >= 0
                else ["-o", path, "--overwrite", *base])
        proc = subprocess.Popen(command(args), env=env(), cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if kills == a.kills:
            _, err = proc.communicate(timeout=600)
            break
        where, delay = kill_moment(proc, path, rng, a)
        if where is None:
            _, err = proc.communicate()
            print(f"kill {kills + 1}: the run ended by itself (code {proc.returncode}) "
                  "before the kill", flush=True)
            break
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
        kills += 1
        if not os.path.exists(path):
            print(f"kill {kills}: {where} +{delay:.2f} s, no run file yet", flush=True)
            continue
        need = max(checkpoint_rows(path), 0)
        why = check_prefix(path, ref, need)
        unopenable += why.startswith("does not open")
        if os.path.exists(path + ".journal"):     # cut after its journal: what resume does
            pending += 1
            from hpc_lfdem.io import journal
            journal.recover(path)
            why = (why + "; after recover: " if why else "journal replayed: ") + \
                (check_prefix(path, ref, need) or "ok")
        bad += bool(why) and not why.endswith("ok")
        print(f"kill {kills}: {where} +{delay:.2f} s, checkpoint {need} rows: "
              + (why or "ok"), flush=True)
    if proc.returncode is None:
        _, err = proc.communicate(timeout=600)
    final = check_prefix(path, ref, a.steps) if proc.returncode == 0 else \
        f"last resume exited {proc.returncode}: {err.strip()[-300:]}"
    print(f"end: {final or 'equals the reference'}; {kills} kills, {bad} damaged files, "
          f"{unopenable} not openable before recovery, {pending} journals replayed",
          flush=True)
    return 0 if not bad and not final else 1


if __name__ == "__main__":
    sys.exit(main())
