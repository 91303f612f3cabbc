import json
import subprocess
import sys

from jackdem.pipeline.cli.main import main


def test_bench_json_keys(capsys):
    assert main(["bench", "--particles", "400", "--steps", "50", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("particles", "steps", "seconds", "particle_steps_per_s",
                "contacts_per_particle", "threads", "rebuilds"):
        assert key in out
    assert out["steps"] == 50 and out["contacts_per_particle"] >= 4


def test_help_and_bad_arguments():
    run = subprocess.run([sys.executable, "-m", "jackdem.pipeline.cli", "bench", "--help"],
                         capture_output=True, text=True)
    assert run.returncode == 0 and "--particles" in run.stdout
    run = subprocess.run([sys.executable, "-m", "jackdem.pipeline.cli", "bench", "--steps", "0"],
                         capture_output=True, text=True)
    assert run.returncode == 2 and "must be >= 1" in run.stderr
