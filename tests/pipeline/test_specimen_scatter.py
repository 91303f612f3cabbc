"""Specimen scatter in the discrepancy noise (issue 24 part 6): a measurement never comes
from the model's own specimen. On an analytic model whose specimens differ by a whole-curve
offset, data from another specimen raise a false alarm without the model's own scatter in
the noise and none with it, and a hidden effect is still recovered; the noise algebra
against known answers."""
import math

import numpy as np
import pytest

from analytic_lab import CurveModel
from jackdem.calib.executor import SerialExecutor
from jackdem.pipeline.discrepancy.measured import Channel, Measured
from jackdem.pipeline.discrepancy.noise import (NoiseModel, ledoit_wolf, scatter_scale,
                                                seed_covariance)
from jackdem.pipeline.discrepancy.run import DiagnosisConfig, scatter_seed_list
from jackdem.pipeline.discrepancy.workflow import Residual, diagnose
from jackdem.pipeline.effects import check_effects

X = np.linspace(0.0, 1.0, 40)
SPECIMEN_SD = 3.0  # a specimen's offset: a curve a few % stronger or weaker everywhere


def specimen_curve(effects: dict, seed: int) -> np.ndarray:
    """One specimen: a base curve, the specimen's own offset and tilt (seeded), and the
    rolling-resistance shape of an effect."""
    rng = np.random.default_rng(seed)
    a, b = rng.normal(0.0, SPECIMEN_SD, 2)
    y = 50 + 20 * X + a * (1 + X) + 0.5 * b * np.cos(np.pi * X)
    rr = effects.get("rolling_resistance", {}).get("rr_fric", 0.0)
    return y + 300 * rr * np.sin(np.pi * X)


def measured_specimen(effects: dict, seed: int, noise_seed: int = 0) -> Measured:
    rng = np.random.default_rng(noise_seed)
    y = specimen_curve(effects, seed) + rng.normal(0.0, 1.0, X.size)
    return Measured("lab", [Channel("q", X, y[None, :], "x", "q", "biaxial", 100.0)],
                    "analytic")


def run(measured, scatter_seeds=()):
    # a lab-kind model whose specimens scatter like a DEM specimen's (whole curves)
    model = CurveModel(specimen_curve, seeds=(0,), scatter_seeds=tuple(scatter_seeds))
    return diagnose(measured, model, SerialExecutor(), candidates=["rolling_resistance",
                                                                   "loading_rate"]).document


SCATTER = tuple(range(1000, 1012))


@pytest.mark.slow
def test_other_specimen_raises_a_false_alarm_only_without_the_models_scatter():
    alarms_without, alarms_with = 0, 0
    for data_seed in range(11, 17):  # six specimens that are not the model's
        measured = measured_specimen({}, data_seed)
        without, with_ = run(measured), run(measured, SCATTER)
        alarms_without += not without["verdict"].startswith("no missing effect")
        alarms_with += not with_["verdict"].startswith("no missing effect")
        assert with_["noise_model"]["correlated"]
        # the gap the diagonal noise alone gives is recorded beside it: the other run's
        assert with_["gap_before_without_scatter"]["chi2"] == pytest.approx(
            without["gap_before"]["chi2"])
        assert "gap_before_without_scatter" not in without
    assert alarms_without >= 4  # the offset alone is "significant" on most
    assert alarms_with == 0
    from jackdem.pipeline.discrepancy.section import render_section
    html = render_section(with_, "c.png", "g.png", "analytic", "analytic")
    assert "specimen-to-specimen scatter: covariance of one specimen" in html.replace(
        "&#39;", "'")


