"""Energy and momentum conservation without damping; thread-count independence."""
import numpy as np
import pytest

from jackdem.dem import Material, Materials, Particles, Simulation
from jackdem.dem.generate import _place_without_overlap, box_walls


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
    assert sim.rebuilds > 1  # the discs moved far enough to need new neighbour lists


def test_same_results_for_one_and_two_threads():
    from jackdem.dem.bench import dense_shear_packing

    runs = []
    for threads in (1, 2):
        sim = dense_shear_packing(600, seed=3, threads=threads)
        sim.block_rows = 97  # several row blocks, so two threads really share the work
        sim.request_rebuild()
        sim.cycle(400)
        assert sim._rows.size - 1 == 8
        runs.append((sim.particles.pos.copy(), sim.particles.vel.copy(), sim.contacts.pp_fs.copy()))
    for a, b in zip(*runs):
        assert np.array_equal(a, b)


def test_one_and_two_threads_agree_with_bonds_rolling_gravity_and_walls(rng):
    """Row blocks run one after another (one thread) or in parallel (two) must give the
    same numbers with every law in play."""
    runs = []
    for threads in (1, 2):
        mats = Materials([Material(density=2000.0, emod=1e6, kratio=1.5, fric=0.5, damp=0.7,
                                   rr_fric=0.2, cb_tens=2e3, cb_shears=2e3)],
                         laws=["rrlinearcbond"])
        radius = np.random.default_rng(5).uniform(0.004, 0.006, 250)
        pos = _place_without_overlap((0, 0, 0.2, 0.2), radius, seed=9)
        p = Particles.create(pos, radius, 0, mats)
        sim = Simulation(p, box_walls(0, 0, 0.2, 0.2, 0, mats), mats, threads=threads,
                         domain=(-5, -5, 5, 5), block_rows=40)
        sim.cycle(3000)  # settle under gravity
        bonds = sim.install_bonds(gap=1e-4)
        sim.set_servo(2, target_stress=2e3, direction=(0.0, -1.0))  # press the lid down
        sim.cycle(2000)
        runs.append((bonds, sim.bond_count, p.pos.copy(), p.vel.copy(), p.spin.copy(),
                     sim.contacts.pp_fs.copy(), sim.contacts.pp_mr.copy(),
                     sim.walls.group_force.copy()))
    assert runs[0][0] > 100 and 0 < runs[0][1] < runs[0][0]  # bonds formed, some broke
    assert np.any(runs[0][6] != 0)  # rolling resistance carried moments
    for a, b in zip(*runs):
        assert np.array_equal(a, b)


def test_row_blocks_sum_the_same_forces_as_one_block():
    """The overflow bookkeeping of the row blocks: from one state, one step with many
    blocks and with a single block must give the same unbalanced forces (to rounding, as
    only the order of the additions differs), and the forces must balance (Newton's third
    law: with no walls and no gravity the pair forces sum to zero)."""
    from jackdem.dem.bench import dense_shear_packing

    forces = []
    for rows in (10**9, 53):
        sim = dense_shear_packing(900, seed=4, threads=2)
        sim.walls.p1[:] += 100.0  # move the box away: pair forces only
        sim.walls.p2[:] += 100.0
        sim.block_rows = rows
        sim.request_rebuild()
        sim.cycle(1)
        forces.append(sim.force.copy())
    assert sim._rows.size - 1 == 20
    scale = np.abs(forces[0]).max()
    assert scale > 0
    assert np.allclose(forces[0], forces[1], rtol=0, atol=1e-12 * scale)
    assert not np.array_equal(forces[0], forces[1])  # another order of additions, really
    assert np.all(np.abs(forces[1].sum(axis=0)) < 1e-9 * scale)
