"""Fits of the critical behaviour: φ_c, exponents, scaling collapses, Wyart–Cates.

Every fit returns a `Fit`: parameter values, one-standard-error errors and, where computed,
68% bootstrap intervals (16th–84th percentiles). Errors from covariance use the data's errors
as absolute (scipy's absolute_sigma=True), so they are right when the data errors are.

- `chi_peak`: φ_c as the vertex of a weighted parabola through the points around the largest
  χ_rig, CI by parametric bootstrap (data redrawn within their errors, the fit redone with its
  own choice of the peak's neighbourhood); refused (no φ_c, a note why) when the largest χ
  is at an end of the grid or does not rise 2 combined errors above each side.
- `exponents_about_peak`: φ_c from the peak, then β and γ with φ_c fixed and Δ = β + γ,
  errors from a bootstrap of the whole chain (φ_c found again in every replica);
  `free_phi_c`: φ_c and β from f_rig with φ_c free, a second estimate of φ_c.
- `power_law`: y = A (s (x − x_c))^p, s = ±1 the side of the data, nonlinear least squares;
  β from f_rig ∝ (φ − φ_c)^β (s = +1, p = β), γ from χ_rig ∝ |φ − φ_c|^−γ (p = −γ).
- `size_exponent`: τ from P(n) ∝ n^−τ, weighted straight line in log–log on [n_min, n_max].
- `collapse`: Houdayer–Hartmann quality S of a data collapse (the master curve at each point
  from the other curves: their straight line, or, continuous, their interpolations),
  minimised over the scaling parameters; `finite_size_collapse` (m L^{β/ν}, χ L^{−γ/ν}
  against (T − T_c) L^{1/ν}) and `field_collapse` (m h^{−β/Δ}, χ h^{γ/Δ} against
  (φ − φ_c) h^{−1/Δ}, Δ = β + γ, one field h(μ) per friction coefficient, h of the first μ
  fixed to 1).
- `extrapolate_phi_c`: φ_c(N) = φ_c∞ + a N^{−1/(2ν)} (2D: L ∝ √N, so N^{−1/(2ν)} = L^{−1/ν});
  ν fixed (default 4/3, 2D percolation's, only as a default) or free.
- `wyart_cates`: η_r = A (1 − φ/φ_J(σ))^−2, φ_J(σ) = f φ_J^μ + (1 − f) φ_J^0 with
  f(σ) = exp(−σ*/σ) (the LF-DEM group's form), one fit over all (φ, σ) of one μ, with
  φ_J^μ ≤ φ_J^0 and bootstrap errors.
Points without a usable error (finite, > 0) are left out of a fit, never given one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np
from scipy import optimize


@dataclass
class Fit:
    """name: what was fitted; params / errors: dict name -> value / one standard error;
    ci: dict name -> (lo, hi) 68% bootstrap interval where computed; quality: χ²/dof or S;
    n: points used; extra: anything else (arrays, flags)."""
    name: str
    params: dict
    errors: dict
    ci: dict = field(default_factory=dict)
    quality: float = float("nan")
    n: int = 0
    extra: dict = field(default_factory=dict)

    def interval(self, key: str, k: float = 1.0) -> tuple[float, float]:
        """value ± k errors (the bootstrap interval for k = 1 when there is one)."""
        if k == 1.0 and key in self.ci:
            return self.ci[key]
        v, e = self.params[key], self.errors[key]
        return v - k * e, v + k * e

    def covers(self, key: str, truth: float, k: float = 1.0) -> bool:
        lo, hi = self.interval(key, k)
        return lo <= truth <= hi

    def rows(self) -> list[dict]:
        """One CSV row per parameter."""
        out = []
        for k, v in self.params.items():
            lo, hi = self.ci.get(k, (float("nan"), float("nan")))
            out.append(dict(fit=self.name, param=k, value=v, error=self.errors.get(k, np.nan),
                            ci_lo=lo, ci_hi=hi, quality=self.quality, n=self.n))
        return out


def _usable(dy) -> np.ndarray:
    """Where an error is known (finite, > 0). Points without one are left out of a fit
    rather than given an invented error."""
    dy = np.asarray(dy, float)
    return np.isfinite(dy) & (dy > 0)


def _with_errors(dy, *arrays):
    """The arrays (and dy) at the points with a usable error; ValueError when none has one
    (a fit then has nothing to weigh its points or its errors by)."""
    if dy is None:
        raise ValueError("no errors given: a fit would have to invent them")
    keep = _usable(dy)
    if not keep.any():
        raise ValueError("no point has a usable error (finite, > 0)")
    return [np.asarray(a, float)[keep] for a in arrays] + [np.asarray(dy, float)[keep]]


# ---------------------------------------------------------------- the χ peak

PEAK_Z = 2.0     # how far (in combined errors) the peak must rise above each side's lowest value


def _vertex(x, y, dy, n_points):
    k = int(np.argmax(y))
    lo = max(0, min(k - n_points // 2, x.size - n_points))
    sl = slice(lo, lo + n_points)
    a, b, _ = np.polyfit(x[sl], y[sl], 2, w=1.0 / dy[sl])
    if a >= 0:                      # no maximum: the data's own maximum
        return float(x[k])
    return float(np.clip(-b / (2 * a), x[sl][0], x[sl][-1]))


def _peak_data(x, y, dy):
    """x, y, dy sorted by x at the points with finite y and a finite error ≥ 0, and the
    weights' errors: a zero error (χ = 0 in every snapshot) weighs as the curve's smallest
    positive one. ValueError without any positive error."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if dy is None:
        raise ValueError("chi_peak needs the errors of χ")
    dy = np.asarray(dy, float)
    keep = np.isfinite(x) & np.isfinite(y) & np.isfinite(dy) & (dy >= 0)
    o = np.argsort(x[keep], kind="stable")
    x, y, dy = x[keep][o], y[keep][o], dy[keep][o]
    if not (dy > 0).any():
        raise ValueError("chi_peak: no point has a positive error")
    return x, y, dy, np.where(dy > 0, dy, dy[dy > 0].min())


def peak_refusal(x, y, dy, z: float = PEAK_Z) -> str:
    """Why the maximum of y(x) (sorted) is not a peak, or "" when it is one: the largest
    value is at an end of the grid (so φ_c may lie outside it, or there is no φ_c), or it
    does not rise z combined errors above the lowest value on each side."""
    k = int(np.argmax(y))
    if k == 0 or k == x.size - 1:
        return (f"no peak: the largest χ is at the grid's edge (φ = {x[k]:.4g}) or all are "
                f"equal")
    for side, sl in (("below", slice(0, k)), ("above", slice(k + 1, None))):
        j = int(np.argmin(y[sl])) + (0 if side == "below" else k + 1)
        rise = (y[k] - y[j]) / math.hypot(dy[k], dy[j]) if dy[k] or dy[j] else math.inf
        if rise < z:
            return (f"no peak: the largest χ ({y[k]:.3g} ± {dy[k]:.2g} at φ = {x[k]:.4g}) "
                    f"rises {rise:.2f} combined errors above the lowest {side} it "
                    f"(φ = {x[j]:.4g}; {z:g} needed)")
    return ""


