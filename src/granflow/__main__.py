"""``python -m granflow``: the same command as the ``granflow`` console script."""

import sys

from granflow.cli import main

if __name__ == "__main__":
    sys.exit(main())
