"""Verlet pair list from a cell list (numba). Works on explicit coordinates: owned particles
followed by ghosts (periodic images or other ranks' particles), so there is no minimum image
here. Each pair is listed once: (i, j) with i owned and gid[i] < gid[j]; since every ghost is
a copy of a particle with a larger or smaller id, each physical pair appears exactly once on
exactly one rank."""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _build(pos, radius, gid, n_owned, gap_range, skin, cell):
    n = pos.shape[0]
    xmin, ymin = pos[:, 0].min(), pos[:, 1].min()
    nx = max(1, int((pos[:, 0].max() - xmin) / cell) + 1)
    ny = max(1, int((pos[:, 1].max() - ymin) / cell) + 1)
    head = -np.ones(nx * ny, dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    cx = np.empty(n, dtype=np.int64)
    cy = np.empty(n, dtype=np.int64)
    for k in range(n):
        cx[k] = int((pos[k, 0] - xmin) / cell)
        cy[k] = int((pos[k, 1] - ymin) / cell)
        c = cx[k] * ny + cy[k]
        nxt[k] = head[c]
        head[c] = k
    cap = 8 * n_owned + 16
    pi = np.empty(cap, dtype=np.int64)
    pj = np.empty(cap, dtype=np.int64)
    m = 0
    for i in range(n_owned):
        for ax in range(max(cx[i] - 1, 0), min(cx[i] + 2, nx)):
            for ay in range(max(cy[i] - 1, 0), min(cy[i] + 2, ny)):
                j = head[ax * ny + ay]
                while j >= 0:
                    if gid[i] < gid[j]:
                        dx = pos[j, 0] - pos[i, 0]
                        dy = pos[j, 1] - pos[i, 1]
                        sa = radius[i] + radius[j]
                        reach = sa + max(gap_range[0] * 0.5 * sa, gap_range[1]) + skin
                        if dx * dx + dy * dy < reach * reach:
                            if m == cap:
                                cap *= 2
                                pi2 = np.empty(cap, dtype=np.int64)
                                pj2 = np.empty(cap, dtype=np.int64)
                                pi2[:m] = pi[:m]
                                pj2[:m] = pj[:m]
                                pi, pj = pi2, pj2
                            pi[m] = i
                            pj[m] = j
                            m += 1
                    j = nxt[j]
    return pi[:m], pj[:m]


def pair_list(pos: np.ndarray, radius: np.ndarray, gid: np.ndarray, n_owned: int,
              lub_cutoff: float, other_gap: float, skin: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i, j), i < n_owned, gid[i] < gid[j], whose centres are closer than
    a_i + a_j + max(lub_cutoff (a_i+a_j)/2, other_gap) + skin.
    pos (n, 2), radius (n,), gid (n,) for owned then ghost particles. Sorted by (i, j): the
    loops over pairs then walk memory in the order the particles are laid out (spatially, see
    `simulation._spatial_order`), and the order does not depend on the cell search."""
    amax = float(radius.max()) if len(radius) else 1.0
    cell = 2 * amax + max(lub_cutoff * amax, other_gap) + skin
    pi, pj = _build(np.ascontiguousarray(pos), radius, gid, n_owned,
                    np.array([lub_cutoff, other_gap]), skin, cell)
    order = np.lexsort((pj, pi))
    return pi[order], pj[order]
