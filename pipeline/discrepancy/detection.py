"""What a diagnosis that found nothing could not have seen: each candidate's detection
limit.

"Within the noise" is not "no effect": an effect smaller than the noise (for a lab model,
mostly one specimen's difference from another) leaves the measurement unchanged within
its scatter. For each candidate the workflow already knows its signature, the model's
change at a probe value (:func:`probe_points`). In whitened coordinates an
effect of ``a`` probe steps adds a non-central part ``λ = a²·|s|²`` to χ², so the
disagreement would have been significant (χ² above its ``1 − α`` quantile for ``N``
points) with probability ``power`` once ``λ`` reaches the non-centrality
:func:`required_noncentrality` gives. That ``a``, mapped back onto the parameter, is the
detection limit: effects nearer "off" than it most likely pass as noise.

Where the model's scatter specimens were run, each row also says how large an effect of
that shape a change of specimen alone fakes (:func:`.noise.apparent_effect`, measured on
the specimens, 1 SD): the covariance is right in total but too confident along smooth
shapes, so that figure is the honest floor for a single measured specimen.

Two levels, as Currie (1968) defines them for a measurement: the *decision level* (L_C),
beyond which a fitted effect is told from none (its own test's critical value), and the
*detection limit* (L_D), the true effect whose fit passes L_C with the detection power
(0.9). An effect is named once its fit passes L_C, so that one at L_D is named nine times
in ten; gating at L_D itself would name it half the time. Both levels are computed in the
units of an estimated noise level, and a limit is as uncertain as its level: the power is
averaged over that level's sampling scatter (its degrees of freedom: the replicates' and
the model seeds', or a single curve's second differences), so the rate holds over data
sets, not only for one whose level happens to be right.

The limit is linearised from one probe run per side, and the probe's change is cleaned
of the model's chaotic divergence (:func:`chaos_effects`). A response that bends (a
saturating effect, such as weaker bonds that all break anyway, or one that grows faster
than its amplitude) is detectable later or earlier than the line says: where runs are
cheap (a lab model), :func:`follow_curvature` runs the model at the linear limit and
moves the limit to where the measured response reaches what the line promised.
"""
from __future__ import annotations

import math

import numpy as np

from ..effects import merge

PROBE_STEP = 0.5  # probe distance from "off" in the parameter's unit range


def _with(current: dict, cand, u) -> dict:
    return merge(current, {cand.effect: cand.values(u)})


def probe_points(cand) -> list[tuple[int, np.ndarray]]:
    """(parameter index, unit point) of each probe of a candidate's signature."""
    u0, out = cand.off_unit(), []
    for j in range(cand.k):
        # an "off" value inside the range is probed on both sides: the response need
        # not be symmetric (weaker shear bonds break early; stronger ones hardly
        # matter), so one side's signature says little about the other
        for side in (+1.0, -1.0):
            room = 1.0 - u0[j] if side > 0 else u0[j]
            if room < 0.05:
                continue
            u = u0.copy()
            u[j] = u0[j] + side * min(PROBE_STEP, room)
            out.append((j, u))
    return out



#: the chance that an effect at the detection limit makes the disagreement significant
DETECTION_POWER = 0.9


#: quantile points of the noise level's sampling distribution the power is averaged over
LEVEL_QUANTILES = 64


def level_draws(level_dof: float) -> np.ndarray:
    """σ̂²/σ² at evenly spaced quantiles of its distribution, χ²(ν)/ν (1 where the level
    is known)."""
    from scipy.stats import chi2

    if math.isinf(level_dof):
        return np.ones(1)
    q = (np.arange(LEVEL_QUANTILES) + 0.5) / LEVEL_QUANTILES
    return chi2.ppf(q, level_dof) / level_dof


