"""`GraspSet`: N parallel-jaw grasps as canonical gripper poses in one named frame.

See :mod:`graspkit.core.gripper` for the canonical gripper frame (``+z`` approach,
``+x`` closing from ``P1`` to ``P2``, origin at the hand base).

Symmetry: a parallel-jaw grasp equals itself rotated by 180 degrees about its approach
axis (the fingers swap: ``x -> -x``, ``y -> -y``, ``P1 <-> P2``).
:meth:`GraspSet.swap_fingers` applies it and :func:`grasp_pose_errors` can compare
modulo it, explicitly.
"""

from __future__ import annotations

from dataclasses import KW_ONLY, InitVar, dataclass, field, replace
from typing import Any

import numpy as np

from graspkit.core import se3
from graspkit.core.arrays import Array, as_float_array, is_torch, namespace, to_numpy
from graspkit.core.checks import check_finite, check_pose, check_same_length, check_shape, check_widths
from graspkit.core.errors import FrameError, InputTypeError, ShapeError
from graspkit.core.gripper import ParallelJawGripper


@dataclass(frozen=True, eq=False)
class GraspSet:
    """N grasps, validated on construction.

    Attributes:
        poses: ``(N, 4, 4)`` ``T_frame_from_gripper`` (canonical gripper frame), metres.
        widths: ``(N,)`` contact-to-contact opening, metres, ``>= 0`` (and ``<= gripper.max_width``
            when ``gripper`` is given).
        frame: name of the frame the poses are in, e.g. ``"camera"`` (OpenCV) or ``"base"``.
        scores: ``(N,)`` confidence, or ``None`` for unscored grasps.
        contacts: ``(N, 2, 3)`` contact points ``[P1, P2]`` in ``frame``, or ``None``.
        gripper: gripper the grasps are for (used for the width bound), or ``None``.
        validate: keyword-only, default ``True``: run every check below. ``False`` is the
            *trusted* path for arrays the caller vouches for (e.g. a codec's output, built from
            validated fields, or a rigid transform of a validated set): the arrays are only
            converted to one float backend, nothing is checked, so invalid input is *not*
            caught. The resulting object is indistinguishable from a validated one; methods
            that build a new set (``subset``, ``with_scores``, ...) validate it again unless
            noted.

    Raises:
        ShapeError, NonFiniteError, NotARotationError, WidthError: on invalid input (only with
            ``validate=True``).

    Example:
        >>> import numpy as np
        >>> g = GraspSet(poses=np.eye(4)[None], widths=np.array([0.04]), frame="base")
        >>> len(g)
        1
    """

    poses: Array
    widths: Array
    frame: str
    scores: Array | None = None
    contacts: Array | None = None
    gripper: ParallelJawGripper | None = field(default=None)
    _: KW_ONLY
    validate: InitVar[bool] = True

    def __post_init__(self, validate: bool) -> None:
        poses = as_float_array(self.poses, name="poses")
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "widths", as_float_array(self.widths, like=poses, name="widths"))
        if self.scores is not None:
            object.__setattr__(self, "scores", as_float_array(self.scores, like=poses, name="scores"))
        if self.contacts is not None:
            object.__setattr__(self, "contacts", as_float_array(self.contacts, like=poses, name="contacts"))
        if self.gripper is not None and not isinstance(self.gripper, ParallelJawGripper):
            raise InputTypeError(f"gripper: expected a ParallelJawGripper or None, got {type(self.gripper).__name__}")
        if validate:
            self._validate(poses)

    def _validate(self, poses: Array) -> None:
        if not isinstance(self.frame, str) or not self.frame:
            raise FrameError(f"frame: expected a non-empty frame name, got {self.frame!r}")
        check_pose(poses, "poses", batch_ndim=1)
        check_shape(self.widths, (), "widths", batch_ndim=1)
        check_same_length("poses", poses, "widths", self.widths)
        check_finite(self.widths, "widths")
        g = self.gripper
        check_widths(self.widths, "widths", max_width=g and g.max_width, gripper_name=g.name if g else "")
        if self.scores is not None:
            check_shape(self.scores, (), "scores", batch_ndim=1)
            check_same_length("poses", poses, "scores", self.scores)
            check_finite(self.scores, "scores")
        if self.contacts is not None:
            check_shape(self.contacts, (2, 3), "contacts", batch_ndim=1)
            check_same_length("poses", poses, "contacts", self.contacts)
            check_finite(self.contacts, "contacts")

    # ------------------------------------------------------------------ basics
    def __len__(self) -> int:
        return int(self.poses.shape[0])

    def __repr__(self) -> str:
        backend = "torch" if is_torch(self.poses) else "numpy"
        return f"GraspSet(n={len(self)}, frame={self.frame!r}, {backend} {self.poses.dtype})"

    @property
    def rotations(self) -> Array:
        """``(N, 3, 3)`` rotation blocks."""
        return self.poses[:, :3, :3]

    @property
    def translations(self) -> Array:
        """``(N, 3)`` hand-base origins, metres."""
        return self.poses[:, :3, 3]

    @property
    def closing(self) -> Array:
        """``(N, 3)`` unit closing directions (gripper ``+x``), P1 -> P2."""
        return self.poses[:, :3, 0]

    @property
    def approach(self) -> Array:
        """``(N, 3)`` unit approach directions (gripper ``+z``)."""
        return self.poses[:, :3, 2]

    def contact_points(self, gripper: ParallelJawGripper | None = None) -> Array:
        """``(N, 2, 3)`` contacts ``[P1, P2]`` on the contact baseline (from the poses and widths)."""
        g = self._gripper(gripper)
        return g.contact_points(self.poses, self.widths)

    def centers(self, gripper: ParallelJawGripper | None = None) -> Array:
        """``(N, 3)`` midpoints of the contact baseline."""
        g = self._gripper(gripper)
        return self.translations + g.contact_depth * self.approach

    def _gripper(self, gripper: ParallelJawGripper | None) -> ParallelJawGripper:
        if gripper is not None:
            return gripper
        return self.gripper if self.gripper is not None else ParallelJawGripper.panda()

    # ------------------------------------------------------------------ transforms
    def transformed(self, T_target_from_source: Array, target_frame: str) -> GraspSet:
        """The same grasps expressed in ``target_frame``; ``T_target_from_source`` is ``(4, 4)``
        and maps this set's frame into the target frame.

        ``T`` is validated; the result is not validated again (a rigid transform of a valid set
        is valid: rotations stay orthonormal to rounding, widths are unchanged)."""
        T = as_float_array(T_target_from_source, like=self.poses)
        check_pose(T, "T_target_from_source", batch_ndim=0)
        contacts = None if self.contacts is None else se3.transform_points(T, self.contacts)
        return replace(
            self, poses=se3.pose_compose(T, self.poses), frame=target_frame, contacts=contacts, validate=False
        )

    def swap_fingers(self) -> GraspSet:
        """Rotate every grasp 180 degrees about its approach axis: ``x -> -x``, ``y -> -y``,
        contacts swapped. Physically the same grasp."""
        xp = namespace(self.poses)
        flip = as_float_array(np.diag([-1.0, -1.0, 1.0, 1.0]), like=self.poses)
        contacts = None if self.contacts is None else xp.flip(self.contacts, axis=1)
        return replace(self, poses=xp.matmul(self.poses, flip), contacts=contacts)

    def subset(self, index: Any) -> GraspSet:
        """Grasps selected by an integer index array, slice or boolean mask."""

        def take(a):
            return None if a is None else a[index]

        return replace(
            self,
            poses=self.poses[index],
            widths=self.widths[index],
            scores=take(self.scores),
            contacts=take(self.contacts),
        )

    def with_scores(self, scores: Array) -> GraspSet:
        return replace(self, scores=scores)

    def numpy(self) -> GraspSet:
        """Copy with numpy arrays."""

        def conv(a):
            return None if a is None else to_numpy(a)

        return replace(
            self,
            poses=conv(self.poses),
            widths=conv(self.widths),
            scores=conv(self.scores),
            contacts=conv(self.contacts),
        )

    def torch(self, device: Any = None, dtype: Any = None) -> GraspSet:
        """Copy with torch tensors."""
        import torch

        def conv(a):
            return (
                None
                if a is None
                else torch.as_tensor(to_numpy(a) if not is_torch(a) else a, device=device, dtype=dtype)
            )

        return replace(
            self,
            poses=conv(self.poses),
            widths=conv(self.widths),
            scores=conv(self.scores),
            contacts=conv(self.contacts),
        )

    @staticmethod
    def concatenate(sets: list[GraspSet]) -> GraspSet:
        """Concatenate sets that share a frame (scores/contacts kept only if all have them)."""
        if not sets:
            raise ShapeError("concatenate: need at least one GraspSet")
        frames = {s.frame for s in sets}
        if len(frames) != 1:
            raise FrameError(f"concatenate: GraspSets are in different frames {sorted(frames)}")
        xp = namespace(sets[0].poses)

        def cat(attr):
            vals = [getattr(s, attr) for s in sets]
            return None if any(v is None for v in vals) else xp.concat(vals, axis=0)

        return replace(
            sets[0], poses=cat("poses"), widths=cat("widths"), scores=cat("scores"), contacts=cat("contacts")
        )


