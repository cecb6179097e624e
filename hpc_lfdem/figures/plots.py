"""One function per figure; each takes already-computed data and returns the saved paths.

points: list of dicts (analysis/points.csv rows); fits: dict name -> list of fit dicts
(attrs of analysis/summary.h5 /fits, see summary.write_h5)."""
from __future__ import annotations

import math

import numpy as np
from matplotlib import colors, patches
from matplotlib.collections import PatchCollection

from hpc_lfdem.figures.style import COLUMN, DOUBLE, ETA, STRESS, figure, save


def _e(values):
    """Error bars with NaN drawn as none (matplotlib 3.6 refuses all-NaN yerr)."""
    v = np.asarray(values, float)
    return np.where(np.isfinite(v), v, 0.0)


def _finished(points):
    return [p for p in points if p.get("status") == "finished"
            and np.isfinite(float(p.get("eta", np.nan)))]


def _wc_for(wc, mu):
    """The Wyart–Cates fit of friction mu (of the largest N when there are several)."""
    got = [w for w in (wc or []) if abs(w.get("mu", math.nan) - mu) < 1e-12
           and "phi_J_mu" in w]
    return max(got, key=lambda w: w.get("N", 0)) if got else None


def _panel_size(points, mu, w):
    """One size per μ panel (sizes differ): the Wyart–Cates fit's, else the one with the
    most points."""
    sizes = [p["N"] for p in points if p["mu"] == mu]
    if w is not None and w.get("N") in sizes:
        return w["N"]
    return max(set(sizes), key=lambda m: (sizes.count(m), m)) if sizes else 0


def flow_curves(points, outdir, wc=None) -> list[str]:
    """η_r(σ) per φ, one panel per μ (log–log, errors of the mean), with the Wyart–Cates
    fit of that μ (wc: list of dicts with mu, N, A, phi_J_mu, phi_J_0, sigma_star) at each
    φ as a dashed line, drawn where φ < φ_J(σ)."""
    from hpc_lfdem.analysis.fits import wc_viscosity
    pts = _finished(points)
    mus = sorted({p["mu"] for p in pts}, reverse=True)
    fig, axes = figure(DOUBLE if len(mus) > 1 else COLUMN, 0.75 / max(len(mus), 1) * 1.3,
                       ncols=max(len(mus), 1))
    phis = sorted({p["phi"] for p in pts})
    cmap = _cmap(len(phis))
    for ax, mu in zip(axes[0], mus):
        w = _wc_for(wc, mu)
        n = _panel_size(pts, mu, w)
        for k, phi in enumerate(phis):
            c = sorted((p for p in pts if p["mu"] == mu and p["phi"] == phi
                        and p["N"] == n), key=lambda p: p["stress"])
            if not c:
                continue
            ax.errorbar([p["stress"] for p in c], [p["eta"] for p in c],
                        yerr=_e([p["eta_err"] for p in c]), marker="o", ls="",
                        color=cmap(k), label=f"φ = {phi:.3f}" if len(phis) <= 8 else None,
                        capsize=1.5)
            if w is None:
                ax.plot([p["stress"] for p in c], [p["eta"] for p in c], color=cmap(k))
                continue
            s = np.logspace(math.log10(c[0]["stress"] / 2), math.log10(c[-1]["stress"] * 2),
                            100)
            eta = wc_viscosity(phi, s, w["A"], w["phi_J_mu"], w["phi_J_0"], w["sigma_star"])
            ax.plot(s, np.where(np.isfinite(eta), eta, np.nan), "--", color=cmap(k), lw=0.8)
        if w is not None:
            ax.plot([], [], "k--", lw=0.8, label=f"Wyart–Cates (N = {w.get('N', 0):g})")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(STRESS)
        ax.set_ylabel(ETA)
        ax.set_title(f"μ = {mu:g}, N = {n:g}")
    axes[0][0].legend(frameon=False, ncol=1)
    if len(phis) > 8:             # too many for a legend: φ on a colour bar
        import matplotlib.pyplot as plt
        sm = plt.cm.ScalarMappable(colors.Normalize(0, len(phis) - 1), cmap="viridis")
        bar = fig.colorbar(sm, ax=axes[0][-1], label=r"$\phi$")
        ticks = np.linspace(0, len(phis) - 1, 5).round().astype(int)
        bar.set_ticks(ticks, labels=[f"{phis[t]:.3f}" for t in ticks])
    return save(fig, outdir, "flow_curves")


