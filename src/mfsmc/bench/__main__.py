"""``python -m mfsmc.bench``: the same as ``mfsmc bench``."""

from mfsmc.cli import main

if __name__ == "__main__":
    main(["bench"])
