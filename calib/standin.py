"""An analytic stand-in for a lab evaluation, for testing and benchmarking the optimiser.

Shaped like a disc assembly's response: φ saturates with the contact friction and falls a
little with kratio, Es is proportional to emod and falls with kratio, c grows with the
bond strength; each output carries specimen scatter that shrinks as 1/√N with the
specimen size N, and specimens larger than ``reference_particles`` are biased (weaker
and softer, like the wall layer of a small walled specimen). Half of the noise variance
is drawn from the specimen seed alone (the same seed is the same packing at any point,
as with generated specimens), the other half from the seed and the point together (a
disc assembly's response to other contact parameters is chaotic). With the seed alone,
one set of verification seeds would carry the same fixed luck into every calibration.
Its exact, noise-free response at the verification size is
:meth:`truth`, so a test can judge a calibration's answer without noise.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StandInEvaluator:
    phi_sd_deg: float = 1.6  # per-evaluation scatter at reference_particles
    es_rel_sd: float = 0.05
    c_sd_kPa: float = 2.0
    reference_particles: int = 800
    large_phi_bias_deg: float = -1.5  # response of specimens larger than the reference
    large_es_factor: float = 0.92
    # the size bias in φ changes by this much per unit of kratio about kratio = 3 (a bias
    # that is not the same everywhere, as in disc assemblies)
    large_phi_bias_per_kratio: float = 0.0
    delay_s: float = 0.0  # seconds per evaluation (for kill/resume tests)

    def truth(self, point: dict, particles: int) -> dict:
        big = particles > self.reference_particles
        phi = (12.0 + 24.0 * (1.0 - math.exp(-1.2 * point["fric"]))
               - 1.5 * (point["kratio"] - 1.0)
               + ((self.large_phi_bias_deg + self.large_phi_bias_per_kratio
                   * (point["kratio"] - 3.0)) if big else 0.0))
        es = (point["emod"] / 1e6 * 0.55 / (0.7 + 0.15 * point["kratio"])
              * (self.large_es_factor if big else 1.0))
        c = 40.0 * math.log1p(point.get("cb_tens", 0.0) / 2e4)
        return {"phi_c0_deg": phi, "phi_deg": phi, "es_MPa": es, "c_kPa": c}

    def __call__(self, point: dict, seed: int, particles: int) -> dict:
        if self.delay_s:
            time.sleep(self.delay_s)
        packing = np.random.default_rng(seed).standard_normal(3)
        key = [int(seed)] + [int(round(1e6 * float(np.log1p(abs(v))))) for _, v in
                             sorted(point.items())]
        chaos = np.random.default_rng(key).standard_normal(3)
        z = (packing + chaos) / math.sqrt(2.0)
        scale = math.sqrt(self.reference_particles / particles)
        t = self.truth(point, particles)
        dphi = z[0] * self.phi_sd_deg * scale
        return {"phi_c0_deg": t["phi_c0_deg"] + dphi, "phi_deg": t["phi_deg"] + dphi,
                "es_MPa": t["es_MPa"] * math.exp(z[1] * self.es_rel_sd * scale),
                "c_kPa": t["c_kPa"] + z[2] * self.c_sd_kPa * scale}

    def describe(self) -> dict:
        return {"stand_in": self.__dict__.copy()}
