"""Rigid-cluster decomposition of a frictional contact network (serial entry point)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hpc_lfdem.rigidity import game

# constraint count per contact state of the run file (docs/format.md): 1 frictionless,
# 2 non-sliding, 3 sliding
_STATE_BONDS = np.array([0, 1, 2, 1], np.int64)


@dataclass(frozen=True)
class RigidClusters:
    """Rigid clusters of one contact network of N particles.

    label: (N,) int64, cluster of each particle, -1 when in no rigid cluster; clusters are
        numbered 0..n_clusters-1 in the order of their smallest particle id.
    bulk: (N,) bool, in a rigid cluster and every contact partner is in the same cluster.
    sizes: (n_clusters,) int64, particles per cluster (sizes[k] for label k).
    n_independent: independent constraints (bonds accepted by the pebble game).
    n_redundant: redundant constraints (total bonds - n_independent).
    n_floppy: 3N - n_independent - 3, free pebbles beyond the 3 rigid-body motions of the box.
    n_free_pebbles: free pebbles left after the game, counted on the pebbles themselves
        (equals 3N - n_independent; kept separately so tests can check the identity).
    m_rig: number of bulk particles / N, in [0, 1] (0 for N = 0).
    """

    label: np.ndarray
    bulk: np.ndarray
    sizes: np.ndarray
    n_independent: int
    n_redundant: int
    n_floppy: int
    n_free_pebbles: int
    m_rig: float

    @property
    def n_clusters(self) -> int:
        return int(self.sizes.shape[0])

    @property
    def largest(self) -> int:
        """Particles in the largest cluster (0 when there is none)."""
        return int(self.sizes.max()) if self.sizes.size else 0


def bonds_from_state(state: np.ndarray) -> np.ndarray:
    """Bonds per contact (M,) int64 from contact_state (M,) (1 frictionless, 2 non-sliding,
    3 sliding); state 0 (no contact) gives 0 bonds."""
    state = np.asarray(state, np.int64)
    if state.size and (state.min() < 0 or state.max() > 3):
        raise ValueError("contact_state must be 0..3")
    return _STATE_BONDS[state]


def dedupe(n: int, i: np.ndarray, j: np.ndarray,
           bonds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unique contacts (a < b) with their bond count: the maximum over duplicates (so a pair
    listed as sliding and non-sliding counts as non-sliding). Self-pairs and 0-bond rows are
    dropped. Inputs (M,); returns three (M',) int64 arrays sorted by (a, b)."""
    i = np.asarray(i, np.int64)
    j = np.asarray(j, np.int64)
    bonds = np.asarray(bonds, np.int64)
    if not (i.shape == j.shape == bonds.shape):
        raise ValueError("i, j and sliding/bonds must have the same shape")
    if i.size and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= n):
        raise ValueError("contact index out of range")
    a = np.minimum(i, j)
    b = np.maximum(i, j)
    keep = (a != b) & (bonds > 0)
    a, b, bonds = a[keep], b[keep], bonds[keep]
    key = a * max(n, 1) + b
    order = np.lexsort((-bonds, key))
    key = key[order]
    first = np.ones(key.shape[0], bool)
    first[1:] = key[1:] != key[:-1]
    sel = order[first]
    return a[sel], b[sel], bonds[sel]


def decompose(n: int, a: np.ndarray, b: np.ndarray, bonds: np.ndarray
              ) -> tuple[np.ndarray, int, int]:
    """Pebble game on a de-duplicated network, after exact pruning.

    Returns (raw label (n,) int64, -1 or any id >= 0 per cluster; n_independent; free pebbles).
    """
    alive = game.prune(n, a, b, bonds)
    ea = alive[a] & alive[b]
    indep = int(bonds[~ea].sum())  # bonds touching a pruned vertex are independent
    label = np.full(n, -1, np.int64)
    free_pruned = 3 * int(n - alive.sum()) - indep
    if not alive.any():
        return label, indep, free_pruned
    keep = np.flatnonzero(alive)
    local = np.full(n, -1, np.int64)
    local[keep] = np.arange(keep.size)
    k, lab, free = game.play(keep.size, local[a[ea]], local[b[ea]], bonds[ea])
    label[keep] = lab
    return label, indep + int(k), free_pruned + int(free)


def finish(n: int, a: np.ndarray, b: np.ndarray, bonds: np.ndarray, raw: np.ndarray,
           n_independent: int, n_free: int) -> RigidClusters:
    """Canonical numbering, bulk flags and counts from raw labels (n,) (any ids, -1 = none)."""
    label = np.full(n, -1, np.int64)
    inside = np.flatnonzero(raw >= 0)
    if inside.size:
        ids, first, inv = np.unique(raw[inside], return_index=True, return_inverse=True)
        rank = np.empty(ids.size, np.int64)
        rank[np.argsort(first, kind="stable")] = np.arange(ids.size)
        label[inside] = rank[inv]
        sizes = np.bincount(label[inside], minlength=ids.size).astype(np.int64)
    else:
        sizes = np.zeros(0, np.int64)
    bulk = label >= 0
    cross = label[a] != label[b]
    bulk[a[cross]] = False
    bulk[b[cross]] = False
    n_bonds = int(bonds.sum())
    return RigidClusters(
        label=label, bulk=bulk, sizes=sizes,
        n_independent=int(n_independent), n_redundant=n_bonds - int(n_independent),
        n_floppy=3 * n - int(n_independent) - 3, n_free_pebbles=int(n_free),
        m_rig=float(bulk.sum()) / n if n else 0.0,
    )


def rigid_clusters(n_particles: int, i: np.ndarray, j: np.ndarray, sliding: np.ndarray,
                   bonds: np.ndarray | None = None) -> RigidClusters:
    """(3,3) pebble-game rigid clusters of frictional disks.

    n_particles: N. i, j: (M,) particle ids of each contact (any order, duplicates allowed).
    sliding: (M,) bool, True for a sliding or frictionless contact (1 constraint), False for a
        non-sliding frictional one (2 constraints). bonds: optional (M,) int constraint counts
        that replace `sliding` (e.g. from `bonds_from_state`).
    Returns a RigidClusters (see its docstring for every field).
    """
    n = int(n_particles)
    if bonds is None:
        bonds = np.where(np.asarray(sliding, bool), 1, 2)
    a, b, m = dedupe(n, i, j, bonds)
    raw, indep, free = decompose(n, a, b, m)
    return finish(n, a, b, m, raw, indep, free)