def chi_peak(x, y, dy, n_points: int = 5, n_boot: int = 400, seed: int = 0,
             z: float = PEAK_Z) -> Fit:
    """φ_c from the peak of χ_rig(φ): vertex of a parabola fitted (weights 1/dy) through the
    n_points around the largest value. Bootstrap: y redrawn as y + dy·N(0, 1). x: (n,),
    sorted or not; y, dy: (n,). The vertex is kept inside the points used.
    Refused (a Fit without parameters, extra['note'] the reason, extra['status'] =
    'no_peak') when the largest value is at an end of the grid or is not significant
    (peak_refusal): a grid-edge φ_c would be a grid choice, not a critical point, and the
    absence of a peak (the paper's finding at σ = 1) is itself the result. Points without
    a finite error are left out (extra['dropped'])."""
    n_in = np.asarray(x).size
    x, y, dy, w = _peak_data(x, y, dy)
    n_points = min(n_points, x.size)
    if n_points < 3:
        raise ValueError("chi_peak needs at least 3 points with errors")
    extra = {"dropped": n_in - x.size, "argmax_phi": float(x[int(np.argmax(y))])}
    why = peak_refusal(x, y, dy, z)
    if why:
        return Fit("chi_peak", {}, {}, n=int(x.size),
                   extra=dict(extra, note=why, status="no_peak"))
    best = _vertex(x, y, w, n_points)
    rng = np.random.default_rng(seed)
    boot = np.array([_vertex(x, y + dy * rng.standard_normal(y.size), w, n_points)
                     for _ in range(n_boot)])
    lo, hi = np.percentile(boot, [15.865, 84.135])
    return Fit("chi_peak", {"phi_c": best}, {"phi_c": float(np.std(boot))},
               {"phi_c": (float(lo), float(hi))}, n=n_points,
               extra=dict(extra, boot=boot, status="ok"))


# ---------------------------------------------------------------- power laws

def power_law(x, y, dy, side: int = +1, xc: float | None = None, p0=None,
              n_boot: int = 0, seed: int = 0) -> Fit:
    """y = A (side·(x − x_c))^p on points with side·(x − x_c) > 0. x_c free unless given.
    p0: (A, p[, x_c]) start. Errors from the covariance; with n_boot > 0 also bootstrap
    intervals (data redrawn within dy; the replicas in extra['boot']). Points without a
    usable error are left out."""
    x, y, dy = _with_errors(dy, x, y)
    free_c = xc is None

    def model(xx, a, p, c=xc):
        u = side * (xx - c)
        return a * np.power(np.where(u > 0, u, np.nan), p)

    if p0 is None:
        c0 = (x.min() - 0.05 * np.ptp(x) if side > 0 else x.max() + 0.05 * np.ptp(x)) \
            if free_c else xc
        p0 = (float(np.median(y)), 0.5 if side > 0 else -1.0, c0)
    start = list(p0) if free_c else list(p0[:2])
    if free_c:
        bounds = ([-np.inf, -np.inf, -np.inf], [np.inf, np.inf, x.min()]) if side > 0 else \
            ([-np.inf, -np.inf, x.max()], [np.inf, np.inf, np.inf])
        start[2] = min(start[2], x.min() - 1e-9) if side > 0 else max(start[2], x.max() + 1e-9)
    else:
        keep = side * (x - xc) > 0
        x, y, dy = x[keep], y[keep], dy[keep]
        bounds = (-np.inf, np.inf)

    def fit_once(yy, first):
        def f(xx, *q):
            out = model(xx, *q)
            return np.where(np.isfinite(out), out, 1e30)
        q, cov = optimize.curve_fit(f, x, yy, p0=first, sigma=dy, absolute_sigma=True,
                                    bounds=bounds, maxfev=20000)
        return q, cov

    q, cov = fit_once(y, start)
    names = ["A", "p", "x_c"][:len(q)]
    res = (y - model(x, *q)) / dy
    dof = max(x.size - len(q), 1)
    fit = Fit("power_law", dict(zip(names, map(float, q))),
              dict(zip(names, map(float, np.sqrt(np.diag(cov))))),
              quality=float(np.nansum(res**2) / dof), n=int(x.size))
    if n_boot:
        rng = np.random.default_rng(seed)
        qs = []
        for _ in range(n_boot):
            try:
                # from the optimum: a replica's minimum is near it, and it is faster
                qs.append(fit_once(y + dy * rng.standard_normal(y.size), q)[0])
            except (RuntimeError, ValueError):
                continue
        qs = np.array(qs)
        for k, nm in enumerate(names):
            lo, hi = np.percentile(qs[:, k], [15.865, 84.135])
            fit.ci[nm] = (float(lo), float(hi))
        fit.extra["boot"] = qs
    return fit


def size_exponent(n, p, dp, n_min: float, n_max: float, edges=None, n_boot: int = 0,
                  seed: int = 0) -> Fit:
    """τ of P(n) ∝ n^−τ over bins with n_min ≤ n ≤ n_max and P > 0. With the integer bin
    edges (as point.size_distribution gives), the model of a bin is the mean of c n^−τ over
    its integers (exact for log bins, where the value at the geometric centre is biased);
    without, a weighted straight line in log–log. Log errors dp/P. Errors from the
    covariance; with n_boot > 0 also 16–84% intervals of a parametric bootstrap (P redrawn
    within dp; a replica with a bin at P ≤ 0 is left out, extra['boot_used'])."""
    n, p, dp = (np.asarray(a, float) for a in (n, p, dp))
    keep = (n >= n_min) & (n <= n_max) & (p > 0) & (dp > 0)
    if keep.sum() < 3:
        raise ValueError("size_exponent needs 3 bins with P > 0 in the range")
    lx, ls = np.log(n[keep]), dp[keep] / p[keep]
    bins = None if edges is None else \
        [np.arange(edges[k], edges[k + 1], dtype=float)
         for k in np.flatnonzero(keep)]

    def model(_, tau, logc):
        return np.array([logc + np.log(np.mean(b ** -tau)) for b in bins])

    def fit_once(ly):
        coef, cov = np.polyfit(lx, ly, 1, w=1.0 / ls, cov="unscaled")
        if bins is None:
            res = (ly - np.polyval(coef, lx)) / ls
            return np.array([-coef[0], coef[1]]), cov[::-1, ::-1] * np.array([[1, -1],
                                                                            [-1, 1]]), res
        q, cov = optimize.curve_fit(model, lx, ly, p0=[-coef[0], coef[1]], sigma=ls,
                                    absolute_sigma=True)
        return q, cov, (ly - model(lx, *q)) / ls

    q, cov, res = fit_once(np.log(p[keep]))
    fit = Fit("size_exponent", {"tau": float(q[0]), "log_c": float(q[1])},
              {"tau": float(math.sqrt(cov[0, 0])), "log_c": float(math.sqrt(cov[1, 1]))},
              quality=float(np.sum(res**2) / max(keep.sum() - 2, 1)), n=int(keep.sum()))
    if n_boot:
        rng = np.random.default_rng(seed)
        boot = []
        for _ in range(n_boot):
            pr = p[keep] + dp[keep] * rng.standard_normal(ls.size)
            if np.all(pr > 0):
                boot.append(fit_once(np.log(pr))[0])
        boot = np.array(boot).reshape(-1, 2)
        fit.extra["boot_used"] = len(boot)
        for j, k in enumerate(("tau", "log_c")):
            if len(boot) >= 2:
                fit.ci[k] = tuple(float(v) for v in np.percentile(boot[:, j],
                                                                  [15.865, 84.135]))
    return fit


