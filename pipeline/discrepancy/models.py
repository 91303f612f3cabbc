"""The models the discrepancy workflow runs: the lab tests of one layer and a pile run.

A model submits picklable tasks for an effect set (a pile model one per site seed, a lab
model one per test of each specimen seed), maps their raw curves onto the measurement's
grid, and tells the workflow which effects and parameters can act on it, and what it knows
at a place (labels).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from jackdem.calib.biaxial import QUASI_STATIC, LoadingSettings
from jackdem.calib.specimen import SoilSample

from ..effects import EFFECTS, LAB, PILE, apply_lab, lab_applicable
from .measured import Channel, Measured, lab_channel_name

#: the lab protocol of the workflow: the calibration's quasi-static loading, every test
#: run to the same 4 % axial strain (no post-peak stop), so curves share one grid
LAB_CURVE_SETTINGS = replace(QUASI_STATIC, max_strain=0.04, post_peak_drop=0.0)
#: the grid synthetic lab curves are written on: bin centres every 0.25 % axial strain
LAB_STRAIN_GRID = np.round(np.arange(0.0025, 0.04 + 1e-9, 0.0025), 6)


def smooth_on(x_raw, y_raw, x_grid) -> np.ndarray:
    """Mean of a fine curve in a window one grid step wide around each grid point (the
    DEM jitter averages out the way a laboratory's sampling does); interpolation where a
    window holds no point."""
    x_raw, y_raw, x_grid = (np.asarray(a, float) for a in (x_raw, y_raw, x_grid))
    order = np.argsort(x_raw)
    x_raw, y_raw = x_raw[order], y_raw[order]
    out = np.interp(x_grid, x_raw, y_raw, left=np.nan, right=np.nan)
    if x_grid.size > 1:
        half = 0.5 * float(np.median(np.diff(np.sort(x_grid))))
        for i, xg in enumerate(x_grid):
            inside = (x_raw >= xg - half) & (x_raw < xg + half)
            if inside.sum() >= 2:
                out[i] = float(np.mean(y_raw[inside]))
    return out


def _biaxial_curves(b) -> dict:
    """A biaxial test's raw channels {name: (axial strain, y)}."""
    x = b.curve["axial_strain"].to_numpy()
    return {lab_channel_name("biaxial", b.sigma3_kPa, "q_kPa"): (x, b.curve["q_kPa"].to_numpy()),
            lab_channel_name("biaxial", b.sigma3_kPa, "volumetric_strain"):
                (x, b.curve["volumetric_strain"].to_numpy())}


def _oedometer_curves(o) -> dict:
    """An oedometer test's raw channel {name: (stress, strain)}."""
    c = o.curve
    return {lab_channel_name("oedometer", None, "strain"): (c["stress_kPa"].to_numpy(),
                                                            c["strain"].to_numpy())}


def lab_task(sample: SoilSample, settings: LoadingSettings, sigma3, stages, seed: int,
             effects: dict, layer: str | None = None) -> dict:
    """One lab evaluation with effects: raw curves {channel: (x, y)} (one thread);
    ``layer``: the sample's layer, for per-layer effects."""
    from jackdem.calib.evaluate import evaluate

    sample, settings = apply_lab(sample, settings, effects, layer)
    r = evaluate(sample, sigma3, settings, seed=seed, threads=1,
                 oedometer=bool(stages), oedometer_stages_kPa=tuple(stages) or (100.0, 200.0))
    out = {}
    for b in r.biaxial:
        out.update(_biaxial_curves(b))
    if r.oedometer is not None:
        out.update(_oedometer_curves(r.oedometer))
    return out


def lab_test_task(sample: SoilSample, settings: LoadingSettings, test: str, level, seed: int,
                  effects: dict, layer: str | None = None) -> dict:
    """One test of a lab evaluation with effects, its raw curves {channel: (x, y)} (one
    thread): ``test`` "biaxial" at confining stress ``level`` (kPa) or "oedometer" at the
    stages ``level``. The specimen is generated here from the seed, as
    :func:`calib.evaluate.evaluate` generates the one it copies to every test (the same
    discs, bit for bit), so the tests of one evaluation can run on different cores."""
    from jackdem.calib.biaxial import run_biaxial
    from jackdem.calib.oedometer import run_oedometer
    from jackdem.calib.specimen import make_specimen

    if test not in ("biaxial", "oedometer"):
        raise ValueError(f"lab test {test!r}: allowed 'biaxial' or 'oedometer'")
    sample, settings = apply_lab(sample, settings, effects, layer)
    specimen = make_specimen(sample, seed, threads=1)
    if test == "biaxial":
        return _biaxial_curves(run_biaxial(sample, float(level), settings, specimen=specimen,
                                           threads=1))
    return _oedometer_curves(run_oedometer(sample, tuple(level), settings, specimen=specimen,
                                           threads=1))


@dataclass
class LabModel:
    """Biaxial tests at the measured confining stresses and the oedometer at the measured
    stages, on specimens of ``sample`` from ``seeds`` (their mean is compared)."""

    layer: str
    sample: SoilSample
    sigma3_kPa: tuple[float, ...]
    stages_kPa: tuple[float, ...]
    seeds: tuple[int, ...] = (0,)
    settings: LoadingSettings = LAB_CURVE_SETTINGS
    kind: str = LAB
    #: specimen seeds of the model's own scatter (:mod:`.noise`); () leaves it out
    scatter_seeds: tuple[int, ...] = ()
    #: on_grid keeps each seed's curves (K, n) instead of their mean (the scatter runs)
    keep_seeds: bool = False
    #: a lab evaluation takes seconds: every candidate's linear estimate gets its check run
    check_every_candidate = True

    @classmethod
    def for_measured(cls, layer: str, sample: SoilSample, measured: Measured,
                     seeds=(0,), settings: LoadingSettings = LAB_CURVE_SETTINGS,
                     scatter_seeds=()):
        s3 = sorted({c.sigma3_kPa for c in measured.channels if c.test == "biaxial"})
        stages = sorted({float(x) for c in measured.channels if c.test == "oedometer"
                         for x in c.x})
        if len(s3) < 2:
            raise ValueError(f"{measured.source}: the lab model needs biaxial curves at two "
                             f"or more confining stresses, found {s3}")
        return cls(layer, sample, tuple(s3), tuple(stages), tuple(seeds), settings,
                   scatter_seeds=tuple(scatter_seeds))

    def tests(self) -> list[tuple]:
        """The tests of one evaluation, (kind, level), in the order of submit's tasks."""
        return ([("biaxial", s) for s in self.sigma3_kPa]
                + ([("oedometer", tuple(self.stages_kPa))] if self.stages_kPa else []))

    def submit(self, executor, effects: dict, threads: int = 1) -> list:
        # a lab test takes seconds on one thread: each test of each seed is a task of its
        # own, so a lone check run (the fit's steps come one after another) still uses
        # every worker instead of one
        return [executor.submit(lab_test_task, self.sample, self.settings, test, level, seed,
                                effects, self.layer)
                for seed in self.seeds for test, level in self.tests()]

    def on_grid(self, raws: list[dict], measured: Measured) -> dict:
        """``raws``: submit's results in its order (the tests of each seed in turn)."""
        per_seed = len(self.tests())
        if len(raws) % per_seed:
            raise ValueError(f"{len(raws)} lab test results are not whole evaluations of "
                             f"{per_seed} tests each")
        raws = [{k: v for raw in raws[i:i + per_seed] for k, v in raw.items()}
                for i in range(0, len(raws), per_seed)]
        out = {}
        for c in measured.channels:
            if c.name not in raws[0]:
                raise ValueError(f"the lab model has no curve {c.name!r}")
            curves = [smooth_on(*raw[c.name], c.x) if c.test == "biaxial"
                      else np.interp(c.x, *raw[c.name]) for raw in raws]
            out[c.name] = np.array(curves) if self.keep_seeds else np.mean(curves, axis=0)
        return out

    def not_applicable(self, name: str) -> str | None:
        return lab_applicable(name, self.sample)

    def relevant_parameters(self, name: str):
        params = list(EFFECTS[name].parameters)
        if name == "layer_strength":  # one layer's specimen: only its own factor acts
            params = [p for p in params if p.name == self.layer]
        return params

    def label(self, channel: Channel, x0: float, x1: float) -> str:
        if channel.test == "oedometer":
            return f"{channel.name}, {x0:g}-{x1:g} kPa"
        return f"{channel.name}, axial strain {100 * x0:.2f}-{100 * x1:.2f} %"

    def describe(self) -> dict:
        return {"layer": self.layer, "particles": int(self.sample.n), "seeds": list(self.seeds),
                **({"per_seed": True} if self.keep_seeds else {}),
                "sigma3_kPa": list(self.sigma3_kPa), "oedometer_stages_kPa":
                list(self.stages_kPa), "loading": asdict(self.settings),
                "material": self.sample.material.to_dict(), "bonded": self.sample.bonded}


def pile_run(condition: str, preset: str, params_file, seed: int, effects: dict, out_dir,
             cache_dir=None, threads=None, depth=None):
    """One pile run with effects (resumes a finished or interrupted run in ``out_dir``):
    (jacking.csv frame, run.json). ``depth``: final tip depth (m; None: the preset's)."""
    import tempfile
    from pathlib import Path

    import pandas as pd

    from ..pile.jacking import JackingConfig, run_or_reuse

    cfg = JackingConfig(condition=condition, preset=preset, params_file=params_file,
                        seed=seed, effects=effects, snapshot_depths=(), threads=threads,
                        depth=depth)
    out = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="jackdem-"))
    meta = run_or_reuse(cfg, out, cache_dir)
    return pd.read_csv(out / "jacking.csv"), meta