def required_noncentrality(points: int, alpha: float, power: float = DETECTION_POWER,
                           dof: float = math.inf, level_dof: float | None = None) -> float:
    """λ such that a χ² of ``points`` degrees of freedom with non-centrality λ exceeds the
    central χ²'s ``1 − alpha`` quantile with probability ``power``; with ``dof`` finite
    (a noise level estimated from replicates), the same for χ²/N against F(N, dof).

    ``level_dof`` (default ``dof``): the degrees of freedom of the estimated level that λ
    itself is measured in. A limit computed with a level X = σ̂²/σ² off has the true
    non-centrality λ·X, and the test's statistic is the true one / X: the power is
    averaged over X ~ χ²(ν)/ν, so that an effect at the limit is told from none with
    ``power`` over data sets, not only when their level estimate happens to be right."""
    from scipy.optimize import brentq
    from scipy.stats import chi2, f as f_dist, ncx2

    if points < 1:
        raise ValueError(f"points = {points}: need at least one compared point")
    level_dof = dof if level_dof is None else level_dof
    # the critical χ² (in the estimated level's units)
    crit = (chi2.isf(alpha, points) if math.isinf(dof)
            else points * f_dist.isf(alpha, points, dof))
    if math.isinf(level_dof):
        f = lambda lam: float(ncx2.sf(crit, points, lam)) - power  # noqa: E731
    else:
        x = level_draws(level_dof)
        f = lambda lam: float(np.mean(ncx2.sf(crit * x, points, lam * x))) - power  # noqa: E731
    hi = 1.0
    while f(hi) < 0:
        hi *= 2.0
    return float(brentq(f, 1e-9, hi, xtol=1e-6))


