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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

LAB_COLUMNS = ["specimen", "test", "sigma3_kPa", "quantity", "x_name", "x", "y"]
PILE_COLUMNS = ["pile", "condition", "depth_m", "total_kN", "provenance"]
# median of chi-square(1): turns a median of squares into a variance (robust to the peak)
_MEDIAN_CHI2_1 = 0.454936
#: degrees of freedom per point of :func:`difference_sd`'s variance (a median of squared,
#: overlapping second differences is far less efficient than a sum of squares), measured
#: on white noise: 2·mean²/var of the estimate over 4000 curves gives 0.257–0.269·(n − 2)
#: at 40, 120 and 400 points
DIFFERENCE_DOF_PER_POINT = 0.26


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
    #: the replicates' names (rows of y), and those resampled onto x (:func:`common_grid`)
    specimens: list[str] | None = None
    resampled: list[str] = field(default_factory=list)
    #: (replicates, len(x)): True where a value was measured, not interpolated or
    #: described (a pile file's provenance); None: every value was measured
    measured_mask: np.ndarray | None = None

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
    if model == "lab":
        frame = _lab_rows(frame, path)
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
    """(``frame`` checked by :func:`_lab_rows`.) Channels per (test, σ3, quantity), one row per specimen. Replicates that were
    logged on different grids are resampled onto one (:func:`common_grid`), never pivoted
    into NaN; specimen counts may differ from one σ3 to another."""
    channels = []
    for (test, s3, quantity), g in frame.groupby(["test", "sigma3_kPa", "quantity"],
                                                 dropna=False, sort=True):
        s3v = None if test == "oedometer" else float(s3)
        curves = {str(name): (c["x"].to_numpy(float), c["y"].to_numpy(float))
                  for name, c in g.groupby("specimen", sort=True)}
        name = lab_channel_name(str(test), s3v, str(quantity))
        grid, resampled = common_grid(curves, f"{path}: {name}")
        y = np.array([np.interp(grid, x, v) for x, v in curves.values()])
        channels.append(Channel(name, grid, y, str(g["x_name"].iloc[0]), str(quantity),
                                str(test), s3v, specimens=list(curves),
                                resampled=resampled))
    return Measured("lab", channels, str(path))


def common_grid(curves: dict[str, tuple[np.ndarray, np.ndarray]],
                where: str) -> tuple[np.ndarray, list[str]]:
    """The grid replicates are compared on, and which of them were resampled onto it.

    One shared grid is kept as it is. Otherwise: the points of the densest specimen that
    lie in the range every specimen covers, the others interpolated linearly onto them (a
    lab's specimens are logged at their own strains; extrapolating one past its last point
    would invent data)."""
    grids = [x for x, _ in curves.values()]
    if all(x.shape == grids[0].shape and np.array_equal(x, grids[0]) for x in grids):
        return grids[0], []
    lo = max(float(x[0]) for x in grids)
    hi = min(float(x[-1]) for x in grids)
    densest = max(grids, key=lambda x: np.sum((x >= lo) & (x <= hi)))
    grid = densest[(densest >= lo - 1e-12) & (densest <= hi + 1e-12)]
    if grid.size < MIN_POINTS:
        spans = ", ".join(f"{k} {x[0]:g}..{x[-1]:g}" for k, (x, _) in curves.items())
        raise ValueError(f"{where}: the specimens' ranges ({spans}) share {grid.size} "
                         f"points of one grid; comparing replicates needs {MIN_POINTS}")
    return grid, [k for k, (x, _) in curves.items() if not np.isin(grid, x).all()]


#: a lab value beyond these is in another unit than the format's (row, column, the hint)
_LAB_SCALE = {"q_kPa": (1e5, "kPa; this looks like Pa (an SI file): divide by 1000"),
              "stress_kPa": (1e5, "kPa; this looks like Pa (an SI file): divide by 1000"),
              "sigma3_kPa": (1e5, "kPa; this looks like Pa (an SI file): divide by 1000"),
              "axial_strain": (1.0, "a fraction (0.01 = 1 %); this looks like percent"),
              "volumetric_strain": (1.0, "a fraction; this looks like percent"),
              "strain": (1.0, "a fraction (0.01 = 1 %); this looks like percent")}


