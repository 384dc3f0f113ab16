"""``python -m jerkocp``: the same command line as the ``jerkocp`` script."""

import sys

from .cli import main

sys.exit(main())
