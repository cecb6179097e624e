"""The simulation object: owns the particle state of this rank, the ghost layer, the pair list
and the solver, and advances the system under stress or rate control.

Data flow per step: ghost positions → pair loop (matrix blocks, right-hand sides) → PETSc solve
of the rate-proportional (γ̇ = 1) and rate-independent parts with one factorisation → ghost
velocities → stresses → γ̇ (stress control) → integrator → contact histories.
"""
from __future__ import annotations

import math
import time
from collections import defaultdict
from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from hpc_lfdem import assembly, box, friction
from hpc_lfdem.linalg import Pattern, ResistanceSolver
from hpc_lfdem.neighbors import pair_list
from hpc_lfdem.packing import random_packing
from hpc_lfdem.pairs import contact, repulsion
from hpc_lfdem.parallel.halo import SlabDomain
from hpc_lfdem.parallel.reduce import allmax, allsum
from hpc_lfdem.params import pair_params
from hpc_lfdem.scene import Scene, interaction_range

SIX_PI = 6.0 * math.pi   # stress unit: η0γ̇0 = F0/(6πa²) with 6πη0 = 1 internally


@dataclass
class Solution:
    """Velocities and stresses of one configuration. v (n_all, 3) non-affine (U_x, U_y, Ω_z);
    stresses in η0γ̇0 units as (xx, xy, yy)."""
    v: np.ndarray
    v_rp: np.ndarray
    v_ri: np.ndarray
    shear_rate: float
    eta_e: float                  # viscosity per unit rate (xy) of the velocity-linear pair terms
    stress_hydro: np.ndarray      # solvent, lubrication stresslets (both parts)
    stress_contact: np.ndarray    # springs and dashpots
    stress_repulsive: np.ndarray
    stress_total: np.ndarray
    f_rp: np.ndarray              # right-hand sides of the system solved (with Coulomb
    f_ri: np.ndarray              # corrections its matrix is A − kt dt Q Qᵀ: friction.py)
    active: np.ndarray
    fn: np.ndarray
    xi: np.ndarray                # tangential histories the solve used (a copy; limited ones
    state: np.ndarray             # at the limit) and contact states (limited ones sliding)
    limited: np.ndarray           # pairs made sliding at the Coulomb limit for this step


# Coulomb limit within a step (friction.py): rounds of corrections, and the rounds in which a
# contact made sliding may stick again or turn (after them the set only grows, so that
# contacts that make each other stick and slide, or one whose turning turns it back through
# the stress control, cannot cycle; what is then left inconsistent is counted)
MAX_LIMIT_ROUNDS = 10
FREE_ROUNDS = 4
LAYOUT_CELL = 4.0   # a: side of the square cells that set the particles' order in memory


