"""Fits with known answers: synthetic data with known φ_c, β, γ, τ and noise, and the 2D
Ising model (Wolff Monte Carlo), whose exponents are exact.

"Within the interval" is ± 2 stated errors (95% for Gaussian errors) unless a coverage over
many replicas is tested; coverage tolerances are binomial (3.5 standard deviations)."""
import functools
import math

import numpy as np
import pytest

from scipy import stats

from hpc_lfdem.analysis import fits, synthetic

P68 = math.erf(1 / math.sqrt(2))


def binomial_tol(p, n, k=3.5):
    return k * math.sqrt(p * (1 - p) / n)


def test_power_law_beta_errors_cover_at_68_percent():
    """f = A (φ − φ_c)^β with 2% noise: over 300 replicas the covariance errors of β and φ_c
    cover the truth at 68% (binomial tolerance)."""
    rng = np.random.default_rng(1)
    phi = np.linspace(0.772, 0.80, 12)
    truth = dict(A=3.0, p=0.4, x_c=0.77)
    clean = truth["A"] * (phi - truth["x_c"]) ** truth["p"]
    reps, hit_b, hit_c = 300, 0, 0
    for _ in range(reps):
        err = 0.02 * clean
        f = fits.power_law(phi, clean + err * rng.standard_normal(phi.size), err,
                           p0=(2.0, 0.5, 0.765))
        hit_b += f.covers("p", truth["p"])
        hit_c += f.covers("x_c", truth["x_c"])
    tol = binomial_tol(P68, reps)
    assert abs(hit_b / reps - P68) < tol and abs(hit_c / reps - P68) < tol, (hit_b, hit_c)


def test_gamma_from_chi_below_phi_c_and_bootstrap():
    rng = np.random.default_rng(2)
    phi = np.linspace(0.74, 0.775, 10)
    clean = 0.05 * (0.78 - phi) ** -1.2
    err = 0.03 * clean
    f = fits.power_law(phi, clean + err * rng.standard_normal(phi.size), err, side=-1,
                       p0=(0.1, -1.0, 0.785), n_boot=200)
    assert f.covers("p", -1.2, k=2) and f.covers("x_c", 0.78, k=2)
    lo, hi = f.ci["p"]
    assert lo < f.params["p"] < hi
    # bootstrap and covariance widths agree for this well-determined fit (to 30%: 200
    # bootstrap samples give the width to ~5%, the rest is the fit's nonlinearity)
    assert (hi - lo) / 2 == pytest.approx(f.errors["p"], rel=0.3)
    # γ with φ_c fixed at the truth: a two-parameter fit
    g = fits.power_law(phi, clean + err * rng.standard_normal(phi.size), err, side=-1,
                       xc=0.78, p0=(0.1, -1.0))
    assert g.covers("p", -1.2, k=2) and g.errors["p"] < f.errors["p"]


def test_chi_peak_recovers_phi_c():
    """A symmetric peak χ = 1/((φ − φ_c)² + w²) with 3% noise, φ_c = 0.7812 between grid
    points: over 100 replicas the bootstrap interval covers it at 68%."""
    rng = np.random.default_rng(3)
    phi = np.linspace(0.76, 0.80, 17)
    clean = 1.0 / ((phi - 0.7812) ** 2 + 0.006 ** 2)
    reps, hit = 100, 0
    for k in range(reps):
        err = 0.03 * clean
        f = fits.chi_peak(phi, clean + err * rng.standard_normal(phi.size), err, n_points=5,
                          n_boot=200, seed=k)
        hit += f.covers("phi_c", 0.7812)
    # the parabola is a model of the peak: its bias (a few 1e-4 here) widens the tolerance
    # to 4.5 binomial sd on the low side only
    assert P68 - 1.3 * binomial_tol(P68, reps) < hit / reps < P68 + binomial_tol(P68, reps)


def test_tau_from_power_law_sizes():
    rng = np.random.default_rng(4)
    from hpc_lfdem.analysis.point import size_distribution
    n = np.arange(3, 2001)
    p = n ** -2.1
    sizes = rng.choice(n, size=200_000, p=p / p.sum())
    c, pn, dp, edges = size_distribution(sizes, 2000, per_decade=6)
    f = fits.size_exponent(c, pn, dp, 5, 1000, edges=edges)
    assert f.covers("tau", 2.1, k=2), (f.params, f.errors)
    assert not f.covers("tau", 2.0, k=2)       # the test can tell 2.0 from 2.1


