"""Error bars of correlated series: AR(1) replicas with known τ and variance.

AR(1): x_t = r x_{t−1} + ε_t, ε ~ N(0, 1): mean 0, variance 1/(1 − r²), integrated time
τ = (1 + r)/(1 − r) (τ = 1 + 2 Σ ρ(t), ρ(t) = r^t). Coverage tolerances are binomial: with R
replicas the fraction inside ±1 error has standard deviation √(p(1 − p)/R); we allow 3.5 of
them (a false alarm about once in 2000 runs)."""
import math

import numpy as np
import pytest
from scipy.signal import lfilter

from hpc_lfdem.analysis import statistics as st

R_COEF = 0.8
TAU = (1 + R_COEF) / (1 - R_COEF)            # 9
VAR = 1 / (1 - R_COEF**2)
P68 = math.erf(1 / math.sqrt(2))             # 0.6827


def ar1(replicas, n, seed, r=R_COEF):
    rng = np.random.default_rng(seed)
    eps = rng.standard_normal((replicas, n))
    eps[:, 0] *= math.sqrt(1 / (1 - r**2))   # start in the stationary distribution
    return lfilter([1.0], [1.0, -r], eps, axis=1)


def binomial_tol(p, replicas, k=3.5):
    return k * math.sqrt(p * (1 - p) / replicas)


def test_integrated_time_of_ar1_and_agrees_with_emcee():
    from emcee.autocorr import integrated_time as emcee_tau
    x = ar1(20, 50_000, 1)
    taus = np.array([st.integrated_time(xi).tau for xi in x])
    # relative error of a windowed τ estimate ≈ √(2(2M + 1)/n) (Sokal): M ≈ 5τ = 45 -> 4.3%
    # per series; the mean of 20 has ~1%; 4% allows for the window's small bias too
    assert abs(taus.mean() / TAU - 1) < 0.04
    for xi, t in zip(x[:5], taus[:5]):
        assert t == pytest.approx(float(emcee_tau(xi, quiet=True)[0]), rel=1e-9)
    assert st.integrated_time(np.random.default_rng(2).standard_normal(10_000)).tau < 1.1


def test_blocking_plateau_matches_integrated_time():
    x = ar1(10, 2**16, 3)
    for xi in x:
        b = st.blocking(xi)
        t = st.integrated_time(xi)
        assert b.plateau > 0                          # correlated: error grows before it levels
        # both are estimates of √(σ² τ / n); the plateau's own error δe sets the tolerance
        e_tau = math.sqrt(xi.var(ddof=1) * t.tau / xi.size)
        de = b.error_errors[b.plateau]
        assert abs(b.error - e_tau) < 3 * de + 0.05 * e_tau


def test_mean_error_covers_true_mean_at_68_percent():
    reps, n = 1000, 20_000
    x = ar1(reps, n, 4)
    inside = naive = 0
    for xi in x:
        e = st.mean_error(xi)
        inside += abs(e.value) < e.error
        naive += abs(e.value) < math.sqrt(xi.var(ddof=1) / n)
        assert e.reliable                            # n = 20000 ≫ 50 τ = 450
    tol = binomial_tol(P68, reps)
    assert abs(inside / reps - P68) < tol, inside / reps
    # the test can tell: errors ignoring τ (τ = 9, √9 too small) cover only erf(1/(3√2)) ≈ 26%
    assert naive / reps < P68 - 3 * tol


def test_variance_error_covers_true_variance_at_68_percent():
    reps, n = 600, 20_000
    x = ar1(reps, n, 5)
    inside = 0
    blocks = []
    for xi in x:
        e = st.variance_error(xi)
        inside += abs(e.value - VAR) < e.error
        blocks.append(e.tau)
        assert e.reliable
    # the jackknife error has K − 1 ≈ 400 degrees of freedom: its t-distribution's 68% point
    # differs from the normal one by < 0.1%, far inside the binomial tolerance
    assert abs(inside / reps - P68) < binomial_tol(P68, reps), inside / reps
    assert np.median(blocks) >= 5 * TAU * 0.8        # blocks ≈ 5τ long


