"""The versioned on-disk scene format (version 2; version 1 still reads): writer, validating reader, listing.

This docstring is the reference of the format.

Layout (one folder per scene under a dataset ``<root>``)::

    <root>/
      scene_000042/                 one folder per scene (``scene_{scene_id:06d}``); appears atomically
        manifest.json               SceneManifest (JSON, UTF-8); written last
        objects/obj_00.ply ...      object meshes in their object frame (metres, z up, resting on z = 0),
                                    binary little-endian PLY, float32 vertex positions (trimesh's exporter)
        grasps.npz                  scene grasp labels, world (= base) frame:
                                      poses (G,4,4) f64       T_world_from_gripper, canonical gripper frame
                                      widths (G,) f64         contact-to-contact opening, m, [0, max_width]
                                      contacts (G,2,3) f64    contact points [P1, P2], m
                                      object_index (G,) int32 index into manifest.objects
                                      collision_free (G,) bool
                                      trial_outcome (G,) int8  (version 2) physics check of the grasp on
                                                              the isolated object: -1 not executed, else
                                                              the index of the outcome in TRIAL_OUTCOMES
                                                              (0 = success = a verified grasp)
        view_000/rgb.png            uint8 sRGB (H,W,3), 8-bit RGB PNG
        view_000/geometry.npz       depth (H,W) f32        m, camera z (not ray length); 0 = no surface
                                    normals (H,W,3) f32    camera frame (OpenCV), outward, unit; 0 where invalid
                                    sensor_depth (H,W) f32 m, simulated sensor; 0 = dropout
                                    instance (H,W) int16   -1 nothing, 0 table, k = object k-1
        view_000/keypoints.npz      pixels (K,2) f32       px (u, v) = (column, row), pixel-centre convention
                                    grasp_index (K,) int64 index into grasps.npz
                                    poses_cam (K,4,4) f64  T_cam_from_gripper of grasp grasp_index[k], finger-
                                                           swapped where needed so that P1 is the visible finger
                                    widths (K,) f64        m, = grasps.npz widths[grasp_index]
                                    distance (K,) f32      m, |P1 - nearest GT-depth point|
                                    valid (K,) bool

    ``.npz`` files are ``numpy.savez_compressed`` archives holding exactly the arrays listed,
    with exactly the dtypes listed (read with ``allow_pickle=False``). ``H, W`` are
    ``manifest.intrinsics.height, width``. Pixels follow :class:`~graspkit.core.camera.CameraIntrinsics`:
    ``(u, v)`` = (column, row), the centre of the top-left pixel is ``(0, 0)``.

manifest.json (pydantic :class:`SceneManifest`, ``extra="forbid"``, strict types, no NaN/inf)::

    format              "graspkit-scene"
    format_version      2 (1: scenes written before physics-verified labels; still read)
    scene_id            int >= 0 (equals the folder's number)
    seed                int
    object_split        "familiar" | "unfamiliar"
    style               {name: str, split: "seen" | "unseen"}
    layout              "single" (exactly one object) | "clutter"
    intrinsics          {fx, fy, cx, cy, width, height}  (CameraIntrinsics)
    gripper             ParallelJawGripper fields (model dump)
    platform_normal     [3] unit vector, world frame
    objects             [{name, family, material: "normal"|"reflective"|"transparent",
                          split: "familiar"|"unfamiliar", mesh: relative path,
                          T_world_from_obj: 4x4 nested list (rows), color: [3] in [0, 1], params: {}}]
    views               [{index (= position), T_world_from_cam: 4x4, rgb, geometry, keypoints: relative paths}]
    render              free dict (spp, variant, max_depth, ...)
    generator           {graspkit_version: str, config: {}}
    files               {relative POSIX path: sha256 hex} of every file of the scene but manifest.json
    source              optional (absent for generated scenes) SourceInfo: where an imported scene came
                        from, {format: "bop", dataset, split, scene_id, im_id, details: {}}
    base_frame          optional BaseFrameInfo: how the world (base) frame was obtained,
                        {method: "generator" | "ransac" | "objects" | "dataset_world", stats: {}}

    4x4 matrices are rigid (rotation orthonormal with det +1 within 1e-8, bottom row [0, 0, 0, 1]).
    The world frame is the robot base frame: z up, the table top is z = 0.

Cross-file invariants (checked on write and on read):
    * image arrays have the manifest's ``(H, W)``; instance ids lie in ``[-1, len(objects)]``;
    * depths are finite and ``>= 0``; normals have norm 0 or 1 (within 1e-3);
    * ``object_index`` lies in ``[0, len(objects))``; ``grasp_index`` in ``[0, G)``;
    * keypoint pixels lie inside the image (``CameraIntrinsics.contains``);
    * ``poses_cam[k]`` equals ``T_cam_from_world @ poses[grasp_index[k]]`` or its finger-swapped twin
      (``@ diag(-1, -1, 1, 1)``) within 1e-6, and ``widths[k] == widths[grasp_index[k]]`` (1e-9);
    * widths lie in ``[0, gripper.max_width]`` (relative slack 1e-6, as GraspSet's).

Version history:
    * 2 — ``grasps.npz`` gains ``trial_outcome``: every collision-free grasp executed in MuJoCo on its
      object alone on the table (:func:`graspkit.sim.verify.verify_grasps`: approach, close, lift,
      shake). Nothing else changed; the manifest's ``generator.config.grasps`` says how it was run.
    * 1 — the first version. Read as version 2 with ``trial_outcome = -1`` (never executed) everywhere.

Manifest digest (``manifest.digest.json``, a sidecar outside ``files``, so it fits every format
version)::

    {"format": "graspkit-scene-digest", "version": 1,
     "manifest_sha256": sha256 hex of the manifest.json bytes,
     "sizes": {relative path: bytes} of manifest.json and every file it lists}

It is written after ``manifest.json``. :func:`load_scene` (and everything that reads a manifest:
:func:`list_scenes` filters, :func:`scene_is_complete`) checks the manifest's bytes against it, so
an edited focal length, pose or seed is a :class:`SceneFormatError`. A scene without the sidecar
(written before graspkit wrote one) still loads, with ``Scene.manifest_verified = False``;
:func:`check_scene` — what ``graspkit generate`` runs on every finished scene it would skip —
reports such a scene as unverifiable, so a resumed generator rewrites it (scenes are a
deterministic function of the config and the id); :func:`stamp_scene_digest` adds the sidecar to a
legacy scene you trust.

Atomicity: :func:`write_scene` writes everything into a hidden sibling ``<root>/.scene_000042.tmp-<pid>-<hex>``,
hashes every file, writes ``manifest.json`` and then its digest last, fsyncs the files and
directories and renames the directory into place (``os.rename`` of a directory is atomic on
POSIX). A ``scene_*`` folder that exists is therefore complete; a crash leaves only a temporary,
which :func:`list_scenes` ignores and :func:`clean_stale_temporaries` removes. A Python exception
inside the writer removes its temporary itself. ``write_scene(..., replace=True)`` repairs a
damaged scene: the new one is written aside and exchanged with the old folder in one
``renameat2(RENAME_EXCHANGE)`` (Linux; elsewhere two renames, with a moment where the id has no
folder but never a partial one), then the old folder is deleted.

Concurrency: a writer holds the scene's lock (:mod:`graspkit.data.scene_lock`, ``flock`` on
``<root>/.locks/scene_XXXXXX.lock``, released by the kernel when the process dies) while its
temporary exists; :func:`clean_stale_temporaries` removes only temporaries whose lock it can take,
i.e. those of dead writers, so generators may share one ``output_dir``.

Reading: :func:`load_scene` parses and validates the manifest and checks that every listed file
exists; images, arrays and meshes are read lazily (``Scene.view(i)``, ``Scene.grasps()``,
``Scene.objects``). With ``verify=True`` each file's sha256 is checked when it is read (from the
same bytes that are then decoded); :meth:`Scene.verify_files` checks all of them at once. Files in the
folder that the manifest does not list are ignored. Every problem raises :class:`SceneFormatError`
naming the file (and the array or manifest key).
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import re
import secrets
import shutil
import time
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import numpy as np
import trimesh
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.checks import check_finite, check_pose, check_rotation, check_widths
from graspkit.core.errors import ConfigError, GraspkitError, InputTypeError, format_indices
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.representation import CodecContext
from graspkit.data.objects import MATERIAL_CLASSES, MaterialClass, ObjectModel, Split
from graspkit.io import atomic_save_npz, atomic_write_bytes, atomic_write_json
from graspkit.render.scene import NO_INSTANCE, TABLE_INSTANCE

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "GRASPS_FILE",
    "LAYOUTS",
    "MANIFEST_FILE",
    "MATERIAL_CLASSES",
    "NOT_EXECUTED",
    "NO_INSTANCE",
    "OBJECT_SPLITS",
    "STYLE_SPLITS",
    "TABLE_INSTANCE",
    "TRIAL_OUTCOMES",
    "BaseFrameInfo",
    "GeneratorInfo",
    "Layout",
    "ObjectRecord",
    "PlacedObject",
    "Scene",
    "SceneData",
    "SceneExistsError",
    "SceneFormatError",
    "SceneGrasps",
    "SceneManifest",
    "SourceInfo",
    "StyleInfo",
    "StyleSplit",
    "View",
    "ViewData",
    "ViewIndexError",
    "ViewKeypoints",
    "ViewRecord",
    "check_scene",
    "clean_stale_temporaries",
    "list_scenes",
    "load_scene",
    "scene_dirname",
    "scene_is_complete",
    "scene_path",
    "stamp_scene_digest",
    "write_scene",
]

FORMAT_NAME = "graspkit-scene"
FORMAT_VERSION = 2
SUPPORTED_VERSIONS: tuple[int, ...] = (1, 2)
TRIAL_OUTCOMES: tuple[str, ...] = (
    "success",
    "collision at pre-grasp",
    "collision on approach",
    "no contact",
    "slipped during lift",
    "slipped during shake",
    "simulation unstable",
)
"""``grasps.npz`` ``trial_outcome`` code ``k >= 0`` -> outcome (the values of
:class:`graspkit.sim.grasp_trial.TrialOutcome`, in this fixed order); ``-1`` = not executed."""
NOT_EXECUTED = -1
MANIFEST_FILE = "manifest.json"
MANIFEST_DIGEST_FILE = "manifest.digest.json"
MANIFEST_DIGEST_FORMAT = "graspkit-scene-digest"
GRASPS_FILE = "grasps.npz"

StyleSplit = Literal["seen", "unseen"]
Layout = Literal["single", "clutter"]
OBJECT_SPLITS: tuple[str, ...] = get_args(Split)
STYLE_SPLITS: tuple[str, ...] = get_args(StyleSplit)
LAYOUTS: tuple[str, ...] = get_args(Layout)


NORMAL_UNIT_TOL = 1e-3
"""Allowed ``| |n| - 1 |`` of a valid (non-zero) stored normal (float32 after normalisation)."""
KEYPOINT_POSE_ATOL = 1e-6
"""Allowed entry-wise difference between ``poses_cam[k]`` and the re-expressed scene grasp."""
KEYPOINT_WIDTH_ATOL = 1e-9

_SCENE_DIR_RE = re.compile(r"^scene_(\d{6,})$")
_TEMP_DIR_RE = re.compile(r"^\.(scene_\d{6,})\.(?:tmp|old)-\d+-[0-9a-f]+$")
_SWAP = np.diag([-1.0, -1.0, 1.0, 1.0])


class SceneFormatError(GraspkitError, ValueError):
    """A scene on disk (or about to be written) breaks the format: a missing or unreadable file,
    invalid JSON, a manifest validation error, an unknown format version, a checksum mismatch, an
    array of the wrong shape or dtype, or arrays inconsistent with each other. The message names
    the file and the array or manifest key."""


class SceneExistsError(GraspkitError, FileExistsError):
    """:func:`write_scene` was asked to write a scene id whose folder already exists."""


class ViewIndexError(GraspkitError, IndexError):
    """A view index that the scene does not have (also an :class:`IndexError`)."""


# =============================================================================================
# manifest (pydantic)
# =============================================================================================
def _rigid(m: tuple) -> tuple:
    T = np.asarray(m, dtype=np.float64)
    if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"bottom row must be [0, 0, 0, 1], got {T[3].tolist()}")
    check_rotation(T[:3, :3], "rotation")
    return m


def _unit3(v: tuple) -> tuple:
    n = float(np.linalg.norm(np.asarray(v, dtype=np.float64)))
    if abs(n - 1.0) > 1e-6:
        raise ValueError(f"must be a unit vector, got norm {n:.6g}")
    return v


def _relpath(p: str) -> str:
    parts = p.split("/")
    if not p or p.startswith("/") or "\\" in p or any(s in ("", ".", "..") for s in parts):
        raise ValueError(f"must be a relative POSIX path inside the scene folder, got {p!r}")
    if p == MANIFEST_FILE:
        raise ValueError(f"{MANIFEST_FILE} cannot list itself")
    return p


_Row4 = tuple[float, float, float, float]
Matrix4 = Annotated[tuple[_Row4, _Row4, _Row4, _Row4], AfterValidator(_rigid)]
"""A rigid 4x4 transform as a nested list of rows."""
RelPath = Annotated[str, AfterValidator(_relpath)]
Sha256 = Annotated[str, Field(pattern=r"^[0-9a-f]{64}$")]
_UnitInterval = Annotated[float, Field(ge=0.0, le=1.0)]

_CONFIG = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class StyleInfo(BaseModel):
    """The visual style (table/background/lighting set) of a scene and its split."""

    model_config = _CONFIG
    name: str = Field(min_length=1)
    split: StyleSplit


class ObjectRecord(BaseModel):
    """One object of a scene as the manifest stores it."""

    model_config = _CONFIG
    name: str = Field(min_length=1)
    family: str = Field(min_length=1)
    material: MaterialClass
    split: Split
    mesh: RelPath
    T_world_from_obj: Matrix4
    color: tuple[_UnitInterval, _UnitInterval, _UnitInterval]
    params: dict[str, Any]


class ViewRecord(BaseModel):
    """One camera view of a scene."""

    model_config = _CONFIG
    index: int = Field(ge=0)
    T_world_from_cam: Matrix4
    rgb: RelPath
    geometry: RelPath
    keypoints: RelPath


class GeneratorInfo(BaseModel):
    """What wrote the scene: graspkit's version and the (resolved) generator config."""

    model_config = _CONFIG
    graspkit_version: str = Field(min_length=1)
    config: dict[str, Any]


