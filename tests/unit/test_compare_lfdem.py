"""scripts/compare_lfdem.py runs on a real (tiny) run file against an LF-DEM folder in the
layout of tests/fixtures/lfdem (st.dat.gz, int.dat.gz with the hp columns, params.txt), and its
numbers for the LF-DEM side are the ones the fixture holds. Its block statistics and the
at-limit rule are checked on hand-made inputs."""
from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
FIX = ROOT / "tests" / "fixtures" / "lfdem" / "dense_N250"


def load_script():
    spec = importlib.util.spec_from_file_location("compare_lfdem",
                                                  ROOT / "scripts" / "compare_lfdem.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def parse_table(text):
    rows = {}
    for line in text.splitlines():
        if line.startswith("#") or line.startswith("observable"):
            continue
        name, rest = line[:22].strip(), line[22:]
        ours, ref, diff = rest[:22].strip(), rest[22:44].strip(), rest[44:].strip()
        rows[name] = (ours, ref, diff)
    return rows


def value(cell):
    return math.nan if cell == "-" else float(cell.split("±")[0])


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """Our engine from the dense_N250 fixture's configuration, 30 steps, a snapshot every
    0.002 strain."""
    from hpc_lfdem.io.lfdem import read_conf
    tmp = tmp_path_factory.mktemp("cmp")
    pos, rad, box = read_conf(str(FIX / "conf.dat"))
    np.savez(tmp / "conf.npz", position=pos, radius=rad, box=np.array(box))
    small = rad == rad.min()
    phi = float(np.pi * np.sum(rad**2) / (box[0] * box[1]))
    saf = float(np.sum(rad[small]**2) / np.sum(rad**2))
    out = tmp / "run.h5"
    sets = [f"particles.N={len(rad)}", f"particles.phi={phi!r}", "particles.radius_ratio=1.4",
            f"particles.small_area_fraction={saf!r}", f"particles.init_file={tmp / 'conf.npz'}",
            "run.max_steps=30", "run.strain=1", "run.snapshot_every=0.002",
            "contact.kt=5e3", "contact.mu=1"]
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-m", "hpc_lfdem.cli", "run", "-o", str(out), "--quiet",
                        *[a for s in sets for a in ("--set", s)]],
                       capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    return out


def test_runs_on_fixture_folder(tiny_run, tmp_path):
    table = tmp_path / "t.txt"
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "compare_lfdem.py"),
                        str(tiny_run), str(FIX), "--transient", "0", "--blocks", "2",
                        "--out", str(table)], capture_output=True, text=True, env=env,
                       timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert table.read_text().strip() == p.stdout.strip()
    rows = parse_table(p.stdout)
    for key in ("eta", "sigma_c/sigma", "z", "sliding printed", "sliding at-limit",
                "m_rig printed", "m_rig at-limit", "overlap q50", "steps per strain",
                "wall s per strain"):
        assert key in rows, key
    # LF-DEM side: int frames at strain 0 (251 contacts, none sliding) and 0.3 (314 state 2,
    # 8 state 3), one per block
    assert value(rows["z"][1]) == pytest.approx((2 * 251 + 2 * 322) / 250 / 2, abs=1e-3)
    assert value(rows["sliding printed"][1]) == pytest.approx(8 / 322 / 2, abs=1e-4)
    # the hp columns are read: at the limit is at least what is printed sliding
    assert value(rows["sliding at-limit"][1]) >= value(rows["sliding printed"][1])
    # the fixture's st file has σ_xz = 100 and its time/strain columns give η > 1
    assert value(rows["eta"][1]) > 1
    # ours: the state is the last real step's, so printed and at-limit agree
    assert value(rows["at-limit, printed 2"][0]) == 0
    assert value(rows["printed 3, off limit"][0]) == 0
    # LF-DEM prints a contact sliding only when its spring is on the cone
    assert value(rows["printed 3, off limit"][1]) == 0
    assert rows["sliding printed"][0] == rows["sliding at-limit"][0]
    assert value(rows["steps per strain"][0]) > 0
    with h5py.File(tiny_run) as f:
        assert len(f["snapshots"]) >= 2


