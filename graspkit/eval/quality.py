"""Analytic grasp quality: gripper collision, finger contacts by closing the jaws, force closure
swept over friction coefficients (GraspNet-1Billion style), and ranked-set precision / AP.

Conventions:
    * Units: metres, radians. Poses are ``T_target_from_source`` ``(4, 4)``; grasps are canonical
      gripper poses (:mod:`graspkit.core.gripper`): ``+z`` approach, ``+x`` closing from finger 0
      (contact ``P1``, at ``x = -opening/2``) to finger 1 (``P2``, at ``x = +opening/2``), origin at
      the hand base ``contact_depth`` behind the contact baseline.
    * A scene is a list of ``(trimesh.Trimesh, T_world_from_mesh)`` pairs in the grasps' frame
      (any frame name; typically ``"base"``). Mesh face normals point outwards (trimesh's winding
      convention; watertight meshes give the intended result).
    * Every output is host numpy; geometry is float64 whatever the grasps' dtype (ray casting is
      trimesh's, in float64). Torch grasps are accepted and converted (evaluation is not
      differentiated).

Pipeline (:func:`quality_score`):

0. The jaws start from the grasp's *opening*: its width (contact-to-contact, as
   :class:`~graspkit.core.grasps.GraspSet` stores it) plus :data:`OPENING_MARGIN` (default 1 cm,
   the labelling's own margin), at most ``max_width`` — at the bare width a perfect grasp's pads
   lie on the surface, which python-fcl counts as collision.
1. :func:`gripper_collision` — palm and fingers (the gripper's collision boxes) at that
   opening against every scene mesh (objects and obstacles such as the table), by
   :func:`graspkit.data.labels.collision_free_mask` (python-fcl).
2. :func:`finger_contacts` — each jaw closes along the closing axis from the opening until its
   pad first touches a mesh (the object is static and each jaw stops on its own, as dex-net's
   ``close_fingers`` that GraspNet-1Billion's evaluation uses). Each pad is sampled by a grid of
   rays cast inwards (one batched trimesh call per mesh).
3. :func:`force_closure` — the antipodal condition of a two-finger point contact with Coulomb
   friction ``mu``: the contact line lies inside both friction cones,
   ``angle(x, -n1) <= atan(mu)`` and ``angle(-x, -n2) <= atan(mu)`` with ``x = (P2 - P1)/|P2 - P1|``
   and ``n1, n2`` the outward surface normals (:func:`graspkit.data.labels.in_friction_cone`, the
   labelling's own test, so labels and evaluation agree).
4. ``mu_min`` = the smallest ``mu`` of the sweep (default GraspNet-1Billion's
   ``(1.2, 1.0, 0.8, 0.6, 0.4, 0.2)``) for which the grasp is force closure; ``inf`` where none is
   or the grasp is rejected (collision, or the jaws do not close on one object). The quality is
   ``(max(mus) + min(mus) - mu_min) / max(mus)`` for the grasps that pass, 0 otherwise — see
   :func:`quality_from_mu`.

Metrics (:func:`precision_at_k`, :func:`average_precision`): GraspNet-1Billion's definitions on
the ``mu_min`` scores of grasps ranked by predicted confidence (:func:`rank_by_confidence`).

Run ``python benchmarks/quality_speed.py`` for the throughput (analytic checks/s).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from graspkit.core.arrays import Array, as_float_array, is_torch, to_numpy
from graspkit.core.checks import check_finite, check_shape
from graspkit.core.errors import NonFiniteError, ParameterError, ShapeError, WidthError, format_indices
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.labels import check_mesh_poses, collision_free_mask, in_friction_cone

if TYPE_CHECKING:  # pragma: no cover
    pass

__all__ = [
    "CONTACT_TOL",
    "GRASPNET_MUS",
    "OPENING_MARGIN",
    "FingerContacts",
    "GraspQuality",
    "average_precision",
    "finger_contacts",
    "force_closure",
    "gripper_collision",
    "pad_ray_grid",
    "precision_at_k",
    "precision_table",
    "quality_from_mu",
    "quality_score",
    "rank_by_confidence",
]

GRASPNET_MUS: tuple[float, ...] = (1.2, 1.0, 0.8, 0.6, 0.4, 0.2)
"""Friction coefficients of GraspNet-1Billion's evaluation sweep (largest first)."""

CONTACT_TOL = 3e-3
"""Rays of one pad whose hit lies within this distance (m) of the pad's first touch form its
contact patch: the pad's compliance (a soft pad, or MuJoCo's soft contacts, yields a few mm).

With rigid pads (``1e-5``) a flat pad inside a concave wall touches only at its lateral edges, so
the contact line of a grasp across a cup's or glass's wall runs almost tangent to the wall and
fails force closure for any ``mu`` — for 80-99 % of the labeller's own antipodal grasps on
tumblers, mugs, bowls and wine glasses at ``mu = 0.5`` — while the physics trial holds them. A
pad that yields 3 mm reaches the wall under its centre too (the sagitta of a 2 cm pad on a 3 cm
radius is 1.7 mm), and 80-97 % of those labels pass. A flat face parallel to the pad still
touches with all its rays at once; a face inclined to the pad adds the rays within 3 mm."""

