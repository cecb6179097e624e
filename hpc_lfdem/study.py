"""Studies: a grid of state points (φ, σ, μ, N, seed) run, analysed and plotted.

A study file (TOML):

    [study]
    name = "demo"
    base_scene = "demo_base.toml"   # relative to the study file ("" : the built-in default)
    transient = 0.5                 # strain discarded at the start of every run
    sample = 1.5                    # strain sampled after it (run.strain = transient + sample)
    ranks = 1                       # MPI ranks per point
    max_steps = 0                   # cap per run, all its steps resumes included (0: none);
                                    # a run stopped by it short of its strain is recorded as
                                    # jammed (η > jammed_viscosity) or else as capped
    jammed_viscosity = 1e5          # η/η0
    timeout = 0                     # wall seconds per point (0: none), then as max_steps
    [[grid]]                        # one or more sub-grids; the points are the union of
    phi = [0.76, 0.78]              # the products of their lists
    stress = [100.0]
    mu = [1.0]
    N = [500]
    seed = [1]

A workspace DIR holds study.toml and base_scene.toml (copies), points.txt (line k: the
point of array task k) and points/NAME/ per point (NAME from the parameters, e.g.
N500_phi0.7800_s100_mu1_seed1) with point.json (its parameters), run.h5, log.txt and
state.json (what the runner found: finished, jammed, capped, failed, stopped). analysis/ and
figures/ are written by `analyze` and `figures`.

Capped: a run stopped by max_steps short of its strain, η below jammed_viscosity. As
max_steps counts every step of the run, a resume would stop at once, so the point is not
rerun; it stays capped while the study's max_steps is at most the steps it has taken (raise
max_steps, or set it to 0, and `study run` continues it). `analyze` leaves capped seeds out
(a state point with none finished gets a row with status capped and a note, in no fit).

Stopping (`study run`): SIGTERM, SIGINT or SIGUSR1 to the runner is passed on, as SIGUSR1,
to every run or analysis it has started (they are child processes, each in its own session
so that a terminal's Ctrl-C reaches only the runner; SIGUSR1 because mpirun forwards it to
its ranks and not SIGTERM); the runner waits for them to end (a run stops at its next step
with a final snapshot and checkpoint, exit 75), starts no new point and exits 75 itself.
The next `study run` continues every point from its checkpoint. Exit codes of `study run`:
0 every point finished, jammed or capped, 75 stopped by a signal, 1 a point failed or is
left unfinished (its log.txt says why), 2 bad input.
"""
from __future__ import annotations

import csv
import itertools
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass

import numpy as np

from hpc_lfdem.cost import core_hours


STUDY_DEFAULTS = dict(name="study", base_scene="", transient=1.0, sample=2.0, ranks=1,
                      max_steps=0, jammed_viscosity=1e5, timeout=0.0)
GRID_KEYS = ("phi", "stress", "mu", "N", "seed")
EXIT_STOPPED = 75            # as `hpc-lfdem run`: stopped by a signal, run again to continue
STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGUSR1)
STOP_GRACE = 600.0           # seconds a child has, after its SIGUSR1, before SIGKILL


@dataclass(frozen=True)
class Point:
    N: int
    phi: float
    stress: float
    mu: float
    seed: int

    @property
    def name(self) -> str:
        return f"N{self.N}_phi{self.phi:.4f}_s{self.stress:g}_mu{self.mu:g}_seed{self.seed}"

    @property
    def group(self) -> tuple:
        """The state point without the seed (seeds of one group are combined)."""
        return (self.N, self.phi, self.stress, self.mu)

    def overrides(self, strain: float, max_steps: int = 0) -> list[str]:
        out = [f"particles.N={self.N}", f"particles.phi={self.phi!r}",
               f"flow.stress={self.stress!r}", f"contact.mu={self.mu!r}",
               f"particles.seed={self.seed}", f"run.strain={strain!r}"]
        if max_steps:
            out.append(f"run.max_steps={max_steps}")
        return out


# ---------------------------------------------------------------- the study file