class SourceInfo(BaseModel):
    """Where an imported scene came from (``graspkit import-bop``): the dataset, split and image."""

    model_config = _CONFIG
    format: Literal["bop"]
    dataset: str = Field(min_length=1)
    split: str = Field(min_length=1)
    scene_id: int = Field(ge=0)
    im_id: int = Field(ge=0)
    details: dict[str, Any] = Field(default_factory=dict)


class BaseFrameInfo(BaseModel):
    """How the world (= base) frame was obtained: ``generator`` (synthetic table, z = 0),
    ``ransac`` (plane fitted to the capture's depth), ``objects`` (plane under the posed meshes)
    or ``dataset_world`` (the dataset's own world frame); ``stats`` of the estimate."""

    model_config = _CONFIG
    method: Literal["generator", "ransac", "objects", "dataset_world"]
    stats: dict[str, Any] = Field(default_factory=dict)


class SceneManifest(BaseModel):
    """``manifest.json`` of format version 2 or 1 (see the module docstring for every field)."""

    model_config = _CONFIG
    format: Literal["graspkit-scene"]
    format_version: Literal[1, 2]
    scene_id: int = Field(ge=0)
    seed: int
    object_split: Split
    style: StyleInfo
    layout: Layout
    intrinsics: CameraIntrinsics
    gripper: ParallelJawGripper
    platform_normal: Annotated[tuple[float, float, float], AfterValidator(_unit3)]
    objects: tuple[ObjectRecord, ...] = Field(min_length=1)
    views: tuple[ViewRecord, ...] = Field(min_length=1)
    render: dict[str, Any]
    generator: GeneratorInfo
    files: dict[RelPath, Sha256]
    source: SourceInfo | None = None
    base_frame: BaseFrameInfo | None = None

    @model_validator(mode="after")
    def _consistent(self) -> SceneManifest:
        for i, v in enumerate(self.views):
            if v.index != i:
                raise ValueError(f"views.{i}.index: must equal its position {i}, got {v.index}")
        if self.layout == "single" and len(self.objects) != 1:
            raise ValueError(f"layout 'single' needs exactly one object, got {len(self.objects)}")
        missing = [p for p in self.referenced_files() if p not in self.files]
        if missing:
            raise ValueError(f"files: no checksum for referenced file(s) {missing}")
        return self

    def referenced_files(self) -> list[str]:
        """Every path the manifest's objects, grasps and views refer to."""
        out = [o.mesh for o in self.objects] + [GRASPS_FILE]
        for v in self.views:
            out += [v.rgb, v.geometry, v.keypoints]
        return out

    def codec_context(self, view: int) -> CodecContext:
        """:class:`CodecContext` (intrinsics, ``T_base_from_cam``, platform normal, gripper) of ``view``."""
        return CodecContext(
            intrinsics=self.intrinsics,
            T_base_from_cam=np.asarray(self.views[view].T_world_from_cam, dtype=np.float64),
            platform_normal=np.asarray(self.platform_normal, dtype=np.float64),
            gripper=self.gripper,
        )


