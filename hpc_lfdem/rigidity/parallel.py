"""Cluster-labelled parallel pebble game over MPI ranks (the only module using mpi4py).

Rank 0 de-duplicates and prunes each snapshot's network and labels the connected components of
what is left. Rigid clusters lie inside components and the game is local, so components are
independent work items: they are dealt, largest (most bonds) first, to the least-loaded rank.
Each rank plays the game on the union of its components of each snapshot and returns raw labels;
rank 0 renumbers canonically (`clusters.finish`), so the answer does not depend on the number
of ranks.
"""
from __future__ import annotations

import heapq

import numpy as np

from hpc_lfdem.rigidity import game
from hpc_lfdem.rigidity.clusters import RigidClusters, dedupe, finish

Network = tuple  # (n_particles, i (M,), j (M,), bonds (M,))


def _prepare(net: Network):
    n, i, j, bonds = net
    a, b, m = dedupe(int(n), i, j, bonds)
    alive = game.prune(int(n), a, b, m)
    ea = alive[a] & alive[b]
    comp = game.components(int(n), a[ea], b[ea])
    return int(n), a, b, m, alive, ea, comp


def _deal(loads: list[tuple[int, int, int]], size: int) -> list[list[tuple[int, int]]]:
    """loads: (weight, snapshot, component); greedy largest-first to the least-loaded rank."""
    heap = [(0, r) for r in range(size)]
    out: list[list[tuple[int, int]]] = [[] for _ in range(size)]
    for w, s, c in sorted(loads, key=lambda t: (-t[0], t[1], t[2])):
        load, r = heapq.heappop(heap)
        out[r].append((s, c))
        heapq.heappush(heap, (load + w, r))
    return out


def _bundles(prepared, items: list[tuple[int, int]]):
    """Per snapshot the induced subgraph on the rank's components: (snap, ids, la, lb, lm)."""
    by_snap: dict[int, list[int]] = {}
    for s, c in items:
        by_snap.setdefault(s, []).append(c)
    out = []
    for s, comps in sorted(by_snap.items()):
        n, a, b, m, alive, ea, comp = prepared[s]
        chosen = np.zeros(comp.max() + 1 if comp.size else 0, bool)
        chosen[comps] = True
        vmask = alive & chosen[comp]
        ids = np.flatnonzero(vmask)
        local = np.full(n, -1, np.int64)
        local[ids] = np.arange(ids.size)
        emask = ea & vmask[a]
        out.append((s, ids, local[a[emask]], local[b[emask]], m[emask]))
    return out


def _play(bundles):
    res = []
    for s, ids, la, lb, lm in bundles:
        k, lab, free = game.play(ids.size, la, lb, lm)
        res.append((s, ids, int(k), lab, int(free)))
    return res


def analyse(networks: list[Network] | None, comm=None) -> list[RigidClusters] | None:
    """Rigid clusters of every network; collective over `comm` (None: serial).

    networks: list of (n_particles, i (M,), j (M,), bonds (M,) constraint counts), needed on
    rank 0 only. Returns the list of RigidClusters on rank 0 and None elsewhere.
    """
    rank = comm.rank if comm is not None else 0
    size = comm.size if comm is not None else 1
    items = None
    prepared = None
    if rank == 0:
        prepared = [_prepare(net) for net in networks]
        loads = []
        for s, (_n, a, _b, m, _alive, ea, comp) in enumerate(prepared):
            if ea.any():
                w = np.bincount(comp[a[ea]], weights=m[ea])
                loads += [(int(w[c]), s, c) for c in np.flatnonzero(w > 0)]
        dealt = _deal(loads, size)
        items = [_bundles(prepared, dealt[r]) for r in range(size)]
    mine = comm.scatter(items, root=0) if comm is not None else items[0]
    done = _play(mine)
    gathered = comm.gather(done, root=0) if comm is not None else [done]
    if rank != 0:
        return None
    raw = [np.full(p[0], -1, np.int64) for p in prepared]
    indep = [int(p[3][~p[5]].sum()) for p in prepared]
    free = [3 * int(p[0] - p[4].sum()) - indep[s] for s, p in enumerate(prepared)]
    offset = [0] * len(prepared)
    for part in gathered:
        for s, ids, k, lab, fr in part:
            inside = lab >= 0
            raw[s][ids[inside]] = lab[inside] + offset[s]
            offset[s] += int(lab.max()) + 1 if lab.size else 0
            indep[s] += k
            free[s] += fr
    return [finish(p[0], p[1], p[2], p[3], raw[s], indep[s], free[s])
            for s, p in enumerate(prepared)]
