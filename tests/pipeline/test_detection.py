"""Detection limits of a diagnosis that ends within the noise (issue 24 part 6): the
non-centrality against the textbook power of a z-test, the limit of a linear effect in
white noise against its closed form, and, on an analytic model, that an effect twice the
reported limit is found and one a third of it passes as noise."""
import math

import numpy as np
import pytest

from analytic_lab import CurveModel
from jackdem.calib.executor import SerialExecutor
from jackdem.calib.fit import Dimension
from jackdem.pipeline.discrepancy.detection import (describe_limit, detection_limits,
                                                    required_noncentrality)
from jackdem.pipeline.discrepancy.measured import Channel, Measured
from jackdem.pipeline.discrepancy.noise import NoiseModel
from jackdem.pipeline.discrepancy.workflow import Candidate, diagnose
from jackdem.pipeline.effects import EFFECTS, check_effects

X = np.linspace(0.0, 1.0, 120)  # enough points that one curve's noise estimate is steady
SIGNATURE = np.sin(np.pi * X)  # the rolling-resistance shape of the analytic model


def test_noncentrality_is_the_power_of_a_two_sided_z_test():
    # one degree of freedom: chi2 = (Z + sqrt(lam))^2, so power 0.5 at alpha 0.05 needs
    # sqrt(lam) = z_0.975 = 1.960, and power 0.9 needs 1.960 + z_0.9 = 1.960 + 1.2816
    assert required_noncentrality(1, 0.05, 0.5) == pytest.approx(1.95996 ** 2, abs=0.01)
    assert required_noncentrality(1, 0.05, 0.9) == pytest.approx(3.24151 ** 2, abs=0.02)
    # more points hide the same shift among more noise
    assert required_noncentrality(100, 0.01) > required_noncentrality(10, 0.01)
    with pytest.raises(ValueError, match="points"):
        required_noncentrality(0, 0.01)


class LinearRunner:
    """Outputs of a model whose curve is 300·rr_fric·SIGNATURE, for effect sets."""

    def outputs(self, effect_sets):
        return [{"q": 300.0 * check_effects(e, "lab").get("rolling_resistance", {}).get(
            "rr_fric", 0.0) * SIGNATURE} for e in effect_sets]


def _white_noise_and_rolling(sd: float):
    """White noise of SD ``sd`` on X, and the rolling-resistance candidate over its range."""
    p = EFFECTS["rolling_resistance"].parameters[0]
    return (NoiseModel(["q"], {"q": np.full(X.size, sd ** 2)}),
            Candidate("rolling_resistance", [Dimension(p.name, p.low, p.high, p.log)]))


def test_limit_of_a_linear_effect_in_white_noise_is_its_closed_form():
    sd = 2.0
    noise, cand = _white_noise_and_rolling(sd)
    rows = detection_limits(LinearRunner(), [cand], {}, {"q": np.zeros(X.size)}, noise,
                            X.size, 0.01)
    (row,) = rows  # "off" is the bottom of the range: one side only
    lam = required_noncentrality(X.size, 0.01)
    # lam = (rr · 300 · |SIGNATURE| / sd)²
    expected = math.sqrt(lam) * sd / (300.0 * np.linalg.norm(SIGNATURE))
    assert row["detectable_from"] == pytest.approx(expected, rel=1e-9)
    assert row["probe"] == pytest.approx(0.25) and row["off"] == 0.0
    # the test per candidate: the fitted amplitude's SD is sd / |300·S| in rr_fric; one
    # side tested at alpha, power 0.9: (z_0.99 + z_0.9) SDs
    from scipy.stats import norm
    one = (norm.isf(0.01) + norm.ppf(0.9)) * sd / (300.0 * np.linalg.norm(SIGNATURE))
    assert row["per_candidate"]["detectable_from"] == pytest.approx(one, rel=1e-9)
    assert row["limit"] == max(one, expected)
    assert "from about" in describe_limit(row)
    # a hundred times the noise: not within the range any more, and said so
    loud = NoiseModel(["q"], {"q": np.full(X.size, (100 * sd) ** 2)})
    far = detection_limits(LinearRunner(), [cand], {}, {"q": np.zeros(X.size)}, loud,
                           X.size, 0.01)[0]
    assert far["detectable_from"] is None and far["limit"] is None
    assert "none within its range with these data" in describe_limit(far)


