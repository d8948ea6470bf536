"""The simulated robot package: plant integrator, sim node, offline runner, recorder, analysis."""
