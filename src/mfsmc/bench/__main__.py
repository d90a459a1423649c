"""``python -m mfsmc.bench [OPTIONS]``: the same as ``mfsmc bench [OPTIONS]``."""

import sys

from mfsmc.cli import main

if __name__ == "__main__":
    main(["bench", *sys.argv[1:]])