def _format_validation_error(err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "<root>"
        lines.append(f"{loc}: {e['msg']}")
    return f"{len(lines)} validation error(s): " + "; ".join(lines)


def _parse_manifest(text: str, where: str) -> SceneManifest:
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as e:
        raise SceneFormatError(f"{where}: invalid JSON ({e})") from e
    if not isinstance(raw, dict):
        raise SceneFormatError(f"{where}: expected a JSON object, got {type(raw).__name__}")
    if raw.get("format") != FORMAT_NAME:
        raise SceneFormatError(f"{where}: format: expected {FORMAT_NAME!r}, got {raw.get('format')!r}")
    version = raw.get("format_version")
    if version not in SUPPORTED_VERSIONS or isinstance(version, bool):
        raise SceneFormatError(
            f"{where}: format_version: unknown version {version!r}; this graspkit reads {list(SUPPORTED_VERSIONS)}"
        )
    try:
        return SceneManifest.model_validate_json(text, strict=True)
    except ValidationError as e:
        raise SceneFormatError(f"{where}: {_format_validation_error(e)}") from e


# =============================================================================================
# in-memory data (numpy)
# =============================================================================================
@dataclass(frozen=True, eq=False)
class SceneGrasps:
    """Scene grasp labels in the world (= base) frame, as stored in ``grasps.npz``.

    Attributes:
        poses: ``(G, 4, 4)`` float64 ``T_world_from_gripper`` (canonical gripper frame).
        widths: ``(G,)`` float64 opening widths, m.
        contacts: ``(G, 2, 3)`` float64 contacts ``[P1, P2]``, world frame, m.
        object_index: ``(G,)`` int32 index of the grasped object in the manifest's ``objects``.
        collision_free: ``(G,)`` bool, the gripper does not hit the table or another object.
        trial_outcome: ``(G,)`` int8 physics outcome code (:data:`TRIAL_OUTCOMES`; ``-1`` = not
            executed, as every grasp of a version-1 scene). ``None`` at construction means ``-1``.
    """

    poses: np.ndarray
    widths: np.ndarray
    contacts: np.ndarray
    object_index: np.ndarray
    collision_free: np.ndarray
    trial_outcome: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.trial_outcome is None:
            object.__setattr__(self, "trial_outcome", np.full(len(self.poses), NOT_EXECUTED, dtype=np.int8))

    @property
    def executed(self) -> np.ndarray:
        """``(G,)`` bool: the grasp was executed in physics (``trial_outcome >= 0``)."""
        return np.asarray(self.trial_outcome) >= 0

    @property
    def verified(self) -> np.ndarray:
        """``(G,)`` bool: the grasp held its object in physics (``trial_outcome == 0``, "success")."""
        return np.asarray(self.trial_outcome) == 0

    def __len__(self) -> int:
        return int(self.poses.shape[0])

    @classmethod
    def from_arrays(
        cls,
        *,
        poses: Any,
        widths: Any,
        contacts: Any,
        object_index: Any,
        collision_free: Any,
        trial_outcome: Any = None,
    ) -> SceneGrasps:
        """Convert to the stored dtypes (floats to float64, ``object_index`` to int32,
        ``trial_outcome`` to int8 (``None``: all ``-1``), bool kept)."""
        return cls(
            poses=_as_float(poses, np.float64, "grasps.poses"),
            widths=_as_float(widths, np.float64, "grasps.widths"),
            contacts=_as_float(contacts, np.float64, "grasps.contacts"),
            object_index=_as_int(object_index, np.int32, "grasps.object_index"),
            collision_free=_as_bool(collision_free, "grasps.collision_free"),
            trial_outcome=None if trial_outcome is None else _as_int(trial_outcome, np.int8, "grasps.trial_outcome"),
        )

    @classmethod
    def from_grasp_set(
        cls, grasps: GraspSet, object_index: Any, collision_free: Any, trial_outcome: Any = None
    ) -> SceneGrasps:
        """From a base-frame GraspSet with contacts (converted to the stored dtypes).

        Raises:
            SceneFormatError: the set is not in frame ``"base"``/``"world"`` or has no contacts.
        """
        if grasps.frame not in ("base", "world"):
            raise SceneFormatError(f"SceneGrasps: grasps must be in the base frame, got frame {grasps.frame!r}")
        if grasps.contacts is None:
            raise SceneFormatError("SceneGrasps: grasps need contacts (GraspSet.contacts is None)")
        g = grasps.numpy()
        return cls.from_arrays(
            poses=g.poses,
            widths=g.widths,
            contacts=g.contacts,
            object_index=object_index,
            collision_free=collision_free,
            trial_outcome=trial_outcome,
        )

    def grasp_set(self, gripper: ParallelJawGripper | None = None) -> GraspSet:
        """The grasps as a float64 :class:`GraspSet` in frame ``"base"`` with contacts."""
        return GraspSet(poses=self.poses, widths=self.widths, frame="base", contacts=self.contacts, gripper=gripper)

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "poses": self.poses,
            "widths": self.widths,
            "contacts": self.contacts,
            "object_index": self.object_index,
            "collision_free": self.collision_free,
            "trial_outcome": self.trial_outcome,
        }


@dataclass(frozen=True, eq=False)
class ViewKeypoints:
    """Visible-keypoint labels of one view, as stored in ``keypoints.npz`` (``K`` keypoints).

    Attributes:
        pixels: ``(K, 2)`` float32 ``(u, v)`` px, pixel-centre convention.
        grasp_index: ``(K,)`` int64 index into the scene grasps.
        poses_cam: ``(K, 4, 4)`` float64 ``T_cam_from_gripper``, re-oriented so that ``P1`` (the
            ``-x`` finger contact) is the visible one.
        widths: ``(K,)`` float64 m.
        distance: ``(K,)`` float32 m, ``|P1 - nearest GT-depth point|``.
        valid: ``(K,)`` bool.
    """

    pixels: np.ndarray
    grasp_index: np.ndarray
    poses_cam: np.ndarray
    widths: np.ndarray
    distance: np.ndarray
    valid: np.ndarray

    def __len__(self) -> int:
        return int(self.pixels.shape[0])

    @classmethod
    def from_arrays(
        cls, *, pixels: Any, grasp_index: Any, poses_cam: Any, widths: Any, distance: Any, valid: Any
    ) -> ViewKeypoints:
        """Convert to the stored dtypes (floats to float32/float64, integers to int64, bool kept)."""
        return cls(
            pixels=_as_float(pixels, np.float32, "keypoints.pixels"),
            grasp_index=_as_int(grasp_index, np.int64, "keypoints.grasp_index"),
            poses_cam=_as_float(poses_cam, np.float64, "keypoints.poses_cam"),
            widths=_as_float(widths, np.float64, "keypoints.widths"),
            distance=_as_float(distance, np.float32, "keypoints.distance"),
            valid=_as_bool(valid, "keypoints.valid"),
        )

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "pixels": self.pixels,
            "grasp_index": self.grasp_index,
            "poses_cam": self.poses_cam,
            "widths": self.widths,
            "distance": self.distance,
            "valid": self.valid,
        }


@dataclass(frozen=True, eq=False)
class PlacedObject:
    """An object of a scene: its model (mesh in the object frame, labels) and its pose.

    Attributes:
        model: :class:`~graspkit.data.objects.ObjectModel` (mesh in metres, z up, resting on z = 0).
        T_world_from_obj: ``(4, 4)`` float64 pose in the world frame.
    """

    model: ObjectModel
    T_world_from_obj: np.ndarray

    @property
    def mesh(self) -> trimesh.Trimesh:
        return self.model.mesh

    @property
    def name(self) -> str:
        return self.model.name

    @property
    def material(self) -> str:
        return self.model.material

    def world_mesh(self) -> trimesh.Trimesh:
        """A copy of the mesh placed in the world frame."""
        return self.model.mesh.copy().apply_transform(self.T_world_from_obj)


