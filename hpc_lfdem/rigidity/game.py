"""Compiled kernels of the (3,3) pebble game on a contact multigraph.

Every vertex (particle) starts with 3 pebbles (x, y, θ). A bond is accepted (independent)
when 4 pebbles can be gathered on its two ends; it is then covered by one pebble of its first
end and stored as a directed edge leaving that end. Because a vertex has 3 pebbles, it has at
most 3 out-edges, so the directed graph is a fixed (n, 3) array: no allocation per bond.
All searches are breadth-first with explicit queues (no recursion).
See docs/rigidity.md for the argument behind each step.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def csr(n: int, ei: np.ndarray, ej: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undirected adjacency of edges (ei, ej) (m,).
    Returns (start (n+1,), nbr (2m,), edge (2m,))."""
    m = ei.shape[0]
    start = np.zeros(n + 1, np.int64)
    for e in range(m):
        start[ei[e] + 1] += 1
        start[ej[e] + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    fill = start[:-1].copy()
    nbr = np.empty(2 * m, np.int64)
    edge = np.empty(2 * m, np.int64)
    for e in range(m):
        a = ei[e]
        b = ej[e]
        nbr[fill[a]] = b
        edge[fill[a]] = e
        fill[a] += 1
        nbr[fill[b]] = a
        edge[fill[b]] = e
        fill[b] += 1
    return start, nbr, edge


@njit(cache=True)
def prune(n: int, ei: np.ndarray, ej: np.ndarray, mult: np.ndarray) -> np.ndarray:
    """Iteratively remove vertices with fewer than 3 constraints left; returns alive (n,) bool.

    A vertex of a rigid cluster of >= 2 particles has >= 3 independent constraints to the other
    members, so a removed vertex is in no such cluster, and its (< 3) remaining constraints are
    independent of everything else (docs/rigidity.md, "Pruning").
    """
    start, nbr, edge = csr(n, ei, ej)
    deg = np.zeros(n, np.int64)
    for e in range(ei.shape[0]):
        deg[ei[e]] += mult[e]
        deg[ej[e]] += mult[e]
    alive = np.ones(n, np.bool_)
    queued = np.zeros(n, np.bool_)
    queue = np.empty(n, np.int64)
    tail = 0
    for v in range(n):
        if deg[v] < 3:
            queued[v] = True
            queue[tail] = v
            tail += 1
    head = 0
    while head < tail:
        v = queue[head]
        head += 1
        alive[v] = False
        for k in range(start[v], start[v + 1]):
            w = nbr[k]
            if alive[w] and not queued[w]:
                deg[w] -= mult[edge[k]]
                if deg[w] < 3:
                    queued[w] = True
                    queue[tail] = w
                    tail += 1
    return alive


@njit(cache=True)
def components(n: int, ei: np.ndarray, ej: np.ndarray) -> np.ndarray:
    """Connected-component id (n,) int64 of each vertex, numbered by smallest vertex."""
    parent = np.arange(n)
    for e in range(ei.shape[0]):
        a = ei[e]
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        b = ej[e]
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        if a < b:
            parent[b] = a
        elif b < a:
            parent[a] = b
    comp = np.empty(n, np.int64)
    count = 0
    for v in range(n):
        r = v
        while parent[r] != r:
            r = parent[r]
        parent[v] = r
        if r == v:
            comp[v] = count
            count += 1
        else:
            comp[v] = comp[r]
    return comp


@njit(cache=True)
def _uf_find(uf: np.ndarray, a: int) -> int:
    while uf[a] != a:
        uf[a] = uf[uf[a]]
        a = uf[a]
    return a


@njit(cache=True)
def _move_pebble(u: int, y: int, out: np.ndarray, outdeg: np.ndarray, parent: np.ndarray,
                 uf: np.ndarray) -> None:
    """Reverse the search path u -> ... -> y so that y's free pebble ends on u."""
    z = y
    while z != u:
        p = parent[z]
        for k in range(outdeg[p]):  # remove p -> z (stored heads may be merged bodies)
            if _uf_find(uf, out[p, k]) == z:
                outdeg[p] -= 1
                out[p, k] = out[p, outdeg[p]]
                break
        out[z, outdeg[z]] = p
        outdeg[z] += 1
        z = p


@njit(cache=True)
def _find_pebble(u: int, blocked: int, out: np.ndarray, outdeg: np.ndarray, mark: np.ndarray,
                 stamp: int, parent: np.ndarray, queue: np.ndarray, uf: np.ndarray) -> bool:
    """Bring one free pebble to body u from a body reachable from u (not through `blocked`)."""
    mark[u] = stamp
    if blocked >= 0:
        mark[blocked] = stamp
    queue[0] = u
    head = 0
    tail = 1
    while head < tail:
        x = queue[head]
        head += 1
        for k in range(outdeg[x]):
            y = _uf_find(uf, out[x, k])
            if mark[y] == stamp:
                continue
            mark[y] = stamp
            parent[y] = x
            if outdeg[y] < 3:
                _move_pebble(u, y, out, outdeg, parent, uf)
                return True
            queue[tail] = y
            tail += 1
    return False


@njit(cache=True)
def play(n: int, ei: np.ndarray, ej: np.ndarray, mult: np.ndarray) -> tuple[int, np.ndarray, int]:
    """Run the (3,3) game and decompose into rigid clusters.

    ei, ej: (m,) int64 vertex ids in [0, n), ei != ej, each pair once; mult: (m,) 1 or 2 bonds.
    Returns (n_independent, label (n,) int64 with -1 for vertices in no cluster of >= 2
    particles, free pebbles left at the end of the game).
    """
    out = np.full((n, 3), -1, np.int64)
    outdeg = np.zeros(n, np.int64)
    mark = np.zeros(n, np.int64)
    parent = np.zeros(n, np.int64)
    queue = np.empty(n, np.int64)
    uf = np.arange(n)
    weight = np.ones(n, np.int64)
    n_indep, stamp = _game(ei, ej, mult, out, outdeg, mark, parent, queue, uf, weight)
    root = np.empty(n, np.int64)
    free = 0
    for v in range(n):
        root[v] = _uf_find(uf, v)
        if root[v] == v:
            free += 3 - outdeg[v]
    for v in range(n):  # normalise heads to bodies; merged vertices keep no edges
        if root[v] == v:
            for k in range(outdeg[v]):
                out[v, k] = root[out[v, k]]
        else:
            outdeg[v] = 0
    keep = np.flatnonzero(root[ei] != root[ej])
    body_label = _decompose(n, root[ei[keep]], root[ej[keep]], out, outdeg, mark, stamp,
                            parent, queue, root, weight)
    return n_indep, body_label[root], free


@njit(cache=True)
def _game(ei: np.ndarray, ej: np.ndarray, mult: np.ndarray, out: np.ndarray,
          outdeg: np.ndarray, mark: np.ndarray, parent: np.ndarray, queue: np.ndarray,
          uf: np.ndarray, weight: np.ndarray) -> tuple[int, int]:
    """Insert every bond; returns (n_independent, last search stamp).

    A redundant bond proves that the closed set reachable from its ends is rigid; that set is
    contracted into one body (union-find `uf`, root keeps 3 free pebbles, no out-edges), which
    is exact for the (3,3) count and makes later searches through it O(1).
    """
    stamp = 0
    n_indep = 0
    for e in range(ei.shape[0]):
        for _ in range(mult[e]):
            u = _uf_find(uf, ei[e])
            v = _uf_find(uf, ej[e])
            if u == v:
                continue  # both ends in one rigid body: redundant
            while outdeg[u] > 0:
                stamp += 1
                if not _find_pebble(u, v, out, outdeg, mark, stamp, parent, queue, uf):
                    break
            while 6 - outdeg[u] - outdeg[v] < 4 and outdeg[v] > 0:
                stamp += 1
                if not _find_pebble(v, u, out, outdeg, mark, stamp, parent, queue, uf):
                    break
            if 6 - outdeg[u] - outdeg[v] >= 4:
                a, b = (u, v) if outdeg[u] < 3 else (v, u)
                out[a, outdeg[a]] = b
                outdeg[a] += 1
                n_indep += 1
                continue
            # redundant: reach({u, v}) is closed and holds only 3 pebbles -> one rigid body
            stamp += 1
            mark[u] = stamp
            mark[v] = stamp
            queue[0] = u
            queue[1] = v
            head = 0
            tail = 2
            while head < tail:
                x = queue[head]
                head += 1
                for k in range(outdeg[x]):
                    y = _uf_find(uf, out[x, k])
                    if mark[y] != stamp:
                        mark[y] = stamp
                        queue[tail] = y
                        tail += 1
            for k in range(tail):
                s = queue[k]
                outdeg[s] = 0
                if s != u:
                    uf[s] = u
                    weight[u] += weight[s]
    return n_indep, stamp


@njit(cache=True)
def _decompose(n: int, ei: np.ndarray, ej: np.ndarray, out: np.ndarray, outdeg: np.ndarray,
               mark: np.ndarray, stamp: int, parent: np.ndarray, queue: np.ndarray,
               root: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Rigid clusters of the bodies after the game: label (n,) int64 per body (root vertex),
    -1 when its cluster holds fewer than 2 particles (weight = particles per body).

    For each unlabelled body u: gather 3 pebbles on u and pin them. A body w is rigid with u
    iff w cannot reach a free pebble other than u's. The cluster is connected, so it is grown
    over contact neighbours; each test is a BFS that stops at known members of the cluster.
    """
    start, nbr, _ = csr(n, ei, ej)
    label = np.full(n, -1, np.int64)
    done = np.zeros(n, np.bool_)
    tag = np.zeros(n, np.int64)  # tag[w] == +ut: w in cluster of u; == -ut: w floppy w.r.t. u
    grow = np.empty(n, np.int64)
    ut = 0
    count = 0
    for u in range(n):
        if done[u] or root[u] != u:
            continue
        while outdeg[u] > 0:
            stamp += 1
            if not _find_pebble(u, -1, out, outdeg, mark, stamp, parent, queue, root):
                break  # cannot happen for a sparse graph (closed sets hold >= 3 pebbles)
        ut += 1
        tag[u] = ut
        grow[0] = u
        gh = 0
        gt = 1
        members = weight[u]
        while gh < gt:
            x = grow[gh]
            gh += 1
            for kk in range(start[x], start[x + 1]):
                w = nbr[kk]
                if tag[w] == ut or tag[w] == -ut:
                    continue
                if done[w] or outdeg[w] < 3:
                    tag[w] = -ut
                    continue
                # BFS from w: does it reach a free pebble (not u's) or a finished body?
                stamp += 1
                mark[w] = stamp
                queue[0] = w
                head = 0
                tail = 1
                floppy = False
                while head < tail and not floppy:
                    a = queue[head]
                    head += 1
                    for k in range(outdeg[a]):
                        b = out[a, k]
                        if mark[b] == stamp or tag[b] == ut:
                            continue
                        mark[b] = stamp
                        parent[b] = a
                        if tag[b] == -ut or done[b] or outdeg[b] < 3:
                            floppy = True
                            z = b
                            while z != w:  # the path to b is floppy too
                                z = parent[z]
                                tag[z] = -ut
                            break
                        queue[tail] = b
                        tail += 1
                if not floppy:
                    for k in range(tail):
                        tag[queue[k]] = ut
                        grow[gt] = queue[k]
                        gt += 1
                        members += weight[queue[k]]
        done[u] = True
        if members >= 2:
            for k in range(gt):
                label[grow[k]] = count
                done[grow[k]] = True
            count += 1
    return label
