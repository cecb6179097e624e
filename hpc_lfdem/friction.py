"""The Coulomb limit inside a step (`contact.coulomb_limit = "step"`), for the contacts whose
tangential spring is implicit.

A non-sliding contact applies its spring at the end of the step, kt (ξ_t + u_t dt): the part
kt dt u_t is in the resistance matrix as kt dt q qᵀ (q: the contact points' tangential
relative velocity, over the two particles). After the solve, a contact whose end-of-step
spring exceeds μ kn (−h) slides for this step instead, at the limit in the direction of the
trial. The solution is corrected without a new factorisation: the changed system is
(A − kt dt Q Qᵀ) x' = b + Q β (one column of Q and one β per such contact), which the
Woodbury identity solves with the factor of A and the columns Y = A⁻¹ Q:

    x' = z + Y M⁻¹ Qᵀ z,   z = x + Y β,   M = I / (kt dt) − Qᵀ Y.

The set of such contacts is iterated to consistency (an active-set return mapping): after
each correction, a contact made sliding whose trial, at the corrected velocities, falls back
within the limit sticks again (its column is dropped), one whose trial exceeds it the other
way slides the other way (its β changes), and stuck contacts newly over the limit are added.
Each column costs a pass over the factor, and their number grows with N (docs/physics.md).
"""
from __future__ import annotations

import time

import numpy as np

from hpc_lfdem import assembly
from hpc_lfdem.pairs import contact
from hpc_lfdem.parallel.reduce import allsum

# rounds of corrections, and the rounds in which a contact made sliding may stick again or
# turn (after them the set only grows, so that contacts that make each other stick and slide,
# or one whose turning turns it back through the stress control, cannot cycle; what is then
# left inconsistent is counted)
MAX_LIMIT_ROUNDS = 10
FREE_ROUNDS = 4


class HistoryLimit:
    """The Coulomb limit on the stored histories only (`contact.coulomb_limit = "history"`,
    and every explicit-scheme run): the solve is used as it is."""

    def apply(self, sim, x, xi, state, coef, active, dt, rhs):
        """(x, velocity parts, stresses, η_E, γ̇, limited pairs, seconds of corrections)."""
        v_parts = [sim._all(x[:, :, k]) for k in range(3)]
        stress, eta_e, _, rate = sim._stresses(v_parts, xi, coef, active, dt)
        return x, v_parts, stress, eta_e, rate, np.zeros(0, np.int64), 0.0


class StepLimit(HistoryLimit):
    """`contact.coulomb_limit = "step"` (implicit scheme): the tangential forces applied in
    the step obey the limit too, by the iterated Woodbury correction of this module."""

    def apply(self, sim, x, xi, state, coef, active, dt, rhs):
        corr, t_limit, x_first = None, 0.0, x
        for rounds in range(MAX_LIMIT_ROUNDS + 1):
            v_parts = [sim._all(x[:, :, k]) for k in range(3)]
            stress, eta_e, _, rate = sim._stresses(v_parts, xi, coef, active, dt)
            if rounds == MAX_LIMIT_ROUNDS:
                sim.limit_unconverged += 1       # the last correction is used unchecked
                break
            tw = time.perf_counter()
            v_now = rate * v_parts[0] + v_parts[1] + v_parts[2]
            corr = limit_round(sim, corr, x_first, xi, active, v_now, rate, dt,
                               rounds < FREE_ROUNDS)
            if corr is not None and corr.changed:
                x = corr.solution()
            t_limit += time.perf_counter() - tw
            if corr is None or not corr.changed:
                break
        if corr is None:
            return x, v_parts, stress, eta_e, rate, np.zeros(0, np.int64), t_limit
        sim.limit_inconsistent += corr.inconsistent
        state[corr.pairs] = contact.SLIDING
        for k, c in enumerate(corr.pairs):    # the right-hand sides of the system solved
            i, j = sim.pi[c], sim.pj[c]
            for col, fk in enumerate(rhs):
                fk[i] += corr.beta[k, col] * corr.q[k, :3]
                fk[j] += corr.beta[k, col] * corr.q[k, 3:]
        return x, v_parts, stress, eta_e, rate, corr.pairs, t_limit


NO_LIMIT = HistoryLimit()


def coulomb(scene):
    """The scene's Coulomb treatment within a step."""
    con = scene.contact
    if (con is not None and con.mu > 0 and con.coulomb_limit == "step"
            and scene.run.scheme == "implicit"):
        return StepLimit()
    return NO_LIMIT