@dataclass(frozen=True, eq=False)
class ViewData:
    """One view to write (see the module docstring for shapes, dtypes and units).

    Float arrays are converted to the stored float dtype, integer ones to the stored integer
    dtype; ``rgb`` must already be ``uint8`` and flags ``bool`` (nothing is rescaled or guessed).
    """

    T_world_from_cam: np.ndarray
    rgb: np.ndarray
    depth: np.ndarray
    normals: np.ndarray
    sensor_depth: np.ndarray
    instance: np.ndarray
    keypoints: ViewKeypoints

    def geometry_arrays(self, where: str) -> dict[str, np.ndarray]:
        return {
            "depth": _as_float(self.depth, np.float32, f"{where}.depth"),
            "normals": _as_float(self.normals, np.float32, f"{where}.normals"),
            "sensor_depth": _as_float(self.sensor_depth, np.float32, f"{where}.sensor_depth"),
            "instance": _as_int(self.instance, np.int16, f"{where}.instance"),
        }


@dataclass(frozen=True, eq=False)
class SceneData:
    """Everything :func:`write_scene` stores for one scene.

    Attributes:
        seed: the generator seed of the scene.
        object_split: ``"familiar"`` or ``"unfamiliar"``.
        style: visual style name and its ``"seen"``/``"unseen"`` split.
        layout: ``"single"`` (exactly one object) or ``"clutter"``.
        intrinsics: camera intrinsics shared by all views (fix ``H, W``).
        objects: placed objects; object ``k`` has instance id ``k + 1``.
        grasps: scene grasp labels (world frame).
        views: at least one view.
        gripper: the gripper the grasps are for.
        platform_normal: ``(3,)`` unit normal of the table, world frame.
        render: renderer settings (free, JSON-serialisable).
        generator_config: the generator's resolved config (free, JSON-serialisable).
        source: where an imported scene came from (None for generated scenes; not written then).
        base_frame: how the base frame was obtained (None: not written).

    The writer converts the grasp and keypoint arrays to the stored dtypes like
    :meth:`SceneGrasps.from_arrays` / :meth:`ViewKeypoints.from_arrays` (floats to the stored float
    type, integers to the stored integer type with a range check; flags must be bool).
    """

    seed: int
    object_split: Split
    style: StyleInfo
    layout: Layout
    intrinsics: CameraIntrinsics
    objects: Sequence[PlacedObject]
    grasps: SceneGrasps
    views: Sequence[ViewData]
    gripper: ParallelJawGripper = field(default_factory=ParallelJawGripper.panda)
    platform_normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    render: Mapping[str, Any] = field(default_factory=dict)
    generator_config: Mapping[str, Any] = field(default_factory=dict)
    source: SourceInfo | None = None
    base_frame: BaseFrameInfo | None = None


@dataclass(frozen=True, eq=False)
class View:
    """One loaded view.

    Attributes:
        index: view number in the scene.
        intrinsics: camera intrinsics (``H = intrinsics.height``, ``W = intrinsics.width``).
        T_base_from_cam: ``(4, 4)`` float64 camera pose in the base (= world) frame.
        rgb: ``(H, W, 3)`` uint8 sRGB.
        depth: ``(H, W)`` float32 m, camera z; 0 = no surface.
        normals: ``(H, W, 3)`` float32 outward unit normals, OpenCV camera frame; 0 where invalid.
        sensor_depth: ``(H, W)`` float32 m; 0 = dropout.
        instance: ``(H, W)`` int16; -1 nothing, 0 table, ``k`` = object ``k - 1``.
        keypoints: the view's keypoint labels (all ``K``, valid or not).
        object_index: ``(K,)`` int64 object of each keypoint's grasp.
        material_index: ``(K,)`` int64 index into :data:`MATERIAL_CLASSES` of that object.
        gripper: the scene's gripper.
        platform_normal: ``(3,)`` float64, base frame.
    """

    index: int
    intrinsics: CameraIntrinsics
    T_base_from_cam: np.ndarray
    rgb: np.ndarray
    depth: np.ndarray
    normals: np.ndarray
    sensor_depth: np.ndarray
    instance: np.ndarray
    keypoints: ViewKeypoints
    object_index: np.ndarray
    material_index: np.ndarray
    gripper: ParallelJawGripper
    platform_normal: np.ndarray

    @property
    def normal_valid(self) -> np.ndarray:
        """``(H, W)`` bool: pixels with a stored (non-zero) normal."""
        return np.any(self.normals != 0, axis=-1)

    def keypoint_grasps(self) -> GraspSet:
        """The ``K`` keypoint grasps as a float64 GraspSet in frame ``"camera"``, contacts
        ``[P1, P2]`` from the poses (``P1`` is the visible contact)."""
        kp = self.keypoints
        return GraspSet(
            poses=kp.poses_cam,
            widths=kp.widths,
            frame="camera",
            contacts=self.gripper.contact_points(kp.poses_cam, kp.widths),
            gripper=self.gripper,
        )

    def codec_context(self) -> CodecContext:
        """:class:`CodecContext` for this view (intrinsics, ``T_base_from_cam``, platform normal, gripper)."""
        return CodecContext(
            intrinsics=self.intrinsics,
            T_base_from_cam=self.T_base_from_cam,
            platform_normal=self.platform_normal,
            gripper=self.gripper,
        )


# =============================================================================================
# array validation (shared by writer and reader)
# =============================================================================================
def _as_float(x: Any, dtype: type, where: str) -> np.ndarray:
    a = np.asarray(x)
    if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
        raise SceneFormatError(f"{where}: expected a numeric array, got dtype {a.dtype}")
    return np.ascontiguousarray(a, dtype=dtype)


def _as_int(x: Any, dtype: type, where: str) -> np.ndarray:
    a = np.asarray(x)
    if a.size == 0 and a.dtype == np.float64:  # np.array([]) defaults to float64
        a = a.astype(dtype)
    if not np.issubdtype(a.dtype, np.integer):
        raise SceneFormatError(f"{where}: expected an integer array, got dtype {a.dtype}")
    info = np.iinfo(dtype)
    if a.size and (a.min() < info.min or a.max() > info.max):
        raise SceneFormatError(f"{where}: values outside the range of {np.dtype(dtype).name}")
    return np.ascontiguousarray(a, dtype=dtype)


def _as_bool(x: Any, where: str) -> np.ndarray:
    a = np.asarray(x)
    if a.size == 0 and a.dtype == np.float64:
        a = a.astype(bool)
    if a.dtype != np.bool_:
        raise SceneFormatError(f"{where}: expected a bool array, got dtype {a.dtype}")
    return np.ascontiguousarray(a)


def _exact_keys(arrays: Mapping[str, np.ndarray], keys: Sequence[str], where: str) -> None:
    missing = [k for k in keys if k not in arrays]
    extra = [k for k in arrays if k not in keys]
    if missing or extra:
        raise SceneFormatError(f"{where}: expected arrays {list(keys)}; missing {missing}, unexpected {extra}")


def _check_array(a: np.ndarray, shape: tuple[int | None, ...], dtype: Any, where: str) -> None:
    ok = a.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, a.shape))
    if not ok:
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise SceneFormatError(f"{where}: expected shape {want}, got {tuple(a.shape)}")
    if a.dtype != np.dtype(dtype):
        raise SceneFormatError(f"{where}: expected dtype {np.dtype(dtype).name}, got {a.dtype}")


@contextmanager
def _as_scene_error() -> Iterator[None]:
    """The core checks' errors (:mod:`graspkit.core.checks`) as :class:`SceneFormatError`."""
    try:
        yield
    except SceneFormatError:
        raise
    except GraspkitError as e:
        raise SceneFormatError(str(e)) from e


def _check_finite(a: np.ndarray, where: str) -> None:
    with _as_scene_error():
        check_finite(a, where)


def _check_poses(a: np.ndarray, where: str) -> None:
    with _as_scene_error():
        check_pose(a, where, batch_ndim=1)


def _check_widths(w: np.ndarray, gripper: ParallelJawGripper, where: str) -> None:
    with _as_scene_error():
        check_finite(w, where)
        check_widths(w, where, max_width=gripper.max_width, gripper_name=gripper.name)


def _validate_rgb(rgb: np.ndarray, H: int, W: int, where: str) -> None:
    _check_array(rgb, (H, W, 3), np.uint8, where)


