"""``graspkit export-bop``: graspkit scenes (generated or imported) as a BOP dataset.

Written (BOP / bop_toolkit layout, lengths in millimetres)::

    <out>/camera.json                     {width, height, fx, fy, cx, cy, depth_scale} of the first scene
    <out>/models/obj_XXXXXX.ply           each scene object's mesh (object frame) * 1000, binary PLY
    <out>/models/models_info.json         {obj_id: {diameter, min_x, min_y, min_z, size_x, size_y, size_z}}
    <out>/<split>/XXXXXX/                 one BOP scene per graspkit scene (same number)
        rgb/YYYYYY.png                    view YYYYYY's RGB
        depth/YYYYYY.png                  uint16 round(depth_mm / depth_scale) of the sensor (or GT) depth
        mask_visib/YYYYYY_KKKKKK.png      255 where object KKKKKK is the first hit (instance k + 1)
        scene_camera.json                 cam_K, depth_scale, cam_R_w2c / cam_t_w2c (world = graspkit base frame)
        scene_gt.json                     obj_id, cam_R_m2c, cam_t_m2c of every object
        scene_gt_info.json                bbox_obj (projected mesh), bbox_visib, px_count_visib,
                                          px_count_valid, visib_fract (visible / projected-silhouette px
                                          are not rendered per object alone: ``px_count_all`` is omitted)
    <out>/graspkit_export.json            graspkit scene folder -> BOP scene id and obj_ids

Object ids are allocated in scene order (``1 + `` the number of objects of the scenes before), so
re-running the same export gives the same ids; a BOP scene folder that exists is skipped (resumable),
each is written into a temporary sibling and renamed into place. The world frame written as
``cam_R_w2c``/``cam_t_w2c`` is graspkit's base frame (``z`` up, table top ``z = 0``), which
``import-bop plane.method=dataset_world`` reads back exactly.
"""

from __future__ import annotations

import io
import os
import secrets
import shutil
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from graspkit.core import se3
from graspkit.core.errors import ConfigError
from graspkit.data.format import Scene, list_scenes, load_scene
from graspkit.io import atomic_write_bytes, atomic_write_json

__all__ = ["ExportBopConfig", "export_bop", "export_scene"]


class ExportBopConfig(BaseModel):
    """``graspkit export-bop <scenes_root> output_dir=... split=...`` (``conf/export_bop.yaml``)."""

    model_config = ConfigDict(extra="forbid")
    scenes_root: str
    output_dir: str
    split: str = Field("test", min_length=1)
    depth_source: Literal["sensor", "gt"] = "sensor"
    depth_scale: float = Field(0.1, gt=0.0, description="mm per depth unit")
    progress: bool = True


def _png(array: np.ndarray, mode: str | None = None) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(array, mode=mode).save(buf, format="PNG")
    return buf.getvalue()


def _json_bytes(obj: Any) -> bytes:
    import json

    return (json.dumps(obj, indent=2) + "\n").encode("utf-8")


