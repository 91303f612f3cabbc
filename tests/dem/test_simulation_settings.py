"""Simulation settings stay valid and current however they are changed."""
import math
from dataclasses import replace

import numba
import numpy as np
import pytest

from jackdem.dem import Material, Materials
from jackdem.dem.generate import SizeDistribution, radius_expansion


def small_sim(threads=None):
    mats = Materials()
    soil = mats.add(Material("soil", density=2650, emod=5e7, kratio=1.5, fric=0.5))
    return radius_expansion((0, 0, 0.05, 0.05), 0.2, SizeDistribution.uniform(0.002, 0.003),
                            soil, mats, seed=1, threads=threads)


@pytest.mark.parametrize("name, value, words", [
    ("density_scale", 0.5, "density_scale = 0.5 is out of range: allowed >= 1"),
    ("safety", 2.0, "safety = 2.0 is out of range"),
    ("gravity", (0.0, math.nan), "gravity = (0.0, nan): components must be finite"),
])
def test_assigning_a_bad_setting_fails_like_the_constructor(name, value, words):
    sim = small_sim()
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        setattr(sim, name, value)


def test_edited_materials_reach_the_kernels_without_being_told():
    sim = small_sim()
    assert sim._table[2, 0, 0] == pytest.approx(0.5)  # fric of the soil pair
    sim.materials.set_pair(0, 0, fric=0.1)
    sim.cycle(1)
    assert sim._table[2, 0, 0] == pytest.approx(0.1)
    # a material added and used: the pair table grows with it (no index past its end)
    new = sim.materials.add(Material("stiff", density=2650, emod=2e8, fric=0.3))
    sim.particles.material[:3] = new
    sim.materials.items[0] = replace(sim.materials.items[0], fric=0.4)  # a direct edit
    sim.cycle(10)
    assert sim._table.shape[1] == 2
    assert sim._table[2, 0, new] == pytest.approx(0.3)  # the smaller of 0.4 and 0.3
    assert np.isfinite(sim.particles.pos).all()


def test_threads_none_means_all_cores_not_the_last_setting():
    one = small_sim(threads=1)
    one.cycle(1)
    assert numba.get_num_threads() == 1
    every = small_sim(threads=None)
    every.cycle(1)
    assert numba.get_num_threads() == numba.config.NUMBA_NUM_THREADS
