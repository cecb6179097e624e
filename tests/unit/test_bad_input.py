"""Bad input to `run` and `rigidity` exits 2 with one line naming the key or file and what is
allowed, before any work, with no traceback and no file left behind."""
from __future__ import annotations

import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from hpc_lfdem import cli
from hpc_lfdem import scene as scene_mod

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SMALL = ["--quiet", "--set", "particles.N=100", "--set", "particles.phi=0.74"]


def one_line(capsys, *words):
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    for w in words:
        assert w in err[0], (w, err[0])
    return err[0]


def npz(tmp_path, pos=None, rad=None, shift=None, name="init.npz"):
    """An init file for the SMALL scene, from its own packing, with edits."""
    from hpc_lfdem.packing import random_packing
    sc = scene_mod.load(None, ["particles.N=100", "particles.phi=0.74"])
    lx, ly = sc.box_lengths()
    p = sc.particles
    P, R = random_packing(p.N, p.radius_ratio, p.small_area_fraction, lx, ly, p.seed)
    P, R = np.array(P), np.array(R)
    if pos is not None:
        pos(P, R)
    if rad is not None:
        rad(P, R)
    path = tmp_path / name
    extra = {} if shift is None else {"shear_shift": shift}
    np.savez(path, position=P, radius=R, **extra)
    return str(path)


def run_bad(capsys, tmp_path, *args, words=()):
    out = tmp_path / "out" / "x.h5"
    assert cli.main(["run", "-o", str(out), *SMALL, *args]) == 2
    line = one_line(capsys, *words)
    assert not out.exists() and not (tmp_path / "out").exists()
    return line


