"""Writer of the run file. Rank 0 writes; every rank must call the methods (they gather).
Rows are sorted by global id, so the file does not depend on the number of ranks. The file is
flushed after each snapshot, so a run that dies keeps everything written up to its last one."""
from __future__ import annotations

import datetime
import os
import subprocess
import sys
import time

import h5py
import numpy as np
from mpi4py import MPI

import hpc_lfdem
from hpc_lfdem.parallel.reduce import allmax, allsum, gather_sorted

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
    `position` and `radius`. Raises ValueError naming the problem when they do not fit the
    scene (N, or a total particle area that gives another φ in the scene's box)."""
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
    except (OSError, KeyError, IndexError) as exc:
        raise ValueError(f"particles.init_file = {path!r}: cannot read position/radius "
                         f"({exc})") from None
    if pos.shape != (n, 2) or rad.shape != (n,):
        raise ValueError(f"particles.init_file = {path!r}: holds {len(rad)} particles, "
                         f"particles.N = {n}")
    if box is not None and not np.allclose(box, (lx, ly), rtol=1e-9):
        raise ValueError(f"particles.init_file = {path!r}: its box {box[0]:.6g} x {box[1]:.6g} "
                         f"differs from the scene's {lx:.6g} x {ly:.6g} (particles.phi, "
                         "box.aspect, particles.N must be those of the file)")
    got = float(np.pi * np.sum(rad**2) / (lx * ly))
    if abs(got - phi) > 1e-6 * phi:
        raise ValueError(f"particles.init_file = {path!r}: its radii give φ = {got:.6f} in the "
                         f"scene's box, particles.phi = {phi}")
    return pos % np.array([lx, ly]), rad


class RunWriter:
    def __init__(self, path: str, sim, overwrite: bool = False):
        self.sim, self.comm = sim, sim.comm
        self.rows: dict[str, list[float]] = {k: [] for k in TIMESERIES}
        self.n_snapshots = 0
        self.t0 = time.perf_counter()
        self.f = None
        prov = provenance(self.comm)
        if self.comm.rank == 0:
            if os.path.exists(path) and not overwrite:
                raise FileExistsError(f"{path} exists; choose another -o or pass --overwrite")
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
            f = h5py.File(path, "w")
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
            self.f = f

    def record(self, sol) -> None:
        """One time-series row for the last step (sol: the solution that moved it)."""
        sim = self.sim
        keys, state, fn, _ = sim.contacts()
        n_c, n_s = allsum(self.comm, [len(keys), int(np.sum(state == 3))])
        ov = allmax(self.comm, sim.max_overlap())
        if self.comm.rank != 0:
            return
        st = sol.stress_total
        rate = sol.shear_rate
        row = {"strain": sim.strain, "time": sim.time, "dt": sim.dt, "shear_rate": rate,
               "viscosity": st[1] / rate if rate != 0 else np.nan, "stress_total": st[1],
               "stress_contact": sol.stress_contact[1],
               "stress_repulsive": sol.stress_repulsive[1], "stress_hydro": sol.stress_hydro[1],
               "N1": st[0] - st[2], "N2": st[2], "pressure": -0.5 * (st[0] + st[2]),
               "n_contacts": n_c, "n_sliding": n_s, "max_overlap": ov,
               "solver_iterations": sim.solver.iterations,
               "solver_residual": sim.solver.residual, "imbalance": sim.imbalance,
               "wall": time.perf_counter() - self.t0}
        for k in TIMESERIES:
            self.rows[k].append(row[k])
        if len(self.rows["strain"]) >= 1024:
            self.flush_rows()
            self.f.flush()

    def flush_rows(self) -> None:
        if self.f is None or not self.rows["strain"]:
            return
        for k in TIMESERIES:
            d = self.f["timeseries"][k]
            n = d.shape[0]
            d.resize((n + len(self.rows[k]),))
            d[n:] = self.rows[k]
            self.rows[k] = []

    def snapshot(self, sol) -> None:
        """Write one snapshot (every rank calls; rank 0 writes) and flush the file."""
        sim = self.sim
        vel = sol.v[:sim.n].copy()
        vel[:, 0] += sol.shear_rate * sim.pos[:, 1]
        vel[:, 2] -= 0.5 * sol.shear_rate
        from hpc_lfdem.box import wrap
        pos, _ = wrap(sim.pos, sim.lx, sim.ly, sim.shift % sim.lx)
        parts = gather_sorted(self.comm, sim.gid, pos, sim.radius, vel)
        keys, state, fn, ft = sim.contacts()
        cons = gather_sorted(self.comm, keys, state, fn, ft)
        if self.comm.rank != 0:
            return
        # Written aside and moved into /snapshots when complete, so a run killed mid-write
        # leaves no half snapshot where readers look (only /snapshot_incomplete).
        if "snapshot_incomplete" in self.f:
            del self.f["snapshot_incomplete"]
        g = self.f.create_group("snapshot_incomplete")
        _, pos, rad, vel = parts
        g["position"], g["radius"] = pos, rad
        g["velocity"], g["omega"] = vel[:, :2], vel[:, 2]
        k, state, fn, ft = cons
        g["contact_i"], g["contact_j"] = k[:, 0].astype(np.int64), k[:, 1].astype(np.int64)
        g["contact_state"] = state.astype(np.int8)
        g["force_normal"], g["force_tangential"] = fn, ft
        for name, val in (("strain", sim.strain), ("time", sim.time),
                          ("shear_shift", sim.shift % sim.lx), ("step", sim.steps)):
            g.attrs[name] = val
        self.f.move("snapshot_incomplete", f"snapshots/{self.n_snapshots:06d}")
        self.n_snapshots += 1
        self.flush_rows()
        self.f.flush()

    def close(self) -> None:
        if self.f is not None:
            self.flush_rows()
            self.f.close()
            self.f = None
