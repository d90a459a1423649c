"""``python -m mfsmc``: the same as the ``mfsmc`` command."""

from mfsmc.cli import main

main()
