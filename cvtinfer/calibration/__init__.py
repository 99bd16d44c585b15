"""Building calibration libraries: grids of simulated tissues measured like images."""
