"""Lees–Edwards boundaries (box.py and the engine's ghost images), the lone sphere in shear and
the dilute (Einstein-like) viscosity."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import make_sim, scene_text
from hpc_lfdem import box

LX, LY = 13.0, 9.0


@pytest.mark.parametrize("strain", [0.0, 0.3, 1.0, 13.0 / 9.0 - 1e-12, 13.0 / 9.0, 1.9, 7.77,
                                    -0.45])
def test_wrap_preserves_pair_separations(strain):
    """Near pairs (x_j = x_i + δ, |δ| < 3) keep their separation δ after both are wrapped into
    the box, at any shift S = γ Ly, including S beyond Lx (several shift wraps) and negative."""
    rng = np.random.default_rng(int(1000 * abs(strain)))
    shift = strain * LY
    n = 2000
    xi = np.column_stack([rng.uniform(-1.5 * LX, 2.5 * LX, n), rng.uniform(-2 * LY, 3 * LY, n)])
    delta = rng.uniform(-3, 3, (n, 2))
    # put the points near the boundaries often
    xi[: n // 2, 1] = rng.choice([0.0, LY], n // 2) + rng.uniform(-1, 1, n // 2)
    wi, nyi = box.wrap(xi, LX, LY, shift)
    wj, nyj = box.wrap(xi + delta, LX, LY, shift)
    for w in (wi, wj):
        assert np.all((w[:, 0] >= 0) & (w[:, 0] < LX) & (w[:, 1] >= 0) & (w[:, 1] < LY))
    assert np.allclose(box.displacement(wi, wj, LX, LY, shift), delta, rtol=0, atol=1e-9)
    # the shift is only defined modulo Lx
    w2, _ = box.wrap(xi, LX, LY, shift % LX)
    dx = (w2 - wi)
    dx[:, 0] -= np.rint(dx[:, 0] / LX) * LX          # a point may sit at x ≈ 0 vs ≈ Lx
    assert np.allclose(dx, 0, atol=1e-9)
    # a wrapped point is the original moved by an image offset (nx Lx + ny S, ny Ly)
    off = xi - wi
    assert np.allclose(off[:, 1], nyi * LY)
    nx = (off[:, 0] - nyi * shift) / LX
    assert np.allclose(nx, np.rint(nx), atol=1e-9)


def _le_pair_sim(shift, dx_top=0.0):
    """Two equal spheres across the top/bottom boundary of a rate-controlled box: sphere 0 just
    below the top, sphere 1 just above the bottom, placed so that 1's image above sits at
    gap 0.05 straight above 0 (plus dx_top along x)."""
    text = scene_text(n=2, phi=0.01, ratio=1.0, small_share=1.0, rate=1.0,
                      contact={"kn": 1e4}, repulsion={"F0": 1.0, "length": 0.05})
    sim = make_sim(text, [[1.0, 1.0], [3.0, 3.0]], [1.0, 1.0])
    lx, ly = sim.lx, sim.ly
    x0 = 0.4 * lx
    y0 = ly - 1.1
    # image of 1 above: (x1 + S, y1 + Ly) = (x0 + dx_top, y0 + 2.05)
    x1 = (x0 + dx_top - shift) % lx
    y1 = y0 + 2.05 - ly
    sim.pos = np.array([[x0, y0], [x1, y1]])
    sim.shift = shift
    sim.rebuild()
    return sim


@pytest.mark.parametrize("shift_frac", [0.0, 0.25, 0.999999, 1.0, 1.000001, 2.6])
def test_engine_ghost_image_offset(shift_frac):
    """The engine's ghosts are images of owned particles at (nx Lx + ny S, ny Ly), and the pair
    across the Lees–Edwards boundary sees the true (sheared-image) geometry, also when the
    accumulated shift S passes Lx."""
    probe = _le_pair_sim(0.0)
    shift = shift_frac * probe.lx
    sim = _le_pair_sim(shift, dx_top=0.3)
    n, lx, ly = sim.n, sim.lx, sim.ly
    s = sim.shift                       # the engine keeps S modulo Lx (same images)
    assert 0.0 <= s < lx and math.isclose(math.remainder(s - shift, lx), 0.0, abs_tol=1e-9)
    gpos = sim.pos_all[n:]
    owner = np.argsort(sim.gid)         # memory index of each global id (owned, one rank)
    src = sim.pos[owner[sim.gid_all[n:]]]
    off = gpos - src
    ny = off[:, 1] / ly
    assert np.allclose(ny, np.rint(ny), atol=1e-12)
    ny = np.rint(ny)
    assert set(ny.tolist()) <= {-1.0, 0.0, 1.0} and 1.0 in ny and -1.0 in ny
    nx = (off[:, 0] - ny * s) / lx
    assert np.allclose(nx, np.rint(nx), atol=1e-9)
    # exactly one pair, between 0 and the image of 1 above it
    assert len(sim.pi) == 1
    d = sim.pos_all[sim.pj[0]] - sim.pos_all[sim.pi[0]]
    assert np.allclose(d, [0.3, 2.05], atol=1e-9)
    p0, p1 = sim.pos[owner[0]], sim.pos[owner[1]]
    assert np.allclose(box.displacement(p0[None], p1[None], lx, ly, s), [[0.3, 2.05]],
                       atol=1e-9)
    # the ghost carries its owner's non-affine velocity (by construction of the halo); that
    # the pair across the boundary then moves as it would inside the box is checked below
    sol = sim.solve()
    assert np.array_equal(sol.v[n:], sol.v[owner[sim.gid_all[n:]]])


def test_pair_response_independent_of_boundary_and_shift():
    """A pair straddling the Lees–Edwards boundary responds exactly as the same pair inside the
    box: same non-affine velocities and stresses, whatever the shift."""
    ref = None
    for shift_frac in (0.0, 0.3, 0.99, 1.7):
        probe = _le_pair_sim(0.0)
        sim = _le_pair_sim(shift_frac * probe.lx, dx_top=0.7)
        sol = sim.solve()
        got = np.concatenate([sol.v[np.argsort(sim.gid)].ravel(), sol.stress_total])
        if ref is None:
            # same pair in the middle of the box, no boundary
            inner = make_sim(sim.scene.text, [[5.0, 5.0], [5.7, 7.05]], [1.0, 1.0])
            s2 = inner.solve()
            ref = np.concatenate([s2.v[np.argsort(inner.gid)].ravel(), s2.stress_total])
            assert np.abs(ref[:6]).max() > 1e-3     # the pair does move under shear
        assert np.allclose(got, ref, rtol=1e-9, atol=1e-12)


def test_lone_sphere_turns_with_the_vorticity(tmp_path):
    """No neighbours: U = γ̇ y e_x and ω_z = −γ̇/2 (non-affine parts zero), in the solution and
    in the run file's snapshot (total velocities)."""
    rate = 0.73
    text = scene_text(n=2, phi=0.002, ratio=1.0, small_share=1.0, rate=rate,
                      contact={"kn": 1e4}, repulsion={"F0": 1.0, "length": 0.05})
    sim = make_sim(text, [[3.0, 4.0], [30.0, 40.0]], [1.0, 1.0])
    sol = sim.solve()
    assert len(sim.pi) == 0
    assert np.all(sol.v == 0.0)
    # the solvent alone, η0 γ̇: LF-DEM has no Einstein term (docs/physics.md)
    assert sol.stress_total[1] == pytest.approx(rate, rel=1e-14)
    from hpc_lfdem.io.runfile import RunWriter
    import h5py
    w = RunWriter(str(tmp_path / "lone.h5"), sim)
    w.snapshot(sim.solve())
    w.close()
    with h5py.File(tmp_path / "lone.h5") as f:
        g = f["snapshots/000000"]
        assert np.allclose(g["omega"][:], -rate / 2, rtol=1e-14)
        assert np.allclose(g["velocity"][:, 0], rate * g["position"][:, 1], rtol=1e-14)
        assert np.allclose(g["velocity"][:, 1], 0.0)


