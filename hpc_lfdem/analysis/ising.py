"""2D Ising model (square lattice, periodic, J = 1, k_B = 1) by cluster Monte Carlo, in a
field H or none: a system with known exponents (β = 1/8, γ = 7/4, ν = 1, Δ = β + γ = 15/8,
T_c = 2/ln(1 + √2)) on which the collapse code of fits.py is checked. Without a field,
Wolff's single-cluster moves. In a field, Swendsen–Wang sweeps with a ghost spin (the field
is a bond of strength |H| from every spin to a ghost of the field's sign; clusters joined to
the ghost take its sign, the others a random one). The single Wolff cluster flipped with
the Metropolis probability of its field energy, used here before, is exact too, but on the
infinite-volume side of the field scaling (ξ_H ≪ L, i.e. H L^{15/8} ≫ 1) nearly every
cluster it grows is too big to flip against the field: at L = 128, H = 0.002, t = +0.05 it
still read m = 0.81 ± 0.01 from the all-up start after 2,000 sweeps' worth of moves, where
Swendsen–Wang reads 0.162 ± 0.004 (τ ≈ 2 sweeps). Wolff (no field) and Swendsen–Wang (in a
field) are checked against exact results in tests/unit/test_ising.py: enumeration of the
4 × 4 lattice, the transfer matrix of 5 × 5 and 6 × 6, and the critical isotherm at L = 64.
"""
from __future__ import annotations

import math

import numba
import numpy as np

T_C = 2.0 / math.log(1.0 + math.sqrt(2.0))
BETA, GAMMA, NU = 0.125, 1.75, 1.0


@numba.njit(cache=True)
def _move(flat, L, p_add, stack):
    """One Wolff cluster move: (change of the total magnetisation, cluster size)."""
    n = L * L
    s0 = np.random.randint(n)
    sign = flat[s0]
    flat[s0] = -sign
    stack[0] = s0
    top = 1
    size = 1
    while top > 0:
        top -= 1
        s = stack[top]
        x, y = s % L, s // L
        for d in range(4):
            if d == 0:
                nb = (x + 1) % L + y * L
            elif d == 1:
                nb = (x - 1 + L) % L + y * L
            elif d == 2:
                nb = x + ((y + 1) % L) * L
            else:
                nb = x + ((y - 1 + L) % L) * L
            if flat[nb] == sign and np.random.random() < p_add:
                flat[nb] = -sign
                stack[top] = nb
                top += 1
                size += 1
    return -2 * sign * size, size


@numba.njit(cache=True)
def _root(parent, i):
    r = i
    while parent[r] != r:
        r = parent[r]
    while parent[i] != r:                 # path compression
        parent[i], i = r, parent[i]
    return r


@numba.njit(cache=True)
def _join(parent, a, b):
    ra, rb = _root(parent, a), _root(parent, b)
    if ra != rb:
        parent[max(ra, rb)] = min(ra, rb)


@numba.njit(cache=True)
def _sw_sweep(flat, L, p_bond, p_ghost, ghost_sign, parent, new):
    """One Swendsen–Wang sweep with a ghost spin (index L², sign ghost_sign): the total
    magnetisation after it."""
    n = L * L
    for i in range(n + 1):
        parent[i] = i
    for s in range(n):
        x, y = s % L, s // L
        right, down = (x + 1) % L + y * L, x + ((y + 1) % L) * L
        if flat[right] == flat[s] and np.random.random() < p_bond:
            _join(parent, s, right)
        if flat[down] == flat[s] and np.random.random() < p_bond:
            _join(parent, s, down)
        if flat[s] == ghost_sign and np.random.random() < p_ghost:
            _join(parent, s, n)
    g = _root(parent, n)
    new[:] = 0
    total = 0
    for s in range(n):
        r = _root(parent, s)
        if r == g:
            new[r] = ghost_sign
        elif new[r] == 0:
            new[r] = 1 if np.random.random() < 0.5 else -1
        flat[s] = new[r]
        total += new[r]
    return total


@numba.njit(cache=True)
def _swendsen_wang(spins, temperature, field, n_therm, n_meas, seed):
    """M/N after each of n_meas sweeps, after n_therm."""
    np.random.seed(seed)
    L = spins.shape[0]
    n = L * L
    p_bond = 1.0 - math.exp(-2.0 / temperature)
    p_ghost = 1.0 - math.exp(-2.0 * abs(field) / temperature)
    ghost_sign = 1 if field > 0 else -1
    parent = np.empty(n + 1, np.int64)
    new = np.empty(n + 1, np.int64)
    flat = spins.ravel()
    for it in range(n_therm):
        _sw_sweep(flat, L, p_bond, p_ghost, ghost_sign, parent, new)
    m = np.empty(n_meas)
    for it in range(n_meas):
        m[it] = _sw_sweep(flat, L, p_bond, p_ghost, ghost_sign, parent, new) / n
    return m


