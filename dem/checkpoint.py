"""Checkpoint and restore the complete simulation state to ``.npz`` (atomic write).

The state itself comes from :meth:`dem.Simulation.export_state`: particle, wall and
servo arrays, the pair lists in their exact order with their history, the rebuild
reference positions, timestep, clocks and counters. A restored run
(:meth:`dem.Simulation.from_state`) therefore continues bit-identically. This module owns
only the file: one JSON metadata entry plus the named arrays.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .atomic import atomic_open

FORMAT = "jackdem.dem.checkpoint/1"


def write(path, meta: dict, arrays: dict) -> Path:
    """One checkpoint file: the metadata as JSON beside the named arrays."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "wb") as fh:
        np.savez(fh, meta=np.array(json.dumps({"format": FORMAT, **meta})), **arrays)
    return path


def read(path) -> tuple[dict, dict]:
    """(metadata, arrays) of a checkpoint file, with a clear error for anything else."""
    with np.load(Path(path), allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path}: not a jackdem DEM checkpoint (format {meta.get('format')!r})")
        return meta, {k: data[k] for k in data.files if k != "meta"}