def test_block_statistics_and_at_limit(tmp_path):
    m = load_script()
    # a series of 4 intervals of strain 0.25 each, the 2nd and 4th twice as slow
    ser = m.Series(0.0, np.array([0.25, 0.5, 0.75, 1.0]), np.array([1.0, 2.0, 1.0, 2.0]),
                   a=np.array([1.0, 3.0, 1.0, 3.0]))
    edges = m.block_edges(0.0, 1.0, 2)
    assert np.allclose(ser.eta(10.0, edges), [10 * 3 / 0.5, 10 * 3 / 0.5])
    assert np.allclose(ser.time_average("a", edges), [(1 + 6) / 3, (1 + 6) / 3])
    assert np.allclose(ser.strain_average("a", edges), [2.0, 2.0])
    mean, se = m.mean_se([1.0, 2.0, 3.0])
    assert mean == 2.0 and se == pytest.approx(1 / math.sqrt(3))
    # at-limit on an hp-like int file: contact (0,1) on the cone, (1,2) inside, (2,3) printed
    # sliding but inside (cannot happen in LF-DEM, tests the rule only)
    head = ["# np 4", "#1: particle 1 label", "#2: particle 2 label", "#3: contact state",
            "#4-6: normal vector", "#7: dimensionless gap = s-2",
            "#21: HP signed spring normal force f", "#22-24: HP spring tangential force on p1"]
    cols = 24

    def row(i, j, st, gap, fn, ft):
        r = [0.0] * cols
        r[0], r[1], r[2], r[6], r[20], r[21] = i, j, st, gap, fn, ft
        return " ".join(repr(x) for x in r)
    lines = head + ["# cumulated strain : 0.5", row(0, 1, 2, -1e-3, 10.0, 2.0 * (1 - 1e-12)),
                    row(1, 2, 2, -2e-3, 20.0, 1.0), row(2, 3, 3, -3e-3, 30.0, 1.0),
                    row(0, 3, 0, 0.1, 0.0, 0.0)]
    (tmp_path / "int.dat").write_text("\n".join(lines) + "\n")
    (tmp_path / "params.txt").write_text("mu_static = 0.2; mu_dynamic = 0.2;\n")
    assert m.lfdem_mu(str(tmp_path)) == 0.2
    n, frames, has_hp = m.lfdem_frames(str(tmp_path), 0.2, 1e-9)
    assert n == 4 and has_hp and len(frames) == 1
    strain, i, j, state, ov, at = frames[0]
    assert strain == 0.5 and list(state) == [2, 2, 3]
    assert list(at) == [True, False, False]
    assert np.allclose(ov, [1e-3, 2e-3, 3e-3])
    stats = m.frame_stats(n, frames, m.block_edges(0.0, 1.0, 2))
    assert stats["sliding printed"][0] == pytest.approx(1 / 3)
    assert stats["sliding at-limit"][0] == pytest.approx(1 / 3)
    assert stats["at-limit, printed 2"][0] == 1
    assert stats["printed 3, off limit"][0] == 1
    assert stats["at-limit shown as 3"][0] == 0
    assert stats["z"][0] == pytest.approx(2 * 3 / 4)


def test_pool_lfdem_means_and_both_errors(tmp_path):
    """scripts/pool_lfdem.py on three hand-made tables in compare_lfdem's layout: the mean, the
    spread between runs (s/√n), the pooled block error (√Σse²/n) and diff/σ from the larger."""
    spec = importlib.util.spec_from_file_location("pool_lfdem", ROOT / "scripts" / "pool_lfdem.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ours, ref = [10.0, 12.0, 14.0], [11.0, 11.5, 12.0]
    paths = []
    for k in range(3):
        p = tmp_path / f"t{k}.txt"
        p.write_text("# header\n" + f"{'observable':<22} {'hpc_lfdem':>21} {'LF-DEM':>21} diff\n"
                     + f"{'eta':<22} {f'{ours[k]:.4g} ± 0.3':>21} {f'{ref[k]:.4g} ± 0.4':>21}"
                     + "    +0.1\n" + f"{'frames':<22} {'101':>21} {'101':>21}\n")
        paths.append(str(p))
    rows = mod.pooled_rows([mod.read_table(p) for p in paths])
    assert [r[0] for r in rows] == ["eta"]           # rows without errors are left out
    _, (mo, ro, bo), (ml, rl, bl), d = rows[0]
    assert mo == pytest.approx(12.0) and ml == pytest.approx(11.5)
    assert ro == pytest.approx(2.0 / math.sqrt(3))            # s = 2
    assert rl == pytest.approx(0.5 / math.sqrt(3))
    assert bo == pytest.approx(math.sqrt(3 * 0.09) / 3)
    assert bl == pytest.approx(math.sqrt(3 * 0.16) / 3)
    assert d == pytest.approx(0.5 / math.hypot(ro, rl))        # both spreads exceed the blocks
    assert mod.main(paths + ["--out", str(tmp_path / "pooled.txt")]) == 0
    assert "eta" in (tmp_path / "pooled.txt").read_text()


def test_lfdem_inputs_give_both_codes_the_same_system(tmp_path):
    """scripts/lfdem_inputs.py: LF-DEM's conf.dat (small particles first) and our conf.npz hold
    the same particles, and our scene's box is LF-DEM's to round-off."""
    from hpc_lfdem import scene
    from hpc_lfdem.io import lfdem
    out = tmp_path / "pt"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "lfdem_inputs.py"), str(out),
                        "--N", "60", "--phi", "0.7", "--seed", "3", "--mu", "0.5",
                        "--stress", "10"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    pos, rad, (lx, ly) = lfdem.read_conf(str(out / "conf.dat"))
    npz = np.load(out / "conf.npz")
    np.testing.assert_array_equal(npz["position"], pos)
    np.testing.assert_array_equal(npz["radius"], rad)
    assert np.all(np.diff(rad) >= 0) and set(rad) == {1.0, 1.4}
    sc = scene.load((out / "scene.toml").read_text())
    assert sc.box_lengths() == pytest.approx((lx, ly), rel=1e-14)
    assert sc.contact.mu == 0.5 and sc.flow.stress == 10.0
    params = (out / "params.txt").read_text()
    assert "mu_static = 0.5;" in params and "time_end = 6.0h;" in params
    assert "-s 10.0r" in (out / "commands.sh").read_text()
