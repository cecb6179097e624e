"""kill -9 at random moments, inside write sessions too (a snapshot every step), then
`run --resume`, over and over (scripts/kill_chain.py): after every kill the run file opens and
holds a bitwise prefix of the uninterrupted run with at least its checkpoint's rows, and the
chain ends with the uninterrupted run, bit for bit, no row missing or repeated. A few kills by
default, a hundred in the slow set."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def chain(tmp_path, *args):
    p = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "kill_chain.py"),
                        "--out", str(tmp_path), *args], capture_output=True, text=True,
                       timeout=3600)
    lines = p.stdout.strip().splitlines()
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-2000:]
    assert lines[-1].startswith("end: equals the reference"), lines[-1]
    return lines


def test_a_few_kills_while_writing(tmp_path):
    lines = chain(tmp_path, "--kills", "3", "--steps", "500", "--window", "0.4",
                  "--setup", "0", "--seed", "3")
    kills = [ln for ln in lines if ln.startswith("kill ") and "ended by itself" not in ln]
    assert len(kills) >= 2, lines
    assert all(ln.endswith("ok") for ln in kills), lines


@pytest.mark.slow
def test_a_hundred_kills(tmp_path):
    lines = chain(tmp_path, "--kills", "100", "--steps", "3000", "--seed", "7")
    assert "100 kills, 0 damaged files" in lines[-1], lines[-1]
