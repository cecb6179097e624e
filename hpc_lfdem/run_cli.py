"""`hpc-lfdem run`: one simulation from a scene file (or the built-in default), or the
continuation of one (`--resume RUN.h5`). Exit codes: run_control.py."""
from __future__ import annotations

import argparse
import os
import signal
import sys

from hpc_lfdem import scene as scene_mod
from hpc_lfdem.preflight import InputError

# Keys a resume may change: they steer the run loop and the output, not the physics (the
# snapshot interval moves the landings, run.land_snapshots, which leave the statistics alone).
RESUME_SAFE = {"run.strain", "run.max_steps", "run.snapshot_every", "run.timeseries_every",
               "run.progress_every", "run.checkpoint_strain", "run.checkpoint_seconds",
               "particles.init_file"}
# keys added since runs began to be written, with the value runs made before them had: a
# checkpoint without one resumes as it ran
LEGACY = {"run.land_snapshots": False}


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="run a simulation (built-in default scene without SCENE)",
                       description="Run a stress- or rate-controlled LF-DEM simulation. "
                                   "Launch under mpirun/srun for several ranks. Exit codes: "
                                   "0 done, 2 bad input, 74 write failure, 75 stopped by a "
                                   "signal (continue with --resume).")
    p.add_argument("scene", nargs="?", help="scene file (TOML); default: built-in scene, or "
                   "with --resume the scene stored in the run's checkpoint")
    p.add_argument("-o", "--output", help="run file (HDF5); default runs/<scene name>.h5")
    p.add_argument("--set", action="append", default=[], metavar="BLOCK.KEY=VALUE",
                   help="override a scene key (repeatable), validated like the file")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run file")
    p.add_argument("--resume", metavar="RUN.h5", help="continue this run in the same file "
                   "from its last checkpoint (RUN.h5.ckpt, else RUN.h5.ckpt.prev); --set may "
                   "change only " + ", ".join(sorted(RESUME_SAFE)))
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=main)


def load_scene(path: str | None, overrides: list[str]) -> scene_mod.Scene:
    text = None
    if path is not None:
        try:
            with open(path, "rb") as fh:
                raw = fh.read()
        except OSError as exc:
            raise scene_mod.SceneError(f"cannot read scene file {path}: {exc.strerror}") from None
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise scene_mod.SceneError(f"scene file {path} is not UTF-8 text (byte "
                                       f"0x{raw[exc.start]:02x} at offset {exc.start}); save "
                                       "it as UTF-8") from None
    return scene_mod.load(text, overrides)


def _prepare_new(args, comm):
    """Rank 0's checks for a new run: (scene, output, initial, shift). Raises InputError or
    SceneError."""
    from hpc_lfdem import preflight
    sc = load_scene(args.scene, args.set)
    for w in scene_mod.warnings(sc):
        print(f"hpc-lfdem run: warning: {w}", file=sys.stderr)
    name = os.path.splitext(os.path.basename(args.scene))[0] if args.scene else "default"
    out = args.output or os.path.join("runs", f"{name}.h5")
    preflight.check_output(out, overwrite=args.overwrite)
    preflight.check_ranks(sc, comm.size)
    preflight.check_solver(sc.solver.options, comm.size)
    initial, shift = None, 0.0
    if sc.particles.init_file:
        from hpc_lfdem.io.runfile import read_initial, read_shift
        lx, ly = sc.box_lengths()
        try:
            initial = read_initial(sc.particles.init_file, sc.particles.N, sc.particles.phi,
                                   lx, ly)
            shift = read_shift(sc.particles.init_file)
        except ValueError as exc:
            raise InputError(str(exc)) from None
        preflight.check_configuration(f"particles.init_file = {sc.particles.init_file!r}",
                                      *initial, lx, ly, shift)
        from hpc_lfdem.box import wrap
        initial = (wrap(initial[0], lx, ly, shift)[0], initial[1])
    return sc, out, initial, shift


