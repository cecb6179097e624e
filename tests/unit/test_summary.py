"""fit_all on per-point rows with known answers (synthetic.study_rows): every fitted output
against the truth, and the curves without a χ peak, which must give no φ_c."""
import csv
import functools
import math
import os

import h5py
import numpy as np
import pytest

from hpc_lfdem.analysis import summary, synthetic
from hpc_lfdem.figures import plots

T = synthetic.STUDY_TRUTH
K = 3    # errors: ~25 checks, at 2 errors one seed in three would fail by chance


@functools.lru_cache(maxsize=1)
def _fits():
    rows, results = synthetic.study_rows(np.random.default_rng(0))
    return rows, results, summary.fit_all(rows, results)


def _by(name, group):
    got = [f for f in _fits()[2] if f.name == name and f.extra["group"].startswith(group)]
    assert len(got) == 1, (name, group, [f.extra["group"] for f in got])
    return got[0]


def _check(fit, key, truth):
    assert fit.covers(key, truth, k=K), (fit.name, fit.extra["group"], key,
                                         fit.params[key], fit.errors[key], truth)


def test_fit_all_recovers_the_curve_exponents():
    for n in synthetic.STUDY_SIZES:
        g = f"N={n:g} sigma={synthetic.STUDY_STRESS:g} mu=1"
        pc = T["phi_c_inf"] + T["a"] * n ** (-3 / 8)
        _check(_by("chi_peak", g), "phi_c", pc)
        _check(_by("beta", g), "beta", T["beta"])
        _check(_by("gamma", g), "gamma", T["gamma"])
        _check(_by("Delta", g), "Delta", T["beta"] + T["gamma"])
        free = _by("phi_c_free", g)
        _check(free, "phi_c", pc)
        _check(free, "beta", T["beta"])
        _check(_by("tau", g), "tau", T["tau"])
        for name in ("beta", "gamma", "Delta", "phi_c_free", "tau"):
            fit = _by(name, g)
            assert set(fit.ci) >= {k for k in fit.params if k in ("beta", "gamma", "Delta",
                                                                  "phi_c", "tau")}, name
    ext = _by("phi_c_extrapolation", f"sigma={synthetic.STUDY_STRESS:g} mu=1")
    _check(ext, "phi_c_inf", T["phi_c_inf"])
    _check(ext, "a", T["a"])
    # the extrapolation used the three sizes with a peak only; the no-peak curves are at
    # other stresses
    assert ext.n == 3


def test_fit_all_recovers_the_field_collapse_and_wyart_cates():
    fc = _by("field_collapse", f"N=1000 sigma={synthetic.FIELD_STRESS:g}")
    assert fc.extra["mu"] == [10.0, 1.0, 0.1] and fc.extra["boot"].shape[0] == 16
    for k, v in synthetic.FIELD_TRUTH.items():
        _check(fc, k, v)
    wc = _by("wyart_cates", "N=1000 mu=1")
    for k, v in T["wc"].items():
        _check(wc, k, v)
    assert wc.params["phi_J_mu"] <= wc.params["phi_J_0"]


def test_field_collapse_leaves_out_points_without_errors():
    """A point with zero errors (no rigid particle in any snapshot) gives the collapse no
    weight: it is left out and the fit says so, and the collapse still finds the truth (it
    used to get the median error instead)."""
    rows, results = synthetic.study_rows(np.random.default_rng(0))
    field = [r for r in rows if r["N"] == 1000 and r["stress"] == synthetic.FIELD_STRESS]
    lowest = min(field, key=lambda r: (r["mu"], r["phi"]))
    lowest.update(f_rig=0.0, f_rig_err=0.0, chi_rig=0.0, chi_rig_err=0.0)
    fits = summary.fit_all(rows, results)
    fc = [f for f in fits if f.name == "field_collapse"
          and f.extra["group"] == f"N=1000 sigma={synthetic.FIELD_STRESS:g}"]
    assert len(fc) == 1 and fc[0].extra["note"] == ("1 points without positive f_rig and "
                                                    "χ_rig errors left out")
    for k, v in synthetic.FIELD_TRUTH.items():
        assert fc[0].covers(k, v, k=K), (k, fc[0].params[k], fc[0].errors[k], v)