def detection_limits(runner, cands, current: dict, sim_now: dict, noise, points: int,
                     alpha: float, power: float = DETECTION_POWER,
                     residual: np.ndarray | None = None, scatter=None,
                     curvature: bool = False) -> list[dict]:
    """One row per candidate parameter and probe side: the parameter value at which the
    effect alone would most likely (``power``) have made the disagreement significant,
    or ``None`` where even the end of its range would not. With ``residual`` (measured −
    model on the concatenated grid), also where the data lean along that side's
    signature (``lean``, see :func:`lean_along`).

    ``scatter`` (a runner of the model's scatter specimens, :func:`.workflow.scatter_runner`):
    each probe is run on those specimens too, and its signature is the mean change over
    them and the model's own: an effect lifts one packing more than another, and measured
    specimens are not the model's (in medium sand at 150 discs the model's specimen
    changed with rolling resistance by 1.6× the eight scatter specimens' mean, in χ²), so
    one specimen's change makes a limit that is too optimistic about the others.

    ``curvature``: follow a bending response with up to :data:`CURVATURE_PROBES` more runs
    per row (:func:`follow_curvature`); the linear values stay in ``linear``."""
    from .noise import apparent_effect, finite_mask, noise_sd_of_effect, rows_on_grid

    dof = getattr(noise, "dof", math.inf)
    level_dof = getattr(noise, "level_dof", dof)
    lam = required_noncentrality(points, alpha, power, dof, level_dof)
    counts = data_counts(runner)
    probes = [(cand, j, u) for cand in cands for j, u in probe_points(cand)]
    outs = runner.outputs([_with(current, c, u) for c, _, u in probes] + [chaos_effects(current)])
    chaos_out = outs.pop()
    sim_all = noise.concat(sim_now)
    vc = noise.concat(chaos_out) - sim_all
    okc = finite_mask(vc)
    chaos = noise.whiten(vc, okc) if okc.any() else np.zeros(0)
    chaos_lam = float(chaos @ chaos)
    # the mean change over every specimen: the model's own (a mean of M seeds) and the
    # scatter specimens', weighted by their counts; each one's divergence averages down
    # with them, so the divergence share taken off is the model's / (M + K)
    own = len(getattr(getattr(runner, "model", None), "seeds", (0,)))
    changes, weight, base = None, 1.0, None
    if scatter is not None:
        sets = scatter.outputs([current] + [_with(current, c, u) for c, _, u in probes])
        base = rows_on_grid(noise, sets[0])
        changes = [rows_on_grid(noise, on) - base for on in sets[1:]]
        weight = own / (own + base.shape[0])
        chaos_lam *= weight
    rows = []
    for k, ((cand, j, u), out) in enumerate(zip(probes, outs)):
        v = noise.concat(out)
        if changes is not None:
            mean = weight * (v - sim_all) + (1.0 - weight) * np.nanmean(changes[k], axis=0)
            v = sim_all + mean
        ok = finite_mask(v, sim_all)
        s = noise.whiten(v - sim_all, ok)
        # the probe's change holds the model's chaotic divergence as well as the effect
        # (a run that differs in anything diverges): its expected share, measured on a run
        # that differs by nothing but 1 ppm of loading rate, is not signal
        probe_lam = float(s @ s)
        effect_lam = max(0.0, probe_lam - chaos_lam)
        size = float(math.sqrt(effect_lam))
        u0 = cand.off_unit()
        step = float(u[j] - u0[j])
        reach = ((1.0 - u0[j]) if step > 0 else u0[j]) / abs(step)
        a = math.sqrt(lam) / size if size > 0 else math.inf
        name = cand.dims[j].name
        row = {"effect": cand.effect, "parameter": name,
               "off": cand.values(u0)[name], "probe": cand.values(u)[name],
               "probe_shift_rms_z": math.sqrt(probe_lam / max(1, int(ok.sum()))),
               "chaos_noncentrality": chaos_lam, "probe_noncentrality_raw": probe_lam,
               "probe_noncentrality": size * size, "required_noncentrality": lam,
               "probe_specimens": own + (0 if changes is None else changes[k].shape[0])}
        if a <= reach:
            ua = u0.copy()
            ua[j] = u0[j] + a * step
            row["detectable_from"] = cand.values(np.clip(ua, 0.0, 1.0))[name]
        else:
            row["detectable_from"] = None
        fake = apparent_effect(noise, np.where(ok, v - sim_all, np.nan))
        if fake is not None:
            # the size a change of specimen alone gives this shape (1 SD), measured
            uf = u0.copy()
            uf[j] = u0[j] + min(fake, reach) * step
            row["specimen_fakes"] = cand.values(np.clip(uf, 0.0, 1.0))[name]
        change = np.where(ok, v - sim_all, np.nan)
        per_point = noise_sd_of_effect(noise, change)
        if residual is not None and fake is not None:
            row["lean"] = lean_along(noise, residual, change, fake, per_point)
            la = row["lean"]["amplitude"]
            if la > 0:  # along this side; a negative lean belongs to the other side
                ul = u0.copy()
                ul[j] = u0[j] + min(la, reach) * step
                row["lean"]["value"] = cand.values(np.clip(ul, 0.0, 1.0))[name]
        one = per_candidate_limit(fake or 0.0, per_point, alpha / max(1, len(probes)), power,
                                  dof, level_dof)
        # a fit along a probe change diluted by divergence finds kappa of a true effect
        kappa = effect_lam / probe_lam if probe_lam > 0 else 0.0
        one["amplitude"] = one["amplitude"] / kappa if kappa > 0 else math.inf
        one["decision_amplitude"] = (one["decision_amplitude"] / kappa if kappa > 0
                                     else math.inf)
        one["signal_share_of_probe"] = kappa
        one["detectable_from"] = one["decision_from"] = None
        if one["amplitude"] <= reach:
            ua = u0.copy()
            ua[j] = u0[j] + one["amplitude"] * step
            one["detectable_from"] = cand.values(np.clip(ua, 0.0, 1.0))[name]
        if one["decision_amplitude"] <= reach:
            ud = u0.copy()
            ud[j] = u0[j] + one["decision_amplitude"] * step
            one["decision_from"] = cand.values(np.clip(ud, 0.0, 1.0))[name]
        one["specimens_for"] = specimens_needed(
            fake or 0.0, per_point, noise, counts, alpha / max(1, len(probes)), power,
            min(reach, max(row.get("lean", {}).get("amplitude", 0.0), 0.0)) or None,
            signal_share=kappa)
        by = one["specimens_for"]["limit_amplitude_by_data_specimens"]
        one["specimens_for"]["limit_by_data_specimens"] = {
            k: (cand.values(np.clip(np.where(np.arange(u0.size) == j, u0[j] + amp * step, u0),
                                    0.0, 1.0))[name] if amp <= reach else None)
            for k, amp in by.items()}
        row["per_candidate"] = one
        # the limit is the larger of the two: an effect is told from none when the
        # omnibus test would flag the disagreement AND its own amplitude stands out of
        # what a change of specimen fakes (both reported)
        amps = {"omnibus": a if a <= reach else math.inf,
                "per candidate": one["amplitude"] if one["amplitude"] <= reach else math.inf}
        row["limit_from"] = max(amps, key=amps.get)
        best = amps[row["limit_from"]]
        row["limit"] = None if math.isinf(best) else (
            row["detectable_from"] if row["limit_from"] == "omnibus"
            else one["detectable_from"])
        row["limit_amplitude"] = None if math.isinf(best) else best
        # Currie's two levels: a fit is told from none once it passes the decision level
        # (its own test's critical value; the omnibus test is passed already where a
        # round fits at all); the limit is the effect that passes it with ``power``
        row["decision_level"] = one["decision_from"]
        model = getattr(runner, "model", None)
        if model is not None:
            row["in_lab_terms" if model.kind == "lab" else "in_kN"] = (
                effect_terms(runner, out, sim_now, best) if not math.isinf(best) else None)
        row["counts"] = counts
        if curvature and row["limit_amplitude"] is not None:
            # the bend of the signature the limit came from: the mean over every specimen
            # where the scatter specimens ran (the model's own may bend otherwise)
            follow_curvature(runner, cand, j, u, current, noise, sim_all, v_probe=v, row=row,
                             reach=reach, chaos=chaos_lam,
                             scatter=(scatter, base, weight) if changes is not None else None)
        rows.append(row)
    return rows


