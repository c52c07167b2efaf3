"""``graspkit import-bop``: every image of a BOP split becomes a one-view graspkit scene.

Per image (``import_image``; a deterministic function of ``(config, scene_id, im_id)``):

1. the annotated objects' meshes (``models/obj_XXXXXX.ply``, ``* model_scale`` to metres) are moved
   into graspkit's object frame (bounding-box centre ``x = y = 0``, ``min z = 0``: a pure translation
   ``o``), so ``T_cam_from_obj = T_cam_from_model @ translate(o)``;
2. RGB and capture depth are read (``depth_scale`` per image); a camera with ``fx != fy`` (within
   ``max_focal_anisotropy``) is resampled to square pixels by rows (``fy := fx``; bilinear RGB,
   nearest depth), since the renderer's pinhole has one focal length;
3. the support plane (:mod:`graspkit.bop.plane`): ``ransac`` on the capture depth off the objects
   (object pixels from a geometry pass of the posed meshes alone), ``objects`` (the plane under
   the meshes), ``dataset_world`` (the dataset's ``cam_R_w2c``/``cam_t_w2c`` world, whose ``z = 0``
   must be the table) or ``auto`` (``ransac``, falling back to ``objects`` when it fails or puts
   objects under the table); ``T_base_from_cam`` has ``z`` along the plane normal; the table is a box
   below ``z = 0`` covering the objects and the plane inliers plus ``table_margin``;
4. grasp labels by the generator's labeller (:func:`graspkit.data.generate.scene_grasps`: antipodal
   sampling per mesh, placed by the poses, collision-checked against the table and the other
   objects) with the random stream ``default_rng([seed, scene_id, im_id])`` (RANSAC draws from its
   own stream, so the labels do not depend on the plane method);
5. ground-truth depth, normals and instances by the renderer's geometry pass
   (:func:`graspkit.render.render_geometry`); the capture depth is stored as ``sensor_depth``;
6. the visible keypoints (:func:`graspkit.data.labels.visible_keypoints`), as for generated scenes;
7. written atomically (:func:`graspkit.data.format.write_scene`) as scene
   ``scene_id * 1_000_000 + im_id`` with ``source`` (dataset, split, ids) and ``base_frame``
   (method and statistics) in the manifest.

Before anything is written every image of the split is checked (:func:`graspkit.bop.reader.read_bop_split`):
broken input stops the run with a :class:`~graspkit.bop.reader.BopFormatError` naming the file and key.
"""

from __future__ import annotations

import functools
import os
import time
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, NonNegativeInt, PositiveInt, model_validator

from graspkit.bop.plane import Plane, PlaneEstimateError, base_from_plane, plane_from_objects, ransac_plane
from graspkit.bop.reader import (
    BopFormatError,
    BopImage,
    BopMissingModelError,
    load_bop_mesh,
    read_bop_split,
    read_depth_m,
    read_rgb,
)
from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.format import (
    BaseFrameInfo,
    PlacedObject,
    SceneData,
    SceneGrasps,
    SourceInfo,
    StyleInfo,
    ViewData,
    ViewKeypoints,
    clean_stale_temporaries,
    scene_is_complete,
    write_scene,
)
from graspkit.data.generate import GraspLabelConfig
from graspkit.data.objects import MaterialClass, ObjectModel

__all__ = [
    "IMAGE_ID_STRIDE",
    "ImportBopConfig",
    "PlaneConfig",
    "graspkit_scene_id",
    "import_bop",
    "import_image",
    "square_pixels",
    "table_box",
    "view_keypoints",
]

IMAGE_ID_STRIDE = 1_000_000
"""graspkit scene id of BOP image ``(scene, im)``: ``scene * IMAGE_ID_STRIDE + im``."""

_FAR = 1.0e4  # m: where the objects-only geometry pass puts its (unseen) table


class PlaneConfig(BaseModel):
    """How the support plane is found (module docstring, step 3); lengths in metres."""

    model_config = ConfigDict(extra="forbid")
    method: Literal["auto", "ransac", "objects", "dataset_world"] = "auto"
    iterations: PositiveInt = 200
    threshold: float = Field(0.005, gt=0.0)
    min_inlier_fraction: float = Field(0.3, gt=0.0, le=1.0)
    max_points: PositiveInt = 20000
    max_object_gap: float = Field(0.02, ge=0.0, description="objects may float this high / sink this low, m")
    table_margin: float = Field(0.1, ge=0.0)
    table_thickness: float = Field(0.04, gt=0.0)


