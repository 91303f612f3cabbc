"""Moved to :mod:`jackdem.dem.kit.journal` (the persistence and run kit); this name is the
same module, so documented imports such as ``jackdem.dem.journal`` keep working."""
import sys

from .kit import journal as _moved

sys.modules[__name__] = _moved
