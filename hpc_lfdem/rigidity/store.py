"""Reading contact networks from run files and writing the /rigidity results (docs/rigidity.md)."""
from __future__ import annotations

import os

import h5py
import numpy as np

from hpc_lfdem.rigidity.clusters import RigidClusters, bonds_from_state
from hpc_lfdem.rigidity.spanning import spanning

TMP, OLD = "rigidity_incomplete", "rigidity_replaced"   # groups earlier versions used


def snapshot_names(f) -> list[str]:
    """Sorted names of /snapshots/NNNNNN in an open run file."""
    return sorted(f["snapshots"]) if "snapshots" in f else []


def read_snapshot(f, name: str) -> dict:
    """One snapshot as arrays: n, i, j (M,), bonds (M,), position (N, 2), strain, shear_shift."""
    g = f["snapshots"][name]
    pos = g["position"][()]
    return dict(n=pos.shape[0], i=g["contact_i"][()].astype(np.int64),
                j=g["contact_j"][()].astype(np.int64),
                bonds=bonds_from_state(g["contact_state"][()]), position=pos,
                strain=float(g.attrs.get("strain", np.nan)),
                shear_shift=float(g.attrs.get("shear_shift", 0.0)))


def cluster_spans(res: RigidClusters, snap: dict, Lx: float | None, Ly: float | None) -> np.ndarray:
    """(n_clusters,) int8: 1 spans, 0 does not, -1 unknown (no positions or box)."""
    if snap.get("position") is None or Lx is None or Ly is None:
        return np.full(res.n_clusters, -1, np.int8)
    return spanning(res.label, snap["position"], snap["i"], snap["j"], Lx, Ly,
                    snap["shear_shift"]).astype(np.int8)


def results_file(tag: str):
    """An HDF5 file in memory for the results while they are computed (nothing reaches the
    run file before `merge`); its /rigidity is the group to fill."""
    mem = h5py.File(f"{tag}.rigidity-{os.getpid()}", "w", driver="core", backing_store=False)
    return mem, mem.create_group("rigidity")


def write_snapshot(tmp, name: str, res: RigidClusters, span: np.ndarray) -> dict:
    """Write <tmp>/<name>/{label, bulk, sizes, spans} and attrs; returns the summary row."""
    g = tmp.create_group(name)
    g.create_dataset("label", data=res.label, compression="gzip")
    g.create_dataset("bulk", data=res.bulk, compression="gzip")
    g.create_dataset("sizes", data=res.sizes)
    g.create_dataset("cluster_spans", data=span)
    big = int(np.argmax(res.sizes)) if res.n_clusters else -1
    row = dict(m_rig=res.m_rig, n_independent=res.n_independent, n_redundant=res.n_redundant,
               n_floppy=res.n_floppy, n_clusters=res.n_clusters, largest=res.largest,
               spans=int(span[big]) if big >= 0 else 0)
    for k, v in row.items():
        g.attrs[k] = v
    return row


def write_summary(g, names: list[str], strains: list[float], rows: list[dict],
                  meta: dict) -> None:
    """/rigidity/summary (one row per snapshot) and the /rigidity attrs."""
    s = g.create_group("summary")
    s.create_dataset("snapshot", data=np.array([int(x) for x in names], np.int64))
    s.create_dataset("snapshot_strain", data=np.array(strains, np.float64))
    for key in ("m_rig", "n_independent", "n_redundant", "n_floppy", "n_clusters",
                "largest", "spans"):
        dtype = np.float64 if key == "m_rig" else np.int64
        s.create_dataset(key, data=np.array([r[key] for r in rows], dtype))
    for k, v in meta.items():
        g.attrs[k] = v


def merge(path: str, mem) -> None:
    """Put mem's /rigidity into the run file as /rigidity, replacing the old one, in one
    journaled write session (io/journal.py): a kill at any moment leaves the run file as it
    was or with the new results complete. Space is reserved first, so a full disk raises
    OSError here with the file untouched."""
    from hpc_lfdem.io import journal
    from hpc_lfdem.io.runfile import _reserve
    mem.flush()
    journal.recover(path)               # a run's session cut after its journal
    _reserve(path, 2 * mem.id.get_filesize() + (1 << 16))
    with journal.Session(path) as f:
        for old in ("rigidity", TMP, OLD):     # TMP, OLD: leftovers of earlier versions
            if old in f:
                del f[old]
        f.copy(mem["rigidity"], f, name="rigidity")
