"""What a model–measurement difference is allowed to be: the noise model of the
discrepancy workflow.

The difference between a measured curve and the model's has three parts that are not a
missing effect:

* the measurement's own noise (:func:`.measured.noise_sd`), independent point to point;
* the model's point-to-point jitter (a DEM curve is rough), independent as well;
* the specimen (or site) itself: a measurement never comes from the model's own
  specimen, and two specimens of one material differ along whole curves (one is a little
  stronger at every strain, dilates a little more). That part is correlated from point
  to point and between the tests of a specimen.

The first two are a diagonal covariance. The third is measured, not assumed: the model is
run on a few specimen seeds of its own (:func:`seed_covariance`), and their sample
covariance, shrunk toward its diagonal by the Ledoit–Wolf rule (a handful of seeds cannot
span every direction a specimen may vary in), is added, scaled by how many specimens each
side averages. The residual's χ² is then the Mahalanobis form rᵀΣ⁻¹r (χ²(N) when nothing
is missing), and candidate effects are fitted in the whitened coordinates, so a shape that
a specimen change could make weighs little and one that no specimen makes weighs much.

How far a fitted effect may lie from the truth is measured the same way: the scatter
specimens are run with the fitted effect as well, and every pair of them is fitted, one
as the model and one as the measurement (:func:`paired_effect`). An effect acts a
little differently on every packing, and that is most of the error of a fit from one
800-disc specimen; the covariance without the effect cannot show it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def ledoit_wolf(x: np.ndarray) -> tuple[np.ndarray, float]:
    """Ledoit & Wolf (2004) shrinkage of the sample covariance of ``x`` (samples ×
    variables, each variable already scaled to unit SD) toward the identity: (covariance,
    shrinkage intensity in [0, 1])."""
    k, p = x.shape
    xc = x - x.mean(axis=0)
    s = xc.T @ xc / k
    mu = float(np.trace(s)) / p
    delta2 = float(np.sum((s - mu * np.eye(p)) ** 2)) / p
    beta2 = sum(float(np.sum((np.outer(r, r) - s) ** 2)) for r in xc) / (k * k * p)
    lam = 1.0 if delta2 <= 0 else min(beta2, delta2) / delta2
    return lam * mu * np.eye(p) + (1.0 - lam) * s, lam


@dataclass
class SeedScatter:
    """The model's specimen-to-specimen covariance over the concatenated grid of
    ``names`` (per seed curves in, K ≥ 3 seeds)."""

    names: list[str]
    sizes: list[int]
    cov: np.ndarray  # (N, N) covariance of ONE specimen's curves about the mean
    seeds: list[int]
    shrinkage: float
    sd_relative: dict[str, float] = field(default_factory=dict)  # median SD / curve RMS
    #: (K, N) each seed's curves on the concatenated grid (for :func:`apparent_effect`)
    samples: np.ndarray | None = None

    def describe(self) -> dict:
        return {"seeds": self.seeds, "shrinkage": self.shrinkage,
                "sd_relative_median": self.sd_relative,
                "what": "covariance of one specimen's curves about the mean of "
                        f"{len(self.seeds)} model specimens (Ledoit-Wolf shrinkage "
                        f"{self.shrinkage:.2f} toward its diagonal)"}


def seed_covariance(curves: dict[str, np.ndarray], names: list[str],
                    seeds) -> SeedScatter:
    """:class:`SeedScatter` from per-seed curves ``{channel: (K, n)}`` on the measured
    grid. Points where a seed's curve is missing (NaN) get no correlation."""
    blocks = [np.atleast_2d(np.asarray(curves[n], float)) for n in names]
    k = blocks[0].shape[0]
    if k < 3:
        raise ValueError(f"specimen scatter needs 3 or more seeds, got {k}")
    y = np.concatenate(blocks, axis=1)
    sd = np.nanstd(y, axis=0, ddof=1)
    ok = np.all(np.isfinite(y), axis=0) & (sd > 0)
    p = y.shape[1]
    cov = np.zeros((p, p))
    lam = 1.0
    if ok.sum() >= 2:
        z = (y[:, ok] - y[:, ok].mean(axis=0)) / sd[ok]
        corr, lam = ledoit_wolf(z)
        # Ledoit-Wolf's identity target is a unit diagonal in these units: the SDs stay
        # the sample's, only the correlations shrink (a covariance with K-1 modes would
        # call every other direction noiseless)
        corr = corr / np.sqrt(np.outer(np.diag(corr), np.diag(corr)))
        idx = np.flatnonzero(ok)
        cov[np.ix_(idx, idx)] = corr * np.outer(sd[ok], sd[ok])
    rel, start = {}, 0
    for n, b in zip(names, blocks):
        s = sd[start:start + b.shape[1]]
        rms = float(np.sqrt(np.nanmean(b ** 2)))
        rel[n] = float(np.nanmedian(s) / rms) if rms > 0 and np.isfinite(s).any() else 0.0
        start += b.shape[1]
    return SeedScatter(list(names), [b.shape[1] for b in blocks], cov,
                       [int(s) for s in seeds], float(lam), rel, y)


