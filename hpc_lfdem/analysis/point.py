"""Observables of one state point (φ, σ, μ, N) from its run files (one per seed).

Steady state: rows and snapshots with strain > `transient` (strain units). A snapshot
with reason 'stop' (the final snapshot of a run stopped by a signal, off the snapshot grid)
is left out.

Rigidity (per snapshot, from /rigidity):
- f_rig = ⟨m_rig⟩, m_rig the bulk-rigid fraction of particles (docs/rigidity.md);
- χ_rig = N ⟨δm_rig²⟩ = N (⟨m²⟩ − ⟨m⟩²), N the number of particles; error: blocked jackknife;
- P(n): distribution of rigid-cluster sizes n (particles per cluster, all clusters of all
  steady snapshots pooled), on logarithmic bins of integers, normalised so Σ P(n_b) w_b = 1
  (w_b the number of integers in bin b); errors by jackknife over blocks of 5 τ snapshots,
  τ that of the per-snapshot histogram (its slowest bin), as consecutive snapshots share
  their clusters;
- ⟨n⟩ = Σ n² P(n) / Σ n P(n) = Σ_clusters n² / Σ_clusters n (the weight-average size, as in
  Santra et al.; every cluster included, also a spanning one). Error by jackknife over blocks
  of snapshots.

Rheology (time series): η_r = ⟨σ_xy⟩_t / ⟨γ̇⟩_t (strain-weighted mean of σ_xy/γ̇, in η0),
and the parts η_contact, η_repulsive, η_hydro from the σ_xy parts (their sum is η_r minus
the solvent's 1 when the solvent is counted in hydro: see docs/physics.md). The steady rows are
cut into strain bins of `bin_strain`; each bin gives Σ σ dt / Σ γ̇ dt, and the error of the
mean over bins accounts for their correlation (statistics.mean_error).

Seeds are independent samples: their estimates are combined with weights ∝ samples, and the
error is at least the standard error from the scatter between the seeds
(statistics.combine_seeds); NAME_chi2 is χ²/dof of the seeds about the combination with
their own errors (≈ 1 when those are right; NaN for one seed).

Check of the errors (f_rig, χ_rig, η): per seed, the error from τ (f_rig, η: σ² τ / n; χ_rig:
the blocked jackknife) against the blocking error at its plateau (statistics.blocking_check:
within 3 standard errors of the difference, the plateau's own and that of the τ error).
NAME_block is the blocking error over the τ-based one, for the seeds combined (NaN when a seed
has no plateau: too short, n ≲ 130 τ), NAME_block_ok whether every seed agrees; `reliable`:
every series ≥ 50 τ long and the three checks agree. The check is of the per-seed errors,
before the scatter between seeds widens them.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from hpc_lfdem.analysis import statistics as st
from hpc_lfdem.io.reader import open_run

PARTS = {"eta": "stress_total", "eta_contact": "stress_contact",
         "eta_repulsive": "stress_repulsive", "eta_hydro": "stress_hydro"}


def log_bins(n_max: int, per_decade: int = 5) -> np.ndarray:
    """Integer bin edges [e_k, e_{k+1}) covering 1..n_max, about `per_decade` per decade
    (each bin at least one integer wide)."""
    raw = np.logspace(0, math.log10(n_max + 1), max(2, int(per_decade * math.log10(n_max + 1))
                                                      + 1))
    edges = np.unique(np.floor(raw).astype(np.int64))
    if edges[-1] <= n_max:
        edges = np.append(edges, n_max + 1)
    return edges


def size_distribution(sizes, n_max: int, per_decade: int = 5, block: int | None = None):
    """(centres, P, P_err, edges): P(n) on log bins (see module doc); centres are geometric
    means of the first and last integer of each bin. sizes: a list of per-snapshot arrays of
    cluster sizes (P_err by jackknife over blocks of `block` snapshots, default 5 τ with τ
    the largest of the per-snapshot counts' of each bin; Poisson with fewer than 2 blocks),
    or one array of independent clusters (P_err from Poisson counts)."""
    edges = log_bins(n_max, per_decade)
    width = np.diff(edges).astype(float)
    centres = np.sqrt(edges[:-1] * (edges[1:] - 1.0))
    if isinstance(sizes, np.ndarray):
        counts, _ = np.histogram(sizes, bins=edges)
        total = max(int(np.sum(counts)), 1)
        return centres, counts / (total * width), np.sqrt(counts) / (total * width), edges
    hist = snapshot_histograms(sizes, edges)
    counts = hist.sum(axis=0)
    total = max(int(np.sum(counts)), 1)
    p = counts / (total * width)
    if block is None:
        block = histogram_block(hist)
    err = _bins_jackknife(hist, block)
    if err is None:          # too few snapshots for 2 blocks: the clusters as independent
        err = np.sqrt(counts) / total
    return centres, p, err / width, edges


def snapshot_histograms(sizes: list, edges: np.ndarray) -> np.ndarray:
    """(snapshots, bins) counts of cluster sizes per snapshot."""
    nb = edges.size - 1
    if not sizes:
        return np.zeros((0, nb), np.int64)
    which = np.repeat(np.arange(len(sizes)), [len(x) for x in sizes])
    flat = np.concatenate([np.asarray(x, np.int64) for x in sizes])
    b = np.searchsorted(edges, flat, side="right") - 1
    ok = (b >= 0) & (b < nb)
    out = np.zeros((len(sizes), nb), np.int64)
    np.add.at(out, (which[ok], b[ok]), 1)
    return out


def histogram_block(hist: np.ndarray) -> int:
    """Jackknife block (snapshots) of per-snapshot histograms: 5 τ, τ the largest integrated
    time over the bins with counts and the total (a bin's counts of consecutive snapshots are
    correlated when the snapshots share clusters)."""
    cols = [hist[:, j] for j in range(hist.shape[1]) if hist[:, j].any()]
    cols.append(hist.sum(axis=1))
    tau = max(st.integrated_time(c).tau for c in cols)
    return max(1, int(math.ceil(st.SOKAL_C * tau)))


def _bins_jackknife(hist: np.ndarray, block: int):
    """Blocked-jackknife error of each bin's fraction Σ_t c_tb / Σ_t Σ_b c_tb (None with
    fewer than 2 blocks; block: st.jack_block's)."""
    block = st.jack_block(hist.shape[0], block)
    k = hist.shape[0] // block
    if k < 2:
        return None
    a = hist[:k * block].reshape(k, block, -1).sum(axis=1).astype(float)     # (k, bins)
    tot = a.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        loo = (a.sum(axis=0) - a) / (tot.sum() - tot)[:, None]
    loo = np.where(np.isfinite(loo), loo, 0.0)
    return np.sqrt((k - 1) / k * np.sum((loo - loo.mean(axis=0))**2, axis=0))


def rheology_bins(ts: dict, transient: float, bin_strain: float) -> dict[str, np.ndarray]:
    """Per strain bin of the steady rows: Σ σ_part dt / Σ γ̇ dt for each part (η units), and
    under NAME_total the same over all steady rows (the estimate; the bins give its error).
    ts: mapping with strain, dt, shear_rate and the stress columns, (rows,) arrays."""
    strain = np.abs(np.asarray(ts["strain"], float))
    dg = np.asarray(ts["shear_rate"], float) * np.asarray(ts["dt"], float)
    keep = (strain > transient) & np.isfinite(dg)
    out = {k: np.empty(0) for k in PARTS}
    out.update({k + "_total": np.nan for k in PARTS})
    if not keep.any():
        return out
    idx = np.floor((strain[keep] - transient) / bin_strain).astype(np.int64)
    nb = int(idx.max()) + 1
    den = np.bincount(idx, weights=dg[keep], minlength=nb)
    full = den > 0.5 * bin_strain            # drop a last partial bin and empty ones
    dt = np.asarray(ts["dt"], float)[keep]
    for name, col in PARTS.items():
        num = np.bincount(idx, weights=np.asarray(ts[col], float)[keep] * dt, minlength=nb)
        out[name] = num[full] / den[full]
        out[name + "_total"] = float(num.sum() / den.sum())
    return out



def _combined_corr(series, fm, vm) -> float:
    """Correlation of the errors of f_rig and of the variance behind χ_rig (both from the
    same snapshots; statistics.correlation_of_means per seed), for the seeds combined with
    weights n as statistics.combine does: Σ w² r e_f e_v / (e_f e_v of the combination)."""
    r = np.array([st.correlation_of_means(s["m"], (s["m"] - s["m"].mean())**2)
                  for s in series])
    w = np.array([q.n for q in fm], float)
    ef = np.array([q.error for q in fm])
    ev = np.array([q.error for q in vm])
    ok = np.isfinite(r) & np.isfinite(ef) & np.isfinite(ev) & \
        np.isfinite([q.value for q in fm]) & np.isfinite([q.value for q in vm])
    if not ok.any():
        return float("nan")
    w = w[ok] / w[ok].sum()
    ef, ev = ef[ok], ev[ok]
    den = math.sqrt(np.sum(w**2 * ef**2) * np.sum(w**2 * ev**2))
    return float(np.sum(w**2 * r[ok] * ef * ev) / den) if den > 0 else float("nan")

def _check(series, ests, weights) -> tuple[float, bool]:
    """Blocking check of the per-seed errors `ests` of the means of `series` (one per seed):
    (blocking error / τ-based error for the seeds combined with `weights`, as
    statistics.combine combines errors; every seed agrees)."""
    checks = [st.blocking_check(x, q.error, q.error_error) for x, q in zip(series, ests)]
    w = np.asarray(weights, float)
    w = w / w.sum()
    e = np.array([q.error for q in ests])
    r = np.array([c.ratio for c in checks])
    ratio = math.sqrt(np.sum(w**2 * (r * e)**2) / np.sum(w**2 * e**2)) \
        if np.all(np.isfinite(r * e)) else float("nan")
    return float(ratio), all(c.agree for c in checks)


@dataclass
class PointResult:
    """One state point. Values with errors are (value, one standard error)."""
    N: int
    phi: float
    stress: float
    mu: float
    seeds: int
    snapshots: int                       # steady snapshots used, all seeds
    strain_sampled: float                # steady strain, all seeds
    f_rig: float = float("nan")
    f_rig_err: float = float("nan")
    chi_rig: float = float("nan")
    chi_rig_err: float = float("nan")
    f_chi_corr: float = float("nan")     # correlation of the f_rig and χ_rig errors
    tau_m: float = float("nan")          # integrated time of m_rig, snapshots
    mean_n: float = float("nan")
    mean_n_err: float = float("nan")
    largest: float = float("nan")        # mean largest cluster / N
    spanning: float = float("nan")       # fraction of snapshots whose largest cluster spans
    eta: float = float("nan")
    eta_err: float = float("nan")
    eta_contact: float = float("nan")
    eta_contact_err: float = float("nan")
    eta_repulsive: float = float("nan")
    eta_repulsive_err: float = float("nan")
    eta_hydro: float = float("nan")
    eta_hydro_err: float = float("nan")
    shear_rate: float = float("nan")     # ⟨γ̇⟩_t, γ̇0 units
    f_rig_chi2: float = float("nan")     # χ²/dof of the seeds about the combination
    chi_rig_chi2: float = float("nan")
    eta_chi2: float = float("nan")
    f_rig_block: float = float("nan")    # blocking error / τ-based error (module doc)
    f_rig_block_ok: bool = False         # they agree for every seed
    chi_rig_block: float = float("nan")
    chi_rig_block_ok: bool = False
    eta_block: float = float("nan")
    eta_block_ok: bool = False
    reliable: bool = False               # every series ≥ 50 τ long, the blocking checks agree
    pn_n: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False)
    pn_p: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False)
    pn_err: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False)
    all_sizes: np.ndarray = field(default_factory=lambda: np.empty(0, np.int64), repr=False)

    def row(self) -> dict:
        """Scalar fields only (for CSV)."""
        return {k: v for k, v in asdict(self).items()
                if not isinstance(v, np.ndarray)}


