"""Force balance on walls: settled column, servo-controlled platen."""
import numpy as np
import pytest

from jackdem.dem import Material, Materials
from jackdem.dem.generate import TOP, SizeDistribution, gravity_deposition, radius_expansion


def test_settled_column_bottom_reaction_equals_weight():
    mats = Materials()
    soil = mats.add(Material("soil", density=2650, emod=5e7, kratio=1.5, fric=0.5))
    smooth = mats.add(Material("smooth wall", emod=5e7, fric=0.0))  # no wall friction: no silo
    sim = gravity_deposition((0, 0, 0.12, 0.3), 300, SizeDistribution.uniform(0.003, 0.0045),
                             soil, mats, seed=5, wall_material=smooth, ratio=1e-5)
    weight = float(np.sum(sim.particles.mass) * 9.81)
    assert sim.unbalanced_force_ratio() < 1e-5
    assert -sim.group_force(0)[1] == pytest.approx(weight, rel=0.005)


def test_servo_holds_target_wall_stress():
    mats = Materials()
    soil = mats.add(Material("soil", density=2650, emod=5e7, kratio=1.5, fric=0.5))
    width = 0.1
    sim = radius_expansion((0, 0, width, 0.2), 0.18, SizeDistribution.uniform(0.002, 0.003),
                           soil, mats, seed=2)
    target = 100e3 * width  # 100 kPa on the top platen
    sim.set_servo(TOP, target_stress=100e3, direction=(0, -1), vmax=0.05)
    assert sim.servo.target[TOP] == pytest.approx(target)
    sim.cycle(6000)
    samples = []
    sim.cycle(2000, callback=lambda s: samples.append(s.group_force(TOP)[1]), every=20)
    assert np.mean(samples) == pytest.approx(target, rel=0.01)
    assert np.max(np.abs(np.array(samples) / target - 1)) < 0.05


def test_density_scaling_keeps_real_weight_and_segment_forces_add_up():
    from jackdem.dem import Simulation, Walls

    mats = Materials()
    soil = mats.add(Material("soil", density=2650, emod=5e7, kratio=1.5, fric=0.5))
    smooth = mats.add(Material("smooth wall", emod=5e7, fric=0.0))
    sim = gravity_deposition((0, 0, 0.12, 0.3), 300, SizeDistribution.uniform(0.003, 0.0045),
                             soil, mats, seed=5, wall_material=smooth, ratio=1e-5)
    # replace the floor by a two-segment body: its segments must add up to the group
    walls = Walls.empty()
    walls.add_group([((0, 0), (0.06, 0)), ((0.06, 0), (0.12, 0))], smooth, mats)
    for g in (1, 2, 3):
        walls.add_group([(tuple(sim.walls.p1[g]), tuple(sim.walls.p2[g]))], smooth, mats)
    scaled = Simulation(sim.particles, walls, mats, gravity=sim.gravity, density_scale=100.0,
                        skin=sim.skin, domain=sim.domain)
    assert scaled.relax(ratio=1e-5, max_steps=100_000)
    weight = float(np.sum(sim.particles.mass) * 9.81)  # real mass, not the scaled one
    assert -scaled.group_force(0)[1] == pytest.approx(weight, rel=0.005)
    parts = scaled.wall_force(0) + scaled.wall_force(1)
    assert np.allclose(parts, scaled.group_force(0), rtol=1e-12, atol=1e-9)
    assert scaled.dt == pytest.approx(10.0 * sim.dt, rel=0.3)  # dt grows by √100


def test_convex_corner_of_one_wall_body_gives_one_contact():
    """A disc on the shared vertex of two segments of one group (a pile-tip corner) feels
    one contact force, the same as against a single straight wall at that distance."""
    from jackdem.dem import Particles, Simulation, Walls

    def push(segments, groups):
        mats = Materials()
        soil = mats.add(Material("soil", density=2650, emod=5e7, kratio=1.5, fric=0.0))
        walls = Walls.empty()
        for g in groups:
            walls.add_group([segments[k] for k in g], soil, mats)
        p = Particles.create(np.array([[0.07, 0.07]]), np.array([0.11]), soil, mats)
        sim = Simulation(p, walls, mats, gravity=(0.0, 0.0), dt=1e-6)
        sim.cycle(1)
        return sum(sim.group_force(g) for g in range(walls.ngroups))

    corner = [((-1.0, 0.0), (0.0, 0.0)), ((0.0, 0.0), (0.0, -1.0))]
    one_body = push(corner, [[0, 1]])
    two_bodies = push(corner, [[0], [1]])  # separate bodies: two real contacts
    distance = np.hypot(0.07, 0.07)
    kn = 2 * 5e7  # ball–wall: A = 2r, L = r
    expected = kn * (0.11 - distance) * np.array([-1, -1]) / np.sqrt(2)
    assert one_body == pytest.approx(expected, rel=1e-3)
    assert two_bodies == pytest.approx(2 * expected, rel=1e-3)
