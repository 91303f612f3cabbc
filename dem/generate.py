"""Sample generation: size distributions, radius expansion, gravity deposition.

* :func:`radius_expansion` fills a walled rectangle to a target porosity: random centres,
  radii grown in stages from a fraction of their final size while frictionless contacts
  push the discs apart, then relaxation to a small mean unbalanced-force ratio (the
  "expanded radius method" of PFC users; Itasca, PFC 6 ``ball distribute``).
* :func:`gravity_deposition` rains discs from a loose lattice into an open box and lets
  them settle under gravity to equilibrium.

Both return a :class:`~dem.simulation.Simulation` whose box walls are groups
0 = bottom, 1 = right, 2 = top, 3 = left (for deposition the lid is far above the discs).
"""
# Imported as jackdem.dem (since the namespace move). Numba's on-disk cache (cache=True)
# pickles references by module name, and keys its entries on this file's size and
# time, so this line also retires caches made under the old bare name `dem`.

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from .constants import STANDARD_GRAVITY
from .materials import Materials
from .simulation import Simulation
from .state import Particles, Walls

BOTTOM, RIGHT, TOP, LEFT = 0, 1, 2, 3


@dataclass(frozen=True)
class SizeDistribution:
    """Disc radii: ``uniform`` in [rmin, rmax], or a ``gradation`` table.

    A gradation gives sieve diameters (m, ascending) and the mass fraction passing each
    (0..1, non-decreasing, last = 1); within a class radii are uniform, and the number of
    discs per class follows its mass fraction divided by its mean disc area.
    """

    rmin: float = 0.0
    rmax: float = 0.0
    diameters: tuple[float, ...] = ()
    passing: tuple[float, ...] = ()

    def __post_init__(self):
        if self.diameters:
            d = np.asarray(self.diameters, float)
            f = np.asarray(self.passing, float)
            if d.size < 2 or d.size != f.size:
                raise ValueError("SizeDistribution.diameters and .passing need the same "
                                 f"length >= 2, got {d.size} and {f.size}")
            if np.any(d <= 0) or np.any(np.diff(d) <= 0):
                raise ValueError(f"SizeDistribution.diameters = {self.diameters} must be > 0 "
                                 "and strictly ascending")
            if np.any(np.diff(f) < 0) or f[0] < 0 or abs(f[-1] - 1.0) > 1e-9:
                raise ValueError(f"SizeDistribution.passing = {self.passing} must rise from "
                                 ">= 0 to exactly 1")
        else:
            if not (self.rmin > 0 and self.rmax >= self.rmin):
                raise ValueError(f"SizeDistribution rmin = {self.rmin!r}, rmax = {self.rmax!r}"
                                 ": allowed 0 < rmin <= rmax")

    @classmethod
    def uniform(cls, rmin: float, rmax: float) -> "SizeDistribution":
        return cls(rmin=float(rmin), rmax=float(rmax))

    @classmethod
    def gradation(cls, diameters, passing) -> "SizeDistribution":
        return cls(diameters=tuple(map(float, diameters)), passing=tuple(map(float, passing)))

    def _classes(self):
        if not self.diameters:
            return np.array([self.rmin]), np.array([self.rmax]), np.array([1.0])
        r = 0.5 * np.asarray(self.diameters)
        mass = np.diff(np.asarray(self.passing))
        keep = mass > 0
        return r[:-1][keep], r[1:][keep], mass[keep]

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        lo, hi, mass = self._classes()
        mean_area = (hi**3 - lo**3) / (3 * np.maximum(hi - lo, 1e-300))
        mean_area = np.where(hi > lo, mean_area, lo**2)
        weights = mass / mean_area
        cls = rng.choice(lo.size, size=n, p=weights / weights.sum())
        return lo[cls] + (hi[cls] - lo[cls]) * rng.random(n)

    def mean_area(self) -> float:
        """Expected disc area π·E[r²] (m²)."""
        lo, hi, mass = self._classes()
        r2 = np.where(hi > lo, (hi**3 - lo**3) / (3 * np.maximum(hi - lo, 1e-300)), lo**2)
        w = mass / r2
        return float(math.pi * np.sum(w * r2) / np.sum(w))

    @property
    def r_max(self) -> float:
        return float(self._classes()[1].max())


