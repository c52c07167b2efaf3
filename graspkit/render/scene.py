"""Renderer-independent description of a tabletop scene: objects, table geometry, meshes.

Conventions:
    * World frame = robot base frame, metres, ``+z`` up; the table top is the plane ``z = 0``
      and the table is a box of ``thickness`` metres below it.
    * An object is a :class:`trimesh.Trimesh` in its own frame, placed by ``T_world_from_obj``
      (``(4, 4)`` rigid transform, ``p_world = R p_obj + t``).
    * Instance ids used by every render output: ``-1`` = nothing, ``0`` = table,
      ``k = object index + 1`` for ``objects[k - 1]`` (:data:`NO_INSTANCE`, :data:`TABLE_INSTANCE`;
      the scene format stores what the renderer writes).
    * Material classes are :data:`MATERIAL_CLASSES`.
    * Faces wind counter-clockwise seen from outside (trimesh's convention); closed meshes are
      needed for physically meaningful glass (a ray must leave what it entered).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import trimesh
from pydantic import BaseModel, ConfigDict, Field, field_validator

from graspkit.core.arrays import as_float_array, to_numpy
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.checks import check_finite, check_pose, check_shape
from graspkit.core.errors import ConfigError, NonFiniteError, ShapeError

MaterialClass = Literal["normal", "reflective", "transparent"]
"""Photometric class of an object: diffuse/plastic/paper, metal, or glass."""

MATERIAL_CLASSES: tuple[MaterialClass, ...] = ("normal", "reflective", "transparent")

NO_INSTANCE = -1
"""Instance id of pixels that see nothing."""
TABLE_INSTANCE = 0
"""Instance id of the table; object ``k`` (0-based) has id ``k + 1``."""


def check_rgb(rgb, name: str) -> np.ndarray:
    """Return ``rgb`` as a ``(3,)`` float64 array with entries in ``[0, 1]``.

    Raises:
        ShapeError: not three values.  NonFiniteError: NaN/inf.  ConfigError: outside ``[0, 1]``.
    """
    rgb = np.asarray(rgb, dtype=np.float64)
    check_shape(rgb, (3,), name, batch_ndim=0)
    check_finite(rgb, name)
    if np.any(rgb < 0.0) or np.any(rgb > 1.0):
        raise ConfigError(f"{name}: colour channels must lie in [0, 1], got {rgb.tolist()}")
    return rgb


@dataclass(frozen=True, eq=False)
class RenderObject:
    """One object of a scene.

    Attributes:
        mesh: triangle mesh in the object frame (metres), at least one face, finite vertices.
        T_world_from_obj: ``(4, 4)`` rigid transform object -> world (base) frame (checked with
            :func:`graspkit.core.checks.check_pose` in the given dtype, stored as float64).
        material: ``"normal"`` | ``"reflective"`` | ``"transparent"`` (see
            :mod:`graspkit.render.mitsuba_renderer` for the BSDFs they map to).
        rgb: ``(3,)`` colour in ``[0, 1]``, linear: diffuse albedo (normal), tint of the
            specular reflectance (reflective; ``(1, 1, 1)`` = plain aluminium) or tint of the
            specular transmittance (transparent; ``(1, 1, 1)`` = clear glass).
        roughness: microfacet ``alpha`` (GGX); ``None`` picks the material's default
            (0.1 plastic, 0.05 metal, 0 = smooth glass). ``0`` selects the smooth BSDF.
        crease_angle_deg: faces meeting at a larger dihedral angle keep a sharp edge; below it
            vertex normals are averaged (smooth shading and smooth ground-truth normals).

    Raises:
        ShapeError, NonFiniteError, NotARotationError, ConfigError: on construction, for a
        mesh without faces, a bad transform, an unknown material or a colour outside [0, 1].
    """

    mesh: trimesh.Trimesh
    T_world_from_obj: np.ndarray
    material: str = "normal"
    rgb: np.ndarray = field(default_factory=lambda: np.array([0.5, 0.5, 0.5]))
    roughness: float | None = None
    crease_angle_deg: float = 30.0

    def __post_init__(self) -> None:
        if not isinstance(self.mesh, trimesh.Trimesh):
            raise ShapeError(f"mesh: expected a trimesh.Trimesh, got {type(self.mesh).__name__}")
        if len(self.mesh.faces) == 0:
            raise ShapeError("mesh: has no faces")
        if not np.all(np.isfinite(self.mesh.vertices)):
            raise NonFiniteError("mesh: vertices contain NaN or inf")
        T = as_float_array(to_numpy(self.T_world_from_obj))
        check_pose(T, "T_world_from_obj", batch_ndim=0)
        object.__setattr__(self, "T_world_from_obj", T.astype(np.float64))
        if self.material not in MATERIAL_CLASSES:
            raise ConfigError(f"material: expected one of {list(MATERIAL_CLASSES)}, got {self.material!r}")
        object.__setattr__(self, "rgb", check_rgb(self.rgb, "rgb"))
        if self.roughness is not None and not (np.isfinite(self.roughness) and 0.0 <= self.roughness <= 1.0):
            raise ConfigError(f"roughness: expected None or a value in [0, 1], got {self.roughness!r}")
        if not (np.isfinite(self.crease_angle_deg) and 0.0 <= self.crease_angle_deg <= 180.0):
            raise ConfigError(f"crease_angle_deg: expected a value in [0, 180], got {self.crease_angle_deg!r}")

    def world_mesh_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World-frame ``(vertices (3F, 3), faces (F, 3), vertex_normals (3F, 3))``, float64/int64.

        Vertices are un-shared per face corner so that each corner carries its own crease-aware
        normal (see :func:`crease_vertex_normals`).
        """
        V, F, N = crease_vertex_normals(self.mesh.vertices, self.mesh.faces, self.crease_angle_deg)
        R, t = self.T_world_from_obj[:3, :3], self.T_world_from_obj[:3, 3]
        return V @ R.T + t, F, N @ R.T


