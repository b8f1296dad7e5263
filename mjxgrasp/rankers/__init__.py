"""Rankers that learn from labelled trials: shape templates and their library (seed 001)."""
