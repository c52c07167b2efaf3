"""A library of parametric household objects for synthetic grasping scenes.

Each *family* (mug, bottle, wine glass, ...) has a builder that samples its own shape
parameters from a :class:`numpy.random.Generator` within realistic ranges and returns a
closed triangle mesh. Shapes are made with trimesh (revolved profiles, boxes, cylinders)
plus two small ring-lofting helpers in this module (sweeps of a cross-section along a
path, lofts between cross-sections); parts are combined with manifold3d booleans
(``trimesh.boolean.union`` / ``difference`` with ``engine="manifold"``).

Conventions (pinned by ``tests/data/test_objects.py``):

* Units are metres. Object frame: z up, the object resting upright on the plane z = 0,
  bounding-box centre at x = y = 0 and ``min z = 0`` (a mug's cup axis is therefore
  slightly off the z axis, shifted away from the handle).
* Every mesh is watertight, a single connected body, with consistent outward winding
  (``mesh.is_volume`` and ``mesh.volume > 0``).
* Glasses, tumblers, mugs and bowls are hollow open vessels with walls of a few
  millimetres; bottles, cans, jars and kettles are closed solids (a lidded/capped
  container seen from outside); boxes, spoons and tubes are solids.
* Revolved shapes use :data:`SECTIONS` segments around the axis (coarse on purpose:
  cheap to build, collide and render; the chord error is < 0.5 % of the radius).

Splits mirror MonoGraspNet's familiar / unfamiliar protocol: *familiar* families are for
training, *unfamiliar* ones are held out. Each unfamiliar family has familiar relatives
(flute ~ wine/cocktail glass, kettle ~ mug + bottle, tube ~ spoon/box, jar ~ can/bottle),
and the unfamiliar set still covers all three material classes (transparent flutes and
jars, reflective kettles and tubes, normal tubes and jars):

============== ========== ========================================= =========== ===========
family         split      materials (probability)                   height (m)  width (m)
============== ========== ========================================= =========== ===========
cocktail_glass familiar   transparent 1.0                           0.095-0.155 0.088-0.118
wine_glass     familiar   transparent 1.0                           0.13-0.195  0.068-0.092
tumbler        familiar   transparent 0.8, normal 0.2               0.078-0.132 0.052-0.086
mug            familiar   normal 1.0                                0.083-0.112 0.095-0.128
bottle         familiar   transparent 0.5, normal 0.5               0.14-0.252  0.054-0.082
can            familiar   reflective 0.7, normal 0.3                0.088-0.162 0.05-0.07
bowl           familiar   normal 0.7, reflective 0.15, transp. 0.15 0.043-0.077 0.118-0.192
box            familiar   normal 1.0                                0.038-0.222 0.038-0.202
spoon          familiar   reflective 0.75, normal 0.25              0.02-0.03   0.138-0.195
narrow_glass   unfamiliar transparent 1.0                           0.16-0.23   0.054-0.07
kettle         unfamiliar reflective 0.6, normal 0.4                0.125-0.235 0.145-0.245
tube           unfamiliar normal 0.85, reflective 0.15              0.033-0.045 0.115-0.19
jar            unfamiliar transparent 0.6, normal 0.4               0.092-0.162 0.05-0.074
============== ========== ========================================= =========== ===========

("width" is the largest horizontal bounding-box extent; the exact envelopes are
:attr:`FamilySpec.height_range` / :attr:`FamilySpec.width_range`.)

Example:
    >>> import numpy as np
    >>> from graspkit.data.objects import make_object, object_library
    >>> mug = make_object("mug", np.random.default_rng(0), index=7)
    >>> mug.name, mug.split, mug.mesh.is_volume
    ('mug_0007', 'familiar', True)
    >>> len(object_library("unfamiliar", seed=0, per_family=2))
    8
"""

from __future__ import annotations

import colorsys
import math
import types
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
import trimesh

from graspkit.core.arrays import smoothstep
from graspkit.core.errors import GraspkitError
from graspkit.render.scene import MATERIAL_CLASSES, MaterialClass  # the renderer's photometric classes

__all__ = [
    "BENCHMARK_SPLITS",
    "FAMILIES",
    "MATERIAL_CLASSES",
    "PHYSICAL_MATERIALS",
    "SECTIONS",
    "SPLITS",
    "FamilySpec",
    "MaterialClass",
    "MeshFileNotFoundError",
    "MeshLoadError",
    "ObjectBuildError",
    "ObjectModel",
    "ObjectSpecError",
    "PhysicalMaterial",
    "PhysicalProperties",
    "Split",
    "UnknownObjectError",
    "families_in_split",
    "load_object",
    "make_object",
    "object_library",
    "physical_properties",
    "stretch_height",
]

Split = Literal["familiar", "unfamiliar", "procedural"]
"""Object split: ``familiar`` (MonoGraspNet's training families), ``unfamiliar`` (held out by the
evaluation) or ``procedural`` (random generic shapes for training only, never drawn by the
evaluation's protocols nor by ``"all"``: :func:`families_in_split`)."""

SPLITS: tuple[Split, ...] = ("familiar", "unfamiliar", "procedural")

BENCHMARK_SPLITS: tuple[Split, ...] = ("familiar", "unfamiliar")
"""The splits of the paper's object protocol: what ``families_in_split("all")`` returns."""

SECTIONS = 32
"""Segments around the axis of revolved shapes (and of swept circular sections)."""

_FRAME_TOL = 1e-6  # m; tolerance of the object-frame convention checks


# --------------------------------------------------------------------------- errors


