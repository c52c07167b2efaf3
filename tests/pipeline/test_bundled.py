"""The bundled model on the bundled sample scene and on a freshly generated scene."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

import graspkit
from graspkit.bundled import bundled_model_dir, bundled_scene_dir
from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
from graspkit.train import load_pipeline


@pytest.fixture(scope="module")
def pipeline():
    return load_pipeline(bundled_model_dir())


def _check_grasps(pred, batch):
    gripper = graspkit.ParallelJawGripper.panda()
    n = 0
    for b, g in enumerate(pred.grasps):
        assert g.frame == "base"
        assert (g.scores is not None and (np.diff(g.scores) <= 1e-9).all()) or len(g) <= 1
        assert (g.widths >= 0).all() and (g.widths <= gripper.max_width).all()
        # proper rigid poses (GraspSet validates), approaching the table from above
        assert (g.approach @ np.array([0.0, 0.0, 1.0]) < 0).all()
        # P1 projects onto the detected keypoint
        ctx = graspkit.CodecContext(
            intrinsics=graspkit.CameraIntrinsics.from_K(batch["K"][b].numpy(), *batch["image"].shape[-1:-3:-1]),
            T_base_from_cam=batch["T_base_from_cam"][b].numpy(),
        )
        p1 = ctx.grasps_in(g, "camera", "test").contact_points()[:, 0]
        np.testing.assert_allclose(ctx.intrinsics.project(p1), pred.keypoints[b].numpy(), atol=1e-3)
        n += len(g)
    return n


def test_bundled_model_on_the_bundled_scene(pipeline):
    ds = GraspSceneDataset(bundled_scene_dir().parent)
    batch = collate_grasp_scenes([ds[0]])
    pred = pipeline.predict(batch)
    assert _check_grasps(pred, batch) > 0


def test_channels_last_inference_equals_nchw_up_to_float32_rounding():
    """GraspPipeline.channels_last (the default) converts the networks and the image to NHWC in
    predict: the same detections and grasps as the NCHW networks, to float32 rounding; the
    weights are converted once, and the caller's batch image is left as it was."""
    ds = GraspSceneDataset(bundled_scene_dir().parent)
    batch = collate_grasp_scenes([ds[0]])
    nchw, nhwc = load_pipeline(bundled_model_dir()), load_pipeline(bundled_model_dir())
    nchw.channels_last = False
    a, b = nchw.predict(batch), nhwc.predict(batch)
    assert batch["image"].is_contiguous()
    conv = next(m.weight for m in nhwc.modules() if m.__class__.__name__ == "Conv2d")
    assert conv.is_contiguous(memory_format=__import__("torch").channels_last)
    ref = next(m.weight for m in nchw.modules() if m.__class__.__name__ == "Conv2d")
    assert ref.is_contiguous()
    assert len(a.grasps[0]) == len(b.grasps[0]) > 0
    np.testing.assert_allclose(b.keypoints[0].numpy(), a.keypoints[0].numpy(), atol=1e-3)
    # float32 rounding through two ResNet-18s and the decode: up to 2e-5 (m, rotation entries) on
    # the models of 2026-12-25; a layout bug moves a grasp by millimetres or more
    np.testing.assert_allclose(b.grasps[0].poses, a.grasps[0].poses, atol=1e-4)
    np.testing.assert_allclose(b.grasps[0].widths, a.grasps[0].widths, atol=1e-5)
    np.testing.assert_allclose(b.grasps[0].scores, a.grasps[0].scores, atol=1e-5)


def test_bundled_model_on_a_generated_scene(pipeline, tmp_path):
    from graspkit.data.generate import GenerateConfig, generate_dataset

    generate_dataset(
        GenerateConfig(
            output_dir=str(tmp_path),
            n_scenes=1,
            views=1,
            seed=99,
            layout="clutter",
            render={"spp": 4},
            grasps={"n_samples": 60},
            progress=False,
        )
    )
    batch = collate_grasp_scenes([GraspSceneDataset(tmp_path)[0]])
    _check_grasps(pipeline.predict(batch), batch)


