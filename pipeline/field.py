"""Read the tables of a site folder (:mod:`.sites`): layers (paper Table 1 for Xi'an),
published micro-parameters (Table 2), the pile set-up, the conditions' layer profiles and
the field records.

Every loader checks columns, units and order and raises :class:`FieldDataError` naming
the file, the row and what is wrong. ``site`` is a :class:`~.sites.Site`, a folder, or
None for the site this command works on (``--site``, ``$JACKDEM_FIELD_DATA``, else the
shipped ``field_data/``: :func:`.sites.current_site`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from . import sites
from .sites import CONTACT_MODELS, LAYER_COLUMNS, SiteError  # noqa: F401 (re-exported)
from .tables import CURVE_COLUMNS, PROVENANCE, _numeric, read_curves, read_table  # noqa: F401

#: environment variable naming another site folder (the default site of a shell)
FIELD_DATA_ENV = sites.SITE_ENV

FieldDataError = SiteError


def field_data_root() -> Path:
    """The folder of the site this command works on."""
    return sites.site_root()


#: the shipped Xi'an site (the package data); the site a command works on is
#: :func:`field_data_root`
FIELD_DATA = sites.shipped_root()


TABLE2_COLUMNS = ("id", "key", "fric", "cb_tens_kPa", "cb_shears_kPa", "kratio", "emod_kPa")
KEY_POINT_COLUMNS = ("pile", "condition", "event", "depth_m", "value", "unit", "quote")


def site_of(site=None) -> "sites.Site":
    """``site`` as a :class:`~.sites.Site` (a folder is read; None: the current site)."""
    if site is None:
        return sites.current_site()
    if isinstance(site, sites.Site):
        return site
    return sites.load_site(site)


def layer_keys(site=None) -> tuple[str, ...]:
    """The site's layer keys, in the order of its layer table."""
    return site_of(site).layer_keys


def condition_names(site=None) -> tuple[str, ...]:
    return site_of(site).condition_names


def layer_key(name_or_id, site=None) -> str:
    """Layer key from a key or its number in the site's layer table (Xi'an: 1–5, ① … ⑤)."""
    return site_of(site).layer_key(name_or_id)


def load_layers(site=None) -> pd.DataFrame:
    """The site's layer table (paper Table 1 with the contact model of Section 4.1.2 for
    Xi'an), indexed by layer key; validated when the site is read."""
    site = site_of(site)
    path = site.file("layers")
    df = read_table(path, LAYER_COLUMNS)
    for col in ("id", "thickness_min_m", "thickness_max_m", "bearing_capacity_kPa",
                "unit_weight_kN_m3", "phi_deg", "es_MPa"):
        _numeric(df, path, col, low=0)
    _numeric(df, path, "c_kPa", allow_empty=True, low=0)
    return df.set_index("key")


def load_table2(site=None) -> pd.DataFrame:
    """The site's published micro-parameters (paper Table 2 for Xi'an) converted to kPa
    (cb: ×10², emod: ×10⁴), indexed by layer key."""
    site = site_of(site)
    path = site.file("published_parameters")
    if path is None:
        raise FieldDataError(f"{site.root / sites.SITE_FILE}: files.published_parameters: "
                             "the site publishes no micro-parameters (calibrate its layers "
                             "with `jackdem table2 --site DIR`, or give --params)")
    df = read_table(path, TABLE2_COLUMNS)
    for col in ("id", "fric", "kratio", "emod_kPa"):
        _numeric(df, path, col, low=0)
    for col in ("cb_tens_kPa", "cb_shears_kPa"):
        _numeric(df, path, col, allow_empty=True, low=0)
    if sorted(df["key"]) != sorted(site.layer_keys):
        raise FieldDataError(f"{path}: column 'key': layer keys {list(df['key'])} must be "
                             f"exactly the site's {list(site.layer_keys)}")
    return df.set_index("key")


def has_table2(site=None) -> bool:
    return site_of(site).file("published_parameters") is not None


def load_setup(site=None) -> dict:
    """The pile and its jacking, as ``{"pile": {...}, "jacking": {...}}``."""
    site = site_of(site)
    pile = site.pile
    return {"pile": {"material": pile.material, "outer_diameter_m": pile.outer_diameter_m,
                     "wall_thickness_m": pile.wall_thickness_m,
                     "inner_diameter_m": pile.inner_diameter_m,
                     "section_length_m": pile.section_length_m, "quote": pile.quote},
            "jacking": {"speed_m_per_s": pile.field_speed_m_per_s,
                        "recording_interval_m": pile.recording_interval_m},
            "piles_per_condition": site.piles_per_condition}


def load_profiles(site=None) -> dict[str, list[dict]]:
    """Layer sequence per condition: ``{"a": [{"key", "top_m", "bottom_m", ...}], ...}``."""
    return {name: [dict(layer) for layer in c.layers]
            for name, c in site_of(site).conditions.items()}


def validate_profile(layers: list[dict], where: str = "profile", site=None) -> None:
    """Layers must be the site's, start at 0 m, be contiguous and go downwards."""
    known = site_of(site).layer_keys
    if not layers:
        raise FieldDataError(f"{where}: no layers")
    depth = 0.0
    for k, layer in enumerate(layers):
        if layer.get("key") not in known:
            raise FieldDataError(f"{where}: layer {k} key {layer.get('key')!r} is unknown; "
                                 f"allowed {known}")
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


def load_key_points(site=None) -> pd.DataFrame:
    """One row per reported fact about the field piles (with the quoted sentence); an
    empty table for a site without any."""
    path = site_of(site).file("key_points")
    if path is None:
        return pd.DataFrame({c: pd.Series(dtype=object if c in ("pile", "condition", "event",
                                                                 "unit", "quote") else float)
                             for c in KEY_POINT_COLUMNS})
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


def load_curves(site=None) -> pd.DataFrame:
    """Resistance-versus-depth curve per field pile with provenance per point; an empty
    table for a site without records."""
    path = site_of(site).file("records")
    if path is None:
        return pd.DataFrame({"pile": pd.Series(dtype=object),
                             "condition": pd.Series(dtype=object),
                             "depth_m": pd.Series(dtype=float),
                             "total_kN": pd.Series(dtype=float),
                             "provenance": pd.Series(dtype=object)})
    return read_curves(path)
