"""Physics of the simulated world: brush tire, single-wheel dynamics, multibody world."""
