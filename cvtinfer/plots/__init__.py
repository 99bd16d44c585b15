"""Figures: the analysis overlay."""