def delta_exponent(beta: Fit, gamma: Fit, beta_key: str = "beta",
                   gamma_key: str = "gamma") -> Fit:
    """Δ = β + γ. With paired bootstrap replicas (extra['boot_key'] of both, one entry per
    replica, nan where it failed; exponents_about_peak's) the spread and 16–84% interval
    of their sum: β and γ about the same φ_c are correlated through it. Otherwise the
    errors added in quadrature (independent fits)."""
    v = beta.params[beta_key] + gamma.params[gamma_key]
    bb, gb = beta.extra.get("boot_key"), gamma.extra.get("boot_key")
    if bb is not None and gb is not None and len(bb) == len(gb):
        d = np.asarray(bb) + np.asarray(gb)
        d = d[np.isfinite(d)]
        if d.size >= 2:
            lo, hi = np.percentile(d, [15.865, 84.135])
            return Fit("Delta", {"Delta": v}, {"Delta": float(np.std(d, ddof=1))},
                       {"Delta": (float(lo), float(hi))}, n=int(d.size))
    return Fit("Delta", {"Delta": v},
               {"Delta": math.hypot(beta.errors[beta_key], gamma.errors[gamma_key])})


# ---------------------------------------------------------------- exponents about the peak

SEPARATION = 2.0   # the fixed-φ_c power laws use points this many φ_c errors from it


def _fixed_c(x, y, dy, side, pc, p0, name):
    """y = A (side (x − pc))^p with pc fixed, renamed: β (p) for side +1, γ (−p) for −1."""
    f = power_law(x, y, dy, side=side, xc=pc, p0=p0)
    f.name = name
    if side < 0:
        f.params = {"A": f.params["A"], "gamma": -f.params["p"]}
        f.errors = {"A": f.errors["A"], "gamma": f.errors["p"]}
    else:
        f.params = {"A": f.params["A"], "beta": f.params["p"]}
        f.errors = {"A": f.errors["A"], "beta": f.errors["p"]}
    return f


def _sides(phi, f, chi, pc, sep):
    """The points of the β fit (above φ_c + sep, f > 0) and of the γ fit (below φ_c − sep,
    χ > 0), both without the point of the largest χ: the rounded top of the peak, not a
    point of either power law (one a fraction of an error from φ_c swings them)."""
    top = phi[int(np.argmax(chi))]
    return (phi > max(pc + sep, top)) & (f > 0), (phi < min(pc - sep, top)) & (chi > 0)


def exponents_about_peak(phi, f, df, chi, dchi, corr=None, n_points: int = 5,
                         n_boot: int = 200, seed: int = 0,
                         separation: float = SEPARATION) -> dict:
    """φ_c from the χ_rig peak, then β from f_rig ∝ (φ − φ_c)^β above it and γ from
    χ_rig ∝ (φ_c − φ)^−γ below it with φ_c fixed, and Δ = β + γ. Returns dict of Fits
    chi_peak, beta, gamma, Delta (a Fit without parameters and with extra['note'] where
    one cannot be made; only chi_peak when there is no peak).
    The power laws use the points more than `separation` errors of φ_c from it and not
    the point of the largest χ (_sides): a point at φ_c, whose side is unknown, would swing
    the fit. Their errors and 16–84% intervals
    are a parametric bootstrap of the whole chain: f_rig and χ_rig redrawn within their
    errors (with their correlation corr per point: the same snapshots give both), φ_c
    found again on the redrawn χ, the points chosen about it and both laws refitted, so
    they include φ_c's uncertainty; the covariance errors at fixed φ_c stay in
    extra['covariance']. Points without a finite χ error are left out."""
    phi, f, df, chi, dchi = (np.asarray(a, float) for a in (phi, f, df, chi, dchi))
    corr = np.zeros(phi.size) if corr is None else \
        np.clip(np.nan_to_num(np.asarray(corr, float)), -1, 1)
    keep = np.isfinite(phi) & np.isfinite(chi) & np.isfinite(dchi) & (dchi >= 0)
    o = np.argsort(phi[keep], kind="stable")
    phi, f, df, chi, dchi, corr = (a[keep][o] for a in (phi, f, df, chi, dchi, corr))
    pk = chi_peak(phi, chi, dchi, n_points=min(n_points, phi.size), seed=seed)
    out = {"chi_peak": pk}
    if not pk.params:
        return out
    pc, sep = pk.params["phi_c"], separation * pk.errors["phi_c"]
    above, below = _sides(phi, f, chi, pc, sep)
    for name, side, sel, y, dy, p0 in (("beta", +1, above, f, df, (float(np.nanmax(f)), 0.5)),
                                       ("gamma", -1, below, chi, dchi,
                                        (float(np.min(chi[chi > 0], initial=1.0)), -1.0))):
        if sel.sum() < 3:
            out[name] = Fit(name, {}, {}, extra={"note": f"fewer than 3 points "
                            f"{'above' if side > 0 else 'below'} φ_c ± {separation:g} errors"})
            continue
        try:
            out[name] = _fixed_c(phi[sel], y[sel], dy[sel], side, pc, p0, name)
        except (RuntimeError, ValueError) as exc:
            out[name] = Fit(name, {}, {}, extra={"note": str(exc)})
    fitted = [k for k in ("beta", "gamma") if out[k].params]
    if n_boot and fitted:
        _chain_bootstrap(out, fitted, phi, f, df, chi, dchi, corr, n_points, n_boot, seed,
                         separation)
    if out["beta"].params and out["gamma"].params:
        out["Delta"] = delta_exponent(out["beta"], out["gamma"])
    else:
        out["Delta"] = Fit("Delta", {}, {}, extra={"note": "needs both β and γ"})
    return out


def _chain_bootstrap(out, fitted, phi, f, df, chi, dchi, corr, n_points, n_boot, seed,
                     separation):
    """exponents_about_peak's bootstrap: replaces the errors of the fits in `fitted`."""
    rng = np.random.default_rng(seed + 1)
    _, _, _, w = _peak_data(phi, chi, dchi)
    sep = separation * out["chi_peak"].errors["phi_c"]
    dfe = np.where(np.isfinite(df), df, 0.0)
    reps = {k: [] for k in fitted}
    for _ in range(n_boot):
        zf, zc = rng.standard_normal((2, phi.size))
        zc = corr * zf + np.sqrt(1 - corr**2) * zc
        fr, cr = f + dfe * zf, chi + dchi * zc
        pc = _vertex(phi, cr, w, min(n_points, phi.size))
        above, below = _sides(phi, fr, cr, pc, sep)
        for k in fitted:
            fit = out[k]
            side, sel, y, dy = (+1, above, fr, df) if k == "beta" else (-1, below, cr, dchi)
            q = [np.nan] * 3
            if sel.sum() >= 3:
                try:
                    g = _fixed_c(phi[sel], y[sel], dy[sel], side, pc,
                                 (fit.params["A"], side * fit.params[k]), k)
                    q = [g.params["A"], g.params[k], pc]
                except (RuntimeError, ValueError):
                    pass
            reps[k].append(q)
    for k in fitted:
        fit, r = out[k], np.array(reps[k])
        ok = np.isfinite(r[:, 0])
        fit.extra.update(covariance=dict(fit.errors), boot=r[ok], boot_key=r[:, 1],
                         boot_used=int(ok.sum()))
        if ok.sum() < 2:
            fit.extra["note"] = "bootstrap failed: covariance errors at fixed φ_c"
            continue
        for j, nm in enumerate(("A", k)):
            fit.errors[nm] = float(np.std(r[ok, j], ddof=1))
            fit.ci[nm] = tuple(float(v) for v in np.percentile(r[ok, j], [15.865, 84.135]))
        if ok.sum() < 0.9 * n_boot:
            fit.extra["note"] = f"{n_boot - ok.sum()} of {n_boot} bootstrap replicas failed"


