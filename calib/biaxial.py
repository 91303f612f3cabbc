"""Numerical biaxial test (the 2D counterpart of the paper's triaxial test, Sec. 4.1.2).

Protocol: the generated specimen is consolidated isotropically by four servo walls to σ3;
for bonded soils the contact bonds are installed at that state; then both platens move
inward at half the loading rate each while the side walls keep servoing σ3. Axial strain,
volumetric (area) strain, σ1, σ3 and q = σ1 − σ3 are recorded from wall positions and
forces until a strain limit or until q has dropped well past its peak.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from jackdem.dem import Simulation
from jackdem.dem.constants import BOND_GAP_FACTOR
from jackdem.dem.errors import SimulationError
from jackdem.dem.simulation import MAX_SAFETY

from .specimen import (BOTTOM, LEFT, RIGHT, SOIL, TOP, SoilSample, box_size, make_specimen,
                       porosity, wall_stresses)

SERVO_INTEGRAL_GAIN = 0.05  # fraction of the σ3 error added to the side-wall target per call
_INTO = {BOTTOM: (0.0, 1.0), RIGHT: (-1.0, 0.0), TOP: (0.0, -1.0), LEFT: (1.0, 0.0)}

#: axial strain between ParaView snapshots of a biaxial test
SNAPSHOT_STRAIN = 0.01


@dataclass(frozen=True)
class LoadingSettings:
    """How a lab test is driven.

    rate: platen closing speed (m/s); the paper's 0.02 m/s is the default (Sec. 4.1.3).
    strain_rate: axial strain rate (1/s) instead of ``rate``: the platens close at
        strain_rate × the consolidated height, so every specimen size shears at the same
        strain rate (and inertial number); None keeps the speed in m/s.
    strain_rate_unbonded: the axial strain rate of a soil without bonds, where the
        rate study finds a faster rate quasi-static (None: ``strain_rate``).
    rate_reference_kPa: None loads every test at ``rate`` (the paper's protocol). A value
        σ_ref loads a test at σ3 with rate·√(σ3/σ_ref): the inertial number
        I = γ̇·d·√(ρ/p) then starts equal in every test, at the value the σ_ref test has
        at ``rate``, so higher confinements need not crawl at the lowest one's speed.
    density_scale: inertial mass factor for quasi-static speed-up (1: off).
    max_strain: stop the biaxial test at this axial strain.
    post_peak_drop: stop once q has fallen to this fraction of its peak, at least
        ``post_peak_strain`` of axial strain after the peak.
    plateau_strain, plateau_rise: also stop once q has risen by less than
        ``plateau_rise`` × its peak over the last ``plateau_strain`` of axial strain (a
        curve without a peak has then failed at its plateau); None: off (run to the
        peak rule or ``max_strain``). See :class:`StopRule`.
    record_strain: axial-strain interval between recorded rows.
    consolidation_tol: relative σ3 error allowed at the end of consolidation.
    ratio: unbalanced-force ratio that counts as equilibrium.
    timestep_safety: automatic dt as a fraction of sqrt(m/Σk) (see
        :class:`dem.Simulation`); leapfrog is stable below √2.
    """

    rate: float = 0.02
    strain_rate: float | None = None
    strain_rate_unbonded: float | None = None
    rate_reference_kPa: float | None = None
    density_scale: float = 1.0
    max_strain: float = 0.08
    post_peak_drop: float = 0.85
    # 1 % past the peak found the same peak as 2 % in all 36 curves tried (layers ①②③⑤,
    # 3 seeds, 3 σ3); 0.5 % once stopped on a false peak
    post_peak_strain: float = 0.01
    record_strain: float = 1e-3
    consolidation_tol: float = 0.01
    ratio: float = 2e-3
    max_consolidation_steps: int = 200_000
    timestep_safety: float = 0.8
    plateau_strain: float | None = None
    plateau_rise: float = 0.01

    def __post_init__(self):
        checks = [("rate", self.rate, 1e-5, 5.0), ("density_scale", self.density_scale, 1.0, 1e6),
                  ("max_strain", self.max_strain, 1e-3, 0.5),
                  ("post_peak_drop", self.post_peak_drop, 0.0, 1.0),
                  ("post_peak_strain", self.post_peak_strain, 0.0, 0.5),
                  ("record_strain", self.record_strain, 1e-5, 0.05),
                  ("consolidation_tol", self.consolidation_tol, 1e-4, 0.2),
                  ("ratio", self.ratio, 1e-6, 0.5),
                  ("timestep_safety", self.timestep_safety, 0.05, MAX_SAFETY)]
        if self.strain_rate is not None:
            checks.append(("strain_rate", self.strain_rate, 1e-5, 10.0))
        if self.strain_rate_unbonded is not None:
            if self.strain_rate is None:
                raise ValueError("LoadingSettings.strain_rate_unbonded needs strain_rate")
            checks.append(("strain_rate_unbonded", self.strain_rate_unbonded, 1e-5, 10.0))
        if self.plateau_strain is not None:
            checks.append(("plateau_strain", self.plateau_strain, 1e-4, 0.5))
        checks.append(("plateau_rise", self.plateau_rise, 0.0, 1.0))
        if self.rate_reference_kPa is not None:
            checks.append(("rate_reference_kPa", self.rate_reference_kPa, 1.0, 10_000.0))
        for name, value, lo, hi in checks:
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"LoadingSettings.{name} = {value!r} is out of range: "
                                 f"allowed {lo}..{hi}")

    def describe(self) -> dict:
        """The settings as recorded in outputs and compared by the priors; a field added
        later (``strain_rate``) is left out at its default, so a record made before it
        still describes the same protocol."""
        out = dict(self.__dict__)
        for name, default in LATER_SETTINGS.items():
            if out[name] == default:
                del out[name]
        return out

    def faster(self, factor: float) -> "LoadingSettings":
        """These settings loading ``factor`` times faster: the platen speed, or the strain
        rates where the protocol gives them."""
        scaled = {"rate": self.rate * factor}
        for name in ("strain_rate", "strain_rate_unbonded"):
            if getattr(self, name) is not None:
                scaled[name] = getattr(self, name) * factor
        return replace(self, **scaled)

    def stop_rule(self) -> "StopRule":
        return StopRule(past_peak_strain=self.post_peak_strain, drop=self.post_peak_drop,
                        plateau_strain=self.plateau_strain, plateau_rise=self.plateau_rise,
                        max_strain=self.max_strain)

    @property
    def protocol(self) -> str:
        """The name of the lab protocol these settings are (:data:`PROTOCOLS`), or
        ``custom``."""
        return next((name for name, p in PROTOCOLS.items() if p == self), "custom")

    def apply_to(self, sim: Simulation, threads: int | None) -> None:
        """Give a specimen this loading's threads, density scale and timestep safety."""
        sim.threads = threads
        sim.density_scale = float(self.density_scale)
        sim.safety = float(self.timestep_safety)

    def platen_speed(self, sigma3_kPa: float, height_m: float = 1.0,
                     bonded: bool = True) -> float:
        """Closing speed (m/s) of the biaxial test at confining stress ``sigma3_kPa`` on a
        specimen ``height_m`` high (used only with ``strain_rate``) of a soil with or
        without bonds."""
        rate = self.strain_rate
        if not bonded and self.strain_rate_unbonded is not None:
            rate = self.strain_rate_unbonded
        base = self.rate if rate is None else rate * height_m
        if self.rate_reference_kPa is None:
            return base
        return base * math.sqrt(sigma3_kPa / self.rate_reference_kPa)


# Loading protocols measured against the slowest rate, 0.005 m/s, on the same specimens
# (docs/studies/lab-tests.md "Loading rate"; benchmarks/rate_independence.py). LAB_1:
# constant 0.01 m/s (I ≤ 5.5·10⁻⁵ on 800 discs); no paired difference is significant on
# any layer (filling sand, 16 seeds: Δc = −0.2 ± 0.8 kPa, Δφ = +0.4 ± 0.3°): the
# calibration's protocol until issue 44.
# The paper's 0.02 m/s makes filling sand 3.8 kPa more cohesive. SIGMA3_SCALED: the same
# speed at 50 kPa, √σ3-scaled above (a quarter less work), but medium sand comes out
# 1.3 ± 0.5° stronger, so it is only an option.
LAB_1 = LoadingSettings(rate=0.01)
#: servo gain α of the lab walls, in consolidation and in shearing
SERVO_GAIN = 0.3
SIGMA3_SCALED = LoadingSettings(rate=0.01, rate_reference_kPa=50.0)

#: lab-2 (issue 44; docs/studies/calibration-protocol.md): one strain rate at every
#: specimen size: for bonded soils lab-1's on the 1600-disc verification specimen (0.01 m/s
#: over 1.571 m; lab-1's 800-disc rate, 0.009 /s, made filling sand 1.1 ± 0.5 kPa more
#: cohesive there, lab-2r), for soils without bonds 0.009 /s (equivalent to lab-1 on
#: 12 paired seeds); dt at 1.2 × sqrt(m/Σk) instead of 0.8
LAB_2 = LoadingSettings(rate=0.01, strain_rate=0.006365, strain_rate_unbonded=0.009,
                        timestep_safety=1.2)
#: candidates measured and not adopted
LAB_2A = LoadingSettings(rate=0.01, strain_rate=0.009, strain_rate_unbonded=0.018,
                         timestep_safety=1.2)
#: named lab protocols; a calibrated file and its history record the protocol's id
PROTOCOLS = {"lab-1": LAB_1, "lab-2": LAB_2}
#: candidates measured and not adopted (benchmarks/protocol_equivalence.py --new NAME):
#: lab-2a (sands at twice the rate), lab-2b (every soil at 0.009 /s), and lab-2b's two
#: changes one at a time (lab-2r: the strain rate, lab-2s: the time step)
REJECTED_PROTOCOLS = {"lab-2a": LAB_2A,
                      "lab-2b": LoadingSettings(rate=0.01, strain_rate=0.009,
                                                timestep_safety=1.2),
                      "lab-2r": LoadingSettings(rate=0.01, strain_rate=0.009),
                      "lab-2s": LoadingSettings(rate=0.01, timestep_safety=1.2)}
#: the protocol calibration, verification and the lab's default use
CALIBRATION_PROTOCOL = "lab-2"
#: the calibration protocol's settings (calibration, verification, the lab's default, the
#: discrepancy workflow's lab model)
QUASI_STATIC = PROTOCOLS[CALIBRATION_PROTOCOL]
#: the paper's platen speed (Sec. 4.1.3)
PAPER_RATE_M_S = 0.02


#: settings added after records were first written: left out of a record at their default
LATER_SETTINGS = {"strain_rate": None, "strain_rate_unbonded": None, "plateau_strain": None,
                  "plateau_rise": 0.01}


@dataclass(frozen=True)
class StopRule:
    """When a biaxial test has failed, judged on its recorded rows (axial strain, q).

    It stops (1) once q lies below ``drop`` × its peak at least ``past_peak_strain``
    after the peak; (2) with ``plateau_strain``, once q has gained less than
    ``plateau_rise`` × its peak over the last ``plateau_strain`` of strain (the peak has
    stood, or a curve without a peak has levelled off); (3) at ``max_strain``. The
    failure q is the largest q recorded: the peak, or for a curve that never levels off,
    q at ``max_strain``.
    """

    past_peak_strain: float = 0.01
    drop: float = 0.85
    plateau_strain: float | None = None
    plateau_rise: float = 0.01
    max_strain: float = 0.08

    def done(self, ea, q) -> bool:
        """Whether the test whose rows so far are ``ea``, ``q`` (ascending strain) stops."""
        k = len(ea) - 1
        if k < 0:
            return False
        if ea[k] >= self.max_strain:
            return True
        p = int(np.argmax(q))
        if ea[k] > ea[p] + self.past_peak_strain and q[k] < self.drop * q[p]:
            return True
        if self.plateau_strain is not None and ea[k] >= self.plateau_strain + ea[0]:
            j = int(np.searchsorted(ea, ea[k] - self.plateau_strain, side="right")) - 1
            if j >= 0 and q[p] > 0 and max(q[j:]) - q[j] < self.plateau_rise * q[p]:
                return True
        return False

    def replay(self, ea, q) -> tuple[int, float]:
        """(row where the rule stops, failure q) on a full recorded curve."""
        ea, q = np.asarray(ea, float), np.asarray(q, float)
        for k in range(len(ea)):
            if self.done(ea[:k + 1], q[:k + 1]):
                return k, float(q[:k + 1].max())
        return len(ea) - 1, float(q.max())


def protocol_of_record(doc: dict) -> str | None:
    """The lab protocol a parameter file or calibrated file was judged with (its
    ``protocol``, else the name of its ``loading``), None when it records neither."""
    if isinstance(doc.get("protocol"), str):
        return doc["protocol"]
    loading = doc.get("loading")
    if isinstance(loading, dict):
        try:
            return LoadingSettings(**loading).protocol
        except (TypeError, ValueError):
            return "custom"
    return None


@dataclass
class BiaxialResult:
    """One biaxial test: the curve (kPa, strains compression positive) and its summary."""

    sigma3_kPa: float
    curve: pd.DataFrame
    q_peak_kPa: float
    strain_at_peak: float
    porosity_consolidated: float
    bonds: int
    broken_bonds: int
    max_inertial_number: float
    sigma3_max_error: float
    seconds: float
    steps: int
    info: dict = field(default_factory=dict)

    @property
    def sigma1_peak_kPa(self) -> float:
        return self.sigma3_kPa + self.q_peak_kPa


def _servo_all(sim: Simulation, sigma: float, walls=(BOTTOM, RIGHT, TOP, LEFT),
               vmax: float = 0.5) -> None:
    width, height = box_size(sim)
    for g in walls:
        span = width if g in (BOTTOM, TOP) else height
        sim.set_servo(g, target_force=sigma * span, direction=_INTO[g], alpha=SERVO_GAIN,
                      vmax=vmax)


def consolidate(sim: Simulation, sigma3: float, settings: LoadingSettings,
                walls=(BOTTOM, RIGHT, TOP, LEFT)) -> int:
    """Servo ``walls`` to the stress ``sigma3`` (Pa) until each is within the tolerance and
    the specimen is in equilibrium. Returns the steps used."""
    tol = settings.consolidation_tol
    start = sim.step
    sim.rebuild()
    # servo speed cap: fast enough to consolidate in a few thousand steps, slow enough not
    # to ram the packing (a hundredth of a radius per step)
    vmax = 0.01 * float(sim.particles.radius.min()) / sim.dt if sim.dt else 0.5

    def converged(s: Simulation) -> bool:
        _servo_all(s, sigma3, walls, vmax)  # spans change as walls move
        axial, lateral = wall_stresses(s)
        errors = []
        if TOP in walls:
            errors.append(abs(axial - sigma3))
        if RIGHT in walls:
            errors.append(abs(lateral - sigma3))
        return max(errors) < tol * sigma3 and s.unbalanced_force_ratio() < settings.ratio

    _servo_all(sim, sigma3, walls, vmax)
    sim.cycle(settings.max_consolidation_steps, callback=converged, every=100)
    if not converged(sim):
        axial, lateral = wall_stresses(sim)
        raise SimulationError(
            f"consolidation to {sigma3 / 1e3:.1f} kPa did not converge in "
            f"{settings.max_consolidation_steps} steps (axial {axial / 1e3:.2f} kPa, lateral "
            f"{lateral / 1e3:.2f} kPa, unbalanced ratio {sim.unbalanced_force_ratio():.2e})")
    return sim.step - start


def inertial_number(strain_rate: float, diameter: float, density: float,
                    pressure: float) -> float:
    """I = γ̇·d·√(ρ/p) (GDR MiDi 2004); < 10⁻³ is quasi-static."""
    if pressure <= 0:
        return math.inf
    return strain_rate * diameter * math.sqrt(density / pressure)


def run_biaxial(sample: SoilSample, sigma3_kPa: float, settings: LoadingSettings | None = None,
                seed: int = 0, specimen: Simulation | None = None, threads: int | None = 1,
                progress=None, snapshots=None) -> BiaxialResult:
    """Run one biaxial test at confining stress ``sigma3_kPa``.

    ``specimen`` is a generated, unconsolidated specimen (from
    :func:`calib.specimen.make_specimen`); it is generated from ``sample`` and ``seed``
    when not given. The specimen object is modified in place. ``snapshots``: a
    :class:`dem.vtk.SnapshotSeries` that records the consolidated specimen, every
    :data:`SNAPSHOT_STRAIN` of axial strain and the last state (ParaView output).
    """
    settings = settings or LoadingSettings()
    if not (math.isfinite(sigma3_kPa) and 1.0 <= sigma3_kPa <= 10_000.0):
        raise ValueError(f"sigma3 = {sigma3_kPa!r} kPa is out of range: allowed 1..10000")
    t0 = time.perf_counter()
    sim = specimen if specimen is not None else make_specimen(sample, seed, threads=threads)
    settings.apply_to(sim, threads)
    sim.rebuild()  # sets the automatic timestep for the scaled mass
    sigma3 = sigma3_kPa * 1e3
    consolidate(sim, sigma3, settings)
    n_consolidated = porosity(sim)
    bonds = sim.install_bonds(gap=BOND_GAP_FACTOR * sample.rmin, materials=[SOIL]) if sample.bonded else 0
    lost_before = sim.lost_bonds

    width0, height0 = box_size(sim)
    speed = settings.platen_speed(sigma3_kPa, height0, sample.bonded)
    for g in (RIGHT, LEFT):
        sim.set_servo(g, target_force=sigma3 * height0, direction=_INTO[g], alpha=SERVO_GAIN,
                      vmax=speed * 5)
    half = 0.5 * speed
    steps_start = sim.step

    rows, curve_ea, curve_q = [], [], []
    stop = settings.stop_rule()
    state = {"peak": 0.0, "peak_strain": 0.0, "imax": 0.0, "err": 0.0, "sum": np.zeros(3),
             "bias": 0.0, "peak_step": sim.step}
    rho = sample.material.density * settings.density_scale
    diameter = sample.mean_diameter
    # steps between recorded rows: record_strain of axial strain at the closing rate
    every = max(1, int(round(settings.record_strain * height0 / speed / sim.dt)))
    servo_every = max(1, min(every, 20))
    # the platens speed up over the first recording interval: a sudden start sends a
    # stress wave through the (possibly density-scaled) specimen
    ramp = max(every, 1)

    def record(s: Simulation) -> bool:
        width, height = box_size(s)
        v = half * min(1.0, (s.step - steps_start) / ramp)
        s.set_group_velocity(TOP, 0.0, -v)
        s.set_group_velocity(BOTTOM, 0.0, v)
        axial, lateral = wall_stresses(s)
        # the proportional servo lags a dilating specimen by v·Σk·dt/α; an outer integral
        # term on the target removes that steady error (more so with density scaling)
        state["bias"] += SERVO_INTEGRAL_GAIN * (sigma3 - lateral) * height
        for g in (RIGHT, LEFT):
            s.servo.target[g] = sigma3 * height + state["bias"]
        # stresses are averaged over the recording interval: single-step wall forces of a
        # small specimen fluctuate by a few per cent
        state["sum"] += (axial, lateral, 1.0)
        if s.step < state["next"]:
            return False
        state["next"] += every
        axial, lateral = state["sum"][:2] / state["sum"][2]
        state["sum"][:] = 0.0
        ea = (height0 - height) / height0
        ev = 1.0 - (width * height) / (width0 * height0)
        q = axial - lateral
        rows.append((ea, ev, axial / 1e3, lateral / 1e3, q / 1e3))
        curve_ea.append(ea)
        curve_q.append(q)
        state["err"] = max(state["err"], abs(lateral - sigma3) / sigma3) if ea > 2e-3 else 0.0
        strain_rate = speed / height
        state["imax"] = max(state["imax"], inertial_number(strain_rate, diameter, rho,
                                                           0.5 * (axial + lateral)))
        if q > state["peak"]:
            state["peak"], state["peak_strain"], state["peak_step"] = q, ea, s.step
        return stop.done(curve_ea, curve_q)

    state["next"] = steps_start
    max_steps = int(1.5 * settings.max_strain * height0 / speed / sim.dt) + every
    callback = record
    if snapshots is not None:
        snapshots.record(sim, 0.0)
        state["next_snapshot"] = SNAPSHOT_STRAIN

        def callback(s: Simulation) -> bool:
            done = record(s)
            ea = (height0 - box_size(s)[1]) / height0
            if done or ea >= state["next_snapshot"]:
                snapshots.record(s, ea)
                state["next_snapshot"] = (math.floor(ea / SNAPSHOT_STRAIN) + 1) * SNAPSHOT_STRAIN
            return done
    sim.cycle(max_steps, callback=callback, every=servo_every, progress=progress)
    curve = pd.DataFrame(rows, columns=["axial_strain", "volumetric_strain", "sigma1_kPa",
                                        "sigma3_kPa", "q_kPa"])
    if len(curve) < 3:
        raise SimulationError(f"biaxial test at {sigma3_kPa} kPa recorded only {len(curve)} "
                              "rows; the strain interval is too coarse")
    ipeak = int(curve["q_kPa"].idxmax())
    return BiaxialResult(
        sigma3_kPa=float(sigma3_kPa), curve=curve, q_peak_kPa=float(curve["q_kPa"].iloc[ipeak]),
        strain_at_peak=float(curve["axial_strain"].iloc[ipeak]),
        porosity_consolidated=n_consolidated, bonds=bonds,
        broken_bonds=int(bonds - sim.bond_count) if sample.bonded else 0,
        max_inertial_number=state["imax"], sigma3_max_error=state["err"],
        seconds=time.perf_counter() - t0, steps=sim.step - steps_start,
        info={"dt_s": sim.dt, "density_scale": settings.density_scale,
              "rate_m_s": speed, "height0_m": height0, "width0_m": width0,
              "steps_to_peak": state["peak_step"] - steps_start,
              "lost_bonds_on_rebuild": sim.lost_bonds - lost_before})
