"""Load and validate ``field_data/``: site layers (paper Table 1), the paper's calibration
(Table 2), the test set-up, the soil profiles of conditions a and b, and the six test piles.

Every loader checks columns, units and order and raises :class:`FieldDataError` naming
the file, the row and what is wrong. Paths default to the shipped ``field_data/``, found as
the package data ``jackdem.field_data`` (so a wheel works in any folder; in a source
checkout it is the repository's ``field_data/``), or to the folder named by the
environment variable ``JACKDEM_FIELD_DATA``.
"""
from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

#: environment variable naming another field-data folder (same layout as the shipped one)
FIELD_DATA_ENV = "JACKDEM_FIELD_DATA"


class FieldDataError(ValueError):
    """A field-data file is missing, malformed or inconsistent."""


def field_data_root() -> Path:
    """The field-data folder: ``$JACKDEM_FIELD_DATA`` if set, else the installed package
    data ``jackdem.field_data``, else (a source tree that is not installed) the folder
    beside the packages."""
    override = os.environ.get(FIELD_DATA_ENV)
    if override:
        root = Path(override).expanduser()
        if not (root / "soil_layers.csv").is_file():
            raise FieldDataError(f"{FIELD_DATA_ENV} = {override!r}: not a field-data folder "
                                 "(it has no soil_layers.csv); unset it to use the shipped "
                                 "field data")
        return root.resolve()
    spec = importlib.util.find_spec("jackdem.field_data")
    for location in (spec.submodule_search_locations or []) if spec else []:
        if (Path(location) / "soil_layers.csv").is_file():
            return Path(location).resolve()
    return Path(__file__).resolve().parent.parent / "field_data"


FIELD_DATA = field_data_root()

LAYER_KEYS = ("artificial_fill", "filling_sand", "medium_sand", "silty_clay", "coarse_sand")
CONTACT_MODELS = ("linear", "linear_contact_bond")
PROVENANCE = ("reported", "described", "interpolated")

LAYER_COLUMNS = ("id", "key", "name", "thickness_min_m", "thickness_max_m",
                 "bearing_capacity_kPa", "unit_weight_kN_m3", "c_kPa", "phi_deg", "es_MPa",
                 "contact_model")
TABLE2_COLUMNS = ("id", "key", "fric", "cb_tens_kPa", "cb_shears_kPa", "kratio", "emod_kPa")
KEY_POINT_COLUMNS = ("pile", "condition", "event", "depth_m", "value", "unit", "quote")
CURVE_COLUMNS = ("pile", "condition", "depth_m", "total_kN", "provenance")


def layer_key(name_or_id) -> str:
    """Layer key from a key or its paper number 1–5 (① … ⑤)."""
    if isinstance(name_or_id, str) and name_or_id in LAYER_KEYS:
        return name_or_id
    try:
        number = int(name_or_id)
    except (TypeError, ValueError):
        number = 0
    if 1 <= number <= 5:
        return LAYER_KEYS[number - 1]
    raise ValueError(f"layer = {name_or_id!r} is unknown: allowed {', '.join(LAYER_KEYS)} "
                     "or 1-5")


def read_table(path: Path, columns) -> pd.DataFrame:
    """A CSV with at least ``columns``; a clear error for a missing, unreadable or short file."""
    if not path.is_file():
        raise FieldDataError(f"{path}: file not found")
    try:
        df = pd.read_csv(path)
    except Exception as exc:  # pandas raises several parser error types
        raise FieldDataError(f"{path}: not readable as CSV ({exc})") from None
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise FieldDataError(f"{path}: missing column(s) {missing}; expected {list(columns)}")
    return df


def _numeric(df: pd.DataFrame, path: Path, column: str, allow_empty=False, low=None):
    values = pd.to_numeric(df[column], errors="coerce")
    bad = values.isna() & (~df[column].isna() if allow_empty else True)
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise FieldDataError(f"{path}: row {row + 2}, column {column!r}: "
                             f"{df[column].iloc[row]!r} is not a number")
    if low is not None and (values.dropna() < low).any():
        row = int(np.flatnonzero((values < low).to_numpy())[0])
        raise FieldDataError(f"{path}: row {row + 2}, column {column!r}: {values.iloc[row]} "
                             f"is below {low}")
    df[column] = values


def load_layers(root: Path = FIELD_DATA) -> pd.DataFrame:
    """Paper Table 1 with the contact model of Section 4.1.2, indexed by layer key."""
    path = Path(root) / "soil_layers.csv"
    df = read_table(path, LAYER_COLUMNS)
    for col in ("id", "thickness_min_m", "thickness_max_m", "bearing_capacity_kPa",
                "unit_weight_kN_m3", "phi_deg", "es_MPa"):
        _numeric(df, path, col, low=0)
    _numeric(df, path, "c_kPa", allow_empty=True, low=0)
    if sorted(df["key"]) != sorted(LAYER_KEYS):
        raise FieldDataError(f"{path}: layer keys {list(df['key'])} must be exactly "
                             f"{list(LAYER_KEYS)}")
    bad = ~df["contact_model"].isin(CONTACT_MODELS)
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise FieldDataError(f"{path}: row {row + 2}, contact_model "
                             f"{df['contact_model'].iloc[row]!r}: allowed {CONTACT_MODELS}")
    if (df["thickness_min_m"] > df["thickness_max_m"]).any():
        raise FieldDataError(f"{path}: thickness_min_m exceeds thickness_max_m")
    return df.set_index("key")


