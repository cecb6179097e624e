"""`rigidity` subcommand round trips: a synthetic run file and a synthetic LF-DEM int file."""
import argparse

import h5py
import numpy as np
import pytest

from hpc_lfdem.rigidity import cli, rigid_clusters
from hpc_lfdem.rigidity.clusters import bonds_from_state
from hpc_lfdem.rigidity.synthetic import thinned_lattice, triangular_lattice, write_run_file


def parse(argv):
    ap = argparse.ArgumentParser()
    cli.add_parser(ap.add_subparsers())
    return ap.parse_args(argv)


def snapshots():
    pos, i, j, Lx, Ly = triangular_lattice(6, 6)
    full = dict(position=pos, contact_i=i, contact_j=j, contact_state=np.full(i.size, 2))
    (thin,), _, _ = thinned_lattice(6, 6, 1, 0.6, [1, 2, 3], [0.1, 0.6, 0.3], seed=7)
    empty = dict(position=pos, contact_i=i[:0], contact_j=j[:0], contact_state=i[:0])
    return [full, thin, empty], Lx, Ly


def test_run_file_round_trip(tmp_path):
    snaps, Lx, Ly = snapshots()
    path = str(tmp_path / "run.h5")
    write_run_file(path, snaps, Lx, Ly)
    for _ in range(2):  # second run replaces the first
        assert cli.run(parse(["rigidity", path])) == 0
    with h5py.File(path, "r") as f:
        assert sorted(f.keys()) == ["box", "rigidity", "snapshots"]  # no temp group left
        r = f["rigidity"]
        # full lattice, all non-sliding: one cluster of all 36 particles wrapping the box
        g = r["000000"]
        assert g.attrs["n_clusters"] == 1 and g.attrs["largest"] == 36 and g.attrs["spans"] == 1
        assert g.attrs["m_rig"] == 1.0 and g.attrs["n_independent"] == 3 * 36 - 3
        # thinned snapshot: the file holds exactly what the serial entry point gives
        s = snaps[1]
        ref = rigid_clusters(36, s["contact_i"], s["contact_j"], None,
                             bonds=bonds_from_state(s["contact_state"]))
        g = r["000001"]
        np.testing.assert_array_equal(g["label"][()], ref.label)
        np.testing.assert_array_equal(g["bulk"][()], ref.bulk)
        np.testing.assert_array_equal(g["sizes"][()], ref.sizes)
        assert g.attrs["n_redundant"] == ref.n_redundant and g.attrs["n_floppy"] == ref.n_floppy
        # empty network: nothing rigid, 3N - 3 floppy modes
        g = r["000002"]
        assert g.attrs["n_clusters"] == 0 and g.attrs["n_floppy"] == 3 * 36 - 3
        summ = r["summary"]
        np.testing.assert_allclose(summ["snapshot_strain"][()], [0.0, 0.01, 0.02])
        np.testing.assert_array_equal(summ["largest"][()], [36, ref.largest, 0])
        assert summ["m_rig"][1] == ref.m_rig


def test_lfdem_int_file(tmp_path):
    # a triangle 0-1-2 (non-sliding) plus particle 3 touching 2 (sliding); a state-0 row
    # (no contact) and a second snapshot where the triangle has one sliding contact
    text = """# LF_DEM version test
# np 5
# VF 0.78
#1: particle 1 label
#2: particle 2 label
#3: contact state (0 = no contact, 1 = frictionless contact, 2 = non-sliding frictional,
#   3 = sliding frictional)
# 0.5 5 1.0
0 1 2 1 0 0 -0.01 0 0 0 0 1 0 0 0 0 0
1 2 2 1 0 0 -0.01 0 0 0 0 1 0 0 0 0 0
0 2 2 1 0 0 -0.01 0 0 0 0 1 0 0 0 0 0
2 3 3 1 0 0 -0.01 0 0 0 0 1 0 0 0 0 0
3 4 0 1 0 0 0.1 0 0 0 0 0 0 0 0 0 0
# 0.75 3 1.5
0 1 2 1 0 0 -0.01 0 0 0 0 1 0 0 0 0 0
1 2 3 1 0 0 -0.01 0 0 0 0 1 0 0 0 0 0
0 2 2 1 0 0 -0.01 0 0 0 0 1 0 0 0 0 0
"""
    src = tmp_path / "int_test.dat"
    src.write_text(text)
    out = str(tmp_path / "out.h5")
    assert cli.run(parse(["rigidity", "--lfdem", str(src), "--out", out])) == 0
    with h5py.File(out, "r") as f:
        g0, g1 = f["rigidity/000000"], f["rigidity/000001"]
        assert list(g0["label"][()]) == [0, 0, 0, -1, -1]  # N = 5 from '# np 5'
        assert list(g0["bulk"][()]) == [True, True, False, False, False]
        assert g0.attrs["n_independent"] == 7 and g0.attrs["spans"] == -1  # no positions
        assert g1.attrs["n_clusters"] == 0  # 9 - 5 = 4 > 3
        np.testing.assert_allclose(f["rigidity/summary/snapshot_strain"][()], [0.5, 0.75])


