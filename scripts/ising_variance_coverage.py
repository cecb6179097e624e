"""How well statistics.variance_error's blocked-jackknife errors cover the spread of the
variance over independent runs, on the 2D Ising model in a field (Swendsen–Wang): many
series at one (L, t, H), each with its own variance and error; prints the spread of the
variances, the median error, and the fractions within one and two errors of their mean.
The numbers in docs/results.md (the Ising field-collapse section) came from

    python scripts/ising_variance_coverage.py --L 32 --sweeps 2000 --t -0.02 --field 0.01

With --seeds k each measurement is k independent series combined as `study analyze`
combines a point's seeds (statistics.combine_seeds: equal weights, the error at least the
scatter between the seeds).
"""
import argparse

import numpy as np

from hpc_lfdem.analysis import ising, statistics


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--L", type=int, default=32)
    ap.add_argument("--sweeps", type=int, default=2000)
    ap.add_argument("--t", type=float, default=-0.02, help="T = T_c (1 + t)")
    ap.add_argument("--field", type=float, default=0.01)
    ap.add_argument("--series", type=int, default=200, help="number of measurements")
    ap.add_argument("--seeds", type=int, default=1, help="series per measurement")
    a = ap.parse_args(argv)
    if a.seeds < 1:
        ap.error(f"--seeds must be at least 1, got {a.seeds}")
    val, err, mean, mean_err = (np.empty(a.series) for _ in range(4))
    for k in range(a.series):
        ests = []
        for j in range(a.seeds):
            s = ising.magnetisation_series(a.L, ising.T_C * (1 + a.t), a.sweeps,
                                           seed=k * a.seeds + j + 1, field=a.field)
            ests.append((statistics.variance_error(s), statistics.mean_error(s)))
        same = np.ones(a.seeds)
        val[k], err[k], _ = statistics.combine_seeds([v.value for v, _ in ests],
                                                     [v.error for v, _ in ests], same)
        mean[k], mean_err[k], _ = statistics.combine_seeds([e.value for _, e in ests],
                                                           [e.error for _, e in ests], same)
    pull = (val - val.mean()) / err
    lo, hi = np.percentile(val, [15.87, 84.13])
    skew = np.mean((val - val.mean())**3) / val.std()**3
    print(f"# L = {a.L}, t = {a.t}, H = {a.field}, {a.sweeps} sweeps, {a.series} "
          f"measurements of {a.seeds} series")
    print(f"variance: spread {val.std(ddof=1):.4g} (16-84 % half-width {(hi - lo) / 2:.4g}), "
          f"median error {np.median(err):.4g}, ratio {np.median(err) / val.std(ddof=1):.3f}, "
          f"skewness {skew:.2f}")
    print(f"  within 1 error {np.mean(abs(pull) < 1):.2f}, within 2 {np.mean(abs(pull) < 2):.2f}"
          f", largest {abs(pull).max():.1f}")
    print(f"mean: spread {mean.std(ddof=1):.4g}, median error {np.median(mean_err):.4g}, "
          f"ratio {np.median(mean_err) / mean.std(ddof=1):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
