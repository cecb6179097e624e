"""Strong and weak scaling of the engine over MPI ranks, with the halo size and the time spent
in the engine's own communication (migration, ghost exchange, reductions) per step.

Cases: strong scaling at each N of --sizes for each rank count of --ranks, and weak scaling
at --per-rank particles per rank (N = per_rank × P). Physics as scripts/bench_step.py: the
default scene (φ = 0.76, σ = 100 stress control, μ = 1, kn = 1e4, tangential lubrication,
repulsion), disp_max = 2e-3, solver MUMPS Cholesky (the default).

Each case: build, a warm-up of --warm steps (numba compilation, first factorisation, start-up
transient), then --repeats windows of --steps steps. A window's time per step is the wall time
between barriers; phase times are the slowest rank's. Every number reported is the median
over the windows (the machine may be shared and noisy).

Columns: ms/step, speed-up and parallel efficiency against 1 rank at the same N (strong) or at
the same N per rank (weak); solve = MUMPS factorisation + 2 solves (its own communication
included); comm = SlabDomain.migrate/rebalance/build_ghosts/forward + allsum/allmax, including
time waiting for the slowest rank; ghosts = ghost particles per rank (mean), of which 'remote'
came from other ranks (the rest are periodic images of the rank's own particles); halo% =
ghosts / owned particles.

Run (the script starts itself under mpirun for each rank count):

    .venv/bin/python scripts/bench_scaling.py --ranks 1 2 --sizes 2000 8000 --per-rank 4000

On a cluster, launch each rank count yourself (`srun -n 64 python scripts/bench_scaling.py
--sizes 64000 --per-rank 2000`): when started under MPI with more than one rank the script
measures that rank count only and appends its rows to --json; then render the table and plot
from all rows with `python scripts/bench_scaling.py --report`.
Outputs: bench_results/scaling.txt (table), bench_results/scaling.json (rows),
bench_results/scaling.png (plot, when matplotlib can be imported).
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time

import numpy as np

SCENE = ["particles.phi=0.76", "flow.stress=100.0", "contact.mu=1.0", "run.disp_max=2e-3"]
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


# ------------------------------------------------------------------ worker (inside MPI)
def _timed(fn, acc, key):
    def wrapper(*a, **k):
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            acc[key] += time.perf_counter() - t
    return wrapper


def measure(n: int, comm, warm: int, steps: int, repeats: int, extra: list[str]) -> dict:
    from hpc_lfdem import scene
    from hpc_lfdem import simulation as simmod
    from hpc_lfdem.simulation import Simulation

    sc = scene.load(None, [f"particles.N={n}"] + SCENE + extra)
    t0 = time.perf_counter()
    sim = Simulation(sc, comm)
    t_build = time.perf_counter() - t0
    acc = {"migrate": 0.0, "ghosts": 0.0, "forward": 0.0, "reduce": 0.0}
    d = sim.domain
    d.migrate = _timed(d.migrate, acc, "migrate")
    d.rebalance = _timed(d.rebalance, acc, "migrate")
    d.build_ghosts = _timed(d.build_ghosts, acc, "ghosts")
    d.forward = _timed(d.forward, acc, "forward")
    simmod.allsum = _timed(simmod.allsum, acc, "reduce")
    simmod.allmax = _timed(simmod.allmax, acc, "reduce")
    t0 = time.perf_counter()
    for _ in range(warm):
        sim.step()
    t_warm = time.perf_counter() - t0
    windows = []
    for _ in range(repeats):
        for k in acc:
            acc[k] = 0.0
        sim.timers.clear()
        reb0, ghosts, remote, owned = sim.rebuilds, [], [], []
        comm.Barrier()
        t0 = time.perf_counter()
        for _ in range(steps):
            sim.step()
            ghosts.append(sim.ghosts.n)
            # ghosts whose source came from another rank (on one rank all are own images)
            remote.append(int(np.sum(sim.ghosts.src >= sim.n)) if comm.size > 1 else 0)
            owned.append(sim.n)
        comm.Barrier()
        wall = (time.perf_counter() - t0) / steps
        local = np.array([sum(acc.values()), acc["migrate"], acc["ghosts"], acc["forward"],
                          acc["reduce"], sim.timers["solve"], sim.timers["assembly"],
                          sim.timers["neighbours"]]) / steps
        slow = np.empty_like(local)
        comm.Allreduce(local, slow, op=_max_op())
        g_local = np.array([np.mean(ghosts), np.mean(remote), np.mean(owned)])
        g = np.empty_like(g_local)
        comm.Allreduce(g_local, g)
        g /= comm.size
        windows.append({"wall": wall, "comm": slow[0], "migrate": slow[1], "ghosts_t": slow[2],
                        "forward": slow[3], "reduce": slow[4], "solve": slow[5],
                        "assembly": slow[6], "rebuild": slow[7], "ghosts": g[0],
                        "remote": g[1], "owned": g[2],
                        "rebuilds": (sim.rebuilds - reb0) / steps})
    med = {k: float(np.median([w[k] for w in windows])) for k in windows[0]}
    med["wall_all"] = [w["wall"] for w in windows]
    med.update(N=n, ranks=comm.size, build_s=t_build, warm_s=t_warm, steps=steps,
               repeats=repeats, solver=sim.solver.describe(), lx=sim.lx, ly=sim.ly,
               reach=sim.reach)
    sim.solver.destroy()
    return med


def _max_op():
    from mpi4py import MPI
    return MPI.MAX


def worker(a) -> None:
    from mpi4py import MPI
    comm = MPI.COMM_WORLD
    p = comm.size
    cases = sorted(set([n for n in a.sizes] + ([a.per_rank * p] if a.per_rank else [])))
    for n in cases:
        row = measure(n, comm, a.warm, a.steps, a.repeats, a.set)
        row["kind"] = ",".join(k for k, ok in (("strong", n in a.sizes),
                                               ("weak", a.per_rank and n == a.per_rank * p))
                               if ok)
        if comm.rank == 0:
            print(f"  P={p:3d} N={n:6d}  {1e3 * row['wall']:8.1f} ms/step  "
                  f"(windows {', '.join(f'{1e3 * w:.1f}' for w in row['wall_all'])})  "
                  f"comm {1e3 * row['comm']:.2f} ms  solve {1e3 * row['solve']:.1f} ms  "
                  f"ghosts {row['ghosts']:.0f}", flush=True)
            with open(a.json, "a") as fh:
                fh.write(json.dumps(row) + "\n")


# ------------------------------------------------------------------ driver and report
def launched_under_mpi() -> bool:
    for k in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS"):
        if int(os.environ.get(k, "1") or 1) > 1:
            return True
    return False


def drive(a) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(a.json)), exist_ok=True)
    if not a.append and os.path.exists(a.json):
        os.remove(a.json)
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env.setdefault("MKL_NUM_THREADS", "1")
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    for p in a.ranks:
        cmd = shlex.split(a.launcher) + ["-n", str(p)] + [sys.executable, "-m", "mpi4py",
                                                         os.path.abspath(__file__), "--worker"]
        cmd += sum((["--sizes"] + [str(n) for n in a.sizes],
                    ["--per-rank", str(a.per_rank)], ["--warm", str(a.warm)],
                    ["--steps", str(a.steps)], ["--repeats", str(a.repeats)],
                    ["--json", a.json]), [])
        for s in a.set:
            cmd += ["--set", s]
        print(f"# {' '.join(cmd)}", flush=True)
        subprocess.run(cmd, env=env, check=True, cwd=ROOT)
    report(a)


def report(a) -> None:
    with open(a.json) as fh:
        rows = [json.loads(line) for line in fh if line.strip()]
    by = {(r["N"], r["ranks"]): r for r in rows}
    head = (f"{'kind':6} {'N':>6} {'P':>4} {'N/P':>6} {'ms/step':>9} {'speedup':>8} "
            f"{'eff':>5} {'solve':>7} {'assem':>6} {'rebld':>6} {'comm':>6} {'comm%':>6} "
            f"{'ghosts':>7} {'remote':>7} {'halo%':>6} {'rb/step':>7}")
    lines = ["# bench_scaling: " + " ".join(SCENE + a.set) + f"; warm-up {a.warm} steps, "
             f"median of {rows[0]['repeats'] if rows else '?'} windows of "
             f"{rows[0]['steps'] if rows else '?'} steps; times in ms per step; "
             f"solver {rows[0]['solver'] if rows else '?'}",
             "# machine: " + machine(), head]
    for kind in ("strong", "weak"):
        sel = sorted([r for r in rows if kind in r["kind"]], key=lambda r: (
            r["N"] if kind == "strong" else r["N"] // r["ranks"], r["ranks"]))
        for r in sel:
            base = by.get((r["N"], 1)) if kind == "strong" else by.get((r["N"] // r["ranks"], 1))
            sp = base["wall"] / r["wall"] if base else float("nan")
            eff = sp / r["ranks"] if kind == "strong" else sp
            lines.append(
                f"{kind:6} {r['N']:6d} {r['ranks']:4d} {r['N'] // r['ranks']:6d} "
                f"{1e3 * r['wall']:9.2f} {sp:8.2f} {eff:5.2f} {1e3 * r['solve']:7.2f} "
                f"{1e3 * r['assembly']:6.2f} {1e3 * r['rebuild']:6.2f} {1e3 * r['comm']:6.2f} "
                f"{100 * r['comm'] / r['wall']:6.1f} {r['ghosts']:7.0f} {r['remote']:7.0f} "
                f"{100 * r['ghosts'] / r['owned']:6.1f} {r['rebuilds']:7.3f}")
    lines.append("# comm = migrate+rebalance+build_ghosts+forward+allsum/allmax (slowest rank, "
                 "waiting included; the solver's own MPI traffic is inside 'solve')")
    text = "\n".join(lines) + "\n"
    print(text, end="")
    out = os.path.join(os.path.dirname(os.path.abspath(a.json)), "scaling.txt")
    with open(a.out or out, "w") as fh:
        fh.write(text)
    plot(rows, os.path.splitext(a.out or out)[0] + ".png")


def machine() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            model = next((ln.split(":", 1)[1].strip() for ln in fh if "model name" in ln), "?")
    except OSError:
        model = "?"
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return f"{os.cpu_count()} cores ({model}), load average {load:.1f} at report time"


def plot(rows, path) -> None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("# matplotlib not available: no plot")
        return
    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    for n in sorted({r["N"] for r in rows if "strong" in r["kind"]}):
        sel = sorted([r for r in rows if r["N"] == n and "strong" in r["kind"]],
                     key=lambda r: r["ranks"])
        p = np.array([r["ranks"] for r in sel])
        t = np.array([1e3 * r["wall"] for r in sel])
        line, = ax[0].loglog(p, t, "o-", label=f"N={n}")
        ax[0].loglog(p, t[0] * p[0] / p, ":", color=line.get_color())
    ax[0].set(xlabel="ranks", ylabel="ms / step", title="strong scaling (dotted: ideal)")
    ax[0].legend()
    weak = sorted([r for r in rows if "weak" in r["kind"]], key=lambda r: r["ranks"])
    if weak:
        ax[1].plot([r["ranks"] for r in weak], [1e3 * r["wall"] for r in weak], "o-",
                   label="total")
        ax[1].plot([r["ranks"] for r in weak], [1e3 * r["solve"] for r in weak], "s--",
                   label="solve")
        ax[1].plot([r["ranks"] for r in weak], [1e3 * r["comm"] for r in weak], "^--",
                   label="comm")
        ax[1].set(xlabel="ranks", ylabel="ms / step",
                  title=f"weak scaling, N/P = {weak[0]['N'] // weak[0]['ranks']}")
        ax[1].legend()
    for n in sorted({r["N"] for r in rows}):
        sel = sorted([r for r in rows if r["N"] == n], key=lambda r: r["ranks"])
        ax[2].plot([r["ranks"] for r in sel], [100 * r["ghosts"] / r["owned"] for r in sel],
                   "o-", label=f"halo N={n}")
        ax[2].plot([r["ranks"] for r in sel], [100 * r["comm"] / r["wall"] for r in sel],
                   "x--", label=f"comm N={n}")
    ax[2].set(xlabel="ranks", ylabel="%", title="halo (ghosts/owned) and comm share")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"# plot: {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--sizes", type=int, nargs="+", default=[2000, 8000],
                    help="strong-scaling N")
    ap.add_argument("--per-rank", type=int, default=4000, help="weak-scaling N per rank (0: none)")
    ap.add_argument("--warm", type=int, default=30, help="warm-up steps")
    ap.add_argument("--steps", type=int, default=40, help="steps per measured window")
    ap.add_argument("--repeats", type=int, default=5, help="windows; medians are reported")
    ap.add_argument("--set", action="append", default=[], help="extra scene overrides")
    ap.add_argument("--launcher", default="mpirun --oversubscribe",
                    help="command that takes '-n P' (e.g. 'srun', 'mpiexec')")
    ap.add_argument("--json", default=os.path.join(ROOT, "bench_results", "scaling.json"))
    ap.add_argument("--out", default=None, help="table path (default next to --json)")
    ap.add_argument("--append", action="store_true", help="keep earlier rows in --json")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--report", action="store_true", help="only render table and plot")
    a = ap.parse_args()
    if a.report:
        report(a)
    elif a.worker or launched_under_mpi():
        worker(a)
    else:
        drive(a)


if __name__ == "__main__":
    main()
