"""Shipped calibration libraries (CSV tables + JSON model cards), installed as package data."""
