"""`hpc-lfdem rigidity`: rigid clusters of every snapshot of a run file (or an LF-DEM int file).

Run under mpirun for the parallel game; rank 0 does all file I/O. The run file is only read
while the analysis goes on; the results are kept in memory and written into it at the end in
one journaled session (store.merge), so a kill at any moment leaves it as it was or with the
new /rigidity complete. Exit codes: 0 done, 2 bad input (nothing written), 74 the final write
failed (the run file as it was).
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


def open_run_file(path: str):
    """The run file for reading (rank 0), after two checks: it is writable (the results go
    into it), and no run is writing it now (two writers would damage it)."""
    import h5py

    from hpc_lfdem import status_cli
    from hpc_lfdem.io import journal
    if not os.path.exists(path):
        raise OSError(f"{path}: no such file")
    for what in (path, os.path.dirname(os.path.abspath(path))):   # the journal goes there
        if not os.access(what, os.W_OK):
            raise OSError(f"{what}: not writable (the results are written into the run file)")
    try:
        f = h5py.File(path, "r", locking=False)
    except OSError:
        f = None                      # maybe a session cut after its journal: recovered below
    if f is not None and status_cli.writer_running(dict(f.attrs)):
        a = dict(f.attrs)
        f.close()
        raise OSError(f"{path}: a run is writing it (status running, pid {a.get('pid')} on "
                      f"{a.get('host')}); run rigidity when it has ended")
    if f is None or os.path.exists(path + journal.SUFFIX):
        if f is not None:
            f.close()
        journal.recover(path)
        f = h5py.File(path, "r", locking=False)
    return f


def run(args) -> int:
    comm = _comm()
    root = comm is None or comm.rank == 0
    if (args.run is None) == (args.lfdem is None):
        if root:
            print("rigidity: give exactly one of RUN.h5 or --lfdem INT_DAT")
        return 2
    t0 = time.perf_counter()
    batch = max(1, args.batch)
    error = None
    f = None
    if args.lfdem:
        if root:
            from hpc_lfdem.rigidity.lfdem import read_int_file

            out = args.out or args.lfdem + ".rigidity.h5"
            try:
                n, snaps = read_int_file(args.lfdem, args.n_particles)
                check_ids(args.lfdem, n, snaps, args.n_particles)
                refuse_foreign(out)
            except UnicodeDecodeError as exc:
                error = (f"{args.lfdem}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at "
                         f"offset {exc.start}); expected an LF-DEM int_*.dat file")
            except (OSError, ValueError) as exc:
                error = str(exc)
            else:
                for s in snaps:
                    s.update(n=n, position=None)
                box = (None, None)
                names = [f"{k:06d}" for k in range(len(snaps))]
                n_batches = (len(snaps) + batch - 1) // batch
        get = lambda b: snaps[b * batch:(b + 1) * batch]  # noqa: E731
    else:
        if root:
            try:
                f = open_run_file(args.run)
            except OSError as exc:
                error = str(exc) if str(exc).startswith(args.run) else f"{args.run}: {exc}"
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
    # the results are kept in memory until complete, then written in one go (rank 0 only):
    # a kill at any moment leaves the run file as it was or with all of them
    mem, grp = store.results_file(args.run or out) if root else (None, None)
    code = 0
    try:
        for b in range(n_batches):
            snaps_b = get(b) if root else None
            nets = [(x["n"], x["i"], x["j"], x["bonds"]) for x in snaps_b] if root else None
            results = parallel.analyse(nets, comm)
            if not root:
                continue
            for k, (snap, res) in enumerate(zip(snaps_b, results)):
                span = store.cluster_spans(res, snap, *box)
                rows.append(store.write_snapshot(grp, names[b * batch + k], res, span))
                strains.append(snap["strain"])
        if root:
            if f is not None:
                f.close()
            meta = dict(META, ranks=comm.size if comm is not None else 1)
            store.write_summary(grp, names, strains, rows, meta)
            target = args.run or out
            try:
                if args.run:
                    store.merge(args.run, mem)
                else:
                    _write_new(out, mem, args.lfdem)
            except OSError as exc:
                print(f"rigidity: writing {target} failed: {exc}; "
                      + ("the run file is as it was" if args.run else "nothing written"))
                code = 74
    finally:
        if root:
            if f is not None and f.id.valid:
                f.close()
            mem.close()
    if comm is not None:             # every rank leaves with rank 0's code (cli.entry)
        code = comm.bcast(code, root=0)
    if code:
        return code
    if root:
        ms = 1e3 * (time.perf_counter() - t0) / max(1, len(names))
        largest = max((r["largest"] for r in rows), default=0)
        print(f"rigidity: {len(names)} snapshots, {ms:.1f} ms per snapshot, "
              f"largest cluster {largest}")
    return 0


def _write_new(out: str, mem, source: str) -> None:
    """--out: written aside and renamed, so a kill leaves the old file or the new one."""
    import h5py
    with h5py.File(out + ".new", "w") as g:
        g.attrs["created_by"] = CREATED_BY
        g.attrs["source"] = source
        g.copy(mem["rigidity"], g, name="rigidity")
    os.replace(out + ".new", out)