class UnknownObjectError(GraspkitError, KeyError):
    """An object family name that is not in :data:`FAMILIES`; the message lists the valid ones."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0]) if self.args else ""


class ObjectSpecError(GraspkitError, ValueError):
    """A bad argument to the object library: material, split, seed, scale, colour, ..."""


class ObjectBuildError(GraspkitError, RuntimeError):
    """A builder produced an invalid shape (a bug in a family builder, never bad user input)."""


class MeshLoadError(GraspkitError, ValueError):
    """A user mesh file is unreadable, holds no triangle mesh, or is not a closed volume."""


class MeshFileNotFoundError(MeshLoadError, FileNotFoundError):
    """A user mesh path that does not exist."""


# --------------------------------------------------------------------------- data model


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """One object: a closed mesh in its object frame plus its labels.

    Compared by identity (``eq=False``); treat ``mesh`` as read-only (``mesh.copy()``
    before modifying it), as the frame convention is checked only at construction.

    Attributes:
        name: Unique name, ``"<family>_<index:04d>"`` for library objects (e.g. ``"mug_0007"``).
        family: Family name (a key of :data:`FAMILIES`, or ``"user"`` for loaded meshes).
        material: Material class, one of :data:`MATERIAL_CLASSES`.
        split: ``"familiar"`` or ``"unfamiliar"``.
        mesh: Watertight ``trimesh.Trimesh`` in the object frame: metres, z up, resting on
            z = 0, bounding-box centre at x = y = 0, ``min z = 0``.
        params: The sampled shape parameters (lengths in metres, angles in radians),
            JSON-serialisable (floats, ints, strings, lists).
        color: Linear RGB in [0, 1]: the albedo of a ``normal`` object, the metal tint of a
            ``reflective`` one, the (near-white) transmission tint of a ``transparent`` one.
    """

    name: str
    family: str
    material: MaterialClass
    split: Split
    mesh: trimesh.Trimesh
    params: dict[str, Any]
    color: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ObjectSpecError(f"ObjectModel.name must be a non-empty string, got {self.name!r}")
        _check_material(self.material, "ObjectModel.material")
        _check_split(self.split, "ObjectModel.split")
        color = tuple(float(c) for c in self.color)
        if len(color) != 3 or not all(math.isfinite(c) and 0.0 <= c <= 1.0 for c in color):
            raise ObjectSpecError(f"ObjectModel.color must be 3 floats in [0, 1], got {self.color!r}")
        object.__setattr__(self, "color", color)
        if not isinstance(self.mesh, trimesh.Trimesh) or len(self.mesh.faces) == 0:
            raise ObjectSpecError(f"ObjectModel.mesh of {self.name!r} must be a non-empty trimesh.Trimesh")
        lo, hi = self.mesh.bounds
        centre = 0.5 * (lo + hi)
        if abs(lo[2]) > _FRAME_TOL or abs(centre[0]) > _FRAME_TOL or abs(centre[1]) > _FRAME_TOL:
            raise ObjectSpecError(
                f"ObjectModel.mesh of {self.name!r} breaks the object-frame convention "
                f"(need min z = 0 and bbox centre x = y = 0; got min z = {lo[2]:.3g}, "
                f"centre xy = ({centre[0]:.3g}, {centre[1]:.3g}) m)"
            )

    @property
    def extents(self) -> np.ndarray:
        """Axis-aligned bounding-box size (3,) in metres: (x, y, z)."""
        return np.asarray(self.mesh.extents, dtype=np.float64)

    @property
    def height(self) -> float:
        """Height above the resting plane in metres (the z extent)."""
        return float(self.mesh.bounds[1, 2])

    @property
    def width(self) -> float:
        """Largest horizontal bounding-box extent in metres, ``max(extents[:2])``."""
        return float(np.max(self.mesh.extents[:2]))

    @property
    def volume(self) -> float:
        """Enclosed (material) volume in cubic metres."""
        return float(self.mesh.volume)


Builder = Callable[[np.random.Generator], "tuple[trimesh.Trimesh, dict[str, Any]]"]


@dataclass(frozen=True)
class FamilySpec:
    """How a family is built and labelled.

    Attributes:
        name: Family name.
        split: ``"familiar"`` (training) or ``"unfamiliar"`` (held out).
        materials: Material class -> probability (sums to 1) used when no material is given.
        builder: ``builder(rng) -> (mesh, params)``; the mesh need not be in the object
            frame yet (:func:`make_object` recentres it).
        height_range: (min, max) height in metres that every sample of the family falls in.
        width_range: (min, max) largest horizontal extent in metres of every sample.
        description: One line on the shape.
    """

    name: str
    split: Split
    materials: Mapping[MaterialClass, float]
    builder: Builder
    height_range: tuple[float, float]
    width_range: tuple[float, float]
    description: str


# --------------------------------------------------------------------------- validation helpers


def _check_material(material: object, where: str) -> None:
    if material not in MATERIAL_CLASSES:
        raise ObjectSpecError(f"{where} must be one of {list(MATERIAL_CLASSES)}, got {material!r}")


def _check_split(split: object, where: str) -> None:
    if split not in SPLITS:
        raise ObjectSpecError(f"{where} must be one of {list(SPLITS)}, got {split!r}")


def _check_probabilities(probs: Mapping[str, float], where: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for key, p in probs.items():
        _check_material(key, f"{where} key")
        p = float(p)
        if not math.isfinite(p) or p < 0.0:
            raise ObjectSpecError(f"{where}[{key!r}] must be a finite probability >= 0, got {p!r}")
        out[key] = p
    total = sum(out.values())
    if not out or abs(total - 1.0) > 1e-6:
        raise ObjectSpecError(f"{where} must be probabilities summing to 1, got {dict(probs)!r} (sum {total:.6g})")
    return out


# --------------------------------------------------------------------------- geometry helpers


def _u(rng: np.random.Generator, low: float, high: float) -> float:
    """One uniform sample in [low, high) as a Python float (JSON-friendly)."""
    return float(rng.uniform(low, high))


def _segments_cross(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
    """Whether closed 2D segments p1p2 and q1q2 intersect (touching counts)."""

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    eps = 1e-15
    if ((d1 > eps and d2 < -eps) or (d1 < -eps and d2 > eps)) and (
        (d3 > eps and d4 < -eps) or (d3 < -eps and d4 > eps)
    ):
        return True

    def on_segment(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: float) -> bool:
        return (
            abs(d) <= eps
            and min(a[0], b[0]) - eps <= c[0] <= max(a[0], b[0]) + eps
            and (min(a[1], b[1]) - eps <= c[1] <= max(a[1], b[1]) + eps)
        )

    return (
        on_segment(q1, q2, p1, d1)
        or on_segment(q1, q2, p2, d2)
        or on_segment(p1, p2, q1, d3)
        or on_segment(p1, p2, q2, d4)
    )


def _check_profile(profile: np.ndarray, where: str) -> np.ndarray:
    """Validate a revolution profile: (n, 2) (r, z), r >= 0, ends on the axis, simple polygon."""
    profile = np.asarray(profile, dtype=np.float64)
    if profile.ndim != 2 or profile.shape[1] != 2 or len(profile) < 3 or not np.all(np.isfinite(profile)):
        raise ObjectBuildError(f"{where}: profile must be a finite (n>=3, 2) array, got shape {profile.shape}")
    if np.any(profile[:, 0] < -1e-9):
        raise ObjectBuildError(f"{where}: profile crosses the axis (min r = {profile[:, 0].min():.3g} m)")
    profile[:, 0] = np.maximum(profile[:, 0], 0.0)
    if profile[0, 0] != 0.0 or profile[-1, 0] != 0.0:
        raise ObjectBuildError(f"{where}: profile must start and end on the axis (r = 0)")
    if np.any(np.linalg.norm(np.diff(profile, axis=0), axis=1) < 1e-7):
        raise ObjectBuildError(f"{where}: profile has (near) duplicate consecutive points")
    # closed polygon = profile + the axis segment back to the start; no two non-adjacent edges may meet
    ring = np.vstack([profile, profile[:1]])
    n = len(ring) - 1
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if _segments_cross(ring[i], ring[i + 1], ring[j], ring[j + 1]):
                raise ObjectBuildError(f"{where}: profile self-intersects (edges {i} and {j})")
    return profile


def _orient_outward(mesh: trimesh.Trimesh, where: str) -> trimesh.Trimesh:
    """Check ``mesh`` is a closed volume and flip its winding if it encloses negative volume."""
    if not mesh.is_watertight or not mesh.is_winding_consistent:
        raise ObjectBuildError(f"{where}: mesh is not a closed, consistently wound surface")
    if mesh.volume < 0:
        mesh.invert()
    if not mesh.is_volume or mesh.volume <= 0:
        raise ObjectBuildError(f"{where}: mesh is not a positive volume")
    return mesh


def _revolve(profile: np.ndarray, where: str, sections: int = SECTIONS) -> trimesh.Trimesh:
    """Revolve a (r, z) profile that starts and ends on the z axis into a closed solid."""
    profile = _check_profile(profile, where)
    mesh = trimesh.creation.revolve(profile, sections=sections)
    return _orient_outward(mesh, where)


def _offset_polyline(points: np.ndarray, thickness: float, rim_z: float) -> np.ndarray:
    """Offset a (r, z) wall polyline by ``thickness`` to its left (towards the cavity), miter joints.

    The last offset point is moved along its segment onto z = ``rim_z`` so the rim is flat.
    """
    p = np.asarray(points, dtype=np.float64)
    d = np.diff(p, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)  # left normal: +90 deg rotation of the direction
    base = p[:-1] + thickness * n  # a point on each offset line
    out = [base[0]]
    for i in range(1, len(d)):
        # intersect offset line i-1 (base[i-1] + s d[i-1]) with line i (base[i] + t d[i])
        A = np.stack([d[i - 1], -d[i]], axis=1)
        if abs(np.linalg.det(A)) < 1e-12:  # collinear segments: plain offset of the joint
            out.append(p[i] + thickness * n[i])
        else:
            s = np.linalg.solve(A, base[i] - base[i - 1])[0]
            out.append(base[i - 1] + s * d[i - 1])
    last = p[-1] + thickness * n[-1]
    if abs(d[-1, 1]) > 1e-12:
        last = last + ((rim_z - last[1]) / d[-1, 1]) * d[-1]
    out.append(last)
    return np.asarray(out)


def _clip_floor(inner: np.ndarray, floor_z: float) -> np.ndarray:
    """Start an inner (cavity) polyline at the axis on a flat floor at z = ``floor_z``."""
    below = np.flatnonzero(inner[:, 1] < floor_z)
    if below.size == 0:  # the wall starts above the floor: extend its first segment down
        d = inner[1] - inner[0]
        start = inner[0] + ((floor_z - inner[0, 1]) / d[1]) * d
        rest = inner[1:]
    else:
        i = int(below.max())
        a, b = inner[i], inner[i + 1]
        start = a + ((floor_z - a[1]) / (b[1] - a[1])) * (b - a)
        rest = inner[i + 1 :]
    if np.linalg.norm(rest[0] - start) < 1e-7:
        rest = rest[1:]
    if start[0] <= 1e-6:  # the wall meets the floor at the axis (a dish offset from its centre)
        return np.vstack([[0.0, floor_z], rest])
    return np.vstack([[0.0, floor_z], start, rest])


def _hollow_profile(outer: np.ndarray, cavity_start: int, wall: float, floor_z: float) -> np.ndarray:
    """Profile of an open vessel: the outer surface, then the cavity back down to the axis.

    Args:
        outer: (n, 2) (r, z) outer surface from the axis at the bottom to the rim (last point).
        cavity_start: Index of the first outer point of the wall that bounds the cavity.
        wall: Wall thickness (normal to the wall) in metres.
        floor_z: Height of the flat cavity floor in metres.

    Returns:
        (m, 2) closed revolution profile (starts and ends on the axis).
    """
    outer = np.asarray(outer, dtype=np.float64)
    rim_z = float(outer[-1, 1])
    inner = _clip_floor(_offset_polyline(outer[cavity_start:], wall, rim_z), floor_z)
    return np.vstack([outer, inner[::-1]])


def _closed_ring_mesh(rings: np.ndarray, where: str) -> trimesh.Trimesh:
    """Closed solid from (K, M, 3) cross-section rings (K >= 2), both ends capped by fans.

    Ring points must go round in the same sense for every ring and each end ring must be
    star-shaped about its centroid.
    """
    rings = np.asarray(rings, dtype=np.float64)
    K, M, _ = rings.shape
    verts = np.vstack([rings.reshape(-1, 3), rings[0].mean(axis=0), rings[-1].mean(axis=0)])
    k = np.arange(K - 1)[:, None]
    j = np.arange(M)[None, :]
    a = k * M + j
    b = k * M + (j + 1) % M
    c = a + M
    dd = b + M
    side = np.concatenate([np.stack([a, b, dd], -1).reshape(-1, 3), np.stack([a, dd, c], -1).reshape(-1, 3)])
    first, last = K * M, K * M + 1
    jj = np.arange(M)
    cap0 = np.stack([np.full(M, first), (jj + 1) % M, jj], -1)
    cap1 = np.stack([np.full(M, last), (K - 1) * M + jj, (K - 1) * M + (jj + 1) % M], -1)
    mesh = trimesh.Trimesh(vertices=verts, faces=np.concatenate([side, cap0, cap1]), process=True)
    return _orient_outward(mesh, where)


def _ellipse(half_u: float, half_v: float, count: int) -> np.ndarray:
    """(count, 2) points of an axis-aligned ellipse, counter-clockwise."""
    t = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)
    return np.stack([half_u * np.cos(t), half_v * np.sin(t)], axis=1)


def _sweep_planar(path: np.ndarray, sections: np.ndarray, plane_normal: Sequence[float], where: str) -> trimesh.Trimesh:
    """Sweep cross-sections along a path lying in a plane.

    Args:
        path: (K, 3) path points.
        sections: (M, 2) or (K, M, 2) cross-section(s) in (u, v): u along ``plane_normal``
            (out of the path plane), v along the in-plane normal ``plane_normal x tangent``.
        plane_normal: Normal (3,) of the plane the path lies in.
        where: Name for error messages.
    """
    path = np.asarray(path, dtype=np.float64)
    sections = np.asarray(sections, dtype=np.float64)
    if sections.ndim == 2:
        sections = np.broadcast_to(sections, (len(path), *sections.shape))
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    b = np.asarray(plane_normal, dtype=np.float64)
    b = np.broadcast_to(b / np.linalg.norm(b), tangent.shape)
    nrm = np.cross(b, tangent)
    rings = path[:, None, :] + sections[..., :1] * b[:, None, :] + sections[..., 1:] * nrm[:, None, :]
    return _closed_ring_mesh(rings, where)


def _union(meshes: Sequence[trimesh.Trimesh], where: str) -> trimesh.Trimesh:
    return _orient_outward(trimesh.boolean.union(list(meshes), engine="manifold"), where)


def _difference(a: trimesh.Trimesh, b: trimesh.Trimesh, where: str) -> trimesh.Trimesh:
    return _orient_outward(trimesh.boolean.difference([a, b], engine="manifold"), where)


def _to_object_frame(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Translate ``mesh`` (in place) so its bbox centre is at x = y = 0 and its min z is 0."""
    lo, hi = mesh.bounds
    mesh.apply_translation([-0.5 * (lo[0] + hi[0]), -0.5 * (lo[1] + hi[1]), -lo[2]])
    return mesh


