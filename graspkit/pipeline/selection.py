"""Grasp selection against known and predicted geometry: the table plane and the predicted contacts.

An RGB pipeline knows the camera pose ``T_base_from_cam`` and the platform plane (base frame:
``{X : n . X = h}``, normal ``n`` pointing up, height ``h`` m, ``h = 0`` for generated scenes), so two
exact checks can reject grasps before ranking, as Contact-GraspNet rejects grasps that collide with
its point cloud:

* **table**: the open hand (palm and both fingers of ``ParallelJawGripper.collision_boxes`` at
  ``opening``) must stay above the plane at the grasp pose and along the approach back to the
  pre-grasp pose ``pregrasp_offset`` m behind it. For a box with centre ``c``, axes ``R`` and
  extents ``e`` the lowest point's height is ``n . c - sum_i |n . R_i| e_i / 2``, and along the
  approach the centre moves linearly, so the two end poses decide (exact, no sampling).
* **cloud**: no predicted contact point (``P1`` and ``P2`` of every detection of the image, the
  pipeline's sparse point cloud of the object surfaces) may lie inside the open hand's boxes swept
  from the grasp pose back to the pre-grasp pose, apart from the grasp's own two contacts (which
  lie between the fingers by design).
* **height**: the detection's own surface point (its keypoint back-projected at its predicted
  depth, the fields of roles ``keypoint`` and ``depth``) must stand more than ``min_height`` above
  the plane: a detection on the bare table is no grasp.
* **depth**: the predicted depth map of a dense head, back-projected (:func:`surface_points`) and
  kept where it stands more than ``min_height`` above the plane, is the predicted surface of the
  objects. No such point may lie inside the swept open hand, and at least ``min_support`` of them
  must lie in the closing region between the open fingers at the grasp pose
  (:func:`closing_region_counts`): a grasp with nothing predicted between its fingers closes on air.

The open hand translates along its own approach axis ``z`` from the pre-grasp pose to the grasp
pose, so every box sweeps exactly a box: the same ``x, y`` extents, ``z`` extent grown by
``pregrasp_offset`` and centre moved ``pregrasp_offset / 2`` back along ``-z`` (exact, no sampling).

:func:`table_plane_depth` gives the plane's camera ``z``-depth at pixels in closed form (the context
a network can take as input): with ``r = K^-1 [u, v, 1]^T`` (``r_z = 1``) and the camera centre
``c`` and rotation ``R`` of ``T_base_from_cam``, the ray ``c + t R r`` meets the plane at
``t = (h - n . c) / (n . R r)``, and ``t`` is the depth; ``0`` where the ray does not meet the plane
in front of the camera.
"""

from __future__ import annotations

import itertools

import numpy as np

from graspkit.core import CameraIntrinsics, GraspSet, ParallelJawGripper, se3
from graspkit.core.checks import check_shape
from graspkit.core.errors import ConfigError, FrameError

__all__ = [
    "CHECK_NAMES",
    "COLLISION_CHECKS",
    "closing_region_counts",
    "cloud_collision_counts",
    "cloud_collision_mask",
    "other_contact_counts",
    "parse_collision_check",
    "surface_points",
    "table_collision_mask",
    "table_plane_depth",
]

CHECK_NAMES = ("table", "cloud", "height", "depth")
"""The checks ``collision_check`` joins with ``+`` (module docstring), in this order."""
COLLISION_CHECKS = ("none", *("+".join(c) for r in range(1, 5) for c in itertools.combinations(CHECK_NAMES, r)))
"""Every value of the pipeline's ``collision_check`` option: ``none`` or checks joined by ``+`` in
the order of :data:`CHECK_NAMES` (e.g. ``table+height``)."""


def parse_collision_check(value: str) -> tuple[str, ...]:
    """The checks named by a ``collision_check`` value (``()`` for ``none``).

    Raises:
        ConfigError: not ``none`` nor :data:`CHECK_NAMES` joined by ``+`` in that order.
    """
    if value not in COLLISION_CHECKS:
        raise ConfigError(
            f"collision_check: {value!r} is not 'none' nor checks of {list(CHECK_NAMES)} joined by '+' in that "
            "order (e.g. 'table+height')"
        )
    return () if value == "none" else tuple(value.split("+"))


