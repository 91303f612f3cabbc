"""Moved to :mod:`jackdem.dem.kit.atomic` (the persistence and run kit); this name is the
same module, so documented imports such as ``jackdem.dem.atomic`` keep working."""
import sys

from .kit import atomic as _moved

sys.modules[__name__] = _moved
