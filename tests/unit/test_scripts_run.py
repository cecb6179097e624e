"""The benchmark scripts still run (tiny sizes, a few steps) and write their tables. They
time nothing here: speed is never asserted in a test. This only keeps them from rotting when
the engine changes underneath them."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def run(script, *args, tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / script), *args],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def test_bench_step_writes_its_table(tmp_path):
    table = tmp_path / "step.txt"
    run("bench_step.py", "--sizes", "60", "120", "--steps", "4", "--blocks", "2",
        "--warm-strain", "1e-4", "--out", str(table), tmp_path=tmp_path)
    rows = [r for r in table.read_text().splitlines() if not r.startswith("#")]
    assert [r.split()[0] for r in rows[1:]] == ["60", "120"]
    assert all(float(r.split()[1]) > 0 for r in rows[1:])


@pytest.mark.parametrize("script,args", [
    ("bench_scaling.py", ["--worker", "--sizes", "120", "--per-rank", "0", "--warm", "2",
                          "--steps", "3", "--repeats", "1"]),
    ("bench_solver.py", ["--sizes", "120", "--repeats", "1", "--warmup-steps", "2",
                         "--only", "mumps-cholesky", "cholmod"]),
    ("bench_rigidity.py", ["--sizes", "200", "--repeats", "1", "--seeds", "1"]),
    ("bench_kinds.py", ["--n", "120", "--steps", "3", "--blocks", "1", "--warm", "2"]),
])
def test_other_benchmarks_run(script, args, tmp_path):
    extra = ["--json", str(tmp_path / "s.json")] if script == "bench_scaling.py" else \
        ["--out", str(tmp_path / "t.txt")]
    run(script, *args, *extra, tmp_path=tmp_path)
    written = list(tmp_path.glob("*.json")) + list(tmp_path.glob("*.txt"))
    assert written and all(p.stat().st_size > 0 for p in written)


def test_coverage_collapse_runs(tmp_path):
    out = run("coverage_collapse.py", "--seeds", "2", "--boot", "4", "--corr", "0.5",
              "--json", str(tmp_path / "c.json"), tmp_path=tmp_path)
    assert "phi_c" in out and "cover 1σ" in out and "as overfitting" in out
    assert (tmp_path / "c.json").stat().st_size > 0


def test_ising_field_collapse_runs(tmp_path):
    out = run("ising_field_collapse.py", "--L", "16", "--fields", "0.1,0.05", "--sweeps",
              "300", "--boot", "2", tmp_path=tmp_path)
    assert "phi_c" in out and "log_h1" in out and "pull" in out


def test_ising_variance_coverage_runs(tmp_path):
    out = run("ising_variance_coverage.py", "--L", "8", "--sweeps", "200", "--series", "5",
              "--seeds", "2", tmp_path=tmp_path)
    assert "within 1 error" in out and "median error" in out and "of 2 series" in out


def test_combine_points_fits_tables_of_separate_studies(tmp_path):
    """Two tables (the synthetic study split by N) give the φ_c of fit_all on all rows, and
    the finite-size figure; a point in both tables is refused."""
    import numpy as np

    from hpc_lfdem.analysis import summary, synthetic
    from hpc_lfdem.study import POINT_COLUMNS
    rows, _ = synthetic.study_rows(np.random.default_rng(0))
    rows = [r for r in rows if r["stress"] == synthetic.STUDY_STRESS and r["mu"] == 1.0]
    sizes = sorted({r["N"] for r in rows})
    assert len(sizes) >= 2
    cols = [c for c in POINT_COLUMNS if c in rows[0]]
    small, large = tmp_path / "a.csv", tmp_path / "b.csv"
    summary.write_csv(str(small), [r for r in rows if r["N"] == sizes[0]], cols)
    summary.write_csv(str(large), [r for r in rows if r["N"] != sizes[0]], cols)
    out = run("combine_points.py", str(small), str(large), "--out", str(tmp_path / "o"),
              tmp_path=tmp_path)
    want = [f for f in summary.fit_all(rows, {}) if f.name == "chi_peak" and f.params]
    assert want
    for f in want:
        assert f"φ_c = {f.params['phi_c']:.4f} ± {f.errors['phi_c']:.4f}" in out, out
    assert (tmp_path / "o" / "finite_size.png").stat().st_size > 0
    assert (tmp_path / "o" / "fits.csv").stat().st_size > 0
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "combine_points.py"),
                          str(small), str(small), "--out", str(tmp_path / "p")],
                         capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and "more than one table" in bad.stderr
