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
    P = sim.params
    lub_cut = max(P.cutoff if P.lubrication else 0.0, P.reach if P.repulsion else 0.0)
    other = 0.0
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
                      extra="[box]\naspect = 8.0\n[run]\ndisp_max = 0.02\nskin = 0.05\n")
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


def test_forces_do_not_depend_on_the_pair_list():
    """The same configuration with a small and a large skin (so the lists hold different
    pairs beyond the interaction range) gives bit-identical pair forces and rate-independent
    right-hand sides: every term is cut at a range the list covers (the repulsion at 10 λ)."""
    text = scene_text(n=150, phi=0.74, mode="rate", rate=1.0,
                      contact={"kn": 1e4, "mu": 1.0},
                      repulsion={"F0": 1.0, "length": 0.05})
    small = make_sim(text, overrides=["run.skin=0.05"])
    for _ in range(5):
        small.step()
    pos = np.empty_like(small.pos)
    pos[small.gid] = small.pos
    rad = np.empty_like(small.radius)
    rad[small.gid] = small.radius
    out = []
    for skin in (0.05, 1.5):
        sim = make_sim(text, pos=pos, radii=rad, overrides=[f"run.skin={skin}"])
        sol = sim.solve()
        f = np.zeros((sim.n_total, 3))
        np.add.at(f, sim.gid_all, sol.f_ri)
        out.append((len(sim.pi), f))
    assert out[1][0] > 1.5 * out[0][0]            # the big skin lists many more pairs
    np.testing.assert_array_equal(out[0][1], out[1][1])
