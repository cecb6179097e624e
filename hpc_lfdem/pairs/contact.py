"""Frictional contact between two overlapping spheres (gap h < 0), as LF-DEM (Contact.cpp):
linear normal spring kn·|h| and tangential spring kt·ξ, with kn and kt the pair's stiffnesses
(the scene's, times (a0 + a1)/2: assembly.stiffness), the history ξ kept per contact and
projected onto the current tangent line, and the Coulomb limit |kt ξ| ≤ μ kn|h| on the spring
forces. The contact's dashpot is in pairs/dashpot.py. d is the unit vector from sphere 0 to
sphere 1; forces are those on sphere 0.

Contact states: 0 none, 1 frictionless (μ = 0), 2 non-sliding, 3 sliding.
"""
from __future__ import annotations

from numba import njit

NONE, FRICTIONLESS, NON_SLIDING, SLIDING = 0, 1, 2, 3


@njit(cache=True)
def spring_forces(a0, a1, dx, dy, h, xi_x, xi_y, kn, kt, f):
    """Spring force and torques from a contact into f (6,) = (F0x, F0y, T0, F1x, F1y, T1).
    Normal: kn·(−h) pushing the spheres apart. Tangential: kt ξ on sphere 0 (ξ is the
    displacement of 1's contact point relative to 0's), −kt ξ on sphere 1; torque arm a·d."""
    fn = -kn * h
    ftx, fty = kt * xi_x, kt * xi_y
    f[0] = -fn * dx + ftx
    f[1] = -fn * dy + fty
    f[3] = fn * dx - ftx
    f[4] = fn * dy - fty
    # torque on 0: (a0 d) × Ft ; on 1: (−a1 d) × (−Ft)
    cross = dx * fty - dy * ftx
    f[2] = a0 * cross
    f[5] = a1 * cross


@njit(cache=True)
def dashpot_resistance(dx, dy, coeff, R):
    """Adds the normal dashpot coeff·((V1 − V0)·d) d (force on 0) to the 6×6 resistance."""
    pxx, pxy, pyy = coeff * dx * dx, coeff * dx * dy, coeff * dy * dy
    for s in range(2):
        for t in range(2):
            sg = 1.0 if s == t else -1.0
            R[3 * s, 3 * t] += sg * pxx
            R[3 * s, 3 * t + 1] += sg * pxy
            R[3 * s + 1, 3 * t] += sg * pxy
            R[3 * s + 1, 3 * t + 1] += sg * pyy


@njit(cache=True)
def tangential_vector(ai, aj, dx, dy, q):
    """q (6,) with q·V = tangential relative velocity of the contact points along t = ẑ × d
    (V = (U_i, Ω_i, U_j, Ω_j)): t·(U_j − U_i) − a_i Ω_i − a_j Ω_j."""
    tx, ty = -dy, dx
    q[0], q[1], q[2] = -tx, -ty, -ai
    q[3], q[4], q[5] = tx, ty, -aj


@njit(cache=True)
def implicit_spring(ai, aj, dx, dy, dyij, coeff, q, R, ge):
    """Backward-Euler tangential spring of a non-sliding contact: the spring force at the end
    of the step, kt (ξ + u_t dt), has a part kt dt u_t linear in the velocities; it enters the
    resistance as coeff q qᵀ (coeff = kt dt) and, for the affine motion at γ̇ = 1
    (u_t∞ = t_x (y_j − y_i) + (a_i + a_j)/2), the strain forcing ge (6,). Explicit springs are
    unstable once dt exceeds twice the contact's rotational relaxation time."""
    tangential_vector(ai, aj, dx, dy, q)
    for a in range(6):
        for b in range(6):
            R[a, b] += coeff * q[a] * q[b]
    ut_inf = -dy * dyij + 0.5 * (ai + aj)
    for a in range(6):
        ge[a] -= coeff * ut_inf * q[a]


@njit(cache=True)
def update_history(a0, a1, dxo, dyo, dx, dy, h, xi, v, affine_dvx, dt, kn, kt, mu,
                   stick_on_reversal):
    """Advance the tangential history xi (2,) by the tangential relative displacement of the
    contact points over dt, taken on the old tangent line (old unit vector dxo, dyo), then
    project it on the new one (dx, dy) and apply the Coulomb limit, as LF-DEM
    (Contact::incrementTangentialDisplacement, calcContactSpringForce). v (6,) are total
    velocities minus the affine ones, ω total; affine_dvx is γ̇ (y1 − y0), the affine x
    velocity of 1 relative to 0. kn, kt: the pair's scaled stiffnesses. Returns the state
    and the tangential relative speed.

    stick_on_reversal (the implicit scheme, for a contact that was sliding): if the history
    now points the other way, the contact stopped within the step. Coulomb friction only
    resists slip, so the reversal came from the explicit force at the limit overshooting;
    the contact sticks where it stopped (its old history, at the limit) and the next,
    implicit, solve decides whether it unloads or slides on."""
    if mu == 0.0:
        xi[0] = 0.0
        xi[1] = 0.0
        return FRICTIONLESS, 0.0
    x0, x1 = xi[0], xi[1]
    # velocity of 1's contact point relative to 0's: V1 − V0 − (a0 ω0 + a1 ω1) ẑ × d
    w = a0 * v[2] + a1 * v[5]
    rvx = v[3] - v[0] + affine_dvx + w * dyo
    rvy = v[4] - v[1] - w * dxo
    rn = rvx * dxo + rvy * dyo
    rvx -= rn * dxo
    rvy -= rn * dyo
    xi[0] += rvx * dt
    xi[1] += rvy * dt
    speed = (rvx * rvx + rvy * rvy) ** 0.5
    state = project(dx, dy, h, xi, kn, kt, mu)
    if stick_on_reversal and xi[0] * x0 + xi[1] * x1 < 0.0:
        xi[0], xi[1] = x0, x1
        project(dx, dy, h, xi, kn, kt, mu)
        return NON_SLIDING, speed
    return state, speed


@njit(cache=True)
def project(dx, dy, h, xi, kn, kt, mu):
    """Project xi onto the tangent line and clip it to the Coulomb cone. Returns the state."""
    if mu == 0.0:
        xi[0] = 0.0
        xi[1] = 0.0
        return FRICTIONLESS
    dn = xi[0] * dx + xi[1] * dy
    xi[0] -= dn * dx
    xi[1] -= dn * dy
    ft = kt * (xi[0] * xi[0] + xi[1] * xi[1]) ** 0.5
    fmax = mu * kn * (-h)
    if ft > fmax:
        s = fmax / ft
        xi[0] *= s
        xi[1] *= s
        return SLIDING
    return NON_SLIDING