def test_variance_error_of_short_series_keeps_five_blocks():
    """41 snapshots with τ = 4 (a pilot point had this): 5 τ blocks left 1–3 of them, and a
    jackknife over 2 blocks gave errors below a quarter of the true spread on 7% of the
    series (one pilot point: χ_rig = 81 ± 0.7 where its neighbours had ± 8–15). With at
    lea5 blocks that falls to 2%, and no error is missing."""
    x = ar1(2000, 41, 11, r=0.6)
    got = [st.variance_error(xi) for xi in x]
    err = np.array([e.error for e in got])
    spread = np.std([e.value for e in got])
    assert all(41 // int(e.tau) >= st.MIN_JACK_BLOCKS for e in got)
    assert np.all(np.isfinite(err))
    assert np.mean(err < 0.25 * spread) < 0.035
    assert not any(e.reliable for e in got)


def test_jackknife_of_variance_equals_fast_variance_error():
    x = ar1(1, 3000, 6)[0]
    e = st.variance_error(x, block=50)
    full, err, k = st.jackknife(x, lambda y: y.var(ddof=1), 50)
    assert k == 60 and full == pytest.approx(e.value) and err == pytest.approx(e.error)


def test_seeds_combined_cover_at_68_percent():
    """Four independent seeds of 5000 samples: the combined mean's error covers as stated."""
    reps, seeds, n = 500, 4, 5000
    x = ar1(reps * seeds, n, 7).reshape(reps, seeds, n)
    inside = 0
    chi2 = []
    for rep in x:
        ests = [st.mean_error(s) for s in rep]
        m, e, c = st.combine([q.value for q in ests], [q.error for q in ests],
                             weights=[q.n for q in ests])
        inside += abs(m) < e
        chi2.append(c)
    assert abs(inside / reps - P68) < binomial_tol(P68, reps)
    # χ²/dof of 4 seeds has mean 1 and sd √(2/3) per replica: the mean of 500 is 1 ± 0.037;
    # 0.15 is 4 of those (the estimated errors add a little spread of their own)
    assert abs(np.mean(chi2) - 1) < 0.15


def test_combine_single_and_empty():
    assert st.combine([2.0], [0.5]) == (2.0, 0.5, pytest.approx(float("nan"), nan_ok=True))
    m, e, _ = st.combine([1.0, 3.0], [1.0, 1.0])
    assert m == 2.0 and e == pytest.approx(1 / math.sqrt(2))
    assert math.isnan(st.combine([], [])[0])


def test_correlation_of_means_of_two_series_sampled_together():
    """a = x, b = x + w with x AR(1) (τ = 9) and w white noise of variance τ·var(x): the means
    have equal variances from x and w, so correlation 1/√2, while the series themselves
    correlate at 1/√(1 + τ) ≈ 0.32. Over 40 replicas the mean estimate is within 0.03 of
    1/√2 (one estimate from ~200 blocks has sd ~0.04, the mean ~0.007); b independent of a
    gives ~0."""
    x = ar1(40, 20_000, 11)
    w = np.random.default_rng(12).standard_normal(x.shape) * math.sqrt(TAU * VAR)
    r = [st.correlation_of_means(a, a + b) for a, b in zip(x, w)]
    assert abs(np.mean(r) - 1 / math.sqrt(2)) < 0.03, np.mean(r)
    r0 = [st.correlation_of_means(a, b) for a, b in zip(x, w)]
    assert abs(np.mean(r0)) < 0.03
    assert math.isnan(st.correlation_of_means(x[0][:20], w[0][:20], block=10))


def test_blocking_check_agrees_on_long_ar1_and_finds_no_plateau_on_short():
    """τ = 9. n = 20 000 (2200 τ): the τ-based errors of the mean and (jackknife) of the
    variance agree with the blocking plateau (measured over 200 replicas: every one agreed,
    ratio 0.99 ± 0.06 for the mean); an error that ignores τ (3× too small) does not.
    n = 1000 (110 τ, 'reliable' by n ≥ 50 τ): no plateau (B³ > 2nτ² needs B ≈ 55, which
    leaves fewer than 16 blocks), so no agreement either."""
    for xi in ar1(10, 20_000, 21):
        e = st.mean_error(xi)
        c = st.blocking_check(xi, e.error, e.error_error)
        assert c.agree and 0.8 < c.ratio < 1.2, c
        v = st.variance_error(xi)
        c = st.blocking_check((xi - xi.mean())**2, v.error, v.error_error)
        assert c.agree and 0.8 < c.ratio < 1.2, c
        naive = math.sqrt(xi.var(ddof=1) / xi.size)
        c = st.blocking_check(xi, naive, 0.0)
        assert not c.agree and 2.2 < c.ratio < 3.8, c          # √τ = 3, δe_B ≈ 8%
    for xi in ar1(10, 1000, 22):
        e = st.mean_error(xi)
        assert e.reliable
        c = st.blocking_check(xi, e.error, e.error_error)
        assert not c.agree and math.isnan(c.ratio)
        assert st.blocking(xi, st.CHECK_BLOCKS).plateau == -1


def test_blocking_plateau_is_not_early():
    """The plateau's error is within 5% of the exact error of the mean on average (the
    earlier rule, the first level no later one significantly exceeds, gave 0.89 of it here):
    AR(1), τ = 9, n = 5000, 100 replicas, exact error √(σ² τ / n) with σ² = 1/(1 − r²)."""
    x = ar1(100, 5000, 23)
    ratios = [st.blocking(xi, st.CHECK_BLOCKS).error / math.sqrt(VAR * TAU / 5000) for xi in x]
    assert abs(np.mean(ratios) - 1) < 0.05, np.mean(ratios)


def test_combine_seeds_widens_errors_of_seeds_that_scatter():
    """Four seeds whose means scatter about the truth by twice their stated errors (as one
    trajectory's block errors understated the spread between trajectories at σ = 10): the
    plain combination covers erf(1/√10) ≈ 34%, combine_seeds about what the between-seed
    standard error with 3 degrees of freedom gives (Student's t: 61%; measured 62% over 4000).
    With right errors it covers a little more than 68% (73%: the larger of two estimates)."""
    rng = np.random.default_rng(24)
    reps, k = 1000, 4
    cover = {False: 0, True: 0}
    right = 0
    chi2 = []
    for _ in range(reps):
        noise = rng.standard_normal(k)
        v = noise + 2.0 * rng.standard_normal(k)
        e = np.ones(k)
        m, err, c = st.combine(v, e, weights=np.ones(k))
        cover[False] += abs(m) < err
        m, err, c = st.combine_seeds(v, e, weights=np.ones(k))
        cover[True] += abs(m) < err
        chi2.append(c)
        m, err, _ = st.combine_seeds(noise, e, weights=np.ones(k))
        right += abs(m) < err
    t3 = 0.609                                # P(|t| < 1), 3 degrees of freedom
    assert cover[False] / reps < 0.34 + binomial_tol(0.34, reps)
    assert abs(cover[True] / reps - t3) < binomial_tol(t3, reps) + 0.02, cover[True] / reps
    assert P68 < right / reps < 0.78, right / reps
    assert abs(np.mean(chi2) - 5.0) < 0.5       # 1 + 2²: the χ²/dof says so
    # the scatter alone when the seeds have no errors of their own
    m, err, c = st.combine_seeds([1.0, 3.0], [float("nan")] * 2, weights=[1, 1])
    assert m == 2.0 and err == pytest.approx(1.0) and math.isnan(c)
    assert st.combine_seeds([2.0], [0.5])[1] == 0.5
