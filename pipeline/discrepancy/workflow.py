"""The discrepancy workflow: where the model disagrees with a measurement, which missing
effect explains it, add that effect, and show the gap shrink.

1. **Where.** The residual (measured mean minus simulation) on the measurement's grid,
   standardised by the measurement noise (:func:`.measured.noise_sd`) and the
   model's own point-to-point scatter; for a lab model also by its specimen-to-specimen
   scatter, a covariance (:mod:`.noise`), so that χ² is rᵀΣ⁻¹r. It is then cut into segments by change-point
   segmentation (``ruptures`` Pelt, l2 cost, penalty 3·ln n). A segment is significant
   when its χ² exceeds the noise at p < α, Bonferroni-corrected over the segments. Each
   segment is labelled with what the model knows there (test and strain range, or depth,
   layer and boundary crossings).
2. **Which effect.** Each candidate of :mod:`jackdem.pipeline.effects` is switched on, one
   parameter at a time, at a probe value half the parameter's range from "off" (on both
   sides where "off" lies inside the range). The change in output is the candidate's
   signature, computed with the model, not assumed. A bounded least-squares fit of the
   signatures to the residual (piecewise linear around "off") estimates the parameters.
   One more model run at that estimate checks it, for the best estimate and those that
   close at least a quarter of the excess χ² (the others could not clear the bar of
   step 3 unless the linear model were badly off; a lab model checks every one), and a
   secant step through the check corrects a strongly nonlinear estimate. A fit that ends
   on a bound is widened once to the parameter's physical limit. The candidate's evidence
   is the smallest χ² seen, and its score is ΔBIC = χ²_now − (χ²_candidate + k·ln N):
   k parameters, N points.
3. **Add it.** When the disagreement is significant (p < α overall), the best ΔBIC
   exceeds :data:`BIC_STRONG` and the best candidate closes at least half of the χ²
   beyond the noise (:data:`MIN_EXCESS_CLOSED`), its parameters are fitted with
   scikit-optimize. The GP starts from the runs already made. The effect is then kept.
   A lab model, whose runs are cheap, fits up to :data:`FIT_CONTENDERS` candidates of
   ΔBIC above the bar and above :data:`CONTENDER_SHARE` of the best's, and keeps the one of largest fitted ΔBIC that passes its own test
   (step 5): the ranking's linear estimates misjudge effects whose response bends.
4. **Repeat** for up to ``rounds`` rounds. Within the noise: "no missing effect found".
   Significant, but no candidate clears the bar: "unexplained", with where, how large,
   and how much each candidate would have closed.
5. **What it can see.** Every diagnosis reports each candidate's detection limit against
   the model as it starts: the size from which that effect would most likely be told from
   none, by the omnibus test and by a test of its own amplitude (:mod:`.detection`). An
   effect whose fit does not pass its own test (its decision level, Currie's L_C; an
   effect at the limit L_D passes it with the detection power 0.9) is not named; the
   runner-up is then fitted (noise rule "replicates"; the rule before it, "pointwise",
   gave limits only within the noise).

Every model run is stored as a line of ``evaluations.jsonl`` in the output folder (fsynced)
and reused on a rerun, so an interrupted diagnosis keeps its finished runs.
"""
from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jackdem.calib.fit import Dimension
from jackdem.dem.kit.jsonsafe import json_ready

from ..effects import EFFECTS, check_effects, merge
from .measured import Measured, channel_noise as channel_noise_of, difference_sd, noise_sd
from .detection import DETECTION_POWER, _with, detection_limits, probe_points
from .noise import NoiseModel, SeedScatter, finite_mask
from .store import EvaluationStore, Runner

ALPHA = 0.01
#: ΔBIC above 10 is "very strong" evidence (Kass & Raftery 1995)
BIC_STRONG = 10.0
#: an effect explains a disagreement only if it closes at least this fraction of the χ²
#: beyond the noise (χ² − N); a shape that trims a corner of it is not the missing effect
MIN_EXCESS_CLOSED = 0.5
#: a runner-up within this ΔBIC of the best is not told apart from it by the data
#: (Kass & Raftery: differences below 6 are at most "positive" evidence)
AMBIGUITY_BIC = 6.0
#: the most candidates a lab model's round fits before the fitted ΔBIC picks one, and the
#: share of the best's ranking ΔBIC a contender needs. Measured on 22 paired DEM cases at
#: 150 discs: a fit moved a contender's ΔBIC by up to 9× (loading rate in medium sand) but
#: never past the best's; half of the best's keeps the close ones, at a fit each
FIT_CONTENDERS = 3
CONTENDER_SHARE = 0.5
#: a check run is spent on a candidate only when its linear estimate closes at least this
#: fraction of the excess χ² (half the bar: the linear model may be off by that much);
#: the best linear estimate is always checked. Pile runs take minutes each.
CHECK_EXCESS_CLOSED = 0.5 * MIN_EXCESS_CLOSED


@dataclass
class Residual:
    """Measured mean minus model on the measured grid: ``z``, standardised per point by
    its marginal SD (for segments, figures and display; NaN: not compared) and, when the
    noise is correlated (specimen scatter), its χ² in whitened coordinates."""

    z: dict[str, np.ndarray]  # standardised residual per channel (NaN: not compared)
    sd: dict[str, np.ndarray]  # the SD used
    noise: NoiseModel | None = None
    raw: dict[str, np.ndarray] | None = None  # measured − model, in the channel's units

    @property
    def values(self) -> np.ndarray:
        v = np.concatenate([self.z[k] for k in self.z])
        return v[np.isfinite(v)]

    def vector(self) -> np.ndarray:
        """The raw residual over the noise model's concatenated grid."""
        return self.noise.concat(self.raw)

    @property
    def chi2(self) -> float:
        if self.noise is not None and self.noise.correlated:
            v = self.vector()
            return self.noise.chi2(v, finite_mask(v))
        return float(np.sum(self.values ** 2))

    def segment_chi2(self, name: str, inside: np.ndarray) -> float:
        """χ² of the points ``inside`` (a mask over channel ``name``), with their
        correlations when the noise has any."""
        if self.noise is None or not self.noise.correlated:
            z = self.z[name][inside]
            return float(np.sum(z[np.isfinite(z)] ** 2))
        v = self.vector()
        mask = finite_mask(v) & self.noise.concat(
            {n: (inside if n == name else np.zeros(self.z[n].size, bool))
             for n in self.noise.names}).astype(bool)
        return self.noise.chi2(v, mask)

    @property
    def n(self) -> int:
        return int(self.values.size)

    @property
    def rms(self) -> float:
        return math.sqrt(self.chi2 / self.n) if self.n else math.nan

    def p_value(self) -> float:
        if self.noise is not None:
            return self.noise.p_value(self.chi2, self.n)
        from scipy.stats import chi2
        return float(chi2.sf(self.chi2, self.n))


