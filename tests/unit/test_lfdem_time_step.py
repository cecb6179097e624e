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
from test_lfdem_skipped_updates import _script

_SKIPPED = _script()        # scripts/lfdem_skipped_updates.py



def _start(sigma: float) -> Simulation:
    pos, rad, (lx, ly) = lfdem.read_conf(os.path.join(HERE, "dense_N250", "conf.dat"))
    share = float(np.sum(rad[rad == 1.0] ** 2) / np.sum(rad**2))
    text = SCENE.format(n=len(rad), phi=math.pi * float(np.sum(rad**2)) / (lx * ly),
                        share=share, aspect=ly / lx)
    text = text.replace("stress = 100.0", f"stress = {sigma!r}")
    return Simulation(scene.load(text), MPI.COMM_SELF, initial=(pos, rad))


def _in_range(sim: Simulation) -> set:
    """The pairs within LF-DEM's interaction range (the skipped-updates script's test)."""
    return set(_SKIPPED.in_range(sim))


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


def _groups(log: np.ndarray) -> list[np.ndarray]:
    """LF-DEM's calls of its rule, grouped by the strain at which they were made. A step
    calls the rule twice at its start strain (before its solve, with the last solve's
    numbers, and after it: this call sets dt); the step of length 0 that ends each output
    interval calls it once, after its solve. So a group of 2 is an ordinary step, a group of
    3 begins with the step of length 0 at an output strain."""
    cut = np.flatnonzero(np.diff(log[:, 1]) != 0) + 1
    return np.split(log, cut)


def test_time_steps_land_on_outputs_as_lfdems():
    """LF-DEM's output protocol (fixture dense_N250_dt_s10_out, outputs every 0.0005): the
    step that would pass an output strain is shortened to end on it, a step of length 0
    follows, and the next step's dt takes the slip at the current velocities. Our
    Simulation.step(strain_end=...) (run.land_every) must give the same steps.

    Round-off grows faster here than without outputs: a shortened step's dt is the strain
    left to the output over γ̇, so a difference in the strain is divided by what is left
    (down to ~1e-6). Measured: 1e-12 after the first output, 1e-9 at group 12, 1e-7 at 20,
    1e-5 at 52, no pair leaving LF-DEM's range; the first 48 groups (7 outputs) are held to
    1e-6. Without the step of length 0 the dt of the step after the first output is 2.8×
    LF-DEM's; without the shortening the first step passes the output."""
    with gzip.open(os.path.join(HERE, "dense_N250_dt_s10_out", "dt_log.txt.gz"), "rt") as f:
        groups = _groups(np.loadtxt(f))
    every, rtol, n = 0.0005, 1e-6, 48
    sim = _start(10.0)
    landed = True                       # LF-DEM's output at strain 0
    outputs = 0
    for k, g in enumerate(groups[:n]):
        strain, dt, vmax, slip, rate = g[-1, 1:]
        assert len(g) == (3 if landed else 2), (k, len(g))
        if landed and k > 0:             # the slip the step of length 0 left the rule
            assert sim.slip == pytest.approx(g[1, 4], rel=rtol), k
        assert sim.strain == pytest.approx(strain, rel=rtol, abs=1e-15), k
        target = (math.floor((strain + 1e-8) / every) + 1) * every
        sol = sim.step(strain_end=target)
        expect = min(dt, (target - strain) / abs(rate))
        assert sim.dt == pytest.approx(expect, rel=rtol), k
        assert sol.shear_rate == pytest.approx(rate, rel=rtol), k
        assert float(np.max(np.hypot(*sol.v[:sim.n, :2].T))) == pytest.approx(vmax, rel=rtol)
        landed = sim.strain == target
        outputs += landed
    assert outputs == 7
