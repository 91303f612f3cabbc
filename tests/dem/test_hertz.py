"""The contact-law seam and its second law, Hertz–Mindlin (PFC's hertz, sphere convention
for discs: dem.contact_laws), against the analytic answers of that convention."""
import math

import numpy as np
import pytest
from conftest import pair_sim

from jackdem.dem import FIX_SPIN, FIX_X, FIX_Y, Material, Materials, Walls
from jackdem.dem import contact_laws as laws
from jackdem.dem.energy import strain_energy

G, NU, RHO, R = 2.9e9, 0.25, 2650.0, 0.01
E_STAR = G / (1 - NU)  # two bodies of one material


def hertz_material(**kw):
    return Material(**{"name": "glass", "density": RHO, "hz_shear": G, "hz_poiss": NU,
                       "fric": 0.5, "damp": 0.0, **kw})


def hn(reff):
    return 4.0 / 3.0 * E_STAR * math.sqrt(reff)


def test_force_grows_as_overlap_to_the_three_halves():
    for overlap in (1e-6, 4e-6, 1.6e-5):
        sim = pair_sim(hertz_material(), [[0, 0], [2 * R - overlap, 0]], [[0, 0], [0, 0]],
                       radius=R, dt=1e-7, law="hertz")
        sim.particles.fixity[:] = FIX_X | FIX_Y | FIX_SPIN
        sim.cycle(1)
        assert sim.contacts.pp_fn[0] == pytest.approx(hn(R / 2) * overlap ** 1.5, rel=1e-9)
    # a linear pair at the same overlap is linear in it: the laws differ where they should
    lin = pair_sim(Material(density=RHO, emod=1e8, damp=0.0), [[0, 0], [2 * R - 1e-5, 0]],
                   [[0, 0], [0, 0]], radius=R, dt=1e-7)
    lin.particles.fixity[:] = FIX_X | FIX_Y | FIX_SPIN
    lin.cycle(1)
    assert lin.contacts.pp_fn[0] == pytest.approx(2 * R * 1e8 / (2 * R) * 1e-5, rel=1e-9)


@pytest.mark.parametrize("v0", [0.02, 0.05])
def test_normal_impact_lasts_hertz_contact_time_and_is_elastic(v0):
    """Two equal discs meet head on at ±v0: contact time 2.9432·δmax/v with
    δmax = (5·m*·v²/(4·hn))^(2/5) (v = 2v0), restitution 1 without damping."""
    sim = pair_sim(hertz_material(), [[0, 0], [2 * R + 1e-7, 0]], [[v0, 0], [-v0, 0]],
                   radius=R, law="hertz")
    m_eff = RHO * math.pi * R * R / 2
    v = 2 * v0
    d_max = (5 * m_eff * v * v / (4 * hn(R / 2))) ** 0.4
    t_c = 2.9432 * d_max / v
    sim.set_timestep(t_c / 400)
    touching, peak, t0 = False, 0.0, None
    for _ in range(2000):
        sim.cycle(1)
        gap = float(np.hypot(*(sim.particles.pos[1] - sim.particles.pos[0]))) - 2 * R
        peak = max(peak, -gap)
        if gap < 0 and not touching:
            touching, t0 = True, sim.time
        if touching and gap >= 0:
            break
    assert sim.time - t0 == pytest.approx(t_c, rel=0.01)
    assert peak == pytest.approx(d_max, rel=1e-3)
    assert sim.particles.vel[1, 0] == pytest.approx(v0, rel=1e-3)  # rebounds at v0


def test_damped_impact_loses_energy():
    sim = pair_sim(hertz_material(dp_nratio=0.3), [[0, 0], [2 * R + 1e-7, 0]],
                   [[0.05, 0], [-0.05, 0]], radius=R, law="hertz")
    sim.set_timestep(2e-7)
    sim.cycle(20000)
    assert 0 < sim.particles.vel[1, 0] < 0.9 * 0.05


