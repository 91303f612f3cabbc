import os
import sys
from pathlib import Path

import numpy as np
import pytest

from jackdem.dem import Material, Materials, Particles, Simulation

# the tests are laid out like the packages (tests/dem, tests/calib, tests/pipeline); the
# helpers they share (analytic_lab, conftest's pair_sim) live here
sys.path.insert(0, str(Path(__file__).resolve().parent))


def pair_sim(material: Material, pos, vel, radius=0.01, dt=None, walls=None, gravity=(0, 0),
             law="linear"):
    mats = Materials([material], laws=[law])
    particles = Particles.create(np.asarray(pos, float), radius, 0, mats, vel=vel)
    return Simulation(particles, walls, mats, gravity=gravity, dt=dt, sort_every=0)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="session", autouse=True)
def settled_site_cache(tmp_path_factory):
    """Settled containers go to a pytest temporary folder, not jackdem-out/cache in the
    folder the suite runs from (a checkout stays clean; runs never share a stale cache)."""
    old = os.environ.get("JACKDEM_CACHE")
    os.environ["JACKDEM_CACHE"] = str(tmp_path_factory.mktemp("jackdem-cache"))
    yield os.environ["JACKDEM_CACHE"]
    if old is None:
        os.environ.pop("JACKDEM_CACHE", None)
    else:
        os.environ["JACKDEM_CACHE"] = old
