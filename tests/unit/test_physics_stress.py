"""Stress control, the stress recomputed independently from the velocities, the equivalence of
stress and rate control, and the Coulomb friction law at every contact."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import make_sim, scene_text

CONTACT = {"kn": 1e4, "mu": 1.0, "relaxation_time": 1e-3}
REP = {"F0": 1.0, "length": 0.05}


def dense_text(mode="stress", stress=100.0, rate=1.0, n=100, phi=0.76, contact=CONTACT):
    return scene_text(n=n, phi=phi, ratio=1.4, mode=mode, stress=stress, rate=rate,
                      contact=contact, repulsion=REP)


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
        parts = end_of_step_stresses(sim, sol, 0.0)     # recomputed from the velocities
        assert sum(parts)[1] == pytest.approx(stress, rel=1e-8)
        # bookkeeping: the reported parts add up to the total
        parts = sol.stress_hydro + sol.stress_contact + sol.stress_repulsive
        assert np.allclose(parts, sol.stress_total, rtol=1e-12, atol=1e-12 * stress)
        rec = sim.step()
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
    kn = sim.params.kn * sim.scene.particles.radius_ratio     # the largest pair stiffness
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
    # overlapping at the start: a contact from the start, with no history yet (as LF-DEM)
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
    f_on_i = sim.params.kt * sim.xi[0]          # radii 1: stiffness scale (1 + 1)/2 = 1
    overlap = 2.0 - np.linalg.norm(d)
    with h5py.File(tmp_path / "c.h5") as f:
        g = f["snapshots/000000"]
        assert abs(f_on_i @ t) > 0
        assert g["force_tangential"][0] == pytest.approx(f_on_i @ t, rel=1e-12)
        assert g["force_normal"][0] == pytest.approx(sim.params.kn * overlap, rel=1e-9)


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
    velocity parts with the forces written out here, as docs/physics.md states them (dt > 0:
    the implicit scheme's step of length dt, springs and repulsion at its end, linearised):
    - contact springs, with s = (a_i + a_j)/2: normal s kn(−h − u_n dt), tangential
      (non-sliding) −s kt(ξ + u_t dt) on j, sliding −s kt ξ (already at the limit), u_n, u_t
      the total relative velocities of the centres and of the contact points;
    - the contact dashpot on i, from total velocities: X u_n n + (Y^A (ΔU·t) + Y^B_00 ω_i +
      Y^B_10 ω_j) t, X = 4 kn τ a_i g1(λ), Y = the tangential functions times log(1/δ);
    - repulsion F0 a_i a_j/(a_i + a_j) e^(−h/λ) (1 − u_n dt/λ) for 0 < 2h/(a_i + a_j) < 0.5
      (LF-DEM's interaction range, the lubrication cutoff), its contact value under overlap;
    - lubrication stresslets of the pairs not in contact, each velocity part's booked with
      its force (LF-DEM), plus the solvent η0 γ̇ with the hydrodynamic part;
    force dipoles −r (d ⊗ F_j)_sym, all times 6π/A."""
    from hpc_lfdem.pairs import lubrication as lub
    P = sim.params
    mu, tau = P.mu, sim.scene.contact.relaxation_time
    rate, v = sol.shear_rate, sol.v
    rad, pi, pj = sim.radius_all, sim.pi, sim.pj
    r, n, t, h, un, ut = pair_kinematics(sim, sol)
    s = 0.5 * (rad[pi] + rad[pj])
    kn, kt = P.kn * s, P.kt * s
    lam = rad[pj] / rad[pi]
    c = h < 0
    fc = np.zeros_like(n)
    fc[c] += (kn[c] * (-h[c] - un[c] * dt))[:, None] * n[c]
    # the solve's own contact states: implicit (stuck) ones, and explicit ones at the limit
    # (sliding, or made sliding in this step because their end-of-step spring exceeded it)
    xi_t = np.sum(sol.xi * t, axis=1)
    stuck = c & (sol.active == 2)
    slide = c & (sol.active == 1) & (mu > 0)
    if dt > 0:
        assert np.all(np.isin(np.flatnonzero(slide), np.flatnonzero(sim.state == 3))
                      | np.isin(np.flatnonzero(slide), sol.limited))
    fc[stuck] -= (kt[stuck] * (xi_t[stuck] + ut[stuck] * dt))[:, None] * t[stuck]
    fc[slide] -= (kt[slide] * xi_t[slide])[:, None] * t[slide]
    # dashpot (force on i, so −it on j), from total velocities
    omega = v[:, 2] - 0.5 * rate
    vrel = v[pj, :2] - v[pi, :2]
    vrel[:, 0] += rate * (sim.pos_all[pj, 1] - sim.pos_all[pi, 1])
    g1 = 2 * lam**2 / (1 + lam) ** 3
    lg = np.log(1 / sim.scene.lubrication.delta)
    ya = rad[pi] * (4 / 15) * lam * (2 + lam + 2 * lam**2) / (1 + lam) ** 3 * lg
    gb = lambda x: -(1 / 5) * x * (4 + x) / (1 + x) ** 2     # noqa: E731, JO's g2 of Y^B
    b0 = (2 / 3) * rad[pi] ** 2 * gb(lam) * lg
    b1 = (2 / 3) * rad[pj] ** 2 * gb(1 / lam) * lg
    dash_n = 4 * P.kn * tau * rad[pi] * g1 * un
    dash_t = ya * np.sum(vrel * t, axis=1) + b0 * omega[pi] + b1 * omega[pj]
    fc[c] -= dash_n[c, None] * n[c] + dash_t[c, None] * t[c]
    rep = sim.scene.repulsion
    amp = rep.F0 * rad[pi] * rad[pj] / (rad[pi] + rad[pj])
    fr = np.where(h <= 0, amp, amp * np.exp(-np.maximum(h, 0) / rep.length))
    cut = 2 * h >= 0.5 * (rad[pi] + rad[pj])      # reach: the lubrication cutoff 0.5
    near = (h > 0) & ~cut
    fr[near] *= 1.0 - un[near] * dt / rep.length
    fr[cut] = 0.0
    frep = fr[:, None] * n

    def dipoles(f):
        return -np.array([np.sum(r * n[:, 0] * f[:, 0]),
                          np.sum(r * 0.5 * (n[:, 0] * f[:, 1] + n[:, 1] * f[:, 0])),
                          np.sum(r * n[:, 1] * f[:, 1])])

    parts = [np.zeros(3), np.zeros(3), np.zeros(3)]
    vels = [(rate * sol.v_rp, rate), (sol.v_ri - sol.v_rep, 0.0), (sol.v_rep, 0.0)]
    coefs = np.zeros(lub.N_SLOTS)
    cut = sim.scene.lubrication.cutoff
    for p in np.flatnonzero((2 * h / (rad[pi] + rad[pj]) < cut) & ~c):
        i, j = pi[p], pj[p]
        lub.coefficients(rad[i], rad[j], h[p], True, sim.scene.lubrication.delta, coefs)
        for k, (vk, rk) in enumerate(vels):
            lub.stresslet(n[p, 0], n[p, 1], coefs, np.concatenate([vk[i], vk[j]]), rk,
                          parts[k])
    k = 6 * math.pi / sim.area
    hydro = k * parts[0] + np.array([0.0, rate, 0.0])
    if check_limit:     # the limit holds for the forces applied in the step, not only for ξ
        fs = fc.copy()
        fs[c] += dash_n[c, None] * n[c] + dash_t[c, None] * t[c]
        ftan = np.abs(np.sum(fs * t, axis=1))
        # h is a difference of coordinates ~30: round-off 1e-13 L on it (see _check_coulomb)
        tol = mu * kn[c] * 1e-13 * max(sim.lx, sim.ly)
        assert np.all(ftan[c] <= mu * kn[c] * (-h[c]) * (1 + 1e-9) + tol)
    return hydro, k * (parts[1] + dipoles(fc)), k * (parts[2] + dipoles(frep))


