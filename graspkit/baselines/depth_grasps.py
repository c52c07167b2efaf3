"""A geometric 6-DoF grasp detector on one depth image, and pipelines that run it.

:class:`DepthAntipodalDetector` stands in for depth-based Contact-GraspNet in MonoGraspNet's
comparison (Zhai et al., MonoGraspNet, Sec. "Experiments"): given a depth image -- typically the *simulated sensor*
depth (:mod:`graspkit.render.sensor`), with its dropouts and see-through glass -- it returns
scored parallel-jaw grasps in the base frame. :class:`DepthGraspPipeline` runs it on sensor,
ground-truth or monocularly predicted depth (:mod:`graspkit.baselines.mono_depth`) with the same
``predict(batch)`` output as :class:`graspkit.pipeline.GraspPipeline`.

Algorithm (every stage vectorised over points / grasps; numbers are :class:`DepthGraspConfig`
defaults):

1. **Cloud.** Back-project the pixels with ``0 < depth <= max_depth`` (``P = d K^-1 [u, v, 1]^T``,
   OpenCV camera frame), voxel-average at ``voxel_size`` [2 mm], cap at ``max_points`` (random
   subset).
2. **Support plane** (:func:`fit_support_plane`): in the base frame (``T_base_from_cam``), least
   squares (SVD) on the points within ``plane_search_band`` [2 cm] of the nominal table plane
   ``n . p = table_height`` (``n`` the platform normal), refitted once on the inliers within
   ``plane_threshold`` [5 mm]; the nominal plane is kept when the fit has too few points or tilts
   by more than ``plane_max_tilt_deg`` [10 deg]. Points less than ``plane_threshold`` above the
   plane (or below it) are *table*, the rest *object* points; object points higher than
   ``max_object_height`` [0.4 m] or farther than ``workspace_radius`` [1 m] from the base origin
   (in the plane) are obstacles only.
3. **Normals** (:func:`estimate_normals`) of the object points: PCA of the neighbours among the
   ``normal_k`` [16] nearest object points within ``normal_radius`` [12 mm] (scipy ``cKDTree``):
   the eigenvector of the smallest eigenvalue of the neighbourhood covariance, oriented towards
   the camera centre (``n . (c - P) > 0``).
4. **Completion of the unseen side.** One view never shows both contacts of an antipodal pair:
   with outward normals ``n2 = -n1`` and ``P2 = P1 - w n1`` (``w > 0``), a camera at ``c`` sees
   ``P1`` iff ``(c - P1) . n1 > 0`` and ``P2`` iff ``(c - P2) . n2 > 0``, i.e.
   ``P1 . n1 < c . n1 < P1 . n1 - w``, which is impossible. Like other single-view geometric
   detectors, the detector therefore assumes objects *rest on the support*: the object solid is
   the union of columns from the plane up to the observed surface (a 2.5-D height map on a grid
   of ``grid_cell`` [2 mm] in the plane; footprint closed by ``closing_iterations`` [2] and hole
   filling; components under ``min_footprint_cells`` [6] are noise and dropped). Its vertical
   *walls* along the footprint boundary get synthetic surface points (every ``wall_step`` from
   ``wall_min_height`` [5 mm] up to the local height) with horizontal outward normals (the
   gradient of the smoothed footprint). Completed surface = observed object points + wall points.
5. **Contacts.** ``P1`` = ``n_samples`` [500] random completed-surface points whose normal allows
   an approach within ``max_approach_angle_deg`` [60 deg] of ``-n`` (``|n1 . n| <= sin`` of it).
   The ray ``P1 - t n1`` is marched through the height-map solid in steps ``ray_step`` [1 mm] up to
   ``max_width``; where it leaves the solid, ``P2`` is chosen among the ``snap_k`` [8]
   completed-surface points nearest to the exit within ``snap_radius`` [6 mm]: of those whose pair
   with ``P1`` passes the friction-cone test (:func:`graspkit.data.labels.in_friction_cone`,
   Coulomb ``mu`` [0.5], contact axis ``P2 - P1``), the one with the smallest worst cone angle.
   Pairs whose ray leaves through the support (the bottom face) or never leaves within
   ``max_width`` are rejected, as are widths outside ``[min_width, max_width]``.
6. **Grasps.** Closing ``x = (P2 - P1) / w``; the most top-down approach ``z*`` is ``-n`` made
   perpendicular to ``x``; approaches ``z`` are ``z*`` rotated about ``x`` by each of
   ``approach_angles_deg`` [0, +-20, +-40]; those within ``max_approach_angle_deg`` of ``-n`` are
   kept (so ``z . n < 0``, from above). Canonical pose (:mod:`graspkit.core.gripper`):
   ``R = [x, z x x, z]``, origin ``(P1 + P2) / 2 - contact_depth z``, contacts ``[P1, P2]``.
7. **Collisions** (:func:`gripper_collisions_with_points`): the gripper's collision boxes (palm
   and fingers, opened to ``min(w + opening_margin, max_width)``) must contain no point of the
   collision cloud (every observed object point, including those above ``max_object_height`` or
   outside ``workspace_radius``, and the wall points, voxel-averaged at ``collision_voxel`` [4 mm]) within
   ``collision_margin`` [3 mm] (boxes inflated by it: a sampled surface can cut a box corner
   between samples), and no box corner may lie less than ``table_clearance`` [0] above the support
   plane (exact for boxes vs. a plane).
8. **Scores** in ``[0, 1]``: a weighted mean (``score_weights`` [0.4, 0.3, 0.3]) of
   antipodality ``1 - max(a1, a2) / atan(mu)`` (``a1, a2`` the friction-cone angles at the
   contacts; 1 for ``mu = 0``), approach alignment ``-z . n``, and support ``s / (s + support_half)``
   with ``s`` the observed collision-cloud points between the finger pads (the closing region:
   ``|x| < opening / 2``, ``|y| <= finger_breadth / 2``, ``finger_base_depth <= z <= fingertip_depth``
   in the gripper frame). Sorted by score (descending, ties by candidate order), at most
   ``max_grasps`` [300] returned.

Conventions: depth is camera ``z`` in metres, 0 = no measurement; poses are
``T_target_from_source``; grasps are canonical (``+z`` approach, ``+x`` closing from ``P1`` to
``P2``, origin at the hand base); the support is the plane ``n . p = table_height`` of the base
frame (generated scenes: ``n = +z``, table top ``z = 0``). Outputs are float64 numpy; float32 or
float64 input. Everything random comes from ``seed``: the same inputs and seed give the same grasps.

Limits (what this baseline cannot do, by design):
    * Objects are assumed to stand on the support: overhangs are filled down to the table, so
      contacts on the synthetic walls below a bulge (a lying cylinder's lower half, a mug's handle)
      are hallucinated; the far side of an object hidden behind its own visible surface is missing,
      so widths there can be underestimated. Table regions in the object's shadow count as free.
    * Objects wider than ``max_width`` in every direction give no grasps; pairs whose closing axis
      is within ``90 - max_approach_angle_deg`` degrees of the support normal are never approached.
    * No instance segmentation: touching objects merge into one footprint.
    * Near-duplicate grasps are not suppressed (no NMS); callers take the top of the sorted list.
    * Transparent objects the sensor sees through leave only table points, hence no grasps there
      (this is the behaviour the baseline is meant to show).

Run ``python -m graspkit.baselines.depth_grasps`` to print the detector's speed on a synthetic
box scene.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PositiveInt, model_validator

from graspkit.core.arrays import Array, to_numpy
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.checks import as_generator, check_finite, check_pose, check_shape
from graspkit.core.errors import ConfigError, FieldError, ParameterError, ShapeError, WidthError
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.labels import gripper_boxes, in_friction_cone

__all__ = [
    "BaselineError",
    "DepthAntipodalDetector",
    "DepthGraspConfig",
    "DepthGraspPipeline",
    "DepthGraspStats",
    "DepthPrediction",
    "SupportPlane",
    "depth_to_cloud",
    "estimate_normals",
    "fit_support_plane",
    "gripper_collisions_with_points",
    "render_box_scene_depth",
    "voxel_downsample",
]

DepthSource = Literal["sensor", "gt", "mono"]


class BaselineError(ParameterError):
    """A bad input or parameter of a depth baseline (negative depth, a non-unit platform normal,
    a missing monocular model, ...)."""


# ---------------------------------------------------------------------------------------------
# configuration and statistics
# ---------------------------------------------------------------------------------------------
class DepthGraspConfig(BaseModel):
    """Parameters of :class:`DepthAntipodalDetector` (module docstring, stages 1-8).

    Lengths in metres, angles in degrees. ``None`` for ``wall_step`` / ``ray_step`` /
    ``snap_radius`` means ``grid_cell`` / ``grid_cell / 2`` / ``3 grid_cell``.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    n_samples: PositiveInt = 500
    mu: float = Field(0.5, ge=0.0)
    max_depth: float = Field(2.0, gt=0.0)
    voxel_size: float | None = Field(0.002, gt=0.0)
    max_points: PositiveInt = 40_000
    normal_k: int = Field(16, ge=3)
    normal_radius: float = Field(0.012, gt=0.0)
    table_height: float = 0.0
    plane_search_band: float = Field(0.02, gt=0.0)
    plane_threshold: float = Field(0.005, gt=0.0)
    plane_max_tilt_deg: float = Field(10.0, ge=0.0, lt=90.0)
    grid_cell: float = Field(0.002, gt=0.0)
    closing_iterations: int = Field(2, ge=0)
    min_footprint_cells: PositiveInt = 6
    max_object_height: float = Field(0.4, gt=0.0)
    workspace_radius: float = Field(1.0, gt=0.0)
    wall_min_height: float = Field(0.005, ge=0.0)
    wall_step: float | None = Field(None, gt=0.0)
    ray_step: float | None = Field(None, gt=0.0)
    snap_radius: float | None = Field(None, gt=0.0)
    snap_k: PositiveInt = 8
    min_width: float = Field(0.003, ge=0.0)
    approach_angles_deg: tuple[float, ...] = (0.0, 20.0, -20.0, 40.0, -40.0)
    max_approach_angle_deg: float = Field(60.0, gt=0.0, lt=90.0)
    opening_margin: float = Field(0.01, ge=0.0)
    table_clearance: float = 0.0
    collision_voxel: float | None = Field(0.004, gt=0.0)
    collision_margin: float = Field(0.003, ge=0.0)
    support_half: float = Field(10.0, gt=0.0)
    score_weights: tuple[float, float, float] = (0.4, 0.3, 0.3)
    max_grasps: PositiveInt | None = 300
    chunk_elements: PositiveInt = 2_000_000

    @model_validator(mode="after")
    def _check(self) -> DepthGraspConfig:
        if not self.approach_angles_deg:
            raise ValueError("approach_angles_deg: need at least one angle")
        if not all(math.isfinite(a) for a in self.approach_angles_deg):
            raise ValueError("approach_angles_deg: angles must be finite")
        w = self.score_weights
        if any(not math.isfinite(x) or x < 0 for x in w) or sum(w) <= 0:
            raise ValueError(f"score_weights: need finite non-negative weights with a positive sum, got {w}")
        return self

    @property
    def resolved_wall_step(self) -> float:
        return self.grid_cell if self.wall_step is None else self.wall_step

    @property
    def resolved_ray_step(self) -> float:
        return self.grid_cell / 2.0 if self.ray_step is None else self.ray_step

    @property
    def resolved_snap_radius(self) -> float:
        return 3.0 * self.grid_cell if self.snap_radius is None else self.snap_radius