def free_phi_c(phi, f, df, chi, n_boot: int = 200, seed: int = 0) -> Fit:
    """φ_c and β from f_rig = A (φ − φ_c)^β with φ_c free, on the points above the largest
    χ_rig (the grid point, not the fitted peak: this estimate does not use chi_peak's) with
    f_rig > 0: a second estimate of φ_c beside the χ peak. Errors from the covariance,
    16–84% intervals from n_boot replicas (data redrawn within their errors). φ_c is
    bounded by the first point used; extra['note'] says when it stops there."""
    phi, f, df, chi = (np.asarray(a, float) for a in (phi, f, df, chi))
    ok = np.isfinite(chi)
    if not ok.any():
        raise ValueError("no χ_rig")
    sel = (phi > phi[ok][np.argmax(chi[ok])]) & (f > 0) & _usable(df)
    if sel.sum() < 4:
        raise ValueError("fewer than 4 points above the largest χ_rig")
    x = phi[sel]
    step = np.min(np.diff(np.sort(x)))
    fit = power_law(x, f[sel], df[sel], side=+1, p0=(float(f[sel].max()), 0.5, x.min() - step),
                    n_boot=n_boot, seed=seed)
    ren = {"A": "A", "p": "beta", "x_c": "phi_c"}
    fit.params = {ren[k]: v for k, v in fit.params.items()}
    fit.errors = {ren[k]: v for k, v in fit.errors.items()}
    fit.ci = {ren[k]: v for k, v in fit.ci.items()}
    fit.name = "phi_c_free"
    if x.min() - fit.params["phi_c"] < 1e-6 * step:
        fit.extra["note"] = "φ_c at its bound (the first point used)"
    return fit


# ---------------------------------------------------------------- collapse

MASTERS = ("line", "interpolate")


@numba.njit(cache=True)
def _master_at(x, y, dy, start, i, interpolate):
    """The master curve Y at point i and its variance dY², from the curves other than the
    point's own (each sorted by x, curve k = start[k]..start[k+1]) whose range holds x[i];
    for each, its two points bracketing x[i]. interpolate=False (Houdayer and Hartmann):
    one weighted straight line through all those points. interpolate=True: each curve
    interpolated linearly between its two points, Y_q = (1 − t) y_j + t y_{j+1} with
    variance (1 − t)² dy_j² + t² dy_{j+1}², the Y_q combined by inverse variance.
    Weights 1/dy²; a point without an error cannot weigh. Returns (Y, dY², ok)."""
    x0 = x[i]
    K = Kx = Ky = Kxx = Kxy = 0.0          # the line's weighted sums
    W = WY = 0.0                           # the interpolations'
    m = 0
    for q in range(start.size - 1):
        a, b = start[q], start[q + 1]
        if a <= i < b or b - a < 2 or x0 < x[a] or x0 >= x[b - 1]:
            continue
        j = np.searchsorted(x[a:b], x0, side="right") + a   # x[j-1] <= x0 < x[j]
        if interpolate:
            if not (dy[j - 1] > 0.0 and dy[j] > 0.0):
                continue
            t = (x0 - x[j - 1]) / (x[j] - x[j - 1])
            v = (1.0 - t) * (1.0 - t) * dy[j - 1] * dy[j - 1] + t * t * dy[j] * dy[j]
            if not (v > 0.0 and v < np.inf):   # errors scaled out of range (h far off)
                continue
            W += 1.0 / v
            WY += ((1.0 - t) * y[j - 1] + t * y[j]) / v
            m += 2
            continue
        for k in (j - 1, j):
            if not (dy[k] * dy[k] > 0.0 and dy[k] < np.inf):
                continue
            w = 1.0 / (dy[k] * dy[k])
            K += w
            Kx += w * x[k]
            Ky += w * y[k]
            Kxx += w * x[k] * x[k]
            Kxy += w * x[k] * y[k]
            m += 1
    if m < 2:
        return 0.0, 0.0, False
    if interpolate:
        return WY / W, 1.0 / W, True
    det = K * Kxx - Kx * Kx
    if det <= 1e-12 * K * Kxx:
        return 0.0, 0.0, False
    yfit = (Kxx * Ky - Kx * Kxy) / det + (K * Kxy - Kx * Ky) / det * x0
    return yfit, (Kxx - 2.0 * x0 * Kx + x0 * x0 * K) / det, True


@numba.njit(cache=True)
def _hh_sum(x, y, dy, start, interpolate):
    """Σ (y − Y)²/(dy² + dY²) and the number of terms, over the points with a master curve
    (_master_at); see collapse_quality."""
    total = 0.0
    count = 0
    for i in range(x.size):
        yfit, dy2, ok = _master_at(x, y, dy, start, i, interpolate)
        if not ok:
            continue
        r = y[i] - yfit
        var = dy[i] * dy[i] + dy2
        if not var > 0.0:
            continue
        total += r * r / var
        count += 1
    return total, count


@numba.njit(cache=True)
def _master_all(x, y, dy, start, interpolate):
    """Y and dY² of _master_at at every point (nan where there is none)."""
    Y = np.full(x.size, np.nan)
    V = np.full(x.size, np.nan)
    for i in range(x.size):
        yfit, dy2, ok = _master_at(x, y, dy, start, i, interpolate)
        if ok:
            Y[i] = yfit
            V[i] = dy2
    return Y, V


def _packed(sets):
    """The curves sorted by x and concatenated: x, y, dy, start (curve k is
    start[k]..start[k+1]) and each curve's sorting order."""
    xs, ys, ds, orders, start = [], [], [], [], [0]
    for x, y, dy in sets:
        x, y, dy = (np.asarray(a, float) for a in (x, y, dy))
        o = np.argsort(x, kind="stable")
        xs.append(x[o])
        ys.append(y[o])
        ds.append(dy[o])
        orders.append(o)
        start.append(start[-1] + x.size)
    return (np.concatenate(xs), np.concatenate(ys), np.concatenate(ds),
            np.array(start, np.int64), orders)


def _check_master(master):
    if master not in MASTERS:
        raise ValueError(f"master must be one of {MASTERS}")
    return master == "interpolate"


def collapse_quality(sets, master: str = "line") -> tuple[float, int]:
    """Quality of a collapse after Houdayer and Hartmann (PRB 70, 014418, 2004): sets is a
    list of (x, y, dy) arrays (one per curve). For each point, the two points of every
    *other* curve bracketing its x give the master curve Y and its error dY there;
    S = (1/N) Σ (y − Y)² / (dy² + dY²) over the N points with neighbours on at least one
    other curve (≈ 1 for a collapse within the errors). Returns (S, N); (inf, 0) without
    any overlap.
    master="line" is Houdayer and Hartmann's: one weighted straight line (weights 1/dy²)
    through all the bracketing points. With three or more curves it jumps whenever the
    parameters move a point past a point of another curve (one of the four points the line
    goes through is swapped for the next), and S with it, by about 2|r|·δr: on the
    synthetic field data several units of N·S at points a few errors off, a fraction of an
    error apart in the parameters. master="interpolate": each other curve interpolated
    linearly between its two bracketing points (error (1 − t)² dy_j² + t² dy_{j+1}²) and
    the curves combined by inverse variance; at a passing point both brackets give that
    point's value and error, so S is continuous except where a point enters or leaves a
    curve's range. For two curves the two are the same."""
    interpolate = _check_master(master)
    if len(sets) < 2:
        return float("inf"), 0
    x, y, dy, start, _ = _packed(sets)
    total, count = _hh_sum(x, y, dy, start, interpolate)
    return (total / count if count else float("inf")), int(count)


