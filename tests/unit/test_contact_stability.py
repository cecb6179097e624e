"""Stability of the contact springs at the adaptive time step, under the implicit scheme
(run.scheme = "implicit", the stabilised variant; LF-DEM's explicit scheme is the default).

A stuck contact relaxes its tangential spring through the rotation of the two spheres, an
overdamped mode with time τ = ζ/k (rotational resistance over spring stiffness, here a few
1e-4). The adaptive step (disp_max over the largest velocity) can be several τ: explicit Euler
then multiplies ξ by (1 − dt/τ) < −1 each step (sign flips, growth until the Coulomb limit, a
spurious sliding contact). The engine takes the spring at the end of the step (backward
Euler): ξ → ξ / (1 + dt/τ), monotonic for any dt.

The normal spring likewise: in a jammed packing the velocities fall, the adaptive step grows
past the normal mode's relaxation time, and an explicit spring then makes the packing rattle
at the disp_max limit forever (γ̇ ~ 1e-3 flipping sign each step) instead of coming to rest.
The engine adds the spring's end-of-step part, kn dt (relative normal velocity), to the
resistance, like a dashpot of coefficient kn dt."""
import numpy as np
import pytest

from conftest import make_sim as _make_sim
from conftest import scene_text


def make_sim(text, pos=None, radii=None, overrides=None):
    return _make_sim(text, pos, radii, ["run.scheme=implicit"] + list(overrides or []))


def _stuck_pair(xi0):
    text = scene_text(n=2, phi=0.002, ratio=1.0, small_share=1.0, mode="rate", rate=1e-9,
                      lubrication="normal", contact={"kn": 1e4, "mu": 10.0},
                      extra="[run]\ndisp_max = 0.1\n")
    # overlap 0.01 along x; the squeeze lubrication (1/δ in contact) keeps the normal mode slow
    sim = make_sim(text, [[20.0, 20.0], [21.99, 20.0]], [1.0, 1.0])
    t = np.array([0.0, 1.0])            # tangent ẑ × d for d = +x
    sim.xi[0] = xi0 * t
    sim.state[0] = 2
    return sim, t


def test_stuck_contact_spring_relaxes_monotonically_at_large_steps():
    sim, t = _stuck_pair(1e-2)
    # rotational relaxation with drag only (the normal model adds no rotational lubrication):
    # torque kt a ξ against the rotational drag 4a³/3 of each sphere, τ ≤ (4/3)/kt
    tau = (4.0 / 3.0) / sim.params.kt
    values, dts = [sim.xi[0] @ t], []
    for _ in range(8):
        sim.step()
        if sim.state[0] == 0:      # the normal spring has pushed the pair apart: done
            break
        values.append(sim.xi[0] @ t)
        dts.append(sim.dt)
        assert sim.state[0] == 2   # never pushed to the Coulomb limit
    assert len(dts) >= 1 and dts[0] > 2.0 * tau   # long enough to destabilise explicit Euler
    assert np.all(np.array(values) > 0)           # no sign flip
    assert np.all(np.diff(values) < 0)            # strictly decreasing


def test_explicit_spring_at_the_same_step_would_flip():
    """The same pair solved with the springs as they are (dt = 0 in the solve): one step of
    the contact points' relative tangential velocity carries ξ past −ξ0 (flip and growth),
    showing that the test above can fail."""
    sim, t = _stuck_pair(1e-2)
    sol = sim.solve(dt=0.0)
    dt = sim.time_step(sol)
    v = sol.v
    u_t = t @ (v[1, :2] - v[0, :2]) - v[0, 2] - v[1, 2]     # radii 1, no flow (γ̇ = 1e-9)
    assert 1e-2 + u_t * dt < -1e-2


def test_normal_spring_is_backward_euler():
    """Two equal spheres overlapping by h0 along x, no flow: the solve at step length D gives
    the relative normal velocity of backward Euler, ḣ = 2 kn (−h0) / (a + 2 (c + kn D))
    (drag a = 1; in contact no lubrication, the dashpot's normal coefficient c = 4 kn τ
    g1_XA(1) a = kn τ), so h0 + ḣ D = h0 / (1 + λ D) with λ = 2 kn / (a + 2 c), to 1e-10.
    At D = 0.5, λD ≈ 9.6: the explicit spring (dt = 0 in the solve) would carry h past
    −8 h0."""
    text = scene_text(n=2, phi=0.002, ratio=1.0, small_share=1.0, mode="rate", rate=1e-9,
                      lubrication="normal", contact={"kn": 1e4, "mu": 1.0})
    h0 = -0.002
    sim = make_sim(text, [[20.0, 20.0], [22.0 + h0, 20.0]], [1.0, 1.0])
    kn, dash = sim.params.kn, sim.params.kn * 1e-3       # scene's τ = 1e-3
    big = 0.5
    owner = np.argsort(sim.gid)
    def hdot(dt):
        v = sim.solve(dt=dt).v[owner]
        return v[1, 0] - v[0, 0]
    expect = 2.0 * kn * (-h0) / (1.0 + 2.0 * (dash + kn * big))
    assert abs(hdot(big) - expect) <= 1e-10 * abs(expect)
    lam = 2.0 * kn / (1.0 + 2.0 * dash)
    assert lam * big > 9.0
    assert abs((h0 + hdot(big) * big) - h0 / (1.0 + lam * big)) <= 1e-10 * abs(h0)
    assert h0 + hdot(0.0) * big > -8.0 * h0          # explicit: sign flip and growth