class DivergingRunner(LinearRunner):
    """As :class:`LinearRunner`, but every run that differs from the baseline in anything
    (even 1 ppm of loading rate) also diverges by a fixed shape orthogonal to the signature,
    as chaotic DEM runs do."""

    DIVERGENCE = 3.0 * (np.cos(7 * np.pi * X) - np.cos(7 * np.pi * X) @ SIGNATURE
                        / (SIGNATURE @ SIGNATURE) * SIGNATURE)

    def outputs(self, effect_sets):
        return [{"q": out["q"] + (self.DIVERGENCE if e else 0.0)}
                for e, out in zip(effect_sets, super().outputs(effect_sets))]


def test_the_models_own_divergence_is_not_counted_as_signal():
    sd = 2.0
    noise, cand = _white_noise_and_rolling(sd)
    clean = detection_limits(LinearRunner(), [cand], {}, {"q": np.zeros(X.size)}, noise,
                             X.size, 0.01)[0]
    (row,) = detection_limits(DivergingRunner(), [cand], {}, {"q": np.zeros(X.size)}, noise,
                              X.size, 0.01)
    lam_d = float(DivergingRunner.DIVERGENCE @ DivergingRunner.DIVERGENCE) / sd ** 2
    assert row["chaos_noncentrality"] == pytest.approx(lam_d)
    assert row["probe_noncentrality_raw"] == pytest.approx(
        clean["probe_noncentrality"] + lam_d)
    # without the subtraction the limit would be optimistic; with it, the clean one
    assert row["detectable_from"] == pytest.approx(clean["detectable_from"], rel=1e-9)


def _curve(effects, seed=0):
    """50 + 20x plus the rolling shape; one specimen, no scatter."""
    return 50 + 20 * X + 300 * effects.get("rolling_resistance", {}).get(
        "rr_fric", 0.0) * SIGNATURE


def _measured(rr, noise_seed):
    rng = np.random.default_rng(noise_seed)
    y = _curve({"rolling_resistance": {"rr_fric": rr}}) + rng.normal(0.0, 1.0, X.size)
    return Measured("lab", [Channel("q", X, y[None, :], "x", "q", "biaxial", 100.0)],
                    "analytic")


def _diagnose(measured):
    # cheap runs, as for the DEM lab model: detection limits by default
    return diagnose(measured, CurveModel(_curve, check_every_candidate=True), SerialExecutor(),
                    candidates=["rolling_resistance"], fit_calls=3).document


@pytest.mark.slow
def test_an_effect_above_the_limit_is_found_and_one_below_passes_as_noise():
    null = _diagnose(_measured(0.0, 0))
    assert null["verdict"].startswith("no missing effect")
    (row,) = null["detection_limits"]["rows"]
    limit = row["limit"]
    assert 0.0 < limit < 0.05  # unit noise against a 300-unit signature
    found = [bool(_diagnose(_measured(2.0 * limit, s))["named_effects"]) for s in range(4)]
    missed = [bool(_diagnose(_measured(limit / 3.0, s))["named_effects"]) for s in range(4)]
    assert all(found)
    assert sum(missed) <= 1
    from jackdem.pipeline.discrepancy.section import render_section
    html = render_section(null, "c.png", "g.png", "analytic", "analytic")
    assert "What these data can tell from none" in html
    # every diagnosis reports the limits, against the model as it started; a named
    # effect lies beyond its own
    named = _diagnose(_measured(0.2, 0))
    (row,) = named["detection_limits"]["rows"]
    assert named["named_effects"][0]["parameters"]["rr_fric"] > row["limit"]


