"""The distributed resistance system on PETSc: a sparse matrix with 3×3 blocks (U_x, U_y, Ω_z
per particle), rows owned by the rank that owns the particle, filled from block-CSR arrays
(off-process rows, for pairs that straddle ranks, are stashed by PETSc), and a KSP chosen by
PETSc options. One factorisation serves both right-hand sides of a step (rate-proportional and
rate-independent). The nonzero pattern is fixed between pair-list rebuilds, so PETSc reuses the
symbolic factorisation; the matrix is preallocated exactly for it (row_counts).

Matrix type: with the default solver (MUMPS Cholesky) SBAIJ, the upper triangle in 3×3 blocks,
which PETSc fills 6× faster than AIJ (0.8 against 4.9 ms per step at N = 8000) for the same
factorisation time; with any solver chosen in the options AIJ (CHOLMOD, GAMG and hypre need
it), unless the options give `-mat_type`. MUMPS refuses BAIJ for Cholesky (the default
included) and SBAIJ for LU: ResistanceSolver raises OptionsError for those at once."""
from __future__ import annotations

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

# Measured default (scripts/bench_solver.py): MUMPS Cholesky on any number of ranks.
# ICNTL(14) 100: MUMPS's workspace 100 % above its analysis estimate (its default 20 %). On 2
# ranks the parallel LDLᵀ's delayed pivots outgrew 20 % in a σ = 100, N = 500 run at step
# 4830 (INFOG(1) = -9, "workspace too small", seen as KSP reason -11); the same state
# factorises with 100 %. Memory only: the factor and the numbers do not change.
DEFAULT_OPTIONS = ("-ksp_type preonly -pc_type cholesky -pc_factor_mat_solver_type mumps "
                   "-mat_mumps_icntl_14 100")
PREFIX = "lfdem_"
# MUMPS INFOG(7), the ordering effectively used
MUMPS_ORDERINGS = {0: "AMD", 1: "user", 2: "AMF", 3: "SCOTCH", 4: "PORD", 5: "METIS", 6: "QAMD"}


