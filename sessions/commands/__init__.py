"""One module per ``touch-emotion`` subcommand (discovered by ``sessions.cli``)."""
