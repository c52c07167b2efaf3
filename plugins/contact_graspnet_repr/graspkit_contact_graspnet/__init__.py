"""graspkit plugin: the Contact-GraspNet grasp representation ``{P1, n_x, n_z, w}`` (camera frame).

Registered as ``contact_graspnet`` through the ``graspkit`` entry-point group::

    import graspkit
    rep = graspkit.get_representation("contact_graspnet")

:mod:`graspkit_contact_graspnet.reference` holds a slow per-grasp reference of the codec.
"""

from graspkit_contact_graspnet.codec import (
    CGN_PUBLIC_OFFSET_BINS,
    ContactGraspNetRepresentation,
    bin_to_width,
    width_bin_centers,
    width_bin_edges,
    width_to_bin,
)

__all__ = [
    "CGN_PUBLIC_OFFSET_BINS",
    "ContactGraspNetRepresentation",
    "bin_to_width",
    "width_bin_centers",
    "width_bin_edges",
    "width_to_bin",
]
