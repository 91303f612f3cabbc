"""One macro evaluation: a micro-parameter set → c, φ, E50, ν, Es with the curves.

Three biaxial tests (default σ3 = 50, 100, 200 kPa) and one oedometer test run on one
generated specimen (copied to each test), in parallel through an executor.
"""
from __future__ import annotations

import copy
import math
import time
from pathlib import Path
from dataclasses import dataclass, field, replace


from jackdem.dem import Simulation
from jackdem.dem.vtk import SnapshotSeries

from .biaxial import BiaxialResult, LoadingSettings, run_biaxial
from .executor import SerialExecutor
from .macro import e50, friction_angle_cohesionless, mohr_coulomb, poisson_ratio
from .oedometer import DEFAULT_STAGES_KPA, OedometerResult, run_oedometer
from .specimen import SoilSample, make_specimen

DEFAULT_SIGMA3_KPA = (50.0, 100.0, 200.0)


@dataclass
class MacroResult:
    """Macro properties of one micro-parameter set, with the tests behind them."""

    c_kPa: float
    phi_deg: float
    r_squared: float
    phi_c0_deg: float  # φ of the fit with c = 0 (the target of cohesionless layers)
    e50_MPa: float
    nu: float
    es_MPa: float
    biaxial: list[BiaxialResult]
    oedometer: OedometerResult | None
    seconds: float
    info: dict = field(default_factory=dict)

    @property
    def q_peak_kPa(self) -> dict[str, float]:
        return {f"{b.sigma3_kPa:g}": b.q_peak_kPa for b in self.biaxial}

    def summary(self) -> dict:
        """JSON-ready numbers (the keys the CLI and calibration use)."""
        return {
            "c_kPa": self.c_kPa, "phi_deg": self.phi_deg, "r_squared": self.r_squared,
            "phi_c0_deg": self.phi_c0_deg,
            "e50_MPa": self.e50_MPa, "nu": self.nu, "es_MPa": self.es_MPa,
            "q_peak_kPa": self.q_peak_kPa,
            "strain_at_peak": {f"{b.sigma3_kPa:g}": b.strain_at_peak for b in self.biaxial},
            "porosity_consolidated": {f"{b.sigma3_kPa:g}": b.porosity_consolidated
                                      for b in self.biaxial},
            "bonds": {f"{b.sigma3_kPa:g}": b.bonds for b in self.biaxial},
            "broken_bonds": {f"{b.sigma3_kPa:g}": b.broken_bonds for b in self.biaxial},
            "max_inertial_number": max(b.max_inertial_number for b in self.biaxial),
            "sigma3_max_error": max(b.sigma3_max_error for b in self.biaxial),
            "oedometer_curve": (self.oedometer.curve.to_dict(orient="list")
                                if self.oedometer else None),
            "seconds": self.seconds, **self.info,
        }


def biaxial_task(sample, sigma3, settings, specimen, snapshots=None):
    """One biaxial test on one thread (a picklable task for any executor)."""
    return run_biaxial(sample, sigma3, settings, specimen=specimen, threads=1,
                       snapshots=snapshots)


def oedometer_task(sample, stages, settings, specimen, snapshots=None):
    return run_oedometer(sample, stages, settings, specimen=specimen, threads=1,
                         snapshots=snapshots)


def copy_specimen(sim: Simulation) -> Simulation:
    """An independent copy, so tests sharing one generated specimen cannot interfere
    (a process pool copies anyway; the serial executor would not)."""
    return copy.deepcopy(sim)


def evaluate(sample: SoilSample, sigma3_kPa=DEFAULT_SIGMA3_KPA,
             settings: LoadingSettings | None = None, seed: int = 0, executor=None,
             oedometer: bool = True, oedometer_stages_kPa=DEFAULT_STAGES_KPA,
             threads: int | None = None, vtk_folder=None) -> MacroResult:
    """Run the biaxial tests (and the oedometer) for one sample and fit the macro
    properties. ``executor`` defaults to in-process serial execution; pass a pool from
    :mod:`calib.executor` to run the tests in parallel. ``vtk_folder``: write ParaView
    snapshots of every test there (``biaxial_<σ3>kPa/``, ``oedometer/``, each with its
    ``series.pvd``)."""
    settings = settings or LoadingSettings()
    sigma3 = sorted(float(s) for s in sigma3_kPa)
    if len(set(sigma3)) < 2:
        raise ValueError(f"sigma3 = {sigma3_kPa!r} needs at least two distinct confining "
                         "stresses for a Mohr–Coulomb fit")
    executor = executor or SerialExecutor()
    t0 = time.perf_counter()
    specimen = make_specimen(sample, seed, threads=threads)
    t_gen = time.perf_counter() - t0
    # longest tests (slowest platens; at equal speed, the highest σ3) first, so the
    # pool's last task is a short one
    order = sorted(sigma3, key=lambda s: (settings.platen_speed(s), -s))
    def series(name, time_name):
        return None if vtk_folder is None else SnapshotSeries(
            Path(vtk_folder) / name, time_name)

    futures = [executor.submit(biaxial_task, sample, s, settings, copy_specimen(specimen),
                               series(f"biaxial_{s:g}kPa", "axial strain"))
               for s in order]
    oedo_future = (executor.submit(oedometer_task, sample, oedometer_stages_kPa, settings,
                                   copy_specimen(specimen),
                                   series("oedometer", "vertical stress (kPa)"))
                   if oedometer else None)
    tests = [f.result() for f in futures]
    oedo = oedo_future.result() if oedo_future else None
    result = fit_macro(tests, oedo)
    result.seconds = time.perf_counter() - t0
    result.info.update({"seed": int(seed), "generation_seconds": t_gen,
                        "particles": int(sample.n), "loading": settings.describe(),
                        "sample": sample.to_dict(), "versions": versions()})
    return result


