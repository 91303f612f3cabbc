"""The record's plausibility panel: UWA-05 against its published formulas, unit pressures
against hand arithmetic, and the verdicts on the shipped field curves."""
from __future__ import annotations

import math

import pytest

from jackdem.pipeline.report.plausibility import (_layer_lookup, area_ratio, full_area,
                                                  plausibility, typical_qc, uniform_qc_for,
                                                  uwa05_capacity)

A_FULL = math.pi * 0.18 ** 2 / 4  # the 180 mm pipe of paper Sec. 2.3


def test_uwa05_base_is_its_published_ratio_of_the_cone_resistance():
    layer_at = _layer_lookup("a")
    # plugged: A_r,eff = 1 and q_b = 0.6 q_c; coring: A_r,eff = 1 − (164/180)² = 0.170
    assert full_area() == pytest.approx(A_FULL)
    assert area_ratio(0.0) == 1.0
    assert area_ratio(1.0) == pytest.approx(1 - (0.164 / 0.18) ** 2)
    plugged = uwa05_capacity(1.0, layer_at, lambda row: 10.0, ifr=0.0)
    assert plugged["base_kN"] == pytest.approx(0.6 * 10e3 * A_FULL)
    coring = uwa05_capacity(1.0, layer_at, lambda row: 10.0, ifr=1.0)
    assert coring["base_kN"] == pytest.approx((0.15 + 0.45 * area_ratio(1.0)) * 10e3 * A_FULL)
    assert coring["shaft_kN"] < plugged["shaft_kN"]  # A_r,eff^0.3 on the radial stress
    # the shaft grows with depth and with q_c
    deeper = uwa05_capacity(3.0, layer_at, lambda row: 10.0, ifr=0.0)
    stiffer = uwa05_capacity(1.0, layer_at, lambda row: 20.0, ifr=0.0)
    assert deeper["shaft_kN"] > plugged["shaft_kN"] and stiffer["shaft_kN"] > plugged["shaft_kN"]


def test_the_implied_cone_resistance_reproduces_the_resistance():
    layer_at = _layer_lookup("b")
    qc = uniform_qc_for(300.0, 3.0, "b")
    assert uwa05_capacity(3.0, layer_at, lambda row: qc, ifr=0.0)["total_kN"] == \
        pytest.approx(300.0, rel=1e-6)


def test_the_field_record_against_the_band():
    a = plausibility("a")
    peak = next(r for r in a["rows"] if r["depth_m"] == 2.0)
    # 837 kN (mean of TP1-TP3, Sec. 3) on π·0.18²/4 = 0.0254 m²: 32.9 MPa
    assert peak["field_kN"] == pytest.approx(837.3, abs=0.5)
    base_area = math.pi * 0.18 ** 2 / 4
    assert peak["q_full_base_MPa"] == pytest.approx(peak["field_kN"] / base_area / 1e3)
    assert 32.5 < peak["q_full_base_MPa"] < 33.5
    assert peak["q_annulus_MPa"] > 5 * peak["q_full_base_MPa"]
    assert peak["above_band"] and 2.0 in a["beyond_any_soil_at_m"]
    assert peak["implied_uniform_qc_MPa"] > max(hi for _, hi in typical_qc().values())
    assert "beyond any Table 1 soil" in a["statement"]
    b = plausibility("b")
    assert not any(r["above_band"] for r in b["rows"] if r["depth_m"] <= 5)


def test_the_gap_is_split_by_segment_and_the_peak_reported_separately():
    import json

    from jackdem.pipeline.discrepancy.section import segment_shares
    from jackdem.pipeline.field import FIELD_DATA

    a = json.loads((FIELD_DATA / "diagnosis" / "field-a" / "discrepancy.json").read_text())
    shares = segment_shares(a)
    assert sum(r["share"] for r in shares["rows"]) == pytest.approx(1.0)
    peak = shares["without_peak"]
    assert peak and "2 m" in peak["segments"][0]
    # χ² without the peak segment over the points left, from the segments themselves
    rest = [s for s in a["segments"] if not (s["x_from"] <= 2.0 <= s["x_to"])]
    assert peak["rms_z"] == pytest.approx(
        math.sqrt(sum(s["chi2"] for s in rest) / sum(s["points"] for s in rest)))
    b = json.loads((FIELD_DATA / "diagnosis" / "field-b" / "discrepancy.json").read_text())
    assert segment_shares(b)["without_peak"] is None  # b has no peak to set aside