MIN_NULL_REPLICAS = 8     # fewer bootstrap replicas give no verdict on S


def _null(boot_quality):
    """(mean, standard deviation) of the replicas' S, or None with too few of them."""
    q = np.asarray(boot_quality if boot_quality is not None else [], float)
    q = q[np.isfinite(q) & (q < 1e29)]
    if q.size < MIN_NULL_REPLICAS:
        return None
    return float(q.mean()), float(q.std(ddof=1))


def collapses(quality: float, boot_quality) -> bool | None:
    """Whether a collapse's S is within what its errors allow: S ≤ 1 + 3 s, s the standard
    deviation of the S of its bootstrap replicas (fit.extra['boot_quality']: the data
    redrawn within their errors and m–χ correlation, each collapsed again). The spread of S
    is not √(2/n): the shared neighbours of the master curve and the m–χ correlation widen
    it, and the replicas carry both. On 200 synthetic field data sets (146 points,
    scripts/coverage_collapse.py --seeds 200 --boot 16 [--corr 0.9]) S had median 0.946
    and sd 0.138 uncorrelated and 0.177 at ρ = 0.9 (√(2/n) = 0.117), the replicas' S an sd
    of 0.139 and 0.181; this rule flagged none of the 200 uncorrelated sets and 1 high and
    1 low at ρ = 0.9 (√(2/n) alone: 2 % high and 3.5 % low there). The centre is 1, not the replicas' mean: they are redrawn about
    master_values, which pools each point with the master curve and so keeps part of any
    misfit (on the 2D Ising data at L = 64, S = 3.18 and its replicas 2.77 ± 0.30). None
    with fewer than MIN_NULL_REPLICAS replicas (no verdict). Above it the data do not
    collapse within their errors (a misfit such as corrections to scaling, errors too
    small, or points too sparse for the interpolated master curve on precise data). On the
    2D Ising model in a field S was 2.1–16 on 50 points while β was 2.7–116 errors off
    (docs/results.md). overfits() is the other side."""
    null = _null(boot_quality)
    if null is None:
        return None
    return bool(np.isfinite(quality) and quality <= 1.0 + 3.0 * null[1])


def overfits(quality: float, boot_quality) -> bool | None:
    """Whether a collapse's S is too small for its errors: S < 1 − 3 s (s as in
    collapses()). The points scatter about the master curve less than their errors say
    (errors overestimated, or points correlated with each other, as points sharing
    configurations), so the collapse's bootstrap intervals, which resample within those
    errors, are too wide. None without enough replicas."""
    null = _null(boot_quality)
    if null is None:
        return None
    return bool(np.isfinite(quality) and quality < 1.0 - 3.0 * null[1])


def joint_quality(groups: dict, master: str = "line") -> tuple[float, int]:
    """S of several observables collapsed at once: groups maps an observable's name to its
    list of (x, y, dy) curves; each is collapsed on its own and S is the mean over all points
    (N·S summed). Returns (S, N); (inf, 0) when some observable has no overlap."""
    tot, cnt = 0.0, 0
    for sets in groups.values():
        s, n = collapse_quality(sets, master)
        if n == 0 or not np.isfinite(s):
            return float("inf"), 0
        tot += s * n
        cnt += n
    return (tot / cnt if cnt else float("inf")), cnt


def master_values(groups: dict, data, master: str = "interpolate"):
    """The fitted model of a collapse read back at every point: data (a list of dicts) with
    each observable of groups (make_groups(params, data): {key: [(x, y, dy), ...]}, one
    curve per data set that has key, in order) replaced at each point by the master curve
    there, pooled with the point's own value by inverse variance ((y/dy² + Y/dY²) /
    (1/dy² + 1/dY²): the collapse's estimate of the scaling function at that x), unscaled
    by the factor make_groups applied (read off the errors: dy / key_err). Points without
    a master curve keep their value. The base of the collapse's parametric bootstrap."""
    interpolate = _check_master(master)
    out = [dict(d) for d in data]
    for key, sets in groups.items():
        owners = [i for i, d in enumerate(data) if d.get(key) is not None]
        if len(owners) != len(sets):
            raise ValueError(f"master_values: {len(sets)} curves of {key!r} for "
                             f"{len(owners)} data sets with it")
        x, y, dy, start, orders = _packed(sets)
        Y, V = _master_all(x, y, dy, start, interpolate)
        for c, i in enumerate(owners):
            sl = slice(start[c], start[c + 1])
            yc, dc, Yc, Vc = y[sl], dy[sl], Y[sl], V[sl]
            ok = np.isfinite(Yc) & (dc > 0) & (Vc > 0)
            wy = np.where(ok, dc, 1.0) ** -2.0
            wY = np.where(ok, Vc, 1.0) ** -1.0
            fitted = np.where(ok, (yc * wy + np.where(ok, Yc, 0.0) * wY) / (wy + wY), yc)
            err = np.asarray(data[i][key + "_err"], float)[orders[c]]
            scale = np.divide(dc, err, out=np.full(err.shape, np.nan), where=err > 0)
            new = np.array(data[i][key], float)
            new[orders[c]] = np.where(np.isfinite(scale) & (scale > 0), fitted / scale,
                                      new[orders[c]])
            out[i][key] = new
    return out


def _minimise(objective, p0, steps, restart: bool = True):
    simplex = [np.asarray(p0, float)]
    for k, s in enumerate(steps):
        v = np.array(p0, float)
        v[k] += s
        simplex.append(v)
    # S is O(1) and its noise-driven structure is much coarser than 1e-6
    opts = dict(xatol=1e-6, fatol=1e-6, maxiter=20000, maxfev=20000)
    best = optimize.minimize(objective, p0, method="Nelder-Mead",
                             options=dict(initial_simplex=np.array(simplex), **opts))
    if not restart:
        return best.x
    # one restart from the optimum escapes most of the simplex's premature stops
    restart = [best.x] + [best.x + np.eye(len(p0))[k] * 0.2 * s for k, s in enumerate(steps)]
    best = optimize.minimize(objective, best.x, method="Nelder-Mead",
                             options=dict(initial_simplex=np.array(restart), **opts))
    return best.x


