"""`hpc-lfdem rigidity`: rigid clusters of every snapshot of a run file (or an LF-DEM int file).

Run under mpirun for the parallel game; rank 0 does all file I/O.
"""
from __future__ import annotations

import argparse
import os
import time


from hpc_lfdem.rigidity import parallel, store

META = {"constraints": "3 dof per particle; non-sliding contact 2 bonds, sliding 1, frictionless 1",
        "n_floppy": "3N - n_independent - 3"}


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "rigidity", help="rigid clusters ((3,3) pebble game) of every snapshot",
        description="Add /rigidity (labels, bulk flags, sizes, counts) to a run file; "
                    "see docs/rigidity.md.")
    p.add_argument("run", nargs="?", help="run file RUN.h5 (results are written into it)")
    p.add_argument("--lfdem", metavar="INT_DAT", help="analyse an LF-DEM int_*.dat file instead")
    p.add_argument("--out", help="output HDF5 file for --lfdem (default: INT_DAT + '.rigidity.h5')")
    p.add_argument("--np", type=int, dest="n_particles", help="particle count for --lfdem "
                   "(default: the '# np' header)")
    p.add_argument("--batch", type=int, default=64, help="snapshots dealt to the ranks at once")
    p.set_defaults(func=run)
    return p


CREATED_BY = "hpc-lfdem rigidity --lfdem"


def refuse_foreign(out: str) -> None:
    """--out may replace only a file an earlier `rigidity --lfdem` made."""
    import h5py
    if not os.path.exists(out):
        return
    try:
        with h5py.File(out, "r") as g:
            mine = g.attrs.get("created_by", "") == CREATED_BY
    except OSError:
        mine = False
    if not mine:
        raise ValueError(f"--out {out} exists and was not written by rigidity --lfdem; "
                         "choose another --out or remove it")


def check_ids(path: str, n: int, snaps: list, given: int | None) -> None:
    """Every particle label in [0, N)."""
    for s in snaps:
        for ids in (s["i"], s["j"]):
            if ids.size and (ids.min() < 0 or ids.max() >= n):
                bad = int(ids.max() if ids.max() >= n else ids.min())
                src = "--np" if given else "the '# np' header"
                raise ValueError(f"{path}: particle label {bad} at strain {s['strain']:g} is "
                                 f"outside [0, {n}) ({src} gives N = {n})")


def _comm():
    try:
        from mpi4py import MPI
    except ImportError:  # serial fallback
        return None
    return MPI.COMM_WORLD if MPI.COMM_WORLD.size > 1 else None


def run(args) -> int:
    import h5py

    comm = _comm()
    root = comm is None or comm.rank == 0
    if (args.run is None) == (args.lfdem is None):
        if root:
            print("rigidity: give exactly one of RUN.h5 or --lfdem INT_DAT")
        return 2
    t0 = time.perf_counter()
    batch = max(1, args.batch)
    error = None
    if args.lfdem:
        if root:
            from hpc_lfdem.rigidity.lfdem import read_int_file

            out = args.out or args.lfdem + ".rigidity.h5"
            try:
                n, snaps = read_int_file(args.lfdem, args.n_particles)
                check_ids(args.lfdem, n, snaps, args.n_particles)
                refuse_foreign(out)
                f = h5py.File(out, "w")
                f.attrs["created_by"] = CREATED_BY
            except UnicodeDecodeError as exc:
                error = (f"{args.lfdem}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at "
                         f"offset {exc.start}); expected an LF-DEM int_*.dat file")
            except (OSError, ValueError) as exc:
                error = str(exc)
            else:
                for s in snaps:
                    s.update(n=n, position=None)
                f.attrs["source"] = args.lfdem
                box = (None, None)
                names = [f"{k:06d}" for k in range(len(snaps))]
                n_batches = (len(snaps) + batch - 1) // batch
        get = lambda b: snaps[b * batch:(b + 1) * batch]  # noqa: E731
    else:
        if root:
            try:
                f = h5py.File(args.run, "r+")
            except OSError as exc:
                error = f"{args.run}: {exc}"
            else:
                try:
                    box = (float(f["box"].attrs["Lx"]), float(f["box"].attrs["Ly"]))
                    names = store.snapshot_names(f)
                    n_batches = (len(names) + batch - 1) // batch
                except (KeyError, ValueError, TypeError) as exc:
                    f.close()
                    error = (f"{args.run}: not an hpc-lfdem run file (needs /box with Lx, Ly "
                             f"and /snapshots; {exc})")
        get = lambda b: [store.read_snapshot(f, x) for x in names[b * batch:(b + 1) * batch]]  # noqa: E731
    if comm is not None:
        error = comm.bcast(error, root=0)
    if error is not None:   # every rank stops, before any work
        if root:
            print(f"rigidity: {error}")
        return 2
    if comm is not None:
        n_batches = comm.bcast(n_batches if root else None, root=0)
    rows, strains = [], []
    tmp = store.begin(f) if root else None
    try:
        for b in range(n_batches):
            snaps_b = get(b) if root else None
            nets = [(x["n"], x["i"], x["j"], x["bonds"]) for x in snaps_b] if root else None
            results = parallel.analyse(nets, comm)
            if not root:
                continue
            for k, (snap, res) in enumerate(zip(snaps_b, results)):
                span = store.cluster_spans(res, snap, *box)
                rows.append(store.write_snapshot(tmp, names[b * batch + k], res, span))
                strains.append(snap["strain"])
        if root:
            meta = dict(META, ranks=comm.size if comm is not None else 1)
            store.commit(f, tmp, names, strains, rows, meta)
    finally:
        if root:
            f.close()
    if root:
        ms = 1e3 * (time.perf_counter() - t0) / max(1, len(names))
        largest = max((r["largest"] for r in rows), default=0)
        print(f"rigidity: {len(names)} snapshots, {ms:.1f} ms per snapshot, "
              f"largest cluster {largest}")
    return 0
