"""Electrostatic-like repulsion along the line of centres, as LF-DEM (RepulsiveForce.cpp):
F0 · a_i a_j/(a_i + a_j) · exp(−h/λ), held at its contact value F0 a_i a_j/(a_i + a_j) when
the spheres overlap (h < 0), and cut where the reduced gap 2h/(a_i + a_j) reaches LF-DEM's
interaction range (scene.repulsion_reach: the lubrication cutoff). F0 sets the force unit
(F0 = 1 unless the scene says otherwise); at contact two small spheres feel F0/2."""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def magnitude(ai, aj, h, f0, length, reach):
    """Repulsive force magnitude at surface gap h between spheres of radii ai, aj, cut at
    the reduced gap `reach`."""
    if 2.0 * h >= reach * (ai + aj):
        return 0.0
    amp = f0 * ai * aj / (ai + aj)
    if h <= 0.0:
        return amp
    return amp * math.exp(-h / length)
