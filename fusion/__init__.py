"""Numerical core: MCRA, strapdown INS, filter, pipeline, simulator, metrics. No I/O, no clocks."""
