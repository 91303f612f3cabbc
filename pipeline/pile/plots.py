"""Figures of a pile run: resistance parts and plug length against depth, and particle
snapshots coloured by layer (like paper Figures 6–8)."""
from __future__ import annotations

import numpy as np
from matplotlib.collections import EllipseCollection

from jackdem.calib.plots import subplots

#: colours of layers whose site gives none, in the order of the site's layer table
FALLBACK_COLOURS = ("#8e6e53", "#f4d03f", "#e67e22", "#7f8c8d", "#c0392b", "#2e86c1",
                    "#27ae60", "#8e44ad")


def layer_colours(site=None) -> dict[str, str]:
    """{layer key: colour}: the site's own, else one of :data:`FALLBACK_COLOURS`."""
    from ..field import site_of
    layers = site_of(site).layers.values()
    return {s.key: s.colour or FALLBACK_COLOURS[k % len(FALLBACK_COLOURS)]
            for k, s in enumerate(layers)}


def _boundaries(ax, layers):
    """Dashed layer boundaries and layer names, inside the visible depth range."""
    deepest = max(ax.get_ylim())
    for layer in layers[1:]:
        ax.axhline(layer["top_m"], color="grey", lw=0.8, ls="--")
    for layer in layers:
        mid = 0.5 * (layer["top_m"] + min(layer["bottom_m"], deepest))
        ax.text(0.99, mid, layer["key"].replace("_", " "), transform=ax.get_yaxis_transform(),
                ha="right", va="center", fontsize=7, color="grey")


def resistance_figure(frame, layers, cfg):
    from ..field import load_curves
    fig, ax = subplots(figsize=(6.5, 7))
    d = frame["depth_m"]
    ax.plot(frame["total_kN"], d, "k-", lw=2, label="total (DEM)")
    ax.plot(frame["outer_kN"], d, label="outer friction")
    ax.plot(frame["inner_kN"], d, label="inner friction (plug)")
    ax.plot(frame["tip_kN"], d, label="tip (annulus)")
    try:
        curves = load_curves(cfg.site_data)
        deepest = d.max() if len(d) else 0.0
        mine = curves[(curves["condition"] == cfg.condition) & (curves["depth_m"] <= deepest)]
        for pile, group in mine.groupby("pile"):
            ax.plot(group["total_kN"], group["depth_m"], color="grey", lw=0.8, alpha=0.7,
                    ls=":", label=f"{pile} (field)")
    except Exception:  # the figure is still useful without the field curves
        pass
    ax.set_ylim(max(d.max() if len(d) else 1.0, 0.1) * 1.02, 0)
    d_mm = 1000 * cfg.site_data.pile.outer_diameter_m
    ax.set(xlabel=f"resistance (kN, mapped to the {d_mm:g} mm pipe)", ylabel="tip depth (m)",
           title=f"condition {cfg.condition}, preset {cfg.preset}: resistance")
    _boundaries(ax, [lay for lay in layers if lay["top_m"] < ax.get_ylim()[0]])
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


def plug_figure(frame, layers, cfg):
    fig, (ax, ax2) = subplots(1, 2, figsize=(9, 6.5), sharey=True)
    d = frame["depth_m"]
    ax.plot(frame["plug_length_m"], d, "b-", label="plug length")
    ax.plot(d, d, "k:", lw=0.8, label="fully coring (L = z)")
    ax.set(xlabel="soil plug length (m)", ylabel="tip depth (m)", title="soil plug")
    ax.set_ylim(max(d.max() if len(d) else 1.0, 0.1) * 1.02, 0)
    ax.legend(fontsize=8)
    ax2.plot(frame["plr"], d, label="PLR = L/z")
    ax2.plot(frame["ifr"].rolling(5, center=True, min_periods=1).mean(), d,
             label="IFR = ΔL/Δz (5-row mean)")
    ax2.set(xlabel="ratio (–)", title="plug length ratio and IFR")
    ax2.legend(fontsize=8)
    for a in (ax, ax2):
        _boundaries(a, [lay for lay in layers if lay["top_m"] < ax.get_ylim()[0]])
    fig.suptitle(f"condition {cfg.condition}, preset {cfg.preset}")
    fig.tight_layout()
    return fig


def snapshot_figure(sim, site, pile, depth, cfg):
    p = sim.particles
    keys = [layer["key"] for layer in site.layers]
    palette = layer_colours(cfg.site_data)
    colours = np.array([palette.get(k, "#999999") for k in keys] + ["#999999"] * 4)
    fig, (ax_full, ax_zoom) = subplots(1, 2, figsize=(11, 7),
                                           gridspec_kw={"width_ratios": [1, 1.3]})
    for ax in (ax_full, ax_zoom):
        coll = EllipseCollection(2 * p.radius, 2 * p.radius, np.zeros(p.n), units="xy",
                                 offsets=p.pos, offset_transform=ax.transData,
                                 facecolors=colours[np.minimum(p.material, len(keys))],
                                 edgecolors="none")
        ax.add_collection(coll)
        seg = pile.segments(range(6))
        for s in seg:
            ax.plot([sim.walls.p1[s, 0], sim.walls.p2[s, 0]],
                    [sim.walls.p1[s, 1], sim.walls.p2[s, 1]], "k-", lw=1.5)
        ax.set_aspect("equal")
    ax_full.set_xlim(0, site.width_m)
    ax_full.set_ylim(0, site.surface_y + 0.3)
    ax_full.set_title("container")
    tip = pile.tip_y(sim)
    ax_zoom.set_xlim(pile.centre_x - 0.5, pile.centre_x + 0.5)
    ax_zoom.set_ylim(tip - 0.4, min(site.surface_y + 0.3, tip + 1.6))
    ax_zoom.set_title(f"around the pile tip (plug {pile.plug_length(sim):.2f} m)")
    for key, colour in zip(keys, colours):
        ax_full.plot([], [], "o", color=colour, label=key.replace("_", " "))
    ax_full.legend(fontsize=7, loc="lower left")
    fig.suptitle(f"condition {cfg.condition}, tip depth {depth:.2f} m")
    fig.tight_layout()
    return fig
