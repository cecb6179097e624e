"""Bad input on two ranks: every rank returns 2 before any work (no rank left waiting in a
collective), rank 0 prints one line, and no run file is left behind."""
from __future__ import annotations

import os

import numpy as np
import pytest
from mpi4py import MPI

from hpc_lfdem import cli

SMALL = ["--quiet", "--set", "particles.N=100", "--set", "particles.phi=0.74"]


def tmpdir(factory):
    comm = MPI.COMM_WORLD
    return comm.bcast(str(factory.mktemp("bad")) if comm.rank == 0 else None, root=0)


def coincident_npz(d):
    from hpc_lfdem import scene as scene_mod
    from hpc_lfdem.packing import random_packing
    path = os.path.join(d, "init.npz")
    if MPI.COMM_WORLD.rank == 0:
        sc = scene_mod.load(None, ["particles.N=100", "particles.phi=0.74"])
        p = sc.particles
        P, R = random_packing(p.N, p.radius_ratio, p.small_area_fraction, *sc.box_lengths(),
                              p.seed)
        P = np.array(P)
        P[5] = P[4]
        np.savez(path, position=P, radius=np.array(R))
    MPI.COMM_WORLD.Barrier()
    return path


@pytest.mark.parametrize("case", ["output", "solver", "init", "resume", "utf8"])
def test_bad_input_exits_2_on_every_rank(tmp_path_factory, capsys, case):
    d = tmpdir(tmp_path_factory)
    out = os.path.join(d, "sub", "x.h5")
    args = ["run", "-o", out, *SMALL]
    if case == "output":
        if MPI.COMM_WORLD.rank == 0:
            open(os.path.join(d, "afile"), "w").close()
        MPI.COMM_WORLD.Barrier()
        args[2] = os.path.join(d, "afile", "x.h5")
    elif case == "solver":
        args += ["--set", 'solver.options="-ksp_type nonsense"']
    elif case == "init":
        args += ["--set", f'particles.init_file="{coincident_npz(d)}"']
    elif case == "resume":                   # (the slab-thickness check needs 3+ ranks)
        args = ["run", "--resume", out, "--quiet"]
    elif case == "utf8":
        p = os.path.join(d, "bad.toml")
        if MPI.COMM_WORLD.rank == 0:
            with open(p, "wb") as fh:
                fh.write(b"[run]\nstrain = 1 # \xff\n")
        MPI.COMM_WORLD.Barrier()
        args.insert(1, p)
    code = cli.main(args)
    codes = MPI.COMM_WORLD.allgather(code)
    assert codes == [2, 2], codes
    err = capsys.readouterr().err
    if MPI.COMM_WORLD.rank == 0:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and "Traceback" not in err, lines
    assert not os.path.exists(out)
