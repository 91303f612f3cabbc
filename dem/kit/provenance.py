"""Where an output came from: the command, the library versions, the commit, the machine.

Every output file records :func:`provenance`. Paths in it are made relative (to the
working folder for the command line, to a run folder with :func:`portable_path`), because
shipped outputs and test data are read on other machines, where an absolute path of the
machine that made them means nothing and, read back as an input, breaks.
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from functools import lru_cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

#: libraries whose versions can change a result (or the way it is computed)
RESULT_LIBRARIES = ("numpy", "numba", "llvmlite", "scipy", "scikit-learn", "scikit-optimize",
                    "pandas", "ruptures", "dask", "distributed", "meshio")


def versions() -> dict:
    """Versions of jackdem, Python and every result-bearing library that is installed."""
    return dict(_versions())


@lru_cache(maxsize=1)
def _versions() -> dict:
    # looked up once a process: every lab evaluation records them
    out = {"jackdem": _version("jackdem") or "source", "python": platform.python_version()}
    for name in RESULT_LIBRARIES:
        out[name] = _version(name)
    return out


def _version(name: str) -> str | None:
    try:
        return version(name)
    except PackageNotFoundError:
        return None


@lru_cache(maxsize=1)
def git_commit() -> str | None:
    """The commit jackdem runs from: that of the source tree (with ``+dirty`` when it has
    uncommitted changes) for a checkout or an editable install, else the one pip recorded
    when it installed from a git URL (``pip install git+...``); None when neither is known
    (a wheel or a plain folder install records no commit)."""
    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return _installed_commit()
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"],
                                capture_output=True, text=True, timeout=10, check=True)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return commit.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def _installed_commit() -> str | None:
    # PEP 610: pip writes direct_url.json, with vcs_info for a VCS install
    try:
        from importlib.metadata import distribution
        text = distribution("jackdem").read_text("direct_url.json")
    except (PackageNotFoundError, OSError):
        return None
    try:
        return json.loads(text or "{}").get("vcs_info", {}).get("commit_id")
    except (ValueError, AttributeError):
        return None


def version_line() -> str:
    """What ``jackdem --version`` prints: the version and the commit."""
    commit = git_commit()
    where = (f"commit {commit}" if commit else
             "commit not recorded (installed from a folder or a wheel; an editable install "
             "or pip install git+URL records it)")
    return f"jackdem {_version('jackdem') or 'source'} ({where})"


def portable_command(argv: list[str] | None = None) -> str:
    """The command line without this machine's paths: the program by its name, and every
    absolute path argument relative to the working folder."""
    argv = list(sys.argv if argv is None else argv)
    if not argv:
        return ""
    words = [Path(argv[0]).name or argv[0]]
    for word in argv[1:]:
        if "=" in word and word.startswith("--"):
            flag, value = word.split("=", 1)
            words.append(f"{flag}={_relative_word(value)}")
        else:
            words.append(_relative_word(word))
    return " ".join(words)


def _relative_word(word: str) -> str:
    return portable_path(word, Path.cwd()) if os.path.isabs(word) else word


def portable_path(path, base) -> str:
    """``path`` relative to the folder ``base`` (POSIX separators), so that a record stays
    true when the folder is copied or cloned elsewhere."""
    return Path(os.path.relpath(Path(path).resolve(), Path(base).resolve())).as_posix()


def resolve_recorded(path: str | None, base) -> str | None:
    """A path as recorded by :func:`portable_path`, made usable again: relative paths are
    taken from ``base`` (the folder of the record); absolute ones are kept."""
    if path is None:
        return None
    p = Path(path)
    return str(p if p.is_absolute() else Path(base) / p)


def provenance(argv: list[str] | None = None) -> dict:
    """The stamp every output carries: command, versions, commit and machine."""
    return {"command": portable_command(argv), "versions": versions(),
            "commit": git_commit(), "machine": platform.platform()}
