"""The design-method baseline (pipeline.baseline) against values computed by hand."""
import math

import numpy as np
import pytest

from jackdem.pipeline.report.baseline import BaselineInputs, bearing_factors, static_capacity


def test_bearing_factors_match_tables():
    # Prandtl–Reissner Nq and Nc as tabulated (e.g. Nq = 18.40, Nc = 30.14 at 30°)
    nq, nc = bearing_factors(30.0)
    assert nq == pytest.approx(18.40, abs=0.01) and nc == pytest.approx(30.14, abs=0.01)
    assert bearing_factors(0.0) == pytest.approx((1.0, math.pi + 2))


def test_static_capacity_by_hand_in_filling_sand():
    """Condition a, tip at 1 m: homogeneous filling sand (Table 1: γ 17.6, c 5, φ 18°);
    closed forms of every part, computed here independently of the stepwise code."""
    g, c, phi = 17.6, 5.0, 18.0
    k, alpha = 0.8, 0.5
    d, di, z = 0.18, 0.164, 1.0
    tan_d = math.tan(math.radians(phi - 5.0))
    outer = math.pi * d * (alpha * c * z + k * tan_d * g * z**2 / 2)
    nq = math.exp(math.pi * math.tan(math.radians(phi))) * math.tan(math.radians(45 + phi / 2)) ** 2
    nc = (nq - 1) / math.tan(math.radians(phi))
    qb = nq * g * z + nc * c
    annulus = qb * math.pi / 4 * (d**2 - di**2)
    base = qb * math.pi / 4 * di**2
    a = 4 * k * tan_d / di  # Randolph et al. (1991): σ(h) = γ/a·(e^{ah} − 1)
    friction = math.pi * di * (alpha * c * z + k * tan_d * g / a * ((math.exp(a * z) - 1) / a - z))
    row = static_capacity("a", [z]).iloc[0]
    assert row["outer_kN"] == pytest.approx(outer, rel=1e-4)
    assert row["annulus_kN"] == pytest.approx(annulus, rel=1e-9)
    assert row["plug_base_kN"] == pytest.approx(base, rel=1e-9)
    assert row["plug_friction_kN"] == pytest.approx(friction, rel=1e-9)
    assert row["plugged"] == (friction > base)
    assert row["total_kN"] == pytest.approx(outer + annulus + min(friction, base), rel=1e-4)
    # hand values (kN): 2.333 outer, 0.683 annulus, 3.339 base, 8.30 plug friction
    assert (round(outer, 2), round(annulus, 2), round(base, 2), round(friction, 1)) == \
        (2.33, 0.68, 3.34, 8.3)


def test_capacity_grows_with_depth_and_short_plug_cores():
    frame = static_capacity("b", np.arange(0.2, 6.01, 0.2))
    assert np.all(np.diff(frame["outer_kN"]) > 0)
    short = static_capacity("b", [3.0], plug_lengths_m=[0.05]).iloc[0]
    assert not short["plugged"] and short["plug_kN"] == short["plug_friction_kN"]


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="condition"):
        static_capacity("c", [1.0])
    with pytest.raises(ValueError, match="BaselineInputs.k"):
        BaselineInputs(k=-1)
