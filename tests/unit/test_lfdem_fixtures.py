"""Differential tests against LF-DEM (ryseto/LF_DEM 00fa7cc), on fixtures LF-DEM produced
(tests/fixtures/lfdem/README.md): the same configuration, contact histories and Lees–Edwards
shift in both codes, then the shear rate, the particle velocities, every pair's forces and the
stresses of the solve, and, where LF-DEM's records are consecutive Euler steps, the positions,
histories and contact states after each of our steps of LF-DEM's length.

LF-DEM printed these with 17 digits (an output-only patch, README). Tolerances: the two codes
solve the same system with different direct solvers (CHOLMOD, MUMPS) and sum in different
orders, so they agree to round-off amplified by the condition of the resistance matrix
(~1/δ = 1e3 from the regularised lubrication and 4 kn τ = 40 of the dashpots): 1e-9 relative
on a single solve; over the 300 steps of a pair record the errors grow to 1e-13–1e-12 of the
values, well under the 1e-8 allowed.
"""
from __future__ import annotations

import math
import os

import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import scene
from hpc_lfdem.io import lfdem
from hpc_lfdem.simulation import Simulation

HERE = os.path.join(os.path.dirname(__file__), "..", "fixtures", "lfdem")
SCENE = """[particles]
N = {n}
phi = {phi!r}
radius_ratio = 1.4
small_area_fraction = {share!r}
[box]
aspect = {aspect!r}
[flow]
mode = "stress"
stress = 100.0
[run]
disp_max = 2e-3
""" + lfdem.model_tables(mu=1.0)   # the parameters of tests/fixtures/lfdem/*/params.txt


class Fixture:
    """One LF-DEM fixture: its par_, int_ and st_ records, and a Simulation started from any
    record."""

    def __init__(self, name: str):
        d = os.path.join(HERE, name)
        self.par = lfdem.read_output(os.path.join(d, "par.dat.gz"))
        self.int = lfdem.read_output(os.path.join(d, "int.dat.gz"))
        self.st = lfdem.read_output(os.path.join(d, "st.dat.gz"))
        conf = os.path.join(d, "conf.dat")
        if not os.path.exists(conf):          # a restart: the system of dense_N250
            conf = os.path.join(HERE, "dense_N250", "conf.dat")
        _, _, self.box = lfdem.read_conf(conf)

    def __len__(self):
        return len(self.par.frames)

    def meta(self, k: int) -> dict:
        return self.par.frames[k]["meta"]

    def contacts(self, k: int):
        """(i, j, state, ξ (M, 2), spring normal, spring tangential (M, 2), dashpot (M, 2),
        lubrication normal, lubrication tangential (M, 2), repulsion) of the pairs of record
        k, LF-DEM's lower label first, forces on it."""
        c = self.int.column
        xz = [0, 2]
        return dict(i=c(k, "particle 1").astype(int), j=c(k, "particle 2").astype(int),
                    state=c(k, "contact state").astype(int),
                    xi=c(k, "HP tangential spring stretch")[:, xz],
                    spring_n=c(k, "HP signed spring normal"),
                    spring_t=c(k, "HP spring tangential")[:, xz],
                    dashpot=c(k, "HP contact dashpot")[:, xz],
                    lub_n=c(k, "normal part of the lubrication"),
                    lub_t=c(k, "tangential part of the lubrication")[:, xz],
                    rep=c(k, "norm of the normal repulsive"))

    def simulation(self, k: int) -> Simulation:
        pos, rad, _ = lfdem.par_frame(self.par, k)
        lx, ly = self.box
        share = float(np.sum(rad[rad == 1.0] ** 2) / np.sum(rad**2))
        text = SCENE.format(n=len(rad), phi=math.pi * float(np.sum(rad**2)) / (lx * ly),
                            share=share, aspect=ly / lx)
        sim = Simulation(scene.load(text), MPI.COMM_SELF, initial=(pos, rad),
                         shift=self.meta(k)["shear disp"] % lx)
        assert sim.lx == pytest.approx(lx, rel=1e-14) and sim.ly == pytest.approx(ly, rel=1e-14)
        sim.strain = self.meta(k)["cumulated strain"]
        c = self.contacts(k)
        touching = c["state"] > 0
        sim.state[:] = 0
        lfdem.set_histories(sim, c["i"][touching], c["j"][touching], c["xi"][touching],
                            c["state"][touching])
        return sim


def _ours_by_label(sim, values):
    """Per-pair rows of `values` keyed by (lower gid, higher gid), with the sign of vector
    quantities flipped where the engine lists the pair the other way round."""
    gi, gj = sim.gid_all[sim.pi], sim.gid_all[sim.pj]
    own = sim.pi < sim.n
    out = {}
    for p in np.flatnonzero(own):
        a, b = int(gi[p]), int(gj[p])
        out[(min(a, b), max(a, b))] = (values[p], 1.0 if a < b else -1.0, p)
    return out