def test_fit_all_without_a_peak_gives_no_phi_c(tmp_path):
    """χ rising to the grid's edge (σ = 2, 10) and χ all zero (σ = 0.5, no rigid cluster):
    no φ_c, and β, γ, Δ, τ say why instead of using one."""
    for s in synthetic.NO_PEAK_STRESS:
        g = f"N=1000 sigma={s:g} mu=1"
        pk = _by("chi_peak", g)
        assert pk.params == {} and pk.extra["status"] == "no_peak"
        assert ("edge" in pk.extra["note"]) if s > 1 else ("error" in pk.extra["note"])
        for name in ("beta", "gamma", "Delta", "tau"):
            f = _by(name, g)
            assert f.params == {} and f.extra["note"].startswith("no φ_c"), (name, f.extra)
    rows, results, fits = _fits()
    path = str(tmp_path / "fits.csv")
    summary.write_csv(path, summary.fit_rows(fits), summary.FIT_COLUMNS)
    with open(path) as fh:
        got = [r for r in csv.DictReader(fh) if r["fit"] == "chi_peak"
               and r["group"] == "N=1000 sigma=2 mu=1"]
    assert len(got) == 1 and got[0]["note"].startswith("no peak") and got[0]["param"] == ""
    summary.write_h5(str(tmp_path / "summary.h5"), rows, results, fits)
    with h5py.File(str(tmp_path / "summary.h5")) as f:
        a = [dict(e.attrs) for e in f["fits"].values() if e.attrs["name"] == "chi_peak"]
        fc = [dict(e.attrs) for e in f["fits"].values() if e.attrs["name"] == "field_collapse"
              and "beta" in e.attrs]
    assert sum(x["status"] == "no_peak" for x in a) == 3
    assert sum("phi_c" in x and math.isfinite(x["phi_c"]) for x in a) == 6
    assert all(len(x["phi_c_ci"]) == 2 for x in a if "phi_c" in x)
    want = [x.extra["boot_quality"] for x in fits if x.name == "field_collapse" and x.params]
    assert fc and len(fc) == len(want)
    assert sorted(tuple(x["boot_quality"]) for x in fc) == sorted(tuple(w) for w in want)
    assert all(x["n_points"] > 0 and len(x["boot_quality"]) == 16 for x in fc)


def test_flow_states_from_the_flow_curve_slope():
    """d ln η / d ln σ along each flow curve: a curve whose η grows faster than σ between
    two stresses is DST at both, a gentler one CST, a falling one thinning; jammed rows
    stay jammed and a lone stress gets no state."""
    def row(phi, s, eta, status="finished"):
        return dict(N=500, phi=phi, mu=1.0, stress=s, eta=eta, eta_err=0.01 * eta,
                    status=status)
    rows = [row(0.72, 1, 30), row(0.72, 10, 90), row(0.72, 100, 200),     # slopes .48, .35
            row(0.76, 1, 50), row(0.76, 10, 1000), row(0.76, 100, 3000),  # 1.30, .48
            row(0.70, 1, 20), row(0.70, 10, 15),                          # −0.12
            row(0.80, 100, math.nan, status="jammed"), row(0.74, 10, 100)]
    summary.flow_states(rows)
    got = [r["flow_state"] for r in rows]
    assert got == ["CST", "CST", "CST", "DST", "DST", "CST", "thinning", "thinning",
                   "jammed", ""], got
    assert rows[4]["thickening"] == pytest.approx(math.log(20) / math.log(10))
    assert rows[4]["thickening_err"] == pytest.approx(0.01 * math.sqrt(2) / math.log(10))