@dataclass(frozen=True)
class DepthGraspStats:
    """What each stage of :meth:`DepthAntipodalDetector.detect` kept (nothing dropped uncounted).

    Attributes:
        n_pixels: pixels with ``0 < depth <= max_depth``.
        n_points: cloud points after voxel averaging and the ``max_points`` cap.
        n_table: points classified as support (on or below the plane).
        n_object: the other points; ``n_object_used`` of them inside the workspace.
        n_normals: used object points with a PCA normal (>= 3 neighbours, not collinear).
        plane_fitted: whether the support plane was fitted (else nominal).
        n_wall: synthetic wall points of the completion.
        n_p1_candidates: completed-surface points whose normal allows a top approach.
        n_samples: contacts ``P1`` drawn.
        n_exit: rays that left the solid within ``max_width`` (not through the support).
        n_antipodal: of those, pairs with a snapped ``P2`` passing the friction cone.
        n_width_ok: of those, pairs with ``min_width <= w <= max_width``.
        n_candidates: grasp poses built (pairs times accepted approach angles).
        n_table_free: candidates whose boxes clear the support plane.
        n_collision_free: of those, candidates with no cloud point inside a box.
        n_returned: grasps returned (``<= max_grasps``).
        seconds: wall time of the call (s).
    """

    n_pixels: int = 0
    n_points: int = 0
    n_table: int = 0
    n_object: int = 0
    n_object_used: int = 0
    n_normals: int = 0
    plane_fitted: bool = False
    n_wall: int = 0
    n_p1_candidates: int = 0
    n_samples: int = 0
    n_exit: int = 0
    n_antipodal: int = 0
    n_width_ok: int = 0
    n_candidates: int = 0
    n_table_free: int = 0
    n_collision_free: int = 0
    n_returned: int = 0
    seconds: float = 0.0


@dataclass(frozen=True)
class SupportPlane:
    """The plane ``normal . p = offset`` (base frame, unit ``normal`` pointing up, metres)."""

    normal: np.ndarray
    offset: float
    fitted: bool

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed heights ``(...)`` of ``(..., 3)`` points above the plane (m)."""
        return points @ self.normal - self.offset


# ---------------------------------------------------------------------------------------------
# point-cloud stages (public: each is tested on its own)
# ---------------------------------------------------------------------------------------------
def _check_depth(depth: Array, intrinsics: CameraIntrinsics) -> np.ndarray:
    d = np.asarray(to_numpy(depth))
    if d.ndim != 2:
        raise ShapeError(f"depth: expected an (H, W) depth image, got shape {d.shape}")
    if d.shape != (intrinsics.height, intrinsics.width):
        raise ShapeError(
            f"depth: shape {d.shape} does not match the intrinsics' {intrinsics.height}x{intrinsics.width} "
            "(height x width)"
        )
    if not np.issubdtype(d.dtype, np.floating):
        raise BaselineError(f"depth: expected a float depth image in metres, got dtype {d.dtype}")
    check_finite(d, "depth")
    if (d < 0).any():
        raise BaselineError(f"depth: {int((d < 0).sum())} negative values (metres; 0 marks no measurement)")
    return d.astype(np.float64, copy=False)


def depth_to_cloud(depth: Array, intrinsics: CameraIntrinsics, *, max_depth: float = np.inf) -> np.ndarray:
    """Camera-frame points of the valid pixels of a depth image.

    Args:
        depth: ``(H, W)`` float, camera ``z`` in metres; ``0`` = no measurement.
        intrinsics: the image's pinhole intrinsics (OpenCV).
        max_depth: pixels deeper than this (m) are ignored.

    Returns:
        ``(M, 3)`` float64 points ``P = d K^-1 [u, v, 1]^T`` of the pixels with
        ``0 < d <= max_depth``, in row-major pixel order.

    Raises:
        ShapeError: ``depth`` not ``(H, W)`` of the intrinsics. NonFiniteError: NaN / inf.
        BaselineError: negative depth or a non-float image.
    """
    d = _check_depth(depth, intrinsics)
    pts = intrinsics.depth_to_points(d)
    valid = (d > 0) & (d <= max_depth)
    return np.ascontiguousarray(pts[valid], dtype=np.float64)


def voxel_downsample(points: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Average the points of each cubic voxel of side ``voxel`` (m), voxels ``floor(p / voxel)``.

    Args:
        points: ``(M, 3)`` finite points.
        voxel: voxel side, ``> 0``.

    Returns:
        ``(means (V, 3), inverse (M,))``: one mean per occupied voxel, ordered by voxel index
        (deterministic), and each input point's voxel.
    """
    check_shape(points, (3,), "points", batch_ndim=1)
    if not voxel > 0:
        raise BaselineError(f"voxel: must be > 0, got {voxel!r}")
    if len(points) == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    keys = np.floor(points / voxel).astype(np.int64)
    keys -= keys.min(axis=0)
    dims = keys.max(axis=0) + 1
    flat = np.ravel_multi_index(keys.T, tuple(int(x) for x in dims))
    _, inverse = np.unique(flat, return_inverse=True)
    inverse = inverse.reshape(-1)
    counts = np.bincount(inverse).astype(np.float64)
    means = np.stack([np.bincount(inverse, weights=points[:, c]) for c in range(3)], axis=1) / counts[:, None]
    return means, inverse


