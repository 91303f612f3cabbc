"""The paper's soil-plug mechanism as checks with measured values (issue 23).

The paper's DEM is about one mechanism (Sec. 4.3.1-4.3.2): the plug grows, stalls where
it arches (the resistance then rises fast), slides again when the tip enters a stiffer
layer (the resistance "plummeted"), and inner friction drives the trend of the total
friction. Each statement becomes a check on one run's curves, with the measured value,
what the paper implies, met / not met, and by how much.

Stages of the plug length L(z) are found from the incremental filling ratio
IFR = dL/dz over windows of ``IFR_WINDOW_M``: a window with IFR ≤ ``STALL_IFR`` stalls, any
other grows; runs of one kind shorter than ``MIN_STAGE_M`` are merged into their
neighbours (a stall must last at least 0.4 m to count, issue 23). Depths are compared
within ``DEPTH_TOLERANCE_M`` (± 0.3 m).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from jackdem.dem.kit.jsonsafe import json_ready

from ..field import site_of

STALL_IFR = 0.3
MIN_STAGE_M = 0.4
IFR_WINDOW_M = 0.2
DEPTH_TOLERANCE_M = 0.3

#: the generic checks' sentences (the site's expectations bring their own quotes)
QUOTES = {
    "inner": "the variation trend of the total frictional resistance is basically dominated "
             "by the inner frictional resistance (Sec. 4.3.2)",
    "stall_inner": "When the soil plug length is stable, the soil-plugging effect is obvious, "
                   "and the inner frictional resistance is large ... when the soil plug "
                   "length increases ... the friction is low (Sec. 4.3.2)",
}


def expectations(condition: str, site=None):
    """The site's expectations of ``condition`` (:class:`jackdem.pipeline.sites.
    Expectations`): for Xi'an the plug stages of paper Sec. 4.3.1, the drop after the
    filling sand (a) and the coarse-sand jump (b), each with its sentence."""
    return site_of(site).condition(condition).expect


def paper_stages(condition: str, site=None) -> list[tuple[str, float, float]]:
    return list(expectations(condition, site).plug_stages)


def _grid(frame: pd.DataFrame, column: str, step: float) -> tuple[np.ndarray, np.ndarray]:
    z = frame["depth_m"].to_numpy(float)
    v = frame[column].to_numpy(float)
    ok = np.isfinite(z) & np.isfinite(v)
    z, v = z[ok], v[ok]
    if z.size < 2:
        return np.array([]), np.array([])
    grid = np.arange(0.0, z.max() + 1e-9, step)
    grid = grid[grid >= z.min() - 1e-9] if z.min() > step else grid
    return grid, np.interp(grid, z, v)


def plug_segments(frame: pd.DataFrame) -> list[dict]:
    """Growth / stall stages of the plug length: [{kind, from_m, to_m, ifr}], in depth
    order, covering the run (see the module docstring)."""
    z, plug = _grid(frame, "plug_length_m", IFR_WINDOW_M)
    if z.size < 2:
        return []
    ifr = np.diff(plug) / np.diff(z)
    kinds = np.where(ifr <= STALL_IFR, "stall", "growth")
    segments = []
    for i, kind in enumerate(kinds):
        if segments and segments[-1]["kind"] == kind:
            segments[-1]["to_m"] = float(z[i + 1])
        else:
            segments.append({"kind": str(kind), "from_m": float(z[i]), "to_m": float(z[i + 1])})
    # merge stages shorter than MIN_STAGE_M into their neighbours, shortest first
    while len(segments) > 1:
        lengths = [s["to_m"] - s["from_m"] for s in segments]
        k = int(np.argmin(lengths))
        if lengths[k] >= MIN_STAGE_M - 1e-9:
            break
        if k == 0:
            segments[1]["from_m"] = segments[0]["from_m"]
            del segments[0]
        elif k == len(segments) - 1:
            segments[-2]["to_m"] = segments[-1]["to_m"]
            del segments[-1]
        else:  # the neighbours are of one kind: the three become one stage
            segments[k - 1]["to_m"] = segments[k + 1]["to_m"]
            del segments[k:k + 2]
    for s in segments:
        sel = (z >= s["from_m"] - 1e-9) & (z <= s["to_m"] + 1e-9)
        s["ifr"] = float(np.polyfit(z[sel], plug[sel], 1)[0]) if sel.sum() > 1 else math.nan
    return segments


def _check(cid: str, statement: str, quote: str, measured, expected: str, met, by=None,
           unit: str = "") -> dict:
    return {"id": cid, "statement": statement, "quote": quote, "measured": measured,
            "unit": unit, "expected": expected,
            "met": None if met is None else bool(met), "by": by}


def _boundary_checks(condition: str, segments: list[dict], deepest: float) -> list[dict]:
    """Each boundary of the paper's stages: a detected boundary with the same change of
    kind within ± DEPTH_TOLERANCE_M."""
    expect = expectations(condition)
    stages, quote = expect.plug_stages, expect.plug_stages_quote
    found = [(segments[i]["kind"], segments[i + 1]["kind"], segments[i]["to_m"])
             for i in range(len(segments) - 1)]
    checks = []
    for before, after in zip(stages, stages[1:]):
        z = before[2]
        label = f"{before[0]} → {after[0]} at {z:g} m"
        if deepest < z + DEPTH_TOLERANCE_M - 1e-9:
            checks.append(_check(f"stage_{before[0]}_to_{after[0]}_{z:g}m",
                                 f"plug: {label}", quote, None,
                                 f"{z - DEPTH_TOLERANCE_M:g}-{z + DEPTH_TOLERANCE_M:g} m",
                                 None, "not reached", "m"))
            continue
        same = [d for b, a, d in found if b == before[0] and a == after[0]]
        nearest = min(same, key=lambda d: abs(d - z)) if same else None
        miss = None if nearest is None else abs(nearest - z)
        checks.append(_check(
            f"stage_{before[0]}_to_{after[0]}_{z:g}m", f"plug: {label}", quote,
            nearest, f"{z - DEPTH_TOLERANCE_M:g}-{z + DEPTH_TOLERANCE_M:g} m",
            nearest is not None and miss <= DEPTH_TOLERANCE_M + 1e-9,
            "no such change" if nearest is None else f"{nearest - z:+.2f} m", "m"))
    return checks


def _window(z, v, lo, hi):
    sel = (z >= lo - 1e-9) & (z <= hi + 1e-9) & np.isfinite(v)
    return v[sel]


def running_mean(z: np.ndarray, v: np.ndarray, width: float) -> np.ndarray:
    """Mean of ``v`` over the rows within ± width/2 of each row's depth (a record sparser
    than that keeps its values)."""
    out = np.empty_like(v, dtype=float)
    for i, zi in enumerate(z):
        sel = np.abs(z - zi) <= 0.5 * width + 1e-9
        out[i] = np.nanmean(v[sel])
    return out


def drop_check(frame: pd.DataFrame, z_interface: float, at_least: float = 0.30,
               quote: str = "") -> dict:
    """1 − (least resistance in the 1 m below the interface) / (peak in the 1 m above), on
    the resistance averaged over IFR_WINDOW_M: a DEM record row by row fluctuates by a
    third between neighbouring 0.02 m rows (a stiff packing's force chains build and
    break), and the raw peak and trough of a steadily rising curve then made a "drop" of
    46-52 % (the paper's Table 2, both site seeds)."""
    z = frame["depth_m"].to_numpy(float)
    r = running_mean(z, frame["total_kN"].to_numpy(float), IFR_WINDOW_M)
    above, below = _window(z, r, z_interface - 1.0, z_interface), _window(
        z, r, z_interface, z_interface + 1.0)
    deepest = float(np.nanmax(z)) if z.size else 0.0
    if not above.size or deepest < z_interface + 1.0 - 1e-9:
        return _check("drop_after_interface", f"resistance drops after the soft→hard "
                      f"interface at {z_interface:g} m", quote, None,
                      f"≥ {at_least:.0%}", None, "not reached")
    drop = 1.0 - float(below.min()) / float(above.max()) if above.max() > 0 else math.nan
    return _check("drop_after_interface", f"resistance drops after the soft→hard interface "
                  f"at {z_interface:g} m (peak in the 1 m above vs least in the 1 m below, "
                  f"{IFR_WINDOW_M:g} m means)",
                  quote, drop, f"≥ {at_least:.0%}", drop >= at_least,
                  f"{drop - at_least:+.0%}", "fraction")


def jump_check(frame: pd.DataFrame, z_interface: float, step: float = 0.2,
               layer: str = "layer", jump_range: tuple[float, float] = (0.05, 0.20),
               quote: str = "") -> dict:
    """R(z + 0.2 m)/R(z) − 1 as the tip enters ``layer`` (the comparison's
    ``mutation``); the check is called ``<layer>_jump``."""
    z, r = _grid(frame, "total_kN", 0.02)
    deepest = float(z.max()) if z.size else 0.0
    name, lo, hi = layer.replace("_", " "), *jump_range
    if deepest < z_interface + step - 1e-9:
        return _check(f"{layer}_jump", f"resistance jumps as the tip enters the {name} "
                      f"at {z_interface:g} m", quote, None,
                      f"{lo:.0%}-{hi:.0%}", None, "not reached")
    r0, r1 = np.interp(z_interface, z, r), np.interp(z_interface + step, z, r)
    jump = r1 / r0 - 1.0 if r0 > 0 else math.nan
    by = 0.0 if lo <= jump <= hi else (jump - lo if jump < lo else jump - hi)
    return _check(f"{layer}_jump", f"resistance jumps as the tip enters the {name} "
                  f"at {z_interface:g} m: R(z + 0.2 m)/R(z) − 1", quote, jump,
                  f"{lo:.0%}-{hi:.0%}", lo <= jump <= hi, f"{by:+.0%}", "fraction")


def friction_checks(frame: pd.DataFrame, segments: list[dict]) -> list[dict]:
    """Inner friction drives the total friction's trend (its share of the variance of the
    friction gradient), and gains faster in stalls than in growth (Sec. 4.3.2)."""
    if not {"inner_kN", "outer_kN"} <= set(frame.columns) or not segments:
        return []
    z, inner = _grid(frame, "inner_kN", IFR_WINDOW_M)
    _, outer = _grid(frame, "outer_kN", IFR_WINDOW_M)
    if z.size < 4:
        return []
    d_in, d_out = np.diff(inner) / np.diff(z), np.diff(outer) / np.diff(z)
    d_tot = d_in + d_out
    var_tot = float(np.var(d_tot))
    # share of the total friction gradient's variance that moves with the inner gradient
    share = float(np.cov(d_in, d_tot)[0, 1] / var_tot) if var_tot > 0 else math.nan
    out = [_check("inner_dominates_trend", "inner friction drives the trend of the total "
                  "friction: cov(dF_in/dz, dF/dz) / var(dF/dz)", QUOTES["inner"], share,
                  "> 50 %", share > 0.5, f"{100 * (share - 0.5):+.0f} points", "fraction")]
    mid = 0.5 * (z[1:] + z[:-1])
    rates = {"stall": [], "growth": []}
    for s in segments:
        sel = (mid >= s["from_m"]) & (mid <= s["to_m"])
        if sel.any():
            rates[s["kind"]].append(float(np.mean(d_in[sel])))
            s["inner_share_of_friction"] = _share(inner, outer, z, s)
    if rates["stall"] and rates["growth"]:
        stall, growth = float(np.mean(rates["stall"])), float(np.mean(rates["growth"]))
        out.append(_check("inner_gains_in_stalls", "inner friction grows faster while the "
                          "plug stalls than while it grows (kN/m)", QUOTES["stall_inner"],
                          {"stall": stall, "growth": growth}, "stall > growth",
                          stall > growth, f"{stall - growth:+.1f} kN/m", "kN/m"))
    return out


def _share(inner, outer, z, segment) -> float | None:
    sel = (z >= segment["from_m"] - 1e-9) & (z <= segment["to_m"] + 1e-9)
    total = inner[sel] + outer[sel]
    if not sel.any() or not np.nanmax(np.abs(total)) > 0:
        return None
    return float(np.nanmean(inner[sel]) / np.nanmean(total))


def scorecard(frame: pd.DataFrame, condition: str) -> dict:
    """The mechanism checks of one run of ``condition``: the site's expectations of it
    (plug stages, a drop, a jump) and the generic friction checks."""
    site = site_of(None)
    cond = site.condition(condition)
    expect = cond.expect
    deepest = float(frame["depth_m"].max()) if len(frame) else 0.0
    segments = plug_segments(frame) if "plug_length_m" in frame else []
    checks = _boundary_checks(condition, segments, deepest) if segments else []
    if expect.drop_layer is not None:
        checks.append(drop_check(frame, cond.layer_top(expect.drop_layer),
                                 expect.drop_at_least, expect.drop_quote))
    if expect.jump_layer is not None:
        checks.append(jump_check(frame, cond.layer_top(expect.jump_layer),
                                 layer=expect.jump_layer, jump_range=expect.jump_range,
                                 quote=expect.jump_quote))
    checks += friction_checks(frame, segments)
    judged = [c for c in checks if c["met"] is not None]
    return json_ready({
        "condition": condition, "deepest_m": deepest, "stages": segments,
        "paper_stages": [{"kind": k, "from_m": a, "to_m": b}
                         for k, a, b in expect.plug_stages],
        "checks": checks, "met": sum(c["met"] for c in judged), "judged": len(judged),
        "definition": f"stall: IFR ≤ {STALL_IFR} over ≥ {MIN_STAGE_M} m (IFR over "
                      f"{IFR_WINDOW_M} m windows); stage depths within ± "
                      f"{DEPTH_TOLERANCE_M} m of Sec. 4.3.1's"})
