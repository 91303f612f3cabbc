"""Numerical lab tests (calib.biaxial, calib.oedometer, calib.evaluate) on small specimens.

Each test checks a physical expectation that a broken lab test would miss: the servo holds
σ3, bonds give cohesion, friction gives friction angle, stiffness gives Es, and a specimen
built from Table 1 has Table 1's unit weight.
"""
import math
from dataclasses import replace

import numpy as np
import pytest

from jackdem.calib.biaxial import SIGMA3_SCALED, LoadingSettings, run_biaxial
from jackdem.calib.evaluate import evaluate
from jackdem.calib.oedometer import run_oedometer
from jackdem.calib.rate import (largest_harmless_density_scale, protocol_checks,
                                rate_independent_below, rate_study)
from jackdem.calib.specimen import SoilSample, box_size, density_for_unit_weight, make_specimen
from jackdem.dem import Material

SMALL = 300  # discs: small enough for CI, large enough for a stable peak


def sand(**micro):
    params = dict(name="sand", density=density_for_unit_weight(19.0, 0.18), emod=1.0e8,
                  kratio=1.7, fric=0.8)
    params.update(micro)
    return Material(**params)


@pytest.fixture(scope="module")
def bonded_pair():
    """The same bonded material with and without bonds installed (without them its
    strengths act nowhere: a linear law's material, strengths 0)."""
    mat = sand(fric=0.6, cb_tens=3e5, cb_shears=3e5)
    settings = LoadingSettings(max_strain=0.04)
    bonded = evaluate(SoilSample(mat, bonded=True, n=SMALL), settings=settings, seed=3,
                      oedometer=False)
    loose = evaluate(SoilSample(replace(mat, cb_tens=0.0, cb_shears=0.0), bonded=False,
                                n=SMALL), settings=settings, seed=3, oedometer=False)
    return bonded, loose


def test_biaxial_holds_sigma3_and_records_a_peak():
    sample = SoilSample(sand(), n=SMALL)
    result = run_biaxial(sample, 100.0, LoadingSettings(max_strain=0.03), seed=1)
    curve = result.curve
    loading = curve[curve["axial_strain"] > 2e-3]
    # σ3 held within 2 % (interval-averaged wall stress) all through loading
    assert np.all(np.abs(loading["sigma3_kPa"] - 100.0) <= 2.0), loading["sigma3_kPa"].agg(
        ["min", "max"])
    assert result.sigma3_max_error <= 0.02
    assert curve["axial_strain"].iloc[-1] >= 0.03 or result.strain_at_peak > 0
    assert result.q_peak_kPa > 50.0  # frictional sand carries a deviator stress
    assert result.max_inertial_number < 1e-3  # quasi-static at the paper's 0.02 m/s


def test_bonds_give_cohesion(bonded_pair):
    bonded, loose = bonded_pair
    assert bonded.biaxial[0].bonds > 0 and loose.biaxial[0].bonds == 0
    assert bonded.c_kPa > 15.0, bonded.c_kPa
    assert abs(loose.c_kPa) < 8.0, loose.c_kPa
    assert bonded.c_kPa > loose.c_kPa + 15.0
    # bonds break during shearing (they are what gives the peak)
    assert any(b.broken_bonds > 0 for b in bonded.biaxial)


def test_friction_raises_friction_angle():
    settings = LoadingSettings(max_strain=0.04)
    low = evaluate(SoilSample(sand(fric=0.1), n=SMALL), settings=settings, seed=2,
                   oedometer=False)
    high = evaluate(SoilSample(sand(fric=1.0), n=SMALL), settings=settings, seed=2,
                    oedometer=False)
    assert high.phi_deg > low.phi_deg + 5.0, (low.phi_deg, high.phi_deg)
    assert low.r_squared > 0.9 and high.r_squared > 0.9


def test_oedometer_modulus_rises_with_emod():
    es = []
    for emod in (3e7, 1.5e8):
        result = run_oedometer(SoilSample(sand(emod=emod), n=SMALL), seed=4)
        strain = result.curve["strain"].to_numpy()
        assert np.all(np.diff(strain) > 0)  # more load, more compression
        es.append(result.es_MPa)
    assert es[0] > 0
    # five times stiffer contacts: a much stiffer skeleton (not necessarily 5×, contacts
    # also slide and rearrange)
    assert es[1] > 2.0 * es[0], es


def test_specimen_has_the_unit_weight_it_was_built_for():
    gamma = 17.6  # kN/m³, filling sand (paper Table 1)
    sample = SoilSample(sand(density=density_for_unit_weight(gamma, 0.18)), n=SMALL)
    sim = make_specimen(sample, seed=0)
    width, height = box_size(sim)
    unit_weight = sim.particles.mass.sum() * 9.81 / (width * height) / 1e3
    assert unit_weight == pytest.approx(gamma, rel=1e-3)


def test_bad_lab_input_is_named():
    with pytest.raises(ValueError, match="porosity"):
        SoilSample(sand(), porosity=0.9)
    with pytest.raises(ValueError, match="bonded"):
        SoilSample(sand(), bonded=True)
    with pytest.raises(ValueError, match="rate"):
        LoadingSettings(rate=-1.0)
    with pytest.raises(ValueError, match="rate_reference_kPa"):
        LoadingSettings(rate_reference_kPa=0.0)
    with pytest.raises(ValueError, match="timestep_safety"):
        LoadingSettings(timestep_safety=1.5)
    with pytest.raises(ValueError, match="sigma3"):
        run_biaxial(SoilSample(sand(), n=SMALL), -5.0)
    with pytest.raises(ValueError, match="100 and 200"):
        run_oedometer(SoilSample(sand(), n=SMALL), stages_kPa=(50, 150, 300))