def test_lone_spheres_under_stress_control():
    """Stress control with no pairs: γ̇ = σ/η0 exactly (no Einstein term, as LF-DEM)."""
    text = scene_text(n=2, phi=0.002, ratio=1.0, small_share=1.0, mode="stress", stress=3.0)
    sim = make_sim(text, [[3.0, 4.0], [30.0, 40.0]], [1.0, 1.0])
    sol = sim.solve()
    assert sol.shear_rate == pytest.approx(3.0, rel=1e-14)


@pytest.mark.parametrize("phi", [0.0025, 0.01])
def test_dilute_viscosity_has_no_einstein_term(phi):
    """Random configuration, rate control: η = σ_xy/γ̇ = 1 + O(φ²). LF-DEM's model has no
    one-body stresslet (a lone sphere in a monolayer feels drag only) and, since 2016, no
    2.5φ added by hand; the pair term (lubrication between the few close pairs) is positive
    and O(φ²): measured (η − 1)/φ² = 2–11 over φ = 0.0025–0.04 and seeds 1–3 with the
    earlier model, whose pair terms far from contact are the same; we allow 15 φ²."""
    text = scene_text(n=200, phi=phi, ratio=1.4, rate=1.0, contact={"kn": 1e4},
                      repulsion={"F0": 1.0, "length": 0.05})
    sim = make_sim(text)
    assert abs(sim.phi - phi) < 1e-12
    sol = sim.solve()
    excess = sol.stress_total[1] / sol.shear_rate - 1.0
    assert 0.0 < excess <= 15 * phi**2


def test_crossing_the_gradient_boundary_gives_the_velocity_jump(tmp_path):
    """Both spheres of the pair straddling the boundary moved up by 1.2, so that sphere 0
    leaves through the top: the engine wraps it to the bottom (x shifted by −S). Nothing
    physical changed, so the non-affine velocities are the same; the total velocity of the
    particle that crossed, as the run file writes it, is lower by γ̇ Ly than it was just
    above the top (γ̇ (Ly + 0.1) + u_na), i.e. the jump −γ̇ Ly e_x."""
    from hpc_lfdem.io.runfile import RunWriter
    import h5py
    sim = _le_pair_sim(0.3 * _le_pair_sim(0.0).lx, dx_top=0.7)
    rate, ly = sim.shear_rate, sim.ly
    before = sim.solve().v[np.argsort(sim.gid)]
    top = sim.pos[np.argsort(sim.gid)][0].copy()
    sim.pos = sim.pos + np.array([0.0, 1.2])
    sim.rebuild()
    by_gid = np.argsort(sim.gid)
    assert sim.pos[by_gid][0, 1] == pytest.approx(top[1] + 1.2 - ly)      # wrapped
    after = sim.solve()
    np.testing.assert_allclose(after.v[by_gid], before, rtol=1e-9, atol=1e-12)
    assert np.abs(before).max() > 1e-3
    w = RunWriter(str(tmp_path / "cross.h5"), sim)
    w.snapshot(after)
    w.close()
    with h5py.File(tmp_path / "cross.h5") as f:
        u = f["snapshots/000000/velocity"][0]          # rows by global id: sphere 0
    u_above = before[0, :2] + np.array([rate * (top[1] + 1.2), 0.0])
    np.testing.assert_allclose(u - u_above, [-rate * ly, 0.0], rtol=0, atol=1e-9)