STEP_LIMIT = dict(CONTACT, coulomb_limit="step")


def dense_solves(contact, steps=80, scheme="implicit"):
    """(sim, dt, the step's solve) over `steps` steps of a dense σ = 10 packing (N = 150,
    φ = 0.78) after 30 steps of start-up; the step is taken after each yield. dt = 0 under
    the explicit scheme (its solve does not depend on dt)."""
    sim = make_sim(dense_text(stress=10.0, phi=0.78, n=150, contact=contact),
                   overrides=[f"run.scheme={scheme}"])
    # start-up: the explicit scheme's steps are shorter (its dt rule sees every contact's
    # slip); 160 steps give it sliding contacts (seen from step ~100)
    for _ in range(30 if scheme == "implicit" else 160):
        sim.step()
    for _ in range(steps):
        dt = sim.dt_next if scheme == "implicit" else 0.0
        yield sim, dt, sim.solve(dt=dt)
        sim.step()


@pytest.mark.parametrize("scheme,limit", [("explicit", "history"), ("implicit", "history"),
                                          ("implicit", "step")])
def test_stresses_of_a_step_match_the_forces_it_applies(scheme, limit):
    # recomputed from the forces actually applied, part by part: the dashpot's r ⊗ F, the
    # stresslets booked by force, and under the implicit scheme the end-of-step parts of
    # springs and repulsion (on the code without the implicit repulsion stress, or with the
    # kn·dt term doubled, this fails). With contact.coulomb_limit = "step" those forces also
    # respect the Coulomb limit.
    with_limited = with_sliding = 0
    for sim, dt, sol in dense_solves(dict(CONTACT, coulomb_limit=limit), scheme=scheme):
        assert (sim.state == 2).sum() > 10
        with_sliding += (sim.state == 3).sum() > 0
        with_limited += len(sol.limited) > 0
        hydro, cont, rep = end_of_step_stresses(sim, sol, dt, check_limit=limit == "step")
        scale = 10.0
        np.testing.assert_allclose(sol.stress_contact, cont, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(sol.stress_repulsive, rep, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(sol.stress_hydro, hydro, rtol=0, atol=1e-9 * scale)
        assert (hydro + cont + rep)[1] == pytest.approx(10.0, rel=1e-9)
    assert with_sliding >= 10          # sliding contacts were among them
    # with "step", solves in which contacts over the Coulomb limit were made sliding were
    # among them; with "history" there are none
    assert with_limited >= 5 if limit == "step" else with_limited == 0


def test_coulomb_correction_equals_a_fresh_solve():
    # the Woodbury correction (friction.py) against a new factorisation of the changed
    # system: the same solve with the limited contacts given as sliding at the limit
    checked = 0
    for sim, dt, sol in dense_solves(STEP_LIMIT, scheme="implicit"):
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
    sim = make_sim(text + f'[run]\nintegrator = "{integrator}"\nscheme = "implicit"\n')
    for _ in range(30):
        sim.step()
    seen = bad = 0
    for _ in range(80):
        dt = sim.dt_next * (0.5 if integrator == "midpoint" else 1.0)
        before = sim.limit_inconsistent
        sol = sim.solve(dt=dt)
        r, n, t, h, un, ut = pair_kinematics(sim, sol)
        s = 0.5 * (sim.radius_all[sim.pi] + sim.radius_all[sim.pj])   # stiffness scale
        trial = sim.params.kt * s * (np.sum(sim.xi * t, axis=1) + ut * dt)
        lim = sim.params.mu * sim.params.kn * s * (-h)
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
