"""A disc on an inclined wall: sliding, rolling without slip, rolling resistance."""
import math

import numpy as np
import pytest

from jackdem.dem import FIX_SPIN, Material, Materials, Particles, Simulation, Walls

R = 0.01
G = 9.81
EMOD = 1.0e7


def disc_on_slope(theta_deg, fric, rr_fric=0.0, fix_spin=False):
    th = math.radians(theta_deg)
    mats = Materials([Material(density=2000.0, emod=EMOD, kratio=1.5, fric=fric,
                               rr_fric=rr_fric, damp=0.0)],
                     laws=["rrlinear" if rr_fric > 0 else "linear"])
    length = 2.0
    walls = Walls.empty()
    walls.add_group([((0.0, 0.0), (length * math.cos(th), -length * math.sin(th)))], 0, mats)
    up = np.array([math.sin(th), math.cos(th)])  # outward normal of the slope
    mass = 2000.0 * math.pi * R**2
    overlap = mass * G * math.cos(th) / (2 * EMOD)  # static overlap, kn(wall) = 2·emod
    start = np.array([0.2 * math.cos(th), -0.2 * math.sin(th)]) + (R - overlap) * up
    p = Particles.create(start[None, :], R, 0, mats)
    if fix_spin:
        p.fixity[:] = FIX_SPIN
    sim = Simulation(p, walls, mats, gravity=(0.0, -G), dt=2e-5, sort_every=0)
    return sim, np.array([math.cos(th), -math.sin(th)]), start


def travelled(sim, down, start, seconds):
    sim.cycle(int(round(seconds / sim.dt)))
    return float((sim.particles.pos[0] - start) @ down)


def test_block_slides_only_when_tan_exceeds_fric():
    # rotation locked: a block; tan 20° = 0.364
    sim, down, start = disc_on_slope(20, fric=0.45, fix_spin=True)
    assert abs(travelled(sim, down, start, 0.5)) < 1e-5
    fric, t = 0.25, 0.5
    sim, down, start = disc_on_slope(20, fric=fric, fix_spin=True)
    th = math.radians(20)
    expected = 0.5 * G * (math.sin(th) - fric * math.cos(th)) * t**2
    assert travelled(sim, down, start, t) == pytest.approx(expected, rel=0.01)


def test_disc_rolls_without_slip_at_two_thirds_g_sin():
    t = 0.5
    sim, down, start = disc_on_slope(20, fric=0.5)  # no slip needs fric > tan θ / 3
    expected = 0.5 * (2.0 / 3.0) * G * math.sin(math.radians(20)) * t**2
    assert travelled(sim, down, start, t) == pytest.approx(expected, rel=0.01)
    v = sim.particles.vel[0] @ down
    assert -sim.particles.spin[0] * R == pytest.approx(v, rel=0.01)  # v = ω·r


def test_rolling_resistance_holds_disc_above_threshold():
    # a disc held by rolling resistance needs rr_fric·R·Fn >= Fs·R, i.e. rr_fric >= tan θ
    tan = math.tan(math.radians(10))
    sim, down, start = disc_on_slope(10, fric=0.8, rr_fric=1.2 * tan)
    assert abs(travelled(sim, down, start, 0.5)) < 1e-4
    sim, down, start = disc_on_slope(10, fric=0.8, rr_fric=0.8 * tan)
    assert travelled(sim, down, start, 0.5) > 0.01
