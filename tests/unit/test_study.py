"""The study workflow end to end on a miniature (studies/mini.toml: N = 40, 3 φ × 2 μ,
strain 0.1), then what its parts promise: finished points skipped, jammed points recorded,
the Python quickstart of the README."""
import csv
import importlib.util
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from hpc_lfdem import cli, study

HERE = os.path.dirname(os.path.abspath(__file__))
STUDIES = os.path.join(HERE, "..", "..", "studies")


@pytest.fixture(scope="module")
def mini(tmp_path_factory):
    ws = str(tmp_path_factory.mktemp("study") / "ws")
    assert cli.main(["study", "init", os.path.join(STUDIES, "mini.toml"), ws]) == 0
    assert cli.main(["study", "run", ws, "-j", "2"]) == 0
    return ws


def test_mini_study_end_to_end(mini):
    settings, points = study.open_workspace(mini)
    assert len(points) == 6
    with open(os.path.join(mini, "points.txt")) as fh:
        assert [ln.strip() for ln in fh] == [p.name for p in points]
    for p in points:
        assert study.point_status(mini, p, settings) == "finished"
        with open(os.path.join(study.point_dir(mini, p), "point.json")) as fh:
            meta = json.load(fh)
        assert meta["phi"] == p.phi and meta["strain"] == pytest.approx(0.1)
    assert cli.main(["study", "analyze", mini]) == 0
    with open(os.path.join(mini, "analysis", "points.csv")) as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 and all(r["status"] == "finished" for r in rows)
    assert all(float(r["eta"]) > 1 for r in rows)          # η_r > solvent's 1
    assert os.path.exists(os.path.join(mini, "analysis", "summary.h5"))
    assert cli.main(["study", "figures", mini]) == 0
    made = set(os.listdir(os.path.join(mini, "figures")))
    for name in ("flow_curves", "flow_state", "rigidity_vs_phi", "cluster_sizes", "snapshot"):
        assert {name + ".png", name + ".pdf"} <= made, name


def test_steps_per_strain_script(mini, tmp_path):
    """scripts/steps_per_strain.py (the numbers of hpc_lfdem/cost.py's table) on the mini
    study: one row per finished point, steps over strain between the first sampled and the
    last snapshot."""
    from hpc_lfdem import open_run
    table = tmp_path / "t.txt"
    script = os.path.join(HERE, "..", "..", "scripts", "steps_per_strain.py")
    subprocess.run([sys.executable, script, mini, "--out", str(table)], check=True,
                   capture_output=True)
    rows = [r.split() for r in table.read_text().splitlines()
            if r and not r.startswith("#")][1:]
    settings, points = study.open_workspace(mini)
    assert len(rows) == len(points)
    p = points[0]
    with open_run(os.path.join(study.point_dir(mini, p), "run.h5")) as run:
        g = run.snapshots.strains()
        k = int(np.searchsorted(g, settings["transient"]))
        want = (run.snapshots[-1].step - run.snapshots[k].step) / (g[-1] - g[k])
    got = [float(r[4]) for r in rows if float(r[0]) == p.mu and float(r[2]) == p.phi]
    assert got == [pytest.approx(want, abs=0.5)] and want > 0
    # a point seen twice (two seeds, two workspaces) is one entry of the cost table
    out = subprocess.run([sys.executable, script, mini, mini], check=True,
                         capture_output=True, text=True).stdout
    rows2 = [r for r in out.splitlines() if r and not r.startswith("#")][1:]
    assert len(rows2) == 2 * len(rows)
    entry = [r for r in out.splitlines() if r.startswith(f"#   ({p.mu!r}, {p.stress!r})")]
    assert len(entry) == 1 and entry[0].count(f"({p.phi:g}, ") == 1
    assert f"({p.phi:g}, {want:.0f})" in entry[0]


