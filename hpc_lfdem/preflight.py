"""Checks of a run's input before any work: the output path, the solver options, the rank
count, an initial configuration. Each raises InputError with one line naming the key or file
and what is allowed; `hpc-lfdem run` prints it on rank 0 and exits 2 on every rank."""
from __future__ import annotations

import os
import tempfile

import numpy as np

MAX_OVERLAP = 0.5     # largest overlap accepted in an initial configuration, in units of the
                      # smaller radius of the pair (a run file's own snapshots stay far below)


class InputError(ValueError):
    """Bad input; the message is the whole report."""


def check_output(path: str, overwrite: bool = False, must_exist: bool = False) -> None:
    """The run file can be written: not a directory, not an existing file unless `overwrite`
    (or `must_exist` for a resume), and its directory (or the nearest existing parent, where
    the directory would be made) accepts a new file. Leaves nothing behind."""
    if os.path.isdir(path):
        raise InputError(f"-o {path}: is a directory; give a file name (RUN.h5)")
    exists = os.path.exists(path)
    if must_exist and not exists:
        raise InputError(f"--resume {path}: no such run file")
    if exists and not (overwrite or must_exist):
        raise InputError(f"{path} exists; choose another -o, pass --overwrite, or continue "
                         f"it with --resume {path}")
    d = os.path.dirname(os.path.abspath(path))
    while not os.path.isdir(d):
        parent = os.path.dirname(d)
        if parent == d or (os.path.exists(d) and not os.path.isdir(d)):
            raise InputError(f"-o {path}: {d} is not a directory")
        d = parent
    try:
        fd, probe = tempfile.mkstemp(dir=d, prefix=".hpc-lfdem-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"-o {path}: cannot create files in {d} ({exc.strerror})") from None
    if exists and not os.access(path, os.W_OK):
        raise InputError(f"-o {path}: the file is not writable")


def check_solver(options: str, ranks: int = 1) -> None:
    """PETSc accepts solver.options for a run on `ranks` ranks: they parse, and a solver made
    with them solves a 1-block system on this process, with the matrix type the run will
    have (MPI types on several ranks: PETSc's support differs, e.g. `-pc_type cholesky
    -mat_type baij` gets PETSc's own Cholesky on one rank, MUMPS's, which refuses BAIJ, on
    several)."""
    from petsc4py import PETSc

    from hpc_lfdem.linalg import OptionsError, Pattern, ResistanceSolver
    from mpi4py import MPI
    s = None
    try:
        s = ResistanceSolver(MPI.COMM_SELF, options)
        if ranks > 1 and s.mat_type in ("aij", "baij", "sbaij"):
            s.mat_type = "mpi" + s.mat_type
        s.set_pattern(1, Pattern(np.zeros(1, np.int64), np.zeros(1, np.int64)))
        s.fill(np.eye(3)[None])
        x = s.solve_columns(np.ones((1, 3, 2)), np.zeros(0, np.int64), np.zeros((0, 3, 2)))
        if not np.allclose(x, 1.0, rtol=1e-6):
            raise RuntimeError("it does not solve the identity")
    except OptionsError as exc:
        raise InputError(f"solver.options = {options!r}: {exc}") from None
    except (ValueError, RuntimeError, PETSc.Error) as exc:
        # PETSc's own reason is the last line of its error stack ("[0] ..."), the first
        # only its error code
        lines = [ln for ln in str(exc).splitlines() if ln.strip()]
        msg = lines[-1].removeprefix("[0] ").strip() if lines else type(exc).__name__
        raise InputError(f"solver.options = {options!r}: PETSc rejects it ({msg}); expected "
                         "PETSc KSP/PC options, e.g. '-ksp_type cg -pc_type icc'") from None
    finally:
        if s is not None:
            s.destroy()


def check_ranks(scene, size: int) -> None:
    """Every slab must be at least the interaction reach thick."""
    from hpc_lfdem.scene import interaction_range
    _, ly = scene.box_lengths()
    reach = interaction_range(scene) + scene.run.skin
    if ly / size < reach:
        raise InputError(f"{size} ranks give slabs {ly / size:.2f} a thick, thinner than the "
                         f"interaction reach {reach:.2f} a: use at most "
                         f"{max(1, int(ly // reach))} ranks for this box (particles.N, "
                         "box.aspect)")


def check_particles(where: str, pos: np.ndarray, rad: np.ndarray) -> None:
    """Finite positions (N, 2) and finite radii > 0 (N,); the message names `where` and the
    first particle that is not."""
    bad = np.flatnonzero(~np.all(np.isfinite(pos), axis=1))
    if len(bad):
        raise InputError(f"{where}: position of particle {bad[0]} is {pos[bad[0]].tolist()} "
                         f"({len(bad)} not finite); positions must be finite")
    bad = np.flatnonzero(~(np.isfinite(rad) & (rad > 0)))
    if len(bad):
        raise InputError(f"{where}: radius of particle {bad[0]} is {rad[bad[0]]!r} "
                         f"({len(bad)} such); radii must be finite and > 0")


def check_configuration(where: str, pos: np.ndarray, rad: np.ndarray, lx: float, ly: float,
                        shift: float = 0.0) -> None:
    """Finite positions, positive finite radii, no coincident particles, no overlap beyond
    MAX_OVERLAP of the smaller radius, in the Lees–Edwards box with shear shift `shift`."""
    check_particles(where, pos, rad)
    i, j, dist = overlapping_pairs(pos, rad, lx, ly, shift)
    if len(i) == 0:
        return
    same = dist < 1e-9 * (rad[i] + rad[j])
    if np.any(same):
        k = int(np.flatnonzero(same)[0])
        raise InputError(f"{where}: particles {i[k]} and {j[k]} are at the same position "
                         f"({int(same.sum())} coincident pairs)")
    rel = (rad[i] + rad[j] - dist) / np.minimum(rad[i], rad[j])
    k = int(np.argmax(rel))
    if rel[k] > MAX_OVERLAP:
        raise InputError(f"{where}: particles {i[k]} and {j[k]} overlap by {rel[k]:.3g} of "
                         f"the smaller radius ({int(np.sum(rel > MAX_OVERLAP))} pairs beyond "
                         f"{MAX_OVERLAP}); allowed: at most {MAX_OVERLAP}")


def overlapping_pairs(pos, rad, lx, ly, shift):
    """Overlapping pairs (i, j, centre distance) of a configuration in the Lees–Edwards box
    (the image above is shifted by +shift along x), each pair once."""
    from hpc_lfdem.box import wrap
    from hpc_lfdem.neighbors import pair_list
    p, _ = wrap(pos, lx, ly, shift % lx)
    n = len(p)
    gid = np.arange(n, dtype=np.int64)
    reach = 2.0 * float(rad.max())
    src, img = [np.arange(n)], [p]
    top, bot = np.flatnonzero(p[:, 1] >= ly - reach), np.flatnonzero(p[:, 1] < reach)
    src += [bot, top]
    img += [np.stack([p[bot, 0] + shift, p[bot, 1] + ly], 1),
            np.stack([p[top, 0] - shift, p[top, 1] - ly], 1)]
    s, q = np.concatenate(src), np.concatenate(img)
    q[:, 0] = np.mod(q[:, 0], lx)
    left, right = q[:, 0] < reach, q[:, 0] >= lx - reach
    s = np.concatenate([s, s[left], s[right]])
    q = np.concatenate([q, q[left] + [lx, 0.0], q[right] - [lx, 0.0]])
    # the first n points are the particles themselves (wrapped), the rest their images
    all_pos = np.concatenate([p, q[n:]]) if len(q) > n else p
    all_src = np.concatenate([gid, s[n:]])
    pi, pj = pair_list(all_pos, rad[all_src], all_src, n, 0.0, 0.0, 0.0)
    d = all_pos[pj] - all_pos[pi]
    return pi, all_src[pj], np.hypot(d[:, 0], d[:, 1])
