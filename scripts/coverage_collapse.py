"""Coverage of the field-scaling collapse's errors on synthetic data with known answers.

Over --seeds independent data sets (analysis.synthetic.field_data, each with its own noise
and grid offsets) the collapse is fitted with its bootstrap errors; per parameter it prints
the bias (mean estimate − truth, with its standard error), the spread of the estimates
against the mean stated error, and the pulls (estimate − truth)/error: their mean, standard
deviation and the fraction within 1 and 2 errors (binomial sd in brackets). With n_boot
bootstrap replicas a correct error is itself uncertain, so the pulls follow Student's t
with n_boot − 1 degrees of freedom; its coverage is printed as the expectation.

    python scripts/coverage_collapse.py --seeds 100 --boot 16 --corr 0.9
    python scripts/coverage_collapse.py --seeds 100 --boot 16 --corr 0.9 \
        --master line --redraw-about data      # the collapse before issue 12
"""
import argparse
import json
import math
import sys
import time

import numpy as np
from scipy import stats

from hpc_lfdem.analysis import fits, synthetic

P0 = (0.775, 0.4, 1.2, -1.0, -2.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--boot", type=int, default=16)
    ap.add_argument("--points", type=int, default=25)
    ap.add_argument("--noise", type=float, default=0.02)
    ap.add_argument("--aligned", action="store_true")
    ap.add_argument("--corr", type=float, default=0.0, help="m–χ noise correlation")
    ap.add_argument("--ignore-corr", action="store_true",
                    help="do not tell the fit the correlation (m and χ redrawn independently)")
    ap.add_argument("--master", default="interpolate", choices=fits.MASTERS,
                    help="the collapse's master curve (line: Houdayer and Hartmann's, "
                         "as before issue 12)")
    ap.add_argument("--redraw-about", default="master", choices=("master", "data"),
                    help="the bootstrap's base (data: as before issue 12)")
    ap.add_argument("--json", help="write the estimates and errors here")
    a = ap.parse_args()
    if a.boot < 4 or a.seeds < 2:     # t's variance needs n_boot − 1 > 2
        print("--boot must be ≥ 4 and --seeds ≥ 2", file=sys.stderr)
        sys.exit(2)
    names = list(synthetic.FIELD_TRUTH)
    truth = np.array(list(synthetic.FIELD_TRUTH.values()))
    est, err, quality = [], [], []
    t0 = time.time()
    for s in range(a.first_seed, a.first_seed + a.seeds):
        data, _ = synthetic.field_data(np.random.default_rng(s), a.noise, a.points, a.aligned,
                                       a.corr)
        if a.ignore_corr:
            for d in data:
                d.pop("m_chi_corr")
        f = fits.field_collapse(data, P0, n_boot=a.boot, seed=s, master=a.master,
                                redraw_about=a.redraw_about)
        est.append([f.params[k] for k in names])
        err.append([f.errors[k] for k in names])
        quality.append((f.quality, f.n, f.extra.get("boot_quality")))
    est, err = np.array(est), np.array(err)
    n = a.seeds
    print(f"{vars(a)}  {time.time() - t0:.0f} s")
    t1, t2 = (2 * stats.t.cdf(k, a.boot - 1) - 1 for k in (1, 2))
    b1, b2 = (math.sqrt(p * (1 - p) / n) for p in (t1, t2))
    print(f"expected coverage (t, {a.boot - 1} dof): {t1:.3f} ± {b1:.3f} (1σ), "
          f"{t2:.3f} ± {b2:.3f} (2σ); Gaussian 0.683, 0.954")
    for j, k in enumerate(names):
        pull = (est[:, j] - truth[j]) / err[:, j]
        bias, sb = est[:, j].mean() - truth[j], est[:, j].std(ddof=1) / math.sqrt(n)
        print(f"{k:7s} bias {bias:+.2e} ± {sb:.1e}  spread {est[:, j].std(ddof=1):.2e}  "
              f"mean error {err[:, j].mean():.2e}  "
              f"pull {pull.mean():+.2f} sd {pull.std(ddof=1):.2f}"
              f"  cover 1σ {np.mean(abs(pull) < 1):.2f}  2σ {np.mean(abs(pull) < 2):.2f}")
    allp = np.abs((est - truth) / err)
    print(f"all     cover 1σ {np.mean(allp < 1):.3f}  2σ {np.mean(allp < 2):.3f}  "
          f"mean pull² {np.mean(allp**2):.2f} (t: {(a.boot - 1) / (a.boot - 3):.2f})")
    q = np.array([v for v, _, _ in quality])
    npts = int(np.median([c for _, c, _ in quality]))
    null = np.array([fits._null(b) or (np.nan, np.nan) for _, _, b in quality])
    print(f"S on ~{npts} points: median {np.median(q):.3f}, 5–95 % {np.percentile(q, 5):.3f}"
          f"–{np.percentile(q, 95):.3f}, sd {q.std(ddof=1):.3f} (√(2/n) = "
          f"{math.sqrt(2 / npts):.3f}); replicas' S: mean {np.nanmean(null[:, 0]):.3f}, sd "
          f"{np.nanmean(null[:, 1]):.3f}; flagged as not collapsing "
          f"{np.mean([fits.collapses(v, b) is False for v, _, b in quality]):.3f}, as "
          f"overfitting {np.mean([bool(fits.overfits(v, b)) for v, _, b in quality]):.3f}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(dict(args=vars(a), names=names, truth=truth.tolist(),
                           est=est.tolist(), err=err.tolist(),
                           quality=[[v, c, [] if b is None else list(map(float, b))]
                                    for v, c, b in quality]), fh)


if __name__ == "__main__":
    main()
