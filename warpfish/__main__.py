"""``python -m warpfish ...``: the command line (:mod:`warpfish.cli`)."""

import sys

from .cli import main

sys.exit(main())