def test_cost_table_averages_the_runs_of_a_point_and_keeps_sizes_apart():
    spec = importlib.util.spec_from_file_location(
        "steps_per_strain", os.path.join(HERE, "..", "..", "scripts", "steps_per_strain.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rows = [(1.0, 100.0, 0.78, 500, 30000.0), (1.0, 100.0, 0.7 + 0.08, 500, 40000.0),
            (1.0, 100.0, 0.76, 500, 9000.0), (1.0, 100.0, 0.78, 2000, 70000.0)]
    table = mod.cost_table(rows)
    assert table[(1.0, 100.0, 500)] == [(0.76, 9000.0), (0.78, 35000.0)]
    assert table[(1.0, 100.0, 2000)] == [(0.78, 70000.0)]


def test_finished_points_are_skipped(mini):
    settings, points = study.open_workspace(mini)
    before = {p.name: os.path.getmtime(os.path.join(study.point_dir(mini, p), "run.h5"))
              for p in points}
    assert set(study.run_all(mini, jobs=1, quiet=True).values()) == {"finished"}
    after = {p.name: os.path.getmtime(os.path.join(study.point_dir(mini, p), "run.h5"))
             for p in points}
    assert before == after


def test_unfinished_point_continued_and_jammed_recorded(mini, tmp_path):
    ws = str(tmp_path / "ws")
    shutil.copytree(mini, ws)
    settings, points = study.open_workspace(ws)
    p = points[0]
    d = study.point_dir(ws, p)
    os.remove(os.path.join(d, "state.json"))
    import h5py
    # the point's run cut short, as a preempted job leaves it: run again to 5 steps only
    short = study.run_command(ws, p, settings, resume=False) + ["--set", "run.max_steps=5"]
    assert cli.main(short) == 0
    assert study.point_status(ws, p, settings) == "unfinished"
    cmd = study.run_command(ws, p, settings, resume=True)
    assert cmd[0] == "run" and "--resume" in cmd          # it has a checkpoint
    assert study.run_point(ws, p, settings) == "finished"
    # a run whose file says jammed is recorded as such and not rerun
    q = points[1]
    with h5py.File(os.path.join(study.point_dir(ws, q), "run.h5"), "a") as f:
        f.attrs["status"] = "jammed"
    os.remove(os.path.join(study.point_dir(ws, q), "state.json"))
    assert study.point_status(ws, q, settings) == "jammed"


def test_status_shows_the_strain_reached_without_mpi(mini, tmp_path):
    """`study status` names each unfinished point's strain and estimates the core-hours of
    the strain left; it starts neither MPI nor PETSc (a login node may not allow either)."""
    ws = str(tmp_path / "ws")
    shutil.copytree(mini, ws)
    with open(os.path.join(ws, "study.toml"), encoding="utf-8") as fh:
        text = fh.read()
    with open(os.path.join(ws, "study.toml"), "w", encoding="utf-8") as fh:
        fh.write(text.replace("sample = 0.08", "sample = 0.18"))     # strain 0.2, 0.1 done
    settings, points = study.open_workspace(ws)
    for p in points[1:]:
        os.remove(os.path.join(study.point_dir(ws, p), "state.json"))
    code = ("import sys; from hpc_lfdem import cli; rc = cli.main(sys.argv[1:]); "
            "assert not {'mpi4py', 'petsc4py'} & set(sys.modules), 'MPI or PETSc imported'; "
            "sys.exit(rc)")
    out = subprocess.run([sys.executable, "-c", code, "study", "status", ws], check=True,
                         capture_output=True, text=True).stdout.splitlines()
    assert out[0].split() == ["finished", points[0].name]        # its state.json says so
    for line, p in zip(out[1:-1], points[1:]):
        assert line.split() == ["unfinished", p.name, "strain", "0.1", "of", "0.2"], line
    left = study.core_hours(points[1:], 0.1)
    assert out[-1].endswith(f"left: {left:.2f} core-hours (estimate)"), out[-1]
    assert study.core_hours(points[:2], [0.1, 0.3]) == pytest.approx(
        study.core_hours(points[:1], 0.4))
    # `study status DIR | head`: the reader gone before the table is printed
    proc = subprocess.Popen([sys.executable, "-c", "from hpc_lfdem import cli; cli.entry()",
                             "study", "status", ws], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    proc.stdout.close()
    err = proc.stderr.read()
    assert proc.wait() == 1 and err == "", err


def test_study_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[study]\nnmae = 'x'\n[[grid]]\nphi = [0.7]\n")
    with pytest.raises(ValueError, match="nmae"):
        study.load_study(str(bad))
    assert cli.main(["study", "init", str(bad), str(tmp_path / "ws")]) == 2


def test_core_hours_model():
    """Steps per strain from the measured table (hpc_lfdem/cost.py): φ interpolated, held
    at the ends, the nearest (μ, σ) on log scales; seconds per step ∝ N^1.13."""
    from hpc_lfdem import cost
    table = dict(cost.STEPS_PER_STRAIN[(1.0, 100.0)])
    assert cost.steps_per_strain(0.76, 100.0, 1.0) == table[0.76]
    mid = cost.steps_per_strain(0.7675, 100.0, 1.0)
    assert mid == pytest.approx((table[0.765] + table[0.77]) / 2)
    assert cost.steps_per_strain(0.70, 100.0, 1.0) == table[0.76]          # held below
    assert cost.steps_per_strain(0.76, 100.0, 0.5) == table[0.76]          # μ = 0.5 → 1
    assert cost.steps_per_strain(0.76, 20.0, 1.0) == \
        cost.STEPS_PER_STRAIN[(1.0, 10.0)][0][1]                            # σ = 20 → 10
    assert cost.steps_per_strain(0.76, 100.0, 100.0) > 2 * table[0.76]     # μ = 100 costs
    pts = [study.Point(2000, 0.76, 100.0, 1.0, s) for s in range(10)]
    per = cost.seconds_per_step(2000) * table[0.76]
    assert study.core_hours(pts, 10.0) == pytest.approx(10 * 10 * per / 3600)
    assert cost.seconds_per_step(4000) == pytest.approx(cost.seconds_per_step(2000)
                                                        * 2 ** 1.13)


CAPPED = """[study]
name = "capped"
base_scene = "{base}"
transient = 0.02
sample = 0.5
max_steps = {steps}
jammed_viscosity = {jam}
[[grid]]
phi = [0.78]
stress = [100.0]
mu = [1.0]
N = [40]
seed = [1]
"""


def test_point_with_a_jammed_seed_says_so(mini, tmp_path):
    """A state point whose second seed jammed (at the edge of jamming): analyze gives the
    flowing seed's averages in a finished row and notes the jammed seed."""
    ws = str(tmp_path / "ws")
    shutil.copytree(mini, ws)
    text = open(os.path.join(ws, "study.toml")).read().replace("seed = [1]", "seed = [1, 2]")
    f = tmp_path / "two_seeds.toml"
    f.write_text(text.replace('base_scene = "demo_base.toml"',
                              f'base_scene = "{os.path.join(STUDIES, "demo_base.toml")}"'))
    assert cli.main(["study", "init", str(f), ws]) == 0
    settings, points = study.open_workspace(ws)
    for p in points:
        if p.seed == 2:
            study._write_state(study.point_dir(ws, p), status="jammed", strain=0.05)
    rows = study.analyze(ws)["points"]
    assert len(rows) == 6 and all(r["status"] == "finished" and r["seeds"] == 1
                                  for r in rows)
    assert all(r["note"] == "1 of 2 seeds jammed (the flowing seeds' averages)"
               for r in rows)


def _capped_workspace(tmp_path, steps, jam):
    f = tmp_path / "capped.toml"
    f.write_text(CAPPED.format(base=os.path.join(STUDIES, "demo_base.toml"), steps=steps,
                               jam=jam))
    ws = str(tmp_path / "ws")
    assert cli.main(["study", "init", str(f), ws]) == 0
    settings, points = study.open_workspace(ws)
    return ws, settings, points[0]


def _runs_started(ws, p):
    with open(os.path.join(study.point_dir(ws, p), "log.txt")) as fh:
        return sum(ln.startswith("$ ") and " run " in ln for ln in fh)


def test_point_stopped_by_max_steps_with_high_viscosity_is_jammed(mini, tmp_path):
    """Through run_point for real: N = 40 at φ = 0.78 stopped by max_steps = 30 far short of
    its strain 0.52, its η (> 1: the solvent's alone) above jammed_viscosity = 1.5: jammed,
    and not run again. (After the mini study: the kernels are compiled.)"""
    ws, settings, p = _capped_workspace(tmp_path, 30, 1.5)
    assert study.run_point(ws, p, settings) == "jammed"
    with open(os.path.join(study.point_dir(ws, p), "state.json")) as fh:
        state = json.load(fh)
    assert state["status"] == "jammed" and state["eta_tail"] > 1.5 and state["strain"] < 0.52
    assert study.point_status(ws, p, settings) == "jammed"
    assert study.run_point(ws, p, settings) == "jammed" and _runs_started(ws, p) == 1


def test_point_stopped_by_max_steps_below_jammed_viscosity_is_capped(mini, tmp_path):
    """The same point with jammed_viscosity = 1e9: capped. A second `study run` does not
    start it (max_steps counts every step: its resume would stop at once), `status` says
    where it stopped, `analyze` writes a capped row with a note that no fit takes; raising
    max_steps continues it."""
    ws, settings, p = _capped_workspace(tmp_path, 30, 1e9)
    assert study.run_point(ws, p, settings) == "capped"
    assert study.point_status(ws, p, settings) == "capped"
    assert cli.main(["study", "run", ws]) == 0 and _runs_started(ws, p) == 1
    out = subprocess.run([sys.executable, "-m", "hpc_lfdem.cli", "study", "status", ws],
                         check=True, capture_output=True, text=True).stdout.splitlines()
    assert out[0].startswith(f"capped      {p.name}  strain ") and "max_steps = 30" in out[0]
    assert "left: 0.00 core-hours" in out[-1]
    res = study.analyze(ws)
    assert [r["status"] for r in res["points"]] == ["capped"]
    assert "max_steps = 30" in res["points"][0]["note"] and not res["results"]
    with open(os.path.join(ws, "analysis", "points.csv")) as fh:
        row = next(csv.DictReader(fh))
    assert row["status"] == "capped" and "no fit" in row["note"]
    # a larger max_steps: unfinished again, continued from its checkpoint to the new cap
    text = open(os.path.join(ws, "study.toml")).read().replace("max_steps = 30",
                                                               "max_steps = 50")
    open(os.path.join(ws, "study.toml"), "w").write(text)
    settings, _ = study.open_workspace(ws)
    assert study.point_status(ws, p, settings) == "unfinished"
    assert study.run_point(ws, p, settings) == "capped" and _runs_started(ws, p) == 2
    assert study.run_progress(os.path.join(study.point_dir(ws, p), "run.h5"))["steps"] == 50


@pytest.mark.parametrize("path", sorted(
    os.path.relpath(os.path.join(d, f), os.path.join(HERE, "..", ".."))
    for d in (STUDIES, os.path.join(HERE, "..", "..", "jobs"))
    for f in os.listdir(d) if f.endswith(".toml") and f != "demo_base.toml"))
def test_every_study_file_makes_valid_points(path, tmp_path):
    """The study files we ship (studies/, jobs/) load, and every point makes a valid scene:
    `study init` checks each before writing the workspace."""
    full = os.path.join(HERE, "..", "..", path)
    assert cli.main(["study", "init", full, str(tmp_path / "ws")]) == 0
    settings, points = study.open_workspace(str(tmp_path / "ws"))
    assert points and study.core_hours(points, 1.0) > 0


@pytest.mark.slow
def test_demo_study_end_to_end(tmp_path):
    """The demo (studies/demo.toml; 7 min with -j 2 on two quiet cores): every point
    finished, jammed or capped, none failed; the figures that need no φ_c made, and the
    field-collapse figure exactly when the analysis found a collapse, and the finite-size
    figure when a (σ, μ) has two sizes (at N ≤ 128 and strain 1 the χ_rig peaks are not
    significant: its φ_c(N) panel then says so, no φ_c is invented)."""
    ws = str(tmp_path / "demo")
    assert cli.main(["study", "init", os.path.join(STUDIES, "demo.toml"), ws]) == 0
    assert cli.main(["study", "run", ws, "-j", "2"]) == 0
    settings, points = study.open_workspace(ws)
    states = [study.point_status(ws, p, settings) for p in points]
    assert set(states) <= {"finished", "jammed", "capped"} and "finished" in states
    assert cli.main(["study", "analyze", ws]) == 0
    assert cli.main(["study", "figures", ws]) == 0
    made = set(os.listdir(os.path.join(ws, "figures")))
    for name in ("flow_curves", "flow_state", "rigidity_vs_phi", "cluster_sizes", "snapshot"):
        assert {name + ".png", name + ".pdf"} <= made, name
    with open(os.path.join(ws, "analysis", "fits.csv")) as fh:
        fits = [r for r in csv.DictReader(fh) if r["param"]]
    sizes = {}                       # (σ, μ) -> the sizes with f_rig
    with open(os.path.join(ws, "analysis", "points.csv")) as fh:
        for r in csv.DictReader(fh):
            if r["status"] == "finished" and r["f_rig"] not in ("", "nan"):
                sizes.setdefault((r["stress"], r["mu"]), set()).add(r["N"])
    assert ("field_collapse.png" in made) == any(r["fit"] == "field_collapse" for r in fits)
    assert ("finite_size.png" in made) == any(len(v) >= 2 for v in sizes.values())
