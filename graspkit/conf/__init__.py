"""Packaged Hydra primary configs (``pkg://graspkit.conf``). Slot groups are filled from the
plugin registry at start-up (see :mod:`graspkit.config.store`)."""
