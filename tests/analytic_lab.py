"""A lab-kind analytic model for the discrepancy tests: one curve ``q`` computed by a
function of (effects, specimen seed), so candidate signatures and specimen scatter are
known shapes. Shared by test_discrepancy, test_specimen_scatter and test_detection."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from jackdem.pipeline.effects import EFFECTS, check_effects


@dataclass
class CurveModel:
    """``curve(effects, seed)`` on specimens ``seeds`` (their mean is compared)."""

    curve: Callable
    seeds: tuple = (0,)
    scatter_seeds: tuple = ()
    keep_seeds: bool = False
    #: True: every candidate gets its check run and detection limits are reported, as
    #: for the DEM lab model
    check_every_candidate: bool = False
    kind: str = "lab"

    def submit(self, executor, effects, threads=1):
        return [executor.submit(self.curve, check_effects(effects, "lab"), s)
                for s in self.seeds]

    def on_grid(self, raws, measured):
        return {"q": np.array(raws) if self.keep_seeds else np.mean(raws, axis=0)}

    def not_applicable(self, name):
        return None

    def relevant_parameters(self, name):
        return list(EFFECTS[name].parameters)

    def label(self, channel, x0, x1):
        return f"q, {x0:.2f}-{x1:.2f}"

    def describe(self):
        return {"model": self.curve.__name__, "seeds": list(self.seeds),
                "per_seed": self.keep_seeds}
