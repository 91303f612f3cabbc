"""Moved to :mod:`jackdem.dem.kit.provenance` (the persistence and run kit); this name is the
same module, so documented imports such as ``jackdem.dem.provenance`` keep working."""
import sys

from .kit import provenance as _moved

sys.modules[__name__] = _moved
