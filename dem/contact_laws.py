"""The contact laws, declared once: their parameters, PFC model name, the history they
keep and their time-step bound; chosen by name per material, with one explicit rule for
a contact between two materials of different laws.

* ``linear`` (PFC ``linear``): Fn = kn·δ (+ dashpot), Fs += ks·vt·dt, |Fs| <= fric·Fn;
  kn = A·emod/L (deformability), ks = kn/kratio.
* ``linearcbond`` (PFC ``linearcbond``): linear plus a contact bond that carries tension
  and friction-free shear until Fn(tension) >= cb_tens·A or |Fs| >= cb_shears·A.
* ``rrlinear`` (PFC ``rrlinear``): linear plus a rolling moment M += kr·Δθ,
  |M| <= rr_fric·R̄·Fn, kr = ks·R̄²; 2D discs have no twisting term.
* ``rrlinearcbond`` (no PFC model: jackdem's): both; a bonded layer with rolling
  resistance (the rolling_resistance effect in a bonded soil). The PFC export refuses it.
* ``hertz`` (PFC ``hertz``, Hertz–Mindlin without slip): Fn = hn·δ^(3/2) with
  hn = (4/3)·E*·√R*, E* = G/(1 − ν) (hz_shear G, hz_poiss ν; two bodies of one material),
  R* = r1·r2/(r1 + r2) (a wall: R* = r); ks = 2·(3·G²·(1 − ν)·R̃)^(1/3)/(2 − ν)·Fn^(1/3),
  R̃ = 2R* (PFC's), |Fs| <= fric·Fn. Discs follow the sphere convention, as PFC2D's hertz
  model does: the 3D formulas on the discs' radii, the force on the disc of unit
  thickness taken as that of two spheres (not a line contact).

The rule at a contact between two materials (:func:`meet`): one law, that law; two laws
of the linear family, the features both have (bonds, rolling), so a bonded layer meets an
unbonded one without bonds, as PFC's minimum of the strengths gave before; any other pair
(hertz with a linear law) has no rule, and :class:`~.materials.Materials` refuses it
unless ``set_pair(a, b, law=...)`` names one.
"""
from __future__ import annotations

from dataclasses import dataclass

#: a Hertz contact's time-step bound takes its tangent stiffness at this overlap / R*
#: (a dense packing under working stress stays well below 1 %; the blow-up guard stops a
#: run that goes beyond it)
HERTZ_BOUND_OVERLAP = 0.01


@dataclass(frozen=True)
class ContactLaw:
    name: str
    law_id: int
    pfc_model: str | None  # PFC's model name; None: PFC has no such model
    parameters: tuple[str, ...]  # the micro-parameters it reads (dem.parameters)
    history: tuple[str, ...]  # what a contact of this law carries from step to step
    bonds: bool = False
    rolling: bool = False
    doc: str = ""

    @property
    def family(self) -> str:
        return "hertz" if self.name == "hertz" else "linear"


_LINEAR = ("emod", "kratio", "fric", "dp_nratio")
LAWS: dict[str, ContactLaw] = {law.name: law for law in (
    ContactLaw("linear", 0, "linear", _LINEAR, ("shear force",),
               doc="linear springs with Coulomb slip"),
    ContactLaw("linearcbond", 1, "linearcbond", _LINEAR + ("cb_tens", "cb_shears"),
               ("shear force", "bond state"), bonds=True,
               doc="linear with a contact bond (tension and shear strengths)"),
    ContactLaw("rrlinear", 2, "rrlinear", _LINEAR + ("rr_fric",),
               ("shear force", "rolling moment"), rolling=True,
               doc="linear with rolling resistance (no twisting term in 2D)"),
    ContactLaw("rrlinearcbond", 3, None, _LINEAR + ("cb_tens", "cb_shears", "rr_fric"),
               ("shear force", "rolling moment", "bond state"), bonds=True, rolling=True,
               doc="linear with a contact bond and rolling resistance (jackdem's; PFC "
                   "has no built-in model with both)"),
    ContactLaw("hertz", 4, "hertz", ("hz_shear", "hz_poiss", "fric", "dp_nratio"),
               ("shear force",),
               doc="Hertz-Mindlin, no slip (PFC hertz), sphere convention for discs"),
)}
LINEAR, LINEARCBOND, RRLINEAR, RRLINEARCBOND, HERTZ = (LAWS[n].law_id for n in (
    "linear", "linearcbond", "rrlinear", "rrlinearcbond", "hertz"))


def law(name: str) -> ContactLaw:
    if name not in LAWS:
        raise ValueError(f"contact law {name!r} is unknown: allowed {', '.join(LAWS)}")
    return LAWS[name]


def linear_law(bonds: bool = False, rolling: bool = False) -> str:
    """The name of the linear-family law with these features."""
    for candidate in LAWS.values():
        if candidate.family == "linear" and (candidate.bonds, candidate.rolling) == (
                bool(bonds), bool(rolling)):
            return candidate.name
    raise AssertionError("every feature set of the linear family is declared")


def meet(a: str, b: str) -> str | None:
    """The law at a contact between a material of law ``a`` and one of law ``b`` (the
    module docstring's rule); None: no rule, the pair must name its law."""
    la, lb = law(a), law(b)
    if a == b:
        return a
    if la.family == lb.family == "linear":
        return linear_law(la.bonds and lb.bonds, la.rolling and lb.rolling)
    return None


def unused_parameters(name: str, values: dict, defaults: dict) -> list[str]:
    """The parameters in ``values`` that law ``name`` does not read but that are set
    away from their off value (``defaults``): a material that would silently lose them."""
    reads = set(law(name).parameters)
    return [k for k, v in values.items() if k not in reads and k in defaults
            and v != defaults[k]]
