"""Winding of clusters around the Lees–Edwards box."""
import numpy as np

from hpc_lfdem.rigidity import spans
from hpc_lfdem.rigidity.spanning import spanning


def test_ring_around_x_spans_open_chain_does_not():
    pos = np.array([[0.5, 1.0], [1.5, 1.0], [2.5, 1.0], [3.5, 1.0]])  # Lx = 4: a closed ring
    label = np.zeros(4, np.int64)
    i, j = np.array([0, 1, 2, 3]), np.array([1, 2, 3, 0])
    assert spans(0, label, pos, i, j, 4.0, 10.0)
    assert not spans(0, label, pos, i[:3], j[:3], 4.0, 10.0)  # chain without the wrap contact


def test_column_around_y_with_shift_spans():
    # column at x = 1 of 4 particles, Ly = 4; top (1, 3.5) touches the image of 0 above,
    # which sits at (1 + shift, 4.5): a y-winding whatever the shift
    pos = np.array([[1.0, 0.5], [1.0, 1.5], [1.0, 2.5], [1.0, 3.5]])
    i, j = np.array([0, 1, 2, 0]), np.array([1, 2, 3, 3])
    for shift in (0.0, 0.3, 7.5):
        assert spans(0, np.zeros(4, np.int64), pos, i, j, 10.0, 4.0, shift)


def test_triangle_across_sheared_boundary_does_not_span():
    # p0, p1 just below the top; q = 2 just above the bottom, whose image above is displaced
    # by shear_shift = 5 to (5, 10.3): a compact triangle. Ignoring the shift (shift = 0) makes
    # the minimum-image steps add up to -Lx around the triangle, a false winding.
    pos = np.array([[4.5, 9.7], [5.5, 9.7], [0.0, 0.3]])
    i, j = np.array([0, 1, 0]), np.array([1, 2, 2])
    label = np.zeros(3, np.int64)
    assert not spans(0, label, pos, i, j, 10.0, 10.0, 5.0)
    assert not spans(0, label, pos, i, j, 10.0, 10.0, 15.0)  # shift taken modulo Lx
    assert spans(0, label, pos, i, j, 10.0, 10.0, 0.0)


def test_only_internal_contacts_count():
    # ring through 4 particles, but particle 3 is in another cluster: no closed loop in 0
    pos = np.array([[0.5, 1.0], [1.5, 1.0], [2.5, 1.0], [3.5, 1.0]])
    label = np.array([0, 0, 0, 1])
    i, j = np.array([0, 1, 2, 3]), np.array([1, 2, 3, 0])
    assert list(spanning(label, pos, i, j, 4.0, 10.0)) == [False, False]
    assert not spans(-1, label, pos, i, j, 4.0, 10.0)
