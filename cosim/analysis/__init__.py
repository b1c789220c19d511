"""Linearised analysis of the compiled models and ILC convergence checks."""
