"""The one JSON sanitiser: numpy scalars and arrays, paths and tuples made JSON types.

:func:`json_ready` also writes non-finite floats as null (strict JSON, for metrics that
any reader takes); :func:`json_default`, the ``default=`` hook of every ``json.dumps`` of
a record that is read back by jackdem, keeps NaN as Python's JSON does, so that a failed
measurement reads back as the NaN it was."""
from __future__ import annotations

import math
from pathlib import PurePath

import numpy as np


def json_ready(value):
    """``value`` with JSON types only (recursively); NaN and ±inf become None."""
    if isinstance(value, dict):
        return {str(k) if not isinstance(k, str) else k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(float(value)) else None
    if isinstance(value, PurePath):
        return str(value)
    return value


def json_default(value):
    """``json.dumps(..., default=json_default)``: numpy values and paths as JSON types."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, PurePath):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
