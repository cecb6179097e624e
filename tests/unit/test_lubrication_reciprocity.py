"""Consistency of the lubrication strain terms with the resistance (reciprocal theorem) and
with the squeeze flow they model."""
import numpy as np
import pytest

from hpc_lfdem.pairs import lubrication as lub

PAIRS = [(1.0, 1.0), (1.0, 1.4), (1.4, 1.0)]


def _pair(a0, a1, h, tangential, theta):
    dx, dy = np.cos(theta), np.sin(theta)
    c = np.zeros(lub.N_SLOTS)
    lub.coefficients(a0, a1, h, tangential, 1e-3, c)
    ge = np.zeros(6)
    lub.strain_forcing(dx, dy, c, ge)
    return dx, dy, c, ge


@pytest.mark.parametrize("a0,a1", PAIRS)
@pytest.mark.parametrize("tangential", [False, True])
def test_stresslet_of_velocities_is_adjoint_of_strain_forcing(a0, a1, tangential):
    """Reciprocal theorem: the stresslet −G·V contracted with E (E:S = S_xy for simple
    shear at γ̇ = 1) equals −GE·V for every V, i.e. the stresslet and the strain forcing are
    the two off-diagonal blocks of one symmetric grand resistance matrix. It holds for every
    V of equal spheres and for translations of unequal ones; for their rotations LF-DEM (and
    so the engine) takes the stresslet from Y^M where the torque from the strain has Y^H
    (docs/physics.md): the defect is then exactly the Y^M − Y^H difference of the rotation
    coefficients, written out here from Jeffrey's g-functions."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        dx, dy, c, ge = _pair(a0, a1, rng.random() * 0.4, tangential, rng.random() * 6.3)
        v = rng.normal(size=6)
        s = np.zeros(3)
        lub.stresslet(dx, dy, c, v, 0.0, s)
        defect = 0.0
        if tangential:
            # rotation coefficients Y^M (slots 13, 14) against Y^H (slots 9, 10), each the
            # stresslet's factor of (d_x² − d_y²) ω_α
            defect = -((c[lub.YMR0] - c[lub.YH0]) * v[2]
                       + (c[lub.YMR1] - c[lub.YH1]) * v[5]) * (dx * dx - dy * dy)
            if a0 == a1:
                assert c[lub.YMR0] == pytest.approx(c[lub.YH0], rel=1e-12)
                assert c[lub.YMR1] == pytest.approx(c[lub.YH1], rel=1e-12)
            else:
                # the difference is real
                assert abs(c[lub.YMR0] - c[lub.YH0]) > 0.1 * abs(c[lub.YH0])
        assert s[1] == pytest.approx(-ge @ v + defect, rel=1e-12, abs=1e-12)


def test_rotation_stresslet_takes_y_m():
    """LF-DEM's rotation stresslet coefficients for radii 1 and 1.4, per log(1/ξe):
    ω0: (10/9) a0³ (g2_YM(λ) + g5_YM(λ)) = 0.26445, ω1: (10/9) (a0³ g5_YM(λ) + a1³
    g2_YM(1/λ)) = 0.30489 (worked by hand from Jeffrey 1992's g-functions; the review of
    LF-DEM's Lubrication.cpp quotes 0.264 / 0.305), where Y^H gives 0.210 / 0.359."""
    h = 0.05
    dx, dy, c, ge = _pair(1.0, 1.4, h, True, 0.3)
    lg = np.log(1.0 / (2 * h / 2.4 + 1e-3))
    assert c[lub.YMR0] / lg == pytest.approx(0.26445, abs=1e-5)
    assert c[lub.YMR1] / lg == pytest.approx(0.30489, abs=1e-5)
    assert c[lub.YH0] / lg == pytest.approx(0.210, abs=1e-3)
    assert c[lub.YH1] / lg == pytest.approx(0.359, abs=1e-3)


@pytest.mark.parametrize("a0,a1", PAIRS)
def test_squeeze_forcing_is_resistance_times_affine_approach(a0, a1):
    """At the 1/ξ level the force from the ambient strain equals the squeeze resistance X^A
    times the affine approach velocity of two centres at contact distance a0 + a1:
    (2/3)(a0² g1_XG(λ) + a1² g1_XG(1/λ)) = a0 g1_XA(λ) (a0 + a1) (JO's X^G and X^A)."""
    dx, dy, c, ge = _pair(a0, a1, 0.01, False, 0.7)
    approach = (a0 + a1) * dx * dy                  # (U∞(x1) − U∞(x0))·d at r = a0 + a1
    f_expected = c[0] * approach                     # on sphere 0, along d
    assert ge[0] == pytest.approx(f_expected * dx, rel=1e-12)
    assert ge[1] == pytest.approx(f_expected * dy, rel=1e-12)


@pytest.mark.parametrize("a0,a1", PAIRS)
def test_grand_resistance_is_positive(a0, a1):
    """Dissipation ≥ 0: the grand resistance [[R + drag, −GE], [−GE^T, E:M:E]] of a pair in
    shear is positive semi-definite, i.e. E:M:E ≥ GE·(R + drag)⁻¹·GE."""
    rng = np.random.default_rng(3)
    drag = np.diag([a0, a0, 4 / 3 * a0**3, a1, a1, 4 / 3 * a1**3])
    for _ in range(20):
        h = rng.random() * 0.4
        dx, dy, c, ge = _pair(a0, a1, h, True, rng.random() * 6.3)
        R = np.zeros((6, 6))
        lub.resistance(dx, dy, c, R)
        s = np.zeros(3)
        lub.stresslet(dx, dy, c, np.zeros(6), 1.0, s)   # E:M:E = S_xy of M:E at γ̇ = 1
        v = np.linalg.solve(R + drag, ge)
        assert s[1] - ge @ v >= -1e-12 * abs(s[1])


def _held_pair(a0, a1, theta, tangential=True):
    """A touching pair (h = 0) in the pure strain E = (e_x e_y + e_y e_x)/2 at γ̇ = 1, held
    still (no rotation: E has no vorticity): its non-affine velocities are −E·x, so sphere 1
    moves by −E·(a0 + a1)d relative to sphere 0 and the surfaces do not move relative to each
    other. Lubrication acts on relative surface motion only, so the pair must feel no force,
    torque or stresslet: this ties G, H and M (strain forcing, stresslet) to A, B, C
    (resistance, checked against Jeffrey–Onishi elsewhere)."""
    dx, dy = np.cos(theta), np.sin(theta)
    c = np.zeros(lub.N_SLOTS)
    lub.coefficients(a0, a1, 0.0, tangential, 1e-3, c)
    r = a0 + a1
    v = np.zeros(6)
    v[3], v[4] = -0.5 * r * dy, -0.5 * r * dx      # −E·(r d) on sphere 1, sphere 0 at rest
    return dx, dy, c, v


@pytest.mark.parametrize("a0,a1", PAIRS + [(1.0, 3.0)])
@pytest.mark.parametrize("tangential", [False, True])
def test_held_pair_in_strain_feels_nothing(a0, a1, tangential):
    for theta in (0.3, 1.1, 2.0, 4.0):
        dx, dy, c, v = _held_pair(a0, a1, theta, tangential)
        R = np.zeros((6, 6))
        lub.resistance(dx, dy, c, R)
        ge = np.zeros(6)
        lub.strain_forcing(dx, dy, c, ge)
        scale = np.abs(R).max()
        # force on the spheres: strain forcing minus resistance times non-affine velocity
        np.testing.assert_allclose(ge - R @ v, 0.0, atol=1e-12 * scale)
        s = np.zeros(3)
        lub.stresslet(dx, dy, c, v, 1.0, s)
        np.testing.assert_allclose(s, 0.0, atol=1e-12 * scale * (a0 + a1))


@pytest.mark.parametrize("a0,a1", PAIRS + [(1.0, 3.0)])
def test_rigid_rotation_about_the_contact_point_is_free(a0, a1):
    # a touching pair turning as one rigid body about its contact point: no relative surface
    # motion, so no lubrication force or torque (checks the signs of the B blocks)
    for theta in (0.3, 2.5):
        dx, dy = np.cos(theta), np.sin(theta)
        c = np.zeros(lub.N_SLOTS)
        lub.coefficients(a0, a1, 0.0, True, 1e-3, c)
        R = np.zeros((6, 6))
        lub.resistance(dx, dy, c, R)
        w = 0.7
        # centres at −a0 d and +a1 d from the contact point; U = w ẑ × x
        v = np.array([w * a0 * dy, -w * a0 * dx, w, -w * a1 * dy, w * a1 * dx, w])
        np.testing.assert_allclose(R @ v, 0.0, atol=1e-12 * np.abs(R).max())