def check_record(fx: Fixture, k: int, sim: Simulation, rtol: float):
    """The solve at sim's state against LF-DEM's record k."""
    sol = sim.solve()
    meta = fx.meta(k)
    assert sol.shear_rate == pytest.approx(meta["shear rate"], rel=rtol)
    # velocities: non-affine parts (the affine part is the same function of the same y)
    pos, _, vel = lfdem.par_frame(fx.par, k)
    na = vel.copy()
    na[:, 0] -= meta["shear rate"] * pos[:, 1]
    na[:, 2] += 0.5 * meta["shear rate"]
    ours = sol.v[:sim.n][np.argsort(sim.gid)]
    scale = np.abs(na).max()
    np.testing.assert_allclose(ours, na, rtol=0, atol=rtol * scale)
    # pair forces (on the lower label)
    forces = _ours_by_label(sim, sim.pair_forces(sol))
    c = fx.contacts(k)
    fscale = max(np.abs(c["spring_n"]).max(), np.abs(c["lub_n"]).max(), 1.0)
    seen = 0
    for r in range(len(c["i"])):
        key = (int(c["i"][r]), int(c["j"][r]))
        if key not in forces:
            # LF-DEM keeps a pair out to 2.5 (a_i + a_j)/2 centre to centre; a pair beyond
            # our list's reach has no force in either code
            assert c["state"][r] == 0 and abs(c["lub_n"][r]) == 0.0, key
            continue
        f, sign, p = forces[key]
        seen += 1
        if c["state"][r] > 0:       # LF-DEM's contacts are ours (h < 0)
            assert f[8] < 0.0, (key, f[8])
            assert f[2] == pytest.approx(c["spring_n"][r], rel=rtol, abs=rtol * fscale)
            np.testing.assert_allclose(sign * f[3:5], c["spring_t"][r], rtol=0,
                                       atol=rtol * fscale)
            np.testing.assert_allclose(sign * f[5:7], c["dashpot"][r], rtol=0,
                                       atol=rtol * fscale)
        else:
            assert f[8] >= 0.0 or sim.params.contact == 0
            lub = sign * f[0:2]
            d = _unit(fx, k, key)
            assert -(lub @ d) == pytest.approx(c["lub_n"][r], rel=rtol, abs=rtol * fscale)
            t = lub - (lub @ d) * d
            np.testing.assert_allclose(t, c["lub_t"][r], rtol=0, atol=rtol * fscale)
        assert f[7] == pytest.approx(c["rep"][r], rel=rtol, abs=1e-12)
    assert seen > 0
    # stresses (xx, xy, yy = LF-DEM's zz): total, contact, repulsion, and hydro + dashpot
    rows = fx.st.frames[0]["data"]          # st_ rows come at the data interval: find ours
    row = rows[np.argmin(np.abs(rows[:, 1] - meta["cumulated strain"]))]
    assert row[1] == pytest.approx(meta["cumulated strain"], abs=1e-12)
    parts = {"total": 3, "contact": 9, "dashpot": 15, "hydro": 21, "repulsion": 27}
    def tensor(col):
        return np.array([row[col], row[col + 2], row[col + 5]])     # xx, xz, zz
    sscale = 100.0
    np.testing.assert_allclose(sol.stress_total, tensor(parts["total"]), atol=rtol * sscale)
    np.testing.assert_allclose(sol.stress_contact, tensor(parts["contact"]),
                               atol=rtol * sscale)
    np.testing.assert_allclose(sol.stress_repulsive, tensor(parts["repulsion"]),
                               atol=rtol * sscale)
    # LF-DEM books the stresslets of the velocities its dashpots' affine forcing drives as a
    # group of their own ("dashpot"); ours are in the hydrodynamic part
    np.testing.assert_allclose(sol.stress_hydro,
                               tensor(parts["hydro"]) + tensor(parts["dashpot"]),
                               atol=rtol * sscale)
    return sol


def _unit(fx: Fixture, k: int, key) -> np.ndarray:
    c = fx.int.column(k, "normal vector")
    i, j = fx.int.column(k, "particle 1").astype(int), fx.int.column(k, "particle 2")
    r = np.flatnonzero((i == key[0]) & (j.astype(int) == key[1]))[0]
    return c[r, [0, 2]]


@pytest.mark.parametrize("name", ["pair_small_large", "pair_small_small", "pair_large_large",
                                  "triplet"])
