"""Two-body contacts against the analytic linear spring(-dashpot) solutions."""
import math

import numpy as np
import pytest

from jackdem.dem import FIX_SPIN, FIX_X, FIX_Y, Material
from conftest import pair_sim

R = 0.01
RHO = 2000.0
EMOD = 1.0e6
M = RHO * math.pi * R**2
M_EFF = M / 2
KN = 2 * R * EMOD / (2 * R)  # A·E/L with A = 2·min(r), L = r1 + r2
TC = math.pi * math.sqrt(M_EFF / KN)  # contact duration of a linear spring


def collide(beta=0.0, v0=0.1, steps_per_contact=2000):
    mat = Material(density=RHO, emod=EMOD, kratio=1.0, fric=0.5, damp=0.0, dp_nratio=beta)
    dt = TC / steps_per_contact
    sim = pair_sim(mat, [[0, 0], [2 * R + 1e-4, 0]], [[v0, 0], [-v0, 0]], radius=R, dt=dt)
    record = {"steps": 0, "peak": 0.0}

    def watch(s):
        gap = np.hypot(*(s.particles.pos[1] - s.particles.pos[0])) - 2 * R
        if gap < 0:
            record["steps"] += 1
            record["peak"] = max(record["peak"], -gap)

    sim.cycle(3 * steps_per_contact, callback=watch, every=1)
    return sim, record, dt


def test_normal_collision_duration_and_peak_overlap():
    v0 = 0.1
    sim, rec, dt = collide(v0=v0)
    assert rec["steps"] * dt == pytest.approx(TC, rel=0.01)
    peak = 2 * v0 * math.sqrt(M_EFF / KN)  # approach speed 2·v0
    assert rec["peak"] == pytest.approx(peak, rel=0.01)
    # elastic: the speeds come back
    assert sim.particles.vel[0, 0] == pytest.approx(-v0, rel=1e-3)


@pytest.mark.parametrize("beta", [0.1, 0.3])
def test_viscous_restitution_matches_theory(beta):
    v0 = 0.1
    sim, _, _ = collide(beta=beta, v0=v0)
    e_theory = math.exp(-math.pi * beta / math.sqrt(1 - beta**2))
    e = (sim.particles.vel[1, 0] - sim.particles.vel[0, 0]) / (2 * v0)
    assert e == pytest.approx(e_theory, rel=0.01)


def bonded_pair(direction, speed=1e-3):
    cb = 2.0e4  # Pa
    mat = Material(density=RHO, emod=EMOD, kratio=1.5, fric=0.3, damp=0.0,
                   cb_tens=cb, cb_shears=1.5 * cb)
    sim = pair_sim(mat, [[0, 0], [2 * R, 0]], [[0, 0], [0, 0]], radius=R, dt=1e-5,
                   law="linearcbond")
    sim.particles.fixity[:] = FIX_X | FIX_Y | FIX_SPIN
    assert sim.install_bonds(gap=1e-12) == 1
    sim.particles.vel[1] = np.asarray(direction, float) * speed
    return sim, cb * 2 * R  # strength × section A = 2·min(r)·1 m


def test_bond_breaks_in_tension_at_strength_and_never_reforms():
    sim, f_tens = bonded_pair([1, 0])
    peak = {"t": 0.0}

    def watch(s):
        peak["t"] = max(peak["t"], -s.contacts.pp_fn[0])
        return s.bond_count == 0

    sim.cycle(200_000, callback=watch, every=1)
    assert sim.bond_count == 0
    assert peak["t"] == pytest.approx(f_tens, rel=0.01)
    # push the discs back together and apart again: no bond, no tension
    sim.particles.vel[1] = (-1e-2, 0)
    sim.cycle(8000)  # 8e-4 m back: 4e-4 m of overlap
    assert sim.contacts.pp_fn[0] > 0  # touching again, in compression
    sim.particles.vel[1] = (1e-2, 0)
    sim.cycle(16000)
    assert sim.bond_count == 0
    assert sim.contacts.pp_fn[0] >= 0.0


def test_bond_breaks_in_shear_at_strength():
    sim, f_tens = bonded_pair([0, 1])
    f_shear = 1.5 * f_tens
    peak = {"s": 0.0}

    def watch(s):
        peak["s"] = max(peak["s"], abs(s.contacts.pp_fs[0]))
        return s.bond_count == 0

    sim.cycle(400_000, callback=watch, every=1)
    assert sim.bond_count == 0
    assert peak["s"] == pytest.approx(f_shear, rel=0.01)


def test_unbonded_contact_carries_no_tension():
    mat = Material(density=RHO, emod=EMOD, kratio=1.5, fric=0.3, damp=0.0)
    sim = pair_sim(mat, [[0, 0], [2 * R - 1e-5, 0]], [[0, 0], [1e-3, 0]], radius=R, dt=1e-5)
    sim.particles.fixity[:] = FIX_X | FIX_Y | FIX_SPIN
    sim.cycle(2000)  # moves 2e-5 m: 1e-5 m past touching
    assert sim.contacts.pp_fn[0] == 0.0


