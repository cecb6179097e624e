"""scripts/tradeoff.py runs on a tiny system with two variants and writes its table and plot.
It times nothing here: speed is never asserted in a test."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_tradeoff_writes_its_table(tmp_path):
    table = tmp_path / "out" / "tradeoff_tiny.txt"
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "tradeoff.py"), "--state", "tiny", "--N", "60",
         "--phi", "0.76", "--stress", "100", "--transient-strain", "0.005", "--strain", "0.01",
         "--chunk", "0.01", "--discard", "0", "--blocks", "3", "--snapshot-every", "0.002",
         "--variants", "ref", "fast", "--workdir", str(tmp_path / "w"), "--out", str(table)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (tmp_path / "w" / "state.npz").exists()
    rows = [r.split() for r in table.read_text().splitlines() if r and not r.startswith("#")]
    assert rows[0][0] == "variant"
    by_name = {r[0]: r for r in rows[1:]}
    assert {"ref", "fast", "preset:fast", "preset:accurate", "snap=0.05"} <= set(by_name)
    for name in ("ref", "fast"):
        assert by_name[name][-1] == "finished" and float(by_name[name][3]) > 0
    assert (tmp_path / "out" / "tradeoff_tiny.png").stat().st_size > 0
