"""Parallel-jaw gripper geometry (a parameter everywhere, never a hidden constant).

Canonical gripper frame (the frame :class:`~graspkit.core.grasps.GraspSet` poses put
the gripper in; ACRONYM / Contact-GraspNet convention for the Franka Panda hand):

    * origin at the hand base (flange side of the palm);
    * ``+z`` = approach direction, towards the object;
    * ``+x`` = closing direction, from contact ``P1`` towards contact ``P2``;
    * ``+y = z x x`` (right-handed).

The two finger-pad contact points of a grasp of opening width ``w`` lie on the
*contact baseline*, ``contact_depth`` along ``+z``:
``P1 = (-w/2, 0, contact_depth)`` and ``P2 = (+w/2, 0, contact_depth)``.
Widths are contact-to-contact distances in metres, ``0 <= w <= max_width``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from graspkit.core.arrays import Array, as_float_array, namespace
from graspkit.core.checks import check_shape

if TYPE_CHECKING:  # pragma: no cover
    import trimesh


class Box(BaseModel):
    """An axis-aligned box in the gripper frame: ``extents`` (m) centred at ``center`` (m)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    name: str
    extents: tuple[float, float, float]
    center: tuple[float, float, float]

    @property
    def transform(self) -> np.ndarray:
        """``(4, 4)`` ``T_gripper_from_box``."""
        T = np.eye(4)
        T[:3, 3] = self.center
        return T


class ParallelJawGripper(BaseModel):
    """Geometry of a two-finger parallel-jaw gripper in the canonical frame (metres).

    Defaults are the Franka Panda hand: contact baseline 0.1034 m along the approach,
    maximum opening 0.08 m, fingertips at 0.1122 m, finger bases at 0.0584 m.

    Example:
        >>> g = ParallelJawGripper.panda()
        >>> g.contact_depth, g.max_width
        (0.1034, 0.08)
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = "panda"
    max_width: float = Field(0.08, gt=0, description="maximum contact-to-contact opening, m")
    contact_depth: float = Field(0.1034, gt=0, description="z of the contact baseline in the gripper frame, m")
    fingertip_depth: float = Field(0.1122, gt=0, description="z of the fingertips, m")
    finger_base_depth: float = Field(0.0584, ge=0, description="z where the fingers leave the palm, m")
    finger_thickness: float = Field(0.018, gt=0, description="finger size along x (closing), m")
    finger_breadth: float = Field(0.02, gt=0, description="finger size along y, m")
    palm_length: float = Field(0.204, gt=0, description="palm size along x, m")
    palm_breadth: float = Field(0.063, gt=0, description="palm size along y, m")

    @model_validator(mode="after")
    def _ordered(self) -> ParallelJawGripper:
        if not (self.finger_base_depth < self.contact_depth <= self.fingertip_depth):
            raise ValueError(
                "need finger_base_depth < contact_depth <= fingertip_depth, got "
                f"{self.finger_base_depth}, {self.contact_depth}, {self.fingertip_depth}"
            )
        if self.palm_length < self.max_width + 2 * self.finger_thickness:
            raise ValueError("palm_length must cover max_width plus both fingers")
        return self

    @classmethod
    def panda(cls) -> ParallelJawGripper:
        """The Franka Panda hand (the default)."""
        return cls()

    # ------------------------------------------------------------------ geometry
    def contact_points_local(self, widths: Array) -> Array:
        """``(..., 2, 3)`` contacts ``[P1, P2]`` in the gripper frame for widths ``(...)``."""
        widths = as_float_array(widths)
        xp = namespace(widths)
        zero = xp.zeros_like(widths)
        depth = zero + self.contact_depth
        p1 = xp.stack([-widths / 2.0, zero, depth], axis=-1)
        p2 = xp.stack([widths / 2.0, zero, depth], axis=-1)
        return xp.stack([p1, p2], axis=-2)

    def contact_points(self, poses: Array, widths: Array) -> Array:
        """``(..., 2, 3)`` contacts ``[P1, P2]`` in the poses' frame.

        Args:
            poses: ``(..., 4, 4)`` gripper poses ``T_frame_from_gripper``.
            widths: ``(...)`` opening widths, m.
        """
        check_shape(poses, (4, 4), "poses")
        xp = namespace(poses)
        R = poses[..., :3, :3]
        t = poses[..., :3, 3]
        centre = t + self.contact_depth * R[..., :, 2]
        half = (as_float_array(widths, like=poses) / 2.0)[..., None] * R[..., :, 0]
        return xp.stack([centre - half, centre + half], axis=-2)

    def collision_boxes(self, width: float | None = None) -> list[Box]:
        """Palm and two fingers as boxes, fingers' inner faces at ``x = +-width/2``
        (default: fully open)."""
        w = self.max_width if width is None else float(width)
        if not 0.0 <= w <= self.max_width:
            from graspkit.core.errors import WidthError

            raise WidthError(f"width: {w} outside [0, {self.max_width}] for gripper {self.name!r}")
        finger_len = self.fingertip_depth - self.finger_base_depth
        zc = self.finger_base_depth + finger_len / 2.0
        xo = w / 2.0 + self.finger_thickness / 2.0
        fingers = (self.finger_thickness, self.finger_breadth, finger_len)
        return [
            Box(
                name="palm",
                extents=(self.palm_length, self.palm_breadth, self.finger_base_depth),
                center=(0.0, 0.0, self.finger_base_depth / 2.0),
            ),
            Box(name="finger_1", extents=fingers, center=(-xo, 0.0, zc)),
            Box(name="finger_2", extents=fingers, center=(xo, 0.0, zc)),
        ]

    def collision_mesh(self, width: float | None = None) -> trimesh.Trimesh:
        """Watertight trimesh of the palm and fingers at opening ``width`` (gripper frame)."""
        import trimesh

        parts = [trimesh.creation.box(extents=b.extents, transform=b.transform) for b in self.collision_boxes(width)]
        return trimesh.util.concatenate(parts)
