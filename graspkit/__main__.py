"""``python -m graspkit <app> ...``: the same command line as the ``graspkit`` script."""

import sys

from graspkit.cli import main

sys.exit(main())
