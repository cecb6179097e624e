"""Stress control, the stress recomputed independently from the velocities, the equivalence of
stress and rate control, and the Coulomb friction law at every contact."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import make_sim, scene_text
from hpc_lfdem import assembly
from hpc_lfdem.scene import REPULSION_RANGE

CONTACT = {"kn": 1e4, "mu": 1.0, "relaxation_time": 1e-3}
REP = {"F0": 1.0, "length": 0.05}


def dense_text(mode="stress", stress=100.0, rate=1.0, n=100, phi=0.76, contact=CONTACT):
    return scene_text(n=n, phi=phi, ratio=1.4, mode=mode, stress=stress, rate=rate,
                      contact=contact, repulsion=REP)


def independent_sigma_xy(sim, sol):
    """σ_xy from the solution's velocities, not from the engine's stresslet sums:
    - solvent (1 + 2.5φ) γ̇;
    - the velocity part of the lubrication stresslets and of the dashpot dipoles through the
      reciprocal theorem S:E = −F_E·V (F_E the strain forcing at γ̇ = 1, i.e. f_rp, summed over
      owned and ghost rows: each pair once, ghosts carrying their owners' velocities);
    - the bare strain part γ̇ (M:E + dashpot at the affine velocity), from the engine at V = 0;
    - spring and repulsion force dipoles −r (d ⊗ F_j)_sym,xy recomputed here from
      sim.contacts() and F0 exp(−h/λ) (cut at 10 λ).
    All times 6π/A (stress unit η0γ̇0 with 6πη0 = 1). For sim.solve() with the springs as
    they are (dt = 0); the implicit tangential spring's dipole uses the centre distance r
    as lever while its strain forcing uses the contact points, equal only to O(overlap)."""
    rate = sol.shear_rate
    vel = -np.sum(sol.f_rp * sol.v)
    strain = np.zeros((4, 3))
    args = (sim.pos_all, sim.radius_all, sim.pi, sim.pj, sim.params, sim.xi)
    coef = np.zeros((len(sim.pi), assembly.N_COEF))
    blocks = np.zeros((sim.solver.pattern.n_blocks, 3, 3))
    f1, f2 = np.zeros_like(sol.f_rp), np.zeros_like(sol.f_rp)
    fn, act = np.zeros(len(sim.pi)), np.zeros(len(sim.pi), np.int8)
    assembly.pair_terms(sim.pos_all, sim.radius_all, sim.pi, sim.pj, sim.slots, sim.params,
                        sim.xi, sim.state, 0.0, blocks, f1, f2, coef, fn, act)
    assembly.pair_stress(*args, coef, act, 0.0, np.zeros_like(sol.v), 1.0, True, False, strain)
    bare = strain[0, 1] + strain[1, 1]
    # force dipoles
    r, n, t, h, _, _ = pair_kinematics(sim, sol)
    fj = np.zeros_like(n)
    rep = sim.scene.repulsion
    if rep is not None:
        fr = np.where(h <= 0, rep.F0, rep.F0 * np.exp(-np.maximum(h, 0) / rep.length))
        fr[h >= REPULSION_RANGE * rep.length] = 0.0     # cut at 10 λ (docs/physics.md)
        fj += fr[:, None] * n
    if sim.scene.contact is not None:
        c = h < 0
        keys, state, fcn, fct = sim.contacts()
        assert len(keys) == c.sum()
        fj[c] += fcn[:, None] * n[c] - fct[:, None] * t[c]
    dip = -np.sum(r * 0.5 * (n[:, 0] * fj[:, 1] + n[:, 1] * fj[:, 0]))
    return (1 + 2.5 * sim.phi) * rate + 6 * math.pi / sim.area * (rate * bare + vel + dip)


@pytest.mark.parametrize("stress", [10.0, 100.0])
def test_stress_control_hits_target_every_step(stress):
    sim = make_sim(dense_text(stress=stress))
    rates = []
    for _ in range(40):
        sol = sim.solve()
        # the closure (an identity of the engine's own sums: the checks that can fail on
        # wrong physics are the independent recomputations, here and in
        # test_stresses_of_a_step_match_the_forces_it_applies)
        assert sol.stress_total[1] == pytest.approx(stress, rel=1e-8)
        assert independent_sigma_xy(sim, sol) == pytest.approx(stress, rel=1e-8)
        # bookkeeping: the reported parts add up to the total
        parts = sol.stress_hydro + sol.stress_contact + sol.stress_repulsive
        assert np.allclose(parts, sol.stress_total, rtol=1e-12, atol=1e-12 * stress)
        rec = sim.step()          # the step's own solve (implicit tangential springs)
        assert rec.stress_total[1] == pytest.approx(stress, rel=1e-8)
        parts = rec.stress_hydro + rec.stress_contact + rec.stress_repulsive
        assert np.allclose(parts, rec.stress_total, rtol=1e-12, atol=1e-12 * stress)
        rates.append(rec.shear_rate)
    assert np.std(rates) > 0          # the rate really is adjusted from step to step


def test_rate_control_at_the_stress_controlled_rate_gives_the_stress_back():
    """Fast variant: at one configuration, rate control at the γ̇ chosen by stress control
    gives back σ (the stress is affine in γ̇: σ = (η_s + η_e) γ̇ + σ_ri)."""
    sim_s = make_sim(dense_text(stress=50.0))
    for _ in range(20):
        sim_s.step()
    sim_s.rebuild()            # pair list of the current positions (histories are kept)
    sol = sim_s.solve()
    text = dense_text(mode="rate", rate=sol.shear_rate)
    by_gid = np.argsort(sim_s.gid)      # the new run numbers particles as given
    sim_r = make_sim(text, sim_s.pos[by_gid], sim_s.radius[by_gid])
    sim_r.shift = sim_s.shift
    sim_r.rebuild()
    # same pairs in the same order, then the same contact histories
    assert np.array_equal(sim_r.gid_all[sim_r.pi], sim_s.gid_all[sim_s.pi])
    assert np.array_equal(sim_r.gid_all[sim_r.pj], sim_s.gid_all[sim_s.pj])
    sim_r.xi[:], sim_r.state[:] = sim_s.xi, sim_s.state
    sol_r = sim_r.solve()
    assert sol_r.shear_rate == sol.shear_rate
    assert sol_r.stress_total[1] == pytest.approx(50.0, rel=1e-9)
    assert np.allclose(sol_r.v[:sim_r.n], sol.v[:sim_s.n], rtol=1e-8,
                       atol=1e-9 * np.abs(sol.v).max())


def _check_coulomb(sim, mu):
    """|kt ξ| ≤ μ kn |h| at every contact; sliding ⇒ at the limit, and a contact strictly
    inside the limit is non-sliding (a contact at the limit may be non-sliding: one whose slip
    reversed in the step sticks where it stopped, see contact.update_history). Tolerance: the
    gap h is a
    difference of centre coordinates of size L ~ 30, so it carries a round-off of ~1e-15 L,
    and contacts() (np.hypot) and the numba pair loop (sqrt of squares) round differently:
    we allow μ kn·1e-13 L on the force, i.e. a 3e-12 uncertainty on h (it was seen at 1e-11
    relative for h ~ 1e-5)."""
    keys, state, fn, ft = sim.contacts()
    kn = sim.params[5]
    tol = mu * kn * 1e-13 * max(sim.lx, sim.ly)
    assert np.all(fn > 0)
    assert np.all(np.abs(ft) <= mu * fn + tol)
    at_limit = np.abs(np.abs(ft) - mu * fn) <= tol
    if mu > 0:
        assert np.all(np.isin(state, (2, 3)))
        assert np.all(at_limit[state == 3])              # sliding ⇒ at the Coulomb limit
        assert np.all(state[~at_limit] == 2)            # inside the limit ⇒ non-sliding
    else:
        assert np.all(state == 1) and np.all(ft == 0.0)
    return state


@pytest.mark.parametrize("mu", [0.0, 0.5, 1.0])
def test_coulomb_limit_and_sliding_flags(mu):
    contact = dict(CONTACT, mu=mu)
    sim = make_sim(dense_text(stress=100.0, contact=contact))
    seen = np.zeros(4, int)
    for _ in range(60):
        sim.step()
        state = _check_coulomb(sim, mu)
        seen += np.bincount(state, minlength=4)
    if mu > 0:
        assert seen[2] > 0 and seen[3] > 0       # both regimes were exercised
    else:
        assert seen[1] > 0


def test_contact_force_direction_and_tangential_sign():
    """The tangential spring opposes the relative tangential displacement of the contact
    points: sphere 1 (above) dragged along +x relative to 0 by the shear gives a history ξ along
    +x and a force +kt ξ on 0, −kt ξ on 1 (contacts() reports kt ξ·t for the lower id)."""
    text = scene_text(n=2, phi=0.01, ratio=1.0, small_share=1.0, mode="rate", rate=1.0,
                      lubrication=None, contact={"kn": 10.0, "mu": 1.0})
    sim = make_sim(text, [[5.0, 5.0], [5.0, 6.99]], [1.0, 1.0])
    sim.step()                  # the contact forms (no history yet: ξ = 0)
    assert sim.state[0] == 2 and np.all(sim.xi[0] == 0.0)
    sim.step()
    keys, state, fn, ft = sim.contacts()
    # t = ẑ × d with d = +y is −x; ξ along +x, so kt ξ·t < 0
    assert keys.tolist() == [[0, 1]] and state[0] in (2, 3)
    assert sim.xi[0, 0] > 0 and ft[0] < 0
    sol = sim.solve()
    assert sol.f_ri[0, 0] > 0 and sol.f_ri[1, 0] < 0


def test_snapshot_contact_forces_follow_the_documented_convention(tmp_path):
    import h5py
    from hpc_lfdem.io.runfile import RunWriter
    text = scene_text(n=2, phi=0.01, ratio=1.0, small_share=1.0, mode="rate", rate=1.0,
                      lubrication=None, contact={"kn": 10.0, "mu": 1.0})
    sim = make_sim(text, [[5.0, 5.0], [5.0, 6.99]], [1.0, 1.0])
    sim.step()
    sim.step()
    sol = sim.solve()
    w = RunWriter(str(tmp_path / "c.h5"), sim)
    w.snapshot(sol)
    w.close()
    d = sim.pos_all[sim.pj[0]] - sim.pos_all[sim.pi[0]]
    n = d / np.linalg.norm(d)
    t = np.array([-n[1], n[0]])
    # docs/format.md: force_tangential is the tangential spring force kt ξ on i (the lower
    # id) along t = ẑ × d; force_normal is the normal spring force kn·overlap
    f_on_i = sim.params[6] * sim.xi[0]
    overlap = 2.0 - np.linalg.norm(d)
    with h5py.File(tmp_path / "c.h5") as f:
        g = f["snapshots/000000"]
        assert abs(f_on_i @ t) > 0
        assert g["force_tangential"][0] == pytest.approx(f_on_i @ t, rel=1e-12)
        assert g["force_normal"][0] == pytest.approx(sim.params[5] * overlap, rel=1e-9)


def pair_kinematics(sim, sol):
    """Per pair, written out from the solution: centre distance r, unit normal n (i to j),
    tangent t = ẑ × n, gap h, and the total (affine included) relative normal velocity u_n
    of the centres and tangential velocity u_t of the contact points."""
    rate, pos, rad, pi, pj = sol.shear_rate, sim.pos_all, sim.radius_all, sim.pi, sim.pj
    omega = sol.v[:, 2] - 0.5 * rate                    # total angular velocities
    d = pos[pj] - pos[pi]
    r = np.hypot(d[:, 0], d[:, 1])
    n = d / r[:, None]
    t = np.column_stack([-n[:, 1], n[:, 0]])
    h = r - rad[pi] - rad[pj]
    vrel = sol.v[pj, :2] - sol.v[pi, :2]
    vrel[:, 0] += rate * d[:, 1]                         # affine part
    un = np.sum(vrel * n, axis=1)
    ut = np.sum(vrel * t, axis=1) - (rad[pi] * omega[pi] + rad[pj] * omega[pj])
    return r, n, t, h, un, ut


def end_of_step_stresses(sim, sol, dt, check_limit=False):
    """(hydro, contact, repulsive) stress vectors (xx, xy, yy) recomputed from the solution's
    velocities with the forces written out here, as physics.md states them for a step of
    length dt (springs and repulsion at the end of the step, linearised):
    - contact: normal kn(−h − u_n dt) − kn τ u_n, tangential (non-sliding) −kt(ξ + u_t dt) on
      j, sliding −kt ξ (already at the limit), with u_n, u_t the total relative velocities of
      the centres and of the contact points;
    - repulsion F0 e^(−h/λ) (1 − u_n dt/λ) for 0 < h < 10λ, F0 under overlap;
    - lubrication stresslets of each pair from the lubrication module, plus the solvent;
    force dipoles −r (d ⊗ F_j)_sym, all times 6π/A."""
    from hpc_lfdem.pairs import lubrication as lub
    kn, kt, mu, dash = sim.params[5], sim.params[6], sim.params[7], sim.params[8]
    rate, v = sol.shear_rate, sol.v
    rad, pi, pj = sim.radius_all, sim.pi, sim.pj
    r, n, t, h, un, ut = pair_kinematics(sim, sol)
    fc = np.zeros_like(n)
    c = h < 0
    fc[c] += ((kn * (-h[c] - un[c] * dt) - dash * un[c]))[:, None] * n[c]
    # the solve's own contact states: implicit (stuck) ones, and explicit ones at the limit
    # (sliding, or made sliding in this step because their end-of-step spring exceeded it)
    xi_t = np.sum(sol.xi * t, axis=1)
    stuck = c & (sol.active == 2)
    slide = c & (sol.active == 1) & (mu > 0)
    assert np.all(np.isin(np.flatnonzero(slide), np.flatnonzero(sim.state == 3))
                  | np.isin(np.flatnonzero(slide), sol.limited))
    fc[stuck] -= (kt * (xi_t[stuck] + ut[stuck] * dt))[:, None] * t[stuck]
    fc[slide] -= (kt * xi_t[slide])[:, None] * t[slide]
    rep = sim.scene.repulsion
    fr = np.where(h <= 0, rep.F0, rep.F0 * np.exp(-np.maximum(h, 0) / rep.length))
    near = (h > 0) & (h < REPULSION_RANGE * rep.length)
    fr[near] *= 1.0 - un[near] * dt / rep.length
    fr[h >= REPULSION_RANGE * rep.length] = 0.0
    frep = fr[:, None] * n

    def dipoles(f):
        return -np.array([np.sum(r * n[:, 0] * f[:, 0]),
                          np.sum(r * 0.5 * (n[:, 0] * f[:, 1] + n[:, 1] * f[:, 0])),
                          np.sum(r * n[:, 1] * f[:, 1])])

    s_lub = np.zeros(3)
    coefs = np.zeros(18)
    cut = sim.scene.lubrication.cutoff
    for p in np.flatnonzero(2 * h / (rad[pi] + rad[pj]) < cut):
        i, j = pi[p], pj[p]
        lub.coefficients(rad[i], rad[j], h[p], True, sim.scene.lubrication.delta, coefs)
        lub.stresslet(n[p, 0], n[p, 1], coefs, np.concatenate([v[i], v[j]]), rate, s_lub)
    k = 6 * math.pi / sim.area
    hydro = k * s_lub + np.array([0.0, (1 + 2.5 * sim.phi) * rate, 0.0])
    if check_limit:     # the limit holds for the forces applied in the step, not only for ξ
        ftan = np.abs(np.sum(fc * t, axis=1))
        # h = r − a_i − a_j carries an absolute round-off of ~1e-16 (a_i + a_j): at overlaps
        # of 1e-8 a that is 1e-8 relative, so the bound has an absolute part too
        round_off = 1e-13 * (rad[pi[c]] + rad[pj[c]])
        assert np.all(ftan[c] <= mu * kn * ((-h[c]) * (1 + 1e-9) + round_off))
    return hydro, k * dipoles(fc), k * dipoles(frep)


STEP_LIMIT = dict(CONTACT, coulomb_limit="step")


def dense_solves(contact, steps=80):
    """(sim, dt, the step's solve) over `steps` steps of a dense σ = 10 packing (N = 150,
    φ = 0.78) after 30 steps of start-up; the step is taken after each yield."""
    sim = make_sim(dense_text(stress=10.0, phi=0.78, n=150, contact=contact))
    for _ in range(30):
        sim.step()
    for _ in range(steps):
        dt = sim.dt_next
        yield sim, dt, sim.solve(dt=dt)
        sim.step()


@pytest.mark.parametrize("limit", ["history", "step"])
def test_stresses_of_a_step_match_the_forces_it_applies(limit):
    # the implicit (end-of-step) parts of springs and repulsion enter the stresses, and so γ̇:
    # recomputed from the forces actually applied, part by part (on the code without the
    # implicit repulsion stress, or with the kn·dt term doubled, this fails). With
    # contact.coulomb_limit = "step" those forces also respect the Coulomb limit.
    with_limited = 0
    for sim, dt, sol in dense_solves(dict(CONTACT, coulomb_limit=limit)):
        assert (sim.state == 2).sum() > 10 and (sim.state == 3).sum() > 0
        with_limited += len(sol.limited) > 0
        hydro, cont, rep = end_of_step_stresses(sim, sol, dt, check_limit=limit == "step")
        scale = 10.0
        np.testing.assert_allclose(sol.stress_contact, cont, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(sol.stress_repulsive, rep, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(sol.stress_hydro, hydro, rtol=0, atol=1e-9 * scale)
        assert (hydro + cont + rep)[1] == pytest.approx(10.0, rel=1e-9)
    # with "step", solves in which contacts over the Coulomb limit were made sliding were
    # among them; with "history" there are none
    assert with_limited >= 5 if limit == "step" else with_limited == 0


def test_coulomb_correction_equals_a_fresh_solve():
    # the Woodbury correction (friction.py) against a new factorisation of the changed
    # system: the same solve with the limited contacts given as sliding at the limit
    checked = 0
    for sim, dt, sol in dense_solves(STEP_LIMIT):
        if len(sol.limited):
            xi0, state0 = sim.xi.copy(), sim.state.copy()
            sim.xi, sim.state = sol.xi.copy(), sim.state.copy()
            sim.state[sol.limited] = 3
            fresh = sim.solve(dt=dt)
            sim.xi, sim.state = xi0, state0
            if len(fresh.limited) == 0:        # no further contact over the limit
                scale = np.abs(fresh.v).max()
                np.testing.assert_allclose(sol.v, fresh.v, rtol=0, atol=1e-9 * scale)
                assert sol.shear_rate == pytest.approx(fresh.shear_rate, rel=1e-9)
                np.testing.assert_allclose(sol.stress_contact, fresh.stress_contact,
                                           rtol=0, atol=1e-9 * 10.0)
                checked += 1
    assert checked >= 5


@pytest.mark.parametrize("integrator,mode", [("euler", "stress"), ("midpoint", "rate")])
def test_coulomb_step_sliding_set_is_consistent(integrator, mode):
    # with the corrected velocities, written out here from the solution: a contact made
    # sliding at the limit must still have its trial ξ_t + u_t dt (from the step's starting ξ)
    # beyond the limit in the direction of its force, and then friction only dissipates
    # (force · slip ≤ 0); every stuck contact must be within it. The active-set iteration
    # may leave a few sliding against that (sim.limit_inconsistent counts them; a set fixed
    # at the first excess had about 12 % so): the count must be exact, and small.
    text = dense_text(mode=mode, stress=10.0, rate=0.02, phi=0.78, n=150, contact=STEP_LIMIT)
    sim = make_sim(text + f'[run]\nintegrator = "{integrator}"\n')
    for _ in range(30):
        sim.step()
    kn, kt, mu = sim.params[5], sim.params[6], sim.params[7]
    seen = bad = 0
    for _ in range(80):
        dt = sim.dt_next * (0.5 if integrator == "midpoint" else 1.0)
        before = sim.limit_inconsistent
        sol = sim.solve(dt=dt)
        r, n, t, h, un, ut = pair_kinematics(sim, sol)
        trial = kt * (np.sum(sim.xi * t, axis=1) + ut * dt)
        lim = mu * kn * (-h)
        wrong = 0
        for p in sol.limited:
            s = np.sign(np.sum(sol.xi[p] * t[p]))          # direction of the applied force
            if s * trial[p] >= lim[p] * (1 - 1e-9):
                assert s * ut[p] >= -1e-12 * abs(ut[p])    # slip along the force's opposite
            else:
                wrong += 1
        assert wrong == sim.limit_inconsistent - before
        stuck = sol.active == 2
        assert np.all(np.abs(trial[stuck]) <= lim[stuck] * (1 + 1e-9))
        seen += len(sol.limited)
        bad += wrong
        sim.step()
    assert seen >= 10 and sim.limit_unconverged == 0
    assert bad <= 0.1 * seen
