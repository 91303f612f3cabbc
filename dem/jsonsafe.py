"""Moved to :mod:`jackdem.dem.kit.jsonsafe` (the persistence and run kit); this name is the
same module, so documented imports such as ``jackdem.dem.jsonsafe`` keep working."""
import sys

from .kit import jsonsafe as _moved

sys.modules[__name__] = _moved
