"""Errors raised by the DEM core."""


class SimulationError(RuntimeError):
    """A run that cannot go on: blow-up (NaN, exploding velocity, escaped particle) or a
    timestep above the stability bound. The message says where (step, particle) and why."""
