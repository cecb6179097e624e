"""`hpc-lfdem run`: one simulation from a scene file (or the built-in default)."""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time

from mpi4py import MPI

from hpc_lfdem import scene as scene_mod


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="run a simulation (built-in default scene without SCENE)",
                       description="Run a stress- or rate-controlled LF-DEM simulation. "
                                   "Launch under mpirun/srun for several ranks.")
    p.add_argument("scene", nargs="?", help="scene file (TOML); default: built-in scene")
    p.add_argument("-o", "--output", help="run file (HDF5); default runs/<scene name>.h5")
    p.add_argument("--set", action="append", default=[], metavar="BLOCK.KEY=VALUE",
                   help="override a scene key (repeatable), validated like the file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run file")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=main)


def load_scene(path: str | None, overrides: list[str]) -> scene_mod.Scene:
    text = None
    if path is not None:
        try:
            with open(path, encoding="utf-8") as fh:
                text = fh.read()
        except OSError as exc:
            raise scene_mod.SceneError(f"cannot read scene file {path}: {exc.strerror}") from None
    return scene_mod.load(text, overrides)


def main(args: argparse.Namespace) -> int:
    comm = MPI.COMM_WORLD
    try:                                    # validated on every rank, before any work
        sc = load_scene(args.scene, args.set)
    except scene_mod.SceneError as exc:
        if comm.rank == 0:
            print(f"hpc-lfdem run: error: {exc}", file=sys.stderr)
        return 2
    if comm.rank == 0:
        for w in scene_mod.warnings(sc):
            print(f"hpc-lfdem run: warning: {w}", file=sys.stderr)
    name = os.path.splitext(os.path.basename(args.scene))[0] if args.scene else "default"
    out = args.output or os.path.join("runs", f"{name}.h5")
    if comm.rank == 0 and os.path.exists(out) and not args.overwrite:
        bad = f"hpc-lfdem run: error: {out} exists; choose another -o or pass --overwrite"
    else:
        bad = None
    initial = None
    if comm.rank == 0 and bad is None and sc.particles.init_file:
        from hpc_lfdem.io.runfile import read_initial
        lx, ly = sc.box_lengths()
        try:
            initial = read_initial(sc.particles.init_file, sc.particles.N, sc.particles.phi,
                                   lx, ly)
        except ValueError as exc:
            bad = f"hpc-lfdem run: error: {exc}"
    bad = comm.bcast(bad, root=0)
    if bad:
        if comm.rank == 0:
            print(bad, file=sys.stderr)
        return 2
    from hpc_lfdem.io.runfile import RunWriter
    from hpc_lfdem.simulation import Simulation
    sim = Simulation(sc, comm, initial=initial)
    writer = RunWriter(out, sim, overwrite=True)
    # A batch system's SIGTERM (time limit, preemption) ends the run between two steps and
    # closes the file cleanly; Python runs the handler between HDF5 calls, never inside one.
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        run(sim, writer, quiet=args.quiet)
    except Terminated:
        if comm.rank == 0:
            print(f"hpc-lfdem run: terminated by SIGTERM at strain {sim.strain:.4f}; "
                  f"results so far: {os.path.abspath(out)}", file=sys.stderr)
        return 128 + signal.SIGTERM
    finally:
        writer.close()
        signal.signal(signal.SIGTERM, previous)
    if comm.rank == 0:
        print(f"results: {os.path.abspath(out)}")
    return 0


class Terminated(Exception):
    """The run received SIGTERM."""


def _terminate(signum, frame):
    raise Terminated(signum)


def run(sim, writer, quiet: bool = False) -> None:
    """Advance to run.strain (or run.max_steps), recording time series and snapshots."""
    r = sim.scene.run
    comm = sim.comm
    next_snap = 0.0
    t0 = last = time.perf_counter()
    steps0 = sim.steps
    while abs(sim.strain) < r.strain and (r.max_steps == 0 or sim.steps < r.max_steps):
        if abs(sim.strain) >= next_snap:     # positions and velocities of the same instant
            writer.snapshot(sim.solve())
            next_snap += r.snapshot_every
        sol = sim.step()
        if (sim.steps - 1) % r.timeseries_every == 0 or sim.scene.flow.mode == "stress":
            writer.record(sol)
        now = time.perf_counter()
        if not quiet and comm.rank == 0 and now - last >= r.progress_every:
            last = now
            rate = (sim.steps - steps0) / (now - t0)
            strain_rate = abs(sim.strain) / (now - t0)
            eta = (r.strain - abs(sim.strain)) / max(strain_rate, 1e-300)
            visc = sol.stress_total[1] / sol.shear_rate if sol.shear_rate else float("nan")
            print(f"strain {sim.strain:8.4f}  rate {sol.shear_rate:9.4g}  eta {visc:9.4g}  "
                  f"{rate:7.1f} steps/s  ETA {eta:7.0f} s  imbalance {sim.imbalance:.2f}",
                  flush=True)
    writer.snapshot(sim.solve())
