"""The README's "Python API" section runs as written: its code blocks, in order, as one
script in an empty folder (under a main guard: the process pool imports the script)."""
from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def api_blocks() -> list[str]:
    text = README.read_text()
    section = text.split("## Python API", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


@pytest.mark.slow
def test_the_readme_api_section_runs(tmp_path):
    blocks = api_blocks()
    assert len(blocks) >= 4  # lab, calibrate, jack + compare, diagnose
    body = "\n".join(blocks)
    script = tmp_path / "api.py"
    script.write_text("def main():\n" + textwrap.indent(body, "    ")
                      + "\n\nif __name__ == '__main__':\n    main()\n")
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.strip().splitlines()
    assert lines[0].startswith("phi = ") and "paper Table 2" in lines[0]
    assert "fric" in lines[1]
    assert lines[2].startswith("20 rows; NRMSE")
    assert "rolling_resistance" in lines[3] and " -> " in lines[3]
    assert (tmp_path / "api-out" / "jack-b" / "vtk" / "series.pvd").exists()
    assert (tmp_path / "api-out" / "calibration" / "calibrated_medium_sand.json").exists()
