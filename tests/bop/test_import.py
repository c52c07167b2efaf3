"""import-bop on the BOP fixture: frames, units, support plane, GT geometry, labels, resume."""

from __future__ import annotations

import numpy as np
import pytest

from graspkit.bop import ImportBopConfig, import_bop
from graspkit.bop.importer import IMAGE_ID_STRIDE
from graspkit.core import se3
from graspkit.data.format import list_scenes, load_scene

from .conftest import BOX_MM, CYL_MM, fixture_cameras, fixture_world_poses

N_SAMPLES = 40


def _cfg(bop_root, out, **kw) -> ImportBopConfig:
    kw.setdefault("grasps", {"n_samples": N_SAMPLES})
    return ImportBopConfig(root=str(bop_root), split="test", output_dir=str(out), progress=False, **kw)


@pytest.fixture(scope="module")
def imported(bop_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("imported") / "auto"
    summary = import_bop(_cfg(bop_root, out))
    return out, summary


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0))))


def test_every_image_becomes_a_scene_with_its_source(imported):
    out, summary = imported
    assert summary["written"] == ["000001/000000", "000001/000001", "000001/000002"]
    paths = list_scenes(out)
    assert [p.name for p in paths] == [f"scene_{IMAGE_ID_STRIDE + i:06d}" for i in range(3)]
    for i, p in enumerate(paths):
        m = load_scene(p).manifest
        assert m.source is not None and m.base_frame is not None
        assert (m.source.format, m.source.split, m.source.scene_id, m.source.im_id) == ("bop", "test", 1, i)
        assert m.source.details["obj_ids"] == [1, 2]
        assert m.base_frame.method == "ransac"  # the table is visible and the depth exact: RANSAC succeeds
        assert m.layout == "clutter" and [o.name for o in m.objects] == ["obj_000001", "obj_000002"]
        assert len(m.views) == 1


def test_support_plane_and_base_frame_match_the_true_table(imported):
    out, _ = imported
    for i, (p, T_world_from_cam) in enumerate(zip(list_scenes(out), fixture_cameras(), strict=True)):
        scene = load_scene(p)
        T_base_from_cam = np.asarray(scene.manifest.views[0].T_world_from_cam)
        T_cam_from_base = se3.pose_inverse(T_base_from_cam)
        T_cam_from_world = se3.pose_inverse(T_world_from_cam)
        # base z = the table normal (world z), within the RANSAC fit of 0.1 mm-quantised depth
        assert _angle_deg(T_cam_from_base[:3, 2], T_cam_from_world[:3, 2]) < 0.2, i
        # the true table plane z_world = 0 is z_base = 0: the world origin lies on the base plane
        origin_in_base = se3.transform_points(T_base_from_cam, T_cam_from_world[:3, 3])
        assert abs(origin_in_base[2]) < 5e-4
        # base x is the camera x projected onto the plane: no y-component in the camera frame's xz-plane sense
        x_b, z_b = T_cam_from_base[:3, 0], T_cam_from_base[:3, 2]
        assert abs(x_b @ z_b) < 1e-12 and np.cross(z_b, x_b) @ T_cam_from_base[:3, 1] > 1 - 1e-12
        assert np.isclose(x_b @ np.cross(z_b, [1.0, 0.0, 0.0]), 0.0, atol=1e-12)
        # the objects stand on the plane: lowest points at z_base ~ 0
        for obj in scene.objects:
            assert abs(obj.world_mesh().vertices[:, 2].min()) < 1e-3


def test_mesh_units_and_object_frame(imported):
    out, _ = imported
    scene = load_scene(list_scenes(out)[0])
    box, cyl = scene.objects
    np.testing.assert_allclose(box.mesh.extents, np.array(BOX_MM) / 1000.0, atol=1e-9)  # mm -> m
    np.testing.assert_allclose(cyl.mesh.extents, [2 * CYL_MM[0] / 1000.0, 2 * CYL_MM[0] / 1000.0, CYL_MM[1] / 1000.0],
                               atol=1e-6)  # fmt: skip
    # object frame = model frame moved by the bbox offset (0, 0, -h/2 for models centred on their origin)
    assert box.model.params["model_offset_m"] == pytest.approx([0.0, 0.0, -BOX_MM[2] / 2000.0], abs=1e-12)
    # relative pose of the two objects = the fixture's, whatever base frame was estimated
    poses = fixture_world_poses()
    off = [np.eye(4), np.eye(4)]
    off[0][2, 3], off[1][2, 3] = -BOX_MM[2] / 2000.0, -CYL_MM[1] / 2000.0
    true_rel = se3.pose_inverse(poses[1] @ off[0]) @ poses[2] @ off[1]
    got_rel = se3.pose_inverse(box.T_world_from_obj) @ cyl.T_world_from_obj
    np.testing.assert_allclose(got_rel, true_rel, atol=1e-9)