def test_needs_exactly_one_input():
    assert cli.run(parse(["rigidity"])) == 2


def test_crash_keeps_previous_results(tmp_path, monkeypatch):
    snaps, Lx, Ly = snapshots()
    path = str(tmp_path / "run.h5")
    write_run_file(path, snaps, Lx, Ly)
    assert cli.run(parse(["rigidity", path])) == 0
    from hpc_lfdem.rigidity import store

    calls = []

    def failing(tmp, name, res, span):
        calls.append(name)
        if len(calls) == 2:
            raise RuntimeError("simulated crash")
        return original(tmp, name, res, span)

    original = store.write_snapshot
    monkeypatch.setattr(store, "write_snapshot", failing)
    try:
        cli.run(parse(["rigidity", path]))
    except RuntimeError:
        pass
    with h5py.File(path, "r") as f:
        assert calls == ["000000", "000001"]
        assert sorted(f["rigidity"].keys()) == ["000000", "000001", "000002", "summary"]
        assert f["rigidity/000000"].attrs["largest"] == 36  # the complete earlier result
    monkeypatch.undo()
    assert cli.run(parse(["rigidity", path])) == 0  # next run discards the leftover
    with h5py.File(path, "r") as f:
        assert sorted(f.keys()) == ["box", "rigidity", "snapshots"]


NEW_LAYOUT = """# LF_DEM version test
# np 5
# data in r units.
#1: particle 1 label
#2: particle 2 label
#3-5: normal vector, oriented from particle 1 to particle 2
#6: dimensionless gap = s-2, s = 2r/(a1+a2)
#7: normal part of the lubrication force (positive for compression)
#8-10: tangential part of the lubrication force
#11: contact state (0 = no contact, 1 = frictionless contact, 2 = non-sliding frictional, 3 = sliding frictional)
#12: norm of the normal part of the contact force
#13-15: tangential part of the contact force
#16: norm of the normal repulsive force

# cumulated strain : 0.5
# shear disp : 1.25
# shear rate : 1
# target stress : 100
0 1 0.8 0 0.6 -0.01 1 0 0 0 2 1 0 0 0 0
1 2 2.5 0 0 -0.01 1 0 0 0 2 1 0 0 0 0
0 2 -0.6 0 0.8 -0.01 1 0 0 0 2 1 0 0 0 0
2 3 3.2 0 0 -0.01 1 0 0 0 3 1 0 0 0 0
3 4 1 0 0 0.1 1 0 0 0 0 0 0 0 0 0
# cumulated strain : 0.75
# shear disp : 1.9
# shear rate : 1
# target stress : 100
0 1 0.8 0 0.6 -0.01 1 0 0 0 2 1 0 0 0 0
1 2 1 0 0 -0.01 1 0 0 0 3 1 0 0 0 0
"""


def test_lfdem_reader_finds_columns_by_name(tmp_path):
    # newer LF-DEM: the state sits after the normal vector, gap and lubrication columns, and a
    # snapshot starts with '# cumulated strain : X'. Column 3 is the normal's x component here
    # (0.8, 2.5, -0.6, 3.2, 1): read as the state, it would give other contacts.
    from hpc_lfdem.rigidity.lfdem import read_int_file
    src = tmp_path / "int_new.dat"
    src.write_text(NEW_LAYOUT)
    n, snaps = read_int_file(str(src))
    assert n == 5 and [s["strain"] for s in snaps] == [0.5, 0.75]
    assert snaps[0]["i"].tolist() == [0, 1, 0, 2] and snaps[0]["j"].tolist() == [1, 2, 2, 3]
    assert snaps[0]["bonds"].tolist() == [2, 2, 2, 1]
    assert snaps[1]["bonds"].tolist() == [2, 1]
    out = str(tmp_path / "out.h5")
    assert cli.run(parse(["rigidity", "--lfdem", str(src), "--out", out])) == 0
    with h5py.File(out, "r") as f:
        assert list(f["rigidity/000000/label"][()]) == [0, 0, 0, -1, -1]


