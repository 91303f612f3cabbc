"""Contact micro-parameters with PFC names, and the pair table the kernels read.

A :class:`Material` describes one kind of particle (or wall). Contacts between two
materials use the *pair table* built by :class:`Materials`; the mixing rule for a contact
between materials ``a`` and ``b`` is

* ``emod``: harmonic mean ``2·Ea·Eb/(Ea+Eb)`` — two half-springs in series, which gives
  back ``E`` when both sides are the same material;
* ``kratio``: arithmetic mean;
* ``fric``, ``rr_fric``, ``cb_tens``, ``cb_shears``, ``dp_nratio``: the smaller of the two
  (the weaker side governs slip, rolling and bond failure).

Any pair can be overridden explicitly with :meth:`Materials.set_pair` (for instance the
pile–soil friction of a jacking run).

Units: ``emod``, ``cb_tens``, ``cb_shears`` in Pa; ``density`` in kg/m³ (2D discs of
1 m thickness, so mass per metre = ρ·π·r²).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from . import contact_laws
from .parameters import LATER_PARAMETERS, LAW_ROW, MICRO_PARAMETERS, PAIR_FIELDS


@dataclass(frozen=True)
class Material:
    """One contact material (PFC ``linear`` / ``linearcbond`` / ``rrlinear`` parameters).

    Attributes
    ----------
    name: label used in messages and outputs.
    density: particle density ρ (kg/m³); unused for walls.
    emod: effective modulus E* (Pa); kn = A·E*/L with A = 2·min(r1, r2)·1 m, L = r1 + r2
        (ball–wall: A = 2·r, L = r), as in PFC's deformability method.
    kratio: normal-to-shear stiffness ratio kn/ks (> 0).
    fric: Coulomb friction coefficient (>= 0).
    rr_fric: rolling-resistance coefficient (>= 0; 0 switches rolling resistance off);
        kr = ks·R̄², |M| <= rr_fric·R̄·Fn with R̄ = r1·r2/(r1 + r2) (ball–wall: R̄ = r).
    cb_tens, cb_shears: contact-bond strengths as stresses on the contact section A (Pa);
        0 means the material never bonds.
    damp: local (non-viscous) damping coefficient of particles of this material.
    dp_nratio: normal viscous damping ratio β of the contact dashpot (0 <= β < 1).
    hz_shear, hz_poiss: shear modulus G (Pa) and Poisson's ratio ν of the Hertz law.

    Which contact law a material's contacts follow is said where it joins a
    :class:`Materials` table (``add(material, law=...)``), not inferred from its values.
    """

    name: str = "default"
    density: float = 2650.0
    emod: float = 1.0e8
    kratio: float = 1.0
    fric: float = 0.5
    rr_fric: float = 0.0
    cb_tens: float = 0.0
    cb_shears: float = 0.0
    damp: float = 0.7
    dp_nratio: float = 0.0
    hz_shear: float = 0.0
    hz_poiss: float = 0.0

    def __post_init__(self):
        owner = f"Material[{self.name!r}]"
        for name, declared in MICRO_PARAMETERS.items():  # one table: dem.parameters
            declared.check(getattr(self, name), owner)

    def to_dict(self) -> dict:
        """The material as records hold it; the Hertz parameters only when set, so the
        records of materials made before the Hertz law compare equal."""
        out = asdict(self)
        for name in LATER_PARAMETERS:
            if out[name] == MICRO_PARAMETERS[name].default:
                out.pop(name)
        return out


@dataclass
class Materials:
    """Ordered material table; particles and walls refer to entries by index.

    ``laws[k]`` is the contact law of material k (:mod:`.contact_laws`; "linear" unless
    given). A material whose law does not read one of its parameters set away from off
    is refused (a bond strength on a ``linear`` material would silently do nothing).
    The law of a contact between two materials follows :func:`.contact_laws.meet`, or
    ``set_pair(a, b, law=...)``.
    """

    items: list[Material] = field(default_factory=list)
    overrides: dict[tuple[int, int], dict[str, float]] = field(default_factory=dict)
    laws: list[str] | None = None
    law_overrides: dict[tuple[int, int], str] = field(default_factory=dict)

    def __post_init__(self):
        if self.laws is None:
            self.laws = ["linear"] * len(self.items)
        self.laws = list(self.laws)
        if len(self.laws) != len(self.items):
            raise ValueError(f"Materials.laws has {len(self.laws)} entries for "
                             f"{len(self.items)} materials")
        for k, (material, name) in enumerate(zip(self.items, self.laws)):
            self._check_law(material, name, f"Materials material {k}")

    @staticmethod
    def _check_law(material: Material, name: str, where: str) -> None:
        contact_laws.law(name)  # a known law
        defaults = {k: p.default for k, p in MICRO_PARAMETERS.items()
                    if p.mixing != "particle"}
        unused = contact_laws.unused_parameters(name, material.to_dict(), defaults)
        if unused:
            needs = [n for n, lw in contact_laws.LAWS.items()
                     if set(unused) <= set(lw.parameters)]
            raise ValueError(f"{where} ({material.name!r}): law {name!r} does not read "
                             f"{', '.join(f'{u} = {getattr(material, u)!r}' for u in unused)}"
                             f": give the material the law that does "
                             f"({' or '.join(needs) or 'none declared'}), or set "
                             "them to 0")
        if name == "hertz" and not (material.hz_shear > 0 and material.hz_poiss >= 0):
            raise ValueError(f"{where} ({material.name!r}): the hertz law needs hz_shear "
                             f"> 0 (Pa), got {material.hz_shear!r}")

    def add(self, material: Material, law: str = "linear") -> int:
        if not isinstance(material, Material):
            raise TypeError(f"Materials.add expects a Material, got {type(material).__name__}")
        self._check_law(material, law, f"Materials.add material {len(self.items)}")
        self.items.append(material)
        self.laws.append(law)
        return len(self.items) - 1

    def law_of(self, index: int) -> str:
        return self.laws[index]

    def pair_law(self, a: int, b: int) -> str:
        """The contact law where materials ``a`` and ``b`` meet: the pair's own, else
        the rule of :func:`.contact_laws.meet`; an error where there is none."""
        key = (min(a, b), max(a, b))
        if key in self.law_overrides:
            return self.law_overrides[key]
        found = contact_laws.meet(self.laws[a], self.laws[b])
        if found is None:
            raise ValueError(f"materials {a} ({self.items[a].name!r}, {self.laws[a]}) and "
                             f"{b} ({self.items[b].name!r}, {self.laws[b]}) meet with no "
                             "rule: name the law of their contacts with "
                             "Materials.set_pair(a, b, law=...)")
        return found

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> Material:
        return self.items[index]

    def index(self, name: str) -> int:
        for i, m in enumerate(self.items):
            if m.name == name:
                return i
        raise ValueError(f"unknown material {name!r}; known: {[m.name for m in self.items]}")

    def set_pair(self, a: int, b: int, law: str | None = None, **params: float) -> None:
        """Override mixed parameters (and, with ``law``, the contact law) for contacts
        between materials ``a`` and ``b``."""
        for idx in (a, b):
            self.check_id(idx, "Materials.set_pair material")
        if law is not None:
            contact_laws.law(law)
            self.law_overrides[(min(a, b), max(a, b))] = law
        for key, value in params.items():
            if key not in PAIR_FIELDS:
                raise ValueError(f"Materials.set_pair: unknown parameter {key!r}; allowed "
                                 f"{PAIR_FIELDS}")
            MICRO_PARAMETERS[key].check(value, "Materials.set_pair")
        key = (min(a, b), max(a, b))
        self.overrides.setdefault(key, {}).update({k: float(v) for k, v in params.items()})

    def check_id(self, idx: int, what: str) -> None:
        if not (0 <= int(idx) < len(self.items)):
            raise ValueError(f"{what} = {idx} is unknown: allowed 0..{len(self.items) - 1}")

    def check_ids(self, ids: np.ndarray, what: str) -> None:
        """Every entry of ``ids`` must name a material; the error gives the first bad one."""
        ids = np.asarray(ids)
        bad = (ids < 0) | (ids >= len(self.items))
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"{what}[{k}] = {ids[k]} is an unknown material: "
                             f"allowed 0..{len(self.items) - 1}")

    def mixed(self, a: int, b: int) -> dict[str, float]:
        ma, mb = self.items[a], self.items[b]
        out = {name: MICRO_PARAMETERS[name].mix(getattr(ma, name), getattr(mb, name))
               for name in PAIR_FIELDS}
        out.update(self.overrides.get((min(a, b), max(a, b)), {}))
        return out

    def pair_table(self) -> np.ndarray:
        """Array of shape (len(PAIR_FIELDS) + 1, n, n): the mixed parameters, then the
        pair's law id (row LAW_ROW), which the kernels dispatch on."""
        n = len(self.items)
        if n == 0:
            raise ValueError("Materials is empty: add at least one Material")
        table = np.zeros((len(PAIR_FIELDS) + 1, n, n))
        for a in range(n):
            for b in range(n):
                mix = self.mixed(a, b)
                for f, name in enumerate(PAIR_FIELDS):
                    table[f, a, b] = mix[name]
                table[LAW_ROW, a, b] = contact_laws.law(self.pair_law(a, b)).law_id
        return table

    def fingerprint(self) -> int:
        """Changes whenever a material or a pair override does (however it was edited), so
        a simulation can tell that its pair table is stale."""
        overrides = tuple(sorted((k, tuple(sorted(v.items()))) for k, v in self.overrides.items()))
        return hash((tuple(self.items), overrides, tuple(self.laws),
                     tuple(sorted(self.law_overrides.items()))))

    def damp_array(self) -> np.ndarray:
        return np.array([m.damp for m in self.items], dtype=np.float64)

    def to_json(self) -> dict:
        return {
            "items": [m.to_dict() for m in self.items],
            "overrides": [[a, b, p] for (a, b), p in self.overrides.items()],
            "laws": list(self.laws),
            "law_overrides": [[a, b, name] for (a, b), name in self.law_overrides.items()],
        }

    @classmethod
    def from_json(cls, data: dict) -> "Materials":
        items = [Material(**d) for d in data["items"]]
        laws = data.get("laws")
        if laws is None:
            # a record from before laws were named: each material follows the law its
            # values then switched on (bond strengths, rolling friction)
            laws = [contact_laws.linear_law(m.cb_tens > 0 and m.cb_shears > 0,
                                            m.rr_fric > 0) for m in items]
        mats = cls(items, laws=laws)
        for a, b, p in data.get("overrides", []):
            mats.set_pair(int(a), int(b), **p)
        for a, b, name in data.get("law_overrides", []):
            mats.set_pair(int(a), int(b), law=name)
        if data.get("laws") is None:
            # ... and so did a pair whose own values did (a pile's bonds, its rolling)
            for a, b in list(mats.overrides):
                mix = mats.mixed(a, b)
                then = contact_laws.linear_law(mix["cb_tens"] > 0 and mix["cb_shears"] > 0,
                                               mix["rr_fric"] > 0)
                if then != mats.pair_law(a, b):
                    mats.set_pair(a, b, law=then)
        return mats
