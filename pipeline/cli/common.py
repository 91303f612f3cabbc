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


def _whole_number(text: str, low: int, expected: str, what: str = "") -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"must be >= {low}{what}, got {value}")
    return value


def positive_int(text: str) -> int:
    return _whole_number(text, 1, "a whole number")


def seed_int(text: str) -> int:
    """A random seed: a whole number >= 0 (numpy's generators take no negative seed)."""
    return _whole_number(text, 0, "a whole number >= 0", " (a seed)")


def count_int(text: str) -> int:
    """A count that may be 0 (off): a whole number >= 0."""
    return _whole_number(text, 0, "a whole number >= 0")


#: lab specimen sizes the command line accepts: 50 discs is the smallest that gives a
#: Mohr-Coulomb fit at all, and above 20,000 one evaluation takes hours on 2 cores
SPECIMEN_DISCS = (50, 20_000)


def specimen_discs(text: str) -> int:
    lo, hi = SPECIMEN_DISCS
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of discs, got {text!r}") \
            from None
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"{value} discs is out of range: allowed {lo}..{hi} "
                                         "(1600 is the size calibrations are judged at)")
    return value


def porosity_value(text: str) -> float:
    """A 2D porosity the generator can pack (SoilSample's range)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.08 <= value <= 0.5:
        raise argparse.ArgumentTypeError(f"{value!r} is out of range: allowed 0.08..0.5 (a "
                                         "2D void fraction; 0.18 is the default)")
    return value


def add_executor_options(parser, what: str) -> None:
    """``--workers`` and ``--scheduler``: the local process pool or a Dask cluster."""
    parser.add_argument("--workers", type=positive_int, default=None,
                        help=f"parallel {what} (default: all cores, at least 4)")
    parser.add_argument("--scheduler", default=None, metavar="ADDR|local",
                        help="Dask scheduler address or 'local' (default: local process pool)")
