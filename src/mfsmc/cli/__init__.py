"""The ``mfsmc`` command line: it parses arguments and dispatches, nothing more."""

from mfsmc.cli.main import cli, main

__all__ = ["cli", "main"]
