"""The Verlet pair list never misses a pair: at every step of a sheared run (rate control, a
tall box so that the Lees–Edwards shift passes Lx several times), every pair closer than the
interaction range, found by brute force over minimum images, is in the engine's pair list,
including pairs across the sheared boundary and between rebuilds."""
from __future__ import annotations

import numpy as np

from conftest import make_sim, scene_text
from hpc_lfdem import box


def brute_force_pairs(sim):
    """gid pairs (lower first) of owned particles within a_i + a_j + max(cutoff·(a_i+a_j)/2,
    other range) under the minimum image at the current shift."""
    lub_cut = sim.params[3] if sim.params[0] else 0.0
    other = 10.0 * sim.params[11] if sim.params[9] else 0.0
    n = sim.n
    i, j = np.triu_indices(n, 1)
    d = box.displacement(sim.pos[i], sim.pos[j], sim.lx, sim.ly, sim.shift)
    sa = sim.radius[i] + sim.radius[j]
    near = np.hypot(d[:, 0], d[:, 1]) < sa + np.maximum(lub_cut * 0.5 * sa, other)
    gi, gj = sim.gid[i[near]], sim.gid[j[near]]
    return set(zip(np.minimum(gi, gj).tolist(), np.maximum(gi, gj).tolist()))


def test_pair_list_covers_every_interacting_pair():
    text = scene_text(n=200, phi=0.72, mode="rate", rate=1.0,
                      contact={"kn": 1e4, "mu": 1.0},
                      repulsion={"F0": 1.0, "length": 0.05},
                      extra="[box]\naspect = 8.0\n[run]\ndisp_max = 0.01\nskin = 0.05\n")
    sim = make_sim(text)
    shifts_wrapped, missing = 0, []
    last_shift = sim.shift
    for step in range(300):
        sim.step()
        listed = set(zip(sim.gid_all[sim.pi].tolist(), sim.gid_all[sim.pj].tolist()))
        lost = brute_force_pairs(sim) - listed
        if lost:
            missing.append((step, sorted(lost)[:3]))
        if sim.shift < last_shift:      # the rebuild wrapped the shift back into [0, Lx)
            shifts_wrapped += 1
        last_shift = sim.shift
    assert not missing, f"pairs missing from the list: {missing[:3]}"
    assert shifts_wrapped >= 2, "the run should cross the shift wrap"
    assert sim.rebuilds > 3
