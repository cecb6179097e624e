"""The scene's physics as the flat parameter array the numba pair loops take."""
from __future__ import annotations

import numpy as np

from hpc_lfdem.scene import Scene


def pair_params(scene: Scene) -> np.ndarray:
    """[lub_on, tangential, δ, ξ_max, contact_on, kn, kt, μ, dashpot coefficient, rep_on, F0, λ].
    Absent blocks are switched off (their terms are never evaluated)."""
    p = np.zeros(12)
    lub, con, rep = scene.lubrication, scene.contact, scene.repulsion
    if lub is not None:
        p[0:4] = 1.0, float(lub.model == "tangential"), lub.delta, lub.cutoff
    if con is not None:
        kt = con.kt if con.kt > 0 else 0.5 * con.kn
        p[4:9] = 1.0, con.kn, kt, con.mu, con.kn * con.relaxation_time
    if rep is not None:
        p[9:12] = 1.0, rep.F0, rep.length
    return p
