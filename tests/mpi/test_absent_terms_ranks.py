"""Blocks only for the pairs that can touch (a contact-only scene, explicit scheme) and no
tangential history without friction, across ranks: P ranks against the same run on one rank
(MPI.COMM_SELF, computed redundantly on every rank). Pairs straddling two ranks get blocks by
the same rule. All collective calls happen before the assertions."""
from pathlib import Path

import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import box, scene
from hpc_lfdem.parallel.reduce import gather_sorted
from hpc_lfdem.simulation import Simulation

SCENES = Path(__file__).resolve().parents[2] / "scenes"


@pytest.mark.parametrize("name", ["contact_only.toml", "frictionless.toml"])
def test_lean_scenes_match_one_rank(name):
    comm = MPI.COMM_WORLD
    sc = scene.load((SCENES / name).read_text(), ["particles.N=300", "box.aspect=4",
                                                    "run.disp_max=0.005"])
    ref, par = Simulation(sc, MPI.COMM_SELF), Simulation(sc, comm)
    blocks, straddling = [], 0
    for _ in range(2):
        blocks.append((len(ref.matrix), comm.allreduce(len(par.matrix))))
        straddling += comm.allreduce(int(np.sum(par.pj[par.matrix] >= par.n)))
        for _ in range(20):
            ref.step()
            par.step()
        ref.rebuild()                      # and the pattern of the moved configuration
        par.rebuild()
    widths = comm.allgather(par.xi.shape[1])
    rebuilds = (ref.rebuilds, par.rebuilds)
    gid, pos = comm.bcast(gather_sorted(comm, par.gid, par.pos), root=0)
    err = np.abs(box.displacement(ref.pos[np.argsort(ref.gid)], pos, ref.lx, ref.ly,
                                  ref.shift % ref.lx)).max()
    ref.solver.destroy()
    par.solver.destroy()
    assert all(a == b > 0 for a, b in blocks)
    assert straddling > 0                  # with ghosts (images, other ranks' particles)
    if name == "frictionless.toml":
        assert widths == [0] * comm.size and ref.xi.shape[1] == 0
    else:
        assert len(ref.matrix) < len(ref.pi)    # the repelling pairs beyond the skin have none
    assert rebuilds[0] == rebuilds[1]
    assert err < 1e-9
