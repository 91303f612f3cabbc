"""Measured curves for the discrepancy workflow: lab tests and pile jacking.

Formats (CSV; what a laboratory or a site would hand over):

* lab: long format, one row per point: ``specimen, test, sigma3_kPa, quantity, x_name,
  x, y``. ``test`` is ``biaxial`` (quantities ``q_kPa`` and ``volumetric_strain`` against
  ``axial_strain``, per confining stress) or ``oedometer`` (``strain`` against
  ``stress_kPa``). Several ``specimen`` values are replicates.
* pile: the field-curve format of ``field_data/piles/curves.csv``: ``pile, condition,
  depth_m, total_kN, provenance``. Several piles of one condition are replicates.

A file may have a sidecar ``<name>.json`` with provenance. The workflow never reads it:
synthetic data keep their hidden truth there.

Each curve becomes a :class:`Channel`: one x grid, one row of y per replicate. The
measurement noise of a channel (:func:`noise_sd`) comes from the replicates when there are
several. Otherwise it comes from the data: the point-to-point scatter about a smooth curve,
from second differences.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

LAB_COLUMNS = ["specimen", "test", "sigma3_kPa", "quantity", "x_name", "x", "y"]
PILE_COLUMNS = ["pile", "condition", "depth_m", "total_kN", "provenance"]
# median of chi-square(1): turns a median of squares into a variance (robust to the peak)
_MEDIAN_CHI2_1 = 0.454936


@dataclass
class Channel:
    """One measured curve: x grid, replicate values (rows), names for labels."""

    name: str
    x: np.ndarray
    y: np.ndarray  # (replicates, len(x))
    x_name: str
    quantity: str
    test: str = ""
    sigma3_kPa: float | None = None

    @property
    def mean(self) -> np.ndarray:
        return np.nanmean(self.y, axis=0)

    @property
    def replicates(self) -> int:
        return int(self.y.shape[0])


@dataclass
class Measured:
    model: str  # "lab" or "pile"
    channels: list[Channel]
    source: str = ""
    condition: str | None = None

    @property
    def points(self) -> int:
        return int(sum(c.x.size for c in self.channels))


def lab_channel_name(test: str, sigma3: float | None, quantity: str) -> str:
    return f"{test} {sigma3:g} kPa: {quantity}" if test == "biaxial" else f"{test}: {quantity}"


def read_measured(path, model: str, condition: str | None = None) -> Measured:
    """Read a lab or pile measurement file, with errors naming what is wrong. A pile file
    with several conditions (``field_data/piles/curves.csv``) needs ``condition``."""
    path = Path(path)
    if model not in ("lab", "pile"):
        raise ValueError(f"--model {model!r}: allowed lab, pile")
    if not path.is_file():
        raise ValueError(f"--measured {path}: file not found")
    from jackdem.dem.kit.read import read_csv
    frame = read_csv(path, f"a measured {model} record (CSV)")
    need = LAB_COLUMNS if model == "lab" else PILE_COLUMNS[:4]
    missing = [c for c in need if c not in frame]
    if missing:
        raise ValueError(f"{path}: column(s) {missing} missing for a {model} measurement; a "
                         f"{model} file has {', '.join(need)}")
    if frame.empty:
        raise ValueError(f"{path}: no rows")
    _check_values(frame, path, ["x", "y"] if model == "lab" else ["depth_m", "total_kN"],
                  nonnegative=["x"] if model == "lab" else ["depth_m", "total_kN"])
    _check_increasing(frame, path, model)
    measured = _lab(frame, path) if model == "lab" else _pile(frame, path, condition)
    for channel in measured.channels:
        if len(channel.x) < MIN_POINTS:
            raise ValueError(f"{path}: channel {channel.name} has {len(channel.x)} points; a "
                             f"comparison needs at least {MIN_POINTS}")
    return measured


#: points a measured channel needs for its segments to say anything
MIN_POINTS = 4


def _check_increasing(frame: pd.DataFrame, path: Path, model: str) -> None:
    """Each curve's x (a pile's depths, a specimen's strains or stresses) rises down the
    file: rows out of order are usually two curves run together, or a typing slip."""
    keys, x = ((["specimen", "test", "sigma3_kPa", "quantity"], "x") if model == "lab"
               else (["pile", "condition"], "depth_m"))
    values = pd.to_numeric(frame[x])
    for _, group in frame.assign(_x=values).groupby(keys, dropna=False, sort=False):
        steps = np.diff(group["_x"].to_numpy(float))
        if (steps <= 0).any():
            k = int(np.argmax(steps <= 0)) + 1
            row = int(group.index[k]) + 2
            raise ValueError(f"{path}: row {row}, {x} = {group['_x'].iloc[k]:g} does not rise "
                             f"from the row before ({group['_x'].iloc[k - 1]:g}) within its "
                             f"curve ({', '.join(str(group[c].iloc[0]) for c in keys)})")


def _check_values(frame: pd.DataFrame, path: Path, columns, nonnegative) -> None:
    """Every value a number and finite, the ones that cannot be negative not negative; the
    first bad row is named (CSV row numbers count the header as row 1)."""
    for column in columns:
        values = pd.to_numeric(frame[column], errors="coerce")
        bad = values.isna() | ~np.isfinite(values.to_numpy(float, na_value=np.nan))
        if bad.any():
            row = int(np.argmax(bad.to_numpy())) + 2
            cell = frame[column].iloc[row - 2]
            cell = cell if isinstance(cell, str) else float(cell)
            raise ValueError(f"{path}: row {row}, {column} = {cell!r}: expected a finite "
                             "number")
        if column in nonnegative and (values < 0).any():
            row = int(np.argmax((values < 0).to_numpy())) + 2
            raise ValueError(f"{path}: row {row}, {column} = {float(values.iloc[row - 2])!r}: "
                             "must not be negative")


def _lab(frame: pd.DataFrame, path: Path) -> Measured:
    channels = []
    frame = frame.assign(sigma3_kPa=frame["sigma3_kPa"].astype(float))
    for (test, s3, quantity), g in frame.groupby(["test", "sigma3_kPa", "quantity"],
                                                 dropna=False, sort=True):
        if test not in ("biaxial", "oedometer"):
            raise ValueError(f"{path}: test {test!r} is unknown: allowed biaxial, oedometer")
        wide = g.pivot_table(index="x", columns="specimen", values="y", aggfunc="mean")
        s3v = None if (isinstance(s3, float) and math.isnan(s3)) else float(s3)
        channels.append(Channel(lab_channel_name(test, s3v, quantity),
                                wide.index.to_numpy(float), wide.to_numpy(float).T,
                                str(g["x_name"].iloc[0]), str(quantity), str(test), s3v))
    return Measured("lab", channels, str(path))


def _pile(frame: pd.DataFrame, path: Path, condition: str | None) -> Measured:
    conditions = sorted(frame["condition"].astype(str).unique())
    if condition is not None:
        if condition not in conditions:
            raise ValueError(f"{path}: no piles of condition {condition!r} (has "
                             f"{', '.join(conditions)})")
        frame, conditions = frame[frame["condition"].astype(str) == condition], [condition]
    if len(conditions) != 1:
        raise ValueError(f"{path}: piles of conditions {conditions}: choose one with "
                         "--condition")
    wide = frame.pivot_table(index="depth_m", columns="pile", values="total_kN",
                             aggfunc="mean").sort_index()
    wide = wide[wide.index > 0]  # R(0) = 0 in every curve: no information
    return Measured("pile", [Channel("total_kN", wide.index.to_numpy(float),
                                     wide.to_numpy(float).T, "depth_m", "total_kN",
                                     "jacking")], str(path), conditions[0])


def write_lab(channels: list[Channel]) -> pd.DataFrame:
    rows = []
    for c in channels:
        for k in range(c.replicates):
            for x, y in zip(c.x, c.y[k]):
                rows.append({"specimen": f"S{k + 1}", "test": c.test, "sigma3_kPa": c.sigma3_kPa,
                             "quantity": c.quantity, "x_name": c.x_name, "x": x, "y": y})
    return pd.DataFrame(rows, columns=LAB_COLUMNS)


def write_pile(condition: str, channel: Channel, provenance: str) -> pd.DataFrame:
    rows = [{"pile": f"SP{k + 1}", "condition": condition, "depth_m": 0.0, "total_kN": 0.0,
             "provenance": provenance} for k in range(channel.replicates)]
    for k in range(channel.replicates):
        rows += [{"pile": f"SP{k + 1}", "condition": condition, "depth_m": round(float(z), 6),
                  "total_kN": float(v), "provenance": provenance}
                 for z, v in zip(channel.x, channel.y[k])]
    return pd.DataFrame(rows, columns=PILE_COLUMNS).sort_values(["pile", "depth_m"])


def difference_sd(y: np.ndarray) -> float:
    """Noise SD of one curve from its second differences (white noise of SD σ gives
    second differences of variance 6σ²); the median keeps the peak's curvature out."""
    y = np.asarray(y, float)
    y = y[np.isfinite(y)]
    if y.size < 5:
        return math.nan
    d2 = np.diff(y, 2)
    return float(math.sqrt(np.median(d2 ** 2) / _MEDIAN_CHI2_1 / 6.0))


