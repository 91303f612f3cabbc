"""Is the field record plausible for Table 1's soils? A CPT-based design band for the
180 mm open-ended pipe beside what each field value implies.

For every field curve at every metre: the resistance R as a unit pressure on the full base
(π·D²/4) and on the steel annulus (π·(D² − Di²)/4), and as a mean unit shaft friction
over the embedded shaft (π·D·z). These are upper bounds of each part (all of R carried by
it), so a value far beyond what the soil can give says something about the record.

The band is UWA-05 (Lehane, Schneider & Xu 2005, "The UWA-05 method for prediction of
axial capacity of driven piles in sand", Frontiers in Offshore Geotechnics, ISFOG;
also API RP 2GEO 2011, Commentary C.8.1.4) for open-ended piles in compression:

- effective area ratio A_r,eff = 1 − IFR·(Di/D)² (IFR 0: plugged, 1: coring);
- base: q_b = (0.15 + 0.45·A_r,eff)·q_c,avg on the full base area, q_c,avg the mean
  over 1.5·D above and below the tip;
- shaft: τ_f = (σ'_rc + Δσ'_rd)·tan δ_f, σ'_rc = (q_c/33)·A_r,eff^0.3·max(h/D, 2)^−0.5,
  Δσ'_rd = (q_c/10)·(q_c/σ'_v0)^−0.33·(d_CPT/D), δ_f = 29°, d_CPT = 35.7 mm, h the height
  above the tip, f/f_c = 1 (compression).

The cone resistances are not measured at the site (the paper reports none):
:func:`typical_qc` gives a typical range per Table 1 soil, an assumption stated in
every result. The band's low edge takes the low q_c and a coring pile, its high edge the
high q_c and a plugged pile.
"""
from __future__ import annotations

import math

import numpy as np

from ..field import load_curves, load_layers, load_profiles, site_of
from .baseline import layer_at as profile_layer

D_CPT = 0.0357  # m, a 10 cm² cone
DELTA_F_DEG = 29.0  # UWA-05's interface friction angle


def pipe(site=None) -> tuple[float, float]:
    """(outer, inner) diameter of the site's pile (m; Xi'an: paper Sec. 2.3)."""
    spec = site_of(site).pile
    return spec.outer_diameter_m, spec.inner_diameter_m


def full_area(site=None) -> float:
    return math.pi * pipe(site)[0] ** 2 / 4


def annulus_area(site=None) -> float:
    d, di = pipe(site)
    return math.pi * (d ** 2 - di ** 2) / 4


def typical_qc(site=None) -> dict[str, tuple[float, float]]:
    """Typical cone resistance q_c (MPa) of each layer of the site at a few metres' depth
    (``typical_qc_MPa`` in its site.toml; Xi'an: ranges of the Table 1 soil types in
    Lunne, Robertson & Powell 1997 and Robertson & Cabal 2015, an assumption, not a
    measurement at the site). Layers without one are left out."""
    return {s.key: s.typical_qc_MPa for s in site_of(site).layers.values()
            if s.typical_qc_MPa is not None}


QC_SOURCE = ("typical q_c of each soil type (the site's typical_qc_MPa; for Xi'an Lunne et al. "
             "1997 and Robertson & Cabal 2015), assumed for Table 1's descriptions and bearing "
             "capacities: no CPT at the site")


def area_ratio(ifr: float) -> float:
    """UWA-05's effective area ratio of the site's pipe at incremental filling ratio IFR."""
    d_out, d_in = pipe()
    return 1.0 - ifr * (d_in / d_out) ** 2


def uwa05_capacity(depth_m: float, layer_at, qc_of, ifr: float, step_m: float = 0.02) -> dict:
    """UWA-05 base and shaft capacity (kN) at tip depth ``depth_m``: ``layer_at(z)`` gives
    the soil at depth z, ``qc_of(row)`` its cone resistance (MPa)."""
    ar = area_ratio(ifr)
    D_OUT = pipe()[0]  # noqa: N806 (the formula's symbol)
    # UWA-05 takes q_c averaged over 1.5 D above and below the tip
    window = np.linspace(max(depth_m - 1.5 * D_OUT, 0.0), depth_m + 1.5 * D_OUT, 13)
    q_b = (0.15 + 0.45 * ar) * float(np.mean([qc_of(layer_at(z)) for z in window])) * 1e3
    shaft, sigma_v, z = 0.0, 0.0, 0.0
    while z < depth_m - 1e-12:
        dz = min(step_m, depth_m - z)
        row = layer_at(z + dz / 2)
        sigma_v += row["unit_weight_kN_m3"] * dz
        qc = qc_of(row) * 1e3  # kPa
        h = depth_m - (z + dz / 2)
        sigma_rc = qc / 33.0 * ar ** 0.3 * max(h / D_OUT, 2.0) ** -0.5
        sigma_rd = qc / 10.0 * (qc / max(sigma_v, 1.0)) ** -0.33 * (D_CPT / D_OUT)
        shaft += (sigma_rc + sigma_rd) * math.tan(math.radians(DELTA_F_DEG)) * math.pi * D_OUT * dz
        z += dz
    base = q_b * full_area()
    return {"base_kN": base, "shaft_kN": shaft, "total_kN": base + shaft}