def _lab_rows(frame: pd.DataFrame, path: Path) -> pd.DataFrame:
    """The lab rows checked one by one: a test named, a biaxial row's σ3 given, values in
    the format's units, a specimen named once per curve. CSV row numbers count the header
    as row 1."""
    frame = frame.assign(_row=np.arange(len(frame)) + 2)
    for column in ("specimen", "test", "quantity"):
        empty = frame[column].isna() | (frame[column].astype(str).str.strip() == "")
        if empty.any():
            row = int(frame["_row"][empty].iloc[0])
            raise ValueError(f"{path}: row {row}, {column} is empty: every row names its "
                             "specimen, test (biaxial or oedometer) and quantity")
    frame = frame.assign(test=frame["test"].astype(str).str.strip(),
                         specimen=frame["specimen"].astype(str).str.strip())
    unknown = ~frame["test"].isin(["biaxial", "oedometer"])
    if unknown.any():
        row = int(frame["_row"][unknown].iloc[0])
        raise ValueError(f"{path}: row {row}, test = {frame['test'][unknown].iloc[0]!r}: "
                         "allowed biaxial, oedometer")
    s3 = pd.to_numeric(frame["sigma3_kPa"], errors="coerce")
    missing = (frame["test"] == "biaxial") & ~np.isfinite(s3.to_numpy(float, na_value=np.nan))
    if missing.any():
        row = int(frame["_row"][missing].iloc[0])
        cell = frame["sigma3_kPa"][missing].iloc[0]
        cell = "is empty" if pd.isna(cell) else f"= {cell!r}"
        raise ValueError(f"{path}: row {row}, sigma3_kPa {cell}: a biaxial row needs its "
                         "confining stress in kPa (a finite number)")
    frame = frame.assign(sigma3_kPa=s3.where(frame["test"] == "biaxial"),
                         x=pd.to_numeric(frame["x"]), y=pd.to_numeric(frame["y"]))
    checks = [("sigma3_kPa", "sigma3_kPa", frame["sigma3_kPa"])]
    checks += [("x", n, frame["x"].where(frame["x_name"] == n))
               for n in ("axial_strain", "stress_kPa")]
    checks += [("y", n, frame["y"].where(frame["quantity"] == n))
               for n in ("q_kPa", "volumetric_strain", "strain")]
    for column, unit, values in checks:
        limit, hint = _LAB_SCALE[unit]
        big = values.abs() > limit
        if big.any():
            row = int(frame["_row"][big].iloc[0])
            raise ValueError(f"{path}: row {row}, {column} = {float(values[big].iloc[0]):g}: "
                             f"{unit} is in {hint}")
    _check_specimens_once(frame, path)
    return frame.drop_duplicates(["specimen", "test", "sigma3_kPa", "quantity", "x", "y"])


def _check_specimens_once(frame: pd.DataFrame, path: Path) -> None:
    """A specimen's curve is one block of rising x. A block that starts again from the
    first block's first x or below is a second curve under the same specimen name (two
    specimens named alike, or one pasted twice): with the same data it is dropped, with
    different data it is refused, naming both blocks. A dip further on is a typing slip,
    for :func:`_check_increasing`."""
    keys = ["specimen", "test", "sigma3_kPa", "quantity"]
    for key, g in frame.groupby(keys, dropna=False, sort=False):
        x = g["x"].to_numpy(float)
        starts = np.flatnonzero(np.r_[True, np.diff(x) <= 0])
        starts = starts[(starts == 0) | (x[starts] <= x[0])]
        if starts.size < 2:
            continue
        blocks = np.split(np.arange(len(g)), starts[1:])
        first = g.iloc[blocks[0]][["x", "y"]].to_numpy(float)
        for b in blocks[1:]:
            other = g.iloc[b][["x", "y"]].to_numpy(float)
            if other.shape == first.shape and np.array_equal(other, first):
                continue
            rows = [g["_row"].iloc[blk[0]] for blk in (blocks[0], b)]
            ends = [g["_row"].iloc[blk[-1]] for blk in (blocks[0], b)]
            raise ValueError(
                f"{path}: specimen {key[0]!r} appears twice in {key[1]}"
                f"{'' if key[1] == 'oedometer' else f' {key[2]:g} kPa'} {key[3]} with "
                f"different data (rows {rows[0]}-{ends[0]} and {rows[1]}-{ends[1]}): name "
                "each replicate once, or keep its x rising down the file")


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
    mask = None
    if "provenance" in frame:
        # what a site measured, as against read off a figure between its points or put
        # in words (field_data/piles: "interpolated", "described"): only measured points
        # are independent replicates of one another
        measured = frame.assign(_m=(frame["provenance"].astype(str) != "interpolated")
                                & (frame["provenance"].astype(str) != "described"))
        mask = measured.pivot_table(index="depth_m", columns="pile", values="_m",
                                    aggfunc="all").reindex(index=wide.index,
                                                           columns=wide.columns)
        mask = mask.fillna(False).to_numpy(bool).T
    return Measured("pile", [Channel("total_kN", wide.index.to_numpy(float),
                                     wide.to_numpy(float).T, "depth_m", "total_kN",
                                     "jacking", specimens=[str(c) for c in wide.columns],
                                     measured_mask=mask)], str(path), conditions[0])


