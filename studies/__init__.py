"""Runnable studies; each writes figures and a machine-readable summary.json."""
