"""The field gap, part by part (issue 24 part 5): which share of a pile diagnosis's gap
each kind of missing physics explains, with its parameter and whether it sits at a bound.

Every pile effect of the registry belongs to one part (:attr:`Effect.part`): the 2D
geometry, the soil and its interface with the pile, the construction, or the site
profile. A part's share is that
of its best candidate *alone* (the fraction of the χ² beyond the noise it closes, by its
check run where one was made, else by the linear estimate from its probe), so the shares
of two parts do not add up: each says how far that part by itself gets. The record is the
fifth part. It has no effect to fit; its share is the part of the χ² that the segment
holding condition a's 2 m peak carries (:func:`segment_shares`). The site is the
sixth: the model's own site-to-site scatter (``--scatter-seeds``), whose share is the part
of the χ² with the diagonal noise alone that it takes out when it joins the noise.
"""
from __future__ import annotations

import math

from ..effects import EFFECTS, PARTS


def _excess(result: dict) -> float:
    """χ² beyond the noise before any effect: χ² − N (the workflow's own definition)."""
    before = result["gap_before"]
    return max(before["chi2"] - before["points"], 1e-9)


def _candidate_row(row: dict, named: dict | None, chi2_fitted: float | None,
                   excess: float, chi2_before: float) -> dict:
    """One candidate's share; a named effect's comes from its final fit (the χ² after
    the round that added it)."""
    if named is not None:
        widened = named.get("widened") or {}
        chi2_after = chi2_fitted if chi2_fitted is not None else row.get("chi2_best")
        closes = (chi2_before - chi2_after) / excess if chi2_after is not None else None
        return {"name": row["name"], "parameters": named["parameters"],
                "closes_excess": closes, "at_bound": list(named.get("at_bound") or []),
                "delta_bic": named.get("delta_bic"), "how": "named and fitted"
                + ("; range widened once to its physical limit" if widened else ""),
                "widened_from": (widened.get("first_fit") or {}).get("parameters")}
    return {"name": row["name"], "parameters": row.get("parameters") or {},
            "closes_excess": row.get("closes_excess"),
            "at_bound": list(row.get("at_bound") or []), "delta_bic": row.get("delta_bic"),
            "how": "check run" if row.get("checked") else "linear estimate from its probe",
            "widened_from": None}


def gap_by_part(result: dict) -> list[dict] | None:
    """Per part, its candidates (best first) and the best one's share of the excess χ²;
    None for a diagnosis that is not of the pile model."""
    if result.get("model") != "pile" or not result.get("gap_before"):
        return None
    excess = _excess(result)
    chi2_before = result["gap_before"]["chi2"]
    named = {e["name"]: e for e in result.get("named_effects") or []}
    ruled_out, fitted_chi2 = {}, {}
    for r in result.get("rounds") or []:
        ruled_out.update(r.get("not_applicable") or {})
        decision = r.get("decision") or ""
        if decision.startswith("add ") and r.get("chi2_after") is not None:
            fitted_chi2.setdefault(decision[4:], r["chi2_after"])
    ranking = result.get("ranking") or (result.get("rounds") or [{}])[0].get("ranking") or []
    rows = {}
    for row in ranking:
        effect = EFFECTS.get(row["name"])
        if effect is None:
            continue
        rows.setdefault(effect.part, []).append(
            _candidate_row(row, named.get(row["name"]), fitted_chi2.get(row["name"]),
                           excess, chi2_before))
    parts = []
    for part, label in PARTS.items():
        candidates = sorted(rows.get(part, []), key=lambda c: -(c["closes_excess"] or 0.0))
        not_run = {n: why for n, why in ruled_out.items()
                   if n in EFFECTS and EFFECTS[n].part == part}
        parts.append({"part": part, "label": label, "candidates": candidates,
                      "best": candidates[0] if candidates else None,
                      "closes_excess": max(0.0, candidates[0]["closes_excess"] or 0.0)
                      if candidates else None, "ruled_out": not_run})
    parts.append(site_part(result))
    peak = segment_shares(result)["without_peak"]
    parts.append({"part": "record", "label": "the record itself", "candidates": [],
                  "best": None, "ruled_out": {},
                  "closes_excess": None,
                  "chi2_share": peak["share"] if peak else None,
                  "segments": peak["segments"] if peak else [],
                  "rms_z_without": peak["rms_z"] if peak else None})
    return parts


