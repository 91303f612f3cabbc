"""The 2D open-ended pile: two rigid walls, their force parts, the soil plug.

Geometry (paper Secs. 2.3, 4.1.1): a 180 mm steel pipe with 8 mm walls. In the plane
model each side of the pipe is a wall 8 mm thick whose inner faces are 164 mm apart (the
inner diameter); each side is three segments — outer face, tip (annulus) and inner face —
so the soil forces on them are measured separately. Both sides move as one wall group.

From 2D forces (N per metre of out-of-plane thickness) to the real pipe (kN):

* shaft, per face pair: F_3D = (F_left + F_right) · π·D/2 — each face stands for half the
  circumference and the 2D force is per metre of that face's width (D = outer diameter for
  the outer faces, inner diameter for the inner faces);
* tip: F_3D = (F_left + F_right)/(2·t) · π/4·(D² − Di²) — the mean annulus stress on the
  two tip segments (width t = wall thickness) times the real annulus area.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jackdem.dem import Material, Simulation

# segment order inside the pile wall group: tips first, so that a disc on a tip corner
# (touching the shared vertex of tip and face exactly as closely) counts as tip contact
TIP_L, OUTER_L, INNER_L, TIP_R, OUTER_R, INNER_R = range(6)
OUTER, TIP, INNER = (OUTER_L, OUTER_R), (TIP_L, TIP_R), (INNER_L, INNER_R)


@dataclass(frozen=True)
class PileGeometry:
    outer_diameter: float = 0.18
    wall_thickness: float = 0.008

    @property
    def inner_diameter(self) -> float:
        return self.outer_diameter - 2 * self.wall_thickness

    def factors(self) -> dict[str, float]:
        """Multipliers from summed 2D forces (N/m) to real-pipe forces (N)."""
        d, di, t = self.outer_diameter, self.inner_diameter, self.wall_thickness
        return {"outer_m": math.pi * d / 2, "inner_m": math.pi * di / 2,
                "tip_m": math.pi / 4 * (d**2 - di**2) / (2 * t)}

    def formulas(self) -> dict[str, str]:
        return {"outer_kN": "(F_outer_left + F_outer_right) [N/m] × π·D/2 / 1000",
                "inner_kN": "(F_inner_left + F_inner_right) [N/m] × π·Di/2 / 1000",
                "tip_kN": "(F_tip_left + F_tip_right) [N/m] / (2·t) × π/4·(D² − Di²) / 1000",
                "total_kN": "outer_kN + inner_kN + tip_kN",
                "D_m": str(self.outer_diameter), "Di_m": str(self.inner_diameter),
                "t_m": str(self.wall_thickness)}


@dataclass
class Pile:
    group: int
    first_segment: int
    centre_x: float
    tip0_y: float
    geometry: PileGeometry

    def segments(self, which) -> np.ndarray:
        return self.first_segment + np.asarray(which)

    def tip_y(self, sim: Simulation) -> float:
        return float(sim.walls.p1[self.first_segment + TIP_L, 1])

    def vertical_forces(self, sim: Simulation) -> dict[str, float]:
        """Upward soil force (N/m) on each part of the pile in the last step."""
        fy = sim.walls.wall_force[self.first_segment:self.first_segment + 6, 1]
        return {"outer": float(fy[list(OUTER)].sum()), "inner": float(fy[list(INNER)].sum()),
                "tip": float(fy[list(TIP)].sum()),
                "group": float(sim.walls.group_force[self.group, 1])}

    def plug_length(self, sim: Simulation) -> float:
        """Height of the soil surface inside the pile above the tip (m), 0 without soil.

        The surface is found as outside (:func:`soil_surface`): the mean top of the
        highest disc in columns one largest-diameter wide, here across the inner gap.
        """
        tip = self.tip_y(sim)
        half = 0.5 * self.geometry.inner_diameter
        surface = soil_surface(sim, self.centre_x - half, self.centre_x + half, above=tip)
        return 0.0 if surface is None else max(0.0, surface - tip)


def soil_surface(sim: Simulation, x0: float, x1: float, above: float = -math.inf):
    """Mean top of the highest disc per column (column width: the largest diameter) of
    discs with centres in x0..x1 and above ``above``; None when there are none."""
    p = sim.particles
    sel = (p.pos[:, 0] > x0) & (p.pos[:, 0] < x1) & (p.pos[:, 1] > above)
    if not sel.any():
        return None
    x, top = p.pos[sel, 0], p.pos[sel, 1] + p.radius[sel]
    width = 2.0 * float(p.radius.max())
    ncol = max(1, int((x1 - x0) // width))
    col = np.minimum(((x - x0) / (x1 - x0) * ncol).astype(np.int64), ncol - 1)
    highest = np.full(ncol, -np.inf)
    np.maximum.at(highest, col, top)
    return float(highest[np.isfinite(highest)].mean())


def add_pile(sim: Simulation, centre_x: float, tip_y: float, length: float,
             material: int, geometry: PileGeometry = PileGeometry()) -> Pile:
    """Add the two pile walls (one group) with the tip at ``tip_y``."""
    ro, ri = 0.5 * geometry.outer_diameter, 0.5 * geometry.inner_diameter
    top = tip_y + length
    xl_o, xl_i, xr_i, xr_o = centre_x - ro, centre_x - ri, centre_x + ri, centre_x + ro
    # faces start at the tip so the shared vertices are bit-identical end points
    segments = [((xl_o, tip_y), (xl_i, tip_y)),  # tip, left
                ((xl_o, tip_y), (xl_o, top)),    # outer face, left
                ((xl_i, tip_y), (xl_i, top)),    # inner face, left
                ((xr_i, tip_y), (xr_o, tip_y)),  # tip, right
                ((xr_o, tip_y), (xr_o, top)),    # outer face, right
                ((xr_i, tip_y), (xr_i, top))]    # inner face, right
    first = sim.walls.n
    group = sim.walls.add_group(segments, material, sim.materials)
    return Pile(group, first, centre_x, tip_y, geometry)


def pile_material(soil: list[Material]) -> Material:
    """Steel pile wall; its pair parameters with each soil are set by the caller."""
    return Material("pile", density=7850.0, emod=max(m.emod for m in soil), kratio=1.0,
                    fric=0.0)
