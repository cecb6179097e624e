"""Loops over the pair list (numba): resistance blocks, right-hand sides, stresses and contact
histories. One pass per step fills everything the solve needs; the split follows LF-DEM:
rate-proportional terms (lubrication, dashpot, strain forcing at γ̇ = 1) and rate-independent
ones (contact springs, repulsion).

Conventions: pair p = (i, j), d the unit vector from i to j, r the centre distance, h = r − a_i
− a_j. Velocities v are non-affine (U − γ̇ y e_x, Ω − Ω∞ with Ω∞ = −γ̇/2). Forces are on the
particles. Stress sums are Σ over pairs of (S_xx, S_xy, S_yy): stresslets for lubrication,
−r (d ⊗ F_j)_sym for forces (F_j the force on j), so repulsion gives a positive pressure.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from hpc_lfdem.pairs import contact, dashpot, lubrication, repulsion

N_COEF = lubrication.N_SLOTS


@njit(cache=True)
def _geometry(pos, radius, i, j):
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    r = (dx * dx + dy * dy) ** 0.5
    return dx / r, dy / r, r, r - radius[i] - radius[j]


@njit(cache=True)
def pair_terms(pos, radius, pi, pj, slots, P, xi, state, dt, blocks, f_rp, f_c, f_r, coef, fn,
               active):
    """Fill, for every pair: its resistance into `blocks` (unique 3×3 blocks, via slots (m, 4):
    ii, ij, ji, jj), the strain forcing at γ̇ = 1 (lubrication, or the dashpot's affine force)
    into f_rp (n, 3), the contact springs into f_c and the repulsion into f_r (n, 3), the
    lubrication (or, in contact, dashpot) coefficients into coef (m, 18), the normal spring +
    repulsion magnitude into fn (m,), and active (m,): 1 for contacts, 2 for contacts whose
    tangential spring is implicit.

    A pair in contact (h < 0, with a [contact] block) has no lubrication: LF-DEM's contact
    dashpot takes its place (pairs/dashpot.py). Explicit scheme (P.implicit = 0, LF-DEM): the
    springs and the repulsion are those of the current positions and histories, and dt does
    not enter. Implicit scheme and dt > 0: they are taken at the end of a step of that length
    (backward Euler): their parts linear in the velocities enter the resistance, kt dt on the
    tangential relative velocity of stuck contacts, kn dt on the normal one of contacts and
    |dF/dh| dt = F dt / λ on that of repelling pairs, like dashpots. P: `params.PairParams`.

    A pair whose slots are −1 has no blocks (`matrix_pairs`); returns how many such pairs had
    a non-zero resistance (0 unless the skin criterion failed)."""
    implicit = P.implicit > 0 and dt > 0.0
    missing = 0
    q = np.zeros(6)
    R = np.zeros((6, 6))
    ge = np.zeros(6)
    f = np.zeros(6)
    fr_ = np.zeros(6)
    c = np.zeros(N_COEF)
    scratch = np.zeros(2)
    for p in range(len(pi)):
        i, j = pi[p], pj[p]
        dx, dy, r, h = _geometry(pos, radius, i, j)
        R[:, :] = 0.0
        ge[:] = 0.0
        f[:] = 0.0
        fr_[:] = 0.0
        c[:] = 0.0
        ai, aj = radius[i], radius[j]
        dyij = pos[j, 1] - pos[i, 1]
        touching = h < 0.0 and P.contact > 0
        active[p] = 1 if touching else 0
        fn[p] = 0.0
        if touching:
            dashpot.coefficients(ai, aj, P.dash_normal, P.dash_tangential, c)
            lubrication.resistance(dx, dy, c, R)
            dashpot.strain_forcing(ai, aj, dx, dy, dyij, c, ge, scratch)
            kn, kt = stiffness(ai, aj, P)
            xt, yt = _history(xi, p, P)
            contact.spring_forces(ai, aj, dx, dy, h, xt, yt, kn, kt, f)
            fn[p] = -kn * h
            if implicit:
                _normal_damper(dx, dy, dyij, kn * dt, R, ge)
                if P.mu > 0.0 and state[p] != contact.SLIDING:
                    contact.implicit_spring(ai, aj, dx, dy, dyij, kt * dt, q, R, ge)
                    active[p] = 2
        elif P.lubrication > 0 and 2.0 * h / (ai + aj) < P.cutoff:
            lubrication.coefficients(ai, aj, h, P.tangential > 0, P.delta, c)
            lubrication.resistance(dx, dy, c, R)
            lubrication.strain_forcing(dx, dy, c, ge)
        coef[p, :] = c
        if P.repulsion > 0:
            fr = repulsion.magnitude(ai, aj, h, P.f0, P.length, P.reach)
            fn[p] += fr
            fr_[0] = -fr * dx
            fr_[1] = -fr * dy
            fr_[3] = fr * dx
            fr_[4] = fr * dy
            if implicit and 0.0 < h and 2.0 * h < P.reach * (ai + aj):
                _normal_damper(dx, dy, dyij, dt * fr / P.length, R, ge)
        for k in range(3):
            f_rp[i, k] += ge[k]
            f_rp[j, k] += ge[3 + k]
            f_c[i, k] += f[k]
            f_c[j, k] += f[3 + k]
            f_r[i, k] += fr_[k]
            f_r[j, k] += fr_[3 + k]
        s_ii, s_ij, s_ji, s_jj = slots[p, 0], slots[p, 1], slots[p, 2], slots[p, 3]
        if s_ii < 0:              # a pair without blocks (matrix_pairs): R must be zero
            nonzero = False
            for a in range(6):
                for b in range(6):
                    nonzero = nonzero or R[a, b] != 0.0
            missing += nonzero
            continue
        for a in range(3):
            for b in range(3):
                blocks[s_ii, a, b] += R[a, b]
                blocks[s_ij, a, b] += R[a, 3 + b]
                blocks[s_ji, a, b] += R[3 + a, b]
                blocks[s_jj, a, b] += R[3 + a, 3 + b]
    return missing


def matrix_pairs(P, h: np.ndarray, skin: float) -> np.ndarray:
    """Which pairs of a new pair list can put a term into the resistance matrix before the
    next rebuild, given their gaps h at this one (bool, per pair). Lubrication acts out to the
    list's reach, and so does the implicit scheme's repulsion damper: every pair. Otherwise
    only contacts do (dashpot, implicit springs), and a pair whose gap is at least the skin
    cannot touch before the next rebuild (the criterion that keeps the list itself valid,
    Simulation._maybe_rebuild). The explicit repulsion is a right-hand side only: a scene
    without lubrication gets no blocks for its repelling pairs."""
    if P.lubrication > 0 or (P.implicit > 0 and P.repulsion > 0):
        return np.ones(len(h), bool)
    if P.contact > 0:
        return h < skin
    return np.zeros(len(h), bool)


@njit(cache=True)
def _history(xi, p, P):
    """Pair p's tangential history (x, y); (0, 0) without friction, where xi has no columns."""
    if P.mu > 0.0:
        return xi[p, 0], xi[p, 1]
    return 0.0, 0.0


@njit(cache=True)
def stiffness(ai, aj, P):
    """The pair's spring constants: kn and kt scaled by (a_i + a_j)/2, as LF-DEM
    (Contact::setSpringConstants: kn (a_i + a_j)²/4 times the reduced gap 2h/(a_i + a_j))."""
    s = 0.5 * (ai + aj)
    return P.kn * s, P.kt * s


@njit(cache=True)
def _normal_damper(dx, dy, dyij, c, R, ge):
    """A normal dashpot of coefficient c: into the resistance R (6, 6), and the force of the
    affine relative velocity γ̇ (y_j − y_i) e_x at γ̇ = 1 into the strain forcing ge (6,)."""
    contact.dashpot_resistance(dx, dy, c, R)
    fa = c * dx * dyij
    ge[0] += fa * dx
    ge[1] += fa * dy
    ge[3] -= fa * dx
    ge[4] -= fa * dy


@njit(cache=True)
def drag_blocks(radius, n_owned, diag_slots, blocks):
    """One-body Stokes drag: a (translation) and 4a³/3 (rotation), in 6πη0 units."""
    for i in range(n_owned):
        s = diag_slots[i]
        a = radius[i]
        blocks[s, 0, 0] += a
        blocks[s, 1, 1] += a
        blocks[s, 2, 2] += 4.0 / 3.0 * a * a * a


@njit(cache=True)
def pair_stress(pos, radius, pi, pj, P, xi, coef, active, dt, v, shear_rate, with_strain,
                forces, out):
    """Stress sums of the pairs for non-affine velocities v (n, 3) at `shear_rate`:
    out[0] lubrication stresslets (with the M:E term if with_strain), out[1] the dashpots'
    r ⊗ F (F from v and, at shear_rate, the affine motion) and the implicit parts of the
    springs, kn dt u_n normal and kt dt u_t tangential, out[2] contact springs at the current
    ξ (if forces == 1), out[3] repulsion (its force if forces == 2, its implicit part
    F dt/λ u_n always); each (xx, xy, yy). dt enters only under the implicit scheme."""
    implicit = P.implicit > 0 and dt > 0.0
    vp = np.zeros(6)
    s = np.zeros(3)
    f = np.zeros(6)
    q = np.zeros(6)
    R = np.zeros((6, 6))
    fa = np.zeros(2)
    for p in range(len(pi)):
        i, j = pi[p], pj[p]
        dx, dy, r, h = _geometry(pos, radius, i, j)
        ai, aj = radius[i], radius[j]
        for k in range(3):
            vp[k] = v[i, k]
            vp[3 + k] = v[j, k]
        dyij = pos[j, 1] - pos[i, 1]
        # relative normal velocity, affine part at shear_rate included
        rel = (vp[3] - vp[0] + shear_rate * dyij) * dx + (vp[4] - vp[1]) * dy
        if active[p] >= 1:
            # the dashpot's force on i, −R v (its force rows) plus that of the affine motion
            lubrication.resistance(dx, dy, coef[p], R)
            fix, fiy = 0.0, 0.0
            for k in range(6):
                fix -= R[0, k] * vp[k]
                fiy -= R[1, k] * vp[k]
            if with_strain:
                dashpot.affine_force(dx, dy, dyij, coef[p], fa)
                fix += shear_rate * fa[0]
                fiy += shear_rate * fa[1]
            _dipole(r, dx, dy, -fix, -fiy, out, 1)
            kn, kt = stiffness(ai, aj, P)
            if implicit:
                fj = -kn * dt * rel          # implicit normal spring part, force on j
                _dipole(r, dx, dy, fj * dx, fj * dy, out, 1)
            if active[p] == 2:
                # implicit tangential spring part on j: −kt dt u_t t, u_t with the affine motion
                contact.tangential_vector(ai, aj, dx, dy, q)
                ut = shear_rate * (-dy * dyij + 0.5 * (ai + aj))
                for k in range(6):
                    ut += q[k] * vp[k]
                _dipole(r, dx, dy, kt * dt * ut * dy, -kt * dt * ut * dx, out, 1)
            if forces == 1:
                xt, yt = _history(xi, p, P)
                contact.spring_forces(ai, aj, dx, dy, h, xt, yt, kn, kt, f)
                _dipole(r, dx, dy, f[3], f[4], out, 2)
        elif coef[p, lubrication.XA] != 0.0:
            s[:] = 0.0
            lubrication.stresslet(dx, dy, coef[p], vp, shear_rate if with_strain else 0.0, s)
            for k in range(3):
                out[0, k] += s[k]
        if P.repulsion > 0:
            fr = repulsion.magnitude(ai, aj, h, P.f0, P.length, P.reach)
            if forces == 2:
                _dipole(r, dx, dy, fr * dx, fr * dy, out, 3)
            if implicit and 0.0 < h and 2.0 * h < P.reach * (ai + aj):
                fj = -(dt * fr / P.length) * rel        # implicit part, force on j
                _dipole(r, dx, dy, fj * dx, fj * dy, out, 3)


@njit(cache=True)
def _dipole(r, dx, dy, fjx, fjy, out, row):
    out[row, 0] -= r * dx * fjx
    out[row, 1] -= 0.5 * r * (dx * fjy + dy * fjx)
    out[row, 2] -= r * dy * fjy


@njit(cache=True)
def advance_histories(pos_new, radius, pi, pj, P, xi, state, slip_last, v, omega_inf,
                      shear_rate, pos_old, dt):
    """Contact histories after a step, as LF-DEM's Interaction::updateState: for a pair in
    contact before the step, ξ += (tangential relative velocity of the contact points at the
    old geometry, with v) dt; then, at the new positions, pairs not in contact get ξ = 0 and
    state 0, a contact that formed in the step starts with ξ = 0, non-sliding
    (Contact::activate), and every other ξ is projected on the new tangent line and clipped
    to the Coulomb limit. v: non-affine velocities at the old positions.

    Returns the largest tangential slip speed of the contacts after the step, as LF-DEM's
    next time step sees it (System::updateInteractions, max_sliding_velocity): a kept
    contact's slip of this step, and for a contact formed in the step the slip its pair's
    contact had when it last was one (slip_last, kept per pair while the pair stays within
    LF-DEM's interaction range, the reduced gap P.cutoff; LF-DEM never resets it).
    Frictionless (μ = 0): xi has no columns and is not touched; slips stay 0."""
    vp = np.zeros(6)
    slip = 0.0
    friction = P.mu > 0.0          # else xi has no columns (Simulation.history_width)
    stick_on_reversal = P.implicit > 0
    reach = P.cutoff if P.lubrication > 0 else 0.5     # scene.DEFAULT_REACH
    for p in range(len(pi)):
        i, j = pi[p], pj[p]
        dx, dy, r, h = _geometry(pos_new, radius, i, j)
        was = state[p]
        new_state, u = contact.NONE, 0.0
        if was != contact.NONE and P.contact > 0 and not friction:
            new_state = contact.FRICTIONLESS    # no history to advance, no slip to keep
        elif was != contact.NONE and P.contact > 0:    # its slip of this step, as LF-DEM
            for k in range(2):
                vp[k] = v[i, k]
                vp[3 + k] = v[j, k]
            vp[2] = v[i, 2] + omega_inf
            vp[5] = v[j, 2] + omega_inf
            dxo, dyo, ro, ho = _geometry(pos_old, radius, i, j)
            dvx = shear_rate * (pos_old[j, 1] - pos_old[i, 1])
            kn, kt = stiffness(radius[i], radius[j], P)
            new_state, u = contact.update_history(radius[i], radius[j], dxo, dyo, dx, dy, h,
                                                  xi[p], vp, dvx, dt, kn, kt, P.mu,
                                                  stick_on_reversal and was == contact.SLIDING)
            slip_last[p] = u
        if P.contact == 0 or h >= 0.0:
            if friction:
                xi[p, 0] = 0.0
                xi[p, 1] = 0.0
            state[p] = contact.NONE
            if 2.0 * h > reach * (radius[i] + radius[j]):
                slip_last[p] = 0.0        # LF-DEM drops the pair's object, and its memory
            continue
        if was == contact.NONE:               # the contact formed during this step
            if friction:
                xi[p, 0] = 0.0
                xi[p, 1] = 0.0
            state[p] = contact.NON_SLIDING if friction else contact.FRICTIONLESS
            slip = max(slip, slip_last[p])
            continue
        state[p] = new_state
        slip = max(slip, slip_last[p])
    return slip


@njit(cache=True)
def initial_contacts(pos, radius, pi, pj, P, state):
    """Mark the overlapping pairs (h < 0) that have no state yet as contacts: non-sliding
    (frictionless if μ = 0), with the zero history they already have."""
    for p in range(len(pi)):
        dx, dy, r, h = _geometry(pos, radius, pi[p], pj[p])
        if h < 0.0 and state[p] == contact.NONE:
            state[p] = contact.NON_SLIDING if P.mu > 0.0 else contact.FRICTIONLESS


@njit(cache=True)
def max_sliding_speed(pos, radius, pi, pj, state, v, omega_inf, shear_rate, every=False):
    """Largest tangential relative speed of the contact points over sliding contacts (the
    implicit scheme's time-step rule), or over every contact (state > 0) if `every`."""
    out = 0.0
    for p in range(len(pi)):
        if state[p] != contact.SLIDING and not (every and state[p] > 0):
            continue
        i, j = pi[p], pj[p]
        dx, dy, r, h = _geometry(pos, radius, i, j)
        w = radius[i] * (v[i, 2] + omega_inf) + radius[j] * (v[j, 2] + omega_inf)
        rvx = v[j, 0] - v[i, 0] + shear_rate * (pos[j, 1] - pos[i, 1]) + w * dy
        rvy = v[j, 1] - v[i, 1] - w * dx
        t = abs(-dy * rvx + dx * rvy)
        out = max(out, t)
    return out


@njit(cache=True)
def _trial(pos, radius, i, j, xi_p, v, shear_rate, dt, q):
    """The end-of-step tangential history ξ_t + u_t dt of the contact (i, j) along t = ẑ × d,
    u_t from the non-affine velocities v at shear_rate (affine part included), and h; q gets
    its tangential vector."""
    dx, dy, r, h = _geometry(pos, radius, i, j)
    contact.tangential_vector(radius[i], radius[j], dx, dy, q)
    ut = shear_rate * (-dy * (pos[j, 1] - pos[i, 1]) + 0.5 * (radius[i] + radius[j]))
    for k in range(3):
        ut += q[k] * v[i, k] + q[3 + k] * v[j, k]
    return xi_p[0] * (-dy) + xi_p[1] * dx + ut * dt, h


@njit(cache=True)
def coulomb_excess(pos, radius, pi, pj, P, xi, active, v, shear_rate, dt, sign):
    """For the contacts whose tangential spring is implicit (active == 2): sign[p] = ±1 (the
    sign of the trial) where the end-of-step spring kt (ξ_t + u_t dt) exceeds μ kn (−h), the
    limit of the explicit sliding force; 0 elsewhere. Returns how many exceed."""
    # the pair's stiffness scale (a_i + a_j)/2 multiplies both sides: it drops out
    kn, kt, mu = P.kn, P.kt, P.mu
    q = np.zeros(6)
    count = 0
    for p in range(len(pi)):
        sign[p] = 0
        if active[p] != 2:
            continue
        trial, h = _trial(pos, radius, pi[p], pj[p], xi[p], v, shear_rate, dt, q)
        if kt * abs(trial) > mu * kn * (-h) * (1.0 + 1e-12):
            sign[p] = 1 if trial > 0.0 else -1
            count += 1
    return count


@njit(cache=True)
def limit_verdicts(pos, radius, pi, pj, P, xi, pairs, sign, v, shear_rate, dt, verdict):
    """For contacts made sliding at the limit in the direction sign, with the velocities v of
    the corrected solution: verdict 0 if the trial from the step's starting histories xi still
    exceeds the limit that way (consistent), 1 if it lies within the limit (the contact
    sticks), 2 if it exceeds it the other way (it slides the other way)."""
    kn, kt, mu = P.kn, P.kt, P.mu      # the stiffness scale drops out, as above
    q = np.zeros(6)
    for k in range(len(pairs)):
        p = pairs[k]
        trial, h = _trial(pos, radius, pi[p], pj[p], xi[p], v, shear_rate, dt, q)
        limit = mu * kn * (-h)
        if kt * trial * sign[k] >= limit:
            verdict[k] = 0
        elif kt * trial * sign[k] < -limit * (1.0 + 1e-12):
            verdict[k] = 2
        else:
            verdict[k] = 1


@njit(cache=True)
def slide_at_limit(pos, radius, pi, pj, P, dt, pairs, sign, xi_start, xi, active, q,
                   beta):
    """Make the implicit contacts `pairs` slide at the Coulomb limit in the directions `sign`:
    xi set to the limit (xi_start: the step's starting histories), active to 1 (explicit);
    q (m, 6) their tangential vectors times √s (s = (a_i + a_j)/2, the stiffness scale, so
    that the matrix loses kt dt q qᵀ with the scene's kt for each), beta (m, k) the
    coefficients of q in the change of the right-hand sides (0, rate-proportional: the
    implicit spring's affine forcing removed; 1, contact: the spring −kt ξ_t replaced by
    −s μ kn (−h); further columns unchanged)."""
    ct = P.kt * dt
    qq = np.zeros(6)
    for k in range(len(pairs)):
        p = pairs[k]
        i, j = pi[p], pj[p]
        dx, dy, r, h = _geometry(pos, radius, i, j)
        root = (0.5 * (radius[i] + radius[j])) ** 0.5
        contact.tangential_vector(radius[i], radius[j], dx, dy, qq)
        for a in range(6):
            q[k, a] = root * qq[a]
        ut_inf = -dy * (pos[j, 1] - pos[i, 1]) + 0.5 * (radius[i] + radius[j])
        xt = xi_start[p, 0] * (-dy) + xi_start[p, 1] * dx
        limit = P.mu * P.kn * (-h)
        beta[k, :] = 0.0
        beta[k, 0] = root * ct * ut_inf
        beta[k, 1] = root * (P.kt * xt - sign[k] * limit)
        xi[p, 0] = sign[k] * limit / P.kt * (-dy)
        xi[p, 1] = sign[k] * limit / P.kt * dx
        active[p] = 1


@njit(cache=True)
def pair_forces(pos, radius, pi, pj, P, xi, coef, active, v, shear_rate, out):
    """Forces on sphere i of every pair for the non-affine velocities v (n, 3) at
    `shear_rate`, in the columns of LF-DEM's int file: out (m, 10) = lubrication force
    (x, y), contact spring normal (signed, > 0 repulsive), spring tangential (x, y), dashpot
    (x, y), repulsion (signed, > 0 repulsive), gap h, unused."""
    R = np.zeros((6, 6))
    ge = np.zeros(6)
    vp = np.zeros(6)
    f = np.zeros(6)
    fa = np.zeros(2)
    for p in range(len(pi)):
        i, j = pi[p], pj[p]
        dx, dy, r, h = _geometry(pos, radius, i, j)
        ai, aj = radius[i], radius[j]
        dyij = pos[j, 1] - pos[i, 1]
        for k in range(3):
            vp[k] = v[i, k]
            vp[3 + k] = v[j, k]
        for k in range(10):
            out[p, k] = 0.0
        out[p, 8] = h
        if coef[p, lubrication.XA] != 0.0 or active[p] >= 1:
            R[:, :] = 0.0
            lubrication.resistance(dx, dy, coef[p], R)
            fx, fy = 0.0, 0.0
            for k in range(6):
                fx -= R[0, k] * vp[k]
                fy -= R[1, k] * vp[k]
            if active[p] >= 1:
                dashpot.affine_force(dx, dy, dyij, coef[p], fa)
                out[p, 5] = fx + shear_rate * fa[0]
                out[p, 6] = fy + shear_rate * fa[1]
            else:
                ge[:] = 0.0
                lubrication.strain_forcing(dx, dy, coef[p], ge)
                out[p, 0] = fx + shear_rate * ge[0]
                out[p, 1] = fy + shear_rate * ge[1]
        if active[p] >= 1:
            kn, kt = stiffness(ai, aj, P)
            xt, yt = _history(xi, p, P)
            contact.spring_forces(ai, aj, dx, dy, h, xt, yt, kn, kt, f)
            out[p, 2] = -kn * h
            out[p, 3] = kt * xt
            out[p, 4] = kt * yt
        if P.repulsion > 0:
            out[p, 7] = repulsion.magnitude(ai, aj, h, P.f0, P.length, P.reach)
