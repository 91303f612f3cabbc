"""Checkpoint and restore the complete simulation state to ``.npz`` (atomic write).

The state itself comes from :meth:`dem.Simulation.export_state`: particle, wall and
servo arrays, the pair lists in their exact order with their history, the rebuild
reference positions, timestep, clocks and counters. A restored run
(:meth:`dem.Simulation.from_state`) therefore continues bit-identically. This module owns
only the file: one JSON metadata entry plus the named arrays.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from .kit.atomic import atomic_open

FORMAT = "jackdem.dem.checkpoint/1"


def write(path, meta: dict, arrays: dict) -> Path:
    """One checkpoint file: the metadata as JSON beside the named arrays."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "wb") as fh:
        np.savez(fh, meta=np.array(json.dumps({"format": FORMAT, **meta})), **arrays)
    return path


class CheckpointError(ValueError):
    """A checkpoint file that cannot be read: damaged, cut short, or not one."""


def read(path) -> tuple[dict, dict]:
    """(metadata, arrays) of a checkpoint file, with a clear error for anything else:
    the file is named, and pickled data are never loaded (``allow_pickle`` stays off)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            arrays = {k: data[k] for k in data.files if k != "meta"}
    except FileNotFoundError:
        raise CheckpointError(f"{path}: checkpoint file not found") from None
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        # numpy's own advice for some of these is to allow pickles: never for a file
        # that may come from anywhere
        raise CheckpointError(f"{path}: cannot be read as a jackdem checkpoint (damaged, cut "
                              f"short, or another kind of file: {type(exc).__name__})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise CheckpointError(f"{path}: not a jackdem DEM checkpoint (format {found!r})")
    return meta, arrays
