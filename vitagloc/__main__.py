"""`python -m vitagloc` runs the command line."""

import sys

from vitagloc.cli import main

sys.exit(main())
