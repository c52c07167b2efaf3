"""The central test: import-bop(export-bop(generated scenes)) reproduces labels and keypoints.

Generated scenes are exported to BOP (meshes in mm as float32 PLY, poses as JSON, sensor depth as
uint16 PNG) and imported back with the dataset's world frame (``plane.method=dataset_world``, the
exporter writes graspkit's base frame as ``cam_R_w2c``), and with RANSAC on the exported depth.
Compared, per image:

* the scene's *stored* labels: every stored grasp, placed through the imported meshes and poses, is
  collision-free against the imported scene exactly when the stored flag says so, and its visible
  keypoint on the imported (re-rendered) GT depth is the stored keypoint (same pixel, same validity);
* the imported labels: the labeller run on the original meshes and poses with the importer's random
  stream gives the same grasps (poses within 1e-6 m: the mm float32 meshes), flags and keypoints;
* the re-rendered GT depth and instances equal the stored ones on object pixels (float32 tolerance).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from graspkit.bop import ExportBopConfig, ImportBopConfig, export_bop, import_bop
from graspkit.bop.importer import graspkit_scene_id, table_box, view_keypoints
from graspkit.core import se3
from graspkit.core.grasps import GraspSet
from graspkit.data.format import list_scenes, load_scene
from graspkit.data.generate import GenerateConfig, scene_grasps
from graspkit.data.labels import collision_free_mask
from graspkit.render import TableGeometry

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def roundtrip(tiny_root, tmp_path_factory):
    base = tmp_path_factory.mktemp("roundtrip")
    summary = export_bop(ExportBopConfig(scenes_root=str(tiny_root), output_dir=str(base / "bop"), progress=False))
    gen = GenerateConfig.model_validate(load_scene(list_scenes(tiny_root)[0]).manifest.generator.config["config"])
    out = {}
    # the sampler's no-upward-approach rule reads the base frame's up, which RANSAC estimates 0.1-0.5
    # deg off the true one: off here, so that the two base frames can be compared grasp by grasp
    grasps = gen.grasps.model_copy(update={"max_approach_up_deg": None})
    for method in ("dataset_world", "ransac"):
        cfg = ImportBopConfig(root=str(base / "bop"), split="test", output_dir=str(base / method), grasps=grasps,
                              plane={"method": method}, scenes=[0], progress=False)  # fmt: skip
        import_bop(cfg)
        out[method] = (cfg, base / method)
    return summary, out


def _pairs(tiny_root, imported_root):
    for p in list_scenes(tiny_root)[:1]:  # BOP scene 0 is imported (scenes=[0]: test time)
        original = load_scene(p)
        for v in range(original.num_views):
            yield original, v, load_scene(imported_root / f"scene_{graspkit_scene_id(original.scene_id, v):06d}")


def _table(scene):
    t = TableGeometry.model_validate(scene.manifest.render["table"])
    return table_box(t.size_xy, t.center_xy, t.thickness)


def test_export_writes_the_bop_layout(roundtrip, tiny_root):
    summary, out = roundtrip
    root = Path(out["dataset_world"][0].root)
    scenes = [load_scene(p) for p in list_scenes(tiny_root)]
    assert summary["written"] == [s.path.name for s in scenes]
    n_objects = sum(len(s.manifest.objects) for s in scenes)
    assert sorted(p.name for p in (root / "models").glob("obj_*.ply")) == [
        f"obj_{i:06d}.ply" for i in range(1, n_objects + 1)]  # fmt: skip
    infos = json.loads((root / "models" / "models_info.json").read_text())
    assert infos["1"]["size_z"] == pytest.approx(1000.0 * scenes[0].objects[0].mesh.extents[2], rel=1e-6)  # mm
    for s in scenes:
        bop_scene = root / "test" / f"{s.scene_id:06d}"
        gt = json.loads((bop_scene / "scene_gt.json").read_text())
        cam = json.loads((bop_scene / "scene_camera.json").read_text())
        assert sorted(gt, key=int) == [str(v) for v in range(s.num_views)] == sorted(cam, key=int)
        view = s.view(0)
        T = se3.pose_inverse(view.T_base_from_cam) @ s.objects[0].T_world_from_obj
        np.testing.assert_allclose(gt["0"][0]["cam_t_m2c"], 1000.0 * T[:3, 3], atol=1e-9)
        # depth PNG = the sensor depth in 0.1 mm units
        from PIL import Image

        units = np.asarray(Image.open(bop_scene / "depth" / "000000.png"), dtype=np.float64)
        assert np.abs(units * cam["0"]["depth_scale"] / 1000.0 - view.sensor_depth).max() <= 0.5e-4 + 1e-7
        mask = np.asarray(Image.open(bop_scene / "mask_visib" / "000000_000000.png")) > 0
        np.testing.assert_array_equal(mask, view.instance == 1)


def test_stored_labels_and_keypoints_are_reproduced(roundtrip, tiny_root):
    _, out = roundtrip
    cfg, root = out["dataset_world"]
    n_kp = 0
    for original, v, imported in _pairs(tiny_root, root):
        ov, iv = original.view(v), imported.view(0)
        np.testing.assert_allclose(iv.T_base_from_cam, ov.T_base_from_cam, atol=1e-12)
        for o, i in zip(original.objects, imported.objects, strict=True):
            np.testing.assert_allclose(i.T_world_from_obj, o.T_world_from_obj, atol=1e-7)
            np.testing.assert_allclose(i.world_mesh().bounds, o.world_mesh().bounds, atol=1e-7)
        # GT geometry re-rendered from the exported meshes and poses
        obj = ov.instance > 0
        assert np.mean(iv.instance[obj] == ov.instance[obj]) > 0.999
        both = obj & (iv.instance == ov.instance)
        assert np.abs(iv.depth[both] - ov.depth[both]).max() < 1e-5
        # the stored labels, checked against the imported scene
        labels = original.grasp_labels()
        g = original.grasps()
        free_idx = np.flatnonzero(labels.collision_free)
        objects = imported.objects
        table = [(_table(imported), np.eye(4))]
        recheck = np.ones(len(free_idx), dtype=bool)
        for k in range(len(objects)):
            sel = labels.object_index[free_idx] == k
            if not sel.any():
                continue
            obstacles = table + [(o.mesh, o.T_world_from_obj) for j, o in enumerate(objects) if j != k]
            gk = g.subset(free_idx[sel])
            opening = np.minimum(gk.widths + cfg.grasps.opening_margin, g.gripper.max_width)
            recheck[sel] = collision_free_mask(gk, obstacles, g.gripper, opening=opening)
        assert recheck.all(), f"{original.path.name} view {v}: stored free grasps collide in the imported scene"
        kp = view_keypoints(g, labels.object_index, labels.collision_free, iv.T_base_from_cam, iv.depth, iv.instance,
                            iv.intrinsics, cfg.grasps.keypoint_max_distance)  # fmt: skip
        stored = ov.keypoints
        np.testing.assert_array_equal(kp.grasp_index, stored.grasp_index)
        agree = np.all(kp.pixels == stored.pixels, axis=1) & (kp.valid == stored.valid)
        assert agree.mean() >= 0.98, (original.path.name, v, agree.mean())  # silhouette pixels may move by one
        np.testing.assert_allclose(kp.poses_cam[agree], stored.poses_cam[agree], atol=1e-9)
        n_kp += int(stored.valid.sum())
    assert n_kp > 10  # not vacuous: valid stored keypoints were compared


def test_imported_labels_are_the_labellers_on_the_original_scene(roundtrip, tiny_root):
    _, out = roundtrip
    cfg, root = out["dataset_world"]
    for original, v, imported in _pairs(tiny_root, root):
        rng = np.random.default_rng([cfg.seed, original.scene_id, v])
        g, index, free = scene_grasps(
            list(original.objects), original.manifest.gripper, cfg.grasps, _table(imported), rng
        )
        labels = imported.grasp_labels()
        assert len(labels) == len(g) > 0
        np.testing.assert_allclose(labels.poses, g.numpy().poses, atol=1e-6)
        np.testing.assert_allclose(labels.widths, g.numpy().widths, atol=1e-6)
        np.testing.assert_array_equal(labels.object_index, index)
        np.testing.assert_array_equal(labels.collision_free, free)
        ov = original.view(v)
        expected = view_keypoints(g, index, free, ov.T_base_from_cam, ov.depth, ov.instance, ov.intrinsics,
                                  cfg.grasps.keypoint_max_distance)  # fmt: skip
        got = imported.view(0).keypoints
        np.testing.assert_array_equal(got.grasp_index, expected.grasp_index)
        assert np.mean(np.all(got.pixels == expected.pixels, axis=1) & (got.valid == expected.valid)) >= 0.98


def test_ransac_base_frame_gives_the_same_labels_up_to_the_plane(roundtrip, tiny_root):
    _, out = roundtrip
    _, world_root = out["dataset_world"]
    _, ransac_root = out["ransac"]
    for _, _, world in _pairs(tiny_root, world_root):
        ransac = load_scene(ransac_root / world.path.name)
        assert ransac.manifest.base_frame.method == "ransac"
        T_w, T_r = (np.asarray(s.manifest.views[0].T_world_from_cam) for s in (world, ransac))
        z_w, z_r = se3.pose_inverse(T_w)[:3, 2], se3.pose_inverse(T_r)[:3, 2]
        # normal from the simulated sensor's depth (noisy, partly covered by objects): within 1 deg
        assert np.degrees(np.arccos(min(1.0, z_w @ z_r))) < 1.0
        # the true table z = 0 lies within a few mm of the estimated one
        assert abs(se3.transform_points(T_r, se3.pose_inverse(T_w)[:3, 3])[2]) < 0.004
        # same grasps in the camera frame; collision flags differ only where the plane estimate matters
        gw, gr = world.grasp_labels(), ransac.grasp_labels()
        cam_w = GraspSet(se3.pose_inverse(T_w) @ gw.poses, gw.widths, "camera")
        np.testing.assert_allclose(se3.pose_inverse(T_r) @ gr.poses, cam_w.poses, atol=1e-6)
        assert np.mean(gw.collision_free == gr.collision_free) > 0.97
