"""Sphere packings for the 3D engine: random sequential addition in a box, seeded.

Spheres with radii uniform in [rmin, rmax] are placed one after another at random
positions inside the box, each kept only where it overlaps no sphere placed before
(checked on a cell grid), until the solid fraction reaches ``solid_fraction`` or
``attempts`` placements in a row fail. Random sequential addition jams near 0.38 in 3D,
so a denser packing is made by settling or compressing this one, as in PFC's
``ball generate`` followed by cycling.
"""
from __future__ import annotations

import math

import numpy as np

#: random sequential addition of spheres jams near this solid fraction (Torquato 2006)
RSA_JAMMING = 0.38


def random_packing(lo, hi, rmin: float, rmax: float, solid_fraction: float = 0.3,
                   seed: int = 0, attempts: int = 20_000):
    """(centres (n, 3), radii (n,)) of non-overlapping spheres inside the box [lo, hi]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if not 0 < rmin <= rmax:
        raise ValueError(f"random_packing radii {rmin!r}..{rmax!r}: allowed 0 < rmin <= rmax")
    if np.any(hi - lo <= 2 * rmax):
        raise ValueError("random_packing: the box is too small for one sphere of rmax")
    if not 0 < solid_fraction < RSA_JAMMING:
        raise ValueError(f"random_packing solid_fraction = {solid_fraction!r}: allowed "
                         f"(0, {RSA_JAMMING}) (random addition jams near {RSA_JAMMING}; "
                         "settle or compress for more)")
    rng = np.random.default_rng(seed)
    volume = float(np.prod(hi - lo))
    cell = 2 * rmax
    shape = np.maximum(((hi - lo) / cell).astype(int), 1)
    grid: dict[tuple, list[int]] = {}
    centres, radii = [], []
    solid, misses = 0.0, 0
    while solid < solid_fraction * volume and misses < attempts:
        r = rng.uniform(rmin, rmax)
        c = lo + r + rng.random(3) * (hi - lo - 2 * r)
        key = tuple(np.minimum(((c - lo) / cell).astype(int), shape - 1))
        clash = False
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    for k in grid.get((key[0] + dx, key[1] + dy, key[2] + dz), ()):
                        if np.sum((centres[k] - c) ** 2) < (radii[k] + r) ** 2:
                            clash = True
                            break
                    if clash:
                        break
                if clash:
                    break
            if clash:
                break
        if clash:
            misses += 1
            continue
        misses = 0
        grid.setdefault(key, []).append(len(radii))
        centres.append(c)
        radii.append(r)
        solid += 4 / 3 * math.pi * r ** 3
    return np.array(centres).reshape(-1, 3), np.array(radii)


def compressed_box(side: float, rmin: float, rmax: float, stress: float, material,
                   seed: int = 0, fraction: float = 0.3, tolerance: float = 0.01,
                   max_steps: int = 400_000, threads: int | None = None):
    """A dense random packing: a random sequential addition in a cube of ``side`` (m)
    squeezed by six servo-controlled planes to ``stress`` (Pa) on every face, run until
    every face is within ``tolerance`` of it and the spheres are nearly still. Returns
    the :class:`SphereSimulation` (no gravity), its planes 0–5 (x−, x+, y−, y+, z−, z+)."""
    from .simulation import SphereSimulation
    x, r = random_packing([0, 0, 0], [side] * 3, rmin, rmax, fraction, seed)
    s = SphereSimulation([-side] * 3, [2 * side] * 3, gravity=(0.0, 0.0, 0.0))
    m = s.material(material)
    for axis in range(3):
        for at, sign in ((0.0, 1.0), (side, -1.0)):
            point, normal = np.zeros(3), np.zeros(3)
            point[axis], normal[axis] = at, sign
            s.add_plane(point, normal, material=m)
    s.add_spheres(x, r, material=m)
    s.set_timestep()
    # the servo's top speed: a face closes at most 1 % of the sphere size per 100 steps
    vmax = 0.01 * rmin / (100 * s.dt)
    faces = [side * side] * 6
    for k in range(6):
        s.servo_plane(k, stress, faces[k], vmax)
    while s.steps < max_steps:
        s.run(2000, threads=threads)
        length = [s.wall_p[2 * a + 1, a] - s.wall_p[2 * a, a] for a in range(3)]
        faces = [length[(a + 1) % 3] * length[(a + 2) % 3] for a in range(3) for _ in (0, 1)]
        for k in range(6):
            s.servo[k, 2] = faces[k]  # the face shrinks as the box closes
        errors = [abs(s.plane_stress(k, faces[k]) / stress - 1) for k in range(6)]
        still = s.kinetic_energy() < 1e-6 * stress * float(np.prod(length))
        if max(errors) < tolerance and still:
            return s
    raise RuntimeError(f"compressed_box: not at {stress:g} Pa within {tolerance:.0%} after "
                       f"{max_steps} steps (face errors {', '.join(f'{e:.1%}' for e in errors)})")