def test_phi_c_extrapolation():
    rng = np.random.default_rng(5)
    n = np.array([750, 1000, 2000, 4000, 8000])
    err = np.full(n.size, 5e-4)
    y = 0.785 - 0.2 * n ** (-1 / (2 * 4 / 3)) + err * rng.standard_normal(n.size)
    f = fits.extrapolate_phi_c(n, y, err)
    assert f.covers("phi_c_inf", 0.785, k=2) and f.covers("a", -0.2, k=2)


def test_wyart_cates_recovers_jamming_points():
    rng = np.random.default_rng(6)
    phi = np.repeat([0.70, 0.72, 0.74, 0.76], 4)
    stress = np.tile([0.5, 2.0, 10.0, 100.0], 4)
    truth = (2.0, 0.78, 0.84, 3.0)
    eta = fits.wc_viscosity(phi, stress, *truth)
    err = 0.03 * eta
    f = fits.wyart_cates(phi, stress, eta + err * rng.standard_normal(eta.size), err,
                         p0=(1.0, 0.77, 0.85, 1.0))
    for k, v in zip(("A", "phi_J_mu", "phi_J_0", "sigma_star"), truth):
        assert f.covers(k, v, k=2), (k, f.params[k], f.errors[k])


def test_collapse_quality_is_one_for_noise_about_a_master_curve():
    """Three curves sampling one line with unit errors: S ≈ 1 (its sd ~ √(2/N)), and a
    misaligned set gives S ≫ 1."""
    rng = np.random.default_rng(7)
    values = []
    for _ in range(20):
        sets = []
        for shift in (0.0, 0.013, 0.037):
            x = np.linspace(0, 10, 200) + shift
            sets.append((x, 2 * x + rng.standard_normal(x.size), np.ones(x.size)))
        s, n = fits.collapse_quality(sets)
        values.append(s)
        assert n == pytest.approx(600, abs=6)    # all but the end points have neighbours
    # one S has sd ≈ 0.07 (measured over 50 replicas); the mean of 20: 0.016, ×3.5 = 0.06
    assert abs(np.mean(values) - 1) < 0.06
    bad = sets[:2] + [(sets[2][0], sets[2][1] + 5, sets[2][2])]
    assert fits.collapse_quality(bad)[0] > 5


FIELD_P0 = (0.775, 0.4, 1.2, -1.0, -2.0)
# the spread of the five estimates over 3000 synthetic data sets (noise 2%, m–χ correlation
# 0.9, seeds 10000–12999; issue 12)
FIELD_SD = np.array([2.37e-3, 5.81e-3, 5.13e-3, 8.57e-3, 6.93e-3])


def _field_pulls(seeds, n_boot, first_seed, corr=0.9):
    """(estimate − truth)/error, (seeds, 5): the five parameters over `seeds` synthetic data
    sets (relative noise 2%, m–χ noise correlation `corr`, grids not aligned at the truth)."""
    truth = np.array(list(synthetic.FIELD_TRUTH.values()))
    pulls = []
    for s in range(first_seed, first_seed + seeds):
        data, _ = synthetic.field_data(np.random.default_rng(s), corr=corr)
        f = fits.field_collapse(data, FIELD_P0, n_boot=n_boot, seed=s)
        est = np.array([f.params[k] for k in synthetic.FIELD_TRUTH])
        err = np.array([f.errors[k] for k in synthetic.FIELD_TRUTH])
        pulls.append((est - truth) / err)
    return np.array(pulls)


def t_coverage(n_boot):
    """Expected fraction within ±1 error: with n_boot replicas a right error is itself
    uncertain and the pulls follow Student's t with n_boot − 1 degrees of freedom (0.636
    for 6 replicas, 0.667 for 16; 0.683 for Gaussian pulls)."""
    return 2 * stats.t.cdf(1.0, n_boot - 1) - 1


