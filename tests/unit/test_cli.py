"""The `run` subcommand: bad input gives exit code 2 and one message without a traceback;
the same scene and seed give the same run file twice."""
from __future__ import annotations

import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def run_cli(*args, cwd=None):
    env = dict(os.environ, OMPI_MCA_rmaps_base_oversubscribe="1")
    return subprocess.run([sys.executable, "-m", "hpc_lfdem.cli", "run", *args],
                          capture_output=True, text=True, cwd=cwd or ROOT, env=env,
                          timeout=120)


@pytest.mark.parametrize("item, key", [("particles.phi=0.95", "particles.phi"),
                                       ("contact.kn=-1", "contact.kn"),
                                       ("particles.nn=3", "particles.nn")])
def test_bad_scene_exit_code_2_no_traceback(item, key, tmp_path):
    p = run_cli("--set", item, "-o", str(tmp_path / "x.h5"), "--quiet")
    assert p.returncode == 2
    assert "Traceback" not in p.stderr and "Traceback" not in p.stdout
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and key in lines[0] and lines[0].startswith("hpc-lfdem run: error:")
    assert not (tmp_path / "x.h5").exists()


def test_missing_scene_file(tmp_path):
    p = run_cli(str(tmp_path / "nope.toml"), "-o", str(tmp_path / "x.h5"))
    assert p.returncode == 2 and "Traceback" not in p.stderr and "cannot read" in p.stderr


def _datasets(path):
    out = {}
    with h5py.File(path) as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
            for k, v in obj.attrs.items():
                out[f"{name}@{k}"] = v
        f.visititems(visit)
        for k, v in f["provenance"].attrs.items():
            out[f"provenance@{k}"] = v
        for k, v in f["scene"].attrs.items():
            out[f"scene@{k}"] = v
    return out


def test_same_scene_and_seed_same_file(tmp_path):
    from hpc_lfdem import cli
    paths = [str(tmp_path / f"r{k}.h5") for k in range(2)]
    args = ["--set", "particles.N=100", "--set", "particles.phi=0.74",
            "--set", "run.max_steps=20", "--set", "run.snapshot_every=0.005", "--quiet"]
    for p in paths:
        assert cli.main(["run", "-o", p, *args]) == 0
    a, b = _datasets(paths[0]), _datasets(paths[1])
    assert set(a) == set(b)
    assert "provenance@started" in a
    assert len([k for k in a if k.startswith("snapshots/") and k.endswith("/position")]) >= 2
    assert len(a["timeseries/strain"]) == 20
    for k in a:
        if k in ("provenance@started", "timeseries/wall"):      # wall-clock times
            continue
        va, vb = np.asarray(a[k]), np.asarray(b[k])
        assert va.shape == vb.shape, k
        assert np.array_equal(va, vb, equal_nan=va.dtype.kind == "f"), k
    # a different seed really gives a different run
    p3 = str(tmp_path / "r3.h5")
    assert cli.main(["run", "-o", p3, *args, "--set", "particles.seed=7"]) == 0
    c = _datasets(p3)
    assert not np.array_equal(a["timeseries/shear_rate"], c["timeseries/shear_rate"])
