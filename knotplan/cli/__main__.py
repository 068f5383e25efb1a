"""``python -m knotplan.cli``: the same command line as ``knotplan``."""

import sys

from knotplan.cli.app import main

sys.exit(main())