#: the most runs per candidate side that follow a bending response
CURVATURE_PROBES = 2
#: a run whose response is this close (relative) to the line's promise ends the search
CURVATURE_TOLERANCE = 0.1


def follow_curvature(runner, cand, j: int, u: np.ndarray, current: dict, noise,
                     sim_all: np.ndarray, v_probe: np.ndarray, row: dict, reach: float,
                     chaos: float = 0.0, scatter=None) -> None:
    """Move ``row``'s limit (and decision level) from the line through its probe to where
    the model's response reaches the same signal.

    The response R(x) at x probe steps is the size of the model's whitened change, its
    divergence taken off (below); R(1) is the probe's (``v_probe``: its outputs as the
    limit used them). The size, not the part along the probe's change: the omnibus test
    sees the whole change, and the candidate's own test fits the candidate itself, whose
    shape changes with it (a strength factor of 2.6 changes other parts of the curves than
    one of 4.5; ``along_probe_ratio`` records the projection).

    The linear limit at amplitude a assumes R(a) = a·R(1). A run at a measures R(a);
    between measured points R is taken as a power law (exact for R ∝ xⁿ; a line through
    the origin has n = 1), and the amplitude where it reaches a·R(1) is run next, until a
    run lands within :data:`CURVATURE_TOLERANCE` of it or :data:`CURVATURE_PROBES` runs
    are spent. The decision level and the limits by data-specimen count move along the
    same curve.

    ``scatter`` (runner, baseline rows, weight of the model's own): each run is made on
    the scatter specimens too, and its change is the same weighted mean over every
    specimen as the probe's (in medium sand at 150 discs the model's own specimen bent by
    1.09–1.17). ``chaos``: the non-centrality of the divergence in that change
    (:func:`chaos_effects`; its share in a mean). Every run diverges anew, so each size is
    its effect part, √(|w|² − chaos)."""
    from .noise import finite_mask, rows_on_grid

    u0 = cand.off_unit()
    step = float(u[j] - u0[j])
    ok = finite_mask(v_probe, sim_all)
    w1 = noise.whiten(v_probe - sim_all, ok)
    norm1 = float(np.linalg.norm(w1))
    a = float(row["limit_amplitude"])
    r1 = math.sqrt(max(0.0, norm1 * norm1 - chaos))
    if r1 <= 0 or not math.isfinite(a):
        return
    points = [(1.0, r1)]
    target = a * r1
    runs = []
    x = a
    for _ in range(CURVATURE_PROBES):
        if x > reach or abs(x - 1.0) < 1e-9 or any(abs(x - p) < 1e-9 for p, _ in points):
            break
        ux = u0.copy()
        ux[j] = u0[j] + x * step
        effects = _with(current, cand, ux)
        vx = noise.concat(runner.outputs([effects])[0])
        if scatter is not None:
            spec, base, weight = scatter
            others = rows_on_grid(noise, spec.outputs([effects])[0]) - base
            vx = sim_all + weight * (vx - sim_all) + (1.0 - weight) * np.nanmean(others, axis=0)
        okx = finite_mask(vx, sim_all) & ok
        rx, projected = 0.0, 0.0
        if okx.any():
            wx, w1x = noise.whiten(vx - sim_all, okx), noise.whiten(v_probe - sim_all, okx)
            n1 = float(np.linalg.norm(w1x))
            # on the same points as the probe (a point lost to NaN would read as a bend)
            scale = norm1 / n1 if n1 > 0 else 0.0
            rx = math.sqrt(max(0.0, float(wx @ wx) * scale ** 2 - chaos))
            projected = float(wx @ w1x) / n1 * scale if n1 > 0 else 0.0
        runs.append({"value": cand.values(np.clip(ux, 0.0, 1.0))[cand.dims[j].name],
                     "amplitude": x, "response_ratio": rx / (x * r1),
                     "along_probe_ratio": projected / (x * r1)})
        if rx <= 0:
            break  # the run's change is lost in the divergence: keep the line
        points.append((x, rx))
        if abs(rx - target) <= CURVATURE_TOLERANCE * target:
            break
        x = power_law_inverse(points, target)
    if not runs or len(points) < 2:
        return

    def along(amp):
        """The amplitude on the curve where the response is ``amp``·R(1); None beyond
        the range."""
        if amp is None or not math.isfinite(amp):
            return None
        xa = power_law_inverse(points, amp * r1)
        return xa if xa <= reach else None

    name = cand.dims[j].name

    def value(xa):
        if xa is None:
            return None
        ua = u0.copy()
        ua[j] = u0[j] + xa * step
        return cand.values(np.clip(ua, 0.0, 1.0))[name]

    one = row["per_candidate"]
    row["linear"] = {"limit": row["limit"], "limit_amplitude": a,
                     "decision_level": row["decision_level"]}
    new = along(a)
    row["limit_amplitude"] = new
    row["limit"] = value(new)
    row["decision_level"] = value(along(one.get("decision_amplitude")))
    by = one["specimens_for"]["limit_amplitude_by_data_specimens"]
    one["specimens_for"]["limit_by_data_specimens"] = {
        k: value(along(amp)) for k, amp in by.items()}
    row["curvature"] = {"runs": runs, "what": "runs at the linear limit and on along the "
                        "measured response (a power law between measured points): the "
                        "limit is where the model's response reaches what the line "
                        "through the probe promised"}