def test_rolling_moment_is_kr_times_relative_rotation_with_kr_ks_rbar_squared():
    """Two touching equal discs held in place, one spun at a fixed rate: the rolling
    moment grows as kr·θ with kr = ks·R̄², R̄ = r1·r2/(r1 + r2) = R/2 (below its limit)."""
    kratio, rr = 2.0, 1.0
    mat = Material(density=RHO, emod=EMOD, kratio=kratio, fric=0.5, rr_fric=rr, damp=0.0)
    overlap = 1e-4
    sim = pair_sim(mat, [[0, 0], [2 * R - overlap, 0]], [[0, 0], [0, 0]], radius=R, dt=1e-6,
                   law="rrlinear")
    sim.particles.fixity[:] = FIX_X | FIX_Y | FIX_SPIN
    omega = 1e-3
    sim.particles.spin[1] = omega
    steps = 1000
    sim.cycle(steps)
    theta = omega * steps * sim.dt
    ks, rbar = KN / kratio, R / 2
    assert abs(sim.contacts.pp_mr[0]) == pytest.approx(ks * rbar**2 * theta, rel=1e-6)
    assert abs(sim.contacts.pp_mr[0]) < rr * rbar * KN * overlap  # below the rolling limit


def test_mixing_rules_and_a_pair_override():
    from jackdem.dem import Materials
    soft = Material("soft", emod=1e6, kratio=1.0, fric=0.6, rr_fric=0.2, cb_tens=5e3,
                    cb_shears=4e3)
    hard = Material("hard", emod=3e6, kratio=3.0, fric=0.2, rr_fric=0.5)
    mats = Materials([soft, hard], laws=["rrlinearcbond", "rrlinear"])
    mix = mats.mixed(0, 1)
    assert mix["emod"] == pytest.approx(2 * 1e6 * 3e6 / 4e6)  # two half-springs in series
    assert mix["kratio"] == pytest.approx(2.0)
    assert (mix["fric"], mix["rr_fric"], mix["cb_tens"]) == (0.2, 0.2, 0.0)
    mats.set_pair(1, 0, fric=0.9)
    table = mats.pair_table()
    assert table[2, 0, 1] == table[2, 1, 0] == 0.9  # either order, both entries
    assert table[2, 0, 0] == 0.6 and table[2, 1, 1] == 0.2  # other pairs untouched
    with pytest.raises(ValueError, match="unknown parameter 'friction'"):
        mats.set_pair(0, 1, friction=0.1)


def test_critical_timestep_of_two_touching_discs_by_hand():
    kratio = 2.0
    mat = Material(density=RHO, emod=EMOD, kratio=kratio, fric=0.5, damp=0.0)
    sim = pair_sim(mat, [[0, 0], [2 * R - 1e-5, 0]], [[0, 0], [0, 0]], radius=R)
    sim.rebuild()
    # each disc: one neighbour, kn = A·E/L = E, ks = kn / kratio: sqrt(m / (kn + 3 ks))
    assert sim.critical_timestep() == pytest.approx(math.sqrt(M / (KN + 3 * KN / kratio)))
    assert sim.dt == pytest.approx(sim.safety * sim.critical_timestep())


def test_wall_rolling_moment_and_its_energy():
    """A disc pressed into a wall and spun: the wall's rolling moment is kr·θ with
    kr = ks·r² (R̄ = r at a wall), and the strain energy counts its ½M²/kr."""
    from jackdem.dem import Materials, Particles, Simulation, Walls

    kratio, overlap = 2.0, 1e-4
    mat = Material(density=RHO, emod=EMOD, kratio=kratio, fric=0.5, rr_fric=1.0, damp=0.0)
    mats = Materials([mat], laws=["rrlinear"])
    walls = Walls.empty()
    walls.add_group([((-1.0, 0.0), (1.0, 0.0))], 0, mats)
    particles = Particles.create(np.array([[0.0, R - overlap]]), R, 0, mats)
    sim = Simulation(particles, walls, mats, gravity=(0, 0), dt=1e-6, sort_every=0)
    sim.particles.fixity[:] = FIX_X | FIX_Y | FIX_SPIN
    omega, steps = 1.0, 1000  # 1 mrad: the moment stays below rr·r·Fn = 2 N·m
    sim.particles.spin[0] = omega
    sim.cycle(steps)
    kn = 2 * EMOD  # A = 2r, L = r
    ks = kn / kratio
    kr = ks * R**2
    moment = sim.contacts.pw_mr[0]
    assert abs(moment) == pytest.approx(kr * omega * steps * sim.dt, rel=1e-6)
    spring = 0.5 * kn * overlap**2 + 0.5 * sim.contacts.pw_fs[0] ** 2 / ks
    assert sim.strain_energy() == pytest.approx(spring + 0.5 * moment**2 / kr, rel=1e-9)
    assert 0.5 * moment**2 / kr > 1e-3 * spring  # so leaving it out would fail the line above