def _validate_geometry(arrays: Mapping[str, np.ndarray], H: int, W: int, n_objects: int, where: str) -> None:
    _exact_keys(arrays, ("depth", "normals", "sensor_depth", "instance"), where)
    for key in ("depth", "sensor_depth"):
        a = arrays[key]
        _check_array(a, (H, W), np.float32, f"{where}: {key}")
        _check_finite(a, f"{where}: {key}")
        if (a < 0).any():
            raise SceneFormatError(f"{where}: {key}: negative depth (0 marks a missing value)")
    normals = arrays["normals"]
    _check_array(normals, (H, W, 3), np.float32, f"{where}: normals")
    _check_finite(normals, f"{where}: normals")
    norm = np.linalg.norm(normals, axis=-1)
    bad = (norm != 0) & (np.abs(norm - 1.0) > NORMAL_UNIT_TOL)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise SceneFormatError(
            f"{where}: normals: {int(bad.sum())} pixel(s) neither unit nor zero, e.g. (row {r}, col {c}) norm "
            f"{norm[r, c]:.4g}"
        )
    inst = arrays["instance"]
    _check_array(inst, (H, W), np.int16, f"{where}: instance")
    if inst.size and (inst.min() < NO_INSTANCE or inst.max() > n_objects):
        raise SceneFormatError(
            f"{where}: instance: ids must lie in [-1, {n_objects}] ({n_objects} objects), "
            f"got [{inst.min()}, {inst.max()}]"
        )


def _validate_grasps(
    arrays: Mapping[str, np.ndarray],
    n_objects: int,
    gripper: ParallelJawGripper,
    where: str,
    version: int = FORMAT_VERSION,
) -> SceneGrasps:
    keys = ("poses", "widths", "contacts", "object_index", "collision_free")
    if version >= 2:
        keys += ("trial_outcome",)
    _exact_keys(arrays, keys, where)
    poses = arrays["poses"]
    _check_array(poses, (None, 4, 4), np.float64, f"{where}: poses")
    G = poses.shape[0]
    _check_array(arrays["widths"], (G,), np.float64, f"{where}: widths")
    _check_array(arrays["contacts"], (G, 2, 3), np.float64, f"{where}: contacts")
    _check_array(arrays["object_index"], (G,), np.int32, f"{where}: object_index")
    _check_array(arrays["collision_free"], (G,), np.bool_, f"{where}: collision_free")
    if version >= 2:
        outcome = arrays["trial_outcome"]
        _check_array(outcome, (G,), np.int8, f"{where}: trial_outcome")
        bad = np.flatnonzero((outcome < NOT_EXECUTED) | (outcome >= len(TRIAL_OUTCOMES)))
        if bad.size:
            raise SceneFormatError(
                f"{where}: trial_outcome: codes must lie in [-1, {len(TRIAL_OUTCOMES)}), got {int(outcome[bad[0]])} "
                f"at indices {format_indices(bad)}"
            )
        bad = np.flatnonzero((outcome >= 0) & ~arrays["collision_free"])
        if bad.size:
            raise SceneFormatError(
                f"{where}: trial_outcome: only collision-free grasps are executed, but grasps "
                f"{format_indices(bad)} have an outcome and collision_free False"
            )
    _check_poses(poses, f"{where}: poses")
    _check_widths(arrays["widths"], gripper, f"{where}: widths")
    _check_finite(arrays["contacts"], f"{where}: contacts")
    oi = arrays["object_index"]
    if G and (oi.min() < 0 or oi.max() >= n_objects):
        raise SceneFormatError(
            f"{where}: object_index: must lie in [0, {n_objects}) ({n_objects} objects), got [{oi.min()}, {oi.max()}]"
        )
    return SceneGrasps(**{k: arrays[k] for k in keys})


def _validate_keypoints(
    arrays: Mapping[str, np.ndarray],
    intrinsics: CameraIntrinsics,
    grasps: SceneGrasps,
    T_world_from_cam: np.ndarray,
    gripper: ParallelJawGripper,
    where: str,
) -> ViewKeypoints:
    keys = ("pixels", "grasp_index", "poses_cam", "widths", "distance", "valid")
    _exact_keys(arrays, keys, where)
    pixels = arrays["pixels"]
    _check_array(pixels, (None, 2), np.float32, f"{where}: pixels")
    K = pixels.shape[0]
    _check_array(arrays["grasp_index"], (K,), np.int64, f"{where}: grasp_index")
    _check_array(arrays["poses_cam"], (K, 4, 4), np.float64, f"{where}: poses_cam")
    _check_array(arrays["widths"], (K,), np.float64, f"{where}: widths")
    _check_array(arrays["distance"], (K,), np.float32, f"{where}: distance")
    _check_array(arrays["valid"], (K,), np.bool_, f"{where}: valid")
    _check_finite(pixels, f"{where}: pixels")
    outside = ~intrinsics.contains(pixels)
    if outside.any():
        raise SceneFormatError(
            f"{where}: pixels: outside the {intrinsics.width}x{intrinsics.height} image at "
            f"{np.flatnonzero(outside)[:10].tolist()}"
        )
    gi = arrays["grasp_index"]
    G = len(grasps)
    if K and (gi.min() < 0 or gi.max() >= G):
        raise SceneFormatError(
            f"{where}: grasp_index: must lie in [0, {G}) ({G} scene grasps), got [{gi.min()}, {gi.max()}]"
        )
    poses_cam = arrays["poses_cam"]
    _check_poses(poses_cam, f"{where}: poses_cam")
    _check_widths(arrays["widths"], gripper, f"{where}: widths")
    dist = arrays["distance"]
    _check_finite(dist, f"{where}: distance")
    if (dist < 0).any():
        raise SceneFormatError(f"{where}: distance: negative values")
    if K:
        expected = se3.pose_inverse(np.asarray(T_world_from_cam, np.float64)) @ grasps.poses[gi]
        err = np.minimum(
            np.abs(poses_cam - expected).max(axis=(1, 2)), np.abs(poses_cam - expected @ _SWAP).max(axis=(1, 2))
        )
        bad = err > KEYPOINT_POSE_ATOL
        if bad.any():
            raise SceneFormatError(
                f"{where}: poses_cam: not T_cam_from_world @ grasps.poses[grasp_index] (nor its finger-swapped twin) "
                f"at {np.flatnonzero(bad)[:10].tolist()}; worst deviation {err.max():.3g}"
            )
        bad_w = np.abs(arrays["widths"] - grasps.widths[gi]) > KEYPOINT_WIDTH_ATOL
        if bad_w.any():
            raise SceneFormatError(
                f"{where}: widths: differ from grasps.widths[grasp_index] at {np.flatnonzero(bad_w)[:10].tolist()}"
            )
    return ViewKeypoints(**{k: arrays[k] for k in keys})


# =============================================================================================
# encoding / decoding of single files
# =============================================================================================
def _png_bytes(rgb: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb, mode="RGB").save(buf, format="PNG")
    return buf.getvalue()


def _decode_png(data: bytes, where: str) -> np.ndarray:
    from PIL import Image

    try:
        with Image.open(io.BytesIO(data)) as im:
            im.load()
            if im.mode != "RGB":
                raise SceneFormatError(f"{where}: expected an 8-bit RGB PNG, got mode {im.mode!r}")
            return np.asarray(im, dtype=np.uint8).copy()
    except SceneFormatError:
        raise
    except Exception as e:  # PIL raises OSError, SyntaxError, ValueError, ... on broken files
        raise SceneFormatError(f"{where}: unreadable PNG ({type(e).__name__}: {e})") from e


def _decode_npz(data: bytes, where: str) -> dict[str, np.ndarray]:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as e:
        raise SceneFormatError(f"{where}: unreadable .npz ({type(e).__name__}: {e})") from e


def _decode_ply(data: bytes, where: str) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(io.BytesIO(data), file_type="ply", process=False, force="mesh")
    except Exception as e:  # trimesh raises many kinds on broken files
        raise SceneFormatError(f"{where}: unreadable PLY ({type(e).__name__}: {e})") from e
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SceneFormatError(f"{where}: expected a triangle mesh with faces")
    return mesh


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


# =============================================================================================
# paths and listing
# =============================================================================================
def scene_dirname(scene_id: int) -> str:
    """Folder name of a scene: ``scene_{scene_id:06d}``."""
    if isinstance(scene_id, bool) or not isinstance(scene_id, (int, np.integer)) or scene_id < 0:
        raise SceneFormatError(f"scene_id: expected an int >= 0, got {scene_id!r}")
    return f"scene_{int(scene_id):06d}"


def scene_path(root: str | os.PathLike, scene_id: int) -> Path:
    """``root / scene_dirname(scene_id)``."""
    return Path(root) / scene_dirname(scene_id)


