"""The field-scaling collapse (fits.field_collapse) on the 2D Ising model in a field, whose
answers are exact: T_c = 2/ln(1 + √2), β = 1/8, γ = 7/4, Δ = 15/8 and scaling fields
h_j / h_1 = H_j / H_1. Temperature plays φ (φ − φ_c ↔ T_c − T: the magnetisation grows
below T_c as f_rig does above φ_c), H plays h(μ). Prints each estimate with its bootstrap
error, 68 % interval and pull (estimate − truth)/error. A measurement, not a test: at the
fields a lattice of this machine can hold, corrections to scaling are many times the
errors (docs/results.md).

    python scripts/ising_field_collapse.py --L 64 --sweeps 10000 --seed 2028
"""
import argparse
import math
import time

from hpc_lfdem.analysis import fits, ising


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--L", type=int, default=64)
    ap.add_argument("--fields", default="0.02,0.01,0.005")
    ap.add_argument("--sweeps", type=int, default=10000,
                    help="Swendsen–Wang sweeps per temperature")
    ap.add_argument("--seed", type=int, default=2028)
    ap.add_argument("--below", type=float, default=0.6, help="low-T side, in H^{8/15}")
    ap.add_argument("--above", type=float, default=1.5, help="high-T side, in H^{8/15}")
    ap.add_argument("--boot", type=int, default=16)
    a = ap.parse_args()
    fields = [float(x) for x in a.fields.split(",")]
    t0 = time.time()
    data = ising.field_scan(a.L, fields, a.sweeps, seed=a.seed, below=a.below, above=a.above)
    print(f"# L = {a.L}, H = {fields}, {a.sweeps} sweeps per temperature, seed {a.seed}, "
          f"t from −{a.below} to +{a.above} × H^(8/15); Monte Carlo {time.time() - t0:.0f} s")
    f, truth = ising.field_collapse(data, fields, n_boot=a.boot)
    null = fits._null(f.extra.get("boot_quality"))
    print(f"# S = {f.quality:.3g} on {f.n} points" + (
        f"; its replicas' S {null[0]:.3g} ± {null[1]:.2g}, so 1 ± {3 * null[1]:.2g} allowed: "
        + ("collapses" if fits.collapses(f.quality, f.extra["boot_quality"]) else
           "beyond what the errors allow") if null else ""))
    print(f"{'param':>8} {'estimate':>10} {'error':>8} {'68% interval':>22} {'truth':>9} "
          f"{'pull':>6}")
    for k, v in truth.items():
        lo, hi = f.ci.get(k, (math.nan, math.nan))
        e = f.errors[k]
        print(f"{k:>8} {f.params[k]:10.4f} {e:8.4f} {lo:10.4f} {hi:10.4f}  {v:9.4f} "
              f"{(f.params[k] - v) / e:6.2f}")


if __name__ == "__main__":
    main()
