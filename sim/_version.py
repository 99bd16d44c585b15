"""The simulator's version (its own, recorded in every tissue's meta)."""

__version__ = "0.2.0"
