"""Global reductions and gathers in global-id order; the same code runs on one rank."""
from __future__ import annotations

import numpy as np
from mpi4py import MPI


def allsum(comm: MPI.Comm, x):
    """Sum of x (a number or array) over ranks, the same value on every rank. Sums are done in
    rank order on rank 0 and broadcast, so the result is bitwise identical on every rank."""
    parts = comm.gather(np.asarray(x, dtype=np.float64), root=0)
    total = None
    if comm.rank == 0:
        total = parts[0].copy()
        for p in parts[1:]:
            total += p
    total = comm.bcast(total, root=0)
    return float(total) if np.ndim(total) == 0 else total


def allmax(comm: MPI.Comm, x: float) -> float:
    return comm.allreduce(float(x), op=MPI.MAX)


def gather_sorted(comm: MPI.Comm, keys: np.ndarray, *arrays: np.ndarray):
    """Gather rows from all ranks to rank 0 and sort them by keys (1-D, or (n, 2) lexicographic).
    Returns (keys, *arrays) on rank 0 and None elsewhere."""
    got = comm.gather((keys, arrays), root=0)
    if comm.rank != 0:
        return None
    k = np.concatenate([g[0] for g in got])
    cols = [np.concatenate([g[1][a] for g in got]) for a in range(len(arrays))]
    order = np.lexsort(k.T[::-1]) if k.ndim == 2 else np.argsort(k, kind="stable")
    return (k[order], *[c[order] for c in cols])
