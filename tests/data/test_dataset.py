"""Tests of GraspSceneDataset, its heatmap targets and collate_grasp_scenes (graspkit.data.dataset)."""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

import graspkit
from graspkit.core.errors import ConfigError, ShapeError, UnknownComponentError
from graspkit.data import format as fmt
from graspkit.data.dataset import (
    PER_KEYPOINT_KEYS,
    STACKED_KEYS,
    EmptyDatasetError,
    GraspSceneDataset,
    collate_grasp_scenes,
)
from graspkit.data.heatmaps import heatmap_shape, nearest_cells, render_heatmap_targets
from graspkit.testing import synthetic_scene_data

H, W = 48, 64


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ds")
    fmt.write_scene(root, 1, synthetic_scene_data(1, n_views=2, n_objects=3, layout="clutter", n_grasps=12))
    fmt.write_scene(root, 2, synthetic_scene_data(2, n_views=1, object_split="unfamiliar", style_split="unseen"))
    return root


@pytest.fixture(scope="module")
def dataset(root) -> GraspSceneDataset:
    return GraspSceneDataset(root)


# ------------------------------------------------------------------------------------------ dataset
class TestDataset:
    def test_len_and_filters(self, root, dataset):
        assert len(dataset) == 3
        assert [dataset.locate(i) for i in range(3)] == [
            (root / "scene_000001", 0),
            (root / "scene_000001", 1),
            (root / "scene_000002", 0),
        ]
        assert len(GraspSceneDataset(root, object_split="unfamiliar")) == 1
        assert len(GraspSceneDataset(root, layout="clutter", style_split="seen")) == 2
        with pytest.raises(EmptyDatasetError, match=r"no scene under .* matches \{'style_split': 'seen', 'layout'"):
            GraspSceneDataset(root, layout="single", style_split="seen")
        with pytest.raises(ConfigError, match="object_split"):
            GraspSceneDataset(root, object_split="unknown")

    def test_item_shapes_and_dtypes(self, dataset):
        item = dataset[0]
        view = fmt.load_scene(dataset.locate(0)[0]).view(0)
        K = int(view.keypoints.valid.sum())
        expect = {
            "image": ((3, H, W), torch.float32),
            "heatmap": ((1, H // 4, W // 4), torch.float32),
            "normals": ((3, H, W), torch.float32),
            "normal_valid": ((1, H, W), torch.bool),
            "depth": ((1, H, W), torch.float32),
            "instance": ((H, W), torch.int64),
            "keypoints": ((K, 2), torch.float32),
            "keypoint_cells": ((K, 2), torch.int64),
            "keypoint_offsets": ((K, 2), torch.float32),
            "material": ((K,), torch.int64),
            "object_index": ((K,), torch.int64),
            "grasp_index": ((K,), torch.int64),
            "valid": ((K,), torch.bool),
            "K": ((3, 3), torch.float64),
            "T_base_from_cam": ((4, 4), torch.float64),
        }
        for key, (shape, dtype) in expect.items():
            assert tuple(item[key].shape) == shape and item[key].dtype == dtype, key
        assert set(item) == set(expect) | {
            "fields",
            "scene_id",
            "scene_dir",
            "view",
            "n_invalid",
            "n_unrepresentable",
            "n_duplicates",
            "n_other_side",
            "n_shallow_margin",
            "n_physics_failed",
            "n_not_executed",
        }
        assert {k: tuple(v.shape) for k, v in item["fields"].items()} == {
            "n_x": (K, 3),
            "p": (K, 2),
            "d": (K,),
            "w": (K,),
            "phi": (K,),
        }
        assert all(v.dtype == torch.float32 for v in item["fields"].values())
        assert item["scene_id"] == "scene_000001" and item["view"] == 0
        assert item["image"].min() >= 0.0 and item["image"].max() <= 1.0

    def test_item_values_match_the_view(self, dataset):
        for i in range(len(dataset)):
            item = dataset[i]
            path, v = dataset.locate(i)
            view = fmt.load_scene(path).view(v)
            keep = view.keypoints.valid
            assert item["n_invalid"] == int((~keep).sum()) >= 1  # the builder makes keypoint 0 invalid
            assert torch.equal(item["image"], torch.from_numpy(view.rgb).permute(2, 0, 1).float() / 255)
            assert torch.equal(item["depth"][0], torch.from_numpy(view.depth))
            assert torch.equal(item["normals"], torch.from_numpy(view.normals).permute(2, 0, 1))
            assert torch.equal(item["normal_valid"][0], torch.from_numpy(view.normal_valid))
            assert torch.equal(item["instance"], torch.from_numpy(view.instance.astype(np.int64)))
            assert torch.equal(item["keypoints"], torch.from_numpy(view.keypoints.pixels[keep]))
            assert torch.equal(item["material"], torch.from_numpy(view.material_index[keep]))
            assert torch.equal(item["object_index"], torch.from_numpy(view.object_index[keep]))
            assert torch.equal(item["grasp_index"], torch.from_numpy(view.keypoints.grasp_index[keep]))
            assert bool(item["valid"].all())
            assert torch.equal(item["K"], torch.from_numpy(view.intrinsics.K))
            assert torch.equal(item["T_base_from_cam"], torch.from_numpy(view.T_base_from_cam))

    def test_heatmap_is_the_detector_target_of_the_keypoints(self, dataset):
        """graspkit.data.heatmaps' convention: nearest cell floor(u / s + 0.5), offset u / s - cell,
        and the heatmap is render_heatmap_targets of the keypoints (what HeatmapDetector.loss expects)."""
        for i in range(len(dataset)):
            item = dataset[i]
            hm = item["heatmap"][0]
            kp = item["keypoints"]
            assert tuple(hm.shape) == heatmap_shape((H, W), 4)
            cells = torch.floor(kp.double() / 4 + 0.5).long().clamp(max=torch.tensor([W // 4 - 1, H // 4 - 1]))
            assert torch.equal(item["keypoint_cells"], cells)
            torch.testing.assert_close(item["keypoint_offsets"], (kp.double() / 4 - cells).float(), rtol=0, atol=1e-6)
            torch.testing.assert_close(item["keypoint_cells"] * 4 + item["keypoint_offsets"] * 4, kp, rtol=0, atol=1e-5)
            assert torch.all(hm[cells[:, 1], cells[:, 0]] == 1.0)
            assert int((hm == 1.0).sum()) == len(torch.unique(cells, dim=0))
            ref = render_heatmap_targets(kp[None], torch.ones(1, len(kp), dtype=torch.bool), (H, W), 4)[0]
            assert torch.equal(item["heatmap"], ref)
            ref_cells, ref_offsets = nearest_cells(kp, 4, heatmap_shape((H, W), 4))
            assert torch.equal(item["keypoint_cells"], ref_cells) and torch.equal(item["keypoint_offsets"], ref_offsets)

    def test_heatmap_stride_and_radius(self, root):
        ds = GraspSceneDataset(root, heatmap_stride=8, heatmap_radius=1)
        item = ds[0]
        assert tuple(item["heatmap"].shape) == (1, H // 8, W // 8)
        c = item["keypoint_cells"][0]
        assert item["heatmap"][0, c[1], c[0]] == 1.0
        kp = item["keypoints"]
        ref = render_heatmap_targets(kp[None], torch.ones(1, len(kp), dtype=torch.bool), (H, W), 8, radius=1)[0]
        assert torch.equal(item["heatmap"], ref)

    def test_monograsp_fields_decode_to_the_keypoint_grasps(self, dataset):
        rep = graspkit.get_representation("monograsp")
        for i in range(len(dataset)):
            item = dataset[i]
            path, v = dataset.locate(i)
            scene = fmt.load_scene(path)
            view = scene.view(v)
            ctx = view.codec_context()
            decoded = rep.decode({k: t.double().numpy() for k, t in item["fields"].items()}, ctx)
            keep = np.flatnonzero(view.keypoints.valid)
            want = view.keypoint_grasps().subset(keep).transformed(view.T_base_from_cam, "base")
            dt, dr, dw = graspkit.grasp_pose_errors(decoded, want, symmetric=False)  # P1 kept: no symmetry needed
            assert decoded.frame == "base"
            assert dt.max() < 2e-6 and dr.max() < 1e-5 and dw.max() < 1e-7
            # ... and those are the scene grasps (modulo the finger swap that made P1 visible)
            ref = scene.grasps().subset(item["grasp_index"].numpy())
            dt, dr, _ = graspkit.grasp_pose_errors(decoded, ref, symmetric=True)
            assert dt.max() < 2e-6 and dr.max() < 1e-5
            # p is the projection of P1, not the labelled keypoint pixel (that is the nearest depth point)
            p1_cam = view.keypoint_grasps().subset(keep).contacts[:, 0]
            assert np.allclose(item["fields"]["p"].numpy(), view.intrinsics.project(p1_cam), atol=1e-4)

    def test_contact_graspnet_representation(self, root):
        ds = GraspSceneDataset(root, representation="contact_graspnet")
        rep = graspkit.get_representation("contact_graspnet")
        item = ds[1]
        assert set(item["fields"]) == {"P1", "n_x", "n_z", "w"}
        path, v = ds.locate(1)
        view = fmt.load_scene(path).view(v)
        decoded = rep.decode({k: t.double().numpy() for k, t in item["fields"].items()}, view.codec_context())
        want = view.keypoint_grasps().subset(np.flatnonzero(view.keypoints.valid))
        assert decoded.frame == "camera"
        dt, dr, dw = graspkit.grasp_pose_errors(decoded, want, symmetric=False)
        assert dt.max() < 2e-6 and dr.max() < 1e-5 and dw.max() < 1e-7

    def test_representation_instance(self, root):
        rep = graspkit.get_representation("l2g")
        item = GraspSceneDataset(root, representation=rep)[2]
        assert set(item["fields"]) == {f.name for f in rep.fields}

    def test_only_valid_false_and_sensor_depth(self, root):
        ds = GraspSceneDataset(root, only_valid=False, depth_source="sensor")
        item = ds[1]
        view = fmt.load_scene(ds.locate(1)[0]).view(1)
        K = len(view.keypoints)
        assert item["keypoints"].shape == (K, 2) and item["fields"]["n_x"].shape == (K, 3)
        assert torch.equal(item["valid"], torch.from_numpy(view.keypoints.valid))
        assert item["n_invalid"] == int((~view.keypoints.valid).sum())
        assert torch.equal(item["depth"][0], torch.from_numpy(view.sensor_depth))
        assert not torch.equal(item["depth"][0], torch.from_numpy(view.depth))

    def test_view_without_valid_keypoints(self, tmp_path):
        data = synthetic_scene_data(5, n_views=1)
        v0 = data.views[0]
        kp = replace(v0.keypoints, valid=np.zeros(len(v0.keypoints), bool))
        fmt.write_scene(tmp_path, 0, replace(data, views=[replace(v0, keypoints=kp)]))
        item = GraspSceneDataset(tmp_path)[0]
        assert item["keypoints"].shape == (0, 2) and item["n_invalid"] == len(kp)
        assert {k: tuple(v.shape) for k, v in item["fields"].items()} == {
            "n_x": (0, 3),
            "p": (0, 2),
            "d": (0,),
            "w": (0,),
            "phi": (0,),
        }
        assert float(item["heatmap"].sum()) == 0.0

    def test_bad_arguments(self, root):
        with pytest.raises(ConfigError, match="heatmap_stride 5 does not divide the 64x48 images of scene_000001"):
            GraspSceneDataset(root, heatmap_stride=5)
        for kw, match in [
            ({"heatmap_stride": 0}, "heatmap_stride"),
            ({"heatmap_stride": 2.0}, "heatmap_stride"),
            ({"heatmap_radius": -1}, "heatmap_radius"),
            ({"heatmap_radius": 1.5}, "heatmap_radius"),
            ({"heatmap_radius": True}, "heatmap_radius"),
            ({"depth_source": "lidar"}, "depth_source"),
        ]:
            with pytest.raises(ConfigError, match=match):
                GraspSceneDataset(root, **kw)
        with pytest.raises(UnknownComponentError, match="nope"):
            GraspSceneDataset(root, representation="nope")


# ------------------------------------------------------------------------------------------ collate
class TestCollate:
    def test_pads_with_a_mask(self, dataset):
        items = [dataset[i] for i in range(len(dataset))]
        counts = [int(it["keypoints"].shape[0]) for it in items]
        assert len(set(counts)) > 1, "the fixture should give different K per item"
        batch = collate_grasp_scenes(items)
        k_max = max(counts)
        for key in STACKED_KEYS:
            assert torch.equal(batch[key], torch.stack([it[key] for it in items])), key
        mask = batch["keypoint_mask"]
        assert mask.dtype == torch.bool and tuple(mask.shape) == (3, k_max)
        assert mask.sum(1).tolist() == counts and batch["num_keypoints"].tolist() == counts
        for b, it in enumerate(items):
            n = counts[b]
            assert mask[b, :n].all() and not mask[b, n:].any()
            for key in PER_KEYPOINT_KEYS:
                assert batch[key].shape[:2] == (3, k_max) and batch[key].dtype == it[key].dtype
                assert torch.equal(batch[key][b, :n], it[key]), key
                assert not batch[key][b, n:].any(), key
            for name, t in it["fields"].items():
                assert torch.equal(batch["fields"][name][b, :n], t)
                assert not batch["fields"][name][b, n:].any()
        assert batch["scene_id"] == ["scene_000001", "scene_000001", "scene_000002"]
        assert batch["view"].tolist() == [0, 1, 0]
        assert batch["n_invalid"].tolist() == [it["n_invalid"] for it in items]

    def test_with_a_dataloader(self, dataset):
        loader = torch.utils.data.DataLoader(dataset, batch_size=2, collate_fn=collate_grasp_scenes)
        batches = list(loader)
        assert [b["image"].shape[0] for b in batches] == [2, 1]
        assert sum(int(b["keypoint_mask"].sum()) for b in batches) == sum(
            int(dataset[i]["keypoints"].shape[0]) for i in range(3)
        )

    def test_mismatched_items(self, dataset, tmp_path):
        fmt.write_scene(tmp_path, 0, synthetic_scene_data(4, height=24, width=32, n_views=1))
        small = GraspSceneDataset(tmp_path)[0]
        with pytest.raises(ShapeError, match="image: shapes differ across the batch"):
            collate_grasp_scenes([dataset[0], small])
        other = GraspSceneDataset(dataset.root, representation="contact_graspnet")[0]
        with pytest.raises(ShapeError, match="fields: items have different field names"):
            collate_grasp_scenes([dataset[0], other])
        with pytest.raises(ShapeError, match="empty batch"):
            collate_grasp_scenes([])


# ------------------------------------------------------------------------------------------ physics-verified labels
def _scene_with_outcomes(seed: int) -> fmt.SceneData:
    data = synthetic_scene_data(seed, n_views=1, n_objects=2, layout="clutter", n_grasps=30)
    g = data.grasps
    outcome = np.full(len(g), fmt.NOT_EXECUTED, dtype=np.int8)
    free = np.flatnonzero(g.collision_free)
    outcome[free] = np.where(np.arange(free.size) % 3 == 0, 4, 0)  # every third "slipped during lift"
    return replace(data, grasps=fmt.SceneGrasps.from_arrays(**{**g.arrays(), "trial_outcome": outcome}))


@pytest.fixture(scope="module")
def vroot(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("verified")
    fmt.write_scene(root, 0, _scene_with_outcomes(5))
    return root


class TestLabelChoice:
    def test_verified_drops_exactly_the_physics_failures(self, vroot):
        outcome = fmt.load_scene(vroot / "scene_000000").grasp_labels().trial_outcome
        old = GraspSceneDataset(vroot, labels="collision_free", one_grasp_per_pixel=False)[0]
        new = GraspSceneDataset(vroot, one_grasp_per_pixel=False)[0]  # labels="verified" is the default
        old_idx, new_idx = old["grasp_index"].numpy(), new["grasp_index"].numpy()
        assert (outcome[old_idx] > 0).any()  # the fixture has failures to drop
        np.testing.assert_array_equal(new_idx, old_idx[outcome[old_idx] <= 0])
        assert new["n_physics_failed"] == int((outcome[old_idx] > 0).sum()) and old["n_physics_failed"] == 0
        assert new["n_not_executed"] == old["n_not_executed"] == int((outcome[old_idx] < 0).sum())

    def test_version_1_scenes_warn_and_keep_their_labels(self, tmp_path):
        written = fmt.write_scene(tmp_path, 0, synthetic_scene_data(6, n_views=1))
        with np.load(written / "grasps.npz") as z:
            arrays = {k: z[k] for k in z.files if k != "trial_outcome"}
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        (written / "grasps.npz").write_bytes(buf.getvalue())
        manifest = json.loads((written / "manifest.json").read_text())
        manifest["format_version"] = 1
        manifest["files"]["grasps.npz"] = hashlib.sha256(buf.getvalue()).hexdigest()
        (written / "manifest.json").write_text(json.dumps(manifest))
        (written / fmt.MANIFEST_DIGEST_FILE).unlink()  # the edited manifest gets a fresh digest
        fmt.stamp_scene_digest(written)
        with pytest.warns(UserWarning, match=r"1 scene\(s\) have no physics-verified labels"):
            ds = GraspSceneDataset(tmp_path)
        item = ds[0]
        assert item["n_physics_failed"] == 0 and item["n_not_executed"] == len(item["grasp_index"]) > 0

    def test_bad_choice(self, vroot):
        with pytest.raises(ConfigError, match="labels must be 'verified' or 'collision_free'"):
            GraspSceneDataset(vroot, labels="all")


# ------------------------------------------------------------------------------------- approach side
def _tilted_grasps_cam(T_base_from_cam, tilts_deg, sides):
    """Grasps closing along base +x whose approach is tilted by ``tilt`` towards base ``side * y``
    (``z = (0, side sin t, -cos t)``), as camera-frame poses."""
    from graspkit.core import se3

    poses = []
    for t, side in zip(np.deg2rad(tilts_deg), sides):
        x = np.array([1.0, 0.0, 0.0])
        z = np.array([0.0, side * np.sin(t), -np.cos(t)])
        R = se3.rotmat_from_columns(x, np.cross(z, x), z)
        poses.append(se3.pose_from_rotmat_translation(R, np.array([0.0, 0.0, 0.1])))
    poses_cam = se3.pose_inverse(T_base_from_cam) @ np.stack(poses)
    from graspkit.core.grasps import GraspSet

    return GraspSet(poses=poses_cam, widths=np.full(len(poses), 0.03), frame="camera")


def test_rightward_approach_mask_hand_worked():
    from graspkit.core import se3
    from graspkit.core.representation import CodecContext
    from graspkit.data.dataset import rightward_approach_mask

    # camera x axis (image right) = base +y; optical axis forward and down at 45 deg
    cx, cz = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, -1.0]) / np.sqrt(2)
    T = se3.pose_from_rotmat_translation(se3.rotmat_from_columns(cx, np.cross(cz, cx), cz), np.array([-0.4, 0, 0.5]))
    ctx = CodecContext(T_base_from_cam=T)
    tilts = [40, 40, 0, 5, 5, 30, 70]
    sides = [1, -1, 1, 1, -1, -1, 1]
    g = _tilted_grasps_cam(T, tilts, sides)
    # moving towards image right (+y) kept; its mirror (-y) dropped; within 10 deg of vertical: kept either way
    np.testing.assert_array_equal(rightward_approach_mask(g, ctx), [True, False, True, True, True, False, True])
    # a wider vertical tolerance keeps the 30-deg mirror too
    np.testing.assert_array_equal(rightward_approach_mask(g, ctx, 35.0)[5], True)
    # the rule is the camera's: turn the camera by 180 deg about the vertical and the other member is kept
    flip = se3.pose_from_rotmat_translation(se3.rotmat_from_axis_angle(np.array([0.0, 0, 1]), np.pi), np.zeros(3))
    T2 = flip @ T
    g2 = _tilted_grasps_cam(T2, tilts, sides)
    np.testing.assert_array_equal(
        rightward_approach_mask(g2, CodecContext(T_base_from_cam=T2)), [False, True, True, True, True, True, False]
    )


def test_approach_side_drops_one_side_and_counts_it(root):
    from graspkit.data.dataset import rightward_approach_mask
    from graspkit.data.format import load_scene, scene_path

    ds_all = GraspSceneDataset(root, one_grasp_per_pixel=False)
    ds_one = GraspSceneDataset(root, one_grasp_per_pixel=False, approach_side="rightward")
    scene = load_scene(scene_path(root, 1))
    view = scene.view(0)
    a, b = ds_all[0], ds_one[0]
    side = rightward_approach_mask(view.keypoint_grasps(), view.codec_context())
    assert b["n_other_side"] + b["keypoints"].shape[0] == a["keypoints"].shape[0]
    assert a["n_other_side"] == 0 and b["n_other_side"] > 0
    # exactly the labelled keypoints the mask keeps
    idx_all = set(map(int, a["grasp_index"]))
    idx_one = set(map(int, b["grasp_index"]))
    stored = view.keypoints.grasp_index
    expected = {int(stored[i]) for i in np.flatnonzero(side)} & idx_all
    assert idx_one == expected
    with pytest.raises(ConfigError, match="approach_side"):
        GraspSceneDataset(root, approach_side="left")


def test_several_roots_read_as_one_dataset(root, tmp_path):
    """A sequence of roots is one dataset in that order; a scene id may recur across roots (the
    items differ by scene_dir); a root given twice, or none, is a ConfigError."""
    other = tmp_path / "other"
    fmt.write_scene(other, 1, synthetic_scene_data(7, n_views=2, n_objects=2, layout="clutter", n_grasps=8))
    one, two = GraspSceneDataset(root), GraspSceneDataset(other)
    both = GraspSceneDataset([root, str(other)])
    assert len(both) == len(one) + len(two) and both.root == root and both.roots == (root, other)
    assert [both.locate(i) for i in range(len(both))] == [
        *(one.locate(i) for i in range(len(one))),
        *(two.locate(i) for i in range(len(two))),
    ]
    a, b = both[0], both[len(one)]
    assert a["scene_id"] == b["scene_id"] == "scene_000001" and a["scene_dir"] != b["scene_dir"]
    torch.testing.assert_close(b["image"], two[0]["image"])
    batch = collate_grasp_scenes([a, b])
    assert batch["scene_dir"] == [str(root / "scene_000001"), str(other / "scene_000001")]
    with pytest.raises(ConfigError, match="more than once"):
        GraspSceneDataset([root, root / "."])
    with pytest.raises(ConfigError, match="no dataset root"):
        GraspSceneDataset([])
