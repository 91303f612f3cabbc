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

The limit is linearised from one probe run per side (a saturating effect, such as weaker
bonds that all break anyway, is detectable later than the line says) and the probe's
change includes the DEM's chaotic jitter, so read it as an order of magnitude.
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


def required_noncentrality(points: int, alpha: float, power: float = DETECTION_POWER) -> float:
    """λ such that a χ² of ``points`` degrees of freedom with non-centrality λ exceeds the
    central χ²'s ``1 − alpha`` quantile with probability ``power``."""
    from scipy.optimize import brentq
    from scipy.stats import chi2, ncx2

    if points < 1:
        raise ValueError(f"points = {points}: need at least one compared point")
    crit = chi2.isf(alpha, points)
    f = lambda lam: float(ncx2.sf(crit, points, lam)) - power  # noqa: E731
    hi = 1.0
    while f(hi) < 0:
        hi *= 2.0
    return float(brentq(f, 1e-9, hi, xtol=1e-6))


def detection_limits(runner, cands, current: dict, sim_now: dict, noise, points: int,
                     alpha: float, power: float = DETECTION_POWER,
                     residual: np.ndarray | None = None) -> list[dict]:
    """One row per candidate parameter and probe side: the parameter value at which the
    effect alone would most likely (``power``) have made the disagreement significant,
    or ``None`` where even the end of its range would not. With ``residual`` (measured −
    model on the concatenated grid), also where the data lean along that side's
    signature (``lean``, see :func:`lean_along`)."""
    from .noise import apparent_effect, finite_mask, noise_sd_of_effect

    lam = required_noncentrality(points, alpha, power)
    probes = [(cand, j, u) for cand in cands for j, u in probe_points(cand)]
    outs = runner.outputs([_with(current, c, u) for c, _, u in probes])
    sim_all = noise.concat(sim_now)
    rows = []
    for (cand, j, u), out in zip(probes, outs):
        v = noise.concat(out)
        ok = finite_mask(v, sim_all)
        s = noise.whiten(v - sim_all, ok)
        size = float(math.sqrt(float(s @ s)))
        u0 = cand.off_unit()
        step = float(u[j] - u0[j])
        reach = ((1.0 - u0[j]) if step > 0 else u0[j]) / abs(step)
        a = math.sqrt(lam) / size if size > 0 else math.inf
        name = cand.dims[j].name
        row = {"effect": cand.effect, "parameter": name,
               "off": cand.values(u0)[name], "probe": cand.values(u)[name],
               "probe_shift_rms_z": size / math.sqrt(max(1, int(ok.sum()))),
               "probe_noncentrality": size * size, "required_noncentrality": lam}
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
        if residual is not None and fake is not None:
            change = np.where(ok, v - sim_all, np.nan)
            row["lean"] = lean_along(noise, residual, change, fake,
                                     noise_sd_of_effect(noise, change))
            la = row["lean"]["amplitude"]
            if la > 0:  # along this side; a negative lean belongs to the other side
                ul = u0.copy()
                ul[j] = u0[j] + min(la, reach) * step
                row["lean"]["value"] = cand.values(np.clip(ul, 0.0, 1.0))[name]
        rows.append(row)
    return rows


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
    if row["detectable_from"] is None:
        return (f"{head}: not within its range (the probe at {row['probe']:.3g} moves the "
                f"curves by {row['probe_shift_rms_z']:.2f} noise SD){fake}")
    return f"{head}: from about {row['detectable_from']:.3g}{fake}"
