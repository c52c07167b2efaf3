"""Field roles: what a representation's field *is* to the components of a pipeline.

A :class:`~graspkit.core.FieldSpec` may carry one of these roles; components declare the roles
they provide (:mod:`graspkit.core.interfaces`), so a pipeline covers a representation's fields
without knowing their names.
"""

from __future__ import annotations

FIELD_ROLES: dict[str, str] = {
    "keypoint": "pixel (u, v) of the visible contact P1, px, shape (2,) — provided by a Detector",
    "closing_direction": (
        "unit closing direction from P1 towards P2 in the camera frame, = minus the outward surface "
        "normal at the keypoint (MonoGraspNet's n_x = -v*), shape (3,) — provided by a NormalSource"
    ),
    "depth": "camera-frame z of P1, m, scalar",
    "width": "contact-to-contact opening, m, scalar in [0, gripper.max_width]",
    "angle": "an angle in [0, pi], rad, scalar",
}
"""Roles a :class:`~graspkit.core.FieldSpec` may declare, with their meaning, unit and shape.

Only ``keypoint`` and ``closing_direction`` are provided by components other than the head;
``depth`` / ``width`` / ``angle`` tell a head how to parameterise its output (a softplus depth, a
sigmoid width bounded by the gripper, an angle in ``[0, pi]``) without knowing field names."""

__all__ = ["FIELD_ROLES"]
