"""Lab protocols: named settings, what records say about them, the stop rule and the
equivalence test of a verification (issue 44)."""
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from jackdem.calib.biaxial import (LAB_1, LAB_2, LAB_2A, PROTOCOLS, LoadingSettings,
                                   StopRule, protocol_of_record)
from jackdem.calib.calibrate import equivalence_half_width, seeds_for_equivalence, summarise
from jackdem.calib.fit import Target

ROOT = Path(__file__).resolve().parents[2]
#: a calibrated file written before protocols had names (lab-1, 2026-12-14)
OLD = ROOT / "tests" / "data" / "lab1_calibrated_silty_clay.json"


def test_lab_1_describes_itself_as_the_records_made_before_protocols_had_names():
    """A field added later stays out of a record at its default, so a history or
    calibrated file written before protocols were named still names lab-1."""
    loading = json.loads(OLD.read_text())["loading"]
    assert LAB_1.describe() == loading
    assert LoadingSettings(**loading).protocol == "lab-1"
    assert protocol_of_record({"loading": loading}) == "lab-1"
    assert protocol_of_record({"protocol": "lab-2"}) == "lab-2"
    assert protocol_of_record({"units": "SI"}) is None
    assert replace(LAB_1, rate=0.03).protocol == "custom"
    assert {p.protocol for p in PROTOCOLS.values()} == set(PROTOCOLS)


def test_a_strain_rate_scales_the_platen_speed_with_the_specimen_height():
    assert LAB_1.platen_speed(100.0, 1.5) == 0.01  # a speed in m/s, whatever the size
    assert LAB_2.platen_speed(100.0, 1.0) == pytest.approx(0.006365)
    assert LAB_2.platen_speed(100.0, 2.0) == pytest.approx(0.01273)
    assert LAB_2.platen_speed(100.0, 2.0, bonded=False) == pytest.approx(0.018)
    assert LAB_2A.platen_speed(100.0, 2.0, bonded=False) == pytest.approx(0.036)
    assert LAB_2A.protocol == "custom"  # a rejected candidate is no protocol
    # lab-2 gives a bonded 1600-disc specimen (1.571 m high) lab-1's 0.01 m/s within 0.1 %,
    # and an 800-disc one the same strain rate, where lab-1 shears it 1.41x faster
    from jackdem.calib.specimen import SoilSample
    from jackdem.dem import Material
    h1600, h800 = (SoilSample(Material(), n=n).box()[3] for n in (1600, 800))
    assert LAB_2.platen_speed(50.0, h1600) == pytest.approx(0.01, rel=1e-3)
    assert (LAB_1.platen_speed(50.0, h800) / h800) / (LAB_2.platen_speed(50.0, h800) / h800) \
        == pytest.approx(2 ** 0.5, rel=2e-3)
    with pytest.raises(ValueError, match="strain_rate_unbonded needs strain_rate"):
        LoadingSettings(strain_rate_unbonded=0.01)
    with pytest.raises(ValueError, match="strain_rate"):
        LoadingSettings(strain_rate=-1.0)


def peaked_curve(peak_at=0.03, drop_to=0.7, end=0.08):
    ea = np.arange(0.001, end + 1e-9, 0.001)
    q = np.where(ea <= peak_at, 100 * ea / peak_at,
                 100 - (100 - 100 * drop_to) * np.minimum(1, (ea - peak_at) / 0.02))
    return ea, q


def test_the_stop_rule_stops_past_the_peak_and_at_the_cap():
    ea, q = peaked_curve()
    k, q_fail = StopRule().replay(ea, q)
    # 1 % past the peak and below 85 % of it: q falls 1.5 kPa per 0.1 %, so 85 kPa is
    # reached at 3 % + 1 %; the first row beyond both is 4.1 %
    assert ea[k] == pytest.approx(0.041) and q_fail == pytest.approx(100.0)
    rising = 50 * np.arange(0.001, 0.0801, 0.001)
    k, q_fail = StopRule().replay(np.arange(0.001, 0.0801, 0.001), rising)
    assert k == len(rising) - 1 and q_fail == pytest.approx(rising[-1])  # no peak: the cap


