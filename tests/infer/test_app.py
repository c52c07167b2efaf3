"""``graspkit infer`` end to end on a generated scene (oracle pipeline), the batch function API,
image inputs, stage timing, and typed errors for bad inputs."""

from __future__ import annotations

import io
import json
import sys

import numpy as np
import pytest
import torch
import trimesh
from PIL import Image

from graspkit.config import compose_config, validate_config
from graspkit.core import se3
from graspkit.core.errors import ConfigError
from graspkit.core.grasps import GraspSet, grasp_pose_errors
from graspkit.data.format import SceneFormatError, load_scene
from graspkit.infer import exports as ex
from graspkit.infer.app import (
    OUTPUT_FILES,
    InferConfig,
    InferenceInput,
    InferInputError,
    build_pipeline,
    infer,
    infer_task,
    load_image_input,
    load_scene_input,
    make_batch,
    write_outputs,
)
from graspkit.infer.timing import STAGES, timed_predict

SMALL = ["crop.radius=12", "crop.size=32"]
ORACLE = ["detector=oracle", "normal_source=oracle", "top_k=500", *SMALL]  # every valid keypoint


def _compose(*overrides):
    return compose_config("infer", list(overrides))


def test_end_to_end_oracle_scene(scene_dir, tmp_path, capsys):
    out = tmp_path / "run"
    n = infer_task(_compose(f"scene={scene_dir}", "view=0", f"output_dir={out}", *ORACLE))
    line = capsys.readouterr().out.strip()
    assert line.startswith("infer scene_000000 view 0:") and f"{n} grasps" in line and "\n" not in line
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES.values())

    view = load_scene(scene_dir).view(0)
    n_valid = int(view.keypoints.valid.sum())
    grasps = ex.load_grasps_npz(out / "grasps.npz")  # validated GraspSet: rigid poses, finite, widths >= 0
    assert grasps.frame == "base" and len(grasps) == n == n_valid > 0
    assert np.all((grasps.widths >= 0) & (grasps.widths <= grasps.gripper.max_width))
    np.testing.assert_allclose(np.linalg.det(grasps.rotations), 1.0, atol=1e-9)
    # MonoGraspNet geometry: the visible contact P1 projects onto its (oracle) keypoint and the
    # gripper approaches the table from above (n_z . n < 0)
    T_cam_from_base = se3.pose_inverse(view.T_base_from_cam)
    p1_cam = se3.transform_points(T_cam_from_base, grasps.contacts[:, 0])
    np.testing.assert_allclose(view.intrinsics.project(p1_cam), view.keypoints.pixels[view.keypoints.valid], atol=1e-6)
    assert np.all(grasps.approach @ view.platform_normal < 0)

    summary = json.loads((out / "summary.json").read_text())
    assert summary["num_grasps"] == n and summary["files"]["graspnet"]["frame"] == "camera"
    assert set(summary["latency_ms"]) == set(STAGES) and all(v >= 0 for v in summary["latency_ms"].values())
    assert summary["config"]["detector"]["name"] == "oracle"

    # the GraspNet file is in the camera frame and agrees with the npz
    gn = ex.load_graspnet(out / "grasps_graspnet.npy", "camera").grasps.transformed(view.T_base_from_cam, "base")
    dt, dr, dw = grasp_pose_errors(gn, grasps, symmetric=False)
    assert dt.max() < 1e-9 and dr.max() < 1e-9 and dw.max() == 0
    ac, _ = ex.load_acronym(out / "grasps_acronym.npz")
    np.testing.assert_array_equal(ac.poses, grasps.poses)
    np.testing.assert_array_equal(ex.load_grasps_json(out / "grasps.json").poses, grasps.poses)

    glb = trimesh.load(io.BytesIO((out / "scene.glb").read_bytes()), file_type="glb", force="scene")
    nodes = glb.graph.nodes_geometry
    assert sum(name.startswith("grasp_") for name in nodes) == n
    assert "table" in nodes and sum(name.startswith("object_") for name in nodes) == len(load_scene(scene_dir).objects)
    overlay = Image.open(out / "overlay.png")
    assert overlay.size[0] == 4 * view.intrinsics.width


