"""The calibration targets of a site's layers: paper Table 1 by default, or a new site's
table in the same columns (``--targets FILE``).

A layer of a new site may have any key (lower-case letters, digits, ``_``); it is
calibrated with its own contact model, unit weight and c, φ, Es, from the shipped
evaluations of that contact model as a prior. Its parameters that are not searched
(rolling friction, and the bond strengths of a linear layer) are zero, as in paper
Table 2; a paper layer's key keeps Table 2's.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from jackdem.calib.specimen import SoilSample, density_for_unit_weight

from ..field import (CONTACT_MODELS, LAYER_COLUMNS, FieldDataError, has_table2, layer_keys,
                     read_table, site_of)
from ..sites import LAB_RMAX, LAB_RMIN
from ..soils import DEFAULT_POROSITY, spec_sample, table2_parameters

#: the searched parameters of a new site's layer start from these (the point overrides
#: them); the others are what paper Table 2 gives a layer of that contact model
NEW_LAYER_PARAMETERS = {"fric": 0.5, "kratio": 2.0, "emod": 5e7, "cb_tens": 0.0,
                        "cb_shears": 0.0, "rr_fric": 0.0}
#: a new bonded layer's bond strengths before the search sets them (Pa): a bonded
#: specimen must have bonds to be built at all; every evaluation replaces cb_tens, and
#: cb_shears with it (tied, as in Table 2), so the value only has to be a valid one
NEW_BONDED_PLACEHOLDER = {"cb_tens": 1e5, "cb_shears": 1e5}
KEY_PATTERN = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass(frozen=True)
class SiteLayer:
    """One layer's Table 1 row, as calibration needs it."""

    key: str
    contact_model: str
    c_kPa: float | None  # None where Table 1 gives '/'
    phi_deg: float
    es_MPa: float
    unit_weight_kN_m3: float
    source: str
    lab_radii: tuple[float, float] = (LAB_RMIN, LAB_RMAX)

    @property
    def bonded(self) -> bool:
        return self.contact_model == "linear_contact_bond"

    def base_parameters(self) -> dict:
        """Micro-parameters before the search sets its own (SI)."""
        if self.key in layer_keys() and has_table2():
            return table2_parameters(self.key)
        return {**NEW_LAYER_PARAMETERS, **(NEW_BONDED_PLACEHOLDER if self.bonded else {})}

    def sample(self, params: dict, n: int) -> SoilSample:
        return spec_sample(self, params, n, DEFAULT_POROSITY)

    @property
    def density(self) -> float:
        return density_for_unit_weight(self.unit_weight_kN_m3, DEFAULT_POROSITY)


def shipped_histories() -> list[Path]:
    """The evaluations behind the shipped Table 2 (field_data/calibration): the prior of a
    new site's layers."""
    from ..field import FIELD_DATA
    return sorted((FIELD_DATA / "calibration").glob("history_*.jsonl"))


def _row_layer(key: str, row, source: str) -> SiteLayer:
    c = row["c_kPa"]
    return SiteLayer(key=key, contact_model=str(row["contact_model"]),
                     c_kPa=None if c is None or (isinstance(c, float) and math.isnan(c))
                     else float(c), phi_deg=float(row["phi_deg"]),
                     es_MPa=float(row["es_MPa"]),
                     unit_weight_kN_m3=float(row["unit_weight_kN_m3"]), source=source)


def read_targets(path) -> dict[str, SiteLayer]:
    """A new site's Table 1 (the columns of field_data/soil_layers.csv), checked: known
    contact models, positive φ, Es and unit weight, c empty or ≥ 0, distinct keys."""
    path = Path(path)
    df = read_table(path, LAYER_COLUMNS)
    out = {}
    for i, row in df.iterrows():
        where = f"--targets {path}: row {i + 2}"
        key = str(row["key"]).strip()
        if not KEY_PATTERN.match(key):
            raise FieldDataError(f"{where}: key {key!r}: use lower-case letters, digits, '_'")
        if key in out:
            raise FieldDataError(f"{where}: key {key!r} appears twice")
        if row["contact_model"] not in CONTACT_MODELS:
            raise FieldDataError(f"{where}: contact_model {row['contact_model']!r}: allowed "
                                 f"{', '.join(CONTACT_MODELS)}")
        for col, allow_empty in (("phi_deg", False), ("es_MPa", False),
                                 ("unit_weight_kN_m3", False), ("c_kPa", True)):
            value = pd.to_numeric(row[col], errors="coerce")
            if pd.isna(value) and allow_empty and pd.isna(row[col]):
                continue
            if pd.isna(value) or not math.isfinite(value) or value < 0 or (
                    value == 0 and not allow_empty):
                raise FieldDataError(f"{where}: {col} = {row[col]!r}: expected a number > 0"
                                     + (" (or empty for '/')" if allow_empty else ""))
        if row["contact_model"] == "linear_contact_bond" and pd.isna(row["c_kPa"]):
            raise FieldDataError(f"{where}: a linear_contact_bond layer needs c_kPa (its "
                                 "bonds are calibrated to it)")
        out[key] = _row_layer(key, row, f"{path.name} (--targets)")
    if not out:
        raise FieldDataError(f"--targets {path}: no layers")
    return out


def site_layer(layer, targets_file=None) -> SiteLayer:
    """The layer ``layer`` of the targets file, or of paper Table 1 when none is given."""
    if targets_file is None:
        site = site_of(None)
        spec = site.layers[site.layer_key(layer)]
        return SiteLayer(key=spec.key, contact_model=spec.contact_model, c_kPa=spec.c_kPa,
                         phi_deg=spec.phi_deg, es_MPa=spec.es_MPa,
                         unit_weight_kN_m3=spec.unit_weight_kN_m3,
                         source=site.cite("layers"),
                         lab_radii=spec.lab_radii)
    layers = read_targets(targets_file)
    if layer not in layers:
        raise ValueError(f"layer = {layer!r} is not in --targets {targets_file} (has "
                         f"{', '.join(layers)})")
    return layers[layer]
