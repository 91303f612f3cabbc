"""The fitted size of an effect from a specimen that is not the model's (issue 24 part 6):
its spread is measured by running the model's scatter specimens with the fitted effect and
fitting every pair, one as the model and one as the measurement. Known answers on an
analytic model whose specimens differ both in their curve and in how strongly the effect
acts on them (the DEM's rolling resistance lifts one packing more than another)."""
import math

import numpy as np
import pytest

from analytic_lab import CurveModel
from jackdem.calib.executor import SerialExecutor
from jackdem.pipeline.discrepancy.measured import Channel, Measured
from jackdem.pipeline.discrepancy.noise import (NoiseModel, apparent_effect, paired_effect,
                                                seed_covariance)
from jackdem.pipeline.discrepancy.workflow import diagnose
from jackdem.pipeline.effects import check_effects

X = np.linspace(0.0, 1.0, 40)
SHAPE = np.sin(np.pi * X)
GAIN_SD = 0.25  # how much more or less the effect acts on one specimen than another


def specimen(seed: int) -> tuple[float, float, float]:
    """A specimen's offset, tilt and effect gain."""
    a, b, g = np.random.default_rng(seed).normal(0.0, 1.0, 3)
    return 3.0 * a, 3.0 * b, 1.0 + GAIN_SD * g


def gain_curve(effects: dict, seed: int) -> np.ndarray:
    a, b, gain = specimen(seed)
    rr = effects.get("rolling_resistance", {}).get("rr_fric", 0.0)
    return 50 + 20 * X + a * (1 + X) + 0.5 * b * np.cos(np.pi * X) + 300 * rr * gain * SHAPE


def test_pairs_measure_the_effects_own_scatter_that_the_baseline_cannot_see():
    seeds = list(range(1000, 1030))
    off = np.array([gain_curve({}, s) for s in seeds])
    on = np.array([gain_curve({"rolling_resistance": {"rr_fric": 0.1}}, s) for s in seeds])
    noise = NoiseModel(["q"], {"q": np.full(X.size, 0.01)},
                       seed_covariance({"q": off}, ["q"], seeds), scale=2.0)
    paired = paired_effect(noise, off, on)
    gains = np.array([specimen(s)[2] for s in seeds])
    # the offsets and tilts lie in the scatter's span and are whitened away: each pair's
    # fit is the ratio of the two specimens' gains
    ratios = gains[:, None] / gains[None, :]
    off_diagonal = ratios[~np.eye(len(seeds), dtype=bool)]
    assert paired["sd_one_pair"] == pytest.approx(np.std(off_diagonal, ddof=1), rel=0.1)
    assert paired["mean"] == pytest.approx(np.mean(off_diagonal), abs=0.03)
    # measured side: the gain's variance; model side: that of its reciprocal
    parts = paired["variance_parts"]
    assert parts["measured_specimen"] == pytest.approx(np.var(gains, ddof=1), rel=0.25)
    assert parts["model_specimen"] == pytest.approx(np.var(1 / gains, ddof=1), rel=0.25)
    assert paired["sd_by_model_specimens"]["8"] == pytest.approx(
        math.sqrt(np.var(gains, ddof=1) + np.var(1 / gains, ddof=1) / 8), rel=0.15)
    assert paired["sd_by_model_specimens"]["8"] < paired["sd_by_model_specimens"]["1"]
    # without the effect the specimens differ only along shapes the scatter spans
    baseline = apparent_effect(noise, on[0] - off[0])
    assert baseline < 0.3 * paired["sd"]
    assert paired_effect(noise, off[:4], on[:4]) is None  # a pair needs three others


@pytest.mark.slow
def test_the_range_from_another_specimen_covers_the_truth_as_often_as_it_says():
    truth = 0.1
    model = CurveModel(gain_curve, seeds=(0,), scatter_seeds=tuple(range(1000, 1016)),
                       check_every_candidate=True)
    z = []
    for data_seed in range(11, 19):  # eight measured specimens, none the model's
        rng = np.random.default_rng(data_seed + 100)
        y = gain_curve(check_effects({"rolling_resistance": {"rr_fric": truth}}, "lab"),
                       data_seed) + rng.normal(0.0, 1.0, X.size)
        measured = Measured("lab", [Channel("q", X, y[None, :], "x", "q", "biaxial", 100.0)],
                            "analytic")
        doc = diagnose(measured, model, SerialExecutor(),
                       candidates=["rolling_resistance"], detection=False).document
        [named] = doc["named_effects"]
        spread = named["sd_of_effect"]
        assert spread["specimen_from"].startswith("16 scatter specimens run with")
        fitted = named["parameters"]["rr_fric"]
        low, high = named["specimen_range"]["rr_fric"]
        z.append((fitted - truth) / ((high - low) / 2))
    from jackdem.pipeline.discrepancy.section import render_section
    html = render_section(doc, "c.png", "g.png", "analytic", "analytic")
    assert "16 scatter specimens run with the fitted effect" in html
    assert "a model averaging 8 specimens would narrow it to" in html
    z = np.abs(np.array(z))
    # 1 SD each way: about 2 in 3 within 1 SD, nearly all within 2; a range from the
    # baseline alone (the gain's scatter left out) would be 3-4x too narrow
    assert np.sum(z <= 2.0) >= 7
    assert 0.3 <= np.sqrt(np.mean(z ** 2)) <= 1.8
