"""graspkit plugin: the MonoGraspNet grasp representation ``{n_x, p, d, w, phi}``.

Registered as ``"monograsp"`` through the ``graspkit`` entry-point group
(``graspkit_monograsp.plugin``); ``graspkit.get_representation("monograsp")`` builds it.
"""

from graspkit_monograsp.codec import MonoGraspRepresentation

__all__ = ["MonoGraspRepresentation"]
