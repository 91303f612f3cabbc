"""Numerical oedometer test: confined compression for Es(1-2) (paper Table 1).

The side walls and the bottom platen stay fixed (frictionless, rigid); the top platen is
servo-loaded through the stress stages (default 50, 100, 200, 400 kPa) and the specimen is
brought to equilibrium at each. Es(1-2) = Δσ/Δε between the 100 and 200 kPa stages, the
"modulus of compressibility" of GB 50007 practice that Table 1 reports.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import pandas as pd

from jackdem.dem import Simulation
from jackdem.dem.constants import BOND_GAP_FACTOR

from .biaxial import LoadingSettings, consolidate
from .macro import oedometer_modulus
from .specimen import SOIL, TOP, SoilSample, box_size, make_specimen, porosity

DEFAULT_STAGES_KPA = (50.0, 100.0, 200.0, 400.0)


@dataclass
class OedometerResult:
    """Stage-end points of the loading curve and Es(1-2)."""

    curve: pd.DataFrame  # stress_kPa, strain, porosity at the end of each stage
    es_MPa: float
    bonds: int
    seconds: float
    steps: int
    info: dict = field(default_factory=dict)


def run_oedometer(sample: SoilSample, stages_kPa=DEFAULT_STAGES_KPA,
                  settings: LoadingSettings | None = None, seed: int = 0,
                  specimen: Simulation | None = None, threads: int | None = 1,
                  progress=None, snapshots=None) -> OedometerResult:
    """Load a specimen one-dimensionally through ``stages_kPa`` (ascending, must include
    100 and 200 kPa for Es(1-2)). ``snapshots``: a :class:`dem.vtk.SnapshotSeries` that
    records the specimen at the end of every stage, indexed by the stage's stress (kPa)."""
    settings = settings or LoadingSettings()
    stages = [float(s) for s in stages_kPa]
    if len(stages) < 2 or any(b <= a for a, b in zip(stages, stages[1:])) or stages[0] <= 0:
        raise ValueError(f"oedometer stages = {stages_kPa!r} must ascend from > 0 kPa")
    if not (any(math.isclose(s, 100.0) for s in stages)
            and any(math.isclose(s, 200.0) for s in stages)):
        raise ValueError(f"oedometer stages = {stages_kPa!r} must include 100 and 200 kPa "
                         "(Es(1-2) is defined between them)")
    t0 = time.perf_counter()
    sim = specimen if specimen is not None else make_specimen(sample, seed, threads=threads)
    settings.apply_to(sim, threads)
    _, height0 = box_size(sim)
    start = sim.step
    rows, bonds = [], 0
    for k, stress in enumerate(stages):
        consolidate(sim, stress * 1e3, settings, walls=(TOP,))
        if k == 0 and sample.bonded:
            # bonds form in the seated specimen, as in the biaxial test after consolidation
            bonds = sim.install_bonds(gap=BOND_GAP_FACTOR * sample.rmin, materials=[SOIL])
        _, height = box_size(sim)
        rows.append((stress, (height0 - height) / height0, porosity(sim)))
        if snapshots is not None:
            snapshots.record(sim, stress)
    curve = pd.DataFrame(rows, columns=["stress_kPa", "strain", "porosity"])
    es = oedometer_modulus(curve["stress_kPa"].to_numpy(), curve["strain"].to_numpy())
    return OedometerResult(curve=curve, es_MPa=float(es), bonds=bonds,
                           seconds=time.perf_counter() - t0, steps=sim.step - start,
                           info={"dt_s": sim.dt, "density_scale": settings.density_scale,
                                 "height0_m": height0})