def _read_manifest_digest(scene_dir: Path) -> dict[str, Any] | None:
    """The parsed ``manifest.digest.json`` of a scene folder, or None when there is none."""
    dpath = scene_dir / MANIFEST_DIGEST_FILE
    try:
        doc = json.loads(dpath.read_bytes())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as e:
        raise SceneFormatError(f"{dpath}: unreadable ({type(e).__name__}: {e})") from e
    ok = (
        isinstance(doc, dict)
        and doc.get("format") == MANIFEST_DIGEST_FORMAT
        and doc.get("version") == 1
        and isinstance(doc.get("manifest_sha256"), str)
        and isinstance(doc.get("sizes"), dict)
        and all(isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool) for k, v in doc["sizes"].items())
    )
    if not ok:
        raise SceneFormatError(f"{dpath}: not a {MANIFEST_DIGEST_FORMAT} v1 document")
    return doc


def _read_manifest_verified(scene_dir: Path) -> tuple[SceneManifest, dict[str, Any] | None]:
    """The manifest, checked against ``manifest.digest.json`` when the scene has one; and that digest."""
    mpath = scene_dir / MANIFEST_FILE
    try:
        raw = mpath.read_bytes()
    except FileNotFoundError as e:
        raise SceneFormatError(f"{mpath}: missing (not a complete scene folder)") from e
    except OSError as e:
        raise SceneFormatError(f"{mpath}: unreadable ({type(e).__name__}: {e})") from e
    digest = _read_manifest_digest(scene_dir)
    if digest is not None:
        actual = _sha256(raw)
        if actual != digest["manifest_sha256"]:
            raise SceneFormatError(
                f"{mpath}: checksum mismatch (sha256 {actual[:16]}..., {MANIFEST_DIGEST_FILE} lists "
                f"{digest['manifest_sha256'][:16]}...); the manifest is corrupt or was modified"
            )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SceneFormatError(f"{mpath}: unreadable ({type(e).__name__}: {e})") from e
    manifest = _parse_manifest(text, str(mpath))
    m = _SCENE_DIR_RE.match(scene_dir.name)
    if m is not None and int(m.group(1)) != manifest.scene_id:
        raise SceneFormatError(
            f"{mpath}: scene_id: {manifest.scene_id} does not match the folder name {scene_dir.name!r}"
        )
    if digest is not None:
        unsized = sorted(set(manifest.files) - set(digest["sizes"]))
        if unsized:
            raise SceneFormatError(f"{scene_dir / MANIFEST_DIGEST_FILE}: sizes: lacks {unsized[:3]}")
    return manifest, digest


def _read_manifest(scene_dir: Path) -> SceneManifest:
    manifest, _ = _read_manifest_verified(scene_dir)
    return manifest


def _check_choice(value: str | None, choices: tuple[str, ...], name: str) -> None:
    if value is not None and value not in choices:
        raise ConfigError(f"{name}: expected one of {list(choices)} or None, got {value!r}")


def _scan(
    root: str | os.PathLike,
    *,
    object_split: str | None = None,
    style_split: str | None = None,
    layout: str | None = None,
    need_manifest: bool = False,
) -> list[tuple[Path, SceneManifest | None]]:
    _check_choice(object_split, OBJECT_SPLITS, "object_split")
    _check_choice(style_split, STYLE_SPLITS, "style_split")
    _check_choice(layout, LAYOUTS, "layout")
    root = Path(root)
    if not root.is_dir():
        raise SceneFormatError(f"{root}: not a directory (dataset root)")
    found = []
    for entry in root.iterdir():
        m = _SCENE_DIR_RE.match(entry.name)
        if m is not None and entry.is_dir():
            found.append((int(m.group(1)), entry))
    found.sort()
    filtering = object_split is not None or style_split is not None or layout is not None
    out: list[tuple[Path, SceneManifest | None]] = []
    for _, path in found:
        if not (filtering or need_manifest):
            out.append((path, None))
            continue
        man = _read_manifest(path)
        if object_split is not None and man.object_split != object_split:
            continue
        if style_split is not None and man.style.split != style_split:
            continue
        if layout is not None and man.layout != layout:
            continue
        out.append((path, man))
    return out


def list_scenes(
    root: str | os.PathLike,
    *,
    object_split: str | None = None,
    style_split: str | None = None,
    layout: str | None = None,
) -> list[Path]:
    """Scene folders under ``root``, sorted by scene id, optionally filtered.

    Only folders named ``scene_<digits>`` count; temporaries (``.scene_*.tmp-*``) and other
    entries are ignored. Filtering reads each manifest.

    Args:
        root: dataset root.
        object_split: ``"familiar"``/``"unfamiliar"`` or None (any).
        style_split: ``"seen"``/``"unseen"`` or None.
        layout: ``"single"``/``"clutter"`` or None.

    Raises:
        ConfigError: a filter value that is not one of the allowed ones.
        SceneFormatError: ``root`` is not a directory, or (when filtering) a manifest is missing or invalid.
    """
    return [p for p, _ in _scan(root, object_split=object_split, style_split=style_split, layout=layout)]


def scene_is_complete(root: str | os.PathLike, scene_id: int) -> bool:
    """True if the scene folder exists, its manifest is valid and every listed file exists
    (a cheap check: no checksums; use :meth:`Scene.verify_files` for those)."""
    path = scene_path(root, scene_id)
    if not path.is_dir():
        return False
    try:
        manifest = _read_manifest(path)
    except SceneFormatError:
        return False
    return all((path / rel).is_file() for rel in manifest.files)


def check_scene(path: str | os.PathLike, *, verify: bool = False) -> str | None:
    """Why a finished scene folder cannot be trusted, or None when it can.

    The cheap check (``verify=False``): the folder exists, has a ``manifest.digest.json`` that the
    manifest's bytes match, a valid manifest, and every listed file exists with the size the digest
    records. ``verify=True`` also compares every file's sha256 with the manifest's.

    Returns:
        None, or a one-line reason (``"missing"``, ``"no manifest.digest.json (...)"``, the
        :class:`SceneFormatError` message, ``"<file>: size ..."``).
    """
    path = Path(path)
    if not path.is_dir():
        return "missing"
    try:
        manifest, digest = _read_manifest_verified(path)
    except SceneFormatError as e:
        return str(e)
    if digest is None:
        return f"no {MANIFEST_DIGEST_FILE} (written by an older graspkit): the manifest cannot be verified"
    for rel in [MANIFEST_FILE, *manifest.files]:
        try:
            size = (path / rel).stat().st_size
        except OSError:
            return f"{path / rel}: missing (listed in {MANIFEST_FILE})"
        if size != digest["sizes"].get(rel):
            return f"{path / rel}: size {size} bytes, {MANIFEST_DIGEST_FILE} lists {digest['sizes'].get(rel)}"
    if verify:
        try:
            Scene(path, manifest, verify=True, manifest_verified=True).verify_files()
        except SceneFormatError as e:
            return str(e)
    return None


def _digest_document(scene_dir: Path, files: Sequence[str]) -> dict[str, Any]:
    raw = (scene_dir / MANIFEST_FILE).read_bytes()
    sizes = {rel: (scene_dir / rel).stat().st_size for rel in [MANIFEST_FILE, *files]}
    return {"format": MANIFEST_DIGEST_FORMAT, "version": 1, "manifest_sha256": _sha256(raw), "sizes": sizes}


def stamp_scene_digest(path: str | os.PathLike) -> Path:
    """Add ``manifest.digest.json`` to a scene folder written without one, after checking every
    file's sha256 against its manifest (only the manifest itself is taken on trust).

    Returns:
        The digest file's path.

    Raises:
        SceneFormatError: not a valid scene, a file that does not match its manifest, or a scene
            that has a digest already whose manifest does not match it.
    """
    path = Path(path)
    scene = load_scene(path, verify=True)
    scene.verify_files()
    return atomic_write_json(path / MANIFEST_DIGEST_FILE, _digest_document(path, list(scene.manifest.files)))


def clean_stale_temporaries(root: str | os.PathLike, *, older_than_s: float = 0.0) -> list[Path]:
    """Remove the temporary folders (``.scene_*.tmp-<pid>-<hex>``, ``.scene_*.old-<pid>-<hex>``)
    that crashed writers left in ``root``.

    Safe while other writers run: a temporary is removed only when its scene's lock
    (:mod:`graspkit.data.scene_lock`) is free, i.e. no live process is writing that scene.
    ``older_than_s`` additionally keeps temporaries modified less than that many seconds ago.

    Returns:
        The removed paths, sorted.
    """
    from graspkit.data.scene_lock import held_here, scene_lock

    root = Path(root)
    if not root.is_dir():
        return []
    now = time.time()
    removed = []
    for entry in sorted(root.iterdir()):
        m = _TEMP_DIR_RE.match(entry.name)
        if m is None or held_here(root, m.group(1)):  # held here: this process is writing it
            continue
        with scene_lock(root, m.group(1), blocking=False) as free:
            if not free or not entry.is_dir():
                continue  # a live writer owns it (or it was renamed meanwhile)
            if older_than_s > 0 and now - entry.stat().st_mtime < older_than_s:
                continue
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


