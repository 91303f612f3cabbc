"""Bayesian optimisation for calibration: per-output Gaussian processes, composite EI.

Pure numerics, no DEM: a search space, targets with tolerances, one GP per macro output
(each smooth in the micro-parameters, with a learned white-noise term for the specimen
scatter), and the next batch chosen by the expected improvement of the *misfit computed
through the outputs' posteriors* (a composite objective, Astudillo & Frazier 2019), with
the kriging-believer heuristic for batches (Ginsbourger et al. 2010). The scalar misfit
is never modelled by one GP: it is a sum of squares of smooth outputs, which a GP fits
badly near its minimum, where the information is.

Coordinates: the optimiser works in the unit cube; :class:`Dimension` maps a parameter
to [0, 1], on a log scale where it spans decades (``emod``, ``cb_tens``).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize
from scipy.stats import norm, qmc


@dataclass(frozen=True)
class Dimension:
    """One micro-parameter searched between ``low`` and ``high`` (SI)."""

    name: str
    low: float
    high: float
    log: bool = False

    def __post_init__(self):
        for end in ("low", "high"):
            value = getattr(self, end)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ValueError(f"bounds.{self.name}.{end} = {value!r} must be a finite number")
        if not self.low < self.high:
            raise ValueError(f"bounds.{self.name} = [{self.low:g}, {self.high:g}] is inverted or "
                             "empty: low must be < high")
        if self.log and self.low <= 0:
            raise ValueError(f"bounds.{self.name} = [{self.low:g}, {self.high:g}] is on a log "
                             "scale: low must be > 0")

    def to_unit(self, value):
        value = np.asarray(value, float)
        if self.log:
            return (np.log(value) - math.log(self.low)) / math.log(self.high / self.low)
        return (value - self.low) / (self.high - self.low)

    def from_unit(self, u):
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        if self.log:
            return np.exp(math.log(self.low) + u * math.log(self.high / self.low))
        return self.low + u * (self.high - self.low)


@dataclass(frozen=True)
class SearchSpace:
    """The searched dimensions, plus parameters tied to one of them (``cb_shears`` follows
    ``cb_tens`` by default, as in the paper's Table 2)."""

    dimensions: tuple[Dimension, ...]
    ties: tuple[tuple[str, str], ...] = ()  # (follower, leader)

    def __post_init__(self):
        names = [d.name for d in self.dimensions]
        if not names:
            raise ValueError("the search space has no dimensions")
        if len(set(names)) != len(names):
            raise ValueError(f"search space names a dimension twice: {names}")
        for follower, leader in self.ties:
            if leader not in names or follower in names:
                raise ValueError(f"tie {follower} = {leader}: {leader} must be searched and "
                                 f"{follower} must not")

    @property
    def names(self) -> list[str]:
        return [d.name for d in self.dimensions]

    @property
    def ndim(self) -> int:
        return len(self.dimensions)

    def to_unit(self, point: dict) -> np.ndarray:
        return np.array([float(d.to_unit(point[d.name])) for d in self.dimensions])

    def from_unit(self, u) -> dict:
        point = {d.name: float(d.from_unit(x)) for d, x in zip(self.dimensions, u)}
        for follower, leader in self.ties:
            point[follower] = point[leader]
        return point

    def to_dict(self) -> dict:
        return {"dimensions": [{"name": d.name, "low": d.low, "high": d.high, "log": d.log}
                               for d in self.dimensions],
                "ties": [list(t) for t in self.ties]}

    @classmethod
    def from_dict(cls, data: dict) -> "SearchSpace":
        return cls(tuple(Dimension(**d) for d in data["dimensions"]),
                   tuple(tuple(t) for t in data.get("ties", ())))


@dataclass(frozen=True)
class Target:
    """A macro output to hit: ``value`` ± ``tolerance`` (absolute, in the output's units).

    The output is modelled and judged on a transformed scale:
    ``log``: log y (a modulus: its tolerance is relative, and log Es is close to linear in
    log emod). ``soft_scale`` s: asinh(y/s), linear within ±s and logarithmic beyond — for
    a cohesion that spans 0 to hundreds of kPa over the search space (it grows with the
    bond strength, on a log scale) but is judged within a few kPa near a small target,
    and may come out slightly negative for weak bonds.
    """

    output: str
    value: float
    tolerance: float
    log: bool = False
    source: str = ""
    soft_scale: float | None = None

    def __post_init__(self):
        if not (math.isfinite(self.value) and math.isfinite(self.tolerance)
                and self.tolerance > 0):
            raise ValueError(f"target {self.output}: value {self.value!r} and tolerance "
                             f"{self.tolerance!r} must be finite, tolerance > 0")
        if self.log and self.value <= 0:
            raise ValueError(f"target {self.output} = {self.value!r} is on a log scale: must "
                             "be > 0")
        if self.soft_scale is not None and not (self.soft_scale > 0 and not self.log):
            raise ValueError(f"target {self.output}: soft_scale = {self.soft_scale!r} must be "
                             "> 0 and excludes log")

    def transform(self, y):
        y = np.asarray(y, float)
        if self.log:
            with np.errstate(invalid="ignore", divide="ignore"):
                return np.log(np.where(y > 0, y, np.nan))
        if self.soft_scale:
            return np.arcsinh(y / self.soft_scale)
        return y

    def inverse(self, x):
        """Back from the transformed scale to the output's units."""
        x = np.asarray(x, float)
        if self.log:
            return np.exp(x)
        if self.soft_scale:
            return self.soft_scale * np.sinh(x)
        return x

    @property
    def t_value(self) -> float:
        return float(self.transform(self.value))

    @property
    def t_tolerance(self) -> float:
        """Tolerance on the transformed scale: log(1 + relative) for a log target, the
        half-width of the transformed tolerance band otherwise."""
        if self.log:
            return math.log(1.0 + self.tolerance / self.value)
        lo, hi = self.transform([self.value - self.tolerance, self.value + self.tolerance])
        return float(hi - lo) / 2

    def to_dict(self) -> dict:
        return {"output": self.output, "value": self.value, "tolerance": self.tolerance,
                "log": self.log, "source": self.source, "soft_scale": self.soft_scale}


def _gp(ndim: int, seed: int):
    from skopt.learning import GaussianProcessRegressor
    from skopt.learning.gaussian_process.kernels import ConstantKernel, Matern

    # ARD Matérn 5/2 in the unit cube; the learned white noise (noise="gaussian") is the
    # specimen-to-specimen scatter, so predictions are of the scatter-free mean response.
    # Length scales below a tenth of a parameter's range are not physics but noise fitted
    # as signal (then the incumbent jumps to wherever a lucky specimen fell).
    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * Matern(
        length_scale=np.full(ndim, 0.5), length_scale_bounds=(0.1, 20.0), nu=2.5)
    return GaussianProcessRegressor(kernel=kernel, normalize_y=True, noise="gaussian",
                                    n_restarts_optimizer=3, random_state=seed)


class TrendGP:
    """A linear trend in the unit cube plus a GP on the residuals (universal kriging).

    The macro outputs are close to monotone over the whole space (log Es in log emod, φ
    in fric); a stationary GP alone spends its few points learning that slope and
    mistakes curvature for noise, the trend takes it out first.
    """

    def __init__(self, gp, coef=None):
        self.gp = gp
        self.coef = coef

    @staticmethod
    def _design(u):
        return np.column_stack([np.ones(len(u)), u])

    def fit(self, u, y, noise_floor: float = 0.0):
        """``noise_floor``: least variance of one evaluation (output units²), e.g. from
        replicated points; the white-noise term is not allowed below it."""
        if self.coef is None:
            X = self._design(u)
            # a little ridge: with few points the trend must not chase the noise
            self.coef = np.linalg.solve(X.T @ X + 1e-3 * np.eye(X.shape[1]), X.T @ y)
        residual = y - self._design(u) @ self.coef
        if noise_floor > 0 and self.gp.noise == "gaussian":
            from skopt.learning.gaussian_process.kernels import WhiteKernel
            var = float(np.var(residual)) or 1.0  # the GP works on normalised residuals
            floor = min(noise_floor / var, 0.5)
            self.gp.set_params(kernel=self.gp.kernel + WhiteKernel(
                noise_level=max(floor, 0.1), noise_level_bounds=(floor, 1e2)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # hyperparameters at a bound are fine here
            self.gp.fit(u, residual)
        return self

    def predict(self, u, return_std=True):
        mu, sd = self.gp.predict(u, return_std=True)
        return mu + self._design(u) @ self.coef, sd

    @property
    def noise_sd(self) -> float:
        """Learned scatter of one evaluation (output units)."""
        scale = float(getattr(self.gp, "_y_train_std", 1.0)) or 1.0
        return math.sqrt(max(self.gp.noise_ or 0.0, 0.0)) * scale

    def conditioned(self, u, y) -> "TrendGP":
        """The same hyperparameters and trend, refitted on (u, y) (kriging believer)."""
        from sklearn.base import clone

        fixed = clone(self.gp)
        # kernel_ has its white term zeroed for prediction; the learned noise goes to alpha
        fixed.set_params(kernel=self.gp.kernel_, optimizer=None, noise=None,
                         alpha=max(self.gp.noise_ or 1e-10, 1e-10))
        out = TrendGP(fixed, self.coef).fit(u, y)
        fixed.noise_ = self.gp.noise_
        return out


#: context variables: inputs of the surrogates that the search does not choose (a soil's
#: particle density, when the evaluations of several soils are pooled), mapped to the unit
#: interval over these ranges
CONTEXT_RANGES = {"density": (1000.0, 3000.0)}


def context_unit(context: dict, names) -> np.ndarray:
    """The context values ``context`` ({name: value}) of ``names`` on the unit scale."""
    out = []
    for name in names:
        lo, hi = CONTEXT_RANGES[name]
        out.append((float(context[name]) - lo) / (hi - lo))
    return np.array(out)


@dataclass
class OutputModel:
    """One fitted GP per target output (on the target's scale).

    The GPs may have more inputs than the search space: the search's d coordinates, then
    fixed context coordinates (``context``, see CONTEXT_RANGES). Points of d coordinates
    are evaluated at this calibration's context."""

    targets: tuple[Target, ...]
    gps: list
    noise_sd: np.ndarray  # learned scatter of one evaluation per target (transformed scale)
    context: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ndim: int | None = None  # the search's dimensions (None: all inputs are searched)

    def augment(self, u: np.ndarray) -> np.ndarray:
        """Search points (m × d) with this calibration's context appended."""
        u = np.atleast_2d(u)
        if self.context.size and u.shape[1] == self.ndim:
            u = np.hstack([u, np.tile(self.context, (len(u), 1))])
        return u

    def predict(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and SD of every target output at points ``u`` (m × d, or with
        the context columns): arrays of shape (m, k)."""
        u = self.augment(u)
        means, sds = [], []
        for gp in self.gps:
            mu, sd = gp.predict(u, return_std=True)
            means.append(mu)
            sds.append(sd)
        return np.column_stack(means), np.column_stack(sds)

    def scaled_errors(self, mean: np.ndarray) -> np.ndarray:
        t = np.array([t.t_value for t in self.targets])
        tol = np.array([t.t_tolerance for t in self.targets])
        return (mean - t) / tol

    def misfit(self, u: np.ndarray) -> np.ndarray:
        """Σ ((μ_k − t_k)/tol_k)² of the posterior means: < k/4 means every output within
        half its tolerance."""
        mean, _ = self.predict(u)
        return np.sum(self.scaled_errors(mean) ** 2, axis=1)

    def expected_misfit(self, u: np.ndarray) -> np.ndarray:
        """E[Σ ((f_k − t_k)/tol_k)²] under the posterior: the misfit of the means plus
        Σ (sd_k/tol_k)². Among the many points whose means are on the targets (there are
        more parameters than outputs) it prefers the one the data know best."""
        mean, sd = self.predict(u)
        tol = np.array([t.t_tolerance for t in self.targets])
        return np.sum(self.scaled_errors(mean) ** 2 + (sd / tol) ** 2, axis=1)

    def probability_within(self, u, fraction: float = 1.0) -> np.ndarray:
        """P(|f_k − t_k| ≤ fraction·tol_k) per target at one point ``u``."""
        mean, sd = self.predict(u)
        t = np.array([t.t_value for t in self.targets])
        tol = fraction * np.array([t.t_tolerance for t in self.targets])
        sd = np.maximum(sd[0], 1e-12)
        return norm.cdf((t + tol - mean[0]) / sd) - norm.cdf((t - tol - mean[0]) / sd)


def replicate_variance(u: np.ndarray, y: np.ndarray) -> float:
    """Pooled variance of ``y`` within groups of identical points (0 when none repeat)."""
    groups: dict[bytes, list[float]] = {}
    for x, v in zip(u, y):
        if np.isfinite(v):
            groups.setdefault(np.round(x, 12).tobytes(), []).append(float(v))
    ss, dof = 0.0, 0
    for values in groups.values():
        if len(values) > 1:
            ss += float(np.sum((np.asarray(values) - np.mean(values)) ** 2))
            dof += len(values) - 1
    return ss / dof if dof else 0.0


#: the white-noise term may not fall below this fraction of the replicates' variance (a
#: variance from 4 specimens can be half the true one by chance)
NOISE_FLOOR_FRACTION = 0.4


def fit_outputs(targets, u: np.ndarray, outputs: dict[str, np.ndarray], seed: int = 0,
                context=None) -> OutputModel:
    """Fit one GP per target on points ``u`` (n × d, unit cube; with ``context``, the c
    context coordinates of each point appended: n × (d + c)) and raw outputs (each n);
    NaN outputs (failed evaluations) are left out of that output's GP. Replicated points
    set a floor under each GP's noise term. ``context``: this calibration's context
    coordinates (c), at which points of d coordinates are predicted."""
    context = np.zeros(0) if context is None else np.asarray(context, float)
    gps, noise = [], []
    for k, target in enumerate(targets):
        y = target.transform(outputs[target.output])
        ok = np.isfinite(y)
        if ok.sum() < 3:
            raise ValueError(f"only {int(ok.sum())} finished evaluations give "
                             f"{target.output}; a surrogate needs at least 3")
        floor = NOISE_FLOOR_FRACTION * replicate_variance(u[ok], y[ok])
        gp = TrendGP(_gp(u.shape[1], seed + k)).fit(u[ok], y[ok], noise_floor=floor)
        gps.append(gp)
        noise.append(gp.noise_sd)
    return OutputModel(tuple(targets), gps, np.asarray(noise), context,
                       u.shape[1] - context.size)


def initial_design(space: SearchSpace, n: int, seed: int, replicates: int = 0) -> np.ndarray:
    """``n`` points: a scrambled Sobol' design (space-filling) whose point nearest the
    centre is repeated ``replicates`` more times. The repeats (other specimen seeds) let
    the GPs tell specimen scatter from signal: without a few nearby points the marginal
    likelihood happily interpolates noisy data and the posterior is far too sure."""
    n_sobol = n - replicates
    if n_sobol < 2:
        raise ValueError(f"initial design of {n} points with {replicates} replicates leaves "
                         "fewer than 2 space-filling points")
    sampler = qmc.Sobol(space.ndim, scramble=True, seed=seed)
    m = int(math.ceil(math.log2(max(n_sobol, 2))))
    design = sampler.random_base2(m)[:n_sobol]
    centre = design[int(np.argmin(np.linalg.norm(design - 0.5, axis=1)))]
    return np.vstack([design, np.repeat(centre[None, :], replicates, axis=0)])


def _minimise(objective, starts: np.ndarray) -> np.ndarray:
    best_u, best_f = None, math.inf
    bounds = [(0.0, 1.0)] * starts.shape[1]
    for start in starts:
        res = minimize(lambda x: float(objective(x[None, :])[0]), start, method="L-BFGS-B",
                       bounds=bounds, options={"maxiter": 60})
        if res.fun < best_f:
            best_u, best_f = np.clip(res.x, 0, 1), float(res.fun)
    return best_u


def incumbent(model: OutputModel, u_seen: np.ndarray, rng: np.random.Generator,
              candidates: int = 2048) -> tuple[np.ndarray, float]:
    """The answer: the point of least *expected* misfit under the posterior (never the
    luckiest single observation), i.e. posterior means on the targets where the data
    know the response best; a candidate scan, then local refinement from the best few.
    Returns (u*, posterior-mean misfit at u*)."""
    d = model.ndim or u_seen.shape[1]
    cand = np.vstack([u_seen[:, :d], rng.random((candidates, d))])
    f = model.expected_misfit(cand)
    starts = cand[np.argsort(f)[:4]]
    u_star = _minimise(model.expected_misfit, starts)
    return u_star, float(model.misfit(u_star[None, :])[0])


def composite_ei(model: OutputModel, u: np.ndarray, best: float, draws: np.ndarray) -> np.ndarray:
    """E[max(best − misfit(f(u)), 0)] with f drawn from the outputs' posteriors (independent
    per output; ``draws`` are fixed standard normals, shape (s, k), so the criterion is
    smooth and reproducible)."""
    mean, sd = model.predict(u)
    t = np.array([t.t_value for t in model.targets])
    tol = np.array([t.t_tolerance for t in model.targets])
    samples = mean[:, None, :] + sd[:, None, :] * draws[None, :, :]  # (m, s, k)
    misfit = np.sum(((samples - t) / tol) ** 2, axis=2)
    return np.mean(np.maximum(best - misfit, 0.0), axis=1)


def _believer(model: OutputModel, u_new: np.ndarray, u: list, ys: list) -> OutputModel:
    """Kriging believer: the posterior mean at u_new taken as observed (fixed
    hyperparameters), so the next batch member goes elsewhere."""
    gps = []
    mean, _ = model.predict(u_new[None, :])
    for k, gp in enumerate(model.gps):
        ys[k] = np.append(ys[k], mean[0, k])
        u[k] = np.vstack([u[k], model.augment(u_new[None, :])])
        gps.append(gp.conditioned(u[k], ys[k]))
    return OutputModel(model.targets, gps, model.noise_sd, model.context,
                       model.ndim)


def next_batch(model: OutputModel, u_seen: np.ndarray, outputs: dict[str, np.ndarray],
               batch: int, seed: int, candidates: int = 2048, draws: int = 128,
               replicates: int = 1) -> dict:
    """Choose ``batch`` points by composite EI with kriging believer. ``u_seen``: the
    training inputs (with their context columns, if any).

    Returns {"points": (batch × d) unit-cube array, "incumbent": u*, "incumbent_misfit",
    "ei": [EI of each chosen point]}.
    """
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((draws, len(model.targets)))
    u_star, f_star = incumbent(model, u_seen, rng, candidates)
    # each output's own training set (failed evaluations are missing per output)
    u_k, y_k = [], []
    for target in model.targets:
        y = target.transform(outputs[target.output])
        ok = np.isfinite(y)
        u_k.append(u_seen[ok])
        y_k.append(y[ok])
    # the first ``replicates`` members replicate the incumbent: specimens there average
    # the scatter exactly where the answer is, which is what the stop rule and the
    # verification judge
    chosen, eis, current = [], [], model
    for _ in range(max(1, min(replicates, batch))):
        chosen.append(u_star)
        eis.append(0.0)
        current = _believer(current, u_star, u_k, y_k)
    for _ in range(batch - len(chosen)):
        # the improvement is judged against the current model's best posterior-mean misfit
        best = min(f_star, float(current.misfit(u_star[None, :])[0]))
        d = u_star.size
        local = np.clip(u_star + rng.normal(0.0, 0.05, (candidates // 4, d)), 0, 1)
        cand = np.vstack([rng.random((candidates, d)), local])
        ei = composite_ei(current, cand, best, z)
        pick = cand[int(np.argmax(ei))]
        chosen.append(pick)
        eis.append(float(ei.max()))
        current = _believer(current, pick, u_k, y_k)
    return {"points": np.array(chosen), "incumbent": u_star, "incumbent_misfit": f_star,
            "ei": eis}


#: the stop rule ("aim at the centre"): every output's posterior mean within
#: CENTRE_FRACTION of its tolerance, and a posterior probability of at least CONFIDENCE
#: that the output lies within CONFIDENCE_FRACTION of it. Stopping as soon as each output
#: is merely *probably inside* its tolerance lands near the edge of it (issue 22: φ below
#: target on four of five layers), where a verification on fresh seeds fails half the time.
CENTRE_FRACTION = 0.25
CONFIDENCE_FRACTION = 0.5
CONFIDENCE = 0.9


@dataclass
class Estimate:
    """What the posterior says at one point, per target: mean and SD in the output's
    units (``mean``, ``sd``; the SD by the delta method from the modelled scale), the SD
    on the modelled scale (``sd_model``), the mean's error in tolerances (``error_tol``),
    and the probabilities of lying within the tolerance and within half of it."""

    u: np.ndarray
    mean: dict = field(default_factory=dict)
    sd: dict = field(default_factory=dict)
    sd_model: dict = field(default_factory=dict)
    error_tol: dict = field(default_factory=dict)
    probability: dict = field(default_factory=dict)
    probability_half: dict = field(default_factory=dict)
    misfit: float = math.inf

    @property
    def on_target(self) -> bool:
        """The stop rule (see CENTRE_FRACTION)."""
        return bool(self.error_tol) and all(
            abs(e) <= CENTRE_FRACTION for e in self.error_tol.values()) and all(
            p >= CONFIDENCE for p in self.probability_half.values())

    def to_dict(self) -> dict:
        return {"mean": self.mean, "sd": self.sd, "sd_model": self.sd_model,
                "error_tol": self.error_tol, "probability": self.probability,
                "probability_half": self.probability_half, "misfit": self.misfit,
                "on_target": self.on_target}


def estimate(model: OutputModel, u: np.ndarray) -> Estimate:
    """The posterior at ``u`` (with a size input: at the verification size)."""
    mean, sd = model.predict(u[None, :])
    prob = model.probability_within(u[None, :])
    half = model.probability_within(u[None, :], CONFIDENCE_FRACTION)
    errors = model.scaled_errors(mean)[0]
    out = Estimate(u=np.asarray(u), misfit=float(model.misfit(u[None, :])[0]))
    for k, t in enumerate(model.targets):
        m, s = float(mean[0, k]), float(sd[0, k])
        value = float(t.inverse(m))
        # d(inverse)/dx: exp(x) for log, s·cosh(x/s·...) for asinh, 1 for linear
        step = 1e-6 * max(1.0, abs(m))
        slope = float(t.inverse(m + step) - t.inverse(m - step)) / (2 * step)
        out.mean[t.output] = value
        out.sd[t.output] = abs(slope) * s
        out.sd_model[t.output] = s
        out.error_tol[t.output] = float(errors[k])
        out.probability[t.output] = float(prob[k])
        out.probability_half[t.output] = float(half[k])
    return out
