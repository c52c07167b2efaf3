"""``python -m graspkit.train [overrides] [-m]`` (also under ``torchrun ... -m graspkit.train``)."""

from graspkit.train.app import main

if __name__ == "__main__":
    main()
