"""The example scenes under scenes/ load, run a few steps and write their files; scenes that
leave out what stops particles overlapping are warned about."""
from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from hpc_lfdem import cli, scene

SCENES = sorted((Path(__file__).resolve().parents[2] / "scenes").glob("*.toml"))


@pytest.mark.parametrize("path", SCENES, ids=lambda p: p.stem)
def test_example_scene_runs(path, tmp_path):
    out = tmp_path / f"{path.stem}.h5"
    args = ["run", str(path), "-o", str(out), "--quiet", "--set", "particles.N=120",
            "--set", "run.max_steps=5"]
    assert cli.main(args) == 0
    with h5py.File(out) as f:
        assert len(f["timeseries/strain"]) == 5
        assert np.all(np.isfinite(f["timeseries/stress_total"][...]))


def test_scenes_without_contacts_are_warned_about():
    bare = scene.load("[particles]\nN = 100\n")
    assert "do not interact" in scene.warnings(bare)[0]
    lub_only = scene.load("[particles]\nN = 100\n[lubrication]\nmodel = 'normal'\n")
    assert "overlap" in scene.warnings(lub_only)[0]
    assert scene.warnings(scene.load(None)) == []
