"""Ctrl-C and SIGTERM on the command line: one line saying what was kept and how to go on,
exit status 128 + the signal (130, 143), and the pool workers stopped (the executors'
``with`` blocks terminate them when an interruption passes through)."""
from __future__ import annotations

import signal
from contextlib import contextmanager

from jackdem.dem.kit.provenance import portable_command


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, like Ctrl-C's KeyboardInterrupt, so that the
    same ``finally`` and ``with`` blocks clean up."""


@contextmanager
def sigterm_as_interrupt():
    def raise_terminated(signum, frame):
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def exit_status(exc: KeyboardInterrupt) -> int:
    return 128 + (signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)


def _again(flag: str | None = None) -> str:
    # the program by its console name, however it was started (python -m gives __main__.py)
    command = " ".join(["jackdem", *portable_command().split()[1:]])
    if flag and flag not in command.split():
        command += f" {flag}"
    return command


def kept_and_next(args) -> str:
    """What an interrupted command kept, and the command that goes on from there."""
    command = args.command
    if command == "calibrate":
        return ("every finished evaluation is kept in the layer's history file; continue "
                f"with: {_again('--resume')}")
    if command == "jack":
        return ("the last checkpoint is kept (one every 0.2 m of push by default; the push "
                f"since then is redone); continue with: {_again('--resume')}")
    if command in ("run", "table2", "interface"):
        return ("finished calibrations, evaluations and pile runs are kept; continue with "
                f"the same command: {_again()}")
    if command == "discrepancy":
        return ("every finished model run is kept in the diagnosis folder; continue with "
                f"the same command: {_again()}")
    return "it keeps no partial result; run it again"
