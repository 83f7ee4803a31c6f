"""``python -m stratxplore.cli``: the same command line (what ``torchrun -m`` launches)."""

import sys

from .main import main

sys.exit(main())