def test_jammed_packing_comes_to_rest():
    """A packing above jamming (N = 100, φ = 0.84, μ = 100) under a stress σ = 1 it can hold
    comes to rest: over the last 50 of 400 steps |γ̇| < 1e-6 (measured ~7e-9; with explicit
    normal springs it stays at ~1e-3, flipping sign nearly every step), with the step held at
    run.dt_max once the velocities have fallen."""
    text = scene_text(n=100, phi=0.84, ratio=1.4, mode="stress", stress=1.0,
                      contact={"kn": 1e4, "mu": 100.0}, repulsion={"F0": 1.0, "length": 0.05})
    sim = make_sim(text, overrides=["run.dt_max=1.0"])
    rates, dts = [], []
    for _ in range(400):
        rates.append(sim.step().shear_rate)
        dts.append(sim.dt)
    assert np.abs(rates[-50:]).max() < 1e-6, np.abs(rates[-50:]).max()
    # at rest the displacement rule alone lets dt grow without bound (to 1e289 in a long
    # run, where kn dt overflows); run.dt_max bounds it, and the packing stays at rest
    assert max(dts) == 1.0 and dts[-1] == 1.0


def test_sliding_contact_that_reverses_sticks_where_it_stopped():
    """contact.update_history for a contact along d = +x (tangent ±y), overlap 1e-4, μ = 0.5,
    kn = 1e4, kt = 5e3: the Coulomb limit is |ξ| = μ kn |h| / kt = 1e-4. A sliding contact at
    ξ = −1e-4 carried by a slip of +3e-4 in one step (past the opposite limit) sticks at its old
    history, non-sliding; the same slip on a contact that was not sliding ends at the +limit,
    sliding; a sliding contact slipping on the same way stays sliding at the limit."""
    from hpc_lfdem.pairs import contact
    kn, kt, mu, h = 1e4, 5e3, 0.5, -1e-4
    lim = mu * kn * (-h) / kt
    v = np.zeros(6)
    v[4] = 3e-4          # sphere 1 moves +y: contact points slip +3e-4 in dt = 1

    def run(xi0, was_sliding, slip=v):
        xi = np.array([0.0, xi0])
        st, _ = contact.update_history(1.0, 1.0, 1.0, 0.0, 1.0, 0.0, h, xi, slip, 0.0, 1.0,
                                       kn, kt, mu, was_sliding)
        return st, xi

    st, xi = run(-lim, True)
    assert st == contact.NON_SLIDING and np.allclose(xi, [0.0, -lim], rtol=0, atol=1e-15)
    st, xi = run(-lim, False)
    assert st == contact.SLIDING and np.isclose(xi[1], lim, rtol=1e-12)
    st, xi = run(lim, True)
    assert st == contact.SLIDING and np.isclose(xi[1], lim, rtol=1e-12)


def test_light_sliding_contacts_do_not_chatter():
    """A light packing (N = 500, φ = 0.83, μ = 0.5, σ = 1; overlaps ~2e-4, so the elastic range
    4 μ |h| ~ 4e-4 is shorter than the slip of up to disp_max = 2e-3 a step) comes to rest:
    over steps 300–400 fewer than 0.5 % of the contacts reverse their tangential history from
    one step to the next, and |γ̇| < 1e-6 over the last 50. Measured 0.007 % and 7e-9; without
    the stick-on-reversal rule 3.7 % (sliding contacts flipping between the two Coulomb limits
    every step) and 1e-5."""
    text = scene_text(n=500, phi=0.83, ratio=1.4, mode="stress", stress=1.0,
                      contact={"kn": 1e4, "mu": 0.5}, repulsion={"F0": 1.0, "length": 0.05})
    sim = make_sim(text)
    rates = []
    seen = flips = 0
    for k in range(400):
        key = sim.gid_all[sim.pi] * sim.n_total + sim.gid_all[sim.pj]
        touching = sim.state >= 2
        before = dict(zip(key[touching].tolist(), sim.xi[touching].copy()))
        rates.append(sim.step().shear_rate)
        if k < 300:
            continue
        key = sim.gid_all[sim.pi] * sim.n_total + sim.gid_all[sim.pj]
        for kk, x in zip(key[sim.state >= 2].tolist(), sim.xi[sim.state >= 2]):
            if kk in before:
                seen += 1
                flips += float(x @ before[kk]) < 0.0
    assert seen > 10000
    assert flips < 0.005 * seen, (flips, seen)
    assert np.abs(rates[-50:]).max() < 1e-6, np.abs(rates[-50:]).max()