def check_pooled_coverage(pulls, n_boot, k=3.0):
    """The fraction of all pulls within ±1 against t_coverage, to k standard deviations.
    The five pulls of one data set are correlated (φ_c with β −0.65): the number within ±1
    per data set was measured to vary 1.3–1.45 times as much as that of five independent
    pulls (100–400 data sets, scripts/coverage_collapse.py), so the standard deviation is
    the binomial one times √2."""
    p = t_coverage(n_boot)
    cover = np.mean(np.abs(pulls) < 1)
    sd = math.sqrt(2 * p * (1 - p) / pulls.size)
    assert abs(cover - p) < k * sd, (cover, p, sd)


def check_each_parameter(pulls, n_boot, k=3.0):
    """Per parameter: the fraction within ±1 against t_coverage to k binomial standard
    deviations, and the mean pull against 0 to k of its standard errors (a biased
    estimator shows there first: with the straight-line master curve, φ_c on grids aligned
    at the truth had a mean pull of 0.8; the interpolated one has +0.06 ± 0.10 there)."""
    p = t_coverage(n_boot)
    n = pulls.shape[0]
    for j, name in enumerate(synthetic.FIELD_TRUTH):
        cover = np.mean(np.abs(pulls[:, j]) < 1)
        assert abs(cover - p) < k * math.sqrt(p * (1 - p) / n), (name, cover, p)
        mean, se = pulls[:, j].mean(), pulls[:, j].std(ddof=1) / math.sqrt(n)
        assert abs(mean) < k * se, (name, mean, se)


def test_field_collapse_errors_cover_quick():
    """24 data sets, 6 bootstrap replicas: the pooled coverage at ±1 error within 3
    standard deviations (0.636 ± 0.18). Errors 0.6 of the right size fail it (13 of 16
    blocks of 24 of 400 data sets), 0.5 always; a smaller error goes unseen at this size,
    as do the curvature errors now (0.8–1.4 of the spread; with the straight-line master
    curve about half, they covered ~0.42 and failed it) and issue 12's φ_c (0.60 of 0.667
    with the straight line, which test_field_collapse_finds_its_minimum catches)."""
    check_pooled_coverage(_field_pulls(24, 6, first_seed=100), 6)


@pytest.mark.slow
def test_field_collapse_errors_cover():
    """100 data sets, 16 replicas (~2 min): coverage and bias of every parameter. Errors
    0.8 of the right size fail it (3 of 4 blocks of 100 of 400 data sets), 0.7 always, and
    so do the curvature errors (φ_c and β, per parameter). Issue 12's φ_c (0.60 of 0.667
    over 600 data sets) is inside its tolerance: on these seeds φ_c 0.54 and log h_1 0.55
    with the straight-line master curve, 0.60 and 0.54 with the interpolated one; these
    100 data sets spread 10% and 13% wider in φ_c and log h_1 than 4200 do, whose spread the
    errors match (0.97 and 0.98)."""
    pulls = _field_pulls(100, 16, first_seed=2000)
    check_pooled_coverage(pulls, 16)
    check_each_parameter(pulls, 16)


def test_field_collapse_finds_its_minimum():
    """Restarted ±0.5 sampling sd from its optimum along each parameter (ten starts, the
    lowest S kept), the collapse finds no minimum lower by 0.1 in N·S and no parameter
    moves by 0.5 sd. Issue 12: with Houdayer and Hartmann's straight line through the
    bracketing points of all the other curves, S jumped wherever a point passed a point of
    another curve and Nelder–Mead stopped between the jumps: on 40 data sets (seeds
    400–439) these restarts lowered N·S by more than 0.1 on 33% (by up to 9.7) and moved a
    parameter by more than 0.5 sd on 28% (up to 2.3 sd); here seeds 402 and 405 fail with
    it. With the interpolated master curve S still jumps where a point enters or leaves
    another curve's range: 2 of the 40 improved, by ≤ 0.04 in N·S and ≤ 0.3 sd."""
    truth = synthetic.FIELD_TRUTH
    for s in range(400, 412):
        data, _ = synthetic.field_data(np.random.default_rng(s), corr=0.9)
        f = fits.field_collapse(data, FIELD_P0, n_boot=0)
        best = np.array([f.params[k] for k in truth])
        starts = [best + sign * 0.5 * FIELD_SD * e for e in np.eye(5) for sign in (1, -1)]
        g = fits.field_collapse(data, starts, n_boot=0)
        moved = (np.array([g.params[k] for k in truth]) - best) / FIELD_SD
        lower = f.n * f.quality - g.n * g.quality
        assert lower < 0.1 and np.all(np.abs(moved) < 0.5), (s, lower, moved.round(3))


