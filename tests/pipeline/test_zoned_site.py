"""The zoned site: fine discs near the pile's path, a graded band, coarse discs outside.

Checks the layout (the boxes tile the container, each kind where it belongs, size steps
that no disc can fall through), that the settled discs stay in their zones, that every
zone of a layer has the layer's density, and that the vertical stress does not jump at
the zone boundary.
"""
import math
from dataclasses import replace

import numpy as np
import pytest

from jackdem.dem.measure import window_stress
from jackdem.pipeline.pile.site import PRESETS, Zone, build_site, profile_in_container, site_regions

# the test container (1 m × 2 m) with a zone: fine 12–20 mm discs within 0.15 m of the
# axis to 1.3 m deep, a 0.1 m band, 30–45 mm discs outside
ZONE = Zone(width_m=0.3, depth_m=1.3, transition_m=0.1, coarse_rmin=0.030, coarse_rmax=0.045)
SPEC = replace(PRESETS["test"], name="test-zoned", zone=ZONE)


def layers_of(condition, spec):
    layers = profile_in_container(condition, spec.depth_m)
    for k, layer in enumerate(layers):
        layer["material"] = k
    return layers


def test_regions_tile_the_container_and_sit_where_they_belong():
    spec = PRESETS["quick"]
    layers = layers_of("a", spec)
    regions = site_regions(layers, spec)
    area = sum((r.box[2] - r.box[0]) * (r.box[3] - r.box[1]) for r in regions)
    assert area == pytest.approx(spec.width_m * spec.depth_m)
    cx, zone = 0.5 * spec.width_m, spec.zone
    for r in regions:
        x0, y0, x1, y1 = r.box
        xm, depth = 0.5 * (x0 + x1), spec.depth_m - 0.5 * (y0 + y1)
        if r.sizes.rmax <= spec.rmax:  # fine
            assert abs(xm - cx) < 0.5 * zone.width_m and depth < zone.depth_m
        elif r.sizes.rmin >= zone.coarse_rmin:  # coarse
            assert abs(xm - cx) > 0.5 * zone.width_m or depth > zone.depth_m
    fine = site_regions(layers, replace(spec, zone=None))
    assert len(fine) == len(layers)


def test_no_size_step_lets_the_smaller_discs_through():
    # a square pore of four discs of radius R passes a disc of (√2 − 1)·R
    zone = PRESETS["quick"].zone
    fine = PRESETS["quick"].rmin, PRESETS["quick"].rmax
    mid = zone.transition_radii(*fine)
    assert fine[1] < mid[1] < zone.coarse_rmax and fine[0] < mid[0] < zone.coarse_rmin
    assert (math.sqrt(2) - 1) * mid[0] < fine[0]
    assert (math.sqrt(2) - 1) * zone.coarse_rmin < mid[0]


def test_zone_checks_its_fields():
    with pytest.raises(ValueError, match="Zone.width_m"):
        Zone(width_m=0.0, depth_m=1, transition_m=0.1, coarse_rmin=0.03, coarse_rmax=0.04)
    with pytest.raises(ValueError, match="coarse_rmin <= coarse_rmax"):
        Zone(width_m=0.3, depth_m=1, transition_m=0.1, coarse_rmin=0.05, coarse_rmax=0.04)
    with pytest.raises(ValueError, match="does not fit"):
        site_regions(layers_of("a", SPEC), replace(SPEC, zone=replace(ZONE, width_m=0.9)))


def test_pile_may_not_reach_the_coarse_discs():
    from jackdem.pipeline.pile.jacking import JackingConfig
    with pytest.raises(ValueError, match="reaches the coarse discs"):
        JackingConfig(preset="quick", depth=6.5)


@pytest.fixture(scope="module")
def settled(tmp_path_factory):
    return build_site("a", SPEC, seed=0, cache_dir=tmp_path_factory.mktemp("cache"))


def test_settled_discs_stay_in_their_zones_with_the_layer_density(settled):
    sim, cx = settled.sim, 0.5 * SPEC.width_m
    p = sim.particles
    depth = settled.surface_y - p.pos[:, 1]
    off = np.abs(p.pos[:, 0] - cx)
    mid = ZONE.transition_radii(SPEC.rmin, SPEC.rmax)
    fine = p.radius < mid[0]  # the ranges touch: count only discs of one zone's sizes
    coarse = p.radius > mid[1]
    assert fine.sum() > 300 and coarse.sum() > 100
    # fine discs inside the fine zone (to within one coarse disc), coarse ones outside
    assert np.all(off[fine] < 0.5 * ZONE.width_m + 2 * ZONE.coarse_rmax)
    assert np.all(depth[fine] < ZONE.depth_m + 2 * ZONE.coarse_rmax)
    assert not np.any((off[coarse] < 0.5 * ZONE.width_m - 2 * SPEC.rmax)
                      & (depth[coarse] < ZONE.depth_m - 2 * SPEC.rmax))
    # every zone of a layer: that layer's density
    for layer in settled.layers:
        mine = p.material == layer["material"]
        density = p.mass[mine] / (math.pi * p.radius[mine] ** 2)
        assert np.allclose(density, sim.materials[layer["material"]].density, rtol=1e-12)
        assert (mine & fine).any() and (mine & coarse).any()