def load_study(path: str) -> tuple[dict, list[Point]]:
    """(settings, points) of a study file; settings has the [study] keys with defaults."""
    with open(path, "rb") as fh:
        raw = tomllib.load(fh)
    unknown = set(raw) - {"study", "grid"}
    if unknown:
        raise ValueError(f"{path}: unknown blocks {sorted(unknown)} (allowed: study, grid)")
    settings = dict(STUDY_DEFAULTS)
    bad = set(raw.get("study", {})) - set(STUDY_DEFAULTS)
    if bad:
        raise ValueError(f"{path}: unknown [study] keys {sorted(bad)}")
    settings.update(raw.get("study", {}))
    grids = raw.get("grid", [])
    if isinstance(grids, dict):
        grids = [grids]
    if not grids:
        raise ValueError(f"{path}: no [[grid]] block")
    points: list[Point] = []
    for g in grids:
        extra = set(g) - set(GRID_KEYS)
        if extra:
            raise ValueError(f"{path}: unknown grid keys {sorted(extra)}")
        lists = [g.get(k, d) for k, d in zip(GRID_KEYS, ([0.76], [100.0], [1.0], [500], [1]))]
        lists = [v if isinstance(v, list) else [v] for v in lists]
        for phi, s, mu, n, seed in itertools.product(*lists):
            p = Point(int(n), float(phi), float(s), float(mu), int(seed))
            if p not in points:
                points.append(p)
    return settings, points


def init(study_file: str, workdir: str) -> list[Point]:
    """Create (or extend) the workspace of a study file; returns its points."""
    settings, points = load_study(study_file)
    os.makedirs(os.path.join(workdir, "points"), exist_ok=True)
    dst = os.path.join(workdir, "study.toml")
    if os.path.abspath(study_file) != os.path.abspath(dst):
        shutil.copyfile(study_file, dst)
    base = settings["base_scene"]
    base_dst = os.path.join(workdir, "base_scene.toml")
    if base:
        src = base if os.path.isabs(base) else os.path.join(os.path.dirname(
            os.path.abspath(study_file)), base)
        if os.path.abspath(src) != os.path.abspath(base_dst):
            shutil.copyfile(src, base_dst)
    elif not os.path.exists(base_dst):
        from hpc_lfdem.scene import DEFAULT_SCENE
        with open(base_dst, "w", encoding="utf-8") as fh:
            fh.write(DEFAULT_SCENE)
    from hpc_lfdem import scene as scene_mod     # every point must make a valid scene
    with open(base_dst, encoding="utf-8") as fh:
        base_text = fh.read()
    strain = settings["transient"] + settings["sample"]
    for p in points:
        scene_mod.load(base_text, p.overrides(strain))
        d = point_dir(workdir, p)
        os.makedirs(d, exist_ok=True)
        with open(os.path.join(d, "point.json"), "w", encoding="utf-8") as fh:
            json.dump(dict(asdict(p), name=p.name, strain=strain), fh, indent=1)
    with open(os.path.join(workdir, "points.txt"), "w", encoding="utf-8") as fh:
        fh.write("".join(p.name + "\n" for p in points))
    return points


def open_workspace(workdir: str) -> tuple[dict, list[Point]]:
    return load_study(os.path.join(workdir, "study.toml"))


def point_dir(workdir: str, p: Point) -> str:
    return os.path.join(workdir, "points", p.name)


# ---------------------------------------------------------------- state of a point

