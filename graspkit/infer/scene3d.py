"""3D scene of predicted grasps as a GLB (``trimesh.Scene.export(file_type="glb")``), base frame.

Contents (node names are stable, so tools and tests can find things):
    * ``table``: a thin box whose top face is the platform plane through ``table_center`` (normal
      ``platform_normal``, default ``+z``: the table top ``z = 0``), ``table_size = (sx, sy)`` metres
      along base ``x`` and ``y`` (made orthogonal to the normal), grey;
    * ``object_<name>``: the scene's object meshes, already placed in the base frame (dataset
      scenes), with their own colours;
    * ``points``: a coloured point cloud back-projected from a depth map (image inputs with depth),
      see :func:`depth_to_base_points`;
    * ``grasp_<i>`` (``i`` zero-padded, input order): the gripper's collision mesh
      (:meth:`ParallelJawGripper.collision_mesh` at the grasp's width) placed at the grasp pose,
      coloured by score (:func:`graspkit.infer.overlay.score_colors`).

glTF stores node transforms as float32 and metres as given; GLB viewers show ``+y`` up by
convention, graspkit's base frame is ``+z`` up (no axis swap is applied: the file is in the base frame).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from graspkit.core import se3
from graspkit.core.arrays import to_numpy
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.checks import check_finite, check_pose, check_shape
from graspkit.core.errors import FieldError, FrameError, ShapeError
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.infer.overlay import score_colors
from graspkit.io import atomic_write_bytes

__all__ = ["TABLE_COLOR", "TABLE_THICKNESS", "depth_to_base_points", "grasp_node_name", "grasp_scene", "save_glb"]

TABLE_THICKNESS = 0.005
"""Thickness of the table box below the platform plane, metres."""
TABLE_COLOR = (170, 170, 170, 255)


def grasp_node_name(i: int, n: int) -> str:
    """Node name of grasp ``i`` of ``n``: ``grasp_`` and ``i`` zero-padded to at least 3 digits."""
    return f"grasp_{i:0{max(3, len(str(max(n - 1, 0))))}d}"


def depth_to_base_points(
    depth: Any,
    intrinsics: CameraIntrinsics,
    T_base_from_cam: Any,
    *,
    rgb: Any = None,
    stride: int = 1,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Back-project a depth map to base-frame points: ``P_base = T_base_from_cam (d K^-1 [u, v, 1])``.

    Args:
        depth: ``(H, W)`` camera z in metres; ``0`` = no measurement (skipped). Finite, ``>= 0``.
        intrinsics: the depth map's camera (``H, W`` must match).
        T_base_from_cam: ``(4, 4)`` camera pose in the base frame.
        rgb: optional ``(H, W, 3)`` uint8 colours of the pixels.
        stride: keep every ``stride``-th row and column (pixel ``(u, v)`` with ``u, v`` multiples).

    Returns:
        ``points (M, 3)`` float64 and ``colors (M, 3)`` uint8 (or ``None``), row-major pixel order.

    Raises:
        ShapeError, NonFiniteError, FieldError: bad depth / rgb / stride.
    """
    d = np.asarray(to_numpy(depth), dtype=np.float64)
    H, W = intrinsics.height, intrinsics.width
    if d.shape != (H, W):
        raise ShapeError(f"depth: expected shape ({H}, {W}), got {d.shape}")
    check_finite(d, "depth")
    if (d < 0).any():
        raise FieldError("depth: negative values (0 marks missing measurements)")
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise FieldError(f"stride: expected an integer >= 1, got {stride!r}")
    T = np.asarray(to_numpy(T_base_from_cam), dtype=np.float64)
    check_pose(T, "T_base_from_cam", batch_ndim=0)
    points_cam = intrinsics.depth_to_points(d)[::stride, ::stride]
    valid = d[::stride, ::stride] > 0
    points = se3.transform_points(T, points_cam[valid])
    colors = None
    if rgb is not None:
        c = np.asarray(to_numpy(rgb))
        if c.shape != (H, W, 3) or c.dtype != np.uint8:
            raise ShapeError(f"rgb: expected ({H}, {W}, 3) uint8, got {c.dtype} {c.shape}")
        colors = c[::stride, ::stride][valid]
    return points, colors


