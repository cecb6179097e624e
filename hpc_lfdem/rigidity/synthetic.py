"""Small synthetic contact networks and run files (for tests and examples)."""
from __future__ import annotations

import numpy as np
from numba import njit


def triangular_lattice(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Periodic triangular lattice of unit spacing, ny even.

    Returns (positions (nx*ny, 2), i, j (3*nx*ny,) nearest-neighbour pairs i < j, Lx, Ly).
    """
    if ny % 2:
        raise ValueError("ny must be even for a periodic triangular lattice")
    h = np.sqrt(3) / 2
    idx = lambda x, y: (y % ny) * nx + (x % nx)  # noqa: E731
    pos = np.array([[x + 0.5 * (y % 2), y * h] for y in range(ny) for x in range(nx)])
    pairs = []
    for y in range(ny):
        for x in range(nx):
            p = idx(x, y)
            shift = y % 2  # odd rows sit half a spacing to the right
            for q in (idx(x + 1, y), idx(x - 1 + shift, y + 1), idx(x + shift, y + 1)):
                pairs.append((min(p, q), max(p, q)))
    pairs = np.array(sorted(set(pairs)), np.int64)
    return pos, pairs[:, 0], pairs[:, 1], float(nx), float(ny * h)


def write_run_file(path: str, snapshots: list[dict], Lx: float, Ly: float) -> None:
    """Run file in the docs/format.md layout; each snapshot dict has position (N, 2),
    contact_i, contact_j (M,), contact_state (M,) int8 and optional strain, shear_shift."""
    import h5py

    with h5py.File(path, "w") as f:
        f.create_group("box").attrs.update(dict(Lx=Lx, Ly=Ly))
        for k, s in enumerate(snapshots):
            g = f.create_group(f"snapshots/{k:06d}")
            n = len(s["position"])
            g["position"] = np.asarray(s["position"], np.float64) % [Lx, Ly]
            g["radius"] = np.ones(n)
            order = np.lexsort((s["contact_j"], s["contact_i"]))
            g["contact_i"] = np.asarray(s["contact_i"], np.int64)[order]
            g["contact_j"] = np.asarray(s["contact_j"], np.int64)[order]
            g["contact_state"] = np.asarray(s["contact_state"], np.int8)[order]
            g.attrs["strain"] = s.get("strain", 0.01 * k)
            g.attrs["shear_shift"] = s.get("shear_shift", 0.0)


@njit(cache=True)
def _cells(pos, L, nc):
    n = pos.shape[0]
    cell = np.empty(n, np.int64)
    for p in range(n):
        cx = int(pos[p, 0] / L * nc) % nc
        cy = int(pos[p, 1] / L * nc) % nc
        cell[p] = cx * nc + cy
    order = np.argsort(cell)
    start = np.zeros(nc * nc + 1, np.int64)
    for p in range(n):
        start[cell[p] + 1] += 1
    for c in range(nc * nc):
        start[c + 1] += start[c]
    return order, start


@njit(cache=True)
def _pairs(pos, rad, L, nc, cutoff):
    """All pairs with gap < cutoff (minimum image): (i, j, gap)."""
    order, start = _cells(pos, L, nc)
    out_i = []
    out_j = []
    out_h = []
    for cx in range(nc):
        for cy in range(nc):
            c = cx * nc + cy
            for ox in range(-1, 2):
                for oy in range(-1, 2):
                    d = ((cx + ox) % nc) * nc + (cy + oy) % nc
                    for a in range(start[c], start[c + 1]):
                        p = order[a]
                        for b in range(start[d], start[d + 1]):
                            q = order[b]
                            if q <= p:
                                continue
                            dx = pos[q, 0] - pos[p, 0]
                            dy = pos[q, 1] - pos[p, 1]
                            dx -= L * np.floor(dx / L + 0.5)
                            dy -= L * np.floor(dy / L + 0.5)
                            h = np.sqrt(dx * dx + dy * dy) - rad[p] - rad[q]
                            if h < cutoff:
                                out_i.append(p)
                                out_j.append(q)
                                out_h.append(h)
    return np.array(out_i), np.array(out_j), np.array(out_h)


@njit(cache=True)
def _relax(pos, rad, L, nc, sweeps):
    for _ in range(sweeps):
        i, j, h = _pairs(pos, rad, L, nc, 0.0)
        for k in range(i.shape[0]):
            p, q = i[k], j[k]
            dx = pos[q, 0] - pos[p, 0]
            dy = pos[q, 1] - pos[p, 1]
            dx -= L * np.floor(dx / L + 0.5)
            dy -= L * np.floor(dy / L + 0.5)
            r = np.sqrt(dx * dx + dy * dy) + 1e-12
            s = -0.5 * h[k] / r
            pos[p, 0] -= s * dx
            pos[p, 1] -= s * dy
            pos[q, 0] += s * dx
            pos[q, 1] += s * dy
        pos %= L


def packing_network(n: int, phi: float = 0.79, z: float = 4.0, sliding: float = 0.3,
                    seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contacts (i, j, sliding) (M,), M = z n / 2, of a dense bidisperse packing of n disks.

    Radii 1 and 1.4 (equal numbers) at area fraction phi in a periodic square box, relaxed by
    60 sweeps of pairwise overlap removal; the M pairs with the smallest gaps are the contacts,
    each sliding with probability `sliding`; particle ids are randomly permuted.
    """
    rng = np.random.default_rng(seed)
    rad = np.where(np.arange(n) % 2 == 0, 1.0, 1.4)
    L = np.sqrt(np.pi * (rad**2).sum() / phi)
    nc = max(3, int(L / 3.0))
    pos = rng.uniform(0, L, (n, 2))
    _relax(pos, rad, L, nc, 60)
    i, j, h = _pairs(pos, rad, L, nc, 0.5)
    take = np.argsort(h)[: int(z * n / 2)]
    perm = rng.permutation(n)  # ids carry no spatial order, as in a sheared run
    return perm[i[take]], perm[j[take]], rng.random(take.size) < sliding