def flow_state(points, outdir, wc=None) -> list[str]:
    """Flow-state diagram: the (φ, σ) plane, flowing points coloured by log η_r, those in
    DST (flow_state, d ln η/d ln σ ≥ 1) ringed, jammed points as crosses, and φ_J(σ) of
    the Wyart–Cates fits (per μ) as lines."""
    mus = sorted({p["mu"] for p in points}, reverse=True)
    fig, axes = figure(DOUBLE if len(mus) > 1 else COLUMN, 0.8 / max(len(mus), 1) * 1.2,
                       ncols=max(len(mus), 1))
    flowing = _finished(points)
    eta = [p["eta"] for p in flowing if p["eta"] > 0]
    norm = colors.LogNorm(min(eta), max(eta)) if eta else None
    for ax, mu in zip(axes[0], mus):
        n = _panel_size(points, mu, _wc_for(wc, mu))
        f = [p for p in flowing if p["mu"] == mu and p["N"] == n]
        j = [p for p in points if p["mu"] == mu and p["N"] == n and p.get("status") == "jammed"]
        sc = ax.scatter([p["phi"] for p in f], [p["stress"] for p in f],
                        c=[p["eta"] for p in f], norm=norm, cmap="viridis", s=14)
        dst = [p for p in f if p.get("flow_state") == "DST"]
        if dst:
            ax.scatter([p["phi"] for p in dst], [p["stress"] for p in dst], s=60,
                       facecolors="none", edgecolors="k", linewidths=0.8,
                       label=r"DST ($d\ln\eta/d\ln\sigma \geq 1$)")
        if j:
            ax.scatter([p["phi"] for p in j], [p["stress"] for p in j], marker="x",
                       color="k", s=14, label="jammed")
        if dst or j:
            ax.legend(frameon=False, loc="lower left")
        w = _wc_for(wc, mu)
        if w is not None and w.get("N") == n:
            from hpc_lfdem.analysis.fits import wc_phi_j
            s = np.logspace(math.log10(min(p["stress"] for p in points) / 2),
                            math.log10(max(p["stress"] for p in points) * 2), 100)
            ax.plot(wc_phi_j(s, w["phi_J_mu"], w["phi_J_0"], w["sigma_star"]), s, "k-",
                    label=r"$\phi_J(\sigma)$ (Wyart–Cates)")
            ax.legend(frameon=False, loc="lower left")
        ax.set_yscale("log")
        ax.set_xlabel(r"$\phi$")
        ax.set_ylabel(STRESS)
        ax.set_title(f"μ = {mu:g}, N = {n:g}")
    if eta:
        fig.colorbar(sc, ax=axes[0][-1], label=ETA)
    return save(fig, outdir, "flow_state")


def snapshot(position, radius, category, box, shear_shift, outdir, title="",
             name="snapshot") -> list[str]:
    """Particles coloured bulk rigid / surface rigid / not rigid, across the periodic box
    (discs crossing an edge drawn on both sides; the images above/below shifted by the
    Lees–Edwards offset). position (N, 2) and radius (N,) in a; category (N,) 2/1/0."""
    lx, ly = box
    fig, axes = figure(COLUMN, ly / lx)
    ax = axes[0][0]
    palette = {2: "#b2182b", 1: "#f4a582", 0: "#d9d9d9"}
    discs, cols = [], []
    for (x, y), r, c in zip(position, radius, category):
        for dy, sx in ((0, 0.0), (ly, shear_shift), (-ly, -shear_shift)):
            for dx in (0, lx, -lx):
                xx, yy = x + dx + sx, y + dy
                xx = (xx + lx) % (3 * lx) - lx if abs(sx) > 0 else xx
                if -r < xx < lx + r and -r < yy < ly + r:
                    discs.append(patches.Circle((xx, yy), r))
                    cols.append(palette[int(c)])
    ax.add_collection(PatchCollection(discs, facecolors=cols, edgecolors="k",
                                      linewidths=0.15))
    ax.add_patch(patches.Rectangle((0, 0), lx, ly, fill=False, lw=0.8))
    ax.set_xlim(0, lx)
    ax.set_ylim(0, ly)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$x\ /\ a$ (flow)")
    ax.set_ylabel(r"$y\ /\ a$ (gradient)")
    handles = [patches.Patch(color=palette[k], label=lab) for k, lab in
               ((2, "bulk rigid"), (1, "surface rigid"), (0, "not rigid"))]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3,
              frameon=False)
    if title:
        ax.set_title(title)
    return save(fig, outdir, name)


