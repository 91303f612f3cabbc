"""Energy and momentum conservation without damping; thread-count independence."""
import numpy as np
import pytest

from dem import Material, Materials, Particles, Simulation
from dem.generate import _place_without_overlap, box_walls


def gas(rng, fric, walls=True, n=300):
    mats = Materials([Material(density=2000.0, emod=1e6, kratio=1.5, fric=fric, damp=0.0)])
    radius = rng.uniform(0.004, 0.006, n)
    pos = _place_without_overlap((0, 0, 0.25, 0.25), radius, seed=7)
    vel = rng.normal(0.0, 0.2, (n, 2))
    p = Particles.create(pos, radius, 0, mats, vel=vel, spin=rng.normal(0, 5, n))
    w = box_walls(0, 0, 0.25, 0.25, 0, mats) if walls else None
    return Simulation(p, w, mats, gravity=(0, 0), domain=(-5, -5, 5, 5))


def test_energy_conserved_without_damping(rng):
    sim = gas(rng, fric=0.0)
    sim.rebuild()
    sim.set_timestep(0.2 * sim.critical_timestep())
    e0 = sim.kinetic_energy() + sim.strain_energy()
    sim.cycle(10_000)
    e1 = sim.kinetic_energy() + sim.strain_energy()
    assert sim.rebuilds > 5  # the discs really moved and met
    assert abs(e1 / e0 - 1) < 1e-3


def test_momentum_conserved_in_free_cluster(rng):
    sim = gas(rng, fric=0.5, walls=False)
    p = sim.particles

    def angular(s):
        q = s.particles
        return float(np.sum(q.mass * (q.pos[:, 0] * q.vel[:, 1] - q.pos[:, 1] * q.vel[:, 0]))
                     + np.sum(q.inertia * q.spin))

    p0, l0 = sim.momentum(), angular(sim)
    sim.cycle(5_000)
    scale = np.sum(p.mass * np.hypot(*p.vel.T))
    assert np.all(np.abs(sim.momentum() - p0) < 1e-10 * scale)
    assert angular(sim) == pytest.approx(l0, abs=1e-9 * scale)
    assert sim.contact_count() >= 0 and sim.rebuilds > 1


def test_same_results_for_one_and_two_threads():
    from dem.bench import dense_shear_packing

    runs = []
    for threads in (1, 2):
        sim = dense_shear_packing(600, seed=3, threads=threads)
        sim.cycle(400)
        runs.append((sim.particles.pos.copy(), sim.particles.vel.copy(), sim.contacts.pp_fs.copy()))
    for a, b in zip(*runs):
        assert np.array_equal(a, b)
