"""Consistency of the lubrication strain terms with the resistance (reciprocal theorem) and
with the squeeze flow they model."""
import numpy as np
import pytest

from hpc_lfdem.pairs import lubrication as lub

PAIRS = [(1.0, 1.0), (1.0, 1.4), (1.4, 1.0)]


def _pair(a0, a1, h, tangential, theta):
    dx, dy = np.cos(theta), np.sin(theta)
    c = np.zeros(18)
    lub.coefficients(a0, a1, h, tangential, 1e-3, c)
    ge = np.zeros(6)
    lub.strain_forcing(dx, dy, c, ge)
    return dx, dy, c, ge


@pytest.mark.parametrize("a0,a1", PAIRS)
@pytest.mark.parametrize("tangential", [False, True])
def test_stresslet_of_velocities_is_adjoint_of_strain_forcing(a0, a1, tangential):
    """Reciprocal theorem: the stresslet −G·V contracted with E (E:S = S_xy for simple
    shear at γ̇ = 1) equals −GE·V for every V, i.e. the stresslet and the strain forcing are
    the two off-diagonal blocks of one symmetric grand resistance matrix."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        dx, dy, c, ge = _pair(a0, a1, rng.random() * 0.4, tangential, rng.random() * 6.3)
        v = rng.normal(size=6)
        s = np.zeros(3)
        lub.stresslet(dx, dy, c, v, 0.0, s)
        assert s[1] == pytest.approx(-ge @ v, rel=1e-12, abs=1e-12)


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
