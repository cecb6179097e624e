"""hpc_lfdem.open_run: a tiny run made here, read back without MPI; files held by a writer."""
import subprocess
import sys

import h5py
import numpy as np
import pytest

import hpc_lfdem

ARGS = ["--set", "particles.N=40", "--set", "particles.phi=0.8", "--set", "run.strain=0.06",
        "--set", "run.snapshot_every=0.02", "--set", "flow.stress=50", "--quiet"]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from hpc_lfdem import cli
    path = str(tmp_path_factory.mktemp("reader") / "run.h5")
    assert cli.main(["run", "-o", path, *ARGS]) == 0
    assert cli.main(["rigidity", path]) == 0
    return path


def test_reader_matches_plain_h5py(tiny_run):
    with hpc_lfdem.open_run(tiny_run) as run, h5py.File(tiny_run, "r") as f:
        assert run.scene.particles.N == 40 and run.scene.flow.stress == 50.0
        assert run.scene.text == f["scene"].attrs["text"]
        assert run.box == (f["box"].attrs["Lx"], f["box"].attrs["Ly"])
        assert run.status == "unknown" or isinstance(run.status, str)
        assert set(run.timeseries) == set(f["timeseries"])
        np.testing.assert_array_equal(run.timeseries["viscosity"], f["timeseries/viscosity"][()])
        names = sorted(f["snapshots"])
        assert run.snapshots.names == names and len(names) >= 3   # strain 0, 0.02, 0.04, end
        last = run.snapshots[-1]
        g = f["snapshots"][names[-1]]
        assert last.strain == g.attrs["strain"] and last.shear_shift == g.attrs["shear_shift"]
        for key in ("position", "radius", "contact_i", "contact_j", "contact_state",
                    "force_normal", "force_tangential"):
            np.testing.assert_array_equal(getattr(last, key), g[key][()])
        assert last.position.shape == (40, 2) and last.n == 40
        np.testing.assert_allclose(run.snapshots.strains(),
                                   [f["snapshots"][n].attrs["strain"] for n in names])
        rig = run.rigidity
        assert list(rig) == names
        np.testing.assert_array_equal(rig.summary["m_rig"], f["rigidity/summary/m_rig"][()])
        r = rig[names[-1]]
        np.testing.assert_array_equal(r.label, f["rigidity"][names[-1]]["label"][()])
        assert r.m_rig == f["rigidity"][names[-1]].attrs["m_rig"]
        cat = r.category()
        assert np.array_equal(cat == 2, r.bulk) and np.array_equal(cat >= 1, r.label >= 0)


def test_reader_needs_no_mpi(tiny_run):
    code = ("import sys, hpc_lfdem; r = hpc_lfdem.open_run(sys.argv[1]); "
            "r.snapshots[-1].position; r.rigidity.summary; r.timeseries['strain']; "
            "assert 'mpi4py' not in sys.modules, 'mpi4py imported'")
    subprocess.run([sys.executable, "-c", code, tiny_run], check=True)


def test_swmr_file_seen_growing(tmp_path):
    """A file written in SWMR mode is read while it grows; refresh() shows new rows."""
    path = str(tmp_path / "swmr.h5")

    w = h5py.File(path, "w", libver="latest")
    w.create_group("scene").attrs["text"] = "[particles]\nN = 10\n"
    w.create_group("box").attrs.update({"Lx": 5.0, "Ly": 5.0})
    d = w.create_group("timeseries").create_dataset("strain", shape=(0,), maxshape=(None,),
                                                    dtype="f8", chunks=(16,))
    w.create_group("snapshots")
    w.swmr_mode = True
    d.resize((3,))
    d[:] = [0.0, 0.1, 0.2]
    d.flush()
    run = hpc_lfdem.open_run(path)
    assert run.how == "swmr"
    np.testing.assert_array_equal(run.timeseries["strain"], [0.0, 0.1, 0.2])
    d.resize((5,))
    d[3:] = [0.3, 0.4]
    d.flush()
    np.testing.assert_array_equal(run.timeseries["strain"], [0.0, 0.1, 0.2, 0.3, 0.4])
    assert run.scene.particles.N == 10 and len(run.snapshots) == 0 and run.rigidity is None
    run.close()
    w.close()


def test_file_held_by_plain_writer(tiny_run, tmp_path):
    """A file another process holds open for writing (no SWMR) still opens read-only."""
    import shutil
    path = str(tmp_path / "held.h5")
    shutil.copy(tiny_run, path)
    code = ("import sys, time, h5py; f = h5py.File(sys.argv[1], 'a'); print('open', flush=True);"
            " time.sleep(30)")
    p = subprocess.Popen([sys.executable, "-c", code, path], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "open"
        with hpc_lfdem.open_run(path) as run:
            assert len(run.snapshots) >= 3 and run.scene.particles.N == 40
    finally:
        p.kill()
        p.wait()


def test_status_attribute_read(tiny_run, tmp_path):
    import shutil
    path = str(tmp_path / "status.h5")
    shutil.copy(tiny_run, path)
    with h5py.File(path, "a") as f:
        f.attrs["status"] = "jammed"
    assert hpc_lfdem.open_run(path).status == "jammed"
