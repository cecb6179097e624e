"""Slow: a stress-controlled run and a rate-controlled run at its mean shear rate agree on the
mean stress within the statistical error (block averages over strain windows).

The state is φ = 0.70, σ = 20, where the flow is steady (block-to-block scatter of γ̇ ~12%).
Deeper in the shear-thickening regime the two ensembles really differ, so the test would not
be about the engine: at φ = 0.74, σ = 20 the rate-controlled stress came out at 44 ± 9
(N = 100) and 10 ± 3 (N = 200) for a target of 20, with the viscosity intermittent (⟨η⟩ under
rate control is not 1/⟨1/η⟩ under stress control, and the flow curve there may be S-shaped;
this is why the study runs under stress control)."""
from __future__ import annotations

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "unit"))
from conftest import make_sim, scene_text  # noqa: E402

pytestmark = pytest.mark.slow

CONTACT = {"kn": 1e4, "mu": 1.0, "relaxation_time": 1e-3}
REP = {"F0": 1.0, "length": 0.05}
N, PHI, SIGMA, STRAIN, SKIP, BLOCKS = 200, 0.70, 20.0, 3.0, 0.5, 10


def _run(mode, rate=1.0):
    text = scene_text(n=N, phi=PHI, ratio=1.4, mode=mode, stress=SIGMA, rate=rate,
                      contact=CONTACT, repulsion=REP)
    sim = make_sim(text)
    rows = []                               # (strain at start, dt, γ̇, σ_xy)
    while sim.strain < STRAIN:
        g0 = sim.strain
        sol = sim.step()
        if mode == "stress":
            assert sol.stress_total[1] == pytest.approx(SIGMA, rel=1e-8)
        rows.append((g0, sim.dt, sol.shear_rate, sol.stress_total[1]))
    return np.array(rows)


def _block_means(rows, col):
    """Time-weighted means of a column over BLOCKS equal strain windows after SKIP."""
    keep = rows[rows[:, 0] >= SKIP]
    edges = np.linspace(SKIP, STRAIN, BLOCKS + 1)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        r = keep[(keep[:, 0] >= lo) & (keep[:, 0] < hi)]
        out.append(np.sum(r[:, 1] * r[:, col]) / np.sum(r[:, 1]))
    return np.array(out)


def test_rate_control_at_mean_rate_gives_back_the_stress():
    rows_s = _run("stress")
    rates = _block_means(rows_s, 2)
    rate = rates.mean()
    assert rate > 0
    rows_r = _run("rate", rate)
    assert np.allclose(rows_r[:, 2], rate)
    stress = _block_means(rows_r, 3)
    # error of the mean stress: its own block scatter plus the rate's, propagated through the
    # local viscosity η = σ/γ̇ (δσ ≈ σ δγ̇/γ̇)
    err_s = stress.std(ddof=1) / np.sqrt(BLOCKS)
    err_r = SIGMA * rates.std(ddof=1) / np.sqrt(BLOCKS) / rate
    err = np.hypot(err_s, err_r)
    print(f"rate {rate:.5g}, mean stress {stress.mean():.5g} ± {err:.3g} (target {SIGMA})")
    assert abs(stress.mean() - SIGMA) <= 3 * err + 1e-3 * SIGMA
    # not vacuous: N = 100 near shear thickening fluctuates strongly (measured err ≈ 0.29 σ,
    # mean 20.85 vs 20, γ̇ = 0.137); a longer run or larger N would tighten this
    assert err < 0.2 * SIGMA        # else the comparison says little