def estimate_normals(
    points: np.ndarray,
    *,
    k: int = 16,
    radius: float = 0.012,
    viewpoint: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray]:
    """PCA surface normals of a point cloud, oriented towards a viewpoint.

    For each point, the neighbourhood is its ``k`` nearest points (itself included) that lie
    within ``radius``; the normal is the unit eigenvector of the smallest eigenvalue of the
    neighbourhood's covariance, flipped so that ``n . (viewpoint - p) >= 0`` (graspkit's outward,
    camera-facing convention when ``viewpoint`` is the camera centre).

    Args:
        points: ``(M, 3)`` points (any frame; ``viewpoint`` in the same frame), metres.
        k: neighbours per point (>= 3).
        radius: neighbours farther than this (m) are ignored.
        viewpoint: ``(3,)`` the sensor origin (camera frame: the origin).

    Returns:
        ``(normals (M, 3) float64, valid (M,) bool)``: ``valid`` is False where fewer than 3
        neighbours were found or they are (numerically) collinear; those normals are 0.
    """
    check_shape(points, (3,), "points", batch_ndim=1)
    if isinstance(k, bool) or int(k) != k or k < 3:
        raise BaselineError(f"k: need an integer >= 3, got {k!r}")
    if not radius > 0:
        raise BaselineError(f"radius: must be > 0, got {radius!r}")
    m = len(points)
    if m == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=bool)
    from scipy.spatial import cKDTree

    k_eff = int(min(k, m))
    dist, idx = cKDTree(points).query(points, k=k_eff, distance_upper_bound=radius)
    dist, idx = dist.reshape(m, k_eff), idx.reshape(m, k_eff)
    found = np.isfinite(dist)
    weight = found.astype(np.float64)
    nb = points[np.where(found, idx, 0)]  # (M, k, 3); missing neighbours carry weight 0
    count = weight.sum(axis=1)
    mean = np.einsum("mk,mkc->mc", weight, nb) / count[:, None]
    diff = (nb - mean[:, None, :]) * weight[..., None]
    cov = np.einsum("mki,mkj->mij", diff, diff) / count[:, None, None]
    evals, evecs = np.linalg.eigh(cov)  # ascending eigenvalues
    normals = evecs[:, :, 0]
    # collinear neighbourhoods (a scan line) leave the smallest two eigenvalues ~ 0: no normal
    valid = (count >= 3) & (evals[:, 1] > 1e-6 * np.maximum(evals[:, 2], 1e-300))
    to_view = np.asarray(viewpoint, dtype=np.float64) - points
    flip = np.sum(normals * to_view, axis=1) < 0
    normals = np.where(flip[:, None], -normals, normals)
    normals[~valid] = 0.0
    return normals, valid


def fit_support_plane(
    points: np.ndarray,
    normal: np.ndarray,
    *,
    height: float = 0.0,
    band: float = 0.02,
    threshold: float = 0.005,
    max_tilt_deg: float = 10.0,
    min_points: int = 10,
) -> SupportPlane:
    """The support (table) plane near ``normal . p = height``, refined by least squares.

    The points within ``band`` of the nominal plane are fitted (SVD of the centred points: the
    normal is the last right-singular vector, oriented along ``normal``), then the inliers within
    ``threshold`` of that plane are fitted once more. The nominal plane is returned (with
    ``fitted=False``) when fewer than ``min_points`` points take part or the fitted normal tilts
    more than ``max_tilt_deg`` from ``normal`` (e.g. a view with almost no table).

    Args:
        points: ``(M, 3)`` base-frame points, metres.
        normal: ``(3,)`` unit platform normal (base frame), pointing up.
        height: nominal plane offset along ``normal``, m.
        band, threshold: m, see above.
        max_tilt_deg: largest accepted tilt of the fitted plane, degrees.
        min_points: fewest points for a fit.
    """
    check_shape(points, (3,), "points", batch_ndim=1)
    n0 = np.asarray(normal, dtype=np.float64)
    nominal = SupportPlane(normal=n0, offset=float(height), fitted=False)
    plane = nominal
    chosen = np.abs(nominal.height(points)) < band
    for _ in range(2):  # fit on the band, then refit on the fitted plane's inliers
        if int(chosen.sum()) < min_points:
            return nominal
        sel = points[chosen]
        centroid = sel.mean(axis=0)
        _, _, vt = np.linalg.svd(sel - centroid, full_matrices=False)
        n_fit = vt[-1] if vt[-1] @ n0 >= 0 else -vt[-1]
        tilt = math.degrees(math.atan2(float(np.linalg.norm(np.cross(n_fit, n0))), float(n_fit @ n0)))
        if tilt > max_tilt_deg:
            return nominal
        plane = SupportPlane(normal=n_fit, offset=float(n_fit @ centroid), fitted=True)
        chosen = np.abs(plane.height(points)) < threshold
    return plane


