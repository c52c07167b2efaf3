"""The per-file validators shared by the writer and the reader: each file's arrays (exact keys,
shapes, dtypes, ranges) and the cross-file invariants (image size, instance ids, grasp and
object indices, keypoint poses against the scene grasps).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import format_indices
from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.format.arrays import _check_array, _check_finite, _check_poses, _check_widths, _exact_keys
from graspkit.data.format.data import SceneGrasps, ViewKeypoints
from graspkit.data.format.errors import SceneFormatError
from graspkit.data.format.spec import (
    FORMAT_VERSION,
    KEYPOINT_POSE_ATOL,
    KEYPOINT_WIDTH_ATOL,
    NORMAL_UNIT_TOL,
    NOT_EXECUTED,
    TRIAL_OUTCOMES,
)
from graspkit.render.scene import NO_INSTANCE

_SWAP = np.diag([-1.0, -1.0, 1.0, 1.0])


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