INSIDE_TOL = 1e-9
"""A ray starts inside a mesh if it meets a back face of it more than this (m) before its first
front face of it (a ray grazing an edge enters and leaves at one point)."""

OPENING_MARGIN = 0.01
"""Default extra opening (m) over a grasp's width that the jaws start from
(``graspkit.data.labels.sample_antipodal_grasps`` checks collisions with the same margin)."""

MU_RTOL = 1e-6
"""Relative slack of the success test ``mu_min <= threshold_mu`` so that a float32 copy of a
friction coefficient still compares equal to the float64 threshold."""

Mesh = tuple[Any, Array]
"""``(trimesh.Trimesh, T_world_from_mesh (4, 4))``."""


# ---------------------------------------------------------------------------------------------
# 1. collision
# ---------------------------------------------------------------------------------------------
def gripper_collision(
    grasps: GraspSet,
    obstacles: Sequence[Mesh],
    gripper: ParallelJawGripper,
    *,
    opening: float | Array | None = None,
    opening_margin: float = OPENING_MARGIN,
) -> np.ndarray:
    """Which grasps' gripper (palm and both fingers, opened to ``opening``) intersects the scene.

    A thin wrapper of :func:`graspkit.data.labels.collision_free_mask` (python-fcl; touching
    counts as collision) that returns the *collision* mask and defaults the opening to the
    grasps' widths plus ``opening_margin``.

    Args:
        grasps: ``N`` grasps in the scene frame.
        obstacles: ``(mesh, T_world_from_mesh)`` pairs: the objects and e.g. the table.
        gripper: gripper whose :meth:`~ParallelJawGripper.collision_boxes` are tested.
        opening: contact-to-contact finger opening, m, scalar or ``(N,)``; ``None`` (default) =
            ``min(grasps.widths + opening_margin, max_width)`` (``collision_free_mask``'s own
            default is fully open).
        opening_margin: extra opening over the widths when ``opening`` is None, m, ``>= 0``.

    Returns:
        ``(N,)`` numpy bool, ``True`` = in collision.

    Raises:
        WidthError: an opening outside ``[0, gripper.max_width]``. ParameterError, ShapeError,
        NonFiniteError: bad grasps, obstacles or opening.
    """
    _check_grasps(grasps)
    openings = _openings(grasps, gripper, opening, opening_margin)
    return ~collision_free_mask(grasps, obstacles, gripper, opening=openings)


# ---------------------------------------------------------------------------------------------
# 2. finger contacts
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FingerContacts:
    """Where each jaw of each grasp first touches the scene when the gripper closes.

    Finger ``0`` is the one at ``x = -opening/2`` closing along ``+x`` (contact ``P1``), finger
    ``1`` the one at ``+opening/2`` closing along ``-x`` (``P2``). All arrays are numpy, in the
    grasps' (scene) frame, metres.

    Attributes:
        points: ``(N, 2, 3)`` contact points: the centroid of the pad's contact patch (the rays that
            touch within :data:`CONTACT_TOL` of the first touch, on the same mesh); zeros where
            ``touched`` is False.
        normals: ``(N, 2, 3)`` outward unit surface normals there (normalised mean of the patch's
            face normals); zeros where ``touched`` is False.
        object_index: ``(N, 2)`` int64 index into the mesh list of the touched mesh, ``-1`` for none.
        travel: ``(N, 2)`` distance each jaw moved before touching, m; ``inf`` where none.
        opening: ``(N,)`` opening the jaws closed from, m.
        width: ``(N,)`` jaw-to-jaw width at contact, ``opening - travel[:, 0] - travel[:, 1]``, m,
            where both jaws touch; ``0.0`` (fully closed) otherwise. Negative when the pads would
            have to pass each other (contacts on different objects or far apart in the pad plane).
        touched: ``(N, 2)`` bool, the jaw's pad hits a mesh front face within its travel
            (``<= opening``).
        penetrating: ``(N, 2)`` bool, some ray of the pad starts inside a mesh (within the ray's
            travel it meets a back face of that mesh before any front face of it): the pad
            overlaps a solid before closing. A pad deep inside a solid whose rays leave it
            beyond ``opening`` is not seen here (:func:`gripper_collision` catches it).
        patch_size: ``(N, 2)`` int64 number of rays in the contact patch (0 where not touched).
        same_object: ``(N,)`` bool, both jaws touch the same mesh.
        width_ok: ``(N,)`` bool, both jaws touch and ``0 <= width <= max_width``.
    """

    points: np.ndarray
    normals: np.ndarray
    object_index: np.ndarray
    travel: np.ndarray
    opening: np.ndarray
    width: np.ndarray
    touched: np.ndarray
    penetrating: np.ndarray
    patch_size: np.ndarray
    same_object: np.ndarray
    width_ok: np.ndarray

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def valid(self) -> np.ndarray:
        """``(N,)`` bool: both jaws touch the same mesh, the width is in range and neither pad
        starts inside a mesh — the contacts a force-closure test can use."""
        return self.same_object & self.width_ok & ~self.penetrating.any(axis=1)