def fit_macro(tests: list[BiaxialResult], oedo: OedometerResult | None = None) -> MacroResult:
    """Mohr–Coulomb c, φ from the biaxial peaks; E50 and ν at the middle σ3; Es."""
    tests = sorted(tests, key=lambda b: b.sigma3_kPa)
    s3, s1 = [b.sigma3_kPa for b in tests], [b.sigma1_peak_kPa for b in tests]
    fit = mohr_coulomb(s3, s1)
    middle = tests[len(tests) // 2]
    curve = middle.curve
    try:
        e50_MPa = e50(curve["axial_strain"].to_numpy(), curve["q_kPa"].to_numpy()) / 1e3
        nu = poisson_ratio(curve["axial_strain"].to_numpy(),
                           curve["volumetric_strain"].to_numpy(), curve["q_kPa"].to_numpy())
    except ValueError:
        e50_MPa, nu = math.nan, math.nan
    return MacroResult(
        c_kPa=fit.c_kPa, phi_deg=fit.phi_deg, r_squared=fit.r_squared,
        phi_c0_deg=friction_angle_cohesionless(s3, s1), e50_MPa=e50_MPa,
        nu=nu, es_MPa=oedo.es_MPa if oedo else math.nan, biaxial=tests, oedometer=oedo,
        seconds=sum(b.seconds for b in tests) + (oedo.seconds if oedo else 0.0),
        info={"sigma3_kPa": [b.sigma3_kPa for b in tests],
              "e50_nu_at_sigma3_kPa": middle.sigma3_kPa,
              "mohr_coulomb_residuals_kPa": list(fit.residuals_kPa)})


def versions() -> dict:
    """The result-bearing library versions (:func:`dem.provenance.versions`)."""
    from jackdem.dem.kit.provenance import versions as library_versions
    return library_versions()


#: outputs of one evaluation that a calibration records
CALIBRATION_OUTPUTS = ("c_kPa", "phi_deg", "phi_c0_deg", "r_squared", "e50_MPa", "nu", "es_MPa",
                       "max_inertial_number")


@dataclass(frozen=True)
class LabEvaluator:
    """A picklable evaluation for calibration: ``evaluator(point, seed, particles)`` runs one
    macro evaluation (three biaxial tests and the oedometer, one after another on one
    thread) of ``sample`` with the micro-parameters of ``point`` on a specimen of
    ``particles`` discs generated from ``seed``, and returns the outputs as floats."""

    sample: SoilSample
    settings: LoadingSettings
    sigma3_kPa: tuple[float, ...] = DEFAULT_SIGMA3_KPA

    def __call__(self, point: dict, seed: int, particles: int) -> dict:
        sample = replace(self.sample.with_params(**point), n=int(particles))
        summary = evaluate(sample, self.sigma3_kPa, self.settings, seed=seed,
                           threads=1).summary()
        return {k: float(summary[k]) for k in CALIBRATION_OUTPUTS}

    def describe(self) -> dict:
        return {"protocol": self.settings.protocol, "sample": self.sample.to_dict(),
                "loading": self.settings.describe(), "sigma3_kPa": list(self.sigma3_kPa)}


#: the protocol of a record made before protocols were named (0.01 m/s, safety 0.8)
UNNAMED_PROTOCOL = "lab-1"


def with_protocol(description: dict) -> dict:
    """An evaluator description with its protocol named (a record older than protocol
    ids is ``lab-1``, the only protocol there was)."""
    if not isinstance(description, dict) or "protocol" in description:
        return description
    return {"protocol": UNNAMED_PROTOCOL, **description}
