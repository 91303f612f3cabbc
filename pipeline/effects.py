"""Physical effects the calibrated models leave out, as switchable model options.

One registry (:data:`EFFECTS`). Each effect declares its parameters (unit, "off" value,
bounds, scale) and the models it applies to (``lab``, ``pile``). An effect is off unless
a configuration names it, as ``{"effects": {"rolling_resistance": {"rr_fric": 0.2}}}``
in a ``--params`` file, or the ``effects`` field of a jacking config. A parameter left
out keeps its off value. The physics lives in the models:

* lab: :func:`apply_lab` edits the soil sample and the loading before a test;
* pile: :mod:`.pile.site` (soil materials before settling, layer boundaries) and
  :mod:`.pile.jacking` (pile–soil contacts, top-layer disturbance, speed, force mapping)
  read the values through :func:`value`.

Adding a candidate means adding an entry here. Only new physics touches a model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from jackdem.dem.parameters import MICRO_PARAMETERS as DECLARED


LAB, PILE = "lab", "pile"

#: the parts of a field gap an effect can stand for (issue 24): a diagnosis reports the
#: share of its gap each part explains (:mod:`.discrepancy.parts`); the record itself is
#: judged there too, by the share of the χ² its suspect segment carries
PARTS = {"geometry": "2D geometry (plane strain against a tube)",
         "soil": "soil and pile–soil interface (strength, particle shape, adhesion, "
                 "stress state)",
         "construction": "construction (joints, shaking, jacking speed)",
         "profile": "site profile (layer boundaries)"}


@dataclass(frozen=True)
class EffectParameter:
    """One parameter of an effect. ``off`` gives back the model without the effect."""

    name: str
    unit: str
    off: float
    low: float
    high: float
    log: bool = False
    doc: str = ""
    #: the physical limit a diagnosis may widen the search range to, once, when a fit
    #: ends on a bound (None: the range is the limit); ``limit_why`` says where it comes
    #: from
    limit_low: float | None = None
    limit_high: float | None = None
    limit_why: str = ""

    @property
    def allowed(self) -> tuple[float, float]:
        """The values a configuration may give: the search range or its physical limit."""
        return (self.low if self.limit_low is None else self.limit_low,
                self.high if self.limit_high is None else self.limit_high)

    def check(self, effect: str, value) -> float:
        lo, hi = self.allowed
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or not (lo <= value <= hi):
            raise ValueError(f"effects.{effect}.{self.name} = {value!r} is out of range: "
                             f"allowed {lo:g}..{hi:g}"
                             + ("" if self.unit == "-" else f" {self.unit}"))
        return float(value)


@dataclass(frozen=True)
class Effect:
    name: str
    summary: str
    models: tuple[str, ...]
    #: the effect's parameters; a per-layer effect has none of its own but
    #: ``per_layer``, one parameter per layer of the current site
    fixed: tuple[EffectParameter, ...]
    #: which part of a field gap it stands for (a key of :data:`PARTS`)
    part: str
    per_layer: EffectParameter | None = None

    @property
    def parameters(self) -> tuple[EffectParameter, ...]:
        if self.per_layer is None:
            return self.fixed
        from .field import layer_keys
        p = self.per_layer
        return tuple(replace(p, name=key, doc=f"{p.doc} in {key}") for key in layer_keys())

    def parameter(self, name: str) -> EffectParameter:
        for p in self.parameters:
            if p.name == name:
                return p
        raise ValueError(f"effects.{self.name}: unknown parameter {name!r}; allowed "
                         f"{', '.join(p.name for p in self.parameters)}")

    def off(self) -> dict[str, float]:
        return {p.name: p.off for p in self.parameters}

    def describe(self) -> dict:
        return {"name": self.name, "summary": self.summary, "models": list(self.models),
                "part": self.part,
                "parameters": [{"name": p.name, "unit": p.unit, "off": p.off, "low": p.low,
                                "high": p.high, "log": p.log, "doc": p.doc,
                                "limit": list(p.allowed), "limit_why": p.limit_why}
                               for p in self.parameters]}


def _per_layer(doc: str, low: float = 0.1, high: float = 3.0, **limits) -> EffectParameter:
    """The template of a per-layer parameter: named after each layer of the site."""
    return EffectParameter("layer", "-", 1.0, low, high, log=True, doc=doc, **limits)


EFFECTS: dict[str, Effect] = {e.name: e for e in (
    Effect("rolling_resistance",
           "particle shape as rolling resistance (PFC rrlinear) in every soil, and at "
           "pile-soil contacts (the minimum mixing rule would switch it off there)",
           (LAB, PILE),
           (EffectParameter("rr_fric", "-", 0.0, *DECLARED["rr_fric"].search,
                            doc="rolling-resistance coefficient",
                            limit_high=DECLARED["rr_fric"].valid[1],
                            limit_why="the rolling moment is limited to rr_fric x the "
                                      "radius x the normal force: above 1 its lever arm "
                                      "would exceed the grain"),),
           part="soil"),
    Effect("bond_strength_ratio",
           "contact-bond shear strength a multiple of the tensile strength (Table 2 ties "
           "them 1:1), in the bonded layers",
           (LAB, PILE),
           (EffectParameter("shear_to_tension", "-", 1.0, 0.2, 5.0, log=True,
                            doc="cb_shears / cb_tens"),),
           part="soil"),
    Effect("loading_rate",
           "loading faster than the quasi-static protocol (inertia; the rate study shows "
           "rate raises bonded-soil cohesion)",
           (LAB, PILE),
           (EffectParameter("factor", "-", 1.0, 1.0, 30.0, log=True,
                            doc="platen or pile speed / the protocol's"),),
           part="construction"),
    Effect("interface_friction",
           "pile-soil friction a multiple of the soil-soil friction, per layer",
           (PILE,), (), part="soil", per_layer=_per_layer("pile-soil fric / soil fric")),
    Effect("layer_strength",
           "in-situ strength unlike the lab's: a layer's soil-soil friction and contact-bond "
           "strengths scaled together (the diagnosis can then say 'the filling sand would "
           "need N x its Table 1 strength')",
           (LAB, PILE), (), per_layer=_per_layer(
               "fric, cb_tens and cb_shears factor", 0.5, 10.0, limit_low=0.25,
               limit_high=25.0,
               limit_why="a judgement, not a law: at 25 x, the fill's calibrated particle "
                         "friction (0.11) reaches 2.8, near the top of the calibration's "
                         "own search range (3.0); a layer beyond it is not a soil that "
                         "calibration could describe. At 0.25 x a sand keeps a quarter of "
                         "its friction"),
           part="soil"),
    Effect("layer_boundary_offset",
           "layer boundaries deeper (+) or shallower (-) than the site's profile (Table 1 "
           "thicknesses vary strongly across the site)",
           (PILE,),
           tuple(EffectParameter(f"boundary_{k}_m", "m", 0.0, -0.6, 0.6,
                                 doc=f"shift of the {k}. layer boundary from the top")
                 for k in (1, 2, 3)),
           part="profile"),
    Effect("shallow_disturbance",
           "the top layer loosened by pile shaking (paper Sec. 3: 'large shaking of the "
           "test pile' in the filling sand): friction and bond strength lowered after "
           "settling",
           (PILE,),
           (EffectParameter("strength_loss", "-", 0.0, 0.0, 0.9,
                            doc="fraction of the top layer's fric and bond strength lost",
                            limit_high=0.99,
                            limit_why="a layer cannot lose more than all its strength"),),
           part="construction"),
    Effect("axisymmetric_plug",
           "a tube's plug, not a slot's: a plug between two walls arches by a Janssen "
           "exponent 2·K·tanδ·L/W, a tube's by 4·K·tanδ·L/D, so the inner faces get the "
           "friction times the factor (2: the tube's exponent at W = D) and the inner "
           "force is mapped as the tube's for the same stresses (π·Di/(2·factor) per "
           "metre instead of π·Di/2; at 2, plug base stress × π·Di²/4)",
           (PILE,),
           (EffectParameter("inner_friction_factor", "-", 1.0, 1.0, 3.0,
                            doc="inner-face friction / the layer's pile-soil friction"),),
           part="geometry"),
    Effect("pile_wall_bonds",
           "adhesion of the bonded layers to the pile: ball-wall contacts of the pile get "
           "the linear contact-bond model (PFC can bond ball-facet contacts), with the "
           "layer's own bond strengths times the ratio. A contact bonds as it forms and "
           "breaks in tension or shear as a soil bond does, so the soil sliding along the "
           "pile (outside, or a plug moving up the bore) must break its adhesion first; "
           "the sands have no bonds and stay frictional",
           (PILE,),
           (EffectParameter("strength_ratio", "-", 0.0, 0.0, 2.0,
                            doc="pile-soil bond strengths / the layer's soil-soil "
                                "cb_tens and cb_shears (0: off)", limit_high=5.0,
                            limit_why="a judgement: steel-clay adhesion is at most the "
                                      "soil's undrained strength (alpha <= 1), and a "
                                      "contact bond 5 x the soil's own is far beyond "
                                      "that"),),
           part="soil"),
    Effect("section_joints",
           "construction: the piles come in 2 m sections (paper Sec. 2.3), so the jacking "
           "stops at every joint (2 m, 4 m, ...) while the next section is welded on; the "
           "pile stands still there, the soil relaxing under its load, then restarts",
           (PILE,),
           (EffectParameter("pause_s", "s", 0.0, 0.0, 10.0,
                            doc="model seconds the pile stands at each joint (at the "
                                "quick preset's 0.02 m/s, 1 s is one 0.02 m row's push)"),),
           part="construction"),
    Effect("in_situ_stress",
           "an in-situ stress state: before the pile starts, the container's side walls "
           "(in segments) are servoed to K0 = factor x (1 - sin phi) of each layer (Jaky, "
           "phi from Table 1) at the geostatic vertical stress, instead of whatever "
           "gravity settling between rigid walls leaves (the settled K0 is measured and "
           "recorded either way)",
           (PILE,),
           (EffectParameter("k0_factor", "-", 0.0, 0.0, 2.0,
                            doc="K0 / (1 - sin phi); 0 (off): the settled state. Below the "
                                "active state (about 0.5 here) the soil yields and the "
                                "walls stop at the K0 they reached (recorded)"),),
           part="soil"),
    Effect("shaft_factor_3d",
           "the 2D-to-3D mapping of shaft friction (a plane-strain wall is not a pipe's "
           "curved face): outer and inner friction scaled",
           (PILE,),
           (EffectParameter("factor", "-", 1.0, 0.3, 3.0, log=True,
                            doc="multiplier on the mapped outer and inner friction"),),
           part="geometry"),
)}


def check_effects(effects, model: str | None = None, where: str = "effects") -> dict:
    """Validate ``{name: {parameter: value}}``: known names, known parameters in range,
    and (given ``model``) effects that apply to it. Missing parameters take their off
    value. Returns a plain, complete copy."""
    if effects is None:
        return {}
    if not isinstance(effects, dict):
        raise ValueError(f"{where} must be an object {{effect: {{parameter: value}}}}, got "
                         f"{type(effects).__name__}")
    out = {}
    for name, values in effects.items():
        if name not in EFFECTS:
            raise ValueError(f"{where}: unknown effect {name!r}; allowed {', '.join(EFFECTS)}")
        effect = EFFECTS[name]
        if model is not None and model not in effect.models:
            raise ValueError(f"{where}.{name} applies to {'/'.join(effect.models)} models, "
                             f"not {model}")
        if not isinstance(values, dict):
            raise ValueError(f"{where}.{name} must be an object of parameters, got "
                             f"{values!r}")
        full = effect.off()
        for key, v in values.items():
            full[key] = effect.parameter(key).check(name, v)
        out[name] = full
    return out


def value(effects: dict | None, name: str, parameter: str) -> float:
    """The parameter's value in ``effects``, or its off value when the effect is absent."""
    effect = EFFECTS[name]
    if effects and name in effects and parameter in effects[name]:
        return float(effects[name][parameter])
    return effect.parameter(parameter).off