def site_part(result: dict) -> dict:
    """The model's own site scatter: the share of the diagonal-noise χ² it takes out of the
    gap once in the noise (None: the diagnosis was made without it)."""
    scatter = (result.get("noise_model") or {}).get("specimen_scatter")
    diagonal = result.get("gap_before_without_scatter")
    share = None
    if scatter and diagonal and diagonal["chi2"] > 0:
        share = max(0.0, 1.0 - result["gap_before"]["chi2"] / diagonal["chi2"])
    return {"part": "site", "label": "the model's own site-to-site scatter",
            "candidates": [], "best": None, "ruled_out": {}, "closes_excess": None,
            "chi2_share": share, "seeds": (scatter or {}).get("seeds") or [],
            "in_noise": bool(scatter), "gap_without": (diagonal or {}).get("rms_z")}


def part_sentence(part: dict, others: bool = False) -> str:
    """One line a reader can take away: the best candidate, its value, its bound (and,
    with ``others``, what the part's other candidates close)."""

    if part["part"] == "record":
        if part.get("chi2_share") is None:
            return "no 2 m peak segment in this condition (the plausibility panel judges the record)"
        return (f"the segment holding the 2 m peak ({'; '.join(part['segments'])}) carries "
                f"{100 * part['chi2_share']:.0f} % of the χ²; without it the gap is "
                f"{part['rms_z_without']:.2f}")
    if part["part"] == "site":
        if not part["in_noise"]:
            return "not in the noise (--scatter-seeds 0)"
        if part["chi2_share"] is None:
            return (f"in the noise ({len(part['seeds'])} site seeds); its share was not "
                    "recorded (a diagnosis made before it was)")
        return (f"{len(part['seeds'])} site seeds of the model's own in the noise take "
                f"{100 * part['chi2_share']:.0f} % of the χ² of the diagonal noise alone "
                f"(gap {part['gap_without']:.2f} without them)")
    best = part["best"]
    if best is None:
        why = "; ".join(f"{n}: {w}" for n, w in part["ruled_out"].items())
        return "no candidate run" + (f" ({why})" if why else "")
    share = max(0.0, best["closes_excess"] or 0.0)
    text = (f"{best['name']} closes {100 * share:.0f} % of the excess χ² at "
            f"{parameter_text(best['parameters'])} ({best['how']})")
    if best["at_bound"]:
        text += ", on its bound: " + "; ".join(best["at_bound"])
    if best.get("widened_from"):
        text += f"; first fit {parameter_text(best['widened_from'])}, on its bound"
    if others and len(part["candidates"]) > 1:
        text += "; also " + others_text(part)
    return text


def others_text(part: dict) -> str:
    """The part's candidates after its best, each with its share: 'a 3 %, b 0 %'."""
    return ", ".join(f"{c['name']} {100 * max(0.0, c['closes_excess'] or 0.0):.0f} %"
                     for c in part["candidates"][1:])


def parameter_text(values: dict) -> str:
    """Effect parameters as one reads them: ``rr_fric = 0.5, factor = 3``."""
    # an optimiser's 1e-16 is zero: printing it as such reads as a finding
    return ", ".join(f"{k} = {0.0 if abs(v) < 1e-9 else v:.3g}" for k, v in values.items())


def _peak_depth(condition) -> float | None:
    """The depth of the peak a condition's record shows: the top of the layer its site
    expects a drop after (Xi'an a: the medium sand at 2 m), None for none."""
    from ..field import site_of
    site = site_of(None)
    if condition not in site.conditions:
        return None
    cond = site.conditions[condition]
    layer = cond.expect.drop_layer
    return None if layer is None else cond.layer_top(layer)


def segment_shares(result: dict) -> dict:
    """How much of the χ² before comes from each segment, and the gap of a condition-a
    pile diagnosis with the segment holding the 2 m peak set aside (reported separately):
    a gap made by one record feature reads differently from one spread over the curve."""
    segs = result.get("segments") or []
    total = sum(s["chi2"] for s in segs) or float("nan")
    rows = [{"label": s["label"], "points": s["points"], "share": s["chi2"] / total,
             "direction": s.get("direction", ""), "significant": s.get("significant")}
            for s in segs]
    condition = (result.get("model_setup") or {}).get("condition")
    peak_depth = _peak_depth(condition) if result.get("model") == "pile" else None
    peak = [s for s in segs if peak_depth is not None
            and s["x_from"] - 1e-9 <= peak_depth <= s["x_to"] + 1e-9]
    without = None
    if peak:
        chi2 = total - sum(s["chi2"] for s in peak)
        points = sum(s["points"] for s in segs) - sum(s["points"] for s in peak)
        without = {"segments": [s["label"] for s in peak],
                   "share": sum(s["chi2"] for s in peak) / total,
                   "rms_z": math.sqrt(chi2 / points) if points else None, "points": points}
    return {"rows": rows, "without_peak": without}
