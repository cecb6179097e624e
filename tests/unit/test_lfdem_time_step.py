"""LF-DEM's time-step rule, step by step (fixtures dense_N250_dt_s10 and _s100, README there).

LF-DEM ran the dense N = 250 packing with its own adaptive steps and logged every call of its
rule (an output-only patch): the strain, the dt it gives and its inputs (largest non-affine
speed, largest contact slip, shear rate). It calls the rule twice a step; the second call, after
the solve, sets the step. Our engine, started from the same configuration with no step lengths
imposed, must take the same steps: same dt, shear rate, largest speed and largest slip, step
after step, through contacts forming, opening and reaching the Coulomb limit (events.txt) and
the stale slip LF-DEM keeps for a pair whose contact re-forms.

The codes part at the first step after a pair leaves LF-DEM's interaction range: LF-DEM then
swaps the last interaction of its list into the freed slot and its loop moves past it, so that
interaction keeps the previous step's geometry and forces for one step (System.cpp,
updateInteractions, at 00fa7cc). That depends on the order of LF-DEM's list, which we do not
model; the test asserts that the first difference comes exactly there.
"""
from __future__ import annotations

import gzip
import math
import os

import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import scene
from hpc_lfdem.io import lfdem
from hpc_lfdem.simulation import Simulation
from test_lfdem_fixtures import HERE, SCENE

LFDEM_RANGE = 2.5     # LF-DEM's interaction range, (2 + lub_max_gap)(a_i + a_j)/2


def _start(sigma: float) -> Simulation:
    pos, rad, (lx, ly) = lfdem.read_conf(os.path.join(HERE, "dense_N250", "conf.dat"))
    share = float(np.sum(rad[rad == 1.0] ** 2) / np.sum(rad**2))
    text = SCENE.format(n=len(rad), phi=math.pi * float(np.sum(rad**2)) / (lx * ly),
                        share=share, aspect=ly / lx)
    text = text.replace("stress = 100.0", f"stress = {sigma!r}")
    return Simulation(scene.load(text), MPI.COMM_SELF, initial=(pos, rad))


def _in_range(sim: Simulation) -> set:
    d = sim.pos_all[sim.pj] - sim.pos_all[sim.pi]
    r = np.hypot(*d.T) / (0.5 * (sim.radius_all[sim.pi] + sim.radius_all[sim.pj]))
    g = sim.gid_all
    return {(min(int(g[a]), int(g[b])), max(int(g[a]), int(g[b])))
            for a, b, q in zip(sim.pi, sim.pj, r) if q < LFDEM_RANGE}


@pytest.mark.parametrize("name, sigma, clean", [("dense_N250_dt_s10", 10.0, 79),
                                                ("dense_N250_dt_s100", 100.0, 18)])
def test_time_steps_follow_lfdems_rule(name, sigma, clean):
    with gzip.open(os.path.join(HERE, name, "dt_log.txt.gz"), "rt") as f:
        log = np.loadtxt(f)
    # calls 0 and 1: LF-DEM's set-up and its output step of length 0 at strain 0
    steps = log[2::2]                    # columns: call, strain, dt, max speed, max slip, rate
    sim = _start(sigma)
    rtol = 1e-9
    sliding_set = 0
    before = _in_range(sim)
    for k in range(clean + 1):
        strain, dt, vmax, slip, rate = steps[k, 1:]
        assert sim.strain == pytest.approx(strain, rel=rtol, abs=1e-15), k
        slip_ours = sim.slip          # the slip the rule reads (None: measured at the start)
        sol = sim.step()
        same = (sim.dt == pytest.approx(dt, rel=rtol)
                and sol.shear_rate == pytest.approx(rate, rel=rtol))
        if k == clean:                # the step after a pair left LF-DEM's range
            assert not same, "no longer parts here: update the fixture's clean window"
            break
        assert same, (k, sim.dt, dt, sol.shear_rate, rate)
        assert float(np.max(np.hypot(*sol.v[:sim.n, :2].T))) == pytest.approx(vmax, rel=rtol)
        if slip_ours is not None:
            assert slip_ours == pytest.approx(slip, rel=rtol), k
        sliding_set += slip > vmax and slip > abs(rate)
        after = _in_range(sim)
        left = before - after
        assert bool(left) == (k == clean - 1), (k, sorted(left))
        before = after
    # the contact slip, not the particle speed, chose most of these steps
    assert sliding_set > clean // 2