class NoiseModel:
    """Covariance of (measured mean − model mean) over the concatenated grid of
    ``names``: ``diag`` (variance per point: measurement noise and model jitter) plus,
    when ``scatter`` is given, its specimen covariance × ``scale`` (1/specimens in the
    model's mean + 1/specimens in the measurement's)."""

    def __init__(self, names: list[str], diag: dict[str, np.ndarray],
                 scatter: SeedScatter | None = None, scale: float = 0.0,
                 weights: np.ndarray | None = None, dof: float = math.inf,
                 replicates: dict | None = None, level_dof: float | None = None):
        self.names = list(names)
        self.sizes = [int(np.size(diag[n])) for n in self.names]
        self.diag = np.concatenate([np.asarray(diag[n], float) for n in self.names])
        self.cov = np.diag(self.diag)
        self.scatter, self.scale = scatter, float(scale)
        #: degrees of freedom of the noise's estimated level (inf: taken as known); a
        #: level estimated from few replicates makes χ²/N an F(N, dof), not χ²(N)/N
        self.dof = float(dof)
        #: degrees of freedom of the level's estimate, whether or not the test allows for
        #: it (a one-curve noise estimate is taken as known by the test, but a limit
        #: computed from it is as uncertain as it): the detection limits allow for it
        self.level_dof = float(dof if level_dof is None else level_dof)
        self.replicates = replicates or {}
        if scatter is not None:
            if scatter.names != self.names or scatter.sizes != self.sizes:
                raise ValueError("specimen scatter was measured on another grid")
            # weights: per pair of points, the specimen variance in units of one
            # specimen's (specimen_weights); a scalar scale where the measurement's
            # specimens are shared by every test
            self.cov = self.cov + (self.scale if weights is None else weights) * scatter.cov
        self._chol: dict[bytes, np.ndarray] = {}

    def p_value(self, chi2: float, points: int) -> float:
        """P(a χ² this large | nothing missing) for ``points`` compared points: χ²(N), or
        F(N, dof) for χ²/N where the noise level was estimated with ``dof``."""
        from scipy import stats

        if points < 1:
            return 1.0
        if math.isinf(self.dof):
            return float(stats.chi2.sf(chi2, points))
        return float(stats.f.sf(chi2 / points, points, self.dof))

    @property
    def correlated(self) -> bool:
        return self.scatter is not None and self.scale > 0

    def concat(self, r: dict[str, np.ndarray]) -> np.ndarray:
        return np.concatenate([np.asarray(r[n], float) for n in self.names])

    def split(self, v: np.ndarray) -> dict[str, np.ndarray]:
        out, start = {}, 0
        for n, size in zip(self.names, self.sizes):
            out[n] = v[start:start + size]
            start += size
        return out

    def split_rows(self, m: np.ndarray) -> dict[str, np.ndarray]:
        """Columns of ``m`` (rows × the concatenated grid) per channel."""
        out, start = {}, 0
        for n, size in zip(self.names, self.sizes):
            out[n] = m[:, start:start + size]
            start += size
        return out

    def marginal_sd(self) -> dict[str, np.ndarray]:
        return self.split(np.sqrt(np.diag(self.cov)))

    def cholesky(self, mask: np.ndarray) -> np.ndarray:
        """L with Σ[mask, mask] = L Lᵀ (kept per mask)."""
        key = mask.tobytes()
        if key not in self._chol:
            self._chol[key] = np.linalg.cholesky(self.cov[np.ix_(mask, mask)])
        return self._chol[key]

    def whiten(self, v: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """L⁻¹ v[mask] with Σ[mask, mask] = L Lᵀ: coordinates in which the noise is white,
        so that Σ w² is rᵀΣ⁻¹r."""
        from scipy.linalg import solve_triangular
        return solve_triangular(self.cholesky(mask), v[mask], lower=True)

    def chi2(self, v: np.ndarray, mask: np.ndarray) -> float:
        if not mask.any():
            return 0.0
        w = self.whiten(v, mask)
        return float(w @ w)

    def describe(self) -> dict:
        doc = {"correlated": self.correlated,
               "dof": None if math.isinf(self.dof) else self.dof,
               "test": ("chi2(N)" if math.isinf(self.dof) else
                        f"F(N, {self.dof:g}) for chi2/N: the noise level was estimated "
                        "from replicates"),
               "level_dof": None if math.isinf(self.level_dof) else self.level_dof,
               **self.replicates}
        if self.scatter is not None:
            doc["specimen_scatter"] = {**self.scatter.describe(), "scale": self.scale}
        return doc


def specimen_weights(units: list[str], replicates: list[int], sizes: list[int],
                     model_specimens: int, ratio: float = 1.0) -> np.ndarray:
    """Specimen variance in (measured mean − model mean) per pair of points, in units of
    one model specimen's: ``1/M`` everywhere (the model's mean averages M packings, each
    shared by every test, so its tests covary) plus ``ratio/R`` between points of one
    measured unit (a lab test at one σ3, whose channels come from the same R specimens;
    a condition's piles), 0 between units (a lab shears every test on its own specimens).
    ``ratio``: how much more a measured specimen varies than a model one. One entry per
    channel in ``units``, ``replicates`` and ``sizes``."""
    codes = {u: i for i, u in enumerate(dict.fromkeys(units))}
    unit = np.repeat([codes[u] for u in units], sizes)
    r = np.repeat(np.asarray(replicates, float), sizes)
    # two channels of one unit measured on nested sets of specimens (q on three, εv on
    # two of them) covary by 1/(the larger count)
    within = (unit[:, None] == unit[None, :]) * ratio / np.maximum(r[:, None], r[None, :])
    return 1.0 / max(1, model_specimens) + within


def scatter_scale(model_specimens: int, measured_replicates: int) -> float:
    """Specimen variance in (measured mean − model mean), in units of one specimen's: each
    side's mean of independent specimens contributes 1/count."""
    return 1.0 / max(1, model_specimens) + 1.0 / max(1, measured_replicates)


def finite_mask(*vectors: np.ndarray) -> np.ndarray:
    ok = np.ones(vectors[0].shape, bool)
    for v in vectors:
        ok &= np.isfinite(v)
    return ok



def _held_out(noise: NoiseModel, diag: dict, samples: np.ndarray, seeds) -> NoiseModel:
    """``noise`` with its specimen covariance measured on ``samples`` (K × N) only."""
    return NoiseModel(noise.names, diag, seed_covariance(noise.split_rows(samples),
                                                         noise.names, seeds), noise.scale)


def apparent_effect(noise: NoiseModel, signature: np.ndarray) -> float | None:
    """How much of an effect a change of specimen alone fakes: the SD, over the model's
    scatter specimens, of the amplitude of ``signature`` (a model change on the
    concatenated grid) that the whitened least-squares fit finds in one specimen's
    deviation from the others' mean, scaled to the specimens compared (× √scale).
    In units of ``signature`` (1 = the whole change). None without four or more
    scatter specimens.

    Each specimen is held out of the covariance that whitens it (Σ from the others):
    a specimen inside the sample covariance lies in its span and is whitened away, so an
    in-sample spread would be several times too small, as the GLS curvature is. A
    measured specimen is never in that sample."""
    scatter = noise.scatter
    if scatter is None or scatter.samples is None or noise.scale <= 0:
        return None
    y = np.asarray(scatter.samples, float)
    k = y.shape[0]
    mask = finite_mask(signature, *y)
    if k < 4 or not mask.any():
        return None
    diag = noise.split(noise.diag)
    amps = []
    for i in range(k):
        rest = np.delete(y, i, axis=0)
        held_out = _held_out(noise, diag, rest, [s for j, s in enumerate(scatter.seeds)
                                                 if j != i])
        w = held_out.whiten(signature, mask)
        ww = float(w @ w)
        if ww <= 0:
            return None
        amps.append(float(w @ held_out.whiten(y[i] - rest.mean(axis=0), mask)) / ww)
    # y_i minus the others' mean scatters by (1 + 1/(k-1)) of one specimen's variance
    sd_one = float(np.std(amps, ddof=1)) / math.sqrt(1.0 + 1.0 / (k - 1))
    return sd_one * math.sqrt(noise.scale)


def noise_sd_of_effect(noise: NoiseModel, signature: np.ndarray) -> float:
    """The SD of the same whitened fit's amplitude of ``signature`` from the per-point
    part of the noise alone (measurement noise and model jitter, ``noise.diag``): the
    part :func:`apparent_effect` leaves out. Exact for the linear fit."""
    mask = finite_mask(signature)
    w = noise.whiten(signature, mask)
    ww = float(w @ w)
    if ww <= 0:
        return math.inf
    from scipy.linalg import solve_triangular
    # amplitude = g·r with g = L^-T w / (w·w); its variance under diag noise D is g D g
    g = solve_triangular(noise.cholesky(mask), w, lower=True, trans="T") / ww
    return float(math.sqrt(float(np.sum(g * g * noise.diag[mask]))))


def paired_effect(noise: NoiseModel, off: np.ndarray, on: np.ndarray,
                  model_specimens: int = 1, measured_replicates: int = 1) -> dict | None:
    """How far the fitted size of an effect lands from the truth when the measured
    specimen is not the model's, measured on the model's scatter specimens run without
    (``off``) and with (``on``) the fitted effect (each K × N on the concatenated grid).

    For every ordered pair of specimens, j standing in for the model and i for the
    measurement, both held out of the covariance that whitens them, the whitened fit finds
    an amplitude a_ij of j's own change (on_j − off_j) in on_i − off_j (1 = the fitted
    effect exactly). Unlike :func:`apparent_effect`, which sees only how specimens differ
    without the effect, this includes how the effect itself differs from specimen to
    specimen (rolling resistance lifts one packing more than another), which measured
    fits on 800-disc DEM specimens showed to be most of their error.

    The pairs' variance is split as in a two-way layout, a_ij = μ + d_i + m_j + e_ij
    (measured side, model side, the rest), so that the SD can be given for a model that
    averages ``model_specimens`` specimens against ``measured_replicates`` measured ones:
    √(σd²/R + (σm² + σe²)/M), the interaction counted with the model's mean (a first-order
    rule). None with fewer than five specimens (each pair leaves three for Σ)."""
    if noise.scatter is None or noise.scale <= 0:
        return None
    off, on = np.atleast_2d(np.asarray(off, float)), np.atleast_2d(np.asarray(on, float))
    k = off.shape[0]
    if k < 5 or on.shape != off.shape:
        return None
    mask = finite_mask(*off, *on)
    if not mask.any():
        return None
    diag = noise.split(noise.diag)
    seeds = list(noise.scatter.seeds) if len(noise.scatter.seeds) == k else list(range(k))
    a = np.full((k, k), np.nan)
    for i in range(k):
        for j in range(i + 1, k):
            keep = [m for m in range(k) if m not in (i, j)]
            held_out = _held_out(noise, diag, off[keep], [seeds[m] for m in keep])
            for data, model in ((i, j), (j, i)):
                w = held_out.whiten(on[model] - off[model], mask)
                ww = float(w @ w)
                if ww > 0:
                    a[data, model] = float(w @ held_out.whiten(on[data] - off[model],
                                                               mask)) / ww
    pairs = a[np.isfinite(a)]
    if pairs.size < 2:
        return None
    total = float(np.var(pairs, ddof=1))
    rows = float(np.var(np.nanmean(a, axis=1), ddof=1))  # measured side (+ e/(K-1))
    cols = float(np.var(np.nanmean(a, axis=0), ddof=1))  # model side (+ e/(K-1))
    rest = max(0.0, (total - rows - cols) / max(1e-9, 1.0 - 2.0 / (k - 1)))
    measured_part = max(0.0, rows - rest / (k - 1))
    model_part = max(0.0, cols - rest / (k - 1))

    def sd(m: int) -> float:
        return math.sqrt(measured_part / max(1, measured_replicates)
                         + (model_part + rest) / max(1, m))

    return {"sd": sd(model_specimens), "mean": float(np.mean(pairs)),
            "sd_one_pair": math.sqrt(total), "pairs": int(pairs.size), "specimens": k,
            "variance_parts": {"measured_specimen": measured_part,
                               "model_specimen": model_part, "interaction": rest},
            "sd_by_model_specimens": {str(m): sd(m) for m in
                                      sorted({1, 4, 8, 16, int(model_specimens)})}}


def rows_on_grid(noise: NoiseModel, curves: dict[str, np.ndarray]) -> np.ndarray:
    """Per-seed curves ``{channel: (K, n)}`` as one K × N array on the concatenated grid."""
    return np.concatenate([np.atleast_2d(np.asarray(curves[n], float))
                           for n in noise.names], axis=1)