def _clean_and_noisy(seed, corr=0.9):
    """The same grids without noise (noise 1e-9: the same draws, errors scaled down alike)
    and with 2%."""
    clean, _ = synthetic.field_data(np.random.default_rng(seed), noise=1e-9, corr=corr)
    noisy, _ = synthetic.field_data(np.random.default_rng(seed), corr=corr)
    return clean, noisy


def test_master_values_are_the_collapse_not_the_data():
    """The bootstrap's base (master_values at the true parameters): on noise-free data it
    gives the data back to within 0.4 of the 2% noise (the interpolation's error, largest at
    the peak of χ: 0.26 on these grids), and on
    noisy data it is nearer the truth than the data, by about the 1/√5 of pooling a point
    with the master curve from two other curves (each an interpolation of two points):
    rms (base − truth)/error 0.4–0.6 against the data's 1. Redrawn about the data, a
    bootstrap replica carries the data's noise twice: on the field collapse that made the
    errors of log h_1 and log h_2 8% and 14% too large (issue 12)."""
    truth = list(synthetic.FIELD_TRUTH.values())
    f = fits.field_collapse(_clean_and_noisy(0)[1], FIELD_P0, n_boot=0)
    groups = f.extra["make_groups"]
    base_res, data_res = [], []
    for seed in range(4):
        clean, noisy = _clean_and_noisy(seed)
        for c, b in zip(clean, fits.master_values(groups(truth, clean), clean)):
            for key in ("m", "chi"):
                assert np.max(np.abs(b[key] / c[key] - 1)) < 0.4 * 0.02, (seed, key)
        for c, d, b in zip(clean, noisy, fits.master_values(groups(truth, noisy), noisy)):
            for key in ("m", "chi"):
                base_res.append((b[key] - c[key]) / d[key + "_err"])
                data_res.append((d[key] - c[key]) / d[key + "_err"])
    rms = lambda r: float(np.sqrt(np.mean(np.concatenate(r) ** 2)))   # noqa: E731
    assert 0.8 < rms(data_res) < 1.2 and 0.4 < rms(base_res) < 0.6, (rms(data_res),
                                                                      rms(base_res))


def test_field_collapse_fit_and_delta():
    """One data set: S ≈ 1 at the optimum, a wrong γ collapses visibly worse, and Δ's error
    is the bootstrap spread of β + γ (β and γ are anticorrelated: not their quadrature sum
    and not the curvature's)."""
    data, truth = synthetic.field_data(np.random.default_rng(8))
    f = fits.field_collapse(data, p0=FIELD_P0, n_boot=12)
    assert f.params["Delta"] == pytest.approx(f.params["beta"] + f.params["gamma"])
    boot = f.extra["boot"]
    assert f.errors["Delta"] == pytest.approx(np.std(boot[:, 1] + boot[:, 2], ddof=1))
    assert f.quality < 2                      # S ≈ 1 at a collapse within the errors
    # the test can fail: fixing γ wrong leaves a poor collapse
    groups = f.extra["make_groups"]([truth[0], truth[1], 2.0, *truth[3:]], data)
    assert fits.joint_quality(groups)[0] > 3 * f.quality



def _fss_data(rng, a=0.0, noise=0.01, sizes=(8, 16, 32, 64)):
    """Finite-size data with T_c = 2, ν = 1, β/ν = 1/8, γ/ν = 7/4 and a correction to
    scaling (1 + a/L) on m and χ; grids unaligned as in _ising."""
    grid = np.linspace(-1.5, 1.5, 9)
    data = []
    for k, L in enumerate(sizes):
        x = grid + (k / len(sizes) - 0.5) * (grid[1] - grid[0])
        m = L ** -0.125 * np.exp(-x) / np.sqrt(1 + np.exp(-x)) * (1 + a / L)
        chi = L ** 1.75 / (1 + x**2) * (1 + a / L)
        data.append(dict(L=L, T=2.0 + x / L, m=m * (1 + noise * rng.standard_normal(9)),
                         m_err=noise * m, chi=chi * (1 + noise * rng.standard_normal(9)),
                         chi_err=noise * chi))
    return data


