"""``python -m graspkit.train [overrides] [-m]`` (also under ``torchrun ... -m graspkit.train``):
exactly ``graspkit train ...``, errors reported as one line like the CLI."""

import sys

from graspkit.cli import main

if __name__ == "__main__":
    sys.exit(main(["train", *sys.argv[1:]]))
