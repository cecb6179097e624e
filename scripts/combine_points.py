"""The fits and the rigidity and finite-size figures of several studies' point tables taken
together (analysis/points.csv of each, or copies of them in bench_results/): for sizes or
μ run as separate studies, or whose run files are gone. The fits are `study analyze`'s
(summary.fit_all) without τ, which needs each point's P(n) from its run file. Writes
OUT/points.csv, OUT/fits.csv and the figures, and prints χ_rig per φ for each (σ, μ)
across N with each curve's χ_rig peak.

    python scripts/combine_points.py bench_results/pilot_N500_points.csv \\
        bench_results/pilot_fss_mu100_points.csv --out /tmp/fss --sigma 100 --mu 100
"""
import argparse
import os

import numpy as np

from hpc_lfdem.analysis import summary
from hpc_lfdem.figures import plots
from hpc_lfdem.figures.study_figures import group_values
from hpc_lfdem.study import POINT_COLUMNS, read_points_csv


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tables", nargs="+", help="points.csv files")
    ap.add_argument("--out", required=True, help="folder for the tables and figures")
    ap.add_argument("--sigma", type=float, help="only this σ")
    ap.add_argument("--mu", type=float, help="only this μ")
    a = ap.parse_args(argv)
    rows = [r for t in a.tables for r in read_points_csv(t)
            if (a.sigma is None or r["stress"] == a.sigma) and (a.mu is None or r["mu"] == a.mu)]
    if not rows:
        ap.error("no points in the tables (with --sigma / --mu as given)")
    keys = [(r["N"], r["phi"], r["stress"], r["mu"]) for r in rows]
    if len(set(keys)) < len(keys):
        ap.error("a state point (N, φ, σ, μ) is in more than one table: combine its seeds "
                 "in one study instead")
    os.makedirs(a.out, exist_ok=True)
    fits = summary.fit_all(rows, {})
    summary.write_csv(os.path.join(a.out, "points.csv"), rows,
                      [c for c in POINT_COLUMNS if any(c in r for r in rows)])
    summary.write_csv(os.path.join(a.out, "fits.csv"), summary.fit_rows(fits),
                      summary.FIT_COLUMNS)
    peaks = {}                      # (N, σ, μ) -> the chi_peak fit of that curve
    for f in fits:
        if f.name == "chi_peak":
            g = group_values(f.extra["group"])
            peaks[(g["N"], g["sigma"], g["mu"])] = f
    phi_c = {k: (f.params["phi_c"], f.errors["phi_c"]) for k, f in peaks.items() if f.params}
    curves = plots._curves(rows)
    for sm in sorted({k[1:] for k in curves}):
        sizes = sorted(k[0] for k in curves if k[1:] == sm)
        print(f"# σ = {sm[0]:g}, μ = {sm[1]:g}: χ_rig ± error (f_rig ± error) or the status")
        phis = sorted({r["phi"] for r in rows if (r["stress"], r["mu"]) == sm})
        print(f"{'φ':>7} " + " ".join(f"{'N = %g' % n:>24}" for n in sizes))
        for phi in phis:
            cells = []
            for n in sizes:
                r = next((r for r in rows if (r["N"], r["phi"], r["stress"], r["mu"])
                          == (n, phi, *sm)), None)
                if r is None:
                    cells.append(f"{'':>24}")
                elif r.get("status") != "finished":
                    cells.append(f"{r.get('status', '?'):>24}")
                else:
                    cells.append(f"{r['chi_rig']:7.1f} ± {r['chi_rig_err']:5.1f} "
                                 f"({r['f_rig']:.2f} ± {r['f_rig_err']:.2f})")
            print(f"{phi:7.4f} " + " ".join(cells))
        for n in sizes:
            pc = phi_c.get((n, *sm))
            note = peaks[(n, *sm)].extra.get("note", "") if (n, *sm) in peaks else ""
            print(f"  N = {n:g}: " + (f"φ_c = {pc[0]:.4f} ± {pc[1]:.4f}" if pc
                                      else f"no φ_c ({note})"))
        if len(sizes) >= 2:
            plots.finite_size({n: curves[(n, *sm)] for n in sizes},
                              {n: phi_c[(n, *sm)] for n in sizes if (n, *sm) in phi_c},
                              None, a.out, title=f"σ = {sm[0]:g}, μ = {sm[1]:g}")
    plots.rigidity_vs_phi(rows, {k: v[0] for k, v in phi_c.items()}, a.out)
    print(f"# {len(rows)} points, {len(fits)} fits -> {a.out}; "
          f"{sum(np.isfinite(v[0]) for v in phi_c.values())} curves with a φ_c")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
