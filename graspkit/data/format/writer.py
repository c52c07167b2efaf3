"""The atomic scene writer (:func:`write_scene`): validate, write into a hidden temporary under the
scene's lock, hash, write the manifest and its digest last, fsync, rename (or exchange, to
repair) into place.
"""

from __future__ import annotations

import errno
import os
import secrets
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from graspkit.data.format.data import PlacedObject, SceneData, SceneGrasps, ViewKeypoints
from graspkit.data.format.encoding import _png_bytes, _sha256
from graspkit.data.format.errors import SceneExistsError, SceneFormatError
from graspkit.data.format.manifest import SceneManifest, StyleInfo, _build_manifest, _digest_document
from graspkit.data.format.paths import _clean_own_temporaries, scene_dirname
from graspkit.data.format.spec import FORMAT_NAME, FORMAT_VERSION, GRASPS_FILE, MANIFEST_DIGEST_FILE, MANIFEST_FILE
from graspkit.data.format.validation import _validate_geometry, _validate_grasps, _validate_keypoints, _validate_rgb
from graspkit.io import atomic_save_npz, atomic_write_bytes, atomic_write_json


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
