"""Shared helpers for the physics tests: small scenes written as TOML text, and simulations
with explicit positions on one rank (MPI.COMM_SELF)."""
from __future__ import annotations

import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import scene as scene_mod


def scene_text(n=2, phi=0.002, ratio=1.4, small_share=0.5, mode="rate", rate=1e-3,
               stress=1.0, lubrication="tangential", delta=1e-3, contact=None,
               repulsion=None, extra=""):
    """Scene TOML. `contact`/`repulsion`: None leaves the block out (term switched off), a
    dict gives its keys. lubrication=None leaves [lubrication] out."""
    lines = ["[particles]", f"N = {n}", f"phi = {phi!r}", f"radius_ratio = {ratio!r}",
             f"small_area_fraction = {small_share!r}", "[flow]", f'mode = "{mode}"',
             f"shear_rate = {rate!r}", f"stress = {stress!r}"]
    if lubrication is not None:
        lines += ["[lubrication]", f'model = "{lubrication}"', f"delta = {delta!r}"]
    for name, blk in (("contact", contact), ("repulsion", repulsion)):
        if blk is not None:
            lines.append(f"[{name}]")
            lines += [f"{k} = {v!r}" for k, v in blk.items()]
    return "\n".join(lines) + "\n" + extra


def make_sim(text, pos=None, radii=None, overrides=None):
    from hpc_lfdem.simulation import Simulation
    sc = scene_mod.load(text, overrides)
    initial = None if pos is None else (np.asarray(pos, float), np.asarray(radii, float))
    return Simulation(sc, MPI.COMM_SELF, initial=initial)


def pair_positions(sc_text, a0, a1, h, direction):
    """Two spheres in the middle of the box, centre distance a0 + a1 + h along `direction`."""
    sc = scene_mod.load(sc_text)
    lx, ly = sc.box_lengths()
    d = np.asarray(direction, float)
    d /= np.linalg.norm(d)
    c = np.array([0.5 * lx, 0.5 * ly])
    pos = np.array([c - 0.5 * (a0 + a1 + h) * d, c + 0.5 * (a0 + a1 + h) * d])
    return pos, np.array([a0, a1]), d


def folded(sim, f):
    """Per-particle forces of the owned rows with ghost rows added to their owners (one rank:
    the owner of a ghost is the owned particle with the same gid)."""
    out = np.array(f[:sim.n], copy=True)
    index = {g: k for k, g in enumerate(sim.gid)}
    owners = np.array([index[g] for g in sim.gid_all[sim.n:]], dtype=np.int64)
    if len(owners):
        np.add.at(out, owners, f[sim.n:])
    return out


@pytest.fixture
def comm_self():
    return MPI.COMM_SELF


def dense_matrix(A):
    """Dense numpy copy of a PETSc matrix. Note: A.convert('dense') with no target converts A
    itself in place (petsc4py semantics), which would break the engine's next fill."""
    from petsc4py import PETSc
    out = PETSc.Mat()
    A.convert("dense", out)
    arr = out.getDenseArray().copy()
    out.destroy()
    return arr
