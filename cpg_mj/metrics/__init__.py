"""Metrics from recordings: stability, energy, speed, footfalls, confidence intervals."""
