"""Initial configurations: bidisperse, at the target φ, overlaps relaxed, deterministic."""
import numpy as np
import pytest

from hpc_lfdem import box, scene
from hpc_lfdem.packing import random_packing


def _min_gap(pos, rad, lx, ly):
    n = len(pos)
    i, j = np.triu_indices(n, 1)
    d = box.displacement(pos[i], pos[j], lx, ly, 0.0)
    return np.min(np.hypot(d[:, 0], d[:, 1]) - rad[i] - rad[j])


def test_packing_is_relaxed_bidisperse_and_at_phi():
    sc = scene.load(None, ["particles.N=400", "particles.phi=0.78"])
    lx, ly = sc.box_lengths()
    pos, rad = random_packing(400, 1.4, 0.5, lx, ly, seed=3, tol=1e-3)
    # equal area fractions: n_small·1² = n_large·1.4² (to one particle)
    ns, nl = np.sum(rad == 1.0), np.sum(rad == 1.4)
    assert abs(ns - 1.96 * nl) <= 2.0 and ns + nl == 400
    assert np.pi * np.sum(rad**2) / (lx * ly) == pytest.approx(0.78, rel=1e-12)
    assert np.all((pos >= 0) & (pos < [lx, ly]))
    assert _min_gap(pos, rad, lx, ly) > -1e-3      # the relaxation tolerance


def test_packing_is_deterministic_for_a_seed():
    a = random_packing(200, 1.4, 0.5, 30.0, 30.0, seed=5)
    b = random_packing(200, 1.4, 0.5, 30.0, 30.0, seed=5)
    c = random_packing(200, 1.4, 0.5, 30.0, 30.0, seed=6)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])

