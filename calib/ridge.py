"""Draws from the set of micro-parameters consistent with the targets (issue 44).

A layer's lab targets fix 2–3 macro properties with 3–4 searched micro-parameters, so the
parameter sets that reproduce Table 1 form a ridge, not a point: the calibrated answer is
one point of it (the one the data know best). What a pile run inherits from the
calibration is that ridge, and the draws here sample it:

* candidates: a scrambled Sobol' set over the search space (unit cube), each moved onto
  the ridge by a local descent of the posterior-mean misfit (the ridge is a curve or a
  surface in the cube: random points almost never land on it), plus the answer;
* kept: those whose surrogate posterior means (at the verification size, where the answer
  is judged) lie within ``fraction`` of every target's tolerance (where the answer itself
  misses a target, within ``fraction`` of every tolerance of the answer's means: the
  sets as good as the answer) — the parameter sets the
  calibration cannot tell from its answer, and that lie within ``max_distance`` (unit
  cube) of an evaluation: farther out the surrogates extrapolate, and the farthest-point
  choice below would pick exactly those corners;
* chosen: ``n`` of them spread over the ridge by farthest-point selection in the unit
  cube, starting from the answer (draw 0 is the answer itself).

This is not the surrogates' uncertainty about one answer (how sure the posterior is of
the answer's own macro values), which the verification already reports; it is the spread
of equally good answers. The posterior means are the surrogates', so a draw is as good
as the surrogates are where it lies: draws in corners far from any evaluation are
extrapolations, and each draw records its distance to the nearest evaluation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

from .fit import OutputModel, SearchSpace

#: posterior means within this fraction of every tolerance count as consistent
RIDGE_FRACTION = 0.5
#: Sobol' starts of the descent onto the ridge
RIDGE_CANDIDATES = 64
#: a draw lies at most this far (unit cube) from an evaluation
RIDGE_MAX_DISTANCE = 0.15


@dataclass(frozen=True)
class RidgeDraws:
    """``points``: the drawn micro-parameter sets (draw 0: the answer); ``predicted``: the
    surrogates' mean of each target there; ``nearest``: each draw's distance (unit cube)
    to the nearest evaluation; ``consistent``: how many candidates were on the ridge."""

    points: list[dict]
    predicted: list[dict]
    nearest: list[float]
    consistent: int
    candidates: int
    fraction: float
    #: "targets": within ``fraction`` of each tolerance of the target; "answer": the
    #: answer itself misses a target, so within it of the answer's predictions
    reference: str = "targets"

    def to_dict(self) -> dict:
        return {"points": self.points, "predicted": self.predicted,
                "nearest_evaluation": self.nearest, "consistent": self.consistent,
                "candidates": self.candidates, "fraction": self.fraction,
                "reference": self.reference,
                "what": "micro-parameter sets whose surrogate posterior means lie within "
                        f"{self.fraction:g} of every target's tolerance (calib.ridge)"
                        if self.reference == "targets" else
                        "the calibrated answer misses a target: micro-parameter sets whose "
                        f"posterior means lie within {self.fraction:g} of every tolerance "
                        "of the answer's own (equally good answers; calib.ridge)"}


def ridge_draws(model: OutputModel, space: SearchSpace, answer: dict, n: int,
                evaluated_u: np.ndarray | None = None, fraction: float = RIDGE_FRACTION,
                candidates: int = RIDGE_CANDIDATES, seed: int = 0,
                max_distance: float = RIDGE_MAX_DISTANCE) -> RidgeDraws:
    """``n`` parameter sets from the ridge of ``model`` (see the module note)."""
    if n < 1:
        raise ValueError(f"ridge draws n = {n!r}: allowed >= 1")
    if not 0 < fraction <= 1:
        raise ValueError(f"ridge fraction = {fraction!r}: allowed (0, 1]")
    d = space.ndim
    u_answer = np.asarray(space.to_unit(answer), float)
    starts = qmc.Sobol(d, scramble=True, seed=seed).random(candidates)
    bounds = [(0.0, 1.0)] * d
    # a layer whose answer misses a target (its calibration failed) has no ridge on the
    # targets that the evaluations support: then the draws are the sets that behave like
    # the answer, within ``fraction`` of each tolerance of the answer's own predictions
    # (its equally good misses), and the descent aims at those
    err_answer = model.scaled_errors(model.predict(u_answer[None, :])[0])[0]
    reference = "targets" if np.all(np.abs(err_answer) <= fraction) else "answer"
    centre = np.zeros_like(err_answer) if reference == "targets" else err_answer

    def objective(x):
        e = model.scaled_errors(model.predict(x[None, :])[0])[0]
        return float(np.sum((e - centre) ** 2))
    moved = [np.clip(minimize(objective, x0, method="L-BFGS-B", bounds=bounds,
                              options={"maxiter": 80}).x, 0.0, 1.0) for x0 in starts]
    u = np.vstack([u_answer, *moved])
    mean, _ = model.predict(u)
    err = model.scaled_errors(mean)
    ok = np.all(np.abs(err - centre) <= fraction, axis=1)
    if evaluated_u is not None and len(evaluated_u):
        ev = np.asarray(evaluated_u, float)[:, :d]
        near = np.array([np.min(np.linalg.norm(ev - x, axis=1)) for x in u])
        ok &= near <= max_distance
    on_ridge = int(ok[1:].sum())
    ok[0] = True  # the answer is draw 0 whatever its posterior says
    pool, pool_mean = u[ok], mean[ok]
    chosen = [0]
    dist = np.linalg.norm(pool - pool[0], axis=1)
    while len(chosen) < min(n, len(pool)):
        k = int(np.argmax(dist))
        if dist[k] <= 0:
            break
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(pool - pool[k], axis=1))
    points = [space.from_unit(pool[k]) for k in chosen]
    predicted = [{t.output: float(t.inverse(pool_mean[k, j]))
                  for j, t in enumerate(model.targets)} for k in chosen]
    if evaluated_u is not None and len(evaluated_u):
        ev = np.asarray(evaluated_u, float)[:, :d]
        nearest = [float(np.min(np.linalg.norm(ev - pool[k], axis=1))) for k in chosen]
    else:
        nearest = [float("nan")] * len(chosen)
    return RidgeDraws(points, predicted, nearest, on_ridge, candidates, fraction, reference)