def test_finite_size_systematic_adds_the_narrow_window_and_the_larger_sizes():
    """The error is the statistical one and the two changes in quadrature; the 'larger'
    collapse leaves out the smallest size (9 temperatures, ~18 points fewer). With a
    correction (1 + 1/L) at L = 8–64 the exponents move by ~20 statistical errors and the
    systematic covers only part of it (pulls ~3 were seen): it estimates the correction
    from one size step, not the whole bias."""
    data = _fss_data(np.random.default_rng(0))
    f = fits.finite_size_collapse(data, p0=[(1.98, 0.8, 0.2, 1.5), (2.02, 1.2, 0.1, 2.0)],
                                  n_boot=6)
    narrow, larger, stat = f.extra["narrow"], f.extra["larger"], f.extra["statistical"]
    assert larger.n < f.n - 10
    for k in ("T_c", "nu", "beta", "gamma"):
        want = math.sqrt(stat[k]**2 + (narrow.params[k] - f.params[k])**2
                         + (larger.params[k] - f.params[k])**2)
        assert f.errors[k] == pytest.approx(want)
    three = fits.finite_size_collapse(data[1:], p0=(2.0, 1.0, 0.125, 1.75), n_boot=0)
    assert "larger" not in three.extra        # two sizes left could not fix T_c and ν

# starting points away from the truth (T_c ≈ 2.269, ν = 1, β/ν = 1/8, γ/ν = 7/4)
STARTS = [(2.25, 0.8, 0.2, 1.5), (2.29, 1.3, 0.1, 2.0), (2.27, 1.0, 0.3, 1.2)]


def _ising(n_meas, sizes, seed=0):
    """9 temperatures per size with |T − T_c| L^{1/ν} ≲ 1.5, each size's grid shifted by its
    own fraction of the spacing: unshifted, the scaled temperatures of all sizes would
    coincide at the true T_c and ν only, which favours the truth (see
    synthetic.field_data)."""
    from hpc_lfdem.analysis import ising
    data = []
    grid = np.linspace(-1.5, 1.5, 9)
    for k, L in enumerate(sizes):
        shift = (k / len(sizes) - 0.5) * (grid[1] - grid[0])
        T = ising.T_C + (grid + shift) / L
        data.append(ising.measure(L, T, n_meas, seed=seed + L, connected=False))
    return data


def _check_ising(f, k=2):
    from hpc_lfdem.analysis import ising
    for key, truth in (("T_c", ising.T_C), ("beta", ising.BETA), ("gamma", ising.GAMMA),
                       ("nu", ising.NU)):
        assert f.covers(key, truth, k=k), (key, f.params[key], f.errors[key])
    # the intervals exclude mean-field exponents (β = 1/2, γ = 1): the test can fail
    assert not f.covers("beta", 0.5, k=2) and not f.covers("gamma", 1.0, k=2)


@functools.lru_cache(maxsize=1)
def _ising_quick():
    """L = 16, 24, 32, 9 temperatures each, 8000 Wolff flips per temperature (~10 s); the
    fits do not modify it."""
    return _ising(8000, (16, 24, 32))


def test_ising_finite_size_collapse_recovers_exponents():
    """The quick data (_ising_quick). On seeds 0–8 of such data only 4 pass with the
    straight line (finite_size_collapse's docstring): this checks seed 0, not coverage."""
    f = fits.finite_size_collapse(_ising_quick(), p0=STARTS, n_boot=12)
    _check_ising(f)


def test_ising_quick_second_minimum_is_not_the_overlap():
    """The quick data's second minimum (finite_size_collapse's docstring): from (2.29, 1.3,
    0.1, 2.0) the interpolated master curve runs down the T_c–ν valley to T_c ≈ 2.21,
    ν ≈ 1.45 (S = 0.94 on 48 points), lower than the minimum near the truth (1.21 on 50),
    and still lower with the points lacking a master curve counted at 1 over all 54 (0.95
    against 1.20): counting the overlap that way does not remove it."""
    from hpc_lfdem.analysis import ising
    data = _ising_quick()
    kw = dict(n_boot=0, systematic=False, master="interpolate")
    far = fits.finite_size_collapse(data, p0=STARTS[1], **kw)
    near = fits.finite_size_collapse(data, p0=STARTS[0], **kw)
    assert far.params["T_c"] < 2.23 and far.params["nu"] > 1.3, far.params
    assert abs(near.params["T_c"] - ising.T_C) < 0.01 and abs(near.params["nu"] - 1) < 0.1
    total = sum(d["T"].size for d in data) * 2
    whole = lambda f: (f.n * f.quality + total - f.n) / total       # noqa: E731
    assert far.quality < near.quality - 0.2 and whole(far) < whole(near) - 0.2