def model_scatter(sim: dict) -> dict[str, float]:
    """The simulation's own point-to-point scatter per channel (DEM curves jitter; two
    runs that differ only in a parameter jitter differently)."""
    return {k: float(np.nan_to_num(difference_sd(v))) for k, v in sim.items()}


def measured_unit(channel) -> str:
    """The specimens a channel's replicates are: a lab test at one σ3 (its q and εv come
    from the same specimens), the oedometer, or a condition's piles."""
    if channel.test == "biaxial":
        return f"biaxial {channel.sigma3_kPa:g}"
    return channel.test or channel.name


#: how the noise is built (recorded in every diagnosis, so that a shipped one rebuilds):
#: "replicates" (issue 45: replicates per measured unit, their ratio to the model's
#: scatter, F tests from their degrees of freedom, a site's measured points only);
#: "pointwise" (before it: every point a measurement, one specimen's scatter shared by
#: every test, χ² tests)
NOISE_RULES = ("replicates", "pointwise")


def noise_model(measured: Measured, meas_sd: dict, jitter: dict,
                specimens: SeedScatter | None = None, model_specimens: int = 1,
                channel_noise: dict | None = None, rule: str = "replicates") -> NoiseModel:
    """The covariance of (measured mean − model mean), see :mod:`.noise`.

    Without the model's specimen scatter: the measurement's standard error per point
    (``meas_sd``: replicates or one curve's noise) and the model's jitter, diagonal; where
    replicates set that level, its degrees of freedom are the smallest channel's.

    With it (``specimens``): the measured mean's specimen part is the model's specimen
    covariance × ``ratio``/R per measured unit (:func:`.noise.specimen_weights`), the
    model mean's is that covariance / M over the whole grid, and the diagonal keeps the
    instrument noise / R and the jitter. ``ratio`` is how much more real specimens scatter
    than the model's: measured on the replicates where there are any, shrunk toward 1
    (:func:`replicate_ratio`), and its degrees of freedom set the test."""
    from .noise import scatter_scale, specimen_weights

    names = [c.name for c in measured.channels]
    if rule not in NOISE_RULES:
        raise ValueError(f"noise rule {rule!r}: allowed {', '.join(NOISE_RULES)}")
    # the measured SE and the jitter per point: the whole noise without specimen scatter
    se_diag = {c.name: meas_sd[c.name] ** 2 + jitter.get(c.name, 0.0) ** 2
               for c in measured.channels}
    if rule == "pointwise":
        replicates = min(c.replicates for c in measured.channels)
        return NoiseModel(names, se_diag, specimens,
                          scatter_scale(model_specimens, replicates) if specimens else 0.0)
    channel_noise = channel_noise or {c.name: channel_noise_of(c) for c in measured.channels}
    if specimens is None:
        dofs = [n.dof for n in channel_noise.values() if n.replicate_sd is not None]
        # one curve's noise: its second differences' level, pooled over the channels
        level = (min(dofs) if dofs else
                 sum(n.instrument_dof for n in channel_noise.values()))
        return NoiseModel(names, se_diag, dof=min(dofs) if dofs else math.inf,
                          level_dof=level)
    ratio = replicate_ratio(measured, channel_noise, specimens)
    diag = {}
    for c in measured.channels:
        cn = channel_noise[c.name]
        # with one replicate the instrument noise is the measured SE itself
        diag[c.name] = (cn.instrument_sd ** 2 / c.replicates + jitter.get(c.name, 0.0) ** 2
                        if cn.replicate_sd is not None else se_diag[c.name])
    replicates = [c.replicates for c in measured.channels]
    weights = specimen_weights([measured_unit(c) for c in measured.channels], replicates,
                               [c.x.size for c in measured.channels], model_specimens,
                               ratio["ratio"])
    harmonic = len(replicates) / sum(1.0 / r for r in replicates)
    # the specimen part's level: the replicates' and the model's K − 1 (one data specimen:
    # the model's K − 1 alone, which the χ² test takes as known)
    return NoiseModel(names, diag, specimens,
                      1.0 / max(1, model_specimens) + ratio["ratio"] / harmonic,
                      weights=weights, dof=ratio["dof"], replicates={"replicates": ratio},
                      level_dof=(ratio["dof"] if math.isfinite(ratio["dof"])
                                 else ratio["model_dof"]))


def replicate_ratio(measured: Measured, channel_noise: dict, specimens: SeedScatter) -> dict:
    """How much more a measured specimen varies than a model specimen, from the data's
    replicates: per measured unit, ρ = Σ(s² − σ²_instrument) / Σ C over the points measured
    on two or more replicates (s² their variance, C the model's specimen variance there),
    averaged over the unit's channels and weighted across units by their degrees of freedom
    ν = Σ(R − 1); then shrunk toward 1 by the model's own K − 1:
    ρ̂ = (ν·ρ + K − 1)/(ν + K − 1). Three replicates have two degrees of freedom, too few to
    stand alone; the model's scatter is the prior they correct. The test then compares
    χ²/N with F(N, ν + K − 1) (conservative: the model part is known better than that).
    Without replicates ρ̂ = 1 and the test is χ²(N)."""
    k = len(specimens.seeds)
    var = np.diag(specimens.cov)
    blocks = dict(zip(specimens.names, np.split(var, np.cumsum(specimens.sizes)[:-1])))
    units: dict[str, list] = {}
    for c in measured.channels:
        cn = channel_noise[c.name]
        if cn.replicate_sd is None or cn.support is None:
            continue
        mask = (np.ones(c.y.shape, bool) if c.measured_mask is None else c.measured_mask)
        y = np.where(mask, c.y, np.nan)[:, cn.support]
        s2 = np.nanvar(y, axis=0, ddof=1)
        model = blocks[c.name][cn.support]
        ok = np.isfinite(s2) & (model > 0)
        if not ok.any():
            continue
        excess = float(np.sum(s2[ok] - cn.instrument_sd[cn.support][ok] ** 2))
        units.setdefault(measured_unit(c), []).append(
            (max(0.0, excess) / float(np.sum(model[ok])), cn.dof))
    if not units:
        return {"ratio": 1.0, "dof": math.inf, "measured_ratio": None, "replicate_dof": 0,
                "model_dof": k - 1, "what": "one specimen per test: the model's specimen "
                "scatter stands for the measurement's"}
    rho = {u: float(np.mean([r for r, _ in v])) for u, v in units.items()}
    nu = {u: float(v[0][1]) for u, v in units.items()}
    total = sum(nu.values())
    measured_ratio = sum(rho[u] * nu[u] for u in rho) / total
    shrunk = (total * measured_ratio + (k - 1)) / (total + k - 1)
    return {"ratio": shrunk, "dof": total + k - 1, "measured_ratio": measured_ratio,
            "replicate_dof": total, "model_dof": k - 1, "per_unit": rho,
            "what": "measured specimens' variance over the model's, from the replicates "
                    f"({total:g} degrees of freedom), shrunk toward 1 with the model's "
                    f"{k - 1} (K - 1 scatter seeds)"}


