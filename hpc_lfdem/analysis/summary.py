"""All fits of a study's table of state points, and the CSV / HDF5 outputs.

Groups: the points of one (N, σ, μ) form a curve in φ. Per curve (≥ 3 points with χ_rig):
φ_c from the χ_rig peak, refused when the largest χ_rig is at an end of the grid or does
not rise 2 combined errors above each side (fits.chi_peak: then no φ_c, and the fits that
need one, β, γ, Δ, τ and φ_c(N), skip the curve with a note); β from f_rig ∝ (φ − φ_c)^β
above φ_c and γ from χ_rig ∝ (φ_c − φ)^−γ below it, φ_c fixed at the peak's, with errors
and 16–84% intervals from a bootstrap that redraws the data and finds φ_c again
(fits.exponents_about_peak), and Δ = β + γ from the same replicas; a second φ_c with β from
f_rig ∝ (φ − φ_c)^β with φ_c free (fits.free_phi_c, "phi_c_free"); τ from the P(n) of the
point nearest φ_c. Across μ at fixed (N, σ) (≥ 2 μ): the field-scaling collapse (16
bootstrap replicas). Across N at σ, μ fixed (≥ 3 sizes with a φ_c): φ_c(N) = φ_c∞ +
a N^{−1/(2ν)}, ν = 4/3 fixed. Per (N, μ) with ≥ 2 stresses and ≥ 4 points: Wyart–Cates
(φ_J^μ ≤ φ_J^0, bootstrap errors). A fit that cannot be made (too few points, no peak, no
convergence) is listed as a Fit with no parameters and the reason in extra['note'], which
fits.csv (column note) and summary.h5 (attr note) carry.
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


def _note(name, group, note, **extra):
    return _tag(F.Fit(name, {}, {}, extra=dict(extra, note=note)), group)


def fit_all(rows: list[dict], results: dict) -> list:
    """Every fit the table allows (see module doc); each Fit carries extra['group']."""
    out = []
    phi_c = {}              # (N, σ, μ) -> (φ_c, error) of the curves with a χ peak
    no_peak = {}            # (N, σ, μ) -> why not
    curves = _curves(rows, ("N", "stress", "mu"))
    for key, rs in curves.items():
        out += _curve_fits(key, rs, results, phi_c, no_peak)
    out += _field_collapses(curves, phi_c)
    out += _extrapolations(phi_c, no_peak)
    out += _wyart_cates(rows)
    return out


def _curve_fits(key, rs, results, phi_c, no_peak) -> list:
    """χ peak, β, γ, Δ, the free φ_c and τ of one (N, σ, μ) curve."""
    n, s, mu = key
    g = f"N={n:g} sigma={s:g} mu={mu:g}"
    if len(rs) < 3:
        no_peak[key] = "fewer than 3 points"
        return [_note("chi_peak", g, no_peak[key], status="no_peak")]
    phi, chi, dchi = _arr(rs, "phi"), _arr(rs, "chi_rig"), _arr(rs, "chi_rig_err")
    f, df = _arr(rs, "f_rig"), _arr(rs, "f_rig_err")
    try:
        fs = F.exponents_about_peak(phi, f, df, chi, dchi, corr=_arr(rs, "f_chi_corr", 0.0),
                                    n_points=min(5, phi.size))
    except FIT_ERRORS as exc:
        fs = {"chi_peak": F.Fit("chi_peak", {}, {}, extra={"note": str(exc),
                                                             "status": "no_peak"})}
    out = [_tag(fs["chi_peak"], g)]
    pk = fs["chi_peak"]
    if pk.params:
        phi_c[key] = (pk.params["phi_c"], pk.errors["phi_c"])
        out += [_tag(fs[k], g) for k in ("beta", "gamma", "Delta")]
    else:
        no_peak[key] = pk.extra["note"]
        out += [_note(k, g, "no φ_c: " + pk.extra["note"]) for k in ("beta", "gamma", "Delta",
                                                                      "tau")]
    try:
        out.append(_tag(F.free_phi_c(phi, f, df, chi), g))
    except FIT_ERRORS as exc:
        out.append(_note("phi_c_free", g, str(exc)))
    if pk.params:
        out += _tau(key, rs, results, pk.params["phi_c"], g)
    return out


def _tau(key, rs, results, pc, g) -> list:
    """τ from P(n) at the point of the curve nearest φ_c (when the study kept its P(n))."""
    n = key[0]
    near = min(range(len(rs)), key=lambda k: abs(rs[k]["phi"] - pc))
    res = results.get((int(n), rs[near]["phi"], key[1], key[2]))
    if res is None or not res.pn_p.size:
        return []
    gt = g + f" phi={rs[near]['phi']:g}"
    try:
        from hpc_lfdem.analysis.point import log_bins
        t = F.size_exponent(res.pn_n, res.pn_p, res.pn_err, 3, 0.5 * n,
                            edges=log_bins(int(n)), n_boot=200)
        t.name = "tau"
        return [_tag(t, gt)]
    except FIT_ERRORS as exc:
        return [_note("tau", gt, str(exc))]


def _field_collapses(curves, phi_c) -> list:
    """The field-scaling collapse across μ at each (N, σ) with ≥ 2 curves of ≥ 3 points."""
    out = []
    by_ns = {}
    for (n, s, mu), rs in curves.items():
        if len(rs) >= 3:
            by_ns.setdefault((n, s), []).append((mu, rs))
    for (n, s), cs in by_ns.items():
        if len(cs) < 2:
            continue
        g = f"N={n:g} sigma={s:g}"
        cs.sort(key=lambda c: -c[0])          # the largest μ is the reference, h = 1
        data = [dict(phi=_arr(rs, "phi"), m=_arr(rs, "f_rig"), m_err=_arr(rs, "f_rig_err"),
                     chi=_arr(rs, "chi_rig"), chi_err=_arr(rs, "chi_rig_err"),
                     m_chi_corr=_arr(rs, "f_chi_corr", 0.0))
                for _, rs in cs]
        # a curve without one positive error (no rigid particle in any snapshot) says
        # nothing about the collapse
        keep = [all(np.any(np.isfinite(d[k]) & (d[k] > 0)) for k in ("m_err", "chi_err"))
                for d in data]
        if sum(keep) < 2:
            out.append(_note("field_collapse", g, "fewer than 2 μ with rigid clusters "
                             "(positive errors of f_rig and χ_rig)"))
            continue
        cs = [c for c, k in zip(cs, keep) if k]
        data = [d for d, k in zip(data, keep) if k]
        # a point without positive errors (no rigid particle in any snapshot, or one seed
        # with too few snapshots) has no weight to give: left out, and said so
        dropped = 0
        for j, d in enumerate(data):
            ok = np.all([np.isfinite(d[k]) & (d[k] > 0) for k in ("m_err", "chi_err")], axis=0)
            dropped += int(np.sum(~ok))
            data[j] = {k: v[ok] for k, v in d.items()}
        keep = [d["phi"].size >= 3 for d in data]
        lost = [f"{c[0]:g}" for c, k in zip(cs, keep) if not k]
        cs = [c for c, k in zip(cs, keep) if k]
        data = [d for d, k in zip(data, keep) if k]
        if len(data) < 2:
            out.append(_note("field_collapse", g, "fewer than 2 μ with 3 points of positive "
                             "f_rig and χ_rig errors"))
            continue
        # the start: the reference curve's χ peak, else the middle of its grid (the
        # collapse fits φ_c itself)
        pc0 = phi_c.get((n, s, cs[0][0]), (float(np.median(data[0]["phi"])), 0))[0]
        try:
            # 16 replicas: the number the collapse's coverage was checked with
            fc = F.field_collapse(data, p0=[pc0, 0.3, 1.0] + [-1.0] * (len(data) - 1),
                                  n_boot=16)
            fc.extra["mu"] = [c[0] for c in cs]
            notes = []
            if dropped:
                notes.append(f"{dropped} points without positive f_rig and χ_rig errors left "
                             "out" + (f", and μ = {', '.join(lost)} (fewer than 3 points "
                                      "left)" if lost else ""))
            bq = fc.extra.get("boot_quality")
            nl = F._null(bq)
            null = f" (1 ± {3 * nl[1]:.2g}: 3 sd of its replicas' S)" if nl else ""
            if F.collapses(fc.quality, bq) is False:
                notes.append(f"S = {fc.quality:.3g} on {fc.n} points exceeds what the errors "
                             f"allow{null} (a misfit such as corrections to scaling, errors "
                             "too small, or points too sparse for the master curve): φ_c, "
                             "β, γ and h are not measurements")
            elif F.overfits(fc.quality, bq):
                notes.append(f"S = {fc.quality:.3g} on {fc.n} points is below what the errors "
                             f"allow{null} (errors overestimated, or points correlated): "
                             "the intervals of φ_c, β, γ and h are too wide")
            if notes:
                fc.extra["note"] = "; ".join(notes)
            out.append(_tag(fc, g))
        except FIT_ERRORS as exc:
            out.append(_note("field_collapse", g, str(exc)))
    return out


def _extrapolations(phi_c, no_peak) -> list:
    """φ_c(N) per (σ, μ) over the sizes with a χ peak (≥ 3); the others are named."""
    out = []
    by_sm = {}
    for (n, s, mu), v in phi_c.items():
        by_sm.setdefault((s, mu), []).append((n, *v))
    left = {}
    for (n, s, mu), why in no_peak.items():
        left.setdefault((s, mu), []).append(n)
    for sm in sorted(set(by_sm) | set(left)):
        vals, g = sorted(by_sm.get(sm, [])), f"sigma={sm[0]:g} mu={sm[1]:g}"
        skipped = sorted(left.get(sm, []))
        note = "no φ_c at N=" + ",".join(f"{x:g}" for x in skipped) if skipped else ""
        if len(vals) >= 3:
            n, pc, e = (np.array(x) for x in zip(*vals))
            fit = _tag(F.extrapolate_phi_c(n, pc, e), g)
            if note:
                fit.extra["note"] = note + " (left out)"
            out.append(fit)
        elif len(vals) + len(skipped) >= 3:
            out.append(_note("phi_c_extrapolation", g,
                             f"{len(vals)} sizes with a φ_c (3 needed); {note}"))
    return out


def _wyart_cates(rows) -> list:
    """Wyart–Cates per (N, μ) over the flowing points of ≥ 2 stresses (≥ 4 points)."""
    out = []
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
                out.append(_note("wyart_cates", f"N={n:g} mu={mu:g}", str(exc)))
    return out


def flow_states(rows: list[dict]) -> None:
    """The flow state of every row, from its flow curve η(σ) at fixed (N, φ, μ): sets
    `thickening` = d ln η / d ln σ, the larger of the slopes to its neighbours in σ (with
    `thickening_err` from the η errors), and `flow_state`: `DST` where it is at least 1
    (under stress control the shear rate then falls as the stress rises: discontinuous
    shear thickening), `CST` where it is between 0 and 1, `thinning` where it is at most 0,
    `jammed` for jammed rows, `""` for a row with no finished neighbour."""
    curves = {}
    for r in rows:
        r.update(thickening=math.nan, thickening_err=math.nan,
                 flow_state="jammed" if r.get("status") == "jammed" else "")
        if r.get("status") == "finished" and r.get("eta", 0) > 0:
            curves.setdefault((r["N"], r["phi"], r["mu"]), []).append(r)
    for rs in curves.values():
        rs.sort(key=lambda r: r["stress"])
        for a, b in zip(rs[:-1], rs[1:]):
            ds = math.log(b["stress"] / a["stress"])
            slope = math.log(b["eta"] / a["eta"]) / ds
            err = math.hypot(a.get("eta_err", math.nan) / a["eta"],
                             b.get("eta_err", math.nan) / b["eta"]) / ds
            for r in (a, b):
                if not slope <= r["thickening"]:          # the larger (NaN: none yet)
                    r["thickening"], r["thickening_err"] = slope, err
        for r in rs:
            t = r["thickening"]
            if math.isfinite(t):
                r["flow_state"] = "DST" if t >= 1 else "CST" if t > 0 else "thinning"


# fits.csv: one row per parameter, a fit without parameters one row with its note
FIT_COLUMNS = ("fit", "group", "param", "value", "error", "ci_lo", "ci_hi", "quality", "n",
               "note")


def write_csv(path: str, rows: list[dict], columns) -> None:
    """rows as CSV with the given columns (others dropped)."""
    columns = list(columns)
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
            r["note"] = f.extra.get("note", "")
        out.extend(rs)
    return out


def write_h5(path: str, rows: list[dict], results: dict, fits) -> None:
    """analysis/summary.h5: /points/<column> (points,) arrays; /pn/<k>/{n, P, P_err} with
    attrs N, phi, stress, mu; /fits/<k> attrs name, group, note, quality, n_points,
    boot_quality (field collapse: its replicas' S), status (chi_peak: ok or no_peak) and
    one attr per parameter (value), <param>_err and, where there is an interval, <param>_ci
    (lo, hi)."""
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
            e.attrs["n_points"] = fit.n
            if "status" in fit.extra:
                e.attrs["status"] = fit.extra["status"]
            for p, v in fit.params.items():
                e.attrs[p] = v
                e.attrs[p + "_err"] = fit.errors.get(p, np.nan)
                if p in fit.ci:
                    e.attrs[p + "_ci"] = np.asarray(fit.ci[p], float)
            if "mu" in fit.extra:
                e.attrs["mu"] = np.asarray(fit.extra["mu"], float)
            if "boot_quality" in fit.extra:
                e.attrs["boot_quality"] = np.asarray(fit.extra["boot_quality"], float)
