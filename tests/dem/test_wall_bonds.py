"""Ball–wall contact bonds (PFC linearcbond on a ball–facet contact) against the analytic
strengths: a bond forms when the contact does, holds tension up to cb_tens·A and shear up
to cb_shears·A (A = 2r, 1 m thick), and once broken stays broken while the disc touches."""
import math

import numpy as np
import pytest

from jackdem.dem import FIX_SPIN, FIX_X, FIX_Y, Material, Materials, Particles, Simulation, Walls
from jackdem.dem.constants import WALL_APART, WALL_BONDED, WALL_TOUCHING

R = 0.01
EMOD = 1.0e6
KN = 2 * EMOD  # ball–wall: A = 2r, L = r
CB_TENS, CB_SHEAR = 2.0e4, 3.0e4  # Pa
FRIC = 0.3


def wall_sim(y0, bond=True, vel=(0.0, 0.0), kratio=1.5):
    """One disc fixed in all its degrees of freedom (it keeps its velocity) above a
    horizontal wall of its own group, the pair given the bond strengths or not."""
    soil = Material("soil", density=2000.0, emod=EMOD, kratio=kratio, fric=FRIC, damp=0.0)
    mats = Materials([soil, Material("wall", emod=EMOD, kratio=kratio, fric=FRIC)])
    if bond:
        mats.set_pair(0, 1, law="linearcbond", cb_tens=CB_TENS, cb_shears=CB_SHEAR)
    walls = Walls.empty()
    group = walls.add_group([((-1.0, 0.0), (1.0, 0.0))], 1, mats)
    particles = Particles.create(np.array([[0.0, y0]]), R, 0, mats, vel=np.array([vel]))
    sim = Simulation(particles, walls, mats, gravity=(0, 0), dt=1e-6, sort_every=0)
    sim.particles.fixity[:] = FIX_X | FIX_Y | FIX_SPIN
    return sim, group


def history(sim, steps):
    """(normal force, shear force, contact state) after every step."""
    out = []

    def watch(s):
        c = s.contacts
        out.append((c.pw_fn[0], c.pw_fs[0], c.pw_bond[0]) if c.pw_w.size else (0, 0, 0))

    sim.cycle(steps, callback=watch, every=1)
    return np.array(out, float)


def test_wall_bond_holds_tension_up_to_its_strength_then_breaks():
    speed = 1e-2  # away from the wall: the normal force changes by kn·v·dt = 0.02 N a step
    sim, _ = wall_sim(R - 1e-6, vel=(0.0, speed))
    h = history(sim, 30000)
    assert h[0, 2] == WALL_BONDED  # bonded at the step it formed
    strength = CB_TENS * 2 * R  # 400 N/m
    assert -h[:, 0].min() == pytest.approx(strength, abs=KN * speed * sim.dt * 1.01)
    broke = int(np.argmax(h[:, 2] != WALL_BONDED))
    assert broke > 0 and h[broke, 0] == 0.0 and h[broke, 2] == WALL_APART
    # where it broke: the separation at which kn·δ reached the strength
    gap = sim.particles.pos[0, 1] - R - speed * sim.dt * (len(h) - broke - 1)
    assert gap == pytest.approx(strength / KN, rel=1e-3)
    assert sim.contacts.wall_bonds == 0


def test_without_bond_strengths_a_wall_contact_carries_no_tension():
    sim, _ = wall_sim(R - 1e-6, bond=False, vel=(0.0, 1e-2))
    h = history(sim, 500)
    assert h[0, 2] == WALL_TOUCHING
    assert h[:, 0].min() == 0.0  # the contact opens without pulling


def test_wall_bond_breaks_in_shear_at_its_strength_and_does_not_reform_while_touching():
    """A pile face sliding past a pressed disc: the shear force grows by ks·v·dt until it
    reaches cb_shears·A; the contact then slides at fric·Fn, which is far lower."""
    overlap, kratio = 2e-5, 1.5
    sim, group = wall_sim(R - overlap, kratio=kratio)
    sim.set_group_velocity(group, 0.05, 0.0)
    h = history(sim, 20000)
    ks = KN / kratio
    strength = CB_SHEAR * 2 * R  # 600 N/m
    assert h[0, 2] == WALL_BONDED
    assert np.abs(h[:, 1]).max() == pytest.approx(strength, abs=ks * 0.05 * sim.dt * 1.01)
    assert np.abs(h[:, 1]).max() > 10 * FRIC * KN * overlap  # a bond, not friction
    broke = int(np.argmax(h[:, 2] != WALL_BONDED))
    assert broke > 0 and np.all(h[broke:, 2] == WALL_TOUCHING)
    assert np.abs(h[-1, 1]) == pytest.approx(FRIC * KN * overlap, rel=1e-6)


def test_a_broken_wall_bond_forms_again_after_the_disc_has_left_the_wall():
    sim, _ = wall_sim(R - 1e-6, vel=(0.0, 1e-2))
    history(sim, 30000)  # pulled off: broken and apart
    assert sim.contacts.pw_bond[0] == WALL_APART
    sim.particles.vel[0] = (0.0, -1e-2)  # back onto the wall
    h = history(sim, 40000)
    assert WALL_BONDED in h[:, 2]


def test_wall_bonds_survive_a_rebuild_and_a_checkpoint(tmp_path):
    sim, group = wall_sim(R - 2e-5)
    sim.set_group_velocity(group, 0.05, 0.0)
    sim.cycle(100)
    assert sim.contacts.wall_bonds == 1
    fs = sim.contacts.pw_fs[0]
    sim.rebuild()
    assert sim.contacts.wall_bonds == 1 and sim.contacts.pw_fs[0] == fs
    path = tmp_path / "bonded.npz"
    sim.save(path)
    back = Simulation.load(path)
    sim.cycle(3000)
    back.cycle(3000)
    assert back.contacts.pw_bond[0] == sim.contacts.pw_bond[0] == WALL_BONDED
    assert back.contacts.pw_fs[0] == sim.contacts.pw_fs[0]


def test_a_checkpoint_from_before_wall_bonds_loads_with_its_contacts_unbonded(tmp_path):
    from jackdem.dem import checkpoint

    sim, _ = wall_sim(R - 2e-5)
    sim.cycle(10)
    meta, arrays = sim.export_state()
    del arrays["c.pw_bond"]
    checkpoint.write(tmp_path / "old.npz", meta, arrays)
    back = Simulation.load(tmp_path / "old.npz")
    assert back.contacts.wall_bonds == 0
    back.cycle(10)
    assert back.contacts.pw_bond[0] == WALL_TOUCHING  # touching, and it never bonds
    assert math.isclose(back.contacts.pw_fn[0], KN * 2e-5, rel_tol=1e-9)