def residual(measured: Measured, sim: dict, noise: NoiseModel) -> Residual:
    sds = noise.marginal_sd()
    raw = {c.name: c.mean - sim[c.name] for c in measured.channels}
    z = {name: raw[name] / sds[name] for name in raw}
    return Residual(z, sds, noise, raw)


def segments(measured: Measured, res: Residual, label, alpha: float = ALPHA) -> list[dict]:
    """Change-point segments of each channel's standardised residual, with χ², p and
    whether the segment is significant (Bonferroni over all segments)."""
    import ruptures as rpt
    from scipy.stats import chi2

    found = []
    for c in measured.channels:
        z = res.z[c.name]
        ok = np.isfinite(z)
        x, zz = c.x[ok], z[ok]
        if zz.size == 0:
            continue
        if zz.size >= 6:
            ends = rpt.Pelt(model="l2", min_size=2, jump=1).fit(zz.reshape(-1, 1)).predict(
                pen=3.0 * math.log(zz.size))
        else:
            ends = [zz.size]
        start = 0
        where = np.flatnonzero(ok)
        for end in ends:
            seg = zz[start:end]
            inside = np.zeros(z.size, bool)
            inside[where[start:end]] = True
            seg_chi2 = res.segment_chi2(c.name, inside)
            found.append({"channel": c.name, "x_from": float(x[start]),
                          "x_to": float(x[end - 1]), "points": int(seg.size),
                          "chi2": seg_chi2, "mean_z": float(np.mean(seg)),
                          "rms_z": float(np.sqrt(np.mean(seg ** 2))),
                          "p": (res.noise.p_value(seg_chi2, seg.size) if res.noise
                                else float(chi2.sf(seg_chi2, seg.size))),
                          "label": label(c, float(x[start]), float(x[end - 1]))})
            start = end
    for s in found:
        s["significant"] = s["p"] < alpha / max(1, len(found))
        s["direction"] = "model too low" if s["mean_z"] > 0 else "model too high"
    return found


def segment_gaps(measured: Measured, segs: list[dict], res: Residual) -> list[dict]:
    """RMS standardised residual of ``res`` inside each segment of ``segs``."""
    out = []
    for s in segs:
        c = next(ch for ch in measured.channels if ch.name == s["channel"])
        inside = (c.x >= s["x_from"] - 1e-12) & (c.x <= s["x_to"] + 1e-12)
        z = res.z[c.name][inside]
        z = z[np.isfinite(z)]
        out.append(float(np.sqrt(np.mean(z ** 2))) if z.size else math.nan)
    return out


# ---- candidates -----------------------------------------------------------------------

@dataclass
class Candidate:
    effect: str
    dims: list[Dimension]
    tried: list[tuple[np.ndarray, float]] = field(default_factory=list)  # (unit point, χ²)
    evidence: dict = field(default_factory=dict)

    @property
    def k(self) -> int:
        return len(self.dims)

    def values(self, u) -> dict:
        # clipped: exp(log) at a log bound can land a rounding error outside it
        return {d.name: float(np.clip(d.from_unit(ui), d.low, d.high))
                for d, ui in zip(self.dims, np.atleast_1d(u))}

    def off_unit(self) -> np.ndarray:
        off = EFFECTS[self.effect].off()
        return np.array([float(d.to_unit(off[d.name])) for d in self.dims])


def candidate_list(model, names, current: dict) -> tuple[list[Candidate], dict]:
    cands, skipped = [], {}
    for name in names:
        if name not in EFFECTS:
            raise ValueError(f"--candidates: unknown effect {name!r}; allowed "
                             f"{', '.join(EFFECTS)}")
        if name in current:
            continue
        reason = model.not_applicable(name)
        if reason:
            skipped[name] = reason
            continue
        params = model.relevant_parameters(name)
        if not params:
            skipped[name] = "no parameter acts within the measured range"
            continue
        dims = [Dimension(p.name, p.low, p.high, p.log) for p in params]
        cands.append(Candidate(name, dims))
    return cands, skipped


def rank(runner: Runner, cands: list[Candidate], current: dict, sim_now: dict,
         res_now: Residual, noise: NoiseModel) -> list[dict]:
    """Signatures, linear estimates, a check run each, and ΔBIC; best first."""
    from scipy.optimize import lsq_linear

    measured = runner.measured
    probes = []
    for cand in cands:
        cand.tried.append((cand.off_unit(), res_now.chi2))  # "off": the model as it stands
        probes += [(cand, j, u) for j, u in probe_points(cand)]
    outs = runner.outputs([_with(current, c, u) for c, _, u in probes])
    sig: dict[str, list] = {}
    for (cand, j, u), out in zip(probes, outs):
        r = residual(measured, out, noise)
        cand.tried.append((u, r.chi2))
        sig.setdefault(cand.effect, []).append((j, u, out))
    # the fit works in whitened coordinates: a probe's change of the model, in units of
    # the noise and with its correlations (a shape that a specimen change could make
    # counts for little)
    r_now, sim_all = noise.concat(res_now.raw), noise.concat(sim_now)
    checks, frames = [], {}
    for cand in cands:
        u0 = cand.off_unit()
        probes_of = [(j, u, noise.concat(out)) for j, u, out in sig[cand.effect]]
        ok = finite_mask(r_now, *(v for _, _, v in probes_of))
        z_now = noise.whiten(r_now, ok)
        frames[cand.effect] = ok
        # one column per probe (parameter and side), a coefficient >= 0 scaling that probe's
        # step up to the end of the range: a piecewise-linear model around "off"
        cols, steps, which, reach = [], [], [], []
        for j, u, v in probes_of:
            cols.append(noise.whiten(v - sim_all, ok))
            step = u[j] - u0[j]
            steps.append(step)
            which.append(j)
            reach.append(((1.0 - u0[j]) if step > 0 else u0[j]) / abs(step))
        S = np.array(cols).T
        fit = lsq_linear(S, z_now, bounds=(np.zeros(len(reach)), np.array(reach)))
        u_hat = u0.copy()
        for a, step, j in zip(fit.x, steps, which):
            u_hat[j] += a * step
        u_hat = np.clip(u_hat, 0, 1)
        cand.evidence = {"chi2_linear": float(np.sum((z_now - S @ fit.x) ** 2)),
                         "estimate_linear": cand.values(u_hat),
                         "signature_alignment": float(_cosine(S, z_now)),
                         "checked": False}
        if np.max(np.abs(u_hat - u0)) > 1e-6:
            checks.append((cand, u_hat))
    checks = checks if getattr(runner.model, "check_every_candidate", False) else \
        worth_checking(checks, res_now)
    outs = runner.outputs([_with(current, c, u) for c, u in checks])
    refine = []
    for (cand, u), out in zip(checks, outs):
        cand.tried.append((u, residual(measured, out, noise).chi2))
        cand.evidence["checked"] = True
        u_next = secant_step(cand, u, noise.concat(out), sim_all, r_now,
                             frames[cand.effect], noise,
                             line=_on_the_line(cand, u, sig[cand.effect], noise))
        if u_next is not None:
            refine.append((cand, u_next))
    # a strongly nonlinear effect (a strength factor that saturates) is misjudged by the
    # probes' straight line; one step through the check run (a power law through it and
    # a probe on the same line, else the secant) corrects the estimate before the
    # candidates are compared
    outs = runner.outputs([_with(current, c, u) for c, u in refine])
    for (cand, u), out in zip(refine, outs):
        cand.tried.append((u, residual(measured, out, noise).chi2))
        cand.evidence["estimate_secant"] = cand.values(u)
    table = []
    n = res_now.n
    for cand in cands:
        u_best, chi2_best = min(cand.tried, key=lambda t: t[1])
        chi2_best = min(chi2_best, res_now.chi2)
        dbic = res_now.chi2 - (chi2_best + cand.k * math.log(n))
        excess = max(res_now.chi2 - n, 1e-9)
        table.append({"name": cand.effect, "parameters": cand.values(u_best), "k": cand.k,
                      "at_bound": at_bound(cand.effect, cand.values(u_best)),
                      "chi2_before": res_now.chi2, "chi2_best": chi2_best,
                      "delta_bic": dbic, "closes": 1.0 - chi2_best / res_now.chi2,
                      "closes_excess": (res_now.chi2 - chi2_best) / excess,
                      "runs": len(cand.tried), **cand.evidence})
    table.sort(key=lambda row: -row["delta_bic"])
    return table