def _clean_own_temporaries(root: Path, name: str) -> None:
    """Remove scene ``name``'s temporaries; the caller holds its lock, so no live writer owns them."""
    prefix = f".{name}."
    for entry in root.iterdir():
        if entry.name.startswith(prefix) and _TEMP_DIR_RE.match(entry.name):
            shutil.rmtree(entry, ignore_errors=True)


# =============================================================================================
# writer
# =============================================================================================
def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _discard_temporary(tmp: Path) -> None:
    shutil.rmtree(tmp, ignore_errors=True)


def _manifest_dict(scene_id: int, scene: SceneData, files: Mapping[str, str]) -> dict[str, Any]:
    from graspkit import __version__

    return {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "scene_id": int(scene_id),
        "seed": int(scene.seed),
        "object_split": scene.object_split,
        "style": scene.style.model_dump(),
        "layout": scene.layout,
        "intrinsics": scene.intrinsics.model_dump(),
        "gripper": scene.gripper.model_dump(),
        "platform_normal": [float(x) for x in np.asarray(scene.platform_normal, dtype=np.float64)],
        "objects": [
            {
                "name": o.model.name,
                "family": o.model.family,
                "material": o.model.material,
                "split": o.model.split,
                "mesh": _mesh_file(k),
                "T_world_from_obj": np.asarray(o.T_world_from_obj, dtype=np.float64).tolist(),
                "color": [float(c) for c in o.model.color],
                "params": dict(o.model.params),
            }
            for k, o in enumerate(scene.objects)
        ],
        "views": [
            {
                "index": i,
                "T_world_from_cam": np.asarray(v.T_world_from_cam, dtype=np.float64).tolist(),
                **_view_files(i),
            }
            for i, v in enumerate(scene.views)
        ],
        "render": dict(scene.render),
        "generator": {"graspkit_version": __version__, "config": dict(scene.generator_config)},
        "files": dict(files),
        # optional keys only when set, so generated scenes' manifests stay as they were
        **({"source": scene.source.model_dump(mode="json")} if scene.source is not None else {}),
        **({"base_frame": scene.base_frame.model_dump(mode="json")} if scene.base_frame is not None else {}),
    }


