"""Torch components of graspkit's pipelines: detectors, normal sources, keypoint crops, geometry heads
and their losses.

Component modules do not register themselves: the built-in plugin modules (``graspkit.builtin.*``)
register them through the same hooks a third-party package would use.
"""