def _spatial_order(pos: np.ndarray, gid: np.ndarray, lx: float) -> np.ndarray:
    """Order of particles by LAYOUT_CELL cells, row by row (ties by global id). Neighbours sit
    close in memory, so the pair loops and the matrix fill touch a few cache lines per pair:
    the pair loop takes 2.7 instead of 4.5 ms at N = 8000. The cell size is fixed, not tied
    to the skin, so that two pair lists on one configuration sum in the same order."""
    nx = int(lx // LAYOUT_CELL) + 1
    cell = np.floor(pos[:, 1] / LAYOUT_CELL) * nx + np.floor(pos[:, 0] / LAYOUT_CELL)
    return np.lexsort((gid, cell.astype(np.int64)))


class Simulation:
    """One run. `comm` may be any communicator; all ranks construct it with the same scene.
    `initial` = (positions (N, 2), radii (N,)) on rank 0 overrides the random packing.
    `restore`: a state from `checkpoint_state` (every rank, see io/checkpoint.py) to continue
    from instead of building the layout of `initial`."""

    def __init__(self, scene: Scene, comm: MPI.Comm = MPI.COMM_WORLD,
                 initial: tuple[np.ndarray, np.ndarray] | None = None,
                 restore: dict | None = None):
        self.scene = scene
        self.comm = comm
        self.lx, self.ly = scene.box_lengths()
        self.area = self.lx * self.ly
        self.params = pair_params(scene)
        self.reach = interaction_range(scene) + scene.run.skin
        self.domain = SlabDomain(comm, self.lx, self.ly, self.reach)
        p = scene.particles
        self.n_total = p.N
        if comm.rank == 0:
            pos, rad = initial if initial is not None else random_packing(
                p.N, p.radius_ratio, p.small_area_fraction, self.lx, self.ly, p.seed)
            if len(pos) != p.N:
                raise ValueError(f"initial configuration has {len(pos)} particles, "
                                 f"particles.N = {p.N}")
            self.gid = np.arange(p.N, dtype=np.int64)
        else:
            pos, rad = np.zeros((0, 2)), np.zeros(0)
            self.gid = np.zeros(0, dtype=np.int64)
        self.pos = np.array(pos, dtype=np.float64)
        self.radius = np.array(rad, dtype=np.float64)
        self.vel = np.zeros((len(self.pos), 3))
        self.phi = math.pi * comm.allreduce(float(np.sum(self.radius**2))) / self.area
        self.solvent = 1.0 + 2.5 * self.phi
        self.strain = 0.0
        self.time = 0.0
        self.shift = 0.0
        self.shear_rate = scene.flow.shear_rate if scene.flow.mode == "rate" else 0.0
        self.steps = 0
        self.dt = 0.0
        self.dt_next: float | None = None
        self.rebuilds = 0
        self.limit_unconverged = 0     # solves whose Coulomb correction hit MAX_LIMIT_ROUNDS
        self.limit_inconsistent = 0    # contacts left sliding against their verdict (summed
                                       # over solves): see FREE_ROUNDS
        self.imbalance = 1.0
        self.solver = ResistanceSolver(comm, scene.solver.options)
        self.timers: dict[str, float] = defaultdict(float)   # seconds, by phase
        self.pi = np.zeros(0, dtype=np.int64)
        self.pj = np.zeros(0, dtype=np.int64)
        self.xi = np.zeros((0, 2))
        self.state = np.zeros(0, dtype=np.int8)
        if restore is not None:
            self.restore_state(restore)
        else:
            self.rebuild()

    # ---------------------------------------------------------------- layout
    @property
    def n(self) -> int:
        return len(self.pos)

    def rebuild(self, rebalance: bool = True) -> None:
        """Wrap, migrate, rebalance (unless told not to: a restore keeps the saved slab cuts),
        rebuild ghosts, pair list and matrix pattern."""
        t0 = time.perf_counter()
        self.shift %= self.lx
        self.pos, _ = box.wrap(self.pos, self.lx, self.ly, self.shift)
        keep = self.state > 0
        hist_owner = self.pi[keep]
        hist = {"key": np.stack([self.gid_all[self.pi[keep]], self.gid_all[self.pj[keep]]], 1)
                if len(self.pi) else np.zeros((0, 2), np.int64),
                "xi": self.xi[keep], "state": self.state[keep]}
        if rebalance:
            self.domain.rebalance(self.pos[:, 1])
        arrays, rows = self.domain.migrate(
            self.pos[:, 1], {"gid": self.gid, "pos": self.pos, "radius": self.radius,
                             "vel": self.vel}, {"hist": (hist_owner, hist)})
        order = _spatial_order(arrays["pos"], arrays["gid"], self.lx)
        self.gid, self.pos = arrays["gid"][order], arrays["pos"][order]
        self.radius, self.vel = arrays["radius"][order], arrays["vel"][order]
        counts = self.comm.allgather(self.n)
        self.imbalance = max(counts) / (sum(counts) / len(counts))
        offset = self.comm.exscan(self.n) or 0
        self.row = offset + np.arange(self.n, dtype=np.int64)
        self.ghosts = self.domain.build_ghosts(self.pos, self.shift)
        self.gid_all = self._all(self.gid)
        self.radius_all = self._all(self.radius)
        self.row_all = self._all(self.row)
        self.pos_all = self._positions_all(self.pos)
        lub_cut = self.params[3] if self.params[0] else 0.0
        other = repulsion.RANGE * self.params[11] if self.params[9] else 0.0
        self.pi, self.pj = pair_list(self.pos_all, self.radius_all, self.gid_all, self.n,
                                     lub_cut, other, self.scene.run.skin)
        self._match_histories(rows["hist"])
        ri, rj = self.row_all[self.pi], self.row_all[self.pj]
        rows_ = np.concatenate([ri, ri, rj, rj, self.row])
        cols_ = np.concatenate([ri, rj, ri, rj, self.row])
        pattern = Pattern(rows_, cols_)
        m = len(self.pi)
        self.slots = pattern.slots[:4 * m].reshape(4, m).T.copy()
        self.diag_slots = pattern.slots[4 * m:].copy()
        self.solver.set_pattern(self.n, pattern)
        self.disp_na = np.zeros((self.n, 2))
        self.build_strain = self.strain
        self.pos_build, self.shift_build = self.pos.copy(), self.shift   # what set the layout
        self.rebuilds += 1
        self.timers["neighbours"] += time.perf_counter() - t0

    def _match_histories(self, hist: dict[str, np.ndarray]) -> None:
        m = len(self.pi)
        self.xi = np.zeros((m, 2))
        self.state = np.zeros(m, dtype=np.int8)
        if len(hist["key"]) == 0 or m == 0:
            return
        nt = self.n_total
        new_key = self.gid_all[self.pi] * nt + self.gid_all[self.pj]
        old_key = hist["key"][:, 0] * nt + hist["key"][:, 1]
        order = np.argsort(new_key)
        at = np.searchsorted(new_key[order], old_key)
        at = np.clip(at, 0, m - 1)
        found = new_key[order][at] == old_key
        if not np.all(found):
            raise RuntimeError("contact history lost at rebuild: a contact left the pair list "
                               "(the skin criterion was violated)")
        self.xi[order[at]] = hist["xi"]
        self.state[order[at]] = hist["state"]

    def _positions_all(self, pos: np.ndarray) -> np.ndarray:
        return np.concatenate([pos, self.domain.ghost_positions(self.ghosts, pos, self.shift)])

    def _all(self, values: np.ndarray) -> np.ndarray:
        return np.concatenate([values, self.domain.forward(self.ghosts, values)])

    # ---------------------------------------------------------------- physics
    def solve(self, external: np.ndarray | None = None, dt: float = 0.0) -> Solution:
        """Velocities and stresses at the current positions (pos_all). `external` (n, 3):
        optional force and torque on the owned particles (rate-independent), for checks.
        dt > 0: the conservative pair forces (contact springs, normal and tangential of
        non-sliding contacts, and the repulsion) are taken at the end of a step of that length
        (backward Euler, stable for any dt: explicit ones let a jammed packing rattle at the
        disp_max limit, see docs/physics.md); dt = 0: the forces as they are."""
        t0 = time.perf_counter()
        nb = self.solver.pattern.n_blocks
        m, n_all = len(self.pi), len(self.pos_all)
        blocks = np.zeros((nb, 3, 3))
        f_rp = np.zeros((n_all, 3))
        f_ri = np.zeros((n_all, 3))
        coef = np.zeros((m, assembly.N_COEF))
        fn = np.zeros(m)
        active = np.zeros(m, dtype=np.int8)
        assembly.pair_terms(self.pos_all, self.radius_all, self.pi, self.pj, self.slots,
                            self.params, self.xi, self.state, dt, blocks, f_rp, f_ri, coef,
                            fn, active)
        assembly.drag_blocks(self.radius, self.n, self.diag_slots, blocks)
        if external is not None:
            f_ri[:self.n] += external
        s = self.solver
        s.fill(blocks)
        grow = self.row_all[self.n:]
        f = np.stack([f_rp, f_ri], axis=2)
        t1 = time.perf_counter()
        x = s.solve_columns(f[:self.n], grow, f[self.n:])
        t2 = time.perf_counter()
        its, res = s.iterations, s.residual
        xi, state, corr, t_limit = self.xi.copy(), self.state.copy(), None, 0.0
        limit = (dt > 0.0 and self.params[7] > 0 and self.scene.contact is not None
                 and self.scene.contact.coulomb_limit == "step")
        x_first = x
        for rounds in range(MAX_LIMIT_ROUNDS + 1):
            v_rp, v_ri = self._all(x[:, :, 0]), self._all(x[:, :, 1])
            s_rp, s_ri, eta_e, sigma_ri, rate = self._stresses(v_rp, v_ri, xi, coef, active, dt)
            if not limit:
                break
            if rounds == MAX_LIMIT_ROUNDS:
                self.limit_unconverged += 1       # the last correction is used unchecked
                break
            tw = time.perf_counter()
            corr = friction.limit_round(self, corr, x_first, xi, active, rate * v_rp + v_ri,
                                        rate, dt, rounds < FREE_ROUNDS)
            if corr is not None and corr.changed:
                x = corr.solution()
            t_limit += time.perf_counter() - tw
            if corr is None or not corr.changed:
                break
        s.iterations, s.residual = its, res       # of the main solve
        if corr is not None:
            self.limit_inconsistent += corr.inconsistent
        limited = np.zeros(0, np.int64) if corr is None else corr.pairs
        state[limited] = contact.SLIDING
        for k, c in enumerate(limited):      # the right-hand sides of the system solved
            i, j = self.pi[c], self.pj[c]
            for col, fk in ((0, f_rp), (1, f_ri)):
                fk[i] += corr.beta[k, col] * corr.q[k, :3]
                fk[j] += corr.beta[k, col] * corr.q[k, 3:]
        solvent = np.array([0.0, self.solvent * rate, 0.0])
        t3 = time.perf_counter()
        self.timers["assembly"] += t1 - t0
        self.timers["solve"] += t2 - t1 + t_limit      # the Coulomb corrections are solves
        self.timers["stress"] += t3 - t2 - t_limit
        hydro = solvent + rate * s_rp[0] + s_ri[0]
        cont = rate * s_rp[1] + s_ri[1] + s_ri[2]
        rep = rate * s_rp[3] + s_ri[3]
        return Solution(v=rate * v_rp + v_ri, v_rp=v_rp, v_ri=v_ri, shear_rate=rate,
                        eta_e=eta_e, stress_hydro=hydro, stress_contact=cont,
                        stress_repulsive=rep, stress_total=hydro + cont + rep, f_rp=f_rp,
                        f_ri=f_ri, active=active, fn=fn, xi=xi, state=state,
                        limited=limited)

    def _stresses(self, v_rp, v_ri, xi, coef, active, dt):
        """Stress sums of both velocity parts (η0γ̇0 units), η_E, σ_ri and the shear rate."""
        s_rp = np.zeros((4, 3))
        s_ri = np.zeros((4, 3))
        args = (self.pos_all, self.radius_all, self.pi, self.pj, self.params, xi, coef,
                active, dt)
        assembly.pair_stress(*args, v_rp, 1.0, True, False, s_rp)
        assembly.pair_stress(*args, v_ri, 0.0, False, True, s_ri)
        both = allsum(self.comm, np.stack([s_rp, s_ri])) * (SIX_PI / self.area)
        s_rp, s_ri = both[0], both[1]
        eta_e = s_rp[0, 1] + s_rp[1, 1] + s_rp[3, 1]
        sigma_ri = s_ri.sum(axis=0)[1]
        if self.scene.flow.mode == "stress":
            rate = (self.scene.flow.stress - sigma_ri) / (self.solvent + eta_e)
        else:
            rate = self.scene.flow.shear_rate
        return s_rp, s_ri, eta_e, sigma_ri, rate

    def time_step(self, sol: Solution, state: np.ndarray | None = None) -> float:
        """dt so that the largest non-affine displacement, sliding displacement and affine
        displacement over one radius stay below run.disp_max, and at most run.dt_max. The
        sliding contacts are those of `state` (default: those the solve used, with the ones
        made sliding at the Coulomb limit within the step)."""
        state = sol.state if state is None else state
        vmax = float(np.max(np.hypot(sol.v[:self.n, 0], sol.v[:self.n, 1]), initial=0.0))
        vslide = assembly.max_sliding_speed(self.pos_all, self.radius_all, self.pi, self.pj,
                                            state, sol.v, -0.5 * sol.shear_rate,
                                            sol.shear_rate)
        speed = allmax(self.comm, max(vmax, vslide, abs(sol.shear_rate)))
        # at rest (a jammed packing, all velocities falling geometrically) the rule alone
        # would let dt, and kn dt in the matrix, grow until they overflow
        return min(self.scene.run.disp_max / max(speed, 1e-300), self.scene.run.dt_max)

    def _move(self, pos0: np.ndarray, pos_sol: np.ndarray, sol: Solution, dt: float) -> None:
        """Positions pos0 advanced by dt with the velocities of sol, which were solved at the
        positions pos_sol (owned): the affine part γ̇y is taken there too (for the midpoint
        corrector that is the midpoint, else the scheme is first order)."""
        v = sol.v[:self.n, :2]
        aff = np.zeros_like(v)
        aff[:, 0] = sol.shear_rate * pos_sol[:, 1]
        self.pos = pos0 + (v + aff) * dt
        self.pos_all = self._positions_all(self.pos)

    def step(self) -> Solution:
        """One time step; returns the solution that moved the system (what is recorded):
        Euler, the one at the step's start; midpoint, the one at its midpoint.

        The step length enters the solve (implicit tangential springs), so it is chosen from
        the previous step's velocities and checked against the new ones: if the new velocities
        allow less than 2/3 of it, the solve is repeated with the shorter step."""
        dt = self.dt_next if self.dt_next is not None else self.time_step(self.solve())
        half = 0.5 if self.scene.run.integrator == "midpoint" else 1.0
        sol = self.solve(dt=half * dt)
        allowed, allowed_for = self.time_step(sol), sol
        if dt > 1.5 * allowed:
            dt = allowed
            sol = self.solve(dt=half * dt)
        pos0, xi0, state0 = self.pos.copy(), self.xi.copy(), self.state.copy()
        shift0, pos_all0 = self.shift, self.pos_all
        use = sol
        if self.scene.run.integrator == "midpoint":
            self._advance(pos0, pos_all0, sol, 0.5 * dt, shift0)
            use = self.solve(dt=0.5 * dt)
            self.xi[:], self.state[:] = xi0, state0
            pos_mid = self.pos_all
            self._advance(pos0, pos_mid, use, dt, shift0)
        else:
            self._advance(pos0, pos_all0, sol, dt, shift0)
        self.disp_na += use.v[:self.n, :2] * dt
        self.vel = use.v[:self.n].copy()
        self.strain += use.shear_rate * dt
        self.time += dt
        self.dt = dt
        self.dt_next = allowed if use is allowed_for else self.time_step(use, self.state)
        self.steps += 1
        self._maybe_rebuild()
        return use

    def _advance(self, pos0, pos_old_all, sol: Solution, dt: float, shift0: float) -> None:
        self.shift = shift0 + sol.shear_rate * self.ly * dt
        self._move(pos0, pos_old_all[:self.n], sol, dt)
        assembly.advance_histories(self.pos_all, self.radius_all, self.pi, self.pj,
                                   self.params, self.xi, self.state, sol.v,
                                   -0.5 * sol.shear_rate, sol.shear_rate, pos_old_all, dt)

    def _maybe_rebuild(self) -> None:
        dmax = float(np.max(np.hypot(self.disp_na[:, 0], self.disp_na[:, 1]), initial=0.0))
        dmax = allmax(self.comm, dmax)
        # Pairs closer than the reach separate affinely by at most Δγ·reach. The shift S(t)
        # itself needs no check: a ghost across the sheared boundary sits at x + S(t), so it
        # moves with the affine flow of its new neighbours, like any other image.
        drift = abs(self.strain - self.build_strain) * self.reach
        if 2.0 * dmax + drift > self.scene.run.skin:
            self.rebuild()

    # ---------------------------------------------------------------- checkpoints
    # Everything a step reads that is not rebuilt from the scene. The layout (slab cuts,
    # particle order, ghosts, pair list, matrix pattern) is a function of the positions and
    # the shift at the last rebuild and of the cuts, so a checkpoint stores those and a
    # restore rebuilds from them: the same pair list in the same order, hence the same sums.
    # A new per-particle or per-pair array that the integrator carries across steps must be
    # added to these lists (and to checkpoint_state/restore_state if it is not an attribute).
    CHECKPOINT_SCALARS = ("strain", "time", "shift", "shift_build", "build_strain", "steps",
                          "dt", "rebuilds", "limit_unconverged", "limit_inconsistent")
    CHECKPOINT_PARTICLES = ("pos", "pos_build", "radius", "vel", "disp_na")   # by gid
    CHECKPOINT_PAIRS = ("xi", "state")                                         # by gid pair

    def checkpoint_state(self) -> dict:
        """This rank's part of the state at a step boundary: {'scalars': {name: float},
        'cuts': slab cuts (P + 1,), 'gid': (n,), 'particles': {name: (n, ...)},
        'pair_key': (m, 2) global ids (i < j), 'pairs': {name: (m, ...)}}. Lengths in a,
        times in 1/γ̇0; dt_next is NaN before the first step."""
        sc = {k: getattr(self, k) for k in self.CHECKPOINT_SCALARS}
        sc["dt_next"] = np.nan if self.dt_next is None else self.dt_next
        sc["multi_rhs"] = float(self.solver.multi_rhs)
        key = (np.stack([self.gid_all[self.pi], self.gid_all[self.pj]], 1)
               if len(self.pi) else np.zeros((0, 2), np.int64))
        return {"scalars": sc, "cuts": self.domain.cuts.copy(), "gid": self.gid.copy(),
                "particles": {k: getattr(self, k).copy() for k in self.CHECKPOINT_PARTICLES},
                "pair_key": key,
                "pairs": {k: getattr(self, k).copy() for k in self.CHECKPOINT_PAIRS}}

    def restore_state(self, st: dict) -> None:
        """Continue from a whole-system state (every rank holds all of it, rows sorted by gid
        and by gid pair: io/checkpoint.read). With the saved rank count the layout is rebuilt
        from the saved cuts and build positions, so the run continues bit for bit; with
        another rank count the cuts are rebalanced, the pair list is the same, and the sums
        differ in round-off only."""
        sc, parts = st["scalars"], st["particles"]
        same = len(st["cuts"]) == self.comm.size + 1
        if self.comm.rank == 0:
            gid = np.asarray(st["gid"], np.int64)
            self.gid, self.pos = gid.copy(), np.array(parts["pos_build"], np.float64)
            self.radius = np.array(parts["radius"], np.float64)
            self.vel = np.array(parts["vel"], np.float64)
        else:
            self.gid, self.pos = np.zeros(0, np.int64), np.zeros((0, 2))
            self.radius, self.vel = np.zeros(0), np.zeros((0, 3))
        self.pi = self.pj = np.zeros(0, np.int64)
        self.xi, self.state = np.zeros((0, 2)), np.zeros(0, np.int8)
        self.shift = float(sc["shift_build"])
        if same:
            self.domain.cuts = np.array(st["cuts"], np.float64)
        self.rebuild(rebalance=not same)
        at = np.searchsorted(st["gid"], self.gid)       # rows of this rank's particles
        for k in self.CHECKPOINT_PARTICLES:
            setattr(self, k, np.array(parts[k][at]))
        for k in self.CHECKPOINT_SCALARS:
            setattr(self, k, type(getattr(self, k))(sc[k]))
        self.dt_next = None if np.isnan(sc["dt_next"]) else float(sc["dt_next"])
        self.solver.multi_rhs = bool(sc.get("multi_rhs", 1.0))
        self.pos_all = self._positions_all(self.pos)
        # histories by gid pair; a pair the saved list has and this one lacks must be empty
        nt = self.n_total
        keys = st["pair_key"]
        saved = keys[:, 0] * nt + keys[:, 1]
        mine = self.gid_all[self.pi] * nt + self.gid_all[self.pj]
        j = np.clip(np.searchsorted(saved, mine), 0, max(len(saved) - 1, 0))
        found = (saved[j] == mine) if len(saved) else np.zeros(len(mine), bool)
        for k in self.CHECKPOINT_PAIRS:
            cur = getattr(self, k)
            cur[found] = st["pairs"][k][j[found]]
        saved_contacts = int(np.sum(st["pairs"]["state"] > 0))
        kept = self.comm.allreduce(int(np.sum(self.state > 0)))
        if kept != saved_contacts:
            raise RuntimeError(f"restore: {saved_contacts - kept} contact histories of the "
                               "checkpoint found no pair in the rebuilt list")

    # ---------------------------------------------------------------- views
    def contacts(self):
        """Local contacts (h < 0) at the current positions: (gid pairs (k, 2), state (k,),
        normal spring force (k,), tangential force on the lower id along ẑ × d (k,))."""
        i, j = self.pi, self.pj
        d = self.pos_all[j] - self.pos_all[i]
        r = np.hypot(d[:, 0], d[:, 1])
        h = r - self.radius_all[i] - self.radius_all[j]
        c = (h < 0) & (self.params[4] > 0)
        d = d[c] / r[c, None]
        t = np.stack([-d[:, 1], d[:, 0]], 1)
        kn, kt = self.params[5], self.params[6]
        ft = kt * np.sum(self.xi[c] * t, axis=1)
        keys = np.stack([self.gid_all[i[c]], self.gid_all[j[c]]], 1)
        return keys, self.state[c], -kn * h[c], ft
