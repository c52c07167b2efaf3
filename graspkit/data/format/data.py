"""The in-memory data of a scene (numpy): what :func:`~graspkit.data.format.write_scene` takes
(:class:`SceneData`, :class:`ViewData`, :class:`PlacedObject`, :class:`SceneGrasps`,
:class:`ViewKeypoints`) and what a loaded scene's views are (:class:`View`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from graspkit.core.camera import CameraIntrinsics
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.representation import CodecContext
from graspkit.data.format.arrays import _as_bool, _as_float, _as_int
from graspkit.data.format.errors import SceneFormatError
from graspkit.data.format.manifest import BaseFrameInfo, SourceInfo, StyleInfo
from graspkit.data.format.spec import NOT_EXECUTED, Layout
from graspkit.data.objects import ObjectModel, Split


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
        object_split: ``"familiar"``, ``"unfamiliar"`` or ``"procedural"`` (the generator's
            ``object_split``; each object records its own split, so a familiar scene may hold
            procedural objects, ``procedural_fraction``).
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