@pytest.mark.slow
def test_ising_finite_size_collapse_more_statistics():
    """L = 16, 24, 32, 48, 100 000 Wolff flips per temperature (~5 min), within two errors.
    Issue 12: seed 100 had failed at two errors and the tolerance had been widened after.
    Seed 9000, fixed before it was run, failed too (S = 2.1, pulls 2.4–2.8: corrections to
    scaling at L = 16, which the narrow window did not catch); the `systematic` that drops
    the smallest size was added for that, and seed 9100 was fixed before it was run. It
    gave S = 2.4 and pulls T_c −1.15, ν +0.24, β −1.94, γ +0.33 (statistical errors alone:
    −2.8, +0.7, −4.3, +1.0): it passes, β near the edge."""
    data = _ising(100_000, (16, 24, 32, 48), seed=9100)
    f = fits.finite_size_collapse(data, p0=STARTS, n_boot=40)
    _check_ising(f)

@pytest.mark.slow
def test_ising_field_collapse_approaches_the_exact_exponents():
    """The field collapse on the 2D Ising model in a field (Swendsen–Wang, ising.field_scan;
    14–25 min on one core, nearly all of it L = 256): β moves towards 1/8 as the fields shrink
    (docs/results.md). Fields 0.02–0.005 at L = 64 give β ≈ 0.108; fields ten times smaller
    at L = 256 (ξ_H ≈ 22 lattice spacings at T_c for the smallest) must give β at most half
    as far from 1/8. Tolerances on the rest, not pulls: at L = 256 S is still above what the
    errors allow (2.15 on 50 points) and the bootstrap errors do not cover the misfit (seed
    2029 had β at −3.6 and log h_1 at +3.1 errors). T_c within 0.003 (0.13 %; L = 64 is
    0.004 off), γ and Δ within 0.1, the log h within 0.1. Seeds: 2028 gave the numbers in
    docs/results.md; 2029, fixed before its run, passed the β check (the pull checks then
    in the test failed, above); these tolerances were set after both, and seed 2030 was
    fixed before it was run. It passed (14 min beside other work): β 0.1038 at L = 64,
    0.1195 ± 0.0020 at L = 256, where T_c was 0.0001 off, γ 0.032, Δ 0.037, log h ≤ 0.001."""
    from hpc_lfdem.analysis import ising

    def collapse(L, fields, sweeps):
        f, want = ising.field_collapse(ising.field_scan(L, fields, sweeps, seed=2030), fields)
        nl = fits._null(f.extra["boot_quality"]) or (math.nan, math.nan)
        print(f"L = {L}: S = {f.quality:.3g} on {f.n} (replicas {nl[0]:.3g} ± {nl[1]:.2g}, "
              f"collapses: {fits.collapses(f.quality, f.extra['boot_quality'])}); " + ", ".join(
            f"{k} {f.params[k]:.4f} ± {f.errors[k]:.4f} (truth {v:.4f})"
            for k, v in want.items()))
        return f, {k: f.params[k] - v for k, v in want.items()}

    coarse, _ = collapse(64, [0.02, 0.01, 0.005], 10_000)
    fine, off = collapse(256, [0.002, 0.001, 0.0005], 4000)
    assert abs(off["beta"]) < 0.5 * abs(coarse.params["beta"] - ising.BETA), \
        (fine.params["beta"], coarse.params["beta"])
    assert abs(off["phi_c"]) < 0.003, off
    assert all(abs(v) < 0.1 for k, v in off.items() if k != "beta"), off


