"""Figures for lab tests: stress–strain, volumetric strain, Mohr circles, oedometer curve,
rate study. Each function returns a matplotlib Figure (Agg backend, no display needed)."""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .evaluate import MacroResult  # noqa: E402


def biaxial_figure(result: MacroResult, title: str = ""):
    fig, (ax_q, ax_v, ax_m) = plt.subplots(1, 3, figsize=(15, 4.5))
    for b in result.biaxial:
        c = b.curve
        ax_q.plot(100 * c["axial_strain"], c["q_kPa"], label=f"σ3 = {b.sigma3_kPa:g} kPa")
        ax_v.plot(100 * c["axial_strain"], 100 * c["volumetric_strain"])
    ax_q.set(xlabel="axial strain (%)", ylabel="q = σ1 − σ3 (kPa)", title="deviator stress")
    ax_q.legend()
    ax_v.set(xlabel="axial strain (%)", ylabel="volumetric strain (%, compression +)",
             title="volumetric strain")
    s_max = 0.0
    for b in result.biaxial:
        centre, radius = 0.5 * (b.sigma1_peak_kPa + b.sigma3_kPa), 0.5 * b.q_peak_kPa
        t = np.linspace(0, math.pi, 100)
        ax_m.plot(centre + radius * np.cos(t), radius * np.sin(t))
        s_max = max(s_max, b.sigma1_peak_kPa)
    sigma = np.linspace(0, 1.05 * s_max, 50)
    ax_m.plot(sigma, result.c_kPa + sigma * math.tan(math.radians(result.phi_deg)), "k--",
              label=f"c = {result.c_kPa:.1f} kPa, φ = {result.phi_deg:.1f}°")
    ax_m.set(xlabel="normal stress (kPa)", ylabel="shear stress (kPa)", title="Mohr circles",
             aspect="equal")
    ax_m.set_ylim(bottom=0)
    ax_m.legend(loc="upper left")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def oedometer_figure(curve, es_MPa: float, title: str = ""):
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    ax.plot(curve["stress_kPa"], 100 * curve["strain"], "o-")
    ax.set(xlabel="vertical stress (kPa)", ylabel="vertical strain (%)",
           title=title or f"oedometer: Es(1-2) = {es_MPa:.2f} MPa")
    ax.invert_yaxis()
    fig.tight_layout()
    return fig


def rate_study_figure(table, title: str = ""):
    rate = table[table["series"] == "rate"]
    dens = table[table["series"] == "density_scale"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    panels = ((axes[0], "c_kPa", "c_std_kPa", "c (kPa)"),
              (axes[1], "phi_deg", "phi_std_deg", "φ (°)"))
    for ax, key, spread, label in panels:
        ax.errorbar(rate["rate_m_s"], rate[key], yerr=rate[spread].fillna(0), fmt="o-",
                    label="loading rate, no density scaling (±1 s.d. over seeds)")
        if not dens.empty:
            ref = dens["rate_m_s"].iloc[0]
            equivalent = ref * np.sqrt(dens["density_scale"])  # same inertia as √f × faster
            ax.plot(equivalent, dens[key], "s--",
                    label=f"density scaling at {ref:g} m/s (plotted at rate·√f)")
        for _, row in table[table["series"] == "protocol"].iterrows():
            ax.errorbar([row["rate_m_s"]], [row[key]], yerr=[np.nan_to_num(row[spread])],
                        fmt="D", ms=8, label=f"{row['label']} protocol (plotted at its "
                        "lowest-σ3 rate)")
        ax.set_xscale("log")
        ax.set(xlabel="loading rate (m/s)", ylabel=label)
        ax.axvline(0.02, color="grey", lw=0.8, ls=":")
        ax.legend(fontsize=8)
    fig.suptitle(title or "loading-rate study (cf. paper Figure 5)")
    fig.tight_layout()
    return fig
