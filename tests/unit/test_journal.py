"""io/journal.py: a write session cut at any of its writes leaves the file as it was before
the session or, after `recover`, as the session left it; up to the journal's rename the file
opens as before without any recovery. Every cut point of two sessions is tried: one that
appends rows, changes attributes and adds a group (a snapshot), one that shrinks datasets and
deletes groups (a resume cutting back to its checkpoint)."""
from __future__ import annotations

import os
import shutil
import types

import h5py
import numpy as np
import pytest

from hpc_lfdem.io import journal


class Killed(Exception):
    """The process died here: this write and every later one never happen."""


class Cut:
    """Stands in for the `os` module in journal.py: counts the calls that change a file and
    refuses them from the `at`-th on, as a kill -9 would."""
    MUTATING = ("pwrite", "write", "ftruncate", "replace", "remove")

    def __init__(self, at=None):
        self.at, self.calls, self.dead = at, [], False

    def __getattr__(self, name):
        real = getattr(os, name)
        if name not in self.MUTATING:
            return real

        def call(*a, **k):
            if self.dead or (self.at is not None and len(self.calls) >= self.at):
                self.dead = True
                raise Killed(name)
            self.calls.append(name)
            return real(*a, **k)
        return call


def make_base(path):
    with h5py.File(path, "w") as f:
        d = f.create_dataset("rows", shape=(0,), maxshape=(None,), dtype="f8", chunks=(64,))
        d.resize((100,))
        d[:] = np.arange(100.0)
        f.attrs["status"] = "running"
        for i in range(3):
            f.create_group(f"snapshots/{i:06d}")["position"] = np.full((50, 2), float(i))


def grow(f):
    d = f["rows"]
    d.resize((250,))
    d[100:] = np.arange(100.0, 250.0)
    f.attrs["status"] = "stopped"
    f.attrs["heartbeat"] = 1.5
    f.create_group("snapshots/000003")["position"] = np.full((50, 2), 3.0)


def shrink(f):
    f["rows"].resize((40,))
    del f["snapshots/000002"]
    del f["snapshots/000001"]
    f.attrs["status"] = "running"


def content(path):
    with h5py.File(path, "r") as f:
        return (f["rows"][()].tolist(), dict(f.attrs),
                {k: f["snapshots"][k]["position"][()].tolist() for k in f["snapshots"]})


def session(path, change, cut):
    journal.os = cut
    try:
        with journal.Session(path) as f:
            change(f)
    except Exception:              # noqa: BLE001 - h5py wraps a Killed raised in its driver
        assert cut.dead
    finally:
        journal.os = os


@pytest.mark.parametrize("change", [grow, shrink])
def test_a_session_cut_anywhere_leaves_old_or_new(tmp_path, change):
    base, path = tmp_path / "base.h5", str(tmp_path / "run.h5")
    make_base(base)
    old = content(base)
    shutil.copy(base, path)
    full = Cut()
    session(path, change, full)
    new = content(path)
    assert new != old and not os.path.exists(path + journal.SUFFIX)
    commit = full.calls.index("replace")      # the journal's rename: the session is done
    assert len(full.calls) > commit + 2        # writes into the file after it
    for at in range(len(full.calls) + 1):
        shutil.copy(base, path)
        session(path, change, Cut(at))
        if at <= commit:                         # no recovery needed: the old file
            assert content(path) == old, at
        journal.recover(path)
        got = content(path)
        assert got == (old if at <= commit else new), at
        assert not os.path.exists(path + journal.SUFFIX)
        with journal.Session(path) as f:         # and the file takes further sessions
            f.attrs["after"] = 1
        assert content(path)[0] == got[0]


def test_an_exception_in_the_session_changes_nothing(tmp_path):
    path = str(tmp_path / "run.h5")
    make_base(path)
    old = content(path)
    with pytest.raises(ValueError):
        with journal.Session(path) as f:
            grow(f)
            f.flush()                            # HDF5 writes its metadata: kept aside
            raise ValueError("disk full")
    assert content(path) == old


def test_a_damaged_journal_is_dropped(tmp_path):
    path = str(tmp_path / "run.h5")
    make_base(path)
    old = content(path)
    with open(path + journal.SUFFIX, "wb") as fh:
        fh.write(journal.MAGIC + b"torn")
    assert journal.recover(path) is False
    assert content(path) == old and not os.path.exists(path + journal.SUFFIX)


def test_cut_stands_in_for_os():
    assert isinstance(journal.os, types.ModuleType)
