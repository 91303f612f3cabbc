"""Bad input gives clear errors; blow-ups stop with where and why."""
import numpy as np
import pytest

from jackdem.dem import Material, Materials, Particles, Simulation, SimulationError, Walls
from jackdem.dem.generate import SizeDistribution


@pytest.mark.parametrize("field,value", [("kratio", 0.0), ("kratio", -1.0), ("fric", -0.1),
                                         ("emod", 0.0), ("damp", 1.5), ("cb_tens", -1.0),
                                         ("density", float("nan"))])
def test_bad_material_names_field_and_range(field, value):
    with pytest.raises(ValueError, match=field) as err:
        Material(**{field: value})
    assert "allowed" in str(err.value)


def test_bad_particles():
    mats = Materials([Material()])
    with pytest.raises(ValueError, match=r"radius\[1\] = -0.1.*allowed > 0"):
        Particles.create([[0, 0], [1, 1]], [0.1, -0.1], 0, mats)
    with pytest.raises(ValueError, match=r"material\[0\] = 3 is an unknown material"):
        Particles.create([[0, 0]], 0.1, 3, mats)
    with pytest.raises(ValueError, match="shape"):
        Particles.create([0, 0, 1], 0.1, 0, mats)


def test_bad_walls_and_settings():
    mats = Materials([Material()])
    w = Walls.empty()
    with pytest.raises(ValueError, match="zero length"):
        w.add_group([((0, 0), (0, 0))], 0, mats)
    with pytest.raises(ValueError, match="Walls.material = 5"):
        w.add_group([((0, 0), (1, 0))], 5, mats)
    p = Particles.create([[0, 0]], 0.01, 0, mats)
    with pytest.raises(ValueError, match="safety"):
        Simulation(p, None, mats, safety=2.0)
    with pytest.raises(ValueError, match="density_scale"):
        Simulation(p, None, mats, density_scale=0.5)
    with pytest.raises(ValueError, match="rmin"):
        SizeDistribution.uniform(0.0, 1.0)


def test_escaping_particle_stops_run_with_message():
    mats = Materials([Material(damp=0.0)])
    p = Particles.create([[0, 0]], 0.01, 0, mats, vel=[[1.0, 0.0]])
    sim = Simulation(p, None, mats, gravity=(0, 0), domain=(-0.1, -0.1, 0.1, 0.1))
    with pytest.raises(SimulationError, match=r"left the domain — particle 0"):
        sim.cycle(100_000)


def test_nan_and_exploding_velocity_stop_run():
    mats = Materials([Material(damp=0.0)])
    p = Particles.create([[0, 0], [0.05, 0]], 0.01, 0, mats)
    p.vel[1] = (np.nan, 0.0)
    sim = Simulation(p, None, mats, gravity=(0, 0), domain=(-1, -1, 1, 1))
    with pytest.raises(SimulationError, match="NaN.*particle 1"):
        sim.cycle(10)
    p = Particles.create([[0, 0]], 0.01, 0, mats, vel=[[1e6, 0.0]])
    sim = Simulation(p, None, mats, gravity=(0, 0), domain=(-1e9, -1, 1e9, 1))
    with pytest.raises(SimulationError, match="velocity exploded"):
        sim.cycle(10)


def test_too_large_timestep_is_refused():
    mats = Materials([Material(emod=1e8)])
    p = Particles.create([[0, 0], [0.0199, 0]], 0.01, 0, mats)
    sim = Simulation(p, None, mats, gravity=(0, 0), dt=1.0)
    with pytest.raises(SimulationError, match="timestep too large"):
        sim.cycle(1)


def test_a_benchmark_too_long_for_its_box_is_refused_before_it_runs():
    """The benchmark's walls shear the box at a fixed step; a small box run for many steps
    would squeeze its discs out and end in a blow-up message about the timestep."""
    import pytest

    from jackdem.dem.bench import max_benchmark_steps, run_benchmark

    room = max_benchmark_steps(1600)
    assert 3000 < room < max_benchmark_steps(20000)
    with pytest.raises(ValueError, match=r"bench steps = 20000 is too many for 1600 particles"):
        run_benchmark(particles=1600, steps=20_000)
