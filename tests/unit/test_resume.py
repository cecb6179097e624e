"""`run --resume`: a run stopped and continued from its checkpoint equals the uninterrupted run
bit for bit on one rank (time series and snapshots), keeps its time series without gap or
duplicate, refuses a changed scene naming the key, and falls back to the previous checkpoint
when the newest is damaged."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from hpc_lfdem import cli

# Small and fast: N = 100 at a large disp_max, so that rebuilds (which reorder particles and
# the pair list) happen every few steps and the checkpoint falls between two of them. 2 x 40
# steps instead of 2 x 200: the property is per step and per rebuild, and 80 steps already
# cross ~10 rebuilds and several snapshots on each side of the checkpoint.
BASE = ["--quiet", "--set", "particles.N=100", "--set", "particles.phi=0.74",
        "--set", "run.disp_max=0.01", "--set", "run.snapshot_every=0.004",
        "--set", "run.checkpoint_strain=0.003"]
HALF, FULL = 40, 80


def read(path):
    with h5py.File(path, "r") as f:
        ts = {k: f["timeseries"][k][()] for k in f["timeseries"]}
        snaps = {int(g.attrs["step"]): {k: g[k][()] for k in g} | {"reason": g.attrs.get(
            "reason", "")} for g in f["snapshots"].values()}
        return ts, snaps, dict(f.attrs)


# the same with LF-DEM's output protocol: its landings and steps of length 0 (every 2-4
# steps here) are in the checkpoint's state too
@pytest.fixture(scope="module", params=[[], ["--set", "run.land_every=0.0025"]],
                ids=["plain", "land_every"])
def runs(tmp_path_factory, request):
    d = tmp_path_factory.mktemp("resume")
    full, part = str(d / "full.h5"), str(d / "part.h5")
    base = BASE + request.param
    assert cli.main(["run", "-o", full, *base, "--set", f"run.max_steps={FULL}"]) == 0
    assert cli.main(["run", "-o", part, *base, "--set", f"run.max_steps={HALF}"]) == 0
    from hpc_lfdem.io import checkpoint
    _, ck = checkpoint.latest(part)
    assert cli.main(["run", "--resume", part, *BASE[:1], "--set",
                     f"run.max_steps={FULL}"]) == 0
    return full, part, ck, d, base


def test_checkpoint_falls_between_rebuilds(runs):
    """The stop point is not a rebuild, so the restore must rebuild the old layout."""
    _, _, ck, _, _ = runs
    s = ck["scalars"]
    assert s["steps"] == HALF and s["rebuilds"] >= 3
    assert s["build_strain"] != s["strain"]
    assert s["shift"] != s["shift_build"]


def test_resumed_run_equals_uninterrupted_bit_for_bit(runs):
    full, part, _, _, _ = runs
    ta, sa, aa = read(full)
    tb, sb, ab = read(part)
    assert set(ta) == set(tb)
    for k in ta:
        assert ta[k].shape == (FULL,), k
        if k == "wall":                      # the clock; it counts on across the resume
            assert np.all(np.diff(tb[k]) > 0)
            continue
        assert np.array_equal(ta[k], tb[k], equal_nan=True), k
    # the resumed run has one extra snapshot: the one the first part ended with
    extra = set(sb) - set(sa)
    assert extra <= {HALF} and set(sa) <= set(sb)
    for step in sa:
        for k in ("position", "velocity", "omega", "contact_i", "contact_j", "contact_state",
                  "force_normal", "force_tangential"):
            assert np.array_equal(sa[step][k], sb[step][k]), (step, k)
    assert aa["status"] == ab["status"] == "finished"


def test_time_series_has_no_gap_and_no_duplicate(runs):
    _, part, _, _, _ = runs
    ts, _, _ = read(part)
    assert np.all(np.diff(ts["time"]) > 0)
    assert np.allclose(np.cumsum(ts["dt"]), ts["time"], rtol=1e-12, atol=0)


def test_resume_refuses_a_changed_scene_naming_the_key(runs, capsys):
    _, part, _, _, _ = runs
    assert cli.main(["run", "--resume", part, "--quiet", "--set", "contact.mu=0.5",
                     "--set", "run.max_steps=100"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "contact.mu" in err[0] and "1.0 -> 0.5" in err[0]


def test_finished_run_resumed_does_nothing(runs, capsys):
    _, part, _, _, _ = runs
    before = read(part)[0]["strain"]
    assert cli.main(["run", "--resume", part, "--quiet"]) == 0
    assert "nothing to do" in capsys.readouterr().err
    assert np.array_equal(read(part)[0]["strain"], before)


def test_damaged_checkpoint_falls_back_to_previous(runs, tmp_path):
    """A torn .ckpt (e.g. a disk error) is skipped for .prev, and the run continues to the
    same end as the uninterrupted one."""
    _, _, _, d, base = runs
    p = str(tmp_path / "r.h5")
    assert cli.main(["run", "-o", p, *base, "--set", f"run.max_steps={HALF}"]) == 0
    from hpc_lfdem.io import checkpoint
    prev = checkpoint.read_file(p + ".ckpt.prev")
    with open(p + ".ckpt", "r+b") as fh:
        fh.truncate(100)
    used, ck = checkpoint.latest(p)
    assert used.endswith(".ckpt.prev") and ck["scalars"]["steps"] == prev["scalars"]["steps"]
    assert ck["scalars"]["steps"] < HALF
    assert cli.main(["run", "--resume", p, "--quiet", "--set", f"run.max_steps={FULL}"]) == 0
    ta, _, _ = read(str(d / "full.h5"))
    tb, _, _ = read(p)
    assert np.array_equal(ta["strain"], tb["strain"])


def test_resume_without_checkpoint_exit_2(tmp_path, capsys):
    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        f["timeseries/strain"] = np.zeros(0)
    assert cli.main(["run", "--resume", str(p), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "no checkpoint" in err and "Traceback" not in err