#: a secant step is run when it moves the estimate by more than this fraction of the
#: distance from "off" to the check point (less is within what a DEM run resolves)
SECANT_MIN_CHANGE = 0.1


def _on_the_line(cand: Candidate, u_check, probes, noise) -> list[tuple[float, np.ndarray]]:
    """(t, output) of the probes that lie on the line from "off" through the check point
    (t: the probe's distance along it, 1 = the check): a one-parameter candidate's probe
    on the side it was fitted."""
    u0 = cand.off_unit()
    d = np.asarray(u_check, float) - u0
    out = []
    for j, u, v in probes:
        e = np.asarray(u, float) - u0
        if np.count_nonzero(np.abs(d) > 1e-12) == 1 and abs(d[j]) > 1e-12 \
                and e[j] * d[j] > 0 and np.allclose(np.delete(e, j), 0.0):
            out.append((float(e[j] / d[j]), noise.concat(v)))
    return out


def secant_step(cand: Candidate, u_check, out_check, sim_all, r_now, ok, noise,
                line: list[tuple[float, np.ndarray]] = ()):
    """The point on the line from "off" through the check run that fits the residual
    best when the model's change along it is taken as that run's change scaled (the
    secant), or None when it lies within :data:`SECANT_MIN_CHANGE` of the check.

    ``line``: other runs on that line ((t, output), t = 1 at the check): the size of the
    change along the check's shape is then a power law through them and the check (an
    effect whose response grows as its square, or saturates, is misjudged by a secant
    through the origin: from a check at a tenth of the effect it would land ten times too
    far)."""
    u0 = cand.off_unit()
    d = np.asarray(u_check, float) - u0
    if not np.any(np.abs(d) > 1e-9):
        return None
    mask = ok & np.isfinite(out_check)
    col = noise.whiten(out_check - sim_all, mask)
    zz = noise.whiten(r_now, mask)
    denom = float(col @ col)
    if denom <= 0:
        return None
    # how far the unit cube lets the line go
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(d > 0, (1.0 - u0) / d, np.where(d < 0, -u0 / d, np.inf))
    t = (col @ zz) / denom
    if t > 0 and line:
        from .detection import power_law_inverse
        size = math.sqrt(denom)
        points = [(1.0, size)]
        for tl, v in line:
            if tl > 0 and np.isfinite(v[mask]).all():
                along = float(noise.whiten(v - sim_all, mask) @ col) / size
                if along > 0:
                    points.append((tl, along))
        if len(points) > 1:
            t = power_law_inverse(points, t * size)
    t = float(np.clip(t, 0.0, float(np.min(room))))
    if abs(t - 1.0) <= SECANT_MIN_CHANGE:
        return None
    return np.clip(u0 + t * d, 0.0, 1.0)


def at_bound(effect: str, values: dict, dims: list[Dimension] | None = None) -> list[str]:
    """The parameters of ``values`` that sit on a bound of their range (``dims``: a
    widened one; default the registry's), and are not "off" there: the effect would need
    more than that range allows."""
    hits = []
    ranges = {d.name: (d.low, d.high) for d in dims} if dims else {}
    for p in EFFECTS[effect].parameters:
        v = values.get(p.name)
        if v is None or math.isclose(v, p.off, rel_tol=1e-9, abs_tol=1e-12):
            continue
        low, high = ranges.get(p.name, (p.low, p.high))
        for bound, word in ((low, "bottom"), (high, "top")):
            if math.isclose(v, bound, rel_tol=1e-6, abs_tol=1e-9):
                hits.append(f"{p.name} at the {word} of its range ({bound:g})")
    return hits


def worth_checking(checks: list, res_now: Residual) -> list:
    """The check runs worth making: the best linear estimate, and every other whose
    linear estimate closes at least :data:`CHECK_EXCESS_CLOSED` of the excess χ²."""
    if not checks:
        return []
    excess = max(res_now.chi2 - res_now.n, 1e-9)
    ordered = sorted(checks, key=lambda cu: cu[0].evidence["chi2_linear"])
    return ordered[:1] + [(c, u) for c, u in ordered[1:] if
                          (res_now.chi2 - c.evidence["chi2_linear"]) / excess
                          >= CHECK_EXCESS_CLOSED]


def _cosine(S: np.ndarray, z: np.ndarray) -> float:
    """How well the best single signature column points along the residual (|cos|)."""
    if S.size == 0 or not np.any(z):
        return 0.0
    norms = np.linalg.norm(S, axis=0) * np.linalg.norm(z)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.abs(S.T @ z) / norms
    return float(np.nanmax(cos)) if np.isfinite(cos).any() else 0.0


def fit_name(cand: Candidate) -> str:
    """The name a fit's proposals are stored under: the effect and its search range."""
    return f"fit {cand.effect} " + json.dumps([[d.name, d.low, d.high] for d in cand.dims])


