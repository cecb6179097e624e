"""Two-sphere physics: squeeze (normal) and shear (tangential) lubrication against the
regularised Jeffrey–Onishi leading terms, repulsion, contact spring, and switching terms off.

Units: 6πη0 = 1, small radius 1. One-body Stokes drag: a (translation), 4a³/3 (rotation).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import dense_matrix, make_sim, pair_positions, scene_text

DELTA = 1e-3


# ---- JO (1984) leading-term g-functions, written here independently of the engine --------
# Jeffrey & Onishi, J. Fluid Mech. 139 (1984) 261, eqs. for X^A, Y^A, Y^B, Y^C; λ = a1/a0.
def g1_xa(l):
    return 2 * l**2 / (1 + l) ** 3


def g2_ya(l):
    return 4 / 15 * l * (2 + l + 2 * l**2) / (1 + l) ** 3


def g2_yb(l):
    return -1 / 5 * l * (4 + l) / (1 + l) ** 2


def g2_yc(l):
    return 2 / 5 * l / (1 + l)


def g4_yc(l):
    return 4 / 5 * l**2 / (1 + l) ** 4


def xi_e(a0, a1, h):
    """Regularised reduced gap ξe = max(2h/(a0+a1), 0) + δ."""
    return max(2 * h / (a0 + a1), 0.0) + DELTA


def jo_monolayer_resistance(a0, a1, h, d, tangential=True):
    """6×6 resistance (force on fluid = R·V, V = (U0x, U0y, Ω0z, U1x, U1y, Ω1z)) built from
    the full 3-D two-sphere tensors of JO 1984 eq. (1.6),
        A_ab = X^A_ab dd + Y^A_ab (I − dd),  B_ab = Y^B_ab ε·d,  C_ab = Y^C_ab (I − dd) (+X^C),
        F_a = −(A_ab U_b + B̃_ab Ω_b),  L_a = −(B_ab U_b + C_ab Ω_b),  B̃_ab = B_ba^T,
    with dimensional prefactors (6πμ = 1) (a_a+a_b)/2 for A, (a_a+a_b)²/6 for B and
    (a_a+a_b)³/6 for C (i.e. 6πμa, 4πμa², 8πμa³ for a = b; the B one checked against
    Goldman–Cox–Brenner's wall torque 8πμa²·(1/10)ln(1/ξ) in the limit λ → ∞), then
    restricted to the monolayer degrees of freedom (U_x, U_y, Ω_z)."""
    lam = a1 / a0
    q = 1.0 / xi_e(a0, a1, h)
    lg = math.log(q) if tangential else 0.0
    # dimensionless JO functions, indices 0/1 for spheres 1/2 of JO
    XA = np.array([[g1_xa(lam), -2 / (1 + lam) * g1_xa(lam)],
                   [-2 / (1 + lam) * g1_xa(lam), g1_xa(1 / lam)]]) * q
    YA = np.array([[g2_ya(lam), -2 / (1 + lam) * g2_ya(lam)],
                   [-2 / (1 + lam) * g2_ya(lam), g2_ya(1 / lam)]]) * lg
    YB = np.array([[g2_yb(lam), -4 / (1 + lam) ** 2 * g2_yb(lam)],
                   [4 * lam**2 / (1 + lam) ** 2 * g2_yb(1 / lam), -g2_yb(1 / lam)]]) * lg
    YC = np.array([[g2_yc(lam), g4_yc(lam)], [g4_yc(lam), g2_yc(1 / lam)]]) * lg
    a = (a0, a1)
    d3 = np.array([d[0], d[1], 0.0])
    dd = np.outer(d3, d3)
    eps = np.zeros((3, 3, 3))
    eps[0, 1, 2] = eps[1, 2, 0] = eps[2, 0, 1] = 1.0
    eps[0, 2, 1] = eps[2, 1, 0] = eps[1, 0, 2] = -1.0
    epsd = np.einsum("ijk,k->ij", eps, d3)
    R = np.zeros((12, 12))      # (U0, Ω0, U1, Ω1) in 3-D
    for i in range(2):
        for j in range(2):
            s = a[i] + a[j]
            A = s / 2 * (XA[i, j] * dd + YA[i, j] * (np.eye(3) - dd))
            B = s**2 / 6 * YB[i, j] * epsd
            Bt = (s**2 / 6 * YB[j, i] * epsd).T
            C = s**3 / 6 * YC[i, j] * (np.eye(3) - dd)
            R[6 * i:6 * i + 3, 6 * j:6 * j + 3] = A
            R[6 * i:6 * i + 3, 6 * j + 3:6 * j + 6] = Bt
            R[6 * i + 3:6 * i + 6, 6 * j:6 * j + 3] = B
            R[6 * i + 3:6 * i + 6, 6 * j + 3:6 * j + 6] = C
    keep = [0, 1, 5, 6, 7, 11]
    return R[np.ix_(keep, keep)]


def drag(a0, a1):
    return np.diag([a0, a0, 4 / 3 * a0**3, a1, a1, 4 / 3 * a1**3])


def squeeze_velocities(a0, a1, X, F):
    """Closed form of the 1-D problem along d: (a0 + X) u0 − X u1 = −F, −X u0 + (a1 + X) u1 = F
    (force F pushing the spheres apart). Returns (u0, u1)."""
    det = a0 * a1 + X * (a0 + a1)
    return -F * a1 / det, F * a0 / det


def actual_geometry(sim):
    """(d, h) of the pair from the positions the engine holds (round-off in placing the
    spheres in a box ~70 wide moves h by ~1e-14, which matters at ξ ~ 1e-3 and 1e-10)."""
    r = sim.pos[1] - sim.pos[0]
    dist = np.linalg.norm(r)
    return r / dist, dist - sim.radius[0] - sim.radius[1]


def xa(a0, a1, h):
    return a0 * g1_xa(a1 / a0) / xi_e(a0, a1, h)


RATIOS = [1.0, 1.4]
GAPS = [0.05, 0.01, 1e-4, -0.003]       # last: overlapping (contact off): ξe = δ


@pytest.mark.parametrize("ratio", RATIOS)
@pytest.mark.parametrize("h", GAPS)
@pytest.mark.parametrize("model", ["normal", "tangential"])
def test_squeeze_external_force_matches_closed_form(ratio, h, model):
    """Equal and opposite external forces along the line of centres, pushing the spheres
    together: only X^A acts (d × U = 0, so no Y^B coupling), two 1-D drag + squeeze equations."""
    text = scene_text(ratio=ratio, lubrication=model)
    a0, a1 = 1.0, ratio
    pos, rad, d = pair_positions(text, a0, a1, h, (math.cos(0.7), math.sin(0.7)))
    sim = make_sim(text, pos, rad)
    d, h = actual_geometry(sim)
    F = 0.37
    ext = np.zeros((2, 3))
    ext[0, :2] = F * d           # towards sphere 1
    ext[1, :2] = -F * d
    sol = sim.solve(external=ext)
    u0, u1 = squeeze_velocities(a0, a1, xa(a0, a1, h), -F)     # −F: pushing together
    expect = np.array([[*(u0 * d), 0.0], [*(u1 * d), 0.0]])
    assert np.allclose(sol.v_ri[:2], expect, rtol=0, atol=1e-10 * abs(u0) + 1e-15)
    # the approach speed is the regularised squeeze mobility, not the free-drag one
    rel = (sol.v_ri[1, :2] - sol.v_ri[0, :2]) @ d
    assert rel == pytest.approx(-F * (a0 + a1) / (a0 * a1 + xa(a0, a1, h) * (a0 + a1)),
                                rel=1e-10)


@pytest.mark.parametrize("ratio", RATIOS)
@pytest.mark.parametrize("h", GAPS)
def test_shear_past_each_other_matches_jo_matrix(ratio, h):
    """External forces perpendicular to the line of centres and torques: the velocities solve
    (drag + JO 6×6) V = F, the JO matrix built in this test from the 3-D tensors."""
    text = scene_text(ratio=ratio, lubrication="tangential")
    a0, a1 = 1.0, ratio
    ang = 2.1
    pos, rad, d = pair_positions(text, a0, a1, h, (math.cos(ang), math.sin(ang)))
    sim = make_sim(text, pos, rad)
    d, h = actual_geometry(sim)
    t = np.array([-d[1], d[0]])
    ext = np.zeros((2, 3))
    ext[0, :2], ext[0, 2] = 0.8 * t, 0.3
    ext[1, :2], ext[1, 2] = -0.5 * t + 0.1 * d, -0.7
    sol = sim.solve(external=ext)
    M = drag(a0, a1) + jo_monolayer_resistance(a0, a1, h, d)
    expect = np.linalg.solve(M, ext.ravel()).reshape(2, 3)
    scale = np.abs(expect).max()
    assert np.allclose(sol.v_ri[:2], expect, rtol=0, atol=1e-10 * scale)
    # and the assembled PETSc matrix is that matrix
    A = dense_matrix(sim.solver.A)
    assert np.allclose(A, M, rtol=0, atol=1e-12 * np.abs(M).max())


def test_tangential_model_off_leaves_only_squeeze():
    """lubrication.model = "normal": a tangential force meets drag only."""
    text = scene_text(ratio=1.4, lubrication="normal")
    pos, rad, d = pair_positions(text, 1.0, 1.4, 0.01, (1.0, 0.0))
    sim = make_sim(text, pos, rad)
    d, h = actual_geometry(sim)
    ext = np.zeros((2, 3))
    ext[0, 1], ext[1, 2] = 0.5, 0.2
    sol = sim.solve(external=ext)
    assert np.allclose(sol.v_ri[:2], [[0, 0.5 / 1.0, 0], [0, 0, 0.2 / (4 / 3 * 1.4**3)]],
                       rtol=0, atol=1e-14)


def test_no_lubrication_beyond_cutoff():
    """ξ = 2h/(a0+a1) ≥ ξ_max = 0.5: the pair is free (drag only)."""
    text = scene_text(ratio=1.0)
    pos, rad, d = pair_positions(text, 1.0, 1.0, 0.51, (0.0, 1.0))
    sim = make_sim(text, pos, rad)
    d, h = actual_geometry(sim)
    ext = np.zeros((2, 3))
    ext[0, :2] = d
    sol = sim.solve(external=ext)
    assert np.allclose(sol.v_ri[:2], [[*d, 0], [0, 0, 0]], rtol=0, atol=1e-15)


# ---- repulsion and contact springs (rate-independent part v_ri; rate mode, no external) ----
REP = {"F0": 1.0, "length": 0.05}


@pytest.mark.parametrize("ratio", RATIOS)
@pytest.mark.parametrize("h", [0.02, 0.1, 0.2])
def test_repulsion_exponential_drives_squeeze(ratio, h):
    """Repulsion F0 a0 a1/(a0 + a1) exp(−h/λ) (LF-DEM's RepulsiveForce) pushes the spheres
    apart along d; with normal lubrication the separation speed is the closed-form squeeze
    solution."""
    text = scene_text(ratio=ratio, lubrication="normal", repulsion=REP)
    a0, a1 = 1.0, ratio
    pos, rad, d = pair_positions(text, a0, a1, h, (0.6, 0.8))
    sim = make_sim(text, pos, rad)
    d, h = actual_geometry(sim)
    sol = sim.solve()
    F = REP["F0"] * a0 * a1 / (a0 + a1) * math.exp(-h / REP["length"])
    assert sol.f_ri[0, :2] == pytest.approx(-F * d, rel=1e-13, abs=1e-300)
    assert sol.f_ri[1, :2] == pytest.approx(F * d, rel=1e-13, abs=1e-300)
    u0, u1 = squeeze_velocities(a0, a1, xa(a0, a1, h), F)
    assert np.allclose(sol.v_ri[:2, :2], [u0 * d, u1 * d], rtol=0, atol=1e-10 * abs(u0))
    assert sol.fn[0] == pytest.approx(F, rel=1e-13)


@pytest.mark.parametrize("h", [-1e-3, -0.02])
def test_repulsion_saturates_at_contact_value_under_overlap(h):
    """Overlapping spheres: the repulsion stays at its contact value F0 a a/(a + a) = F0/2."""
    text = scene_text(ratio=1.0, lubrication=None, repulsion={"F0": 2.5, "length": 0.05})
    pos, rad, d = pair_positions(text, 1.0, 1.0, h, (1.0, 0.0))
    sim = make_sim(text, pos, rad)
    d, h = actual_geometry(sim)
    sol = sim.solve()
    assert sol.f_ri[1, :2] == pytest.approx(1.25 * d, rel=1e-14)
    # no lubrication, no contact: each sphere moves at F/drag
    assert np.allclose(sol.v_ri[:2, :2], [-1.25 * d, 1.25 * d], rtol=0, atol=1e-13)


@pytest.mark.parametrize("ratio", RATIOS)
def test_contact_spring_normal_force_and_dashpot(ratio):
    """Overlap |h|: spring kn (a0 + a1)/2 |h| apart (LF-DEM's scaled stiffness); in contact
    no lubrication, the dashpot's normal resistance 4 kn τ a0 g1_XA(a1/a0) in its place
    (LF-DEM's ContactDashpot: X^A with 1/ξ replaced by 4 kn τ)."""
    kn, tau = 1e4, 1e-3
    text = scene_text(ratio=ratio, lubrication="normal",
                      contact={"kn": kn, "mu": 1.0, "relaxation_time": tau})
    a0, a1, h = 1.0, ratio, -2e-3
    pos, rad, d = pair_positions(text, a0, a1, h, (0.28, -0.96))
    sim = make_sim(text, pos, rad)
    d, h = actual_geometry(sim)
    sol = sim.solve()
    F = kn * 0.5 * (a0 + a1) * abs(h)
    assert sol.f_ri[1, :2] == pytest.approx(F * d, rel=1e-12)
    assert sol.fn[0] == pytest.approx(F, rel=1e-12)
    assert sol.active[0] == 1
    lam = a1 / a0
    u0, u1 = squeeze_velocities(a0, a1, 4 * kn * tau * a0 * 2 * lam**2 / (1 + lam)**3, F)
    assert np.allclose(sol.v_ri[:2, :2], [u0 * d, u1 * d], rtol=0, atol=1e-10 * abs(u0))
    keys, state, fn, ft = sim.contacts()
    assert keys.tolist() == [[0, 1]]
    assert fn[0] == pytest.approx(F, rel=1e-12)
    assert ft[0] == 0.0


def test_no_contact_block_means_no_contact_force():
    """Without [contact] overlapping spheres feel no spring, no dashpot (and are not counted
    as contacts); without [repulsion] no repulsion either."""
    text = scene_text(ratio=1.0, lubrication=None)
    pos, rad, d = pair_positions(text, 1.0, 1.0, -0.05, (1.0, 0.0))
    sim = make_sim(text, pos, rad)
    d, h = actual_geometry(sim)
    sol = sim.solve()
    assert np.all(sol.f_ri == 0.0) and np.all(sol.f_rp == 0.0)
    assert np.all(sol.v == 0.0)
    assert np.all(sol.active == 0)
    assert len(sim.contacts()[0]) == 0
    assert np.all(sol.stress_contact == 0.0) and np.all(sol.stress_repulsive == 0.0)
    # the same geometry with [contact] does push
    text_c = scene_text(ratio=1.0, lubrication=None, contact={"kn": 1e4})
    sol_c = make_sim(text_c, pos, rad).solve()
    assert sol_c.f_ri[1, 0] == pytest.approx(1e4 * 0.05, rel=1e-12)
