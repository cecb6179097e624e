"""Domain decomposition is invisible to the physics: a run on P ranks (the communicator of the
test job, 2 in CI) against the same run on one rank (MPI.COMM_SELF, computed redundantly on
every rank), step by step.

The scene is tall (box.aspect = 10, so the Lees–Edwards shift passes Lx at strain 0.1) and
rate-controlled, so 220 steps cross the shift wrap; particles migrate across every slab
boundary, including the periodic one at y = 0 / Ly. Every collective call happens in the
module fixtures; the tests only compare arrays that every rank holds, so a failing assertion
can never leave ranks waiting for each other.

Tolerances (1e-9): the 1- and P-rank runs differ only in the order MUMPS sums (different
factorisations), amplified by the resistance matrix's conditioning (gaps down to δ = 1e-3) and
then by the dynamics. Measured worst over 220 steps on 2 ranks: positions 3.4e-11 (in units of
a), stress 4.4e-12 (relative to the largest component), velocities 1.3e-11 norm-wise. The
velocity check is norm-wise (||Δv|| / ||v|| per step) because single components can be
amplified locally: an earlier version reached ~9e-10 in one component during a few steps where
one particle's Ω_z flipped sign and grew step after step (not seen since the repulsion was cut
at 10 λ; which change removed it is not established). Integers (pairs, contacts, sliding
contacts, rebuilds) must agree exactly.
"""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import box, scene
from hpc_lfdem.packing import random_packing
from hpc_lfdem.parallel.reduce import gather_sorted
from hpc_lfdem.simulation import Simulation

SCENE = ["particles.N=300", "particles.phi=0.7", "box.aspect=10", 'flow.mode="rate"',
         "run.disp_max=0.005"]
STEPS = 220
TOL = 1e-9


# ------------------------------------------------------------------ collective helpers
def allgather_sorted(comm, keys, *arrays):
    """gather_sorted, then broadcast, so every rank holds the global arrays."""
    return comm.bcast(gather_sorted(comm, keys, *arrays), root=0)


def particles(sim):
    """(gid, wrapped positions, non-affine velocities, owner rank, raw y) in gid order."""
    pos, _ = box.wrap(sim.pos, sim.lx, sim.ly, sim.shift % sim.lx)
    owner = np.full(sim.n, sim.comm.rank, dtype=np.int64)
    g, p, v, o, y = allgather_sorted(sim.comm, sim.gid, pos, sim.vel, owner, sim.pos[:, 1])
    return {"gid": g, "pos": p, "vel": v, "owner": o, "y": y}


def histories(sim):
    """Contact histories (state > 0) as (keys (k, 2) sorted, ξ (k, 2), state (k,))."""
    keep = sim.state > 0
    keys = np.stack([sim.gid_all[sim.pi[keep]], sim.gid_all[sim.pj[keep]]], 1)
    k, xi, st = allgather_sorted(sim.comm, keys.reshape(-1, 2), sim.xi[keep], sim.state[keep])
    return {"key": k, "xi": xi, "state": st}


def global_counts(sim):
    """Pairs in the list, contacts (h < 0), sliding contacts, summed over ranks."""
    keys, state, _, _ = sim.contacts()
    local = np.array([len(sim.pi), len(keys), int(np.sum(state == 3))], dtype=np.int64)
    return sim.comm.allreduce(local)


def record(sim, sol):
    out = particles(sim)
    out["hist"] = histories(sim)
    out["counts"] = global_counts(sim)
    out["stress"] = np.stack([sol.stress_total, sol.stress_hydro, sol.stress_contact,
                              sol.stress_repulsive])
    out["strain"], out["shift"], out["rebuilds"] = sim.strain, sim.shift, sim.rebuilds
    return out


def watch_rebuilds(sim):
    """Wrap sim.rebuild to record the particles and histories just before and after each
    rebuild (migration). Returns the list the events are appended to."""
    events = []
    inner = sim.rebuild

    def rebuild():
        before = particles(sim)
        before["hist"] = histories(sim)
        inner()
        after = particles(sim)
        after["hist"] = histories(sim)
        events.append((before, after, sim.domain.cuts.copy()))

    sim.rebuild = rebuild
    return events


