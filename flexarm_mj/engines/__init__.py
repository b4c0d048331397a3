"""Simulation engines; each returns a :class:`flexarm_mj.result.SimResult`."""
