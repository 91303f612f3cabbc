"""The field gap split by part (pipeline.discrepancy.parts): every pile effect belongs to
a part, a part's share is its best candidate's alone (a named effect's from its fit), and
the record's is the χ² share of the segment holding condition a's 2 m peak, the site's the
share of the diagonal-noise χ² that the model's own site scatter takes out."""
import pytest

from jackdem.pipeline.discrepancy.parts import gap_by_part, part_sentence
from jackdem.pipeline.effects import EFFECTS, PARTS, PILE


def test_every_pile_effect_belongs_to_a_known_part():
    for name, effect in EFFECTS.items():
        assert effect.part in PARTS, name
        assert effect.describe()["part"] == effect.part
    pile_parts = {e.part for e in EFFECTS.values() if PILE in e.models}
    assert pile_parts == set(PARTS)  # no part without a candidate


def row(name, closes, parameters, at_bound=(), checked=False):
    return {"name": name, "parameters": parameters, "closes_excess": closes,
            "at_bound": list(at_bound), "delta_bic": 100.0 * closes, "checked": checked,
            "chi2_best": 1030.0 - 1000.0 * closes}


def pile_doc():
    """chi2 1030 over 30 points: 1000 beyond the noise, so shares read off directly."""
    ranking = [row("shaft_factor_3d", 0.37, {"factor": 3.0},
                   ["factor at the top of its range (3)"], checked=True),
               row("rolling_resistance", 0.41, {"rr_fric": 0.5},
                   ["rr_fric at the top of its range (0.5)"], checked=True),
               row("layer_strength", 0.30, {"filling_sand": 10.0}, checked=True),
               row("section_joints", 0.012, {"pause_s": 5.0}),
               row("layer_boundary_offset", 0.02, {"boundary_2_m": 0.6}),
               row("axisymmetric_plug", -0.01, {"inner_friction_factor": 1.0})]
    return {"model": "pile", "model_setup": {"condition": "a"},
            "gap_before": {"chi2": 1030.0, "points": 30, "rms_z": 5.86},
            "named_effects": [{"name": "rolling_resistance", "parameters": {"rr_fric": 0.69},
                               "delta_bic": 500.0, "at_bound": [],
                               "widened": {"first_fit": {"parameters": {"rr_fric": 0.5}}}}],
            "ranking": ranking,
            "rounds": [{"ranking": ranking, "decision": "add rolling_resistance",
                        "chi2_after": 430.0,
                        "not_applicable": {"loading_rate": "pushed no faster"}}],
            "segments": [{"label": "depth 0-1.8 m", "points": 9, "chi2": 515.0,
                          "x_from": 0.0, "x_to": 1.8},
                         {"label": "depth 1.8-2.0 m", "points": 2, "chi2": 257.5,
                          "x_from": 1.8, "x_to": 2.0},
                         {"label": "depth 2.2-6 m", "points": 19, "chi2": 257.5,
                          "x_from": 2.2, "x_to": 6.0}]}


def test_each_part_reports_its_best_candidate_alone_and_a_named_one_by_its_fit():
    parts = {p["part"]: p for p in gap_by_part(pile_doc())}
    assert list(parts) == [*PARTS, "site", "record"]
    assert parts["geometry"]["best"]["name"] == "shaft_factor_3d"
    assert parts["geometry"]["closes_excess"] == pytest.approx(0.37)
    # the tube's plug made things worse: listed, but a part's share is never negative
    assert [c["name"] for c in parts["geometry"]["candidates"]] == [
        "shaft_factor_3d", "axisymmetric_plug"]
    soil = parts["soil"]
    # named: (1030 - 430) / 1000 from the round that added it, not the probe's 0.41
    assert soil["best"]["name"] == "rolling_resistance"
    assert soil["closes_excess"] == pytest.approx(0.6)
    assert soil["best"]["parameters"] == {"rr_fric": 0.69}
    assert "first fit rr_fric = 0.5" in part_sentence(soil)
    assert parts["construction"]["best"]["name"] == "section_joints"
    assert parts["construction"]["ruled_out"] == {"loading_rate": "pushed no faster"}
    assert "on its bound: boundary" not in part_sentence(parts["profile"])
    assert "on its bound: factor at the top" in part_sentence(parts["geometry"])


def test_the_records_share_is_that_of_the_segment_holding_the_2m_peak():
    record = gap_by_part(pile_doc())[-1]
    assert record["chi2_share"] == pytest.approx(0.25)
    # without it: (1030 - 257.5) / 28 points
    assert record["rms_z_without"] == pytest.approx((772.5 / 28) ** 0.5)
    doc = pile_doc()
    doc["model_setup"]["condition"] = "b"  # the 2 m peak is condition a's
    assert gap_by_part(doc)[-1]["chi2_share"] is None
    assert "no 2 m peak" in part_sentence(gap_by_part(doc)[-1])


def test_a_lab_diagnosis_has_no_parts():
    doc = pile_doc()
    doc["model"] = "lab"
    assert gap_by_part(doc) is None


def test_the_sites_share_is_what_its_scatter_takes_out_of_the_diagonal_chi2():
    doc = pile_doc()
    site = next(p for p in gap_by_part(doc) if p["part"] == "site")
    assert site["chi2_share"] is None and part_sentence(site).startswith("not in the noise")
    doc["noise_model"] = {"correlated": True,
                          "specimen_scatter": {"seeds": [1000, 1001, 1002], "scale": 4 / 3}}
    site = next(p for p in gap_by_part(doc) if p["part"] == "site")
    assert "not recorded" in part_sentence(site)  # a diagnosis from before the record
    doc["gap_before_without_scatter"] = {"chi2": 4120.0, "points": 30, "rms_z": 11.72}
    site = next(p for p in gap_by_part(doc) if p["part"] == "site")
    assert site["chi2_share"] == pytest.approx(0.75)  # 1 - 1030 / 4120
    assert part_sentence(site) == ("3 site seeds of the model's own in the noise take 75 % "
                                   "of the χ² of the diagonal noise alone (gap 11.72 "
                                   "without them)")