def write_lab(channels: list[Channel]) -> pd.DataFrame:
    rows = []
    for c in channels:
        for k in range(c.replicates):
            name = c.specimens[k] if c.specimens else f"S{k + 1}"
            for x, y in zip(c.x, c.y[k]):
                rows.append({"specimen": name, "test": c.test, "sigma3_kPa": c.sigma3_kPa,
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


@dataclass
class ChannelNoise:
    """A measured channel's noise: ``instrument_sd``, one curve's point-to-point noise
    (second differences, pooled over its replicates' measured points; 0 where too few
    points were measured to tell); ``replicate_sd``, the SD across replicates per point
    (specimen or site scatter and instrument noise together; None with one replicate, or
    fewer than two measured at any point); ``dof``, the degrees of freedom of its level
    (inf: nothing estimated from replicates)."""

    instrument_sd: np.ndarray
    replicate_sd: np.ndarray | None
    replicates: int
    dof: float
    how: str
    #: points where two or more replicates were measured (the replicate SD's support)
    support: np.ndarray | None = None
    #: degrees of freedom of the instrument level (its second differences, every curve)
    instrument_dof: float = math.inf

    @property
    def mean_se(self) -> np.ndarray:
        """The standard error of the replicates' mean, per point."""
        if self.replicate_sd is not None:
            return self.replicate_sd / math.sqrt(self.replicates)
        return self.instrument_sd


def channel_noise(channel: Channel, measured_only: bool = True) -> ChannelNoise:
    """:class:`ChannelNoise` of one channel, from its measured points only (a site's
    interpolated and described points are not independent measurements).

    Replicate SD: where five or more points have two or more measured replicates, their
    SD per point, steadied by a running median over 5 points and floored at a fifth of its
    median (its level has replicates − 1 degrees of freedom); where fewer have, one SD
    relative to the mean curve pooled over them (Σ(k − 1) degrees of freedom over points
    measured k times), applied along the whole curve."""
    y = np.asarray(channel.y, float)
    mask = (np.ones(y.shape, bool) if channel.measured_mask is None or not measured_only
            else np.asarray(channel.measured_mask, bool)) & np.isfinite(y)
    variances = [difference_sd(row[m]) ** 2 for row, m in zip(y, mask)]
    points = [int(m.sum()) for row, m in zip(y, mask)
              if math.isfinite(difference_sd(row[m]))]
    variances = [v for v in variances if math.isfinite(v)]
    instrument = math.sqrt(float(np.mean(variances))) if variances else 0.0
    instrument_dof = (DIFFERENCE_DOF_PER_POINT * sum(k - 2 for k in points) if points
                      else math.inf)
    instrument_sd = np.full(channel.x.size, instrument)
    r = channel.replicates
    counts = mask.sum(axis=0)
    both = counts >= 2
    if r < 2 or not both.any():
        how = ("second-difference scatter of the curve" if variances else
               "not estimable from one curve of so few measured points")
        return ChannelNoise(instrument_sd, None, r, math.inf, how,
                            instrument_dof=instrument_dof)
    masked = np.where(mask, y, np.nan)
    sd_at = np.full(channel.x.size, np.nan)
    sd_at[both] = np.nanstd(masked[:, both], axis=0, ddof=1)
    if both.sum() >= 5:
        rolled = pd.Series(sd_at[both]).rolling(5, center=True, min_periods=1).median()
        rolled = rolled.to_numpy()
        floor = 0.2 * float(np.nanmedian(rolled))
        sd = np.interp(channel.x, channel.x[both], np.maximum(rolled, floor))
        return ChannelNoise(instrument_sd, sd, r, float(r - 1),
                            f"SD of {r} replicates / sqrt({r})", both)
    mean = np.nanmean(masked[:, both], axis=0)
    k = counts[both]
    rel2 = float(np.sum((k - 1) * (sd_at[both] / np.abs(mean)) ** 2) / np.sum(k - 1))
    where = ", ".join(f"{v:g}" for v in channel.x[both])
    return ChannelNoise(instrument_sd, math.sqrt(rel2) * np.abs(channel.mean), r,
                        float(np.sum(k - 1)),
                        f"SD of {r} replicates / sqrt({r}), relative to the mean curve "
                        f"({100 * math.sqrt(rel2):.1f} %), pooled over the "
                        f"{int(both.sum())} point(s) measured on two or more ({where}); "
                        f"{int(np.sum(k - 1))} degrees of freedom", both)


def noise_sd(measured: Measured, measured_only: bool = True
             ) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Standard error of each channel's mean curve, per point, and how it was found
    (:func:`channel_noise`; ``measured_only`` False: every point counts as measured, the
    rule before issue 45). Channels too short for either use the median relative noise
    (SD / RMS of the curve) of the others."""
    out, how = {}, {}
    relative = []
    for c in measured.channels:
        cn = channel_noise(c, measured_only)
        if cn.replicate_sd is not None or cn.instrument_sd.any():
            out[c.name], how[c.name] = cn.mean_se, cn.how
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