def test_every_study_figure_from_the_synthetic_study(tmp_path):
    """study_figures.make_all on a workspace holding the synthetic study's analysis (three
    sizes with a φ_c, curves without one, a field-scaling set over three μ, flow curves):
    every figure but the snapshot (it needs a run file: the mini study makes it) as PNG and
    PDF, the field collapse and the finite-size plot included, which the mini study's
    near-empty curves never reach."""
    from hpc_lfdem import study
    from hpc_lfdem.figures import study_figures
    rows, results, fits = _fits()
    ws = tmp_path / "ws"
    (ws / "analysis").mkdir(parents=True)
    (ws / "study.toml").write_text("[study]\nname = 'synthetic'\n[[grid]]\nphi = [0.7]\n"
                                   "stress = [100.0]\nmu = [1.0]\nN = [40]\n")
    summary.write_csv(str(ws / "analysis" / "points.csv"), rows, study.POINT_COLUMNS)
    summary.write_h5(str(ws / "analysis" / "summary.h5"), rows, results, fits)
    paths = study_figures.make_all(str(ws))
    names = {os.path.basename(p) for p in paths}
    for name in ("flow_curves", "flow_state", "rigidity_vs_phi", "cluster_sizes",
                 "field_collapse", "finite_size"):
        assert {name + ".png", name + ".pdf"} <= names, (name, sorted(names))
    assert all(os.path.getsize(p) > 5000 for p in paths)


def test_a_field_collapse_outside_its_errors_says_so():
    """Errors five times too small (as where corrections to scaling exceed them, the 2D
    Ising model in a field): S ≫ 1, and the fit's note says the exponents are not
    measurements; with the true errors the note is not there."""
    rows, results = synthetic.study_rows(np.random.default_rng(0))
    g = f"N=1000 sigma={synthetic.FIELD_STRESS:g}"
    fine = [f for f in summary.fit_all(rows, results) if f.name == "field_collapse"
            and f.extra["group"] == g]
    assert len(fine) == 1 and "errors allow" not in fine[0].extra.get("note", "")
    for r in rows:
        if r["N"] == 1000 and r["stress"] == synthetic.FIELD_STRESS:
            r.update(f_rig_err=r["f_rig_err"] / 5, chi_rig_err=r["chi_rig_err"] / 5)
    bad = [f for f in summary.fit_all(rows, results) if f.name == "field_collapse"
           and f.extra["group"] == g]
    assert len(bad) == 1 and bad[0].quality > 5
    assert "exceeds what the errors allow" in bad[0].extra["note"]
    assert f"S = {bad[0].quality:.3g} on {bad[0].n} points" in bad[0].extra["note"]
    # errors five times too large: S ≪ 1, and the note says the intervals are too wide
    for r in rows:
        if r["N"] == 1000 and r["stress"] == synthetic.FIELD_STRESS:
            r.update(f_rig_err=r["f_rig_err"] * 25, chi_rig_err=r["chi_rig_err"] * 25)
    wide = [f for f in summary.fit_all(rows, results) if f.name == "field_collapse"
            and f.extra["group"] == g]
    assert len(wide) == 1 and wide[0].quality < 0.2, wide[0].quality
    assert "below what the errors allow" in wide[0].extra["note"]
    assert "are not measurements" not in wide[0].extra["note"]
    def title(f, **kw):
        return plots.collapse_title(dict(f.params, quality=f.quality, **kw))
    assert title(wide[0], boot_quality=wide[0].extra["boot_quality"]).endswith(
        "S below what the errors allow")
    assert "errors allow" not in title(wide[0])           # an old summary.h5: no verdict
    assert title(bad[0], boot_quality=bad[0].extra["boot_quality"]).endswith(
        "S beyond what the errors allow")
    assert "errors allow" not in title(fine[0], boot_quality=fine[0].extra["boot_quality"])
    for r in rows:
        if r["N"] == 1000 and r["stress"] == synthetic.FIELD_STRESS:
            r.update(f_rig_err=r["f_rig_err"] / 25, chi_rig_err=r["chi_rig_err"] / 25)
    # with a point left out as well, both notes
    lowest = min((r for r in rows if r["N"] == 1000 and r["stress"] == synthetic.FIELD_STRESS),
                 key=lambda r: (r["mu"], r["phi"]))
    lowest.update(f_rig=0.0, f_rig_err=0.0, chi_rig=0.0, chi_rig_err=0.0)
    both = [f for f in summary.fit_all(rows, results) if f.name == "field_collapse"
            and f.extra["group"] == g]
    assert both[0].extra["note"].startswith("1 points without positive f_rig and χ_rig "
                                            "errors left out; S = ")
