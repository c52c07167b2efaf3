"""The field oracle of the diagnosis ladder: ground truth at detections (hand-worked), and a
pipeline whose every field comes from ground truth decodes the labelled grasps exactly."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import graspkit
from graspkit.core.errors import ConfigError, FieldError
from graspkit.pipeline import GraspPipeline, PipelineConfig
from graspkit.pipeline.oracle import GROUND_TRUTH_DROP, ground_truth_fields
from graspkit.pipeline.pipeline import context_from_batch


def _label_batch(H=32, W=48):
    """Two labels in image 0 at (10, 10) and (30, 20), none in image 1; depth 0.7 m except a 0.5 m
    patch at rows 0..5 and no return at pixel (40, 28); normals facing the camera (0, 0, -1)."""
    depth = torch.full((2, 1, H, W), 0.7, dtype=torch.float64)
    depth[:, :, :6, :] = 0.5
    depth[0, 0, 28, 40] = 0.0
    normals = torch.zeros((2, 3, H, W), dtype=torch.float64)
    normals[:, 2] = -1.0
    fields = {
        "d": torch.tensor([[0.61, 0.62], [0.0, 0.0]], dtype=torch.float64),
        "w": torch.tensor([[0.03, 0.05], [0.0, 0.0]], dtype=torch.float64),
        "phi": torch.tensor([[1.0, 2.0], [0.0, 0.0]], dtype=torch.float64),
        "n_x": torch.tensor([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[0.0] * 3] * 2], dtype=torch.float64),
    }
    return {"keypoints": torch.tensor([[[10.0, 10.0], [30.0, 20.0]], [[0.0, 0.0], [0.0, 0.0]]], dtype=torch.float64),
            "keypoint_mask": torch.tensor([[True, True], [False, False]]), "fields": fields,
            "depth": depth, "normals": normals}  # fmt: skip


def test_ground_truth_at_detections_by_hand():
    batch = _label_batch()
    kp = torch.tensor([[11.0, 13.0], [44.0, 2.2], [30.4, 19.6], [40.0, 28.0], [5.0, 5.0]], dtype=torch.float64)
    b = torch.tensor([0, 0, 0, 0, 1])
    out, ok = ground_truth_fields(batch, kp, b, ["d", "w", "phi", "n_x"], radius=4.0)
    # 0: |(1, 3)| = 3.16 px from label 0 -> label 0 exactly
    # 1: far from both (nearest label 1 at 23.9 px): surface depth 0.5 at pixel (44, 2), label 1's w / phi,
    #    minus the surface normal (0, 0, 1)
    # 2: 0.57 px from label 1 -> label 1
    # 3: far, at the pixel without depth -> no ground truth for d
    # 4: image 1 has no labels -> no ground truth
    assert ok.tolist() == [True, True, True, False, False]
    np.testing.assert_allclose(out["d"].numpy(), [0.61, 0.5, 0.62, 0.0, 0.0])
    np.testing.assert_allclose(out["w"].numpy(), [0.03, 0.05, 0.05, 0.0, 0.0])
    np.testing.assert_allclose(out["phi"].numpy(), [1.0, 2.0, 2.0, 0.0, 0.0])
    np.testing.assert_allclose(out["n_x"].numpy()[:3], [[1, 0, 0], [0, 0, 1], [0, 1, 0]])
    # a smaller radius turns detection 0 into a surface read-out (depth 0.7 at (11, 13))
    out2, _ = ground_truth_fields(batch, kp, b, ["d"], radius=3.0)
    assert out2["d"][0].item() == pytest.approx(0.7)
    # only w: no depth needed, the pixel without depth does not matter
    out3, ok3 = ground_truth_fields({k: v for k, v in batch.items() if k != "depth"}, kp, b, ["w"])
    assert ok3.tolist() == [True, True, True, True, False] and out3["w"][3].item() == pytest.approx(0.05)


def test_ground_truth_needs_its_inputs():
    batch = _label_batch()
    kp, b = torch.zeros((1, 2), dtype=torch.float64), torch.zeros(1, dtype=torch.long)
    with pytest.raises(FieldError, match="'depth'"):
        ground_truth_fields({k: v for k, v in batch.items() if k != "depth"}, kp, b, ["d"])
    with pytest.raises(FieldError, match=r"no fields \['q'\]"):
        ground_truth_fields(batch, kp, b, ["q"])
    with pytest.raises(ConfigError, match="oracle_radius"):
        ground_truth_fields(batch, kp, b, ["w"], radius=-1.0)


BASE = {
    "representation": {"name": "monograsp"},
    "detector": {"name": "oracle"},
    "normal_source": {"name": "oracle"},
    "head": {"name": "dwa", "options": {"hidden_dim": 8}},
    "backbone": {"name": "mobilenetv3_small"},
    "crop": {"radius": 8, "size": 32},
}


def _pipeline(**kw) -> GraspPipeline:
    torch.manual_seed(0)
    p = GraspPipeline.from_config(PipelineConfig(**BASE))
    return GraspPipeline(p.representation, p.detector, p.normal_source, p.head, crop=p.crop, **kw)


def test_oracle_fields_are_checked_at_compose_time():
    with pytest.raises(ConfigError, match=r"\['p'\].*use detector=oracle"):
        _pipeline(oracle_fields=["p"])
    with pytest.raises(ConfigError, match=r"\['depth'\] are not fields"):
        _pipeline(oracle_fields=["depth"])


def _labelled_batch(want, ctx):
    """A one-image batch whose labels are the monograsp encoding of ``want`` (no normals, no depth)."""
    rep = graspkit.get_representation("monograsp")
    fields = rep.encode(want, ctx)
    cam, T_base_from_cam = ctx.intrinsics, ctx.T_base_from_cam
    H, W = cam.height, cam.width
    return {
        "image": torch.rand(1, 3, H, W, generator=torch.Generator().manual_seed(1)),
        "K": torch.as_tensor(cam.K[None]),
        "T_base_from_cam": torch.as_tensor(T_base_from_cam[None]),
        "normals": torch.zeros(1, 3, H, W),  # blank: n_x must come from the labels, not from here
        "normal_valid": torch.zeros(1, 1, H, W, dtype=torch.bool),
        "depth": torch.zeros(1, 1, H, W),
        "keypoints": torch.as_tensor(fields["p"][None], dtype=torch.float32),
        "keypoint_mask": torch.ones(1, len(want), dtype=torch.bool),
        "fields": {k: torch.as_tensor(np.asarray(v)[None], dtype=torch.float32) for k, v in fields.items()},
    }


def test_every_field_from_ground_truth_decodes_the_labelled_grasps_exactly():
    """Labels = the monograsp encoding of tabletop grasps; oracle detector + oracle fields for every
    field the detections carry: the untrained head's outputs are all replaced, so predict() returns
    the labelled grasps (float32 labels: to 1e-5 m / 1e-4 rad)."""
    from graspkit.testing import random_tabletop_grasps, tabletop_context

    ctx = tabletop_context(width=96, height=64)
    want = random_tabletop_grasps(12, np.random.default_rng(4), ctx)
    batch = _labelled_batch(want, ctx)
    plain = _pipeline().predict(batch)
    assert plain.dropped[0]["no_normal"] == len(want)  # without the field oracle nothing decodes
    pred = _pipeline(oracle_fields=["n_x", "d", "w", "phi"]).predict(batch)
    assert pred.dropped[0][GROUND_TRUTH_DROP] == 0 and "no_normal" not in pred.dropped[0]  # n_x is the oracle's
    g = pred.grasps[0]
    assert len(g) == len(want)
    dt, dR, _ = graspkit.grasp_pose_errors(g, want, symmetric=False)
    assert float(np.max(dt)) < 1e-5 and float(np.max(dR)) < 1e-3
    np.testing.assert_allclose(g.widths, want.widths, atol=1e-6)


def test_labels_sharing_a_pixel_are_shared_out_one_to_one():
    """Grasps about one contact share its pixel: the j-th detection there takes the j-th label."""
    batch = _label_batch()
    batch["keypoints"] = torch.tensor([[[10.0, 10.0], [10.0, 10.0]], [[0.0, 0.0], [0.0, 0.0]]], dtype=torch.float64)
    kp = torch.tensor([[10.0, 10.0], [10.0, 10.0], [11.0, 10.0]], dtype=torch.float64)
    out, ok = ground_truth_fields(batch, kp, torch.zeros(3, dtype=torch.long), ["phi"])
    assert ok.all() and out["phi"].tolist() == [1.0, 2.0, 1.0]  # a third, off-pixel detection: the nearest (first)


def test_collision_check_drops_and_counts_grasps_into_the_table():
    from graspkit.core import GraspSet
    from graspkit.pipeline.selection import table_collision_mask
    from graspkit.testing import random_tabletop_grasps, tabletop_context

    ctx = tabletop_context(width=96, height=64)
    g = random_tabletop_grasps(16, np.random.default_rng(7), ctx)
    poses = np.array(g.poses)
    poses[::2, 2, 3] -= 0.08  # half of them pushed 8 cm down: most of those reach into the table
    want = GraspSet(poses, g.widths, "base", scores=g.scores, gripper=g.gripper)
    into = table_collision_mask(want, G := graspkit.ParallelJawGripper.panda())
    assert 0 < into.sum() < len(want)
    full = ["n_x", "d", "w", "phi"]
    pred = _pipeline(oracle_fields=full, collision_check="table").predict(_labelled_batch(want, ctx))
    assert pred.dropped[0]["table_collision"] == int(into.sum())
    assert len(pred.grasps[0]) == int((~into).sum()) == len(pred.keypoints[0])
    assert not table_collision_mask(pred.grasps[0], G).any()
    with pytest.raises(ConfigError, match="collision_check"):
        _pipeline(collision_check="floor")


def _dense_pipeline(**kw) -> GraspPipeline:
    from graspkit.components.dense import DenseFieldHead
    from graspkit.registry import get_registry

    torch.manual_seed(0)
    rep = graspkit.get_representation("monograsp")
    reg = get_registry()
    detector, normals = reg.create("detector", "oracle"), reg.create("normal_source", "none")
    fields = [f for f in rep.fields if f.name != "p"]
    head = DenseFieldHead(fields, max_width=0.08, backbone="test_resnet", neck_channels=8, head_channels=8)
    return GraspPipeline(rep, detector, normals, head, **kw).eval()


def test_depth_check_needs_a_dense_head_and_rejects_what_the_predicted_surface_refuses():
    from graspkit.pipeline.selection import closing_region_counts, cloud_collision_mask
    from graspkit.testing import random_tabletop_grasps, tabletop_context

    with pytest.raises(ConfigError, match="dense depth map"):
        _pipeline(collision_check="table+depth")
    ctx = tabletop_context(width=96, height=64)
    want = random_tabletop_grasps(16, np.random.default_rng(3), ctx)
    batch = _labelled_batch(want, ctx)
    full = ["n_x", "d", "w", "phi"]
    base = _dense_pipeline(oracle_fields=full).predict(batch)
    for min_support in (0, 1):
        p = _dense_pipeline(oracle_fields=full, collision_check="depth", min_support=min_support)
        pred = p.predict(batch)
        surface = p.predicted_surfaces(batch, p.dense_maps(batch))[0]
        assert len(surface) > 0  # the untrained head's depth (0.9 of the table's) stands above it
        d = pred.dropped[0]
        assert len(pred.grasps[0]) + d["surface_collision"] + d["no_support"] == len(base.grasps[0])
        # what is kept is free of the predicted surface along the approach and (min_support) holds it
        kept = pred.grasps[0]
        assert not cloud_collision_mask(kept, surface, p.gripper, sweep=p.pregrasp_offset).any()
        assert (closing_region_counts(kept, surface, p.gripper) >= min_support).all()
        all_g = base.grasps[0]
        hits = cloud_collision_mask(all_g, surface, p.gripper, sweep=p.pregrasp_offset)
        assert d["surface_collision"] == int(hits.sum())
        if min_support == 0:
            assert d["no_support"] == 0


def test_height_check_drops_detections_on_the_table_by_hand():
    from graspkit.core import GraspSet
    from graspkit.testing import random_tabletop_grasps, tabletop_context

    ctx = tabletop_context(width=96, height=64)
    g = random_tabletop_grasps(12, np.random.default_rng(11), ctx)
    want = GraspSet(np.array(g.poses), g.widths, "base", scores=g.scores, gripper=g.gripper)
    p = _pipeline(oracle_fields=["n_x", "d", "w", "phi"], collision_check="height", min_height=0.03)
    batch = _labelled_batch(want, ctx)
    pred = p.predict(batch)
    base = _pipeline(oracle_fields=["n_x", "d", "w", "phi"]).predict(batch)
    # the reference: each decoded grasp's first contact P1 (the keypoint at its depth), its base z
    heights = np.asarray(base.grasps[0].contacts)[:, 0, 2]
    low = heights <= 0.03
    assert 0 < low.sum() < len(low)
    assert pred.dropped[0]["on_table"] == int(low.sum()) and len(pred.grasps[0]) == int((~low).sum())
    fields = {k: v.numpy() for k, v in base.fields[0].items()}
    np.testing.assert_allclose(p.keypoint_heights(fields, context_from_batch(batch, 0, p.gripper)), heights,
                               atol=1e-9)  # fmt: skip
    with pytest.raises(ConfigError, match="joined by"):
        _pipeline(collision_check="height+table")


def test_approach_side_camera_decodes_the_camera_side_mirror_of_each_label():
    """``approach_side=camera``: every labelled grasp decodes to itself or to its mirror about the
    closing axis (``phi -> pi - phi``), whichever approaches more along the camera's optical axis;
    ``predicted`` decodes the labels as they are. A representation without ``camera_side`` and
    an unknown value are ConfigErrors."""
    from graspkit.testing import random_tabletop_grasps, tabletop_context

    ctx = tabletop_context(width=96, height=64)
    want = random_tabletop_grasps(24, np.random.default_rng(5), ctx)
    batch = _labelled_batch(want, ctx)
    full = ["n_x", "d", "w", "phi"]
    same = _pipeline(oracle_fields=full).predict(batch).grasps[0]
    cam = _pipeline(oracle_fields=full, approach_side="camera")
    assert cam.approach_side == "camera"
    pred = cam.predict(batch)
    g = pred.grasps[0]
    assert len(g) == len(same) == len(want)
    z_cam = np.asarray(ctx.T_base_from_cam)[:3, 2]
    a_same, a_cam = np.asarray(same.approach), np.asarray(g.approach)
    assert np.all(a_cam @ z_cam >= a_same @ z_cam - 1e-5)
    phi_label = batch["fields"]["phi"][0].double().numpy()
    phi_cam = pred.fields[0]["phi"].numpy()
    flipped = ~np.isclose(phi_cam, phi_label, atol=1e-6)
    assert flipped.any() and (~flipped).any()  # random grasps: some on each side
    np.testing.assert_allclose(phi_cam[flipped], np.pi - phi_label[flipped], atol=1e-6)
    np.testing.assert_allclose(np.asarray(g.contacts)[:, 0], np.asarray(same.contacts)[:, 0], atol=1e-6)  # same P1
    with pytest.raises(ConfigError, match="approach_side"):
        _pipeline(approach_side="left")
    with pytest.raises(ValueError, match="approach_side"):
        PipelineConfig(**BASE, approach_side="left")


def test_approach_side_ray_decodes_the_representations_ray_side_of_each_label():
    """``approach_side=ray``: the decoded fields are the labels passed through the representation's
    ``ray_side`` (the mirror whose approach is most perpendicular to the keypoint's viewing ray)."""
    from graspkit.testing import random_tabletop_grasps, tabletop_context

    ctx = tabletop_context(width=96, height=64)
    want = random_tabletop_grasps(24, np.random.default_rng(5), ctx)
    batch = _labelled_batch(want, ctx)
    pipe = _pipeline(oracle_fields=["n_x", "d", "w", "phi"], approach_side="ray")
    assert pipe.approach_side == "ray"
    pred = pipe.predict(batch)
    labels = {k: v[0].double().numpy() for k, v in batch["fields"].items()}
    labels["p"] = batch["keypoints"][0].double().numpy()
    expected = pipe.representation.ray_side(labels, ctx)["phi"]
    np.testing.assert_allclose(pred.fields[0]["phi"].numpy(), expected, atol=1e-6)
    assert (~np.isclose(expected, labels["phi"], atol=1e-6)).any()


def test_approach_side_needs_a_representation_that_mirrors():
    p = GraspPipeline.from_config(PipelineConfig(**{**BASE, "representation": {"name": "contact_graspnet"}}))
    with pytest.raises(ConfigError, match="camera_side"):
        GraspPipeline(p.representation, p.detector, p.normal_source, p.head, approach_side="camera")
    with pytest.raises(ConfigError, match="ray_side"):
        GraspPipeline(p.representation, p.detector, p.normal_source, p.head, approach_side="ray")


def test_a_depth_offset_moves_every_oracle_grasp_along_its_pixel_ray():
    """oracle_offsets={"d": delta}: the decoded fields are the labels with d + delta, and each grasp
    is the unperturbed one translated by delta * K^-1 (u, v, 1) (its contact moved along the
    pixel ray, camera z by delta), rotation unchanged; an offset that makes a width leave
    [0, max_width] drops those detections, counted, instead of clipping them."""
    from graspkit.pipeline.pipeline import OFFSET_DROP
    from graspkit.testing import random_tabletop_grasps, tabletop_context

    ctx = tabletop_context(width=96, height=64)
    want = random_tabletop_grasps(10, np.random.default_rng(5), ctx)
    batch = _labelled_batch(want, ctx)
    full = ["n_x", "d", "w", "phi"]
    base = _pipeline(oracle_fields=full).predict(batch)
    delta = 0.013
    moved = _pipeline(oracle_fields=full, oracle_offsets={"d": delta}).predict(batch)
    assert len(moved.grasps[0]) == len(base.grasps[0]) == len(want)
    np.testing.assert_allclose(moved.fields[0]["d"].numpy(), base.fields[0]["d"].numpy() + delta, atol=1e-6)
    uv = base.keypoints[0].double().numpy()
    rays = np.linalg.solve(ctx.intrinsics.K, np.concatenate([uv, np.ones((len(uv), 1))], axis=1).T).T
    shift = rays * delta @ np.asarray(ctx.T_base_from_cam)[:3, :3].T  # base frame
    P0, P1 = base.grasps[0].poses, moved.grasps[0].poses
    np.testing.assert_allclose(P1[:, :3, :3], P0[:, :3, :3], atol=1e-5)
    np.testing.assert_allclose(P1[:, :3, 3] - P0[:, :3, 3], shift, atol=1e-5)
    assert moved.dropped[0][OFFSET_DROP] == 0
    # widths pushed below 0 for the narrow labels only: those are dropped and counted
    w = base.fields[0]["w"].numpy()
    cut = float(np.median(w))
    narrow = _pipeline(oracle_fields=full, oracle_offsets={"w": -cut}).predict(batch)
    n_out = int((w - cut < 0).sum())
    assert n_out > 0 and narrow.dropped[0][OFFSET_DROP] == n_out and len(narrow.grasps[0]) == len(want) - n_out
    # each drop is counted once: with n_x from the (blank) normal map nothing decodes, and the
    # out-of-range detections are counted as such, the rest as without a normal
    blank = _pipeline(oracle_fields=["d", "w", "phi"], oracle_offsets={"w": -cut}).predict(batch)
    assert blank.dropped[0][OFFSET_DROP] == n_out and blank.dropped[0]["no_normal"] == len(want) - n_out
    assert len(blank.grasps[0]) == 0


def test_oracle_offsets_are_checked_at_compose_time():
    with pytest.raises(ConfigError, match=r"oracle_offsets: \['d'\] are not depth or width fields taken"):
        _pipeline(oracle_fields=["w"], oracle_offsets={"d": 0.01})  # d is learned here
    with pytest.raises(ConfigError, match=r"\['phi'\]"):
        _pipeline(oracle_fields=["phi"], oracle_offsets={"phi": 0.1})  # an angle has no plain range
    for bad in (float("nan"), float("inf"), True, "1cm"):
        with pytest.raises(ConfigError, match="finite number"):
            _pipeline(oracle_fields=["d"], oracle_offsets={"d": bad})
    assert _pipeline(oracle_fields=["d"], oracle_offsets={"d": -0.005}).oracle_offsets == {"d": -0.005}