def _prepare_resume(path, scene_path, overrides, output, comm):
    """Rank 0's checks for --resume: (scene text, checkpoint). Raises InputError or
    SceneError."""
    from hpc_lfdem import preflight
    from hpc_lfdem.io import checkpoint
    if output and os.path.abspath(output) != os.path.abspath(path):
        raise InputError(f"--resume {path} continues in that file; -o {output} differs "
                         "(leave -o out)")
    preflight.check_output(path, must_exist=True)
    try:
        used, ck = checkpoint.latest(path)
    except checkpoint.CheckpointError as exc:
        raise InputError(f"--resume {path}: {exc}; start it again with --overwrite") from None
    old = ck["scene"]
    legacy = [f"{k}={str(v).lower()}" for k, v in LEGACY.items() if k not in old]
    sets = legacy + list(overrides or [])
    sc = load_scene(scene_path, sets) if scene_path else scene_mod.load(ck["scene_text"], sets)
    new = sc.flat()
    changed = sorted(k for k in set(new) | set(old) if k not in RESUME_SAFE
                     and _differs(new.get(k), old.get(k, LEGACY.get(k))))
    if changed:
        k = changed[0]
        raise InputError(f"--resume {path}: the scene differs from the checkpoint's in {k} "
                         f"({old.get(k, LEGACY.get(k, 'absent'))!r} -> {new.get(k, 'absent')!r}"
                         + (f", and {len(changed) - 1} more" if len(changed) > 1 else "")
                         + "); a resume may change only " + ", ".join(sorted(RESUME_SAFE)))
    preflight.check_ranks(sc, comm.size)
    preflight.check_solver(sc.solver.options, comm.size)
    ck["path"] = used
    return sc.text, ck


def _checked(comm, prepare, *args):
    """prepare(*args) on rank 0, the checks before any work, the verdict shared: its result
    on rank 0, None on the others. Raises InputError on every rank."""
    bad, prepared = None, None
    if comm.rank == 0:
        try:
            prepared = prepare(*args)
        except (scene_mod.SceneError, InputError) as exc:
            bad = str(exc)
    bad = comm.bcast(bad, root=0)
    if bad:
        raise InputError(bad)
    return prepared


def _read_resume(path, scene_path, overrides, output, comm):
    """--resume's checks and checkpoint: (scene, checkpoint) on every rank (the scene as
    rank 0 resolved it). Raises InputError on every rank."""
    prepared = _checked(comm, _prepare_resume, path, scene_path, overrides, output, comm)
    text, ck = comm.bcast(prepared, root=0)
    return scene_mod.load(text), ck


class NothingToDo(InputError):
    """The run file is finished or jammed at its strain and max_steps: nothing to resume."""


def resume(path: str, overrides=(), comm=None):
    """`hpc-lfdem run --resume PATH --set ...` from Python: (simulation, RunWriter) that
    continue the run file from its last checkpoint, after the same checks (InputError on
    every rank: no checkpoint, a scene key changed outside RESUME_SAFE, ...); then
    `sim.run(writers=[writer])` goes on bit for bit as the uninterrupted run. A run already
    finished or jammed at its targets raises NothingToDo (an InputError) and its file is
    left as it is: raise run.strain or run.max_steps in `overrides`. Collective."""
    from mpi4py import MPI

    from hpc_lfdem.io.runfile import RunWriter
    from hpc_lfdem.simulation import Simulation
    comm = comm or MPI.COMM_WORLD
    sc, ck = _read_resume(path, None, overrides, None, comm)
    done = _nothing_to_do(path, sc, ck)
    if done:
        raise NothingToDo(done)
    sim = Simulation.from_checkpoint(ck, sc, comm)
    return sim, RunWriter(path, sim, overwrite=True, resume=ck["run"])


