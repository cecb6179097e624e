"""Pairwise lubrication between two spheres of a monolayer: the leading singular terms of
Jeffrey & Onishi (1984) and Jeffrey (1992) for unequal radii, as used by LF-DEM.

Degrees of freedom per sphere: U_x, U_y, Ω_z. Units: 6πη0 = 1 (force F0, length a, rate
γ̇0 = F0/(6πη0a²)), so a sphere of radius a has Stokes drag a and rotational drag 4a³/3.

Gap: h = r − a0 − a1, reduced gap ξ = 2h/(a0+a1), regularised ξe = max(ξ, 0) + δ; the pair
acts while ξ < ξ_max. Squeeze terms go as 1/ξe (X^A, X^G, X^M); the tangential model adds the
log(1/ξe) terms Y^A, Y^B, Y^C, Y^G, Y^H, Y^M. Subscripts αβ ∈ {0, 1} as in JO; d is the unit
vector from sphere 0 to sphere 1. λ = a1/a0.

Force and torque on the spheres from the fluid: −R·(V − V∞) + γ̇ GE, with V the six velocities,
V∞ the ambient (affine) values at the centres, GE the strain forcing at γ̇ = 1.
"""
from __future__ import annotations

import math

from numba import njit

# Named slots of the coefficient array c (N_SLOTS,) that `coefficients` fills (the dashpot
# fills XA..YC11): squeeze and shear resistance (X^A, Y^A), Y^B of sphere 0 and 1, Y^C (00,
# 01 = 10, 11), the strain forcing's sums (X^G, Y^G, torques Y^H of sphere 0 and 1), the
# strain stresslet's sums (X^M, Y^M) and the rotation stresslet's Y^M of sphere 0 and 1.
(XA, YA, YB0, YB1, YC00, YC01, YC11, XG, YG, YH0, YH1, XM, YM, YMR0, YMR1) = range(15)
N_SLOTS = 18

# --- dimensionless g-functions (JO 1984, Jeffrey 1992); l = λ ---


@njit(cache=True)
def g1_xa(l):
    return 2.0 * l * l / (1.0 + l) ** 3


@njit(cache=True)
def g2_ya(l):
    return (4.0 / 15.0) * l * (2.0 + l + 2.0 * l * l) / (1.0 + l) ** 3


@njit(cache=True)
def g2_yb(l):
    return -(1.0 / 5.0) * l * (4.0 + l) / (1.0 + l) ** 2


@njit(cache=True)
def g2_yc(l):
    return (2.0 / 5.0) * l / (1.0 + l)


@njit(cache=True)
def g4_yc(l):
    return (4.0 / 5.0) * l * l / (1.0 + l) ** 4


@njit(cache=True)
def g1_xg(l):
    return 3.0 * l * l / (1.0 + l) ** 3


@njit(cache=True)
def g2_yg(l):
    return (1.0 / 10.0) * l * (4.0 - l + 7.0 * l * l) / (1.0 + l) ** 3


@njit(cache=True)
def g2_yh(l):
    return (1.0 / 10.0) * l * (2.0 - l) / (1.0 + l) ** 2


@njit(cache=True)
def g5_yh(l):
    return (1.0 / 20.0) * l * l * (1.0 + 7.0 * l) / (1.0 + l) ** 2


@njit(cache=True)
def g1_xm(l):
    return (6.0 / 5.0) * l * l / (1.0 + l) ** 3


@njit(cache=True)
def g4_xm(l):
    return (6.0 / 5.0) * l * l * l / (1.0 + l) ** 3


@njit(cache=True)
def g2_ym(l):
    return (6.0 / 25.0) * l * (1.0 - l + 4.0 * l * l) / (1.0 + l) ** 3


@njit(cache=True)
def g5_ym(l):
    return (3.0 / 50.0) * l * l * (7.0 - 10.0 * l + 7.0 * l * l) / (1.0 + l) ** 3


@njit(cache=True)
def regularised_gap(a0, a1, h, delta):
    """ξe = max(2h/(a0+a1), 0) + δ."""
    return max(2.0 * h / (a0 + a1), 0.0) + delta