def test_redraw_keeps_the_m_chi_correlation():
    """m and χ from the same snapshots: the bootstrap redraws them with m_chi_corr (0.9 here,
    4000 points: the sample correlation has sd ~0.003), independently without it."""
    n = 4000
    d = dict(m=np.zeros(n), m_err=np.ones(n), chi=np.zeros(n), chi_err=np.full(n, 2.0),
             m_chi_corr=np.full(n, 0.9))
    e = fits._redraw([d], np.random.default_rng(0))[0]
    assert np.corrcoef(e["m"], e["chi"])[0, 1] == pytest.approx(0.9, abs=0.015)
    assert np.std(e["chi"]) == pytest.approx(2.0, rel=0.05)
    d.pop("m_chi_corr")
    e = fits._redraw([d], np.random.default_rng(0))[0]
    assert abs(np.corrcoef(e["m"], e["chi"])[0, 1]) < 0.05


def test_chi_peak_refuses_an_edge_maximum():
    """No φ_c when the largest χ is at an end of the grid (rising or falling χ) or all χ
    are equal (none rigid): a grid-edge φ_c would feed β, γ and φ_c(N) a grid choice."""
    phi = np.linspace(0.70, 0.78, 9)
    for chi in (np.exp(20 * (phi - 0.7)), np.exp(-20 * (phi - 0.7)), np.zeros(9)):
        f = fits.chi_peak(phi, chi, np.full(9, 0.01), n_boot=10)
        assert f.params == {} and f.extra["status"] == "no_peak", f.params
        assert "edge" in f.extra["note"]
    with pytest.raises(ValueError, match="positive error"):     # errors are not invented
        fits.chi_peak(phi, np.zeros(9), np.zeros(9))


def test_chi_peak_refuses_a_peak_within_the_errors():
    """A bump of 1.5 errors over a flat χ is no peak (2 combined errors needed on each
    side); 6 errors is one, and its φ_c is the bump's."""
    phi = np.linspace(0.70, 0.78, 9)
    err = np.full(9, 0.1)
    bump = np.exp(-((phi - 0.74) / 0.01) ** 2)
    low = fits.chi_peak(phi, 1 + 1.5 * 0.1 * math.sqrt(2) * bump, err, n_boot=10)
    assert low.params == {} and "combined errors" in low.extra["note"], low.extra
    high = fits.chi_peak(phi, 1 + 6 * 0.1 * bump, err, n_boot=10)
    assert high.params["phi_c"] == pytest.approx(0.74, abs=1e-3)


def _study_curve(seed, chi_noise):
    rows, _ = synthetic.study_rows(np.random.default_rng(seed), chi_noise=chi_noise)
    rs = [r for r in rows if r["N"] == 1000 and r["stress"] == synthetic.STUDY_STRESS]
    return [np.array([r[k] for r in rs]) for k in ("phi", "f_rig", "f_rig_err", "chi_rig",
                                                   "chi_rig_err")]


def test_exponent_errors_include_phi_c_uncertainty():
    """With 20% noise on χ, φ_c is uncertain enough to matter for β (f_rig 2%): the
    bootstrap that finds φ_c again in every replica gives β errors larger than the
    covariance's at fixed φ_c (by 1.25 on average on seeds 0–2; about 1.0 with φ_c held
    fixed in the replicas). Measured over 60 such data sets (seeds 1000–1059, 100
    replicas): β within ±1 error 83% (pull sd 0.79) against 60% (sd 1.08) with the
    covariance errors; φ_c's own pulls have sd 0.69 (its bootstrap errors run large at this
    noise), at 3% noise (40 data sets) 0.89, β's 0.97."""
    ratios = []
    for seed in range(3):
        out = fits.exponents_about_peak(*_study_curve(seed, 0.2), n_boot=100, seed=seed)
        b = out["beta"]
        ratios.append(b.errors["beta"] / b.extra["covariance"]["beta"])
        lo, hi = b.ci["beta"]
        assert lo < b.params["beta"] < hi
        d = out["Delta"]      # from the same replicas: not the quadrature sum
        assert d.errors["Delta"] != pytest.approx(math.hypot(b.errors["beta"],
                                                             out["gamma"].errors["gamma"]))
    assert np.mean(ratios) > 1.1, ratios        # 1.25 on these seeds