def merge(*layers: dict | None) -> dict:
    """Later effect dictionaries override earlier ones, parameter by parameter."""
    out: dict = {}
    for effects in layers:
        for name, values in (effects or {}).items():
            out.setdefault(name, {}).update(values)
    return out


def lab_applicable(name: str, sample) -> str | None:
    """None if the effect can act on this lab sample, else the reason it cannot."""
    effect = EFFECTS[name]
    if LAB not in effect.models:
        return f"{name} is a pile-only effect"
    if name == "bond_strength_ratio" and not sample.bonded:
        return "the layer is not bonded"
    return None


def apply_lab(sample, settings, effects: dict | None, layer: str | None = None):
    """(sample, loading settings) with the lab effects of ``effects`` switched on
    (``layer``: the sample's layer key, for the per-layer effects)."""
    effects = check_effects(effects, LAB)
    if "layer_strength" in effects and layer is not None:
        f = value(effects, "layer_strength", layer)
        m = sample.material
        sample = sample.with_params(fric=f * m.fric, cb_tens=f * m.cb_tens,
                                    cb_shears=f * m.cb_shears)
    if "rolling_resistance" in effects:
        rr = value(effects, "rolling_resistance", "rr_fric")
        sample = replace(sample, rolling=rr > 0 or sample.rolling).with_params(rr_fric=rr)
    if "bond_strength_ratio" in effects and sample.bonded:
        ratio = value(effects, "bond_strength_ratio", "shear_to_tension")
        sample = sample.with_params(cb_shears=ratio * sample.material.cb_tens)
    if "loading_rate" in effects:
        settings = settings.faster(value(effects, "loading_rate", "factor"))
    return sample, settings