@njit(cache=True)
def tangential_resistance(a0, a1, lam, inv, factor, c):
    """The tangential resistance slots YA, YB0, YB1, YC00, YC01, YC11 of c: Jeffrey & Onishi's
    Y^A, Y^B and Y^C functions times `factor` (λ = a1/a0 = lam, 1/λ = inv). Lubrication takes
    factor = log(1/ξe), the contact dashpot log(1/δ)."""
    ro = a0 + a1
    c[YA] = a0 * g2_ya(lam) * factor
    c[YB0] = (2.0 / 3.0) * a0 * a0 * g2_yb(lam) * factor
    c[YB1] = (2.0 / 3.0) * a1 * a1 * g2_yb(inv) * factor
    c[YC00] = (4.0 / 3.0) * a0**3 * g2_yc(lam) * factor
    c[YC01] = ro**3 / 6.0 * g4_yc(lam) * factor
    c[YC11] = (4.0 / 3.0) * a1**3 * g2_yc(inv) * factor


@njit(cache=True)
def coefficients(a0, a1, h, tangential, delta, c):
    """Dimensional resistance functions of the pair into c (N_SLOTS,), by slot:
    XA X^A (X00 = X11 = −X01 = −X10), YA Y^A (same pattern), YB0 = Y^B_00 = −Y^B_01,
    YB1 = Y^B_10 = −Y^B_11, YC00, YC01 = YC10, YC11, XG X^G_00 + X^G_10 (= −(X^G_01 +
    X^G_11)), YG Y^G_00 + Y^G_10 (likewise), YH0 Y^H_00 + Y^H_10, YH1 Y^H_01 + Y^H_11,
    XM Σ X^M_αβ, YM Σ Y^M_αβ, YMR0 Y^M_00 + Y^M_10, YMR1 Y^M_01 + Y^M_11; the rest zero."""
    lam = a1 / a0
    inv = 1.0 / lam
    xi = regularised_gap(a0, a1, h, delta)
    q = 1.0 / xi
    c[:] = 0.0
    c[XA] = a0 * g1_xa(lam) * q
    c[XG] = (2.0 / 3.0) * (a0 * a0 * g1_xg(lam) + a1 * a1 * g1_xg(inv)) * q
    c[XM] = (10.0 / 9.0) * (a0**3 * g1_xm(lam) + 2.0 * a0**3 * g4_xm(lam)
                            + a1**3 * g1_xm(inv)) * q
    if tangential:
        lg = math.log(q)
        tangential_resistance(a0, a1, lam, inv, lg, c)
        c[YG] = (2.0 / 3.0) * (a0 * a0 * g2_yg(lam) + a1 * a1 * g2_yg(inv)) * lg
        c[YH0] = (4.0 / 3.0) * (a0**3 * g2_yh(lam) + a1**3 * g5_yh(inv)) * lg
        c[YH1] = (4.0 / 3.0) * (a0**3 * g5_yh(lam) + a1**3 * g2_yh(inv)) * lg
        c[YM] = (10.0 / 9.0) * (a0**3 * g2_ym(lam) + 2.0 * a0**3 * g5_ym(lam)
                                + a1**3 * g2_ym(inv)) * lg
        # the rotation stresslet takes Y^M (LF-DEM's addGUStresslet), the torque from the
        # strain Y^H (slots 9, 10); the two agree for equal spheres
        c[YMR0] = (10.0 / 9.0) * a0**3 * (g2_ym(lam) + g5_ym(lam)) * lg
        c[YMR1] = (10.0 / 9.0) * (a0**3 * g5_ym(lam) + a1**3 * g2_ym(inv)) * lg


