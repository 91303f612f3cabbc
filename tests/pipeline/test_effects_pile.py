"""Pile-level effects act where the registry says, by the amount it says (test preset)."""
import json

import numpy as np
import pandas as pd
import pytest

from jackdem.pipeline.field import load_profiles
from jackdem.pipeline.pile.jacking import JackingConfig, _install_pile, run_jacking
from jackdem.pipeline.pile.geometry import PileGeometry
from jackdem.pipeline.pile.site import MIN_LAYER_THICKNESS_M, build_site, profile_in_container


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


def short_run(tmp_path, cache, **effects):
    cfg = JackingConfig(condition="a", preset="test", depth=0.2, snapshot_depths=(),
                        effects=effects)
    meta = run_jacking(cfg, tmp_path, cache_dir=cache, progress=False)
    return meta, pd.read_csv(tmp_path / "jacking.csv")


def test_shaft_factor_scales_the_shaft_parts_and_nothing_else(tmp_path, cache):
    _, plain = short_run(tmp_path / "plain", cache)
    meta, scaled = short_run(tmp_path / "scaled", cache, shaft_factor_3d={"factor": 2.0})
    # the same DEM run (same site, same seed): only the mapping to kN changes
    assert np.allclose(scaled["outer_kN"], 2 * plain["outer_kN"])
    assert np.allclose(scaled["inner_kN"], 2 * plain["inner_kN"])
    assert np.allclose(scaled["tip_kN"], plain["tip_kN"])
    assert np.allclose(scaled["total_kN"], scaled[["outer_kN", "inner_kN", "tip_kN"]].sum(axis=1))
    assert meta["config"]["effects"] == {"shaft_factor_3d": {"factor": 2.0}}


def test_loading_rate_moves_the_pile_faster(tmp_path, cache):
    meta, _ = short_run(tmp_path, cache, loading_rate={"factor": 3.0})
    assert meta["speed_m_s"] == pytest.approx(3 * 0.1)  # the test preset's 0.1 m/s


def test_pile_soil_contacts_get_the_interface_effects(cache):
    effects = {"interface_friction": {"filling_sand": 2.0},
               "rolling_resistance": {"rr_fric": 0.1},
               "shallow_disturbance": {"strength_loss": 0.5}}
    cfg = JackingConfig(condition="a", preset="test", effects=effects).resolved()
    site = build_site("a", cfg.spec, 0, None, cache, effects=cfg.effects)
    soil = site.sim.materials[0]
    assert soil.rr_fric == pytest.approx(0.1)  # rolling resistance in the soil itself
    sim, state = _install_pile(site, cfg, PileGeometry())
    pair = sim.materials.mixed(0, state.material)
    assert pair["fric"] == pytest.approx(2.0 * soil.fric)
    # the minimum mixing rule would give 0 with the pile's rr_fric = 0
    assert pair["rr_fric"] == pytest.approx(0.1)
    top = sim.materials.mixed(0, 0)
    assert top["fric"] == pytest.approx(0.5 * soil.fric)
    assert top["cb_tens"] == pytest.approx(0.5 * soil.cb_tens)


def test_layer_boundary_offsets_shift_and_never_invert_layers():
    base = profile_in_container("a", 10.0)
    shifted = profile_in_container("a", 10.0, {"layer_boundary_offset": {
        "boundary_1_m": 0.4, "boundary_2_m": 0.0, "boundary_3_m": -0.6}})
    assert shifted[0]["bottom_m"] == shifted[1]["top_m"] == pytest.approx(base[1]["top_m"] + 0.4)
    # silty clay (4.0-4.5 m) cannot lose its bottom above its top
    assert shifted[3]["top_m"] - shifted[2]["top_m"] >= MIN_LAYER_THICKNESS_M - 1e-12
    assert [layer["key"] for layer in shifted] == [layer["key"] for layer in base]
    assert len(load_profiles()["a"]) == len(base)


def test_parameter_file_effects_are_merged_and_checked(tmp_path):
    good = tmp_path / "p.json"
    good.write_text(json.dumps({"units": "SI", "layers": {},
                                "effects": {"shaft_factor_3d": {"factor": 1.5}}}))
    cfg = JackingConfig(condition="b", preset="test", params_file=str(good),
                        effects={"loading_rate": {"factor": 2.0}}).resolved()
    assert cfg.effects == {"shaft_factor_3d": {"factor": 1.5}, "loading_rate": {"factor": 2.0}}
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"units": "SI", "effects": {"shaft_factor_3d": {"factor": 9}}}))
    with pytest.raises(ValueError, match="factor = 9 is out of range: allowed 0.3..3"):
        JackingConfig(condition="b", preset="test", params_file=str(bad)).resolved()
    with pytest.raises(ValueError, match="JackingConfig.effects: unknown effect 'magic'"):
        JackingConfig(effects={"magic": {}})


