"""Reading run files from Python (layout: docs/format.md, /rigidity: docs/rigidity.md).

Read-only, no MPI: this module imports h5py, numpy and hpc_lfdem.scene only.

    with hpc_lfdem.open_run("runs/p078.h5") as run:
        run.scene.particles.phi              # the scene, re-parsed from /scene's text
        run.timeseries["viscosity"]          # (rows,) float64, one row per recorded step
        snap = run.snapshots[-1]             # light object, arrays read on first use
        snap.position, snap.contact_state    # (N, 2) in a, (M,) int8
        run.rigidity.summary["m_rig"]        # (snapshots,) float64, when /rigidity exists
        run.rigidity[snap.name].sizes        # (n_clusters,) int64

The file is opened for SWMR reading where the library allows it, so a file that a running
simulation writes in SWMR mode can be read while it grows (`run.refresh()` sees new rows and
snapshots). A file held open by a non-SWMR writer is opened without HDF5's file lock as a last
resort: only complete snapshots are in /snapshots (they are moved there when written), but the
newest time-series rows may be missing.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import h5py
import numpy as np

from hpc_lfdem import scene as scene_mod

__all__ = ["open_run", "Run", "Snapshot", "Rigidity", "RigidSnapshot"]

STATES = {1: "frictionless", 2: "non-sliding", 3: "sliding"}


def _open(path: str) -> tuple[h5py.File, str]:
    """(file, how): how is 'swmr', 'plain' or 'unlocked' (the fallback order)."""
    try:
        return h5py.File(path, "r", swmr=True), "swmr"
    except (OSError, ValueError):
        pass
    try:
        return h5py.File(path, "r"), "plain"
    except OSError as first:
        try:
            return h5py.File(path, "r", locking=False), "unlocked"
        except (OSError, TypeError, ValueError):
            raise first from None


def open_run(path: str) -> "Run":
    """Open a run file read-only; use as a context manager or call `.close()`."""
    return Run(path)


class Timeseries(Mapping):
    """/timeseries as a read-only mapping name -> (rows,) float64 array (read on access)."""

    def __init__(self, f: h5py.File):
        self._f = f

    def _group(self):
        return self._f["timeseries"] if "timeseries" in self._f else {}

    def __getitem__(self, key: str) -> np.ndarray:
        d = self._group()[key]
        if self._f.swmr_mode:
            d.refresh()
        return d[()]

    def __iter__(self):
        return iter(list(self._group()))

    def __len__(self) -> int:
        return len(self._group())

    @property
    def rows(self) -> int:
        """Number of recorded rows (length of the `strain` column)."""
        return len(self["strain"]) if "strain" in self else 0


class Snapshot:
    """One configuration (/snapshots/NNNNNN). Attributes read from the file on first use.

    name: 'NNNNNN'; strain, time, shear_shift (Lees–Edwards x offset of the image above, in a),
    step; reason ('' on the snapshot_every grid, 'stop' or 'end' for a final one);
    position (N, 2) and radius (N,) in a; velocity (N, 2); omega (N,); contact_i,
    contact_j (M,) int64 global ids, i < j; contact_state (M,) int8 (1 frictionless,
    2 non-sliding, 3 sliding); force_normal, force_tangential (M,) in F0.
    """

    _ARRAYS = ("position", "radius", "velocity", "omega", "contact_i", "contact_j",
               "contact_state", "force_normal", "force_tangential")

    def __init__(self, group: h5py.Group, name: str):
        self._g = group
        self.name = name
        a = group.attrs
        self.strain = float(a.get("strain", np.nan))
        self.time = float(a.get("time", np.nan))
        self.shear_shift = float(a.get("shear_shift", 0.0))
        self.step = int(a.get("step", -1))
        self.reason = str(a.get("reason", ""))

    def __getattr__(self, key: str):
        if key in Snapshot._ARRAYS:
            value = self._g[key][()] if key in self._g else None
            self.__dict__[key] = value          # cached: next access skips __getattr__
            return value
        raise AttributeError(key)

    @property
    def n(self) -> int:
        return int(self._g["radius"].shape[0])

    @property
    def n_contacts(self) -> int:
        return int(self._g["contact_i"].shape[0]) if "contact_i" in self._g else 0

    def __repr__(self) -> str:
        return f"Snapshot({self.name}, strain={self.strain:.4g}, contacts={self.n_contacts})"


class Snapshots(Sequence):
    """The complete snapshots in file order (NNNNNN sorted); index or iterate."""

    def __init__(self, f: h5py.File):
        self._f = f
        self._names = sorted(f["snapshots"]) if "snapshots" in f else []

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        name = self._names[k]
        return Snapshot(self._f["snapshots"][name], name)

    def __len__(self) -> int:
        return len(self._names)

    @property
    def names(self) -> list[str]:
        return list(self._names)

    def strains(self) -> np.ndarray:
        """(snapshots,) float64 strain of each snapshot (attrs only, no arrays read)."""
        return np.array([float(self._f["snapshots"][n].attrs.get("strain", np.nan))
                         for n in self._names])

    def by_name(self, name: str) -> Snapshot:
        return Snapshot(self._f["snapshots"][name], name)


@dataclass
class RigidSnapshot:
    """/rigidity/NNNNNN: label (N,) int64 (−1: in no cluster), bulk (N,) bool, sizes
    (n_clusters,) int64, cluster_spans (n_clusters,) int8 (1, 0, −1 unknown), and the attrs
    m_rig (bulk fraction), n_clusters, largest, spans, n_independent, n_redundant, n_floppy."""
    name: str
    label: np.ndarray
    bulk: np.ndarray
    sizes: np.ndarray
    cluster_spans: np.ndarray
    m_rig: float
    n_clusters: int
    largest: int
    spans: int
    n_independent: int
    n_redundant: int
    n_floppy: int

    def category(self) -> np.ndarray:
        """(N,) int8: 2 bulk rigid, 1 surface (rigid, not bulk), 0 not rigid."""
        out = np.zeros(self.label.shape, np.int8)
        out[self.label >= 0] = 1
        out[self.bulk] = 2
        return out


class Rigidity(Mapping):
    """/rigidity: mapping snapshot name -> RigidSnapshot, plus `summary` (dict of 1-D arrays:
    snapshot, snapshot_strain, m_rig, largest, n_clusters, n_independent, n_redundant,
    n_floppy, spans) and `attrs` (constraints, n_floppy definitions, ranks)."""

    def __init__(self, g: h5py.Group):
        self._g = g
        self._names = sorted(k for k in g if k != "summary")
        self.summary = {k: d[()] for k, d in g["summary"].items()} if "summary" in g else {}
        self.attrs = dict(g.attrs)

    def __getitem__(self, name: str) -> RigidSnapshot:
        g = self._g[name]
        a = g.attrs
        return RigidSnapshot(
            name=name, label=g["label"][()], bulk=g["bulk"][()].astype(bool),
            sizes=g["sizes"][()],
            cluster_spans=g["cluster_spans"][()] if "cluster_spans" in g
            else np.full(g["sizes"].shape, -1, np.int8),
            m_rig=float(a["m_rig"]), n_clusters=int(a["n_clusters"]),
            largest=int(a["largest"]), spans=int(a.get("spans", -1)),
            n_independent=int(a.get("n_independent", -1)),
            n_redundant=int(a.get("n_redundant", -1)), n_floppy=int(a.get("n_floppy", -1)))

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def all_sizes(self, names=None) -> list[np.ndarray]:
        """Cluster sizes (n_clusters,) int64 of each snapshot in `names` (default all)."""
        return [self._g[n]["sizes"][()] for n in (self._names if names is None else names)]


class Run:
    """An open run file (read-only). Attributes: path, how ('swmr', 'plain', 'unlocked'),
    scene (hpc_lfdem.scene.Scene), box (Lx, Ly) in a, n_particles, provenance (dict),
    status (str: the file's own `status` attribute, or 'unknown'), timeseries, snapshots,
    rigidity (None without /rigidity)."""

    def __init__(self, path: str):
        self.path = path
        self.file, self.how = _open(path)

    def __enter__(self) -> "Run":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self.file:
            self.file.close()

    def refresh(self) -> None:
        """Forget cached views so that rows and snapshots written since are seen."""
        for key in ("snapshots", "rigidity"):
            self.__dict__.pop(key, None)

    @cached_property
    def scene(self) -> scene_mod.Scene:
        text = self.file["scene"].attrs["text"]
        return scene_mod.load(text.decode() if isinstance(text, bytes) else str(text))

    @property
    def scene_attrs(self) -> dict:
        """The resolved keys as stored ('block.key' -> value)."""
        return dict(self.file["scene"].attrs)

    @property
    def box(self) -> tuple[float, float]:
        a = self.file["box"].attrs
        return float(a["Lx"]), float(a["Ly"])

    @property
    def n_particles(self) -> int:
        return int(self.scene.particles.N)

    @property
    def provenance(self) -> dict:
        return dict(self.file["provenance"].attrs) if "provenance" in self.file else {}

    @property
    def status(self) -> str:
        """The run's status as the file records it (root attribute `status`, else
        /provenance's); 'unknown' when the file carries none (older files)."""
        for holder in (self.file, self.file.get("provenance")):
            if holder is not None and "status" in holder.attrs:
                s = holder.attrs["status"]
                return s.decode() if isinstance(s, bytes) else str(s)
        return "unknown"

    @cached_property
    def timeseries(self) -> Timeseries:
        return Timeseries(self.file)

    @cached_property
    def snapshots(self) -> Snapshots:
        return Snapshots(self.file)

    @cached_property
    def rigidity(self) -> Rigidity | None:
        return Rigidity(self.file["rigidity"]) if "rigidity" in self.file else None

    def __repr__(self) -> str:
        return (f"Run({self.path!r}, N={self.n_particles}, rows={self.timeseries.rows}, "
                f"snapshots={len(self.snapshots)}, rigidity={self.rigidity is not None})")
