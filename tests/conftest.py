import numpy as np
import pytest

from dem import Material, Materials, Particles, Simulation


def pair_sim(material: Material, pos, vel, radius=0.01, dt=None, walls=None, gravity=(0, 0)):
    mats = Materials([material])
    particles = Particles.create(np.asarray(pos, float), radius, 0, mats, vel=vel)
    return Simulation(particles, walls, mats, gravity=gravity, dt=dt, sort_every=0)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
