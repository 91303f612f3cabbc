"""jackdem's 2D discrete-element core (Numba).

Discs with linear / linear-contact-bond / rolling-resistance contacts (PFC names), rigid
line-segment walls in groups with servo control, gravity, local damping, Verlet lists with
contact history, checkpoints and sample generation. Knows nothing about soils or piles.
"""
from .errors import SimulationError
from .materials import Material, Materials
from .simulation import Simulation
from .state import FIX_SPIN, FIX_X, FIX_Y, Contacts, Particles, Walls

__all__ = ["Material", "Materials", "Simulation", "SimulationError", "Particles", "Walls",
           "Contacts", "FIX_X", "FIX_Y", "FIX_SPIN"]
