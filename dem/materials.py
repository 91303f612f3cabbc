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

from .parameters import MICRO_PARAMETERS, PAIR_FIELDS  # noqa: F401 (PAIR_FIELDS re-exported)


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

    def __post_init__(self):
        owner = f"Material[{self.name!r}]"
        for name, declared in MICRO_PARAMETERS.items():  # one table: dem.parameters
            declared.check(getattr(self, name), owner)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Materials:
    """Ordered material table; particles and walls refer to entries by index."""

    items: list[Material] = field(default_factory=list)
    overrides: dict[tuple[int, int], dict[str, float]] = field(default_factory=dict)

    def add(self, material: Material) -> int:
        if not isinstance(material, Material):
            raise TypeError(f"Materials.add expects a Material, got {type(material).__name__}")
        self.items.append(material)
        return len(self.items) - 1

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> Material:
        return self.items[index]

    def index(self, name: str) -> int:
        for i, m in enumerate(self.items):
            if m.name == name:
                return i
        raise ValueError(f"unknown material {name!r}; known: {[m.name for m in self.items]}")

    def set_pair(self, a: int, b: int, **params: float) -> None:
        """Override mixed parameters for contacts between materials ``a`` and ``b``."""
        for idx in (a, b):
            self.check_id(idx, "Materials.set_pair material")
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
        """Array of shape (len(PAIR_FIELDS), n, n) with the mixed parameters."""
        n = len(self.items)
        if n == 0:
            raise ValueError("Materials is empty: add at least one Material")
        table = np.zeros((len(PAIR_FIELDS), n, n))
        for a in range(n):
            for b in range(n):
                mix = self.mixed(a, b)
                for f, name in enumerate(PAIR_FIELDS):
                    table[f, a, b] = mix[name]
        return table

    def fingerprint(self) -> int:
        """Changes whenever a material or a pair override does (however it was edited), so
        a simulation can tell that its pair table is stale."""
        overrides = tuple(sorted((k, tuple(sorted(v.items()))) for k, v in self.overrides.items()))
        return hash((tuple(self.items), overrides))

    def damp_array(self) -> np.ndarray:
        return np.array([m.damp for m in self.items], dtype=np.float64)

    def to_json(self) -> dict:
        return {
            "items": [m.to_dict() for m in self.items],
            "overrides": [[a, b, p] for (a, b), p in self.overrides.items()],
        }

    @classmethod
    def from_json(cls, data: dict) -> "Materials":
        mats = cls([Material(**d) for d in data["items"]])
        for a, b, p in data.get("overrides", []):
            mats.set_pair(int(a), int(b), **p)
        return mats