def power_law_inverse(points: list[tuple[float, float]], target: float) -> float:
    """The x where a response through ``points`` ((x, R) with R > 0) reaches ``target``:
    a power law between the neighbouring points that bracket it, and beyond the measured
    span a line through the origin and the nearest end (an exponent read from two points
    that lie close together is mostly noise, and would be extrapolated far). A segment
    that does not rise is read the same way, from the point nearest the target."""
    pts = sorted(points)
    for (xa, ra), (xb, rb) in zip(pts[:-1], pts[1:]):
        if ra <= target <= rb and rb > ra and xb > xa:
            n = math.log(rb / ra) / math.log(xb / xa)
            return xa * (target / ra) ** (1.0 / n)
    if target < pts[0][1]:
        x1, r1 = pts[0]
    elif target > pts[-1][1]:
        x1, r1 = pts[-1]
    else:  # within the span but on no rising segment: noise
        x1, r1 = min(pts, key=lambda p: abs(math.log(p[1] / target)))
    return x1 * target / r1


#: the relative change of loading rate whose run measures the model's chaotic divergence
CHAOS_RATE = 1e-6


def chaos_effects(current: dict) -> dict:
    """``current`` with its loading rate changed by :data:`CHAOS_RATE`: a run that differs
    by nothing physical, whose difference from ``current``'s is the divergence alone."""
    factor = float((current.get("loading_rate") or {}).get("factor", 1.0))
    return merge(current, {"loading_rate": {"factor": factor * (1.0 + CHAOS_RATE)}})


