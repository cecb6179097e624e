"""Does a cluster wrap around the Lees–Edwards periodic box?

x is the flow direction, y the gradient; the image of a particle above the top boundary is
displaced by +shear_shift in x. Each cluster is walked over its internal contacts with
minimum-image steps; when a contact closes a cycle, the mismatch between the two unwrapped
positions is a lattice vector n_y (shear_shift, Ly) + n_x (Lx, 0). The cluster spans when some
cycle has (n_x, n_y) != (0, 0).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from hpc_lfdem.rigidity.game import csr


@njit(cache=True)
def _step(p: np.ndarray, q: np.ndarray, lx: float, ly: float, shift: float) -> tuple[float, float]:
    dy = q[1] - p[1]
    ny = np.floor(dy / ly + 0.5)
    dy -= ny * ly
    dx = q[0] - p[0] - ny * shift
    dx -= np.floor(dx / lx + 0.5) * lx
    return dx, dy


@njit(cache=True)
def _spanning(label: np.ndarray, n_clusters: int, pos: np.ndarray, ei: np.ndarray,
              ej: np.ndarray, lx: float, ly: float, shift: float) -> np.ndarray:
    n = label.shape[0]
    start, nbr, _ = csr(n, ei, ej)
    seen = np.zeros(n, np.bool_)
    unwrapped = np.zeros((n, 2))
    queue = np.empty(n, np.int64)
    result = np.zeros(n_clusters, np.bool_)
    for s in range(n):
        k = label[s]
        if k < 0 or seen[s]:
            continue
        seen[s] = True
        unwrapped[s, 0] = pos[s, 0]
        unwrapped[s, 1] = pos[s, 1]
        queue[0] = s
        head = 0
        tail = 1
        while head < tail:
            x = queue[head]
            head += 1
            for kk in range(start[x], start[x + 1]):
                y = nbr[kk]
                if label[y] != k:
                    continue
                dx, dy = _step(pos[x], pos[y], lx, ly, shift)
                px = unwrapped[x, 0] + dx
                py = unwrapped[x, 1] + dy
                if not seen[y]:
                    seen[y] = True
                    unwrapped[y, 0] = px
                    unwrapped[y, 1] = py
                    queue[tail] = y
                    tail += 1
                elif not result[k]:
                    wy = np.floor((py - unwrapped[y, 1]) / ly + 0.5)
                    wx = np.floor((px - unwrapped[y, 0] - wy * shift) / lx + 0.5)
                    if wy != 0.0 or wx != 0.0:
                        result[k] = True
    return result


def spanning(label: np.ndarray, positions: np.ndarray, i: np.ndarray, j: np.ndarray,
             Lx: float, Ly: float, shear_shift: float = 0.0) -> np.ndarray:
    """Per cluster (n_clusters,) bool: True when the cluster wraps the periodic box.

    label: (N,) int64 cluster labels (-1 none), positions: (N, 2), i, j: (M,) contacts.
    """
    label = np.asarray(label, np.int64)
    n_clusters = int(label.max()) + 1 if label.size else 0
    return _spanning(label, n_clusters, np.ascontiguousarray(positions, np.float64),
                     np.asarray(i, np.int64), np.asarray(j, np.int64),
                     float(Lx), float(Ly), float(shear_shift) % float(Lx))


def spans(label_of_cluster: int, label: np.ndarray, positions: np.ndarray, i: np.ndarray,
          j: np.ndarray, Lx: float, Ly: float, shear_shift: float = 0.0) -> bool:
    """True when cluster `label_of_cluster` (of labels (N,)) wraps the Lees–Edwards box."""
    if label_of_cluster < 0:
        return False
    return bool(spanning(label, positions, i, j, Lx, Ly, shear_shift)[label_of_cluster])
