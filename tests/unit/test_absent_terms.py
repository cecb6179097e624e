"""Terms a scene leaves out cost nothing (issue "Accuracy"): no matrix blocks for pairs that
cannot have a matrix term before the next rebuild (a lubrication-free scene's repelling
pairs, under the explicit scheme), no tangential history without friction, no solve and no
pair stress for a velocity part whose terms are absent; and leaving the work out changes the
results by round-off at most."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from conftest import folded, make_sim
from hpc_lfdem import assembly, scene
from hpc_lfdem.io import checkpoint
from hpc_lfdem.simulation import Simulation

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def example(name, n=200, extra=(), steps=0):
    """The example scene `name` with N = n on one rank, after `steps` steps."""
    sim = Simulation(scene.load((SCENES / name).read_text(), [f"particles.N={n}", *extra]),
                     MPI.COMM_SELF)
    for _ in range(steps):
        sim.step()
    return sim


def pair_blocks(sim):
    """Off-diagonal blocks of the pattern: two per pair with blocks (one rank, the box wide
    enough that no pair meets two images of one particle)."""
    return sim.solver.pattern.n_blocks - sim.n


def test_contact_only_scene_has_blocks_only_for_pairs_that_can_touch():
    sim = example("contact_only.toml")
    skin = sim.scene.run.skin
    for _ in range(3):
        near = sim.gaps() < skin             # at the rebuild: the pairs that can touch
        assert 0 < near.sum() < len(sim.pi)  # the list also holds repelling pairs beyond
        assert np.array_equal(sim.matrix, np.flatnonzero(near))
        assert pair_blocks(sim) == 2 * near.sum()
        # what the matrix holds: nine entries per block of the upper triangle (SBAIJ)
        assert sim.solver.A.getInfo()["nz_used"] == 9 * (sim.n + near.sum())
        for _ in range(10):
            sim.step()
        assert int(np.sum(sim.gaps() < 0)) <= len(sim.matrix)
        sim.rebuild()                        # the pattern of the moved configuration


@pytest.mark.parametrize("name, extra", [("paper_N500.toml", ()),
                                         ("frictionless.toml", ()),
                                         ("contact_only.toml", ("run.scheme='implicit'",))])
def test_scenes_with_matrix_terms_at_range_keep_every_pair(name, extra):
    """Lubrication acts out to the list's reach, and so does the implicit repulsion damper."""
    sim = example(name, extra=extra)
    assert pair_blocks(sim) == 2 * len(sim.pi)


def test_repulsion_only_explicit_scene_is_diagonal():
    sim = make_sim("[particles]\nN = 200\nphi = 0.7\n[repulsion]\nlength = 0.05\n")
    assert len(sim.pi) > 0 and sim.solver.pattern.n_blocks == sim.n


class EveryPair(Simulation):
    """Blocks for every listed pair, zero ones included (as before)."""

    def matrix_pairs(self):
        return np.ones(len(self.pi), bool)


def test_leaving_out_zero_blocks_changes_the_solve_by_round_off():
    """The same contact-only state solved with the matrix of every listed pair and with
    blocks for the pairs that can touch only."""
    lean = example("contact_only.toml", n=300, steps=10)
    full = EveryPair(lean.scene, MPI.COMM_SELF, restore=_state(lean))
    assert full.solver.pattern.n_blocks > lean.solver.pattern.n_blocks
    a, b = lean.solve(), full.solve()
    scale = np.abs(a.v).max()
    assert scale > 0
    assert np.abs(_by_gid(lean, a.v) - _by_gid(full, b.v)).max() <= 1e-12 * scale
    np.testing.assert_allclose(a.stress_total, b.stress_total, rtol=1e-12)


def _state(sim):
    """checkpoint_state on one rank in the form a restore takes (rows sorted by gid)."""
    st = sim.checkpoint_state()
    o = np.argsort(st["gid"])
    st["gid"] = st["gid"][o]
    st["particles"] = {k: v[o] for k, v in st["particles"].items()}
    key = st["pair_key"]
    o = np.lexsort(key.T[::-1])
    st["pair_key"] = key[o]
    st["pairs"] = {k: v[o] for k, v in st["pairs"].items()}
    return st


def _by_gid(sim, v):
    return v[:sim.n][np.argsort(sim.gid)]


def _continues_alike(sim, again, steps):
    """`again` (restored from sim's state) and sim take `steps` steps to the same positions,
    bit for bit."""
    for _ in range(steps):
        sim.step()
        again.step()
    assert np.array_equal(_by_gid(sim, sim.pos), _by_gid(again, again.pos))


