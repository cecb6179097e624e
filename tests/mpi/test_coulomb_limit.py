"""The Coulomb correction inside a step (friction.py, contact.coulomb_limit = "step") across
ranks: a dense stress-controlled start-up, where contacts over the limit are made sliding in
most steps, some of them between particles on different ranks, on P ranks against the same run
on one rank (MPI.COMM_SELF, computed redundantly on every rank). All collective calls happen
before the assertions."""
import numpy as np
from mpi4py import MPI

from hpc_lfdem import box, scene
from hpc_lfdem.parallel.reduce import gather_sorted
from hpc_lfdem.simulation import Simulation


def test_limited_contacts_match_one_rank():
    comm = MPI.COMM_WORLD
    sc = scene.load(None, ["particles.N=300", "particles.phi=0.78", "flow.stress=10.0",
                           "contact.mu=0.5", 'contact.coulomb_limit="step"',
                           'run.scheme="implicit"'])
    ref, par = Simulation(sc, MPI.COMM_SELF), Simulation(sc, comm)
    limited, straddling, rates = [0, 0], 0, []
    for _ in range(80):
        sr, sp = ref.step(), par.step()
        limited[0] += len(sr.limited)
        limited[1] += comm.allreduce(len(sp.limited))
        mine = set(par.gid.tolist())
        ghosts = [p for p in sp.limited if par.pj[p] >= par.n]
        straddling += comm.allreduce(sum(par.gid_all[par.pj[p]] not in mine for p in ghosts))
        rates.append((sr.shear_rate, sp.shear_rate))
    gid, pos = comm.bcast(gather_sorted(comm, par.gid, par.pos), root=0)
    err = np.abs(box.displacement(ref.pos[np.argsort(ref.gid)], pos, ref.lx, ref.ly,
                                  ref.shift % ref.lx)).max()
    ref.solver.destroy()
    par.solver.destroy()
    assert limited[0] == limited[1] and limited[0] > 50
    if comm.size > 1:
        assert straddling > 0           # corrections spanning two ranks were exercised
    assert err < 1e-9
    r = np.array(rates)
    assert np.abs(r[:, 0] - r[:, 1]).max() <= 1e-9 * np.abs(r[:, 0]).max()
