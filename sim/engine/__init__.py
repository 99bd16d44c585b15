"""The simulation engine: numba kernels, the generated phase loops, and the driver."""