def grasp_pose_errors(a: GraspSet, b: GraspSet, *, symmetric: bool = True) -> tuple[Array, Array, Array]:
    """Per-grasp differences between two equally long sets in the same frame.

    Args:
        a, b: GraspSets of equal length and frame.
        symmetric: if True, each grasp of ``b`` is also compared with its finger-swapped
            twin and the smaller rotation error is kept (the translation and width are
            unaffected by the swap, since the swap rotates about the approach axis
            through the hand-base origin).

    Returns:
        ``(translation_error (N,) m, rotation_error (N,) rad, width_error (N,) m)``.
    """
    if a.frame != b.frame:
        raise FrameError(f"grasp_pose_errors: frames differ ({a.frame!r} vs {b.frame!r})")
    if len(a) != len(b):
        raise ShapeError(f"grasp_pose_errors: lengths differ ({len(a)} vs {len(b)})")
    xp = namespace(a.poses)
    dt = se3.vector_norm(a.translations - b.translations)
    dr = se3.rotmat_geodesic_angle(a.rotations, b.rotations)
    if symmetric:
        dr = xp.minimum(dr, se3.rotmat_geodesic_angle(a.rotations, b.swap_fingers().rotations))
    dw = xp.abs(a.widths - b.widths)
    return dt, dr, dw
