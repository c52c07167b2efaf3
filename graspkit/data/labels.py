"""MonoGraspNet-style grasp labels: antipodal sampling on object meshes, scene placement,
collision checks against the background and visible-keypoint ground truth.

Pipeline (Zhai et al., "MonoGraspNet: 6-DoF Grasping with a Single RGB Image", ICRA 2023, "Labels"):

1. :func:`sample_antipodal_grasps` — antipodal grasps on one object mesh, in the *object* frame
   (with ``up``, only approaches that do not come up through the table);
2. :func:`place_grasps` — into the scene (``G_base = T_base_from_obj G_obj``);
3. :func:`collision_free_mask` — gripper vs. table and other objects, in the scene frame (then
   the generator executes every collision-free grasp in MuJoCo on its object alone,
   :func:`graspkit.sim.verify_grasps`, and stores the outcome: physics-verified labels);
4. :func:`grasps_in_camera` — per camera (``G_cam = T_cam_from_base T_base_from_obj G_obj``);
5. :func:`visible_keypoints` — the visible contact ``P1``, its nearest GT-depth point and that
   point's pixel, with the keypoint -> grasp correspondence.

Conventions:
    * Units: metres, radians, pixels. Poses are ``T_target_from_source`` (``(4, 4)``).
    * Grasps are canonical gripper poses (:mod:`graspkit.core.gripper`): ``+x`` closes from
      ``P1`` to ``P2``, ``+z`` approaches, origin at the hand base ``contact_depth`` behind the
      contact baseline.
    * Mesh face normals point outwards (trimesh's winding convention).
    * Collision geometry is the gripper's :meth:`~graspkit.core.gripper.ParallelJawGripper.collision_boxes`.

Collision back end: python-fcl, used directly (``fcl.DynamicAABBTreeCollisionManager``) with the
meshes converted by trimesh's own :func:`trimesh.collision.mesh_to_convex` / ``mesh_to_BVH``.
A vectorised separating-axis test (:func:`obb_overlaps_aabb`) first discards the boxes that cannot
reach any obstacle's bounding box; the remaining gripper boxes of *all* grasps go into one
broad-phase manager, the obstacles into a second one, and a single manager-vs-manager
``collide`` call finds every colliding (box, obstacle) pair (python-fcl calls back into Python
for each broad-phase candidate pair; there is no lower-level batched call in python-fcl).
:class:`trimesh.collision.CollisionManager` is not used for the gripper side because its
``add_object`` rebuilds the tree on every insertion and converts each mesh anew (measured here:
4 000 boxes take 1.2 s, growing quadratically, versus 0.17 s for 30 000 fcl boxes registered in
one call) and it casts poses to float32.

Run ``python -m graspkit.data.labels`` to print the labelling throughput (labels/s).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np

from graspkit.core import se3
from graspkit.core.arrays import Array, as_float_array, is_torch, namespace, to_numpy
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.checks import as_generator, check_finite, check_pose, check_shape
from graspkit.core.errors import (
    FrameError,
    NonFiniteError,
    ParameterError,
    ShapeError,
    WidthError,
    format_indices,
)
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper

if TYPE_CHECKING:  # pragma: no cover
    import trimesh

__all__ = [
    "AntipodalStats",
    "KeypointLabels",
    "LabelError",
    "collision_free_mask",
    "depth_margin_mask",
    "grasps_in_camera",
    "in_friction_cone",
    "mirror_grasps",
    "obb_overlaps_aabb",
    "place_grasps",
    "sample_antipodal_grasps",
    "visible_keypoints",
]

RAY_OFFSET = 1e-5
"""Rays towards the opposite contact start this far (m) inside the surface. trimesh's
ray-triangle engine keeps hits up to 1e-6 m *behind* the origin, so the offset must exceed that."""

ANGLE_TOL = 1e-6
"""Slack (rad) added to the friction-cone half-angle ``atan(mu)`` so that exactly opposed faces
pass with ``mu = 0`` despite rounding in the ray hit."""

Obstacle = tuple[Any, Array]
"""``(trimesh.Trimesh, T_world_from_mesh (4, 4))``."""


class LabelError(ParameterError):
    """An invalid labelling parameter or input object (a negative friction coefficient, a
    sample count below one, a mesh without faces, ...)."""


# ---------------------------------------------------------------------------------------------
# antipodal sampling
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AntipodalStats:
    """Counts of what each stage of :func:`sample_antipodal_grasps` kept (nothing is dropped
    without being counted).

    Attributes:
        n_samples: surface points ``P1`` drawn.
        n_ray_hits: rays along ``-n1`` that found an opposite surface point ``P2``.
        n_friction_ok: hits whose contact line lies in both friction cones.
        n_pairs: of those, pairs with ``min_width <= |P2 - P1| <= gripper.max_width``.
        n_candidates: grasp poses generated: ``n_pairs * n_rotations``, or with ``table_height``
            those of the oversampled angles whose hand clears the table (at most that many).
        n_collision_free: candidates whose opened gripper does not intersect the object.
        seconds: wall time of the whole call (s).
    """

    n_samples: int
    n_ray_hits: int
    n_friction_ok: int
    n_pairs: int
    n_candidates: int
    n_collision_free: int
    seconds: float


@overload
def sample_antipodal_grasps(
    mesh: trimesh.Trimesh,
    gripper: ParallelJawGripper,
    *,
    n_samples: int,
    rng: np.random.Generator | int,
    mu: float = ...,
    n_rotations: int = ...,
    min_width: float = ...,
    opening_margin: float = ...,
    check_collision: bool = ...,
    up: Array | None = ...,
    max_approach_up: float = ...,
    table_height: float | None = ...,
    return_stats: Literal[False] = ...,
) -> GraspSet: ...


@overload
def sample_antipodal_grasps(
    mesh: trimesh.Trimesh,
    gripper: ParallelJawGripper,
    *,
    n_samples: int,
    rng: np.random.Generator | int,
    mu: float = ...,
    n_rotations: int = ...,
    min_width: float = ...,
    opening_margin: float = ...,
    check_collision: bool = ...,
    up: Array | None = ...,
    max_approach_up: float = ...,
    table_height: float | None = ...,
    return_stats: Literal[True],
) -> tuple[GraspSet, AntipodalStats]: ...


def sample_antipodal_grasps(
    mesh,
    gripper,
    *,
    n_samples,
    rng,
    mu=0.5,
    n_rotations=8,
    min_width=1e-3,
    opening_margin=0.01,
    check_collision=True,
    up=None,
    max_approach_up=0.0,
    table_height=None,
    return_stats=False,
):
    """Antipodal parallel-jaw grasps on ``mesh``, in the object (mesh) frame.

    1. Draw ``n_samples`` points ``P1`` uniformly on the surface (area-weighted), with the
       outward face normal ``n1``.
    2. Cast one ray per sample from ``P1 - RAY_OFFSET * n1`` along ``-n1`` (all rays in one
       batched trimesh call); the first hit is ``P2`` with outward normal ``n2``.
    3. Keep pairs that satisfy the friction-cone (antipodal) condition for Coulomb coefficient
       ``mu``: with ``x = (P2 - P1) / |P2 - P1|`` the squeezing force at ``P1`` acts along ``x``
       and at ``P2`` along ``-x``; both must lie within ``atan(mu)`` of the inward normal:
       ``angle(x, -n1) <= atan(mu)`` and ``angle(-x, -n2) <= atan(mu)`` (plus :data:`ANGLE_TOL`).
       (The first holds by construction up to rounding; it is checked anyway.)
    4. Keep ``min_width <= w = |P2 - P1| <= gripper.max_width``.
    5. For each pair, ``n_rotations`` approach directions ``z`` perpendicular to ``x``, evenly
       spaced by ``2 pi / n_rotations`` about ``x`` starting at a random offset in
       ``[0, 2 pi / n_rotations)`` (per pair) from a fixed reference direction ``u(x)``.
       With ``up`` (the table's upward normal in the object frame), only approaches that do not
       point upwards by more than ``max_approach_up`` (rad) are sampled — ``z . up <= sin(max_approach_up)``;
       an approach from below the object comes through the table — the ``n_rotations`` spread
       evenly (same random offset rule) over that arc of the circle about ``x`` (the whole
       circle when ``x`` is nearly vertical enough for every approach to qualify).
       With ``table_height`` as well (the table top is the plane ``p . up = table_height``),
       approaches are drawn where they can pass the scene's table check: ``TABLE_OVERSAMPLE *
       n_rotations`` angles spread the same way over the arc, of which those where the open hand
       (opened as in step 6) clears the table top at the grasp pose (:func:`hand_lowest_point`,
       exact for the gripper's boxes) are kept, ``n_rotations`` of them spread evenly by rank
       (all of them when fewer clear; none when no angle clears).
       Pose: ``R = [x, y = z x x, z]``, ``t = (P1 + P2) / 2 - gripper.contact_depth * z``;
       ``contacts = [P1, P2]``.
    6. If ``check_collision``, reject poses whose collision boxes, opened to
       ``min(w + opening_margin, max_width)``, intersect the mesh (see :func:`collision_free_mask`).

    Args:
        mesh: ``trimesh.Trimesh`` in metres (object frame); outward normals. Watertight meshes
            give the intended result (the ray from ``P1`` leaves the solid at ``P2``).
        gripper: gripper geometry (``max_width``, ``contact_depth``, collision boxes).
        n_samples: number of surface samples ``P1`` (>= 1).
        rng: ``numpy.random.Generator`` or an integer seed; all randomness comes from it.
        mu: friction coefficient, finite and ``>= 0``.
        n_rotations: approach directions per contact pair (>= 1).
        min_width: smallest accepted width, m (rejects rays that re-hit the start face at an edge).
        opening_margin: extra opening (m) of the gripper for the self-collision check.
        check_collision: run step 6.
        up: ``None`` (approaches all round the contact axis) or a ``(3,)`` vector, the table's
            upward normal in the object frame (normalised here).
        max_approach_up: largest upward tilt (rad, in ``[0, pi/2]``) of a sampled approach
            when ``up`` is given; ``0`` = horizontal or downward approaches only.
        table_height: ``None``, or the table top's height (m) along ``up`` in the object frame
            (needs ``up``): sample only approaches whose open hand clears it (step 5).
        return_stats: also return an :class:`AntipodalStats`.

    Returns:
        GraspSet in frame ``"object"``, float64 numpy, ``contacts`` set, ``scores=None``,
        ``gripper=gripper``, ordered by sample then rotation; with ``return_stats``, also the
        counts.

    Raises:
        LabelError: bad parameter or mesh. WidthError: bad ``min_width`` / ``opening_margin``.
    """
    t_start = time.perf_counter()
    _check_mesh(mesh, "mesh")
    _check_gripper(gripper)
    n_samples = _check_int(n_samples, "n_samples", minimum=1)
    n_rotations = _check_int(n_rotations, "n_rotations", minimum=1)
    mu = _check_float(mu, "mu", minimum=0.0)
    min_width = _check_float(min_width, "min_width", minimum=0.0)
    opening_margin = _check_float(opening_margin, "opening_margin", minimum=0.0)
    if min_width > gripper.max_width:
        raise WidthError(f"min_width: {min_width} above the gripper's max_width {gripper.max_width}")
    rng = as_generator(rng, "rng", LabelError)
    if up is not None:
        up = np.asarray(to_numpy(as_float_array(up)), dtype=np.float64)
        check_shape(up, (3,), "up", batch_ndim=0)
        check_finite(up, "up")
        if np.linalg.norm(up) < 1e-12:
            raise LabelError("up: must be a non-zero vector (the table's upward normal in the object frame)")
        up = up / np.linalg.norm(up)
    max_approach_up = _check_float(max_approach_up, "max_approach_up", minimum=0.0)
    if max_approach_up > np.pi / 2:
        raise LabelError(f"max_approach_up: must lie in [0, pi/2], got {max_approach_up}")
    if table_height is not None:
        if up is None:
            raise LabelError("table_height: needs up (the table's upward normal in the object frame)")
        table_height = _check_float(table_height, "table_height", minimum=-np.inf)

    import trimesh

    p1, face_index = trimesh.sample.sample_surface(mesh, n_samples, seed=rng)
    p1 = np.asarray(p1, dtype=np.float64)
    n1 = np.asarray(mesh.face_normals, dtype=np.float64)[face_index]
    origins = p1 - RAY_OFFSET * n1
    hit_tri, hit_ray, hit_loc = _first_hits(mesh, origins, -n1)
    p1, n1 = p1[hit_ray], n1[hit_ray]
    p2 = hit_loc
    n2 = np.asarray(mesh.face_normals, dtype=np.float64)[hit_tri]
    n_hits = len(hit_ray)

    d = p2 - p1
    w = np.linalg.norm(d, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        x = d / w[:, None]
    friction_ok = (w > 0) & in_friction_cone(x, n1, n2, mu)
    width_ok = (w >= min_width) & (w <= gripper.max_width)
    keep = friction_ok & width_ok
    p1, p2, x, w = p1[keep], p2[keep], x[keep], w[keep]
    n_pairs = len(w)

    # approach directions about the contact axis, shape (n_pairs, k, 3)
    u, v = _perpendicular_basis(x)
    start, arc = _approach_arcs(u, v, up, max_approach_up)
    k = n_rotations if table_height is None else TABLE_OVERSAMPLE * n_rotations
    theta = start[:, None] + arc[:, None] * (rng.uniform(0.0, 1.0, size=(n_pairs, 1)) + np.arange(k)) / k
    z = np.cos(theta)[..., None] * u[:, None, :] + np.sin(theta)[..., None] * v[:, None, :]
    xr = np.broadcast_to(x[:, None, :], z.shape)
    y = np.cross(z, xr)
    R = np.stack([xr, y, z], axis=-1).reshape(-1, 3, 3)
    centre = np.repeat((p1 + p2) / 2.0, k, axis=0)
    t = centre - gripper.contact_depth * R[:, :, 2]
    poses = se3.pose_from_rotmat_translation(R, t)
    widths = np.repeat(w, k)
    contacts = np.repeat(np.stack([p1, p2], axis=1), k, axis=0)
    if table_height is not None and len(widths):
        openings = np.minimum(widths + opening_margin, gripper.max_width)
        clear = (hand_lowest_point(poses, openings, gripper, up) > table_height).reshape(n_pairs, k)
        keep = _spread_by_rank(clear, n_rotations).reshape(-1)
        poses, widths, contacts = poses[keep], widths[keep], contacts[keep]

    n_candidates = len(widths)
    if check_collision and len(widths):
        openings = np.minimum(widths + opening_margin, gripper.max_width)
        free = ~_gripper_collisions(poses, openings, gripper, [(mesh, np.eye(4))])
        poses, widths, contacts = poses[free], widths[free], contacts[free]
    grasps = GraspSet(poses=poses, widths=widths, frame="object", contacts=contacts, gripper=gripper)
    if not return_stats:
        return grasps
    stats = AntipodalStats(
        n_samples=n_samples,
        n_ray_hits=n_hits,
        n_friction_ok=int(friction_ok.sum()),
        n_pairs=n_pairs,
        n_candidates=n_candidates,
        n_collision_free=len(grasps),
        seconds=time.perf_counter() - t_start,
    )
    return grasps, stats


def in_friction_cone(closing: np.ndarray, n1: np.ndarray, n2: np.ndarray, mu: float) -> np.ndarray:
    """Antipodal test of contact pairs for Coulomb friction ``mu``.

    Args:
        closing: ``(N, 3)`` unit vectors ``x`` from ``P1`` to ``P2``.
        n1, n2: ``(N, 3)`` outward unit surface normals at ``P1`` and ``P2``.
        mu: friction coefficient ``>= 0``.

    Returns:
        ``(N,)`` bool: ``angle(x, -n1) <= atan(mu) + ANGLE_TOL`` and
        ``angle(-x, -n2) <= atan(mu) + ANGLE_TOL`` (angles by ``atan2(|a x b|, a . b)``, exact
        near 0).
    """
    half_angle = np.arctan(mu) + ANGLE_TOL
    a1 = np.arctan2(np.linalg.norm(np.cross(closing, -n1), axis=-1), np.sum(closing * -n1, axis=-1))
    a2 = np.arctan2(np.linalg.norm(np.cross(-closing, -n2), axis=-1), np.sum(-closing * -n2, axis=-1))
    return (a1 <= half_angle) & (a2 <= half_angle)


def _first_hits(mesh, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest forward hit per ray (one batched trimesh call): ``(triangle, ray, location)``
    sorted by ray index; rays without a hit are absent."""
    locations, index_ray, index_tri = mesh.ray.intersects_location(origins, directions, multiple_hits=False)
    index_ray = np.asarray(index_ray, dtype=np.int64)
    order = np.argsort(index_ray, kind="stable")
    return (
        np.asarray(index_tri, dtype=np.int64)[order],
        index_ray[order],
        np.asarray(locations, dtype=np.float64).reshape(-1, 3)[order],
    )


TABLE_OVERSAMPLE = 4
"""With ``table_height``, :func:`sample_antipodal_grasps` tries this many angles per kept approach."""


def _spread_by_rank(mask: np.ndarray, n: int) -> np.ndarray:
    """``(P, K)`` bool: per row, ``n`` of the ``True`` entries of ``mask`` spread evenly by rank
    (ranks ``floor((j + 1/2) c / n)``, ``j < n``, of the row's ``c`` true entries), or all of them
    when ``c <= n``."""
    count = mask.sum(axis=1, keepdims=True)
    rank = np.cumsum(mask, axis=1) - 1
    targets = np.floor((np.arange(n) + 0.5) * count / n).astype(np.int64)  # (P, n), distinct if c >= n
    chosen = (rank[:, :, None] == targets[:, None, :]).any(axis=-1)
    return mask & ((count <= n) | chosen)


def hand_lowest_point(
    poses: np.ndarray, openings: np.ndarray, gripper: ParallelJawGripper, direction: Array
) -> np.ndarray:
    """``(N,)`` the least value of ``direction . p`` over the gripper's collision boxes (opened to
    ``openings`` ``(N,)`` m) at ``poses`` ``(N, 4, 4)``: the hand's lowest point along a unit
    ``direction`` (e.g. the table's up), in the poses' frame and units (m). Exact for boxes:
    ``min_b (n . c_b - sum_i |n . R_i| e_bi / 2)``, ``R_i`` the pose's axes, ``e_b`` the extents."""
    n = np.asarray(direction, dtype=np.float64)
    centres, half = posed_gripper_boxes(poses, openings, gripper)
    reach = np.abs(np.einsum("i,nij->nj", n, poses[:, :3, :3])) @ half.T  # (N, B)
    return (centres @ n - reach).min(axis=1)


def posed_gripper_boxes(
    poses: np.ndarray, openings: np.ndarray, gripper: ParallelJawGripper
) -> tuple[np.ndarray, np.ndarray]:
    """The gripper's collision boxes at ``poses`` ``(N, 4, 4)``, opened to ``openings`` ``(N,)`` m:
    centres ``(N, B, 3)`` in the poses' frame and half extents ``(B, 3)``; box ``b`` of grasp ``i``
    has the axes of ``poses[i, :3, :3]`` (:func:`gripper_boxes` in the gripper frame)."""
    extents, centres = gripper_boxes(gripper, np.asarray(openings, dtype=np.float64))
    R, t = poses[:, :3, :3], poses[:, :3, 3]
    return np.einsum("nij,nbj->nbi", R, centres) + t[:, None, :], extents / 2.0


def _approach_arcs(u: np.ndarray, v: np.ndarray, up: np.ndarray | None, max_up: float) -> tuple[np.ndarray, np.ndarray]:
    """Per pair, the arc ``[start, start + arc]`` of angles ``theta`` whose approach
    ``z = cos(theta) u + sin(theta) v`` satisfies ``z . up <= sin(max_up)``.

    ``z . up = r cos(theta - phi)`` with ``r = |(u . up, v . up)|``, ``phi = atan2(v . up, u . up)``;
    the allowed set is ``theta - phi`` in ``[a, 2 pi - a]``, ``a = arccos(clip(sin(max_up) / r))``
    (``a = 0``: the whole circle; ``max_up >= 0`` keeps ``a <= pi/2``, so the arc is at least a half
    circle). Without ``up``: ``start = 0``, ``arc = 2 pi``.
    """
    n = u.shape[0]
    if up is None:
        return np.zeros(n), np.full(n, 2.0 * np.pi)
    a, b = u @ up, v @ up
    r = np.hypot(a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(r > 1e-12, np.sin(max_up) / r, np.inf)
    alpha = np.arccos(np.clip(ratio, -1.0, 1.0))
    return np.arctan2(b, a) + alpha, 2.0 * np.pi - 2.0 * alpha


def _perpendicular_basis(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit ``u, v`` with ``(x, u, v)`` right-handed orthonormal; ``u`` is the world axis least
    aligned with ``x``, made perpendicular to ``x`` (deterministic, well conditioned)."""
    axis = np.eye(3)[np.argmin(np.abs(x), axis=-1)]
    u = axis - np.sum(axis * x, axis=-1, keepdims=True) * x
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    return u, np.cross(x, u)


def mirror_grasps(grasps: GraspSet, up: Array) -> GraspSet:
    """Each grasp's *mirror* about its closing axis: the same contacts, centre, width and closing
    axis ``x``, the hand tilted to the other side of the vertical plane through ``x``.

    With ``n = up`` (unit, the platform's upward normal in the grasps' frame), ``c = x . n``,
    ``u = (n - c x) / |n - c x|`` and ``v = x x u`` (so ``u . n = |n - c x|``, ``v . n = 0``), the
    hand's ``y = a u + b v`` becomes ``y' = -a u + b v = y - 2 (y . u) u`` and ``z' = x x y'``: the
    pair ``phi`` / ``pi - phi`` of :class:`~graspkit_monograsp.codec.MonoGraspRepresentation`
    (``cos phi = y . n`` changes sign). The translation keeps the contact baseline's centre:
    ``t' = t + contact_depth (z - z')``. A vertical closing axis (``|n - c x| < 1e-9``) has every
    approach horizontal and its grasp is returned unchanged. Mirroring twice is the identity.

    Args:
        grasps: ``N`` grasps (numpy, any frame; ``up`` in that frame), with a gripper.
        up: ``(3,)`` the platform's upward normal (normalised here).
    Returns:
        A GraspSet in the same frame, scores and contacts kept.
    """
    n = np.asarray(to_numpy(as_float_array(up)), dtype=np.float64)
    check_shape(n, (3,), "up", batch_ndim=0)
    norm = float(np.linalg.norm(n))
    if not np.isfinite(norm) or norm < 1e-12:
        raise LabelError(f"up: expected a finite non-zero vector, got {n}")
    n = n / norm
    poses = np.asarray(to_numpy(grasps.poses), dtype=np.float64)
    x, y, z = poses[:, :3, 0], poses[:, :3, 1], poses[:, :3, 2]
    u = n - (x @ n)[:, None] * x
    s = np.linalg.norm(u, axis=-1, keepdims=True)
    flat = s[:, 0] < 1e-9
    u = np.where(flat[:, None], 0.0, u / np.where(flat[:, None], 1.0, s))
    # once more against x: near a vertical closing axis (s ~ 1e-7) the division lifts the rounding of
    # n - c x to u . x ~ 1e-9, which the reflection would copy into y' (exactly zero in exact arithmetic)
    u = u - np.sum(u * x, axis=-1, keepdims=True) * x
    s2 = np.linalg.norm(u, axis=-1, keepdims=True)
    u = np.where(flat[:, None], 0.0, u / np.where(flat[:, None], 1.0, s2))
    y2 = y - 2.0 * np.sum(y * u, axis=-1, keepdims=True) * u
    z2 = np.cross(x, y2)
    out = poses.copy()
    out[:, :3, 1], out[:, :3, 2] = y2, z2
    depth = grasps.gripper.contact_depth if grasps.gripper is not None else ParallelJawGripper.panda().contact_depth
    out[:, :3, 3] = poses[:, :3, 3] + depth * (z - z2)
    return replace(grasps, poses=out)


def depth_margin_mask(
    grasps: GraspSet,
    obstacles: Sequence[Obstacle],
    gripper: ParallelJawGripper,
    margin: float,
    *,
    up: Array,
    table_height: float = 0.0,
    opening: float | Array | None = None,
) -> np.ndarray:
    """Which grasps tolerate a contact found too far from the camera: ``(N,)`` bool, ``True`` where
    the open hand pushed ``margin / 2`` and ``margin`` m *deeper* along its approach ``+z`` is still
    clear of every obstacle (:func:`collision_free_mask`) and of the table plane (its lowest point,
    :func:`hand_lowest_point`, above ``table_height`` along ``up``; exact for the boxes).

    A grasp on the contacts but with the palm or a finger just short of the object fails when its
    depth comes out a few millimetres too deep; the margin keeps only grasps with room behind the
    contacts. The grasp pose itself is not checked (the labels are collision-free there).

    Args:
        grasps: ``N`` grasps in the obstacles' frame (the scene's base frame).
        obstacles: ``(mesh, T_world_from_mesh)`` pairs, e.g. the scene's objects.
        gripper: the gripper whose boxes are checked.
        margin: m, ``> 0``.
        up: ``(3,)`` the table's upward normal in that frame; ``table_height``: its top along ``up``.
        opening: as :func:`collision_free_mask` (``None`` = fully open, as the trial opens).
    """
    margin = _check_float(margin, "margin", minimum=0.0)
    if margin <= 0:
        raise LabelError(f"margin: must be > 0 (m), got {margin}")
    n = np.asarray(to_numpy(as_float_array(up)), dtype=np.float64)
    check_shape(n, (3,), "up", batch_ndim=0)
    n = n / np.linalg.norm(n)
    N = len(grasps)
    openings = np.full(N, gripper.max_width) if opening is None else np.broadcast_to(
        np.asarray(to_numpy(as_float_array(opening)), dtype=np.float64), (N,))  # fmt: skip
    poses = np.asarray(to_numpy(grasps.poses), dtype=np.float64)
    ok = np.ones(N, dtype=bool)
    for t in (margin / 2.0, margin):
        if not ok.any():
            break
        moved = poses.copy()
        moved[:, :3, 3] += t * poses[:, :3, 2]
        idx = np.flatnonzero(ok)
        clear = hand_lowest_point(moved[idx], openings[idx], gripper, n) > table_height
        sub = GraspSet(moved[idx], np.asarray(to_numpy(grasps.widths), dtype=np.float64)[idx], "base")
        clear[clear] &= collision_free_mask(sub.subset(np.flatnonzero(clear)), obstacles, gripper,
                                            opening=openings[idx][clear])  # fmt: skip
        ok[idx] = clear
    return ok


# ---------------------------------------------------------------------------------------------
# collision checks (python-fcl)
# ---------------------------------------------------------------------------------------------
def collision_free_mask(
    grasps: GraspSet,
    obstacles: Sequence[Obstacle],
    gripper: ParallelJawGripper,
    *,
    opening: float | Array | None = None,
) -> np.ndarray:
    """Which grasps' gripper geometry is clear of every obstacle.

    The gripper is the union of its :meth:`collision_boxes` (palm and two fingers) at
    ``opening``; a grasp is in collision if any box intersects (touches or overlaps) any
    obstacle. Convex obstacle meshes are solids for fcl (GJK), so a box inside one collides;
    non-convex meshes are triangle soups for fcl, so for watertight ones a box that crosses no
    triangle is additionally tested for lying inside (its centre, by ``mesh.contains``).
    Open non-convex meshes are tested on their surface only.

    Args:
        grasps: ``N`` grasps in the scene frame (the frame of ``T_world_from_mesh``; any name).
        obstacles: ``(mesh, T_world_from_mesh)`` pairs, ``trimesh.Trimesh`` and ``(4, 4)``,
            e.g. the table (a box whose top face is ``z = 0``) and the other objects.
        gripper: the gripper whose collision boxes are used.
        opening: finger opening (contact-to-contact, m): a scalar or ``(N,)``; ``None`` = fully
            open (``gripper.max_width``).

    Returns:
        ``(N,)`` numpy bool, ``True`` = collision free.

    Raises:
        ShapeError, NonFiniteError, NotARotationError: bad obstacle poses or openings.
        WidthError: an opening outside ``[0, max_width]``. LabelError: an obstacle that is no mesh.
    """
    if not isinstance(grasps, GraspSet):
        raise LabelError(f"grasps: expected a GraspSet, got {type(grasps).__name__}")
    _check_gripper(gripper)
    n = len(grasps)
    if opening is None:
        openings = np.full(n, gripper.max_width)
    else:
        openings = np.asarray(to_numpy(as_float_array(opening)), dtype=np.float64)
        if openings.ndim == 0:
            openings = np.full(n, float(openings))
        check_shape(openings, (), "opening", batch_ndim=1)
        if openings.shape[0] != n:
            raise ShapeError(f"opening: has {openings.shape[0]} entries but grasps has {n}")
        check_finite(openings, "opening")
    bad = (openings < 0) | (openings > gripper.max_width * (1 + 1e-9))
    if bad.any():
        raise WidthError(f"opening: outside [0, {gripper.max_width}] at indices {format_indices(bad)}")
    openings = np.minimum(openings, gripper.max_width)
    prepared = check_mesh_poses(obstacles)
    if n == 0 or not prepared:
        return np.ones(n, dtype=bool)
    poses = np.asarray(to_numpy(grasps.poses), dtype=np.float64)
    return ~_gripper_collisions(poses, openings, gripper, prepared)


def gripper_boxes(gripper: ParallelJawGripper, openings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Box extents ``(B, 3)`` and centres ``(N, B, 3)`` (gripper frame) at per-grasp openings.

    A :class:`ParallelJawGripper`'s box centres are affine in the opening; that is checked at
    mid-opening and used (vectorised). A gripper whose boxes are not affine in the opening
    falls back to one ``collision_boxes`` call per grasp.
    """
    b0, b1, bh = (gripper.collision_boxes(w) for w in (0.0, gripper.max_width, gripper.max_width / 2.0))
    extents = np.array([b.extents for b in b0], dtype=np.float64)
    c0 = np.array([b.center for b in b0], dtype=np.float64)
    c1 = np.array([b.center for b in b1], dtype=np.float64)
    ch = np.array([b.center for b in bh], dtype=np.float64)
    same_extents = (
        len(b0) == len(b1) == len(bh)
        and np.array_equal(extents, np.array([b.extents for b in b1]))
        and np.array_equal(extents, np.array([b.extents for b in bh]))
    )
    if same_extents and np.allclose(ch, (c0 + c1) / 2.0, rtol=0.0, atol=1e-12):
        s = (openings / gripper.max_width)[:, None, None]
        return extents, c0 + s * (c1 - c0)
    boxes = [gripper.collision_boxes(float(w)) for w in openings]  # generic gripper (not the hot path)
    return extents, np.array([[b.center for b in bs] for bs in boxes], dtype=np.float64).reshape(len(openings), -1, 3)


def _gripper_collisions(
    poses: np.ndarray, openings: np.ndarray, gripper: ParallelJawGripper, obstacles: Sequence[Obstacle]
) -> np.ndarray:
    """``(N,)`` bool: any collision box of grasp ``i`` (poses ``(N, 4, 4)`` in the obstacles'
    frame, openings ``(N,)``) intersects any obstacle.

    Three stages: (1) a vectorised exact box-vs-bounding-box separating-axis test discards the
    boxes that cannot touch any obstacle; (2) the remaining boxes go into one fcl broad-phase
    manager and a single manager-vs-manager ``collide`` finds every colliding (box, obstacle)
    pair; (3) boxes inside a watertight non-convex obstacle (which cross no triangle) are found
    by testing their centres with ``mesh.contains``.
    """
    import fcl

    extents, centres = gripper_boxes(gripper, openings)
    n, n_box = centres.shape[:2]
    R = poses[:, :3, :3]
    box_t = (poses[:, None, :3, 3] + np.einsum("nij,nbj->nbi", R, centres)).reshape(-1, 3)
    box_R = np.repeat(R, n_box, axis=0)
    box_half = np.tile(extents / 2.0, (n, 1))

    prepared = [_fcl_obstacle(mesh, T) for mesh, T in obstacles]
    near = np.zeros((len(prepared), n * n_box), dtype=bool)
    local_t = []
    for k, (_, _, mesh, T_world_from_mesh) in enumerate(prepared):
        T_mesh_from_world = np.asarray(se3.pose_inverse(T_world_from_mesh))
        t_local = box_t @ T_mesh_from_world[:3, :3].T + T_mesh_from_world[:3, 3]
        R_local = np.matmul(T_mesh_from_world[:3, :3], box_R)
        lo, hi = np.asarray(mesh.bounds, dtype=np.float64)
        near[k] = obb_overlaps_aabb(t_local, R_local, box_half, lo, hi)
        local_t.append(t_local)
    candidates = np.flatnonzero(near.any(axis=0))
    box_hit = np.zeros(n * n_box, dtype=bool)
    if len(candidates) == 0:
        return box_hit.reshape(n, n_box).any(axis=1)

    # One fcl geometry per box: contacts report geometries, which is how a pair is traced back
    # to its box (the callback receives fresh wrapper objects, not the registered ones).
    geoms = [fcl.Box(*(2.0 * h)) for h in box_half[candidates]]
    objects = [
        fcl.CollisionObject(g, fcl.Transform(r, p)) for g, r, p in zip(geoms, box_R[candidates], box_t[candidates])
    ]
    box_of_geom = {id(g): int(i) for g, i in zip(geoms, candidates)}
    grip_manager = fcl.DynamicAABBTreeCollisionManager()
    grip_manager.registerObjects(objects)
    grip_manager.setup()
    obstacle_manager = fcl.DynamicAABBTreeCollisionManager()
    obstacle_manager.registerObjects([p[0] for p in prepared])
    obstacle_manager.setup()

    request = fcl.CollisionRequest(num_max_contacts=1, enable_contact=False)
    result = fcl.CollisionResult()

    def narrow_phase(o1, o2, _data) -> bool:
        fcl.collide(o1, o2, request, result)
        return False  # never stop early: every colliding pair is wanted

    grip_manager.collide(obstacle_manager, None, narrow_phase)
    for contact in result.contacts:
        i = box_of_geom.get(id(contact.o1), box_of_geom.get(id(contact.o2)))
        if i is not None:
            box_hit[i] = True

    # a box entirely inside a watertight non-convex obstacle crosses no triangle: test its centre
    for k, (_, _, mesh, _) in enumerate(prepared):
        if mesh.is_convex or not mesh.is_watertight:
            continue
        lo, hi = np.asarray(mesh.bounds, dtype=np.float64)
        todo = np.flatnonzero(~box_hit & near[k])
        todo = todo[np.all((local_t[k][todo] >= lo) & (local_t[k][todo] <= hi), axis=1)]
        if len(todo):
            box_hit[todo[np.asarray(mesh.contains(local_t[k][todo]), dtype=bool)]] = True
    return box_hit.reshape(n, n_box).any(axis=1)


def obb_overlaps_aabb(
    centres: np.ndarray, rotations: np.ndarray, half_extents: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """Separating-axis test of oriented boxes against one axis-aligned box (15 axes, exact;
    touching counts as overlap, and a 1e-9 m slack keeps the test conservative).

    Args:
        centres: ``(M, 3)`` box centres in the AABB's frame, m.
        rotations: ``(M, 3, 3)`` box axes (columns) in the AABB's frame.
        half_extents: ``(M, 3)`` box half sizes along its own axes, m.
        lo, hi: ``(3,)`` AABB corners, m.

    Returns:
        ``(M,)`` bool, ``True`` where the boxes may overlap (no separating axis found).
    """
    slack = 1e-9
    ea = (hi - lo) / 2.0 + slack
    t = centres - (hi + lo) / 2.0
    Rm = rotations
    absR = np.abs(Rm) + 1e-12  # guards the cross axes of near-parallel edges
    eb = half_extents
    sep = np.any(np.abs(t) > ea + np.einsum("mij,mj->mi", absR, eb), axis=1)
    tb = np.einsum("mi,mij->mj", t, Rm)
    sep |= np.any(np.abs(tb) > np.einsum("i,mij->mj", ea, absR) + eb, axis=1)
    for i in range(3):  # the 9 edge-edge axes a_i x b_j (a fixed loop over axes, vectorised over boxes)
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            ra = ea[i1] * absR[:, i2, j] + ea[i2] * absR[:, i1, j]
            rb = eb[:, j1] * absR[:, i, j2] + eb[:, j2] * absR[:, i, j1]
            sep |= np.abs(t[:, i2] * Rm[:, i1, j] - t[:, i1] * Rm[:, i2, j]) > ra + rb
    return ~sep


def _fcl_obstacle(mesh, T_world_from_mesh: np.ndarray):
    import fcl
    from trimesh.collision import mesh_to_BVH, mesh_to_convex

    geom = mesh_to_convex(mesh) if mesh.is_convex else mesh_to_BVH(mesh)
    obj = fcl.CollisionObject(geom, fcl.Transform(T_world_from_mesh[:3, :3], T_world_from_mesh[:3, 3]))
    return obj, geom, mesh, T_world_from_mesh


def check_mesh_poses(pairs, name: str = "obstacles") -> list[tuple[object, np.ndarray]]:
    """Validate ``[(trimesh.Trimesh, T_world_from_mesh (4, 4)), ...]`` and return the pairs with
    float64 numpy poses. Raises a :class:`ParameterError` subclass (or ``NonFiniteError`` /
    ``ShapeError`` / ``NotARotationError``) naming ``name[k]``."""
    if isinstance(pairs, tuple) and len(pairs) == 2 and not isinstance(pairs[0], tuple | list):
        raise LabelError(f"{name}: expected a list of (mesh, T_world_from_mesh) pairs, got a single pair")
    out = []
    for k, item in enumerate(pairs):
        if not (isinstance(item, tuple | list) and len(item) == 2):
            raise LabelError(f"{name}[{k}]: expected a (mesh, T_world_from_mesh) pair, got {type(item).__name__}")
        mesh, T = item
        _check_mesh(mesh, f"{name}[{k}] mesh")
        T = np.asarray(to_numpy(as_float_array(T)), dtype=np.float64)
        check_pose(T, f"{name}[{k}] T_world_from_mesh", batch_ndim=0)
        out.append((mesh, T))
    return out


# ---------------------------------------------------------------------------------------------
# placement and camera frames
# ---------------------------------------------------------------------------------------------
def place_grasps(grasps_obj: GraspSet, T_world_from_obj: Array, *, frame: str = "base") -> GraspSet:
    """Object-frame grasps placed in the scene: ``G_world = T_world_from_obj G_obj``.

    Args:
        grasps_obj: grasps in frame ``"object"`` (as from :func:`sample_antipodal_grasps`).
        T_world_from_obj: ``(4, 4)`` object pose in the scene (base/world) frame.
        frame: name of the scene frame of the result (``"base"`` by default, or ``"world"``).

    Raises:
        FrameError: ``grasps_obj`` is not in the ``"object"`` frame.
    """
    if grasps_obj.frame != "object":
        raise FrameError(f"place_grasps: grasps_obj must be in the 'object' frame, got {grasps_obj.frame!r}")
    return grasps_obj.transformed(T_world_from_obj, frame)


def grasps_in_camera(grasps_base: GraspSet, T_cam_from_base: Array, *, base_frame: str = "base") -> GraspSet:
    """Scene grasps in one camera's OpenCV frame: ``G_cam = T_cam_from_base G_base``
    (so ``G_cam = T_cam_from_base T_base_from_obj G_obj`` after :func:`place_grasps`).

    Args:
        grasps_base: grasps in frame ``base_frame``.
        T_cam_from_base: ``(4, 4)``; the inverse of a :class:`CodecContext`'s ``T_base_from_cam``.
        base_frame: the frame ``grasps_base`` must be in.

    Returns:
        GraspSet in frame ``"camera"``.
    """
    if grasps_base.frame != base_frame:
        raise FrameError(f"grasps_in_camera: grasps must be in the {base_frame!r} frame, got {grasps_base.frame!r}")
    return grasps_base.transformed(T_cam_from_base, "camera")


# ---------------------------------------------------------------------------------------------
# visible keypoints
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class KeypointLabels:
    """Visible-keypoint ground truth, one keypoint per grasp (``K = N``), none dropped.

    Attributes:
        pixels: ``(K, 2)`` float64 keypoint pixels ``(u, v)`` (column, row; pixel-centre
            convention of :class:`CameraIntrinsics`): the pixel of the GT-depth point nearest
            to the grasp's visible contact ``P1``.
        points: ``(K, 3)`` float64 camera-frame position of that depth point (m).
        grasp_index: ``(K,)`` int64 index of the grasp in :attr:`grasps` each keypoint belongs to.
        distance: ``(K,)`` float64 distance ``|P1 - point|`` (m).
        valid: ``(K,)`` bool, ``~too_far & ~wrong_object``.
        too_far: ``(K,)`` bool, ``distance > max_distance``.
        wrong_object: ``(K,)`` bool, the keypoint pixel's instance id is not the grasp's object id
            (all ``False`` when no instance map was given).
        swapped: ``(N,)`` bool, the fingers of grasp ``i`` were swapped so that ``P1`` is visible.
        grasps: the ``N`` input grasps, re-oriented (finger-swapped where ``swapped``), camera
            frame, same backend and dtype as the input.
    """

    pixels: np.ndarray
    points: np.ndarray
    grasp_index: np.ndarray
    distance: np.ndarray
    valid: np.ndarray
    too_far: np.ndarray
    wrong_object: np.ndarray
    swapped: np.ndarray
    grasps: GraspSet

    def __len__(self) -> int:
        return int(self.pixels.shape[0])

    @property
    def n_valid(self) -> int:
        return int(self.valid.sum())

    @property
    def n_invalid(self) -> int:
        return len(self) - self.n_valid

    @property
    def n_too_far(self) -> int:
        return int(self.too_far.sum())

    @property
    def n_wrong_object(self) -> int:
        return int(self.wrong_object.sum())

    def valid_only(self) -> KeypointLabels:
        """The valid keypoints (``grasps`` and ``swapped`` stay whole: ``grasp_index`` indexes them)."""
        m = self.valid
        return replace(
            self,
            pixels=self.pixels[m],
            points=self.points[m],
            grasp_index=self.grasp_index[m],
            distance=self.distance[m],
            valid=self.valid[m],
            too_far=self.too_far[m],
            wrong_object=self.wrong_object[m],
        )


def visible_keypoints(
    grasps_cam: GraspSet,
    depth_gt: Array,
    intrinsics: CameraIntrinsics,
    *,
    instance: Array | None = None,
    object_ids: Array | None = None,
    max_distance: float = 0.005,
) -> KeypointLabels:
    """MonoGraspNet visible-keypoint labels from a ground-truth depth image.

    1. Point cloud ``C`` of the valid pixels (``depth > 0``) by ``intrinsics.depth_to_points``.
    2. Visible finger. A contact can be seen only if its surface faces the camera; for an
       antipodal grasp the outward normals are ``-x`` at ``P1`` and ``+x`` at ``P2`` (``x`` the
       closing axis, exact up to the friction cone), and with the camera centre at the origin
       ``P1`` faces the camera iff ``x . P1 > 0``, ``P2`` iff ``x . P2 < 0`` (at most one of
       them, as ``P2 = P1 + w x``). The fingers are swapped (:meth:`GraspSet.swap_fingers`)
       where only ``P2`` faces the camera. Where neither does (the camera between the two
       contact planes; or both, for given contacts off the closing axis) the contact nearer
       the cloud is visible: with ``d1, d2`` the distances of ``P1, P2`` to their nearest points
       of ``C`` (one ``scipy.spatial.cKDTree`` query), swap where ``d2 < d1``; ties keep the order.
       (The distance alone misjudges contacts within a pixel footprint of an edge: a hidden
       contact 0.02 mm below a visible top face is nearer the cloud than the visible one.)
    3. The keypoint is the nearest point of ``C`` to ``P1``; its pixel is the pixel that point
       came from (which equals ``intrinsics.project(point)``).
    4. Validity: ``distance <= max_distance`` and, with ``instance``/``object_ids``, the keypoint
       pixel's instance id equals the grasp's object id. Invalid keypoints are kept and flagged.

    Contacts are ``grasps_cam.contacts`` when present (the surface points of the sampler),
    otherwise the finger contacts on the contact baseline (:meth:`GraspSet.contact_points`).

    Args:
        grasps_cam: ``N`` grasps in frame ``"camera"`` (OpenCV).
        depth_gt: ``(H, W)`` GT depth (camera ``z``, m; ``0`` = no return), ``H, W`` as in
            ``intrinsics``; finite.
        intrinsics: the camera intrinsics.
        instance: optional ``(H, W)`` integer instance map.
        object_ids: ``(N,)`` integer object id of each grasp (required with ``instance``).
        max_distance: largest accepted ``|P1 - keypoint point|``, m (> 0).

    Returns:
        :class:`KeypointLabels` with ``K = N`` keypoints, ``grasp_index = arange(N)``.

    Raises:
        FrameError: grasps not in ``"camera"``. ShapeError: bad image / id shapes.
        NonFiniteError: NaN/inf depth. LabelError: no valid depth pixel, bad ``max_distance``,
        ``instance`` without ``object_ids`` (or vice versa), non-integer ids.
    """
    from scipy.spatial import cKDTree

    if not isinstance(grasps_cam, GraspSet):
        raise LabelError(f"grasps_cam: expected a GraspSet, got {type(grasps_cam).__name__}")
    if grasps_cam.frame != "camera":
        raise FrameError(f"visible_keypoints: grasps_cam must be in the 'camera' frame, got {grasps_cam.frame!r}")
    if not isinstance(intrinsics, CameraIntrinsics):
        raise LabelError(f"intrinsics: expected CameraIntrinsics, got {type(intrinsics).__name__}")
    max_distance = _check_float(max_distance, "max_distance", minimum=0.0)
    if max_distance <= 0:
        raise LabelError(f"max_distance: must be > 0, got {max_distance}")
    depth = np.asarray(to_numpy(as_float_array(depth_gt)), dtype=np.float64)
    check_shape(depth, (intrinsics.height, intrinsics.width), "depth_gt", batch_ndim=0)
    if not np.isfinite(depth).all():
        raise NonFiniteError("depth_gt: contains NaN or inf (mark missing depth with 0)")
    n = len(grasps_cam)
    ids = _check_instance(instance, object_ids, intrinsics, n)

    valid_px = depth > 0
    if not valid_px.any():
        raise LabelError("depth_gt: no pixel with depth > 0; cannot build the GT point cloud")
    rows, cols = np.nonzero(valid_px)
    cloud = np.asarray(intrinsics.depth_to_points(depth))[rows, cols]
    contacts = grasps_cam.contacts if grasps_cam.contacts is not None else grasps_cam.contact_points()
    contacts = np.asarray(to_numpy(contacts), dtype=np.float64).reshape(n, 2, 3)

    tree = cKDTree(cloud)
    dist, nearest = tree.query(contacts.reshape(-1, 3), k=1)
    dist, nearest = dist.reshape(n, 2), nearest.reshape(n, 2)
    closing = np.asarray(to_numpy(grasps_cam.closing), dtype=np.float64)
    faces_camera = np.sum(closing[:, None, :] * contacts, axis=-1) * np.array([1.0, -1.0]) > 0  # (N, 2)
    swapped = (faces_camera[:, 1] & ~faces_camera[:, 0]) | (
        (faces_camera[:, 0] == faces_camera[:, 1]) & (dist[:, 1] < dist[:, 0])
    )
    visible = np.where(swapped, 1, 0)
    arange = np.arange(n)
    point_index = nearest[arange, visible]
    distance = dist[arange, visible]

    pixels = np.stack([cols[point_index], rows[point_index]], axis=-1).astype(np.float64)
    too_far = distance > max_distance
    wrong = np.zeros(n, dtype=bool)
    if ids is not None:
        inst, obj = ids
        wrong = inst[rows[point_index], cols[point_index]] != obj
    return KeypointLabels(
        pixels=pixels,
        points=cloud[point_index],
        grasp_index=arange.astype(np.int64),
        distance=distance,
        valid=~too_far & ~wrong,
        too_far=too_far,
        wrong_object=wrong,
        swapped=swapped,
        grasps=_swap_where(grasps_cam, swapped),
    )


def _swap_where(grasps: GraspSet, mask: np.ndarray) -> GraspSet:
    """``grasps`` with the fingers of the masked grasps swapped (input backend kept)."""
    if not mask.any():
        return grasps
    xp = namespace(grasps.poses)
    if is_torch(grasps.poses):
        import torch

        m = torch.as_tensor(mask, device=grasps.poses.device)
    else:
        m = mask
    flipped = grasps.swap_fingers()
    poses = xp.where(m[:, None, None], flipped.poses, grasps.poses)
    contacts = None if grasps.contacts is None else xp.where(m[:, None, None], flipped.contacts, grasps.contacts)
    return replace(grasps, poses=poses, contacts=contacts)


def _check_instance(instance, object_ids, intrinsics: CameraIntrinsics, n: int):
    if instance is None and object_ids is None:
        return None
    if instance is None or object_ids is None:
        raise LabelError("instance and object_ids: give both (the instance map and each grasp's object id) or neither")
    inst = np.asarray(to_numpy(instance))
    obj = np.asarray(to_numpy(object_ids))
    check_shape(inst, (intrinsics.height, intrinsics.width), "instance", batch_ndim=0)
    check_shape(obj, (), "object_ids", batch_ndim=1)
    if obj.shape[0] != n:
        raise ShapeError(f"object_ids: has {obj.shape[0]} entries but grasps_cam has {n}")
    for name, a in (("instance", inst), ("object_ids", obj)):
        if not (np.issubdtype(a.dtype, np.integer) or a.dtype == bool):
            raise LabelError(f"{name}: expected integer ids, got dtype {a.dtype}")
    return inst, obj


# ---------------------------------------------------------------------------------------------
# small validators
# ---------------------------------------------------------------------------------------------
def _check_mesh(mesh, name: str) -> None:
    import trimesh

    if not isinstance(mesh, trimesh.Trimesh):
        raise LabelError(f"{name}: expected a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise LabelError(f"{name}: mesh has no faces")
    if not np.isfinite(mesh.vertices).all():
        raise NonFiniteError(f"{name}: vertices contain NaN or inf")


def _check_gripper(gripper) -> None:
    if not isinstance(gripper, ParallelJawGripper):
        raise LabelError(f"gripper: expected a ParallelJawGripper, got {type(gripper).__name__}")


def _check_int(value, name: str, *, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise LabelError(f"{name}: expected an integer, got {value!r}")
    if value < minimum:
        raise LabelError(f"{name}: must be >= {minimum}, got {value}")
    return int(value)


def _check_float(value, name: str, *, minimum: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise LabelError(f"{name}: expected a real number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise NonFiniteError(f"{name}: must be finite, got {value}")
    if value < minimum:
        raise LabelError(f"{name}: must be >= {minimum}, got {value}")
    return value


# ---------------------------------------------------------------------------------------------
# throughput (python -m graspkit.data.labels)
# ---------------------------------------------------------------------------------------------
def benchmark(n_samples: int = 2000, n_rotations: int = 8, seed: int = 0) -> list[dict[str, float | str]]:
    """Labels/s of :func:`sample_antipodal_grasps` on a box and a hollow cup (Panda gripper)."""
    import trimesh

    outer = trimesh.creation.cylinder(radius=0.04, height=0.10, sections=48)
    inner = trimesh.creation.cylinder(radius=0.035, height=0.10, sections=48)
    inner.apply_translation([0.0, 0.0, 0.005])
    meshes = {
        "box 4x10x10 cm": trimesh.creation.box(extents=(0.04, 0.10, 0.10)),
        "cup r4 cm h10 cm": trimesh.boolean.difference([outer, inner], engine="manifold"),
    }
    gripper = ParallelJawGripper.panda()
    rows = []
    for name, mesh in meshes.items():
        _, stats = sample_antipodal_grasps(
            mesh, gripper, n_samples=n_samples, n_rotations=n_rotations, rng=seed, return_stats=True
        )
        rows.append(
            {
                "mesh": name,
                "candidates": stats.n_candidates,
                "collision_free": stats.n_collision_free,
                "seconds": stats.seconds,
                "candidates_per_s": stats.n_candidates / stats.seconds,
                "labels_per_s": stats.n_collision_free / stats.seconds,
            }
        )
    return rows


if __name__ == "__main__":  # pragma: no cover
    for row in benchmark():
        print(
            f"{row['mesh']:>18}: {row['candidates']:6d} candidates, {row['collision_free']:6d} collision-free "
            f"in {row['seconds']:.2f} s -> {row['candidates_per_s']:8.0f} candidates/s, "
            f"{row['labels_per_s']:8.0f} labels/s"
        )
