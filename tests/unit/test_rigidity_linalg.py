"""Pebble game vs. an independent linear-algebra rigidity computation.

Model: each particle p is a rigid body with velocity (vx, vy, ω) about a random reference point
X_p. A contact between p and q at a random point c constrains the relative velocity at c along a
random direction d: d · (V_q(c) - V_p(c)) = 0 with V(c) = v + ω ẑ × (c - X). A non-sliding contact
gives 2 rows (2 random directions at one point), a sliding or frictionless one gives 1 row.
Rank of the matrix = independent constraints; p and q are in one rigid body iff every null vector
moves q as p's rigid-body extension.
"""
import numpy as np
import pytest

from hpc_lfdem.rigidity import rigid_clusters

TOL = 1e-8


def matrix(n, i, j, bonds, rng):
    rows = []
    ref = rng.uniform(-1, 1, (n, 2))
    for a, b, m in zip(i, j, bonds):
        c = rng.uniform(-1, 1, 2)
        for _ in range(m):
            d = rng.normal(size=2)
            row = np.zeros(3 * n)
            for body, sign in ((a, -1.0), (b, 1.0)):
                r = c - ref[body]
                row[3 * body: 3 * body + 3] += sign * np.array(
                    [d[0], d[1], d[1] * r[0] - d[0] * r[1]])
            rows.append(row)
    return np.array(rows).reshape(-1, 3 * n), ref


def linalg_answer(n, i, j, bonds, rng):
    """(rank, set of frozensets of particles forming rigid clusters of >= 2)."""
    A, ref = matrix(n, i, j, bonds, rng)
    if A.shape[0]:
        s = np.linalg.svd(A, compute_uv=False)
        rank = int((s > TOL * s[0]).sum())
        _, _, vt = np.linalg.svd(A)
        null = vt[rank:].T  # (3n, k)
    else:
        rank, null = 0, np.eye(3 * n)
    vel = null.reshape(n, 3, -1)
    same = np.zeros((n, n), bool)
    for p in range(n):
        dx = ref[:, 0] - ref[p, 0]
        dy = ref[:, 1] - ref[p, 1]
        w = vel[p, 2]
        ext_x = vel[p, 0][None, :] - w[None, :] * dy[:, None]
        ext_y = vel[p, 1][None, :] + w[None, :] * dx[:, None]
        rel = (np.abs(vel[:, 0] - ext_x) + np.abs(vel[:, 1] - ext_y)
               + np.abs(vel[:, 2] - w[None, :])).max(axis=1)
        same[p] = rel < 1e-7
    clusters = set()
    for p in range(n):
        members = frozenset(np.flatnonzero(same[p]).tolist())
        if len(members) >= 2:
            clusters.add(members)
    return rank, clusters


def game_clusters(res):
    return {frozenset(np.flatnonzero(res.label == k).tolist()) for k in range(res.n_clusters)}


def test_model_obeys_33_count():
    rng = np.random.default_rng(1)
    for n in range(3, 8):
        i, j = np.triu_indices(n, 1)
        rank, clusters = linalg_answer(n, i, j, np.full(i.size, 2), rng)
        assert rank == min(2 * i.size, 3 * n - 3)  # K_n doubled: (3,3)-tight span 3n - 3
        assert clusters == {frozenset(range(n))}
    rank, clusters = linalg_answer(2, [0], [1], [2], rng)
    assert rank == 2 and clusters == set()  # dimer: 6 - 2 = 4 dof > 3


def random_network(rng):
    n = int(rng.integers(6, 31))
    z = rng.choice([2.0, 3.0, 4.0, 5.0, 7.0])  # mean contacts per particle
    f_slide = rng.choice([0.0, 0.3, 0.7, 1.0])
    m = int(z * n / 2)
    if rng.random() < 0.5:  # local (chain-like) contacts give several clusters
        i = rng.integers(0, n, m)
        j = (i + rng.integers(1, 4, m)) % n
    else:
        i = rng.integers(0, n, m)
        j = rng.integers(0, n, m)
    sliding = rng.random(m) < f_slide
    return n, i, j, sliding


@pytest.mark.parametrize("seed", range(6))
def test_random_networks_match_linear_algebra(seed):
    rng = np.random.default_rng(100 + seed)
    for _ in range(60):
        n, i, j, sliding = random_network(rng)
        res = rigid_clusters(n, i, j, sliding)
        # the reference sees the de-duplicated network (max bonds over duplicates)
        a, b = np.minimum(i, j), np.maximum(i, j)
        bonds = {}
        for x, y, s in zip(a, b, sliding):
            if x != y:
                bonds[(x, y)] = max(bonds.get((x, y), 0), 1 if s else 2)
        keys = sorted(bonds)
        rank, clusters = linalg_answer(
            n, [k[0] for k in keys], [k[1] for k in keys], [bonds[k] for k in keys], rng)
        assert res.n_independent == rank
        assert res.n_redundant == sum(bonds.values()) - rank
        assert res.n_free_pebbles == 3 * n - rank
        assert game_clusters(res) == clusters


@pytest.mark.parametrize("z", [3.2, 3.6, 4.2])
def test_packing_networks_match_linear_algebra(z):
    # dense packings near the rigidity threshold (z ~ 3.5 at 30% sliding) with N = 120
    from hpc_lfdem.rigidity.synthetic import packing_network

    rng = np.random.default_rng(int(10 * z))
    i, j, sliding = packing_network(120, 0.79, z, 0.3, seed=int(10 * z))
    res = rigid_clusters(120, i, j, sliding)
    rank, clusters = linalg_answer(120, i, j, np.where(sliding, 1, 2), rng)
    assert res.n_independent == rank
    assert game_clusters(res) == clusters