class ImportBopConfig(BaseModel):
    """``graspkit import-bop <root> --split <name> output_dir=...`` (``conf/import_bop.yaml``)."""

    model_config = ConfigDict(extra="forbid")
    root: str
    split: str = Field(min_length=1)
    output_dir: str
    scenes: list[NonNegativeInt] | None = None
    model_scale: float = Field(0.001, gt=0.0, description="model units to metres (BOP: mm -> 0.001)")
    materials: dict[int, MaterialClass] = Field(default_factory=dict, description="obj_id -> material class")
    object_split: Literal["familiar", "unfamiliar"] = "familiar"
    style_split: Literal["seen", "unseen"] = "seen"
    on_missing_model: Literal["error", "skip"] = "error"
    max_focal_anisotropy: float = Field(0.01, ge=0.0, description="largest |fx - fy| / fx resampled")
    plane: PlaneConfig = Field(default_factory=PlaneConfig)
    grasps: GraspLabelConfig = Field(default_factory=GraspLabelConfig)
    variant: str = "scalar_rgb"
    seed: int = 0
    shard_index: NonNegativeInt = 0
    num_shards: PositiveInt = 1
    workers: PositiveInt = 1
    progress: bool = True

    @model_validator(mode="after")
    def _check(self) -> ImportBopConfig:
        if self.shard_index >= self.num_shards:
            raise ValueError(f"shard_index {self.shard_index} must be < num_shards {self.num_shards}")
        return self

    @property
    def dataset(self) -> str:
        return Path(self.root).resolve().name


def graspkit_scene_id(scene_id: int, im_id: int) -> int:
    """``scene_id * IMAGE_ID_STRIDE + im_id`` (``im_id < IMAGE_ID_STRIDE``)."""
    if not 0 <= im_id < IMAGE_ID_STRIDE:
        raise BopFormatError(f"image id {im_id}: must lie in [0, {IMAGE_ID_STRIDE})")
    return int(scene_id) * IMAGE_ID_STRIDE + int(im_id)


# ----------------------------------------------------------------------------------------- pieces
@functools.lru_cache(maxsize=64)
def _object_model(root: str, obj_id: int, scale: float, material: str, split: str) -> tuple[ObjectModel, tuple]:
    mesh = load_bop_mesh(root, obj_id, scale)
    lo, hi = mesh.bounds
    size = float(np.linalg.norm(hi - lo))
    if not 0.005 <= size <= 5.0:
        raise BopFormatError(
            f"{Path(root) / 'models' / f'obj_{obj_id:06d}.ply'}: bounding-box diagonal {size:.4g} m after "
            f"model_scale {scale:g}; wrong units? (BOP models are in mm: model_scale=0.001)"
        )
    offset = np.array([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, lo[2]])
    mesh.apply_translation(-offset)
    model = ObjectModel(
        name=f"obj_{obj_id:06d}", family="bop", material=material, split=split, mesh=mesh,  # type: ignore[arg-type]
        params={"bop_obj_id": obj_id, "model_scale": scale, "model_offset_m": offset.tolist(),
                "watertight": bool(mesh.is_watertight)},
        color=(0.6, 0.6, 0.6),
    )  # fmt: skip
    return model, tuple(offset.tolist())


