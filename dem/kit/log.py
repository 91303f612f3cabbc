"""jackdem's messages and progress bars: the ``jackdem`` logger and ``tqdm.auto`` bars.

Library code logs under ``jackdem.*`` and adds no handler of its own (a notebook or an
application decides what to show); the command line calls :func:`configure` once, which
prints INFO messages to stderr, and with ``--quiet`` only warnings and no bars, with
``--verbose`` everything down to DEBUG with the module's name. Bars come from
``tqdm.auto``: widgets in a notebook, text in a terminal.
"""
from __future__ import annotations

import logging
import sys
import warnings

LOG = logging.getLogger("jackdem")
LOG.addHandler(logging.NullHandler())

#: set by :func:`configure`: True after ``--quiet`` (no progress bars)
_QUIET = False

QUIET, NORMAL, VERBOSE = -1, 0, 1


def configure(verbosity: int = NORMAL, stream=None) -> None:
    """Show jackdem's messages on ``stream`` (stderr): warnings only (QUIET), INFO
    (NORMAL) or DEBUG with the logger's name (VERBOSE). Calling it again replaces the
    handler, so a notebook may call it as often as it likes."""
    global _QUIET
    _QUIET = verbosity <= QUIET
    for handler in [h for h in LOG.handlers if getattr(h, "_jackdem", False)]:
        LOG.removeHandler(handler)
    handler = logging.StreamHandler(stream) if stream is not None else _CurrentStderr()
    handler._jackdem = True
    if verbosity >= VERBOSE:
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    else:
        handler.setFormatter(logging.Formatter("%(message)s"))
    LOG.addHandler(handler)
    LOG.setLevel(logging.DEBUG if verbosity >= VERBOSE else
                 logging.WARNING if verbosity <= QUIET else logging.INFO)
    LOG.propagate = False  # one line per message, not again through the root logger
    # Python's warnings print the library's source line and install path on two lines;
    # on the command line a warning is one line in the log's format
    warnings.showwarning = _warning_line


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    text = " ".join(str(message).split())
    kind = getattr(category, "__name__", "Warning")
    LOG.warning(f"warning: {text}" if kind in ("UserWarning", "Warning") else
                f"warning ({kind}): {text}")


class _CurrentStderr(logging.StreamHandler):
    """A handler on whatever ``sys.stderr`` is when a message comes (a notebook, pytest
    or a caller may swap it after :func:`configure`)."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):  # StreamHandler sets it; the current stderr always wins
        pass


def quiet() -> bool:
    """True when the command line asked for ``--quiet`` (callers skip their bars)."""
    return _QUIET


def progress_bar(*args, disable: bool = False, **kwargs):
    """A ``tqdm.auto`` bar on stderr, off under ``--quiet``."""
    from tqdm.auto import tqdm

    kwargs.setdefault("file", sys.stderr)
    return tqdm(*args, disable=disable or _QUIET, **kwargs)