def noise_sd(measured: Measured) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Standard error of each channel's mean curve, per point, and how it was found.

    Replicates: the SD across them at each x (a running median over 5 points steadies
    it, floored at a fifth of its median), over √replicates. One curve: the
    second-difference SD. Channels too short for either use the median relative noise
    (SD / RMS of the curve) of the others."""
    out, how = {}, {}
    relative = []
    for c in measured.channels:
        if c.replicates >= 2:
            sd = pd.Series(np.nanstd(c.y, axis=0, ddof=1)).rolling(
                5, center=True, min_periods=1).median().to_numpy()
            floor = 0.2 * float(np.nanmedian(sd)) if np.isfinite(np.nanmedian(sd)) else 0.0
            out[c.name] = np.maximum(sd, floor) / math.sqrt(c.replicates)
            how[c.name] = f"SD of {c.replicates} replicates / sqrt({c.replicates})"
        else:
            sd = difference_sd(c.mean)
            if math.isfinite(sd):
                out[c.name] = np.full(c.x.size, sd)
                how[c.name] = "second-difference scatter of the curve"
        if c.name in out:
            rms = float(np.sqrt(np.nanmean(c.mean ** 2)))
            if rms > 0:
                relative.append(float(np.nanmedian(out[c.name])) / rms)
    rel = float(np.median(relative)) if relative else math.nan
    for c in measured.channels:
        if c.name not in out:
            if not math.isfinite(rel):
                raise ValueError(f"{measured.source}: {c.name} has too few points to "
                                 "estimate its noise, and no other channel can stand in")
            rms = float(np.sqrt(np.nanmean(c.mean ** 2)))
            out[c.name] = np.full(c.x.size, rel * rms)
            how[c.name] = f"median relative noise of the other channels ({rel:.3g} x RMS)"
    for name, sd in out.items():  # a zero SD would make any difference infinitely significant
        scale = np.nanmax(np.abs(next(c.mean for c in measured.channels if c.name == name)))
        out[name] = np.maximum(sd, 1e-6 * (scale or 1.0))
    return out, how
