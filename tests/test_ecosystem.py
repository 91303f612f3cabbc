"""The package among others: importing it leaves the caller's plotting backend alone, the
field data are found as package data, ``jackdem --version`` says version and commit."""
from __future__ import annotations

import subprocess
import sys
import textwrap

from jackdem.pipeline.cli.main import main


def test_importing_every_module_leaves_the_matplotlib_backend_unchanged():
    # a fresh interpreter: the caller (a notebook, say) has chosen a backend that is not
    # Agg; every jackdem module is imported and a figure of each kind is saved
    code = textwrap.dedent("""
        import importlib, io, pkgutil, sys
        import matplotlib
        matplotlib.use("svg")
        for package in ("jackdem.dem", "jackdem.calib", "jackdem.pipeline"):
            module = importlib.import_module(package)
            for info in pkgutil.walk_packages(module.__path__, package + "."):
                if not info.name.endswith("__main__"):
                    importlib.import_module(info.name)
        from jackdem.calib.plots import subplots
        fig, ax = subplots(figsize=(2, 2))
        ax.plot([0, 1], [0, 1])
        fig.savefig(io.BytesIO(), format="png")
        print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["svg", "False"]


def test_version_names_the_version_and_the_commit(capsys):
    import pytest

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("jackdem ") and "commit" in line


def test_field_data_are_package_data_with_an_override(tmp_path, monkeypatch):
    import shutil

    import pytest

    from jackdem.pipeline import field

    # found as the package jackdem.field_data (in a checkout: the repository's folder)
    assert (field.FIELD_DATA / "soil_layers.csv").is_file()
    import importlib.util
    spec = importlib.util.find_spec("jackdem.field_data")
    assert spec is not None and spec.submodule_search_locations
    # another folder by the environment variable, and a clear error for a wrong one
    other = tmp_path / "site"
    shutil.copytree(field.FIELD_DATA, other)
    monkeypatch.setenv(field.FIELD_DATA_ENV, str(other))
    assert field.field_data_root() == other.resolve()
    monkeypatch.setenv(field.FIELD_DATA_ENV, str(tmp_path / "nothing"))
    with pytest.raises(field.FieldDataError, match="JACKDEM_FIELD_DATA.*no site.toml"):
        field.field_data_root()


def test_quiet_and_verbose_set_the_jackdem_logger(tmp_path, capsys):
    import logging

    from jackdem.dem.kit.log import LOG, configure

    target = tmp_path / "t.py"
    try:
        assert main(["table2", "--params", "shipped", "--pfc", str(target)]) == 0
        assert "PFC2D snippet written" in capsys.readouterr().err
        assert main(["table2", "--params", "shipped", "--pfc", str(target), "-q"]) == 0
        assert capsys.readouterr().err == ""
        assert main(["-v", "table2", "--params", "shipped", "--pfc", str(target)]) == 0
        assert "INFO jackdem" in capsys.readouterr().err  # with the module's name
        assert LOG.level == logging.DEBUG
    finally:
        configure()  # leave the logger as the command line's default
