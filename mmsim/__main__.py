"""`python -m mmsim`: the same as the `mmsim` command."""

import sys

from mmsim.cli import main

sys.exit(main())
