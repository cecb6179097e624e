"""Small synthetic contact networks and run files (for tests and examples)."""
from __future__ import annotations

import numpy as np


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


def thinned_lattice(nx: int, ny: int, snapshots: int, keep: float, states, p,
                    seed: int) -> tuple[list[dict], float, float]:
    """Snapshots of a triangular_lattice (nx, ny) for write_run_file, each with every bond
    kept with probability `keep` and contact states drawn from `states` with probabilities
    `p` (one default_rng(seed) for all, in that order). Returns (snapshots, Lx, Ly)."""
    pos, i, j, lx, ly = triangular_lattice(nx, ny)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(snapshots):
        k = rng.random(i.size) < keep
        out.append(dict(position=pos, contact_i=i[k], contact_j=j[k],
                        contact_state=rng.choice(states, k.sum(), p=p)))
    return out, lx, ly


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


def packing_network(n: int, phi: float = 0.79, z: float = 4.0, sliding: float = 0.3,
                    seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Contacts (i, j, sliding) (M,), M = z n / 2, of a dense bidisperse packing of n disks.

    The engine's own random packing (radius ratio 1.4, equal area fractions, overlaps relaxed)
    at area fraction phi in a periodic square box, its pairs found with the engine's ghosts
    and pair list; the M pairs with the smallest gaps are the contacts, each sliding with
    probability `sliding`; particle ids are randomly permuted.
    """
    from mpi4py import MPI

    from hpc_lfdem.neighbors import pair_list
    from hpc_lfdem.packing import random_packing
    from hpc_lfdem.parallel.halo import SlabDomain
    from hpc_lfdem.scene import particle_area

    L = float(np.sqrt(particle_area(n, 1.4, 0.5) / phi))
    pos, rad = random_packing(n, 1.4, 0.5, L, L, seed, iters=2000)
    gap = 0.5
    dom = SlabDomain(MPI.COMM_SELF, L, L, 2 * 1.4 + gap)
    g = dom.build_ghosts(pos, 0.0)
    pos_all = np.concatenate([pos, dom.ghost_positions(g, pos, 0.0)])
    rad_all = np.concatenate([rad, dom.forward(g, rad)])
    gid_all = np.concatenate([np.arange(n), dom.forward(g, np.arange(n))])
    i, j = pair_list(pos_all, rad_all, gid_all, n, 0.0, gap, 0.0)
    h = np.hypot(*(pos_all[j] - pos_all[i]).T) - rad_all[i] - rad_all[j]
    take = np.argsort(h, kind="stable")[: int(z * n / 2)]
    rng = np.random.default_rng(seed)
    perm = rng.permutation(n)  # ids carry no spatial order, as in a sheared run
    return perm[gid_all[i[take]]], perm[gid_all[j[take]]], rng.random(take.size) < sliding