def stored_proposals(runner: Runner, cand: Candidate, current: dict) -> list[np.ndarray]:
    """Unit points of ``cand`` over ``current`` that the store holds but this invocation
    has not asked for yet: an earlier fit's proposals, to be replayed before asking.

    The GP's proposals depend on the floating-point path (BLAS kernels differ between
    CPUs), so a diagnosis rebuilt from its store on another machine would propose other
    points and run them. Runs stored with this fit's name are replayed in the order they
    were asked; a store older than those names gives every stored run of the candidate
    in its range (they cost nothing, and include the earlier fit's own)."""
    seen = runner.ran | runner.reused
    names = sorted(d.name for d in cand.dims)
    tagged, untagged = [], []
    for key, rec in runner.store.items.items():  # the journal's order
        effects = rec.get("effects")
        if key in seen or not isinstance(effects, dict) or key != runner.store.key(effects):
            continue
        values = effects.get(cand.effect)
        if not isinstance(values, dict) or sorted(values) != names:
            continue
        u = np.array([float(d.to_unit(values[d.name])) for d in cand.dims])
        if runner.store.near_key(_with(current, cand, u)) != runner.store.near_key(effects):
            continue  # another base effect set, or outside this fit's range
        if rec.get("asked_by") == fit_name(cand):
            tagged.append(u)
        elif "asked_by" not in rec:
            untagged.append(u)
    return tagged or untagged


def fit_effect(runner: Runner, cand: Candidate, current: dict, noise: NoiseModel,
               calls: int, batch: int, seed: int) -> tuple[dict, float]:
    """scikit-optimize GP search of the candidate's parameters, started from the runs
    already made for it (log χ² as the objective); the best run found."""
    from skopt import Optimizer

    measured = runner.measured
    opt = Optimizer([(0.0, 1.0)] * cand.k, base_estimator="GP", acq_func="EI",
                    n_initial_points=1, random_state=seed)
    opt.tell([list(map(float, u)) for u, _ in cand.tried],
             [math.log(max(c, 1e-9)) for _, c in cand.tried])
    left = calls
    replay = stored_proposals(runner, cand, current)
    while left > 0 or replay:
        n = min(batch, max(left, 1))
        if replay:  # a rebuild follows the stored run's path, whatever this BLAS proposes
            xs, replay = [list(map(float, u)) for u in replay[:n]], replay[n:]
        else:
            with warnings.catch_warnings():  # a repeated point is replaced by a random one
                warnings.filterwarnings("ignore", "The objective has been evaluated")
                xs = opt.ask(n_points=n)
        outs = runner.outputs([_with(current, cand, np.array(x)) for x in xs],
                              asked_by=fit_name(cand))
        chis = [residual(measured, o, noise).chi2 for o in outs]
        opt.tell(xs, [math.log(max(c, 1e-9)) for c in chis])
        cand.tried += [(np.array(x), c) for x, c in zip(xs, chis)]
        left -= len(xs)
    u_best, chi2_best = min(cand.tried, key=lambda t: t[1])
    return cand.values(u_best), chi2_best


def specimen_range(cand: Candidate, values: dict, sim_with: dict, sim_without: dict,
                   noise: NoiseModel, paired: dict | None = None) -> dict:
    """``{"specimen_range": {param: [low, high]}}``: the fitted values 1 SD each way
    (along the line from "off" through the fit), the SD being a change of specimen's and
    the per-point noise's (:func:`.noise.noise_sd_of_effect`) together; empty without
    scatter specimens. The specimen part is ``paired`` (:func:`.noise.paired_effect`:
    the scatter specimens run with the fitted effect) where given, else how much a
    specimen change fakes without the effect (:func:`.noise.apparent_effect`), which
    leaves out how the effect itself differs between specimens. An honest spread for one
    measured specimen, where the GLS fit's own curvature is too confident along smooth
    shapes."""
    from .noise import apparent_effect, noise_sd_of_effect

    signature = noise.concat(sim_with) - noise.concat(sim_without)
    how = "paired"
    specimen = paired["sd"] if paired else None
    if specimen is None:
        how = "baseline"
        specimen = apparent_effect(noise, signature)
    if specimen is None:
        return {}
    per_point = noise_sd_of_effect(noise, signature)
    sd = math.hypot(specimen, per_point)
    u0 = cand.off_unit()
    u = np.array([float(d.to_unit(values[d.name])) for d in cand.dims])
    doc = {"specimen": specimen, "per_point_noise": per_point, "total": sd,
           "unit": "the fitted change (1 = off to fit)",
           "specimen_from": (
               f"{paired['specimens']} scatter specimens run with the fitted effect "
               f"(every pair as model and measurement, {paired['pairs']} fits)"
               if how == "paired" else
               "the scatter specimens without the effect (the effect's own "
               "specimen-to-specimen difference left out)")}
    if paired:
        doc["paired"] = paired
        # what a model averaging more specimens would narrow the range to (1 SD, in
        # the parameter's units along the fitted line)
        doc["range_if_model_averages"] = {
            m: {n: sorted(v) for n, v in _range_at(cand, u, u0, math.hypot(s, per_point))
                .items()} for m, s in paired["sd_by_model_specimens"].items()}
    return {"specimen_range": {n: sorted(v) for n, v in _range_at(cand, u, u0, sd).items()},
            "sd_of_effect": doc}


def _range_at(cand: Candidate, u: np.ndarray, u0: np.ndarray, sd: float) -> dict:
    """The values ``sd`` of the fitted change each way from the fit ``u``."""
    lo = cand.values(np.clip(u - sd * (u - u0), 0.0, 1.0))
    hi = cand.values(np.clip(u + sd * (u - u0), 0.0, 1.0))
    return {n: [lo[n], hi[n]] for n in lo}


def widened(cand: Candidate, values: dict) -> Candidate | None:
    """The candidate with each parameter that ``values`` puts on a bound of its range
    widened to that parameter's physical limit (:attr:`EffectParameter.allowed`), its
    runs carried over; None when no such parameter has room beyond its range."""
    params = {p.name: p for p in EFFECTS[cand.effect].parameters}
    dims, grew = [], False
    for d in cand.dims:
        p, v = params[d.name], values[d.name]
        low, high = d.low, d.high
        limit_low, limit_high = p.allowed
        off = math.isclose(v, p.off, rel_tol=1e-9, abs_tol=1e-12)
        if not off and math.isclose(v, d.high, rel_tol=1e-6) and limit_high > d.high:
            high, grew = limit_high, True
        if not off and math.isclose(v, d.low, rel_tol=1e-6, abs_tol=1e-9) \
                and limit_low < d.low:
            low, grew = limit_low, True
        dims.append(Dimension(d.name, low, high, d.log))
    if not grew:
        return None
    wide = Candidate(cand.effect, dims)
    for u, chi2 in cand.tried:  # the same runs, in the wider range's coordinates
        v = cand.values(u)
        wide.tried.append((np.array([float(dd.to_unit(v[dd.name])) for dd in dims]), chi2))
    return wide


# ---- the workflow ---------------------------------------------------------------------

