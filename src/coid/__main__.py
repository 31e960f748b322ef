"""``python -m coid``: the same as the ``coid`` command."""

import sys

from coid.cli import main

sys.exit(main())