def _ratio_jackknife(num: np.ndarray, den: np.ndarray, block: int) -> tuple[float, float]:
    """Σnum/Σden over snapshots with a blocked jackknife error (block: st.jack_block's)."""
    block = st.jack_block(num.size, block)
    k = num.size // block
    r = float(num.sum() / den.sum()) if den.sum() > 0 else float("nan")
    if k < 2 or not np.isfinite(r):
        return r, float("nan")
    a = num[:k * block].reshape(k, block).sum(1)
    b = den[:k * block].reshape(k, block).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        loo = (a.sum() - a) / (b.sum() - b)
    loo = loo[np.isfinite(loo)]
    if loo.size < 2:
        return r, float("nan")
    return r, math.sqrt((loo.size - 1) / loo.size * np.sum((loo - loo.mean())**2))


def analyse_point(paths: list[str], transient: float, bin_strain: float = 0.05,
                  per_decade: int = 5) -> PointResult:
    """PointResult of the runs `paths` (seeds of one state point)."""
    per_seed = []
    sizes_all = []
    n_part = phi = stress = mu = None
    for path in paths:
        with open_run(path) as run:
            sc = run.scene
            n_part, phi = sc.particles.N, sc.particles.phi
            stress = sc.flow.stress
            mu = sc.contact.mu if sc.contact is not None else 0.0
            ts = {k: run.timeseries[k] for k in ("strain", "dt", "shear_rate",
                                                  *PARTS.values())}
            bins = rheology_bins(ts, transient, bin_strain)
            strain = np.abs(ts["strain"])
            steady = strain > transient
            gained = float(np.sum(ts["shear_rate"][steady] * ts["dt"][steady]))
            elapsed = float(np.sum(ts["dt"][steady]))
            seed = dict(bins=bins, strain=gained, rate=gained / elapsed if elapsed else np.nan)
            rig = run.rigidity
            if rig is not None and rig.summary:
                s = rig.summary
                # a stopped run's final snapshot (a resume continues after it) is off the
                # snapshot grid: left out, so a stopped and resumed run gives the result
                # of the run that was not stopped
                stops = {x.name for x in run.snapshots if x.reason == "stop"}
                names = [f"{int(k):06d}" for k in s["snapshot"]]
                keep = (np.abs(s["snapshot_strain"]) > transient) & np.array(
                    [x not in stops for x in names], bool)
                names = [x for x, k in zip(names, keep) if k]
                seed["m"] = s["m_rig"][keep]
                seed["largest"] = s["largest"][keep] / n_part
                seed["spans"] = (s["spans"][keep] > 0).astype(float)
                sz = rig.all_sizes(names)
                seed["s1"] = np.array([x.sum() for x in sz], float)
                seed["s2"] = np.array([(x.astype(float)**2).sum() for x in sz])
                sizes_all.extend(sz)
            per_seed.append(seed)
    res = PointResult(N=int(n_part), phi=float(phi), stress=float(stress), mu=float(mu),
                      seeds=len(paths), snapshots=0,
                      strain_sampled=float(sum(s["strain"] for s in per_seed)))
    reliable = True
    for name in PARTS:
        ests = [st.mean_error(s["bins"][name]) for s in per_seed]
        weights = [max(q.n, 1) for q in ests]
        v, e, chi2 = st.combine_seeds([s["bins"][name + "_total"] for s in per_seed],
                                      [q.error for q in ests], weights=weights)
        setattr(res, name, v)
        setattr(res, name + "_err", e)
        reliable &= all(q.reliable for q in ests)
        if name == "eta":
            res.eta_chi2 = chi2
            res.eta_block, res.eta_block_ok = _check([s["bins"][name] for s in per_seed],
                                                     ests, weights)
    res.shear_rate = float(np.nanmean([s["rate"] for s in per_seed]))
    with_m = [s for s in per_seed if "m" in s and s["m"].size]
    if with_m:
        res.snapshots = int(sum(s["m"].size for s in with_m))
        fm = [st.mean_error(s["m"]) for s in with_m]
        weights = [q.n for q in fm]
        res.f_rig, res.f_rig_err, res.f_rig_chi2 = st.combine_seeds(
            [q.value for q in fm], [q.error for q in fm], weights=weights)
        res.f_rig_block, res.f_rig_block_ok = _check([s["m"] for s in with_m], fm, weights)
        res.tau_m = float(np.nanmean([q.tau for q in fm]))
        vm = [st.variance_error(s["m"]) for s in with_m]
        v, e, res.chi_rig_chi2 = st.combine_seeds([q.value for q in vm], [q.error for q in vm],
                                                  weights=[q.n for q in vm])
        res.chi_rig, res.chi_rig_err = n_part * v, n_part * e
        # the variance is the mean of (m − m̄)²: blocking that series checks its error
        res.chi_rig_block, res.chi_rig_block_ok = _check(
            [(s["m"] - s["m"].mean())**2 for s in with_m], vm, [q.n for q in vm])
        res.f_chi_corr = _combined_corr(with_m, fm, vm)
        reliable &= all(q.reliable for q in fm) and all(q.reliable for q in vm)
        s1 = np.concatenate([s["s1"] for s in with_m])
        s2 = np.concatenate([s["s2"] for s in with_m])
        block = max(1, int(math.ceil(st.SOKAL_C * res.tau_m))) if np.isfinite(res.tau_m) else 1
        res.mean_n, res.mean_n_err = _ratio_jackknife(s2, s1, block)
        res.largest = float(np.mean(np.concatenate([s["largest"] for s in with_m])))
        res.spanning = float(np.mean(np.concatenate([s["spans"] for s in with_m])))
        sizes = np.concatenate(sizes_all) if sizes_all else np.empty(0, np.int64)
        res.all_sizes = sizes.astype(np.int64)
        if sizes.size:
            # per snapshot: the errors account for the correlation between snapshots
            res.pn_n, res.pn_p, res.pn_err, _ = size_distribution(sizes_all, int(n_part),
                                                                  per_decade)
    else:
        reliable = False
    reliable &= res.f_rig_block_ok and res.chi_rig_block_ok and res.eta_block_ok
    res.reliable = bool(reliable)
    return res