def test_unwritable_output_is_found_before_any_work(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    assert cli.main(["run", "-o", str(tmp_path / "afile" / "x.h5"), *SMALL]) == 2
    one_line(capsys, "afile", "not a directory")
    assert cli.main(["run", "-o", "/proc/hpc_lfdem_test.h5", *SMALL]) == 2
    one_line(capsys, "/proc", "cannot create files")


def test_scene_not_utf8(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_bytes(b"[particles]\nN = 100 # \xe9t\xe9\n")
    run_bad(capsys, tmp_path, str(p), words=(str(p), "UTF-8"))


@pytest.mark.parametrize("opts", ["-ksp_type nonsense", "ksp_type cg"])
def test_bad_solver_options(tmp_path, capsys, opts):
    run_bad(capsys, tmp_path, "--set", f'solver.options="{opts}"', words=("solver.options",))


def test_repulsion_length_is_named(tmp_path, capsys):
    run_bad(capsys, tmp_path, "--set", "repulsion.length=5", words=("repulsion.length",))


def _nan(P, R):
    P[7] = np.nan


def _neg(P, R):
    R[3] = -R[3]


def _zero(P, R):
    R[3] = 0.0


def _same(P, R):
    P[5] = P[4]


def _full_overlap(P, R):
    P[5] = P[4] + [0.1, 0.0]


@pytest.mark.parametrize("edit, words", [
    (_nan, ("particle 7", "finite")), (_neg, ("radius of particle 3", "> 0")),
    (_zero, ("radius of particle 3", "> 0")), (_same, ("particles 4 and 5", "same position")),
    (_full_overlap, ("particles 4 and 5", "overlap"))])
def test_bad_init_file(tmp_path, capsys, edit, words):
    path = npz(tmp_path, pos=edit)
    run_bad(capsys, tmp_path, "--set", f'particles.init_file="{path}"',
            words=("particles.init_file",) + words)


def test_init_file_from_a_sheared_run_keeps_its_shift(tmp_path, capsys):
    """The configuration of a sheared run is only valid with its Lees–Edwards shift: it is
    read with it (no huge overlap at the first step), and without it the overlaps that
    appear across the boundary are refused, not silently accepted."""
    src = tmp_path / "src.h5"
    assert cli.main(["run", "-o", str(src), *SMALL, "--set", "run.max_steps=60",
                     "--set", "run.disp_max=0.02"]) == 0
    with h5py.File(src, "r") as f:
        last = f["snapshots"][sorted(f["snapshots"])[-1]]
        shift, ov0 = last.attrs["shear_shift"], f["timeseries/max_overlap"][-1]
        pos, rad = last["position"][()], last["radius"][()]
    assert shift > 0.5
    out = tmp_path / "cont.h5"
    assert cli.main(["run", "-o", str(out), *SMALL, "--set", "run.max_steps=1",
                     "--set", f'particles.init_file="{src}"']) == 0
    with h5py.File(out, "r") as f:
        assert f["timeseries/max_overlap"][0] < 2 * ov0 + 1e-3
    from hpc_lfdem import preflight
    sc = scene_mod.load(None, ["particles.N=100", "particles.phi=0.74"])
    i, j, d = preflight.overlapping_pairs(pos, rad, *sc.box_lengths(), 0.0)
    assert np.max(rad[i] + rad[j] - d, initial=0) > np.max(
        (lambda q: rad[q[0]] + rad[q[1]] - q[2])(preflight.overlapping_pairs(
            pos, rad, *sc.box_lengths(), shift)), initial=0)


def test_subprocess_bad_init_no_traceback_no_file(tmp_path):
    path = npz(tmp_path, pos=_same)
    out = tmp_path / "x.h5"
    p = subprocess.run([sys.executable, "-m", "hpc_lfdem.cli", "run", "-o", str(out), *SMALL,
                        "--set", f'particles.init_file="{path}"'], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr and not out.exists()
    assert len(p.stderr.strip().splitlines()) == 1


# ----------------------------------------------------------------------------- rigidity
def rig(*args):
    return subprocess.run([sys.executable, "-m", "hpc_lfdem.cli", "rigidity", *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_rigidity_foreign_hdf5(tmp_path):
    p = tmp_path / "other.h5"
    with h5py.File(p, "w") as f:
        f["data"] = np.arange(3)
    r = rig(str(p))
    assert r.returncode == 2 and "Traceback" not in r.stderr + r.stdout
    assert "not an hpc-lfdem run file" in r.stdout + r.stderr


LFDEM = """# np 4
#1: particle 1 label
#2: particle 2 label
#3: contact state
# 0.1 0 0
0 1 2
1 {j} 2
"""


def test_rigidity_lfdem_id_beyond_np(tmp_path):
    p = tmp_path / "int_x.dat"
    p.write_text(LFDEM.format(j=7))
    r = rig("--lfdem", str(p), "--out", str(tmp_path / "o.h5"))
    assert r.returncode == 2 and "Traceback" not in r.stderr + r.stdout
    assert "label 7" in r.stdout + r.stderr and not (tmp_path / "o.h5").exists()


def test_rigidity_lfdem_not_utf8(tmp_path):
    p = tmp_path / "int_x.dat"
    p.write_bytes(b"# np 4\n# \xff\xfe 0 0\n0 1 2\n")
    r = rig("--lfdem", str(p), "--out", str(tmp_path / "o.h5"))
    assert r.returncode == 2 and "UTF-8" in r.stdout + r.stderr


def test_rigidity_out_never_replaces_a_foreign_file(tmp_path):
    p = tmp_path / "int_x.dat"
    p.write_text(LFDEM.format(j=2))
    victim = tmp_path / "run.h5"
    with h5py.File(victim, "w") as f:
        f["timeseries/strain"] = np.arange(5.0)
    r = rig("--lfdem", str(p), "--out", str(victim))
    assert r.returncode == 2 and "was not written by rigidity" in r.stdout + r.stderr
    with h5py.File(victim, "r") as f:
        assert np.array_equal(f["timeseries/strain"][()], np.arange(5.0))
    mine = tmp_path / "mine.h5"
    assert rig("--lfdem", str(p), "--out", str(mine)).returncode == 0
    assert rig("--lfdem", str(p), "--out", str(mine)).returncode == 0   # its own: replaced


def test_too_many_ranks_is_named_before_any_work():
    """The slab check (3+ ranks on a small box) gives a message, not SlabDomain's traceback."""
    from hpc_lfdem import preflight
    sc = scene_mod.load(None, ["particles.N=100", "particles.phi=0.74"])
    with pytest.raises(preflight.InputError, match="ranks give slabs .* use at most"):
        preflight.check_ranks(sc, 8)
    preflight.check_ranks(sc, 2)
