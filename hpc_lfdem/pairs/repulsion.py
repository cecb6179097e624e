"""Electrostatic-like repulsion along the line of centres, as LF-DEM (RepulsiveForce.cpp):
F0 · a_i a_j/(a_i + a_j) · exp(−h/λ), held at its contact value F0 a_i a_j/(a_i + a_j) when
the spheres overlap (h < 0). F0 sets the force unit (F0 = 1 unless the scene says otherwise);
at contact two small spheres feel F0/2."""
from __future__ import annotations

import math

from numba import njit

from hpc_lfdem.scene import REPULSION_RANGE


# Truncated at RANGE decay lengths (exp(-10) ≈ 5e-5 of F0). The pair list reaches this far,
# so the force depends on the configuration only, never on which pairs the list holds.
RANGE = REPULSION_RANGE


@njit(cache=True)
def magnitude(ai, aj, h, f0, length):
    """Repulsive force magnitude at surface gap h between spheres of radii ai, aj."""
    if h >= RANGE * length:
        return 0.0
    amp = f0 * ai * aj / (ai + aj)
    if h <= 0.0:
        return amp
    return amp * math.exp(-h / length)