def test_batch_api_matches_single_images(scene_dir, oracle_pipeline, tmp_path):
    full = load_scene_input(scene_dir, 0)
    cam = (full.rgb, full.intrinsics, full.T_base_from_cam)
    single = InferenceInput(*cam, maps=full.maps, keypoints=full.keypoints[:10])
    other = InferenceInput(
        rgb=single.rgb[:, ::-1].copy(),  # a different image of the same size, half the keypoints
        intrinsics=single.intrinsics,
        T_base_from_cam=single.T_base_from_cam,
        maps=single.maps,
        keypoints=full.keypoints[1:12:2],
        name="flipped",
    )
    [a] = infer(oracle_pipeline, [single])
    [b] = infer(oracle_pipeline, [other])
    both = infer(oracle_pipeline, [single, other])
    assert [r.batch_size for r in both] == [2, 2]
    for one, batched in ((a, both[0]), (b, both[1])):
        assert len(one.grasps) == len(batched.grasps) == len(one.keypoints)
        np.testing.assert_allclose(batched.grasps.poses, one.grasps.poses, atol=1e-5)
        np.testing.assert_allclose(batched.grasps.widths, one.grasps.widths, atol=1e-6)
    paths = write_outputs(both[1], tmp_path)
    assert ex.load_grasps_npz(paths["grasps_npz"]).frame == "base"


def test_only_consumed_maps_are_batched(scene_dir, oracle_pipeline):
    inp = load_scene_input(scene_dir, 0)
    batch = make_batch([inp], {"normals": "normal_source", "keypoints": "detector"})
    assert "depth" not in batch and "sensor_depth" not in batch
    assert batch["normals"].shape == (1, 3, 64, 96) and batch["normal_valid"].dtype == torch.bool
    assert batch["keypoint_mask"].sum() == len(inp.keypoints)
    with_depth = make_batch([inp], {"depth": "normal_source"})
    assert with_depth["depth"].shape == (1, 1, 64, 96) and "normals" not in with_depth
    with pytest.raises(InferInputError, match="keypoints"):
        make_batch([InferenceInput(inp.rgb, inp.intrinsics, inp.T_base_from_cam)], {"keypoints": "detector"})


def test_timed_predict_restores_the_pipeline(scene_dir, oracle_pipeline):
    batch = make_batch([load_scene_input(scene_dir, 0)], {"normals": "normal_source", "keypoints": "detector"})
    pred, ms = timed_predict(oracle_pipeline, batch)
    assert tuple(ms) == STAGES and ms["total"] >= ms["detector"] + ms["normal_source"] + ms["crops_head"] - 1e-9
    assert ms["crops_head"] > 0 and len(pred.grasps) == 1
    assert "detect" not in vars(oracle_pipeline.detector) and "normal_maps" not in vars(oracle_pipeline)
    assert "keypoint_fields" not in vars(oracle_pipeline)


def test_image_input_with_depth_and_heatmap_detector(scene_dir, tmp_path, capsys):
    view = load_scene(scene_dir).view(0)
    Image.fromarray(view.rgb).save(tmp_path / "rgb.png")
    np.save(tmp_path / "T.npy", view.T_base_from_cam)
    np.save(tmp_path / "depth.npy", view.depth)
    k = view.intrinsics
    out = tmp_path / "run"
    n = infer_task(
        _compose(
            f"image={tmp_path / 'rgb.png'}",
            f"intrinsics=[{k.fx},{k.fy},{k.cx},{k.cy},{k.width},{k.height}]",
            f"T_base_from_cam={tmp_path / 'T.npy'}",
            f"depth={tmp_path / 'depth.npy'}",
            "normal_source=from_depth",
            "score_threshold=0.0",
            "top_k=5",
            f"output_dir={out}",
            *SMALL,
        )
    )
    assert "rgb.png" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert n == summary["num_grasps"] and summary["num_detections"] == 5
    glb = trimesh.load(io.BytesIO((out / "scene.glb").read_bytes()), file_type="glb", force="scene")
    assert "points" in glb.graph.nodes_geometry  # the back-projected depth
    # the same camera as a nested list gives the same input
    listed = load_image_input(
        tmp_path / "rgb.png", [k.fx, k.fy, k.cx, k.cy, k.width, k.height], view.T_base_from_cam.tolist()
    )
    np.testing.assert_array_equal(listed.rgb, view.rgb)
    assert listed.intrinsics == k