def collapse(make_groups, p0, steps, names, data=None, n_boot: int = 0, resample=None,
             seed: int = 0, master: str = "line", redraw_about: str = "data") -> Fit:
    """Minimise S = joint_quality(make_groups(params, data), master) over params (Nelder–Mead
    from p0, or from each row of a 2-D p0 keeping the lowest S; initial steps `steps`).
    make_groups(params, data) -> {observable: [(x, y, dy), ...]}; master: collapse_quality's
    master curve, "line" (Houdayer and Hartmann's) or "interpolate" (continuous where
    points pass each other; field_collapse's).
    Errors: with n_boot > 0 (the default of the wrappers), the standard deviation of the
    parameters over n_boot parametric-bootstrap collapses (resample(base, rng) redraws a
    data set within its errors; each collapse starts at the optimum), and their 16–84%
    intervals in `ci` (from 16 replicas those cover ~61% for Gaussian estimates, against
    67% for ± the standard deviation). redraw_about="master" redraws about the fitted
    collapse (master_values at the optimum: each point's value on the master curve), the
    parametric bootstrap proper; "data" redraws about the data themselves, so that every
    replica carries their noise twice, once in the base and once redrawn (with the
    interpolated master curve that made the field collapse's errors 4–15% too large, issue
    12). The errors are one standard error of the statistical kind only (no corrections to
    scaling; see finite_size_collapse's systematic); field_collapse says how they were
    checked.
    With n_boot = 0, from the curvature of N·S at the minimum (N·S read as a χ², Δχ² = 1,
    scaled by √S_min when S_min > 1); S is not a χ² (every point is both datum and
    neighbour, and the bracketing neighbours change with the parameters), and on the 2D
    Ising test these errors came out ~10× smaller than the bootstrap's: use them only as a
    rough guide (on the synthetic field data 0.8–1.4 of the spread, 49–82% within ±1; with
    the straight-line master curve 0.6–1.2, 28–66%). The curvature errors stay in
    extra['curvature']."""
    _check_master(master)
    if redraw_about not in ("data", "master"):
        raise ValueError("redraw_about must be 'data' or 'master'")

    def objective_on(d):
        def f(p):
            s, n = joint_quality(make_groups(p, d), master)
            return s if np.isfinite(s) and n > 0 else 1e30
        return f

    objective = objective_on(data)
    starts = np.atleast_2d(np.asarray(p0, float))      # several starts: the best S wins
    best = min((_minimise(objective, q, steps) for q in starts), key=objective)
    s_min, n = joint_quality(make_groups(best, data), master)
    if n == 0:
        raise ValueError("collapse: the curves do not overlap (or carry no errors)")
    k = len(best)
    h = np.array([max(abs(s) * 0.05, 1e-6) for s in steps])
    chi2 = lambda p: n * objective(p)                     # noqa: E731
    f0 = chi2(best)
    H = np.empty((k, k))
    for a in range(k):
        ea = np.eye(k)[a] * h[a]
        H[a, a] = (chi2(best + ea) - 2 * f0 + chi2(best - ea)) / h[a]**2
        for b in range(a + 1, k):
            eb = np.eye(k)[b] * h[b]
            H[a, b] = H[b, a] = (chi2(best + ea + eb) - chi2(best + ea - eb)
                                 - chi2(best - ea + eb) + chi2(best - ea - eb)) / (4 * h[a] * h[b])
    scale = max(s_min, 1.0)
    try:
        cov = 2.0 * np.linalg.inv(H) * scale
        err = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        cov, err = np.full((k, k), np.nan), np.full(k, np.nan)
    fit = Fit("collapse", dict(zip(names, map(float, best))), dict(zip(names, map(float, err))),
              quality=float(s_min), n=int(n), extra={"cov": cov})
    if n_boot and resample is not None:
        rng = np.random.default_rng(seed)
        base = master_values(make_groups(best, data), data, master) \
            if redraw_about == "master" else data
        # full initial steps and a restart: a small simplex at the optimum would stay near
        # it and understate the spread
        boots, quals = [], []
        for _ in range(n_boot):
            f_rep = objective_on(resample(base, rng))
            boots.append(_minimise(f_rep, best, steps))
            quals.append(f_rep(boots[-1]))
        boots = np.array(boots)
        # S of each replica at its own optimum, for the spread S has from the data's noise
        # (collapses, overfits); replicas redrawn about the data carry the noise twice and
        # are no such reference
        if redraw_about == "master":
            fit.extra["boot_quality"] = np.array(quals)
        fit.extra["boot_base"] = redraw_about
        fit.extra["curvature"] = dict(fit.errors)
        for j, nm in enumerate(names):
            lo, hi = np.percentile(boots[:, j], [15.865, 84.135])
            fit.ci[nm] = (float(lo), float(hi))
            fit.errors[nm] = float(np.std(boots[:, j], ddof=1))
        fit.extra["boot"] = boots
    return fit


def _redraw(data, rng):
    """Data sets with m and χ redrawn within their errors (parametric bootstrap), with the
    correlation m_chi_corr (per point) between the two where a data set gives it: m and χ
    measured on the same snapshots are not independent (on the 2D Ising data r ≈ 0.99)."""
    out = []
    for d in data:
        e = dict(d)
        z = {k: rng.standard_normal(d[k].size) for k in ("m", "chi") if d.get(k) is not None}
        r = d.get("m_chi_corr")
        if r is not None and len(z) == 2:
            r = np.clip(np.nan_to_num(np.asarray(r, float)), -1.0, 1.0)
            z["chi"] = r * z["m"] + np.sqrt(1.0 - r * r) * z["chi"]
        for key, zk in z.items():
            e[key] = d[key] + d[key + "_err"] * zk
        out.append(e)
    return out


def finite_size_collapse(data, p0, steps=None, n_boot: int = 16, seed: int = 0,
                         use=("m", "chi"), systematic: bool = True, master: str = "line",
                         redraw_about: str = "data") -> Fit:
    """Collapse of m L^{β/ν} and χ L^{−γ/ν} against (T − T_c) L^{1/ν}, jointly (shared T_c
    and ν). data: list of dicts with L, T (n,), m, m_err, chi, chi_err (n,); p0: (T_c, ν,
    β/ν, γ/ν). Params T_c, nu, beta_nu, gamma_nu; β = β/ν·ν and γ = γ/ν·ν are added with
    errors propagated through the covariance (and bootstrap intervals when n_boot > 0).
    systematic: corrections to scaling, which grow away from T_c and towards small L, are
    estimated by redoing the collapse on a narrower window (≥ 5 points per size: the lowest
    and highest temperature of every size left out; extra['narrow']) and without the
    smallest size (≥ 4 sizes; extra['larger']); each change of a parameter is added in
    quadrature to its error. The statistical errors alone stay in extra['statistical'].
    Why both: on 2D Ising data (L = 16–48, 100 000 flips per temperature, seed 9000) the
    collapse had S = 2.1, the narrow window moved nothing and the pulls were 2.4–2.8 (4.0 for
    β/ν); without L = 16, S = 1.0 and every pull was within 1. The change from one size
    step is not the whole bias: on synthetic data with m, χ ∝ (1 + 1/L), L = 8–64, the
    exponents' pulls fell from ~23 to ~3 only. A large S (≫ 1 + √(2/N)) says the data do
    not collapse within their errors.
    master and redraw_about as in `collapse`; the defaults stay Houdayer and Hartmann's
    straight line and the redraw about the data. Why, measured on the 2D Ising test data
    (L = 16, 24, 32, 9 temperatures, 8000 flips, seed 0): S has a valley along T_c–ν from
    the truth (interpolated: S = 1.21 on 50 of 54 points) to T_c = 2.21, ν = 1.45,
    β/ν = 0.01 (S = 0.94 on 48), lowest there with either master curve (the line: 0.90 on
    48, against 1.22 near the truth); from (2.29, 1.3, 0.1, 2.0) the interpolated curve
    runs there (pulls −2.7 in T_c, −3.4 in β), the line stops near the truth by luck. It is
    not the overlap's doing: with the points lacking a master curve counted at their
    expected 1 (S over all 54 points), the valley is still lower (0.95 against 1.20), and
    that count makes dropping a point pay whenever its term exceeds 1 rather than S, which
    with S_min > 1 (2.3 below) favours less overlap; it was not adopted. The valley is the
    data's: three sizes a factor 2 apart barely separate T_c from ν. Over seeds 0–8 of
    those data the quick test (all four within two errors) passed with the line on 4 (seeds 0,
    1, 2, 4) and with the interpolated curve on 3 (2, 4, 5); the largest pulls were 6.2
    (line, seed 6) and 3.4 (interpolated, seed 3): at this size the errors do not cover
    the valley, whichever the master curve, and the quick test's pass is partly its seed. With 100 000 flips, L = 16–48
    (seed 9100) there is one minimum and the two agree: S = 2.40 and 2.26, pulls T_c −1.15
    and −1.04, ν +0.24 and +0.24, β −1.94 and −1.75, γ +0.33 and +0.31."""
    def make_groups(p, d):
        tc, nu, bn, gn = p
        if nu <= 0.05:
            return {}
        out = {k: [] for k in use}
        for e in d:
            x = (e["T"] - tc) * e["L"] ** (1.0 / nu)
            if "m" in use:
                out["m"].append((x, e["m"] * e["L"] ** bn, e["m_err"] * e["L"] ** bn))
            if "chi" in use:
                out["chi"].append((x, e["chi"] * e["L"] ** -gn, e["chi_err"] * e["L"] ** -gn))
        return out

    steps = steps or [0.02, 0.1, 0.02, 0.1]
    names = ["T_c", "nu", "beta_nu", "gamma_nu"]
    fit = collapse(make_groups, p0, steps, names, data, n_boot, _redraw, seed, master,
                   redraw_about)
    _derived(fit, "beta", "beta_nu", "nu")
    _derived(fit, "gamma", "gamma_nu", "nu")
    fit.name = "finite_size_collapse"
    fit.extra["make_groups"] = make_groups
    if systematic:
        variants = {}
        if min(d["T"].size for d in data) >= 5:
            variants["narrow"] = [_trim(d) for d in data]
        if len(data) >= 4:        # three sizes left at least: two cannot fix T_c and ν
            smallest = min(d["L"] for d in data)
            variants["larger"] = [d for d in data if d["L"] != smallest]
        fit.extra["statistical"] = dict(fit.errors)
        for key, rest in variants.items():
            alt = collapse(make_groups, [fit.params[k] for k in names], steps, names, rest,
                           n_boot=0, master=master)
            _derived(alt, "beta", "beta_nu", "nu")
            _derived(alt, "gamma", "gamma_nu", "nu")
            fit.extra[key] = alt
        for k in fit.params:
            shifts = [fit.extra[v].params[k] - fit.params[k] for v in variants]
            fit.errors[k] = float(math.sqrt(fit.errors[k]**2 + sum(d * d for d in shifts)))
    return fit


