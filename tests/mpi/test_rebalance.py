"""Rebalancing: an uneven slab cut set by hand shows up as Simulation.imbalance after the
rebuild that applies it; the next rebuild moves the cuts back to equal counts; neither changes
the physics (same velocities and stresses as before, and as the 1-rank run afterwards).

All collective calls happen in the fixture; the tests compare arrays every rank holds."""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import scene
from hpc_lfdem.simulation import Simulation
from test_decomposition import allgather_sorted, histories, rel, rel2

SCENE = ["particles.N=300", "box.aspect=4", 'flow.mode="rate"']
TOL = 1e-9


def solved(sim):
    """Non-affine velocities by gid and the stress parts of a fresh solve, on every rank."""
    sol = sim.solve()
    _, v = allgather_sorted(sim.comm, sim.gid, sol.v[:sim.n])
    stress = np.stack([sol.stress_total, sol.stress_hydro, sol.stress_contact,
                       sol.stress_repulsive])
    return {"vel": v, "stress": stress}


def layout(sim):
    return {"cuts": sim.domain.cuts.copy(), "counts": np.array(sim.comm.allgather(sim.n)),
            "imbalance": sim.imbalance, "hist": histories(sim)}


@pytest.fixture(scope="module")
def story():
    comm = MPI.COMM_WORLD
    assert comm.size >= 2, "run under mpirun -n 2"
    sc = scene.load(None, SCENE)
    ref = Simulation(sc, MPI.COMM_SELF)
    sim = Simulation(sc, comm)
    for _ in range(10):                          # some contact histories to carry around
        ref.step()
        sim.step()
    out = {"size": comm.size, "ly": sim.ly, "reach": sim.reach}
    out["balanced"] = (layout(sim), solved(sim))
    # uneven: slab k ends at Ly (k/P)^2, the first rank's slab is thin (>= reach)
    k = np.arange(comm.size + 1)
    cuts = sim.ly * (k / comm.size) ** 2
    cuts[1] = max(cuts[1], 1.5 * sim.reach)
    out["forced_cuts"] = cuts.copy()
    sim.domain.cuts = cuts
    sim.rebuild()
    out["uneven"] = (layout(sim), solved(sim))
    sim.rebuild()
    out["rebalanced"] = (layout(sim), solved(sim))
    trace = []
    for _ in range(30):                          # then the physics goes on as on one rank
        sr, sp = ref.step(), sim.step()
        _, vr = allgather_sorted(MPI.COMM_SELF, ref.gid, ref.vel)
        _, vp = allgather_sorted(comm, sim.gid, sim.vel)
        trace.append((vr, vp, sr.stress_total, sp.stress_total))
    out["trace"] = trace
    ref.solver.destroy()
    sim.solver.destroy()
    return out


def test_forced_cut_is_applied_and_reported(story):
    lay, _ = story["uneven"]
    np.testing.assert_array_equal(lay["cuts"], story["forced_cuts"])
    counts = lay["counts"]
    assert counts.sum() == 300
    assert lay["imbalance"] == pytest.approx(counts.max() / counts.mean())
    assert lay["imbalance"] > 1.3, counts
    assert story["balanced"][0]["imbalance"] <= 1.05


def test_next_rebuild_moves_cuts_to_balance(story):
    lay, _ = story["rebalanced"]
    counts = lay["counts"]
    assert counts.max() - counts.min() <= 1, counts
    assert lay["imbalance"] <= 1.0 + 1.0 / counts.mean() + 1e-12
    assert not np.allclose(lay["cuts"], story["forced_cuts"])
    assert np.all(np.diff(lay["cuts"]) >= story["reach"] - 1e-12)
    assert lay["cuts"][0] == 0.0 and lay["cuts"][-1] == story["ly"]


def test_rebalancing_keeps_histories(story):
    h0 = story["balanced"][0]["hist"]
    for name in ("uneven", "rebalanced"):
        h = story[name][0]["hist"]
        assert len(h0["key"]) > 0
        np.testing.assert_array_equal(h["key"], h0["key"])
        np.testing.assert_array_equal(h["xi"], h0["xi"])
        np.testing.assert_array_equal(h["state"], h0["state"])


def test_rebalancing_keeps_physics(story):
    _, s0 = story["balanced"]
    for name in ("uneven", "rebalanced"):
        _, s = story[name]
        # same configuration, another factorisation: round-off times the conditioning
        assert rel(s0["stress"], s["stress"]) <= 1e-10, name
        assert rel2(s0["vel"], s["vel"]) <= TOL, name
    for vr, vp, sr, sp in story["trace"]:
        assert rel2(vr, vp) <= TOL
        assert rel(sr, sp) <= TOL


def test_distributed_quantiles_match_the_gathered_sort():
    """SlabDomain._quantiles (bisection with Allreduce) gives cuts with exactly the target
    counts below them, as a sort of all ranks' values would, also with very uneven ranks
    (one holding nothing)."""
    from hpc_lfdem.parallel.halo import SlabDomain
    comm = MPI.COMM_WORLD
    dom = SlabDomain(comm, 50.0, 100.0, 3.0)
    rng = np.random.default_rng(7 + comm.rank)
    n_local = 0 if comm.rank == comm.size - 1 else 50 + 900 * comm.rank
    y = np.sort(rng.uniform(0.0, 100.0, n_local) ** 2 / 100.0)   # crowded near y = 0
    total = comm.allreduce(n_local)
    targets = (np.arange(1, 8) * total) // 8
    cuts = dom._quantiles(y, targets)
    every = np.sort(np.concatenate(comm.allgather(y)))
    np.testing.assert_array_equal(np.searchsorted(every, cuts, side="left"), targets)
    assert np.all((cuts > 0) & (cuts < 100.0))
    assert all(np.array_equal(c, cuts) for c in comm.allgather(cuts))   # same on every rank