def data_counts(runner) -> dict:
    """The counts a limit depends on: data specimens per measured unit (lab: per test;
    pile: the piles) and the model's seeds."""
    measured = getattr(runner, "measured", None)
    reps = [c.replicates for c in measured.channels] if measured is not None else [1]
    model = getattr(runner, "model", None)
    return {"data_specimens": sorted(set(reps)),
            "data_specimens_mean": len(reps) / sum(1.0 / r for r in reps),
            "model_seeds": len(getattr(model, "seeds", (0,))),
            "model_scatter_seeds": len(getattr(model, "scatter_seeds", ()) or ())}


def per_candidate_limit(specimen_sd: float, per_point_sd: float, alpha: float,
                        power: float = DETECTION_POWER, dof: float = math.inf,
                        level_dof: float | None = None) -> dict:
    """The test per candidate: the whitened one-parameter fit of the candidate's signature
    to the residual (:func:`lean_along`) has an amplitude whose SD is a change of specimen
    (measured on the model's scatter specimens) and the per-point noise together; it is
    significant one-sided at ``alpha`` (already divided among the candidates' sides) and
    reaches that with probability ``power`` at crit + z_power SDs. The critical value is a
    t quantile where the test allows for a level estimated with ``dof``; z_power is one
    of t(``level_dof``) (default ``dof``) wherever the SD's level was estimated: a fit at
    a + e·SD_true passes crit·SD_est with probability Φ((a − crit)·√X), X = SD_est²/SD²,
    which over X ~ χ²(ν)/ν is t(ν)'s. In probe units (1 = the probe's change)."""
    from scipy import stats

    sd = math.hypot(specimen_sd, per_point_sd)
    level_dof = dof if level_dof is None else level_dof
    dist = stats.norm if math.isinf(dof) else stats.t(dof)
    spread = stats.norm if math.isinf(level_dof) else stats.t(level_dof)
    crit, z_power = float(dist.isf(alpha)), float(spread.ppf(power))
    return {"amplitude": (crit + z_power) * sd if sd > 0 else math.inf, "amplitude_sd": sd,
            "critical_sd": crit,
            "decision_amplitude": crit * sd if sd > 0 else math.inf,
            "what": "one-sided test of the candidate's own fitted "
            "amplitude (Bonferroni over every candidate's probe sides), power "
            f"{power:g}; a fit beyond the decision amplitude is told from none"}