def soil_params_with_effects(params: dict, bonded: bool, effects: dict | None,
                             key: str | None = None) -> dict:
    """A layer's micro-parameters with the soil-level pile effects (rolling resistance,
    bond strength ratio, the layer ``key``'s strength factor) applied before the site is
    generated."""
    params = dict(params)
    if effects and "layer_strength" in effects and key is not None:
        f = value(effects, "layer_strength", key)
        for name in ("fric", "cb_tens", "cb_shears"):
            params[name] = f * params.get(name, 0.0)
    if effects and "rolling_resistance" in effects:
        params["rr_fric"] = value(effects, "rolling_resistance", "rr_fric")
    if effects and "bond_strength_ratio" in effects and bonded:
        params["cb_shears"] = value(effects, "bond_strength_ratio", "shear_to_tension") \
            * params["cb_tens"]
    return params


def help_text() -> str:
    """Every effect with its parameters, for ``--help``."""
    lines = []
    for e in EFFECTS.values():
        ps = ", ".join(f"{p.name} [{p.low:g}..{p.high:g}{' ' + p.unit if p.unit != '-' else ''}"
                       f", off {p.off:g}" + (f", widened to {p.allowed[0]:g}.."
                                             f"{p.allowed[1]:g} at most"
                                             if p.allowed != (p.low, p.high) else "") + "]"
                       for p in e.parameters)
        lines.append(f"{e.name} ({'/'.join(e.models)}): {ps}")
    return "; ".join(lines)