def _table_mesh(size: tuple[float, float], center: np.ndarray, normal: np.ndarray) -> trimesh.Trimesh:
    z = normal / np.linalg.norm(normal)
    # table x = base x made orthogonal to the normal (base y if the normal is close to x), y = z x x
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = helper - (helper @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=-1)
    T[:3, 3] = center - 0.5 * TABLE_THICKNESS * z  # top face on the plane
    mesh = trimesh.creation.box(extents=(float(size[0]), float(size[1]), TABLE_THICKNESS), transform=T)
    mesh.visual.face_colors = TABLE_COLOR
    return mesh


def grasp_scene(
    grasps: GraspSet,
    *,
    gripper: ParallelJawGripper | None = None,
    objects: Mapping[str, trimesh.Trimesh] | None = None,
    points: Any = None,
    point_colors: Any = None,
    table_size: tuple[float, float] | None = (0.6, 0.6),
    table_center: Any = None,
    platform_normal: Any = (0.0, 0.0, 1.0),
) -> trimesh.Scene:
    """The scene of the module docstring.

    Args:
        grasps: ``N >= 0`` grasps in the ``"base"`` frame (scored or not: unscored are drawn as 1).
        gripper: geometry of the gripper meshes (default: the set's, else the Panda).
        objects: ``name -> mesh`` already in the base frame (copied; colours kept).
        points: optional ``(M, 3)`` base-frame points; ``point_colors`` ``(M, 3)`` uint8.
        table_size: ``(x, y)`` extent of the table box in metres, or ``None`` for no table.
        table_center: centre of the table top (a point of the platform plane), base frame; default
            the base origin (the scene format's table top is the plane ``z = 0``).
        platform_normal: ``(3,)`` unit normal of the table, base frame.

    Returns:
        A :class:`trimesh.Scene` (export it with :func:`save_glb`).

    Raises:
        FrameError: grasps not in the base frame. ShapeError: bad points / colours / normal.
    """
    if grasps.frame != "base":
        raise FrameError(f"grasp_scene: grasps must be in the 'base' frame, got {grasps.frame!r} (use .transformed)")
    g = grasps.numpy()
    grip = gripper or g.gripper or ParallelJawGripper.panda()
    scene = trimesh.Scene()
    normal = np.asarray(platform_normal, dtype=np.float64)
    check_shape(normal, (3,), "platform_normal", batch_ndim=0)
    check_finite(normal, "platform_normal")
    if table_size is not None:
        center = np.zeros(3) if table_center is None else np.asarray(table_center, dtype=np.float64)
        check_shape(center, (3,), "table_center", batch_ndim=0)
        scene.add_geometry(_table_mesh(tuple(table_size), center, normal), node_name="table", geom_name="table")
    for name, mesh in (objects or {}).items():
        scene.add_geometry(mesh.copy(), node_name=f"object_{name}", geom_name=f"object_{name}")
    if points is not None:
        p = np.asarray(to_numpy(points), dtype=np.float64)
        check_shape(p, (3,), "points", batch_ndim=1)
        check_finite(p, "points")
        colors = None
        if point_colors is not None:
            colors = np.asarray(to_numpy(point_colors))
            if colors.shape != (len(p), 3) or colors.dtype != np.uint8:
                raise ShapeError(f"point_colors: expected ({len(p)}, 3) uint8, got {colors.dtype} {colors.shape}")
            colors = np.concatenate([colors, np.full((len(p), 1), 255, np.uint8)], axis=1)
        if len(p):
            scene.add_geometry(trimesh.PointCloud(p, colors=colors), node_name="points", geom_name="points")
    n = len(g)
    scores = np.ones(n) if g.scores is None else np.asarray(g.scores, dtype=np.float64)
    rgba = np.concatenate([score_colors(scores), np.full((n, 1), 255, np.uint8)], axis=1)
    poses = np.asarray(g.poses, dtype=np.float64)
    widths = np.asarray(g.widths, dtype=np.float64)
    for i in range(n):  # one mesh per grasp: each has its own width and colour
        # GraspSet admits widths up to max_width * (1 + 1e-6); the mesh builder is strict
        mesh = grip.collision_mesh(min(float(widths[i]), grip.max_width))
        mesh.visual.face_colors = rgba[i]
        name = grasp_node_name(i, n)
        scene.add_geometry(mesh, node_name=name, geom_name=f"gripper{name[5:]}", transform=poses[i])
    return scene


def save_glb(path: str | os.PathLike, scene: trimesh.Scene) -> Path:
    """Export ``scene`` as binary glTF (GLB) atomically."""
    data = scene.export(file_type="glb")
    if not isinstance(data, bytes | bytearray):
        raise FieldError(f"save_glb: trimesh returned {type(data).__name__}, expected bytes")
    return atomic_write_bytes(path, bytes(data))
