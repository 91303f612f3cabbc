"""Checkpoint/restore continuation, seeding, sample generation."""
import numpy as np
import pytest

from jackdem.dem import Material, Materials, Simulation
from jackdem.dem.bench import dense_shear_packing
from jackdem.dem.generate import SizeDistribution, radius_expansion


def state(sim):
    p, c = sim.particles, sim.contacts
    return [p.pos, p.vel, p.spin, c.pp_fs, c.pp_j, sim.walls.p1]


def test_restored_run_continues_bit_identically(tmp_path):
    ref = dense_shear_packing(500, seed=4)
    ref.install_bonds()  # no cb strength: installs nothing, but must not break anything
    ref.cycle(600)
    sim = dense_shear_packing(500, seed=4)
    sim.cycle(300)
    sim.save(tmp_path / "state.npz")
    back = Simulation.load(tmp_path / "state.npz")
    assert back.step == 300
    back.cycle(300)
    for a, b in zip(state(ref), state(back)):
        assert np.array_equal(a, b)
    assert back.rebuilds == ref.rebuilds


def test_checkpoint_keeps_bonds_and_servo(tmp_path):
    mats = Materials([Material("clay", density=2000, emod=5e7, kratio=2.0, fric=0.5,
                               cb_tens=1e5, cb_shears=1e5)], laws=["linearcbond"])
    sim = radius_expansion((0, 0, 0.05, 0.1), 0.18, SizeDistribution.uniform(0.002, 0.003),
                           0, mats, seed=1)
    assert sim.install_bonds(gap=1e-6) > 0
    sim.set_servo(2, 1000.0, (0, -1))
    sim.cycle(200)
    sim.save(tmp_path / "b.npz")
    back = Simulation.load(tmp_path / "b.npz")
    assert back.bond_count == sim.bond_count
    assert back.servo.on[2] == 1 and back.servo.target[2] == 1000.0
    sim.cycle(200)
    back.cycle(200)
    assert np.array_equal(sim.particles.pos, back.particles.pos)


def test_same_seed_same_sample_and_porosity():
    mats = Materials([Material(density=2650, emod=5e7, kratio=1.5, fric=0.5)])
    kw = dict(box=(0, 0, 0.1, 0.1), porosity=0.2, sizes=SizeDistribution.uniform(0.002, 0.003),
              material=0, materials=mats)
    a = radius_expansion(seed=11, **kw)
    b = radius_expansion(seed=11, **kw)
    c = radius_expansion(seed=12, **kw)
    assert np.array_equal(a.particles.pos, b.particles.pos)
    assert not np.array_equal(a.particles.pos, c.particles.pos)
    solid = np.sum(np.pi * a.particles.radius**2)
    assert 1 - solid / 0.01 == pytest.approx(0.2, abs=1e-9)
    inside = a.particles.pos
    assert inside.min() > 0 and inside.max() < 0.1


def test_gradation_sampling_follows_mass_fractions(rng):
    sizes = SizeDistribution.gradation([0.002, 0.004, 0.008], [0.0, 0.5, 1.0])
    r = sizes.sample(20000, rng)
    mass = np.pi * r**2
    fine = mass[r < 0.002].sum() / mass.sum()
    assert fine == pytest.approx(0.5, abs=0.02)
    assert r.min() >= 0.001 and r.max() <= 0.004