@pytest.mark.slow
def test_a_hidden_effect_in_another_specimen_is_still_named_and_recovered():
    truth = {"rolling_resistance": {"rr_fric": 0.1}}
    for data_seed in (12, 13):
        r = run(measured_specimen(check_effects(truth, "lab"), data_seed), SCATTER)
        assert [e["name"] for e in r["named_effects"]] == ["rolling_resistance"]
        assert r["named_effects"][0]["parameters"]["rr_fric"] == pytest.approx(0.1, rel=0.2)
        assert r["gap_shrink"] >= 0.6
        # the spread a change of specimen and the noise give the fit (1 SD each way):
        # the truth lies within 3 SD of the fit
        low, high = r["named_effects"][0]["specimen_range"]["rr_fric"]
        fitted, sd = r["named_effects"][0]["parameters"]["rr_fric"], (high - low) / 2
        assert low < fitted < high and abs(fitted - 0.1) < 3 * sd


def test_ledoit_wolf_leaves_plenty_of_samples_alone_and_shrinks_few():
    rng = np.random.default_rng(0)
    cov = np.array([[1.0, 0.8], [0.8, 1.0]])
    many = rng.multivariate_normal([0, 0], cov, size=4000)
    shrunk, lam = ledoit_wolf(many / many.std(axis=0))
    assert lam < 0.02 and shrunk[0, 1] == pytest.approx(0.8, abs=0.03)
    few = rng.normal(size=(4, 30))  # 4 samples of 30 independent variables
    _, lam_few = ledoit_wolf(few / few.std(axis=0, ddof=1))
    assert lam_few > 0.3  # much of a sample correlation from 4 specimens is chance


def test_seed_covariance_keeps_each_points_sd_and_a_common_offset_correlated():
    rng = np.random.default_rng(1)
    offsets = rng.normal(0, 2.0, 40)
    curves = {"q": 10 + offsets[:, None] * np.ones(12)[None, :]
              + rng.normal(0, 0.1, (40, 12))}
    s = seed_covariance(curves, ["q"], range(40))
    sd = np.sqrt(np.diag(s.cov))
    assert np.allclose(sd, np.std(curves["q"], axis=0, ddof=1))
    corr = s.cov[0, 5] / (sd[0] * sd[5])
    assert corr > 0.9
    with pytest.raises(ValueError, match="3 or more seeds"):
        seed_covariance({"q": curves["q"][:2]}, ["q"], [0, 1])


def test_whitened_chi2_is_the_mahalanobis_form():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(6, 6))
    spec = a @ a.T
    from jackdem.pipeline.discrepancy.noise import SeedScatter
    noise = NoiseModel(["q"], {"q": np.full(6, 0.5)}, SeedScatter(["q"], [6], spec, [0], 0.0),
                       scale=2.0)
    r = rng.normal(size=6)
    sigma = np.diag(np.full(6, 0.5)) + 2.0 * spec
    assert noise.chi2(r, np.ones(6, bool)) == pytest.approx(r @ np.linalg.solve(sigma, r))
    res = Residual({"q": r / np.sqrt(np.diag(sigma))}, {"q": np.sqrt(np.diag(sigma))},
                   noise, {"q": r})
    inside = np.array([True, True, False, False, True, False])
    sub = sigma[np.ix_(inside, inside)]
    assert res.segment_chi2("q", inside) == pytest.approx(
        r[inside] @ np.linalg.solve(sub, r[inside]))


def test_specimen_variance_counts_both_sides_means():
    assert scatter_scale(1, 1) == 2.0  # one model specimen against one measured
    assert scatter_scale(4, 1) == pytest.approx(1.25)
    assert scatter_scale(1, 3) == pytest.approx(1 + 1 / 3)


def test_scatter_seeds_avoid_the_models_seeds_and_bad_counts_are_refused():
    assert scatter_seed_list(3, (1000, 5)) == (1001, 1002, 1003)
    assert scatter_seed_list(0, (0,)) == ()
    for bad in (2, -1, True, 1.5):
        with pytest.raises(ValueError, match="--scatter-seeds"):
            DiagnosisConfig(measured="m.csv", model="lab", out="o", layer="1",
                            scatter_seeds=bad)
    assert math.isfinite(DiagnosisConfig(measured="m.csv", model="lab", out="o", layer="1",
                                         scatter_seeds=0).scatter_seeds)
