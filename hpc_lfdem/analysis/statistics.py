"""Errors of correlated time series: integrated autocorrelation time, blocking, jackknife.

Convention: the integrated autocorrelation time is τ = 1 + 2 Σ_{t≥1} ρ(t) (in samples), so the
variance of the mean of n samples is σ² τ / n (τ = 1 for independent samples; an AR(1) series
with coefficient r has τ = (1 + r)/(1 − r)). This is emcee's convention.

- `integrated_time`: τ with Sokal's automatic window (smallest M with M ≥ c τ(M), c = 5), the
  autocorrelation from an FFT. emcee.autocorr.integrated_time computes the same estimator
  (tested to agree); this one also returns whether the series is long enough (n ≥ 50 τ,
  emcee's own criterion) instead of raising.
- `blocking`: Flyvbjerg–Petersen blocking; the error of the mean at the plateau is an
  independent check of σ² τ / n (`blocking_check`: the rule that the analysis applies).
- `mean_error`, `variance_error` (blocked jackknife), `combine` (independent seeds),
  `combine_seeds` (the same, with the scatter between seeds as a floor of the error).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SOKAL_C = 5.0          # window constant (Sokal 1997; emcee's default)
LONG_ENOUGH = 50.0     # n ≥ 50 τ: τ itself is then reliable (emcee's criterion)
MIN_BLOCKS = 32        # blocking levels with fewer blocks are too noisy to use
CHECK_BLOCKS = 16      # blocking_check goes down to 16 blocks: the level's own error (≥ 18%)
                       # widens its tolerance, so a noisy level weakens the check, no more
CHECK_K = 3.0          # blocking_check: disagreement beyond 3 standard errors of the difference
MIN_JACK_BLOCKS = 5    # a jackknife over K blocks has K − 1 degrees of freedom: with K = 2 its
                       # error is as often 0.1 of the truth as not (χ² with one degree); the
                       # block is shortened to give at least 5 (then reliable is false anyway)


def autocorrelation(x: np.ndarray) -> np.ndarray:
    """Normalised autocorrelation ρ(t), t = 0..n−1 (ρ(0) = 1), of a 1-D series, via FFT
    (biased estimator: sums divided by n, as emcee)."""
    x = np.asarray(x, float)
    n = x.size
    if n < 2:
        return np.ones(max(n, 1))
    y = x - x.mean()
    size = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(y, size)
    acf = np.fft.irfft(f * np.conj(f), size)[:n]
    if acf[0] <= 0:                        # constant series
        out = np.zeros(n)
        out[0] = 1.0
        return out
    return acf / acf[0]


@dataclass
class Tau:
    tau: float        # integrated autocorrelation time, samples
    window: int       # Sokal window M
    n: int            # samples
    reliable: bool    # n ≥ 50 τ

    def __float__(self) -> float:
        return self.tau


def integrated_time(x: np.ndarray, c: float = SOKAL_C) -> Tau:
    """τ = 1 + 2 Σ_{t=1}^{M} ρ(t) with Sokal's window: the smallest M with M ≥ c τ(M).
    Without such an M (series too short) the largest window is used; τ is floored at 1 when
    the sum goes negative (anticorrelated noise is treated as independent: errors are not
    understated)."""
    x = np.asarray(x, float)
    n = x.size
    if n < 4:
        return Tau(1.0, 0, n, False)
    rho = autocorrelation(x)
    taus = 2.0 * np.cumsum(rho) - 1.0          # τ(M) for M = 0..n−1
    ok = np.arange(n) >= c * taus
    m = int(np.argmax(ok)) if ok.any() else n - 1
    tau = max(float(taus[m]), 1.0)
    return Tau(tau, m, n, n >= LONG_ENOUGH * tau)


@dataclass
class Blocking:
    levels: np.ndarray     # (K,) block sizes 1, 2, 4, ...
    errors: np.ndarray     # (K,) error of the mean assuming independent blocks
    error_errors: np.ndarray  # (K,) its own standard error, e/√(2(n_b − 1))
    plateau: int           # index of the plateau level (−1: none found)
    error: float           # error of the mean at the plateau (NaN: none)
    tau: float             # implied τ = n error² / σ²


def blocking(x: np.ndarray, min_blocks: int = MIN_BLOCKS) -> Blocking:
    """Flyvbjerg–Petersen blocking: pairwise averaging, error of the mean at each level.
    Plateau (Lee, Kent, Foulkes & Needs, PRE 83, 066706 (2011)): the smallest block size B
    with B³ > 2 n τ_B², τ_B = (e_B / e_1)², at which it holds at every larger level too; none
    (−1) when the last level (≥ min_blocks blocks) fails it, i.e. the series is too short
    for the blocks to outgrow τ. The rule balances the bias of short blocks (∝ τ/B) against
    the noise of few blocks (∝ √(B/n)); it needs n ≳ 130 τ at 16 blocks, 260 τ at 32. (The
    older rule, the first level that no later one significantly exceeds, stopped early:
    0.79–0.96 of the true error on AR(1) series with τ = 9, n = 500–65536.)"""
    x = np.asarray(x, float)
    n0 = x.size
    var0 = x.var(ddof=1) if n0 > 1 else 0.0
    sizes, errs, derrs = [], [], []
    y, b = x.copy(), 1
    while y.size >= min_blocks:
        nb = y.size
        e = math.sqrt(y.var(ddof=1) / nb) if nb > 1 else 0.0
        sizes.append(b)
        errs.append(e)
        derrs.append(e / math.sqrt(2.0 * (nb - 1)))
        m = nb // 2
        y = 0.5 * (y[0:2 * m:2] + y[1:2 * m:2])
        b *= 2
    errs_a, derrs_a = np.array(errs), np.array(derrs)
    if var0 == 0 or not errs:
        plateau = 0 if errs else -1
        err = 0.0 if errs else float("nan")
        return Blocking(np.array(sizes), errs_a, derrs_a, plateau, err, float("nan"))
    big = np.array(sizes, float)**3 > 2.0 * n0 * (errs_a / errs_a[0])**4
    plateau = -1
    if big[-1]:
        plateau = len(big) - 1
        while plateau > 0 and big[plateau - 1]:
            plateau -= 1
    if plateau < 0:
        return Blocking(np.array(sizes), errs_a, derrs_a, -1, float("nan"), float("nan"))
    err = float(errs_a[plateau])
    return Blocking(np.array(sizes), errs_a, derrs_a, plateau, err, n0 * err**2 / var0)


@dataclass
class Check:
    ratio: float      # blocking error at the plateau / the error checked (NaN: no plateau)
    agree: bool       # a plateau, and within CHECK_K standard errors of the difference


def blocking_check(x: np.ndarray, error: float, error_error: float, k: float = CHECK_K,
                   min_blocks: int = CHECK_BLOCKS) -> Check:
    """Whether `error` (of the mean of x, from τ; error_error its own standard error) agrees
    with the blocking error at the plateau: |e_B − e| ≤ k √(δe_B² + δe²), δe_B = e_B/√(2(n_B − 1))
    the plateau's own error. False also when there is no plateau (see `blocking`) or the
    error is not finite."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    b = blocking(x, min_blocks)
    if b.plateau < 0 or not (np.isfinite(error) and error > 0):
        return Check(float("nan"), False)
    de_b = b.error_errors[b.plateau]
    de = error_error if np.isfinite(error_error) else 0.0
    return Check(b.error / error, bool(abs(b.error - error) <= k * math.hypot(de_b, de)))


