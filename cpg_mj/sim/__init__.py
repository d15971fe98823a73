"""Simulation: CPG network -> leg mapping -> MuJoCo, batched, recorded."""
