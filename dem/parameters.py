"""Every contact micro-parameter, declared once: unit, the range the engine accepts, the
range an input file may plausibly give (it catches kPa written as Pa), the default
search bounds of a calibration, the PFC property name and the mixing rule of a contact
between two materials.

:class:`~.materials.Material` validates against it and mixes by it; the parameter files
(:mod:`jackdem.pipeline.soils`), the calibration's search space, the effects registry and
the PFC export read it. Ranges are SI (Pa for ``emod`` and the bond strengths).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

#: how a contact between materials a and b takes a parameter (materials module docstring)
MIXING_RULES = ("harmonic", "mean", "min", "particle")


@dataclass(frozen=True)
class MicroParameter:
    """One micro-parameter. ``valid``: what the engine accepts (``low_open``: the low end
    excluded); ``plausible``: what an input file may give; ``search``: the default
    calibration bounds (None: not searched) and whether they are searched on a log scale;
    ``pfc``: PFC's property name; ``mixing``: the rule at a contact between two materials
    (``particle``: a property of the particle, not of the contact)."""

    name: str
    unit: str
    default: float
    valid: tuple[float, float]
    plausible: tuple[float, float]
    mixing: str
    pfc: str
    doc: str
    low_open: bool = False
    search: tuple[float, float] | None = None
    search_log: bool = False

    def check(self, value, owner: str = "Material") -> float:
        """``value`` as a float, or a ValueError naming ``owner.name``, the value and the
        range the engine accepts."""
        value = float(value)
        low, high = self.valid
        bad_low = value <= low if self.low_open else value < low
        if not math.isfinite(value) or bad_low or value > high:
            lo = f"> {low:g}" if self.low_open else f">= {low:g}"
            hi = "" if high == math.inf else f" and <= {high:g}"
            raise ValueError(f"{owner}.{self.name} = {value!r} is out of range: allowed "
                             f"{lo}{hi}")
        return value

    def mix(self, a: float, b: float) -> float:
        if self.mixing == "harmonic":
            return 2.0 * a * b / (a + b)
        if self.mixing == "mean":
            return 0.5 * (a + b)
        return min(a, b)


MICRO_PARAMETERS: dict[str, MicroParameter] = {p.name: p for p in (
    MicroParameter("emod", "Pa", 1.0e8, (0.0, math.inf), (1e5, 1e11), "harmonic", "emod",
                   "effective modulus E*: kn = A·E*/L (PFC's deformability method); two "
                   "half-springs in series mix harmonically", low_open=True,
                   search=(2e6, 3e8), search_log=True),
    MicroParameter("kratio", "-", 1.0, (0.0, math.inf), (0.1, 20.0), "mean", "kratio",
                   "normal-to-shear stiffness ratio kn/ks", low_open=True, search=(1.0, 5.0)),
    MicroParameter("fric", "-", 0.5, (0.0, math.inf), (0.0, 10.0), "min", "fric",
                   "Coulomb friction coefficient; the weaker side governs slip",
                   search=(0.05, 3.0), search_log=True),
    # the rolling moment is limited to rr_fric·R̄·Fn: above 1 its lever arm would exceed
    # the grain, so 1 is the physical limit (the effects registry widens its search to it)
    MicroParameter("rr_fric", "-", 0.0, (0.0, 1.0), (0.0, 1.0), "min", "rr_fric",
                   "rolling-resistance coefficient (PFC rrlinear); kr = ks·R̄², "
                   "|M| <= rr_fric·R̄·Fn; 0 switches it off", search=(0.0, 0.5)),
    MicroParameter("cb_tens", "Pa", 0.0, (0.0, math.inf), (0.0, 1e8), "min", "cb_tenf",
                   "contact-bond tensile strength as a stress on the contact section A "
                   "(PFC's cb_tenf = strength × A); 0: never bonds", search=(1e3, 2e6),
                   search_log=True),
    MicroParameter("cb_shears", "Pa", 0.0, (0.0, math.inf), (0.0, 1e8), "min", "cb_shearf",
                   "contact-bond shear strength as a stress on A (PFC's cb_shearf)"),
    MicroParameter("dp_nratio", "-", 0.0, (0.0, 0.999), (0.0, 0.999), "min", "dp_nratio",
                   "normal viscous damping ratio β of the contact dashpot"),
    # the Hertz law's (PFC hertz: hz_shear, hz_poiss); PFC gives them per contact, jackdem
    # mixes two materials' by their mean (set_pair overrides); 0: not a Hertz material
    MicroParameter("hz_shear", "Pa", 0.0, (0.0, math.inf), (0.0, 1e12), "mean", "hz_shear",
                   "shear modulus G of the Hertz law"),
    MicroParameter("hz_poiss", "-", 0.0, (0.0, 0.4999), (0.0, 0.4999), "mean", "hz_poiss",
                   "Poisson's ratio ν of the Hertz law (0 <= ν < 0.5)"),
    MicroParameter("damp", "-", 0.7, (0.0, 1.0), (0.0, 0.99), "particle", "damp",
                   "local (non-viscous) damping of a particle (PFC ball property)"),
    MicroParameter("density", "kg/m³", 2650.0, (0.0, math.inf), (100.0, 30000.0),
                   "particle", "density", "particle density (2D discs 1 m thick)",
                   low_open=True),
)}

#: the parameters of the contact pair table, in the order of its first axis (the table
#: then holds the pair's law id, :data:`LAW_ROW`)
PAIR_FIELDS = tuple(p.name for p in MICRO_PARAMETERS.values() if p.mixing != "particle")
LAW_ROW = len(PAIR_FIELDS)
#: parameters added after records of materials were first written: left out of a
#: material's record while at their default, so older records still compare equal
LATER_PARAMETERS = ("hz_shear", "hz_poiss")


def parameter(name: str) -> MicroParameter:
    if name not in MICRO_PARAMETERS:
        raise ValueError(f"unknown micro-parameter {name!r}; allowed "
                         f"{', '.join(MICRO_PARAMETERS)}")
    return MICRO_PARAMETERS[name]
