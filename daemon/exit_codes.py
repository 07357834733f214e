"""Exit statuses of the command line (BSD sysexits), named once for every command."""

EX_OK = 0
EX_USAGE = 64  # bad command-line arguments
EX_DATAERR = 65  # bad input data (dataset, recording)
EX_UNAVAILABLE = 69  # a zenoh endpoint or router cannot be reached
EX_SOFTWARE = 70  # the bench's daemon failed
EX_CANTCREAT = 73  # an output cannot be written
EX_CONFIG = 78  # bad configuration; systemd does not restart on it