@numba.njit(cache=True)
def _wolff(spins, temperature, n_therm, n_meas, seed, per_sweep):
    """M/N after each of n_meas samples, after n_therm single moves; a sample is one cluster
    move, or with per_sweep k moves, k = L² / (mean cluster of the n_therm moves), fixed,
    after n_therm more samples (a sweep's worth: above T_c clusters are small). The moves
    per sample must not depend on the chain: stopping once the clusters add up to L² picks
    the states after large clusters and biases ⟨M⟩ (tests/unit/test_ising.py saw 15 %)."""
    np.random.seed(seed)
    L = spins.shape[0]
    n = L * L
    p_add = 1.0 - math.exp(-2.0 / temperature)
    stack = np.empty(n, np.int64)
    m = np.empty(n_meas)
    flat = spins.ravel()
    total = 0
    for k in range(n):
        total += flat[k]
    grown = 0
    for it in range(n_therm):
        dm, size = _move(flat, L, p_add, stack)
        total += dm
        grown += size
    per = 1
    if per_sweep:
        per = max(1, int(round(n * n_therm / max(grown, 1))))
        for it in range(n_therm * per):
            dm, size = _move(flat, L, p_add, stack)
            total += dm
    for it in range(n_meas):
        for j in range(per):
            dm, size = _move(flat, L, p_add, stack)
            total += dm
        m[it] = total / n
    return m


def magnetisation_series(L: int, temperature: float, n_meas: int, n_therm: int = 1000,
                         seed: int = 0, field: float = 0.0, per_sweep: bool = False
                         ) -> np.ndarray:
    """After each of n_meas samples (after n_therm from all up), |M|/N without a field (a
    sample is a Wolff cluster move, or with per_sweep a sweep's worth of them, _wolff), M/N
    in one (a sample is a Swendsen–Wang sweep; per_sweep has no meaning there): (n_meas,)
    float64."""
    spins = np.ones((L, L), np.int64)
    if field != 0.0:
        if per_sweep:
            raise ValueError("per_sweep: in a field every sample is a Swendsen–Wang sweep")
        return _swendsen_wang(spins, float(temperature), float(field), int(n_therm),
                              int(n_meas), int(seed))
    m = _wolff(spins, float(temperature), int(n_therm), int(n_meas), int(seed),
               bool(per_sweep))
    return np.abs(m)


def measure(L: int, temperatures, n_meas: int, seed: int = 0, connected: bool = True,
            field: float = 0.0, per_sweep: bool = False) -> dict:
    """m = ⟨|M|/N⟩ and χ = N (⟨m²⟩ − ⟨|m|⟩²)/T (connected; else N ⟨m²⟩/T) at each
    temperature, with errors (statistics.mean_error, variance_error) and the correlation of
    the m and χ estimates (statistics.correlation_of_means: they come from one series; about
    0.99 for the non-connected χ). In a field H, m = ⟨M/N⟩. Returns dict L, T, H, m, m_err,
    chi, chi_err, m_chi_corr."""
    from hpc_lfdem.analysis import statistics as st
    out = {k: [] for k in ("m", "m_err", "chi", "chi_err", "m_chi_corr")}
    for k, t in enumerate(temperatures):
        s = magnetisation_series(L, t, n_meas, seed=seed * 1000 + k + 1, field=field,
                                 per_sweep=per_sweep)
        e = st.mean_error(s)
        v = st.variance_error(s) if connected else st.mean_error(s**2)
        out["m"].append(e.value)
        out["m_err"].append(e.error)
        out["chi"].append(L * L * v.value / t)
        out["chi_err"].append(L * L * v.error / t)
        out["m_chi_corr"].append(st.correlation_of_means(
            s, (s - s.mean())**2 if connected else s**2))
    res = {k: np.array(v) for k, v in out.items()}
    res.update(L=L, T=np.asarray(temperatures, float), H=float(field))
    return res


def field_scan(L: int, fields, n_meas: int, seed: int = 0, below: float = 0.6,
               above: float = 1.5, n_t: int = 9) -> list[dict]:
    """One `measure` per field H (connected χ, n_meas sweeps), at n_t temperatures
    T_c (1 + t) with t from −below to +above times H^{1/Δ} = H^{8/15} (the field's scaling
    window), each field's grid shifted by its own fraction of the spacing (unaligned, as
    fits.field_collapse's checks need; the first field's by half a spacing down). The low-T
    side carries the largest corrections to scaling: Onsager's zero-field m has an effective
    exponent d ln m / d ln(T_c − T) of 0.114 at t = −0.05 and 0.102 at −0.1, which a
    collapse reads as β (docs/results.md)."""
    out = []
    grid = np.linspace(-below, above, n_t)
    for k, h in enumerate(fields):
        shift = (k / len(fields) - 0.5) * (grid[1] - grid[0])
        t = (grid + shift) * float(h) ** (8.0 / 15.0)
        out.append(measure(L, T_C * (1.0 + t), n_meas, seed=seed * 100 + k, field=h))
    return out


def field_collapse(scan: list[dict], fields, n_boot: int = 16):
    """fits.field_collapse on a field_scan, with temperature as φ (φ − φ_c ↔ T_c − T: m
    grows below T_c as f_rig does above φ_c) and H as h(μ), started from T_c, β = 0.3,
    γ = 1 and log h = −1. Returns (the fit, the exact values of its parameters: φ_c = −T_c,
    β, γ, Δ and log h_j = ln(H_j / H_1))."""
    from hpc_lfdem.analysis import fits
    data = [dict(d, phi=-d["T"]) for d in scan]
    fit = fits.field_collapse(data, p0=[-T_C, 0.3, 1.0] + [-1.0] * (len(fields) - 1),
                              n_boot=n_boot)
    truth = dict(phi_c=-T_C, beta=BETA, gamma=GAMMA, Delta=BETA + GAMMA,
                 **{f"log_h{j}": math.log(h / fields[0]) for j, h in enumerate(fields[1:], 1)})
    return fit, truth
