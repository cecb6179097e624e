"""What a study point costs: CPU seconds per strain unit = steps per strain × seconds per
step. Used only for the estimates that `hpc-lfdem study init/status` print.

- Seconds per step: 15.2 ms at N = 2000 on one quiet core (bench_results/speed_vs_lfdem.txt,
  LF-DEM's model, explicit scheme), growing as N^1.13 (the per-step cost of N ≥ 1000,
  README "Performance"; at N = 500 it is 4.2 ms, a little above the power law).
- Steps per strain: the explicit step is set by the largest displacement, so it depends on
  the state point far more than on N (N = 2000: 10,720 at φ = 0.76, σ = 100, μ = 1; N = 500:
  9,560). The table holds what the pilot studies measured at N = 500 (docs/results.md,
  studies/pilot_*.toml), per (μ, σ) over φ; a point takes the nearest (μ, σ) of the table
  on log scales and φ interpolated linearly, held at the end values outside the measured
  range. Points beyond the last φ, near jamming, cost more than that: the estimate is low
  there.
"""
from __future__ import annotations

import math

import numpy as np

SECONDS_PER_STEP_N2000 = 15.2e-3
COST_EXPONENT = 1.13

# (μ, σ) -> ((φ, steps per strain), ...), N = 500, over the sampled strain, the mean of the
# runs of a point (one or two configurations; scripts/steps_per_strain.py on the pilot
# workspaces, bench_results/pilot_steps_per_strain.txt). Two configurations of one point
# differed by up to 47 % (φ = 0.7825: 38,700 and 56,949).
STEPS_PER_STRAIN = {
    (1.0, 100.0): ((0.76, 9549), (0.765, 12911), (0.77, 17783), (0.775, 20075),
                   (0.78, 35284), (0.7825, 47824), (0.785, 59615), (0.7875, 67489),
                   (0.79, 100345)),
    (1.0, 10.0): ((0.76, 16320),),        # the σ = 10 validation runs (docs/validation.md)
    (100.0, 100.0): ((0.72, 5666), (0.74, 8681), (0.75, 14926), (0.755, 16447),
                     (0.76, 35709), (0.765, 43652), (0.7675, 45658)),
    (100.0, 10.0): ((0.72, 12766), (0.74, 22305), (0.76, 35409)),
    (100.0, 3.0): ((0.72, 15329), (0.74, 19821), (0.76, 25617), (0.78, 58227)),
    (100.0, 1.0): ((0.72, 19670), (0.74, 20800), (0.76, 26394), (0.78, 40852)),
}


def steps_per_strain(phi: float, stress: float, mu: float) -> float:
    """Estimated steps per strain unit at a state point (module doc)."""
    key = min(STEPS_PER_STRAIN, key=lambda k: (math.log(k[0] / mu)) ** 2
              + (math.log(k[1] / stress)) ** 2)
    phis, steps = np.array(STEPS_PER_STRAIN[key], float).T
    return float(np.interp(phi, phis, steps))


def seconds_per_step(N: int) -> float:
    return SECONDS_PER_STEP_N2000 * (N / 2000.0) ** COST_EXPONENT


def core_hours(points, strain) -> float:
    """Estimated core-hours of running every point (N, phi, stress, mu attributes) for
    `strain` (one strain for all, or one per point)."""
    strains = np.broadcast_to(np.asarray(strain, float), (len(points),))
    return sum(seconds_per_step(p.N) * steps_per_strain(p.phi, p.stress, p.mu) * g
               for p, g in zip(points, strains)) / 3600.0