def pad_ray_grid(gripper: ParallelJawGripper, pad_rays: tuple[int, int] = (3, 3)) -> np.ndarray:
    """``(R, 2)`` pad sample coordinates ``(y, z)`` in the gripper frame, m, ``R = ny * nz``.

    The pad is the finger's inner face across its whole breadth, ``|y| <= finger_breadth / 2``,
    and from ``2 contact_depth - fingertip_depth`` to ``fingertip_depth`` along ``z`` (centred on
    the contact baseline, reaching the fingertip). Samples form an ``ny x nz`` grid that includes
    the pad's edges (``linspace``); a count of 1 is the pad's centre line, so ``(1, 1)`` is the
    single ray through the nominal contact ``(y, z) = (0, contact_depth)``. Ordered y-major.

    Raises:
        ParameterError: a count below 1.
    """
    if (
        not isinstance(pad_rays, tuple | list)
        or len(pad_rays) != 2
        or any(isinstance(c, bool) or not isinstance(c, int | np.integer) or c < 1 for c in pad_rays)
    ):
        raise ParameterError(f"pad_rays: expected two integer ray counts (ny, nz) >= 1, got {pad_rays!r}")
    ny, nz = (int(c) for c in pad_rays)
    half_y = gripper.finger_breadth / 2.0
    half_z = gripper.fingertip_depth - gripper.contact_depth
    ys = np.linspace(-half_y, half_y, ny) if ny > 1 else np.zeros(1)
    zs = gripper.contact_depth + (np.linspace(-half_z, half_z, nz) if nz > 1 else np.zeros(1))
    yy, zz = np.meshgrid(ys, zs, indexing="ij")
    return np.stack([yy.reshape(-1), zz.reshape(-1)], axis=-1)


def finger_contacts(
    grasps: GraspSet,
    meshes: Sequence[Mesh],
    gripper: ParallelJawGripper,
    *,
    opening: float | Array | None = None,
    opening_margin: float = OPENING_MARGIN,
    pad_rays: tuple[int, int] = (3, 3),
    contact_tol: float = CONTACT_TOL,
) -> FingerContacts:
    """Close both jaws of every grasp and find where each pad first touches a mesh.

    Model: the meshes are static and each jaw moves on its own along the closing axis from
    ``x = -+opening/2`` towards the other jaw's start (at most ``opening``) until its pad touches
    a front face (dex-net's ``close_fingers``). Each pad is sampled by :func:`pad_ray_grid`; every
    sample casts a ray inwards (finger 0 along ``+x``, finger 1 along ``-x``, gripper frame), all
    ``N * 2 * R`` rays in one trimesh call per mesh after a vectorised ray-vs-bounding-box test.
    A jaw's first touch is its shortest ray hit; its contact patch is the rays that hit the same
    mesh within ``contact_tol`` of it; the contact is the patch centroid, with the normalised mean
    of the patch's face normals (the first-touching ray's normal if they cancel).

    Args:
        grasps: ``N`` grasps in the scene frame.
        meshes: ``(mesh, T_world_from_mesh)`` pairs the jaws may touch; ``object_index`` refers
            to this list.
        gripper: finger geometry (pad size) and ``max_width``.
        opening: opening the jaws close from, m, scalar or ``(N,)``; ``None`` =
            ``min(grasps.widths + opening_margin, max_width)``.
        opening_margin: extra opening over the widths when ``opening`` is None, m, ``>= 0``.
        pad_rays: ``(ny, nz)`` rays per pad across its breadth and along the approach.
        contact_tol: contact-patch tolerance, m, ``>= 0``.

    Returns:
        :class:`FingerContacts`.

    Raises:
        WidthError: an opening outside ``[0, gripper.max_width]``. ParameterError: bad meshes,
        ``pad_rays`` or ``contact_tol``. ShapeError, NonFiniteError: bad poses or opening.
    """
    _check_grasps(grasps)
    openings = _openings(grasps, gripper, opening, opening_margin)
    prepared = check_mesh_poses(meshes, "meshes")
    contact_tol = _check_real(contact_tol, "contact_tol", minimum=0.0)
    grid = pad_ray_grid(gripper, pad_rays)
    n, n_rays = len(grasps), grid.shape[0]
    poses = np.asarray(to_numpy(grasps.poses), dtype=np.float64).reshape(n, 4, 4)
    R, t = poses[:, :3, :3], poses[:, :3, 3]

    # ray origins in the gripper frame, (N, 2, R, 3): finger 0 at -opening/2, finger 1 at +opening/2
    sign = np.array([-1.0, 1.0])
    local = np.empty((n, 2, n_rays, 3))
    local[..., 0] = sign[None, :, None] * openings[:, None, None] / 2.0
    local[..., 1] = grid[None, None, :, 0]
    local[..., 2] = grid[None, None, :, 1]
    origins = np.einsum("nij,nfrj->nfri", R, local) + t[:, None, None, :]
    dirs = np.broadcast_to(-sign[None, :, None, None] * R[:, None, None, :, 0], origins.shape)
    max_travel = np.broadcast_to(openings[:, None, None], (n, 2, n_rays))

    o, d, reach = origins.reshape(-1, 3), np.ascontiguousarray(dirs).reshape(-1, 3), max_travel.reshape(-1)
    dist, obj, loc, nrm, inside = _nearest_hits(o, d, reach, prepared)

    shape = (n, 2, n_rays)
    d_front, obj, inside = dist.reshape(shape), obj.reshape(shape), inside.reshape(shape)
    loc, nrm = loc.reshape((*shape, 3)), nrm.reshape((*shape, 3))
    front = obj >= 0
    penetrating = inside.any(axis=2)

    first = np.argmin(d_front, axis=2)  # (N, 2) first-touching ray per pad
    travel = np.take_along_axis(d_front, first[..., None], axis=2)[..., 0]
    touched = np.isfinite(travel)
    object_index = np.where(touched, np.take_along_axis(obj, first[..., None], axis=2)[..., 0], -1)
    patch = front & (d_front <= travel[..., None] + contact_tol) & (obj == object_index[..., None])
    patch &= touched[..., None]
    patch_size = patch.sum(axis=2)
    weight = patch / np.maximum(patch_size, 1)[..., None]
    points = np.einsum("nfr,nfri->nfi", weight, loc)
    normal_sum = np.einsum("nfr,nfri->nfi", patch.astype(np.float64), nrm)
    norm = np.linalg.norm(normal_sum, axis=-1, keepdims=True)
    first_normal = np.take_along_axis(nrm, first[..., None, None], axis=2)[:, :, 0]
    normals = np.where(norm > 1e-12, normal_sum / np.maximum(norm, 1e-300), first_normal)
    normals = np.where(touched[..., None], normals, 0.0)

    both = touched.all(axis=1)
    width = np.where(both, openings - np.where(touched, travel, 0.0).sum(axis=1), 0.0)
    same_object = both & (object_index[:, 0] == object_index[:, 1])
    width_ok = both & (width >= 0.0) & (width <= gripper.max_width)
    return FingerContacts(
        points=points,
        normals=normals,
        object_index=object_index.astype(np.int64),
        travel=travel,
        opening=openings,
        width=width,
        touched=touched,
        penetrating=penetrating,
        patch_size=patch_size.astype(np.int64),
        same_object=same_object,
        width_ok=width_ok,
    )


