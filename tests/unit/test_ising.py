"""The Monte Carlo of analysis/ising.py (Wolff without a field, sampled per cluster move and
per sweep; Swendsen–Wang with a ghost spin in one) against exact enumeration of the 4 × 4
periodic lattice (65,536 states): ⟨M/N⟩ (⟨|M|/N⟩ without a field) and N var(M/N), within 4
of their autocorrelation-aware errors."""
import itertools

import numpy as np
import pytest

from hpc_lfdem.analysis import ising, statistics

L = 4


def _exact(temperature, field, side=L, helical=False):
    """(⟨m⟩, N var m) by enumeration of the side × side torus; m = M/N, or |M|/N without a
    field. helical: the lattice whose rows are joined end to start (site s bonds to s + 1
    and s + side, mod N), the usual wrong wrap."""
    n = side * side
    states = ((np.arange(2**n)[:, None] >> np.arange(n)) & 1) * 2 - 1     # (2^n, n)
    if helical:
        bonds = (states * np.roll(states, 1, axis=1)).sum(axis=1) + \
            (states * np.roll(states, side, axis=1)).sum(axis=1)
    else:
        grid = states.reshape(-1, side, side)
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


@pytest.mark.parametrize("temperature,field,n", [
    (2.3, 0.0, 400_000), (2.0, 0.02, 1_500_000), (2.3, 0.05, 1_500_000)])
def test_the_lattice_is_a_torus(temperature, field, n):
    """The 3 × 3 torus against the helical wrap (rows joined end to start), by exact
    enumeration: N var m differs by 5.8 % at (T, H) = (2.3, 0) and by 0.5 % and 0.8 % at
    (2.0, 0.02) and (2.3, 0.05), ⟨m⟩ by 0.5–0.8 %. The simulation (Wolff without a field,
    Swendsen–Wang in one) matches the torus within 4 errors and is more than 7 away from
    the helix (seen: 9–15). The 4 × 4 test above sees a helical wrap only at one of its
    seven (T, H), by 4.3 errors."""
    s = ising.magnetisation_series(3, temperature, n, seed=11, field=field)
    e, v = statistics.mean_error(s), statistics.variance_error(s)
    pulls = {}
    for helical in (False, True):
        mean, var = _exact(temperature, field, side=3, helical=helical)
        pulls[helical] = ((e.value - mean) / e.error, (9 * v.value - var) / (9 * v.error))
    assert max(map(abs, pulls[False])) < 4, pulls
    assert max(map(abs, pulls[True])) > 7, pulls


def test_per_sweep_in_a_field_is_refused():
    with pytest.raises(ValueError, match="per_sweep"):
        ising.magnetisation_series(L, 2.5, 10, field=0.1, per_sweep=True)


def _transfer(side, temperature, field):
    """(⟨M/N⟩, N var(M/N)) of the side × side periodic lattice from the row transfer matrix
    (2^side row states): ln Z(h), h = H/T, and its first two derivatives in h by central
    differences (⟨M⟩ and var M; relative errors ~1e-8 and ~1e-7)."""
    rows = ((np.arange(2**side)[:, None] >> np.arange(side)) & 1) * 2 - 1
    k = 1.0 / temperature

    def ln_z(h):
        w = k * (rows * np.roll(rows, 1, axis=1)).sum(axis=1) + h * rows.sum(axis=1)
        log_t = k * (rows @ rows.T) + 0.5 * (w[:, None] + w[None, :])   # symmetric
        c = log_t.max()
        lam = np.linalg.eigvalsh(np.exp(log_t - c))
        top = np.abs(lam).max()
        return side * (c + np.log(top)) + np.log(np.sum((lam / top) ** side))

    h, d1, d2 = field / temperature, 1e-5, 1e-4     # steps: truncation against round-off
    n = side * side
    mid = ln_z(h)
    first = (ln_z(h + d1) - ln_z(h - d1)) / (2 * d1)
    second = (ln_z(h + d2) - 2 * mid + ln_z(h - d2)) / d2**2
    return first / n, second / n


def test_transfer_matrix_matches_enumeration():
    """The transfer matrix of the next test against the 4 × 4 enumeration above."""
    for temperature, field in ((2.5, 0.1), (2.0, -0.05)):
        got, want = _transfer(L, temperature, field), _exact(temperature, field)
        assert got == pytest.approx(want, rel=1e-6)


@pytest.mark.parametrize("side,temperature,field", [
    (5, 2.5, 0.1), (5, 2.3, 0.02), (6, 2.0, -0.05), (6, 2.4, 0.0)])
def test_cluster_monte_carlo_matches_the_transfer_matrix(side, temperature, field):
    """5 × 5 and 6 × 6 (the 4 × 4 torus is a special graph, the 4-cube, where x + 2 ≡ x − 2):
    ⟨M/N⟩ and N var(M/N) in a field (Swendsen–Wang), N ⟨(M/N)²⟩ without one (Wolff). A
    helical wrap instead of the torus's is not seen here (pulls ≤ 3.2 at seven (T, H)):
    the two lattices have nearly the same thermodynamics."""
    s = ising.magnetisation_series(side, temperature, 200_000, seed=11, field=field)
    n = side * side
    mean, var = _transfer(side, temperature, field)
    if field:
        e, v = statistics.mean_error(s), statistics.variance_error(s)
        assert abs(e.value - mean) < 4 * e.error, (e.value, e.error, mean)
        assert abs(n * v.value - var) < 4 * n * v.error, (n * v.value, var)
    else:                                     # ⟨M⟩ = 0: var M = ⟨M²⟩
        e = statistics.mean_error(s**2)
        assert abs(n * e.value - var) < 4 * n * e.error, (n * e.value, var)


def test_critical_isotherm_at_L64():
    """At T_c, H = 0.01, L = 64 (ξ_H ≈ 4.5 ≪ L: the regime where the single Wolff cluster
    in a field, the sampler before Swendsen–Wang, barely moves; it read 0.794 ± 0.006):
    m = 1.0590 (H/T_c)^{1/15} = 0.7376 (Fonseca and Zamolodchikov's amplitude in lattice
    units), within 0.012 (corrections to scaling and 5 of the 2000-sweep errors)."""
    s = ising.magnetisation_series(64, ising.T_C, 2000, seed=3, field=0.01)
    e = statistics.mean_error(s)
    assert abs(e.value - 1.0590 * (0.01 / ising.T_C) ** (1 / 15)) < 0.012, (e.value, e.error)
    assert e.error < 0.004


def test_field_collapse_maps_temperature_to_phi():
    """ising.field_collapse fits φ = −T (the scan is left as it was) and returns the exact
    values: φ_c = −T_c, β = 1/8, γ = 7/4, Δ = 15/8, log h_j = ln(H_j / H_1)."""
    fields = [0.1, 0.05]
    scan = ising.field_scan(8, fields, 300, seed=3)
    fit, truth = ising.field_collapse(scan, fields, n_boot=0)
    assert all("phi" not in d for d in scan)
    assert truth == pytest.approx(dict(phi_c=-ising.T_C, beta=0.125, gamma=1.75,
                                       Delta=1.875, log_h1=np.log(0.5)))
    assert set(truth) <= set(fit.params)
    assert -ising.T_C - 0.5 < fit.params["phi_c"] < -ising.T_C + 0.5, fit.params
