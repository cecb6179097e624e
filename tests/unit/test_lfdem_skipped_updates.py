"""scripts/lfdem_skipped_updates.py: its copy of LF-DEM's update loop over the interaction list
(System::updateInteractions at 00fa7cc: a removed interaction is replaced by the last one, and
the loop moves on past the moved one), on hand-made lists, and the script end to end."""
from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _script():
    spec = importlib.util.spec_from_file_location(
        "lfdem_skipped_updates", ROOT / "scripts" / "lfdem_skipped_updates.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_removed_slot_takes_the_last_and_is_stepped_past():
    m = _script()
    order = ["a", "b", "c", "d", "e"]
    skipped = m.lfdem_update(order, {"a", "c", "d", "e"})       # b leaves
    assert order == ["a", "e", "c", "d"] and skipped == ["e"]


def test_a_moved_pair_that_left_too_waits_a_step():
    m = _script()
    order = ["a", "b", "c", "d"]
    skipped = m.lfdem_update(order, {"a", "c"})          # b and d leave; d moves into b's slot
    assert order == ["a", "d", "c"] and skipped == ["d"]
    assert m.lfdem_update(order, {"a", "c"}) == ["c"] and order == ["a", "c"]


def test_last_removed_skips_nothing():
    m = _script()
    order = ["a", "b"]
    assert m.lfdem_update(order, {"a"}) == [] and order == ["a"]


def test_script_runs(tmp_path, capsys):
    m = _script()
    scene = tmp_path / "scene.toml"
    scene.write_text('[particles]\nN = 60\nphi = 0.76\n[flow]\nmode = "stress"\n'
                     'stress = 100.0\n[run]\ndisp_max = 2e-3\n[lubrication]\n[contact]\n'
                     '[repulsion]\n')
    out = tmp_path / "t.txt"
    assert m.main([str(scene), "--steps", "20", "--out", str(out)]) == 0
    text = out.read_text()
    assert "pairs leaving the range per step" in text and "of them contacts" in text
