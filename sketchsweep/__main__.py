"""``python -m sketchsweep``."""

import sys

from sketchsweep.cli import main

sys.exit(main())