def _build_manifest(d: dict[str, Any], where: str) -> SceneManifest:
    try:
        # through JSON: what is validated is exactly what will be read back (strict, no NaN)
        return SceneManifest.model_validate_json(json.dumps(d), strict=True)
    except (TypeError, ValueError) as e:
        if isinstance(e, ValidationError):
            raise SceneFormatError(f"{where}: manifest: {_format_validation_error(e)}") from e
        raise SceneFormatError(f"{where}: manifest is not JSON-serialisable ({e})") from e


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directory entries atomically (Linux ``renameat2(RENAME_EXCHANGE)``); False where
    the call does not exist."""
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    rc = renameat2(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE)
    if rc != 0:
        err = ctypes.get_errno()
        if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):  # old kernel or a file system without it
            return False
        raise OSError(err, os.strerror(err), str(b))
    return True


def _swap_into_place(tmp: Path, target: Path) -> None:
    """Replace the folder ``target`` by ``tmp``: exchange them, then delete the old one."""
    if _exchange(tmp, target):
        _fsync_dir(target.parent)
        _discard_temporary(tmp)  # now holds the old scene
        return
    old = target.parent / f".{target.name}.old-{os.getpid()}-{secrets.token_hex(4)}"
    os.rename(target, old)
    os.rename(tmp, target)
    _fsync_dir(target.parent)
    _discard_temporary(old)


def write_scene(
    root: str | os.PathLike, scene_id: int, scene: SceneData, *, exist_ok: bool = False, replace: bool = False
) -> Path:
    """Write one scene atomically (see the module docstring) and return its folder.

    Everything is validated before the first byte is written, with the same checks the reader
    applies. Files go into a hidden temporary sibling ``.scene_XXXXXX.tmp-<pid>-<hex>``;
    ``manifest.json`` (with the sha256 of every other file) is written last; files and folders
    are fsynced and the temporary is renamed to ``scene_XXXXXX``. A Python exception removes the
    temporary; a hard crash leaves it for :func:`clean_stale_temporaries`.

    Args:
        root: dataset root (created if missing).
        scene_id: int >= 0; the folder is ``scene_{scene_id:06d}``.
        scene: the scene's content.
        exist_ok: if the scene folder exists already: ``False`` raises :class:`SceneExistsError`;
            ``True`` keeps the existing folder untouched (not compared) and returns its path. A
            concurrent writer of the same id waits for the scene's lock and then sees the folder.
        replace: write the scene aside and exchange it with an existing folder (the repair of a
            damaged scene); readers see the old or the new folder, never a mix.

    Returns:
        The scene folder.

    Raises:
        SceneFormatError: invalid content (shapes, dtypes, ranges, inconsistent arrays, manifest fields).
        SceneExistsError: the scene exists and ``exist_ok`` is False.
    """
    from graspkit.data.scene_lock import scene_lock

    root = Path(root)
    name = scene_dirname(scene_id)
    target = root / name
    where = f"write_scene({name})"
    if not isinstance(scene, SceneData):
        raise SceneFormatError(f"{where}: scene: expected a SceneData, got {type(scene).__name__}")
    if target.exists() and not replace:
        if exist_ok:
            return target
        raise SceneExistsError(f"{target}: scene exists already (pass exist_ok=True to skip it)")

    # ---- validate everything first
    if not isinstance(scene.style, StyleInfo):
        raise SceneFormatError(f"{where}: style: expected a StyleInfo, got {type(scene.style).__name__}")
    for k, o in enumerate(scene.objects):
        if not isinstance(o, PlacedObject):
            raise SceneFormatError(f"{where}: objects[{k}]: expected a PlacedObject, got {type(o).__name__}")
    placeholder = {p: "0" * 64 for p in _referenced(scene)}
    manifest = _build_manifest(_manifest_dict(scene_id, scene, placeholder), where)
    H, W = scene.intrinsics.height, scene.intrinsics.width
    n_obj = len(scene.objects)
    grasps = _validate_grasps(
        SceneGrasps.from_arrays(**scene.grasps.arrays()).arrays(), n_obj, scene.gripper, f"{where}: grasps"
    )
    views = []
    for i, v in enumerate(scene.views):
        vw = f"{where}: views[{i}]"
        _validate_rgb(np.asarray(v.rgb), H, W, f"{vw}.rgb")
        geometry = v.geometry_arrays(vw)
        _validate_geometry(geometry, H, W, n_obj, f"{vw}.geometry")
        T = np.asarray(manifest.views[i].T_world_from_cam, dtype=np.float64)
        kp_arrays = ViewKeypoints.from_arrays(**v.keypoints.arrays()).arrays()
        kp = _validate_keypoints(kp_arrays, scene.intrinsics, grasps, T, scene.gripper, f"{vw}.keypoints")
        views.append((np.ascontiguousarray(v.rgb), geometry, kp))

    # ---- write into a temporary sibling, holding the scene's lock while the temporary exists
    root.mkdir(parents=True, exist_ok=True)
    with scene_lock(root, name):
        return _write_locked(root, name, scene_id, scene, manifest, grasps, views, exist_ok=exist_ok, replace=replace)


def _write_locked(
    root: Path,
    name: str,
    scene_id: int,
    scene: SceneData,
    manifest: SceneManifest,
    grasps: SceneGrasps,
    views: list,
    *,
    exist_ok: bool,
    replace: bool,
) -> Path:
    target = root / name
    where = f"write_scene({name})"
    if target.exists() and not replace:  # written by another process while we waited for the lock
        if exist_ok:
            return target
        raise SceneExistsError(f"{target}: scene was written by another process meanwhile")
    _clean_own_temporaries(root, name)  # a dead writer's: we hold the lock
    tmp = root / f".{name}.tmp-{os.getpid()}-{secrets.token_hex(4)}"
    os.mkdir(tmp)
    try:
        (tmp / "objects").mkdir()
        for rec, obj in zip(manifest.objects, scene.objects):
            atomic_write_bytes(tmp / rec.mesh, obj.model.mesh.export(file_type="ply"))
        atomic_save_npz(tmp / GRASPS_FILE, **grasps.arrays())
        for rec, (rgb, geometry, kp) in zip(manifest.views, views):
            (tmp / rec.rgb).parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(tmp / rec.rgb, _png_bytes(rgb))
            atomic_save_npz(tmp / rec.geometry, **geometry)
            atomic_save_npz(tmp / rec.keypoints, **kp.arrays())
        files = {}
        dirs = [tmp]
        for path in sorted(tmp.rglob("*")):
            if path.is_dir():
                dirs.append(path)
            else:
                files[path.relative_to(tmp).as_posix()] = _sha256(path.read_bytes())
        manifest = _build_manifest(_manifest_dict(scene_id, scene, files), where)
        unset = {k for k in ("source", "base_frame") if getattr(manifest, k) is None}  # optional keys: omitted
        atomic_write_json(tmp / MANIFEST_FILE, manifest.model_dump(mode="json", exclude=unset))
        atomic_write_json(tmp / MANIFEST_DIGEST_FILE, _digest_document(tmp, list(files)))
        for d in dirs:
            _fsync_dir(d)
        if replace and target.exists():
            _swap_into_place(tmp, target)
            return target
        try:
            os.rename(tmp, target)
        except OSError as e:
            if e.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                raise
            _discard_temporary(tmp)
            if exist_ok:
                return target
            raise SceneExistsError(f"{target}: scene was written by another process meanwhile") from e
        _fsync_dir(root)
    except BaseException:
        _discard_temporary(tmp)
        raise
    return target


def _mesh_file(k: int) -> str:
    return f"objects/obj_{k:02d}.ply"


def _view_files(i: int) -> dict[str, str]:
    return {
        "rgb": f"view_{i:03d}/rgb.png",
        "geometry": f"view_{i:03d}/geometry.npz",
        "keypoints": f"view_{i:03d}/keypoints.npz",
    }


def _referenced(scene: SceneData) -> list[str]:
    out = [_mesh_file(k) for k in range(len(scene.objects))] + [GRASPS_FILE]
    for i in range(len(scene.views)):
        out += list(_view_files(i).values())
    return out


# =============================================================================================
# reader
# =============================================================================================
class Scene:
    """A scene folder opened by :func:`load_scene`: the manifest now, everything else on demand.

    Attributes:
        path: the scene folder.
        manifest: the validated :class:`SceneManifest`.
        verify: whether file checksums are checked as files are read.
        manifest_verified: whether the manifest was checked against ``manifest.digest.json``
            (False for a legacy scene without one).
    """

    def __init__(self, path: Path, manifest: SceneManifest, *, verify: bool, manifest_verified: bool = False) -> None:
        self.path = path
        self.manifest = manifest
        self.verify = verify
        self.manifest_verified = manifest_verified
        self._grasps: SceneGrasps | None = None

    def __repr__(self) -> str:
        m = self.manifest
        return f"Scene({self.path.name}, {len(m.objects)} objects, {len(m.views)} views, {m.layout}, {m.object_split})"

    @property
    def scene_id(self) -> int:
        return self.manifest.scene_id

    @property
    def num_views(self) -> int:
        return len(self.manifest.views)

    def _read(self, rel: str, *, verify: bool | None = None) -> bytes:
        path = self.path / rel
        try:
            data = path.read_bytes()
        except FileNotFoundError as e:
            raise SceneFormatError(f"{path}: missing (listed in {MANIFEST_FILE})") from e
        except OSError as e:
            raise SceneFormatError(f"{path}: unreadable ({type(e).__name__}: {e})") from e
        if self.verify if verify is None else verify:
            actual, expected = _sha256(data), self.manifest.files[rel]
            if actual != expected:
                raise SceneFormatError(
                    f"{path}: checksum mismatch (sha256 {actual[:16]}..., {MANIFEST_FILE} lists {expected[:16]}...); "
                    "the file is corrupt or was modified"
                )
        return data

    def verify_files(self) -> None:
        """Check the sha256 of every listed file now (regardless of ``verify``).

        Raises:
            SceneFormatError: naming the first missing or mismatching file.
        """
        for rel in self.manifest.files:
            self._read(rel, verify=True)

    @cached_property
    def objects(self) -> tuple[PlacedObject, ...]:
        """The placed objects, meshes loaded from their PLY files (object frame)."""
        out = []
        for rec in self.manifest.objects:
            where = str(self.path / rec.mesh)
            mesh = _decode_ply(self._read(rec.mesh), where)
            try:
                model = ObjectModel(
                    name=rec.name,
                    family=rec.family,
                    material=rec.material,
                    split=rec.split,
                    mesh=mesh,
                    params=dict(rec.params),
                    color=rec.color,
                )
            except GraspkitError as e:
                raise SceneFormatError(f"{where}: {e}") from e
            out.append(PlacedObject(model=model, T_world_from_obj=np.asarray(rec.T_world_from_obj, dtype=np.float64)))
        return tuple(out)

    def grasp_labels(self) -> SceneGrasps:
        """The scene grasp labels (``grasps.npz``), validated; cached."""
        if self._grasps is None:
            where = str(self.path / GRASPS_FILE)
            arrays = _decode_npz(self._read(GRASPS_FILE), where)
            self._grasps = _validate_grasps(
                arrays, len(self.manifest.objects), self.manifest.gripper, where, self.manifest.format_version
            )
        return self._grasps

    def grasps(self) -> GraspSet:
        """All scene grasps as a float64 GraspSet in frame ``"base"`` with contacts and the scene's gripper
        (``grasp_labels()`` has their object index and collision flags)."""
        return self.grasp_labels().grasp_set(self.manifest.gripper)

    def view(self, index: int) -> View:
        """Load view ``index`` (validated against the manifest and the scene grasps).

        Raises:
            ViewIndexError: no such view (also an IndexError).
            InputTypeError: ``index`` is not an int.
            SceneFormatError: a missing, corrupt or inconsistent file.
        """
        m = self.manifest
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
            raise InputTypeError(f"view: expected an int view index, got {type(index).__name__} {index!r}")
        if not 0 <= index < len(m.views):
            raise ViewIndexError(
                f"{self.path.name}: view {index} out of range "
                f"(the scene has {len(m.views)} views: 0..{len(m.views) - 1})"
            )
        rec = m.views[index]
        H, W = m.intrinsics.height, m.intrinsics.width
        where = str(self.path / rec.rgb)
        rgb = _decode_png(self._read(rec.rgb), where)
        _validate_rgb(rgb, H, W, where)
        where = str(self.path / rec.geometry)
        geometry = _decode_npz(self._read(rec.geometry), where)
        _validate_geometry(geometry, H, W, len(m.objects), where)
        grasps = self.grasp_labels()
        T = np.asarray(rec.T_world_from_cam, dtype=np.float64)
        where = str(self.path / rec.keypoints)
        kp = _validate_keypoints(
            _decode_npz(self._read(rec.keypoints), where), m.intrinsics, grasps, T, m.gripper, where
        )
        object_index = grasps.object_index[kp.grasp_index].astype(np.int64)
        material_of_object = np.array([MATERIAL_CLASSES.index(o.material) for o in m.objects], dtype=np.int64)
        return View(
            index=index,
            intrinsics=m.intrinsics,
            T_base_from_cam=T,
            rgb=rgb,
            depth=geometry["depth"],
            normals=geometry["normals"],
            sensor_depth=geometry["sensor_depth"],
            instance=geometry["instance"],
            keypoints=kp,
            object_index=object_index,
            material_index=material_of_object[object_index],
            gripper=m.gripper,
            platform_normal=np.asarray(m.platform_normal, dtype=np.float64),
        )


def load_scene(path: str | os.PathLike, *, verify: bool = True) -> Scene:
    """Open a scene folder: parse and validate ``manifest.json`` and check that every listed file exists.

    Images, arrays and meshes are read when asked for (:meth:`Scene.view`, :meth:`Scene.grasps`,
    :attr:`Scene.objects`); with ``verify=True`` each file's sha256 is compared with the manifest
    as it is read.

    The manifest's bytes are checked against ``manifest.digest.json`` when the scene has one
    (always; it is cheap); :attr:`Scene.manifest_verified` says whether it had one.

    Raises:
        SceneFormatError: missing folder, manifest or listed file; invalid JSON; unknown format or
            version; manifest validation errors (listing the key paths); folder name and scene id
            differ; the manifest does not match its digest.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InputTypeError(f"path: expected a scene folder path, got {type(path).__name__}")
    path = Path(path)
    if not path.is_dir():
        raise SceneFormatError(f"{path}: no such scene folder")
    manifest, digest = _read_manifest_verified(path)
    missing = [rel for rel in manifest.files if not (path / rel).is_file()]
    if missing:
        raise SceneFormatError(
            f"{path / missing[0]}: missing (listed in {MANIFEST_FILE}; {len(missing)} missing in all)"
        )
    return Scene(path, manifest, verify=verify, manifest_verified=digest is not None)