def scatter_runner(model, measured: Measured, executor, out: Path | None,
                   log=None) -> Runner | None:
    """A runner of the model on its ``scatter_seeds`` one by one (none: None), the runs
    kept in ``OUT/scatter.jsonl``."""
    seeds = tuple(getattr(model, "scatter_seeds", ()) or ())
    if not seeds:
        return None
    from dataclasses import replace

    per_seed = replace(model, seeds=seeds, keep_seeds=True)
    store = EvaluationStore(out / "scatter.jsonl" if out else None,
                            {"model": per_seed.identity() if hasattr(per_seed, "identity")
                             else per_seed.describe(),
                             "grid": [c.x.tolist() for c in measured.channels]})
    return Runner(per_seed, measured, executor, store, log)


def specimen_scatter(scatter: Runner | None, measured: Measured, effects: dict,
                     log=None) -> SeedScatter | None:
    """The model's specimen-to-specimen covariance on the measured grid, from the runs of
    :func:`scatter_runner` with ``effects``."""
    if scatter is None:
        return None
    from .noise import seed_covariance
    seeds = scatter.model.seeds
    if log:
        what = "site" if getattr(scatter.model, "kind", "") == "pile" else "specimen"
        log(f"{what} scatter: the model on {len(seeds)} {what} seeds of its own")
    curves = scatter.outputs([effects])[0]
    return seed_covariance(curves, [c.name for c in measured.channels], seeds)


def paired_spread(scatter: Runner | None, model, current: dict, trial: dict,
                  noise: NoiseModel, log=None) -> dict | None:
    """:func:`.noise.paired_effect` of the effect ``trial`` adds to ``current``, from the
    scatter specimens run with both, for the model's specimen count and the measurement's
    replicates; only for a model whose runs are cheap (a lab model: K more runs)."""
    if scatter is None or not getattr(model, "check_every_candidate", False):
        return None
    from .noise import paired_effect, rows_on_grid
    if log:
        log(f"  the fitted effect on the {len(scatter.model.seeds)} scatter specimens "
            "(its spread from specimen to specimen)")
    off, on = scatter.outputs([current, trial])
    replicates = min(c.replicates for c in scatter.measured.channels)
    return paired_effect(noise, rows_on_grid(noise, off), rows_on_grid(noise, on),
                         len(getattr(model, "seeds", (0,))), replicates)


@dataclass
class Diagnosis:
    """What :func:`diagnose` found: ``document``, the JSON-ready result (see the module
    docstring), and ``curves``, the model curves before and after each added effect (for
    the figures; not written to JSON)."""

    document: dict
    curves: dict


def fit_candidate(runner, cand, current, noise, measured, model, res_now, fit_calls,
                  batch, seed, alpha, log) -> dict:
    """Fit one candidate (widened once to its physical limit where the fit ends on a
    bound), run the fitted model, and measure what it closed: a dict of the candidate, its
    values, the run, its residual, Δ BIC and the segments it closes most."""
    values, chi2_fit = fit_effect(runner, cand, current, noise, fit_calls, batch, seed)
    widening = None
    wide = widened(cand, values)
    if wide is not None:
        # the fit ended on a bound: the effect may need more than the range allows.
        # Once, the range grows to the parameter's physical limit and the fit goes on
        # from the same runs; both fits are reported
        first = {"parameters": values, "chi2": chi2_fit,
                 "at_bound": at_bound(cand.effect, values)}
        values_w, chi2_w = fit_effect(runner, wide, current, noise, fit_calls, batch,
                                      seed + 100)
        widening = {"first_fit": first, "range": {d.name: [d.low, d.high]
                                                  for d in wide.dims},
                    "why": {d.name: EFFECTS[cand.effect].parameter(d.name).limit_why
                            for d in wide.dims},
                    "widened_fit": {"parameters": values_w, "chi2": chi2_w,
                                    "at_bound": at_bound(cand.effect, values_w,
                                                         wide.dims)}}
        if log:
            log(f"  {cand.effect} ended on a bound; range widened to its physical "
                f"limit: chi2 {chi2_fit:.1f} -> {chi2_w:.1f}")
        if chi2_w < chi2_fit:
            values, cand = values_w, wide
    trial = merge(current, {cand.effect: values})
    sim_new = runner.outputs([trial])[0]
    res_new = residual(measured, sim_new, noise)
    dbic = res_now.chi2 - (res_new.chi2 + cand.k * math.log(res_now.n))
    segs = segments(measured, res_now, model.label, alpha)
    after = segment_gaps(measured, segs, res_new)
    for s, a in zip(segs, after):
        s["rms_z_after"] = a
    # where the effect closes most of the gap: the largest drops in segment χ²
    where = sorted(segs, key=lambda s: -s["points"] * (
        s["rms_z"] ** 2 - (s["rms_z_after"] or 0.0) ** 2))[:3]
    return {"cand": cand, "values": values, "widening": widening,
            "wide_dims": wide.dims if wide is not None else None, "trial": trial,
            "sim": sim_new, "res": res_new, "dbic": dbic, "segments": segs, "where": where,
            "trace": [{"parameters": cand.values(u), "chi2": c}
                      for u, c in sorted(cand.tried, key=lambda t: t[1])]}