def test_repulsion_is_backward_euler():
    """Two equal spheres at gap h0 = λ, not touching, no flow: the solve at step length D gives
    ḣ = 2 F / (a + 2 (X^A + F D / λ)), F = F0 a a/(a + a) exp(−h0/λ) (LF-DEM's prefactor, 1/2
    for a = 1): the repulsion taken at the end of the step, linearised (|dF/dh| = F/λ),
    to 1e-10. Explicit, a rattler held by repulsion alone
    relaxes at λ_r = 2 (F/λ) / (a + 2 X^A) ≈ 1.4 here and would oscillate for D > 2/λ_r."""
    from hpc_lfdem.pairs import lubrication
    text = scene_text(n=2, phi=0.002, ratio=1.0, small_share=1.0, mode="rate", rate=1e-9,
                      lubrication="normal", repulsion={"F0": 1.0, "length": 0.05})
    lam, h0, big = 0.05, 0.05, 5.0
    sim = make_sim(text, [[20.0, 20.0], [22.0 + h0, 20.0]], [1.0, 1.0])
    c = np.zeros(lubrication.N_SLOTS)
    lubrication.coefficients(1.0, 1.0, h0, False, 1e-3, c)
    force = 0.5 * np.exp(-h0 / lam)
    owner = np.argsort(sim.gid)
    v = sim.solve(dt=big).v[owner]
    expect = 2.0 * force / (1.0 + 2.0 * (c[0] + force * big / lam))
    assert abs((v[1, 0] - v[0, 0]) - expect) <= 1e-10 * expect
    v0 = sim.solve(dt=0.0).v[owner]
    assert abs((v0[1, 0] - v0[0, 0]) - 2.0 * force / (1.0 + 2.0 * c[0])) <= 1e-10 * expect
    assert big * 2.0 * (force / lam) / (1.0 + 2.0 * c[0]) > 2.0


def test_max_sliding_speed_is_the_contact_point_slip():
    # two touching spheres (radii 1, 1.4) marked sliding, random velocities and shear: the
    # slip speed of the contact points, |(U_j − U_i)·t − (a_i ω_i + a_j ω_j)| with total
    # velocities (affine U = γ̇ y e_x, ω = ω_na − γ̇/2), written out here
    from hpc_lfdem import assembly
    rng = np.random.default_rng(3)
    pos = np.array([[5.0, 5.0], [5.0 + 2.39 * np.cos(0.8), 5.0 + 2.39 * np.sin(0.8)]])
    rad = np.array([1.0, 1.4])
    pi, pj = np.array([0]), np.array([1])
    for state, expect_zero in ((3, False), (2, True)):
        v = rng.normal(size=(2, 3))
        rate = 0.6
        got = assembly.max_sliding_speed(pos, rad, pi, pj, np.array([state], np.int8), v,
                                         -0.5 * rate, rate)
        d = (pos[1] - pos[0]) / np.linalg.norm(pos[1] - pos[0])
        t = np.array([-d[1], d[0]])
        du = v[1, :2] - v[0, :2] + np.array([rate * (pos[1, 1] - pos[0, 1]), 0.0])
        w = rad[0] * (v[0, 2] - 0.5 * rate) + rad[1] * (v[1, 2] - 0.5 * rate)
        slip = abs(du @ t - w)
        assert got == (0.0 if expect_zero else pytest.approx(slip, rel=1e-13))


def test_coulomb_kernels_classify_the_trial():
    # two touching spheres along x (t = e_y), overlap 1e-3: the limit μ kn (−h) = 10 with
    # μ = 1, kn = 1e4, kt = 5e3; ξ_t = 1e-3 (spring 5) and the slip u_t = v_j,y sets the trial
    from hpc_lfdem import assembly
    from hpc_lfdem.params import pair_params
    from hpc_lfdem import scene
    params = pair_params(scene.load(None, ["contact.kn=1e4", "contact.mu=1.0"]))
    pos = np.array([[5.0, 5.0], [5.0 + 2.4 - 1e-3, 5.0]])
    rad = np.array([1.0, 1.4])
    pi, pj = np.array([0]), np.array([1])
    xi = np.array([[0.0, 1e-3]])
    dt = 1e-3
    for slip, excess, verdict_plus in ((2.0, 1, 0), (0.5, 0, 1), (-4.0, -1, 2), (0.0, 0, 1)):
        v = np.zeros((2, 3))
        v[1, 1] = slip                      # kt (ξ_t + u_t dt) = 5 + 5 slip
        sign = np.zeros(1, np.int64)
        n = assembly.coulomb_excess(pos, rad, pi, pj, params, xi, np.array([2], np.int8), v,
                                    0.0, dt, sign)
        assert (n, sign[0]) == (abs(excess), excess)
        out = np.zeros(1, np.int64)
        assembly.limit_verdicts(pos, rad, pi, pj, params, xi, np.array([0]), np.array([1]),
                                v, 0.0, dt, out)
        assert out[0] == verdict_plus
