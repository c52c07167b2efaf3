"""The validating, lazy scene reader (:func:`load_scene`, :class:`Scene`) and the integrity checks of
a finished scene (:func:`check_scene`, :func:`stamp_scene_digest`).
"""

from __future__ import annotations

import os
from functools import cached_property
from pathlib import Path

import numpy as np

from graspkit.core.errors import GraspkitError, InputTypeError
from graspkit.core.grasps import GraspSet
from graspkit.data.format.data import PlacedObject, SceneGrasps, View
from graspkit.data.format.encoding import _decode_npz, _decode_ply, _decode_png, _read_bytes, _sha256
from graspkit.data.format.errors import SceneFormatError, ViewIndexError
from graspkit.data.format.manifest import SceneManifest, _digest_document, _read_manifest_verified
from graspkit.data.format.spec import GRASPS_FILE, MANIFEST_DIGEST_FILE, MANIFEST_FILE
from graspkit.data.format.validation import _validate_geometry, _validate_grasps, _validate_keypoints, _validate_rgb
from graspkit.data.objects import MATERIAL_CLASSES, ObjectModel
from graspkit.io import atomic_write_json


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
        data = _read_bytes(path, f"listed in {MANIFEST_FILE}")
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
