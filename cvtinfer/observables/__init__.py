"""Observables of a polygon network: shape index statistics, side numbers, Delta_CVT, E_q."""