def test_a_specimen_offset_fakes_an_offset_effect_of_its_own_size():
    # specimens that differ by an offset a ~ N(0, 2): along a constant signature any
    # whitened fit finds exactly a - mean(a); between one model and one measured specimen
    # that scatters by 2·√2
    from jackdem.pipeline.discrepancy.noise import apparent_effect, seed_covariance
    rng = np.random.default_rng(3)
    offsets = rng.normal(0.0, 2.0, 400)
    curves = {"q": 10 + offsets[:, None] + rng.normal(0.0, 0.05, (400, 12))}
    scatter = seed_covariance(curves, ["q"], range(400))
    noise = NoiseModel(["q"], {"q": np.full(12, 0.01)}, scatter, scale=2.0)
    expected = np.std(offsets, ddof=1) * math.sqrt(2.0)
    assert apparent_effect(noise, np.ones(12)) == pytest.approx(expected, rel=0.02)
    assert apparent_effect(noise, 2.0 * np.ones(12)) == pytest.approx(expected / 2, rel=0.02)
    assert apparent_effect(NoiseModel(["q"], {"q": np.full(12, 0.01)}), np.ones(12)) is None


def test_per_point_noise_of_an_effect_is_the_least_squares_standard_error():
    # white noise of SD 2 on 12 points, a constant signature: the mean's SE, 2/sqrt(12)
    from jackdem.pipeline.discrepancy.noise import noise_sd_of_effect
    noise = NoiseModel(["q"], {"q": np.full(12, 4.0)})
    assert noise_sd_of_effect(noise, np.ones(12)) == pytest.approx(2.0 / math.sqrt(12))
    assert noise_sd_of_effect(noise, 3.0 * np.ones(12)) == pytest.approx(
        2.0 / math.sqrt(12) / 3.0)


def test_lean_finds_a_signatures_amplitude_and_its_one_parameter_evidence():
    from jackdem.pipeline.discrepancy.detection import lean_along
    sd = 0.5
    noise = NoiseModel(["q"], {"q": np.full(X.size, sd ** 2)})
    change = 10.0 * SIGNATURE
    lean = lean_along(noise, 0.3 * change, change, specimen_sd=0.0, per_point_sd=0.1)
    assert lean["amplitude"] == pytest.approx(0.3)
    assert lean["delta_chi2"] == pytest.approx((0.3 * 10.0 / sd) ** 2 * np.sum(SIGNATURE ** 2))
    assert lean["z"] == pytest.approx(3.0)


def test_a_limit_from_an_estimated_level_is_told_from_none_with_its_power():
    # the limit is computed in the estimated level's units (σ̂² = σ²·X, X ~ χ²(ν)/ν), and
    # the test too: simulated on Gaussian vectors, an effect at the reported limit is
    # significant in 90 % of data sets; ignoring the level's scatter falls short of that
    from scipy.stats import chi2
    rng = np.random.default_rng(11)
    points, nu, alpha, draws = 40, 6.0, 0.01, 20000
    crit = chi2.isf(alpha, points)

    def rate(lam):
        x = rng.chisquare(nu, draws) / nu
        shift = np.sqrt(lam * x)  # |s|/σ: the reported λ is |s|²/σ̂²
        noise = rng.normal(size=(draws, points))
        noise[:, 0] += shift
        return float(np.mean(np.sum(noise ** 2, axis=1) / x > crit))

    allowed = required_noncentrality(points, alpha, 0.9, level_dof=nu)
    known = required_noncentrality(points, alpha, 0.9)
    assert allowed > known
    assert rate(allowed) == pytest.approx(0.9, abs=0.01)
    assert rate(known) < 0.87


