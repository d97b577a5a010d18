"""`python -m exo4_sim.bringup` = `exo4-bringup`."""

import sys

from .cli import main

sys.exit(main())
