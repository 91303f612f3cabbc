"""What the jackdem sub-commands share: the help formatter, whole-number options and
the executor options."""
from __future__ import annotations

import argparse


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Append ``(default: X)`` only where the help text does not state its default itself
    and there is a value to show (``None`` means "see the text", not a value)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default is None or isinstance(action.default, bool):
            return text  # a flag's "(default: False)" says nothing
        return super()._get_help_string(action)


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def add_executor_options(parser, what: str) -> None:
    """``--workers`` and ``--scheduler``: the local process pool or a Dask cluster."""
    parser.add_argument("--workers", type=positive_int, default=None,
                        help=f"parallel {what} (default: all cores, at least 4)")
    parser.add_argument("--scheduler", default=None, metavar="ADDR|local",
                        help="Dask scheduler address or 'local' (default: local process pool)")
