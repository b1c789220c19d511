"""Controller blocks (ILC/NILC, velocity estimation, RLS, fuzzy supervisors, safety).

The blocks arrive with the co-simulation master and the studies; this package holds them.
"""
