"""Writer of the run file. Rank 0 writes; every rank must call the methods (they gather).
Rows are sorted by global id, so the file does not depend on the number of ranks. The file is
open only while a write session runs (see RunWriter), so the file can be read while the run
goes on; each session is crash-safe (io/journal.py), so a run that dies, even by kill -9,
keeps everything written up to its last completed session."""
from __future__ import annotations

import datetime
import errno
import os
import socket
import subprocess
import sys
import time

import h5py
import numpy as np
from mpi4py import MPI

import hpc_lfdem
from hpc_lfdem.io import checkpoint, journal
from hpc_lfdem.parallel.reduce import allmax, allsum, gather_sorted
from hpc_lfdem.preflight import check_particles

TIMESERIES = ("strain", "time", "dt", "shear_rate", "viscosity", "stress_total",
              "stress_contact", "stress_repulsive", "stress_hydro", "N1", "N2", "pressure",
              "n_contacts", "n_sliding", "max_overlap", "solver_iterations", "solver_residual",
              "imbalance", "wall")


def provenance(comm: MPI.Comm) -> dict[str, str | int]:
    from petsc4py import PETSc
    here = os.path.dirname(os.path.abspath(hpc_lfdem.__file__))
    try:
        commit = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True,
                                text=True, timeout=5).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    return {"version": hpc_lfdem.__version__, "git_commit": commit,
            "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
            "mpi": MPI.Get_library_version().replace("\x00", "").strip().splitlines()[0],
            "ranks": comm.size,
            "command_line": " ".join(sys.argv),
            "started": datetime.datetime.now(datetime.timezone.utc).isoformat()}