def _trim(d: dict) -> dict:
    """A data set without its lowest and highest temperature (or φ)."""
    key = "T" if "T" in d else "phi"
    o = np.argsort(d[key])[1:-1]
    return {k: (v[o] if isinstance(v, np.ndarray) and v.shape == d[key].shape else v)
            for k, v in d.items()}


def _derived(fit: Fit, name: str, a: str, b: str) -> None:
    """fit.params[name] = params[a]·params[b] with the covariance's error (and bootstrap)."""
    keys = list(fit.params)
    ia, ib = keys.index(a), keys.index(b)
    va, vb = fit.params[a], fit.params[b]
    cov = fit.extra.get("cov")
    cov_n = cov.shape[0] if cov is not None else len(keys)
    g = np.zeros(cov_n)
    g[ia], g[ib] = vb, va
    fit.params[name] = va * vb
    fit.errors[name] = float(math.sqrt(max(g @ cov @ g, 0))) if cov is not None and \
        np.all(np.isfinite(cov)) else float("nan")
    if "boot" in fit.extra:
        b_ = fit.extra["boot"][:, ia] * fit.extra["boot"][:, ib]
        lo, hi = np.percentile(b_, [15.865, 84.135])
        fit.ci[name] = (float(lo), float(hi))
        fit.errors[name] = float(np.std(b_, ddof=1))


def field_collapse(data, p0, steps=None, n_boot: int = 16, seed: int = 0,
                   master: str = "interpolate", redraw_about: str = "master") -> Fit:
    """Field-scaling collapse over friction: m h^{−β/Δ} and χ h^{γ/Δ} against
    (φ − φ_c) h^{−1/Δ}, Δ = β + γ, jointly. data: list of dicts (one per μ, the first is the
    reference with h = 1) with phi, m, m_err, chi, chi_err (n,) arrays; p0: (φ_c, β, γ,
    log h_1, log h_2, ...). Params phi_c, beta, gamma, log_h1..; Δ added with its error
    (with n_boot > 0 the bootstrap spread of β + γ: β and γ are anticorrelated). Each data
    set may give m_chi_corr (n,), the correlation of the m and χ errors (they come from the
    same snapshots), which the bootstrap redraw keeps. Errors: see `collapse`; master and
    redraw_about as there (the defaults since issue 12; master="line", redraw_about="data"
    is the collapse before it).
    Checked on synthetic data with known answers (synthetic.field_data: noise 2%, m–χ
    correlation 0.9, grids not aligned; scripts/coverage_collapse.py, tests/unit/
    test_fits.py). The estimates are unbiased (mean minus truth ≤ 0.02 of their spread, over
    3000 data sets) and Gaussian (skewness and excess kurtosis ≤ 0.15); the bootstrap
    errors (16 replicas) are 0.97, 0.99, 0.98, 0.98, 1.00 of the spread for φ_c, β, γ,
    log h_1, log h_2 (± 0.016; spread over 4200 data sets, errors over 1200) and scatter
    from one data set to the next as 16 Gaussian replicas must, so the pulls (estimate −
    truth)/error follow Student's t with 15 degrees of freedom: over 1200 data sets 62.7,
    64.7, 65.7, 65.6, 66.9% within ±1 error (± 1.4), 65.1% pooled, and 94.2% within ±2,
    against t's 66.7 and 93.6%. φ_c's shortfall is partly its error (3% low) and partly
    these data sets (their φ_c spread 3% above the 4200's).
    Before issue 12 (the straight line, data redrawn): S jumped wherever a point passed a
    point of another curve (collapse_quality), Nelder–Mead stopped between the jumps (a
    thorough restart moved φ_c by 0.4 of its spread, rms), and φ_c came out 0.17 of its
    spread high (± 0.02, 3000 data sets) with errors whose squares scattered from one data
    set to the next with a relative variance of 0.22 (16 Gaussian replicas: 0.13) without
    following the actual deviations: 60.7 ± 2.0% within ±1 over 600 data sets. Redrawn
    about the data with the interpolated master curve, the errors were 4–15% too large (a
    replica carries the data's noise twice)."""
    k = len(data)

    def make_groups(p, d):
        pc, beta, gamma = p[:3]
        delta = beta + gamma
        # f_rig vanishes at φ_c and χ_rig diverges there: β, γ > 0; and h within e^±20, as
        # a run-away of the fields scales every curve out of the others' range
        if beta <= 0 or gamma <= 0 or delta <= 0.05 or np.any(np.abs(p[3:]) > 20):
            return {}
        logh = np.concatenate([[0.0], p[3:]])
        out = {"m": [], "chi": []}
        for e, lh in zip(d, logh):
            h = math.exp(lh)
            x = (e["phi"] - pc) * h ** (-1.0 / delta)
            ym = h ** (-beta / delta)
            out["m"].append((x, e["m"] * ym, e["m_err"] * ym))
            if e.get("chi") is not None:
                yc = h ** (gamma / delta)
                out["chi"].append((x, e["chi"] * yc, e["chi_err"] * yc))
        return {k: v for k, v in out.items() if v}

    names = ["phi_c", "beta", "gamma"] + [f"log_h{j}" for j in range(1, k)]
    steps = steps or [0.005, 0.05, 0.2] + [0.3] * (k - 1)
    fit = collapse(make_groups, p0, steps, names, data, n_boot, _redraw, seed, master,
                   redraw_about)
    fit.extra["make_groups"] = make_groups
    cov = fit.extra["cov"]
    fit.params["Delta"] = fit.params["beta"] + fit.params["gamma"]
    fit.errors["Delta"] = float(math.sqrt(max(cov[1, 1] + cov[2, 2] + 2 * cov[1, 2], 0))) \
        if np.all(np.isfinite(cov[1:3, 1:3])) else float("nan")
    if "boot" in fit.extra:                 # the bootstrap's, like β's and γ's
        d = fit.extra["boot"][:, 1] + fit.extra["boot"][:, 2]
        lo, hi = np.percentile(d, [15.865, 84.135])
        fit.ci["Delta"] = (float(lo), float(hi))
        fit.errors["Delta"] = float(np.std(d, ddof=1))
    fit.name = "field_collapse"
    return fit


