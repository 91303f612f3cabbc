"""Moved to :mod:`jackdem.dem.kit.lock` (the persistence and run kit); this name is the
same module, so documented imports such as ``jackdem.dem.lock`` keep working."""
import sys

from .kit import lock as _moved

sys.modules[__name__] = _moved
