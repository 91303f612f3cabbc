"""Application output files, written atomically (temporary file + rename, so a reader or
a resumed run never sees half a file): text, JSON, CSV, figures."""
from __future__ import annotations

import base64
import json
from pathlib import Path

from jackdem.dem.kit.atomic import atomic_open
from jackdem.dem.kit.jsonsafe import json_default


def write_text(path, text: str) -> Path:
    with atomic_open(path, "w") as fh:
        fh.write(text)
    return Path(path)


def write_json(path, data) -> Path:
    return write_text(path, json.dumps(data, indent=2, default=json_default) + "\n")


def write_csv(path, frame, **kwargs) -> Path:
    """Write a pandas DataFrame as CSV atomically."""
    with atomic_open(path, "w") as fh:
        frame.to_csv(fh, index=False, **kwargs)
    return Path(path)


def save_figure(path, fig, **kwargs) -> Path:
    """Save a matplotlib figure atomically (format from the suffix). jackdem's figures
    belong to no pyplot backend (``calib.plots.subplots``); one made with pyplot is closed,
    so a worker making figures run after run does not keep them all."""
    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format=fmt, **kwargs)
    if getattr(fig.canvas, "manager", None) is not None:
        import matplotlib.pyplot as plt
        plt.close(fig)
    return path


def recorded_path(path, base) -> str:
    """How an output records an input's path: relative to the output's folder ``base``,
    except a file shipped with jackdem (under ``field_data/``) read from a folder outside
    it, which is named from the project (``field_data/calibration/…``): a relative path
    from a temporary folder would climb through this machine's tree."""
    from jackdem.dem.kit.provenance import portable_path

    from .field import FIELD_DATA
    path, base = Path(path).resolve(), Path(base).resolve()
    root = FIELD_DATA.resolve()
    if path.is_relative_to(root) and not base.is_relative_to(root):
        return (Path("field_data") / path.relative_to(root)).as_posix()
    return portable_path(path, base)


def file_png(path: Path) -> str | None:
    """A PNG file as a data URI for an HTML page (None when the file is missing)."""
    if not path.is_file():
        return None
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def writable_folder(folder, option: str = "--out") -> Path:
    """``folder``, made if missing and checked writable now, before any long work: an
    output folder that is a file or read-only is reported at the start, not after an
    hour of computing (the OSError names the option and the path)."""
    import os
    import tempfile

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise NotADirectoryError(f"{option} {folder}: is a file, not a folder")
    blocking = next((p for p in folder.parents if p.exists() and not p.is_dir()), None)
    if blocking is not None:
        raise NotADirectoryError(f"{option} {folder}: {blocking} is a file, so no folder "
                                 "can be made under it")
    folder.mkdir(parents=True, exist_ok=True)
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".jackdem-write-test-")
    except PermissionError:
        raise PermissionError(f"{option} {folder}: not writable (permission denied)") from None
    os.close(fd)
    os.unlink(probe)
    return folder
