"""The in-situ stress state of a settled container (issue 23, part 3).

Gravity settling between rigid, frictionless walls leaves whatever horizontal stress the
packing happens to lock in; a field site has K0 ≈ 1 − sin φ′ (Jaky) in normally
consolidated sand. This module measures the K0 a container has and, on request (the
``in_situ_stress`` effect), brings it to a chosen K0 before the pile starts.

Measured, not assumed: the vertical stress at a depth is the weight of the discs above it
per metre of width (the walls are frictionless, so the bottom carries all of it), and the
horizontal stress is the normal force the discs press on the two side walls per metre of
height, in depth bins. K0 of a layer is Σσh / Σσv over the bins inside it (the top bin
under the surface, where both are near zero, is left out).

Bringing a layer to K0 needs walls that can push with a stress that grows with depth:
a container for this effect has its side walls in segments of SEGMENT_M, each a rigid
body of its own (``container_walls(..., segment_m=...)``). Each segment below the
surface is servoed horizontally to the force ∫ K0(z)·σv(z) dz over the soil it faces
(K0 of the layer at each depth, so a segment across a layer boundary gets both), until
every segment is within K0_TOLERANCE of its target and the packing is in equilibrium;
then the walls stop where they are and the pile starts from that state.
"""
from __future__ import annotations

import math

import numpy as np

from jackdem.dem.kit.log import LOG

from ..field import load_layers

#: side-wall segment height of a container brought to K0 (m)
SEGMENT_M = 0.5
#: depth bins of the stress profiles (m)
BIN_M = 0.25
#: a segment's force within this fraction of its target counts as reached
K0_TOLERANCE = 0.02
MAX_K0_STEPS = 300_000
#: servo gain of the side segments: a fraction of the force error removed per step
K0_SERVO_GAIN = 0.3


def jaky_k0(phi_deg: float) -> float:
    """K0 = 1 − sin φ (Jaky 1944, normally consolidated soil)."""
    return 1.0 - math.sin(math.radians(phi_deg))