def test_a_plateau_ends_a_curve_without_a_peak_and_a_gentle_softening():
    ea = np.arange(0.001, 0.0801, 0.001)
    q = 100 * (1 - np.exp(-ea / 0.005))  # levels off, never peaks before the cap
    rule = StopRule(plateau_strain=0.01, plateau_rise=0.01)
    k, q_fail = rule.replay(ea, q)
    # q gains less than 1 kPa over the last 1 % from ε = 3.3 %: 100·e^(-ε/0.005)·(e^2 − 1) < 1
    expected = 0.01 + 0.005 * math.log(100 * (1 - math.exp(-2)))
    assert ea[k] == pytest.approx(expected, abs=1.5e-3)
    assert q_fail == pytest.approx(q[: k + 1].max()) and q_fail > 0.98 * q.max()
    assert StopRule().replay(ea, q)[0] == len(ea) - 1  # lab-1 runs it to the cap
    soft_ea, soft_q = peaked_curve(drop_to=0.95)  # softens 5 %: never below 85 %
    assert StopRule().replay(soft_ea, soft_q)[0] == len(soft_ea) - 1
    assert soft_ea[rule.replay(soft_ea, soft_q)[0]] < 0.045


def test_verification_is_an_equivalence_test():
    """A mean inside the tolerance by luck, with a wide interval, does not pass."""
    target = Target("c_kPa", 30.0, 3.0)
    rows = [{"outputs": {"c_kPa": v}} for v in (24.0, 36.0, 27.0, 33.0, 30.5, 31.5, 22.0, 38.0)]
    entry = summarise(rows, (target,), ())["c_kPa"]
    assert entry["within"] and not entry["ok"]
    lo, hi = entry["interval90"]
    assert lo < 27.0 and hi > 33.0
    tight = [{"outputs": {"c_kPa": 30 + d}} for d in np.linspace(-1, 1, 16)]
    entry = summarise(tight, (target,), ())["c_kPa"]
    assert entry["ok"] and entry["interval90"][0] > 27.0
    # t(0.95, 15) = 1.753
    assert equivalence_half_width(1.0, 16) == pytest.approx(1.753, abs=1e-3)


def test_seeds_for_equivalence_follow_the_scatter():
    # silty clay's c: about 6 kPa per 1600-disc specimen against ±3 kPa (issue 44: "about
    # 35 specimens" for odds 0.8 with a centred answer)
    n = seeds_for_equivalence(6.0, 3.0)
    assert 33 <= n <= 40
    assert seeds_for_equivalence(0.5, 3.0) == 16  # at least 16
    assert seeds_for_equivalence(60.0, 3.0) == 64  # at most 64
    # the chosen n passes with odds 0.8 when the mean is on the target (simulated)
    rng = np.random.default_rng(1)
    passes = 0
    for _ in range(2000):
        v = rng.normal(30.0, 6.0, n)
        half = equivalence_half_width(v.std(ddof=1) / math.sqrt(n), n)
        passes += abs(v.mean() - 30.0) + half <= 3.0
    assert 0.7 < passes / 2000 < 0.9


def test_a_file_calibrated_with_one_protocol_is_not_verified_with_another(tmp_path):
    from jackdem.pipeline.calibration.layers import verification_settings

    assert verification_settings(OLD, None) == LAB_1
    with pytest.raises(ValueError, match="lab protocol lab-1.*lab-2"):
        verification_settings(OLD, LAB_2)
    mine = tmp_path / "mine.json"
    mine.write_text(json.dumps({"units": "SI", "protocol": "lab-2", "layers": {}}))
    assert verification_settings(mine, None) == LAB_2


def test_a_prior_of_another_protocol_is_refused_by_name():
    from jackdem.calib.calibrate import CalibrationConfig
    from jackdem.calib.fit import Dimension, SearchSpace
    from jackdem.calib.prior import why_incompatible

    space = SearchSpace((Dimension("fric", 0.1, 1.0),))
    config = CalibrationConfig(name="x", space=space, targets=(Target("phi_deg", 30.0, 1.0),),
                               evaluator={"protocol": "lab-2", "loading": LAB_2.describe()})
    old = {"space": space.to_dict(), "evaluator": {"loading": LAB_1.describe()}}
    assert why_incompatible(old, config) == ("made with lab protocol lab-1, this calibration "
                                             "uses lab-2")


def test_loading_faster_scales_whatever_rate_the_protocol_sets():
    """The loading-rate effect acts through faster(): on a protocol of strain rates it must
    scale them, not the unused speed in m/s (it did, and the effect did nothing)."""
    for protocol in (LAB_1, LAB_2, LAB_2A):
        fast = protocol.faster(2.5)
        for bonded in (True, False):
            assert fast.platen_speed(100.0, 1.3, bonded) == pytest.approx(
                2.5 * protocol.platen_speed(100.0, 1.3, bonded))
    assert LAB_1.faster(2.0).rate == 0.02