def test_wyart_cates_keeps_phi_J_mu_at_most_phi_J_0():
    """Friction jams earlier: φ_J^μ ≤ φ_J^0 by construction, also where the truth has them
    equal (the unconstrained fit crossed them on about half of such data sets), with
    bootstrap errors and intervals."""
    phi = np.repeat([0.70, 0.72, 0.74, 0.76], 4)
    stress = np.tile([0.5, 2.0, 10.0, 100.0], 4)
    eta = fits.wc_viscosity(phi, stress, 2.0, 0.80, 0.80, 3.0)
    err = 0.03 * eta
    for seed in range(4):
        rng = np.random.default_rng(seed)
        f = fits.wyart_cates(phi, stress, eta + err * rng.standard_normal(eta.size), err,
                             n_boot=40, seed=seed)
        assert f.params["phi_J_mu"] <= f.params["phi_J_0"]
        assert f.extra["boot_used"] == 40 and set(f.ci) == set(f.params)
        assert np.all(f.extra["boot"][:, 1] <= f.extra["boot"][:, 2])
        assert f.covers("phi_J_0", 0.80, k=3)


def test_field_collapse_on_curves_without_rigidity_stays_physical():
    """The demo's N = 64 rows (rigidity in one or two snapshots of the last φ): the collapse
    must neither divide by zero (errors scaled out of range by a run-away field) nor run to
    β = 133, γ = −132 with S ≈ 1e-314, as it did; β, γ > 0 and |log h| ≤ 20 are imposed."""
    phi = np.array([0.70, 0.72, 0.74, 0.75, 0.76])
    tiny = 4.46e-4
    data = [dict(phi=phi, m=np.array([0, tiny, 0, 0, 2.68e-3]),
                 m_err=np.array([tiny, tiny, tiny, tiny, 1.38e-3]),
                 chi=np.array([0, 0.03, 0, 0, 0.17]), chi_err=np.array([0.03] * 4 + [0.08])),
            dict(phi=phi, m=np.array([0, 0, 0, 0, tiny]), m_err=np.full(5, tiny),
                 chi=np.array([0, 0, 0, 0, 0.03]), chi_err=np.full(5, 0.03))]
    f = fits.field_collapse(data, p0=[0.74, 0.3, 1.0, -1.0], n_boot=4)
    assert f.params["beta"] > 0 and f.params["gamma"] > 0 and abs(f.params["log_h1"]) <= 20
    assert f.quality > 1e-6, f.quality


def test_collapse_verdict_against_its_replicas():
    """S is judged against 1 ± 3 sd of its bootstrap replicas' S (not their mean, which
    keeps part of a misfit); fewer than MIN_NULL_REPLICAS replicas (or failed ones) give no
    verdict."""
    null = 2.0 + 0.1 * np.linspace(-1.5, 1.5, 16)          # mean 2, sd 0.099
    sd = np.std(null, ddof=1)
    assert fits.collapses(1.0, null) and fits.collapses(1.0 + 2.9 * sd, null)
    assert fits.collapses(1.0 + 3.1 * sd, null) is False and fits.collapses(np.inf, null) is False
    assert fits.overfits(1.0 - 3.1 * sd, null) and not fits.overfits(1.0 - 2.9 * sd, null)
    assert not fits.overfits(5.0, null)
    assert fits.collapses(1.0, null[:7]) is None and fits.overfits(0.0, None) is None
    failed = np.concatenate([null[:7], np.full(9, 1e30)])      # _minimise's failure value
    assert fits.collapses(1.0, failed) is None


def test_collapse_verdict_on_synthetic_field_data():
    """With their true errors the synthetic field data collapse and do not overfit; with
    errors five times too small S is beyond its replicas, five times too large below."""
    data, _ = synthetic.field_data(np.random.default_rng(5), 0.02, 25, False, 0.9)
    for scale, high, low in ((1.0, False, False), (0.2, True, False), (5.0, False, True)):
        d = [dict(e, m_err=e["m_err"] * scale, chi_err=e["chi_err"] * scale) for e in data]
        f = fits.field_collapse(d, FIELD_P0, n_boot=16)
        assert f.extra["boot_quality"].shape == (16,)
        assert (fits.collapses(f.quality, f.extra["boot_quality"]) is False) == high, \
            (scale, f.quality, f.extra["boot_quality"])
        assert fits.overfits(f.quality, f.extra["boot_quality"]) == low, (scale, f.quality)
    # replicas redrawn about the data carry its noise twice: no reference for S
    f = fits.field_collapse(data, FIELD_P0, n_boot=8, redraw_about="data")
    assert "boot_quality" not in f.extra and fits.collapses(f.quality, None) is None
