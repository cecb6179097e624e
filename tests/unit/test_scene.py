"""Scene validation: one clear SceneError naming the key and the allowed range."""
from __future__ import annotations

import pytest

from hpc_lfdem import scene
from hpc_lfdem.scene import SceneError


def err(text=None, overrides=None):
    with pytest.raises(SceneError) as exc:
        scene.load(text, overrides)
    return str(exc.value)


def test_default_scene_loads():
    sc = scene.load()
    assert sc.particles.N == 500 and sc.contact is not None and sc.lubrication is not None


@pytest.mark.parametrize("item, key, allowed", [
    ("particles.phi=0.95", "particles.phi", "(0.0, 0.9)"),
    ("particles.phi=0.9", "particles.phi", "(0.0, 0.9)"),
    ("particles.phi=0", "particles.phi", "(0.0, 0.9)"),
    ("particles.phi=-0.1", "particles.phi", "(0.0, 0.9)"),
    ("flow.stress=-1", "flow.stress", "(0.0, inf)"),
    ("flow.stress=0", "flow.stress", "(0.0, inf)"),
    ("contact.kn=-5", "contact.kn", "(0.0, inf)"),
    ("contact.mu=-0.1", "contact.mu", "[0.0, inf)"),
    ("lubrication.delta=0", "lubrication.delta", "(0.0, 1.0]"),
    ("particles.N=1", "particles.N", "[2, 10000000]"),
    ("run.disp_max=1", "run.disp_max", "(0.0, 0.1]"),
])
def test_out_of_range_names_key_and_range(item, key, allowed):
    msg = err(overrides=[item])
    assert key in msg and allowed in msg and "out of range" in msg


def test_wrong_type_and_bad_choice():
    assert "particles.N" in err(overrides=["particles.N=1.5"])
    msg = err(overrides=["flow.mode=strain"])
    assert "flow.mode" in msg and "'stress'" in msg and "'rate'" in msg
    assert "particles.phi" in err(overrides=["particles.phi=nan"])
    assert "particles.phi" in err(overrides=['particles.phi="x"'])


def test_unknown_keys_and_blocks():
    msg = err("[particles]\nphy = 0.5\n")
    assert "unknown key particles.phy" in msg and "phi" in msg
    assert "unknown block [partcles]" in err("[partcles]\nN = 10\n")
    assert "unknown block 'flw'" in err(overrides=["flw.mode=rate"])
    assert "block.key=value" in err(overrides=["phi=0.5"])
    assert "not valid TOML" in err("[particles\n")


def test_box_too_small_for_N():
    msg = err(overrides=["particles.N=3", "particles.phi=0.8"])
    assert "particles.N = 3" in msg and "interaction range" in msg


def test_missing_optional_block_switches_term_off():
    text = "[particles]\nN = 100\nphi = 0.5\n"
    sc = scene.load(text)
    assert sc.contact is None and sc.repulsion is None and sc.lubrication is None
    assert scene.load(text + '[lubrication]\nmodel = "none"\n').lubrication is None
    from hpc_lfdem.params import pair_params
    p = pair_params(sc)
    assert p.lubrication == 0 and p.contact == 0 and p.repulsion == 0


def test_box_lengths_give_requested_phi():
    import math
    sc = scene.load(None, ["particles.N=400", "particles.phi=0.7", "box.aspect=2.0"])
    lx, ly = sc.box_lengths()
    ns, nl = scene.species_counts(400, 1.4, 0.5)
    assert math.pi * (ns + nl * 1.4**2) / (lx * ly) == pytest.approx(0.7, rel=1e-12)
    assert ly / lx == pytest.approx(2.0)
    # equal area shares: n_s = λ² n_l (to rounding)
    assert abs(ns - 1.96 * nl) <= 2


def test_tangential_lubrication_cutoff_below_one():
    # log(1/(ξ+δ)) < 0 past ξ+δ = 1: the pair would add negative dissipation
    msg = err(overrides=["particles.N=2000", "lubrication.cutoff=1.0"])
    assert "lubrication.cutoff = 1.0" in msg and "1 - lubrication.delta = 0.999" in msg
    msg = err(overrides=["particles.N=2000", "lubrication.cutoff=0.9", "lubrication.delta=0.2"])
    assert "lubrication.cutoff = 0.9" in msg
    sc = scene.load(None, ["particles.N=2000", "lubrication.cutoff=0.9"])
    assert sc.lubrication.cutoff == 0.9
    sc = scene.load(None, ["particles.N=2000", "lubrication.cutoff=2.0",
                           'lubrication.model="normal"'])
    assert sc.lubrication.model == "normal"   # 1/ξ only: no such bound


def test_accuracy_presets_fill_only_keys_left_out():
    # run.accuracy sets what PRESETS names; a key given in the scene wins
    assert scene.load(None).run.disp_max == 2e-3
    assert scene.load(None, ['run.accuracy="fast"']).run.disp_max == 5e-3
    assert scene.load(None, ['run.accuracy="accurate"']).run.disp_max == 5e-4
    sc = scene.load(None, ['run.accuracy="accurate"', "run.disp_max=1e-3"])
    assert sc.run.disp_max == 1e-3
    with pytest.raises(scene.SceneError, match="run.accuracy"):
        scene.load(None, ['run.accuracy="exact"'])