def pile_task(condition, preset, params_file, seed, effects, out_dir, cache_dir, threads=1):
    frame, meta = pile_run(condition, preset, params_file, seed, effects, out_dir, cache_dir,
                           threads=threads)
    return (frame["depth_m"].to_numpy(), frame["total_kN"].to_numpy(),
            {"seconds": meta["timings_s"]["total"], "particles": meta["particles"]})


@dataclass
class PileModel:
    """Pile runs of one condition and preset with the calibrated parameters, on ``seeds``
    site seeds (their mean is compared); each run in ``work_dir/<effects>-s<seed>``."""

    condition: str
    preset: str
    params_file: str | None
    work_dir: str
    seeds: tuple[int, ...] = (0,)
    cache_dir: str | None = None
    #: the speed the measured piles were pushed at (m/s; None: unknown), to rule out a
    #: loading-rate candidate that would push the model faster than they were
    measured_speed_m_s: float | None = None
    kind: str = PILE
    #: site seeds of the model's own whose seed-to-seed covariance joins the noise
    #: (:mod:`.noise`): the field piles stand in one real site, never the model's
    scatter_seeds: tuple[int, ...] = ()
    #: on_grid keeps each seed's curve (K, n) instead of their mean (the scatter runs)
    keep_seeds: bool = False

    def __post_init__(self):
        from ..pile.jacking import JackingConfig
        from ..pile.site import profile_in_container

        cfg = JackingConfig(condition=self.condition, preset=self.preset,
                            params_file=self.params_file).resolved()
        self.depth_m = float(cfg.depth)
        self.speed_m_s = float(cfg.speed)
        self.preset_contents = cfg.preset_record()  # a preset name may be redefined
        self.params_sha256 = None
        if self.params_file:
            from ..soils import parameter_digest
            self.params_sha256 = parameter_digest(self.params_file)
        self.layers = profile_in_container(self.condition, cfg.spec.depth_m)
        from ..soils import layer_parameters, soil_sample
        self.bonded = {layer["key"]: soil_sample(layer["key"], layer_parameters(
            layer["key"], self.params_file)[0]).bonded for layer in self.layers}

    def submit(self, executor, effects: dict, threads: int = 1) -> list:
        """One task per seed, each on ``threads`` numba threads (the numbers do not
        depend on it)."""
        from .store import effects_key
        return [executor.submit(pile_task, self.condition, self.preset, self.params_file,
                                seed, effects,
                                f"{self.work_dir}/{self.condition}-{self.preset}-"
                                f"{effects_key(effects)}-s{seed}",
                                self.cache_dir, threads) for seed in self.seeds]

    def on_grid(self, raws: list, measured: Measured) -> dict:
        c = measured.channels[0]
        curves = [smooth_on(z, r, c.x) for z, r, _ in raws]
        return {c.name: np.array(curves) if self.keep_seeds else np.mean(curves, axis=0)}

    def pushed_layers(self) -> list[dict]:
        return [layer for layer in self.layers if layer["top_m"] < self.depth_m]

    def not_applicable(self, name: str) -> str | None:
        if PILE not in EFFECTS[name].models:
            return f"{name} is a lab-only effect"
        if name == "bond_strength_ratio" and not any(
                self.bonded[layer["key"]] for layer in self.pushed_layers()):
            return "no bonded layer within the pushed depth"
        if name == "section_joints":
            from ..field import load_setup
            section = float(load_setup()["pile"]["section_length_m"])
            if self.depth_m <= section + 1e-9:
                return (f"the push ends at {self.depth_m:g} m, before the first section "
                        f"joint ({section:g} m, paper Sec. 2.3)")
        if name == "loading_rate" and self.measured_speed_m_s is not None \
                and self.measured_speed_m_s <= self.speed_m_s:
            # the effect only speeds the model up (factor >= 1): resistance it adds is
            # inertia that piles pushed more slowly than the model did not have
            return (f"the measured piles were pushed at {self.measured_speed_m_s:.3g} m/s, "
                    f"no faster than the model's {self.speed_m_s:.3g} m/s; a faster push "
                    "would add inertia they did not have")
        return None

    def relevant_parameters(self, name: str):
        params = list(EFFECTS[name].parameters)
        if name in ("interface_friction", "layer_strength"):
            keys = {layer["key"] for layer in self.pushed_layers()}
            params = [p for p in params if p.name in keys]
        if name == "layer_boundary_offset":
            # boundary k can matter if it lies within reach of the pushed depth
            tops = [layer["top_m"] for layer in self.layers[1:4]]
            params = [p for k, p in enumerate(params) if k < len(tops)
                      and tops[k] - 0.6 < self.depth_m]
        return params

    def label(self, channel: Channel, z0: float, z1: float) -> str:
        inside = [layer["key"] for layer in self.layers
                  if layer["top_m"] < z1 + 1e-9 and layer["bottom_m"] > z0 - 1e-9]
        text = f"depth {z0:.1f}-{z1:.1f} m in {', '.join(inside)}"
        crossings = [f"{a['key']}/{b['key']} at {b['top_m']:g} m"
                     for a, b in zip(self.layers, self.layers[1:])
                     if z0 - 0.2 <= b["top_m"] <= z1 + 0.2]
        if crossings:
            text += "; crosses " + ", ".join(crossings)
        return text

    def describe(self) -> dict:
        from pathlib import Path

        from jackdem.dem.kit.provenance import portable_path
        # the diagnosis folder is the work folder's parent; its record stays true when
        # the folder is copied (the shipped field diagnoses are)
        params = (portable_path(self.params_file, Path(self.work_dir).parent)
                  if self.params_file else None)
        return {**self.identity(), "params_file": params,
                "speed_m_s": self.speed_m_s, "measured_speed_m_s": self.measured_speed_m_s}

    def identity(self) -> dict:
        """What the runs' outputs depend on, for the evaluation store's keys: the
        parameter file by its contents, not its path, so a copied store (such as the
        shipped field diagnosis's) is found from any checkout."""
        return {"condition": self.condition, "preset": self.preset,
                "preset_contents": self.preset_contents, "params_sha256": self.params_sha256,
                "seeds": list(self.seeds), "depth_m": self.depth_m, "layers": self.layers,
                # only the scatter runs' store has it: every earlier key stays valid
                **({"per_seed": True} if self.keep_seeds else {})}