class Pattern:
    """Unique 3×3 blocks of a step's matrix. `slots` map each contribution to its block."""

    def __init__(self, rows: np.ndarray, cols: np.ndarray):
        nb = int(max(rows.max(initial=0), cols.max(initial=0))) + 1
        key = rows.astype(np.int64) * nb + cols
        uk, inv = np.unique(key, return_inverse=True)
        self.slots = inv.astype(np.int64)
        ur = uk // nb
        self.cols = (uk % nb).astype(PETSc.IntType)
        self.rowmap, start = np.unique(ur, return_index=True)
        self.rowmap = self.rowmap.astype(PETSc.IntType)
        self.indptr = np.append(start, len(uk)).astype(PETSc.IntType)
        self.n_blocks = len(uk)
        self.block_rows = ur

    def upper(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The blocks on or above the diagonal: (their indices, indptr, cols, rowmap)."""
        keep = np.flatnonzero(self.cols >= self.block_rows)
        rows = self.block_rows[keep]
        rowmap, start = np.unique(rows, return_index=True)
        indptr = np.append(start, len(keep)).astype(PETSc.IntType)
        return keep, indptr, self.cols[keep], rowmap.astype(PETSc.IntType)


def row_counts(comm: MPI.Comm, n_owned: int, rows: np.ndarray,
               cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Blocks per owned block row, in the columns this rank owns (PETSc's diagonal part) and
    in the others, for the blocks (rows, cols) that all ranks will set (global block indices;
    a block may be set by several ranks, and a rank sets blocks in rows it does not own, for
    pairs that straddle ranks, so each row's blocks are gathered on its owner). Collective."""
    starts = np.cumsum([0] + comm.allgather(n_owned))
    lo, hi, nb = starts[comm.rank], starts[comm.rank + 1], max(int(starts[-1]), 1)
    key = rows.astype(np.int64) * nb + cols
    if comm.size > 1:
        owner = np.searchsorted(starts, rows, side="right") - 1
        key = np.concatenate(comm.alltoall([key[owner == r] for r in range(comm.size)]))
    key = np.unique(key)
    r, c = key // nb - lo, key % nb
    inside = (c >= lo) & (c < hi)
    return (np.bincount(r[inside], minlength=n_owned).astype(PETSc.IntType),
            np.bincount(r[~inside], minlength=n_owned).astype(PETSc.IntType))


# The matrix types each MUMPS factorisation takes (PETSc 3.18, on one rank and on several):
# MUMPS refuses BAIJ for Cholesky and SBAIJ for LU.
MUMPS_MAT_TYPES = {"cholesky": ("sbaij", "aij"), "lu": ("aij", "baij")}


class OptionsError(ValueError):
    """solver.options that PETSc would refuse at the first factorisation; the message names
    the option and the combinations allowed."""


def check_mumps_mat_type(mat_type: str, pc_type: str, package: str, default: bool) -> None:
    """Raise OptionsError when MUMPS is asked to factorise a matrix type it does not take."""
    base = mat_type[3:] if mat_type.startswith(("seq", "mpi")) else mat_type
    allowed = MUMPS_MAT_TYPES.get(pc_type)
    if package != "mumps" or allowed is None or base not in ("aij", "baij", "sbaij") \
            or base in allowed:
        return
    what = "the default solver, MUMPS Cholesky" if default else f"MUMPS (-pc_type {pc_type})"
    raise OptionsError(f"-mat_type {base} does not work with {what}; allowed with MUMPS: "
                       "-pc_type cholesky with -mat_type sbaij (the default) or aij, "
                       "-pc_type lu with -mat_type aij or baij (e.g. '-ksp_type preonly "
                       "-pc_type lu -pc_factor_mat_solver_type mumps -mat_type baij')")


class SolverError(RuntimeError):
    """The linear solve failed (an iterative solver that did not converge). Collective: the
    converged reason is the same on every rank."""


class ResistanceSolver:
    """KSP + matrix for the resistance system, rebuilt when the pair pattern changes."""

    def __init__(self, comm: MPI.Comm, options: str = ""):
        self.comm = comm
        opts = PETSc.Options(PREFIX)
        given = _parse_options(options)
        _apply([])          # the database now holds only the user's own (PETSC_OPTIONS) options
        # The default is a whole solver: it applies only when neither the scene nor
        # PETSC_OPTIONS chooses the KSP or PC (a half-default, e.g. ICC with MUMPS, fails).
        chosen = {k for k, _ in given} | {k for k in ("ksp_type", "pc_type") if opts.hasName(k)}
        default = not chosen & {"ksp_type", "pc_type"}
        self.options = (_parse_options(DEFAULT_OPTIONS) if default else []) + given
        _apply(self.options)
        self.mat_type = opts.getString("mat_type", "sbaij" if default else "aij")
        check_mumps_mat_type(self.mat_type, opts.getString("pc_type", ""),
                             opts.getString("pc_factor_mat_solver_type", ""), default)
        self.ksp = PETSc.KSP().create(comm=comm)
        self.ksp.setOptionsPrefix(PREFIX)
        self.A = None
        self.pattern = None
        self.iterations = 0
        self.residual = 0.0
        self.multi_rhs = True

    def set_pattern(self, n_owned: int, pattern: Pattern) -> None:
        """New matrix for n_owned local block rows and the given block pattern."""
        if self.A is not None:
            # PETSc cannot resize a KSP's operators in place, and a factorisation made after
            # earlier patterns differs in round-off from a fresh one (the MUMPS instance keeps
            # state), which would make a run resumed from a checkpoint differ from the
            # uninterrupted one; so the KSP is reset at every new pattern, on all ranks
            # (KSPReset is collective). Cost: below 1 % of a step (docs/format.md).
            self.ksp.reset()
            self.A.destroy()
        A = PETSc.Mat().create(comm=self.comm)
        A.setSizes(((3 * n_owned, None), (3 * n_owned, None)), bsize=3)
        A.setType(self.mat_type)
        if "sbaij" in A.getType():
            self.csr = pattern.upper()
        else:
            self.csr = (None, pattern.indptr, pattern.cols, pattern.rowmap)
        _, indptr, cols, rowmap = self.csr
        rows = np.repeat(rowmap, np.diff(indptr))
        d_nnz, o_nnz = row_counts(self.comm, n_owned, rows, cols)
        if A.getType() not in ("seqsbaij", "mpisbaij", "seqbaij", "mpibaij"):
            d_nnz, o_nnz = np.repeat(3 * d_nnz, 3), np.repeat(3 * o_nnz, 3)  # scalar rows
        A.setPreallocationNNZ((d_nnz, o_nnz))
        # the counts are exact: a block outside them is a bug, not a reason to malloc
        A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        # PETSc 3.18's MPIBAIJ rejects MAT_SPD ("unknown option 15"); its main reader, MUMPS
        # Cholesky, refuses BAIJ anyway
        if A.getType() != "mpibaij":
            A.setOption(PETSc.Mat.Option.SPD, True)
        self.A, self.pattern = A, pattern
        self.fill(np.zeros((pattern.n_blocks, 3, 3)))
        self.ksp.setOperators(A)
        _apply(self.options)    # the factor, made at the next solve, reads them (MUMPS ICNTL)
        self.ksp.setFromOptions()

    def fill(self, blocks: np.ndarray) -> None:
        """Set the matrix to the unique blocks (n_blocks, 3, 3) of the pattern."""
        keep, indptr, cols, rowmap = self.csr
        values = blocks if keep is None else blocks[keep]
        self.A.zeroEntries()
        self.A.setValuesBlockedIJV(indptr, cols, np.ascontiguousarray(values).ravel(),
                                   addv=PETSc.InsertMode.ADD_VALUES, rowmap=rowmap)
        self.A.assemble()

    def rhs(self, n_owned: int, ghost_rows: np.ndarray, f_owned: np.ndarray,
            f_ghost: np.ndarray) -> PETSc.Vec:
        """Right-hand side from forces on owned particles (n_owned, 3) and on ghosts, added to
        their owners' rows (ghost_rows: global block row of each ghost)."""
        b = self.A.createVecLeft()
        b.setArray(np.ascontiguousarray(f_owned).ravel())
        if len(ghost_rows):
            idx = (3 * ghost_rows[:, None] + np.arange(3)[None, :]).astype(PETSc.IntType).ravel()
            b.setValues(idx, np.ascontiguousarray(f_ghost).ravel(),
                        addv=PETSc.InsertMode.ADD_VALUES)
        b.assemble()
        return b

    def solve(self, b: PETSc.Vec) -> np.ndarray:
        """Solve A x = b; returns the owned part of x as (n_owned, 3)."""
        x = b.duplicate()
        self.ksp.solve(b, x)
        reason = self.ksp.getConvergedReason()
        if reason < 0:
            raise SolverError(f"the PETSc solve did not converge (KSP reason {reason}, "
                              f"{self.ksp.getIterationNumber()} iterations); check "
                              "solver.options (tolerance, iteration limit, preconditioner)")
        self.iterations = self.ksp.getIterationNumber()
        self.residual = self.ksp.getResidualNorm()
        out = x.getArray().reshape(-1, 3).copy()
        x.destroy()
        b.destroy()
        return out

    def solve_columns(self, f_owned: np.ndarray, ghost_rows: np.ndarray,
                      f_ghost: np.ndarray) -> np.ndarray:
        """Solve A X = B for k right-hand sides at once. B from forces on the owned particles
        (n_owned, 3, k) and on ghosts (n_ghost, 3, k), the latter added to their owners' rows
        (ghost_rows: global block row of each ghost). Returns X (n_owned, 3, k). A direct
        solver (preonly + a factorisation) takes all columns in one pass over the factor
        (MatMatSolve: 9.0 against 15.6 ms for two solves at N = 8000 on one rank); other
        solvers solve them in turn, reporting the larger iteration count and residual."""
        n, k = f_owned.shape[0], f_owned.shape[2]
        pc = self.ksp.getPC()
        if not (self.multi_rhs and self.ksp.getType() == "preonly"
                and pc.getType() in ("cholesky", "lu")):
            return self._in_turn(n, ghost_rows, f_owned, f_ghost)
        self.ksp.setUp()
        pc.setUp()                   # refactors when the matrix changed since the last solve
        m, big = 3 * n, self.A.getSize()[0]
        B = PETSc.Mat().createDense(((m, big), (PETSc.DECIDE, k)), comm=self.comm)
        X = PETSc.Mat().createDense(((m, big), (PETSc.DECIDE, k)), comm=self.comm)
        B.setUp()
        X.setUp()
        B.getDenseArray()[:, :] = f_owned.reshape(m, k)
        if len(ghost_rows):
            rows = (3 * ghost_rows[:, None] + np.arange(3)[None, :]).astype(PETSc.IntType)
            B.setValues(rows.ravel(), np.arange(k, dtype=PETSc.IntType),
                        np.ascontiguousarray(f_ghost).reshape(-1, k),
                        addv=PETSc.InsertMode.ADD_VALUES)
        B.assemble()
        X.assemble()
        try:
            pc.getFactorMatrix().matSolve(B, X)
        except PETSc.Error:          # a factor package without MatMatSolve: solve in turn
            self.multi_rhs = False
            B.destroy()
            X.destroy()
            return self._in_turn(n, ghost_rows, f_owned, f_ghost)
        out = X.getDenseArray().reshape(n, 3, k).copy()
        self.iterations, self.residual = 1, 0.0
        B.destroy()
        X.destroy()
        return out

    def _in_turn(self, n: int, ghost_rows: np.ndarray, f_owned: np.ndarray,
                 f_ghost: np.ndarray) -> np.ndarray:
        out = np.empty(f_owned.shape)
        its, res = 0, 0.0
        for c in range(f_owned.shape[2]):
            out[:, :, c] = self.solve(self.rhs(n, ghost_rows, f_owned[:, :, c],
                                               f_ghost[:, :, c]))
            its, res = max(its, self.iterations), max(res, self.residual)
        self.iterations, self.residual = its, res
        return out

    def mult(self, v_owned: np.ndarray) -> np.ndarray:
        """A·v for owned velocities (for force-balance checks)."""
        x = self.A.createVecRight()
        x.setArray(np.ascontiguousarray(v_owned).ravel())
        y = self.A.createVecLeft()
        self.A.mult(x, y)
        out = y.getArray().reshape(-1, 3).copy()
        x.destroy()
        y.destroy()
        return out

    def describe(self) -> str:
        """'matrix type:KSP+PC(factor package)'."""
        pc = self.ksp.getPC()
        s = f"{self.A.getType()}:{self.ksp.getType()}+{pc.getType()}"
        if pc.getType() in ("cholesky", "lu"):
            s += f"({pc.getFactorSolverType()})"
        return s

    def factor_stats(self) -> dict[str, float | str]:
        """What MUMPS did at the last factorisation: the ordering it actually used (a build
        without METIS or SCOTCH falls back to PORD when they are asked for, silently), the
        flops of the elimination and the entries of the factor. Empty for other solvers."""
        pc = self.ksp.getPC()
        if pc.getType() not in ("cholesky", "lu") or pc.getFactorSolverType() != "mumps":
            return {}
        F = pc.getFactorMatrix()
        return {"ordering": MUMPS_ORDERINGS.get(F.getMumpsInfog(7), str(F.getMumpsInfog(7))),
                "flops": F.getMumpsRinfog(3), "factor_entries": float(F.getMumpsInfog(29))}

    def destroy(self) -> None:
        self.ksp.destroy()
        if self.A is not None:
            self.A.destroy()


# Options this module put into PETSc's (process-wide) database, with the values they replaced,
# so that one run's scene options never leak into the next solver made in the same process.
_INSERTED: dict[str, str | None] = {}


def _apply(pairs: list[tuple[str, str]]) -> None:
    """Put (key, value) pairs under PREFIX into PETSc's database, after undoing earlier ones."""
    db = PETSc.Options(PREFIX)
    for k, before in _INSERTED.items():
        if before is None:
            if db.hasName(k):
                db.delValue(k)
        else:
            db[k] = before
    _INSERTED.clear()
    for k, v in pairs:
        if k not in _INSERTED:
            _INSERTED[k] = db.getString(k) if db.hasName(k) else None
        db[k] = v


def _parse_options(text: str) -> list[tuple[str, str]]:
    """'-a 1 -b -c x' -> [('a', '1'), ('b', ''), ('c', 'x')]; later keys override earlier."""
    words = text.split()
    out = []
    i = 0
    while i < len(words):
        w = words[i]
        if not w.startswith("-"):
            raise ValueError(f"solver.options: expected an option name at {w!r}")
        val = ""
        if i + 1 < len(words) and not _is_option(words[i + 1]):
            val = words[i + 1]
            i += 1
        out.append((w.lstrip("-"), val))
        i += 1
    return out


def _is_option(w: str) -> bool:
    if not w.startswith("-"):
        return False
    try:
        float(w)
        return False
    except ValueError:
        return True