def _layer_lookup(condition: str):
    """z -> the Table 1 row of the soil at depth z in ``condition``'s profile."""
    layers, profile = load_layers(), load_profiles()[condition]
    return lambda z: profile_layer(profile, layers, z)


def uniform_qc_for(total_kN: float, depth_m: float, condition: str) -> float:
    """The one cone resistance (MPa), the same in every layer, for which UWA-05 with a
    plugged pile gives ``total_kN`` at ``depth_m``: what the record implies."""
    layer_at = _layer_lookup(condition)
    lo, hi = 0.01, 500.0
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        q = uwa05_capacity(depth_m, layer_at, lambda row: mid, ifr=0.0)["total_kN"]
        lo, hi = (mid, hi) if q < total_kN else (lo, mid)
    return math.sqrt(lo * hi)


def plausibility(condition: str, depths_m=(1, 2, 3, 4, 5, 6)) -> dict:
    """Per depth: the field piles' resistance and what it implies, beside the UWA-05 band
    of Table 1's soils; ``outside``: depths where the record lies above any of them."""
    curves = load_curves()
    mine = curves[curves["condition"] == condition]
    layer_at = _layer_lookup(condition)
    qc = typical_qc()
    in_profile = {layer["key"] for layer in site_of(None).condition(condition).layers}
    method = ("UWA-05 (Lehane, Schneider & Xu 2005; API RP 2GEO 2011 C.8.1.4), open-ended "
              "pipe in compression; band: low q_c and coring (IFR 1) to high q_c and "
              "plugged (IFR 0)")
    if mine.empty:
        return {"condition": condition, "rows": [], "above_band_at_m": [],
                "beyond_any_soil_at_m": [], "method": method, "qc_source": QC_SOURCE,
                "statement": "Not judged: the site has no field records of this condition."}
    if not in_profile <= set(qc):
        missing = sorted(in_profile - set(qc))
        return {"condition": condition, "rows": [], "above_band_at_m": [],
                "beyond_any_soil_at_m": [], "method": method, "qc_source": QC_SOURCE,
                "statement": "Not judged: the site gives no typical_qc_MPa for "
                             + ", ".join(missing) + "."}
    d_out = pipe()[0]
    rows = []
    for z in depths_m:
        at = mine[np.isclose(mine["depth_m"], z)]
        if at.empty:
            continue
        values = at["total_kN"].to_numpy(float)
        mean = float(values.mean())
        low = uwa05_capacity(z, layer_at, lambda r: qc[r.name][0], ifr=1.0)
        high = uwa05_capacity(z, layer_at, lambda r: qc[r.name][1], ifr=0.0)
        tip = layer_at(max(z - 1e-6, 0.0))  # as the baseline: the layer the tip is in
        rows.append({
            "depth_m": float(z), "tip_layer": tip.name, "field_kN": mean,
            "field_range_kN": [float(values.min()), float(values.max())],
            "q_full_base_MPa": mean / full_area() / 1e3,
            "q_annulus_MPa": mean / annulus_area() / 1e3,
            "mean_unit_shaft_kPa": mean / (math.pi * d_out * z),
            "band_kN": [low["total_kN"], high["total_kN"]],
            "tip_qc_range_MPa": list(qc[tip.name]),
            "implied_uniform_qc_MPa": uniform_qc_for(mean, z, condition),
            "above_band": mean > high["total_kN"], "below_band": mean < low["total_kN"]})
    outside = [r for r in rows if r["above_band"]]
    stiffest = max((k for k in qc if k in in_profile), key=lambda k: qc[k][1])
    highest = qc[stiffest][1]
    beyond_any = [r for r in outside if r["implied_uniform_qc_MPa"] > highest]
    if outside:
        statement = ("Above UWA-05's band for the Table 1 soils at " + "; ".join(
            f"{r['depth_m']:g} m (implies q_c ≈ {r['implied_uniform_qc_MPa']:.0f} MPa "
            f"throughout; {r['tip_layer'].replace('_', ' ')} is typically "
            f"{r['tip_qc_range_MPa'][0]:g}–{r['tip_qc_range_MPa'][1]:g} MPa)"
            for r in outside) + ".")
        if beyond_any:
            statement += (" At " + ", ".join(f"{r['depth_m']:g} m" for r in beyond_any)
                          + f" that is beyond any Table 1 soil (the stiffest, the "
                          f"{stiffest.replace('_', ' ')}, "
                          f"is typically at most {highest:g} MPa): the soil there is much "
                          "stronger in situ than Table 1 says, or the record holds something "
                          "else (a section joint, an obstruction, the reading).")
    else:
        statement = "Every field value lies within or below UWA-05's band for Table 1's soils."
    return {
        "condition": condition, "rows": rows,
        "above_band_at_m": [r["depth_m"] for r in outside],
        "beyond_any_soil_at_m": [r["depth_m"] for r in beyond_any],
        "method": method, "qc_source": QC_SOURCE, "statement": statement}
