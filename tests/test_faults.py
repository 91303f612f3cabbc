"""A user's mistakes and a machine's accidents: a finished calibration resumed, two runs
in one folder, a run folder whose files do not belong together, stale locks."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from jackdem.calib.calibrate import Calibration
from jackdem.calib.executor import SerialExecutor
from jackdem.calib.standin import StandInEvaluator
from jackdem.dem.kit.lock import LOCK_NAME, FolderBusy, folder_lock
from jackdem.pipeline.cli.main import main
from jackdem.pipeline.report.compare import CompareError, load_run
from test_calibration import standin_config


def test_a_finished_calibration_resumed_runs_nothing_and_keeps_its_answer(tmp_path):
    path = tmp_path / "h.jsonl"
    first = Calibration(standin_config(budget=12), StandInEvaluator(), path,
                        SerialExecutor()).run()
    lines = path.read_text().splitlines()
    again = Calibration(standin_config(budget=12), StandInEvaluator(), path,
                        SerialExecutor()).run(resume=True)
    assert again.finished_before and again.point == first.point
    assert again.stopped == first.stopped
    assert path.read_text().splitlines() == lines  # not one record added


def test_a_folder_holds_one_run_and_a_dead_holder_is_taken_over(tmp_path):
    with folder_lock(tmp_path, "jackdem jack A"):
        with pytest.raises(FolderBusy, match=r"in use by another jackdem run \(pid "
                                             rf"{os.getpid()}, 'jackdem jack A'"):
            with folder_lock(tmp_path, "jackdem jack B"):
                pass
    assert not (tmp_path / LOCK_NAME).exists()  # released
    # a holder that died (SIGKILL leaves its lock behind): taken over
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    (tmp_path / LOCK_NAME).write_text(json.dumps({
        "pid": int(dead.stdout), "host": os.uname().nodename, "command": "jackdem jack old",
        "since": "2026-01-01T00:00:00"}))
    with folder_lock(tmp_path, "jackdem jack new") as lock:
        assert json.loads(lock.read_text())["command"] == "jackdem jack new"


@pytest.mark.slow
def test_a_second_jack_into_a_busy_folder_stops_at_once(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["jack", "--preset", "test", "--condition", "b", "--depth", "0.4", "--out",
            str(out), "--cache", str(tmp_path / "cache")]
    first = subprocess.Popen([sys.executable, "-m", "jackdem.pipeline.cli", *args],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 120
    while not (out / LOCK_NAME).exists() and time.monotonic() < end:
        time.sleep(0.1)
    try:
        if first.poll() is not None:
            pytest.skip("the first run ended before the second started")
        assert main(args) == 2
        err = capsys.readouterr().err
        assert "is in use by another jackdem run" in err and str(first.pid) in err
    finally:
        first.wait(timeout=300)
    assert first.returncode == 0


def test_readers_refuse_a_run_folder_whose_files_do_not_belong_together(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "jacking.csv").write_text("depth_m,total_kN\n0.02,1\n0.04,2\n")
    with pytest.raises(CompareError, match="no run.json, so the run did not finish"):
        load_run(run)
    (run / "run.json").write_text(json.dumps({"rows": 22, "complete": True}))
    with pytest.raises(CompareError, match="has 2 rows but run.json says 22"):
        load_run(run)
    (run / "run.json").write_text(json.dumps({"rows": 2, "complete": False}))
    with pytest.raises(CompareError, match="stopped early"):
        load_run(run)


@pytest.mark.parametrize("argv, message", [
    (["calibrate", "--layer", "2", "--particles", "10000000"],
     "--particles: 10000000 discs is out of range: allowed 50..20000"),
    (["calibrate", "--layer", "2", "--search-particles", "10"], "10 discs is out of range"),
    (["lab", "biaxial", "--layer", "2", "--porosity", "1"], "--porosity: 1.0 is out of range"),
    (["lab", "rate-study", "--layer", "2", "--seeds", "0"], "--seeds: must be >= 1"),
    (["lab", "table2", "--seeds", "0"], "--seeds: must be >= 1"),
    (["jack", "--preset", "test", "--snapshots", "-1"], "-1.0 is not a tip depth"),
    (["jack", "--preset", "test", "--snapshots", "nan"], "nan is not a tip depth"),
    (["jack", "--preset", "test", "--snapshots", "1.5"], "allowed 0 < depth <= 1 m"),
    (["discrepancy", "--measured", "x.csv", "--model", "lab", "--layer", "2",
      "--candidates", "rolling_resistanse"], "unknown effect rolling_resistanse"),
])
def test_bad_options_are_refused_before_any_work(argv, message, tmp_path, capsys):
    try:
        status = main(argv + ["--out", str(tmp_path / "out")])
    except SystemExit as stop:  # argparse's own refusal
        status = stop.code
    assert status == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_bond_strengths_written_in_kpa_are_refused_with_a_hint(tmp_path):
    from jackdem.pipeline.soils import ParameterFileError, read_parameter_file

    path = tmp_path / "p.json"
    path.write_text(json.dumps({"units": "SI", "layers": {"filling_sand": {"cb_tens": 218}}}))
    with pytest.raises(ParameterFileError, match="218 kPa is 218000 Pa"):
        read_parameter_file(path)


@pytest.mark.slow
def test_damaged_state_files_are_named_and_a_damaged_cache_is_rebuilt(tmp_path, capsys):
    from jackdem.dem.checkpoint import CheckpointError, read

    bad = tmp_path / "state.npz"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(CheckpointError, match="state.npz: cannot be read") as err:
        read(bad)
    assert "allow_pickle" not in str(err.value)
    cache = tmp_path / "cache"
    out = tmp_path / "jack"
    args = ["jack", "--preset", "test", "--condition", "b", "--depth", "0.1", "--cache",
            str(cache), "--json"]
    assert main(args + ["--out", str(out)]) == 0
    (settled,) = cache.glob("settled-*.npz")
    settled.write_bytes(settled.read_bytes()[:1000])  # cut short
    capsys.readouterr()
    assert main(args + ["--out", str(tmp_path / "again")]) == 0
    assert "the settled site is generated again" in capsys.readouterr().err
    progress = out / "checkpoint" / "progress.json"
    progress.parent.mkdir(exist_ok=True)
    progress.write_text("{not json")
    assert main(args + ["--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "progress.json: damaged, not JSON" in err and "without --resume" in err


@pytest.mark.parametrize("cell, message", [
    ("inf", "row 3, total_kN = inf: expected a finite number"),
    ("lots", "row 3, total_kN = 'lots': expected a finite number"),
    ("-5", "row 3, total_kN = -5.0: must not be negative"),
])
def test_measured_data_with_bad_cells_are_refused_with_the_row(tmp_path, cell, message):
    from jackdem.pipeline.discrepancy.measured import read_measured

    path = tmp_path / "m.csv"
    rows = ["pile,condition,depth_m,total_kN,provenance"] + [
        f"P1,a,{0.2 * k:.1f},{'X' if k == 2 else 10 * k},reported" for k in range(1, 8)]
    path.write_text("\n".join(rows).replace("X", cell) + "\n")
    with pytest.raises(ValueError, match=message):
        read_measured(path, "pile")
    path.write_text("\n".join(rows[:3]).replace("X", "20") + "\n")
    with pytest.raises(ValueError, match="has 2 points; a comparison needs at least 4"):
        read_measured(path, "pile")


@pytest.mark.parametrize("argv", [
    ["lab", "oedometer", "--layer", "3", "--particles", "60"],
    ["jack", "--preset", "test", "--depth", "0.1"],
    ["calibrate", "--layer", "3", "--particles", "150", "--search-particles", "150"],
])
def test_an_output_folder_that_is_a_file_is_refused_at_the_start(argv, tmp_path, capsys):
    blocker = tmp_path / "out"
    blocker.write_text("a file where the output folder should be")
    started = time.monotonic()
    assert main(argv + ["--out", str(blocker)]) == 2
    err = capsys.readouterr().err
    assert str(blocker) in err and "Traceback" not in err
    assert time.monotonic() - started < 20  # before any specimen or site is made


def test_a_history_line_that_parses_but_is_damaged_is_kept_aside(tmp_path):
    from jackdem.dem.kit.journal import JournalWarning

    path = tmp_path / "h.jsonl"
    first = Calibration(standin_config(budget=12), StandInEvaluator(), path,
                        SerialExecutor()).run()
    lines = path.read_text().splitlines()
    damaged = lines[:4] + ['{"type": "evaluation", "index": 3}'] + lines[4:]
    path.write_text("\n".join(damaged) + "\n")
    with pytest.warns(JournalWarning, match="line.* 5 .*kept aside"):
        again = Calibration(standin_config(budget=12), StandInEvaluator(), path,
                            SerialExecutor()).run(resume=True)
    assert again.point == first.point and again.finished_before
    assert path.read_text().splitlines() == lines  # every whole record kept, in order
    assert '"index": 3}' in path.with_name("h.jsonl.rejected").read_text()


def test_measured_depths_out_of_order_are_refused_with_the_row(tmp_path):
    from jackdem.pipeline.discrepancy.measured import read_measured

    path = tmp_path / "m.csv"
    depths = [0.2, 0.4, 0.8, 0.6, 1.0]
    path.write_text("pile,condition,depth_m,total_kN,provenance\n" + "".join(
        f"P1,a,{z},{100 * z},reported\n" for z in depths))
    with pytest.raises(ValueError, match=r"row 5, depth_m = 0.6 does not rise .*\(0.8\)"):
        read_measured(path, "pile")


def test_a_damaged_lock_file_is_taken_over(tmp_path):
    (tmp_path / LOCK_NAME).write_text("{not json")
    with folder_lock(tmp_path, "jackdem jack new") as lock:
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    (tmp_path / LOCK_NAME).write_text(json.dumps({"host": os.uname().nodename}))  # no pid
    with folder_lock(tmp_path, "jackdem jack new"):
        pass
