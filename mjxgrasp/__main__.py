"""``python -m mjxgrasp`` = the ``mjxgrasp`` command."""

import sys

from .cli import main

sys.exit(main())
