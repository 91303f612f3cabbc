"""The calibration loop of one soil: ask a batch, evaluate it, tell the history, repeat.

The history (JSON lines, one record a line, flushed and fsynced as each is written) *is*
the state. Records:

- ``header``: the configuration; a resumed run must have the same one.
- ``plan``: a batch about to run (phase, evaluation indices, points, seeds, sizes),
  written before it is submitted, so a resumed run re-submits exactly the unfinished
  members of it and reaches the same answer as an uninterrupted one.
- ``evaluation``: one finished lab evaluation (outputs, seconds, or the error).
- ``estimate``: what the surrogates said after a batch (the convergence plot reads these).

Phases: ``initial`` (space-filling design on search-size specimens), ``search``
(composite-EI batches), ``bias`` (a few verification-size specimens at the incumbent,
which teach the surrogates the size bias: an additive offset per output between the
search size and the verification size), ``verify`` (seeds never used in the search, at
the verification size). A failed verification's evaluations become bias data and the
search goes on with fresh verification seeds.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from jackdem.dem.journal import Journal

from .fit import (SearchSpace, Target, estimate, fit_outputs, initial_design, next_batch)

#: specimen seeds of the search are SEARCH_SEED_BASE + evaluation index; verification seeds
#: are the user's (default 101-104), so the two never meet
SEARCH_SEED_BASE = 10_000
MAX_VERIFICATIONS = 3
MIN_SEARCH_BATCHES = 2


class CalibrationError(ValueError):
    """A calibration cannot start or continue (bad config, mismatched history)."""


@dataclass(frozen=True)
class CalibrationConfig:
    """One soil's calibration.

    budget: most lab evaluations in the search (initial + search + bias phases).
    initial: size of the initial design (default max(2·d + 2 + replicates, batch), a multiple
        of batch); replicates: extra specimens at the design point nearest the centre.
    batch: evaluations asked at once (the number of workers).
    search_particles / verify_particles: specimen sizes of the search and of the
        verification; when they differ, ``bias_batch`` verification-size specimens at the
        incumbent measure the size bias before verification.
    verify_seeds: specimen seeds of the verification (never used in the search).
    seed: the optimiser's seed (design scrambling, candidate sets, GP restarts).
    """

    name: str
    space: SearchSpace
    targets: tuple[Target, ...]
    budget: int = 48
    initial: int | None = None
    batch: int = 4
    search_particles: int = 800
    verify_particles: int = 800
    bias_batch: int = 4
    verify_seeds: tuple[int, ...] = (101, 102, 103, 104)
    seed: int = 0
    replicates: int = 3
    reported: tuple[str, ...] = ("c_kPa", "phi_deg", "phi_c0_deg", "es_MPa", "e50_MPa", "nu")
    evaluator: dict = field(default_factory=dict)  # what the evaluator is (recorded only)

    def __post_init__(self):
        if not self.targets:
            raise CalibrationError("a calibration needs at least one target")
        if isinstance(self.batch, bool) or not isinstance(self.batch, int) or self.batch < 1:
            raise CalibrationError(f"batch = {self.batch!r} must be a whole number >= 1")
        if not isinstance(self.budget, int) or self.budget < 1:
            raise CalibrationError(f"budget = {self.budget!r} must be a whole number >= 1")
        if self.n_initial > self.budget:
            raise CalibrationError(f"budget = {self.budget} is below the initial design of "
                                   f"{self.n_initial} evaluations (2·{self.space.ndim} + 2 + "
                                   f"{self.replicates} replicates, rounded up to the batch of "
                                   f"{self.batch}); raise --budget")
        if len(self.verify_seeds) < 2 or len(set(self.verify_seeds)) != len(self.verify_seeds):
            raise CalibrationError(f"verify_seeds = {list(self.verify_seeds)} must be at least 2 "
                                   "distinct seeds")
        # a repeated verification adds 1000 to each seed; all must stay below the search's
        top = SEARCH_SEED_BASE - 1000 * (MAX_VERIFICATIONS - 1)
        if any(s < 0 or s >= top for s in self.verify_seeds):
            raise CalibrationError(f"verify_seeds = {list(self.verify_seeds)}: allowed 0.."
                                   f"{top - 1} (seeds from {SEARCH_SEED_BASE} are the "
                                   "search's own; a repeated verification adds 1000)")
        for name in ("search_particles", "verify_particles", "bias_batch"):
            if int(getattr(self, name)) < 1:
                raise CalibrationError(f"{name} = {getattr(self, name)!r} must be >= 1")

    @property
    def n_initial(self) -> int:
        n = self.initial if self.initial is not None else max(
            2 * self.space.ndim + 2 + self.replicates, self.batch)
        return int(math.ceil(n / self.batch) * self.batch)

    @property
    def multi_fidelity(self) -> bool:
        return self.search_particles != self.verify_particles

    def to_dict(self) -> dict:
        return {"name": self.name, "space": self.space.to_dict(),
                "targets": [t.to_dict() for t in self.targets], "budget": self.budget,
                "initial": self.n_initial, "batch": self.batch,
                "search_particles": self.search_particles,
                "verify_particles": self.verify_particles, "bias_batch": self.bias_batch,
                "verify_seeds": list(self.verify_seeds), "seed": self.seed,
                "replicates": self.replicates,
                "reported": list(self.reported), "evaluator": self.evaluator}


def run_evaluation(evaluator, index: int, point: dict, seed: int, particles: int) -> dict:
    """One lab evaluation as a picklable task: never raises for a simulation that fails
    (the error is recorded and that evaluation is left out of the surrogates)."""
    t0 = time.perf_counter()
    try:
        outputs = evaluator(point, seed, particles)
        error = None
    except (ValueError, ArithmeticError, RuntimeError) as exc:  # SimulationError included
        outputs, error = {}, f"{type(exc).__name__}: {exc}"
    return {"index": index, "outputs": {k: (None if v is None or not math.isfinite(v)
                                            else float(v)) for k, v in outputs.items()},
            "error": error, "seconds": time.perf_counter() - t0}


class History(Journal):
    """The calibration's JSON-lines journal (:class:`dem.journal.Journal`: every record on
    disk before ``append`` returns; a torn tail trimmed, bad lines kept aside). A record
    is an object with a ``type``."""

    def __init__(self, path):
        super().__init__(path, is_record=lambda rec: isinstance(rec.get("type"), str))


def completed(futures):
    """Futures as they finish, for concurrent.futures and Dask futures alike."""
    try:
        from distributed import Future as DaskFuture
        if futures and isinstance(futures[0], DaskFuture):
            from distributed import as_completed
            return as_completed(futures)
    except ImportError:
        pass
    from concurrent.futures import as_completed
    return as_completed(futures)


@dataclass
class CalibrationResult:
    """The answer and how it was reached."""

    point: dict
    estimate: dict  # posterior per target: mean, sd, probability within tolerance
    verified: dict  # per reported output: target, mean, se, error, tolerance, ok
    ok: bool
    evaluations: int
    verification_evaluations: int
    stopped: str
    bias: dict
    wall_s: float
    seeds: dict
    history: list[dict] = field(repr=False, default_factory=list)


class Calibration:
    """One soil's calibration loop; ``run()`` starts or resumes it from the history."""

    def __init__(self, config: CalibrationConfig, evaluator, history_path, executor,
                 progress=None):
        self.config = config
        self.evaluator = evaluator
        self.history = History(history_path)
        self.executor = executor
        self.progress = progress  # tqdm-like (update, set_postfix) or None
        self.wall_s_before = 0.0
        self.offset_se = None

    # ---- set up -------------------------------------------------------------------------
    def _start(self, resume: bool) -> None:
        header = {"type": "header", "config": self.config.to_dict()}
        if resume and self.history.path.is_file():
            records = self.history.load()  # a torn last line is trimmed at the next append
            if not records or records[0].get("type") != "header":
                raise CalibrationError(f"{self.history.path}: not a calibration history")
            old = records[0]["config"]
            if old != header["config"]:
                diff = sorted(k for k in set(old) | set(header["config"])
                              if old.get(k) != header["config"].get(k))
                raise CalibrationError(f"{self.history.path} was made with other settings "
                                       f"({', '.join(diff)} differ); resume with the same "
                                       "options or use another --out")
            self.wall_s_before = sum(r.get("wall_s", 0.0) for r in self.history.of_type("session"))
        elif self.history.path.exists() and not resume:
            raise CalibrationError(f"{self.history.path} exists: pass --resume to continue "
                                   "it, or choose another --out")
        else:
            self.history.append(header)

    # ---- bookkeeping ------------------------------------------------------------------
    def _evaluations(self) -> dict[int, dict]:
        return {r["index"]: r for r in self.history.of_type("evaluation")}

    def _planned(self) -> dict[int, dict]:
        out = {}
        for plan in self.history.of_type("plan"):
            for item in plan["evaluations"]:
                out[item["index"]] = {**item, "phase": plan["phase"], "batch": plan["batch"]}
        return out

    def _search_count(self) -> int:
        return sum(1 for p in self._planned().values() if p["phase"] != "verify")

    def _plan(self, phase: str, points: list[dict], seeds: list[int], particles: int) -> dict:
        planned = self._planned()
        start = max(planned) + 1 if planned else 0
        batch = len(self.history.of_type("plan"))
        plan = {"type": "plan", "batch": batch, "phase": phase, "evaluations": [
            {"index": start + i, "point": p, "seed": int(s), "particles": int(particles)}
            for i, (p, s) in enumerate(zip(points, seeds))]}
        self.history.append(plan)
        return plan

    def _execute_pending(self) -> None:
        done = self._evaluations()
        pending = [p for i, p in sorted(self._planned().items()) if i not in done]
        if not pending:
            return
        futures = [self.executor.submit(run_evaluation, self.evaluator, p["index"], p["point"],
                                        p["seed"], p["particles"]) for p in pending]
        by_index = {p["index"]: p for p in pending}
        for future in completed(futures):
            result = future.result()
            item = by_index[result["index"]]
            self.history.append({"type": "evaluation", **item, **result})
            self._tick(item)

    def _tick(self, item: dict) -> None:
        if self.progress is not None and item["phase"] != "verify":
            self.progress.update(1)

    # ---- data for the surrogates ------------------------------------------------------------
    def _failed_verifications(self) -> set[int]:
        return {r["batch"] for r in self.history.of_type("verdict") if not r["ok"]}

    def _data(self, particles: int, phases) -> tuple[np.ndarray, dict, list[dict]]:
        failed = self._failed_verifications()
        rows = [e for _, e in sorted(self._evaluations().items())
                if e["particles"] == particles and (
                    e["phase"] in phases
                    or ("verify_failed" in phases and e["phase"] == "verify"
                        and e["batch"] in failed))]
        u = np.array([self.config.space.to_unit(e["point"]) for e in rows]).reshape(
            len(rows), self.config.space.ndim)
        outputs = {t.output: np.array([np.nan if e["outputs"].get(t.output) is None
                                       else e["outputs"][t.output] for e in rows])
                   for t in self.config.targets}
        return u, outputs, rows

    def _large_rows(self) -> list[dict]:
        """Verification-size evaluations that teach the size bias: the bias phase, and the
        evaluations of verifications that failed."""
        failed = self._failed_verifications()
        return [e for _, e in sorted(self._evaluations().items())
                if e["particles"] == self.config.verify_particles
                and (e["phase"] == "bias" or (e["phase"] == "verify" and e["batch"] in failed))]

    def _model(self, fit_seed: int):
        cfg = self.config
        phases = ("initial", "search") if cfg.multi_fidelity else (
            "initial", "search", "verify_failed")
        u, outputs, _ = self._data(cfg.search_particles, phases)
        model = fit_outputs(cfg.targets, u, outputs, seed=fit_seed)
        if cfg.multi_fidelity:
            large = self._large_rows()
            if large:
                # the offsets' own uncertainty is recorded but left out of the stop rule:
                # the verification at that size is what judges it
                model.offsets, self.offset_se = self._size_offsets(model, large)
        return model, u, outputs

    def _size_offsets(self, model, large: list[dict]):
        """Offset per target between the verification and the search size: the mean of
        (large observation − small-size posterior mean at its point), with its standard
        error (scatter of the residuals, or the small size's scatter scaled by √size when
        there are too few to estimate one, plus the posterior's own uncertainty)."""
        cfg = self.config
        u = np.array([cfg.space.to_unit(e["point"]) for e in large])
        mu, sd = model.predict(u)
        offsets, ses = [], []
        for k, t in enumerate(cfg.targets):
            y = t.transform([np.nan if e["outputs"].get(t.output) is None else
                             e["outputs"][t.output] for e in large])
            ok = np.isfinite(y)
            if not ok.any():
                offsets.append(0.0)
                ses.append(model.noise_sd[k])
                continue
            r = y[ok] - mu[ok, k]
            scatter = model.noise_sd[k] * math.sqrt(cfg.search_particles / cfg.verify_particles)
            if r.size >= 3:
                scatter = max(scatter, float(np.std(r, ddof=1)))
            offsets.append(float(r.mean()))
            ses.append(math.sqrt(scatter**2 / r.size + float(np.mean(sd[ok, k] ** 2))))
        return np.array(offsets), np.array(ses)

    # ---- the loop ---------------------------------------------------------------------
    def _next_action(self, batch_no: int):
        """('plan', phase, points, seeds, particles) or ('verify', estimate, why)."""
        cfg = self.config
        planned = self._planned()
        n_search = self._search_count()
        if n_search < cfg.n_initial:
            u0 = initial_design(cfg.space, cfg.n_initial, cfg.seed,
                                cfg.replicates)[n_search:]
            points = [cfg.space.from_unit(x) for x in u0]
            start = max(planned) + 1 if planned else 0
            return ("plan", "initial", points, [SEARCH_SEED_BASE + start + i
                                                for i in range(len(points))],
                    cfg.search_particles)
        # the same GP restarts every batch: hyperparameters then move with the data only
        model, u, outputs = self._model(cfg.seed)
        choice = next_batch(model, u, outputs, cfg.batch, seed=cfg.seed * 1000 + batch_no)
        est = estimate(model, choice["incumbent"])
        self._record_estimate(est, model, n_search)
        left = cfg.budget - n_search
        start = max(planned) + 1
        # a multi-fidelity search keeps the bias batch in reserve until it has one
        reserve = cfg.bias_batch if cfg.multi_fidelity and not self._large_rows() else 0
        # a few batches past the design before the posterior may stop the search: a GP
        # on a handful of noisy points is too sure of itself
        settled = n_search >= cfg.n_initial + MIN_SEARCH_BATCHES * cfg.batch
        # the size bias is measured as soon as the search has settled, not after it has
        # converged on the unshifted target (effort spent there is spent on the wrong
        # answer); the search then goes on towards the shifted target
        early_bias = cfg.multi_fidelity and settled and self._needs_bias()
        # after a failed verification, one search batch (towards the corrected target)
        # before the next one
        verdicts = self.history.of_type("verdict")
        if verdicts and n_search <= verdicts[-1].get("after", -1):
            settled = False
        if (est.confident and settled) or left <= reserve or early_bias:
            if cfg.multi_fidelity and left > 0 and self._needs_bias():
                n = min(cfg.bias_batch, left)
                point = cfg.space.from_unit(est.u)
                return ("plan", "bias", [point] * n,
                        [SEARCH_SEED_BASE + start + i for i in range(n)], cfg.verify_particles)
            return ("verify", est, "confident" if est.confident and settled else "budget")
        n = min(cfg.batch, left)
        points = [cfg.space.from_unit(x) for x in choice["points"][:n]]
        return ("plan", "search", points, [SEARCH_SEED_BASE + start + i for i in range(n)],
                cfg.search_particles)

    def _needs_bias(self) -> bool:
        """The size bias is measured once, at the incumbent when the search has settled;
        after that only failed verifications add to it (their specimens are the
        verification size)."""
        return not self._large_rows()

    def _record_estimate(self, est, model, n_search: int) -> None:
        if any(r.get("after") == n_search for r in self.history.of_type("estimate")):
            return
        self.history.append({
            "type": "estimate", "after": n_search, "point": self.config.space.from_unit(est.u),
            "mean": est.mean, "sd": est.sd, "probability": est.probability,
            "misfit": est.misfit, "offsets": dict(zip([t.output for t in model.targets],
                                                      model.offsets.tolist())),
            "offset_se": dict(zip([t.output for t in model.targets],
                                  (self.offset_se if self.offset_se is not None
                                   else np.zeros(len(model.targets))).tolist())),
            "noise_sd": dict(zip([t.output for t in model.targets], model.noise_sd.tolist()))})

    def verification_seeds(self, attempt: int) -> list[int]:
        return [s + 1000 * attempt for s in self.config.verify_seeds]

    def _verify(self, point: dict) -> dict:
        cfg = self.config
        attempt = len(self.history.of_type("verdict"))
        plan = self._plan("verify", [point] * len(cfg.verify_seeds),
                          self.verification_seeds(attempt), cfg.verify_particles)
        self._execute_pending()
        return self._verdict(plan)

    def _verdict(self, plan: dict) -> dict:
        done = self._evaluations()
        rows = [done[e["index"]] for e in plan["evaluations"]]
        verified = summarise(rows, self.config.targets, self.config.reported)
        ok = all(verified[t.output]["ok"] for t in self.config.targets)
        record = {"type": "verdict", "batch": plan["batch"], "ok": ok, "verified": verified,
                  "point": plan["evaluations"][0]["point"], "after": self._search_count()}
        self.history.append(record)
        return record

    def run(self, resume: bool = False) -> CalibrationResult:
        t0 = time.perf_counter()
        self._start(resume)
        if self.progress is not None:  # a resumed run starts its bar at what is done
            self.progress.update(sum(1 for e in self._evaluations().values()
                                     if e["phase"] != "verify"))
        self._execute_pending()
        # an unfinished verification's verdict is given now
        verdicts = {r["batch"] for r in self.history.of_type("verdict")}
        for plan in self.history.of_type("plan"):
            if plan["phase"] == "verify" and plan["batch"] not in verdicts:
                self._verdict(plan)
        stopped = "budget"
        while True:
            last = self.history.of_type("verdict")
            if last and last[-1]["ok"]:
                stopped = "verified"
                break
            if len(last) >= MAX_VERIFICATIONS:
                stopped = "verification failed"
                break
            action = self._next_action(len(self.history.of_type("plan")))
            if action[0] == "plan":
                _, phase, points, seeds, particles = action
                self._plan(phase, points, seeds, particles)
                self._execute_pending()
                self._show()
                continue
            _, est, why = action
            verdict = self._verify(self.config.space.from_unit(est.u))
            stopped = f"{why}, verified" if verdict["ok"] else f"{why}, verification failed"
            if not verdict["ok"] and self._search_count() >= self.config.budget:
                break
        wall = time.perf_counter() - t0
        self.history.append({"type": "session", "wall_s": wall})
        return self._result(stopped, self.wall_s_before + wall)

    def _show(self) -> None:
        if self.progress is None:
            return
        est = self.history.of_type("estimate")
        if est:
            e = est[-1]
            self.progress.set_postfix({"misfit": f"{e['misfit']:.2f}", **{
                k: f"{v:.3g}" for k, v in e["mean"].items()}})

    def _result(self, stopped: str, wall: float) -> CalibrationResult:
        verdicts = self.history.of_type("verdict")
        last = verdicts[-1] if verdicts else None
        estimates = self.history.of_type("estimate")
        evals = self._evaluations()
        planned = self._planned()
        search_seeds = sorted(p["seed"] for p in planned.values() if p["phase"] != "verify")
        verify_seeds = sorted(p["seed"] for p in planned.values() if p["phase"] == "verify")
        return CalibrationResult(
            point=last["point"] if last else (estimates[-1]["point"] if estimates else {}),
            estimate=estimates[-1] if estimates else {},
            verified=last["verified"] if last else {}, ok=bool(last and last["ok"]),
            evaluations=self._search_count(),
            verification_evaluations=sum(1 for e in evals.values() if e["phase"] == "verify"),
            stopped=stopped,
            bias={"offsets": estimates[-1]["offsets"], "offset_se": estimates[-1]["offset_se"]}
            if estimates else {},
            wall_s=wall,
            seeds={"search": search_seeds, "verification": verify_seeds,
                   "optimiser": self.config.seed},
            history=self.history.records)


def summarise(rows: list[dict], targets, reported) -> dict:
    """Mean ± standard error per output over evaluations, with the verdict per target."""
    by_target = {t.output: t for t in targets}
    out = {}
    for name in dict.fromkeys([*(t.output for t in targets), *reported]):
        values = np.array([r["outputs"].get(name) for r in rows
                           if r["outputs"].get(name) is not None], float)
        entry = {"n": int(values.size),
                 "mean": float(values.mean()) if values.size else None,
                 "se": float(values.std(ddof=1) / math.sqrt(values.size))
                 if values.size > 1 else None,
                 "values": values.tolist()}
        t = by_target.get(name)
        if t is not None:
            entry.update({"target": t.value, "tolerance": t.tolerance, "source": t.source})
            if values.size >= 2:
                entry["error"] = entry["mean"] - t.value
                entry["ok"] = bool(abs(entry["error"]) <= t.tolerance and entry["se"] < t.tolerance
                                   and values.size == len(rows))
            else:
                entry["error"], entry["ok"] = None, False
        out[name] = entry
    return out