def diagnose(measured: Measured, model, executor, candidates="all", rounds: int = 2,
             fit_calls: int = 8, alpha: float = ALPHA, out: Path | None = None,
             seed: int = 0, base_effects: dict | None = None, log=None,
             detection: bool | None = None, noise_rule: str = "replicates") -> Diagnosis:
    """Run the workflow (see the module docstring). ``detection``: the detection limits of
    step 5. Under ``noise_rule`` "replicates" they are computed for every diagnosis unless
    ``detection`` is False, against the model as it starts, and an effect fitted below its
    limit is not named; under "pointwise" (the rule before issue 45) only when the
    disagreement ends within the noise (None: for a model whose runs are cheap, a lab
    model)."""
    if rounds < 1:
        raise ValueError(f"rounds = {rounds}: must be >= 1")
    if candidates in ("all", None):
        names = [n for n, e in EFFECTS.items() if model.kind in e.models]
    else:
        names = list(candidates)
        for n in names:
            if n in EFFECTS and model.kind not in EFFECTS[n].models:
                raise ValueError(f"--candidates: {n} applies to {'/'.join(EFFECTS[n].models)}"
                                 f" models, not {model.kind}")
    t0 = time.perf_counter()
    store = EvaluationStore(out / "evaluations.jsonl" if out else None,
                            {"model": getattr(model, "identity", model.describe)(),
                             "grid": [c.x.tolist() for c in measured.channels]})
    batch = int(getattr(executor, "workers", None) or getattr(executor, "_max_workers", 1) or 1)
    runner = Runner(model, measured, executor, store, log)
    if noise_rule not in NOISE_RULES:
        raise ValueError(f"--noise-rule {noise_rule!r}: allowed {', '.join(NOISE_RULES)}")
    meas_sd, how = noise_sd(measured, measured_only=noise_rule == "replicates")
    current = check_effects(base_effects or {}, model.kind)
    sim0 = runner.outputs([current])[0]
    scatter = scatter_runner(model, measured, executor, out, log)
    specimens = specimen_scatter(scatter, measured, current, log)
    jitter, model_specimens = model_scatter(sim0), len(getattr(model, "seeds", (0,)))
    noise = noise_model(measured, meas_sd, jitter, specimens, model_specimens,
                        rule=noise_rule)
    res0 = residual(measured, sim0, noise)
    # what the model's own scatter takes out of the gap: the same start without it
    res0_diagonal = None if specimens is None else residual(
        measured, sim0, noise_model(measured, meas_sd, jitter, None, model_specimens,
                                    rule=noise_rule))
    segs0 = segments(measured, res0, model.label, alpha)
    limits = None
    if noise_rule == "replicates" and detection is not False:
        # every candidate's detection limit against the model as it starts: what these
        # data could tell from none (the probes are the ranking's own runs)
        first, _ = candidate_list(model, names, current)
        if first:
            if log:
                log("the detection limit of each candidate")
            # a lab model's runs are cheap: each probe on the scatter specimens too, and
            # a bending response followed past the line through the probe
            cheap = bool(getattr(model, "check_every_candidate", False))
            limits = detection_limits(
                runner, first, current, sim0, noise, res0.n, alpha, residual=res0.vector(),
                scatter=scatter if cheap else None, curvature=cheap)
    sims = {"before": sim0}
    named, rounds_out, verdict = [], [], None
    sim_now, res_now = sim0, res0
    for r in range(rounds):
        p = res_now.p_value()
        if log:
            log(f"round {r + 1}: chi2 {res_now.chi2:.1f} over {res_now.n} points, "
                f"rms z {res_now.rms:.2f}, p {p:.2g}")
        if p >= alpha:
            verdict = ("no missing effect found: the disagreement is within the noise"
                       if not named else f"{_names(named)} added; the remaining "
                                         "disagreement is within the noise")
            break
        cands, skipped = candidate_list(model, names, current)
        if not cands:
            verdict = "significant disagreement, and no candidate left to try"
            break
        table = rank(runner, cands, current, sim_now, res_now, noise)
        best = table[0]
        round_doc = {"round": r + 1, "chi2": res_now.chi2, "points": res_now.n,
                     "rms_z": res_now.rms, "p_value": p, "ranking": table,
                     "not_applicable": skipped}
        if best["delta_bic"] <= BIC_STRONG or best["closes_excess"] < MIN_EXCESS_CLOSED:
            round_doc["decision"] = "no candidate explains the disagreement"
            rounds_out.append(round_doc)
            for row in table[:2]:  # what the nearest would have done, for the figure
                if row["closes"] > 0:
                    out = runner.store.get(merge(current, {row["name"]: row["parameters"]}))
                    if out is not None:
                        sims[f"with {row['name']} (closes {100 * row['closes_excess']:.0f} "
                             "% of the excess)"] = out
            verdict = ((f"{_names(named)} added; " if named else "") +
                       "significant disagreement that no candidate explains")
            break
        tried = []
        # a lab model's runs are cheap: its contenders are all fitted and the fitted ΔBIC
        # decides (a linear ranking misjudges an effect whose response is not linear,
        # such as a strength factor below its probe); otherwise the best is fitted, and
        # the runner-up only where the best is gated out
        by_fit = (bool(getattr(model, "check_every_candidate", False))
                  and noise_rule == "replicates")  # "pointwise" rebuilds as it was
        bar = max(BIC_STRONG, CONTENDER_SHARE * best["delta_bic"])
        contenders = ([row for row in table if row["delta_bic"] > bar][:FIT_CONTENDERS]
                      if by_fit else table)
        for row in contenders:
            if not by_fit and row is not best and (row["delta_bic"] <= BIC_STRONG
                                                   or row["closes_excess"] < MIN_EXCESS_CLOSED):
                break
            cand = next(c for c in cands if c.effect == row["name"])
            fit = fit_candidate(runner, cand, current, noise, measured, model, res_now,
                                fit_calls, batch, seed + r + 1000 * len(tried), alpha, log)
            gate = (above_limit(cand.effect, fit["values"], limits)
                    if limits is not None else None)
            fit["gate"] = gate
            tried.append(fit)
            if not by_fit and (fit["dbic"] <= BIC_STRONG or gate is None or gate["above"]
                               or len(tried) == 2):
                break
        if by_fit:
            order = sorted(tried, key=lambda t: -t["dbic"])
            told = [t for t in order if t["dbic"] > BIC_STRONG
                    and (t["gate"] is None or t["gate"]["above"])]
            fit = told[0] if told else order[0]
            tried = [t for t in order if t is not fit] + [fit]
        fit = tried[-1]
        cand, values, widening = fit["cand"], fit["values"], fit["widening"]
        trial, sim_new, res_new, dbic = fit["trial"], fit["sim"], fit["res"], fit["dbic"]
        segs, where = fit["segments"], fit["where"]
        round_doc.update({"decision": f"add {cand.effect}", "fitted": values,
                          "fit_trace": fit["trace"], "chi2_after": res_new.chi2,
                          "delta_bic_fitted": dbic, "segments": segs})
        if by_fit:
            round_doc["contenders"] = [
                {"effect": t["cand"].effect, "fitted": t["values"], "chi2_after": t["res"].chi2,
                 "delta_bic_fitted": t["dbic"],
                 "told_from_none": None if t["gate"] is None else t["gate"]["above"]}
                for t in sorted(tried, key=lambda t: -t["dbic"])]
            round_doc["picked_by"] = ("the largest fitted ΔBIC among the contenders told "
                                      "from none")
        elif len(tried) > 1:
            first = tried[0]
            round_doc["gated_first"] = {
                "effect": first["cand"].effect, "fitted": first["values"],
                "chi2_after": first["res"].chi2, "detection_gate": first["gate"],
                "decision": "fitted within its decision level: not named; the runner-up "
                            "was fitted"}
        rounds_out.append(round_doc)
        if dbic <= BIC_STRONG:
            verdict = "significant disagreement that no candidate explains (the best, " \
                      f"{cand.effect}, lost its evidence when fitted)"
            break
        gate = fit["gate"]
        if gate is not None and not gate["above"]:
            round_doc["decision"] = "fitted within its decision level: not named"
            round_doc["detection_gate"] = gate
            others = "".join(f"; so was {t['cand'].effect} ({t['gate']['text']})"
                             for t in tried[:-1]
                             if t["gate"] is not None and not t["gate"]["above"])
            verdict = ((f"{_names(named)} added; " if named else "") +
                       f"{cand.effect} fits the disagreement, but its fitted size is "
                       f"within what these data cannot tell from none: not detectable with "
                       f"these data ({gate['text']}{others})")
            break
        rivals = ([t["cand"].effect for t in tried[:-1] if dbic - t["dbic"] < AMBIGUITY_BIC]
                  if by_fit else [row["name"] for row in table[1:]
                                  if best["delta_bic"] - row["delta_bic"] < AMBIGUITY_BIC])
        named.append({"name": cand.effect, "parameters": values, "delta_bic": dbic,
                      "indistinguishable_from": rivals,
                      **specimen_range(cand, values, sim_new, sim_now, noise,
                                       paired_spread(scatter, model, current, trial,
                                                     noise, log)),
                      # a fit that ends on its bound would have gone further: the size
                      # of the effect is then a floor, and the mechanism less certain
                      "at_bound": at_bound(cand.effect, values, fit["wide_dims"]),
                      **({"widened": widening} if widening else {}),
                      "where": [{k: s[k] for k in ("label", "channel", "x_from", "x_to",
                                                   "rms_z", "rms_z_after", "significant")}
                                for s in where]})
        current, sim_now, res_now = trial, sim_new, res_new
        sims[f"after {cand.effect}"] = sim_new
    else:
        verdict = (f"{_names(named)} added; the disagreement is still significant after "
                   "the last round" if res_now.p_value() < alpha else
                   f"{_names(named)} added; the remaining disagreement is within the noise")
    if verdict is None:
        verdict = "stopped"
    if detection is None:
        detection = bool(getattr(model, "check_every_candidate", False))
    if noise_rule == "pointwise" and detection and res_now.p_value() >= alpha:
        left, _ = candidate_list(model, names, current)
        if left:
            if log:
                log("within the noise: the detection limit of each candidate")
            limits = detection_limits(runner, left, current, sim_now, noise, res_now.n,
                                      alpha, residual=res_now.vector(),
                                      curvature=bool(getattr(model, "check_every_candidate",
                                                             False)))
    final_after = segment_gaps(measured, segs0, res_now)
    for s, a in zip(segs0, final_after):
        s["rms_z_after"] = a
    result = {
        "model": model.kind, "measured": measured.source, "model_setup": model.describe(),
        "named_effects": named, "verdict": verdict,
        "found": bool(named), "effects": current,
        "gap_before": _gap(res0),
        **({"gap_before_without_scatter": _gap(res0_diagonal)}
           if res0_diagonal is not None else {}),
        "gap_after": _gap(res_now),
        "gap_shrink": 1.0 - res_now.rms / res0.rms if res0.rms else 0.0,
        **gap_against_floor(res0, res_now),
        "gap_definition": "RMS of the residual standardised by measurement noise and model "
                          "scatter (1 = within the noise)",
        "segments": segs0,
        "ranking": rounds_out[0]["ranking"] if rounds_out else [],
        "rounds": rounds_out, "noise": how, "noise_model": noise.describe(),
        "noise_rule": noise_rule,
        **({"detection_limits": {
            "rows": limits, "power": DETECTION_POWER,
            "against": "the model as the diagnosis started" if noise_rule == "replicates"
                       else "the model as the diagnosis ended",
            "what": "the value from which each candidate alone would have made the "
                    f"disagreement significant (p < {alpha:g}) with probability "
                    f"{DETECTION_POWER:g}, linearised from its probe run (where runs are "
                    "cheap, followed along the measured response: 'curvature'), by the "
                    "omnibus "
                    "test over every point (detectable_from) and by a test of the "
                    "candidate's own fitted amplitude, whose SD holds a change of specimen "
                    "(per_candidate); 'limit' is the larger, 'limit_from' says which; "
                    "null: not within the parameter's "
                    "range. Nearer 'off' an effect most likely passes as noise, and is "
                    "not named"}} if limits is not None else {}),
        "alpha": alpha, "bic_threshold": BIC_STRONG,
        "runs": runner.runs, "runs_reused": len(runner.reused),
        "seconds": time.perf_counter() - t0,
    }
    return Diagnosis(json_ready(result), sims)


