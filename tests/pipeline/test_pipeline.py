"""GraspPipeline: composition checks, field provision, and predict() on a generated scene."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import graspkit
from graspkit.components.crops import sample_at_pixels
from graspkit.core.errors import ConfigError
from graspkit.pipeline import GraspPipeline, PipelineConfig, provided_fields

BASE = {
    "representation": {"name": "monograsp"},
    "detector": {"name": "oracle"},
    "normal_source": {"name": "oracle"},
    "head": {"name": "dwa"},
    "backbone": {"name": "mobilenetv3_small"},
    "crop": {"radius": 8, "size": 32},
}


def cfg(**over):
    return PipelineConfig(**{**BASE, **over})


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
    from graspkit.data.generate import GenerateConfig, generate_dataset

    root = tmp_path_factory.mktemp("pipe")
    generate_dataset(
        GenerateConfig(
            output_dir=str(root),
            n_scenes=1,
            views=2,
            layout="clutter",
            clutter_objects=(4, 4),
            camera={"width": 96, "height": 64},
            render={"spp": 2},
            grasps={"n_samples": 100},
            progress=False,
        )
    )
    ds = GraspSceneDataset(root)
    return collate_grasp_scenes([ds[0], ds[1]])


def test_provided_fields_follow_the_normal_source():
    rep = graspkit.get_representation("monograsp")
    reg = graspkit.get_registry()
    assert provided_fields(rep, reg.create("normal_source", "oracle")) == {"p", "n_x"}
    assert provided_fields(rep, reg.create("normal_source", "none")) == {"p"}
    cgn = graspkit.get_representation("contact_graspnet")
    assert provided_fields(cgn, reg.create("normal_source", "oracle")) == {"n_x"}


def test_without_normals_the_head_regresses_n_x_on_rgb_crops():
    pipe = GraspPipeline.from_config(cfg(normal_source={"name": "none"}))
    assert set(pipe.head.field_names) == {"n_x", "d", "w", "phi"}
    assert pipe.head.in_chans == 3
    with_normals = GraspPipeline.from_config(cfg())
    assert set(with_normals.head.field_names) == {"d", "w", "phi"} and with_normals.head.in_chans == 6


def test_uncovered_field_fails_at_compose_time():
    reg = graspkit.get_registry()
    rep = graspkit.get_representation("monograsp")
    fields = [f for f in rep.fields if f.name in ("d", "w")]  # phi is nobody's
    head = reg.create("head", "dwa", fields=fields, max_width=0.08, backbone="mobilenetv3_small", in_chans=6)
    with pytest.raises(ConfigError, match=r"\['phi'\] are covered by no component"):
        GraspPipeline(rep, reg.create("detector", "oracle"), reg.create("normal_source", "oracle"), head)


def test_crop_channels_must_match_the_head():
    reg = graspkit.get_registry()
    rep = graspkit.get_representation("monograsp")
    fields = [f for f in rep.fields if f.name not in ("p", "n_x")]
    head = reg.create("head", "dwa", fields=fields, max_width=0.08, backbone="mobilenetv3_small", in_chans=3)
    with pytest.raises(ConfigError, match="3-channel crops"):
        GraspPipeline(rep, reg.create("detector", "oracle"), reg.create("normal_source", "oracle"), head)


def test_unknown_component_in_config_lists_choices():
    with pytest.raises(ValueError, match=r"unknown detector 'nope'; valid choices"):
        cfg(detector={"name": "nope"})


def test_predict_on_a_generated_scene(batch):
    torch.manual_seed(0)
    pipe = GraspPipeline.from_config(cfg())
    pred = pipe.predict(batch)
    assert len(pred.grasps) == 2
    gripper = graspkit.ParallelJawGripper.panda()
    for b, g in enumerate(pred.grasps):
        n = int(batch["keypoint_mask"][b].sum())
        assert len(g) + sum(pred.dropped[b].values()) == n  # nothing dropped silently
        assert g.frame == "base" and g.scores is not None
        assert (g.widths >= 0).all() and (g.widths <= gripper.max_width).all()
        # P1 is where the detector put the keypoint: its projection is the keypoint pixel
        ctx = graspkit.CodecContext(
            intrinsics=graspkit.CameraIntrinsics.from_K(batch["K"][b].numpy(), 96, 64),
            T_base_from_cam=batch["T_base_from_cam"][b].numpy(),
        )
        p1_cam = ctx.grasps_in(g, "camera", "test").contact_points()[:, 0]
        np.testing.assert_allclose(ctx.intrinsics.project(p1_cam), pred.keypoints[b].numpy(), atol=1e-4)
        # n_x is minus the oracle normal at the keypoint (camera frame)
        nx = pred.fields[b]["n_x"].numpy()
        normals = sample_at_pixels(
            batch["normals"][b : b + 1], pred.keypoints[b], torch.zeros(len(g), dtype=torch.long)
        )
        np.testing.assert_allclose(nx, -torch.nn.functional.normalize(normals, dim=-1).numpy(), atol=1e-5)


def test_sample_at_pixels_is_bilinear_with_pixel_centres_at_integers():
    maps = torch.arange(2 * 1 * 4 * 5, dtype=torch.float64).reshape(2, 1, 4, 5)
    kp = torch.tensor([[0.0, 0.0], [4.0, 3.0], [1.5, 2.0], [2.0, 1.0], [0.25, 0.5]], dtype=torch.float64)
    b = torch.tensor([0, 0, 1, 1, 0])
    out = sample_at_pixels(maps, kp, b)[:, 0]
    # value(u, v) = 20 b + 5 v + u, linear, so bilinear interpolation is exact
    np.testing.assert_allclose(out.numpy(), [0.0, 19.0, 31.5, 27.0, 2.75])
    maps.requires_grad_(True)
    assert torch.autograd.gradcheck(lambda m: sample_at_pixels(m, kp, b), (maps,))


def test_keypoints_without_a_normal_are_dropped_and_counted(batch):
    """Oracle normals are zero (and invalid) off the geometry: n_x is undefined there, so those
    detections are dropped under "no_normal" (not a FieldError, not silently lost)."""
    torch.manual_seed(0)
    pipe = GraspPipeline.from_config(cfg())
    holed = dict(batch)
    normals = batch["normals"].clone()
    valid = batch["normal_valid"].clone()
    kp0 = batch["keypoints"][0][batch["keypoint_mask"][0]]
    # three keypoints more than 3 px (Chebyshev) from every other one, so that blanking a 3x3
    # window around each (and the bilinear sample next to it) removes exactly those three
    cheb = (kp0[:, None, :] - kp0[None, :, :]).abs().amax(dim=-1)
    cheb.fill_diagonal_(float("inf"))
    lonely = torch.nonzero(cheb.amin(dim=1) > 3.0).flatten()[:3]
    assert len(lonely) == 3
    hit = kp0[lonely].round().long()
    for u, v in hit.tolist():  # blank a 3x3 window around three keypoints of image 0
        normals[0, :, max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2] = 0.0
        valid[0, ..., max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2] = False
    holed["normals"] = normals
    holed["normal_valid"] = valid
    full = pipe.predict(batch)
    pred = pipe.predict(holed)
    n0 = int(batch["keypoint_mask"][0].sum())
    assert pred.dropped[0]["no_normal"] == 3
    assert len(pred.grasps[0]) + sum(pred.dropped[0].values()) == n0
    assert pred.dropped[1]["no_normal"] == 0 and len(pred.grasps[1]) == len(full.grasps[1])
    kept = pred.keypoints[0].numpy()
    for u, v in kp0[lonely].numpy():
        assert not np.any(np.all(np.isclose(kept, [u, v]), axis=1))


# ----------------------------------------------------------------------------- closing_direction=false
DENSE = {
    **BASE,
    "head": {"name": "dense", "options": {"neck_channels": 8, "head_channels": 8}},
    "normal_source": {"name": "learned", "options": {"backbone": "test_resnet", "closing_direction": False}},
}


def _camera_batch(H=48, W=64):
    """One synthetic view (no dataset): a camera 0.57 m from the table, looking down at 45 degrees,
    and two ground-truth keypoints (for the oracle detector)."""
    from graspkit.core.se3 import look_at

    K = graspkit.CameraIntrinsics.from_fov(W, H, 50.0)
    T = look_at(np.array([0.0, -0.4, 0.4]), np.zeros(3))
    return {"image": torch.rand(1, 3, H, W, generator=torch.Generator().manual_seed(0)),
            "K": torch.as_tensor(K.K[None]),
            "T_base_from_cam": torch.as_tensor(T[None]),
            "platform_normal": torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64),
            "keypoints": torch.tensor([[[20.0, 30.0], [41.5, 17.25]]]),
            "keypoint_mask": torch.ones(1, 2, dtype=torch.bool)}  # fmt: skip


def test_learned_normals_with_closing_direction_false_are_only_head_inputs():
    """normal_source=learned, closing_direction=false, head=dense: the head regresses n_x (its own
    output, not minus the sampled normal) and reads the normals as 3 more input channels."""
    torch.manual_seed(0)
    pipe = GraspPipeline.from_config(PipelineConfig(**DENSE)).eval()
    assert "n_x" in pipe.head.field_names and set(pipe.head.field_names) == {"n_x", "d", "w", "phi"}
    assert pipe.head.in_chans == 6 and pipe.provided_by_role == {"keypoint": "p"}
    batch = _camera_batch()
    kp, idx = batch["keypoints"][0], torch.zeros(2, dtype=torch.long)
    with torch.no_grad():
        normal_out = pipe.normal_maps(batch)
        fields, head_out = pipe.keypoint_fields(batch, kp, idx, normal_out)
    assert torch.equal(fields["n_x"], head_out["n_x"])
    minus_normal = -torch.nn.functional.normalize(sample_at_pixels(normal_out["normals"], kp, idx), dim=-1)
    assert not torch.allclose(fields["n_x"], minus_normal, atol=1e-2)
    # the head's n_x depends on the normal channels it reads
    flipped = {**normal_out, "normals": -normal_out["normals"]}
    with torch.no_grad():
        other, _ = pipe.keypoint_fields(batch, kp, idx, flipped)
    assert not torch.equal(other["n_x"], fields["n_x"])
    # no "no_normal" drops: the normals define no field
    assert pipe.normal_at_keypoints(normal_out, kp, idx) is None
    pred = pipe.predict(batch)
    assert "no_normal" not in pred.dropped[0] and pred.normals is not None and len(pred.keypoints[0]) == 2
    for u_v, n_x in zip(pred.keypoints[0], pred.fields[0]["n_x"], strict=True):  # the decoded n_x is the head's
        row = int(torch.nonzero((kp == u_v).all(dim=-1))[0])
        np.testing.assert_allclose(n_x.numpy(), fields["n_x"][row].double().numpy(), atol=1e-5)
    # the paper's default: the source provides n_x, the head does not regress it
    paper = GraspPipeline.from_config(PipelineConfig(**{**DENSE, "normal_source": {
        "name": "learned", "options": {"backbone": "test_resnet"}}}))  # fmt: skip
    assert "n_x" not in paper.head.field_names and paper.provided_by_role["closing_direction"] == "n_x"


def test_a_field_both_the_head_and_the_normal_source_claim_is_refused():
    reg = graspkit.get_registry()
    rep = graspkit.get_representation("monograsp")
    fields = [f for f in rep.fields if f.name != "p"]  # n_x included
    head = reg.create("head", "dwa", fields=fields, max_width=0.08, backbone="mobilenetv3_small", in_chans=6)
    with pytest.raises(ConfigError, match=r"\['n_x'\] are regressed by the head and provided.*closing_direction=false"):
        GraspPipeline(rep, reg.create("detector", "oracle"), reg.create("normal_source", "oracle"), head)
    pipe = GraspPipeline(rep, reg.create("detector", "oracle"),
                         reg.create("normal_source", "oracle", closing_direction=False), head)  # fmt: skip
    assert pipe.provided == {"p"}
