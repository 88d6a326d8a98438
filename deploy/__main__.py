"""``python -m deploy``: see :mod:`deploy.cli`."""

import sys

from deploy.cli import main

if __name__ == "__main__":  # a spawned child (the flight log) imports this module too
    sys.exit(main())
