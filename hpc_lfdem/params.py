"""The scene's physics as one named tuple of floats, the form the numba pair loops take
(numba passes a NamedTuple by value and reads its fields by name)."""
from __future__ import annotations

from typing import NamedTuple

from hpc_lfdem.scene import Scene, repulsion_reach


class PairParams(NamedTuple):
    """Pair-term parameters. A term whose block the scene leaves out has its switch at 0 and
    is never evaluated. Units: F0, a, 1/γ̇0 (docs/physics.md)."""
    lubrication: float = 0.0   # 1: lubrication on
    tangential: float = 0.0    # 1: the log(1/ξ) tangential terms too
    delta: float = 0.0         # gap regularisation δ
    cutoff: float = 0.0        # ξ_max
    contact: float = 0.0       # 1: contact springs and dashpot on
    kn: float = 0.0            # normal stiffness; the spring is kn (a_i + a_j)/2 per unit overlap
    kt: float = 0.0            # tangential stiffness, scaled the same way
    mu: float = 0.0            # Coulomb coefficient (static = dynamic)
    dash_normal: float = 0.0   # normal dashpot factor 4 kn τ (LF-DEM ContactDashpot), replaces 1/ξ
    dash_tangential: float = 0.0   # tangential dashpot factor log(1/δ), replaces log(1/ξ)
    repulsion: float = 0.0     # 1: repulsion on
    f0: float = 0.0            # repulsion amplitude (times a_i a_j/(a_i + a_j))
    length: float = 0.0        # repulsion decay length λ
    reach: float = 0.0         # reduced gap 2h/(a_i + a_j) where the repulsion is cut
    implicit: float = 0.0      # 1: the stabilised scheme (run.scheme = "implicit")


def pair_params(scene: Scene) -> PairParams:
    """The parameters of `scene`'s pair terms."""
    import math
    p = {}
    lub, con, rep = scene.lubrication, scene.contact, scene.repulsion
    if lub is not None:
        p.update(lubrication=1.0, tangential=float(lub.model == "tangential"), delta=lub.delta,
                 cutoff=lub.cutoff)
    if con is not None:
        kt = con.kt if con.kt > 0 else 0.5 * con.kn
        # LF-DEM takes the contact's tangential dashpot from the lubrication functions at
        # the regularised gap, log(1/δ); without lubrication there is none (frictionless
        # contacts then only damp normally)
        tang = math.log(1.0 / lub.delta) if lub is not None and lub.delta < 1.0 else 0.0
        if lub is not None and lub.model != "tangential" and con.mu == 0.0:
            tang = 0.0
        # τ = 0 with lubrication: LF-DEM keeps the lubrication's own 1/δ in contact
        normal = 4.0 * con.kn * con.relaxation_time
        if normal == 0.0 and lub is not None:
            normal = 1.0 / lub.delta
        p.update(contact=1.0, kn=con.kn, kt=kt, mu=con.mu, dash_normal=normal,
                 dash_tangential=tang)
    if rep is not None:
        p.update(repulsion=1.0, f0=rep.F0, length=rep.length, reach=repulsion_reach(scene))
    p["implicit"] = float(scene.run.scheme == "implicit")
    return PairParams(**p)