def _nearest_hits(
    origins: np.ndarray, dirs: np.ndarray, reach: np.ndarray, prepared: list[tuple[Any, np.ndarray]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Nearest front-face hit of each ray over all meshes within ``[0, reach]`` along the ray,
    and whether the ray starts inside some mesh.

    A hit is a front face where the outward face normal opposes the ray (``n . d < 0``). A ray
    starts inside mesh ``k`` if, within its reach, it meets a back face of ``k`` more than
    :data:`INSIDE_TOL` before its first front face of ``k`` (or meets no front face of ``k``);
    the slack keeps a ray grazing an edge (entering and leaving at one point) outside.
    Coincident faces of different meshes (an object resting on the table) are therefore no
    tie: the resting object's bottom is a back face for a ray coming from inside it.

    Returns ``(distance (M,), inf for none; mesh index (M,), -1 for none; location (M, 3);
    outward face normal (M, 3); inside (M,) bool)``, world frame. Hits up to 1e-6 m behind the
    origin (trimesh's forward slack) count as distance 0; equal distances on two meshes go to
    the first mesh in the list.
    """
    m = origins.shape[0]
    best = np.full(m, np.inf)
    best_obj = np.full(m, -1, dtype=np.int64)
    best_loc = np.zeros((m, 3))
    best_nrm = np.zeros((m, 3))
    inside = np.zeros(m, dtype=bool)
    for k, (mesh, T) in enumerate(prepared):
        R_wm, t_wm = T[:3, :3], T[:3, 3]
        o_local = (origins - t_wm) @ R_wm  # R^T (o - t)
        d_local = dirs @ R_wm
        lo, hi = np.asarray(mesh.bounds, dtype=np.float64)
        cand = np.flatnonzero(_segments_hit_aabb(o_local, d_local, reach, lo, hi))
        if len(cand) == 0:
            continue
        tri, ray, loc = mesh.ray.intersects_id(o_local[cand], d_local[cand], multiple_hits=True, return_locations=True)
        if len(ray) == 0:
            continue
        tri, ray = np.asarray(tri, dtype=np.int64), cand[np.asarray(ray, dtype=np.int64)]
        loc = np.asarray(loc, dtype=np.float64).reshape(-1, 3)
        dist = np.maximum(np.einsum("ij,ij->i", loc - o_local[ray], d_local[ray]), 0.0)
        normals = np.asarray(mesh.face_normals, dtype=np.float64)[tri]
        is_front = np.einsum("ij,ij->i", normals, d_local[ray]) < 0.0
        keep = dist <= reach[ray]
        tri, ray, loc, dist, normals, is_front = (a[keep] for a in (tri, ray, loc, dist, normals, is_front))

        first_back = _first_per_ray(ray[~is_front], dist[~is_front], m)
        front_ray, front_dist = ray[is_front], dist[is_front]
        order = np.lexsort((front_dist, front_ray))  # by ray, then distance
        head = np.ones(len(order), dtype=bool)
        head[1:] = front_ray[order][1:] != front_ray[order][:-1]
        pick = np.flatnonzero(is_front)[order[head]]  # each ray's nearest front hit on this mesh
        first_front = np.full(m, np.inf)
        first_front[ray[pick]] = dist[pick]
        inside |= first_back < first_front - INSIDE_TOL

        closer = dist[pick] < best[ray[pick]]
        pick = pick[closer]
        r = ray[pick]
        best[r] = dist[pick]
        best_obj[r] = k
        best_loc[r] = loc[pick] @ R_wm.T + t_wm
        best_nrm[r] = normals[pick] @ R_wm.T
    return best, best_obj, best_loc, best_nrm, inside


def _first_per_ray(ray: np.ndarray, dist: np.ndarray, m: int) -> np.ndarray:
    """``(m,)`` smallest ``dist`` per ray index (``inf`` where a ray has none)."""
    out = np.full(m, np.inf)
    np.minimum.at(out, ray, dist)
    return out


def _segments_hit_aabb(
    origins: np.ndarray, dirs: np.ndarray, length: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """``(M,)`` bool: the segments ``o + s d, s in [0, length]`` may meet the box ``[lo, hi]``
    (slab test, conservative by 1e-9 m)."""
    slack = 1e-9
    lo, hi = lo - slack, hi + slack
    parallel = np.abs(dirs) < 1e-300
    safe = np.where(parallel, 1.0, dirs)
    t1, t2 = (lo - origins) / safe, (hi - origins) / safe
    inside = (origins >= lo) & (origins <= hi)
    t_near = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    t_far = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    enter = np.maximum(t_near.max(axis=1), 0.0)
    leave = np.minimum(t_far.min(axis=1), length)
    return enter <= leave + slack


# ---------------------------------------------------------------------------------------------
# 3. force closure and the GraspNet-style score
# ---------------------------------------------------------------------------------------------
def force_closure(contacts: FingerContacts, mu: float | Sequence[float] | Array) -> np.ndarray:
    """Two-finger point-contact force closure with Coulomb friction ``mu`` (antipodal test).

    With ``x = (P2 - P1) / |P2 - P1|`` (finger 0's contact to finger 1's) and outward normals
    ``n1, n2``: ``angle(x, -n1) <= atan(mu)`` and ``angle(-x, -n2) <= atan(mu)`` (each jaw's
    squeezing force along the contact line lies in its friction cone), via
    :func:`graspkit.data.labels.in_friction_cone` (slack ``ANGLE_TOL`` = 1e-6 rad, so
    ``mu = tan(alpha)`` passes a face tilted by ``alpha``). Contacts that are not
    :attr:`FingerContacts.valid`, or coincide (``P1 == P2``), are never force closure. The
    normals are oriented (outward), unlike dex-net's test, which takes ``|n . x|``.

    Args:
        contacts: from :func:`finger_contacts`.
        mu: a friction coefficient ``>= 0``, or ``(M,)`` of them.

    Returns:
        ``(N,)`` bool for a scalar ``mu``; ``(M, N)`` for ``M`` coefficients.

    Raises:
        ParameterError: a negative or non-real ``mu``; NonFiniteError: NaN/inf ``mu``.
        ShapeError: ``mu`` with more than one dimension.
    """
    if not isinstance(contacts, FingerContacts):
        raise ParameterError(f"contacts: expected FingerContacts, got {type(contacts).__name__}")
    mus = _check_mu_array(mu, "mu", allow_zero=True)
    n = len(contacts)
    ok = contacts.valid.copy()
    p1, p2 = contacts.points[:, 0], contacts.points[:, 1]
    length = np.linalg.norm(p2 - p1, axis=-1)
    ok &= length > 0.0
    x = np.zeros((n, 3))
    x[ok] = (p2 - p1)[ok] / length[ok, None]
    n1, n2 = contacts.normals[:, 0], contacts.normals[:, 1]
    out = np.zeros((mus.size, n), dtype=bool)
    for j, m in enumerate(mus.reshape(-1)):  # a handful of coefficients, vectorised over grasps
        out[j, ok] = in_friction_cone(x[ok], n1[ok], n2[ok], float(m))
    return out[0] if mus.ndim == 0 else out


def quality_from_mu(mu_min: Array, mus: Sequence[float] = GRASPNET_MUS) -> np.ndarray:
    """Map GraspNet scores (the smallest passing friction coefficient) to a quality in ``[0, 1]``.

    ``quality = (max(mus) + min(mus) - mu_min) / max(mus)`` where ``0 < mu_min <= max(mus)``,
    else 0 (``inf``, GraspNet's ``-1`` and 0 mean not force closure / rejected). Lower friction
    needed is better; the top value 1 is reached at ``mu_min = min(mus)`` and a pass at
    ``max(mus)`` still scores ``min(mus) / max(mus) > 0``. For GraspNet-1Billion's label sweep
    ``mus = (1.0, 0.9, ..., 0.1)`` this is exactly its ``1.1 - mu``; for the evaluation sweep
    ``(1.2, ..., 0.2)`` it is ``(1.4 - mu) / 1.2``, i.e. ``1/6, 2/6, ..., 1`` for ``1.2 ... 0.2``
    (GraspNet's ``1.1 - mu`` would give ``-0.1`` at ``mu = 1.2``).

    Args:
        mu_min: ``(...)`` scores.
        mus: the sweep the scores come from (positive, finite, distinct).

    Returns:
        ``(...)`` float64 qualities.
    """
    sweep = _check_mus(mus)
    hi, lo = float(sweep.max()), float(sweep.min())
    mu = np.asarray(to_numpy(as_float_array(mu_min)), dtype=np.float64)
    if np.isnan(mu).any():
        raise NonFiniteError(f"mu_min: contains NaN at indices {format_indices(np.isnan(mu).reshape(-1))}")
    passed = (mu > 0.0) & (mu <= hi * (1.0 + MU_RTOL))
    return np.where(passed, np.clip((hi + lo - mu) / hi, 0.0, 1.0), 0.0)


@dataclass(frozen=True)
class GraspQuality:
    """Result of :func:`quality_score` for ``N`` grasps (numpy).

    Attributes:
        mu_min: ``(N,)`` GraspNet score: the smallest coefficient of ``mus`` for which the grasp
            is force closure; ``inf`` where it is for none or the grasp is rejected.
        quality: ``(N,)`` :func:`quality_from_mu` of ``mu_min``, in ``[0, 1]``, 0 where rejected.
        collision: ``(N,)`` bool, gripper (at the opening) intersects a scene mesh.
        rejected: ``(N,)`` bool, ``collision`` or the contacts are not valid (not both jaws on
            the same *object*, width out of range, a pad inside a mesh).
        force_closure: ``(M, N)`` bool per coefficient of ``mus`` (False where rejected).
        mus: ``(M,)`` the sweep, in the order given.
        contacts: the :class:`FingerContacts` (``object_index`` into ``objects + obstacles``).
    """

    mu_min: np.ndarray
    quality: np.ndarray
    collision: np.ndarray
    rejected: np.ndarray
    force_closure: np.ndarray
    mus: np.ndarray
    contacts: FingerContacts

    def __len__(self) -> int:
        return int(self.mu_min.shape[0])


def quality_score(
    grasps: GraspSet,
    objects: Sequence[Mesh],
    gripper: ParallelJawGripper,
    *,
    obstacles: Sequence[Mesh] = (),
    mus: Sequence[float] = GRASPNET_MUS,
    opening: float | Array | None = None,
    opening_margin: float = OPENING_MARGIN,
    pad_rays: tuple[int, int] = (3, 3),
    contact_tol: float = CONTACT_TOL,
) -> GraspQuality:
    """GraspNet-1Billion-style analytic quality of ``N`` grasps in a scene.

    1. Collision: :func:`gripper_collision` at ``opening`` against ``objects + obstacles``.
    2. Contacts: :func:`finger_contacts` against ``objects + obstacles`` (so the table can stop
       a jaw); a grasp needs both jaws on the same mesh of ``objects`` (index ``< len(objects)``).
    3. Force closure for every ``mu`` in ``mus`` (:func:`force_closure`); ``mu_min`` = the
       smallest passing one (force closure is monotone in ``mu``), ``inf`` if none.
    4. Rejected grasps (collision, or contacts not valid / not on an object) get ``mu_min = inf``
       and quality 0; the others :func:`quality_from_mu`.

    Args:
        grasps: ``N`` grasps in the scene frame.
        objects: ``(mesh, T_world_from_mesh)`` pairs of the graspable objects.
        gripper: the gripper (collision boxes, pads, ``max_width``).
        obstacles: non-graspable scene meshes (the table), same form.
        mus: friction sweep, positive, finite, distinct (default GraspNet-1Billion's).
        opening: the jaws' starting opening, m, scalar or ``(N,)``; ``None`` =
            ``min(grasps.widths + opening_margin, max_width)``.
        opening_margin: extra opening over the widths when ``opening`` is None, m, ``>= 0``.
        pad_rays, contact_tol: as :func:`finger_contacts`.

    Returns:
        :class:`GraspQuality`.

    Example:
        >>> import numpy as np, trimesh
        >>> g = ParallelJawGripper.panda()
        >>> box = trimesh.creation.box(extents=(0.04, 0.06, 0.06))  # on the table, centre z = 3 cm
        >>> T_box = np.eye(4); T_box[2, 3] = 0.03
        >>> pose = np.diag([1.0, -1.0, -1.0, 1.0]); pose[2, 3] = 0.04 + g.contact_depth  # top-down
        >>> grasps = GraspSet(poses=pose[None], widths=[0.04], frame="base")
        >>> q = quality_score(grasps, [(box, T_box)], g)
        >>> q.mu_min.tolist(), q.quality.tolist(), q.contacts.points[0, :, 0].round(6).tolist()
        ([0.2], [1.0], [-0.02, 0.02])

    Raises:
        ParameterError: no objects, bad meshes or ``mus``; WidthError, ShapeError,
        NonFiniteError: as :func:`finger_contacts`.
    """
    _check_grasps(grasps)
    sweep = _check_mus(mus)
    objects, obstacles = list(objects), list(obstacles)
    if not objects:
        raise ParameterError("objects: need at least one graspable (mesh, T_world_from_mesh) pair")
    scene = objects + obstacles
    openings = _openings(grasps, gripper, opening, opening_margin)
    collision = gripper_collision(grasps, scene, gripper, opening=openings)
    contacts = finger_contacts(grasps, scene, gripper, opening=openings, pad_rays=pad_rays, contact_tol=contact_tol)
    on_object = contacts.object_index[:, 0] < len(objects)
    rejected = collision | ~contacts.valid | ~on_object
    fc = force_closure(contacts, sweep) & ~rejected[None, :]
    mu_min = np.where(fc, sweep[:, None], np.inf).min(axis=0)
    return GraspQuality(
        mu_min=mu_min,
        quality=quality_from_mu(mu_min, sweep),
        collision=collision,
        rejected=rejected,
        force_closure=fc,
        mus=sweep,
        contacts=contacts,
    )


# ---------------------------------------------------------------------------------------------
# 4. ranked-set metrics (GraspNet-1Billion)
# ---------------------------------------------------------------------------------------------
def rank_by_confidence(mu_min: Array, confidence: Array) -> np.ndarray:
    """``mu_min`` reordered by descending ``confidence`` along the last axis (stable: ties keep
    their input order).

    Args:
        mu_min: ``(..., n)`` GraspNet scores.
        confidence: ``(..., n)`` predicted confidences (finite).

    Returns:
        ``(..., n)`` float64.
    """
    mu = _scores(mu_min, "mu_min")
    conf = np.asarray(to_numpy(as_float_array(confidence)), dtype=np.float64)
    if conf.shape != mu.shape:
        raise ShapeError(f"confidence: expected shape {mu.shape} (as mu_min), got {conf.shape}")
    check_finite(conf, "confidence")
    order = np.argsort(-conf, axis=-1, kind="stable")
    return np.take_along_axis(mu, order, axis=-1)


def precision_table(mu_ranked: Array, top_k: int = 50, mus: Sequence[float] = GRASPNET_MUS) -> np.ndarray:
    """GraspNet-1Billion precision@k for ``k = 1..top_k`` and each threshold in ``mus``.

    ``P[k, mu] = #{i < min(k, n) : 0 < mu_ranked[i] <= mu} / k`` — a grasp succeeds at ``mu``
    if it is force closure at ``mu`` (its score is positive and at most ``mu``, with relative
    slack ``MU_RTOL``); the denominator stays ``k`` when fewer than ``k`` grasps were predicted
    (missing grasps count as failures), as in graspnetAPI's evaluation.

    Args:
        mu_ranked: ``(..., n)`` scores (``mu_min``; ``inf``, 0 or GraspNet's ``-1`` = failed), in
            descending order of predicted confidence (see :func:`rank_by_confidence`).
        top_k: largest ``k`` (>= 1).
        mus: thresholds (positive, finite, distinct).

    Returns:
        ``(..., top_k, M)`` float64.
    """
    mu = _scores(mu_ranked, "mu_ranked")
    top_k = _check_count(top_k, "top_k")
    sweep = _check_mus(mus)
    head = mu[..., :top_k]
    success = (head[..., :, None] > 0.0) & (head[..., :, None] <= sweep * (1.0 + MU_RTOL))  # (..., h, M)
    missing = top_k - head.shape[-1]  # fewer grasps than top_k: they count as failures
    if missing:
        success = np.concatenate([success, np.zeros((*mu.shape[:-1], missing, sweep.size), dtype=bool)], axis=-2)
    hits = np.cumsum(success, axis=-2, dtype=np.float64)
    k = np.arange(1, top_k + 1, dtype=np.float64)[:, None]
    return hits / k


def precision_at_k(mu_ranked: Array, k: int | Array, threshold_mu: float) -> np.ndarray:
    """GraspNet-1Billion precision@k at one friction threshold (see :func:`precision_table`).

    Args:
        mu_ranked: ``(..., n)`` scores in descending order of confidence.
        k: an integer ``>= 1`` or an integer array of them.
        threshold_mu: friction coefficient, positive and finite.

    Returns:
        ``(..., *k.shape)`` float64 (a 0-d array for 1-D scores and an integer ``k``).

    Example:
        >>> precision_at_k([0.2, np.inf, 0.6, 1.2], [1, 2, 3, 4, 5], 0.6).tolist()
        [1.0, 0.5, 0.6666666666666666, 0.5, 0.4]
    """
    kk = np.asarray(to_numpy(k) if is_torch(k) else k)
    if kk.dtype == bool or not np.issubdtype(kk.dtype, np.integer):
        raise ParameterError(f"k: expected integers >= 1, got dtype {kk.dtype}")
    if (kk < 1).any():
        raise ParameterError(f"k: must be >= 1, got {kk.min()}")
    threshold = _check_real(threshold_mu, "threshold_mu", minimum=0.0)
    if threshold == 0.0:
        raise ParameterError("threshold_mu: must be > 0 (no grasp is force closure at mu = 0 in GraspNet's sense)")
    table = precision_table(mu_ranked, int(kk.max()) if kk.size else 1, (threshold,))[..., 0]  # (..., K)
    return table[..., kk - 1]


def average_precision(mu_ranked: Array, top_k: int = 50, mus: Sequence[float] = GRASPNET_MUS) -> np.ndarray:
    """GraspNet-1Billion AP: the mean of :func:`precision_table` over ``k = 1..top_k`` and over
    the thresholds ``mus`` (``mus=(0.8,)`` gives AP_0.8, ``(0.4,)`` AP_0.4). GraspNet then
    averages this over scenes/views; that aggregation is the caller's.

    Args:
        mu_ranked: ``(..., n)`` scores in descending order of confidence.
        top_k: largest ``k`` (GraspNet: 50).
        mus: thresholds.

    Returns:
        ``(...)`` float64 in ``[0, 1]``.
    """
    return precision_table(mu_ranked, top_k, mus).mean(axis=(-2, -1))


# ---------------------------------------------------------------------------------------------
# validators
# ---------------------------------------------------------------------------------------------
def _check_grasps(grasps) -> None:
    if not isinstance(grasps, GraspSet):
        raise ParameterError(f"grasps: expected a GraspSet, got {type(grasps).__name__}")


def _openings(grasps: GraspSet, gripper: ParallelJawGripper, opening, opening_margin) -> np.ndarray:
    """``(N,)`` float64 openings, checked against ``[0, max_width]``: ``opening`` as given, or
    (``None``) the grasps' widths plus ``opening_margin``, clipped to ``max_width``."""
    if not isinstance(gripper, ParallelJawGripper):
        raise ParameterError(f"gripper: expected a ParallelJawGripper, got {type(gripper).__name__}")
    margin = _check_real(opening_margin, "opening_margin", minimum=0.0)
    n = len(grasps)
    src = grasps.widths if opening is None else opening
    name = "grasps.widths" if opening is None else "opening"
    openings = np.asarray(to_numpy(as_float_array(src)), dtype=np.float64)
    if openings.ndim == 0:
        openings = np.full(n, float(openings))
    check_shape(openings, (), name, batch_ndim=1)
    if openings.shape[0] != n:
        raise ShapeError(f"{name}: has {openings.shape[0]} entries but grasps has {n}")
    check_finite(openings, name)
    bad = (openings < 0) | (openings > gripper.max_width * (1 + 1e-9))
    if bad.any():
        raise WidthError(f"{name}: outside [0, {gripper.max_width}] at indices {format_indices(bad)}")
    if opening is None:
        openings = openings + margin
    return np.minimum(openings, gripper.max_width)


def _check_real(value, name: str, *, minimum: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ParameterError(f"{name}: expected a real number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise NonFiniteError(f"{name}: must be finite, got {value}")
    if value < minimum:
        raise ParameterError(f"{name}: must be >= {minimum}, got {value}")
    return value


def _check_count(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ParameterError(f"{name}: expected an integer, got {value!r}")
    if value < 1:
        raise ParameterError(f"{name}: must be >= 1, got {value}")
    return int(value)


def _check_mu_array(mu, name: str, *, allow_zero: bool) -> np.ndarray:
    """Friction coefficient(s) as a float64 array of ndim 0 or 1."""
    if isinstance(mu, bool | str) or (isinstance(mu, np.ndarray) and mu.dtype == bool):
        raise ParameterError(f"{name}: expected real friction coefficients, got {mu!r}")
    try:
        arr = np.asarray(to_numpy(mu) if is_torch(mu) else mu, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name}: expected real friction coefficients, got {mu!r}") from exc
    if arr.ndim > 1:
        raise ShapeError(f"{name}: expected a scalar or shape (M,), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise NonFiniteError(f"{name}: must be finite, got {arr.tolist()}")
    bad = arr < 0 if allow_zero else arr <= 0
    if bad.any():
        op = ">=" if allow_zero else ">"
        raise ParameterError(f"{name}: friction coefficients must be {op} 0, got {arr.tolist()}")
    return arr


def _check_mus(mus) -> np.ndarray:
    """A sweep: ``(M,)`` positive, finite, distinct coefficients, ``M >= 1``."""
    arr = _check_mu_array(mus, "mus", allow_zero=False)
    if arr.ndim != 1 or arr.size == 0:
        raise ShapeError(f"mus: expected a non-empty sequence of friction coefficients, got shape {arr.shape}")
    if np.unique(arr).size != arr.size:
        raise ParameterError(f"mus: coefficients must be distinct, got {arr.tolist()}")
    return arr


def _scores(x, name: str) -> np.ndarray:
    """Scores ``(..., n)`` as float64, NaN rejected (``inf`` allowed: not force closure)."""
    arr = np.asarray(to_numpy(as_float_array(x)), dtype=np.float64)
    if arr.ndim == 0:
        raise ShapeError(f"{name}: expected shape (..., n), got a scalar")
    nan = np.isnan(arr)
    if nan.any():
        rows = nan.reshape(-1, arr.shape[-1]).any(axis=1) if arr.ndim > 1 else nan
        raise NonFiniteError(f"{name}: contains NaN at indices {format_indices(rows)}")
    return arr