def test_lfdem_reader_without_state_column_is_a_clear_error(tmp_path, capsys):
    # diminish_output: LF-DEM writes no contact-state column; a force column must not be
    # taken for it
    text = "\n".join(line for line in NEW_LAYOUT.splitlines() if not line.startswith("#11:"))
    src = tmp_path / "int_small.dat"
    src.write_text(text)
    assert cli.run(parse(["rigidity", "--lfdem", str(src)])) == 2
    assert "contact state" in capsys.readouterr().out
    assert not (tmp_path / "int_small.dat.rigidity.h5").exists()


def test_rigidity_of_a_missing_file_is_a_clear_error(tmp_path, capsys):
    assert cli.run(parse(["rigidity", str(tmp_path / "nope.h5")])) == 2
    assert "nope.h5" in capsys.readouterr().out


def test_the_run_file_is_only_read_until_the_results_are_complete(tmp_path, monkeypatch):
    """Nothing reaches the run file before the one write session at the end: an analysis
    that dies half-way leaves every byte as it was."""
    snaps, Lx, Ly = snapshots()
    path = str(tmp_path / "run.h5")
    write_run_file(path, snaps, Lx, Ly)
    before = open(path, "rb").read()
    from hpc_lfdem.rigidity import store
    original = store.write_snapshot
    calls = []

    def failing(*a):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("simulated crash")
        return original(*a)

    monkeypatch.setattr(store, "write_snapshot", failing)
    try:
        cli.run(parse(["rigidity", path]))
    except RuntimeError:
        pass
    assert len(calls) == 2 and open(path, "rb").read() == before


def test_a_full_disk_at_the_write_is_exit_74_and_the_file_as_it_was(tmp_path, monkeypatch,
                                                                    capsys):
    import errno

    from hpc_lfdem.io import runfile
    snaps, Lx, Ly = snapshots()
    path = str(tmp_path / "run.h5")
    write_run_file(path, snaps, Lx, Ly)
    before = open(path, "rb").read()

    def full(p, n):
        raise OSError(errno.ENOSPC, "No space left on device", p)

    monkeypatch.setattr(runfile, "_reserve", full)
    assert cli.run(parse(["rigidity", path])) == 74
    out = capsys.readouterr().out
    assert "No space left" in out and "as it was" in out
    assert open(path, "rb").read() == before


def test_a_run_file_being_written_is_refused(tmp_path, capsys):
    import os
    import socket
    import time
    snaps, Lx, Ly = snapshots()
    path = str(tmp_path / "run.h5")
    write_run_file(path, snaps, Lx, Ly)
    with h5py.File(path, "a") as f:          # as a live run leaves it between sessions
        f.attrs.update(status="running", heartbeat=time.time(), pid=os.getpid(),
                       host=socket.gethostname())
    before = open(path, "rb").read()
    assert cli.run(parse(["rigidity", path])) == 2
    assert "a run is writing it" in capsys.readouterr().out
    assert open(path, "rb").read() == before
    with h5py.File(path, "a") as f:          # a dead one (no heartbeat, no process): fine
        f.attrs.update(heartbeat=time.time() - 1000, pid=2 ** 22 + 17)
    assert cli.run(parse(["rigidity", path])) == 0


def test_a_read_only_run_file_is_refused_before_any_work(tmp_path, capsys):
    import os
    snaps, Lx, Ly = snapshots()
    path = str(tmp_path / "run.h5")
    write_run_file(path, snaps, Lx, Ly)
    os.chmod(path, 0o444)
    if os.access(path, os.W_OK):
        pytest.skip("root may write read-only files")
    assert cli.run(parse(["rigidity", path])) == 2
    assert "not writable" in capsys.readouterr().out


def test_lfdem_out_is_replaced_whole_or_not_at_all(tmp_path, monkeypatch):
    src = tmp_path / "int_small.dat"
    src.write_text(NEW_LAYOUT)
    out = str(tmp_path / "out.h5")
    assert cli.run(parse(["rigidity", "--lfdem", str(src), "--out", out])) == 0
    before = open(out, "rb").read()

    def cut(a, b):
        raise OSError("simulated kill before the rename")

    monkeypatch.setattr(cli.os, "replace", cut)
    assert cli.run(parse(["rigidity", "--lfdem", str(src), "--out", out])) == 74
    assert open(out, "rb").read() == before
