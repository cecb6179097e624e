"""Slab decomposition along the gradient direction y, migration, and the ghost halo under
Lees–Edwards shear. The only engine module that sends particle data between ranks.

Rank r owns y in [cuts[r], cuts[r+1]). At each rebuild (every few steps, when the Verlet skin
is used up) particles are wrapped into the box, moved to their owners with everything they own
(contact histories travel with the lower id of each pair), and each rank receives as ghosts the
particles within `reach` of its slab: from the slab below and above (across the top/bottom of
the box with the Lees–Edwards x shift) and then the x-periodic images. On one rank the same code
sends to itself, so the ghost layer is the set of periodic images. Between rebuilds a ghost is
its source's current position plus a fixed image (nx, ny): nx Lx + ny S(t), ny Ly, with S(t)
the continuously growing shear shift; non-affine velocities are copied unchanged.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mpi4py import MPI


@dataclass
class Ghosts:
    """Ghost layer of one rank, rebuilt with the pair list. Ghost k is a copy of raw source
    value src[k] (index into [owned values, values received from below, from above]) shifted
    by the image (nx[k], ny[k])."""
    src: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    send_up: np.ndarray       # owned indices sent to the rank above
    send_down: np.ndarray

    @property
    def n(self) -> int:
        return len(self.src)


class SlabDomain:
    """The process grid: a periodic 1-D Cartesian communicator along y, with slab cuts."""

    def __init__(self, comm: MPI.Comm, lx: float, ly: float, reach: float):
        self.comm = comm.Create_cart([comm.size], periods=[True], reorder=False)
        self.rank, self.size = self.comm.rank, self.comm.size
        self.down, self.up = self.comm.Shift(0, 1)
        self.lx, self.ly, self.reach = lx, ly, reach
        if ly / self.size < reach:
            raise ValueError(f"{self.size} ranks give slabs {ly / self.size:.2f} thick, thinner "
                             f"than the interaction reach {reach:.2f}: use at most "
                             f"{max(1, int(ly // reach))} ranks for this box")
        self.cuts = np.linspace(0.0, ly, self.size + 1)

    def owner(self, y: np.ndarray) -> np.ndarray:
        r = np.searchsorted(self.cuts, y, side="right") - 1
        return np.clip(r, 0, self.size - 1)

    def rebalance(self, y_owned: np.ndarray, tolerance: float = 1.05) -> float:
        """When the particle imbalance max/mean exceeds `tolerance`, move the cuts to
        equal-count quantiles of y (keeping every slab at least `reach` thick). Returns the
        imbalance before any move."""
        counts = np.array(self.comm.allgather(len(y_owned)))
        imbalance = counts.max() / max(counts.mean(), 1e-300)
        if self.size == 1 or imbalance <= tolerance:
            return float(imbalance)
        q = self._quantiles(np.sort(y_owned), (np.arange(1, self.size) * counts.sum())
                            // self.size)
        cuts = np.concatenate([[0.0], q, [self.ly]])
        for k in range(1, self.size + 1):          # enforce the minimum thickness upwards
            cuts[k] = max(cuts[k], cuts[k - 1] + self.reach)
        if cuts[-1] > self.ly + 1e-12:             # no room: keep equal slabs
            cuts = np.linspace(0.0, self.ly, self.size + 1)
        cuts[-1] = self.ly
        self.cuts = cuts
        return float(imbalance)

    def _quantiles(self, y_sorted: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """Cut values c_k with exactly targets[k] particles (over all ranks) below them, by
        bisection on the value: each round is one Allreduce of P − 1 counts, so no rank ever
        holds more than its own particles (an allgather of every y would be O(N) per rank).
        About 30–50 rounds: until each interval falls between two neighbouring y values."""
        lo = np.zeros(len(targets))
        hi = np.full(len(targets), self.ly)
        c = 0.5 * (lo + hi)
        for _ in range(200):            # 2^-200 of Ly: below double resolution long before
            c = 0.5 * (lo + hi)
            below = np.searchsorted(y_sorted, c, side="left").astype(np.int64)
            total = np.empty_like(below)
            self.comm.Allreduce(below, total, op=MPI.SUM)
            if np.all(total == targets):
                break
            lo = np.where(total <= targets, c, lo)     # a cut already exact stays put
            hi = np.where(total >= targets, c, hi)
        return c

    def migrate(self, y: np.ndarray, arrays: dict[str, np.ndarray],
                rows_of: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]]):
        """Send owned particles to their owners by y. `arrays` are per-particle arrays (first
        axis = particle). `rows_of[name] = (particle index of each row, {field: array})` are
        per-row tables that travel with a particle (contact histories). Returns the new
        (arrays, rows_of) of this rank, particles ordered by arrival (rank, then old order)."""
        dest = self.owner(y)
        order = np.argsort(dest, kind="stable")
        counts = np.bincount(dest, minlength=self.size)
        out = {k: _alltoallv(self.comm, v[order], counts) for k, v in arrays.items()}
        rows_out = {}
        for name, (owner_idx, fields) in rows_of.items():
            rdest = dest[owner_idx]
            rorder = np.argsort(rdest, kind="stable")
            rcounts = np.bincount(rdest, minlength=self.size)
            rows_out[name] = {k: _alltoallv(self.comm, v[rorder], rcounts)
                              for k, v in fields.items()}
        return out, rows_out

    def build_ghosts(self, pos: np.ndarray, shift: float) -> Ghosts:
        """Ghost layer for owned positions pos (n, 2), wrapped in the box, at shear shift S."""
        lo, hi = self.cuts[self.rank], self.cuts[self.rank + 1]
        send_up = np.flatnonzero(pos[:, 1] >= hi - self.reach)
        send_down = np.flatnonzero(pos[:, 1] < lo + self.reach)
        from_below = self._exchange(pos[send_up], self.up, self.down)
        from_above = self._exchange(pos[send_down], self.down, self.up)
        ny_below = -1 if self.rank == 0 else 0            # came across the bottom of the box
        ny_above = 1 if self.rank == self.size - 1 else 0
        n = len(pos)
        raw = np.concatenate([pos, from_below, from_above])
        src = np.arange(n, len(raw))
        ny = np.concatenate([np.full(len(from_below), ny_below),
                             np.full(len(from_above), ny_above)])
        x = raw[src, 0] + ny * shift
        nx = -np.floor(x / self.lx).astype(np.int64)
        # x-periodic images of owned particles and y-ghosts
        base_src = np.concatenate([np.arange(n), src])
        base_nx = np.concatenate([np.zeros(n, np.int64), nx])
        base_ny = np.concatenate([np.zeros(n, np.int64), ny])
        bx = raw[base_src, 0] + base_nx * self.lx + base_ny * shift
        left = bx < self.reach
        right = bx >= self.lx - self.reach
        src = np.concatenate([src, base_src[left], base_src[right]])
        nx = np.concatenate([nx, base_nx[left] + 1, base_nx[right] - 1])
        ny = np.concatenate([ny, base_ny[left], base_ny[right]])
        return Ghosts(src, nx, ny.astype(np.int64), send_up, send_down)

    def forward(self, g: Ghosts, values: np.ndarray) -> np.ndarray:
        """Ghost copies of per-particle owned values (raw, no image offsets)."""
        from_below = self._exchange(values[g.send_up], self.up, self.down)
        from_above = self._exchange(values[g.send_down], self.down, self.up)
        raw = np.concatenate([values, from_below, from_above])
        return raw[g.src]

    def ghost_positions(self, g: Ghosts, pos: np.ndarray, shift: float) -> np.ndarray:
        p = self.forward(g, pos)
        p[:, 0] += g.nx * self.lx + g.ny * shift
        p[:, 1] += g.ny * self.ly
        return p

    def _exchange(self, send: np.ndarray, dest: int, source: int) -> np.ndarray:
        send = np.ascontiguousarray(send)
        nrecv = self.comm.sendrecv(len(send), dest=dest, source=source)
        recv = np.empty((nrecv,) + send.shape[1:], dtype=send.dtype)
        self.comm.Sendrecv(send, dest=dest, recvbuf=recv, source=source)
        return recv


def _alltoallv(comm: MPI.Comm, data: np.ndarray, counts: np.ndarray) -> np.ndarray:
    data = np.ascontiguousarray(data)
    width = int(np.prod(data.shape[1:])) if data.ndim > 1 else 1
    rcounts = np.array(comm.alltoall(list(counts)), dtype=np.int64)
    recv = np.empty((int(rcounts.sum()),) + data.shape[1:], dtype=data.dtype)
    sdispl = np.concatenate([[0], np.cumsum(counts)[:-1]]) * width
    rdispl = np.concatenate([[0], np.cumsum(rcounts)[:-1]]) * width
    comm.Alltoallv([data, counts * width, sdispl, _mpitype(data)],
                   [recv, rcounts * width, rdispl, _mpitype(data)])
    return recv


def _mpitype(a: np.ndarray):
    return MPI._typedict[a.dtype.char]
