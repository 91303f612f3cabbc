"""Each micro-parameter is declared once (dem.parameters) and every reader agrees with it:
the pair table's rows, the mixing rules, Material's validation, the parameter files'
ranges, the calibration's default bounds and the rolling-resistance effect (issue 42)."""
import math

import pytest

from jackdem.dem import Material, Materials
from jackdem.dem import kernels as K
from jackdem.dem.parameters import MICRO_PARAMETERS, PAIR_FIELDS


def test_the_pair_table_rows_are_the_kernels_rows():
    rows = {"emod": K.T_EMOD, "kratio": K.T_KRATIO, "fric": K.T_FRIC, "rr_fric": K.T_RR,
            "cb_tens": K.T_CBT, "cb_shears": K.T_CBS, "dp_nratio": K.T_BETA,
            "hz_shear": K.T_HZ_SHEAR, "hz_poiss": K.T_HZ_POISS}
    assert {name: PAIR_FIELDS.index(name) for name in PAIR_FIELDS} == rows
    from jackdem.dem.parameters import LAW_ROW
    assert K.T_LAW == LAW_ROW and K.T_INV_KRATIO == LAW_ROW + 1


def test_mixing_follows_the_declared_rules():
    mats = Materials([Material("a", emod=1e8, kratio=1.0, fric=0.2, rr_fric=0.1),
                      Material("b", emod=3e8, kratio=3.0, fric=0.6, rr_fric=0.4)],
                     laws=["rrlinear", "rrlinear"])
    mix = mats.mixed(0, 1)
    assert mix["emod"] == pytest.approx(2 * 1e8 * 3e8 / 4e8)  # two half-springs in series
    assert mix["kratio"] == pytest.approx(2.0) and mix["fric"] == 0.2
    assert mix["rr_fric"] == 0.1
    same = Materials([Material("a", emod=2e8)]).mixed(0, 0)
    assert same["emod"] == pytest.approx(2e8)  # a material with itself keeps its own


def test_material_validates_by_the_table():
    for name, p in MICRO_PARAMETERS.items():
        low, high = p.valid
        bad = low if p.low_open else (low - 1.0)
        with pytest.raises(ValueError, match=rf"{name} = .* is out of range"):
            Material(**{name: bad})
        if high != math.inf:
            with pytest.raises(ValueError, match=rf"{name} = .* is out of range"):
                Material(**{name: high * 1.5 + 0.1})
        Material(**{name: p.default if p.default > low or not p.low_open else high})


def test_every_reader_takes_the_table():
    from jackdem.pipeline.calibration.layers import DEFAULT_BOUNDS
    from jackdem.pipeline.effects import EFFECTS
    from jackdem.pipeline.soils import PARAMETER_RANGES

    for name, (lo, hi) in PARAMETER_RANGES.items():
        assert (lo, hi) == MICRO_PARAMETERS[name].plausible
    for name, (lo, hi, log) in DEFAULT_BOUNDS.items():
        p = MICRO_PARAMETERS[name]
        assert (lo, hi) == p.search and log == p.search_log
        assert p.valid[0] <= lo < hi <= p.valid[1]
        assert p.plausible[0] <= lo < hi <= p.plausible[1]
    rolling = EFFECTS["rolling_resistance"].parameter("rr_fric")
    assert (rolling.low, rolling.high) == MICRO_PARAMETERS["rr_fric"].search
    assert rolling.allowed[1] == MICRO_PARAMETERS["rr_fric"].valid[1] == 1.0