def _cmap(n):
    import matplotlib.pyplot as plt
    cm = plt.get_cmap("viridis")
    return lambda k: cm(k / max(n - 1, 1))


def _curves(points):
    out = {}
    for p in points:
        if p.get("status") == "finished" and np.isfinite(float(p.get("f_rig", np.nan))):
            out.setdefault((p["N"], p["stress"], p["mu"]), []).append(p)
    return {k: sorted(v, key=lambda p: p["phi"]) for k, v in sorted(out.items())}


F_RIG = r"$f_{\rm rig}$ (fraction of particles rigid)"
CHI_RIG = r"$\chi_{\rm rig} = N\langle\delta m_{\rm rig}^2\rangle$"


def _laws(ax_f, ax_c, x, pc, law, color, top=None):
    """The fitted power laws of one curve over its φ range, x = φ − pc: f_rig =
    A (φ − φ_c)^β and χ_rig = A (φ_c − φ)^−γ (solid), the free-φ_c f_rig law (dotted).
    top: x of the largest χ, which the fixed-φ_c fits leave out."""
    u = np.linspace(x.min(), x.max(), 200)
    # the fixed-φ_c laws on each side only up to the nearest point fitted: they diverge (χ)
    # or turn vertical (f) at φ_c, where no point was fitted
    used = x[x != top]
    if "beta" in law and (used > 0).any():
        a, b = law["beta"]
        v = u[u >= used[used > 0].min()]
        ax_f.plot(v, a * v ** b, "-", color=color, lw=0.8)
    if "gamma" in law and (used < 0).any():
        a, g = law["gamma"]
        v = u[u <= used[used < 0].max()]
        ax_c.plot(v, a * (-v) ** -g, "-", color=color, lw=0.8)
    if "free" in law:
        a, b, c = law["free"]
        v = u + pc - c                    # φ − φ_c of the free fit
        ax_f.plot(u[v > 0], a * v[v > 0] ** b, ":", color=color, lw=0.9)


def rigidity_vs_phi(points, phi_c, outdir, laws=None) -> list[str]:
    """f_rig and χ_rig against φ − φ_c (φ_c per curve from the χ_rig peak) with the fitted
    power laws (laws: dict (N, σ, μ) -> dict beta=(A, β), gamma=(A, γ), free=(A, β, φ_c)),
    and, in a second row, the curves without a φ_c against φ itself (never against
    φ − 0). phi_c: dict (N, σ, μ) -> φ_c."""
    laws = laws or {}
    curves = _curves(points)
    lone = [k for k in curves if k not in phi_c]
    rows = 2 if lone and len(lone) < len(curves) else 1
    fig, axes = figure(DOUBLE, 0.36 * rows, ncols=2, nrows=rows)
    cm = _cmap(len(curves))
    for k, (key, c) in enumerate(curves.items()):
        pc = phi_c.get(key)
        ax = axes[-1] if pc is None else axes[0]
        phi = np.array([p["phi"] for p in c])
        x = phi - (pc if pc is not None else 0.0)
        lab = f"N={key[0]:g}, σ={key[1]:g}, μ={key[2]:g}"
        ax[0].errorbar(x, [p["f_rig"] for p in c], yerr=_e([p["f_rig_err"] for p in c]),
                       marker="o", ls="", color=cm(k), label=lab, capsize=1.5)
        ax[1].errorbar(x, [p["chi_rig"] for p in c], yerr=_e([p["chi_rig_err"] for p in c]),
                       marker="o", ls="" if pc is not None else "-", color=cm(k),
                       capsize=1.5)
        if pc is not None:
            top = x[int(np.nanargmax([p["chi_rig"] for p in c]))]
            _laws(ax[0], ax[1], x, pc, laws.get(key, {}), cm(k), top)
        elif "free" in laws.get(key, {}):
            _laws(ax[0], ax[1], x, 0.0, {"free": laws[key]["free"]}, cm(k))
    for r, ax in enumerate(axes):
        ax[0].set_ylabel(F_RIG)
        ax[1].set_ylabel(CHI_RIG)
        with_pc = r == 0 and len(lone) < len(curves)
        for a in ax:
            a.set_xlabel(r"$\phi - \phi_c$" if with_pc else r"$\phi$")
            if with_pc:
                a.axvline(0, color="0.6", lw=0.5)
        ax[0].legend(frameon=False, title=None if with_pc else
                     r"no $\chi_{\rm rig}$ peak: no $\phi_c$")
    if any(laws.get(k) for k in curves):
        axes[0][0].plot([], [], "k-", lw=0.8, label="power law, $\\phi_c$ of the peak")
        axes[0][0].plot([], [], "k:", lw=0.9, label="power law, $\\phi_c$ free")
    axes[0][0].legend(frameon=False, title=None if len(lone) < len(curves) else
                      r"no $\chi_{\rm rig}$ peak: no $\phi_c$")
    return save(fig, outdir, "rigidity_vs_phi")


