"""The models the discrepancy workflow runs: the lab tests of one layer and a pile run.

A model submits picklable tasks (one per site/specimen seed) for an effect set, maps
their raw curves onto the measurement's grid, and tells the workflow which effects and
parameters can act on it, and what it knows at a place (labels).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from calib.biaxial import QUASI_STATIC, LoadingSettings
from calib.specimen import SoilSample

from .effects import EFFECTS, LAB, PILE, apply_lab, lab_applicable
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


def lab_task(sample: SoilSample, settings: LoadingSettings, sigma3, stages, seed: int,
             effects: dict) -> dict:
    """One lab evaluation with effects: raw curves {channel: (x, y)} (one thread)."""
    from calib.evaluate import evaluate

    sample, settings = apply_lab(sample, settings, effects)
    r = evaluate(sample, sigma3, settings, seed=seed, threads=1,
                 oedometer=bool(stages), oedometer_stages_kPa=tuple(stages) or (100.0, 200.0))
    out = {}
    for b in r.biaxial:
        x = b.curve["axial_strain"].to_numpy()
        out[lab_channel_name("biaxial", b.sigma3_kPa, "q_kPa")] = (x, b.curve["q_kPa"].to_numpy())
        out[lab_channel_name("biaxial", b.sigma3_kPa, "volumetric_strain")] = (
            x, b.curve["volumetric_strain"].to_numpy())
    if r.oedometer is not None:
        c = r.oedometer.curve
        out[lab_channel_name("oedometer", None, "strain")] = (c["stress_kPa"].to_numpy(),
                                                              c["strain"].to_numpy())
    return out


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

    @classmethod
    def for_measured(cls, layer: str, sample: SoilSample, measured: Measured,
                     seeds=(0,), settings: LoadingSettings = LAB_CURVE_SETTINGS):
        s3 = sorted({c.sigma3_kPa for c in measured.channels if c.test == "biaxial"})
        stages = sorted({float(x) for c in measured.channels if c.test == "oedometer"
                         for x in c.x})
        if len(s3) < 2:
            raise ValueError(f"{measured.source}: the lab model needs biaxial curves at two "
                             f"or more confining stresses, found {s3}")
        return cls(layer, sample, tuple(s3), tuple(stages), tuple(seeds), settings)

    def submit(self, executor, effects: dict) -> list:
        return [executor.submit(lab_task, self.sample, self.settings, self.sigma3_kPa,
                                self.stages_kPa, seed, effects) for seed in self.seeds]

    def on_grid(self, raws: list[dict], measured: Measured) -> dict:
        out = {}
        for c in measured.channels:
            if c.name not in raws[0]:
                raise ValueError(f"the lab model has no curve {c.name!r}")
            curves = [smooth_on(*raw[c.name], c.x) if c.test == "biaxial"
                      else np.interp(c.x, *raw[c.name]) for raw in raws]
            out[c.name] = np.mean(curves, axis=0)
        return out

    def not_applicable(self, name: str) -> str | None:
        return lab_applicable(name, self.sample)

    def relevant_parameters(self, name: str):
        return list(EFFECTS[name].parameters)

    def label(self, channel: Channel, x0: float, x1: float) -> str:
        if channel.test == "oedometer":
            return f"{channel.name}, {x0:g}-{x1:g} kPa"
        text = f"{channel.name}, axial strain {100 * x0:.2f}-{100 * x1:.2f} %"
        return text

    def describe(self) -> dict:
        return {"layer": self.layer, "particles": int(self.sample.n), "seeds": list(self.seeds),
                "sigma3_kPa": list(self.sigma3_kPa), "oedometer_stages_kPa":
                list(self.stages_kPa), "loading": asdict(self.settings),
                "material": asdict(self.sample.material), "bonded": self.sample.bonded}


def lab_peaks(measured: Measured) -> dict[float, float]:
    """Axial strain at the measured q peak per confining stress (for labels)."""
    return {c.sigma3_kPa: float(c.x[int(np.nanargmax(c.mean))]) for c in measured.channels
            if c.test == "biaxial" and c.quantity == "q_kPa"}
