"""All fits of a study's table of state points, and the CSV / HDF5 outputs.

Groups: the points of one (N, σ, μ) form a curve in φ. Per curve (≥ 3 points with χ_rig):
φ_c from the χ_rig peak; β from f_rig ∝ (φ − φ_c)^β on the points above φ_c and γ from
χ_rig ∝ (φ_c − φ)^−γ below it (φ_c fixed at the peak's); Δ = β + γ. τ from the P(n) of the
point nearest φ_c. Across μ at fixed (N, σ) (≥ 2 μ): the field-scaling collapse. Across N at
σ, μ fixed (≥ 3 sizes): φ_c(N) = φ_c∞ + a N^{−1/(2ν)}, ν = 4/3 fixed. Per (N, μ) with ≥ 2
stresses and ≥ 4 points: Wyart–Cates. A fit that cannot be made (too few points, no
convergence) is left out; the reason goes to the fit list as a Fit with no parameters.
"""
from __future__ import annotations

import csv
import math

import h5py
import numpy as np

from hpc_lfdem.analysis import fits as F

# what a fit on too little or degenerate data raises; the fit is then listed with a note
FIT_ERRORS = (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError, TypeError)


def _curves(rows, keys):
    out = {}
    for r in rows:
        if r.get("status") != "finished" or not np.isfinite(r.get("f_rig", np.nan)):
            continue
        out.setdefault(tuple(r[k] for k in keys), []).append(r)
    return {k: sorted(v, key=lambda r: r["phi"]) for k, v in out.items()}


def _arr(rs, key, missing=None):
    """Column key of rows rs; with `missing`, rows without it (older tables) give that."""
    if missing is not None:
        return np.array([float(r.get(key, missing)) for r in rs])
    return np.array([float(r[key]) for r in rs])


def _tag(fit, group):
    fit.extra["group"] = group
    return fit


def fit_all(rows: list[dict], results: dict) -> list:
    """Every fit the table allows (see module doc); each Fit carries extra['group']."""
    out = []
    phi_c = {}
    for (n, s, mu), rs in _curves(rows, ("N", "stress", "mu")).items():
        g = f"N={n:g} sigma={s:g} mu={mu:g}"
        phi, chi, dchi = _arr(rs, "phi"), _arr(rs, "chi_rig"), _arr(rs, "chi_rig_err")
        f, df = _arr(rs, "f_rig"), _arr(rs, "f_rig_err")
        if phi.size < 3:
            continue
        try:
            pk = _tag(F.chi_peak(phi, chi, dchi, n_points=min(5, phi.size)), g)
            out.append(pk)
            pc = pk.params["phi_c"]
            phi_c[(n, s, mu)] = (pc, pk.errors["phi_c"])
        except FIT_ERRORS as exc:
            out.append(_tag(F.Fit("chi_peak", {}, {}, extra={"note": str(exc)}), g))
            continue
        above = (phi > pc) & (f > 0)
        if above.sum() >= 3:
            try:
                b = F.power_law(phi[above], f[above], df[above], side=+1, xc=pc,
                                p0=(float(np.max(f)), 0.5))
                b.name = "beta"
                out.append(_tag(b, g))
            except FIT_ERRORS as exc:
                out.append(_tag(F.Fit("beta", {}, {}, extra={"note": str(exc)}), g))
        below = phi < pc
        if below.sum() >= 3:
            try:
                c = F.power_law(phi[below], chi[below], dchi[below], side=-1, xc=pc,
                                p0=(float(np.min(chi)), -1.0))
                c.name = "gamma"
                out.append(_tag(c, g))
            except FIT_ERRORS as exc:
                out.append(_tag(F.Fit("gamma", {}, {}, extra={"note": str(exc)}), g))
        near = min(range(len(rs)), key=lambda k: abs(rs[k]["phi"] - pc))
        res = results.get((int(n), rs[near]["phi"], s, mu))
        if res is not None and res.pn_p.size:
            try:
                from hpc_lfdem.analysis.point import log_bins
                t = F.size_exponent(res.pn_n, res.pn_p, res.pn_err, 3, 0.5 * n,
                                    edges=log_bins(int(n)))
                t.name = "tau"
                out.append(_tag(t, g + f" phi={rs[near]['phi']:g}"))
            except FIT_ERRORS as exc:
                out.append(_tag(F.Fit("tau", {}, {}, extra={"note": str(exc)}), g))
    # field collapse across μ
    by_ns = {}
    for (n, s, mu), rs in _curves(rows, ("N", "stress", "mu")).items():
        if len(rs) >= 3:
            by_ns.setdefault((n, s), []).append((mu, rs))
    for (n, s), curves in by_ns.items():
        if len(curves) < 2:
            continue
        curves.sort(key=lambda c: -c[0])          # the largest μ is the reference, h = 1
        data = [dict(phi=_arr(rs, "phi"), m=_arr(rs, "f_rig"), m_err=_arr(rs, "f_rig_err"),
                     chi=_arr(rs, "chi_rig"), chi_err=_arr(rs, "chi_rig_err"),
                     m_chi_corr=_arr(rs, "f_chi_corr", 0.0))
                for _, rs in curves]
        for d in data:
            for k in ("m_err", "chi_err"):
                bad = ~np.isfinite(d[k]) | (d[k] <= 0)
                d[k][bad] = np.nanmax(np.abs(d[k[:-4]])) if bad.all() else \
                    np.nanmedian(d[k][~bad])
        pc0 = phi_c.get((n, s, curves[0][0]), (float(np.median(data[0]["phi"])), 0))[0]
        try:
            fc = F.field_collapse(data, p0=[pc0, 0.3, 1.0] + [-1.0] * (len(data) - 1),
                                  n_boot=8)
            fc.extra["mu"] = [c[0] for c in curves]
            out.append(_tag(fc, f"N={n:g} sigma={s:g}"))
        except FIT_ERRORS as exc:
            out.append(_tag(F.Fit("field_collapse", {}, {}, extra={"note": str(exc)}),
                            f"N={n:g} sigma={s:g}"))
    # φ_c(N)
    by_sm = {}
    for (n, s, mu), v in phi_c.items():
        by_sm.setdefault((s, mu), []).append((n, *v))
    for (s, mu), vals in by_sm.items():
        if len(vals) >= 3:
            vals.sort()
            n, pc, e = (np.array(x) for x in zip(*vals))
            out.append(_tag(F.extrapolate_phi_c(n, pc, e), f"sigma={s:g} mu={mu:g}"))
    # Wyart–Cates per (N, μ)
    by_nm = {}
    for r in rows:
        if r.get("status") == "finished" and np.isfinite(r.get("eta", np.nan)):
            by_nm.setdefault((r["N"], r["mu"]), []).append(r)
    for (n, mu), rs in by_nm.items():
        if len({r["stress"] for r in rs}) >= 2 and len(rs) >= 4:
            try:
                w = F.wyart_cates(_arr(rs, "phi"), _arr(rs, "stress"), _arr(rs, "eta"),
                                  _arr(rs, "eta_err"))
                out.append(_tag(w, f"N={n:g} mu={mu:g}"))
            except FIT_ERRORS as exc:
                out.append(_tag(F.Fit("wyart_cates", {}, {}, extra={"note": str(exc)}),
                                f"N={n:g} mu={mu:g}"))
    return out


