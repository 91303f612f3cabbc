"""Durable file writes: write a temporary file beside the target, fsync it, rename it over
the target, then fsync the folder.

A reader (or a resumed run) never sees a half-written file, even if the process is killed
in the middle of writing, and after the call returns the file survives a power cut. The
file gets the mode the umask gives (0644 under umask 022), as any other program's files
would, not the private 0600 of ``mkstemp``: reports, CSVs and caches are read by other
users of a shared machine or cluster.
"""
from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)  # reading the umask means setting it; put it straight back
    os.umask(mask)
    return mask


def fsync_folder(folder) -> None:
    """Make a rename or a new file in ``folder`` durable (a no-op where folders cannot be
    opened, as on Windows)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def atomic_open(path, mode: str = "w"):
    """Open a temporary file next to ``path``; on success it replaces ``path``."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    except OSError as exc:
        # name the file asked for, not the temporary file beside it
        raise type(exc)(f"{path}: cannot write it ({exc.strerror} in {path.parent})") \
            from None
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, mode) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        fsync_folder(path.parent)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if exc.filename is None or str(exc.filename) != tmp:
            raise
        raise type(exc)(f"{path}: cannot write it ({exc.strerror})") from None
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise

