"""Interrupting long commands, as a user (Ctrl-C) or a batch system (SIGTERM) would: one
line saying what was kept and how to go on, exit status 130 / 143, no pool worker left
running, and the work kept (on a real subprocess, signalled from outside)."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")

JACKDEM = [sys.executable, "-m", "jackdem.pipeline.cli"]


def _ctrl_c_as_at_a_terminal() -> None:
    """The child's Ctrl-C as at a terminal. A shell starts background jobs with SIGINT
    ignored, and Python then installs no KeyboardInterrupt handler: under such a runner
    (a CI job started with ``&``) the command would rightly ignore the test's SIGINT."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_for(condition, timeout: float, what: str, proc) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return
        if proc.poll() is not None:
            pytest.fail(f"the command ended (rc {proc.returncode}) before {what}:\n"
                        + proc.stderr.read())
        time.sleep(0.2)
    proc.kill()
    pytest.fail(f"no {what} within {timeout} s")


def _start_calibration(tmp_path):
    """A small real calibration on a 2-worker pool, long enough to be interrupted."""
    out = tmp_path / "cal"
    proc = subprocess.Popen(JACKDEM + ["calibrate", "--layer", "medium_sand", "--particles",
                                       "150", "--search-particles", "150", "--budget", "40",
                                       "--workers", "2", "--out", str(out)],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=_ctrl_c_as_at_a_terminal)
    return proc, out / "history_medium_sand.jsonl"


@pytest.mark.slow
def test_ctrl_c_during_calibration_keeps_the_evaluations_and_stops_the_pool(tmp_path):
    proc, history = _start_calibration(tmp_path)

    def evaluations() -> int:
        if not history.exists():
            return 0
        return sum(1 for line in history.read_text().splitlines()
                   if '"type": "evaluation"' in line)

    _wait_for(lambda: evaluations() >= 2, 240, "two finished evaluations", proc)
    workers = _children(proc.pid)
    assert workers  # the pool is running
    before = evaluations()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err[-2000:]
    last = err.strip().splitlines()[-1]
    assert last.startswith("jackdem calibrate: interrupted;") and "--resume" in last
    assert "continue with: jackdem calibrate --layer medium_sand" in last
    assert "Traceback" not in err
    end = time.monotonic() + 10
    while any(_alive(w) for w in workers) and time.monotonic() < end:
        time.sleep(0.2)
    assert not any(_alive(w) for w in workers), "pool workers outlived the command"
    assert evaluations() >= before  # nothing finished was lost
    for line in history.read_text().splitlines():
        json.loads(line)  # every line whole


@pytest.mark.parametrize("signum, status, word", [(signal.SIGINT, 130, "interrupted"),
                                                  (signal.SIGTERM, 143, "terminated")])
@pytest.mark.slow
def test_a_signal_during_a_push_keeps_the_checkpoint_and_resume_finishes(tmp_path, signum,
                                                                         status, word):
    out = tmp_path / "jack"
    args = ["jack", "--preset", "test", "--condition", "b", "--depth", "0.6", "--out",
            str(out), "--cache", str(tmp_path / "cache")]
    proc = subprocess.Popen(JACKDEM + args, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=_ctrl_c_as_at_a_terminal)
    progress = out / "checkpoint" / "progress.json"
    _wait_for(progress.exists, 240, "a checkpoint", proc)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the push finished before the signal arrived")
    assert proc.returncode == status
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"jackdem jack: {word};") and last.endswith("--resume")
    assert "Traceback" not in err
    assert not (out / "run.json").exists()  # not written as if complete
    kept = len(json.loads(progress.read_text())["rows"])
    assert kept >= 10
    done = subprocess.run(JACKDEM + args + ["--resume", "--json"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    meta = json.loads(done.stdout)
    assert meta["complete"] and meta["rows"] == 30 and meta["resumed_from_row"] == kept


@pytest.mark.slow
def test_pool_workers_end_themselves_when_the_command_is_killed(tmp_path):
    """SIGKILL (the OOM killer, a crash) gives the command no chance to stop its pool:
    the workers notice their parent is gone and end within seconds."""
    proc, history = _start_calibration(tmp_path)
    _wait_for(lambda: history.exists() and '"type": "evaluation"' in history.read_text(),
              240, "a finished evaluation", proc)
    workers = _children(proc.pid)
    assert workers
    proc.kill()
    proc.wait(timeout=30)
    end = time.monotonic() + 15
    while any(_alive(w) for w in workers) and time.monotonic() < end:
        time.sleep(0.2)
    assert not any(_alive(w) for w in workers), "pool workers outlived a killed command"
