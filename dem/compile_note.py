"""Moved to :mod:`jackdem.dem.kit.compile_note` (the persistence and run kit); this name is the
same module, so documented imports such as ``jackdem.dem.compile_note`` keep working."""
import sys

from .kit import compile_note as _moved

sys.modules[__name__] = _moved
