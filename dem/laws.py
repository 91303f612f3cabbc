"""Pure contact-law functions (one contact, scalars in and out), PFC-compatible.

The force kernels in :mod:`dem.kernels` map these over the pair lists. Conventions for a
contact between body i and body j (a particle or a wall):

* ``n`` is the unit normal from i towards j, ``t = (-n_y, n_x)``;
* ``overlap`` δ > 0 means the bodies overlap;
* ``vn`` = dδ/dt (approach speed), ``vt`` = tangential velocity of j relative to i at the
  contact point, ``wrel`` = ω_j − ω_i;
* returned ``fn`` is the normal force on j (compression positive; i gets −fn·n),
  ``fs`` the shear force on i along +t (j gets −fs·t), ``mr`` the rolling moment on i.

Laws (Itasca PFC 6 documentation, contact models ``linear``, ``linearcbond``, ``rrlinear``):

* linear: Fn = kn·δ + 2β·√(m_eff·kn)·vn (dashpot, full mode), Fs += ks·vt·dt with
  |Fs| ≤ fric·kn·δ (Coulomb slip on the linear part);
* linear contact bond: while bonded the contact carries tension and its shear force is not
  limited by friction; it breaks for good when the tensile normal force reaches
  ``f_tens`` (forces are then zeroed) or when |Fs| reaches ``f_shear`` (it then becomes a
  frictional contact);
* rolling resistance: M += kr·wrel·dt, |M| ≤ rr_fric·R̄·Fn.
"""
# Imported as jackdem.dem (since the namespace move). Numba's on-disk cache (cache=True)
# pickles references by module name, and keys its entries on this file's size and
# time, so this line also retires caches made under the old bare name `dem`.

from __future__ import annotations

import math

import numpy as np
from numba import njit


# Stiffness from PFC's deformability method, kn = A·E*/L, ks = kn/kratio, kr = ks·R̄²: the
# one home of these formulas (kernels, the critical timestep and the strain energy use
# them; np.minimum lets the plain-Python version take arrays, as the energy does).
@njit(inline="always", cache=True)
def pair_kn(ri, rj, emod):
    """Disc pair: A = 2·min(ri, rj) (1 m thick), L = ri + rj."""
    return 2.0 * np.minimum(ri, rj) * emod * (1.0 / (ri + rj))


@njit(inline="always", cache=True)
def wall_kn(emod):
    """Disc on a rigid wall: A = 2r, L = r."""
    return 2.0 * emod


@njit(inline="always", cache=True)
def pair_rbar(ri, rj):
    """Effective rolling radius R̄ = ri·rj/(ri + rj) (a wall contact uses R̄ = r)."""
    return ri * rj * (1.0 / (ri + rj))


@njit(inline="always", cache=True)
def linear_bond_rolling(overlap, vn, vt, wrel, dt, kn, ks, c_visc, fric, kr, m_limit_per_fn,
                        f_tens, f_shear, fs, mr, bonded):
    """One contact update. Returns (fn, fs, mr, bonded, fn_linear).

    ``c_visc`` is the dashpot coefficient 2β√(m_eff·kn); ``m_limit_per_fn`` = rr_fric·R̄
    (0 with ``kr`` = 0 switches rolling resistance off); ``f_tens``/``f_shear`` are bond
    strengths as forces (strength × contact section A).
    """
    if overlap <= 0.0 and not bonded:
        return 0.0, 0.0, 0.0, False, 0.0
    fn_lin = kn * overlap
    if bonded and -fn_lin >= f_tens:
        # tensile failure: the bond and all forces are gone for good
        return 0.0, 0.0, 0.0, False, 0.0
    fs = fs + ks * vt * dt
    if bonded and abs(fs) >= f_shear:
        bonded = False
        if overlap <= 0.0:
            return 0.0, 0.0, 0.0, False, 0.0
    if not bonded:
        limit = fric * fn_lin
        if fs > limit:
            fs = limit
        elif fs < -limit:
            fs = -limit
    if kr > 0.0:
        mr = mr + kr * wrel * dt
        mlim = m_limit_per_fn * max(fn_lin, 0.0)
        if mr > mlim:
            mr = mlim
        elif mr < -mlim:
            mr = -mlim
    else:
        mr = 0.0
    fn = fn_lin + c_visc * vn
    return fn, fs, mr, bonded, fn_lin


# Hertz–Mindlin without slip (PFC hertz; dem.contact_laws gives the convention): one
# home of its stiffness formulas, as pair_kn is for the linear law.
@njit(inline="always", cache=True)
def hertz_hn(reff, g, nu):
    """hn of Fn = hn·δ^(3/2): (4/3)·E*·√R*, E* = G/(1 − ν), R* the effective radius."""
    return 4.0 * g * math.sqrt(reff) / (3.0 * (1.0 - nu))


@njit(inline="always", cache=True)
def hertz_ks(fn, reff, g, nu):
    """Mindlin's no-slip shear stiffness, PFC's form: 2·(3G²(1 − ν)R̃)^(1/3)/(2 − ν)·Fn^(1/3)
    with R̃ = 2R*; 0 at no normal force."""
    if fn <= 0.0:
        return 0.0
    return 2.0 * (3.0 * g * g * (1.0 - nu) * 2.0 * reff * fn) ** (1.0 / 3.0) / (2.0 - nu)


@njit(inline="always", cache=True)
def hertz(overlap, vn, vt, dt, reff, g, nu, beta, m_eff, fric, fs):
    """One Hertz contact update. Returns (fn, fs, fn_elastic, kn_tangent).

    The dashpot (ratio ``beta``) acts with the tangent stiffness 1.5·hn·√δ, as PFC's
    hertz model does; shear slips at fric·Fn (elastic part)."""
    if overlap <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    hn = hertz_hn(reff, g, nu)
    root = math.sqrt(overlap)
    fn_el = hn * overlap * root
    ks = hertz_ks(fn_el, reff, g, nu)
    fs = fs + ks * vt * dt
    limit = fric * fn_el
    if fs > limit:
        fs = limit
    elif fs < -limit:
        fs = -limit
    kn_t = 1.5 * hn * root
    fn = fn_el
    if beta > 0.0:
        fn += 2.0 * beta * math.sqrt(m_eff * kn_t) * vn
    return fn, fs, fn_el, kn_t
