"""Electrostatic-like repulsion F0 exp(−h/λ) along the line of centres, held at F0 when the
spheres overlap (h < 0). It sets the force unit: F0 = 1 unless the scene says otherwise."""
from __future__ import annotations

import math

from numba import njit

from hpc_lfdem.scene import REPULSION_RANGE


# Truncated at RANGE decay lengths (exp(-10) ≈ 5e-5 of F0). The pair list reaches this far,
# so the force depends on the configuration only, never on which pairs the list holds.
RANGE = REPULSION_RANGE


@njit(cache=True)
def magnitude(h, f0, length):
    """Repulsive force magnitude at surface gap h."""
    if h <= 0.0:
        return f0
    if h >= RANGE * length:
        return 0.0
    return f0 * math.exp(-h / length)