def cluster_sizes(pn, tau, outdir) -> list[str]:
    """(a) P(n) per point of one curve; (b) collapsed n^τ P(n) against n/⟨n⟩ (τ from the fit,
    or 2 when none). pn: list of dicts n, P, P_err, phi, mean_n (one per φ)."""
    fig, axes = figure(DOUBLE, 0.36, ncols=2)
    cm = _cmap(len(pn))
    t = tau if tau is not None and np.isfinite(tau) else 2.0
    for k, d in enumerate(sorted(pn, key=lambda d: d["phi"])):
        ok = d["P"] > 0
        if not ok.any():
            continue
        axes[0][0].errorbar(d["n"][ok], d["P"][ok], yerr=_e(d["P_err"][ok]), marker="o",
                            color=cm(k), label=f"φ = {d['phi']:.3f}", capsize=1.0)
        axes[0][1].plot(d["n"][ok] / d["mean_n"], d["n"][ok] ** t * d["P"][ok], "o-",
                        color=cm(k), label=rf"$\langle n\rangle$ = {d['mean_n']:.3g}")
    for ax in axes[0]:
        ax.set_xscale("log")
        ax.set_yscale("log")
    axes[0][0].set_xlabel(r"cluster size $n$ (particles)")
    axes[0][0].set_ylabel(r"$P(n)$")
    axes[0][1].set_xlabel(r"$n / \langle n\rangle$, $\langle n\rangle = \sum n^2P / \sum nP$")
    axes[0][1].set_ylabel(rf"$n^{{\tau}} P(n)$, $\tau$ = {t:.2f}")
    axes[0][0].legend(frameon=False)
    axes[0][1].legend(frameon=False)
    return save(fig, outdir, "cluster_sizes")


def field_collapse(curves, fit, outdir) -> list[str]:
    """m h^{−β/Δ} and χ h^{γ/Δ} against (φ − φ_c) h^{−1/Δ}. curves: list of (μ, rows) in the
    fit's order (the first has h = 1); fit: dict of its parameters (phi_c, beta, gamma,
    log_h1..)."""
    fig, axes = figure(DOUBLE, 0.36, ncols=2)
    pc, b, g = fit["phi_c"], fit["beta"], fit["gamma"]
    d = b + g
    cm = _cmap(len(curves))
    for k, (mu, rs) in enumerate(curves):
        h = math.exp(fit.get(f"log_h{k}", 0.0)) if k else 1.0
        phi = np.array([r["phi"] for r in rs])
        x = (phi - pc) * h ** (-1 / d)
        axes[0][0].errorbar(x, np.array([r["f_rig"] for r in rs]) * h ** (-b / d),
                            yerr=_e([r["f_rig_err"] for r in rs]) * h ** (-b / d),
                            marker="o", ls="", color=cm(k), label=f"μ = {mu:g}, h = {h:.3g}")
        axes[0][1].errorbar(x, np.array([r["chi_rig"] for r in rs]) * h ** (g / d),
                            yerr=_e([r["chi_rig_err"] for r in rs]) * h ** (g / d),
                            marker="o", ls="", color=cm(k))
    axes[0][0].set_ylabel(r"$f_{\rm rig}\, h^{-\beta/\Delta}$")
    axes[0][1].set_ylabel(r"$\chi_{\rm rig}\, h^{\gamma/\Delta}$")
    for ax in axes[0]:
        ax.set_xlabel(r"$(\phi - \phi_c)\, h^{-1/\Delta}$")
    axes[0][0].legend(frameon=False, title=collapse_title(fit))
    return save(fig, outdir, "field_collapse")