def write_csv(path: str, rows: list[dict], columns) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in columns})


def fit_rows(fits) -> list[dict]:
    out = []
    for f in fits:
        rs = f.rows() or [dict(fit=f.name, param="", value=math.nan, error=math.nan,
                               quality=math.nan, n=0)]
        for r in rs:
            r["group"] = f.extra.get("group", "")
        out.extend(rs)
    return out


def write_h5(path: str, rows: list[dict], results: dict, fits) -> None:
    """analysis/summary.h5: /points/<column> (points,) arrays; /pn/<k>/{n, P, P_err} with
    attrs N, phi, stress, mu; /fits/<k> attrs name, group, note and one attr per parameter
    (value) and <param>_err."""
    with h5py.File(path, "w") as f:
        g = f.create_group("points")
        keys = sorted({k for r in rows for k in r})
        for k in keys:
            vals = [r.get(k, np.nan) for r in rows]
            if all(isinstance(v, (int, float, np.floating, np.integer, bool)) for v in vals):
                g[k] = np.array(vals, float)
            else:
                g[k] = np.array([str(v) for v in vals], dtype=h5py.string_dtype())
        pn = f.create_group("pn")
        for k, (key, res) in enumerate(sorted(results.items())):
            e = pn.create_group(f"{k:04d}")
            e["n"], e["P"], e["P_err"] = res.pn_n, res.pn_p, res.pn_err
            e.attrs.update(dict(N=key[0], phi=key[1], stress=key[2], mu=key[3],
                                mean_n=res.mean_n))
        fg = f.create_group("fits")
        for k, fit in enumerate(fits):
            e = fg.create_group(f"{k:04d}")
            e.attrs["name"] = fit.name
            e.attrs["group"] = fit.extra.get("group", "")
            e.attrs["note"] = fit.extra.get("note", "")
            e.attrs["quality"] = fit.quality
            for p, v in fit.params.items():
                e.attrs[p] = v
                e.attrs[p + "_err"] = fit.errors.get(p, np.nan)
            if "mu" in fit.extra:
                e.attrs["mu"] = np.asarray(fit.extra["mu"], float)
