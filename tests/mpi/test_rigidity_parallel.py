"""Parallel game on 2 ranks gives the labels of the serial entry point (labels are canonical,
so 'up to renumbering' is equality), and the CLI under MPI writes the same file content."""
import argparse

import h5py
import numpy as np

from hpc_lfdem.rigidity import cli, parallel, rigid_clusters
from hpc_lfdem.rigidity.synthetic import packing_network, thinned_lattice, write_run_file


def networks():
    out = []
    for k, z in enumerate([2.8, 3.3, 3.6, 4.0, 5.0]):
        i, j, sl = packing_network(500, 0.79, z, 0.3, seed=20 + k)
        out.append((500, i, j, np.where(sl, 1, 2)))
    return out


def test_two_ranks_same_as_one(comm):
    assert comm.size >= 2
    nets = networks() if comm.rank == 0 else None
    got = parallel.analyse(nets, comm)
    if comm.rank != 0:
        assert got is None
        return
    for (n, i, j, bonds), r in zip(nets, got):
        ref = rigid_clusters(n, i, j, None, bonds=bonds)
        np.testing.assert_array_equal(r.label, ref.label)
        np.testing.assert_array_equal(r.sizes, ref.sizes)
        assert (r.n_independent, r.n_free_pebbles) == (ref.n_independent, ref.n_free_pebbles)


def test_cli_under_mpi(comm, tmp_path_factory):
    path = None
    if comm.rank == 0:
        path = str(tmp_path_factory.mktemp("mpi") / "run.h5")
        write_run_file(path, *thinned_lattice(8, 8, 5, 0.7, [2, 3], [0.7, 0.3], seed=3))
    path = comm.bcast(path, root=0)
    ap = argparse.ArgumentParser()
    cli.add_parser(ap.add_subparsers())
    assert cli.run(ap.parse_args(["rigidity", path, "--batch", "2"])) == 0
    comm.Barrier()
    if comm.rank == 0:
        with h5py.File(path, "r") as f:
            for k in range(5):
                s = f[f"snapshots/{k:06d}"]
                ref = rigid_clusters(64, s["contact_i"][()], s["contact_j"][()],
                                     s["contact_state"][()] == 3)
                np.testing.assert_array_equal(f[f"rigidity/{k:06d}/label"][()], ref.label)
            assert f["rigidity"].attrs["ranks"] == comm.size