def _read_state(d: str) -> dict:
    try:
        with open(os.path.join(d, "state.json"), encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return {}


def _write_state(d: str, **state) -> None:
    tmp = os.path.join(d, "state.json.tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(state, fh, indent=1)
    os.replace(tmp, os.path.join(d, "state.json"))


def run_progress(path: str) -> dict:
    """What a run file holds: strain of the last snapshot, whether /rigidity covers every
    snapshot, the file's status ('unknown' without one), the mean η of the last 10% of
    rows, the steps taken (the last snapshot's). {} when the file cannot be read."""
    from hpc_lfdem.io.reader import open_run
    try:
        with open_run(path) as run:
            strains = run.snapshots.strains()
            rig = run.rigidity
            ts = run.timeseries
            eta = ts["viscosity"] if "viscosity" in ts else np.empty(0)
            tail = np.abs(eta[int(0.9 * eta.size):])     # a jammed packing's η flips sign
            tail = tail[np.isfinite(tail)]
            return dict(strain=float(np.max(np.abs(strains))) if strains.size else 0.0,
                        snapshots=int(strains.size),
                        rigidity=rig is not None and len(rig) == strains.size,
                        status=run.status,
                        # the last snapshot's step (a run ends on one); rows are fewer than
                        # steps with run.timeseries_every > 1
                        steps=run.snapshots[-1].step if strains.size else 0,
                        eta_tail=float(np.median(tail)) if tail.size else float("nan"))
    except (OSError, KeyError, ValueError):
        return {}


def capped(prog: dict, settings: dict) -> bool:
    """The run (run_progress) has taken the study's max_steps: a resume would stop at once."""
    steps = int(settings.get("max_steps") or 0)
    return steps > 0 and prog.get("steps", 0) >= steps


def point_status(workdir: str, p: Point, settings: dict) -> str:
    """new, unfinished (a run file short of its strain), simulated (needs rigidity),
    finished, jammed, capped (short of its strain at max_steps: module doc), failed."""
    return point_progress(workdir, p, settings)[0]


def point_progress(workdir: str, p: Point, settings: dict) -> tuple[str, dict]:
    """(point_status, run_progress of its run file: {} when not read)."""
    d = point_dir(workdir, p)
    state = _read_state(d).get("status")
    if state in ("finished", "jammed"):
        return state, {}
    path = os.path.join(d, "run.h5")
    if not os.path.exists(path):
        return ("failed" if state == "failed" else "new"), {}
    prog = run_progress(path)
    if not prog:
        return ("failed" if state == "failed" else "unfinished"), prog
    if prog["status"] == "jammed":
        return "jammed", prog
    target = settings["transient"] + settings["sample"]
    if prog["strain"] >= target * (1 - 1e-6):
        return ("finished" if prog["rigidity"] else "simulated"), prog
    if state == "failed":
        return "failed", prog
    if capped(prog, settings):           # re-judged from the file: max_steps may have grown
        return ("jammed" if prog["eta_tail"] > float(settings["jammed_viscosity"])
                else "capped"), prog
    return "unfinished", prog


# ---------------------------------------------------------------- running

def run_command(workdir: str, p: Point, settings: dict, resume: bool) -> list[str]:
    """The one place that builds a point's `hpc-lfdem run` arguments: continue the run file
    with `run --resume RUN.h5` when asked and it has a checkpoint, else run from the start
    (--overwrite)."""
    d = point_dir(workdir, p)
    out = os.path.join(d, "run.h5")
    strain = settings["transient"] + settings["sample"]
    if resume and os.path.exists(out) and any(os.path.exists(out + ext)
                                              for ext in (".ckpt", ".ckpt.prev")):
        # the loop's targets are the study's (a resume may change run.strain, max_steps)
        steps = int(settings.get("max_steps") or 0)
        return ["run", "--resume", out, "--quiet", "--set", f"run.strain={strain!r}",
                "--set", f"run.max_steps={steps}"]
    args = ["run", os.path.join(workdir, "base_scene.toml"), "-o", out, "--overwrite",
            "--quiet"]
    for o in p.overrides(strain, int(settings.get("max_steps") or 0)):
        args += ["--set", o]
    return args


def _launcher(ranks: int) -> list[str]:
    py = [sys.executable, "-m", "mpi4py", "-m", "hpc_lfdem.cli"]
    if ranks <= 1:
        return [sys.executable, "-m", "hpc_lfdem.cli"]
    return ["mpirun", "-n", str(ranks), "--oversubscribe", *py]


def _env() -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               NUMBA_NUM_THREADS="1")
    if os.geteuid() == 0:
        env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    return env


class Children:
    """The child processes (runs, analyses) of a runner and whether it was told to stop.
    `stop` is the signal handler: it asks every child to stop (SIGUSR1) and keeps new
    points from starting."""

    def __init__(self):
        self.procs: set[subprocess.Popen] = set()
        self.stopping = 0                # the signal that asked for the stop (0: none)

    def stop(self, signum, frame=None) -> None:
        self.stopping = signum
        for proc in list(self.procs):    # a copy: a worker may add or remove meanwhile
            _tell(proc)

    def run(self, cmd: list[str], log, timeout: float | None = None):
        """Run cmd to its end; its exit code, or 'timeout' when it ran out of time (it was
        then asked to stop, so it wrote its final snapshot and checkpoint)."""
        if self.stopping:
            return None
        # own session: a terminal's SIGINT goes to the runner only (which passes it on as
        # SIGUSR1: an mpirun given SIGINT would kill its ranks 1 s later)
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=_env(),
                                start_new_session=True)
        self.procs.add(proc)
        try:
            if self.stopping:            # a signal came between the check and the add
                _tell(proc)
            try:
                return proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                _tell(proc)
            try:
                proc.wait(timeout=STOP_GRACE)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            return "timeout"
        finally:
            if proc.poll() is None:      # the runner itself is going down (an exception)
                _tell(proc)
            self.procs.discard(proc)


