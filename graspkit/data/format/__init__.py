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
    object_split        "familiar" | "unfamiliar" | "procedural" (the generator's object_split)
    style               {name: str, split: "seen" | "unseen"}
    layout              "single" (exactly one object) | "clutter"
    intrinsics          {fx, fy, cx, cy, width, height}  (CameraIntrinsics)
    gripper             ParallelJawGripper fields (model dump)
    platform_normal     [3] unit vector, world frame
    objects             [{name, family, material: "normal"|"reflective"|"transparent",
                          split: "familiar"|"unfamiliar"|"procedural", mesh: relative path,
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

Modules (one concern each; import from here, the package, as every caller does):

* :mod:`~graspkit.data.format.spec`: the fixed names (format name, versions, file names, splits,
  trial-outcome codes, tolerances); :mod:`~graspkit.data.format.errors`: the errors;
* :mod:`~graspkit.data.format.manifest`: ``manifest.json`` (pydantic models) and its digest;
* :mod:`~graspkit.data.format.data`: the in-memory data (numpy) a writer takes and a reader gives;
* :mod:`~graspkit.data.format.arrays`, :mod:`~graspkit.data.format.validation`: array checks and the
  per-file validators (the invariants above), shared by writer and reader;
* :mod:`~graspkit.data.format.encoding`: reading a file, PNG / npz / PLY bytes, sha256;
* :mod:`~graspkit.data.format.paths`: scene folders, listing, completeness, stale temporaries;
* :mod:`~graspkit.data.format.writer`: :func:`write_scene`;
* :mod:`~graspkit.data.format.reader`: :func:`load_scene`, :class:`Scene`, :func:`check_scene`,
  :func:`stamp_scene_digest`.
"""

from graspkit.data.format.data import PlacedObject, SceneData, SceneGrasps, View, ViewData, ViewKeypoints
from graspkit.data.format.errors import SceneExistsError, SceneFormatError, ViewIndexError
from graspkit.data.format.manifest import (
    BaseFrameInfo,
    GeneratorInfo,
    Matrix4,
    ObjectRecord,
    RelPath,
    SceneManifest,
    Sha256,
    SourceInfo,
    StyleInfo,
    ViewRecord,
)
from graspkit.data.format.paths import (
    clean_stale_temporaries,
    list_scenes,
    scene_dirname,
    scene_is_complete,
    scene_path,
)
from graspkit.data.format.reader import Scene, check_scene, load_scene, stamp_scene_digest
from graspkit.data.format.spec import (
    FORMAT_NAME,
    FORMAT_VERSION,
    GRASPS_FILE,
    KEYPOINT_POSE_ATOL,
    KEYPOINT_WIDTH_ATOL,
    LAYOUTS,
    MANIFEST_DIGEST_FILE,
    MANIFEST_DIGEST_FORMAT,
    MANIFEST_FILE,
    NORMAL_UNIT_TOL,
    NOT_EXECUTED,
    OBJECT_SPLITS,
    STYLE_SPLITS,
    SUPPORTED_VERSIONS,
    TRIAL_OUTCOMES,
    Layout,
    StyleSplit,
)
from graspkit.data.format.writer import write_scene
from graspkit.data.objects import MATERIAL_CLASSES
from graspkit.render.scene import NO_INSTANCE, TABLE_INSTANCE

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "GRASPS_FILE",
    "KEYPOINT_POSE_ATOL",
    "KEYPOINT_WIDTH_ATOL",
    "LAYOUTS",
    "MANIFEST_DIGEST_FILE",
    "MANIFEST_DIGEST_FORMAT",
    "MANIFEST_FILE",
    "MATERIAL_CLASSES",
    "NORMAL_UNIT_TOL",
    "NOT_EXECUTED",
    "NO_INSTANCE",
    "OBJECT_SPLITS",
    "STYLE_SPLITS",
    "SUPPORTED_VERSIONS",
    "TABLE_INSTANCE",
    "TRIAL_OUTCOMES",
    "BaseFrameInfo",
    "GeneratorInfo",
    "Layout",
    "Matrix4",
    "ObjectRecord",
    "PlacedObject",
    "RelPath",
    "Scene",
    "SceneData",
    "SceneExistsError",
    "SceneFormatError",
    "SceneGrasps",
    "SceneManifest",
    "Sha256",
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
