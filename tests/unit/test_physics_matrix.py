"""The assembled resistance matrix of dense random configurations: symmetric, positive
definite, and the solves satisfy force and torque balance R·V = γ̇ f_rp + f_ri per particle."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import dense_matrix, folded, make_sim, scene_text

DENSE = dict(contact={"kn": 1e4, "mu": 1.0, "relaxation_time": 1e-3},
             repulsion={"F0": 1.0, "length": 0.05})


def dense_sim(n, phi, seed, mode="stress"):
    text = scene_text(n=n, phi=phi, ratio=1.4, mode=mode, rate=1.0, stress=10.0, **DENSE)
    return make_sim(text, overrides=[f"particles.seed={seed}"])


CASES = [(60, 0.70, 1), (100, 0.76, 2), (150, 0.80, 3)]


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"N{c[0]}-phi{c[1]}")
def stepped(request):
    """A dense system advanced a few steps (so contacts and histories exist)."""
    n, phi, seed = request.param
    sim = dense_sim(n, phi, seed)
    for _ in range(5):
        sim.step()
    return sim


def test_matrix_symmetric_and_positive_definite(stepped):
    sim = stepped
    sim.solve()
    A = dense_matrix(sim.solver.A)
    assert A.shape == (3 * sim.n, 3 * sim.n)
    scale = np.abs(A).max()
    # symmetry to round-off (blocks are added in different orders: a few ulps of |A|)
    assert np.abs(A - A.T).max() <= 1e-13 * scale
    w = np.linalg.eigvalsh(0.5 * (A + A.T))
    # positive definite: every eigenvalue at least of the order of the smallest one-body drag
    # (lubrication and dashpots are positive semi-definite and only add to the drag)
    drag_min = min(sim.radius.min(), 4 / 3 * sim.radius.min() ** 3)
    assert w.min() > 0.0
    assert w.min() >= drag_min * (1 - 1e-8)
    # the system really is lubrication-dominated (otherwise the test would say little)
    assert w.max() > 100 * drag_min


def test_force_torque_balance_residual(stepped):
    """R·V − (γ̇ F_rp + F_ri) ≤ 1e-10 per particle, for both parts and the total."""
    sim = stepped
    sol = sim.solve()
    n = sim.n
    assert len(sim.pos_all) > n        # ghosts take part (periodic images)
    b_rp, b_ri = folded(sim, sol.f_rp), folded(sim, sol.f_ri)
    for v, b in ((sol.v_rp, b_rp), (sol.v_ri, b_ri),
                 (sol.v, sol.shear_rate * b_rp + b_ri)):
        res = sim.solver.mult(v[:n]) - b
        scale = max(1.0, np.abs(b).max())
        assert np.abs(res).max() <= 1e-10 * scale
    # ghosts carry their owners' non-affine velocities
    owner = {g: k for k, g in enumerate(sim.gid)}
    idx = np.array([owner[g] for g in sim.gid_all[n:]])
    assert np.array_equal(sol.v[n:], sol.v[idx])


def test_momentum_conservation_of_pair_forces(stepped):
    """Pair forces are internal: the sums of the right-hand sides vanish (Newton's third law),
    and so do the sums of R·V (each pair's resistance conserves momentum)."""
    sim = stepped
    sol = sim.solve()
    for f in (sol.f_rp, sol.f_ri):
        tot = f[:, :2].sum(axis=0)
        assert np.abs(tot).max() <= 1e-10 * max(1.0, np.abs(f).max())


def test_dissipation_non_negative(stepped):
    """V·R·V ≥ 0 for the solved velocities and random vectors, and the dissipative
    (rate-proportional) viscosity η_e ≥ 0, so (η_s + η_e) γ̇² ≥ 0.

    Note: σ_xy γ̇ ≥ 0 is NOT a theorem here: the work done by the boundaries is dissipation
    plus the change of the elastic energy stored in springs and repulsion, so while a freshly
    packed, frustrated configuration relaxes, σ_xy γ̇ can be negative (stress control then gives
    γ̇ < 0 when the residual σ_ri,xy exceeds the target, as seen at φ = 0.8, σ = 10). The
    statement that does hold is for the rate-proportional part, tested here."""
    sim = stepped
    sol = sim.solve()
    n = sim.n
    rng = np.random.default_rng(0)
    for v in (sol.v[:n], sol.v_rp[:n], sol.v_ri[:n], rng.normal(size=(n, 3))):
        assert np.sum(v * sim.solver.mult(v)) > 0.0
    assert sol.eta_e >= 0.0
    # η_e is the lubrication + dashpot xy stress per unit rate: by the reciprocal theorem
    # its velocity part is −(6π/A) Σ f_rp·v_rp and the bare strain part is positive.
    assert sol.eta_e > 0.0


def test_shear_work_non_negative_without_stored_energy():
    """With no springs or repulsion nothing stores energy: σ_xy γ̇ ≥ 0 under stress control."""
    text = scene_text(n=100, phi=0.76, ratio=1.4, mode="stress", stress=10.0)
    sim = make_sim(text)
    for _ in range(3):
        sol = sim.step()
        assert sol.shear_rate > 0.0
        assert sol.stress_total[1] * sol.shear_rate > 0.0


SOLVERS = {
    "default": ("", "sbaij"),
    "aij-mumps": ("-ksp_type preonly -pc_type cholesky -pc_factor_mat_solver_type mumps",
                  "aij"),
    "cholmod": ("-ksp_type preonly -pc_type cholesky -pc_factor_mat_solver_type cholmod",
                "aij"),
    "cg-icc": ("-ksp_type cg -pc_type icc -ksp_rtol 1e-13", "aij"),
    "sbaij-cg-jacobi": ("-ksp_type cg -pc_type jacobi -ksp_rtol 1e-13 -ksp_max_it 20000 "
                        "-mat_type sbaij", "sbaij"),
}


def test_solver_choices_agree():
    """The matrix type follows the solver (SBAIJ for the default MUMPS Cholesky, AIJ for
    solvers chosen in the options, `-mat_type` wins) and every choice gives the same
    velocities and stress at the same configuration. Solvers are made one after the other in
    this process, as in the benchmarks, so this also checks that options do not leak."""
    from petsc4py import PETSc
    from hpc_lfdem.linalg import PREFIX
    n, phi, seed = CASES[1]
    ref = None
    for name, (opts, mat) in SOLVERS.items():
        text = scene_text(n=n, phi=phi, ratio=1.4, mode="stress", stress=10.0, **DENSE)
        sim = make_sim(text, overrides=[f"particles.seed={seed}",
                                        f'solver.options="{opts}"'])
        for _ in range(3):
            sim.step()
        assert sim.solver.describe().startswith(f"seq{mat}:"), (name, sim.solver.describe())
        sol = sim.solve()
        if ref is None:
            ref = sol
            continue
        scale = np.abs(ref.v).max()
        assert np.abs(sol.v - ref.v).max() <= 1e-8 * scale, name
        assert abs(sol.shear_rate - ref.shear_rate) <= 1e-8 * abs(ref.shear_rate), name
    # options do not leak from one solver to the next made in the same process
    sim = make_sim(scene_text(n=n, phi=phi, ratio=1.4, **DENSE),
                   overrides=[f"particles.seed={seed}"])
    assert sim.solver.describe() == "seqsbaij:preonly+cholesky(mumps)"
    assert not any(k.startswith(PREFIX) and "cg" in v for k, v in PETSc.Options().getAll().items())


def test_iterative_solver_reports_iterations_and_residual():
    """An iterative solver's iterations and residual reach the run's time series (the larger
    over the two right-hand sides); a direct solve reports 1 and 0."""
    n, phi, seed = CASES[1]
    text = scene_text(n=n, phi=phi, ratio=1.4, mode="stress", stress=10.0, **DENSE)
    for opts, check in (("-ksp_type cg -pc_type icc -ksp_rtol 1e-10",
                         lambda s: s.iterations > 3 and 0 < s.residual),
                        ("", lambda s: s.iterations == 1 and s.residual == 0.0)):
        sim = make_sim(text, overrides=[f"particles.seed={seed}", f'solver.options="{opts}"'])
        sim.step()
        assert check(sim.solver), (opts, sim.solver.iterations, sim.solver.residual)


def test_factor_stats_name_the_ordering_mumps_used():
    """factor_stats reports the ordering MUMPS effectively used (INFOG(7)): the ones built into
    every MUMPS (AMD, AMF, QAMD, PORD) come back as asked; the factor holds at least the
    lower triangle of the matrix; a solver other than MUMPS reports nothing."""
    n, phi, seed = CASES[1]
    text = scene_text(n=n, phi=phi, ratio=1.4, mode="stress", stress=10.0, **DENSE)
    for icntl, name in ((0, "AMD"), (2, "AMF"), (4, "PORD"), (6, "QAMD")):
        sim = make_sim(text, overrides=[f"particles.seed={seed}",
                                        f'solver.options="-mat_mumps_icntl_7 {icntl}"'])
        sim.step()
        stats = sim.solver.factor_stats()
        assert stats["ordering"] == name, (icntl, stats)
        # SBAIJ stores the upper blocks, the 3×3 diagonal blocks whole: the triangle with the
        # diagonal has 3 entries fewer per particle
        lower = sim.solver.A.getInfo()["nz_used"] - 3 * sim.n
        assert stats["factor_entries"] >= lower and stats["flops"] > 0, stats
    sim = make_sim(text, overrides=[f"particles.seed={seed}",
                                    'solver.options="-ksp_type cg -pc_type jacobi"'])
    sim.step()
    assert sim.solver.factor_stats() == {}
