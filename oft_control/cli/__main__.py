"""``python -m oft_control.cli``: the ``oft`` command."""

import sys

from . import main

sys.exit(main())
