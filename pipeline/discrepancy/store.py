"""The discrepancy workflow's model runs: the evaluation store (every finished run kept in
a JSON-lines journal, so a rerun reuses them) and the runner that fills it on an
executor."""
from __future__ import annotations

import hashlib
import os
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jackdem.dem.kit.journal import Journal

from .measured import Measured


def effects_key(effects: dict) -> str:
    return hashlib.sha256(json.dumps(effects, sort_keys=True).encode()).hexdigest()[:16]


#: significant digits at which two effect values count as the same run: a probe value
#: computed along another arithmetic path (0.316227766016838 against
#: 0.31622776601683794) differs in its last bits, and a pile run costs minutes
SAME_VALUE_DIGITS = 12


def rounded(value):
    """``value`` (an effects dict, nested) with every float rounded to
    :data:`SAME_VALUE_DIGITS` significant digits."""
    if isinstance(value, dict):
        return {k: rounded(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [rounded(v) for v in value]
    if isinstance(value, float) and np.isfinite(value):
        return float(f"{value:.{SAME_VALUE_DIGITS}g}")
    return value


class EvaluationStore:
    """Model outputs by effect set, kept in a JSON-lines file so nothing finished is lost.
    Keys include the model's description, so a folder reused for another model, layer or
    condition never hands back the wrong runs."""

    def __init__(self, path: Path | None, model_key: dict | None = None):
        self.path = path
        self.model_key = json.dumps(model_key or {}, sort_keys=True, default=str)
        self.items: dict[str, dict] = {}
        # the same records by their rounded effects (a second index, so that the stored
        # keys, and every existing store, stay valid)
        self.near: dict[str, dict] = {}
        self.journal = None
        if path is not None:
            # one recovery rule with the calibration history: a line torn by a kill is
            # trimmed before the next run is appended, so that run is not lost
            self.journal = Journal(path, is_record=lambda rec: isinstance(rec.get("key"), str)
                                   and isinstance(rec.get("y"), dict))
            for rec in self.journal.load():
                self._index(rec)

    def key(self, effects: dict) -> str:
        return effects_key({"model": self.model_key, "effects": effects})

    def near_key(self, effects: dict) -> str:
        return effects_key({"model": self.model_key, "effects": rounded(effects)})

    def _index(self, rec: dict) -> None:
        self.items[rec["key"]] = rec
        # only a record of this model (its key recomputes) joins the rounded index: a
        # folder reused for another model must never hand back that model's runs
        if isinstance(rec.get("effects"), dict) and rec["key"] == self.key(rec["effects"]):
            self.near.setdefault(self.near_key(rec["effects"]), rec)

    def get(self, effects: dict):
        rec = self.items.get(self.key(effects)) or self.near.get(self.near_key(effects))
        return None if rec is None else {k: np.asarray(v, float) for k, v in rec["y"].items()}

    def put(self, effects: dict, outputs: dict, seconds: float, asked_by: str | None = None
            ) -> None:
        """Keep one run's outputs; ``seconds`` is the wall time from its batch's start to
        its end (a pile run's own compute time is in its run.json). ``asked_by`` names the
        search that proposed the run (a fit's proposals are replayed from it, see
        :func:`.workflow.stored_proposals`)."""
        rec = {"key": self.key(effects), "effects": effects, "seconds": seconds,
               "y": {k: np.asarray(v, float).tolist() for k, v in outputs.items()}}
        if asked_by is not None:
            rec["asked_by"] = asked_by
        self._index(rec)
        if self.journal is not None:
            self.journal.append(rec)


def _describe(effects: dict) -> str:
    """One effect set in a line: ``name(param=value, ...)``, or "no effect"."""
    if not effects:
        return "no effect"

    def fmt(v):
        return f"{v:.3g}" if isinstance(v, float) else str(v)

    return ", ".join(f"{name}(" + ", ".join(f"{k}={fmt(v)}" for k, v in
                                           (params or {}).items()) + ")"
                     for name, params in effects.items())


@dataclass
class Runner:
    """Runs a model for many effect sets on an executor, through the store."""

    model: object  # LabModel or PileModel (pipeline.discrepancy_models)
    measured: Measured
    executor: object
    store: EvaluationStore
    log: object = None
    runs: int = 0
    seconds: float = 0.0
    #: effect sets found in the store that this invocation did not run (a rerun's reuse)
    reused: set = field(default_factory=set)
    ran: set = field(default_factory=set)

    def threads_per_task(self, tasks: int) -> int:
        """Numba threads for each of ``tasks`` runs: on a local pool, the cores that the
        tasks leave idle are shared out (one check run alone gets every core); a Dask
        worker's cores are its own business, so there it is one."""
        from concurrent.futures import ProcessPoolExecutor

        from jackdem.calib.executor import SerialExecutor

        if not isinstance(self.executor, (ProcessPoolExecutor, SerialExecutor)):
            return 1
        return max(1, (os.cpu_count() or 1) // max(1, tasks))

    def outputs(self, effect_sets: list[dict], asked_by: str | None = None) -> list[dict]:
        from jackdem.dem.kit.log import progress_bar

        from jackdem.calib.calibrate import completed

        todo = {}
        for eff in effect_sets:
            key = self.store.key(eff)
            if self.store.get(eff) is None:
                todo.setdefault(key, eff)
            elif key not in self.ran:
                self.reused.add(key)
        self.ran.update(todo)
        if todo:
            t0 = time.perf_counter()
            if self.log:  # a pile run takes minutes: say what is being waited for
                self.log(f"  running {len(todo)} model run(s): "
                         + "; ".join(_describe(eff) for eff in todo.values()))
            futures, raw = {}, {}
            threads = self.threads_per_task(len(todo) * len(getattr(self.model, "seeds", [0])))
            for key, eff in todo.items():
                submitted = self.model.submit(self.executor, eff, threads=threads)
                raw[key] = [None] * len(submitted)
                for idx, fut in enumerate(submitted):
                    futures[fut] = (key, idx)
            failed = []
            # a bar where there is a log to show it beside (pile runs take minutes each)
            with progress_bar(total=len(futures), desc="model runs", unit="run", file=sys.stderr,
                      disable=self.log is None, leave=False) as bar:
                for fut in completed(list(futures)):
                    key, idx = futures[fut]
                    bar.update(1)
                    try:
                        raw[key][idx] = fut.result()  # in seed order, whatever ends first
                    except Exception as exc:  # the others go on and are kept
                        failed.append((todo[key], exc))
                        continue
                    if all(r is not None for r in raw[key]):  # stored once all seeds are in
                        self.store.put(todo[key], self.model.on_grid(raw[key], self.measured),
                                       time.perf_counter() - t0, asked_by)
            if failed:
                eff, exc = failed[0]
                raise RuntimeError(
                    f"{len(failed)} of {len(futures)} model run(s) failed; the "
                    f"{len(futures) - len(failed)} others are kept in the evaluation store. "
                    f"First: effects {eff or 'none'}: {type(exc).__name__}: {exc}") from exc
            self.runs += len(todo)
            self.seconds += time.perf_counter() - t0
            if self.log:
                self.log(f"  {len(todo)} model run(s), {time.perf_counter() - t0:.0f} s")
        return [self.store.get(eff) for eff in effect_sets]


# ---- residuals and segments -----------------------------------------------------------
