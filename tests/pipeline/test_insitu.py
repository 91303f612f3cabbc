"""The in-situ stress state (issue 23): the settled K0 measured from the walls' forces and
the discs' weight, checked by force balance, and the ``in_situ_stress`` effect bringing
each layer to Jaky's K0 before the pile starts, recorded in run.json."""
import json
import math

import numpy as np
import pytest

from jackdem.pipeline.effects import check_effects
from jackdem.pipeline.pile.insitu import (K0_TOLERANCE, jaky_k0, k0_by_layer,
                                          side_wall_segments, stress_profile)
from jackdem.pipeline.pile.jacking import JackingConfig, run_jacking
from jackdem.pipeline.pile.site import build_site, preset

K0 = {"in_situ_stress": {"k0_factor": 1.0}}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def settled(cache):
    return build_site("b", preset("test"), seed=0, cache_dir=cache, threads=1)


@pytest.fixture(scope="module")
def at_k0(cache):
    return build_site("b", preset("test"), seed=0, cache_dir=cache, threads=1, effects=K0)


def test_jaky():
    assert jaky_k0(30.0) == pytest.approx(0.5)
    assert jaky_k0(0.0) == pytest.approx(1.0)


def test_stress_profile_obeys_force_balance(settled):
    """The bottom wall carries the weight of every disc (frictionless side walls), and
    the binned side-wall stresses add up to the side walls' total normal force."""
    site = settled
    sim = site.sim
    sim.cycle(1)  # wall forces of a step of the settled state
    prof = stress_profile(sim, site.surface_y, site.width_m, site.surface_y + 0.5)
    weight = float(sim.particles.mass.sum()) * abs(sim.gravity[1])
    bottom = -float(sim.walls.group_force[0, 1])
    assert bottom == pytest.approx(weight, rel=0.02)
    # σv grows with depth and is the weight above per metre of width
    assert np.all(np.diff(prof["sigma_v_Pa"]) >= 0)
    assert prof["sigma_v_Pa"][-1] == pytest.approx(weight / site.width_m, rel=0.02)
    left, right = side_wall_segments(sim, site.width_m)
    side = sum(abs(float(sim.walls.wall_force[s, 0])) for s in np.concatenate([left, right]))
    binned = float(prof["sigma_h_Pa"].sum()) * 2 * 0.25
    assert binned == pytest.approx(side, rel=0.02)


def test_every_site_records_its_settled_k0(settled):
    rec = settled.info["in_situ"]
    assert rec["k0_factor"] == 0.0
    (layer,) = rec["settled"]  # the test container holds only the artificial fill
    assert layer["layer"] == "artificial_fill" and layer["bins"] >= 4
    assert 0.2 < layer["k0"] < 1.5 and layer["jaky_k0"] == pytest.approx(jaky_k0(10.0))


def test_in_situ_stress_brings_each_layer_to_jakys_k0(at_k0, settled):
    rec = at_k0.info["in_situ"]
    assert rec["reached"] and rec["segments"] >= 6 and rec["k0_factor"] == 1.0
    (after,) = rec["after"]
    assert after["k0"] == pytest.approx(after["jaky_k0"], rel=2 * K0_TOLERANCE)
    # measured again from the state the pile meets: what was recorded
    sim = at_k0.sim
    sim.cycle(1)
    again = k0_by_layer(sim, at_k0.layers, at_k0.surface_y, at_k0.width_m)[0]["k0"]
    assert again == pytest.approx(after["k0"], rel=0.03)
    # small wall movements (mm), not a different container
    assert max(abs(s) for s in rec["wall_shift_m"]) < 0.01
    # another K0 is another settled site (its own cache file)
    assert at_k0.info["cache_key"] != settled.info["cache_key"]


def test_the_k0_factor_scales_the_target(cache):
    site = build_site("b", preset("test"), seed=0, cache_dir=cache, threads=1,
                      effects={"in_situ_stress": {"k0_factor": 0.8}})
    (after,) = site.info["in_situ"]["after"]
    assert after["k0"] == pytest.approx(0.8 * after["jaky_k0"], rel=2 * K0_TOLERANCE)


def test_the_effect_is_checked_and_recorded_in_run_json(tmp_path, cache):
    with pytest.raises(ValueError, match="k0_factor = 3.0 is out of range: allowed 0..2"):
        check_effects({"in_situ_stress": {"k0_factor": 3.0}}, "pile")
    with pytest.raises(ValueError, match="applies to pile models, not lab"):
        check_effects(K0, "lab")
    cfg = JackingConfig(condition="b", preset="test", depth=0.06, snapshot_depths=(),
                        effects=K0)
    run_jacking(cfg, tmp_path, cache_dir=cache, progress=False)
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["config"]["effects"]["in_situ_stress"] == {"k0_factor": 1.0}
    rec = meta["site"]["in_situ"]
    assert rec["reached"] and math.isclose(rec["k0_factor"], 1.0)
    assert {"settled", "after"} <= set(rec)


def test_the_report_says_which_horizontal_stress_the_pile_met():
    from jackdem.pipeline.report.render import in_situ_text

    settled = {"k0_factor": 0.0, "settled": [
        {"layer": "filling_sand", "k0": 0.626, "jaky_k0": 0.691}]}
    assert in_situ_text(settled).endswith("filling sand 0.63 (Jaky 0.69); as gravity "
                                          "settling left it.")
    brought = {"k0_factor": 1.0, "settled": settled["settled"],
               "after": [{"layer": "filling_sand", "k0": 0.70, "jaky_k0": 0.691}]}
    text = in_situ_text(brought)
    assert "filling sand 0.70 (Jaky 0.69)" in text and "settled it was 0.63" in text
    assert in_situ_text(None) is None  # runs made before the state was recorded


def test_the_shipped_mechanism_variant_is_a_params_file_of_what_it_says():
    """field_data/mechanism/calibrated_interface.json: the soils of the shipped calibration
    (rebuilt by issue 44, 2026-12-24) and the calibrated interface's pile friction made on
    it, readable as a jacking --params file."""
    from pathlib import Path

    from jackdem.pipeline.field import layer_keys
    from jackdem.pipeline.soils import layer_parameters, read_effects, read_pile_friction

    root = Path(__file__).resolve().parents[2] / "field_data"
    variant = root / "mechanism" / "calibrated_interface.json"
    assert (root / "mechanism" / "README.md").is_file()
    for key in layer_keys():
        assert layer_parameters(key, variant)[0] == layer_parameters(
            key, root / "calibration" / "table2.json")[0]
    assert read_pile_friction(variant) == read_pile_friction(
        root / "calibration" / "interface.json")
    assert read_effects(variant, "pile") == {}
    cfg = JackingConfig(condition="a", preset="test", params_file=str(variant)).resolved()
    assert cfg.effects == {}
    doc = json.loads(variant.read_text())
    assert doc["variant"] == "calibrated_interface" and "interface" in doc["changes"]