def crease_vertex_normals(
    vertices: np.ndarray, faces: np.ndarray, crease_angle_deg: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-corner normals: the mean of the normals of the faces around the corner's vertex whose
    normal is within ``crease_angle_deg`` of the corner's own face normal, each weighted by its
    interior angle at the vertex (Thürmer & Wüthrich 1998: independent of the triangulation).

    Args:
        vertices: ``(V, 3)`` positions.
        faces: ``(F, 3)`` vertex indices, counter-clockwise seen from outside.
        crease_angle_deg: smoothing threshold in degrees (0 = flat shading).

    Returns:
        ``(vertices (3F, 3), faces (F, 3) = arange(3F).reshape(F, 3), normals (3F, 3) unit)``.
        Degenerate (zero-area) faces get their neighbours' normal or, alone, ``+z``.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    tri = vertices[faces]  # (F, 3, 3)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(cross, axis=1)
    unit = np.divide(cross, length[:, None], out=np.zeros_like(cross), where=length[:, None] > 0)
    # Interior angle at each corner, (F, 3), via atan2(|a x b|, a . b) (accurate for all angles).
    e_next = np.roll(tri, -1, axis=1) - tri
    e_prev = np.roll(tri, 1, axis=1) - tri
    corner_angle = np.arctan2(np.linalg.norm(np.cross(e_next, e_prev), axis=2), np.sum(e_next * e_prev, axis=2))

    corner_vertex = faces.reshape(-1)
    corner_face = np.repeat(np.arange(len(faces)), 3)
    # Pair every corner with every corner sharing its vertex (including itself).
    order = np.argsort(corner_vertex, kind="stable")
    sorted_vertex = corner_vertex[order]
    starts = np.searchsorted(sorted_vertex, sorted_vertex, side="left")
    counts = np.searchsorted(sorted_vertex, sorted_vertex, side="right") - starts
    pair_a = np.repeat(order, counts)
    offsets = np.arange(len(pair_a)) - np.repeat(np.cumsum(counts) - counts, counts)
    pair_b = order[np.repeat(starts, counts) + offsets]
    fa, fb = corner_face[pair_a], corner_face[pair_b]
    cos_crease = np.cos(np.deg2rad(crease_angle_deg))
    keep = (np.sum(unit[fa] * unit[fb], axis=1) >= cos_crease - 1e-12) | (fa == fb)
    acc = np.zeros((len(corner_vertex), 3))
    np.add.at(acc, pair_a[keep], corner_angle.reshape(-1)[pair_b[keep], None] * unit[fb[keep]])
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    fallback = np.where(np.linalg.norm(unit[corner_face], axis=1, keepdims=True) > 0, unit[corner_face], [0, 0, 1.0])
    normals = np.where(norm > 0, acc / np.where(norm > 0, norm, 1.0), fallback)
    return tri.reshape(-1, 3), np.arange(3 * len(faces)).reshape(-1, 3), normals


class TableGeometry(BaseModel):
    """Axis-aligned table box: top face at ``z = 0``, bottom at ``z = -thickness`` (world frame).

    Example:
        >>> TableGeometry(size_xy=(1.0, 0.6)).bounds().tolist()
        [[-0.5, -0.3, -0.04], [0.5, 0.3, 0.0]]
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    size_xy: tuple[float, float] = Field(default=(1.2, 0.8), description="extent along world x, y, metres")
    center_xy: tuple[float, float] = Field(default=(0.0, 0.0), description="centre of the top face, metres")
    thickness: float = Field(default=0.04, gt=0, description="box height below z = 0, metres")

    @field_validator("size_xy")
    @classmethod
    def _positive(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not all(np.isfinite(x) and x > 0 for x in v):
            raise ValueError(f"must be positive and finite, got {v}")
        return v

    @field_validator("center_xy")
    @classmethod
    def _finite(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not all(np.isfinite(x) for x in v):
            raise ValueError(f"must be finite, got {v}")
        return v

    def bounds(self) -> np.ndarray:
        """``(2, 3)`` min and max corners, metres."""
        half = 0.5 * np.asarray(self.size_xy)
        c = np.asarray(self.center_xy)
        return np.array([[*(c - half), -self.thickness], [*(c + half), 0.0]])

    def mesh_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(vertices (24, 3), faces (12, 3), uv (24, 2))`` of the box with flat faces.

        Texture coordinates are in metres: the top face has ``uv = (x, y)`` (world), side faces
        ``(y or x, z)``, so a texture tiles at a physical scale set by the style.
        """
        (x0, y0, z0), (x1, y1, z1) = self.bounds()
        # Each face: 4 corners counter-clockwise seen from outside.
        quads = [
            [[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]],  # top (+z)
            [[x0, y0, z0], [x0, y1, z0], [x1, y1, z0], [x1, y0, z0]],  # bottom (-z)
            [[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]],  # +x
            [[x0, y0, z0], [x0, y0, z1], [x0, y1, z1], [x0, y1, z0]],  # -x
            [[x0, y1, z0], [x0, y1, z1], [x1, y1, z1], [x1, y1, z0]],  # +y
            [[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]],  # -y
        ]
        V = np.asarray(quads, dtype=np.float64).reshape(-1, 3)
        uv_axes = [(0, 1), (0, 1), (1, 2), (1, 2), (0, 2), (0, 2)]
        uv = np.concatenate([V[4 * i : 4 * i + 4][:, list(ax)] for i, ax in enumerate(uv_axes)])
        base = 4 * np.arange(6)[:, None]
        F = np.concatenate([base + np.array([0, 1, 2]), base + np.array([0, 2, 3])]).reshape(-1, 3)
        return V, F, uv


@dataclass(frozen=True, eq=False)
class GeometryLayer:
    """Ground-truth geometry seen through each pixel centre of an ``H x W`` image.

    Attributes:
        depth: ``(H, W)`` float32 camera-frame ``z`` of the hit point, metres (not the ray
            length); ``0`` where the ray hits nothing.
        normals: ``(H, W, 3)`` float32 unit surface normals in the OpenCV camera frame
            (x right, y down, z forward), oriented towards the camera (``n . ray <= 0``);
            zeros where nothing is hit.
        instance: ``(H, W)`` int32 ids: ``-1`` nothing, ``0`` table, ``k`` = object ``k - 1``.
    """

    depth: np.ndarray
    normals: np.ndarray
    instance: np.ndarray

    def __post_init__(self) -> None:
        if np.ndim(self.depth) != 2:
            raise ShapeError(f"depth: expected shape (H, W), got {np.shape(self.depth)}")
        H, W = np.shape(self.depth)
        if np.shape(self.normals) != (H, W, 3):
            raise ShapeError(f"normals: expected shape ({H}, {W}, 3), got {np.shape(self.normals)}")
        if np.shape(self.instance) != (H, W):
            raise ShapeError(f"instance: expected shape ({H}, {W}), got {np.shape(self.instance)}")


@dataclass(frozen=True, eq=False)
class SceneGeometry(GeometryLayer):
    """First-hit ground truth of a frame plus what a depth sensor needs to simulate it.

    Attributes:
        see_through: the same geometry with every ``transparent`` object removed (what lies
            behind glass; identical to the first hit where no glass is in the scene). Instance
            ids keep their meaning (an object's id does not change).
        materials: material class of each object, ``materials[k - 1]`` for instance ``k``
            (the table is ``"normal"``).
        intrinsics: the camera (:class:`graspkit.core.camera.CameraIntrinsics`).
        T_world_from_cam: ``(4, 4)`` OpenCV camera pose in the world (base) frame.
    """

    see_through: GeometryLayer
    materials: tuple[str, ...]
    intrinsics: CameraIntrinsics
    T_world_from_cam: np.ndarray

    @property
    def first_hit(self) -> GeometryLayer:
        """The first-hit layer (``depth``, ``normals``, ``instance``) as a :class:`GeometryLayer`."""
        return GeometryLayer(self.depth, self.normals, self.instance)

    def material_of_instance(self, instance: np.ndarray) -> np.ndarray:
        """Material class names (``object`` array of ``instance``'s shape; ``""`` for ``-1``)."""
        lut = np.array(["", "normal", *self.materials], dtype=object)
        return lut[np.asarray(instance) + 1]


@dataclass(frozen=True, eq=False)
class RenderResult(SceneGeometry):
    """A rendered frame: images plus :class:`SceneGeometry`.

    Attributes:
        rgb: ``(H, W, 3)`` float32 display image in ``[0, 1]``: ``srgb_encode(clip(rgb_linear, 0, 1))``
            (the sRGB transfer curve, IEC 61966-2-1).
        rgb_linear: ``(H, W, 3)`` float32 linear radiance times the style's exposure, with the
            background composited, unclipped (HDR). Each pixel is the box-filtered mean over its
            area (the geometry layers are sampled at pixel centres).
    """

    rgb: np.ndarray
    rgb_linear: np.ndarray
