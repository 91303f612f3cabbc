"""Finished evaluations of other calibrations, as a prior for a new one.

The map from micro-parameters to c, φ, Es belongs to the engine and the lab protocol, not to
the soil layer: two layers with the same contact model, searched parameters, specimen
generation and loading give the same outputs at the same point. What differs between
layers is the material name and the particle density (from each layer's unit weight).
A lab test has no gravity, yet the density is not irrelevant: filling sand at the
densities of artificial fill and silty clay (+18 %), four paired seeds, gave Es
+0.97 ± 0.25 MPa (+8 %), c +3.4 ± 2.1 kPa and φ −0.5 ± 1.1° (README "Calibration"). So
the density is left out of the comparison but kept as a *context* input of the pooled
surrogates (``CalibrationConfig.context``), and the searched parameters are left out too
(the point sets them).

A history is read without being modified (it may be a shipped, read-only file); lines
that are not JSON records are skipped and counted.
"""
from __future__ import annotations

import copy
import json
from dataclasses import dataclass, field
from pathlib import Path

from .evaluate import with_protocol


@dataclass(frozen=True)
class Prior:
    """Evaluation rows ({point, particles, outputs, phase, source}) from other calibrations,
    and per source file what was used and what was left out and why."""

    rows: tuple[dict, ...] = ()
    sources: tuple[dict, ...] = field(default=())

    def rows_at(self, particles: int) -> list[dict]:
        return [r for r in self.rows if r["particles"] == particles]

    def summary(self) -> dict:
        """What a history header and a calibrated file record about the prior."""
        return {"evaluations": len(self.rows),
                "sources": [{k: s[k] for k in ("file", "name", "used", "skipped")}
                            for s in self.sources]}


def same_prior(a: dict, b: dict) -> bool:
    """Whether two prior summaries name the same prior. A source's file is recorded
    relative to the calibration's folder, so a folder moved elsewhere (shipped results,
    another machine) records other paths for the same files: sources match by file name,
    layer and what was used and skipped, not by path."""
    def key(summary):
        return (summary.get("evaluations"),
                [(Path(str(s.get("file"))).name, s.get("name"), s.get("used"), s.get("skipped"))
                 for s in summary.get("sources", [])])
    return key(a) == key(b)


def protocol(evaluator: dict, searched) -> dict:
    """The parts of an evaluator description that decide the micro→macro map: everything
    but the material's name and density, the specimen size and the searched values."""
    out = copy.deepcopy(with_protocol(evaluator))
    sample = out.get("sample")
    if isinstance(sample, dict):
        sample.pop("n", None)
        material = sample.get("material")
        if isinstance(material, dict):
            for name in ("name", "density", *searched):
                material.pop(name, None)
    return out


def _searched(config) -> list[str]:
    return [*config.space.names, *(f for f, _ in config.space.ties)]


def why_incompatible(old: dict, config) -> str | None:
    """None when a history made with configuration ``old`` (its header's dict) can be a
    prior for ``config``; otherwise the reason."""
    space = old.get("space", {})
    names = [d.get("name") for d in space.get("dimensions", [])]
    if names != config.space.names:
        return f"searches {names}, this calibration {config.space.names}"
    ties = [list(t) for t in space.get("ties", [])]
    if ties != [list(t) for t in config.space.ties]:
        return f"ties {ties} differ from {[list(t) for t in config.space.ties]}"
    if protocol(old.get("evaluator", {}), _searched(config)) != protocol(
            config.evaluator, _searched(config)):
        theirs = with_protocol(old.get("evaluator", {})).get("protocol")
        ours = config.evaluator.get("protocol")
        if theirs != ours:
            return f"made with lab protocol {theirs}, this calibration uses {ours}"
        return "another contact model, specimen or loading protocol"
    return None


def read_records(path: Path) -> tuple[list[dict], int]:
    """(records, number of unreadable lines) of a JSON-lines file, read only."""
    records, bad = [], 0
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            bad += 1
            continue
        if isinstance(rec, dict) and isinstance(rec.get("type"), str):
            records.append(rec)
        else:
            bad += 1
    return records, bad


def load_prior(paths, config, label=None) -> Prior:
    """The evaluations of the histories at ``paths`` that can inform ``config``: same
    searched parameters and protocol, a specimen size this calibration uses, inside its
    bounds, finished without error and giving every target output. ``label(path)`` names
    a file in the summary (default: its name)."""
    label = label or (lambda p: Path(p).name)
    sizes = {config.search_particles, config.verify_particles}
    outputs = [t.output for t in config.targets]
    rows, sources = [], []
    seen: set[tuple] = set()  # an evaluation reached through two files counts once
    for path in paths:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"prior history {path}: file not found")
        records, bad = read_records(path)
        header = records[0] if records and records[0].get("type") == "header" else None
        if header is None:
            raise ValueError(f"prior history {path}: not a calibration history (no header "
                             "on its first line)")
        old = header.get("config", {})
        skipped: dict[str, int] = {}
        if bad:
            skipped["unreadable line"] = bad
        reason = why_incompatible(old, config)
        context = _context_of(old, config)
        if reason is None and context is None:
            reason = "no context (" + ", ".join(n for n, _ in config.context) + ") recorded"
        # in evaluation-index order, not the order they finished in (a batch's results
        # are appended as they complete, in an order a pool does not fix): the
        # surrogates' data, and so the calibration, must not depend on it
        evaluations = sorted((r for r in records if r["type"] == "evaluation"),
                             key=lambda r: r.get("index", 0))
        used = 0
        for e in evaluations:
            why = reason or _row_problem(e, config, sizes, outputs)
            same = (str(old.get("name", path.stem)), int(e.get("particles", 0)),
                    e.get("seed"), tuple(sorted((k, float(v))
                                                for k, v in e.get("point", {}).items())))
            if why is None and same in seen:
                why = "the same evaluation as in an earlier history"
            if why:
                skipped[why] = skipped.get(why, 0) + 1
                continue
            rows.append({"point": {k: float(v) for k, v in e["point"].items()},
                         "particles": int(e["particles"]), "phase": e.get("phase"),
                         "seed": int(e["seed"]) if e.get("seed") is not None else None,
                         "outputs": e["outputs"], "context": context,
                         "source": str(old.get("name", path.stem))})
            seen.add(same)
            used += 1
        sources.append({"file": label(path), "name": old.get("name"), "used": used,
                        "skipped": skipped})
    return Prior(tuple(rows), tuple(sources))


def _context_of(old: dict, config) -> dict | None:
    """The context values ({name: value}) a history was made at: its recorded context, or
    for the particle density (histories from before contexts were recorded) its
    specimen's material density."""
    names = [n for n, _ in config.context]
    recorded = dict(old.get("context") or {})
    if "density" in names and "density" not in recorded:
        density = (old.get("evaluator", {}).get("sample", {}).get("material", {})
                   .get("density"))
        if density is not None:
            recorded["density"] = float(density)
    if any(n not in recorded for n in names):
        return None
    return {n: float(recorded[n]) for n in names}


def _row_problem(e: dict, config, sizes, outputs) -> str | None:
    if e.get("error"):
        return "failed evaluation"
    if e.get("particles") not in sizes:
        return f"specimen size {e.get('particles')} not used here"
    values = e.get("outputs") or {}
    if any(values.get(name) is None for name in outputs):
        return "a target output missing"
    point = e.get("point") or {}
    for d in config.space.dimensions:
        v = point.get(d.name)
        if v is None or not (d.low <= v <= d.high):
            return "outside this search space"
    return None
