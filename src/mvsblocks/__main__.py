"""``python -m mvsblocks``: the same as the ``mvsblocks`` console script."""

import sys

from mvsblocks.apps.cli import main

sys.exit(main())
