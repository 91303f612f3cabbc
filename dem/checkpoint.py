"""Checkpoint and restore the complete simulation state to ``.npz`` (atomic write).

Everything that influences later steps is saved — particle, wall and servo arrays, the
pair lists in their exact order with their history, the rebuild reference positions,
timestep, clocks and counters — so a restored run continues bit-identically.
"""
from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

import numpy as np

from .atomic import atomic_open
from .materials import Materials
from .state import Contacts, Particles, Walls

FORMAT = "jackdem.dem.checkpoint/1"
_SCALARS = ("dt", "safety", "skin", "density_scale", "sort_every", "time", "step", "rebuilds",
            "rebuilds_since_sort", "lost_bonds", "threads")


def _group(obj, prefix):
    return {f"{prefix}.{f.name}": getattr(obj, f.name) for f in fields(obj)}


def save(sim, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "format": FORMAT,
        "gravity": list(sim.gravity),
        "domain": list(sim.domain),
        "dt_fixed": sim._dt_fixed,
        "stale": sim._stale,
        "materials": sim.materials.to_json(),
        **{k: getattr(sim, k) for k in _SCALARS},
    }
    arrays = {**_group(sim.particles, "p"), **_group(sim.walls, "w"),
              **_group(sim.contacts, "c"), **_group(sim.servo, "s"),
              "force": sim.force, "torque": sim.torque}
    with atomic_open(path, "wb") as fh:
        np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)
    return path


def load(path):
    from .simulation import Servo, Simulation

    with np.load(Path(path), allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path}: not a jackdem DEM checkpoint (format {meta.get('format')!r})")

        def build(cls, prefix):
            return cls(**{f.name: data[f"{prefix}.{f.name}"].copy() for f in fields(cls)})

        particles, walls = build(Particles, "p"), build(Walls, "w")
        contacts, servo = build(Contacts, "c"), build(Servo, "s")
        force, torque = data["force"].copy(), data["torque"].copy()
    sim = Simulation(particles, walls, Materials.from_json(meta["materials"]),
                     gravity=tuple(meta["gravity"]), dt=meta["dt"] if meta["dt_fixed"] else None,
                     safety=meta["safety"], skin=meta["skin"],
                     density_scale=meta["density_scale"], domain=tuple(meta["domain"]),
                     sort_every=meta["sort_every"], threads=meta["threads"], servo=servo,
                     contacts=contacts)
    for k in ("dt", "time", "step", "rebuilds", "rebuilds_since_sort", "lost_bonds"):
        setattr(sim, k, meta[k])
    sim._stale = meta["stale"]
    sim.force, sim.torque = force, torque
    sim._alloc_work()
    return sim
