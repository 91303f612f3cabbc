"""The calibration's uncertainty carried to the pile (issue 44): a resistance band that
splits calibration scatter from site scatter.

What is sampled: each layer's *ridge* — the micro-parameter sets whose surrogate-predicted
macro properties are consistent with its Table 1 targets (:mod:`jackdem.calib.ridge`,
``jackdem draws``). Draw 0 is the calibrated answer; draw k of every layer makes one
parameter file, a joint draw. The surrogates' own uncertainty about one answer is not
what is sampled: with 3 targets fixing up to 6 parameters, the set of answers is wider
than any one answer's error bar.

The runs: every draw × every site seed, each draw on its own settled site (the settle
cache is keyed by the parameters), plus a chaos control: draw 0 on site seed 0 rerun
with the pile speed changed by ``CHAOS_SPEED_STEP`` (1 ppm, physically nothing), which
sends the same inputs down another chaotic path.

At every depth the draws × seeds table is a two-way layout without replication; its mean
squares give the variance components (the usual random-effects estimators):

    σ²_cal  = (MS_draw − MS_resid) / seeds   calibration scatter
    σ²_site = (MS_seed − MS_resid) / draws   site (packing) scatter
    σ²_resid = MS_resid                      draw × seed interaction and chaos

and the chaos runs' variance σ²_chaos says how much of the residual is the runs' own
chaos. Components are pooled over 1 m depth bins (per-depth estimates of a 4 × 3 table
scatter too much to read), clipped at zero after pooling.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from jackdem.dem.kit.provenance import provenance
from jackdem.dem.kit.read import read_json

from .io import recorded_path, save_figure, write_json
from .pile.jacking import JackingConfig, finished_meta

#: relative change of the pile speed in a chaos-control run (1 ppm: no physical effect)
CHAOS_SPEED_STEP = 1e-6
#: site seeds of the band that `jackdem run --band` uses at least (issue 44: >= 3)
BAND_SEEDS = 3
#: depth grid of the band (m)
GRID_STEP_M = 0.1
#: depth bins the variance components are pooled over (m)
BIN_M = 1.0
BAND_FORMAT = "jackdem.band/1"
#: quantities decomposed (jacking.csv columns)
QUANTITIES = ("total_kN", "inner_kN", "outer_kN", "tip_kN", "plug_length_m")


@dataclass(frozen=True)
class BandConfig:
    """A band: ``draws`` joint draws of the calibration in ``calibration`` (a folder with
    table2.json, as ``jackdem table2`` or ``run`` writes it) × ``seeds`` site seeds, plus
    ``chaos`` control runs, for each of ``conditions`` (empty: every condition of the
    site), pile preset ``preset`` to ``depth`` (None: the preset's), into ``out``."""

    calibration: str
    out: str
    conditions: tuple[str, ...] = ()
    draws: int = 4
    seeds: int = 3
    chaos: int = 1
    preset: str = "quick"
    depth: float | None = None
    draw_seed: int = 0
    cache_dir: str | None = None
    site: str | None = None

    def __post_init__(self):
        for name, low in (("draws", 2), ("seeds", 2), ("chaos", 1)):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ValueError(f"--{name} {value!r}: allowed an integer >= {low} (the "
                                 "two-way split needs at least two of each, and the chaos "
                                 "control at least one rerun)")
        table = Path(self.calibration) / "table2.json"
        if not table.is_file():
            raise ValueError(f"--calibration {self.calibration}: no table2.json there (a "
                             "folder written by 'jackdem table2' or 'jackdem run')")
        object.__setattr__(self, "conditions", tuple(self.conditions))


@dataclass(frozen=True)
class BandRun:
    condition: str
    draw: int
    seed: int
    chaos: int  # 0: a band run; j >= 1: the j-th chaos rerun of draw 0, seed 0
    folder: str  # relative to the band's folder

    def jacking(self, config: BandConfig, draws_dir: Path) -> JackingConfig:
        from .pile.site import preset
        speed = None
        if self.chaos:
            speed = preset(config.preset).speed * (1.0 + CHAOS_SPEED_STEP * self.chaos)
        return JackingConfig(condition=self.condition, preset=config.preset,
                             params_file=str((draws_dir / f"draw_{self.draw}.json").resolve()),
                             seed=self.seed, depth=config.depth, speed=speed, threads=1,
                             site=config.site)


def band_runs(config: BandConfig, conditions) -> list[BandRun]:
    runs = []
    for condition in conditions:
        stem = f"{condition}-{config.preset}"
        runs += [BandRun(condition, d, s, 0, f"{stem}-draw{d}-seed{s}")
                 for d in range(config.draws) for s in range(config.seeds)]
        runs += [BandRun(condition, 0, 0, j, f"{stem}-draw0-seed0-chaos{j}")
                 for j in range(1, config.chaos + 1)]
    return runs


def _draw_files(config: BandConfig, out: Path, log) -> Path:
    """The joint draws (``out/draws``), reused when they are of this calibration, count
    and seed."""
    from .calibration.draws import draw_parameter_files
    folder = out / "draws"
    summary = folder / "draws.json"
    if summary.is_file():
        doc = read_json(summary, "a draws record (draws.json)")
        if doc.get("requested") == config.draws and doc.get("seed") == config.draw_seed \
                and doc.get("draws") == config.draws:
            return folder
    log(f"drawing {config.draws} parameter sets per layer from {config.calibration}")
    doc = draw_parameter_files(Path(config.calibration), config.draws, folder,
                               seed=config.draw_seed)
    if doc["draws"] < config.draws:
        raise ValueError(f"--draws {config.draws}: a layer's ridge gave only {doc['draws']} "
                         "consistent draws; ask for fewer")
    return folder


def run_band(config: BandConfig, executor, progress: bool = True, log=None) -> dict:
    """Draw, run every (draw, seed) and chaos run not finished yet (resumable: a finished
    run is reused, an interrupted one resumes from its checkpoint), then summarise into
    ``out/band.json`` and ``out/band_<condition>.png``."""
    from jackdem.calib.calibrate import completed
    from jackdem.dem.kit.log import LOG, progress_bar

    from .field import condition_names
    from .pile.jacking import run_or_reuse
    from .sites import using_site

    log = log or LOG.info
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with using_site(config.site):
        conditions = config.conditions or condition_names()
        known = condition_names()
        for c in conditions:
            if c not in known:
                raise ValueError(f"--condition {c!r} is unknown: allowed {', '.join(known)}")
        draws_dir = _draw_files(config, out, log)
        todo = []
        for run in band_runs(config, conditions):
            jack = run.jacking(config, draws_dir)
            if finished_meta(out / run.folder, jack) is None:
                todo.append((run, jack))
    log(f"band: {len(band_runs(config, conditions))} runs, {len(todo)} to do")
    cache = str(config.cache_dir) if config.cache_dir else None
    futures = [executor.submit(run_or_reuse, jack, str(out / run.folder), cache)
               for run, jack in todo]
    with progress_bar(total=len(futures), desc="band runs", unit="run",
                      disable=not progress, file=sys.stderr) as bar:
        for future in completed(futures):
            future.result()
            bar.update(1)
    summary = summarise_band(out, config, conditions)
    summary["timings_s"] = {"total": time.perf_counter() - t0, "runs_done": len(todo)}
    write_json(out / "band.json", summary)
    return summary


# ---------------------------------------------------------------------------------------
# the variance split


def two_way_components(table: np.ndarray) -> dict:
    """Variance components of a draws × seeds table (axis 0: draws, axis 1: seeds), one
    value per cell; the last axes may carry more (depths). Unclipped estimates (pool them
    before clipping): ``cal``, ``site``, ``resid`` and the mean squares."""
    y = np.asarray(table, dtype=float)
    d, s = y.shape[:2]
    grand = y.mean(axis=(0, 1))
    rows = y.mean(axis=1)
    cols = y.mean(axis=0)
    ms_draw = s * ((rows - grand) ** 2).sum(axis=0) / (d - 1)
    ms_seed = d * ((cols - grand) ** 2).sum(axis=0) / (s - 1)
    resid = y - rows[:, None] - cols[None, :] + grand
    ms_resid = (resid ** 2).sum(axis=(0, 1)) / ((d - 1) * (s - 1))
    return {"mean": grand, "ms_draw": ms_draw, "ms_seed": ms_seed, "ms_resid": ms_resid,
            "cal": (ms_draw - ms_resid) / s, "site": (ms_seed - ms_resid) / d,
            "resid": ms_resid}


def _on_grid(frame: pd.DataFrame, column: str, depths: np.ndarray) -> np.ndarray:
    return np.interp(depths, frame["depth_m"], frame[column], left=np.nan, right=np.nan)


def _load(folder: Path) -> pd.DataFrame:
    from .report.compare import load_run
    return load_run(folder)[0]


def summarise_band(out: Path, config: BandConfig, conditions) -> dict:
    """band.json's content: per condition and quantity, the variance split per 1 m bin and
    over the whole push, and the grid curves the plot draws."""
    out = Path(out)
    # paths as seen from the band's folder, never this machine's (the cache is left out)
    record = {k: v for k, v in asdict(config).items() if k != "cache_dir"}
    record.update(calibration=recorded_path(Path(config.calibration), out), out=".",
                  site=None if config.site is None else recorded_path(Path(config.site), out))
    result = {"format": BAND_FORMAT, "config": record,
              "what_is_sampled": "joint draws of every layer's ridge (jackdem draws): "
                                 "micro-parameter sets consistent with the layer's Table 1 "
                                 "targets; draw 0 is the calibrated answer",
              "chaos_control": f"draw 0 on site seed 0 with the pile speed × (1 + "
                               f"{CHAOS_SPEED_STEP:g} j), j = 1..{config.chaos}",
              "conditions": {}, **provenance()}
    runs = band_runs(config, conditions)
    for condition in conditions:
        mine = [r for r in runs if r.condition == condition]
        frames = {r.folder: _load(out / r.folder) for r in mine}
        depth = min(float(f["depth_m"].max()) for f in frames.values())
        depths = np.round(np.arange(GRID_STEP_M, depth + 1e-9, GRID_STEP_M), 6)
        entry = {"depth_m": depths.tolist(), "runs": sorted(frames), "quantities": {}}
        for q in QUANTITIES:
            table = np.array([[_on_grid(frames[f"{condition}-{config.preset}-draw{d}-seed{s}"],
                                        q, depths) for s in range(config.seeds)]
                              for d in range(config.draws)])
            chaos = np.array([_on_grid(frames[r.folder], q, depths) for r in mine
                              if r.chaos] + [table[0, 0]])
            entry["quantities"][q] = _split(table, chaos, depths)
        result["conditions"][condition] = entry
        fig = band_figure(condition, entry, config)
        save_figure(out / f"band_{condition}.png", fig, dpi=100)
    return result


def _pooled_sd(values: np.ndarray) -> float | None:
    v = float(np.nanmean(values)) if np.isfinite(values).any() else math.nan
    return None if not math.isfinite(v) else math.sqrt(max(v, 0.0))


def _split(table: np.ndarray, chaos: np.ndarray, depths: np.ndarray) -> dict:
    comp = two_way_components(table)
    var_chaos = np.var(chaos, axis=0, ddof=1)
    bins = []
    top = 0.0
    while top < depths[-1] - 1e-9:
        bottom = min(top + BIN_M, float(depths[-1]))
        sel = (depths > top + 1e-9) & (depths <= bottom + 1e-9)
        bins.append({"from_m": top, "to_m": bottom, "mean": float(np.mean(comp["mean"][sel])),
                     **{f"sd_{k}": _pooled_sd(comp[k][sel]) for k in ("cal", "site", "resid")},
                     "sd_chaos": _pooled_sd(var_chaos[sel]),
                     "sd_all_runs": float(np.mean(np.std(table[..., sel], axis=(0, 1),
                                                         ddof=1)))})
        top = bottom
    whole = {f"sd_{k}": _pooled_sd(comp[k]) for k in ("cal", "site", "resid")}
    whole["sd_chaos"] = _pooled_sd(var_chaos)
    total = sum((whole[f"sd_{k}"] or 0.0) ** 2 for k in ("cal", "site", "resid"))
    whole["calibration_share"] = None if total <= 0 else (whole["sd_cal"] or 0.0) ** 2 / total
    return {"bins": bins, "whole": whole,
            "curves": {"mean": comp["mean"].tolist(),
                       "sd_cal": np.sqrt(np.clip(comp["cal"], 0, None)).tolist(),
                       "sd_site": np.sqrt(np.clip(comp["site"], 0, None)).tolist(),
                       "runs_min": np.min(table, axis=(0, 1)).tolist(),
                       "runs_max": np.max(table, axis=(0, 1)).tolist(),
                       "draw_means": table.mean(axis=1).tolist()}}


def band_figure(condition: str, entry: dict, config: BandConfig):
    """Left: the runs' envelope with ±1 sd of calibration and of site scatter about the
    mean (resistance); right: the pooled sd of each component per metre."""
    from jackdem.calib.plots import subplots
    fig, (ax, bx) = subplots(1, 2, figsize=(10.5, 6.2), sharey=True)
    z = np.asarray(entry["depth_m"])
    c = entry["quantities"]["total_kN"]["curves"]
    mean = np.asarray(c["mean"])
    ax.fill_betweenx(z, c["runs_min"], c["runs_max"], color="0.85",
                     label=f"all {config.draws * config.seeds} runs (min–max)")
    ax.fill_betweenx(z, mean - np.asarray(c["sd_site"]), mean + np.asarray(c["sd_site"]),
                     color="tab:orange", alpha=0.35, label="± sd, site scatter")
    ax.fill_betweenx(z, mean - np.asarray(c["sd_cal"]), mean + np.asarray(c["sd_cal"]),
                     color="tab:blue", alpha=0.45, label="± sd, calibration scatter")
    for k, m in enumerate(c["draw_means"]):
        ax.plot(m, z, lw=0.8, color="tab:blue", alpha=0.6,
                label="draw means (over site seeds)" if k == 0 else None)
    ax.plot(mean, z, "k-", lw=2, label="mean")
    ax.set(xlabel="penetration resistance (kN)", ylabel="tip depth (m)",
           title=f"condition {condition}: calibration vs site scatter")
    ax.set_ylim(float(z.max()), 0)
    ax.legend(fontsize=7, loc="lower left")
    bins = entry["quantities"]["total_kN"]["bins"]
    mid = [(b["from_m"] + b["to_m"]) / 2 for b in bins]
    for key, label, colour in (("sd_cal", "calibration", "tab:blue"),
                               ("sd_site", "site", "tab:orange"),
                               ("sd_resid", "draw × seed + chaos", "0.4"),
                               ("sd_chaos", "chaos control", "tab:red")):
        bx.plot([b[key] if b[key] is not None else np.nan for b in bins], mid, "o-",
                color=colour, label=label)
    bx.set(xlabel="sd of resistance per 1 m bin (kN)",
           title=f"{config.draws} draws × {config.seeds} site seeds, {config.chaos} chaos")
    bx.legend(fontsize=7)
    fig.tight_layout()
    return fig


def band_text(summary: dict, condition: str) -> str:
    """One paragraph for the report: how much of the resistance scatter is calibration."""
    q = summary["conditions"][condition]["quantities"]["total_kN"]["whole"]
    cfg = summary["config"]

    def sd(x):
        return "0" if not x else f"{x:.1f}"
    share = q["calibration_share"]
    return (f"{cfg['draws']} joint draws of the calibration × {cfg['seeds']} site seeds "
            f"(preset {cfg['preset']}): resistance sd over the push from calibration "
            f"{sd(q['sd_cal'])} kN, from the site {sd(q['sd_site'])} kN, draw × seed and "
            f"chaos {sd(q['sd_resid'])} kN (the chaos control alone {sd(q['sd_chaos'])} kN)"
            + ("" if share is None else
               f"; the calibration holds {100 * share:.0f} % of the variance") + ".")