# ------------------------------------------------------------------------------ bad inputs
def test_missing_scene_and_view(scene_dir, tmp_path):
    cfg = _compose(f"scene={tmp_path / 'nope'}", f"output_dir={tmp_path}", *ORACLE)
    with pytest.raises(SceneFormatError, match="no such scene folder"):
        infer_task(cfg)
    with pytest.raises(InferInputError, match="view"):
        load_scene_input(scene_dir, 7)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["intrinsics=[0,500,48,32,96,64]"], "intrinsics"),
        (["intrinsics=[500,500,48]"], "intrinsics"),
        (["intrinsics=[500,500,48,32]"], r"intrinsics.*append the image width and height"),
        (["intrinsics=[500,500,48,.nan,96,64]"], "intrinsics"),
        (["intrinsics=[500,500,48,32,96.5,64]"], "intrinsics"),
        (["T_base_from_cam=[[1,0,0,0],[0,1,0,0],[0,0,2,0],[0,0,0,1]]"], "T_base_from_cam"),
        (["T_base_from_cam=null"], "T_base_from_cam"),
        (["scene=somewhere"], "exactly one input"),
        (["device=potato"], "device"),
        (["head.options.backbone=resnet34"], "head.options.backbone"),
        (["top_k=0"], "top_k"),
        (["detector.name=nonexistent"], "nonexistent"),
    ],
)
def test_bad_configs_raise_config_errors(overrides, message, tmp_path):
    base = {
        "image=rgb.png",
        "intrinsics=[500,500,48,32,96,64]",
        "T_base_from_cam=[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]",
    }
    keys = {o.split("=")[0] for o in overrides}
    cfg = [o for o in base if o.split("=")[0] not in keys] + overrides
    with pytest.raises(ConfigError, match=message):
        infer_task(_compose(*cfg, f"output_dir={tmp_path}"))


def test_bad_image_inputs(scene_dir, tmp_path):
    good_T = np.eye(4).tolist()
    with pytest.raises(InferInputError, match="does not exist"):
        load_image_input(tmp_path / "missing.png", [500, 500, 48, 32, 96, 64], good_T)
    (tmp_path / "junk.png").write_bytes(b"not a png")
    with pytest.raises(InferInputError, match="not a readable image"):
        load_image_input(tmp_path / "junk.png", [500, 500, 48, 32, 96, 64], good_T)
    Image.fromarray(np.zeros((64, 96, 3), np.uint8)).save(tmp_path / "rgb.png")
    with pytest.raises(ConfigError, match="intrinsics"):
        load_image_input(tmp_path / "rgb.png", [-1, 500, 48, 32, 96, 64], good_T)
    np.save(tmp_path / "depth.npy", np.zeros((10, 10), np.float32))
    with pytest.raises(InferInputError, match="shape"):
        load_image_input(tmp_path / "rgb.png", [500, 500, 48, 32, 96, 64], good_T, depth=tmp_path / "depth.npy")
    # an oracle detector has no keypoints to read on a plain image
    image = [f"image={tmp_path / 'rgb.png'}", "intrinsics=[500,500,48,32,96,64]", f"T_base_from_cam={good_T}"]
    cfg = _compose(*image, f"output_dir={tmp_path}", *ORACLE)
    with pytest.raises(InferInputError, match="keypoints"):
        infer_task(cfg)


def test_output_dir_and_checkpoint_errors(scene_dir, tmp_path, monkeypatch):
    with pytest.raises(ConfigError, match="output_dir"):
        infer_task(_compose(f"scene={scene_dir}", *ORACLE))  # compose API: no Hydra run directory
    conf = validate_config(InferConfig, _compose(f"scene={scene_dir}", f"checkpoint={tmp_path / 'none'}", *ORACLE))
    with pytest.raises(InferInputError, match="not a directory"):
        build_pipeline(conf)
    # inference does not depend on training: the bundled model loads without graspkit.train
    monkeypatch.setitem(sys.modules, "graspkit.train", None)
    monkeypatch.setitem(sys.modules, "graspkit.train.checkpoint", None)
    conf = validate_config(InferConfig, _compose(f"scene={scene_dir}", "checkpoint=bundled", *ORACLE))
    assert build_pipeline(conf).detector is not None
    for side in ("predicted", "camera"):  # an explicit approach_side overrides the checkpoint's
        conf = validate_config(InferConfig, _compose(f"scene={scene_dir}", "checkpoint=bundled",
                                                     f"approach_side={side}", *ORACLE))  # fmt: skip
        assert build_pipeline(conf).approach_side == side