def test_consecutive_steps_follow_lfdem(name):
    """From record 0, our Euler steps of LF-DEM's lengths (Δγ/γ̇ of its records, which are
    consecutive steps) reproduce every record: shear rate, velocities, forces, stresses,
    the pairs' separations, tangential histories and contact states. A contact LF-DEM
    prints as non-sliding (2) may be ours sliding (3) when its spring is at the Coulomb
    limit: LF-DEM re-tests the limit at each output in a step of length 0, where the spring
    it has just clipped to the limit compares with the limit at round-off
    (docs/validation.md)."""
    fx = Fixture(name)
    sim = fx.simulation(0)
    for k in range(len(fx)):
        sol = check_record(fx, k, sim, rtol=1e-8)
        c = fx.contacts(k)
        mine = _ours_by_label(sim, np.column_stack([sim.xi, sim.state]))
        at_limit = np.abs(np.hypot(*c["spring_t"].T) - c["spring_n"]) <= 1e-9 * c["spring_n"]
        for r in np.flatnonzero(c["state"] > 0):
            v, sign, p = mine[(int(c["i"][r]), int(c["j"][r]))]
            np.testing.assert_allclose(sign * v[:2], c["xi"][r], rtol=0, atol=1e-12)
            if c["state"][r] == 3 or not at_limit[r]:
                assert v[2] == c["state"][r], (k, r)
            else:
                assert v[2] in (2, 3)
        if k + 1 < len(fx):
            dt = (fx.meta(k + 1)["cumulated strain"] - fx.meta(k)["cumulated strain"]) \
                / sol.shear_rate
            sim.step(dt=dt)


def test_dense_packing_solve_matches_lfdem():
    """N = 250 at φ = 0.78, the start of an LF-DEM run (251 contacts, zero histories): one
    solve."""
    fx = Fixture("dense_N250")
    check_record(fx, 0, fx.simulation(0), rtol=1e-9)


def test_dense_packing_with_histories_and_lfdems_missing_repulsion():
    """The same run at strain 0.3 (322 contacts with histories, 8 sliding, overlaps to
    1.4 %). LF-DEM's solve there left out one force it prints: its velocities balance, with
    our pair forces, every particle to 1e-10 except particles 180 and 184, which are off by
    exactly the repulsion between them (reduced gap 0.227, 0.7 e^(−h/λ) = 1.21e-3) that its
    int file lists and our solve applies. (A stale interaction in LF-DEM's list; we have not
    traced which of its updates skipped it.) Our solve, with that force, agrees with the
    record to 1e-4 (shear rate 8e-6, velocities 3.4e-5 of the largest), and the rest of the
    record to that precision."""
    fx = Fixture("dense_N250")
    sim = fx.simulation(1)
    meta = fx.meta(1)
    pos, _, vel = lfdem.par_frame(fx.par, 1)
    na = vel.copy()
    na[:, 0] -= meta["shear rate"] * pos[:, 1]
    na[:, 2] += 0.5 * meta["shear rate"]
    local = np.zeros((sim.n, 3))
    local[np.argsort(sim.gid)] = na          # LF-DEM's velocities in our particle order

    class LFDEM:        # the parts of a Solution that pair_forces reads
        xi, v, shear_rate = sim.xi, sim._all(local), meta["shear rate"]
    pf = sim.pair_forces(LFDEM)
    d = sim.pos_all[sim.pj] - sim.pos_all[sim.pi]
    d /= np.linalg.norm(d, axis=1)[:, None]
    on_i = pf[:, 0:2] + pf[:, 5:7] + pf[:, 3:5] - (pf[:, 2] + pf[:, 7])[:, None] * d
    net = np.zeros((len(sim.pos_all), 2))
    np.add.at(net, sim.pi, on_i)
    np.add.at(net, sim.pj, -on_i)
    from conftest import folded
    net = folded(sim, net) - sim.radius[:, None] * local[:, :2]        # plus Stokes drag
    bad = sim.gid[np.hypot(*net.T) > 1e-10]
    assert sorted(bad.tolist()) == [180, 184]
    p = [q for q in range(len(sim.pi))
         if {int(sim.gid_all[sim.pi[q]]), int(sim.gid_all[sim.pj[q]])} == {180, 184}][0]
    i180 = int(np.flatnonzero(sim.gid == 180)[0])
    sign = 1.0 if sim.gid_all[sim.pi[p]] == 180 else -1.0
    np.testing.assert_allclose(net[i180], -sign * pf[p, 7] * d[p], rtol=1e-9)   # push
    assert pf[p, 7] == pytest.approx(0.7 * np.exp(-pf[p, 8] / 0.05), rel=1e-12)
    check_record(fx, 1, sim, rtol=1e-4)


def test_dense_packing_steps_follow_lfdem():
    """The dense packing restarted at strain 0.5: two Euler steps of dt = 1e-4 (LF-DEM's
    consecutive records) give its positions, histories, states and solves."""
    fx = Fixture("dense_N250_steps")
    sim = fx.simulation(0)
    for k in range(len(fx)):
        check_record(fx, k, sim, rtol=1e-9)
        # positions, up to whole periods (the two codes wrap at different moments)
        pos, _, _ = lfdem.par_frame(fx.par, k)
        d = sim.pos[np.argsort(sim.gid)] - pos
        d -= np.round(d / np.array([sim.lx, sim.ly])) * np.array([sim.lx, sim.ly])
        assert np.abs(d).max() <= 1e-12
        if k + 1 < len(fx):
            sim.step(dt=1e-4)