def test_a_contact_without_a_block_is_an_error():
    """Should the skin criterion fail, a contact outside the matrix pattern stops the solve
    instead of losing its dashpot."""
    sim = example("contact_only.toml")
    far = np.flatnonzero(sim.slots[:, 0] < 0)
    assert len(far)
    p = far[0]
    i, j = sim.pi[p], sim.pj[p]
    assert j < sim.n                          # an owned pair, not one with an image
    d = sim.pos[j] - sim.pos[i]
    r = sim.radius[i] + sim.radius[j]
    sim.pos[j] = sim.pos[i] + 0.99 * r * d / np.linalg.norm(d)
    sim.pos_all = sim._positions_all(sim.pos)
    with pytest.raises(RuntimeError, match="without a matrix block"):
        sim.solve()


def test_frictionless_scene_keeps_no_tangential_history(tmp_path):
    sim = example("frictionless.toml", n=150, extra=("run.disp_max=0.01",))
    for _ in range(15):
        sol = sim.step()
    assert sim.rebuilds >= 2 and np.any(sim.state == 1)    # contacts, across rebuilds
    assert sim.xi.shape == (len(sim.pi), 0) and sol.xi.nbytes == 0
    assert np.all(sim.slip_last == 0) and sim.slip == 0.0
    keys, state, fn, ft = sim.contacts()
    assert len(keys) and np.all(ft == 0) and np.all(fn > 0)
    # a checkpoint and its restore carry the (absent) history and continue bit for bit
    path = str(tmp_path / "run.h5")
    checkpoint.write(path, sim, {}, fsync=False)
    st = checkpoint.read_file(checkpoint.paths(path)[0])
    assert st["pairs"]["xi"].shape == (len(sim.pi), 0)
    _continues_alike(sim, Simulation(sim.scene, MPI.COMM_SELF, restore=st), 5)


def test_frictionless_scene_restores_an_older_checkpoint_with_zero_histories():
    sim = example("frictionless.toml", n=150, steps=5)
    st = _state(sim)
    st["pairs"]["xi"] = np.zeros((len(st["pair_key"]), 2))    # as written before
    again = Simulation(sim.scene, MPI.COMM_SELF, restore=st)
    assert again.xi.shape[1] == 0
    _continues_alike(sim, again, 1)


def test_friction_keeps_its_history():
    sim = example("paper_N500.toml", n=150, steps=5)
    assert sim.xi.shape == (len(sim.pi), 2) and np.any(sim.xi[sim.state >= 2])


@pytest.mark.parametrize("text, columns, stresses", [
    ("[lubrication]\nmodel = 'normal'\n", [0], [0]),
    ("[lubrication]\nmodel = 'normal'\n[contact]\nkn = 1e4\n", [0, 1], [0, 1]),
    ("[contact]\nkn = 1e4\n[repulsion]\nlength = 0.05\n", [0, 1, 2], [0, 1, 2]),
    ("[repulsion]\nlength = 0.05\n", [2], [2]),
    ("[repulsion]\nlength = 0.05\n[run]\nscheme = 'implicit'\n", [0, 2], [0, 2]),
])
def test_only_the_parts_a_scene_has_are_solved_and_stressed(monkeypatch, text, columns,
                                                            stresses):
    sim = make_sim("[particles]\nN = 120\nphi = 0.75\n" + text)
    solved, stressed = [], []
    solve_columns = sim.solver.solve_columns

    def spy_solve(f, rows, g):
        solved.append(f.shape[2])
        return solve_columns(f, rows, g)

    pair_stress = assembly.pair_stress

    def spy_stress(*args):
        stressed.append(args[-2])            # `forces`: 0, 1, 2 for the three parts
        return pair_stress(*args)

    monkeypatch.setattr(sim.solver, "solve_columns", spy_solve)
    monkeypatch.setattr(assembly, "pair_stress", spy_stress)
    sim.solve(dt=1e-3)
    assert solved == [len(columns)] and stressed == stresses


def test_implicit_repulsion_without_contacts_balances_its_affine_forcing():
    """The implicit repulsion damper acts on the affine motion too: its rate-proportional
    part is solved (it was left out when the scene had no lubrication and no contacts)."""
    sim = make_sim("[particles]\nN = 120\nphi = 0.75\n[repulsion]\nlength = 0.05\n"
                   "[run]\nscheme = 'implicit'\n")
    sol = sim.solve(dt=1e-2)
    b = folded(sim, sol.f_rp)
    assert np.abs(b).max() > 0
    res = sim.solver.mult(sol.v_rp[:sim.n]) - b
    assert np.abs(res).max() <= 1e-10 * np.abs(b).max()