def gap_against_floor(before: Residual, after: Residual) -> dict:
    """The gap at the noise floor, where nothing is missing: E[χ²] = N (χ² test) or N·ν/(ν
    − 2) (F test with ν > 2 degrees of freedom; none below), and the share of the χ²
    above that floor the added effects closed (1: down to the floor; negative: wider)."""
    n, dof = before.n, getattr(before.noise, "dof", math.inf)
    mean_f = 1.0 if math.isinf(dof) else (dof / (dof - 2.0) if dof > 2 else math.nan)
    floor = {"rms_z": math.sqrt(mean_f) if math.isfinite(mean_f) else None,
             "chi2": n * mean_f if math.isfinite(mean_f) else None,
             "what": "the expected gap when nothing is missing"
                     + ("" if math.isinf(dof) else f" (F test, {dof:g} degrees of freedom)")}
    above = before.chi2 - floor["chi2"] if floor["chi2"] is not None else None
    closed = ((before.chi2 - after.chi2) / above if above and above > 0 else None)
    return {"gap_floor": floor, "gap_closed_above_floor": closed}


def above_limit(effect: str, values: dict, limits: list[dict]) -> dict | None:
    """Whether a fitted effect is told from none: beyond its decision level on the side it
    was fitted (any of its parameters; Currie's L_C, below the detection limit L_D that an
    effect passes with the detection power). None when no limit row speaks of it."""
    rows = [r for r in limits if r["effect"] == effect]
    if not rows:
        return None
    parts = []
    for row in rows:
        v = values.get(row["parameter"])
        if v is None:
            continue
        side = row["probe"] - row["off"]
        if (v - row["off"]) * side <= 0:
            continue  # fitted on the other side of "off"
        limit = row.get("limit")
        # told from none: beyond the decision level (rows from before it: the limit)
        level = row.get("decision_level", limit)
        parts.append({"parameter": row["parameter"], "fitted": v, "limit": limit,
                      "decision_level": level,
                      "above": level is not None and abs(v - row["off"]) >= abs(
                          level - row["off"]),
                      "data_specimens_needed": row["per_candidate"]["specimens_for"].get(
                          "data_specimens_needed")})
    if not parts:
        return None
    above = any(p["above"] for p in parts)
    p = parts[0]
    need = p["data_specimens_needed"]
    text = (f"{p['parameter']} fitted {p['fitted']:.3g}, "
            + ("told from none nowhere within its range" if p["decision_level"] is None
               else f"told from none beyond {p['decision_level']:.3g}")
            + (f" (detection limit {p['limit']:.3g})" if p["limit"] is not None else "")
            + (f"; about {need} data specimens per test would tell it" if need else ""))
    return {"above": above, "parts": parts, "text": text}


def _gap(res: Residual) -> dict:
    """A residual's gap as the document records it."""
    return {"rms_z": res.rms, "chi2": res.chi2, "points": res.n, "p_value": res.p_value()}


def _names(named: list[dict]) -> str:
    def one(e):
        rivals = e.get("indistinguishable_from")
        return e["name"] + (f" (not told apart from {' or '.join(rivals)} by these data)"
                            if rivals else "")
    return ", ".join(one(e) for e in named)