def test_a_candidates_own_test_at_its_limit_passes_with_its_power():
    # the fit ~ N(A, SD), tested against crit·SD_est with SD_est² = SD²·X: t(ν)'s quantile
    # for the power makes the pass rate 0.9 whatever X does
    from jackdem.pipeline.discrepancy.detection import per_candidate_limit
    rng = np.random.default_rng(5)
    nu, draws = 6.0, 200000
    x = rng.chisquare(nu, draws) / nu
    sd_est = np.sqrt(x)  # the true SD is 1
    one = per_candidate_limit(1.0, 0.0, 0.01, 0.9, level_dof=nu)
    limit = one["amplitude"] * sd_est  # what each data set reports
    fit = limit + rng.normal(size=draws)
    assert np.mean(fit > one["decision_amplitude"] * sd_est) == pytest.approx(0.9, abs=0.005)
    # a known level: the plain normal quantiles
    from scipy.stats import norm
    assert per_candidate_limit(1.0, 0.0, 0.01, 0.9)["amplitude"] == pytest.approx(
        norm.isf(0.01) + norm.ppf(0.9))


@pytest.mark.slow
def test_an_effect_at_its_reported_limit_is_named_nine_times_in_ten():
    # Currie's two levels: an effect is named once its fit passes the decision level, and
    # the limit reported for data without it is where that happens with power 0.9. Each
    # case's limit is the one its own noise reports (the same data without the effect);
    # naming only fits beyond the limit itself would find about half of these
    hits = []
    for s in range(40):
        (row,) = _diagnose(_measured(0.0, 100 + s))["detection_limits"]["rows"]
        assert row["decision_level"] < row["limit"]
        hits.append(bool(_diagnose(_measured(row["limit"], 100 + s))["named_effects"]))
    assert 0.8 <= np.mean(hits) <= 0.98


class ScatterRunner:
    """Eight scatter specimens on which the same rolling resistance lifts the curve half
    as much as on the model's own (``LinearRunner``): the per-seed curves {q: (8, n)}."""

    class model:
        seeds = tuple(range(1, 9))

    def outputs(self, effect_sets):
        return [{"q": np.tile(0.5 * LinearRunner().outputs([e])[0]["q"], (8, 1))}
                for e in effect_sets]


def test_a_probe_is_the_mean_change_over_every_specimen_not_the_models_own():
    # the model's specimen changes by 300·rr·S, the eight others by 150·rr·S: the mean
    # change over the nine is (300 + 8·150)/9 = 166.7·rr·S, so the limit is 300/166.7 =
    # 1.8 times the one a single specimen's change gives
    sd = 2.0
    noise, cand = _white_noise_and_rolling(sd)
    one = detection_limits(LinearRunner(), [cand], {}, {"q": np.zeros(X.size)}, noise,
                           X.size, 0.01)[0]
    nine = detection_limits(LinearRunner(), [cand], {}, {"q": np.zeros(X.size)}, noise,
                            X.size, 0.01, scatter=ScatterRunner())[0]
    assert nine["probe_specimens"] == 9 and one["probe_specimens"] == 1
    assert nine["detectable_from"] / one["detectable_from"] == pytest.approx(1.8, rel=1e-9)
    assert nine["limit"] / one["limit"] == pytest.approx(1.8, rel=1e-9)


def test_more_specimens_are_asked_for_only_where_these_data_fall_short_of_the_lean():
    # the per-point part of the amplitude's SD falls as 1/sqrt(R'); with no specimen part
    # the limit at R' specimens is today's × sqrt(R/R')
    from jackdem.pipeline.discrepancy.detection import specimens_needed
    noise = NoiseModel(["q"], {"q": np.ones(3)})
    counts = {"data_specimens_mean": 3.0, "model_seeds": 1}
    now = specimens_needed(0.0, 1.0, noise, counts, 0.01, 0.9, None)
    today = now["limit_amplitude_by_data_specimens"]["3"]
    assert now["limit_amplitude_by_data_specimens"]["12"] == pytest.approx(today / 2)
    # a lean beyond today's limit needs no more specimens; one at half of it needs 12
    assert specimens_needed(0.0, 1.0, noise, counts, 0.01, 0.9,
                            1.5 * today)["data_specimens_needed"] is None
    assert specimens_needed(0.0, 1.0, noise, counts, 0.01, 0.9,
                            0.5 * today)["data_specimens_needed"] == 12


