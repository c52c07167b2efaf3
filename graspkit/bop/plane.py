"""The support plane of a capture and the base frame built on it.

A plane is ``n . p + d = 0`` in the camera frame (OpenCV, metres) with ``|n| = 1`` and ``n``
pointing to the camera's side (``d > 0``: the camera centre, the origin, lies above it).

* :func:`ransac_plane` — RANSAC (3-point hypotheses, ``threshold`` inlier band) on the capture's
  valid depth points that are not on an object, then a least-squares refit (SVD) on the inliers.
* :func:`plane_from_objects` — when depth is unreliable: the supporting plane under the posed
  meshes, taken as the facet of their joint convex hull with the camera above it that has the
  largest area times ``cos`` of the angle between its normal and the direction to the camera
  (objects resting on one table share the hull's bottom facet).
* :func:`base_from_plane` — ``T_base_from_cam``: ``z`` = the plane normal (up), origin = the
  projection of the objects' vertex centroid onto the plane, ``x`` = the camera's ``x`` axis
  projected onto the plane (the camera's ``y`` if ``x`` is parallel to the normal), ``y = z x x``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graspkit.core import se3
from graspkit.core.errors import GraspkitError

__all__ = ["Plane", "PlaneEstimateError", "base_from_plane", "plane_from_objects", "ransac_plane"]


class PlaneEstimateError(GraspkitError, ValueError):
    """No support plane could be found (too few valid depth points, no consensus, objects under it)."""


@dataclass(frozen=True)
class Plane:
    """``n . p + d = 0`` (camera frame, m), ``n`` unit towards the camera, with how it was found.

    Attributes:
        normal: ``(3,)`` unit normal.
        offset: ``d`` (> 0: the camera is above the plane), m.
        method: ``"ransac"``, ``"objects"`` or ``"dataset_world"``.
        stats: JSON-able numbers of the estimate (inliers, rms, ...).
    """

    normal: np.ndarray
    offset: float
    method: str
    stats: dict[str, Any] = field(default_factory=dict)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """``(...,)`` height of ``(..., 3)`` points above the plane, m."""
        return np.asarray(points, dtype=np.float64) @ self.normal + self.offset


def _fit(points: np.ndarray) -> tuple[np.ndarray, float]:
    c = points.mean(axis=0)
    _, _, Vt = np.linalg.svd(points - c, full_matrices=False)
    n = Vt[2]
    return n, -float(n @ c)


def _oriented(n: np.ndarray, d: float) -> tuple[np.ndarray, float]:
    return (n, d) if d >= 0 else (-n, -d)


def ransac_plane(
    points: np.ndarray,
    rng: np.random.Generator,
    *,
    iterations: int = 200,
    threshold: float = 0.005,
    min_inlier_fraction: float = 0.3,
    min_points: int = 50,
) -> Plane:
    """Dominant plane of ``(N, 3)`` camera-frame points by RANSAC, refit on its inliers.

    Args:
        points: candidate points (valid depth, off the objects), m.
        rng: the random stream (hypotheses).
        iterations: 3-point hypotheses tried.
        threshold: inlier band half-width, m.
        min_inlier_fraction: fewer inliers than this share of ``points`` raises.
        min_points: fewer points than this raises.

    Returns:
        :class:`Plane` with ``stats``: ``n_points``, ``n_inliers``, ``inlier_fraction``, ``rms_m``.

    Raises:
        PlaneEstimateError: too few points or inliers.
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(P) < max(min_points, 3):
        raise PlaneEstimateError(f"ransac: {len(P)} valid depth points off the objects, need >= {max(min_points, 3)}")
    idx = rng.integers(0, len(P), size=(iterations, 3))
    a, b, c = P[idx[:, 0]], P[idx[:, 1]], P[idx[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-12
    n, a = n[ok] / norm[ok, None], a[ok]
    if len(n) == 0:
        raise PlaneEstimateError("ransac: every hypothesis was degenerate (collinear points)")
    d = -np.sum(n * a, axis=1)
    # chunked |P n + d| <= threshold counts: (hypotheses, points) in blocks to bound memory
    counts = np.zeros(len(n), dtype=np.int64)
    for s in range(0, len(P), 20000):
        counts += (np.abs(P[s : s + 20000] @ n.T + d) <= threshold).sum(axis=0)
    best = int(np.argmax(counts))
    inl = np.abs(P @ n[best] + d[best]) <= threshold
    n_fit, d_fit = _fit(P[inl])
    inl = np.abs(P @ n_fit + d_fit) <= threshold  # one re-selection with the refit plane
    n_fit, d_fit = _fit(P[inl])
    n_fit, d_fit = _oriented(n_fit, d_fit)
    frac = float(inl.mean())
    if frac < min_inlier_fraction:
        raise PlaneEstimateError(
            f"ransac: best plane has {int(inl.sum())} of {len(P)} points within {threshold} m "
            f"({frac:.1%} < min_inlier_fraction {min_inlier_fraction:.0%})"
        )
    rms = float(np.sqrt(np.mean((P[inl] @ n_fit + d_fit) ** 2)))
    stats = {"n_points": len(P), "n_inliers": int(inl.sum()), "inlier_fraction": frac, "rms_m": rms,
             "threshold_m": threshold, "iterations": iterations}  # fmt: skip
    return Plane(normal=n_fit, offset=d_fit, method="ransac", stats=stats)


def plane_from_objects(vertices: np.ndarray) -> Plane:
    """The support plane under ``(V, 3)`` camera-frame vertices of the posed objects (module docstring).

    Raises:
        PlaneEstimateError: no hull facet has the camera above it.
    """
    import trimesh

    V = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    hull = trimesh.convex.convex_hull(V)
    centroid = V.mean(axis=0)
    groups = [list(f) for f in hull.facets]
    grouped = set(np.concatenate(groups).tolist()) if groups else set()
    groups += [[i] for i in range(len(hull.faces)) if i not in grouped]
    best, best_score = None, 0.0
    to_cam = -centroid / max(float(np.linalg.norm(centroid)), 1e-12)
    for g in groups:
        n_out = hull.face_normals[g[0]]
        up = -n_out
        p0 = hull.vertices[hull.faces[g[0], 0]]
        d = -float(up @ p0)
        if d <= 0.01:  # the camera must be above the plane (by a centimetre at least)
            continue
        score = float(hull.area_faces[g].sum()) * float(up @ to_cam)
        if score > best_score:
            best, best_score = (up, d, float(hull.area_faces[g].sum())), score
    if best is None:
        raise PlaneEstimateError("objects: no facet of the objects' convex hull has the camera above it")
    up, d, area = best
    heights = V @ up + d
    return Plane(normal=up, offset=d, method="objects",
                 stats={"facet_area_m2": area, "min_height_m": float(heights.min())})  # fmt: skip


def base_from_plane(plane: Plane, object_points: np.ndarray) -> np.ndarray:
    """``T_base_from_cam`` (``(4, 4)`` float64) of the base frame on ``plane`` (module docstring)."""
    z = np.asarray(plane.normal, dtype=np.float64)
    c = np.asarray(object_points, dtype=np.float64).reshape(-1, 3).mean(axis=0)
    origin = c - plane.signed_distance(c) * z
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 1.0, 0.0]) - z[1] * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T_cam_from_base = np.eye(4)
    T_cam_from_base[:3, :3] = np.stack([x, y, z], axis=1)
    T_cam_from_base[:3, 3] = origin
    return se3.pose_inverse(T_cam_from_base)