def collapse_title(fit) -> str:
    """The field collapse's legend title: its parameters, S, and S's verdict where the fit
    stored its replicas' S (summary.h5 files written before they were stored get none)."""
    title = rf"$\phi_c$={fit['phi_c']:.4f}, β={fit['beta']:.2f}, γ={fit['gamma']:.2f}"
    if "quality" not in fit:
        return title
    from hpc_lfdem.analysis.fits import collapses, overfits
    title += f", S = {fit['quality']:.3g}"
    bq = fit.get("boot_quality")
    if collapses(fit["quality"], bq) is False:
        title += "\nS beyond what the errors allow"
    elif overfits(fit["quality"], bq):
        title += "\nS below what the errors allow"
    return title


def finite_size(curves, phi_c, fit, outdir, title="") -> list[str]:
    """(a) χ_rig(φ) of each size (curves: N -> rows of one (σ, μ), at least two sizes) with
    its peak's φ_c where the analysis found one; (b) φ_c(N) against N^{−1/(2ν)} with the
    extrapolation line (fit: phi_c_inf, a, nu; summary._extrapolations needs 3 sizes with a
    φ_c), or what is missing: the figure shows the data the extrapolation would need."""
    fig, axes = figure(DOUBLE, 0.38, ncols=2)
    ax = axes[0][0]
    sizes = sorted(curves)
    cmap = _cmap(len(sizes))
    for k, n in enumerate(sizes):
        c = curves[n]
        ax.errorbar([r["phi"] for r in c], [r["chi_rig"] for r in c],
                    yerr=_e([r["chi_rig_err"] for r in c]), marker="o", ms=3, capsize=1.5,
                    color=cmap(k), label=f"N = {n:g}")
        if n in phi_c:
            ax.axvline(phi_c[n][0], color=cmap(k), ls=":", lw=0.8)
    ax.set_xlabel(r"$\phi$ (area fraction)")
    ax.set_ylabel(CHI_RIG)
    ax.set_title(title)
    ax.legend(frameon=False)
    ax = axes[0][1]
    nu = fit.get("nu", 4 / 3) if fit else 4 / 3
    found = sorted(n for n in sizes if n in phi_c)
    ax.set_xlabel(rf"$N^{{-1/(2\nu)}}$, $\nu$ = {nu:.3g}")
    ax.set_ylabel(r"$\phi_c(N)$ ($\chi_{\rm rig}$ peak)")
    ax.set_xlim(0, max(n ** (-1 / (2 * nu)) for n in sizes) * 1.2)
    if found:
        u = np.asarray(found, float) ** (-1 / (2 * nu))
        pc = [phi_c[n][0] for n in found]
        ax.errorbar(u, pc, yerr=_e([phi_c[n][1] for n in found]), marker="o", ls="",
                    capsize=1.5, color="k")
        for ui, ni, pi in zip(u, found, pc):       # the sizes written at their points
            ax.annotate(f"N={ni:g}", (ui, pi), textcoords="offset points", xytext=(3, 3),
                        fontsize=6)
    if fit and "phi_c_inf" in fit and found:
        uu = np.linspace(0, max(n ** (-1 / (2 * nu)) for n in found) * 1.05, 50)
        ax.plot(uu, fit["phi_c_inf"] + fit["a"] * uu, "k-",
                label=rf"$\phi_c^\infty$ = {fit['phi_c_inf']:.4f}")
        ax.legend(frameon=False)
    if not found:                               # the φ range where a φ_c would lie
        lo = min(r["phi"] for c in curves.values() for r in c)
        hi = max(r["phi"] for c in curves.values() for r in c)
        ax.set_ylim(lo - 0.005, hi + 0.005)
    if len(found) < 3:
        missing = [f"{n:g}" for n in sizes if n not in phi_c]
        why = (f"no φ_c at N = {', '.join(missing)}\n(fits.csv says why: no significant "
               "χ_rig peak, or too few points)\n" if missing else "")
        ax.text(0.5, 0.5, why + f"{len(found)} sizes with a φ_c: the N → ∞ extrapolation "
                "needs 3", transform=ax.transAxes, ha="center", va="center", fontsize=6.5)
    return save(fig, outdir, "finite_size")
