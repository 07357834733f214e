"""One module per ``aided-ins`` subcommand (see daemon/cli.py)."""
