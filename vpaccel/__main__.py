"""``python -m vpaccel`` is the ``vpaccel`` command."""

import sys

from .cli import main

sys.exit(main())
