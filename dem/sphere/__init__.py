"""jackdem's 3D sphere engine (issue 43, first slice): PFC3D's linear law between spheres
and plane walls, gravity, local damping, a Verlet pair list with shear history. The same
habits as the 2D disc engine (:mod:`jackdem.dem`): state as arrays, whole step loops in
njit, sums independent of the thread count, blow-ups that say where."""
from .simulation import SphereSimulation

__all__ = ["SphereSimulation"]
