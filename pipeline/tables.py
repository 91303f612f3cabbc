"""Reading the CSV tables of a site folder: one reader that names the file, the row and
the column of what is wrong (:class:`~.sites.SiteError`), shared by :mod:`.sites` (which
validates a folder) and :mod:`.field` (which hands its tables on)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

#: synthetic: a point of a record made by the model (an example site's, labelled so)
PROVENANCE = ("reported", "described", "interpolated", "synthetic")
CURVE_COLUMNS = ("pile", "condition", "depth_m", "total_kN", "provenance")


class SiteError(ValueError):
    """A site folder is missing, malformed or inconsistent (the message names the file,
    the field, the value and what is allowed)."""


_PARSED: dict[tuple, pd.DataFrame] = {}


def read_table(path: Path, columns) -> pd.DataFrame:
    """A CSV with at least ``columns``; a clear error for a missing, unreadable or short
    file. Parsed once per file version (path, size, modification time); a copy each call."""
    path = Path(path)
    if not path.is_file():
        raise SiteError(f"{path}: file not found")
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _PARSED:
        from jackdem.dem.kit.read import InputFileError, read_csv
        try:
            _PARSED[key] = read_csv(path, "a site table (CSV)")
        except InputFileError as exc:
            raise SiteError(str(exc)) from None
    df = _PARSED[key].copy()
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise SiteError(f"{path}: missing column(s) {missing}; expected {list(columns)}")
    return df


def _numeric(df: pd.DataFrame, path: Path, column: str, allow_empty=False, low=None):
    values = pd.to_numeric(df[column], errors="coerce")
    bad = values.isna() & (~df[column].isna() if allow_empty else True)
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise SiteError(f"{path}: row {row + 2}, column {column!r}: "
                             f"{df[column].iloc[row]!r} is not a number")
    if low is not None and (values.dropna() < low).any():
        row = int(np.flatnonzero((values < low).to_numpy())[0])
        raise SiteError(f"{path}: row {row + 2}, column {column!r}: {values.iloc[row]} "
                             f"is below {low}")
    df[column] = values


def read_curves(path: Path) -> pd.DataFrame:
    """A field-record CSV: known provenance, numbers, each pile's depths increasing."""
    df = read_table(path, CURVE_COLUMNS)
    df["condition"] = df["condition"].astype(str)
    _numeric(df, path, "depth_m", low=0)
    _numeric(df, path, "total_kN", low=0)
    bad = ~df["provenance"].isin(PROVENANCE)
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise SiteError(f"{path}: row {row + 2}, provenance {df['provenance'].iloc[row]!r}"
                        f": allowed {PROVENANCE}")
    for pile, group in df.groupby("pile"):
        if not (np.diff(group["depth_m"].to_numpy()) > 0).all():
            raise SiteError(f"{path}: pile {pile}: column 'depth_m' is not strictly "
                            "increasing")
    return df
