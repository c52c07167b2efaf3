"""Hydra applications behind the ``graspkit`` CLI (thin: compose, validate, call the library)."""
