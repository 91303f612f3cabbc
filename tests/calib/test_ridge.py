"""Draws from the ridge of micro-parameters consistent with the targets (calib.ridge),
judged on the stand-in's noise-free truth."""
import numpy as np
import pytest

from jackdem.calib.calibrate import Calibration, CalibrationConfig
from jackdem.calib.executor import SerialExecutor
from jackdem.calib.fit import Dimension, SearchSpace, Target
from jackdem.calib.ridge import ridge_draws
from jackdem.calib.standin import StandInEvaluator

# three parameters for two targets: the stand-in's φ depends on fric and kratio, Es on
# emod and kratio, so a one-dimensional family of answers reproduces both
SPACE = SearchSpace((Dimension("fric", 0.05, 3.0, log=True), Dimension("kratio", 1.0, 5.0),
                     Dimension("emod", 2e6, 3e8, log=True)))
TARGETS = (Target("phi_c0_deg", 30.0, 1.0), Target("es_MPa", 25.7, 2.57, log=True))


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    ev = StandInEvaluator()
    cfg = CalibrationConfig(name="ridge", space=SPACE, targets=TARGETS, budget=40, batch=4,
                            seed=2, search_particles=800, verify_particles=800)
    cal = Calibration(cfg, ev, tmp_path_factory.mktemp("ridge") / "h.jsonl", SerialExecutor())
    result = cal.run()
    return ev, cal, result


def test_draws_lie_on_the_ridge_and_spread_over_it(calibrated):
    ev, cal, result = calibrated
    model, u = cal.surrogates()
    draws = ridge_draws(model, SPACE, result.point, n=5, evaluated_u=u, seed=1)
    assert len(draws.points) == 5 and draws.points[0] == pytest.approx(result.point)
    assert draws.consistent > 5
    for point, predicted in zip(draws.points, draws.predicted):
        truth = ev.truth(point, 800)
        # the surrogates put each draw within half the tolerance; the truth within 1.5
        # tolerances (the surrogates' own error where they extrapolate)
        assert abs(predicted["phi_c0_deg"] - 30.0) <= 0.5 + 1e-9
        assert abs(truth["phi_c0_deg"] - 30.0) <= 1.5
        assert abs(np.log(truth["es_MPa"] / 25.7)) <= 1.5 * np.log(1 + 2.57 / 25.7) + 0.05
    units = np.array([SPACE.to_unit(p) for p in draws.points])
    spread = min(np.linalg.norm(a - b) for i, a in enumerate(units) for b in units[i + 1:])
    assert spread > 0.1  # not five copies of the answer
    # the ridge is a family: the draws' fric spans more than a tenth of its log range
    assert np.ptp(units[:, 0]) > 0.1
    assert all(d >= 0 for d in draws.nearest)


def test_bad_draw_options_are_refused(calibrated):
    _, cal, result = calibrated
    model, _ = cal.surrogates()
    with pytest.raises(ValueError, match="n = 0"):
        ridge_draws(model, SPACE, result.point, n=0)
    with pytest.raises(ValueError, match="fraction"):
        ridge_draws(model, SPACE, result.point, n=2, fraction=0.0)


def test_an_answer_that_misses_gets_the_sets_that_behave_like_it(calibrated):
    # a layer whose calibration failed (artificial fill's phi 8.3 against 10 +- 1) has no
    # ridge on its targets near the evaluations: its draws are the sets as good as its
    # answer, predicted within half a tolerance of the answer's own predictions
    ev, cal, _ = calibrated
    model, u = cal.surrogates()
    miss = {"fric": 0.1, "kratio": 4.5, "emod": 2e7}  # far below phi 30
    draws = ridge_draws(model, SPACE, miss, n=4, evaluated_u=u, seed=1, max_distance=1.0)
    assert draws.reference == "answer"
    assert len(draws.points) == 4 and draws.points[0] == pytest.approx(miss)
    base = draws.predicted[0]
    assert abs(base["phi_c0_deg"] - 30.0) > 1.0  # it really misses
    for predicted in draws.predicted[1:]:
        assert abs(predicted["phi_c0_deg"] - base["phi_c0_deg"]) <= 0.5 + 1e-9
        assert abs(np.log(predicted["es_MPa"] / base["es_MPa"])) <= 0.5 * np.log(1.1) + 1e-9
    assert "answer" in draws.to_dict()["what"]