def read_initial(path: str, n: int, phi: float, lx: float,
                 ly: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, 2) and radii (N,) from a run file's last snapshot or an .npz file with
    `position` and `radius`, as stored (wrap them with read_shift's shift). Raises ValueError
    naming the problem when they do not fit the scene (N, finite positions, radii > 0, or a
    total particle area that gives another φ in the scene's box)."""
    box = None
    try:
        if path.endswith(".npz"):
            with np.load(path) as z:
                pos, rad = np.asarray(z["position"], float), np.asarray(z["radius"], float)
                box = tuple(z["box"]) if "box" in z else None
        else:
            with h5py.File(path, "r") as f:
                last = sorted(f["snapshots"])[-1]
                pos = f["snapshots"][last]["position"][...]
                rad = f["snapshots"][last]["radius"][...]
                box = (float(f["box"].attrs["Lx"]), float(f["box"].attrs["Ly"]))
    except (OSError, KeyError, IndexError, ValueError) as exc:
        raise ValueError(f"particles.init_file = {path!r}: cannot read position/radius "
                         f"({exc})") from None
    if pos.shape != (n, 2) or rad.shape != (n,):
        raise ValueError(f"particles.init_file = {path!r}: holds {len(rad)} particles, "
                         f"particles.N = {n}")
    check_particles(f"particles.init_file = {path!r}", pos, rad)
    if box is not None and not np.allclose(box, (lx, ly), rtol=1e-9):
        raise ValueError(f"particles.init_file = {path!r}: its box {box[0]:.6g} x {box[1]:.6g} "
                         f"differs from the scene's {lx:.6g} x {ly:.6g} (particles.phi, "
                         "box.aspect, particles.N must be those of the file)")
    got = float(np.pi * np.sum(rad**2) / (lx * ly))
    if abs(got - phi) > 1e-6 * phi:
        raise ValueError(f"particles.init_file = {path!r}: its radii give φ = {got:.6f} in the "
                         f"scene's box, particles.phi = {phi}")
    return pos, rad


def read_shift(path: str) -> float:
    """The Lees–Edwards shift of the configuration read_initial takes: a run file's last
    snapshot's `shear_shift` (in [0, Lx)), an .npz's optional `shear_shift`, else 0. A
    configuration taken from a sheared run is only valid with its shift."""
    try:
        if path.endswith(".npz"):
            with np.load(path) as z:
                return float(z["shear_shift"]) if "shear_shift" in z else 0.0
        with h5py.File(path, "r") as f:
            last = sorted(f["snapshots"])[-1]
            return float(f["snapshots"][last].attrs["shear_shift"])
    except (OSError, KeyError, IndexError, ValueError) as exc:
        raise ValueError(f"particles.init_file = {path!r}: cannot read the shear shift "
                         f"({exc})") from None


class WriteError(OSError):
    """Writing the run file (or its checkpoint) failed; the message names the file and the
    cause. Raised on every rank."""


# Rows are kept in memory and written in one session every ROWS_PER_WRITE rows, at every
# snapshot and checkpoint, and when the run loop asks (run_control: every few seconds).
ROWS_PER_WRITE = 1024


def _reserve(path: str, nbytes: int) -> None:
    """Make room for a write session of about nbytes: extend the file by that much
    (posix_fallocate) before HDF5 touches it, so that a full disk or quota is found here,
    with the file as the last session left it; HDF5 cuts the unused tail at close."""
    fd = os.open(path, os.O_RDWR)
    try:
        os.posix_fallocate(fd, os.fstat(fd).st_size, nbytes)
    except OSError as exc:
        if exc.errno in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
            return                                  # file system without fallocate
        raise
    finally:
        os.close(fd)


class RunWriter:
    """The run file of one run. Rank 0 writes; every rank calls the methods (they gather and
    agree on failures). The file is opened only for each write session and closed after it,
    without HDF5's file locking, so other processes can open it while the run goes on.
    Sessions are journaled (io/journal.py): a crash at any moment leaves the file as a
    session left it (or a journal that the next session or a resume replays). A failing
    session raises WriteError on every rank and leaves the file as the previous one did.

    `resume`: {'n_rows', 'n_snapshots'} of a checkpoint: continue in the existing file, cut
    back to those rows and snapshots (what was written after the checkpoint is repeated)."""

    def __init__(self, path: str, sim, overwrite: bool = False, resume: dict | None = None):
        self.path, self.sim, self.comm = path, sim, sim.comm
        self.rows: dict[str, list[float]] = {k: [] for k in TIMESERIES}
        self.pending = 0                 # rows not yet in the file (counted on every rank)
        self.n_snapshots = 0
        self.t0 = time.perf_counter()
        self.n_rows = 0                  # rows in the file
        self.status = "running"
        prov = provenance(self.comm)
        err = None
        if self.comm.rank == 0:
            try:
                if resume is None:
                    self._create(path, overwrite, prov)
                else:
                    self._reopen(path, resume, prov)
            except (OSError, RuntimeError, KeyError, ValueError) as exc:
                err = _describe(path, exc)
        err = self.comm.bcast(err, root=0)
        if err:
            raise WriteError(err)
        self.n_rows, self.n_snapshots = self.comm.bcast((self.n_rows, self.n_snapshots), 0)

    def _create(self, path: str, overwrite: bool, prov: dict) -> None:
        sim = self.sim
        if os.path.exists(path) and not overwrite:
            raise FileExistsError(errno.EEXIST, f"{path} exists; choose another -o or pass "
                                  "--overwrite")
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        # a previous run's checkpoints and journal must not be taken for this run's
        for old in (*checkpoint.paths(path), path + journal.SUFFIX):
            if os.path.exists(old):
                os.remove(old)
        # made aside and renamed: a run killed here leaves no half file to block a rerun
        with h5py.File(path + ".new", "w", locking=False) as f:
            sc = f.create_group("scene")
            sc.attrs["text"] = sim.scene.text
            for k, v in sim.scene.flat().items():
                sc.attrs[k] = v
            pr = f.create_group("provenance")
            for k, v in prov.items():
                pr.attrs[k] = v
            bx = f.create_group("box")
            bx.attrs["Lx"], bx.attrs["Ly"] = sim.lx, sim.ly
            ts = f.create_group("timeseries")
            for k in TIMESERIES:
                ts.create_dataset(k, shape=(0,), maxshape=(None,), dtype="f8", chunks=(4096,))
            f.create_group("snapshots")
            self._stamp(f)
        os.replace(path + ".new", path)

    def _reopen(self, path: str, resume: dict, prov: dict) -> None:
        n_rows, n_snap = int(resume["n_rows"]), int(resume["n_snapshots"])
        journal.recover(path)                    # a session cut after its journal
        _reserve(path, 1 << 16)
        with journal.Session(path) as f:
            ts = f["timeseries"]
            have = min(ts[k].shape[0] for k in TIMESERIES)
            if have < n_rows:
                raise ValueError(f"{path} holds {have} time-series rows, its checkpoint "
                                 f"{n_rows}: the run file is older than the checkpoint")
            for k in TIMESERIES:                # rows written after the checkpoint go
                ts[k].resize((n_rows,))
            if n_rows:                          # wall time counts on across the resume
                self.t0 -= float(ts["wall"][n_rows - 1])
            for name in sorted(f["snapshots"]):
                if int(name) >= n_snap:
                    del f["snapshots"][name]
            if "snapshot_incomplete" in f:
                del f["snapshot_incomplete"]
            sc = f["scene"]                     # a resume may change the run.* keys
            sc.attrs["text"] = self.sim.scene.text
            for key, v in self.sim.scene.flat().items():
                sc.attrs[key] = v
            pr = f["provenance"]
            k = int(pr.attrs.get("resumes", 0)) + 1
            pr.attrs["resumes"] = k
            pr.attrs[f"resume_{k}"] = (f"{prov['started']} on {prov['ranks']} ranks at step "
                                       f"{self.sim.steps}: {prov['command_line']}")
            self._stamp(f)
        self.n_rows, self.n_snapshots = n_rows, n_snap

    def _stamp(self, f) -> None:
        """Root attributes a reader uses to tell a live run from a dead one (`status`)."""
        sim = self.sim
        f.attrs["status"] = self.status
        f.attrs["status_message"] = getattr(self, "status_message", "")
        f.attrs["heartbeat"] = time.time()          # seconds since the epoch, UTC
        f.attrs["host"] = socket.gethostname()
        f.attrs["pid"] = os.getpid()
        f.attrs["strain"] = sim.strain
        f.attrs["step"] = sim.steps
        f.attrs["target_strain"] = sim.scene.run.strain

    def _session(self, fill, nbytes: int) -> None:
        """One write session on rank 0 (fill(f) writes), then every rank learns whether it
        worked. Collective."""
        err = None
        if self.comm.rank == 0:
            try:
                _reserve(self.path, 2 * nbytes + (1 << 16))
                with journal.Session(self.path) as f:   # all of it reaches the file, or none
                    fill(f)
                    self._stamp(f)
            except Exception as exc:                # noqa: BLE001 - reported to every rank
                err = _describe(self.path, exc)
        err = self.comm.bcast(err, root=0)
        if err:
            raise WriteError(err)

    def record(self, sol) -> None:
        """One time-series row for the last step (sol: the solution that moved it)."""
        sim = self.sim
        keys, state, fn, _ = sim.contacts()
        n_c, n_s = allsum(self.comm, [len(keys), int(np.sum(state == 3))])
        ov = allmax(self.comm, sim.max_overlap())
        self.pending += 1
        if self.comm.rank == 0:
            st = sol.stress_total
            rate = sol.shear_rate
            row = {"strain": sim.strain, "time": sim.time, "dt": sim.dt, "shear_rate": rate,
                   "viscosity": st[1] / rate if rate != 0 else np.nan, "stress_total": st[1],
                   "stress_contact": sol.stress_contact[1],
                   "stress_repulsive": sol.stress_repulsive[1],
                   "stress_hydro": sol.stress_hydro[1],
                   "N1": st[0] - st[2], "N2": st[2], "pressure": -0.5 * (st[0] + st[2]),
                   "n_contacts": n_c, "n_sliding": n_s, "max_overlap": ov,
                   "solver_iterations": sim.solver.iterations,
                   "solver_residual": sim.solver.residual, "imbalance": sim.imbalance,
                   "wall": time.perf_counter() - self.t0}
            for k in TIMESERIES:
                self.rows[k].append(row[k])
        if self.pending >= ROWS_PER_WRITE:
            self.flush()

    def _write_rows(self, f) -> None:
        if not self.rows["strain"]:
            return
        for k in TIMESERIES:
            d = f["timeseries"][k]
            n = d.shape[0]
            d.resize((n + len(self.rows[k]),))
            d[n:] = self.rows[k]

    def _rows_written(self) -> None:
        self.n_rows += self.pending
        self.pending = 0
        self.rows = {k: [] for k in TIMESERIES}

    def flush(self) -> None:
        """Write the buffered rows and the status (a heartbeat). Collective."""
        self._session(self._write_rows, 8 * len(TIMESERIES) * self.pending)
        self._rows_written()

    def flush_rows(self) -> None:       # the old name
        self.flush()

    def set_status(self, status: str) -> None:
        """Store the run's status (running, finished, stopped, jammed, failed) with the
        buffered rows. Collective."""
        self.status = status
        self.flush()

    def snapshot(self, sol, reason: str = "") -> None:
        """Write one snapshot (every rank calls; rank 0 writes) with the buffered rows."""
        sim = self.sim
        vel = sol.v[:sim.n].copy()
        vel[:, 0] += sol.shear_rate * sim.pos[:, 1]
        vel[:, 2] -= 0.5 * sol.shear_rate
        from hpc_lfdem.box import wrap
        pos, _ = wrap(sim.pos, sim.lx, sim.ly, sim.shift % sim.lx)
        parts = gather_sorted(self.comm, sim.gid, pos, sim.radius, vel)
        keys, state, fn, ft = sim.contacts()
        cons = gather_sorted(self.comm, keys, state, fn, ft)
        name = f"snapshots/{self.n_snapshots:06d}"

        def fill(f):
            self._write_rows(f)
            # Written aside and moved into /snapshots when complete, so a run killed
            # mid-write leaves no half snapshot where readers look.
            if "snapshot_incomplete" in f:
                del f["snapshot_incomplete"]
            g = f.create_group("snapshot_incomplete")
            _, p, rad, v = parts
            g["position"], g["radius"] = p, rad
            g["velocity"], g["omega"] = v[:, :2], v[:, 2]
            k, st_, fn_, ft_ = cons
            g["contact_i"], g["contact_j"] = k[:, 0].astype(np.int64), k[:, 1].astype(np.int64)
            g["contact_state"] = st_.astype(np.int8)
            g["force_normal"], g["force_tangential"] = fn_, ft_
            for a, val in (("strain", sim.strain), ("time", sim.time),
                           ("shear_shift", sim.shift % sim.lx), ("step", sim.steps)):
                g.attrs[a] = val
            if reason:
                g.attrs["reason"] = reason
            f.move("snapshot_incomplete", name)

        nbytes = 0
        if self.comm.rank == 0:
            nbytes = sum(a.nbytes for a in parts) + sum(a.nbytes for a in cons) + 4096
        self._session(fill, nbytes + 8 * len(TIMESERIES) * self.pending)
        self._rows_written()
        self.n_snapshots += 1

    def mark_failed(self) -> None:
        """Best effort, rank 0 alone, no collective (another rank may be the one that
        failed): status 'failed' in the run file. Never raises."""
        if self.comm.rank != 0:
            return
        try:
            with journal.Session(self.path) as f:
                f.attrs["status"] = "failed"
                f.attrs["heartbeat"] = time.time()
        except Exception:                           # noqa: BLE001
            pass

    def close(self) -> None:
        """Write what is buffered (collective). Nothing stays open between sessions."""
        if self.pending:
            self.flush()


def _describe(path: str, exc: BaseException) -> str:
    """'PATH: cause' with the errno name when there is one (ENOSPC, EDQUOT, EACCES, ...)."""
    code = getattr(exc, "errno", None)
    text = getattr(exc, "strerror", None) or str(exc)
    if code is None and "No space left" in str(exc):
        code = errno.ENOSPC
    name = errno.errorcode.get(code, "") if isinstance(code, int) else ""
    return f"cannot write {path}: {text}" + (f" ({name})" if name else "")