def _plane_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit ``e1, e2`` with ``(e1, e2, n)`` right-handed orthonormal (deterministic)."""
    axis = np.eye(3)[int(np.argmin(np.abs(n)))]
    e1 = axis - (axis @ n) * n
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def gripper_collisions_with_points(
    poses: np.ndarray,
    openings: np.ndarray,
    points: np.ndarray,
    gripper: ParallelJawGripper,
    *,
    support_mask: np.ndarray | None = None,
    margin: float = 0.0,
    chunk_elements: int = 2_000_000,
) -> tuple[np.ndarray, np.ndarray]:
    """Points inside the gripper's collision boxes, and points between its finger pads.

    A point ``p`` is inside box ``b`` (centre ``c_b(opening)``, half extents ``h_b``, gripper
    frame) of grasp ``T`` when ``|T^-1 p - c_b| <= h_b + margin`` component-wise (boundary
    included). A sampled surface can cut a box's corner between its samples; ``margin`` (about the
    sample spacing) makes such cuts count.
    The closing region is ``|x| < opening / 2``, ``|y| <= finger_breadth / 2``,
    ``finger_base_depth <= z <= fingertip_depth`` (gripper frame).

    Args:
        poses: ``(N, 4, 4)`` grasp poses in the points' frame.
        openings: ``(N,)`` finger openings, ``0 <= opening <= gripper.max_width``, m.
        points: ``(M, 3)`` points.
        gripper: the gripper (its :meth:`~ParallelJawGripper.collision_boxes`).
        support_mask: ``(M,)`` bool, which points count towards the closing-region support;
            default all.
        margin: inflation of every box on every side (m, ``>= 0``); the closing region is not inflated.
        chunk_elements: grasps are processed in chunks of about ``chunk_elements / M`` (memory).

    Returns:
        ``(collides (N,) bool, support (N,) int64)``: any point inside any box; number of
        ``support_mask`` points in the closing region.
    """
    check_shape(poses, (4, 4), "poses", batch_ndim=1)
    check_shape(points, (3,), "points", batch_ndim=1)
    openings = np.asarray(openings, dtype=np.float64)
    check_shape(openings, (), "openings", batch_ndim=1)
    n, m = len(poses), len(points)
    if openings.shape[0] != n:
        raise ShapeError(f"openings: has {openings.shape[0]} entries but poses has {n}")
    if ((openings < 0) | (openings > gripper.max_width * (1 + 1e-9))).any():
        raise WidthError(f"openings: outside [0, {gripper.max_width}]")
    collides = np.zeros(n, dtype=bool)
    support = np.zeros(n, dtype=np.int64)
    if n == 0 or m == 0:
        return collides, support
    mask = np.ones(m, dtype=bool) if support_mask is None else np.asarray(support_mask, dtype=bool)
    extents, centres = gripper_boxes(gripper, np.minimum(openings, gripper.max_width))  # (B, 3), (N, B, 3)
    if not margin >= 0:
        raise BaselineError(f"margin: must be >= 0, got {margin!r}")
    half = extents / 2.0 + margin
    step = max(1, int(chunk_elements // max(m, 1)))
    for s in range(0, n, step):  # chunks of grasps (memory), each fully vectorised
        R = poses[s : s + step, :3, :3]
        t = poses[s : s + step, None, :3, 3]
        # gripper-frame coordinates R^T (p - t) of every point, (G, M, 3), as row vectors: p R - t R
        local = np.matmul(points[None, :, :], R) - np.matmul(t, R)
        lx, ly, lz = local[..., 0], local[..., 1], local[..., 2]
        c = centres[s : s + step]
        hit = np.zeros(lx.shape, dtype=bool)
        for b in range(len(half)):
            hit |= (
                (np.abs(lx - c[:, b, 0:1]) <= half[b, 0])
                & (np.abs(ly - c[:, b, 1:2]) <= half[b, 1])
                & (np.abs(lz - c[:, b, 2:3]) <= half[b, 2])
            )
        collides[s : s + step] = hit.any(axis=1)
        o = openings[s : s + step, None] / 2.0
        between = (
            (np.abs(lx) < o)
            & (np.abs(ly) <= gripper.finger_breadth / 2.0)
            & (lz >= gripper.finger_base_depth)
            & (lz <= gripper.fingertip_depth)
            & mask[None, :]
        )
        support[s : s + step] = between.sum(axis=1)
    return collides, support


def _box_corners_min_height(
    poses: np.ndarray, openings: np.ndarray, gripper: ParallelJawGripper, plane: SupportPlane
) -> np.ndarray:
    """``(N,)`` lowest height above ``plane`` of any corner of any collision box (exact for boxes)."""
    extents, centres = gripper_boxes(gripper, openings)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    corners = centres[:, :, None, :] + signs[None, None, :, :] * (extents / 2.0)[None, :, None, :]  # (N, B, 8, 3)
    world = np.einsum("nij,nbkj->nbki", poses[:, :3, :3], corners) + poses[:, None, None, :3, 3]
    return plane.height(world).reshape(len(poses), -1).min(axis=1)


# ---------------------------------------------------------------------------------------------
# the detector
# ---------------------------------------------------------------------------------------------
@dataclass
class _HeightMap:
    """2.5-D completion on a grid in the support plane (module docstring, stage 4)."""

    origin: np.ndarray  # (2,) plane coordinates of cell (0, 0)'s corner
    cell: float
    footprint: np.ndarray  # (Na, Nb) bool
    height: np.ndarray  # (Na, Nb) column top above the plane (-inf outside the footprint)
    e1: np.ndarray
    e2: np.ndarray
    plane: SupportPlane

    def cells(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a = (p @ self.e1 - self.origin[0]) / self.cell
        b = (p @ self.e2 - self.origin[1]) / self.cell
        ia, ib = np.floor(a).astype(np.int64), np.floor(b).astype(np.int64)
        ok = (ia >= 0) & (ib >= 0) & (ia < self.footprint.shape[0]) & (ib < self.footprint.shape[1])
        return np.where(ok, ia, 0), np.where(ok, ib, 0), ok


@dataclass(frozen=True)
class _Observation:
    """What :meth:`DepthAntipodalDetector._observe` extracts from one depth image (base frame)."""

    object_points: np.ndarray  # (M, 3) every observed point above the support plane
    obj_pts: np.ndarray  # (M', 3) object points inside the workspace and height limits
    obj_nrm: np.ndarray  # (M', 3) their normals (zero where none)
    obj_has_n: np.ndarray  # (M',) bool
    plane: SupportPlane
    e1: np.ndarray  # (3,) in-plane basis
    e2: np.ndarray  # (3,)


class DepthAntipodalDetector:
    """Geometric 6-DoF grasp detector on one depth image (module docstring).

    Args:
        config: a :class:`DepthGraspConfig` (default: the documented defaults).
        gripper: the gripper (default Franka Panda).
        **overrides: fields of :class:`DepthGraspConfig` replacing ``config``'s.

    Example:
        >>> det = DepthAntipodalDetector(n_samples=200)
        >>> det.config.n_samples
        200
    """

    def __init__(
        self, config: DepthGraspConfig | None = None, gripper: ParallelJawGripper | None = None, **overrides: Any
    ) -> None:
        if config is not None and not isinstance(config, DepthGraspConfig):
            raise ConfigError(f"config: expected a DepthGraspConfig, got {type(config).__name__}")
        base = config or DepthGraspConfig()
        if overrides:
            try:
                base = DepthGraspConfig.model_validate({**base.model_dump(), **overrides})
            except Exception as exc:  # pydantic.ValidationError
                raise ConfigError(f"DepthAntipodalDetector: {exc}") from exc
        if gripper is not None and not isinstance(gripper, ParallelJawGripper):
            raise ConfigError(f"gripper: expected a ParallelJawGripper, got {type(gripper).__name__}")
        self.config = base
        self.gripper = gripper or ParallelJawGripper.panda()
        if self.config.min_width > self.gripper.max_width:
            raise WidthError(
                f"min_width: {self.config.min_width} above the gripper's max_width {self.gripper.max_width}"
            )

    def __repr__(self) -> str:
        cfg = self.config
        return f"DepthAntipodalDetector(n_samples={cfg.n_samples}, mu={cfg.mu}, gripper={self.gripper.name!r})"

    # ------------------------------------------------------------------ public entry point
    def detect(
        self,
        depth: Array,
        intrinsics: CameraIntrinsics | Array,
        T_base_from_cam: Array,
        *,
        platform_normal: Array = (0.0, 0.0, 1.0),
        seed: int | np.random.Generator = 0,
        return_stats: bool = False,
    ) -> GraspSet | tuple[GraspSet, DepthGraspStats]:
        """Grasps on the scene seen in ``depth``.

        Args:
            depth: ``(H, W)`` float32/float64 camera ``z`` in metres, 0 = no measurement (numpy or torch).
            intrinsics: :class:`CameraIntrinsics`, or a ``(3, 3)`` K (the image size from ``depth``).
            T_base_from_cam: ``(4, 4)`` camera pose in the base frame.
            platform_normal: ``(3,)`` unit support normal in the base frame (up).
            seed: integer seed or ``numpy.random.Generator`` (contact sampling, point cap).
            return_stats: also return a :class:`DepthGraspStats`.

        Returns:
            GraspSet in frame ``"base"``, float64 numpy, with ``scores`` (descending), ``contacts``
            ``[P1, P2]`` and ``gripper``; possibly empty. With ``return_stats``, also the counts.

        Raises:
            ShapeError, NonFiniteError, NotARotationError: bad arrays. BaselineError: negative
            depth, a non-unit normal, a bad seed.
        """
        t0 = time.perf_counter()
        intrinsics, T, n_plat, rng = self._check_inputs(depth, intrinsics, T_base_from_cam, platform_normal, seed)
        stats: dict[str, Any] = {}
        empty = self._empty()
        obs = self._observe(depth, intrinsics, T, n_plat, rng, stats)
        hm = self._height_map(obs.obj_pts, obs.plane, obs.e1, obs.e2) if len(obs.obj_pts) else None
        if hm is None:
            return self._finish(empty, stats, t0, return_stats)
        # 4. completion: synthetic wall points
        wall_pts, wall_nrm = self._walls(hm)
        stats["n_wall"] = len(wall_pts)
        surf_pts = np.concatenate([obs.obj_pts[obs.obj_has_n], wall_pts])
        surf_nrm = np.concatenate([obs.obj_nrm[obs.obj_has_n], wall_nrm])
        contacts = self._contact_pairs(surf_pts, surf_nrm, hm, n_plat, rng, stats)
        if contacts is None:
            return self._finish(empty, stats, t0, return_stats)
        p1, n1, p2, n2, w = contacts
        # 6. grasp poses
        poses, pair = self._poses(p1, p2, w, n_plat)
        stats["n_candidates"] = len(poses)
        if len(poses) == 0:
            return self._finish(empty, stats, t0, return_stats)
        poses, pair, widths, support = self._collision_free(poses, pair, w[pair], obs, wall_pts, stats)
        grasps = self._ranked(poses, pair, widths, support, (p1, n1, p2, n2), n_plat)
        return self._finish(grasps, stats, t0, return_stats)

    # ------------------------------------------------------------------ detection steps
    def _check_inputs(
        self,
        depth: Array,
        intrinsics: CameraIntrinsics | Array,
        T_base_from_cam: Array,
        platform_normal: Array,
        seed: int | np.random.Generator,
    ) -> tuple[CameraIntrinsics, np.ndarray, np.ndarray, np.random.Generator]:
        """Validated ``(intrinsics, T_base_from_cam (4, 4), platform normal (3,), generator)``."""
        if not isinstance(intrinsics, CameraIntrinsics):
            d_shape = tuple(getattr(depth, "shape", ()))
            if len(d_shape) != 2:
                raise ShapeError(f"depth: expected an (H, W) depth image, got shape {d_shape}")
            intrinsics = CameraIntrinsics.from_K(intrinsics, width=d_shape[1], height=d_shape[0])
        T = np.asarray(to_numpy(T_base_from_cam), dtype=np.float64)
        check_pose(T, "T_base_from_cam", batch_ndim=0)
        n_plat = np.asarray(to_numpy(platform_normal), dtype=np.float64)
        check_shape(n_plat, (3,), "platform_normal", batch_ndim=0)
        check_finite(n_plat, "platform_normal")
        if abs(float(np.linalg.norm(n_plat)) - 1.0) > 1e-6:
            raise BaselineError(f"platform_normal: must be a unit vector, got norm {float(np.linalg.norm(n_plat)):.6g}")
        return intrinsics, T, n_plat, as_generator(seed, "seed", BaselineError)

    def _observe(
        self,
        depth: Array,
        intrinsics: CameraIntrinsics,
        T: np.ndarray,
        n_plat: np.ndarray,
        rng: np.random.Generator,
        stats: dict[str, Any],
    ) -> _Observation:
        """Steps 1-3: the cloud in the base frame, the support plane, the object points and their
        normals (neighbours among object points only, so that the table does not bend the normals
        of the objects' lower edges), oriented towards the camera centre."""
        cfg = self.config
        pts = depth_to_cloud(depth, intrinsics, max_depth=cfg.max_depth)
        stats["n_pixels"] = len(pts)
        if cfg.voxel_size is not None and len(pts):
            pts, _ = voxel_downsample(pts, cfg.voxel_size)
        if len(pts) > cfg.max_points:
            pts = pts[np.sort(rng.choice(len(pts), size=cfg.max_points, replace=False))]
        stats["n_points"] = len(pts)
        R, t = T[:3, :3], T[:3, 3]
        pts_b = pts @ R.T + t
        plane = fit_support_plane(
            pts_b,
            n_plat,
            height=cfg.table_height,
            band=cfg.plane_search_band,
            threshold=cfg.plane_threshold,
            max_tilt_deg=cfg.plane_max_tilt_deg,
        )
        h = plane.height(pts_b)
        is_object = h >= cfg.plane_threshold
        stats.update(n_table=int((~is_object).sum()), n_object=int(is_object.sum()), plane_fitted=plane.fitted)
        e1, e2 = _plane_basis(plane.normal)
        radial = np.hypot(pts_b @ e1, pts_b @ e2)
        used = is_object & (h <= cfg.max_object_height) & (radial <= cfg.workspace_radius)
        stats["n_object_used"] = int(used.sum())
        obj_pts = pts_b[used]
        obj_nrm, obj_has_n = estimate_normals(obj_pts, k=cfg.normal_k, radius=cfg.normal_radius, viewpoint=t)
        stats["n_normals"] = int(obj_has_n.sum())
        return _Observation(pts_b[is_object], obj_pts, obj_nrm, obj_has_n, plane, e1, e2)

    def _contact_pairs(
        self,
        surf_pts: np.ndarray,
        surf_nrm: np.ndarray,
        hm: _HeightMap,
        n_plat: np.ndarray,
        rng: np.random.Generator,
        stats: dict[str, Any],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """Step 5: sampled contacts P1 on near-vertical surfaces, the ray through the object to its
        exit, the snapped antipodal P2 and the width filter; ``(p1, n1, p2, n2, w)`` or ``None``."""
        cfg = self.config
        sin_max = math.sin(math.radians(cfg.max_approach_angle_deg))
        cand = np.flatnonzero(np.abs(surf_nrm @ n_plat) <= sin_max)
        stats["n_p1_candidates"] = len(cand)
        if len(cand) == 0:
            return None
        pick = np.sort(rng.choice(cand, size=min(cfg.n_samples, len(cand)), replace=False))
        stats["n_samples"] = len(pick)
        p1, n1 = surf_pts[pick], surf_nrm[pick]
        exit_point, ok = self._ray_exits(p1, n1, hm)
        stats["n_exit"] = int(ok.sum())
        p1, n1, exit_point = p1[ok], n1[ok], exit_point[ok]
        p2, n2, ok = self._snap_opposite(p1, n1, exit_point, surf_pts, surf_nrm)
        stats["n_antipodal"] = int(ok.sum())
        p1, n1, p2, n2 = p1[ok], n1[ok], p2[ok], n2[ok]
        w = np.linalg.norm(p2 - p1, axis=1)
        ok = (w >= cfg.min_width) & (w <= self.gripper.max_width)
        stats["n_width_ok"] = int(ok.sum())
        return p1[ok], n1[ok], p2[ok], n2[ok], w[ok]

    def _collision_free(
        self,
        poses: np.ndarray,
        pair: np.ndarray,
        widths: np.ndarray,
        obs: _Observation,
        wall_pts: np.ndarray,
        stats: dict[str, Any],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Step 7: the support plane (exact), then the collision cloud (every observed object point,
        with or without a normal, in the workspace or not, plus the synthetic walls).
        Returns the surviving ``(poses, pair, widths, support counts)``."""
        cfg, g = self.config, self.gripper
        openings = np.minimum(widths + cfg.opening_margin, g.max_width)
        free = _box_corners_min_height(poses, openings, g, obs.plane) >= cfg.table_clearance
        stats["n_table_free"] = int(free.sum())
        poses, pair, widths, openings = poses[free], pair[free], widths[free], openings[free]
        coll_pts, coll_obs = self._collision_cloud(obs.object_points, wall_pts)
        hits, support = gripper_collisions_with_points(
            poses,
            openings,
            coll_pts,
            g,
            support_mask=coll_obs,
            margin=cfg.collision_margin,
            chunk_elements=cfg.chunk_elements,
        )
        stats["n_collision_free"] = int((~hits).sum())
        return poses[~hits], pair[~hits], widths[~hits], support[~hits]

    def _ranked(
        self,
        poses: np.ndarray,
        pair: np.ndarray,
        widths: np.ndarray,
        support: np.ndarray,
        contacts: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        n_plat: np.ndarray,
    ) -> GraspSet:
        """Step 8: scores (antipodality in the friction cone, approach against the platform
        normal, observed support), best first, at most ``max_grasps``."""
        cfg = self.config
        p1, n1, p2, n2 = contacts
        x = poses[:, :3, 0]
        a1 = _angle(x, -n1[pair])
        a2 = _angle(-x, -n2[pair])
        cone = math.atan(cfg.mu)
        s_anti = np.ones(len(x)) if cone == 0 else np.clip(1.0 - np.maximum(a1, a2) / cone, 0.0, 1.0)
        s_app = np.clip(-(poses[:, :3, 2] @ n_plat), 0.0, 1.0)
        s_sup = support / (support + cfg.support_half)
        wts = np.asarray(cfg.score_weights, dtype=np.float64)
        scores = (wts[0] * s_anti + wts[1] * s_app + wts[2] * s_sup) / wts.sum()
        order = np.argsort(-scores, kind="stable")
        if cfg.max_grasps is not None:
            order = order[: cfg.max_grasps]
        both = np.stack([p1[pair], p2[pair]], axis=1)[order]
        return GraspSet(
            poses=poses[order],
            widths=widths[order],
            frame="base",
            scores=scores[order],
            contacts=both,
            gripper=self.gripper,
        )

    # ------------------------------------------------------------------ stages
    def _empty(self) -> GraspSet:
        return GraspSet(
            poses=np.zeros((0, 4, 4)),
            widths=np.zeros(0),
            frame="base",
            scores=np.zeros(0),
            contacts=np.zeros((0, 2, 3)),
            gripper=self.gripper,
        )

    @staticmethod
    def _finish(grasps: GraspSet, stats: dict[str, Any], t0: float, return_stats: bool):
        if not return_stats:
            return grasps
        return grasps, DepthGraspStats(**stats, n_returned=len(grasps), seconds=time.perf_counter() - t0)

    def _height_map(self, obj: np.ndarray, plane: SupportPlane, e1: np.ndarray, e2: np.ndarray) -> _HeightMap | None:
        from scipy import ndimage

        cfg = self.config
        cell = cfg.grid_cell
        a, b, h = obj @ e1, obj @ e2, plane.height(obj)
        pad = cfg.closing_iterations + 3
        origin = np.array([a.min(), b.min()]) - pad * cell
        shape = (
            math.floor((a.max() - origin[0]) / cell) + pad + 1,
            math.floor((b.max() - origin[1]) / cell) + pad + 1,
        )
        ia = np.floor((a - origin[0]) / cell).astype(np.int64)
        ib = np.floor((b - origin[1]) / cell).astype(np.int64)
        top = np.full(shape, -np.inf)
        np.maximum.at(top, (ia, ib), h)
        occupied = np.isfinite(top)
        footprint = occupied.copy()
        if cfg.closing_iterations:
            footprint |= ndimage.binary_closing(occupied, iterations=cfg.closing_iterations)
        footprint = ndimage.binary_fill_holes(footprint)
        labels, n_comp = ndimage.label(footprint)
        if n_comp:
            sizes = np.bincount(labels.ravel(), minlength=n_comp + 1)
            footprint &= sizes[labels] >= cfg.min_footprint_cells
        if not footprint.any():
            return None
        # cells filled by closing / hole filling take the height of the nearest observed cell
        _, (na, nb) = ndimage.distance_transform_edt(~occupied, return_indices=True)
        height = np.where(footprint, top[na, nb], -np.inf)
        return _HeightMap(origin=origin, cell=cell, footprint=footprint, height=height, e1=e1, e2=e2, plane=plane)

    def _walls(self, hm: _HeightMap) -> tuple[np.ndarray, np.ndarray]:
        from scipy import ndimage

        cfg = self.config
        fp = hm.footprint
        boundary = fp & ~ndimage.binary_erosion(fp, border_value=0)
        smooth = ndimage.gaussian_filter(fp.astype(np.float64), sigma=1.0)
        ga, gb = np.gradient(smooth)
        gnorm = np.hypot(ga, gb)
        ia, ib = np.nonzero(boundary & (gnorm > 1e-6) & (hm.height >= cfg.wall_min_height))
        if len(ia) == 0:
            return np.zeros((0, 3)), np.zeros((0, 3))
        out_a, out_b = -ga[ia, ib] / gnorm[ia, ib], -gb[ia, ib] / gnorm[ia, ib]  # outward: footprint decreases
        ca = hm.origin[0] + (ia + 0.5 + 0.5 * out_a) * hm.cell  # the cell's outer edge along the normal
        cb = hm.origin[1] + (ib + 0.5 + 0.5 * out_b) * hm.cell
        top = hm.height[ia, ib]
        step = cfg.resolved_wall_step
        levels = np.floor((top - cfg.wall_min_height) / step).astype(np.int64) + 1
        rep = np.repeat(np.arange(len(ia)), levels)
        level = np.arange(int(levels.sum())) - np.repeat(np.cumsum(levels) - levels, levels)
        z = cfg.wall_min_height + level * step
        n = hm.plane.normal
        pts = ca[rep, None] * hm.e1 + cb[rep, None] * hm.e2 + (hm.plane.offset + z)[:, None] * n
        nrm = out_a[rep, None] * hm.e1 + out_b[rep, None] * hm.e2
        return pts, nrm

    def _ray_exits(self, p1: np.ndarray, n1: np.ndarray, hm: _HeightMap) -> tuple[np.ndarray, np.ndarray]:
        """Where each ray ``P1 - t n1`` leaves the height-map solid (midpoint of the last inside
        and first outside step), and whether it does within ``max_width`` and not through the support."""
        ds = self.config.resolved_ray_step
        t = ds * np.arange(1, math.ceil(self.gripper.max_width / ds) + 2)
        samples = p1[:, None, :] - t[None, :, None] * n1[:, None, :]  # (N, K, 3)
        ia, ib, in_grid = hm.cells(samples)
        h = hm.plane.height(samples)
        tol = hm.cell
        inside = in_grid & hm.footprint[ia, ib] & (h <= hm.height[ia, ib] + tol) & (h >= -tol)
        seen = np.maximum.accumulate(inside, axis=1)
        leaving = seen & ~inside
        has_exit = leaving.any(axis=1)
        k = np.argmax(leaving, axis=1)
        rows = np.arange(len(p1))
        through_support = h[rows, k] < -tol
        ok = has_exit & ~through_support
        t_exit = t[k] - ds / 2.0
        return p1 - t_exit[:, None] * n1, ok

    def _snap_opposite(
        self, p1: np.ndarray, n1: np.ndarray, exit_point: np.ndarray, surf_pts: np.ndarray, surf_nrm: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``P2``: among the ``snap_k`` surface points nearest to the exit (within ``snap_radius``)
        that pass the friction cone with ``P1``, the most antipodal one (smallest worst cone angle)."""
        cfg = self.config
        if len(p1) == 0:
            return p1, n1, np.zeros(0, dtype=bool)
        from scipy.spatial import cKDTree

        k = int(min(cfg.snap_k, len(surf_pts)))
        dist, idx = cKDTree(surf_pts).query(exit_point, k=k, distance_upper_bound=cfg.resolved_snap_radius)
        dist, idx = dist.reshape(len(p1), k), idx.reshape(len(p1), k)
        found = np.isfinite(dist)
        j = np.where(found, idx, 0)
        c_pts, c_nrm = surf_pts[j], surf_nrm[j]  # (N, k, 3)
        d = c_pts - p1[:, None, :]
        w = np.linalg.norm(d, axis=-1)
        x = d / np.where(w > 0, w, 1.0)[..., None]
        n1b = np.broadcast_to(n1[:, None, :], c_nrm.shape)
        cone = in_friction_cone(x.reshape(-1, 3), n1b.reshape(-1, 3), c_nrm.reshape(-1, 3), cfg.mu).reshape(w.shape)
        good = found & (w > 0) & cone
        worst_angle = np.maximum(_angle(x, -n1b), _angle(-x, -c_nrm))
        best = np.argmin(np.where(good, worst_angle, np.inf), axis=1)
        rows = np.arange(len(p1))
        return c_pts[rows, best], c_nrm[rows, best], good.any(axis=1)

    def _poses(
        self, p1: np.ndarray, p2: np.ndarray, w: np.ndarray, n_plat: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Canonical poses for every pair and accepted approach angle, and each pose's pair index."""
        cfg, g = self.config, self.gripper
        if len(p1) == 0:
            return np.zeros((0, 4, 4)), np.zeros(0, dtype=np.int64)
        x = (p2 - p1) / w[:, None]
        down = -n_plat
        z_star = down - (x @ down)[:, None] * x
        z_norm = np.linalg.norm(z_star, axis=1)
        cos_max = math.cos(math.radians(cfg.max_approach_angle_deg))
        # z* . down = |z*| : the best achievable alignment; pairs that cannot reach cos_max are dropped
        pair_ok = z_norm >= cos_max
        z_star = z_star / np.where(z_norm > 0, z_norm, 1.0)[:, None]
        y_star = np.cross(x, z_star)  # rotation about x by alpha: z = cos a z* + sin a (x cross z*)
        alpha = np.radians(np.asarray(cfg.approach_angles_deg, dtype=np.float64))
        z = np.cos(alpha)[None, :, None] * z_star[:, None, :] + np.sin(alpha)[None, :, None] * y_star[:, None, :]
        keep = pair_ok[:, None] & (z @ down >= cos_max - 1e-12)
        pair, ang = np.nonzero(keep)
        z = z[pair, ang]
        xk = x[pair]
        R = np.stack([xk, np.cross(z, xk), z], axis=-1)
        centre = (p1[pair] + p2[pair]) / 2.0
        poses = np.zeros((len(pair), 4, 4))
        poses[:, :3, :3] = R
        poses[:, :3, 3] = centre - g.contact_depth * z
        poses[:, 3, 3] = 1.0
        return poses, pair

    def _collision_cloud(self, observed: np.ndarray, walls: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observed object points and synthetic wall points, voxel-averaged at ``collision_voxel``;
        and which voxels hold an observed point (those count as support between the fingers)."""
        pts = np.concatenate([observed, walls])
        obs = np.concatenate([np.ones(len(observed), dtype=bool), np.zeros(len(walls), dtype=bool)])
        voxel = self.config.collision_voxel
        if voxel is None or len(pts) == 0:
            return pts, obs
        means, inverse = voxel_downsample(pts, voxel)
        obs_v = np.zeros(len(means), dtype=bool)
        np.logical_or.at(obs_v, inverse, obs)
        return means, obs_v


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (rad) between unit vectors, ``atan2(|a x b|, a . b)`` (as :func:`in_friction_cone`)."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


# ---------------------------------------------------------------------------------------------
# pipelines
# ---------------------------------------------------------------------------------------------
@dataclass
class DepthPrediction:
    """What :meth:`DepthGraspPipeline.predict` returns for ``B`` images: the attributes of
    :class:`graspkit.pipeline.Prediction` (same names, same meaning; not a subclass, so that this
    module does not import the learned pipeline and torchvision) plus the depth and the counts.

    Attributes:
        grasps: ``B`` GraspSets in the base frame, scored, best first.
        keypoints: ``B`` float32 tensors ``(K_b, 2)`` px: each grasp's contact ``P1`` projected into
            the image (``P1`` may lie on a synthetic wall, so not always on a visible pixel).
        fields: ``B`` empty dicts (the baseline decodes no representation fields).
        dropped: ``B`` dicts ``stage -> count`` of the candidates the detector rejected.
        normals: ``None`` (no normal map).
        depth: ``(B, 1, H, W)`` float32 tensor of the depth the detector ran on.
        stats: ``B`` :class:`DepthGraspStats`.
    """

    grasps: list[GraspSet]
    keypoints: list[Any]
    fields: list[dict[str, Any]]
    dropped: list[dict[str, int]] = field(default_factory=list)
    normals: Any = None
    depth: Any = None
    stats: list[DepthGraspStats] = field(default_factory=list)


class DepthGraspPipeline:
    """Depth -> :class:`DepthAntipodalDetector` for a batch, like :class:`graspkit.pipeline.GraspPipeline`.

    ``depth_source`` says where the depth comes from:

    * ``"sensor"`` -- the simulated sensor depth (the Contact-GraspNet row): ``batch["sensor_depth"]``
      if the batch has it, else ``batch["depth"]``, which is the sensor depth in batches of a
      :class:`~graspkit.data.dataset.GraspSceneDataset` built with ``depth_source="sensor"``;
    * ``"gt"`` -- ``batch["depth"]`` of a dataset built with ``depth_source="gt"`` (an upper bound);
    * ``"mono"`` -- depth predicted from ``batch["image"]`` by ``mono_model`` (a
      :class:`~graspkit.baselines.mono_depth.MonoDepthNet`; the NeWCRFs + Contact-GraspNet row).

    If the batch carries ``"depth_source"`` (a str or one per image), it must agree with the
    pipeline's (``"sensor"`` / ``"gt"``), so GT depth is never passed off as sensor depth.

    Args:
        depth_source: ``"sensor"``, ``"gt"`` or ``"mono"``.
        mono_model: required for ``"mono"`` (and only then).
        detector: a :class:`DepthAntipodalDetector` (default: defaults with ``gripper``).
        gripper: the gripper (default: the detector's, else Franka Panda).
        seed: seed of the detector, the same for every image (results do not depend on the
            image's position in the batch).
        **detector_options: :class:`DepthGraspConfig` fields (when ``detector`` is not given).
    """

    def __init__(
        self,
        depth_source: DepthSource = "sensor",
        mono_model: Any = None,
        detector: DepthAntipodalDetector | None = None,
        *,
        gripper: ParallelJawGripper | None = None,
        seed: int = 0,
        **detector_options: Any,
    ) -> None:
        if depth_source not in ("sensor", "gt", "mono"):
            raise ConfigError(f"depth_source: expected 'sensor', 'gt' or 'mono', got {depth_source!r}")
        if depth_source == "mono" and mono_model is None:
            raise ConfigError("depth_source='mono' needs mono_model (see graspkit.baselines.mono_depth)")
        if depth_source != "mono" and mono_model is not None:
            raise ConfigError(f"mono_model given but depth_source={depth_source!r}; use depth_source='mono'")
        if detector is not None and detector_options:
            raise ConfigError("give either detector or detector options, not both")
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ConfigError(f"seed: expected an int, got {seed!r}")
        if detector is None:
            detector = DepthAntipodalDetector(gripper=gripper, **detector_options)
        elif gripper is not None and gripper != detector.gripper:
            raise ConfigError("gripper differs from the detector's gripper")
        self.depth_source = depth_source
        self.mono_model = mono_model
        self.detector = detector
        self.gripper = detector.gripper
        self.seed = seed

    def __repr__(self) -> str:
        return f"DepthGraspPipeline(depth_source={self.depth_source!r}, {self.detector!r}, seed={self.seed})"

    def depth_maps(self, batch: Mapping[str, Any]) -> Any:
        """The ``(B, 1, H, W)`` float32 depth the detector runs on (see the class docstring)."""
        import torch

        who = f"DepthGraspPipeline({self.depth_source})"
        if not isinstance(batch, Mapping):
            raise FieldError(f"{who}: batch must be a mapping of name -> tensor, got {type(batch).__name__}")
        if self.depth_source == "mono":
            image = _batch_tensor(batch, "image", who)
            check_shape(image, (3, None, None), 'batch["image"]', batch_ndim=1)
            from graspkit.baselines.mono_depth import predict_depth

            return torch.as_tensor(predict_depth(self.mono_model, image))[:, None].float()
        declared = batch.get("depth_source")
        if declared is not None:
            values = {declared} if isinstance(declared, str) else set(declared)
            if values != {self.depth_source}:
                raise FieldError(f"{who}: the batch's depth is {sorted(values)}, not {self.depth_source!r}")
        key = "sensor_depth" if self.depth_source == "sensor" and "sensor_depth" in batch else "depth"
        depth = _batch_tensor(batch, key, who)
        if depth.ndim == 3:
            depth = depth[:, None]
        check_shape(depth, (1, None, None), f"batch[{key!r}]", batch_ndim=1)
        return depth.float()

    def predict(self, batch: Mapping[str, Any]) -> DepthPrediction:
        """Grasps for every image of ``batch`` (``K (B,3,3)``, ``T_base_from_cam (B,4,4)``, the
        depth or image, optional ``platform_normal (B,3)``); no autograd."""
        import torch

        from graspkit.pipeline.pipeline import context_from_batch

        who = f"DepthGraspPipeline({self.depth_source})"
        for key in ("K", "T_base_from_cam"):
            _batch_tensor(batch, key, who)
        with torch.no_grad():
            depth = self.depth_maps(batch)
        B, _, H, W = depth.shape
        ctx_batch = dict(batch)
        ctx_batch.setdefault("image", depth.expand(B, 3, H, W))  # context_from_batch reads H, W from it
        out = DepthPrediction(grasps=[], keypoints=[], fields=[], dropped=[], depth=depth, stats=[])
        for b in range(B):  # one detector call per image; each is vectorised
            ctx = context_from_batch(ctx_batch, b, self.gripper)
            grasps, stats = self.detector.detect(
                depth[b, 0].cpu().numpy(),
                ctx.intrinsics,
                ctx.T_base_from_cam,
                platform_normal=ctx.platform_normal,
                seed=self.seed,
                return_stats=True,
            )
            T_cam_from_base = np.linalg.inv(ctx.T_base_from_cam)
            p1_cam = grasps.contacts[:, 0] @ T_cam_from_base[:3, :3].T + T_cam_from_base[:3, 3]
            uv = ctx.intrinsics.project(p1_cam) if len(grasps) else np.zeros((0, 2))
            out.grasps.append(grasps)
            out.keypoints.append(torch.as_tensor(np.asarray(uv), dtype=torch.float32))
            out.fields.append({})
            out.dropped.append(_dropped(stats))
            out.stats.append(stats)
        return out

    def predict_grasps(self, batch: Mapping[str, Any]) -> list[GraspSet]:
        """Just the grasps of :meth:`predict`: ``B`` scored GraspSets in the base frame."""
        return self.predict(batch).grasps


def _batch_tensor(batch: Mapping[str, Any], key: str, who: str) -> Any:
    import torch

    if key not in batch:
        raise FieldError(f"{who}: batch has no {key!r} (keys: {sorted(batch)})")
    value = batch[key]
    if isinstance(value, np.ndarray):
        value = torch.from_numpy(value)
    if not isinstance(value, torch.Tensor):
        raise FieldError(f"{who}: batch[{key!r}] must be a torch.Tensor, got {type(value).__name__}")
    return value


def _dropped(s: DepthGraspStats) -> dict[str, int]:
    """Rejections per stage, from the counts."""
    return {
        "no_exit_or_through_support": s.n_samples - s.n_exit,
        "not_antipodal": s.n_exit - s.n_antipodal,
        "width": s.n_antipodal - s.n_width_ok,
        "table_collision": s.n_candidates - s.n_table_free,
        "cloud_collision": s.n_table_free - s.n_collision_free,
        "beyond_max_grasps": s.n_collision_free - s.n_returned,
    }


# ---------------------------------------------------------------------------------------------
# speed check: python -m graspkit.baselines.depth_grasps
# ---------------------------------------------------------------------------------------------
def render_box_scene_depth(
    intrinsics: CameraIntrinsics,
    T_base_from_cam: np.ndarray,
    boxes: Sequence[tuple[Sequence[float], Sequence[float]]],
    *,
    table_half_size: float = 0.3,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact depth of axis-aligned boxes on the table ``z = 0`` (ray casting, slab method): the
    analytic scenes of the tests and of the speed check. A pixel ray lying exactly in a box face's
    plane is undefined (NaN in the slab test).

    Args:
        intrinsics: camera intrinsics.
        T_base_from_cam: ``(4, 4)`` camera pose (base frame, z up).
        boxes: ``(lo (3,), hi (3,))`` corners of axis-aligned boxes in the base frame.
        table_half_size: the table is ``|x|, |y| <= table_half_size`` (elsewhere nothing: depth 0).

    Returns:
        ``(depth (H, W) float64, surface (H, W) int64)``: camera ``z`` of the first hit (0 none);
        ``surface`` = -1 none, 0 table, ``1 + 6 k + f`` face ``f`` of box ``k`` with
        ``f = 2 axis + (0 for the low side, 1 for the high side)``.
    """
    rays_cam = intrinsics.pixel_rays()  # z = 1 rays: the ray parameter is the depth
    R, o = T_base_from_cam[:3, :3], T_base_from_cam[:3, 3]
    dirs = rays_cam @ R.T  # base frame, (H, W, 3)
    best = np.full(dirs.shape[:2], np.inf)
    surface = np.full(dirs.shape[:2], -1, dtype=np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -o[2] / dirs[..., 2]
        hit = o[:2] + s[..., None] * dirs[..., :2]
        on_table = (s > 0) & (np.abs(hit) <= table_half_size).all(axis=-1)
        best = np.where(on_table, s, best)
        surface = np.where(on_table, 0, surface)
        for k, (lo, hi) in enumerate(boxes):
            lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
            t1 = (lo - o) / dirs
            t2 = (hi - o) / dirs
            t_near = np.minimum(t1, t2)
            t_enter = t_near.max(axis=-1)
            t_exit = np.maximum(t1, t2).min(axis=-1)
            entered = (t_enter <= t_exit) & (t_enter > 0) & (t_enter < best)
            axis = np.argmax(t_near, axis=-1)
            high_side = np.take_along_axis(dirs, axis[..., None], axis=-1)[..., 0] < 0
            best = np.where(entered, t_enter, best)
            surface = np.where(entered, 1 + 6 * k + 2 * axis + high_side, surface)
    depth = np.where(np.isfinite(best), best, 0.0)
    return depth, surface


def _benchmark() -> None:  # pragma: no cover - a command, not a test
    from graspkit.core import se3

    for w, h in ((320, 240), (640, 480)):
        intr = CameraIntrinsics.from_fov(w, h, 50.0)
        T = se3.look_at((0.0, -0.35, 0.45), (0.0, 0.0, 0.03))
        depth, _ = render_box_scene_depth(intr, T, [((-0.02, -0.05, 0.0), (0.02, 0.05, 0.05))])
        det = DepthAntipodalDetector()
        det.detect(depth, intr, T)  # warm-up
        reps = 3
        t0 = time.perf_counter()
        for _ in range(reps):
            grasps, stats = det.detect(depth, intr, T, return_stats=True)
        dt = (time.perf_counter() - t0) / reps
        print(
            f"{w}x{h} box scene: {dt * 1e3:.0f} ms per image, {stats.n_points} points, "
            f"{stats.n_candidates} candidates, {len(grasps)} grasps"
        )


if __name__ == "__main__":  # pragma: no cover
    _benchmark()