def table_plane_depth(
    intrinsics: CameraIntrinsics,
    T_base_from_cam: np.ndarray,
    platform_normal: np.ndarray = (0.0, 0.0, 1.0),
    height: float = 0.0,
    pixels: np.ndarray | None = None,
) -> np.ndarray:
    """Camera ``z``-depth (m) of the platform plane at ``pixels (..., 2)`` ``(u, v)``, or at every
    pixel ``(H, W)`` when ``pixels`` is None; ``0`` where the pixel's ray misses the plane in front
    of the camera (module docstring)."""
    T = np.asarray(T_base_from_cam, dtype=np.float64)
    check_shape(T, (4, 4), "T_base_from_cam", batch_ndim=0)
    n = np.asarray(platform_normal, dtype=np.float64)
    if pixels is None:
        rays = intrinsics.pixel_rays()
    else:
        px = np.asarray(pixels, dtype=np.float64)
        check_shape(px, (2,), "pixels")
        rays = np.stack([(px[..., 0] - intrinsics.cx) / intrinsics.fx, (px[..., 1] - intrinsics.cy) / intrinsics.fy,
                         np.ones(px.shape[:-1])], axis=-1)  # fmt: skip
    c, R = T[:3, 3], T[:3, :3]
    along = rays @ (R.T @ n)  # n . R r
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (float(height) - n @ c) / along
    return np.where(np.isfinite(t) & (t > 0), t, 0.0)


def _box_frames(grasps: GraspSet, gripper: ParallelJawGripper, opening: float) -> tuple[np.ndarray, ...]:
    """Box centres ``(N, B, 3)`` (base frame), the grasp rotations ``(N, 3, 3)``, half extents ``(B, 3)``."""
    from graspkit.data.labels import posed_gripper_boxes

    poses = np.asarray(grasps.poses, dtype=np.float64)
    centres, half = posed_gripper_boxes(poses, np.full(len(grasps), float(opening)), gripper)
    return centres, poses[:, :3, :3], half


def table_collision_mask(
    grasps: GraspSet,
    gripper: ParallelJawGripper,
    *,
    platform_normal: np.ndarray = (0.0, 0.0, 1.0),
    height: float = 0.0,
    opening: float | None = None,
    pregrasp_offset: float = 0.05,
    tolerance: float = 0.0,
) -> np.ndarray:
    """``(N,)`` bool: the open hand of grasp ``i`` (base frame) dips more than ``tolerance`` m below
    the platform plane at the grasp pose or at the pre-grasp pose (module docstring)."""
    if grasps.frame != "base":
        raise FrameError(f"table_collision_mask: grasps must be in the base frame, got {grasps.frame!r}")
    if pregrasp_offset < 0:
        raise ConfigError(f"pregrasp_offset: must be >= 0 m, got {pregrasp_offset}")
    if not len(grasps):
        return np.zeros(0, dtype=bool)
    from graspkit.data.labels import hand_lowest_point

    n = np.asarray(platform_normal, dtype=np.float64)
    poses = np.asarray(grasps.poses, dtype=np.float64)
    openings = np.full(len(grasps), float(gripper.max_width if opening is None else opening))
    low_at_grasp = hand_lowest_point(poses, openings, gripper, n)
    back = pregrasp_offset * (poses[:, :3, 2] @ n)  # the pre-grasp pose is pregrasp_offset behind, along -approach
    low_at_pre = low_at_grasp - back
    return np.minimum(low_at_grasp, low_at_pre) < float(height) - float(tolerance)


def other_contact_counts(grasps: GraspSet, gripper: ParallelJawGripper, *, sweep: float = 0.0) -> np.ndarray:
    """``(N,)`` int: how many contacts ``P1``, ``P2`` of the other grasps of ``grasps`` (base
    frame; ``grasps.contacts``, else from the poses and widths) lie inside grasp ``i``'s open hand
    swept ``sweep`` m back (:func:`cloud_collision_counts`); its own two contacts, which lie
    between its fingers by design, are ignored. The ``cloud`` check rejects grasps with a count
    above 0; the ranker reads the count."""
    n = len(grasps)
    contacts = np.asarray(grasps.contacts if grasps.contacts is not None else grasps.contact_points(), np.float64)
    own = np.zeros((n, 2 * n), dtype=bool)
    i = np.arange(n)
    own[i, 2 * i] = own[i, 2 * i + 1] = True
    return cloud_collision_counts(grasps, contacts.reshape(-1, 3), gripper, own=own, sweep=sweep)


