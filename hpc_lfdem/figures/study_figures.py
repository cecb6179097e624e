"""Every figure of a study workspace from DIR/analysis (and one run file for the snapshot)."""
from __future__ import annotations

import os

import h5py
import numpy as np

from hpc_lfdem.figures import plots


def _read(workdir):
    from hpc_lfdem.study import read_points_csv
    points = read_points_csv(os.path.join(workdir, "analysis", "points.csv"))
    fits, pn = [], []
    with h5py.File(os.path.join(workdir, "analysis", "summary.h5"), "r") as f:
        for k in sorted(f["fits"]):
            a = {key: (v.decode() if isinstance(v, bytes) else v)
                 for key, v in f["fits"][k].attrs.items()}
            fits.append(a)
        for k in sorted(f["pn"]):
            g = f["pn"][k]
            pn.append(dict(n=g["n"][()], P=g["P"][()], P_err=g["P_err"][()],
                           **{key: float(v) for key, v in g.attrs.items()}))
    return points, fits, pn


def group_values(text):
    """A fit's group ("N=1000 sigma=100 mu=1") as {name: value}."""
    out = {}
    for part in str(text).split():
        if "=" in part:
            k, v = part.split("=")
            out[k] = float(v)
    return out


def _laws(fits) -> dict:
    """(N, σ, μ) -> the fitted power laws of that curve, as plots.rigidity_vs_phi takes
    them: beta=(A, β), gamma=(A, γ), free=(A, β, φ_c)."""
    out = {}
    for f in fits:
        g = group_values(f["group"])
        key = (g.get("N"), g.get("sigma"), g.get("mu"))
        if f["name"] == "beta" and "beta" in f:
            out.setdefault(key, {})["beta"] = (f["A"], f["beta"])
        elif f["name"] == "gamma" and "gamma" in f:
            out.setdefault(key, {})["gamma"] = (f["A"], f["gamma"])
        elif f["name"] == "phi_c_free" and "phi_c" in f:
            out.setdefault(key, {})["free"] = (f["A"], f["beta"], f["phi_c"])
    return out


def make_all(workdir: str) -> list[str]:
    from hpc_lfdem.study import open_workspace, point_dir, point_status
    out = os.path.join(workdir, "figures")
    points, fits, pn = _read(workdir)
    paths = []
    wc = []
    for f in fits:
        if f["name"] == "wyart_cates" and "phi_J_mu" in f:
            wc.append(dict(f, **group_values(f["group"])))
    paths += plots.flow_curves(points, out, wc)
    paths += plots.flow_state(points, out, wc)
    phi_c = {}
    for f in fits:
        if f["name"] == "chi_peak" and "phi_c" in f:
            g = group_values(f["group"])
            phi_c[(g["N"], g["sigma"], g["mu"])] = (f["phi_c"], f["phi_c_err"])
    paths += plots.rigidity_vs_phi(points, {k: v[0] for k, v in phi_c.items()}, out,
                                   _laws(fits))
    # P(n): the curve with the most points (largest N first)
    curves = plots._curves(points)
    if curves:
        key = max(curves, key=lambda k: (len(curves[k]), k[0]))
        sel = [d for d in pn if (d["N"], d["stress"], d["mu"]) == key]
        tau = None
        for f in fits:
            if f["name"] == "tau" and "tau" in f:
                g = group_values(f["group"])
                if (g.get("N"), g.get("sigma"), g.get("mu")) == key:
                    tau = f["tau"]
        paths += plots.cluster_sizes(sel, tau, out)
    for f in fits:
        if f["name"] == "field_collapse" and "phi_c" in f:
            g = group_values(f["group"])
            mus = list(np.atleast_1d(f["mu"]))
            cs = [(mu, curves[(g["N"], g["sigma"], mu)]) for mu in mus
                  if (g["N"], g["sigma"], mu) in curves]
            paths += plots.field_collapse(cs, f, out)
            break
    # finite size: the (σ, μ) with an extrapolation, else the most φ_c, else the most
    # sizes; drawn from two sizes
    by_sm = {}
    for (n, s, mu) in curves:
        by_sm.setdefault((s, mu), []).append(n)
    exts = {(g["sigma"], g["mu"]): f for f in fits
            if f["name"] == "phi_c_extrapolation" and "phi_c_inf" in f
            for g in [group_values(f["group"])]}
    by_sm = {k: v for k, v in by_sm.items() if len(v) >= 2}
    if by_sm:
        sm = max(by_sm, key=lambda k: (k in exts, sum((n, *k) in phi_c for n in by_sm[k]),
                                       len(by_sm[k]), k))
        paths += plots.finite_size({n: curves[(n, *sm)] for n in by_sm[sm]},
                                   {n: phi_c[(n, *sm)] for n in by_sm[sm] if (n, *sm) in phi_c},
                                   exts.get(sm), out, title=f"σ = {sm[0]:g}, μ = {sm[1]:g}")
    # snapshot: the last snapshot of the finished point with f_rig nearest 1/2
    settings, pts = open_workspace(workdir)
    best, score = None, None
    for p in pts:
        if point_status(workdir, p, settings) != "finished":
            continue
        row = next((r for r in points if r.get("status") == "finished" and
                    (r["N"], r["phi"], r["stress"], r["mu"]) == p.group), None)
        if row is None or not np.isfinite(row["f_rig"]):
            continue
        s = abs(row["f_rig"] - 0.5)
        if score is None or s < score:
            best, score = p, s
    if best is not None:
        from hpc_lfdem.io.reader import open_run
        with open_run(os.path.join(point_dir(workdir, best), "run.h5")) as run:
            snap = run.snapshots[-1]
            cat = run.rigidity[snap.name].category()
            paths += plots.snapshot(snap.position, snap.radius, cat, run.box,
                                    snap.shear_shift, out,
                                    title=f"N={best.N}, φ={best.phi:.3f}, σ={best.stress:g}, "
                                          f"μ={best.mu:g}, γ={snap.strain:.2f}")
    return paths
