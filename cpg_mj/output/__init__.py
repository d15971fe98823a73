"""Outputs: plots, offscreen rendering and videos, provenance, run folders."""