def box_walls(x0, y0, x1, y1, material: int, materials: Materials) -> Walls:
    """Four single-segment wall groups: 0 bottom, 1 right, 2 top, 3 left."""
    walls = Walls.empty()
    walls.add_group([((x0, y0), (x1, y0))], material, materials)
    walls.add_group([((x1, y0), (x1, y1))], material, materials)
    walls.add_group([((x1, y1), (x0, y1))], material, materials)
    walls.add_group([((x0, y1), (x0, y0))], material, materials)
    return walls


def _check_box(box):
    x0, y0, x1, y1 = map(float, box)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"box = {box!r} must be (x0, y0, x1, y1) with x1 > x0 and y1 > y0")
    return x0, y0, x1, y1


def _frictionless(materials: Materials) -> Materials:
    return Materials([replace(m, fric=0.0, rr_fric=0.0, cb_tens=0.0, cb_shears=0.0, damp=0.7)
                      for m in materials.items], laws=list(materials.laws),
                     law_overrides=dict(materials.law_overrides))


def _lightly_damped(materials: Materials, damp: float) -> Materials:
    # local damping scales gravity down to (1 - damp)·g for a falling disc, so heavy
    # damping makes deposition crawl; settle lightly damped, then relax with the real one
    return Materials([replace(m, damp=min(m.damp, damp)) for m in materials.items],
                     dict(materials.overrides), laws=list(materials.laws),
                     law_overrides=dict(materials.law_overrides))


def radius_expansion(box, porosity: float, sizes: SizeDistribution, material: int,
                     materials: Materials, seed: int = 0, n: int | None = None,
                     wall_material: int | None = None, stages: int = 40,
                     steps_per_stage: int = 100, ratio: float = 1e-3,
                     max_relax_steps: int = 50_000, threads: int | None = None,
                     progress=None) -> Simulation:
    """Fill ``box`` to ``porosity`` (2D void fraction, 0.08–0.6) with discs of ``sizes``.

    With ``n`` given, radii are scaled so exactly ``n`` discs give the porosity; otherwise
    n follows from the box area and the mean disc area. Generation runs frictionless with
    local damping; the returned simulation carries the caller's ``materials`` and has
    zero velocities.
    """
    x0, y0, x1, y1 = _check_box(box)
    materials.check_id(material, "radius_expansion material")
    wall_material = material if wall_material is None else wall_material
    materials.check_id(wall_material, "radius_expansion wall_material")
    walls = box_walls(x0, y0, x1, y1, wall_material, materials)
    return fill_regions([Region((x0, y0, x1, y1), porosity, sizes, material, n)], walls,
                        materials, seed, stages=stages, steps_per_stage=steps_per_stage,
                        ratio=ratio, max_relax_steps=max_relax_steps, threads=threads,
                        progress=progress)


@dataclass(frozen=True)
class Region:
    """A box to fill by radius expansion: porosity, disc sizes, material, optional count."""

    box: tuple[float, float, float, float]
    porosity: float
    sizes: SizeDistribution
    material: int
    n: int | None = None


