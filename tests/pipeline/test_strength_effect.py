"""The per-layer in-situ strength effect: fric and bond strengths of one layer scaled
together, in lab specimens and in the site, and offered only where it can act."""
from __future__ import annotations

import pytest

from jackdem.calib.biaxial import QUASI_STATIC
from jackdem.pipeline.effects import EFFECTS, LAB, PILE, apply_lab, soil_params_with_effects
from jackdem.pipeline.soils import soil_sample, table2_parameters


def test_the_effect_scales_one_layers_friction_and_bonds_together():
    effect = EFFECTS["layer_strength"]
    assert set(effect.models) == {LAB, PILE}
    assert {p.name for p in effect.parameters} >= {"filling_sand", "coarse_sand"}
    assert all((p.low, p.off, p.high) == (0.5, 1.0, 10.0) for p in effect.parameters)
    sample = soil_sample("filling_sand", table2_parameters("filling_sand"), n=150)
    on = {"layer_strength": {"filling_sand": 3.0, "medium_sand": 0.5}}
    scaled, _ = apply_lab(sample, QUASI_STATIC, on, "filling_sand")
    for name in ("fric", "cb_tens", "cb_shears"):
        assert getattr(scaled.material, name) == pytest.approx(3 * getattr(sample.material, name))
    assert scaled.material.emod == sample.material.emod  # stiffness untouched
    other, _ = apply_lab(sample, QUASI_STATIC, on, "coarse_sand")  # not this layer's factor
    assert other.material == sample.material
    params = soil_params_with_effects(table2_parameters("medium_sand"), False, on,
                                      "medium_sand")
    assert params["fric"] == pytest.approx(0.5 * table2_parameters("medium_sand")["fric"])


def test_a_stronger_bonded_layer_has_more_cohesion_in_the_lab():
    from jackdem.calib.evaluate import evaluate

    sample = soil_sample("filling_sand", table2_parameters("filling_sand"), n=150)
    base = evaluate(sample, settings=QUASI_STATIC, seed=3, oedometer=False)
    strong, settings = apply_lab(sample, QUASI_STATIC,
                                 {"layer_strength": {"filling_sand": 3.0}}, "filling_sand")
    stronger = evaluate(strong, settings=settings, seed=3, oedometer=False)
    assert stronger.c_kPa > base.c_kPa + 5.0  # bonds x3 on the same packing


def test_a_lab_diagnosis_fits_only_its_own_layers_factor():
    from jackdem.pipeline.discrepancy.models import LabModel

    sample = soil_sample("medium_sand", table2_parameters("medium_sand"), n=150)
    model = LabModel("medium_sand", sample, (50.0, 100.0), (100.0, 200.0))
    assert [p.name for p in model.relevant_parameters("layer_strength")] == ["medium_sand"]


def test_the_site_materials_carry_the_layer_factor():
    from jackdem.pipeline.pile.site import profile_in_container, site_materials

    layers = profile_in_container("a", 10.0, None)
    plain, _, _ = site_materials(layers, None, 0.18, None)
    strong, meta, _ = site_materials(layers, None, 0.18,
                                     {"layer_strength": {"filling_sand": 2.0}})
    keys = [layer["key"] for layer in layers]
    k = keys.index("filling_sand")
    assert strong[k].fric == pytest.approx(2 * plain[k].fric)
    assert strong[k].cb_tens == pytest.approx(2 * plain[k].cb_tens)
    for j, key in enumerate(keys):
        if key != "filling_sand":
            assert strong[j].fric == plain[j].fric


def test_a_named_strength_factor_is_given_in_lab_terms(tmp_path):
    import json

    from jackdem.calib.evaluate import evaluate
    from jackdem.calib.executor import SerialExecutor
    from jackdem.pipeline.discrepancy.run import implied_macro
    from jackdem.pipeline.discrepancy.section import render_section
    from jackdem.pipeline.field import FIELD_DATA

    macro = implied_macro({"filling_sand": 3.0, "medium_sand": 1.0}, None, SerialExecutor(),
                          particles=150, seeds=(3,))
    assert set(macro) == {"filling_sand"}  # a factor of 1 says nothing
    m = macro["filling_sand"]
    base = evaluate(soil_sample("filling_sand", table2_parameters("filling_sand"), n=150),
                    settings=QUASI_STATIC, seed=3)
    assert m["c_kPa"] > base.c_kPa + 5.0 and m["table1"]["c_kPa"] == 5.0
    doc = json.loads((FIELD_DATA / "diagnosis" / "field-a" / "discrepancy.json").read_text())
    doc["named_effects"] = [{"name": "layer_strength", "parameters": {"filling_sand": 3.0},
                             "delta_bic": 50.0, "at_bound": [], "where": [],
                             "implied_macro": macro}]
    html = render_section(doc, "", "", "t", "t")
    assert "In lab terms, filling sand at 3× its strength: c = " in html
    assert "against Table 1's" in html
