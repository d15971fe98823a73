"""Scores, the evaluation configuration and the evaluation of modes."""