def fill_regions(regions: list[Region], walls: Walls, materials: Materials, seed: int = 0,
                 stages: int = 40, steps_per_stage: int = 100, ratio: float = 1e-3,
                 max_relax_steps: int = 50_000, threads: int | None = None, progress=None,
                 domain=None) -> Simulation:
    """Radius expansion of several adjacent regions at once (layered samples).

    Each region gets its own discs, placed without overlap inside its box at half size,
    scaled so that the region reaches its porosity; all discs then grow together
    (frictionless, no gravity) inside ``walls``, so the regions press on each other like
    the layers of one deposit. Returns the packed simulation with the caller's
    ``materials``, at rest.
    """
    if not regions:
        raise ValueError("fill_regions needs at least one Region")
    positions, radii, mats = [], [], []
    for k, region in enumerate(regions):
        x0, y0, x1, y1 = _check_box(region.box)
        if not (0.08 <= region.porosity <= 0.6):
            raise ValueError(f"region {k} porosity = {region.porosity!r} is out of range: "
                             "allowed 0.08..0.6")
        materials.check_id(region.material, f"region {k} material")
        # region 0 keeps the seed itself, so a one-region fill matches radius_expansion
        region_seed = int(seed) + 7919 * k
        rng = np.random.default_rng(region_seed)
        solid = (1.0 - region.porosity) * (x1 - x0) * (y1 - y0)
        n = region.n if region.n is not None else int(round(solid / region.sizes.mean_area()))
        if n < 1:
            raise ValueError(f"region {k}: n = {n} discs; the box is too small for the sizes")
        radius = region.sizes.sample(int(n), rng)
        radius *= math.sqrt(solid / np.sum(math.pi * radius**2))
        positions.append(_place_without_overlap((x0, y0, x1, y1), radius * 0.5, region_seed))
        radii.append(radius)
        mats.append(np.full(radius.size, region.material, np.int64))
    pos, radius, material = np.vstack(positions), np.concatenate(radii), np.concatenate(mats)
    start = 0.5
    gen_mats = _frictionless(materials)
    particles = Particles.create(pos, radius * start, material, gen_mats)
    skin = 0.4 * float(radius.mean())
    sim = Simulation(particles, walls, gen_mats, gravity=(0.0, 0.0), threads=threads,
                     skin=skin, domain=domain)
    for s in range(1, stages + 1):
        factor = start + (1.0 - start) * s / stages
        # ident keeps the link to the sampled radius across spatial sorting
        sim.particles.set_radius(radius[sim.particles.ident] * factor, gen_mats)
        sim.request_rebuild()
        sim.cycle(steps_per_stage, progress=progress)
    sim.relax(ratio=ratio, max_steps=max_relax_steps, progress=progress)
    return _finish(sim, materials)


@njit(cache=True)
def _rsa(box, radius, seed, tries):
    """Random sequential addition (largest first) on a cell grid; -1 where it failed."""
    np.random.seed(seed)
    x0, y0, x1, y1 = box[0], box[1], box[2], box[3]
    n = radius.shape[0]
    cell = 2.0 * radius.max()
    ncx = max(1, int((x1 - x0) / cell))
    ncy = max(1, int((y1 - y0) / cell))
    cap = 64
    grid = np.full((ncx * ncy, cap), -1, np.int64)
    fill = np.zeros(ncx * ncy, np.int64)
    pos = np.full((n, 2), np.nan)
    order = np.argsort(-radius)
    for q in range(n):
        i = order[q]
        r = radius[i]
        for _ in range(tries):
            x = x0 + r + (x1 - x0 - 2 * r) * np.random.random()
            y = y0 + r + (y1 - y0 - 2 * r) * np.random.random()
            cx = min(int((x - x0) / cell), ncx - 1)
            cy = min(int((y - y0) / cell), ncy - 1)
            ok = True
            for oy in range(max(cy - 1, 0), min(cy + 2, ncy)):
                for ox in range(max(cx - 1, 0), min(cx + 2, ncx)):
                    c = oy * ncx + ox
                    for s in range(fill[c]):
                        j = grid[c, s]
                        dx = pos[j, 0] - x
                        dy = pos[j, 1] - y
                        if dx * dx + dy * dy < (r + radius[j]) ** 2:
                            ok = False
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok and fill[cy * ncx + cx] < cap:
                c = cy * ncx + cx
                grid[c, fill[c]] = i
                fill[c] += 1
                pos[i, 0] = x
                pos[i, 1] = y
                break
    return pos


