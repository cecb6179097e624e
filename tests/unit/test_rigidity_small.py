"""Small contact networks whose rigid clusters are known by hand ((3,3) counting)."""
import numpy as np

from hpc_lfdem.rigidity import bonds_from_state, dedupe, rigid_clusters

TRI_I, TRI_J = [0, 1, 0], [1, 2, 2]


def test_dimer_not_rigid():
    r = rigid_clusters(2, [0], [1], [False])  # 6 dof - 2 constraints = 4 > 3
    assert r.n_clusters == 0 and list(r.label) == [-1, -1]
    assert r.n_independent == 2 and r.n_floppy == 6 - 2 - 3


def test_triangle_non_sliding_rigid():
    r = rigid_clusters(3, TRI_I, TRI_J, [False] * 3)  # 9 - 6 = 3 rigid-body motions
    assert list(r.label) == [0, 0, 0] and list(r.sizes) == [3]
    assert r.bulk.all() and r.m_rig == 1.0
    assert r.n_independent == 6 and r.n_redundant == 0 and r.n_floppy == 0


def test_triangle_one_sliding_floppy():
    r = rigid_clusters(3, TRI_I, TRI_J, [False, False, True])  # 9 - 5 = 4 > 3
    assert r.n_clusters == 0 and r.n_independent == 5 and r.n_floppy == 1


def test_pendant_excluded_and_makes_surface():
    # particle 3 hangs on particle 2 with one non-sliding contact (2 constraints < 3)
    r = rigid_clusters(4, TRI_I + [2], TRI_J + [3], [False] * 4)
    assert list(r.label) == [0, 0, 0, -1]
    assert list(r.bulk) == [True, True, False, False]  # 2 touches the non-rigid 3
    assert r.m_rig == 2 / 4
    assert r.n_independent == 8 and r.n_floppy == 12 - 8 - 3


def test_two_triangles_sharing_a_particle_are_one_cluster():
    r = rigid_clusters(5, [0, 1, 0, 2, 3, 2], [1, 2, 2, 3, 4, 4], [False] * 6)
    assert list(r.sizes) == [5] and (r.label == 0).all()
    assert r.n_independent == 12 and r.n_floppy == 0  # 15 - 12 = 3


def test_two_separate_triangles_canonical_labels():
    # triangle {1, 3, 5} and triangle {0, 2, 4}: labels ordered by smallest particle id
    i, j = [1, 3, 1, 0, 2, 0], [3, 5, 5, 2, 4, 4]
    r = rigid_clusters(6, i, j, [False] * 6)
    assert list(r.label) == [0, 1, 0, 1, 0, 1] and list(r.sizes) == [3, 3]


def test_redundant_constraints_counted():
    # square 0-1-2-3 with both diagonals, all non-sliding: 12 bonds, 3*4 - 3 = 9 independent
    i, j = [0, 1, 2, 3, 0, 1], [1, 2, 3, 0, 2, 3]
    r = rigid_clusters(4, i, j, [False] * 6)
    assert r.n_independent == 9 and r.n_redundant == 3 and list(r.sizes) == [4]


def test_sliding_pendant_with_three_constraints_is_rigid():
    # 3 touches 0 (non-sliding, 2) and 1 (sliding, 1): 3 constraints fix its 3 dof
    r = rigid_clusters(4, TRI_I + [0, 1], TRI_J + [3, 3], [False] * 4 + [True])
    assert list(r.sizes) == [4]


def test_dedupe_rules():
    # (1,0) repeats (0,1); sliding and non-sliding disagree -> non-sliding; self-pair dropped
    a, b, m = dedupe(3, np.array([0, 1, 2, 1]), np.array([1, 0, 2, 2]), np.array([1, 2, 2, 1]))
    assert list(a) == [0, 1] and list(b) == [1, 2] and list(m) == [2, 1]
    r = rigid_clusters(3, [0, 1, 2, 2, 1, 0, 1], [1, 0, 1, 0, 2, 2, 1], [True, False] + [False] * 5)
    assert list(r.sizes) == [3] and r.n_independent == 6  # same as the plain triangle


def test_state_codes():
    assert list(bonds_from_state(np.array([0, 1, 2, 3]))) == [0, 1, 2, 1]


def test_empty_network():
    r = rigid_clusters(4, [], [], [])
    assert r.n_clusters == 0 and r.n_independent == 0 and r.n_floppy == 12 - 3
    assert r.n_free_pebbles == 12 and r.m_rig == 0.0
