"""The simulator's version (its own, recorded in every tissue's meta)."""

__version__ = "0.3.0"  # 0.3: the half-edge kernel (same physics, tissues no longer byte-identical to 0.2)
