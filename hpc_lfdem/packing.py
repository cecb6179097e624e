"""Initial configurations: random bidisperse disks at the target area fraction with overlaps
relaxed by steepest descent on a harmonic overlap energy (numba, periodic box, cell list).
Deterministic for a seed."""
from __future__ import annotations

import numpy as np
from numba import njit

from hpc_lfdem.scene import species_counts


@njit(cache=True)
def _relax(pos, radius, lx, ly, iters, tol):
    n = len(pos)
    amax = radius.max()
    cell = 2.0 * amax
    ncx = max(1, int(lx / cell))
    ncy = max(1, int(ly / cell))
    disp = np.zeros_like(pos)
    worst = 0.0
    for _ in range(iters):
        head = -np.ones(ncx * ncy, dtype=np.int64)
        nxt = -np.ones(n, dtype=np.int64)
        for k in range(n):
            cx = int(pos[k, 0] / lx * ncx) % ncx
            cy = int(pos[k, 1] / ly * ncy) % ncy
            c = cx * ncy + cy
            nxt[k] = head[c]
            head[c] = k
        disp[:, :] = 0.0
        worst = 0.0
        for i in range(n):
            cx = int(pos[i, 0] / lx * ncx) % ncx
            cy = int(pos[i, 1] / ly * ncy) % ncy
            for ox in range(-1, 2):
                for oy in range(-1, 2):
                    j = head[((cx + ox) % ncx) * ncy + (cy + oy) % ncy]
                    while j >= 0:
                        if j > i:
                            dx = pos[j, 0] - pos[i, 0]
                            dy = pos[j, 1] - pos[i, 1]
                            dx -= lx * np.rint(dx / lx)
                            dy -= ly * np.rint(dy / ly)
                            r = (dx * dx + dy * dy) ** 0.5
                            ov = radius[i] + radius[j] - r
                            if ov > 0.0 and r > 0.0:
                                worst = max(worst, ov)
                                s = 0.5 * ov / r
                                disp[i, 0] -= s * dx
                                disp[i, 1] -= s * dy
                                disp[j, 0] += s * dx
                                disp[j, 1] += s * dy
                        j = nxt[j]
        if worst < tol:
            break
        for k in range(n):
            pos[k, 0] = (pos[k, 0] + 0.6 * disp[k, 0]) % lx
            pos[k, 1] = (pos[k, 1] + 0.6 * disp[k, 1]) % ly
    return worst


def random_packing(n: int, ratio: float, small_share: float, lx: float, ly: float, seed: int,
                   tol: float = 1e-3, iters: int = 20000) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 2) in [0, lx) × [0, ly) and radii (n,) (small 1, large `ratio`), small
    and large shuffled, largest overlap relaxed below tol (in a) where the density allows."""
    rng = np.random.default_rng(seed)
    ns, nl = species_counts(n, ratio, small_share)
    radius = np.concatenate([np.ones(ns), np.full(nl, ratio)])
    rng.shuffle(radius)
    pos = rng.random((n, 2)) * np.array([lx, ly])
    _relax(pos, radius, lx, ly, iters, tol)
    pos[:, 0] %= lx
    pos[:, 1] %= ly
    return pos, radius
