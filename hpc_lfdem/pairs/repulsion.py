"""Electrostatic-like repulsion F0 exp(−h/λ) along the line of centres, held at F0 when the
spheres overlap (h < 0). It sets the force unit: F0 = 1 unless the scene says otherwise."""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def magnitude(h, f0, length):
    """Repulsive force magnitude at surface gap h."""
    if h <= 0.0:
        return f0
    return f0 * math.exp(-h / length)
