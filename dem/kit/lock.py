"""One run per output folder: an advisory lock file that names its holder.

``with folder_lock(folder, "jackdem jack ..."):`` creates ``folder/.jackdem.lock`` holding
the process id, host, command and start time; a second command on the same folder stops
at once with a message naming the holder. A lock whose process is gone (killed, crashed)
is stale and is taken over with a warning, so a SIGKILL never blocks the folder.
"""
from __future__ import annotations

import json
import os
import socket
import time
from contextlib import contextmanager
from pathlib import Path

from .log import LOG

LOCK_NAME = ".jackdem.lock"


class FolderBusy(RuntimeError):
    """Another live jackdem process holds the output folder."""


def _alive(pid) -> bool:
    if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 0:
        return False  # a damaged lock names no process (and kill(-1, 0) would ask all)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def _holder(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


@contextmanager
def folder_lock(folder, command: str, name: str = LOCK_NAME):
    """Hold ``folder/name`` for the block (``name``: one lock per thing in the folder,
    e.g. one per layer's calibration history)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    me = {"pid": os.getpid(), "host": socket.gethostname(), "command": command,
          "since": time.strftime("%Y-%m-%dT%H:%M:%S")}
    for _ in range(2):
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            holder = _holder(path)
            same_host = holder is not None and holder.get("host") == me["host"]
            if holder and same_host and _alive(holder.get("pid")):
                raise FolderBusy(
                    f"{folder} is in use by another jackdem run (pid {holder['pid']}, "
                    f"'{holder.get('command')}', since {holder.get('since')}); wait for it "
                    "to finish, or use another --out") from None
            if holder and not same_host:
                raise FolderBusy(
                    f"{folder} is locked by a jackdem run on host {holder.get('host')} (pid "
                    f"{holder.get('pid')}, since {holder.get('since')}); if that run is gone, "
                    f"delete {path}") from None
            LOG.warning(f"{folder}: taking over the lock of a run that is gone "
                        f"({(holder or {}).get('command', 'unknown command')}, pid "
                        f"{(holder or {}).get('pid', '?')})")
            path.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w") as fh:
            json.dump(me, fh)
        break
    try:
        yield path
    finally:
        holder = _holder(path)
        if holder and holder.get("pid") == me["pid"]:
            path.unlink(missing_ok=True)
