"""LF-DEM's contact dashpot (ContactDashpot.cpp): for a pair in contact (h ≤ 0) lubrication is
off and this resistance takes its place. It has the pattern of the lubrication resistance
(Jeffrey & Onishi's A, B and C functions) with the squeeze factor 1/ξ replaced by 4 kn τ
(τ the contact relaxation time) and the tangential factor log(1/ξ) by log(1/δ), the value the
tangential lubrication reaches at contact. It has no strain terms (G, H, M): its force from
the ambient flow is the same resistance applied to the affine velocities, with the torques of
that force taken at the contact point (LF-DEM's getRFU_Uinf), and its stress is r ⊗ F (the
"xF" stress of the contact, not a stresslet).
"""
from __future__ import annotations

from numba import njit

from hpc_lfdem.pairs.lubrication import XA, YA, YB0, YB1, g1_xa, tangential_resistance


@njit(cache=True)
def coefficients(a0, a1, normal, tangential, c):
    """Dashpot coefficients into c, in the slots of `lubrication.coefficients` (XA, YA, YB0,
    YB1, YC00, YC01, YC11; the strain slots stay zero). normal = 4 kn τ,
    tangential = log(1/δ) (0: no tangential dashpot)."""
    lam = a1 / a0
    inv = 1.0 / lam
    c[:] = 0.0
    c[XA] = a0 * g1_xa(lam) * normal
    if tangential > 0.0:
        tangential_resistance(a0, a1, lam, inv, tangential, c)


@njit(cache=True)
def affine_force(dx, dy, dyij, c, out):
    """Force of the dashpot on sphere 0 when both spheres move with the ambient flow at γ̇ = 1
    (U∞ = y e_x, Ω∞ = −1/2): out (2,) = X^A (d·ΔU) d + Y^A (ΔU − (d·ΔU) d) − (Y^B_00 + Y^B_10)
    Ω∞ e, with ΔU = U∞_1 − U∞_0 = (y_1 − y_0) e_x and e = d × ẑ (the sign pattern of
    `lubrication.resistance`). Sphere 1 feels −out."""
    dn = dx * dyij
    tx = dyij - dn * dx
    ty = -dn * dy
    wb = 0.5 * (c[YB0] + c[YB1])        # −(Y^B_00 + Y^B_10) Ω∞ with Ω∞ = −1/2
    out[0] = c[XA] * dn * dx + c[YA] * tx + wb * dy
    out[1] = c[XA] * dn * dy + c[YA] * ty - wb * dx


@njit(cache=True)
def strain_forcing(a0, a1, dx, dy, dyij, c, ge, f):
    """Adds the dashpot's force and torques from the ambient flow at γ̇ = 1 into ge (6,):
    the force of `affine_force` on 0, its opposite on 1, torques a_α (d × F_0)_z on both
    (the force taken at the contact point, as LF-DEM). f (2,) is scratch."""
    affine_force(dx, dy, dyij, c, f)
    cross = dx * f[1] - dy * f[0]
    ge[0] += f[0]
    ge[1] += f[1]
    ge[3] -= f[0]
    ge[4] -= f[1]
    if c[YA] != 0.0:
        ge[2] += a0 * cross
        ge[5] += a1 * cross