# --------------------------------------------------------------------------- family builders


def _foot_and_stem(foot_r: float, foot_t: float, stem_r: float, stem_top: float) -> list[list[float]]:
    """Outer profile of a stemmed glass from the axis at z = 0 to the top of the stem."""
    return [
        [0.0, 0.0],
        [foot_r, 0.0],
        [foot_r, foot_t],
        [2.5 * stem_r, foot_t + 0.003],
        [stem_r, foot_t + 0.008],
        [stem_r, stem_top],
    ]


def _build_cocktail_glass(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Martini glass: disc foot, thin stem, hollow conical bowl."""
    p = {
        "foot_radius": _u(rng, 0.030, 0.040),
        "foot_thickness": _u(rng, 0.004, 0.006),
        "stem_radius": _u(rng, 0.0030, 0.0045),
        "stem_height": _u(rng, 0.050, 0.080),
        "rim_radius": _u(rng, 0.045, 0.058),
        "bowl_height": _u(rng, 0.045, 0.065),
        "wall": _u(rng, 0.0015, 0.0025),
        "bowl_base": _u(rng, 0.003, 0.006),
    }
    stem_top = p["foot_thickness"] + p["stem_height"]
    outer = [*_foot_and_stem(p["foot_radius"], p["foot_thickness"], p["stem_radius"], stem_top)]
    outer.append([p["rim_radius"], stem_top + p["bowl_height"]])
    cavity_start = len(outer) - 2
    profile = _hollow_profile(np.asarray(outer), cavity_start, p["wall"], stem_top + p["bowl_base"])
    return _revolve(profile, "cocktail_glass"), p


def _stemware(
    rng: np.random.Generator,
    *,
    foot_radius: tuple[float, float],
    stem_height: tuple[float, float],
    bowl_radius: tuple[float, float],
    bowl_height: tuple[float, float],
    rim_ratio: tuple[float, float],
    widest_at: tuple[float, float],
    wall: tuple[float, float],
    where: str,
) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Stemmed glass with a curved bowl: widest at ``widest_at`` of its height, rim narrower."""
    p = {
        "foot_radius": _u(rng, *foot_radius),
        "foot_thickness": _u(rng, 0.0035, 0.0055),
        "stem_radius": _u(rng, 0.0030, 0.0042),
        "stem_height": _u(rng, *stem_height),
        "bowl_radius": _u(rng, *bowl_radius),
        "bowl_height": _u(rng, *bowl_height),
        "rim_ratio": _u(rng, *rim_ratio),
        "widest_at": _u(rng, *widest_at),
        "wall": _u(rng, *wall),
        "bowl_base": _u(rng, 0.004, 0.008),
    }
    stem_top = p["foot_thickness"] + p["stem_height"]
    u = np.linspace(0.0, 1.0, 12)[1:]
    um = p["widest_at"]
    r0, rmax, rrim = p["stem_radius"], p["bowl_radius"], p["bowl_radius"] * p["rim_ratio"]
    lower = r0 + (rmax - r0) * np.sqrt(np.clip(1.0 - (1.0 - u / um) ** 2, 0.0, 1.0))
    upper = rmax + (rrim - rmax) * ((u - um) / (1.0 - um)) ** 2
    r = np.where(u <= um, lower, upper)
    bowl = np.stack([r, stem_top + p["bowl_height"] * u], axis=1)
    outer = np.vstack([_foot_and_stem(p["foot_radius"], p["foot_thickness"], r0, stem_top), bowl])
    profile = _hollow_profile(outer, 5, p["wall"], stem_top + p["bowl_base"])
    return _revolve(profile, where), p


def _build_wine_glass(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Wine glass: foot, stem, round bowl narrowing to the rim."""
    return _stemware(
        rng,
        foot_radius=(0.032, 0.040),
        stem_height=(0.055, 0.085),
        bowl_radius=(0.035, 0.045),
        bowl_height=(0.075, 0.100),
        rim_ratio=(0.75, 0.90),
        widest_at=(0.40, 0.55),
        wall=(0.0015, 0.0025),
        where="wine_glass",
    )


def _build_narrow_glass(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Champagne flute: foot, stem, tall narrow bowl."""
    return _stemware(
        rng,
        foot_radius=(0.028, 0.034),
        stem_height=(0.045, 0.070),
        bowl_radius=(0.022, 0.028),
        bowl_height=(0.115, 0.150),
        rim_ratio=(0.90, 0.99),
        widest_at=(0.60, 0.80),
        wall=(0.0012, 0.0020),
        where="narrow_glass",
    )


def _build_tumbler(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Tumbler: hollow, slightly flared cylinder with a thick base."""
    p = {
        "bottom_radius": _u(rng, 0.027, 0.035),
        "flare": _u(rng, 1.0, 1.2),
        "height": _u(rng, 0.080, 0.130),
        "wall": _u(rng, 0.0018, 0.0030),
        "base": _u(rng, 0.006, 0.012),
    }
    rb, h = p["bottom_radius"], p["height"]
    outer = np.array([[0.0, 0.0], [rb - 0.002, 0.0], [rb, 0.002], [rb * p["flare"], h]])
    return _revolve(_hollow_profile(outer, 2, p["wall"], p["base"]), "tumbler"), p


def _build_mug(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Mug: hollow cylinder with a swept C-shaped handle, (outer solid + handle) - cavity."""
    p = {
        "radius": _u(rng, 0.036, 0.045),
        "height": _u(rng, 0.085, 0.110),
        "wall": _u(rng, 0.003, 0.005),
        "base": _u(rng, 0.005, 0.008),
        "handle_reach": _u(rng, 0.022, 0.032),
        "handle_centre": _u(rng, 0.45, 0.55),
        "handle_span": _u(rng, 0.28, 0.36),
        "handle_width": _u(rng, 0.012, 0.018),
        "handle_thickness": _u(rng, 0.007, 0.010),
    }
    R, H, wall = p["radius"], p["height"], p["wall"]
    outer = np.array([[0.0, 0.0], [R - 0.003, 0.0], [R, 0.003], [R, H], [0.0, H]])
    body = _revolve(outer, "mug body")
    zc, b = H * p["handle_centre"], H * p["handle_span"]
    x0 = R - 0.5 * wall
    theta = np.linspace(0.5 * np.pi, -0.5 * np.pi, 15)
    path = np.stack([x0 + p["handle_reach"] * np.cos(theta), np.zeros_like(theta), zc + b * np.sin(theta)], axis=1)
    # start and end inside the wall, heading straight out of it
    path = np.vstack([[x0 - 0.004, 0.0, zc + b], path, [x0 - 0.004, 0.0, zc - b]])
    section = _ellipse(0.5 * p["handle_width"], 0.5 * p["handle_thickness"], 12)
    handle = _sweep_planar(path, section, (0.0, 1.0, 0.0), "mug handle")
    cavity_r = R - wall
    cavity = _revolve(
        np.array([[0.0, p["base"]], [cavity_r, p["base"]], [cavity_r, H + 0.01], [0.0, H + 0.01]]), "mug cavity"
    )
    return _difference(_union([body, handle], "mug"), cavity, "mug"), p


def _build_bottle(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Bottle: closed revolved solid, cylindrical body, smooth shoulder, neck and lip."""
    p = {
        "radius": _u(rng, 0.028, 0.040),
        "body_height": _u(rng, 0.090, 0.150),
        "shoulder_height": _u(rng, 0.030, 0.050),
        "neck_radius": _u(rng, 0.010, 0.014),
        "neck_height": _u(rng, 0.025, 0.050),
        "lip": _u(rng, 0.0015, 0.003),
        "lip_height": _u(rng, 0.004, 0.006),
    }
    R, hb, hs = p["radius"], p["body_height"], p["shoulder_height"]
    rn = p["neck_radius"]
    H = hb + hs + p["neck_height"]
    s = np.linspace(0.0, 1.0, 8)[1:]
    shoulder = np.stack([R + (rn - R) * smoothstep(s), hb + hs * s], axis=1)
    profile = np.vstack(
        [
            [[0.0, 0.0], [R - 0.004, 0.0], [R, 0.004], [R, hb]],
            shoulder,
            [
                [rn, H - p["lip_height"]],
                [rn + p["lip"], H - p["lip_height"]],
                [rn + p["lip"], H],
                [0.0, H],
            ],
        ]
    )
    return _revolve(profile, "bottle"), p


def _build_can(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Beverage can: closed cylinder with a chamfered base, necked top and recessed lid."""
    p = {
        "radius": _u(rng, 0.026, 0.034),
        "height": _u(rng, 0.090, 0.160),
        "neck_in": _u(rng, 0.003, 0.005),
        "lid_recess": _u(rng, 0.002, 0.004),
    }
    R, H = p["radius"], p["height"]
    rt = R - p["neck_in"]
    profile = np.array(
        [
            [0.0, 0.0],
            [R - 0.005, 0.0],
            [R, 0.006],
            [R, H - 0.012],
            [rt, H - 0.002],
            [rt, H],
            [rt - 0.0012, H],
            [rt - 0.0018, H - p["lid_recess"]],
            [0.0, H - p["lid_recess"]],
        ]
    )
    return _revolve(profile, "can"), p


def _build_bowl(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Bowl: hollow open vessel, quarter-ellipse wall on a low foot ring."""
    p = {
        "rim_radius": _u(rng, 0.060, 0.095),
        "height": _u(rng, 0.045, 0.075),
        "foot_ratio": _u(rng, 0.35, 0.50),
        "foot_height": _u(rng, 0.004, 0.008),
        "wall": _u(rng, 0.003, 0.005),
    }
    R, H, hf = p["rim_radius"], p["height"], p["foot_height"]
    rf = R * p["foot_ratio"]
    phi = np.linspace(0.0, 0.5 * np.pi, 11)
    curve = np.stack([rf + (R - rf) * np.sin(phi), hf + (H - hf) * (1.0 - np.cos(phi))], axis=1)
    outer = np.vstack([[[0.0, 0.0], [rf, 0.0]], curve])
    return _revolve(_hollow_profile(outer, 2, p["wall"], hf + p["wall"]), "bowl"), p


def _build_kettle(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Kettle: closed body with lid knob, tapered spout, and a side or top handle."""
    p: dict[str, Any] = {
        "radius": _u(rng, 0.055, 0.070),
        "body_height": _u(rng, 0.110, 0.150),
        "lid_ratio": _u(rng, 0.55, 0.70),
        # a knob tall enough to pinch: a Panda's fingertips reach 8.8 mm below the contact line
        "knob_radius": _u(rng, 0.010, 0.015),
        "knob_height": _u(rng, 0.020, 0.026),
        "spout_height": _u(rng, 0.20, 0.35),
        "spout_tilt": _u(rng, math.radians(35.0), math.radians(55.0)),
        "spout_length": _u(rng, 0.060, 0.085),
        "spout_base_radius": _u(rng, 0.012, 0.016),
        "spout_tip_radius": _u(rng, 0.005, 0.008),
        "handle_style": "top" if rng.uniform() < 0.5 else "side",
        "handle_reach": _u(rng, 0.025, 0.035),
        "handle_rise": _u(rng, 0.045, 0.065),
        "handle_thickness": _u(rng, 0.010, 0.014),
        "handle_width": _u(rng, 0.014, 0.020),
    }
    R, hb = p["radius"], p["body_height"]
    rl = R * p["lid_ratio"]
    s = np.linspace(0.0, 1.0, 6)[1:]
    shoulder = np.stack([R + (rl - R) * smoothstep(s), 0.65 * hb + 0.35 * hb * s], axis=1)
    z_knob = hb + 0.010
    profile = np.vstack(
        [
            [[0.0, 0.0], [R - 0.006, 0.0], [R, 0.008], [R, 0.65 * hb]],
            shoulder,
            [
                [0.6 * rl, hb + 0.007],
                [p["knob_radius"], z_knob],
                [p["knob_radius"], z_knob + p["knob_height"]],
                [0.0, z_knob + p["knob_height"]],
            ],
        ]
    )
    body = _revolve(profile, "kettle body")

    # spout: straight tapered solid in the xz plane, from inside the body up and out along +x
    alpha = p["spout_tilt"]
    axis = np.array([math.sin(alpha), 0.0, math.cos(alpha)])
    start = np.array([R - 0.02, 0.0, p["spout_height"] * hb])
    t = np.linspace(0.0, 1.0, 6)
    path = start + (p["spout_length"] + 0.02) * t[:, None] * axis
    radii = p["spout_base_radius"] + (p["spout_tip_radius"] - p["spout_base_radius"]) * t
    circle = _ellipse(1.0, 1.0, 16)
    spout = _sweep_planar(path, radii[:, None, None] * circle, (0.0, 1.0, 0.0), "kettle spout")

    section = _ellipse(0.5 * p["handle_width"], 0.5 * p["handle_thickness"], 12)
    if p["handle_style"] == "side":  # C-handle on -x, opposite the spout, like a mug's
        zc, b = 0.5 * hb, 0.3 * hb
        x0 = -(R - 0.006)
        theta = np.linspace(0.5 * np.pi, -0.5 * np.pi, 15)
        path = np.stack([x0 - p["handle_reach"] * np.cos(theta), np.zeros_like(theta), zc + b * np.sin(theta)], 1)
        path = np.vstack([[x0 + 0.006, 0.0, zc + b], path, [x0 + 0.006, 0.0, zc - b]])
    else:  # arched handle over the lid, from the front shoulder to the back shoulder
        z_a = 0.8 * hb
        r_a = float(np.interp(z_a, profile[3:10, 1], profile[3:10, 0])) - 0.008
        apex = z_knob + p["knob_height"] + p["handle_rise"] - 0.02
        theta = np.linspace(0.0, np.pi, 17)
        path = np.stack([r_a * np.cos(theta), np.zeros_like(theta), z_a + (apex - z_a) * np.sin(theta)], 1)
        path = np.vstack([[r_a, 0.0, z_a - 0.008], path, [-r_a, 0.0, z_a - 0.008]])
    handle = _sweep_planar(path, section, (0.0, 1.0, 0.0), "kettle handle")
    return _union([body, spout, handle], "kettle"), p


def _build_box(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Box (tea, spice, pill box): an axis-aligned cuboid with two sides of at most 65 mm.

    Two sides within the Panda's 80 mm opening (less the labels' 10 mm opening margin and 5 mm
    of slack) make the box graspable from above in every resting pose: whichever face it lies on,
    one horizontal side fits between the fingers. With one side up to 200 mm as well (a cereal
    box), a box dropped in clutter mostly came to rest on a face wider than the opening both ways,
    and no grasp could reach it (measured: ungraspable in 5-8 of 10 drops).
    """
    p = {"length": _u(rng, 0.040, 0.065), "depth": _u(rng, 0.030, 0.065), "height": _u(rng, 0.040, 0.220)}
    box = trimesh.creation.box(extents=(p["length"], p["depth"], p["height"]))
    return _orient_outward(box, "box"), p


def _build_spoon(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Spoon lying on the table: shallow elliptic hollow bowl plus a tapered handle arching up and down to the table.

    The handle rises ``handle_arch`` above the straight line from the bowl rim to its resting end
    (peak a third of the way along), so its neck stands 18-26 mm above the table: a Panda's
    fingertips reach 8.8 mm below the contact line, so a spoon lying flat (6-12 mm tall, as this
    family first was) cannot be picked without the fingers hitting the table.
    """
    p = {
        "bowl_half_length": _u(rng, 0.020, 0.026),
        "bowl_half_width": _u(rng, 0.013, 0.018),
        "bowl_depth": _u(rng, 0.007, 0.011),
        "bowl_wall": _u(rng, 0.0012, 0.0020),
        "handle_length": _u(rng, 0.100, 0.140),
        "neck_width": _u(rng, 0.005, 0.008),
        "end_width": _u(rng, 0.010, 0.016),
        "handle_thickness": _u(rng, 0.0020, 0.0030),
        "handle_arch": _u(rng, 0.016, 0.022),
    }
    a, b, c, t = p["bowl_half_length"], p["bowl_half_width"], p["bowl_depth"], p["bowl_wall"]
    phi = np.linspace(0.0, 0.5 * np.pi, 10)
    outer = np.stack([b * np.sin(phi), c * (1.0 - np.cos(phi))], axis=1)
    bowl = _revolve(_hollow_profile(outer, 0, t, t), "spoon bowl", sections=24)
    bowl.apply_scale([a / b, 1.0, 1.0])  # circular dish -> elliptic dish, longer along x
    ht = p["handle_thickness"]
    k = 16
    s = np.linspace(0.0, 1.0, k)
    x = -a + 0.004 - (p["handle_length"] + 0.004) * s
    z = 0.5 * ht + (c - ht) * (1.0 - s) ** 1.5 + p["handle_arch"] * 6.75 * s * (1.0 - s) ** 2
    path = np.stack([x, np.zeros_like(s), z], axis=1)
    half_w = 0.5 * (p["neck_width"] + (p["end_width"] - p["neck_width"]) * smoothstep(s / 0.8))
    # a flat strip with rounded edges (superellipse |u|^8 + |v|^8 = 1): its edges are nearly vertical,
    # as a real handle's, so a pinch across the handle is antipodal (an elliptic section's are not)
    t = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    unit = np.stack([np.sign(np.cos(t)) * np.abs(np.cos(t)) ** 0.25, np.sign(np.sin(t)) * np.abs(np.sin(t)) ** 0.25], 1)
    sections = np.stack([half_w[:, None] * unit[None, :, 0], np.broadcast_to(0.5 * ht * unit[:, 1], (k, 16))], -1)
    handle = _sweep_planar(path, sections, (0.0, 1.0, 0.0), "spoon handle")
    return _union([bowl, handle], "spoon"), p


def _build_tube(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Toothpaste tube lying on the table: round capped end flattening to a sealed crimp."""
    p = {
        # radius >= 17 mm: the contact line across the body (at its equator) must stand well above
        # the 8.8 mm a Panda's fingertips reach below it (toothpaste tubes are 30-45 mm across)
        "radius": _u(rng, 0.017, 0.022),
        "length": _u(rng, 0.100, 0.160),
        "crimp_thickness": _u(rng, 0.0015, 0.0025),
        "crimp_spread": _u(rng, 0.95, 1.05),
        "cap_ratio": _u(rng, 0.55, 0.80),
        "cap_length": _u(rng, 0.012, 0.020),
    }
    r, L = p["radius"], p["length"]
    half_w_end = 0.5 * math.pi * r * p["crimp_spread"]  # flattening keeps the perimeter 2 pi r
    half_h_end = 0.5 * p["crimp_thickness"]
    s = np.linspace(0.0, 1.0, 12)
    ease = s**1.5
    half_w = r + (half_w_end - r) * ease
    half_h = r + (half_h_end - r) * ease
    unit = _ellipse(1.0, 1.0, SECTIONS)
    # rings in the yz plane; centre height = half height so every ring rests on z = 0
    body_rings = np.stack(
        [
            np.broadcast_to(L * s[:, None], (12, SECTIONS)),
            half_w[:, None] * unit[None, :, 0],
            half_h[:, None] + half_h[:, None] * unit[None, :, 1],
        ],
        -1,
    )
    shoulder_r = 0.5 * (r + r * p["cap_ratio"])
    shoulder = np.stack([np.full(SECTIONS, -0.006), shoulder_r * unit[:, 0], r + shoulder_r * unit[:, 1]], -1)[None]
    body = _closed_ring_mesh(np.concatenate([shoulder, body_rings]), "tube body")
    rc, lc = r * p["cap_ratio"], p["cap_length"]
    cap_tf = trimesh.transformations.rotation_matrix(0.5 * math.pi, [0.0, 1.0, 0.0])
    cap_tf[:3, 3] = [-0.006 - 0.5 * lc + 0.002, 0.0, r]
    cap = trimesh.creation.cylinder(radius=rc, height=lc + 0.002, sections=SECTIONS, transform=cap_tf)
    return _union([body, _orient_outward(cap, "tube cap")], "tube"), p


def _build_jar(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Jar: closed cylinder with a short shoulder, neck, and overhanging screw lid."""
    p = {
        # radius <= 36 mm: the widest part (the lid) stays below 72 mm, inside a Panda's 80 mm
        # opening with room for the open fingers (jam and spice jars are 45-75 mm across)
        "radius": _u(rng, 0.026, 0.036),
        "body_height": _u(rng, 0.070, 0.120),
        "neck_ratio": _u(rng, 0.80, 0.92),
        "shoulder_height": _u(rng, 0.008, 0.015),
        "lid_overhang": _u(rng, 0.002, 0.004),
        "lid_height": _u(rng, 0.012, 0.020),
    }
    R, hb = p["radius"], p["body_height"]
    rn = R * p["neck_ratio"]
    rl = rn + p["lid_overhang"]
    z_lid = hb + p["shoulder_height"] + 0.004
    H = z_lid + p["lid_height"]
    profile = np.array(
        [
            [0.0, 0.0],
            [R - 0.004, 0.0],
            [R, 0.004],
            [R, hb],
            [rn, hb + p["shoulder_height"]],
            [rn, z_lid],
            [rl, z_lid],
            [rl, H - 0.0015],
            [rl - 0.0015, H],
            [0.0, H],
        ]
    )
    return _revolve(profile, "jar"), p


# --------------------------------------------------------------------------- procedural families
# Training-only shape diversity (split "procedural"): generic random shapes drawn from wide
# envelopes, not modelled on any benchmark family, so a network trained on the nine familiar
# families also sees heights, widths, silhouettes and graspable parts those families do not have.


def _build_proc_lathe(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Random solid of revolution: a smooth radius profile through 3-6 random radii, flat ends."""
    n = int(rng.integers(3, 7))
    p: dict[str, Any] = {
        "height": _u(rng, 0.030, 0.260),
        "radii": [_u(rng, 0.015, 0.040) for _ in range(n)],
        "chamfer": _u(rng, 0.002, 0.006),
    }
    H, radii = p["height"], np.asarray(p["radii"])
    c = min(p["chamfer"], 0.4 * float(radii.min()))
    z = np.linspace(c, H - c, 8 * (n - 1) + 1)
    u = (z - c) / (H - 2.0 * c) * (n - 1)
    seg = np.minimum(u.astype(int), n - 2)
    r = radii[seg] + (radii[seg + 1] - radii[seg]) * smoothstep(u - seg)
    side = np.stack([r, z], axis=1)
    profile = np.vstack([[[0.0, 0.0], [r[0] - c, 0.0]], side, [[r[-1] - c, H], [0.0, H]]])
    return _revolve(profile, "proc_lathe"), p


def _build_proc_prism(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Random upright prism: a convex polygon of 3-8 corners (18-38 mm from its centre), extruded."""
    n = int(rng.integers(3, 9))
    # evenly spread corners, each jittered by up to 35 % of the spacing: convex, never degenerate
    spacing = 2.0 * np.pi / n
    angles = spacing * (np.arange(n) + rng.uniform(-0.35, 0.35, n)) + rng.uniform(0.0, spacing)
    p: dict[str, Any] = {
        "height": _u(rng, 0.030, 0.240),
        "corner_radii": [_u(rng, 0.018, 0.038) for _ in range(n)],
        "corner_angles": [float(a) for a in angles],
    }
    pts = np.stack([np.cos(angles), np.sin(angles)], 1) * np.asarray(p["corner_radii"])[:, None]
    hull = trimesh.convex.convex_hull(np.vstack([np.c_[pts, np.zeros(n)], np.c_[pts, np.full(n, p["height"])]]))
    return _orient_outward(hull, "proc_prism"), p


def _build_proc_compound(rng: np.random.Generator) -> tuple[trimesh.Trimesh, dict[str, Any]]:
    """Random two-part solid: a box or cylinder base (up to 16 cm across) with a narrower box or
    cylinder part on its top face, at a random offset: a wide object whose graspable part may be
    small and high."""
    p: dict[str, Any] = {
        "base_kind": "box" if rng.uniform() < 0.5 else "cylinder",
        "base_x": _u(rng, 0.040, 0.160),
        "base_y": _u(rng, 0.040, 0.160),
        "base_height": _u(rng, 0.020, 0.180),
        "top_kind": "box" if rng.uniform() < 0.5 else "cylinder",
        "top_x": _u(rng, 0.015, 0.045),
        "top_y": _u(rng, 0.015, 0.045),
        "top_height": _u(rng, 0.020, 0.080),
        "top_u": _u(rng, -1.0, 1.0),
        "top_v": _u(rng, -1.0, 1.0),
    }
    bx, by, bh = p["base_x"], p["base_y"], p["base_height"]
    tx, ty, th = min(p["top_x"], 0.8 * bx), min(p["top_y"], 0.8 * by), p["top_height"]

    def part(kind: str, x: float, y: float, h: float, z0: float) -> trimesh.Trimesh:
        if kind == "box":
            m = trimesh.creation.box(extents=(x, y, h))
        else:  # an elliptic cylinder
            m = trimesh.creation.cylinder(radius=0.5, height=h, sections=SECTIONS)
            m.apply_scale([x, y, 1.0])
        m.apply_translation([0.0, 0.0, z0 + 0.5 * h])
        return m

    base = part(p["base_kind"], bx, by, bh, 0.0)
    # the top part sinks 2 mm into the base, so the union is one solid; its centre stays on the top face
    top = part(p["top_kind"], tx, ty, th + 0.002, bh - 0.002)
    top.apply_translation([0.5 * (bx - tx) * 0.8 * p["top_u"], 0.5 * (by - ty) * 0.8 * p["top_v"], 0.0])
    parts = [_orient_outward(base, "proc_compound base"), _orient_outward(top, "proc_compound top")]
    return _union(parts, "proc_compound"), p


def _spec(
    name: str,
    split: Split,
    materials: dict[MaterialClass, float],
    builder: Builder,
    height_range: tuple[float, float],
    width_range: tuple[float, float],
) -> FamilySpec:
    return FamilySpec(
        name=name,
        split=split,
        materials=types.MappingProxyType(_check_probabilities(materials, f"FAMILIES[{name!r}].materials")),
        builder=builder,
        height_range=height_range,
        width_range=width_range,
        description=(builder.__doc__ or "").strip().splitlines()[0],
    )


_PROC_MATERIALS: dict[MaterialClass, float] = {"normal": 0.5, "reflective": 0.25, "transparent": 0.25}
"""Material classes of the procedural families (half of them a challenging material)."""

FAMILIES: Mapping[str, FamilySpec] = types.MappingProxyType(
    {
        s.name: s
        for s in (
            _spec(
                "cocktail_glass",
                "familiar",
                {"transparent": 1.0},
                _build_cocktail_glass,
                (0.095, 0.155),
                (0.088, 0.118),
            ),
            _spec("wine_glass", "familiar", {"transparent": 1.0}, _build_wine_glass, (0.13, 0.195), (0.068, 0.092)),
            _spec(
                "tumbler",
                "familiar",
                {"transparent": 0.8, "normal": 0.2},
                _build_tumbler,
                (0.078, 0.132),
                (0.052, 0.086),
            ),
            _spec("mug", "familiar", {"normal": 1.0}, _build_mug, (0.083, 0.112), (0.095, 0.128)),
            _spec(
                "bottle", "familiar", {"transparent": 0.5, "normal": 0.5}, _build_bottle, (0.14, 0.252), (0.054, 0.082)
            ),
            _spec("can", "familiar", {"reflective": 0.7, "normal": 0.3}, _build_can, (0.088, 0.162), (0.05, 0.07)),
            _spec(
                "bowl",
                "familiar",
                {"normal": 0.7, "reflective": 0.15, "transparent": 0.15},
                _build_bowl,
                (0.043, 0.077),
                (0.118, 0.192),
            ),
            _spec("box", "familiar", {"normal": 1.0}, _build_box, (0.038, 0.222), (0.038, 0.067)),
            _spec(
                "spoon", "familiar", {"reflective": 0.75, "normal": 0.25}, _build_spoon, (0.02, 0.03), (0.138, 0.195)
            ),
            _spec("narrow_glass", "unfamiliar", {"transparent": 1.0}, _build_narrow_glass, (0.16, 0.23), (0.054, 0.07)),
            _spec(
                "kettle",
                "unfamiliar",
                {"reflective": 0.6, "normal": 0.4},
                _build_kettle,
                (0.125, 0.235),
                (0.145, 0.245),
            ),
            _spec(
                "tube", "unfamiliar", {"normal": 0.85, "reflective": 0.15}, _build_tube, (0.033, 0.045), (0.115, 0.19)
            ),
            _spec("jar", "unfamiliar", {"transparent": 0.6, "normal": 0.4}, _build_jar, (0.092, 0.162), (0.05, 0.074)),
            _spec("proc_lathe", "procedural", _PROC_MATERIALS, _build_proc_lathe, (0.03, 0.26), (0.03, 0.08)),
            _spec("proc_prism", "procedural", _PROC_MATERIALS, _build_proc_prism, (0.03, 0.24), (0.03, 0.076)),
            _spec("proc_compound", "procedural", _PROC_MATERIALS, _build_proc_compound, (0.04, 0.26), (0.04, 0.16)),
        )
    }
)
"""Family name -> :class:`FamilySpec` (split, material probabilities, builder, size envelope)."""


# --------------------------------------------------------------------------- physical properties


@dataclass(frozen=True)
class PhysicalMaterial:
    """A bulk material: name, density (kg/m³) and where the figure comes from."""

    name: str
    density: float
    source: str


PHYSICAL_MATERIALS: Mapping[str, PhysicalMaterial] = types.MappingProxyType(
    {
        m.name: m
        for m in (
            PhysicalMaterial("glass", 2500.0, "soda-lime container glass, 2.4-2.8 g/cm³ (CRC Handbook; 2.5 typical)"),
            PhysicalMaterial("steel", 7900.0, "stainless steel AISI 304, 7.9-8.0 g/cm³ (ASTM A240 datasheets)"),
            PhysicalMaterial("aluminium", 2700.0, "aluminium alloys 2.64-2.81 g/cm³, pure Al 2.70 (CRC Handbook)"),
            PhysicalMaterial("ceramic", 2400.0, "stoneware / porcelain, 2.3-2.5 g/cm³ (ceramic tableware)"),
            PhysicalMaterial("pet", 1380.0, "PET bottle plastic, 1.38 g/cm³ (polymer datasheets)"),
            PhysicalMaterial("polypropylene", 900.0, "polypropylene, 0.90-0.91 g/cm³ (polymer datasheets)"),
            PhysicalMaterial("paste", 1300.0, "a filled toothpaste tube: 75 ml weigh ~100 g, ~1.3 g/cm³ (retail)"),
            PhysicalMaterial("carton", 250.0, "a filled tea / cereal carton: effective 0.15-0.3 g/cm³ (assumed)"),
            PhysicalMaterial("user", 500.0, "unknown (a user mesh): 0.5 g/cm³, the simulator's default"),
        )
    }
)
"""Material name -> :class:`PhysicalMaterial` (densities of the objects' bulk materials)."""

_OPEN_VESSELS = frozenset({"cocktail_glass", "wine_glass", "narrow_glass", "tumbler", "mug", "bowl"})
_S = None  # a solid: mass = density x mesh volume (else a shell wall thickness, m)
_THIN_METAL = ("steel", 0.0008)  # a metal drinking vessel / bowl: 0.8 mm sheet
_BODY: Mapping[str, Mapping[MaterialClass, tuple[str, float | None]]] = types.MappingProxyType(
    {
        # hollow vessels whose walls are modelled: glass, ceramic and plastic ones are the mesh;
        # metal ones are thinner sheet than the modelled wall
        "cocktail_glass": {"transparent": ("glass", _S), "normal": ("pet", _S), "reflective": _THIN_METAL},
        "wine_glass": {"transparent": ("glass", _S), "normal": ("pet", _S), "reflective": _THIN_METAL},
        "narrow_glass": {"transparent": ("glass", _S), "normal": ("pet", _S), "reflective": _THIN_METAL},
        "tumbler": {"transparent": ("glass", _S), "normal": ("pet", _S), "reflective": _THIN_METAL},
        "mug": {"normal": ("ceramic", _S), "transparent": ("glass", _S), "reflective": _THIN_METAL},
        "bowl": {"normal": ("ceramic", _S), "transparent": ("glass", _S), "reflective": _THIN_METAL},
        # closed containers (the mesh is the outside of an empty container): shells
        "bottle": {"transparent": ("glass", 0.003), "normal": ("pet", 0.0004), "reflective": ("aluminium", 0.0005)},
        "can": {"reflective": ("aluminium", 0.00012), "normal": ("aluminium", 0.00012), "transparent": ("pet", 0.0004)},
        "jar": {"transparent": ("glass", 0.0035), "normal": ("pet", 0.001), "reflective": ("aluminium", 0.0005)},
        "kettle": {
            "reflective": ("aluminium", 0.001),
            "normal": ("polypropylene", 0.002),
            "transparent": ("glass", 0.0015),
        },
        # solids
        "box": {"normal": ("carton", _S), "reflective": ("carton", _S), "transparent": ("carton", _S)},
        "spoon": {"reflective": ("steel", _S), "normal": ("polypropylene", _S), "transparent": ("pet", _S)},
        "tube": {"normal": ("paste", _S), "reflective": ("paste", _S), "transparent": ("paste", _S)},
        # procedural shapes: closed containers of plastic, sheet metal or glass
        **{
            f: {"normal": ("polypropylene", 0.002), "reflective": ("aluminium", 0.001), "transparent": ("glass", 0.003)}
            for f in ("proc_lathe", "proc_prism", "proc_compound")
        },
    }
)


@dataclass(frozen=True)
class PhysicalProperties:
    """What an object weighs and what it is made of.

    Attributes:
        material: a key of :data:`PHYSICAL_MATERIALS`.
        density: kg/m³ of that material.
        wall: ``None`` for a solid (mass = density x mesh volume), else the wall thickness (m) of a
            shell: mass = density x wall x area, with area = the mesh's outer surface for a closed
            container (modelled as its outside, empty) and half the mesh area for an open vessel
            (whose modelled wall has an inner and an outer surface).
        mass: kg.
    """

    material: str
    density: float
    wall: float | None
    mass: float


def physical_properties(obj: ObjectModel) -> PhysicalProperties:
    """Material, density and mass of ``obj`` (library families: :data:`_BODY`; anything else,
    e.g. a user mesh, is a 0.5 g/cm³ solid).

    Example (an 80 x 50 x 120 mm box is a 0.25 g/cm³ carton: 0.12 kg):
        >>> import numpy as np
        >>> o = make_object("box", np.random.default_rng(0))
        >>> p = physical_properties(o)
        >>> p.material, round(p.mass / o.volume)
        ('carton', 250)
    """
    material, wall = _BODY.get(obj.family, {}).get(obj.material, ("user", None))
    density = PHYSICAL_MATERIALS[material].density
    if wall is None:
        mass = density * obj.volume
    else:
        area = float(obj.mesh.area) * (0.5 if obj.family in _OPEN_VESSELS else 1.0)
        mass = density * wall * area
    return PhysicalProperties(material=material, density=density, wall=wall, mass=float(mass))


# --------------------------------------------------------------------------- public API


def _unknown_family(family: object) -> UnknownObjectError:
    return UnknownObjectError(f"unknown object family {family!r}; valid families: {sorted(FAMILIES)}")


def families_in_split(split: Literal["familiar", "unfamiliar", "procedural", "all"]) -> list[str]:
    """Family names of a split, in :data:`FAMILIES` order.

    Args:
        split: ``"familiar"``, ``"unfamiliar"``, ``"procedural"`` or ``"all"`` (the benchmark
            families, :data:`BENCHMARK_SPLITS`: familiar then unfamiliar; the procedural
            training-only families are asked for by name).

    Raises:
        ObjectSpecError: for any other split.
    """
    if split == "all":
        return [name for name, spec in FAMILIES.items() if spec.split in BENCHMARK_SPLITS]
    _check_split(split, "split")
    return [name for name, spec in FAMILIES.items() if spec.split == split]


_METAL_TINTS: tuple[tuple[float, float, float], ...] = (
    (0.78, 0.78, 0.80),  # stainless steel
    (0.91, 0.92, 0.92),  # aluminium
    (0.95, 0.64, 0.54),  # copper
    (0.89, 0.77, 0.47),  # brass
)


def _sample_color(rng: np.random.Generator, material: MaterialClass) -> tuple[float, float, float]:
    if material == "normal":
        rgb = colorsys.hsv_to_rgb(rng.uniform(), rng.uniform(0.3, 0.9), rng.uniform(0.35, 0.95))
    elif material == "reflective":
        rgb = _METAL_TINTS[int(rng.integers(len(_METAL_TINTS)))]
    else:  # glass: a faint tint of a random hue
        rgb = colorsys.hsv_to_rgb(rng.uniform(), rng.uniform(0.0, 0.1), 1.0)
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]))


def make_object(
    family: str,
    rng: np.random.Generator,
    *,
    material: MaterialClass | Mapping[MaterialClass, float] | None = None,
    index: int = 0,
) -> ObjectModel:
    """Sample one object of a family.

    The generator is split with ``rng.spawn(3)`` into independent streams for the shape,
    the material and the colour, so overriding ``material`` never changes the geometry.

    Args:
        family: A key of :data:`FAMILIES`.
        rng: Source of randomness (advanced by this call).
        material: ``None`` samples from the family's declared probabilities; a material
            class forces it (any class is allowed, e.g. a transparent mug); a mapping
            class -> probability (summing to 1) replaces the family's probabilities.
        index: Non-negative integer naming the object ``f"{family}_{index:04d}"``.

    Returns:
        The object, its mesh in the object frame (see :class:`ObjectModel`).

    Raises:
        UnknownObjectError: ``family`` is not in :data:`FAMILIES` (lists the valid ones).
        ObjectSpecError: bad ``material`` or ``index``, or ``rng`` is not a Generator.
    """
    if family not in FAMILIES:
        raise _unknown_family(family)
    if not isinstance(rng, np.random.Generator):
        raise ObjectSpecError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or index < 0:
        raise ObjectSpecError(f"index must be a non-negative integer, got {index!r}")
    spec = FAMILIES[family]
    if material is None:
        probs: Mapping[str, float] | None = spec.materials
    elif isinstance(material, Mapping):
        probs = _check_probabilities(material, "material")
    else:
        _check_material(material, "material")
        probs = None
    shape_rng, material_rng, color_rng = rng.spawn(3)
    mesh, params = spec.builder(shape_rng)
    if probs is not None:
        names = list(probs)
        weights = np.asarray([probs[k] for k in names])
        chosen = cast(MaterialClass, names[int(material_rng.choice(len(names), p=weights))])
    else:
        chosen = cast(MaterialClass, material)
    return ObjectModel(
        name=f"{family}_{int(index):04d}",
        family=family,
        material=chosen,
        split=spec.split,
        mesh=_to_object_frame(mesh),
        params=params,
        color=_sample_color(color_rng, chosen),
    )


def stretch_height(obj: ObjectModel, factor: float) -> ObjectModel:
    """The object stretched along its vertical axis: every vertex ``(x, y, z) -> (x, y, factor * z)``.

    A geometric augmentation of training scenes (``graspkit generate height_scale=[lo, hi]``): the
    object frame is kept (it still rests on z = 0 with its bbox centre at x = y = 0), its height
    becomes ``factor * obj.height`` and its horizontal extents are unchanged, so a stretched
    sample may leave its family's :attr:`FamilySpec.height_range`. The result records the factor
    as ``params["height_scale"]`` (multiplied into one already there); name, family, material,
    split and colour are those of ``obj``, which is not modified.

    Args:
        obj: The object.
        factor: Finite positive stretch (dimensionless); 1 returns an equal copy.

    Returns:
        A new :class:`ObjectModel` with a new mesh.

    Raises:
        ObjectSpecError: ``factor`` is not a finite positive number.
    """
    numeric = isinstance(factor, (int, float, np.floating, np.integer)) and not isinstance(factor, bool)
    f = float(factor) if numeric else math.nan
    if not math.isfinite(f) or f <= 0.0:
        raise ObjectSpecError(f"stretch_height: factor must be a finite positive number, got {factor!r}")
    mesh = obj.mesh.copy()
    mesh.apply_transform(np.diag([1.0, 1.0, f, 1.0]))
    params = dict(obj.params)
    params["height_scale"] = float(params.get("height_scale", 1.0)) * f
    return ObjectModel(
        name=obj.name,
        family=obj.family,
        material=obj.material,
        split=obj.split,
        mesh=mesh,
        params=params,
        color=obj.color,
    )


def object_library(
    split: Literal["familiar", "unfamiliar", "procedural", "all"] = "familiar",
    seed: int = 0,
    per_family: int = 1,
    *,
    material: MaterialClass | Mapping[MaterialClass, float] | None = None,
) -> list[ObjectModel]:
    """Deterministic set of objects: ``per_family`` samples of every family in ``split``.

    Object ``i`` of a family is drawn from ``numpy.random.default_rng([seed, crc32(family), i])``,
    so it is the same whichever split is asked for and whatever other families exist.

    Args:
        split: ``"familiar"``, ``"unfamiliar"``, ``"procedural"`` or ``"all"`` (the benchmark
            families, :func:`families_in_split`).
        seed: Non-negative integer seed.
        per_family: Number of objects per family (>= 1), named ``<family>_0000``, ``_0001``, ...
        material: Material override for every object, as in :func:`make_object`.

    Returns:
        Objects ordered by family (in :data:`FAMILIES` order), then by index.

    Raises:
        ObjectSpecError: bad ``split``, ``seed`` or ``per_family``.
    """
    families = families_in_split(split)
    for arg, value, low in (("seed", seed, 0), ("per_family", per_family, 1)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise ObjectSpecError(f"{arg} must be an integer >= {low}, got {value!r}")
    return [
        make_object(
            family,
            np.random.default_rng([int(seed), zlib.crc32(family.encode()), i]),
            material=material,
            index=i,
        )
        for family in families
        for i in range(int(per_family))
    ]


def _open_edge_count(mesh: trimesh.Trimesh) -> int:
    return len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))


def load_object(
    path: str | Path,
    *,
    scale: float = 1.0,
    material: MaterialClass = "normal",
    name: str | None = None,
    family: str = "user",
    split: Split = "familiar",
    color: tuple[float, float, float] = (0.6, 0.6, 0.6),
    repair: bool = False,
) -> ObjectModel:
    """Load a user mesh (OBJ, STL, GLB, PLY, ... via ``trimesh.load(force="mesh")``).

    The mesh is scaled by ``scale`` (e.g. 0.001 for a file in millimetres), then translated
    into the object frame (bbox centre x = y = 0, min z = 0); its orientation is kept, so
    the file's +z must already be "up". A closed mesh wound inwards (negative volume) is
    inverted, which changes no geometry. Any other defect is an error unless ``repair`` is
    true: then trimesh's ``fill_holes`` and ``fix_normals`` are tried, and what was done is
    listed in ``params["repairs"]``; a mesh still not closed after that is an error.

    Args:
        path: Mesh file.
        scale: Positive factor from file units to metres.
        material: Material class of the object.
        name: Object name; default ``f"{family}_{file stem}"``.
        family: Family label.
        split: ``"familiar"`` or ``"unfamiliar"``.
        color: RGB in [0, 1].
        repair: Try to close holes and fix winding instead of raising.

    Returns:
        The object; ``params`` holds ``source`` (the path), ``scale`` and ``repairs``
        (a list of strings, empty when the file was used as is).

    Raises:
        MeshFileNotFoundError: ``path`` does not exist.
        MeshLoadError: unreadable file, no triangles (e.g. a point cloud), or a surface that
            is not a closed, consistently wound volume (after repair when ``repair``).
        ObjectSpecError: bad ``scale``, ``material``, ``split`` or ``color``.
    """
    path = Path(path)
    scale_f = float(scale)
    if not math.isfinite(scale_f) or scale_f <= 0.0:
        raise ObjectSpecError(f"scale must be a finite positive number, got {scale!r}")
    _check_material(material, "material")
    _check_split(split, "split")
    if not path.is_file():
        raise MeshFileNotFoundError(f"mesh file not found: {str(path)!r}")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:  # trimesh raises many kinds for unknown or corrupt files
        raise MeshLoadError(f"could not read a mesh from {str(path)!r}: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshLoadError(f"{str(path)!r} holds no triangle mesh (empty file, point cloud or unsupported content)")
    mesh.apply_scale(scale_f)
    repairs: list[str] = []
    if not mesh.is_watertight:
        if not repair:
            raise MeshLoadError(
                f"mesh {str(path)!r} is not watertight ({_open_edge_count(mesh)} boundary edges); "
                "pass repair=True to try trimesh's fill_holes/fix_normals"
            )
        trimesh.repair.fill_holes(mesh)
        repairs.append("fill_holes")
    if not mesh.is_winding_consistent:
        if not repair:
            raise MeshLoadError(
                f"mesh {str(path)!r} has inconsistent face winding; pass repair=True to try trimesh's fix_normals"
            )
        trimesh.repair.fix_normals(mesh)
        repairs.append("fix_normals")
    if not mesh.is_watertight or not mesh.is_winding_consistent:
        raise MeshLoadError(
            f"mesh {str(path)!r} is not a closed volume even after repair "
            f"({_open_edge_count(mesh)} boundary edges left)"
        )
    if mesh.volume < 0:
        mesh.invert()
        repairs.append("invert")
    if not mesh.is_volume or mesh.volume <= 0:
        raise MeshLoadError(f"mesh {str(path)!r} does not enclose a positive volume")
    return ObjectModel(
        name=name if name is not None else f"{family}_{path.stem}",
        family=family,
        material=material,
        split=split,
        mesh=_to_object_frame(mesh),
        params={"source": str(path), "scale": scale_f, "repairs": repairs},
        color=color,
    )