def test_mindlin_shear_stiffness():
    """At normal force Fn, a tangential increment Δ gives Fs = ks·Δ with PFC's
    ks = 2·(3G²(1−ν)R̃·Fn)^(1/3)/(2−ν), R̃ = 2R* (= 4G√(R*δ)/(2−ν))."""
    overlap, step, dt = 1e-5, 1e-9, 1e-7
    sim = pair_sim(hertz_material(fric=10.0), [[0, 0], [2 * R - overlap, 0]],
                   [[0, 0], [0, step / dt]], radius=R, dt=dt, law="hertz")
    sim.particles.fixity[:] = FIX_X | FIX_Y | FIX_SPIN
    sim.cycle(1)
    reff = R / 2
    ks = 4 * G * math.sqrt(reff * overlap) / (2 - NU)
    assert abs(sim.contacts.pp_fs[0]) == pytest.approx(ks * step, rel=1e-6)


def test_a_disc_on_a_hertz_wall_and_the_strain_energy():
    overlap = 1e-5
    mats = Materials([hertz_material()], laws=["hertz"])
    walls = Walls.empty()
    walls.add_group([((-1.0, 0.0), (1.0, 0.0))], 0, mats)
    from jackdem.dem import Particles, Simulation
    p = Particles.create(np.array([[0.0, R - overlap]]), R, 0, mats, vel=np.zeros((1, 2)))
    sim = Simulation(p, walls, mats, gravity=(0, 0), dt=1e-7, sort_every=0)
    sim.particles.fixity[:] = FIX_X | FIX_Y | FIX_SPIN
    sim.cycle(1)
    assert sim.contacts.pw_fn[0] == pytest.approx(hn(R) * overlap ** 1.5, rel=1e-6)  # R* = r
    assert strain_energy(sim) == pytest.approx(0.4 * hn(R) * overlap ** 2.5, rel=1e-5)


def test_laws_are_chosen_by_name_and_a_pair_without_a_rule_is_refused():
    assert laws.meet("linearcbond", "linear") == "linear"
    assert laws.meet("rrlinearcbond", "linearcbond") == "linearcbond"
    assert laws.meet("hertz", "hertz") == "hertz" and laws.meet("hertz", "linear") is None
    mats = Materials([hertz_material(), Material("steel", emod=2e8)], laws=["hertz", "linear"])
    with pytest.raises(ValueError, match="meet with no rule: name the law"):
        mats.pair_table()
    mats.set_pair(0, 1, law="hertz", hz_shear=G, hz_poiss=NU)
    table = mats.pair_table()
    from jackdem.dem.parameters import LAW_ROW
    assert table[LAW_ROW, 0, 1] == laws.HERTZ and table[LAW_ROW, 1, 1] == laws.LINEAR
    with pytest.raises(ValueError, match="law 'linear' does not read cb_tens"):
        Materials([Material(cb_tens=1e5, cb_shears=1e5)])
    with pytest.raises(ValueError, match="contact law 'hooke' is unknown"):
        Materials([Material()], laws=["hooke"])
    with pytest.raises(ValueError, match="hertz law needs hz_shear > 0"):
        Materials([Material()], laws=["hertz"])
    # every law declares what it reads, and the PFC model of each (None: jackdem's own)
    assert {law.name: law.pfc_model for law in laws.LAWS.values()} == {
        "linear": "linear", "linearcbond": "linearcbond", "rrlinear": "rrlinear",
        "rrlinearcbond": None, "hertz": "hertz"}


def test_a_checkpoint_keeps_the_laws(tmp_path):
    mats = Materials([hertz_material(), Material("steel", emod=2e8)], laws=["hertz", "linear"])
    mats.set_pair(0, 1, law="hertz", hz_shear=G, hz_poiss=NU)
    again = Materials.from_json(mats.to_json())
    assert again.laws == mats.laws and again.pair_law(0, 1) == "hertz"
    # a record written before laws were named gets the laws its values switched on then
    old = Materials([Material("clay", cb_tens=1e5, cb_shears=1e5)],
                    laws=["linearcbond"]).to_json()
    old.pop("laws")
    old.pop("law_overrides")
    assert Materials.from_json(old).laws == ["linearcbond"]
    # and a material's record is what it was before the Hertz parameters existed
    assert "hz_shear" not in Material().to_dict()