def specimens_needed(specimen_sd: float, per_point_sd: float, noise, counts: dict,
                     alpha: float, power: float, target: float | None,
                     most: int = 200, signal_share: float = 1.0) -> dict:
    """How the per-candidate limit falls with more data specimens R′ per test: the specimen
    part of the amplitude's variance scales as 1/M + ρ/R′ (over today's 1/M + ρ/R), the
    per-point part as R/R′ (a first-order rule: the model's jitter is counted with it).
    ``target``: the amplitude the data lean to (probe units); the smallest R′ above today's
    R at which the limit reaches it (None: not within ``most``, no lean, or reached already:
    then the other test's limit, not the count, holds it). ``signal_share``: the effect's
    share of the probe's change (the rest is the model's divergence)."""
    r, m = counts["data_specimens_mean"], counts["model_seeds"]
    rho = float((getattr(noise, "replicates", {}).get("replicates") or {}).get("ratio", 1.0))
    now = 1.0 / max(1, m) + rho / r

    def limit(r_new: float) -> float:
        share = (1.0 / max(1, m) + rho / r_new) / now
        sd = math.sqrt(specimen_sd ** 2 * share + per_point_sd ** 2 * r / r_new)
        if signal_share <= 0:
            return math.inf
        dof = getattr(noise, "dof", math.inf)
        return per_candidate_limit(sd, 0.0, alpha, power, dof,
                                   getattr(noise, "level_dof", dof))[
            "amplitude"] / signal_share

    table = {str(k): limit(k) for k in (1, 3, 6, 12)}
    need = None
    # more specimens than these data have (fewer would not help); none where these data
    # reach the lean already
    if target and limit(r) > target:
        need = next((k for k in range(int(math.floor(r)) + 1, most + 1)
                     if limit(k) <= target), None)
    return {"limit_amplitude_by_data_specimens": table, "target_amplitude": target,
            "data_specimens_needed": need,
            "floor_with_these_model_seeds": limit(1e12)}


def effect_terms(runner, out: dict, sim_off: dict, amplitude: float) -> dict | None:
    """The effect at ``amplitude`` probe steps in the terms its reader knows, linearised
    from the probe's change: for a lab model Δc (kPa), Δφ (°) and ΔEs (MPa) from the model
    curves' biaxial peaks (on the measured strains) and oedometer; for a pile the largest
    change of resistance (kN) and its depth."""
    channels = runner.measured.channels
    if getattr(runner.model, "kind", "") == "pile":
        c = channels[0]
        change = amplitude * (np.asarray(out[c.name]) - np.asarray(sim_off[c.name]))
        if not np.isfinite(change).any():
            return None
        k = int(np.nanargmax(np.abs(change)))
        return {"largest_change_kN": float(change[k]), "at_depth_m": float(c.x[k])}
    on, off = lab_macro(channels, out), lab_macro(channels, sim_off)
    return {f"delta_{k}": amplitude * (on[k] - off[k]) for k in on
            if on.get(k) is not None and off.get(k) is not None}


def lab_macro(channels, curves: dict) -> dict:
    """c (kPa), φ (°) and Es(1-2) (MPa) of model curves on the measured grid: the biaxial
    peaks of q (the grid's largest) at each measured σ3, and the oedometer strains."""
    from jackdem.calib.macro import mohr_coulomb, oedometer_modulus

    s3, s1 = [], []
    for c in channels:
        if c.test == "biaxial" and c.quantity == "q_kPa":
            q = np.asarray(curves[c.name], float)
            if np.isfinite(q).any():
                s3.append(float(c.sigma3_kPa))
                s1.append(float(c.sigma3_kPa) + float(np.nanmax(q)))
    out = {"c_kPa": None, "phi_deg": None, "es_MPa": None}
    try:
        fit = mohr_coulomb(s3, s1)
        out.update(c_kPa=fit.c_kPa, phi_deg=fit.phi_deg)
    except ValueError:
        pass
    oed = next((c for c in channels if c.test == "oedometer"), None)
    if oed is not None:
        try:
            out["es_MPa"] = float(oedometer_modulus(oed.x, np.asarray(curves[oed.name])))
        except ValueError:
            pass
    return out


def lean_along(noise, residual: np.ndarray, change: np.ndarray, specimen_sd: float,
               per_point_sd: float) -> dict:
    """The whitened least-squares amplitude of one signature ``change`` in ``residual``
    (1 = the whole probe change), its Δχ² (one parameter), and its z against the
    measured spread of that amplitude (a change of specimen and the per-point noise).

    A one-parameter fit sees a shift the omnibus χ² over every point dilutes: a
    diagnosis "within the noise" may still lean clearly toward one effect. Reported, not
    acted on (the verdict is the omnibus test's)."""
    from .noise import finite_mask

    ok = finite_mask(residual, change)
    w, z = noise.whiten(change, ok), noise.whiten(residual, ok)
    ww = float(w @ w)
    if ww <= 0:
        return {"amplitude": 0.0, "delta_chi2": 0.0, "z": 0.0}
    amp = float(w @ z) / ww
    sd = math.hypot(specimen_sd, per_point_sd)
    return {"amplitude": amp, "delta_chi2": float(w @ z) ** 2 / ww,
            "z": amp / sd if sd > 0 else math.inf}


