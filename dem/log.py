"""Moved to :mod:`jackdem.dem.kit.log` (the persistence and run kit); this name is the
same module, so documented imports such as ``jackdem.dem.log`` keep working."""
import sys

from .kit import log as _moved

sys.modules[__name__] = _moved