class LimitCorrection:
    """The contacts made sliding at the limit within one solve, on this rank, and the
    corrected solutions. Collective: every rank calls `add` and `solution` together."""

    def __init__(self, sim, x: np.ndarray, ct: float):
        self.sim, self.x, self.ct = sim, x, ct       # x (n_owned, 3, k): the first solve
        self.pairs = np.zeros(0, np.int64)           # this rank's contacts (pair indices)
        self.cols = np.zeros(0, np.int64)            # their global column numbers
        self.q = np.zeros((0, 6))
        self.beta = np.zeros((0, x.shape[2]))
        self.sign = np.zeros(0, np.int64)             # direction of each one's sliding force
        self.m = 0                                   # columns over all ranks
        self.changed = True                          # the last round changed the set
        self.inconsistent = 0                        # kept sliding against their verdict
        self.y = np.zeros((sim.n, 3, 0))             # A⁻¹ Q (owned rows)

    def add(self, pairs: np.ndarray, sign: np.ndarray, q: np.ndarray,
            beta: np.ndarray) -> None:
        """More contacts (sliding directions, tangential vectors q (c, 6), right-hand-side
        coefficients beta (c, k)); only their own columns of A⁻¹ Q are solved."""
        sim = self.sim
        counts = sim.comm.allgather(len(pairs))
        new = sum(counts)
        if new == 0:
            return
        local = sum(counts[:sim.comm.rank]) + np.arange(len(pairs))
        f = np.zeros((len(sim.pos_all), 3, new))
        np.add.at(f, (sim.pi[pairs], slice(None), local), q[:, :3])
        np.add.at(f, (sim.pj[pairs], slice(None), local), q[:, 3:])
        n = sim.n
        y = sim.solver.solve_columns(f[:n], sim.row_all[n:], f[n:])
        self.y = np.concatenate([self.y, y], axis=2)
        self.pairs = np.concatenate([self.pairs, pairs])
        self.cols = np.concatenate([self.cols, self.m + local])
        self.q = np.concatenate([self.q, q])
        self.beta = np.concatenate([self.beta, beta])
        self.sign = np.concatenate([self.sign, sign])
        self.m += new

    def remove(self, drop: np.ndarray) -> None:
        """Drop this rank's contacts where `drop` (bool, one per contact) is set, with their
        columns on every rank."""
        sim = self.sim
        gone = np.concatenate(sim.comm.allgather(self.cols[drop]))
        keep = np.ones(self.m, bool)
        keep[gone] = False
        renumber = np.cumsum(keep) - 1
        self.y = self.y[:, :, keep]
        self.m = int(keep.sum())
        stay = ~drop
        self.pairs, self.cols = self.pairs[stay], renumber[self.cols[stay]]
        self.q, self.beta, self.sign = self.q[stay], self.beta[stay], self.sign[stay]

    def solution(self) -> np.ndarray:
        """The corrected solutions (n_owned, 3, k) for all contacts added so far."""
        sim, m, x, y = self.sim, self.m, self.x, self.y
        if m == 0:
            return x
        n, n_all, k = sim.n, len(sim.pos_all), x.shape[2]
        y_all = sim._all(y.reshape(n, 3 * m)).reshape(n_all, 3, m)
        x_all = sim._all(x.reshape(n, 3 * k)).reshape(n_all, 3, k)
        i, j, q = sim.pi[self.pairs], sim.pj[self.pairs], self.q
        # this rank's rows of Qᵀ Y, Qᵀ x and β, summed over ranks into the full ones
        rows = np.zeros((m, m + 2 * k))
        rows[self.cols, :m] = (np.einsum("ca,cam->cm", q[:, :3], y_all[i])
                               + np.einsum("ca,cam->cm", q[:, 3:], y_all[j]))
        rows[self.cols, m:m + k] = (np.einsum("ca,cak->ck", q[:, :3], x_all[i])
                                    + np.einsum("ca,cak->ck", q[:, 3:], x_all[j]))
        rows[self.cols, m + k:] = self.beta
        full = np.empty_like(rows)
        sim.comm.Allreduce(rows, full)
        qy, qx, b = full[:, :m], full[:, m:m + k], full[:, m + k:]
        z = x + np.einsum("nam,mk->nak", y, b)
        g = qx + qy @ b                                                   # Qᵀ z
        corr = np.linalg.solve(np.eye(m) / self.ct - qy, g)
        return z + np.einsum("nam,mk->nak", y, corr)


def limit_round(sim, corr, x_first, xi, active, v, rate, dt, free):
    """One round of the active-set iteration, collective: checks the contacts made sliding so
    far against the velocities v (free: they may stick again or turn; else they stay, and
    those against their verdict are counted) and the stuck ones for a new excess; updates xi,
    active and the correction (created from the first solve x_first at the first excess),
    whose `changed` says whether anything changed. Returns the correction, or None."""
    geo = (sim.pos_all, sim.radius_all, sim.pi, sim.pj, sim.params)
    verdict = np.zeros(0 if corr is None else len(corr.pairs), np.int64)
    if corr is not None:
        assembly.limit_verdicts(*geo, sim.xi, corr.pairs, corr.sign, v, rate, dt, verdict)
        if not free:
            corr.inconsistent = int(allsum(sim.comm, int(np.sum(verdict > 0))))
            verdict[:] = 0
    sign = np.zeros(len(sim.pi), np.int64)
    found = assembly.coulomb_excess(*geo, xi, active, v, rate, dt, sign)
    counts = allsum(sim.comm, np.array([found, np.sum(verdict > 0)]))
    if corr is not None:
        corr.changed = counts.sum() > 0
    if counts.sum() == 0:
        return corr
    if corr is None:
        corr = LimitCorrection(sim, x_first, sim.params.kt * dt)
    flip = np.flatnonzero(verdict == 2)
    if len(flip):                           # slides the other way: new direction and β
        corr.sign[flip] *= -1
        q = np.zeros((len(flip), 6))
        beta = np.zeros((len(flip), x_first.shape[2]))
        assembly.slide_at_limit(*geo, dt, corr.pairs[flip], corr.sign[flip], sim.xi, xi,
                                active, q, beta)
        corr.beta[flip] = beta
    stick = verdict == 1                    # back within the limit: implicit again
    back = corr.pairs[stick]
    xi[back], active[back] = sim.xi[back], 2
    corr.remove(stick)
    new = np.flatnonzero(sign)
    q, beta = np.zeros((len(new), 6)), np.zeros((len(new), x_first.shape[2]))
    assembly.slide_at_limit(*geo, dt, new, sign[new], sim.xi, xi, active, q, beta)
    corr.add(new, sign[new], q, beta)
    return corr