def crossing_packing(sc, size, steps, margin=0.02):
    """The scene's random packing translated along y so that particles cross every slab
    boundary of `size` ranks during `steps` steps. A translation along y is a symmetry of the
    sheared periodic box (it adds a uniform x velocity), so a 1-rank pilot run from the
    untranslated packing gives each particle's extreme y excursions; the translation chosen
    maximises the smallest number of particles that get `margin` past a boundary, over the
    periodic boundary y = 0 and the equal-count cuts (where the first rebuild puts them)."""
    p = sc.particles
    lx, ly = sc.box_lengths()
    pos, rad = random_packing(p.N, p.radius_ratio, p.small_area_fraction, lx, ly, p.seed)
    pilot = Simulation(sc, MPI.COMM_SELF, initial=(pos, rad))
    y_prev = pos[:, 1].copy()
    dy = np.zeros(p.N)
    lo, hi = np.zeros(p.N), np.zeros(p.N)
    for _ in range(steps):
        pilot.step()
        y = np.empty(p.N)
        y[pilot.gid] = pilot.pos[:, 1]
        d = y - y_prev
        dy += d - np.rint(d / ly) * ly
        lo, hi, y_prev = np.minimum(lo, dy), np.maximum(hi, dy), y
    pilot.solver.destroy()
    best, best_t = -1, 0.0
    for t in np.linspace(0.0, ly, 997, endpoint=False):
        y0 = (pos[:, 1] - t) % ly
        score = int(np.sum((y0 + lo < -margin) | (y0 + hi > ly + margin)))
        ys = np.sort(y0)
        for k in range(1, size):
            c = ys[(k * p.N) // size]
            up = (y0 < c) & (y0 + hi > c + margin)
            down = (y0 >= c) & (y0 + lo < c - margin)
            score = min(score, int(np.sum(up | down)))
        if score > best:
            best, best_t = score, t
    pos = pos.copy()
    pos[:, 1] = (pos[:, 1] - best_t) % ly
    return pos, rad


def run_pair(overrides, steps, comm):
    sc = scene.load(None, overrides)
    initial = crossing_packing(sc, comm.size, steps)
    ref = Simulation(sc, MPI.COMM_SELF, initial=initial)
    par = Simulation(sc, comm, initial=initial)
    events = watch_rebuilds(par)
    start = (record(ref, ref.solve()), record(par, par.solve()))
    trace = []
    for _ in range(steps):
        sr, sp = ref.step(), par.step()
        trace.append((record(ref, sr), record(par, sp)))
    lengths = (ref.lx, ref.ly)
    ref.solver.destroy()
    par.solver.destroy()
    return {"start": start, "trace": trace, "events": events, "box": lengths, "size": comm.size}


def pos_error(a, b, lx, ly, shift):
    return float(np.abs(box.displacement(a, b, lx, ly, shift)).max())


def rel(a, b):
    """Largest difference relative to the largest value."""
    return float(np.abs(a - b).max() / max(np.abs(a).max(), 1e-300))


def rel2(a, b):
    """Norm-wise relative difference ||a - b|| / ||a||."""
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(a), 1e-300))


def crossings(events, size, ly):
    """Migrations per slab boundary: boundary k (1..size-1) between ranks k-1 and k, and the
    periodic boundary 'wrap' between rank size-1 and rank 0 (the particle's y was wrapped)."""
    count = {k: 0 for k in range(1, size)}
    count["wrap"] = 0
    count["histories"] = 0          # contact histories that travelled with a migrant
    for before, after, _ in events:
        ob, oa = before["owner"], after["owner"]
        wrapped = (before["y"] < 0) | (before["y"] >= ly)
        moved = ob != oa
        lo, hi = np.minimum(ob, oa), np.maximum(ob, oa)
        for k in range(1, size):
            count[k] += int(np.sum(moved & ~wrapped & (lo == k - 1) & (hi == k)))
        count["wrap"] += int(np.sum(moved & wrapped & (lo == 0) & (hi == size - 1)))
        count["histories"] += int(np.sum(moved[before["hist"]["key"][:, 0]]))
    return count