class BentRunner:
    """A response that grows as the square of its parameter, 1200·rr²·SIGNATURE: the same
    change as :class:`LinearRunner`'s at the probe (rr 0.25), far less below it."""

    def outputs(self, effect_sets):
        return [{"q": 1200.0 * check_effects(e, "lab").get("rolling_resistance", {}).get(
            "rr_fric", 0.0) ** 2 * SIGNATURE} for e in effect_sets]


def test_a_bending_response_moves_the_limit_to_where_the_model_reaches_the_lines_signal():
    # the line through the probe promises at rr = L the signal the square law gives at
    # rr = sqrt(0.25·L): there is the limit, found with two runs (the first, at L, shows
    # the exponent between it and the probe; the second lands on the target)
    sd = 2.0
    noise, cand = _white_noise_and_rolling(sd)
    args = ([cand], {}, {"q": np.zeros(X.size)}, noise, X.size, 0.01)
    linear = detection_limits(BentRunner(), *args)[0]
    (row,) = detection_limits(BentRunner(), *args, curvature=True)
    assert row["linear"]["limit"] == pytest.approx(linear["limit"], rel=1e-12)
    assert row["limit"] == pytest.approx(math.sqrt(0.25 * linear["limit"]), rel=1e-6)
    assert row["decision_level"] == pytest.approx(
        math.sqrt(0.25 * linear["decision_level"]), rel=1e-6)
    runs = row["curvature"]["runs"]
    assert len(runs) == 2 and runs[0]["value"] == pytest.approx(linear["limit"])
    assert f"the line through the probe said {linear['limit']:.3g}" in describe_limit(row)
    assert runs[0]["response_ratio"] == pytest.approx(linear["limit"] / 0.25, rel=1e-6)
    assert runs[1]["response_ratio"] == pytest.approx(
        math.sqrt(linear["limit"] / 0.25), rel=1e-6)
    # more data specimens lower the limit along the same curve
    by = row["per_candidate"]["specimens_for"]["limit_by_data_specimens"]
    lin = linear["per_candidate"]["specimens_for"]["limit_by_data_specimens"]
    assert by["12"] == pytest.approx(math.sqrt(0.25 * lin["12"]), rel=1e-6)
    # a straight response: one run confirms the line, and nothing moves
    (straight,) = detection_limits(LinearRunner(), *args, curvature=True)
    assert straight["limit"] == pytest.approx(straight["linear"]["limit"], rel=1e-9)
    assert [r["response_ratio"] for r in straight["curvature"]["runs"]] == pytest.approx([1.0])


class FreshDivergenceRunner(LinearRunner):
    """As :class:`LinearRunner`, but every run that differs from the baseline diverges by a
    shape of its own, as chaotic DEM runs do: no two runs share their divergence (one of
    a set of orthonormal shapes, all orthogonal to the signature, per effect set, all of
    the same size)."""

    SHAPES = np.linalg.qr(np.column_stack(
        [SIGNATURE, np.random.default_rng(0).normal(size=(X.size, 12))]))[0][:, 1:]

    def __init__(self):
        self.modes = {}

    def outputs(self, effect_sets):
        out = []
        for e, o in zip(effect_sets, super().outputs(effect_sets)):
            if e:
                k = self.modes.setdefault(repr(sorted(e.items())), len(self.modes))
                o = {"q": o["q"] + 300.0 * self.SHAPES[:, k]}
            out.append(o)
        return out


def test_following_a_straight_response_does_not_mistake_the_probes_divergence_for_a_bend():
    # a run at the limit shares none of the probe's divergence: measured against the
    # probe's whole change it would read a straight response as bending (by the effect's
    # share of the probe, here 0.79) and move the limit out by as much
    sd = 2.0
    noise, cand = _white_noise_and_rolling(sd)
    (row,) = detection_limits(FreshDivergenceRunner(), [cand], {}, {"q": np.zeros(X.size)},
                              noise, X.size, 0.01, curvature=True)
    share = row["probe_noncentrality"] / row["probe_noncentrality_raw"]
    assert share < 0.8
    (ratio,) = [r["response_ratio"] for r in row["curvature"]["runs"]]
    assert ratio == pytest.approx(1.0, abs=0.05)
    assert row["limit"] == pytest.approx(row["linear"]["limit"], rel=0.05)