def load_table2(root: Path = FIELD_DATA) -> pd.DataFrame:
    """Paper Table 2 converted to kPa (cb: ×10², emod: ×10⁴), indexed by layer key."""
    path = Path(root) / "paper_table2.csv"
    df = read_table(path, TABLE2_COLUMNS)
    for col in ("id", "fric", "kratio", "emod_kPa"):
        _numeric(df, path, col, low=0)
    for col in ("cb_tens_kPa", "cb_shears_kPa"):
        _numeric(df, path, col, allow_empty=True, low=0)
    if sorted(df["key"]) != sorted(LAYER_KEYS):
        raise FieldDataError(f"{path}: layer keys must be exactly {list(LAYER_KEYS)}")
    return df.set_index("key")


def load_setup(root: Path = FIELD_DATA) -> dict:
    path = Path(root) / "test_setup.json"
    data = _read_json(path)
    pile = data.get("pile", {})
    for key in ("outer_diameter_m", "wall_thickness_m"):
        if not isinstance(pile.get(key), (int, float)) or pile[key] <= 0:
            raise FieldDataError(f"{path}: pile.{key} must be a positive number in metres")
    return data


def _read_json(path: Path) -> dict:
    if not path.is_file():
        raise FieldDataError(f"{path}: file not found")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise FieldDataError(f"{path}: invalid JSON ({exc})") from None


def load_profiles(root: Path = FIELD_DATA) -> dict[str, list[dict]]:
    """Layer sequence per condition: ``{"a": [{"key", "top_m", "bottom_m", ...}], ...}``."""
    path = Path(root) / "profiles.json"
    data = _read_json(path)
    out = {}
    for cond, spec in data.get("conditions", {}).items():
        layers = spec.get("layers", [])
        validate_profile(layers, f"{path}: condition {cond}")
        out[cond] = layers
    if set(out) != {"a", "b"}:
        raise FieldDataError(f"{path}: conditions {sorted(out)} must be exactly ['a', 'b']")
    return out


def validate_profile(layers: list[dict], where: str = "profile") -> None:
    """Layers must be known, start at 0 m, be contiguous and go downwards."""
    if not layers:
        raise FieldDataError(f"{where}: no layers")
    depth = 0.0
    for k, layer in enumerate(layers):
        if layer.get("key") not in LAYER_KEYS:
            raise FieldDataError(f"{where}: layer {k} key {layer.get('key')!r} is unknown; "
                                 f"allowed {LAYER_KEYS}")
        top, bottom = layer.get("top_m"), layer.get("bottom_m")
        if not all(isinstance(v, (int, float)) for v in (top, bottom)):
            raise FieldDataError(f"{where}: layer {k} needs numeric top_m and bottom_m (m)")
        if abs(top - depth) > 1e-9:
            raise FieldDataError(f"{where}: layer {k} ({layer['key']}) starts at {top} m but "
                                 f"the layer above ends at {depth} m")
        if bottom <= top:
            raise FieldDataError(f"{where}: layer {k} ({layer['key']}) depths out of order: "
                                 f"top {top} m, bottom {bottom} m")
        depth = bottom


def load_key_points(root: Path = FIELD_DATA) -> pd.DataFrame:
    """One row per reported fact about the six test piles (with the quoted sentence)."""
    path = Path(root) / "piles" / "key_points.csv"
    df = read_table(path, KEY_POINT_COLUMNS)
    _numeric(df, path, "depth_m", allow_empty=True, low=0)
    _numeric(df, path, "value", allow_empty=True, low=0)
    units = df["unit"].fillna("")
    bad = ~units.isin(["", "kN", "%"])
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise FieldDataError(f"{path}: row {row + 2}, unit {units.iloc[row]!r}: allowed kN, % "
                             "or empty")
    df["unit"] = units
    if df["quote"].isna().any():
        row = int(np.flatnonzero(df["quote"].isna().to_numpy())[0])
        raise FieldDataError(f"{path}: row {row + 2}: every fact needs its quoted sentence")
    return df


def load_curves(root: Path = FIELD_DATA) -> pd.DataFrame:
    """Resistance-versus-depth curve per pile (0–6 m, 0.2 m) with provenance per point."""
    path = Path(root) / "piles" / "curves.csv"
    df = read_table(path, CURVE_COLUMNS)
    _numeric(df, path, "depth_m", low=0)
    _numeric(df, path, "total_kN", low=0)
    bad = ~df["provenance"].isin(PROVENANCE)
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise FieldDataError(f"{path}: row {row + 2}, provenance {df['provenance'].iloc[row]!r}"
                             f": allowed {PROVENANCE}")
    for pile, group in df.groupby("pile"):
        if not (np.diff(group["depth_m"].to_numpy()) > 0).all():
            raise FieldDataError(f"{path}: pile {pile}: depth_m is not strictly increasing")
    return df
