"""``python -m spinal_hw.cli``: the ``spinal-hw`` command."""

import sys

from . import main

sys.exit(main())
