"""Inference from a calibration library: the library, its model card, the fitted model."""