def test_the_bend_is_measured_on_every_specimen_where_the_scatter_specimens_ran():
    # the model's own specimen responds as the square of rr, the eight scatter specimens
    # straight and half as strongly: the mean change over the nine is (75·x² + 8·37.5·x)/9
    # at x probe steps, so a run at amplitude a reads (75·a + 300)/375 of the line, not
    # the own specimen's a
    sd = 2.0
    noise, cand = _white_noise_and_rolling(sd)
    (row,) = detection_limits(BentRunner(), [cand], {}, {"q": np.zeros(X.size)}, noise,
                              X.size, 0.01, scatter=ScatterRunner(), curvature=True)
    first = row["curvature"]["runs"][0]
    a = first["amplitude"]
    assert first["response_ratio"] == pytest.approx((75 * a + 300) / 375, rel=1e-6)
    assert first["response_ratio"] > 0.8  # the own specimen alone: a, a few hundredths


def test_power_law_inverse_is_exact_between_points_and_a_line_beyond_them():
    from jackdem.pipeline.discrepancy.detection import power_law_inverse
    cube = [(0.2, 0.2 ** 3), (1.0, 1.0)]
    for target in (0.02, 0.5):  # between the points: the power law through them
        assert power_law_inverse(cube, target) == pytest.approx(target ** (1 / 3))
    # beyond the measured span: a line through the origin and the nearest end, not the
    # exponent of two points that may lie close together (from 1.0 and 1.1 with 1 % of
    # noise an exponent anywhere from 0 to 2 could be read)
    assert power_law_inverse(cube, 0.001) == pytest.approx(0.2 * 0.001 / 0.008)
    assert power_law_inverse(cube, 3.0) == pytest.approx(3.0)
    assert power_law_inverse([(1.0, 1.0), (1.1, 1.001)], 0.01) == pytest.approx(0.01)
    assert power_law_inverse([(1.0, 4.0)], 2.0) == pytest.approx(0.5)
    # a segment that falls (noise) is read as a line through the origin and the point
    # whose response is nearest the target
    assert power_law_inverse([(0.5, 2.0), (1.0, 1.9)], 1.95) == pytest.approx(0.5 * 1.95 / 2.0)


def _bent_curve(effects, seed=0):
    """50 + 20x plus the rolling shape growing as rr²; one specimen, no scatter."""
    return 50 + 20 * X + 1200 * effects.get("rolling_resistance", {}).get(
        "rr_fric", 0.0) ** 2 * SIGNATURE


@pytest.mark.slow
def test_an_effect_whose_response_bends_is_named_nine_times_in_ten_at_its_limit():
    # the same rule as for a straight response, on the square law: the line through the
    # probe would put the limit at about a fifth of where the square law reaches its
    # signal, and an effect there would hardly ever be named
    def diagnose_bent(rr, seed):
        rng = np.random.default_rng(seed)
        y = _bent_curve({"rolling_resistance": {"rr_fric": rr}}) + rng.normal(0, 1, X.size)
        m = Measured("lab", [Channel("q", X, y[None, :], "x", "q", "biaxial", 100.0)],
                     "analytic")
        return diagnose(m, CurveModel(_bent_curve, check_every_candidate=True),
                        SerialExecutor(), candidates=["rolling_resistance"],
                        fit_calls=3).document

    hits, linear_hits = [], []
    for s in range(30):
        (row,) = diagnose_bent(0.0, 300 + s)["detection_limits"]["rows"]
        assert row["linear"]["limit"] < 0.5 * row["limit"]
        hits.append(bool(diagnose_bent(row["limit"], 300 + s)["named_effects"]))
        if s < 10:
            linear_hits.append(bool(diagnose_bent(row["linear"]["limit"],
                                                  300 + s)["named_effects"]))
    assert 0.8 <= np.mean(hits) <= 0.98
    assert np.mean(linear_hits) <= 0.2