def test_a_calibrated_interface_sets_each_layers_pile_friction(tmp_path, cache):
    """A parameter file's pile_fric table (jackdem interface) gives each layer its own
    pile-face friction; an explicit pile_fric overrides the table."""
    params = tmp_path / "interface.json"
    params.write_text(json.dumps({"units": "SI", "layers": {},
                                  "pile_fric": {"filling_sand": 0.42, "medium_sand": 0.61}}))
    cfg = JackingConfig(condition="a", preset="test", params_file=str(params)).resolved()
    site = build_site("a", cfg.spec, 0, None, cache, effects=cfg.effects)
    sim, state = _install_pile(site, cfg, PileGeometry())
    by_key = {layer["key"]: layer["material"] for layer in site.layers}
    assert sim.materials.mixed(by_key["filling_sand"], state.material)["fric"] == \
        pytest.approx(0.42)
    assert set(by_key) == {"filling_sand"}  # the 1 m test container holds one layer
    assert "calibrated interface" in state.pile_fric
    cfg = JackingConfig(condition="a", preset="test", params_file=str(params),
                        pile_fric=0.3).resolved()
    sim, state = _install_pile(build_site("a", cfg.spec, 0, None, cache,
                                          effects=cfg.effects), cfg, PileGeometry())
    assert sim.materials.mixed(by_key["filling_sand"], state.material)["fric"] == \
        pytest.approx(0.3)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"units": "SI", "layers": {}, "pile_fric": {"bedrock": 0.4}}))
    with pytest.raises(ValueError, match="pile_fric.*bedrock"):
        from jackdem.pipeline.soils import read_pile_friction
        read_pile_friction(bad)


def test_axisymmetric_plug_doubles_the_inner_face_friction_and_maps_it_as_a_tube(
        tmp_path, cache):
    """axisymmetric_plug: the inner faces are their own material with the friction times
    the factor (the outer faces keep theirs), and the inner force is mapped with
    π·Di/(2·factor) per metre, the tube's for the same stresses."""
    from jackdem.pipeline.pile.geometry import INNER, OUTER

    effects = {"axisymmetric_plug": {"inner_friction_factor": 2.0}}
    cfg = JackingConfig(condition="a", preset="test", effects=effects).resolved()
    site = build_site("a", cfg.spec, 0, None, cache, effects=cfg.effects)
    soil = site.sim.materials[0]
    sim, state = _install_pile(site, cfg, PileGeometry())
    first = state.first_segment
    inner_mat = int(sim.walls.material[first + INNER[0]])
    assert inner_mat != state.material == int(sim.walls.material[first + OUTER[0]])
    assert sim.materials.mixed(0, inner_mat)["fric"] == pytest.approx(2.0 * soil.fric)
    assert sim.materials.mixed(0, state.material)["fric"] == pytest.approx(soil.fric)
    _, rows = short_run(tmp_path, cache, **effects)
    di = PileGeometry().inner_diameter
    assert np.allclose(rows["inner_kN"], rows["inner_2d_kN_per_m"] * np.pi * di / 2 / 2.0)


def test_pile_wall_bonds_bond_the_bonded_layers_to_the_pile_and_not_the_sands(tmp_path, cache):
    """Condition a at the test preset (paper Table 2, filling sand, bonded). The pile–soil
    pair gets the ratio × the layer's bond strengths (a sand's are 0, so it stays
    frictional); the filling sand's contacts with the pile bond as they form and hold the
    soil to the shaft, so the shaft carries more than without them."""
    effects = {"pile_wall_bonds": {"strength_ratio": 1.0}}
    cfg = JackingConfig(condition="a", preset="test", effects=effects).resolved()
    site = build_site("a", cfg.spec, 0, None, cache, effects=cfg.effects)
    sim, state = _install_pile(site, cfg, PileGeometry())
    for layer in site.layers:
        soil = sim.materials[layer["material"]]
        pair = sim.materials.mixed(layer["material"], state.material)
        assert pair["cb_tens"] == pytest.approx(soil.cb_tens)
        assert pair["cb_shears"] == pytest.approx(soil.cb_shears)
        assert (soil.cb_tens > 0) == layer["bonded"]
    assert site.layers[0]["bonded"]  # the test preset's 2 m container is filling sand only

    _, plain = short_run(tmp_path / "plain", cache)
    meta, bonded = short_run(tmp_path / "bonded", cache, **effects)
    assert meta["pile_wall_bonds_at_end"] > 0
    assert meta["config"]["effects"] == {"pile_wall_bonds": {"strength_ratio": 1.0}}
    shaft = lambda f: float((f["outer_kN"] + f["inner_kN"]).mean())  # noqa: E731
    assert shaft(bonded) > shaft(plain)