def side_wall_segments(sim, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the vertical wall segments at the container's left (x = 0) and right
    (x = width) sides."""
    w = sim.walls
    vertical = np.isclose(w.p1[:, 0], w.p2[:, 0])
    left = np.flatnonzero(vertical & (np.abs(w.p1[:, 0]) < 0.05 * width))
    right = np.flatnonzero(vertical & (np.abs(w.p1[:, 0] - width) < 0.05 * width))
    return left, right


def _wall_contacts(sim, segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(disc index, |normal force|) of every disc contact with one of ``segments``."""
    c, p = sim.contacts, sim.particles
    if not c.pw_w.size:
        return np.zeros(0, np.int64), np.zeros(0)
    disc = np.repeat(np.arange(p.n), np.diff(c.pw_start))
    on = np.isin(c.pw_w, segments) & (c.pw_fn != 0)
    return disc[on], np.abs(c.pw_fn[on])


def stress_profile(sim, surface_y: float, width: float, depth_m: float,
                   bin_m: float = BIN_M) -> dict:
    """σv and σh (Pa) in depth bins from the surface to ``depth_m``: σv at each bin's
    middle from the weight of the discs above it, σh from the side walls' normal forces
    of the discs whose centres are in the bin (both walls averaged)."""
    p = sim.particles
    g = abs(float(sim.gravity[1])) if np.any(sim.gravity) else 9.80665
    edges = np.arange(0.0, depth_m + 1e-9, bin_m)
    mids = 0.5 * (edges[1:] + edges[:-1])
    depth = surface_y - p.pos[:, 1]
    order = np.argsort(depth)
    cum = np.cumsum(p.mass[order]) * g / width
    above = np.searchsorted(depth[order], mids)
    sigma_v = np.where(above > 0, cum[np.maximum(above - 1, 0)], 0.0)
    left, right = side_wall_segments(sim, width)
    disc, fn = _wall_contacts(sim, np.concatenate([left, right]))
    force = np.histogram(depth[disc], bins=edges, weights=fn)[0]
    sigma_h = force / (2.0 * bin_m)
    # the layer of each bin: the most common material of the discs centred in it
    material = np.full(mids.size, -1, np.int64)
    which = np.digitize(depth, edges) - 1
    for k in range(mids.size):
        ids = p.material[which == k]
        if ids.size:
            material[k] = int(np.bincount(ids).argmax())
    return {"depth_m": mids, "sigma_v_Pa": sigma_v, "sigma_h_Pa": sigma_h,
            "material": material}


def k0_by_layer(sim, layers: list[dict], surface_y: float, width: float) -> list[dict]:
    """Per layer of the container: the measured K0 (Σσh/Σσv over its bins, the bin at
    the surface left out), the mean σv, and Jaky's 1 − sin φ with φ from Table 1."""
    deepest = max(layer["bottom_m"] for layer in layers)
    prof = stress_profile(sim, surface_y, width, deepest)
    table1 = load_layers()
    out = []
    for layer in layers:
        sel = (prof["material"] == layer["material"]) & (prof["depth_m"] > BIN_M)
        sv, sh = prof["sigma_v_Pa"][sel], prof["sigma_h_Pa"][sel]
        phi = float(table1.loc[layer["key"], "phi_deg"])
        out.append({"layer": layer["key"], "bins": int(sel.sum()),
                    "k0": float(sh.sum() / sv.sum()) if sv.sum() > 0 else None,
                    "sigma_v_kPa": float(sv.mean() / 1e3) if sv.size else None,
                    "jaky_k0": jaky_k0(phi), "phi_deg": phi})
    return out


def _segment_targets(sim, segments, surface_y: float, width: float, layers, factor: float,
                     sub_m: float = 0.05) -> np.ndarray:
    """Target force (N/m) of each side segment: ∫ K0(z)·σv(z) dz over the soil it faces."""
    w = sim.walls
    deepest = surface_y - float(min(w.p1[segments, 1].min(), w.p2[segments, 1].min()))
    prof = stress_profile(sim, surface_y, width, max(deepest, sub_m), sub_m)
    by_material = {layer["material"]: factor * jaky_k0(float(load_layers().loc[
        layer["key"], "phi_deg"])) for layer in layers}
    k0 = np.array([by_material.get(int(m), 0.0) for m in prof["material"]])
    z, sh = prof["depth_m"], k0 * prof["sigma_v_Pa"]
    targets = []
    for s in segments:
        top = surface_y - max(w.p1[s, 1], w.p2[s, 1])
        bottom = surface_y - min(w.p1[s, 1], w.p2[s, 1])
        sel = (z >= top) & (z < bottom)
        targets.append(float(sh[sel].sum() * sub_m))
    return np.array(targets)


def bring_to_k0(sim, layers: list[dict], surface_y: float, width: float, factor: float,
                max_steps: int = MAX_K0_STEPS, ratio: float = 1e-3, progress=None) -> dict:
    """Servo every side segment below the surface to K0 = factor·(1 − sin φ) of the
    layers it faces, then stop the walls. Returns what was done: the segments, steps,
    whether every target was reached, and the K0 per layer before and after."""
    if not (math.isfinite(factor) and factor > 0):
        raise ValueError(f"in_situ_stress.k0_factor = {factor!r}: must be > 0 to bring "
                         "the container to K0")
    left, right = side_wall_segments(sim, width)
    if left.size < 2 or right.size < 2:
        raise ValueError("bring_to_k0 needs side walls in segments "
                         "(container_walls(..., segment_m=SEGMENT_M)); this container has "
                         f"{left.size} and {right.size}")
    before = k0_by_layer(sim, layers, surface_y, width)
    w = sim.walls
    # only the segments wholly under the surface: one that sticks out faces too little
    # soil to push against and would travel far inward before meeting its small target
    below = [s for s in np.concatenate([left, right])
             if max(w.p1[s, 1], w.p2[s, 1]) <= surface_y]
    targets = _segment_targets(sim, below, surface_y, width, layers, factor)
    groups = [int(w.group[s]) for s in below]
    if len(set(groups)) != len(groups):
        raise ValueError("bring_to_k0: each side segment must be a wall group of its own")
    sim.rebuild()
    # a hundredth of the smallest radius per step: the walls must not ram the packing
    vmax = 0.01 * float(sim.particles.radius.min()) / sim.dt
    for s, g, f in zip(below, groups, targets):
        inward = (1.0, 0.0) if s in left else (-1.0, 0.0)
        sim.set_servo(g, target_force=max(f, 1e-6), direction=inward, alpha=K0_SERVO_GAIN,
                      vmax=vmax)
    start = sim.step
    state = {"worst": math.inf}

    def converged(s) -> bool:
        forces = np.array([abs(float(s.walls.group_force[g, 0])) for g in groups])
        err = np.abs(forces - targets) / np.maximum(targets, 1e-9)
        state["worst"] = float(err.max())
        return state["worst"] < K0_TOLERANCE and s.unbalanced_force_ratio() < ratio

    sim.cycle(max_steps, callback=converged, every=200, progress=progress)
    reached = converged(sim)
    for g in groups:
        sim.servo.on[g] = 0
        sim.set_group_velocity(g, 0.0, 0.0)
    after = k0_by_layer(sim, layers, surface_y, width)
    if not reached:
        LOG.warning(f"in_situ_stress: the side walls did not reach K0 = {factor:g} × "
                    f"(1 − sin φ) in {max_steps} steps (worst segment "
                    f"{100 * state['worst']:.0f} % off); the pile starts from the state "
                    "reached")
    return {"k0_factor": float(factor), "segments": len(groups), "steps": sim.step - start,
            "reached": bool(reached), "worst_segment_error": state["worst"],
            "tolerance": K0_TOLERANCE, "settled": before, "after": after,
            # how far the servoed segments moved (inward positive), least and most
            "wall_shift_m": _shifts(w, below, left, width)}


def _shifts(walls, segments, left, width: float) -> list[float]:
    moved = [float(walls.p1[s, 0]) if s in left else float(width - walls.p1[s, 0])
             for s in segments]
    return [min(moved), max(moved)]