def _differs(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        try:
            return float(a) != float(b)
        except (TypeError, ValueError):
            return True
    return a != b


def main(args: argparse.Namespace) -> int:
    # the engine (MPI, PETSc, numba kernels) is imported here, not with the module, so that
    # the other subcommands (status, study status, ...) start neither MPI nor PETSc
    from hpc_lfdem import run_control
    # caught from here on, set-up included: a signal during the set-up (checks, packing,
    # pair lists, numba compilation) stops the run before its first step (run_control.run)
    with run_control.StopSignals() as stop:
        return _main(args, stop)


def _main(args: argparse.Namespace, stop) -> int:
    from mpi4py import MPI

    from hpc_lfdem import run_control
    comm = MPI.COMM_WORLD
    from petsc4py import PETSc  # noqa: F401 - PETSc's initialisation is collective: every
                                # rank here, before rank 0 alone tries the solver options
    try:
        if args.resume:
            out = args.resume
            sc, ck = _read_resume(out, args.scene, args.set, args.output, comm)
        else:                                # the configuration stays on rank 0
            prepared = _checked(comm, _prepare_new, args, comm)
            initial = prepared[2] if comm.rank == 0 else None
            head = (prepared[0].text, prepared[1], prepared[3]) if comm.rank == 0 else None
            text, out, shift = comm.bcast(head, root=0)
            sc = scene_mod.load(text)        # every rank: the scene as rank 0 resolved it
    except InputError as exc:
        if comm.rank == 0:
            print(f"hpc-lfdem run: error: {exc}", file=sys.stderr)
        return run_control.EXIT_INPUT
    done = _nothing_to_do(out, sc, ck) if args.resume else ""
    if done:
        if comm.rank == 0:
            print(f"hpc-lfdem run: {done}", file=sys.stderr)
        return run_control.EXIT_OK
    from hpc_lfdem.io.runfile import RunWriter, WriteError
    from hpc_lfdem.simulation import Simulation
    # the loop state (next snapshot, next checkpoint) comes with the simulation: from the
    # checkpoint, or a new one's; a run file's configuration keeps its shift
    sim = (Simulation.from_checkpoint(ck, sc, comm) if args.resume
           else Simulation(sc, comm, initial=initial, shift=shift))
    try:
        writer = RunWriter(out, sim, overwrite=True,
                           resume=ck["run"] if args.resume else None)
    except WriteError as exc:
        run_control.report(f"hpc-lfdem run: error: {exc}")
        return run_control.EXIT_WRITE
    if args.resume and comm.rank == 0 and not args.quiet:
        print(f"resuming {out} from {ck['path']} at strain {sim.strain:.4f}, step "
              f"{sim.steps} on {comm.size} ranks (checkpoint from {ck['ranks']})", flush=True)
    try:
        # under main's StopSignals (run_control.stop_signals): a signal during the set-up
        # stops the run before its first step
        outcome = sim.run(writers=[writer], quiet=args.quiet)
    except WriteError as exc:
        run_control.report(f"hpc-lfdem run: error: {exc}; stopped at strain "
                           f"{sim.strain:.4f} (step {sim.steps}); the run file holds "
                           "everything up to its last write")
        _abandon_on_exit()
        return run_control.EXIT_WRITE
    except Exception:
        writer.mark_failed()             # then cli.abort_on_exception ends every rank
        raise
    if outcome == "stopped":
        name = signal.Signals(stop.received).name if stop.received else "a signal"
        when = " during the set-up, before the first step" if sim.loop.steps_done == 0 else ""
        run_control.report(f"hpc-lfdem run: stopped by {name}{when} at strain "
                           f"{sim.strain:.4f} (step {sim.steps}); final snapshot and "
                           "checkpoint written; "
                           f"continue with: hpc-lfdem run --resume {out}")
        return run_control.EXIT_STOPPED
    if outcome == "failed":
        run_control.report(f"hpc-lfdem run: stopped: {sim.loop.message}; diagnostic snapshot "
                           f"and everything before it in {out}")
        return run_control.EXIT_FAILED
    if comm.rank == 0:
        if outcome == "jammed":
            print("hpc-lfdem run: " + (sim.loop.message or
                  f"jammed at strain {sim.strain:.4f} (shear rate below "
                  f"{run_control.JAM_RATE:g} x flow.stress)"), file=sys.stderr)
        print(f"results: {os.path.abspath(out)}")
    return run_control.EXIT_OK


def _nothing_to_do(path: str, sc, ck) -> str:
    """Why a resume has nothing to do ('' when it has): the run ended finished or jammed and
    its strain or max_steps target is reached (a resume would only repeat its last
    snapshot)."""
    from hpc_lfdem import run_control
    s = ck["scalars"]
    r = sc.run
    outcome = ck["run"].get("outcome")
    # as run_control.done: a run that lands ends within LAND_TOL of its strain
    if outcome in ("finished", "jammed") and (
            abs(s["strain"]) >= r.strain - run_control.end_tol(sc)
            or (r.max_steps > 0 and s["steps"] >= r.max_steps)):
        return (f"{path} is {outcome} (strain {s['strain']:.4f}, step {int(s['steps'])}); "
                "nothing to do (raise run.strain or run.max_steps with --set)")
    return ""


def _abandon_on_exit() -> None:
    """After a failed write the run file must not be flushed again (HDF5 would write its
    cached metadata at exit): the process leaves through os._exit (cli.entry)."""
    from hpc_lfdem import cli
    cli.EXIT_HARD = True