def square_pixels(
    rgb: np.ndarray, depth: np.ndarray, K: np.ndarray, max_anisotropy: float, where: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Resample rows so that ``fy = fx``: output row ``v`` samples input row ``cy + (v - cy) fy / fx``
    (bilinear RGB, nearest depth, 0 / edge colour outside). Returns ``(rgb, depth, K, resampled)``.

    Raises:
        BopFormatError: ``|fx - fy| / fx > max_anisotropy``.
    """
    fx, fy, cy = float(K[0, 0]), float(K[1, 1]), float(K[1, 2])
    if fx == fy:
        return rgb, depth, K, False
    if abs(fx - fy) / fx > max_anisotropy:
        raise BopFormatError(
            f"{where}.cam_K: fx {fx} and fy {fy} differ by {abs(fx - fy) / fx:.2%} > max_focal_anisotropy "
            f"{max_anisotropy:.2%}; the renderer needs square pixels"
        )
    from scipy.ndimage import map_coordinates

    H, W = depth.shape
    rows = cy + (np.arange(H, dtype=np.float64) - cy) * (fy / fx)
    rr, cc = np.meshgrid(rows, np.arange(W, dtype=np.float64), indexing="ij")
    out_rgb = np.stack(
        [map_coordinates(rgb[..., c].astype(np.float64), [rr, cc], order=1, mode="nearest") for c in range(3)], -1
    )
    inside = (rr >= -0.5) & (rr <= H - 0.5)
    out_depth = np.where(inside, map_coordinates(depth, [rr, cc], order=0, mode="constant", cval=0.0), 0.0)
    K2 = K.copy()
    K2[1, 1] = fx
    return np.clip(np.rint(out_rgb), 0, 255).astype(np.uint8), out_depth.astype(np.float32), K2, True


def table_box(size_xy: tuple[float, float], center_xy: tuple[float, float], thickness: float) -> Any:
    """The table as a trimesh box, top face ``z = 0`` (base frame), centred at ``center_xy``."""
    import trimesh

    box = trimesh.creation.box(extents=(size_xy[0], size_xy[1], thickness))
    box.apply_translation((center_xy[0], center_xy[1], -thickness / 2.0))
    return box


def view_keypoints(
    grasps: Any,
    object_index: np.ndarray,
    collision_free: np.ndarray,
    T_world_from_cam: np.ndarray,
    depth: np.ndarray,
    instance: np.ndarray,
    intrinsics: CameraIntrinsics,
    max_distance: float,
) -> ViewKeypoints:
    """Visible keypoints of the collision-free scene ``grasps`` (world frame) in one view, as the
    generator stores them (:func:`graspkit.data.labels.visible_keypoints` on GT ``depth`` and ``instance``)."""
    from graspkit.data.labels import visible_keypoints

    free_idx = np.flatnonzero(collision_free)
    g_cam = grasps.subset(free_idx).transformed(se3.pose_inverse(T_world_from_cam), "camera")
    kp = visible_keypoints(g_cam, depth, intrinsics, instance=instance, object_ids=object_index[free_idx] + 1,
                           max_distance=max_distance)  # fmt: skip
    return ViewKeypoints.from_arrays(
        pixels=kp.pixels,
        grasp_index=free_idx[kp.grasp_index],
        poses_cam=kp.grasps.poses[kp.grasp_index],
        widths=kp.grasps.widths[kp.grasp_index],
        distance=kp.distance,
        valid=kp.valid,
    )


def _support_plane(
    cfg: ImportBopConfig, image: BopImage, sensor: np.ndarray, intrinsics: CameraIntrinsics,
    placed_cam: list[PlacedObject], rng: np.random.Generator,
) -> tuple[np.ndarray, Plane, np.ndarray]:  # fmt: skip
    """``(T_base_from_cam, plane, plane inlier points (cam))`` by ``cfg.plane.method``."""
    from graspkit.data.generate import render_objects_of
    from graspkit.render import TableGeometry, render_geometry

    pc = cfg.plane
    verts = np.concatenate([o.world_mesh().vertices for o in placed_cam])  # camera frame
    if pc.method == "dataset_world":
        if image.T_cam_from_world is None:
            raise BopFormatError(
                f"{image.rgb_path.parent.parent / 'scene_camera.json'}: {image.im_id}.cam_R_w2c: missing "
                "(plane.method=dataset_world needs cam_R_w2c / cam_t_w2c)"
            )
        T_base_from_cam = se3.pose_inverse(image.T_cam_from_world)
        n = image.T_cam_from_world[:3, 2].copy()
        d = -float(n @ image.T_cam_from_world[:3, 3])
        return T_base_from_cam, Plane(n, d, "dataset_world", {}), np.zeros((0, 3))
    if pc.method in ("auto", "ransac"):
        far = TableGeometry(size_xy=(1.0, 1.0), center_xy=(_FAR, _FAR))
        geo = render_geometry(render_objects_of(placed_cam), intrinsics, np.eye(4), table=far, variant=cfg.variant)
        free = (sensor > 0) & (geo.instance <= 0)
        pts = np.asarray(intrinsics.depth_to_points(sensor))[free]
        if len(pts) > pc.max_points:
            pts = pts[rng.choice(len(pts), size=pc.max_points, replace=False)]
        try:
            plane = ransac_plane(pts, rng, iterations=pc.iterations, threshold=pc.threshold,
                                 min_inlier_fraction=pc.min_inlier_fraction)  # fmt: skip
            h = plane.signed_distance(verts)
            if h.min() < -pc.max_object_gap or h.min() > pc.max_object_gap:
                raise PlaneEstimateError(
                    f"ransac: the objects' lowest point is {h.min():+.4f} m from the plane (max_object_gap "
                    f"{pc.max_object_gap} m): the plane is not their support"
                )
            inliers = pts[np.abs(plane.signed_distance(pts)) <= pc.threshold]
            plane.stats["object_min_height_m"] = float(h.min())
            return base_from_plane(plane, verts), plane, inliers
        except PlaneEstimateError as e:
            if pc.method == "ransac":
                raise PlaneEstimateError(f"image {image.name}: {e}") from e
            fallback = str(e)
    else:
        fallback = None
    plane = plane_from_objects(verts)
    if fallback is not None:
        plane.stats["ransac_failed"] = fallback
    return base_from_plane(plane, verts), plane, np.zeros((0, 3))


def import_image(cfg: ImportBopConfig, image: BopImage, stats: dict[str, float] | None = None) -> SceneData:
    """The graspkit scene of one BOP image (module docstring); ``stats`` gets per-stage seconds."""
    from graspkit import __version__
    from graspkit.data.generate import render_objects_of, scene_grasps
    from graspkit.render import TableGeometry, render_geometry

    t = [time.perf_counter()]

    def lap(name: str) -> None:
        t.append(time.perf_counter())
        if stats is not None:
            stats[name] = stats.get(name, 0.0) + t[-1] - t[-2]

    rng = np.random.default_rng([cfg.seed, image.scene_id, image.im_id])  # the labels' stream
    plane_rng = np.random.default_rng([cfg.seed, image.scene_id, image.im_id, 1])  # RANSAC's, apart
    gripper = ParallelJawGripper.panda()
    root = str(Path(cfg.root))
    placed_cam = []
    for g in image.gt:
        model, offset = _object_model(root, g.obj_id, cfg.model_scale, cfg.materials.get(g.obj_id, "normal"),
                                      cfg.object_split)  # fmt: skip
        T_model_from_obj = np.eye(4)
        T_model_from_obj[:3, 3] = offset
        placed_cam.append(PlacedObject(model, g.T_cam_from_model @ T_model_from_obj))
    rgb, sensor = read_rgb(image), read_depth_m(image)
    where = f"{image.rgb_path.parent.parent / 'scene_camera.json'}: {image.im_id}"
    rgb, sensor, K, resampled = square_pixels(rgb, sensor, image.K, cfg.max_focal_anisotropy, where)
    intrinsics = CameraIntrinsics.from_K(K, image.width, image.height)
    lap("read")

    T_base_from_cam, plane, inliers = _support_plane(cfg, image, sensor, intrinsics, placed_cam, plane_rng)
    placed = [PlacedObject(o.model, T_base_from_cam @ o.T_world_from_obj) for o in placed_cam]
    lap("plane")
    pc = cfg.plane
    xy = np.concatenate([*(o.world_mesh().vertices[:, :2] for o in placed),
                         se3.transform_points(T_base_from_cam, inliers)[:, :2]])  # fmt: skip
    lo, hi = xy.min(axis=0) - pc.table_margin, xy.max(axis=0) + pc.table_margin
    table = TableGeometry(size_xy=tuple((hi - lo).tolist()), center_xy=tuple(((lo + hi) / 2).tolist()),
                          thickness=pc.table_thickness)  # fmt: skip
    box = table_box(table.size_xy, table.center_xy, table.thickness)
    grasps, object_index, free = scene_grasps(placed, gripper, cfg.grasps, box, rng)
    lap("labels")
    geo = render_geometry(render_objects_of(placed), intrinsics, T_base_from_cam, table=table, variant=cfg.variant)
    lap("render")
    kp = view_keypoints(grasps, object_index, free, T_base_from_cam, geo.depth, geo.instance, intrinsics,
                        cfg.grasps.keypoint_max_distance)  # fmt: skip
    lap("keypoints")
    details: dict[str, Any] = {"rgb": image.rgb_path.name, "depth": image.depth_path.name,
                               "depth_scale": image.depth_scale, "obj_ids": [g.obj_id for g in image.gt]}  # fmt: skip
    if resampled:
        details["resampled_to_square_pixels"] = {"fy_original": float(image.K[1, 1])}
    return SceneData(
        seed=cfg.seed,
        object_split=cfg.object_split,
        style=StyleInfo(name=f"bop:{cfg.dataset}", split=cfg.style_split),
        layout="single" if len(placed) == 1 else "clutter",
        intrinsics=intrinsics,
        objects=placed,
        grasps=SceneGrasps.from_grasp_set(grasps, object_index, free),
        views=[
            ViewData(
                T_world_from_cam=T_base_from_cam,
                rgb=rgb,
                depth=geo.depth,
                normals=geo.normals,
                sensor_depth=sensor,
                instance=geo.instance,
                keypoints=kp,
            )
        ],
        gripper=gripper,
        platform_normal=(0.0, 0.0, 1.0),
        render={"pass": "geometry", "variant": cfg.variant, "table": table.model_dump(mode="json")},
        generator_config={"graspkit_version": __version__, "config": cfg.model_dump(mode="json")},
        source=SourceInfo(
            format="bop",
            dataset=cfg.dataset,
            split=cfg.split,
            scene_id=image.scene_id,
            im_id=image.im_id,
            details=details,
        ),
        base_frame=BaseFrameInfo(method=plane.method, stats=_jsonable(plane.stats)),  # type: ignore[arg-type]
    )


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in d.items()}


# ----------------------------------------------------------------------------------------- the run
def _import_one(cfg: ImportBopConfig, image: BopImage) -> tuple[str, int, str, float]:
    sid = graspkit_scene_id(image.scene_id, image.im_id)
    if scene_is_complete(cfg.output_dir, sid):
        return image.name, sid, "skipped", 0.0
    t0 = time.perf_counter()
    write_scene(cfg.output_dir, sid, import_image(cfg, image), exist_ok=True)
    return image.name, sid, "written", time.perf_counter() - t0


def import_bop(cfg: ImportBopConfig) -> dict[str, Any]:
    """Import this shard's images of ``cfg.root/cfg.split`` into ``cfg.output_dir``, resuming (finished
    scenes are skipped, stale temporaries removed); ``workers > 1`` uses a process pool.

    Every image of the split is checked first; nothing is written when one is broken.

    Returns:
        ``{"written": [names], "skipped": [names], "refused": {name: [obj_id]}, "scene_ids": {name: id},
        "seconds": {name: s}}`` (names ``"<scene>/<im>"``).

    Raises:
        BopFormatError: broken input (file and key named). BopMissingModelError: an image shows objects
        without a mesh and ``on_missing_model=error``.
    """
    from tqdm import tqdm

    images, missing = read_bop_split(cfg.root, cfg.split, scenes=cfg.scenes)
    if missing and cfg.on_missing_model == "error":
        shown = "; ".join(f"image {k}: obj_id {v}" for k, v in list(missing.items())[:10])
        raise BopMissingModelError(
            f"{Path(cfg.root) / 'models'}: no mesh for objects shown in {len(missing)} image(s) ({shown}); "
            "add the models or pass on_missing_model=skip"
        )
    images = [im for im in images if im.name not in missing]
    images = [im for i, im in enumerate(images) if i % cfg.num_shards == cfg.shard_index]
    output_dir = Path(cfg.output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    clean_stale_temporaries(output_dir)
    out: dict[str, Any] = {"written": [], "skipped": [], "refused": missing, "scene_ids": {}, "seconds": {}}
    bar = tqdm(total=len(images), desc=f"BOP images (shard {cfg.shard_index}/{cfg.num_shards})",
               disable=not cfg.progress)  # fmt: skip

    def record(name: str, sid: int, status: str, sec: float) -> None:
        out[status].append(name)
        out["scene_ids"][name] = sid
        out["seconds"][name] = sec
        bar.update()

    if cfg.workers == 1:
        for im in images:
            record(*_import_one(cfg, im))
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=cfg.workers, initializer=_worker_init) as pool:
            for fut in as_completed([pool.submit(_import_one, cfg, im) for im in images]):
                record(*fut.result())
    bar.close()
    out["written"].sort()
    out["skipped"].sort()
    return out


def _worker_init() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