def _bbox(mask: np.ndarray) -> list[int]:
    """BOP ``[x, y, w, h]`` of a boolean mask (``[-1, -1, 0, 0]`` when empty)."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return [-1, -1, 0, 0]
    return [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)]


def _pose_mm(T: np.ndarray) -> tuple[list[float], list[float]]:
    return np.asarray(T[:3, :3], dtype=np.float64).reshape(-1).tolist(), (np.asarray(T[:3, 3]) * 1000.0).tolist()


def export_scene(
    scene: Scene, output_dir: Path, split: str, bop_scene_id: int, obj_ids: list[int], cfg: ExportBopConfig
) -> Path:
    """Write one graspkit scene as BOP scene ``bop_scene_id`` under ``output_dir/split`` (atomically;
    models are written by :func:`export_bop`). Returns the scene folder.

    Raises:
        ConfigError: a depth beyond what uint16 at ``depth_scale`` holds.
    """
    m = scene.manifest
    K = m.intrinsics
    target = output_dir / split / f"{bop_scene_id:06d}"
    if target.exists():
        return target
    tmp = target.parent / f".{target.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}"
    (tmp / "rgb").mkdir(parents=True)
    (tmp / "depth").mkdir()
    (tmp / "mask_visib").mkdir()
    cams, gts, infos = {}, {}, {}
    try:
        objects = scene.objects
        for i in range(scene.num_views):
            v = scene.view(i)
            (tmp / "rgb" / f"{i:06d}.png").write_bytes(_png(v.rgb))
            depth = v.sensor_depth if cfg.depth_source == "sensor" else v.depth
            units = np.rint(np.asarray(depth, dtype=np.float64) * 1000.0 / cfg.depth_scale)
            if units.max(initial=0) > 65535:
                raise ConfigError(
                    f"{scene.path.name} view {i}: depth {float(depth.max()):.3f} m does not fit uint16 at "
                    f"depth_scale {cfg.depth_scale} mm; raise depth_scale"
                )
            (tmp / "depth" / f"{i:06d}.png").write_bytes(_png(units.astype(np.uint16)))
            T_cam_from_world = se3.pose_inverse(v.T_base_from_cam)
            R_w2c, t_w2c = _pose_mm(T_cam_from_world)
            cams[str(i)] = {"cam_K": K.K.reshape(-1).tolist(), "depth_scale": cfg.depth_scale,
                            "cam_R_w2c": R_w2c, "cam_t_w2c": t_w2c}  # fmt: skip
            gts[str(i)], infos[str(i)] = [], []
            for k, (obj, oid) in enumerate(zip(objects, obj_ids, strict=True)):
                T_cam_from_obj = T_cam_from_world @ obj.T_world_from_obj
                R, t = _pose_mm(T_cam_from_obj)
                gts[str(i)].append({"obj_id": oid, "cam_R_m2c": R, "cam_t_m2c": t})
                visib = v.instance == k + 1
                (tmp / "mask_visib" / f"{i:06d}_{k:06d}.png").write_bytes(_png(visib.astype(np.uint8) * 255))
                uv = np.asarray(K.project(se3.transform_points(T_cam_from_obj, np.asarray(obj.mesh.vertices))))
                x0, y0 = np.floor(uv.min(axis=0)).astype(int)
                x1, y1 = np.ceil(uv.max(axis=0)).astype(int)
                n_vis = int(visib.sum())
                infos[str(i)].append({
                    "bbox_obj": [int(x0), int(y0), int(x1 - x0 + 1), int(y1 - y0 + 1)],
                    "bbox_visib": _bbox(visib),
                    "px_count_visib": n_vis,
                    "px_count_valid": int((visib & (depth > 0)).sum()),
                })  # fmt: skip
        (tmp / "scene_camera.json").write_bytes(_json_bytes(cams))
        (tmp / "scene_gt.json").write_bytes(_json_bytes(gts))
        (tmp / "scene_gt_info.json").write_bytes(_json_bytes(infos))
        try:
            os.rename(tmp, target)
        except OSError:
            if not target.exists():
                raise
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target


def _model_info(vertices_mm: np.ndarray) -> dict[str, float]:
    import trimesh

    hull = trimesh.convex.convex_hull(vertices_mm).vertices
    diff = hull[:, None, :] - hull[None, :, :]
    lo, hi = vertices_mm.min(axis=0), vertices_mm.max(axis=0)
    return {"diameter": float(np.sqrt((diff**2).sum(-1)).max()),
            "min_x": float(lo[0]), "min_y": float(lo[1]), "min_z": float(lo[2]),
            "size_x": float(hi[0] - lo[0]), "size_y": float(hi[1] - lo[1]), "size_z": float(hi[2] - lo[2])}  # fmt: skip


def export_bop(cfg: ExportBopConfig) -> dict[str, Any]:
    """Export every scene under ``cfg.scenes_root`` (module docstring).

    Returns:
        ``{"scenes": {folder: {"bop_scene_id", "obj_ids"}}, "written": [...], "skipped": [...]}``.

    Raises:
        SceneFormatError: a scene that does not load. ConfigError: depth out of the uint16 range.
    """
    from tqdm import tqdm

    paths = list_scenes(cfg.scenes_root)
    out = Path(cfg.output_dir)
    (out / "models").mkdir(parents=True, exist_ok=True)
    (out / cfg.split).mkdir(parents=True, exist_ok=True)
    info_path = out / "models" / "models_info.json"
    import json

    models_info = json.loads(info_path.read_text()) if info_path.is_file() else {}
    mapping: dict[str, Any] = {}
    summary: dict[str, Any] = {"scenes": mapping, "written": [], "skipped": []}
    next_id = 1
    for path in tqdm(paths, desc="export-bop", disable=not cfg.progress):
        scene = load_scene(path)
        obj_ids = list(range(next_id, next_id + len(scene.manifest.objects)))
        next_id += len(obj_ids)
        sid = scene.scene_id
        mapping[path.name] = {"bop_scene_id": sid, "obj_ids": obj_ids}
        if (out / cfg.split / f"{sid:06d}").exists():
            summary["skipped"].append(path.name)
            continue
        for obj, oid in zip(scene.objects, obj_ids, strict=True):
            mesh = obj.mesh.copy()
            mesh.apply_scale(1000.0)
            atomic_write_bytes(out / "models" / f"obj_{oid:06d}.ply", mesh.export(file_type="ply"))
            models_info[str(oid)] = _model_info(np.asarray(mesh.vertices))
        if not (out / "camera.json").exists():
            K = scene.manifest.intrinsics
            camera = {"width": K.width, "height": K.height, "fx": K.fx, "fy": K.fy, "cx": K.cx, "cy": K.cy}
            atomic_write_json(out / "camera.json", {**camera, "depth_scale": cfg.depth_scale})
        atomic_write_json(info_path, models_info)
        export_scene(scene, out, cfg.split, sid, obj_ids, cfg)
        summary["written"].append(path.name)
    atomic_write_json(out / "graspkit_export.json", mapping)
    return summary
