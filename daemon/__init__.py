"""The shell around the fusion core: configuration, service loop, zenoh, recording, command line."""

import os

# The fusion core's matrices are 18 x 18 at most, which OpenBLAS multiplies on one thread
# whatever it may use; its worker threads, started with numpy, only spin (on two cores ~70 ms
# of CPU per command, the replay's start-up). Set before numpy is imported; a value the user
# gave is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
