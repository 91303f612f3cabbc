"""calib.odds against closed forms: one output is a normal interval probability; two
perfectly correlated outputs with matching tolerances are one output; independent ones
multiply."""
from __future__ import annotations

import math

import numpy as np
import pytest

from jackdem.calib.odds import verification_odds


def _interval(half_width: float, sd: float) -> float:
    return math.erf(half_width / (sd * math.sqrt(2.0)))


def _specimens(sd: float, n: int, seed: int) -> np.ndarray:
    """``n`` values whose sample SD is exactly ``sd``."""
    x = np.random.default_rng(seed).standard_normal(n)
    return (x - x.mean()) / x.std(ddof=1) * sd


def test_one_output_is_a_normal_interval():
    values = _specimens(1.2, 8, 0)
    for post, n, fraction in ((0.0, 8, 0.5), (0.4, 8, 0.5), (0.3, 32, 1.0)):
        p = verification_odds({"phi": 1.0}, {"phi": list(values)}, {"phi": post},
                              fraction=fraction, n=n)
        expected = _interval(fraction * 1.0, math.hypot(1.2 / math.sqrt(n), post))
        assert p == pytest.approx(expected, abs=0.004), (post, n, fraction)


def test_correlation_between_outputs_counts():
    a = _specimens(1.0, 8, 1)
    tolerances = {"c": 2.0, "phi": 1.0}
    # phi = -a/2 scaled so both errors, in tolerances, are the same draw: one output
    same = verification_odds(tolerances, {"c": list(a), "phi": list(-a / 2)},
                             {"c": 0.0, "phi": 0.0}, posterior_scale=0.0)
    assert same == pytest.approx(_interval(1.0, 1.0 / math.sqrt(8)), abs=0.004)
    # an independent second output multiplies the odds
    b = _specimens(0.5, 8, 2)
    b = b - np.dot(b, a) / np.dot(a, a) * a  # uncorrelated with a in the sample
    b = b / b.std(ddof=1) * 0.5
    both = verification_odds(tolerances, {"c": list(a), "phi": list(b)},
                             {"c": 0.0, "phi": 0.0}, posterior_scale=0.0)
    expected = _interval(1.0, 1 / math.sqrt(8)) * _interval(0.5, 0.5 / math.sqrt(8))
    assert both == pytest.approx(expected, abs=0.004)
    assert both < same


def test_more_seeds_and_a_better_answer_raise_the_odds_and_bad_input_is_named():
    values = {"phi": list(_specimens(1.1, 8, 3))}
    odds = [verification_odds({"phi": 1.0}, values, {"phi": 0.4}, n=n) for n in (8, 16, 32)]
    assert odds[0] < odds[1] < odds[2] < 1.0
    assert verification_odds({"phi": 1.0}, values, {"phi": 0.4}, posterior_scale=0.0) > odds[0]
    with pytest.raises(ValueError, match="lack specimen values"):
        verification_odds({"c": 2.0}, values, {"phi": 0.4})
    with pytest.raises(ValueError, match="at least two finite"):
        verification_odds({"phi": 1.0}, {"phi": [1.0]}, {"phi": 0.4})


def test_table2_md_gives_each_layers_odds_beside_within_half():
    import json

    from jackdem.pipeline.calibration.table2 import (calibrated_summary, table2_markdown,
                                                     table2_rows, within_half_odds)
    from jackdem.pipeline.field import FIELD_DATA

    docs = {p.stem[len("calibrated_"):]: json.loads(p.read_text())
            for p in sorted((FIELD_DATA / "calibration").glob("calibrated_*.json"))}
    assert len(docs) == 5
    md = table2_markdown(table2_rows(docs), None)
    for key, doc in docs.items():
        odds = within_half_odds(doc)
        # a perfect answer's odds bound this answer's (the posterior only adds error)
        assert 0.0 < odds["answer"] <= odds["perfect"] <= 1.0, key
        line = next(row for row in md.splitlines() if row.startswith(f"| {key} | ")
                    and "±" in row)
        assert f"({odds['answer']:.2f}; perfect {odds['perfect']:.2f})" in line, line
        assert (f"on these {odds['n']} seeds: {odds['answer']:.2f} for this answer"
                in calibrated_summary(doc))
    # a document without its specimens' values gives no odds rather than a wrong number
    bare = json.loads(json.dumps(docs["medium_sand"]))
    for entry in bare["verified"].values():
        entry.pop("values", None)
    assert within_half_odds(bare) is None
    ragged = json.loads(json.dumps(docs["medium_sand"]))
    first = next(iter(ragged["targets"]))
    ragged["verified"][first]["values"] = ragged["verified"][first]["values"][:-1]
    assert within_half_odds(ragged) is None
    ragged["verified"][first]["values"] = [float("nan")] * len(
        docs["medium_sand"]["verified"][first]["values"])
    assert within_half_odds(ragged) is None