def cloud_collision_counts(
    grasps: GraspSet,
    points: np.ndarray,
    gripper: ParallelJawGripper,
    *,
    own: np.ndarray | None = None,
    opening: float | None = None,
    margin: float = 0.0,
    sweep: float = 0.0,
) -> np.ndarray:
    """``(N,)`` int: how many points of ``points (M, 3)`` (base frame) lie inside an open-hand box
    (palm or either finger) of grasp ``i``, the boxes grown by ``margin`` m and swept ``sweep`` m
    back along ``-approach`` (the pre-grasp path, module docstring; ``0``: the grasp pose only);
    ``own (N, M)`` bool marks points grasp ``i`` ignores (its own contacts). A point inside two
    boxes counts once."""
    if grasps.frame != "base":
        raise FrameError(f"cloud_collision_counts: grasps must be in the base frame, got {grasps.frame!r}")
    if sweep < 0:
        raise ConfigError(f"sweep: must be >= 0 m, got {sweep}")
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not len(grasps) or not len(pts):
        return np.zeros(len(grasps), dtype=np.int64)
    if own is not None and np.shape(own) != (len(grasps), len(pts)):
        raise ConfigError(f"own: expected ({len(grasps)}, {len(pts)}) bool, got {np.shape(own)}")
    centres, R, half = _box_frames(grasps, gripper, gripper.max_width if opening is None else opening)
    if sweep:  # a box translating along its own z sweeps a box: z grown by sweep, centre sweep/2 back
        centres = centres - 0.5 * float(sweep) * R[:, None, :, 2]
        half = half + np.array([0.0, 0.0, 0.5 * float(sweep)])
    # point in the box frame: R^T (p - c) = R^T p - R^T c, |.| <= half + margin on every axis; the
    # boxes of a grasp share its rotation, so each point is rotated once per grasp, not once per box
    # (and an axis at a time: a reduction over a trailing axis of 3 is ten times slower in numpy)
    rotated = np.matmul(pts[None, :, :], R)  # (N, M, 3), row p @ R = (R^T p)^T
    box_centres = np.matmul(centres, R)  # (N, B, 3)
    limit = half + float(margin)  # (B, 3)
    inside_boxes = np.ones((len(centres), len(limit), len(pts)), dtype=bool)  # (N, B, M)
    for axis in range(3):
        offset = rotated[:, None, :, axis] - box_centres[:, :, None, axis]
        inside_boxes &= np.abs(offset) <= limit[None, :, None, axis]
    inside = inside_boxes.any(axis=1)  # (N, M)
    if own is not None:
        inside &= ~np.asarray(own, dtype=bool)
    return inside.sum(axis=1)


def cloud_collision_mask(
    grasps: GraspSet,
    points: np.ndarray,
    gripper: ParallelJawGripper,
    *,
    own: np.ndarray | None = None,
    opening: float | None = None,
    margin: float = 0.0,
    sweep: float = 0.0,
) -> np.ndarray:
    """``(N,)`` bool: some point of ``points (M, 3)`` (base frame) lies inside an open-hand box of
    grasp ``i`` (:func:`cloud_collision_counts` > 0, same arguments)."""
    if grasps.frame != "base":
        raise FrameError(f"cloud_collision_mask: grasps must be in the base frame, got {grasps.frame!r}")
    return cloud_collision_counts(grasps, points, gripper, own=own, opening=opening, margin=margin, sweep=sweep) > 0


def closing_region_counts(
    grasps: GraspSet, points: np.ndarray, gripper: ParallelJawGripper, *, opening: float | None = None
) -> np.ndarray:
    """``(N,)`` int: points of ``points (M, 3)`` (base frame) in the closing region of grasp ``i``
    with the fingers at ``opening`` m (default fully open): in the gripper frame
    ``|x| < opening / 2``, ``|y| <= finger_breadth / 2`` and
    ``finger_base_depth <= z <= fingertip_depth`` -- what the closing fingers sweep."""
    if grasps.frame != "base":
        raise FrameError(f"closing_region_counts: grasps must be in the base frame, got {grasps.frame!r}")
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not len(grasps) or not len(pts):
        return np.zeros(len(grasps), dtype=np.int64)
    w = gripper.max_width if opening is None else float(opening)
    poses = np.asarray(grasps.poses, dtype=np.float64)
    local = np.matmul(pts[None, :, :] - poses[:, None, :3, 3], poses[:, :3, :3])  # rows (R^T (p - t))^T
    inside = (
        (np.abs(local[..., 0]) < w / 2.0)
        & (np.abs(local[..., 1]) <= gripper.finger_breadth / 2.0)
        & (local[..., 2] >= gripper.finger_base_depth)
        & (local[..., 2] <= gripper.fingertip_depth)
    )
    return inside.sum(axis=1)


def surface_points(
    pixels: np.ndarray,
    depth: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_base_from_cam: np.ndarray,
    *,
    platform_normal: np.ndarray = (0.0, 0.0, 1.0),
    height: float = 0.0,
    min_height: float = 0.005,
) -> np.ndarray:
    """``(M', 3)`` base-frame points of a depth map sampled at ``pixels (M, 2)`` ``(u, v)`` with
    z-depths ``depth (M,)`` m (camera frame, OpenCV), kept where the depth is finite and positive
    and the point stands more than ``min_height`` m above the plane ``n . X = height``: the
    predicted surface of the objects, without the table (which the ``table`` check handles exactly)."""
    px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    d = np.asarray(depth, dtype=np.float64).reshape(-1)
    if px.shape[0] != d.shape[0]:
        raise ConfigError(f"surface_points: {px.shape[0]} pixels but {d.shape[0]} depths")
    T = np.asarray(T_base_from_cam, dtype=np.float64)
    check_shape(T, (4, 4), "T_base_from_cam", batch_ndim=0)
    ok = np.isfinite(d) & (d > 0)
    base = se3.transform_points(T, intrinsics.unproject(px[ok], d[ok]))
    n = np.asarray(platform_normal, dtype=np.float64)
    return base[base @ n - float(height) > float(min_height)]