def _tell(proc: subprocess.Popen) -> None:
    try:
        proc.send_signal(signal.SIGUSR1)
    except ProcessLookupError:
        pass


def run_point(workdir: str, p: Point, settings: dict, children: Children | None = None) -> str:
    """Bring one point to 'finished' (or jammed / capped / failed); returns its status, or
    'stopped' when the runner was told to stop (the point is then left to be continued)."""
    children = children or Children()
    status = point_status(workdir, p, settings)
    if status in ("finished", "jammed", "capped"):
        return status
    if children.stopping:
        return "stopped"
    d = point_dir(workdir, p)
    path = os.path.join(d, "run.h5")
    log = open(os.path.join(d, "log.txt"), "a", encoding="utf-8")
    t0 = time.time()
    try:
        if status != "simulated":
            cmd = _launcher(int(settings["ranks"])) + run_command(
                workdir, p, settings, resume=status == "unfinished")
            log.write(f"$ {' '.join(cmd)}\n")
            log.flush()
            timeout = float(settings.get("timeout") or 0) or None
            rc = children.run(cmd, log, timeout)
            if children.stopping:
                # whatever the code (75; or the signal's, if it came before the run had set
                # its handlers, when it had written nothing): continued from the files
                return _stopped(d, rc, t0)
            prog = run_progress(path)
            target = settings["transient"] + settings["sample"]
            if not prog or (rc != 0 and rc != "timeout"):
                _write_state(d, status="failed", returncode=rc, seconds=time.time() - t0)
                return "failed"
            if prog["status"] == "jammed" or (
                    prog["strain"] < target * (1 - 1e-6)
                    and prog["eta_tail"] > float(settings["jammed_viscosity"])):
                _write_state(d, status="jammed", strain=prog["strain"],
                             eta_tail=prog["eta_tail"], seconds=time.time() - t0)
                return "jammed"
            if prog["strain"] < target * (1 - 1e-6):
                # at max_steps a resume would stop at once: recorded, not looped over
                state = "capped" if capped(prog, settings) else "unfinished"
                _write_state(d, status=state, strain=prog["strain"], steps=prog["steps"],
                             eta_tail=prog["eta_tail"], seconds=time.time() - t0)
                return state
        cmd = _launcher(1) + ["rigidity", path]
        log.write(f"$ {' '.join(cmd)}\n")
        log.flush()
        rc = children.run(cmd, log)
        if children.stopping:            # the run file is as it was or complete (journal)
            return _stopped(d, rc, t0)
        if rc != 0:
            _write_state(d, status="failed", step="rigidity", returncode=rc)
            return "failed"
        _write_state(d, status="finished", seconds=time.time() - t0)
        return "finished"
    finally:
        log.close()


def _stopped(d: str, rc, t0: float) -> str:
    _write_state(d, status="stopped", returncode=rc, seconds=time.time() - t0)
    return "stopped"


