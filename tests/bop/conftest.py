"""A small BOP-layout dataset written by the tests (nothing downloaded) and a tiny generated scene set.

The BOP fixture: two objects (a 40 x 50 x 60 mm box and a 25 mm radius, 80 mm tall cylinder, both
centred on their own origin as BOP models are, in millimetres), standing on a table whose top is
the world plane ``z = 0``; one BOP scene (``test/000001``) with three images from a hemisphere of
cameras (128 x 96 px, fx = fy = 120); depth is the exact depth of the posed meshes and the table
(graspkit's geometry pass) quantised at ``depth_scale = 0.1`` mm; RGB is a flat colour per surface
plus noise; ``cam_R_w2c``/``cam_t_w2c`` give the world frame; ``mask_visib`` the visible masks.
"""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics

W, H, F = 128, 96, 120.0
DEPTH_SCALE = 0.1  # mm per unit
BOX_MM = (40.0, 50.0, 60.0)
CYL_MM = (25.0, 80.0)  # radius, height


def _png(array: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(array).save(buf, format="PNG")
    return buf.getvalue()


def _rotz(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def fixture_models() -> dict[int, trimesh.Trimesh]:
    """BOP models in mm, centred on the origin: ``{1: box, 2: cylinder}``."""
    return {1: trimesh.creation.box(extents=BOX_MM), 2: trimesh.creation.cylinder(radius=CYL_MM[0], height=CYL_MM[1],
                                                                                  sections=32)}  # fmt: skip


def fixture_world_poses() -> dict[int, np.ndarray]:
    """``T_world_from_model`` (metres) of the two objects standing on ``z = 0``."""
    box = _rotz(0.4)
    box[:3, 3] = (-0.04, 0.01, BOX_MM[2] / 2000.0)
    cyl = _rotz(0.0)
    cyl[:3, 3] = (0.05, -0.02, CYL_MM[1] / 2000.0)
    return {1: box, 2: cyl}


def fixture_cameras() -> np.ndarray:
    """``(3, 4, 4)`` ``T_world_from_cam`` of the three images."""
    from graspkit.data.cameras import hemisphere_trajectory

    return hemisphere_trajectory(3, np.random.default_rng(7), target=(0.0, 0.0, 0.03), radius=(0.35, 0.4),
                                 elevation_deg=(50.0, 65.0), azimuth_span_deg=90.0, target_jitter=0.0)  # fmt: skip


def fixture_intrinsics() -> CameraIntrinsics:
    return CameraIntrinsics(fx=F, fy=F, cx=(W - 1) / 2.0, cy=(H - 1) / 2.0, width=W, height=H)


def write_bop_fixture(root: Path) -> Path:
    """Write the BOP fixture (module docstring) under ``root``; returns ``root``."""
    from graspkit.render import RenderObject, TableGeometry, render_geometry

    models, poses = fixture_models(), fixture_world_poses()
    (root / "models").mkdir(parents=True)
    info = {}
    for oid, mesh in models.items():
        (root / "models" / f"obj_{oid:06d}.ply").write_bytes(mesh.export(file_type="ply"))
        lo, hi = mesh.bounds
        info[str(oid)] = {"diameter": float(np.linalg.norm(hi - lo)), "min_x": lo[0], "min_y": lo[1], "min_z": lo[2],
                          "size_x": hi[0] - lo[0], "size_y": hi[1] - lo[1], "size_z": hi[2] - lo[2]}  # fmt: skip
    (root / "models" / "models_info.json").write_text(json.dumps(info))
    K = fixture_intrinsics()
    scene = root / "test" / "000001"
    for sub in ("rgb", "depth", "mask_visib"):
        (scene / sub).mkdir(parents=True)
    objects = [RenderObject(mesh=models[o].copy().apply_scale(0.001), T_world_from_obj=poses[o]) for o in (1, 2)]
    colours = np.array([[0, 0, 0], [150, 110, 70], [200, 40, 40], [40, 60, 200]], dtype=np.float64)  # none, table, 1, 2
    rng = np.random.default_rng(3)
    cams, gts, infos = {}, {}, {}
    for im, T_world_from_cam in enumerate(fixture_cameras()):
        geo = render_geometry(objects, K, T_world_from_cam, table=TableGeometry(size_xy=(1.2, 0.8)))
        rgb = colours[geo.instance + 1] + rng.normal(0.0, 4.0, (H, W, 3))
        (scene / "rgb" / f"{im:06d}.png").write_bytes(_png(np.clip(rgb, 0, 255).astype(np.uint8)))
        units = np.rint(geo.depth * 1000.0 / DEPTH_SCALE).astype(np.uint16)
        (scene / "depth" / f"{im:06d}.png").write_bytes(_png(units))
        T_cam_from_world = se3.pose_inverse(T_world_from_cam)
        cams[str(im)] = {"cam_K": K.K.reshape(-1).tolist(), "depth_scale": DEPTH_SCALE,
                         "cam_R_w2c": T_cam_from_world[:3, :3].reshape(-1).tolist(),
                         "cam_t_w2c": (T_cam_from_world[:3, 3] * 1000.0).tolist()}  # fmt: skip
        gts[str(im)], infos[str(im)] = [], []
        for k, oid in enumerate((1, 2)):
            T = T_cam_from_world @ poses[oid]
            gts[str(im)].append({"obj_id": oid, "cam_R_m2c": T[:3, :3].reshape(-1).tolist(),
                                 "cam_t_m2c": (T[:3, 3] * 1000.0).tolist()})  # fmt: skip
            mask = geo.instance == k + 1
            (scene / "mask_visib" / f"{im:06d}_{k:06d}.png").write_bytes(_png(mask.astype(np.uint8) * 255))
            infos[str(im)].append({"px_count_visib": int(mask.sum())})
    (scene / "scene_camera.json").write_text(json.dumps(cams))
    (scene / "scene_gt.json").write_text(json.dumps(gts))
    (scene / "scene_gt_info.json").write_text(json.dumps(infos))
    return root


@pytest.fixture(scope="session")
def bop_root(tmp_path_factory) -> Path:
    """The BOP fixture (read-only: copy it with :func:`bop_copy` to break it)."""
    return write_bop_fixture(tmp_path_factory.mktemp("bop") / "tinybop")


@pytest.fixture
def bop_copy(bop_root, tmp_path) -> Path:
    """A private copy of the BOP fixture."""
    return Path(shutil.copytree(bop_root, tmp_path / "tinybop"))


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory) -> Path:
    """The training tests' tiny generated set (2 clutter scenes x 2 views, 96 x 64 px; the same folder
    name and config as tests/train and tests/eval, so one session generates it once)."""
    from graspkit.data.generate import GenerateConfig, generate_dataset

    root = tmp_path_factory.getbasetemp() / "graspkit_tiny_scenes"
    generate_dataset(
        GenerateConfig(
            output_dir=str(root), n_scenes=2, views=2, camera={"width": 96, "height": 64}, render={"spp": 2},
            grasps={"n_samples": 80}, layout="clutter", clutter_objects=(4, 4), progress=False,
        )
    )  # fmt: skip
    return root
