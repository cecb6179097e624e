"""The Monte Carlo of analysis/ising.py (Wolff without a field, sampled per cluster move and
per sweep; Swendsen–Wang with a ghost spin in one) against exact enumeration of the 4 × 4
periodic lattice (65,536 states): ⟨M/N⟩ (⟨|M|/N⟩ without a field) and N var(M/N), within 4
of their autocorrelation-aware errors."""
import itertools

import numpy as np
import pytest

from hpc_lfdem.analysis import ising, statistics

L = 4


def _exact(temperature, field):
    """(⟨m⟩, N var m) by enumeration; m = M/N, or |M|/N without a field."""
    n = L * L
    states = ((np.arange(2**n)[:, None] >> np.arange(n)) & 1) * 2 - 1     # (2^n, n)
    grid = states.reshape(-1, L, L)
    bonds = (grid * np.roll(grid, 1, axis=1)).sum(axis=(1, 2)) + \
        (grid * np.roll(grid, 1, axis=2)).sum(axis=(1, 2))
    mag = states.sum(axis=1)
    energy = -bonds - field * mag
    w = np.exp(-(energy - energy.min()) / temperature)
    w /= w.sum()
    m = mag / n if field else np.abs(mag) / n
    mean = float(w @ m)
    return mean, n * float(w @ (m - mean) ** 2)


@pytest.mark.parametrize("temperature,field,per_sweep", [
    (2.5, 0.1, False), (2.0, -0.05, False), (3.0, 0.3, False), (2.3, 0.01, False),
    (2.3, 0.0, False), (2.3, 0.0, True), (3.0, 0.0, True)])
def test_cluster_monte_carlo_matches_exact_enumeration(temperature, field, per_sweep):
    s = ising.magnetisation_series(L, temperature, 200_000 if not per_sweep else 50_000,
                                   seed=7, field=field, per_sweep=per_sweep)
    mean, var = _exact(temperature, field)
    e = statistics.mean_error(s)
    v = statistics.variance_error(s)
    assert abs(e.value - mean) < 4 * e.error, (e.value, e.error, mean)
    assert abs(L * L * v.value - var) < 4 * L * L * v.error, (L * L * v.value, var)
    # the simulation sees the field's size: at half the field the exact values are far
    # outside its errors (the test cannot pass on a kernel that gets the field wrong)
    if field:
        half = _exact(temperature, field / 2)
        assert abs(e.value - half[0]) > 8 * e.error or abs(L * L * v.value - half[1]) > \
            8 * L * L * v.error


def test_per_sweep_in_a_field_is_refused():
    with pytest.raises(ValueError, match="per_sweep"):
        ising.magnetisation_series(L, 2.5, 10, field=0.1, per_sweep=True)