class _Handlers:
    """Children.stop as the handler of the stop signals for a `with` block (main thread
    only: Python runs handlers there; elsewhere the caller's handlers stay)."""

    def __init__(self, children: Children):
        self.children, self.previous = children, {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in STOP_SIGNALS:
                self.previous[s] = signal.signal(s, self.children.stop)
        return self

    def __exit__(self, *exc):
        for s, h in self.previous.items():
            signal.signal(s, h)
        return False


def run_all(workdir: str, jobs: int | None = None, index: int | None = None,
            quiet: bool = False) -> dict[str, str]:
    """Run every point not finished (or only point `index` of points.txt), `jobs` at a time
    (default: the machine's cores over the ranks per point). Returns name -> status
    ('stopped' for the points a stop signal left unfinished: see the module's doc)."""
    settings, points = open_workspace(workdir)
    if index is not None:
        points = [points[index]]
    jobs = jobs or max(1, (os.cpu_count() or 1) // max(1, int(settings["ranks"])))
    todo = [p for p in points if point_status(workdir, p, settings) not in
            ("finished", "jammed", "capped")]
    out = {p.name: point_status(workdir, p, settings) for p in points}
    children = Children()

    def one(p):
        s = run_point(workdir, p, settings, children)
        if not quiet:
            print(f"{p.name}: {s}", flush=True)
        return p.name, s

    with _Handlers(children), ThreadPoolExecutor(max_workers=jobs) as pool:
        for name, s in pool.map(one, todo):
            out[name] = s
    if children.stopping and not quiet:
        print(f"study: stopped by {signal.Signals(children.stopping).name}; "
              f"continue with: hpc-lfdem study run {workdir}", file=sys.stderr, flush=True)
    return out


def status_table(workdir: str) -> list[tuple[str, str, float]]:
    """(name, point_status, strain reached) per point; the strain is that of the run file's
    last snapshot for an unfinished or capped point (else 0)."""
    settings, points = open_workspace(workdir)
    out = []
    for p in points:
        s, prog = point_progress(workdir, p, settings)
        out.append((p.name, s, prog.get("strain", 0.0) if s in ("unfinished", "capped")
                    else 0.0))
    return out


# ---------------------------------------------------------------- analysis

POINT_COLUMNS = ("N", "phi", "stress", "mu", "seeds", "snapshots", "strain_sampled",
                 "f_rig", "f_rig_err", "chi_rig", "chi_rig_err", "f_chi_corr", "tau_m", "mean_n",
                 "mean_n_err", "largest", "spanning", "eta", "eta_err", "eta_contact",
                 "eta_contact_err", "eta_repulsive", "eta_repulsive_err", "eta_hydro",
                 "eta_hydro_err", "shear_rate", "f_rig_chi2", "chi_rig_chi2", "eta_chi2",
                 "f_rig_block", "f_rig_block_ok", "chi_rig_block", "chi_rig_block_ok",
                 "eta_block", "eta_block_ok", "reliable", "thickening", "thickening_err",
                 "flow_state", "status", "note")


def analyze(workdir: str) -> dict:
    """Per state point (seeds combined) observables and the fits; writes
    analysis/points.csv, analysis/fits.csv and analysis/summary.h5. Returns
    dict(points=[rows], fits=[Fit], results={group: PointResult})."""
    from hpc_lfdem.analysis import point as point_mod
    from hpc_lfdem.analysis import summary
    settings, points = open_workspace(workdir)
    groups: dict[tuple, list[Point]] = {}
    for p in points:
        groups.setdefault(p.group, []).append(p)
    rows, results = [], {}
    for g, ps in sorted(groups.items()):
        st = [point_status(workdir, p, settings) for p in ps]
        done = [p for p, s in zip(ps, st) if s == "finished"]
        n_capped = st.count("capped")
        params = dict(N=g[0], phi=g[1], stress=g[2], mu=g[3], seeds=0)
        if "jammed" in st and not done:
            rows.append(dict(params, status="jammed", note=""))
            continue
        if n_capped and not done:
            # the fits take status 'finished' only
            rows.append(dict(params, status="capped", note=(
                f"{n_capped} seed(s) stopped at max_steps = {settings['max_steps']} short "
                "of the strain: not analysed, in no fit (raise max_steps and run again)")))
            continue
        if not done:
            continue
        res = point_mod.analyse_point([os.path.join(point_dir(workdir, p), "run.h5")
                                       for p in done], transient=settings["transient"])
        results[g] = res
        # a point at the edge of jamming: the flowing seeds' averages, and said so
        notes = [f"{st.count('jammed')} of {len(ps)} seeds jammed (the flowing seeds' "
                 "averages)"] if "jammed" in st else []
        notes += [f"{n_capped} capped seed(s) left out"] if n_capped else []
        rows.append(dict(res.row(), status="finished", note="; ".join(notes)))
    fits = summary.fit_all(rows, results)
    summary.flow_states(rows)
    out = os.path.join(workdir, "analysis")
    os.makedirs(out, exist_ok=True)
    summary.write_csv(os.path.join(out, "points.csv"), rows, POINT_COLUMNS)
    summary.write_csv(os.path.join(out, "fits.csv"), summary.fit_rows(fits),
                      summary.FIT_COLUMNS)
    summary.write_h5(os.path.join(out, "summary.h5"), rows, results, fits)
    return dict(points=rows, fits=fits, results=results)


def figures(workdir: str) -> list[str]:
    """All figures of the study into DIR/figures (analysis first if missing)."""
    from hpc_lfdem.figures import study_figures
    if not os.path.exists(os.path.join(workdir, "analysis", "summary.h5")):
        analyze(workdir)
    return study_figures.make_all(workdir)


# ---------------------------------------------------------------- command line

def add_parser(sub) -> None:
    p = sub.add_parser("study", help="grids of state points: init, run, status, analyze, "
                                     "figures")
    ss = p.add_subparsers(dest="action", metavar="ACTION")
    ss.required = True
    a = ss.add_parser("init", help="make the workspace DIR from a study file")
    a.add_argument("study_file")
    a.add_argument("dir")
    a = ss.add_parser("run", help="run the points not finished (continue unfinished ones)")
    a.add_argument("dir")
    a.add_argument("-j", "--jobs", type=int, default=None,
                   help="points at a time (default: cores / ranks per point)")
    a.add_argument("--index", type=int, default=None,
                   help="run only point INDEX of points.txt (a job array's task id)")
    a = ss.add_parser("status", help="state of every point and the estimated cost")
    a.add_argument("dir")
    a = ss.add_parser("analyze", help="observables per point and fits -> DIR/analysis")
    a.add_argument("dir")
    a = ss.add_parser("figures", help="figures -> DIR/figures")
    a.add_argument("dir")
    p.set_defaults(func=main)


def main(args) -> int:
    try:
        if args.action == "init":
            pts = init(args.study_file, args.dir)
            settings, _ = load_study(args.study_file)
            strain = settings["transient"] + settings["sample"]
            print(f"{len(pts)} points in {args.dir}; estimated {core_hours(pts, strain):.2f} "
                  "core-hours (hpc_lfdem/cost.py: steps per strain measured per state point, "
                  "low near jamming)")
        elif args.action == "run":
            res = run_all(args.dir, args.jobs, args.index)
            if "stopped" in res.values():
                return EXIT_STOPPED
            bad = [k for k, v in res.items() if v in ("failed", "unfinished")]
            return 1 if bad else 0
        elif args.action == "status":
            table = status_table(args.dir)
            settings, pts = open_workspace(args.dir)
            strain = settings["transient"] + settings["sample"]
            for name, s, reached in table:
                at = f"  strain {reached:.3g} of {strain:g}" if s == "unfinished" else ""
                if s == "capped":
                    at += (f"  strain {reached:.3g} of {strain:g} at max_steps = "
                           f"{settings['max_steps']} (raise it to continue)")
                print(f"{s:11s} {name}{at}")
            counts = {s: sum(1 for _, t, _ in table if t == s) for s in {r[1] for r in table}}
            todo = [(p, strain - r[2]) for p, r in zip(pts, table)
                    if r[1] not in ("finished", "jammed", "simulated", "capped")]
            left = core_hours([p for p, _ in todo], [g for _, g in todo])
            print("  ".join(f"{k}: {v}" for k, v in sorted(counts.items())),
                  f"| left: {left:.2f} core-hours (estimate)")
        elif args.action == "analyze":
            res = analyze(args.dir)
            print(f"{len(res['points'])} state points, {len(res['fits'])} fits -> "
                  f"{os.path.join(args.dir, 'analysis')}")
        elif args.action == "figures":
            for f in figures(args.dir):
                print(f)
    except BrokenPipeError:
        raise                       # the reader of our output left: cli.entry ends quietly
    except (ValueError, OSError) as exc:
        print(f"hpc-lfdem study: error: {exc}", file=sys.stderr)
        return 2
    return 0


def read_points_csv(path: str) -> list[dict]:
    """analysis/points.csv back as dicts of floats (strings kept where not numeric)."""
    out = []
    with open(path, newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            row = {}
            for k, v in r.items():
                try:
                    row[k] = float(v)
                except (TypeError, ValueError):
                    row[k] = v
            out.append(row)
    return out

