"""graspkit plugin: the L2G grasp representation ``{P1, P2, phi}`` (antoalli/L2G, GPNet conventions).

Registered as representation ``"l2g"`` through the ``graspkit`` entry-point group::

    import graspkit
    rep = graspkit.get_representation("l2g")
"""

from graspkit_l2g.codec import L2GAxes, L2GRepresentation, l2g_axes, l2g_phi_to_monograsp_cos

__all__ = ["L2GAxes", "L2GRepresentation", "l2g_axes", "l2g_phi_to_monograsp_cos"]