def test_input_validation():
    from graspkit.core.camera import CameraIntrinsics
    from graspkit.core.errors import FieldError, NotARotationError, ShapeError

    cam = CameraIntrinsics(fx=50.0, fy=50.0, cx=4.0, cy=3.0, width=8, height=6)
    rgb = np.zeros((6, 8, 3), np.uint8)
    with pytest.raises(ShapeError, match="rgb"):
        InferenceInput(rgb[:5], cam, np.eye(4))
    bad_T = np.eye(4)
    bad_T[0, 0] = -1.0
    with pytest.raises(NotARotationError):
        InferenceInput(rgb, cam, bad_T)
    with pytest.raises(FieldError, match="unknown key"):
        InferenceInput(rgb, cam, np.eye(4), maps={"dept": np.zeros((6, 8))})
    with pytest.raises(FieldError, match="negative"):
        InferenceInput(rgb, cam, np.eye(4), maps={"depth": -np.ones((6, 8))})
    with pytest.raises(InferInputError, match="one size"):
        make_batch(
            [
                InferenceInput(rgb, cam, np.eye(4)),
                InferenceInput(np.zeros((12, 16, 3), np.uint8), cam.scaled(2.0), np.eye(4)),
            ]
        )
    assert isinstance(GraspSet, type)


def test_checkpoint_pipeline_gives_the_saved_pipelines_grasps(scene_dir, oracle_pipeline, oracle_config, tmp_path):
    ckpt = pytest.importorskip("graspkit.train.checkpoint")
    model = tmp_path / "model"
    doc = ckpt.config_document(oracle_config.model_dump(mode="json"), None)
    ckpt.save_model(model, oracle_pipeline, doc)
    out = tmp_path / "run"
    # the config groups say heatmap/learned: with checkpoint= the saved (oracle) pipeline is used
    n = infer_task(_compose(f"scene={scene_dir}", f"checkpoint={model}", f"output_dir={out}", *SMALL))
    [ref] = infer(oracle_pipeline, [load_scene_input(scene_dir, 0)])
    got = ex.load_grasps_npz(out / "grasps.npz")
    assert n == len(ref.grasps) == len(got)
    np.testing.assert_allclose(got.poses, ref.grasps.poses, atol=1e-6)
    np.testing.assert_allclose(got.widths, ref.grasps.widths, atol=1e-7)


def test_timed_predict_counts_a_dense_head_pass_once_in_crops_head(scene_dir):
    # the dense head's one pass over the image runs in pipeline.dense_maps, before the maps are
    # read at the keypoints: it belongs to crops_head, not to decode, and is counted once
    import time

    import graspkit
    from graspkit.components.dense import DenseFieldHead
    from graspkit.pipeline import GraspPipeline
    from graspkit.registry import get_registry

    rep = graspkit.get_representation("monograsp")
    reg = get_registry()
    head = DenseFieldHead([f for f in rep.fields if f.name != "p"], max_width=0.08, backbone="test_resnet",
                          neck_channels=8, head_channels=8)  # fmt: skip
    forward = head.forward

    def slow_forward(*args, **kwargs):
        time.sleep(0.4)
        return forward(*args, **kwargs)

    head.forward = slow_forward
    p = GraspPipeline(rep, reg.create("detector", "oracle"), reg.create("normal_source", "none"), head).eval()
    batch = make_batch([load_scene_input(scene_dir, 0)], {"keypoints": "detector"})
    _, ms = timed_predict(p, batch)
    assert 400.0 <= ms["crops_head"] < 800.0  # one pass (nested calls would count it twice)
    assert ms["decode"] < ms["crops_head"]
    assert "dense_maps" not in vars(p)
