"""A probe of faults and bad input, as a new user's mistakes and a machine's accidents
would happen: every case runs the real command line in a subprocess and is classed

* clear: exit status 2 (or 130/143 for a signal), no traceback, and the message names the
  input (each case lists words the message must hold: the option, file or value);
* recovered: the command did what it should despite the fault (cases that expect it);
* unclear: it failed, but with a traceback or without naming the input;
* silent: it exited 0 where it should have refused, or did the wrong thing;
* lost: finished work went missing (the journal cases count evaluations).

    python benchmarks/fault_probe.py [--out DIR] [--only NAME,...] [--json]

Prints one line per case and the totals. Takes about three minutes on 2 cores (many cases
run a 0.3 m test-preset push; 5.5 minutes beside another job).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

JACKDEM = [sys.executable, "-m", "jackdem.pipeline.cli"]
PARAMS_OK = {"fric": 0.5, "kratio": 2.0, "emod": 5e7}


def _params(folder: Path, name: str, layers: dict | list | None = None, raw: bytes | None = None):
    path = folder / name
    if raw is not None:
        path.write_bytes(raw)
    else:
        path.write_text(json.dumps(layers if isinstance(layers, list) else
                                   {"units": "SI", "layers": layers}))
    return str(path)


def _pile_csv(folder: Path, name: str, rows: list[tuple]) -> str:
    path = folder / name
    path.write_text("pile,condition,depth_m,total_kN,provenance\n" + "".join(
        f"P1,a,{z},{r},reported\n" for z, r in rows))
    return str(path)


def _finished_jack(folder: Path, out: str) -> str:
    """A real finished 0.1 m push to damage afterwards."""
    subprocess.run(JACKDEM + ["-q", "jack", "--preset", "test", "--condition", "b", "--depth",
                              "0.3", "--out", out, "--cache", str(folder / "cache")],
                   cwd=folder, check=True, capture_output=True)
    return out


@dataclass
class Case:
    name: str
    kind: str
    argv: object  # list, or callable(folder) -> list
    expect: tuple = ()  # words the error must hold (clear); empty: must succeed
    check: object = None  # callable(folder, proc) -> str | None ("silent: why")
    status: int = 2
    timeout: float = 240


def cases() -> list[Case]:
    c = []
    add = c.append
    # ---- bad options -------------------------------------------------------------
    add(Case("sigma3 not a number", "input", ["lab", "biaxial", "--layer", "3", "--sigma3",
                                              "50,abc"], ("--sigma3", "abc")))
    add(Case("sigma3 negative", "input", ["lab", "biaxial", "--layer", "3", "--sigma3",
                                          "-5,100"], ("--sigma3",)))
    add(Case("oedometer stages descending", "input", ["lab", "oedometer", "--layer", "3",
                                                      "--stages", "200,100,50"], ("stages",)))
    add(Case("oedometer stages without 100/200", "input",
             ["lab", "oedometer", "--layer", "3", "--stages", "50,150,300"], ("100", "200")))
    add(Case("unknown layer number", "input", ["lab", "biaxial", "--layer", "9"], ("9",)))
    add(Case("specimen of 49 discs", "extreme", ["lab", "biaxial", "--layer", "3",
                                                 "--particles", "49"], ("--particles", "49")))
    add(Case("porosity 0.01", "extreme", ["lab", "biaxial", "--layer", "3", "--porosity",
                                          "0.01"], ("--porosity",)))
    add(Case("jack 50 m deep", "extreme", ["jack", "--preset", "test", "--depth", "50"],
             ("depth", "50")))
    add(Case("jack speed 0", "extreme", ["jack", "--preset", "test", "--speed", "0"],
             ("speed",)))
    add(Case("snapshot list with a word", "input", ["jack", "--preset", "test", "--snapshots",
                                                    "0.5,abc"], ("--snapshots",)))
    add(Case("layer radii malformed", "input", ["jack", "--preset", "test", "--layer-radii",
                                                "coarse_sand=1"], ("--layer-radii",)))
    add(Case("calibrate with 2 verification seeds", "input",
             ["calibrate", "--layer", "3", "--verify-seeds", "1,2"], ("--verify-seeds",)))
    add(Case("bounds reversed", "input", ["calibrate", "--layer", "3", "--bounds",
                                          "fric=3:1"], ("fric",)))
    add(Case("budget below the design", "extreme", ["calibrate", "--layer", "3", "--budget",
                                                    "3"], ("budget",)))
    add(Case("run with 0 seeds", "input", ["run", "--seeds", "0"], ("--seeds",)))
    add(Case("bench with 99 threads", "extreme", ["bench", "--threads", "99"], ("--threads",)))
    add(Case("discrepancy seeds with a word", "input",
             lambda d: ["discrepancy", "--measured", _pile_csv(d, "m.csv", [(0.2, 1), (0.4, 2),
                        (0.6, 3), (0.8, 4)]), "--model", "pile", "--seeds", "1,x"],
             ("--seeds",)))
    add(Case("synth negative noise", "input", ["synth", "--model", "lab", "--layer", "3",
                                               "--noise", "-1", "--seed", "1", "--out",
                                               "s.csv"], ("noise",)))
    add(Case("synth unknown effect", "input", ["synth", "--model", "lab", "--layer", "3",
                                               "--noise", "0.02", "--seed", "1", "--effect",
                                               "nosuch=1", "--out", "s.csv"], ("nosuch",)))
    # ---- bad files ---------------------------------------------------------------
    add(Case("parameter file missing", "file", ["lab", "biaxial", "--layer", "3", "--params",
                                                "missing.json"], ("missing.json",)))
    add(Case("negative friction", "file", lambda d: [
        "lab", "biaxial", "--layer", "3", "--params",
        _params(d, "p.json", {"medium_sand": {**PARAMS_OK, "fric": -1}})], ("fric", "-1")))
    add(Case("emod written in kPa", "file", lambda d: [
        "lab", "biaxial", "--layer", "3", "--params",
        _params(d, "p.json", {"medium_sand": {**PARAMS_OK, "emod": 1.5e4}})], ("emod",)))
    add(Case("bond shear strength in kPa", "file", lambda d: [
        "lab", "biaxial", "--layer", "2", "--params",
        _params(d, "p.json", {"filling_sand": {**PARAMS_OK, "cb_tens": 4e4,
                                               "cb_shears": 150}})], ("cb_shears", "kPa")))
    add(Case("parameter file in Latin-1", "file", lambda d: [
        "lab", "biaxial", "--layer", "3", "--params",
        _params(d, "p.json", raw='{"units": "SI", "fric": 0.5, "_note": "d\xe9j\xe0"}'.encode(
            "latin-1"))], ("p.json", "UTF-8")))
    add(Case("parameter file a JSON list", "file", lambda d: [
        "lab", "biaxial", "--layer", "3", "--params", _params(d, "p.json", [1, 2])],
        ("p.json", "object")))
    add(Case("jack config missing", "file", ["jack", "--config", "nothing.json"],
             ("nothing.json",)))
    add(Case("targets file without a column", "file", lambda d: [
        "calibrate", "--layer", "dune", "--targets", str(_write(d / "t.csv",
                                                                 "key,name\ndune,Dune\n"))],
        ("t.csv",)))
    add(Case("measured data with a NaN cell", "file", lambda d: [
        "discrepancy", "--measured", _pile_csv(d, "m.csv", [(0.2, 1), (0.4, "nan"), (0.6, 3),
                                                            (0.8, 4)]), "--model", "pile"],
        ("m.csv", "row 3")))
    add(Case("measured depths out of order", "file", lambda d: [
        "discrepancy", "--measured", _pile_csv(d, "m.csv", [(0.2, 1), (0.6, 2), (0.4, 3),
                                                            (0.8, 4)]), "--model", "pile"],
        ("m.csv", "row 4")))
    add(Case("measured file missing", "file", ["discrepancy", "--measured", "none.csv",
                                               "--model", "pile"], ("none.csv",)))
    add(Case("interface parameters missing", "file", ["interface", "--params", "none.json"],
             ("none.json",)))
    # ---- output folders, readers, state files --------------------------------------
    add(Case("lab --out is a file", "folder", lambda d: [
        "lab", "oedometer", "--layer", "3", "--out", str(_write(d / "f", "x"))], ("f",)))
    add(Case("pfc snippet under a file", "folder", lambda d: [
        "table2", "--params", "shipped", "--pfc", str(_write(d / "g", "x")) + "/t.py"],
        ("g",)))
    add(Case("compare a run without run.json", "reader", lambda d: [
        "compare", "--run", str(_write(d / "r" / "jacking.csv",
                                       "depth_m,total_kN\n0.02,1\n").parent)],
        ("run.json",)))
    add(Case("report of an empty folder", "reader", lambda d: [
        "report", "--out", str(_mkdir(d / "e"))], ("table2.json",)))
    add(Case("resume from a cut progress.json", "state", lambda d: _damage_progress(d),
             ("progress.json",)))
    add(Case("resume from a cut checkpoint", "state", lambda d: _damage_state(d), (".npz",)))
    add(Case("a settled-site cache cut short", "state", lambda d: _damage_cache(d), (),
             check=lambda d, p: None if "generated again" in p.stderr else
             "silent: no word that the cache was rebuilt"))
    # ---- issue 46: errors that name their file, option or key; damage not silent ----
    for what, name, raw, words in (
            ("run.json not UTF-8", "run.json", b"\x00\x8a\x01", ("run.json", "UTF-8")),
            ("run.json cut short", "run.json", b'{"rows": 3,\n', ("run.json", "line 2")),
            ("jacking.csv empty", "jacking.csv", b"", ("jacking.csv", "empty")),
            ("jacking.csv with a word", "jacking.csv", b"depth_m,total_kN\n0.1,abc\n",
             ("jacking.csv", "abc"))):
        add(Case(f"compare a run whose {what}", "reader",
                 lambda d, name=name, raw=raw: ["compare", "--run", _damaged_run(d, name, raw)],
                 words))
    add(Case("compare a run with NaN rows", "reader", lambda d: ["compare", "--run",
                                                                  _nan_rows(d)], (),
             check=lambda d, p: None if "rows dropped" in p.stderr else
             "silent: NaN rows dropped without a word"))
    add(Case("report over an unfinished run", "reader", _unfinished_report, (),
             check=lambda d, p: None if "unfinished pile run" in p.stderr else
             "silent: an unfinished run left out without a word"))
    add(Case("sigma3 given twice", "input", ["lab", "biaxial", "--layer", "3", "--sigma3",
                                             "50,50,100"], ("--sigma3", "more than once")))
    add(Case("budget negative", "input", ["table2", "--budget", "-3"], ("--budget",)))
    add(Case("seed -1", "input", ["jack", "--preset", "test", "--seed", "-1"], ("--seed",)))
    add(Case("config seed a word", "file", lambda d: [
        "jack", "--config", str(_write(d / "c.json", json.dumps(
            {"condition": "b", "preset": "test", "seed": "zero"})))], ("c.json", "seed", "zero")))
    add(Case("config layer_radii a number", "file", lambda d: [
        "jack", "--config", str(_write(d / "c.json", json.dumps(
            {"condition": "b", "preset": "test", "layer_radii": 5})))], ("c.json", "layer_radii")))
    add(Case("config speed a word", "file", lambda d: [
        "jack", "--config", str(_write(d / "c.json", json.dumps(
            {"condition": "b", "preset": "test", "speed": "fast"})))], ("c.json", "speed")))
    add(Case("output file in a folder that cannot be written", "folder",
             ["synth", "--model", "lab", "--layer", "3", "--noise", "0.02", "--seed", "1",
              "--particles", "60", "--out", "/sys/jackdem-probe.csv"],
             ("jackdem-probe.csv:",)))
    add(Case("sand emod 201,800 'Pa' (kPa in an SI file)", "file", lambda d: [
        "lab", "biaxial", "--layer", "5", "--params",
        _params(d, "p.json", {"coarse_sand": {"fric": 2.21, "kratio": 3.16,
                                              "emod": 201800}})], ("emod", "kPa")))
    add(Case("band with one draw", "input", ["band", "--calibration", "x", "--draws", "1"],
             ("--draws",)))
    add(Case("band of a folder without table2.json", "input", lambda d: [
        "band", "--calibration", str(_mkdir(d / "nocal"))], ("--calibration", "table2.json")))
    add(Case("site folder with broken TOML", "file", lambda d: [
        "site", "check", str(_write(d / "s" / "site.toml", "format = [").parent)],
        ("site.toml",)))
    # ---- concurrency ---------------------------------------------------------------
    add(Case("a folder held by a live run", "concurrency", lambda d: _held(d, os.getpid()),
             ("in use by another jackdem run",)))
    add(Case("a lock left by a killed run", "concurrency", lambda d: _held(d, _dead_pid()),
             (), check=lambda d, p: None if "taking over the lock" in p.stderr else
             "silent: the stale lock was not mentioned"))
    # ---- journals ------------------------------------------------------------------
    add(Case("a damaged line in the middle of a history", "journal", _damaged_history, (),
             check=_history_kept, timeout=600))
    add(Case("a finished calibration resumed", "journal", _finished_history, (),
             check=_unchanged, timeout=600))
    return c


CAL = ["calibrate", "--layer", "3", "--particles", "60", "--search-particles", "60",
       "--budget", "12", "--workers", "2", "--verify-seeds", "101-116"]


def _calibrated(d: Path) -> Path:
    subprocess.run(JACKDEM + ["-q", *CAL, "--out", str(d / "cal")], cwd=d, check=True,
                   capture_output=True)
    return d / "cal" / "history_medium_sand.jsonl"


def _evaluations(path: Path) -> int:
    return sum('"type": "evaluation"' in line for line in path.read_text().splitlines())


def _damaged_history(d: Path) -> list:
    history = _calibrated(d)
    lines = history.read_text().splitlines()
    (d / "before.txt").write_text(str(_evaluations(history)))
    lines.insert(len(lines) // 2, '{"type": "evaluation", "index": "garbage"')
    history.write_text("\n".join(lines) + "\n")
    return [*CAL, "--out", str(d / "cal"), "--resume"]


def _history_kept(d: Path, proc) -> str | None:
    history = d / "cal" / "history_medium_sand.jsonl"
    before, after = int((d / "before.txt").read_text()), _evaluations(history)
    if after < before:
        return f"lost: {before - after} evaluations"
    if "kept aside" not in proc.stderr:
        return "silent: the damaged line was not reported"
    if ".py:" in proc.stderr:
        return "unclear-format: the warning printed Python's source line"
    return None


def _finished_history(d: Path) -> list:
    _calibrated(d)
    (d / "before.json").write_text((d / "cal" / "calibrated_medium_sand.json").read_text())
    return [*CAL, "--out", str(d / "cal"), "--resume"]


def _unchanged(d: Path, proc) -> str | None:
    now = (d / "cal" / "calibrated_medium_sand.json").read_text()
    if now != (d / "before.json").read_text():
        return "silent: a finished calibration's answer was rewritten"
    return None if "had finished" in proc.stderr else "silent: not reported as finished"


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _mkdir(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    return path


def _jack_args(d: Path, out: str) -> list:
    return ["jack", "--preset", "test", "--condition", "b", "--depth", "0.3", "--out", out,
            "--cache", str(d / "cache")]


def _damage_progress(d: Path) -> list:
    out = str(d / "j")
    _finished_jack(d, out)
    progress = Path(out) / "checkpoint" / "progress.json"
    progress.write_text(progress.read_text()[:50])
    return _jack_args(d, out) + ["--resume"]


def _damage_state(d: Path) -> list:
    out = str(d / "j")
    _finished_jack(d, out)
    (state,) = (Path(out) / "checkpoint").glob("state-*.npz")
    state.write_bytes(state.read_bytes()[:2000])
    return _jack_args(d, out) + ["--resume"]


def _damage_cache(d: Path) -> list:
    _finished_jack(d, str(d / "j"))
    (settled,) = (d / "cache").glob("settled-*.npz")
    settled.write_bytes(settled.read_bytes()[:2000])
    return _jack_args(d, str(d / "j2"))


def _damaged_run(d: Path, name: str, raw: bytes) -> str:
    out = d / "j"
    _finished_jack(d, str(out))
    (out / name).write_bytes(raw)
    return str(out)


def _nan_rows(d: Path) -> str:
    out = d / "j"
    _finished_jack(d, str(out))
    lines = (out / "jacking.csv").read_text().splitlines()
    cells = lines[3].split(",")
    cells[1] = "nan"
    lines[3] = ",".join(cells)
    (out / "jacking.csv").write_text("\n".join(lines) + "\n")
    return str(out)


def _unfinished_report(d: Path) -> list:
    import shutil
    root = Path(__file__).resolve().parents[1] / "tests" / "data" / "run_test_preset"
    for part in ("calibration", "jack"):
        shutil.copytree(root / part, d / "run" / part)
    killed = _mkdir(d / "run" / "jack" / "a-test-seed7" / "checkpoint")
    (killed / "progress.json").write_text('{"rows": [[0.42, 1.0]]}')
    return ["report", "--out", str(d / "run")]


def _dead_pid() -> int:
    return int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                              capture_output=True, text=True).stdout)


def _held(d: Path, pid: int) -> list:
    out = _mkdir(d / "held")
    (out / ".jackdem.lock").write_text(json.dumps({"pid": pid, "host": os.uname().nodename,
                                                   "command": "jackdem jack (probe)",
                                                   "since": "2026-12-15T00:00:00"}))
    return ["jack", "--preset", "test", "--condition", "b", "--depth", "0.1", "--out",
            str(out), "--cache", str(d / "cache")]


def classify(case: Case, proc, folder: Path) -> tuple[str, str]:
    err = proc.stderr
    if "Traceback" in err:
        return "unclear", "traceback"
    if case.expect:
        if proc.returncode == 0:
            return "silent", "accepted"
        missing = [w for w in case.expect if w not in err]
        if proc.returncode != case.status or missing:
            return "unclear", f"rc {proc.returncode}, message lacks {missing}"
        return "clear", err.strip().splitlines()[-1][:150]
    if proc.returncode != 0:
        return "unclear", f"rc {proc.returncode}: {err.strip()[-150:]}"
    why = case.check(folder, proc) if case.check else None
    return ("silent", why) if why else ("recovered", "ok")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="keep the cases' folders here")
    parser.add_argument("--only", default=None, help="comma-separated case names")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    root = Path(args.out or tempfile.mkdtemp(prefix="jackdem-probe-"))
    chosen = [c for c in cases() if not args.only or c.name in args.only.split(",")]
    results, t0 = [], time.perf_counter()
    for k, case in enumerate(chosen):
        folder = _mkdir(root / f"case{k:02d}")
        argv = case.argv(folder) if callable(case.argv) else case.argv
        proc = subprocess.run(JACKDEM + argv, cwd=folder, capture_output=True, text=True,
                              timeout=case.timeout)
        verdict, detail = classify(case, proc, folder)
        results.append({"case": case.name, "kind": case.kind, "verdict": verdict,
                        "detail": detail})
        if not args.json:
            print(f"{verdict:9s} {case.kind:11s} {case.name}: {detail}")
    totals = {v: sum(r["verdict"] == v for r in results)
              for v in ("clear", "recovered", "unclear", "silent", "lost")}
    summary = {"cases": len(results), **totals, "seconds": round(time.perf_counter() - t0, 1)}
    print(json.dumps({"summary": summary, "results": results}, indent=2) if args.json
          else f"{summary}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