def describe_limit(row: dict) -> str:
    """One line for a person: "rolling_resistance rr_fric (above 0): from about 0.08"."""
    side = "above" if row["probe"] > row["off"] else "below"
    head = f"{row['effect']} {row['parameter']} ({side} {row['off']:g})"
    fake = (f"; a change of specimen alone gives it about {row['specimen_fakes']:.3g} "
            "(1 SD)" if row.get("specimen_fakes") is not None else "")
    lean = row.get("lean") or {}
    if lean.get("value") is not None and lean["z"] >= 2.0:
        fake += (f"; the data lean toward {lean['value']:.3g} (z {lean['z']:.1f} against "
                 f"specimen and noise, Δχ² {lean['delta_chi2']:.1f})")
    fake += _terms_text(row)
    if "limit" in row:  # the limit of both tests (issue 45)
        counts = row.get("counts") or {}
        count = (f" ({'/'.join(str(n) for n in counts.get('data_specimens', []))} data "
                 f"specimen(s) per test, {counts.get('model_seeds', 1)} model seed(s))"
                 if counts else "")
        need = ((row.get("per_candidate") or {}).get("specimens_for") or {}).get(
            "data_specimens_needed")
        lean = row.get("lean") or {}
        if need and lean.get("value") is not None:
            fake += (f"; the data's lean to {lean['value']:.3g} would be told from none with "
                     f"about {need} data specimens per test")
        if row["limit"] is None:
            more = ((row.get("per_candidate") or {}).get("specimens_for") or {}).get(
                "limit_by_data_specimens") or {}
            reach = [(int(k), v) for k, v in more.items() if v is not None]
            if reach:
                k, v = min(reach)
                fake += (f"; with {k} data specimens per test its own test would tell it "
                         f"from about {v:.3g}")
            return (f"{head}: none within its range with these data{count} (the probe at "
                    f"{row['probe']:.3g} moves the curves by {row['probe_shift_rms_z']:.2f} "
                    f"noise SD){fake}")
        level = row.get("decision_level")
        told = f"; a fit beyond {level:.3g} is told from none" if level is not None else ""
        linear = (row.get("linear") or {}).get("limit")
        if linear is not None and abs(linear - row["limit"]) > 0.05 * abs(linear - row["off"]):
            runs = len((row.get("curvature") or {}).get("runs", []))
            told += (f" (the line through the probe said {linear:.3g}; {runs} run(s) along "
                     "the response moved it)")
        return (f"{head}: from about {row['limit']:.3g}{count}, by the "
                f"{row['limit_from']} test{told}{fake}")
    if row["detectable_from"] is None:
        return (f"{head}: not within its range (the probe at {row['probe']:.3g} moves the "
                f"curves by {row['probe_shift_rms_z']:.2f} noise SD){fake}")
    return f"{head}: from about {row['detectable_from']:.3g}{fake}"


def _terms_text(row: dict) -> str:
    """The limit in a lab's or a site's terms, when known."""
    lab, pile = row.get("in_lab_terms"), row.get("in_kN")
    if lab:
        names = {"delta_c_kPa": ("Δc", "kPa"), "delta_phi_deg": ("Δφ", "°"),
                 "delta_es_MPa": ("ΔEs", "MPa")}
        parts = [f"{names[k][0]} {v:+.2g} {names[k][1]}" for k, v in lab.items()
                 if k in names and v is not None and math.isfinite(v)]
        return f" ({', '.join(parts)} at the limit)" if parts else ""
    if pile:
        return (f" ({pile['largest_change_kN']:+.3g} kN at {pile['at_depth_m']:.1f} m at the "
                "limit)")
    return ""
