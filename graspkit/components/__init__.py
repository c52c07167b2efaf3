"""Torch components of graspkit's pipelines: detectors, normal sources, keypoint crops, geometry heads
and their losses.

Each component module is registered by a built-in plugin module (``graspkit.builtin.*``) through the
same hooks a third-party package would use; nothing here imports the registry.
"""