@dataclass
class Estimate:
    value: float
    error: float      # one standard error (68%)
    tau: float        # integrated autocorrelation time used, samples
    n: int            # samples
    reliable: bool    # n ≥ 50 τ (τ well determined)
    error_error: float = float("nan")   # standard error of `error` itself


def mean_error(x: np.ndarray) -> Estimate:
    """Mean and its standard error √(σ² τ / n) with τ from `integrated_time`; error_error
    from Sokal's var(τ) ≈ 2(2M + 1) τ² / n (M the window): δe/e = √((2M + 1)/(2n))."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    n = x.size
    if n == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), 0, False)
    if n == 1:
        return Estimate(float(x[0]), float("nan"), float("nan"), 1, False)
    t = integrated_time(x)
    e = math.sqrt(x.var(ddof=1) * t.tau / n)
    return Estimate(float(x.mean()), e, t.tau, n, t.reliable,
                    e * math.sqrt((2 * t.window + 1) / (2.0 * n)))


def block_size(x: np.ndarray, c: float = SOKAL_C) -> int:
    """Jackknife block length: c τ samples, τ the larger of the series' and its squares'."""
    x = np.asarray(x, float)
    t = max(integrated_time(x).tau, integrated_time((x - x.mean())**2).tau)
    return max(1, int(math.ceil(c * t)))


def jack_block(n: int, block: int) -> int:
    """The jackknife block for n samples: `block`, shortened to leave MIN_JACK_BLOCKS
    blocks (a series shorter than that: single samples)."""
    return max(1, min(int(block), n // MIN_JACK_BLOCKS))


def jackknife(x: np.ndarray, func, block: int) -> tuple[float, float, int]:
    """Blocked jackknife of func(series) -> float: (func(x), error, number of blocks K).
    The series is cut to K·block samples (the tail dropped); each leave-one-block-out estimate
    uses the others; error² = (K − 1)/K Σ (f_k − f̄)². The block is `jack_block`'s."""
    x = np.asarray(x, float)
    block = jack_block(x.size, block)
    k = x.size // block
    if k < 2:
        return float(func(x)), float("nan"), k
    y = x[:k * block].reshape(k, block)
    full = float(func(x))
    loo = np.array([func(np.delete(y, i, axis=0).ravel()) for i in range(k)])
    err = math.sqrt((k - 1) / k * np.sum((loo - loo.mean())**2))
    return full, err, k


