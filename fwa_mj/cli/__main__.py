"""`python -m fwa_mj.cli`: the command line without the `fwa-mj` script's entry module."""

import sys

from fwa_mj.cli import main

sys.exit(main())