def test_rate_independence_rules():
    import pandas as pd
    rows = [("rate", r, 1.0, c, p) for r, c, p in
            [(0.005, 10.0, 30.0), (0.01, 10.4, 30.2), (0.02, 10.9, 29.7), (0.05, 13.0, 30.1)]]
    rows += [("density_scale", 0.02, f, c, p) for f, c, p in
             [(1.0, 10.0, 30.0), (4.0, 10.5, 30.3), (25.0, 12.0, 30.0)]]
    table = pd.DataFrame(rows, columns=["series", "rate_m_s", "density_scale", "c_kPa",
                                        "phi_deg"])
    assert rate_independent_below(table, 1.0, 0.5) == 0.02
    assert rate_independent_below(table, 0.3, 0.5) is None
    assert largest_harmless_density_scale(table, 1.0, 0.5) == 4.0
    assert math.isclose(largest_harmless_density_scale(table, 0.1, 0.1), 1.0)


def test_protocol_check_against_the_slowest_rate():
    import pandas as pd
    rows = [{"series": "rate", "label": "0.005 m/s", "rate_m_s": 0.005, "c_kPa": 10.0,
             "phi_deg": 30.0, "c_seeds_kPa": [9.0, 11.0], "phi_seeds_deg": [29.0, 31.0],
             "max_inertial_number": 2e-5, "test_seconds": 40.0},
            {"series": "protocol", "label": "ok", "rate_m_s": 0.01, "c_kPa": 10.5,
             "phi_deg": 29.8, "c_seeds_kPa": [9.0, 12.0], "phi_seeds_deg": [28.6, 31.0],
             "max_inertial_number": 5e-5, "test_seconds": 20.0},
            {"series": "protocol", "label": "too fast", "rate_m_s": 0.05, "c_kPa": 12.0,
             "phi_deg": 30.0, "c_seeds_kPa": [11.0, 13.0], "phi_seeds_deg": [29.0, 31.0],
             "max_inertial_number": 2e-4, "test_seconds": 5.0}]
    checks = protocol_checks(pd.DataFrame(rows), 1.0, 0.5)
    assert checks["ok"]["within_tolerance"] and not checks["too fast"]["within_tolerance"]
    assert checks["ok"]["delta_c_kPa"] == pytest.approx(0.5)
    assert checks["ok"]["delta_phi_deg"] == pytest.approx(-0.2)
    # paired per-seed differences 0 and 1 kPa: standard error 0.5 kPa
    assert checks["ok"]["delta_c_se_kPa"] == pytest.approx(0.5)
    assert checks["too fast"]["delta_c_se_kPa"] == pytest.approx(0.0)
    # the same c and φ give the same strength; +2 kPa of c at φ = 30° adds 2c·√3 to σ1
    assert checks["too fast"]["strength_difference_max"] == pytest.approx(
        2 * 2.0 * math.sqrt(3.0) / (50.0 * 3.0 + 2 * 10.0 * math.sqrt(3.0)), rel=1e-9)


def test_rate_reference_holds_the_inertial_number_across_sigma3():
    """I = γ̇·d·√(ρ/p) ∝ v/√σ3 at the start: scaling v by √(σ3/σ_ref) makes it equal,
    a constant v leaves the 200 kPa test at half the 50 kPa one's."""
    assert SIGMA3_SCALED.platen_speed(50.0) == pytest.approx(0.01)
    assert SIGMA3_SCALED.platen_speed(200.0) == pytest.approx(0.02)
    assert LoadingSettings(rate=0.02).platen_speed(200.0) == 0.02
    sample = SoilSample(sand(), n=SMALL)
    imax = {}
    for name, load in (("scaled", LoadingSettings(rate=0.02, rate_reference_kPa=50.0,
                                                  max_strain=0.004)),
                       ("constant", LoadingSettings(rate=0.02, max_strain=0.004))):
        for s3 in (50.0, 200.0):
            result = run_biaxial(sample, s3, load, seed=5)
            imax[name, s3] = result.max_inertial_number
            assert result.info["rate_m_s"] == pytest.approx(load.platen_speed(s3))
    assert imax["scaled", 200.0] == pytest.approx(imax["scaled", 50.0], rel=0.15)
    assert imax["constant", 200.0] == pytest.approx(0.5 * imax["constant", 50.0], rel=0.15)


def test_rate_study_runs_protocols_on_the_same_specimens():
    """A small study end to end: the protocol row inherits the strain limit, and the
    inertial number follows the platen speed (0.01 m/s at 50 kPa < 0.02 < 0.04 m/s)."""
    study = rate_study(SoilSample(sand(), n=150), rates=(0.02, 0.04), density_scales=(),
                       seeds=(0, 1), settings=LoadingSettings(max_strain=0.01))
    table = study["table"].set_index("label")
    assert list(table["series"]) == ["rate", "rate", "protocol"]
    assert study["protocol_settings"]["sigma3_scaled"]["max_strain"] == 0.01
    assert table.loc["sigma3_scaled", "rate_m_s"] == pytest.approx(0.01)
    imax = table["max_inertial_number"]
    assert imax["sigma3_scaled"] < imax["0.02 m/s"] < imax["0.04 m/s"]
    check = study["protocols"]["sigma3_scaled"]
    assert check["reference_rate_m_s"] == 0.02
    assert check["delta_c_kPa"] == pytest.approx(table.loc["sigma3_scaled", "c_kPa"]
                                                 - table.loc["0.02 m/s", "c_kPa"])
    # the paired standard error is that of the per-seed differences
    dc = np.subtract(table.loc["sigma3_scaled", "c_seeds_kPa"], table.loc["0.02 m/s", "c_seeds_kPa"])
    assert check["delta_c_se_kPa"] == pytest.approx(np.std(dc, ddof=1) / np.sqrt(2))