def variance_error(x: np.ndarray, block: int | None = None) -> Estimate:
    """Sample variance (ddof = 1) with a blocked-jackknife error (block: `block_size` unless
    given, shortened by `jack_block`). `tau` of the result is the block length used,
    `reliable` says K ≥ 10 blocks; error_error = error/√(2(K − 1))."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size < 4:
        v = float(x.var(ddof=1)) if x.size > 1 else float("nan")
        return Estimate(v, float("nan"), float("nan"), x.size, False)
    b = jack_block(x.size, block or block_size(x))
    k = x.size // b
    if k < 2:
        return Estimate(float(x.var(ddof=1)), float("nan"), float(b), x.size, False)
    # leave-one-block-out variances from block sums (O(K) instead of O(K n))
    y = x[:k * b].reshape(k, b)
    s1, s2 = y.sum(axis=1), (y**2).sum(axis=1)
    m = (k - 1) * b
    t1, t2 = s1.sum() - s1, s2.sum() - s2
    loo = (t2 - t1**2 / m) / (m - 1)
    err = math.sqrt((k - 1) / k * np.sum((loo - loo.mean())**2))
    return Estimate(float(x.var(ddof=1)), err, float(b), x.size, k >= 10,
                    err / math.sqrt(2.0 * (k - 1)))


def correlation_of_means(a: np.ndarray, b: np.ndarray, block: int | None = None) -> float:
    """Correlation coefficient between the means of two series sampled together (a_t, b_t
    from the same snapshots): that of their block means (block: `block_size` of both
    series' larger, unless given; needs ≥ 3 blocks, else nan). The variance of a series
    fluctuates with the mean of (x − x̄)², so corr(mean, variance) is
    correlation_of_means(x, (x − x̄)²)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    bl = block or max(block_size(a), block_size(b))
    k = a.size // bl
    if k < 3:
        return float("nan")
    am = a[:k * bl].reshape(k, bl).mean(axis=1)
    bm = b[:k * bl].reshape(k, bl).mean(axis=1)
    if am.std() == 0 or bm.std() == 0:
        return 0.0
    return float(np.corrcoef(am, bm)[0, 1])


def _weights(errors: np.ndarray, weights, keep: np.ndarray) -> np.ndarray:
    """Normalised weights of the kept estimates (combine's rule)."""
    if weights is not None:
        w = np.asarray(weights, float)[keep]
    elif np.all(np.isfinite(errors) & (errors > 0)):
        w = 1.0 / errors**2
    else:
        w = np.ones_like(errors)
    return w / w.sum()


def combine(values, errors, weights=None) -> tuple[float, float, float]:
    """Independent estimates of one quantity (e.g. one per seed) combined: weighted mean,
    its error, and χ²/dof of the estimates about it (≈ 1 when the errors are right; NaN for a
    single estimate). Default weights 1/error²; pass weights (e.g. the sample counts) when the
    errors are themselves noisy. Entries with a non-finite value are skipped."""
    v = np.asarray(values, float)
    e = np.asarray(errors, float)
    keep = np.isfinite(v)
    v, e = v[keep], e[keep]
    if v.size == 0:
        return float("nan"), float("nan"), float("nan")
    if v.size == 1:
        return float(v[0]), float(e[0]), float("nan")
    w = _weights(e, weights, keep)
    mean = float(np.sum(w * v))
    err = float(math.sqrt(np.sum(w**2 * e**2))) if np.all(np.isfinite(e)) else float("nan")
    chi2 = float(np.sum((v - mean)**2 / e**2) / (v.size - 1)) if np.all(e > 0) else float("nan")
    return mean, err, chi2


def combine_seeds(values, errors, weights=None) -> tuple[float, float, float]:
    """`combine`, with the error at least the standard error of the weighted mean from the
    scatter of the seeds themselves, √(k/(k − 1) Σ w_i² (v_i − v̄)²) (s/√k for equal
    weights), when there are k ≥ 2 of them. Why the larger of the two rather than the error
    times √(χ²/dof): the per-seed errors are what is in doubt (at σ = 10 one trajectory's
    block errors understated the spread between trajectories about twofold), the scatter
    needs no per-seed error (it works when those are NaN), and for seeds of equal weight the
    two rules agree whenever χ²/dof > 1. Returns (mean, error, χ²/dof as `combine`)."""
    mean, err, chi2 = combine(values, errors, weights)
    v = np.asarray(values, float)
    keep = np.isfinite(v)
    if keep.sum() < 2:
        return mean, err, chi2
    w = _weights(np.asarray(errors, float)[keep], weights, keep)
    k = w.size
    between = math.sqrt(k / (k - 1) * np.sum(w**2 * (v[keep] - mean)**2))
    return mean, (max(err, between) if np.isfinite(err) else between), chi2