def test_ground_truth_geometry_reproduces_the_capture(imported, bop_root):
    from PIL import Image

    out, _ = imported
    for i, p in enumerate(list_scenes(out)):
        view = load_scene(p).view(0)
        capture = view.sensor_depth
        on_obj = (view.instance > 0) & (capture > 0)
        assert on_obj.sum() > 100
        # rendered GT depth of the posed meshes = the capture (rendered from the same geometry, 0.1 mm units)
        assert np.abs(view.depth[on_obj] - capture[on_obj]).max() < 1e-4
        # instance masks = the fixture's visible masks
        for k in range(2):
            mask = np.asarray(Image.open(bop_root / "test" / "000001" / "mask_visib" / f"{i:06d}_{k:06d}.png")) > 0
            agree = np.mean(mask == (view.instance == k + 1))
            assert agree > 0.998, (i, k, agree)
        # normals of the table pixels = the base z axis (up), in the camera frame
        table = view.instance == 0
        up_cam = se3.pose_inverse(view.T_base_from_cam)[:3, 2]
        assert np.abs(view.normals[table] @ up_cam - 1.0).max() < 1e-5


def test_labels_and_keypoints(imported):
    out, _ = imported
    for p in list_scenes(out):
        scene = load_scene(p)
        labels = scene.grasp_labels()
        assert set(np.unique(labels.object_index)) == {0, 1}
        assert 0 < labels.collision_free.sum() < len(labels)
        kp = scene.view(0).keypoints
        assert kp.valid.sum() > 0
        assert set(kp.grasp_index.tolist()) <= set(np.flatnonzero(labels.collision_free).tolist())
        # a valid keypoint lies on its grasp's object in the instance map
        view = scene.view(0)
        px = np.rint(kp.pixels[kp.valid]).astype(int)
        assert np.all(view.instance[px[:, 1], px[:, 0]] == labels.object_index[kp.grasp_index[kp.valid]] + 1)


def test_plane_from_objects_and_dataset_world_in_shards(bop_root, tmp_path):
    cams = fixture_cameras()
    free = {"n_samples": N_SAMPLES, "max_approach_up_deg": None}
    a = import_bop(_cfg(bop_root, tmp_path / "objects", plane={"method": "objects"}, shard_index=0, num_shards=2,
                        grasps=free))  # fmt: skip
    b = import_bop(_cfg(bop_root, tmp_path / "objects", plane={"method": "objects"}, shard_index=1, num_shards=2,
                        grasps=free))  # fmt: skip
    # two shards partition the images
    assert (a["written"], b["written"]) == (["000001/000000", "000001/000002"], ["000001/000001"])
    import_bop(_cfg(bop_root, tmp_path / "world", plane={"method": "dataset_world"}, grasps=free))
    for i, (po, pw) in enumerate(zip(list_scenes(tmp_path / "objects"), list_scenes(tmp_path / "world"), strict=True)):
        so, sw = load_scene(po), load_scene(pw)
        assert so.manifest.base_frame.method == "objects" and sw.manifest.base_frame.method == "dataset_world"
        T_cam_from_world = se3.pose_inverse(cams[i])
        # both objects' bottoms lie on z = 0: the hull's bottom facet is the table
        T_cam_from_base = se3.pose_inverse(np.asarray(so.manifest.views[0].T_world_from_cam))
        assert _angle_deg(T_cam_from_base[:3, 2], T_cam_from_world[:3, 2]) < 1e-4
        # dataset_world: the base frame is the dataset's world frame exactly
        np.testing.assert_allclose(sw.manifest.views[0].T_world_from_cam, cams[i], atol=1e-12)
        # labels do not depend on the plane method's random draws: the same camera-frame grasps
        # (the sampler's no-upward-approach rule is off here, since it reads the base frame's up,
        # which the two methods give 1e-4 deg apart)
        go, gw = so.grasp_labels(), sw.grasp_labels()
        T_cam_o = se3.pose_inverse(np.asarray(so.manifest.views[0].T_world_from_cam))
        np.testing.assert_allclose(T_cam_o @ go.poses, se3.pose_inverse(cams[i]) @ gw.poses, atol=1e-9)


def test_resume_skips_finished_images_and_cleans_temporaries(imported, bop_root):
    out, first = imported
    stale = out / ".scene_001000000.tmp-1-abcd"  # what a killed writer leaves
    stale.mkdir()
    (stale / "junk").write_text("half-written")
    before = {p.name: (p / "manifest.json").stat().st_mtime_ns for p in list_scenes(out)}
    again = import_bop(_cfg(bop_root, out))
    assert again["written"] == [] and again["skipped"] == first["written"]
    assert not stale.exists()
    assert {p.name: (p / "manifest.json").stat().st_mtime_ns for p in list_scenes(out)} == before


@pytest.mark.slow
def test_a_process_pool_writes_the_same_scenes(imported, bop_root, tmp_path):
    out, _ = imported
    summary = import_bop(_cfg(bop_root, tmp_path / "pool", workers=2))
    assert summary["written"] == ["000001/000000", "000001/000001", "000001/000002"]
    for p in list_scenes(out):
        a, b = load_scene(p), load_scene(tmp_path / "pool" / p.name)
        for key, value in a.grasp_labels().arrays().items():
            np.testing.assert_array_equal(b.grasp_labels().arrays()[key], value)
        va, vb = a.view(0), b.view(0)
        for key in ("rgb", "depth", "normals", "sensor_depth", "instance"):
            np.testing.assert_array_equal(getattr(vb, key), getattr(va, key))
        np.testing.assert_array_equal(vb.keypoints.pixels, va.keypoints.pixels)
        assert a.manifest.base_frame == b.manifest.base_frame