# ---------------------------------------------------------------- φ_c(N), Wyart–Cates

def extrapolate_phi_c(n, phi_c, err, nu: float | None = 4.0 / 3.0) -> Fit:
    """φ_c(N) = φ_c∞ + a N^{−1/(2ν)}. ν fixed (a weighted straight line in N^{−1/(2ν)}) or
    free (nu=None: three-parameter nonlinear fit, needs ≥ 4 sizes)."""
    n, y, e = _with_errors(err, n, phi_c)
    if nu is not None:
        u = n ** (-1.0 / (2 * nu))
        coef, cov = np.polyfit(u, y, 1, w=1 / e, cov="unscaled")
        res = (y - np.polyval(coef, u)) / e
        return Fit("phi_c_extrapolation", {"phi_c_inf": float(coef[1]), "a": float(coef[0]),
                                           "nu": nu},
                   {"phi_c_inf": float(math.sqrt(cov[1, 1])), "a": float(math.sqrt(cov[0, 0])),
                    "nu": 0.0}, quality=float(np.sum(res**2) / max(n.size - 2, 1)), n=n.size)
    f = lambda nn, c, a, v: c + a * nn ** (-1.0 / (2 * v))            # noqa: E731
    q, cov = optimize.curve_fit(f, n, y, p0=(y[-1], 0.0, 1.0), sigma=e, absolute_sigma=True,
                                bounds=([-np.inf, -np.inf, 0.1], [np.inf, np.inf, 10]))
    res = (y - f(n, *q)) / e
    return Fit("phi_c_extrapolation", dict(zip(("phi_c_inf", "a", "nu"), map(float, q))),
               dict(zip(("phi_c_inf", "a", "nu"), map(float, np.sqrt(np.diag(cov))))),
               quality=float(np.sum(res**2) / max(n.size - 3, 1)), n=n.size)


def wc_phi_j(stress, phi_mu, phi_0, sigma_star):
    """φ_J(σ) = f φ_J^μ + (1 − f) φ_J^0, f = exp(−σ*/σ)."""
    f = np.exp(-sigma_star / np.asarray(stress, float))
    return f * phi_mu + (1 - f) * phi_0


def wc_viscosity(phi, stress, a, phi_mu, phi_0, sigma_star):
    """η_r = A (1 − φ/φ_J(σ))^−2 (inf where φ ≥ φ_J)."""
    u = 1.0 - np.asarray(phi, float) / wc_phi_j(stress, phi_mu, phi_0, sigma_star)
    return np.where(u > 0, a / np.where(u > 0, u, 1.0)**2, np.inf)


WC_NAMES = ("A", "phi_J_mu", "phi_J_0", "sigma_star")


def _wc_fit(x, ly, le, start):
    """One Wyart–Cates fit in log η over (A, φ_J^0, d = φ_J^0 − φ_J^μ ≥ 0, σ*): the bound
    on d keeps φ_J^μ ≤ φ_J^0 (friction jams earlier). Returns (A, φ_J^μ, φ_J^0, σ*), cov
    of the fitted parameters, residuals."""
    def f(xx, a, pj0, d, ss):
        v = wc_viscosity(xx[0], xx[1], a, pj0 - d, pj0, ss)
        return np.log(np.where(np.isfinite(v), v, 1e30))

    q, cov = optimize.curve_fit(f, x, ly, p0=start, sigma=le, absolute_sigma=True,
                                bounds=([1e-6, 0.3, 0.0, 1e-6], [1e6, 1.0, 0.7, 1e6]),
                                maxfev=20000)
    a, pj0, d, ss = q
    return np.array([a, pj0 - d, pj0, ss]), cov, (ly - f(x, *q)) / le


def wyart_cates(phi, stress, eta, eta_err, p0=None, n_boot: int = 100, seed: int = 0) -> Fit:
    """Fit of the Wyart–Cates form to η_r(φ, σ) of one μ, in log η (weights η/δη); points
    with a non-finite η (jammed) or no usable error are left out. Params A, phi_J_mu,
    phi_J_0, sigma_star, with φ_J^μ ≤ φ_J^0 by construction (fitted as φ_J^0 and their
    difference, bounded at 0). p0: (A, φ_J^μ, φ_J^0, σ*). Errors: with n_boot > 0 the
    spread of a parametric bootstrap (log η redrawn within its errors, each refit from the
    optimum) and its 16–84% intervals; the covariance's (which a bound at d = 0 makes
    meaningless for φ_J^μ) stay in extra['covariance']."""
    phi, stress, eta = (np.asarray(a, float) for a in (phi, stress, eta))
    keep = np.isfinite(eta) & (eta > 0) & _usable(eta_err)
    if not keep.any():
        raise ValueError("no flowing point with a usable error")
    phi, stress, eta = phi[keep], stress[keep], eta[keep]
    le = np.asarray(eta_err, float)[keep] / eta
    if p0 is None:
        p0 = (1.0, phi.max() + 0.01, min(phi.max() + 0.05, 0.89), float(np.median(stress)))
    start = [p0[0], max(p0[2], p0[1]), max(p0[2] - p0[1], 0.0), p0[3]]
    x, ly = np.vstack([phi, stress]), np.log(eta)
    q, cov, res = _wc_fit(x, ly, le, start)
    jac = np.array([[1, 0, 0, 0], [0, 1, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], float)
    cerr = np.sqrt(np.clip(np.diag(jac @ cov @ jac.T), 0, None))
    fit = Fit("wyart_cates", dict(zip(WC_NAMES, map(float, q))),
              dict(zip(WC_NAMES, map(float, cerr))),
              quality=float(np.sum(res**2) / max(phi.size - 4, 1)), n=int(phi.size),
              extra={"covariance": dict(zip(WC_NAMES, map(float, cerr)))})
    if n_boot:
        rng = np.random.default_rng(seed)
        best = [q[0], q[2], q[2] - q[1], q[3]]
        boot = []
        for _ in range(n_boot):
            try:
                boot.append(_wc_fit(x, ly + le * rng.standard_normal(ly.size), le, best)[0])
            except (RuntimeError, ValueError):
                continue
        boot = np.array(boot).reshape(-1, 4)
        fit.extra.update(boot=boot, boot_used=len(boot))
        if len(boot) >= 2:
            for j, k in enumerate(WC_NAMES):
                fit.errors[k] = float(np.std(boot[:, j], ddof=1))
                fit.ci[k] = tuple(float(v) for v in np.percentile(boot[:, j],
                                                                  [15.865, 84.135]))
    return fit
