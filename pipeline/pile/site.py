"""The site model of paper Sec. 4.1.1: a layered soil container, settled, bonded, cached.

The container is three rigid, frictionless walls (bottom and two sides). Each soil layer of
the chosen condition's profile (the site's ``site.toml``) is a horizontal band with its
own disc sizes, density (from Table 1's unit weight) and contact parameters (Table 2 or a
parameter file); a preset with a :class:`Zone` fills each band with fine discs near the
pile's path and coarse ones farther out (:func:`site_regions`). All bands are generated together by radius expansion, settled under
gravity to equilibrium, and the bonded layers (Sec. 4.1.2) get their contact bonds. The
settled state is cached per (condition, preset, seed, parameters) so later runs start at
once.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path


from jackdem.dem import Material, Materials, Simulation, Walls
from jackdem.dem.constants import BOND_GAP_FACTOR, STANDARD_GRAVITY
from jackdem.dem.generate import Region, SizeDistribution, fill_regions
from jackdem.dem.kit.log import LOG

from ..effects import soil_params_with_effects
from ..effects import value as effect_value
from ..field import load_layers, load_profiles
from ..io import write_json
from ..soils import DEFAULT_POROSITY, layer_parameters, soil_sample
from .insitu import K0_TOLERANCE, SEGMENT_M, bring_to_k0, k0_by_layer

GENERATOR_VERSION = "site/1"  # bump when the container recipe changes (invalidates caches)


@dataclass(frozen=True)
class Zone:
    """Fine discs where the pile disturbs the soil, coarse ones farther out.

    The fine zone is ``width_m`` wide, centred on the pile's axis, from the surface to
    ``depth_m`` below it; the preset's (or a layer's) radii fill it. Around it (at the
    sides and below) a ``transition_m`` band has radii between fine and coarse (the
    geometric means of the two ranges), so that no size ratio across a zone boundary lets
    the smaller discs fall through the larger ones' pores (a square pore passes a disc of
    0.41 × the smaller radius of its four; the defaults keep every step under 2). The rest
    of the container has ``coarse_rmin``..``coarse_rmax``. Every zone of a layer keeps the
    layer's porosity, density and contact parameters: PFC's deformability makes the
    contact stiffness independent of disc size.

    ``bore_width_m`` > 0 (issue 23's bore resolution): a band that wide on the axis, as
    deep as the fine zone, has the fine radii × ``bore_radius_factor`` (at least 0.5, so
    that the step to the fine discs stays within the pore-size rule).
    """

    width_m: float
    depth_m: float
    transition_m: float
    coarse_rmin: float
    coarse_rmax: float
    bore_width_m: float = 0.0
    bore_radius_factor: float = 1.0

    def __post_init__(self):
        for name in ("width_m", "depth_m", "transition_m", "coarse_rmin", "coarse_rmax"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"Zone.{name} = {value!r} is out of range: allowed > 0")
        if self.coarse_rmax < self.coarse_rmin:
            raise ValueError(f"Zone coarse radii {self.coarse_rmin!r}..{self.coarse_rmax!r}: "
                             "allowed coarse_rmin <= coarse_rmax")
        b = self.bore_width_m
        if not (isinstance(b, (int, float)) and math.isfinite(b) and 0 <= b < self.width_m):
            raise ValueError(f"Zone.bore_width_m = {b!r} is out of range: allowed 0 (off) "
                             f"to below the fine zone's width {self.width_m} m")
        f = self.bore_radius_factor
        if not (isinstance(f, (int, float)) and math.isfinite(f) and 0.5 <= f <= 1.0):
            raise ValueError(f"Zone.bore_radius_factor = {f!r} is out of range: allowed "
                             "0.5 to 1 (finer discs would fall through the fine ones' pores)")

    @property
    def has_bore(self) -> bool:
        return self.bore_width_m > 0 and self.bore_radius_factor < 1.0

    def transition_radii(self, rmin: float, rmax: float) -> tuple[float, float]:
        return math.sqrt(rmin * self.coarse_rmin), math.sqrt(rmax * self.coarse_rmax)


@dataclass(frozen=True)
class Preset:
    """Container size, particle scale and default loading of a pile run."""

    name: str
    width_m: float
    depth_m: float
    rmin: float
    rmax: float
    penetration_m: float
    speed: float
    density_scale: float
    snapshot_depths: tuple[float, ...]
    porosity: float = DEFAULT_POROSITY
    note: str = ""
    #: per-layer radii overriding (rmin, rmax): ((layer key, rmin, rmax), ...)
    layer_radii: tuple[tuple[str, float, float], ...] = ()
    #: fine discs near the pile, coarse farther out (None: one size everywhere)
    zone: Zone | None = None

    def radii(self, key: str) -> tuple[float, float]:
        for name, rmin, rmax in self.layer_radii:
            if name == key:
                return rmin, rmax
        return self.rmin, self.rmax

    def for_site(self, site) -> "Preset":
        """The preset for ``site``'s pile: container width and zone widths scaled by its
        diameter over the reference pile's (the presets are drawn for paper Sec. 2.3's
        180 mm pipe; the same preset at Xi'an is unchanged), the site's container width
        where it gives one, the fine radii of layers whose site data name them, and the
        site's model speed and density scale where it gives them."""
        scale = site.pile.scale
        width = site.container_width_m or self.width_m * scale
        zone = self.zone
        if zone is not None and scale != 1.0:
            zone = replace(zone, width_m=zone.width_m * scale,
                           transition_m=zone.transition_m * scale,
                           bore_width_m=zone.bore_width_m * scale)
        radii = tuple((s.key, *s.radii) for s in site.layers.values() if s.radii)
        speed = site.pile.model_speed_m_per_s or self.speed
        scale_m = site.pile.model_density_scale or self.density_scale
        if (width == self.width_m and zone is self.zone and not radii
                and speed == self.speed and scale_m == self.density_scale):
            return self
        return replace(self, width_m=width, zone=zone, layer_radii=radii, speed=speed,
                       density_scale=scale_m)

    def with_layer_radii(self, layer_radii, site=None) -> "Preset":
        """A copy with per-layer radii (over the preset's own); checks keys and values."""
        from ..field import layer_key
        if not layer_radii:
            return self
        checked = [r for r in self.layer_radii
                   if r[0] not in {layer_key(n, site) for n, _, _ in layer_radii}]
        for name, rmin, rmax in layer_radii:
            key = layer_key(name, site)
            if not (0 < rmin <= rmax <= 0.2):
                raise ValueError(f"layer radii for {key}: rmin = {rmin!r}, rmax = {rmax!r}; "
                                 "allowed 0 < rmin <= rmax <= 0.2 m")
            checked.append((key, float(rmin), float(rmax)))
        return replace(self, layer_radii=tuple(checked))


#: the zones of ``quick``: set from the bore (six fine discs across) and the pore-size
#: rule, then checked against ``paper`` on two seeds per condition (README "Zoned site",
#: benchmarks/zoned_vs_paper.py)
QUICK_ZONE = Zone(width_m=0.6, depth_m=6.6, transition_m=0.15, coarse_rmin=0.030,
                  coarse_rmax=0.050)
#: ``quick`` with half-size discs (5–9 mm) in a 0.3 m band on the axis: 11.7 across the
#: 164 mm bore instead of the paper's 5.9 (issue 23's bore-resolution variant)
QUICK_BORE_ZONE = replace(QUICK_ZONE, bore_width_m=0.3, bore_radius_factor=0.5)

PRESETS = {
    "test": Preset("test", 1.0, 2.0, 0.012, 0.020, 1.0, 0.1, 100.0, (0.5, 1.0),
                   note="~2,000 discs, 1 m × 2 m; for tests and trying things"),
    "quick": Preset("quick", 2.8, 10.0, 0.010, 0.018, 6.0, 0.02, 100.0,
                    (1.0, 2.0, 3.0, 4.0, 5.0, 6.0), zone=QUICK_ZONE,
                    note="~9,600 discs in 2.8 m × 10 m, zoned: the paper's 10–18 mm within "
                         "0.3 m of the pile axis and to 6.6 m deep, 30–50 mm farther out"),
    "quick-bore": Preset("quick-bore", 2.8, 10.0, 0.010, 0.018, 6.0, 0.02, 100.0,
                         (1.0, 2.0, 3.0, 4.0, 5.0, 6.0), zone=QUICK_BORE_ZONE,
                         note="quick with 5–9 mm discs within 0.15 m of the pile axis to "
                              "6.6 m deep (12 across the bore, the paper 6): ~17,300 discs, "
                              "about 4–5× a quick run"),
    "coarse": Preset("coarse", 2.8, 10.0, 0.019, 0.033, 6.0, 0.02, 100.0,
                     (1.0, 2.0, 3.0, 4.0, 5.0, 6.0),
                     note="~10,500 discs of 19–33 mm everywhere (the quick preset before the "
                          "zoned site; only ~3 discs span the bore)"),
    "paper": Preset("paper", 2.8, 10.0, 0.010, 0.018, 6.0, 0.02, 100.0,
                    (1.0, 2.0, 3.0, 4.0, 5.0, 6.0),
                    note="~36,300 discs of 10–18 mm in 2.8 m × 10 m, as in paper Sec. 4.1.1"),
}


@dataclass
class Site:
    """A settled container: the simulation plus what each material id means."""

    sim: Simulation
    layers: list[dict]  # profile rows present in the container (key, top_m, bottom_m, id)
    surface_y: float
    width_m: float
    info: dict = field(default_factory=dict)


def preset(name: str) -> Preset:
    if name not in PRESETS:
        raise ValueError(f"preset = {name!r} is unknown: allowed {', '.join(PRESETS)}")
    return PRESETS[name]


#: a shifted boundary never thins a layer below this (m)
MIN_LAYER_THICKNESS_M = 0.1


def profile_in_container(condition: str, depth_m: float, effects: dict | None = None
                         ) -> list[dict]:
    """The condition's layers cut at the container depth, with the layer-boundary
    offsets of ``effects`` (boundary k is the k-th from the top; positive is deeper)."""
    profiles = load_profiles()
    if condition not in profiles:
        raise ValueError(f"condition = {condition!r} is unknown: allowed "
                         f"{', '.join(sorted(profiles))}")
    layers = [dict(layer) for layer in profiles[condition]]
    for k in range(1, len(layers)):
        if k > 3:
            break
        shift = effect_value(effects, "layer_boundary_offset", f"boundary_{k}_m")
        if shift:
            z = layers[k]["top_m"] + shift
            z = max(z, layers[k - 1]["top_m"] + MIN_LAYER_THICKNESS_M)
            z = min(z, layers[k]["bottom_m"] - MIN_LAYER_THICKNESS_M)
            layers[k - 1]["bottom_m"] = layers[k]["top_m"] = z
    out = []
    for layer in layers:
        if layer["top_m"] >= depth_m:
            break
        out.append({"key": layer["key"], "top_m": float(layer["top_m"]),
                    "bottom_m": float(min(layer["bottom_m"], depth_m))})
    return out


def site_materials(layers: list[dict], params_file=None, porosity: float = DEFAULT_POROSITY,
                   effects: dict | None = None) -> tuple[Materials, list[dict], int]:
    """Materials: one per layer (ids 0..), then the container wall. Returns also each
    layer's parameter source and whether it is bonded. The soil-level effects (rolling
    resistance, bond strength ratio) act here, before the site settles."""
    items, laws, meta = [], [], []
    for layer in layers:
        params, source = layer_parameters(layer["key"], params_file)
        bonded = soil_sample(layer["key"], params, porosity=porosity).bonded
        params = soil_params_with_effects(params, bonded, effects, layer["key"])
        sample = soil_sample(layer["key"], params, porosity=porosity)
        items.append(sample.material)
        laws.append(sample.law)
        meta.append({"key": layer["key"], "parameters": params, "parameter_source": source,
                     "bonded": sample.bonded, "density": sample.material.density})
    wall = Material("container wall", density=7850.0, emod=max(m.emod for m in items),
                    kratio=1.0, fric=0.0)
    # the container wall is linear: where it meets a soil, the linear family's rule gives
    # the features both have (no bonds, no rolling at a rigid frictionless wall)
    materials = Materials(items + [wall], laws=laws + ["linear"])
    wall_id = len(items)
    for k, mat in enumerate(items):
        # a rigid wall touching a soil disc: PFC ball–wall stiffness uses the soil's emod
        materials.set_pair(k, wall_id, emod=mat.emod, kratio=mat.kratio)
    return materials, meta, wall_id


def container_walls(width: float, height: float, wall_id: int, materials,
                    segment_m: float | None = None) -> Walls:
    """The bottom and two side walls. ``segment_m``: side walls in pieces of about that
    height up to ``height``, each a wall group of its own (so each can be servoed: the
    in-situ stress state, :mod:`.insitu`), then one piece above; None: one piece each."""
    walls = Walls.empty()
    top = 1.5 * height  # side walls rise above the surface: heaved soil stays inside
    walls.add_group([((0.0, 0.0), (width, 0.0))], wall_id, materials)
    if segment_m is None:
        walls.add_group([((width, 0.0), (width, top))], wall_id, materials)
        walls.add_group([((0.0, top), (0.0, 0.0))], wall_id, materials)
        return walls
    n = max(1, int(math.ceil(height / segment_m - 1e-9)))
    ys = [height * k / n for k in range(n + 1)] + [top]
    for y0, y1 in zip(ys[:-1], ys[1:]):
        walls.add_group([((width, y0), (width, y1))], wall_id, materials)
    for y0, y1 in zip(ys[:-1], ys[1:]):
        walls.add_group([((0.0, y1), (0.0, y0))], wall_id, materials)
    return walls


def preset_fields(spec: Preset) -> dict:
    """The preset's contents as a dict, as caches, run.json, checkpoints and stored runs
    know them: a zone without a bore band has no bore fields, as before the band existed
    (so their keys and resume checks stay valid)."""
    out = asdict(spec)
    if spec.zone is not None and not spec.zone.has_bore:
        for name in ("bore_width_m", "bore_radius_factor"):
            out["zone"].pop(name, None)
    return out


def cache_key(condition: str, spec: Preset, seed: int, meta: list[dict],
              layers: list[dict], k0_factor: float = 0.0) -> str:
    """Hash of everything the settled container depends on: recipe, condition, preset,
    seed, each layer's parameters and its depths (profiles.json or shifted), and the
    in-situ stress state it was brought to (only when one was: older keys stay valid)."""
    depths = [(layer["key"], layer["top_m"], layer["bottom_m"]) for layer in layers]
    # the parameters count, not the name of the file they came from
    meta = [{k: v for k, v in m.items() if k != "parameter_source"} for m in meta]
    recipe = {"v": GENERATOR_VERSION, "condition": condition, "preset": preset_fields(spec),
              "seed": int(seed), "layers": meta, "depths": depths}
    if k0_factor:
        recipe["in_situ"] = {"k0_factor": float(k0_factor), "segment_m": SEGMENT_M,
                             "tolerance": K0_TOLERANCE}
    text = json.dumps(recipe, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def default_cache_dir() -> Path:
    return Path(os.environ.get("JACKDEM_CACHE", "jackdem-out/cache"))


def build_site(condition: str, spec: Preset, seed: int = 0, params_file=None,
               cache_dir: Path | None = None, threads: int | None = None, progress=None,
               settle_ratio: float = 1e-3, max_settle_steps: int = 400_000,
               effects: dict | None = None) -> Site:
    """Generate (or load from the cache) the settled, bonded container."""
    layers = profile_in_container(condition, spec.depth_m, effects)
    materials, meta, wall_id = site_materials(layers, params_file, spec.porosity, effects)
    for k, layer in enumerate(layers):
        layer["material"] = k
        layer["bonded"] = meta[k]["bonded"]
        layer["unit_weight_kN_m3"] = float(load_layers().loc[layer["key"],
                                                             "unit_weight_kN_m3"])
    k0_factor = effect_value(effects, "in_situ_stress", "k0_factor")
    key = cache_key(condition, spec, seed, meta, layers, k0_factor)
    cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = cache_dir / f"settled-{condition}-{spec.name}-s{seed}-{key}.npz"
    # what bringing the container to K0 did cannot be measured again from the result
    in_situ_file = path.with_suffix(".in_situ.json")
    info = {"cache_file": path.name, "cache_key": key, "layers": meta,
            "generator": GENERATOR_VERSION}
    sim = None
    if path.is_file():
        from jackdem.dem.checkpoint import CheckpointError
        try:
            sim = Simulation.load(path)
            sim.threads = threads
            info["from_cache"] = True
        except CheckpointError as exc:  # a cache is disposable: make it again
            LOG.warning(f"{exc}; the settled site is generated again")
            path.unlink(missing_ok=True)
    if sim is not None and k0_factor and not in_situ_file.is_file():
        sim = None  # a K0 site whose record of the K0 step is lost: made again
    if sim is None:
        sim = _generate(layers, spec, seed, materials, wall_id, threads, progress,
                        settle_ratio, max_settle_steps, info,
                        segment_m=SEGMENT_M if k0_factor else None)
        if k0_factor:
            surface = _surface(sim, spec.width_m)
            record = bring_to_k0(sim, layers, surface, spec.width_m, k0_factor,
                                 progress=progress)
            sim.time, sim.step = 0.0, 0
            write_json(in_situ_file, record)
        sim.save(path)
        info["from_cache"] = False
    info["bonds"] = sim.bond_count
    surface = _surface(sim, spec.width_m)
    if k0_factor:
        info["in_situ"] = json.loads(in_situ_file.read_text())
    else:
        # the settled state's K0, measured on every site (issue 23: report it first)
        info["in_situ"] = {"k0_factor": 0.0, "settled": k0_by_layer(sim, layers, surface,
                                                                    spec.width_m)}
    return Site(sim, layers, surface, spec.width_m, info)


def _generate(layers, spec, seed, materials, wall_id, threads, progress, settle_ratio,
              max_settle_steps, info, segment_m: float | None = None) -> Simulation:
    t0 = time.perf_counter()
    height, width = spec.depth_m, spec.width_m
    regions = site_regions(layers, spec)
    walls = container_walls(width, height, wall_id, materials, segment_m)
    domain = (-width, -0.5 * height, 2 * width, 2 * height)
    sim = fill_regions(regions, walls, materials, seed=seed, threads=threads,
                       progress=progress, domain=domain, max_relax_steps=2000)
    t_fill = time.perf_counter() - t0
    sim.gravity = (0.0, -STANDARD_GRAVITY)
    settled = sim.relax(ratio=settle_ratio, max_steps=max_settle_steps, progress=progress)
    bonded = [layer["material"] for layer in layers if layer["bonded"]]
    gap = BOND_GAP_FACTOR * float(sim.particles.radius.min())
    bonds = sim.install_bonds(gap=gap, materials=bonded) if bonded else 0
    info.update({"generation_seconds": t_fill, "settle_seconds": time.perf_counter() - t0
                 - t_fill, "settle_steps": sim.step, "settled": bool(settled),
                 "settle_ratio": sim.unbalanced_force_ratio(), "bonds_installed": bonds,
                 "particles": sim.particles.n})
    sim.time, sim.step = 0.0, 0
    return sim


#: a zone boundary this close to a layer boundary (m) moves onto it: no thin slivers
SNAP_M = 0.1


def site_regions(layers: list[dict], spec: Preset) -> list[Region]:
    """The boxes that radius expansion fills: one per layer, or with ``spec.zone`` each
    layer cut into its fine, transition and coarse parts (neighbouring boxes of one kind
    merged). Depths are below the container top, the pile axis at mid-width."""
    height, width = spec.depth_m, spec.width_m
    zone = spec.zone
    if zone is None:
        return [Region((0.0, height - layer["bottom_m"], width, height - layer["top_m"]),
                       spec.porosity, SizeDistribution.uniform(*spec.radii(layer["key"])),
                       layer["material"]) for layer in layers]
    cx, half, t = 0.5 * width, 0.5 * zone.width_m, zone.transition_m
    if cx - half - t <= 0.0:
        raise ValueError(f"zone width {zone.width_m} m + 2 × transition {t} m does not fit "
                         f"in the {width} m container")
    bore = 0.5 * zone.bore_width_m if zone.has_bore else 0.0
    xs = sorted({0.0, cx - half - t, cx - half, cx + half, cx + half + t, width}
                | ({cx - bore, cx + bore} if bore else set()))
    boundaries = [layer["bottom_m"] for layer in layers]
    breaks = []
    for b in (zone.depth_m, zone.depth_m + t):
        near = min(boundaries, key=lambda z: abs(z - b))
        breaks.append(near if abs(near - b) < SNAP_M else b)
    fine_bottom, trans_bottom = breaks
    if trans_bottom <= fine_bottom:  # both snapped onto one boundary: keep the band
        trans_bottom = fine_bottom + t
        breaks[1] = trans_bottom

    def kind(xm: float, dm: float) -> str:
        if abs(xm - cx) < bore and dm < fine_bottom:
            return "bore"
        if abs(xm - cx) < half and dm < fine_bottom:
            return "fine"
        if abs(xm - cx) < half + t and dm < trans_bottom:
            return "transition"
        return "coarse"

    regions = []
    for layer in layers:
        fine = spec.radii(layer["key"])
        radii = {"fine": fine, "bore": tuple(zone.bore_radius_factor * r for r in fine),
                 "transition": zone.transition_radii(*fine),
                 "coarse": (zone.coarse_rmin, zone.coarse_rmax)}
        top, bottom = layer["top_m"], layer["bottom_m"]
        ds = sorted({top, bottom} | {b for b in breaks if top < b < bottom})
        for d0, d1 in zip(ds[:-1], ds[1:]):
            runs = []  # [kind, x0, x1] merged along the row
            for x0, x1 in zip(xs[:-1], xs[1:]):
                k = kind(0.5 * (x0 + x1), 0.5 * (d0 + d1))
                if runs and runs[-1][0] == k:
                    runs[-1][2] = x1
                else:
                    runs.append([k, x0, x1])
            for k, x0, x1 in runs:
                regions.append(Region((x0, height - d1, x1, height - d0), spec.porosity,
                                      SizeDistribution.uniform(*radii[k]), layer["material"]))
    return regions


def _surface(sim: Simulation, width: float) -> float:
    """Soil surface height (m) across the middle half of the container."""
    from .geometry import soil_surface
    return soil_surface(sim, 0.25 * width, 0.75 * width)