@njit(cache=True)
def resistance(dx, dy, c, R):
    """Symmetric 6×6 lubrication resistance R of the pair (force on the fluid = R·V), from the
    coefficients c of `coefficients`, for V = (U0x, U0y, Ω0, U1x, U1y, Ω1)."""
    xa, ya, b0, b1 = c[XA], c[YA], c[YB0], c[YB1]
    pxx = xa * dx * dx + ya * (1.0 - dx * dx)
    pxy = (xa - ya) * dx * dy
    pyy = xa * dy * dy + ya * (1.0 - dy * dy)
    ex, ey = dy, -dx            # d × ẑ: force from Ω, torque from U
    for s in range(2):
        for t in range(2):
            sg = 1.0 if s == t else -1.0
            R[3 * s, 3 * t] = sg * pxx
            R[3 * s, 3 * t + 1] = sg * pxy
            R[3 * s + 1, 3 * t] = sg * pxy
            R[3 * s + 1, 3 * t + 1] = sg * pyy
    # R[F_α, Ω_β] = Y^B_βα e, R[L_α, U_β] = Y^B_αβ e
    yb = ((b0, -b0), (b1, -b1))   # yb[α][β] = Y^B_αβ
    for a in range(2):
        for b in range(2):
            R[3 * a, 3 * b + 2] = yb[b][a] * ex
            R[3 * a + 1, 3 * b + 2] = yb[b][a] * ey
            R[3 * a + 2, 3 * b] = yb[a][b] * ex
            R[3 * a + 2, 3 * b + 1] = yb[a][b] * ey
    R[2, 2] = c[YC00]
    R[2, 5] = c[YC01]
    R[5, 2] = c[YC01]
    R[5, 5] = c[YC11]


@njit(cache=True)
def strain_forcing(dx, dy, c, ge):
    """Force and torque on each sphere from the ambient strain at γ̇ = 1 (E = (e_x e_y +
    e_y e_x)/2): ge (6,) = (F0x, F0y, T0, F1x, F1y, T1)."""
    nen = dx * dy
    x0 = c[XG] - 2.0 * c[YG]
    ge[0] = x0 * nen * dx + c[YG] * dy
    ge[1] = x0 * nen * dy + c[YG] * dx
    ge[3] = -ge[0]
    ge[4] = -ge[1]
    w = dx * dx - dy * dy
    ge[2] = c[YH0] * w
    ge[5] = c[YH1] * w


@njit(cache=True)
def stresslet(dx, dy, c, v, shear_rate, s):
    """Adds to s (3,) = (S_xx, S_xy, S_yy) the pair's lubrication stresslet S0 + S1 for the
    non-affine velocities v (6,) and the ambient strain at `shear_rate` (the M:E term).
    Trace terms are kept (not made traceless), as in LF-DEM."""
    dv0 = dx * v[0] + dy * v[1]
    dv1 = dx * v[3] + dy * v[4]
    xg = c[XG] * (dv0 - dv1)                     # X^G sums: (X00+X10) dv0 + (X01+X11) dv1
    s[0] -= xg * dx * dx
    s[1] -= xg * dx * dy
    s[2] -= xg * dy * dy
    yg = c[YG]
    for k in range(2):
        vx, vy = v[3 * k], v[3 * k + 1]
        dvk = dx * vx + dy * vy
        sg = yg if k == 0 else -yg
        s[0] -= sg * (2.0 * dx * vx - 2.0 * dx * dx * dvk)
        s[1] -= sg * (dx * vy + dy * vx - 2.0 * dx * dy * dvk)
        s[2] -= sg * (2.0 * dy * vy - 2.0 * dy * dy * dvk)
    wxx, wxy = -2.0 * dx * dy, dx * dx - dy * dy
    om = c[YMR0] * v[2] + c[YMR1] * v[5]
    s[0] -= om * wxx
    s[1] -= om * wxy
    s[2] += om * wxx
    nen = dx * dy
    xm = 1.5 * c[XM] * nen * shear_rate
    ym = 0.5 * c[YM] * shear_rate
    s[0] += xm * dx * dx + ym * (2.0 * nen - 4.0 * dx * dx * nen)
    s[1] += xm * dx * dy + ym * (1.0 - 4.0 * nen * nen)
    s[2] += xm * dy * dy + ym * (2.0 * nen - 4.0 * dy * dy * nen)

