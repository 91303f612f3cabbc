"""A design-method baseline: what an engineer would estimate by hand from paper Table 1.

A static β-method capacity of the open-ended 180 mm pipe pile against tip depth, layered
after the condition's profile, so the DEM can be judged against something simpler than
itself:

- effective vertical stress σ'v = Σ γ·Δz (dry: the paper reports no groundwater in the
  top 6 m, Sec. 2.1);
- outer shaft: f_s = α·c + K·σ'v·tan δ on π·D;
- end bearing on the steel annulus: q_b = Nq·σ'v + Nc·c on π/4·(D² − Di²), with
  Nq = e^{π tan φ}·tan²(45° + φ/2) (Prandtl–Reissner) and Nc = (Nq − 1)·cot φ;
- the soil plug (one-dimensional, Randolph, Leong & Houlsby 1991): inside the pile
  dσ'v/dz = γ' + (4·K·tan δ / Di)·σ'v from the plug's top down to the tip, the inner
  friction α·c + K·σ'v·tan δ on π·Di summed over the plug; the plug carries the smaller
  of that friction and the end bearing it would have as a solid base, q_b·π/4·Di²
  (a plug that can carry more than the base is plugged; otherwise it slips, coring).

Defaults (stated in every result): K = 0.8 and δ = φ − 5° (API RP 2GEO for open-ended
pipe piles in sand), α = 0.5 for the adhesion of the cohesive layers, plug length equal
to the penetration (fully coring, PLR = 1; the simulated or measured plug length can be
passed instead).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from ..field import load_layers, load_profiles, load_setup


@dataclass(frozen=True)
class BaselineInputs:
    """Design-method constants (see the module docstring for their sources)."""

    k: float = 0.8
    delta_offset_deg: float = 5.0  # δ = φ − this
    adhesion: float = 0.5  # α on c
    plug_length_ratio: float = 1.0  # plug length / penetration
    step_m: float = 0.02

    def __post_init__(self):
        for name, lo, hi in (("k", 0.05, 3.0), ("delta_offset_deg", 0.0, 20.0),
                             ("adhesion", 0.0, 1.0), ("plug_length_ratio", 0.0, 1.0),
                             ("step_m", 1e-3, 0.2)):
            value = getattr(self, name)
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"BaselineInputs.{name} = {value!r} is out of range: allowed "
                                 f"{lo}..{hi}")


def bearing_factors(phi_deg: float) -> tuple[float, float]:
    """(Nq, Nc): Nq = e^{π tan φ}·tan²(45° + φ/2), Nc = (Nq − 1)·cot φ (Nc = π + 2 at φ = 0)."""
    phi = math.radians(phi_deg)
    nq = math.exp(math.pi * math.tan(phi)) * math.tan(math.pi / 4 + phi / 2) ** 2
    nc = (nq - 1.0) / math.tan(phi) if phi > 1e-9 else math.pi + 2.0
    return nq, nc


def layer_at(profile: list[dict], layers: pd.DataFrame, z: float) -> pd.Series:
    for item in profile:
        if item["top_m"] <= z < item["bottom_m"]:
            return layers.loc[item["key"]]
    return layers.loc[profile[-1]["key"]]


def static_capacity(condition: str, depths_m, inputs: BaselineInputs | None = None,
                    plug_lengths_m=None) -> pd.DataFrame:
    """Capacity parts (kN) at each tip depth: ``outer_kN``, ``annulus_kN``,
    ``plug_friction_kN`` (inner friction the plug could mobilise), ``plug_base_kN``
    (bearing of a solid base), ``plug_kN`` = min of the two, ``total_kN``, plus
    ``sigma_v_kPa`` at the tip and ``plugged`` (the plug's friction exceeds its base)."""
    inputs = inputs or BaselineInputs()
    profiles = load_profiles()
    if condition not in profiles:
        raise ValueError(f"condition = {condition!r}: allowed {', '.join(sorted(profiles))}")
    profile = profiles[condition]
    layers = load_layers()
    pile = load_setup()["pile"]
    d_out, d_in = float(pile["outer_diameter_m"]), float(pile["inner_diameter_m"])
    a_ann = math.pi / 4 * (d_out**2 - d_in**2)
    a_in = math.pi / 4 * d_in**2
    depths = np.asarray(depths_m, float)
    if plug_lengths_m is None:
        plug_lengths = inputs.plug_length_ratio * depths
    else:
        plug_lengths = np.asarray(plug_lengths_m, float)
        if plug_lengths.shape != depths.shape:
            raise ValueError("plug_lengths_m must have one value per depth")
    rows = []
    for z, lp in zip(depths, plug_lengths):
        rows.append(_capacity_at(float(z), float(min(max(lp, 0.0), z)), profile, layers,
                                 inputs, d_out, d_in, a_ann, a_in))
    frame = pd.DataFrame(rows)
    frame.attrs["inputs"] = asdict(inputs)
    return frame


def _soil(row: pd.Series, inputs: BaselineInputs) -> tuple[float, float, float]:
    """(γ kN/m³, c kPa, δ rad) of a Table 1 layer; c = 0 where Table 1 prints "/"."""
    c = 0.0 if math.isnan(row["c_kPa"]) else float(row["c_kPa"])
    delta = math.radians(max(float(row["phi_deg"]) - inputs.delta_offset_deg, 0.0))
    return float(row["unit_weight_kN_m3"]), c, delta


def _steps(z0: float, z1: float, step: float):
    """Midpoints and widths of sub-steps covering [z0, z1]."""
    n = max(1, int(math.ceil((z1 - z0) / step - 1e-9)))
    edges = np.linspace(z0, z1, n + 1)
    return 0.5 * (edges[1:] + edges[:-1]), np.diff(edges)


def _capacity_at(z, plug, profile, layers, inputs, d_out, d_in, a_ann, a_in) -> dict:
    k = inputs.k
    outer = 0.0
    sigma = 0.0
    if z > 0:
        for zm, dz in zip(*_steps(0.0, z, inputs.step_m)):
            gamma, c, delta = _soil(layer_at(profile, layers, zm), inputs)
            sigma_mid = sigma + gamma * dz / 2
            outer += math.pi * d_out * (inputs.adhesion * c + k * sigma_mid * math.tan(delta)) * dz
            sigma += gamma * dz
    tip = layer_at(profile, layers, max(z - 1e-9, 0.0))
    _, c_tip, _ = _soil(tip, inputs)
    nq, nc = bearing_factors(float(tip["phi_deg"]))
    q_b = nq * sigma + nc * c_tip
    # the plug: from its top (z − plug) down to the tip, Randolph et al. (1991) in each step
    friction, s_plug = 0.0, 0.0
    if plug > 0:
        for zm, dz in zip(*_steps(z - plug, z, inputs.step_m)):
            gamma, c, delta = _soil(layer_at(profile, layers, zm), inputs)
            a = 4.0 * k * math.tan(delta) / d_in
            # exact solution of dσ/dh = γ + a·σ over the step, and its integral
            if a > 0:
                growth = math.exp(a * dz)
                s_end = s_plug * growth + gamma / a * (growth - 1.0)
                integral = (s_plug + gamma / a) * (growth - 1.0) / a - gamma / a * dz
            else:
                s_end = s_plug + gamma * dz
                integral = s_plug * dz + gamma * dz**2 / 2
            friction += math.pi * d_in * (inputs.adhesion * c * dz + k * math.tan(delta) * integral)
            s_plug = s_end
    base = q_b * a_in
    plug_kN = min(friction, base)
    annulus = q_b * a_ann
    return {"depth_m": z, "plug_length_m": plug, "sigma_v_kPa": sigma, "outer_kN": outer,
            "annulus_kN": annulus, "plug_friction_kN": friction, "plug_base_kN": base,
            "plug_kN": plug_kN, "plugged": bool(friction >= base),
            "total_kN": outer + annulus + plug_kN, "tip_layer": tip.name, "nq": nq, "nc": nc}