def _place_without_overlap(box, radius, seed):
    pos = _rsa(np.asarray(box, np.float64), radius, int(seed) % (2**32), 2000)
    missing = int(np.isnan(pos[:, 0]).sum())
    if missing:
        raise ValueError(f"radius_expansion: could not place {missing} of {radius.size} discs "
                         "without overlap at half size; the porosity is too low for the box")
    return pos


def _finish(sim: Simulation, materials: Materials) -> Simulation:
    """Hand the packed state over to the real materials, at rest, with fresh history."""
    p = sim.particles
    p.vel[:] = 0.0
    p.spin[:] = 0.0
    p.set_radius(p.radius.copy(), materials)
    out = Simulation(p, sim.walls, materials, gravity=sim.gravity, threads=sim.threads,
                     skin=sim.skin, domain=sim.domain)
    out.walls.group_vel[:] = 0.0
    return out


def gravity_deposition(box, n: int, sizes: SizeDistribution, material: int,
                       materials: Materials, seed: int = 0, wall_material: int | None = None,
                       gravity: float = STANDARD_GRAVITY, ratio: float = 1e-3, max_steps: int = 300_000,
                       deposition_damp: float = 0.1,
                       threads: int | None = None, progress=None) -> Simulation:
    """Rain ``n`` discs into the open box (x0, y0, x1, y1) and settle them under gravity.

    Discs start on a jittered lattice above the floor (no overlaps), may stack above y1
    before they settle, fall with local damping ``deposition_damp`` and are finally relaxed
    with the caller's materials (friction, damping) to the mean unbalanced-force ``ratio``.
    """
    x0, y0, x1, y1 = _check_box(box)
    if int(n) != n or n < 1:
        raise ValueError(f"gravity_deposition n = {n!r} must be a whole number >= 1")
    materials.check_id(material, "gravity_deposition material")
    wall_material = material if wall_material is None else wall_material
    rng = np.random.default_rng(seed)
    radius = sizes.sample(int(n), rng)
    pitch = 2.05 * radius.max()
    ncol = int((x1 - x0 - pitch) // pitch) + 1
    if ncol < 1:
        raise ValueError(f"box width {x1 - x0} m is narrower than one disc ({pitch} m)")
    rows = int(math.ceil(n / ncol))
    k = np.arange(n)
    jitter = 0.02 * pitch
    pos = np.column_stack([
        x0 + 0.5 * pitch + (k % ncol) * pitch + rng.uniform(-jitter, jitter, n),
        y0 + 0.5 * pitch + (k // ncol) * pitch + rng.uniform(-jitter, jitter, n)])
    top = y0 + (rows + 1) * pitch
    height = max(top, y1) - y0
    # the lid sits far above the lattice, so the box is open in practice
    walls = box_walls(x0, y0, x1, y0 + 2 * height, wall_material, materials)
    settle_mats = _lightly_damped(materials, deposition_damp)
    particles = Particles.create(pos, radius, material, settle_mats)
    sim = Simulation(particles, walls, settle_mats, gravity=(0.0, -abs(gravity)),
                     threads=threads,
                     domain=(x0 - height, y0 - 0.5 * height, x1 + height, y0 + 3 * height))
    sim.relax(ratio=ratio, max_steps=max_steps, progress=progress)
    out = Simulation(sim.particles, sim.walls, materials, gravity=sim.gravity, threads=threads,
                     skin=sim.skin, domain=sim.domain, contacts=sim.contacts)
    out.relax(ratio=ratio, max_steps=max_steps, progress=progress)
    return out


__all__ = ["SizeDistribution", "Region", "fill_regions", "radius_expansion", "gravity_deposition", "box_walls",
           "BOTTOM", "RIGHT", "TOP", "LEFT"]