def test_vertical_stress_is_continuous_across_the_zone_boundary(settled):
    """σyy at 0.3–1.1 m depth: the fine zone and the coarse zones beside it agree, and
    both are near the geostatic γ·z (loosely: settling compacts the packing somewhat)."""
    sim, cx, top = settled.sim, 0.5 * SPEC.width_m, settled.surface_y
    sim.cycle(1)
    y0, y1 = top - 1.1, top - 0.3
    inner = window_stress(sim, (cx - 0.15, y0, cx + 0.15, y1))["syy"]
    outer = 0.5 * (window_stress(sim, (0.03, y0, 0.3, y1))["syy"]
                   + window_stress(sim, (0.7, y0, 0.97, y1))["syy"])
    geostatic = settled.layers[0]["unit_weight_kN_m3"] * 1e3 * 0.7
    assert inner == pytest.approx(outer, rel=0.15)
    assert inner == pytest.approx(geostatic, rel=0.4)
    assert outer == pytest.approx(geostatic, rel=0.4)


def test_lab_properties_do_not_depend_on_disc_size():
    """Why a layer may keep its contact parameters in every zone: with PFC's deformability
    stiffness (kn = A·E/L) the lab tests have no length scale but the disc size, so a
    specimen of discs twice as large (a power of two: every length, mass and timestep
    scales exactly in floating point) gives the same c, φ, Es and E50 to the last bit."""
    from jackdem.calib.evaluate import evaluate
    from jackdem.pipeline.soils import layer_parameters, soil_sample

    params, _ = layer_parameters("filling_sand", "field_data/calibration/table2.json")
    results = [evaluate(soil_sample("filling_sand", params, n=150, rmin=0.010 * k,
                                    rmax=0.018 * k), seed=0) for k in (1.0, 2.0)]
    fine, coarse = ((r.c_kPa, r.phi_deg, r.es_MPa, r.e50_MPa) for r in results)
    assert fine == coarse
    assert 10.0 < fine[1] < 40.0 and fine[2] > 1.0  # a real result, not NaNs


BORE = replace(ZONE, bore_width_m=0.1, bore_radius_factor=0.5)


def test_bore_band_has_the_finer_discs_on_the_axis_only():
    """Issue 23's bore resolution: the ``quick-bore`` band (0.3 m on the axis, as deep as
    the fine zone) has half the fine radii; the boxes still tile the container, and
    nothing outside the band gets them."""
    spec = PRESETS["quick-bore"]
    zone, cx = spec.zone, 0.5 * spec.width_m
    regions = site_regions(layers_of("a", spec), spec)
    area = sum((r.box[2] - r.box[0]) * (r.box[3] - r.box[1]) for r in regions)
    assert area == pytest.approx(spec.width_m * spec.depth_m)
    bore = [r for r in regions if r.sizes.rmax <= 0.5 * spec.rmax + 1e-12]
    assert bore and all(r.sizes.rmin == pytest.approx(0.5 * spec.rmin) for r in bore)
    for r in bore:
        x0, y0, x1, y1 = r.box
        assert x0 == pytest.approx(cx - 0.15) and x1 == pytest.approx(cx + 0.15)
        assert spec.depth_m - y0 <= zone.depth_m + 0.1  # the fine zone's bottom (snapped)
    fine_depth = sum(r.box[3] - r.box[1] for r in bore)
    assert fine_depth == pytest.approx(zone.depth_m, abs=0.1)
    # the fine discs still fill the rest of the fine zone, beside the band
    assert any(r.sizes.rmax == pytest.approx(spec.rmax) for r in regions)


def test_bore_band_checks_its_fields_and_keeps_older_cache_keys():
    from jackdem.pipeline.pile.site import cache_key

    with pytest.raises(ValueError, match="bore_radius_factor = 0.4"):
        replace(ZONE, bore_width_m=0.1, bore_radius_factor=0.4)
    with pytest.raises(ValueError, match="bore_width_m = 0.3"):
        replace(ZONE, bore_width_m=0.3, bore_radius_factor=0.5)
    off = replace(SPEC, zone=replace(ZONE, bore_width_m=0.1, bore_radius_factor=1.0))
    assert cache_key("a", off, 0, [], []) == cache_key("a", SPEC, 0, [], [])
    assert cache_key("a", replace(SPEC, zone=BORE), 0, [], []) != cache_key("a", SPEC, 0, [], [])
    # run.json's and the stored runs' record of a preset: unchanged where there is no band
    from jackdem.pipeline.pile.jacking import JackingConfig
    assert "bore_width_m" not in JackingConfig(preset="quick").preset_record()["zone"]
    assert JackingConfig(preset="quick-bore").preset_record()["zone"]["bore_width_m"] == 0.3


def test_settled_bore_discs_stay_in_their_band(tmp_path):
    """Half-size discs beside the fine ones (a radius step of 2, inside the pore-size
    rule) stay in their band while the container settles: at most 1 % stray beyond it by
    more than a fine diameter (2 of 523 did, by about 4), none leave the fine zone or
    sink below it."""
    spec = replace(SPEC, name="test-bore", zone=BORE)
    site = build_site("a", spec, seed=0, cache_dir=tmp_path)
    p = site.sim.particles
    small = p.radius < spec.rmin  # only the band's discs are below the fine minimum
    assert small.sum() > 200
    off = np.abs(p.pos[:, 0] - 0.5 * spec.width_m)
    depth = site.surface_y - p.pos[:, 1]
    assert np.mean(off[small] < 0.5 * BORE.bore_width_m + 2 * spec.rmax) >= 0.99
    assert np.all(off[small] < 0.5 * BORE.width_m)
    assert np.all(depth[small] < BORE.depth_m + 2 * spec.rmax)