def test_main_command_writes_overlay_and_grasps(tmp_path):
    out = tmp_path / "demo"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "graspkit.cli",
            "infer",
            "checkpoint=bundled",
            "scene=bundled",
            f"output_dir={out}",
            f"hydra.run.dir={tmp_path / 'run'}",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    for name in ("grasps.npz", "grasps.json", "overlay.png", "scene.glb", "summary.json"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["num_grasps"] > 0


def test_bundled_no_normals_model_is_the_ablation():
    from graspkit.bundled import resolve
    from graspkit.core.errors import GraspkitError
    from graspkit.eval.methods import build_method

    path = bundled_model_dir("model_no_normals")
    assert resolve("bundled", "model_no_normals") == str(path)
    p = load_pipeline(path)
    assert not getattr(p.normal_source, "produces", ())  # normal_source=none
    assert "n_x" in p.head.field_names and p.head.in_chans == 3  # the head regresses n_x from RGB
    m = build_method("monograsp_no_normals", {"checkpoint": "bundled"})
    assert m.consumes == ("rgb",)
    ds = GraspSceneDataset(bundled_scene_dir().parent)
    batch = collate_grasp_scenes([ds[0]])
    assert _check_grasps(p.predict(batch), batch) > 0
    with pytest.raises(GraspkitError, match="no bundled model 'nope'"):
        bundled_model_dir("nope")


def test_bundled_model_reads_normals_and_regresses_n_x(pipeline):
    """The bundled model with normals feeds the learned normals to its head as input channels
    (closing_direction=false) and takes n_x from the head, not as minus the normal at p."""
    from graspkit.components.crops import sample_at_pixels

    assert "normals" in pipeline.normal_source.produces and pipeline.normal_source.closing_direction is False
    assert pipeline.normal_source.provides == () and "closing_direction" not in pipeline.provided_by_role
    assert "n_x" in pipeline.head.field_names and pipeline.head.in_chans == 6
    ds = GraspSceneDataset(bundled_scene_dir().parent)
    batch = collate_grasp_scenes([ds[0]])
    kp = batch["keypoints"][0][batch["keypoint_mask"][0]]
    bi = torch.zeros(len(kp), dtype=torch.long)
    with torch.no_grad():
        normal_out = pipeline.normal_maps(batch)
        fields, head_out = pipeline.keypoint_fields(batch, kp, bi, normal_out=normal_out)
        minus_normal = -torch.nn.functional.normalize(sample_at_pixels(normal_out["normals"], kp, bi), dim=-1)
    torch.testing.assert_close(fields["n_x"], head_out["n_x"])
    assert (fields["n_x"] - minus_normal).norm(dim=-1).median() > 0.05


@pytest.mark.parametrize("which", ["model", "model_no_normals"])
def test_bundled_models_approach_from_the_camera_side(which):
    """Both bundled models were trained with mirror-symmetric angles and decode with
    approach_side=camera: every predicted grasp approaches at least as much along the camera's
    optical axis as its mirror about the closing axis (phi -> pi - phi)."""
    from graspkit.pipeline.pipeline import context_from_batch

    p = load_pipeline(bundled_model_dir(which))
    assert p.approach_side == "camera" and p.head.mirror_angles
    ds = GraspSceneDataset(bundled_scene_dir().parent)
    batch = collate_grasp_scenes([ds[0]])
    pred = p.predict(batch)
    g, f = pred.grasps[0], {k: v.numpy() for k, v in pred.fields[0].items()}
    assert len(g) > 0
    ctx = context_from_batch(batch, 0, p.gripper)
    z_cam = np.asarray(ctx.T_base_from_cam)[:3, 2]
    mirror = p.representation.decode({**f, "phi": np.pi - f["phi"]}, ctx)
    assert np.all(np.asarray(g.approach) @ z_cam >= np.asarray(mirror.approach) @ z_cam - 1e-9)


@pytest.mark.parametrize("which", ["model", "model_no_normals"])
def test_bundled_models_read_contact_depth_from_their_contact_map(which):
    """Both bundled heads have a contact map (contact_depth): the depth of a detection is the
    contact map read at its keypoint, not the dense map (which the depth check reads), and the
    two differ (the contact map was fine-tuned at the labelled contacts)."""
    from graspkit.components.dense import CONTACT_SUFFIX, plane_depth_at_keypoints

    p = load_pipeline(bundled_model_dir(which))
    assert p.head.contact_depth
    batch = collate_grasp_scenes([GraspSceneDataset(bundled_scene_dir().parent)[0]])
    pred = p.predict(batch)
    kp = pred.keypoints[0]
    idx = torch.zeros(len(kp), dtype=torch.long)
    with torch.no_grad():
        out = p.dense_maps(batch)
        at = plane_depth_at_keypoints(batch, kp, idx, height=p.table_height)
        contact = p.head.at_pixels(out, kp, idx, at, fields=("d",))["d"]
        dense = p.head.at_pixels({"d": out["d"]}, kp, idx, at, fields=("d",))["d"]
    assert "d" + CONTACT_SUFFIX in out
    torch.testing.assert_close(pred.fields[0]["d"].to(contact.dtype), contact, atol=1e-5, rtol=1e-5)
    assert float((contact - dense).abs().max()) > 1e-3
