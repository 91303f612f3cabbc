"""Average stress in a window against the stress the walls apply (divergence theorem)."""
import pytest

from jackdem.dem import Material, Materials
from jackdem.dem.generate import SizeDistribution, radius_expansion
from jackdem.dem.measure import window_stress


@pytest.fixture(scope="module")
def packed_box():
    mats = Materials([Material("s", density=2600.0, emod=5e7, kratio=1.5, fric=0.5, damp=0.7)])
    sim = radius_expansion((0, 0, 0.4, 0.3), 0.16, SizeDistribution.uniform(0.004, 0.007), 0,
                           mats, seed=3)
    sim.relax(ratio=1e-5, max_steps=100_000)
    return sim


def test_whole_box_stress_equals_wall_stress(packed_box):
    sim = packed_box
    force = sim.walls.group_force  # on the walls: 0 bottom, 1 right, 2 top, 3 left
    sxx_walls = 0.5 * (force[1, 0] - force[3, 0]) / 0.3
    syy_walls = 0.5 * (force[2, 1] - force[0, 1]) / 0.4
    assert sxx_walls > 1e5 and syy_walls > 1e5  # a really compressed packing
    s = window_stress(sim, (0, 0, 0.4, 0.3))
    assert s["discs"] == sim.particles.n
    assert s["sxx"] == pytest.approx(sxx_walls, rel=1e-3)
    assert s["syy"] == pytest.approx(syy_walls, rel=1e-3)
    assert abs(s["sxy"]) < 0.02 * s["sxx"]


def test_interior_window_sees_the_same_stress_roughly(packed_box):
    s = window_stress(packed_box, (0.1, 0.075, 0.3, 0.225))
    whole = window_stress(packed_box, (0, 0, 0.4, 0.3))
    assert 0.2 * packed_box.particles.n < s["discs"] < 0.3 * packed_box.particles.n
    assert s["sxx"] == pytest.approx(whole["sxx"], rel=0.15)
    assert s["syy"] == pytest.approx(whole["syy"], rel=0.15)


def test_window_must_be_a_box(packed_box):
    with pytest.raises(ValueError, match="window box"):
        window_stress(packed_box, (0.3, 0, 0.1, 0.2))