# ------------------------------------------------------------------ checks, shared with the
# extended (3- and 4-rank) tests below
def check_trajectory(run):
    lx, ly = run["box"]
    worst = {"pos": 0.0, "vel": 0.0, "stress": 0.0}
    for r, p in [run["start"]] + run["trace"]:
        np.testing.assert_array_equal(r["gid"], p["gid"])
        assert r["rebuilds"] == p["rebuilds"]
        assert abs(r["strain"] - p["strain"]) <= TOL * abs(r["strain"]) + 1e-300
        worst["pos"] = max(worst["pos"], pos_error(r["pos"], p["pos"], lx, ly, r["shift"] % lx))
        worst["vel"] = max(worst["vel"], rel2(r["vel"], p["vel"]))
        worst["stress"] = max(worst["stress"], rel(r["stress"], p["stress"]))
    print("worst differences:", worst)
    assert worst["pos"] <= TOL, worst          # lengths in units of the small radius
    assert worst["vel"] <= TOL, worst
    assert worst["stress"] <= TOL, worst


def check_histories(run):
    for r, p in [run["start"]] + run["trace"]:
        hr, hp = r["hist"], p["hist"]
        np.testing.assert_array_equal(hr["key"], hp["key"])
        np.testing.assert_array_equal(hr["state"], hp["state"])
        if len(hr["xi"]):
            # ξ is a tangential displacement: absolute, in units of a, like positions
            assert float(np.abs(hr["xi"] - hp["xi"]).max()) <= TOL


def check_migration(run):
    n = len(run["start"][0]["gid"])
    assert len(run["events"]) >= 5
    for before, after, cuts in run["events"]:
        np.testing.assert_array_equal(after["gid"], np.arange(n))   # each gid exactly once
        assert np.all(np.diff(cuts) > 0)
        hb, ha = before["hist"], after["hist"]
        np.testing.assert_array_equal(hb["key"], ha["key"])          # no history lost or made
        np.testing.assert_array_equal(hb["xi"], ha["xi"])            # moved bit for bit
        np.testing.assert_array_equal(hb["state"], ha["state"])
        # each particle is now on the rank whose slab holds it
        own = np.clip(np.searchsorted(cuts, after["pos"][:, 1], side="right") - 1,
                      0, len(cuts) - 2)
        np.testing.assert_array_equal(own, after["owner"])
    moved = crossings(run["events"], run["size"], run["box"][1])
    print("migrations per boundary:", moved)
    travelled = moved.pop("histories")
    assert all(v >= 1 for v in moved.values()), moved   # every boundary, the periodic one too
    assert travelled >= 1, "no contact history travelled with a migrating particle"


def check_wrap(run):
    lx = run["box"][0]
    shifts = [p["shift"] for _, p in run["trace"]]
    strains = [p["strain"] for _, p in run["trace"]]
    assert strains[-1] * run["box"][1] > lx * 1.05, "run too short to pass the shift wrap"
    assert any(b < a for a, b in zip(shifts, shifts[1:])), "shift never wrapped"


def check_counts(run):
    r, p = run["start"]
    # the same configuration: stresses to round-off, integers exactly
    assert rel(r["stress"], p["stress"]) <= 1e-12
    for r, p in [run["start"]] + run["trace"]:
        np.testing.assert_array_equal(r["counts"], p["counts"])
    assert run["trace"][-1][0]["counts"][1] > 50     # a contact network, not a dilute gas


# ------------------------------------------------------------------ two-rank suite
@pytest.fixture(scope="module")
def run2():
    comm = MPI.COMM_WORLD
    assert comm.size >= 2, "run under mpirun -n 2"
    return run_pair(SCENE, STEPS, comm)


def test_trajectory_matches_one_rank(run2):
    check_trajectory(run2)


def test_run_passes_shift_wrap(run2):
    check_wrap(run2)


def test_migration_keeps_particles_and_histories(run2):
    check_migration(run2)


def test_contact_histories_match_one_rank(run2):
    check_histories(run2)


def test_global_sums_match_one_rank(run2):
    check_counts(run2)


# ------------------------------------------------------------------ 3 and 4 ranks
@pytest.fixture(scope="module")
def run_ext():
    comm = MPI.COMM_WORLD
    if comm.size < 3:
        pytest.skip("extended decomposition tests need 3 or more ranks")
    return run_pair(SCENE + ["particles.N=600"], 300, comm)


@pytest.mark.mpi_extended
def test_extended_trajectory(run_ext):
    check_trajectory(run_ext)
    check_wrap(run_ext)


@pytest.mark.mpi_extended
def test_extended_migration_and_histories(run_ext):
    check_migration(run_ext)
    check_histories(run_ext)
    check_counts(run_ext)
