"""``python -m vrs_symbolic.cli``: the ``vrs`` command."""

import sys

from vrs_symbolic.cli import main

sys.exit(main())
