"""A plain (not editable) install works anywhere: the wheel carries the field data, and
nothing is read from the repository checkout. The wheel is built from this checkout and
unpacked into a fresh virtual environment whose only other packages are the test
environment's dependencies (the checkout's editable-install hook is not among them)."""
from __future__ import annotations

import subprocess
import sys
import sysconfig
import textwrap
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

PROBE = textwrap.dedent("""
    import json, sys
    from pathlib import Path
    from jackdem.dem.kit.provenance import version_line
    from jackdem.pipeline import field
    from jackdem.pipeline.soils import layer_parameters
    from jackdem.pipeline.report.render import TEMPLATE
    # everything a run reads by default: tables, profiles, piles, shipped calibration
    layers, curves = field.load_layers(), field.load_curves()
    field.load_table2(), field.load_profiles(), field.load_setup(), field.load_key_points()
    calibrated = field.FIELD_DATA / "calibration" / "table2.json"
    layer_parameters("coarse_sand", calibrated)
    diagnoses = sorted(p.parent.name for p in
                       (field.FIELD_DATA / "diagnosis").glob("*/discrepancy.json"))
    files = sorted({m.__file__ for name, m in sys.modules.items()
                    if name.startswith("jackdem") and getattr(m, "__file__", None)})
    print(json.dumps({"field_data": str(field.FIELD_DATA), "files": files,
                      "template": str(TEMPLATE), "layers": len(layers),
                      "curves": len(curves), "diagnoses": diagnoses,
                      "version": version_line()}))
""")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A venv holding only the unpacked wheel, and the test environment's site-packages
    as a plain path (so its .pth files, the editable hook among them, are not run)."""
    work = tmp_path_factory.mktemp("install")
    wheels = work / "wheels"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
                            "-w", str(wheels), str(ROOT)], capture_output=True, text=True)
    if build.returncode:
        pytest.fail(f"building the wheel failed:\n{build.stdout}\n{build.stderr}")
    (wheel,) = wheels.glob("jackdem-*.whl")
    env = work / "venv"
    venv.EnvBuilder(with_pip=False).create(env)
    python = env / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; "
                                "print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(site)
    (site / "test-dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return python, site, work


@pytest.mark.slow
def test_a_wheel_install_reads_its_own_field_data_in_any_folder(installed):
    import json

    python, site, work = installed
    empty = work / "elsewhere"
    empty.mkdir()
    probe = subprocess.run([str(python), "-c", PROBE], cwd=empty, capture_output=True,
                           text=True)
    assert probe.returncode == 0, probe.stderr
    found = json.loads(probe.stdout)
    assert Path(found["field_data"]).is_relative_to(site)
    assert Path(found["template"]).is_relative_to(site)
    assert found["files"] and all(Path(f).is_relative_to(site) for f in found["files"])
    assert found["layers"] == 5 and found["curves"] > 0
    assert found["diagnoses"] == ["field-a", "field-b"]
    assert found["version"].startswith("jackdem 0.1.0")


def test_the_console_command_runs_from_the_wheel(installed):
    python, site, work = installed
    done = subprocess.run([str(python), "-m", "jackdem.pipeline.cli", "--version"],
                          cwd=work, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("jackdem 0.1.0")
    entry = next(site.glob("jackdem-*.dist-info")) / "entry_points.txt"
    assert "jackdem = jackdem.pipeline.cli.main:main" in entry.read_text()
