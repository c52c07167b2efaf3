"""A third-party representation with its own field names trains and predicts through the same
pipeline (the example plugin's ``keypoint_depth``: MonoGraspNet's parameters, renamed)."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
from graspkit.registry import get_registry
from graspkit.train.checkpoint import load_pipeline
from graspkit.train.trainer import run_training

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "quaternion_repr"


@pytest.fixture
def example_plugin():
    if str(EXAMPLE) not in sys.path:
        sys.path.insert(0, str(EXAMPLE))
    module = importlib.import_module("graspkit_quaternion_example.plugin")
    with get_registry().plugin(module, "quaternion_example"):
        yield


def test_renamed_representation_trains_and_predicts(example_plugin, tmp_path, tiny_config, tiny_root):
    conf = tiny_config(
        tmp_path, "representation=keypoint_depth", "detector=oracle", "normal_source=oracle", "top_k=500",
        "score_threshold=0.0",
    )  # fmt: skip
    result = run_training(conf, tmp_path)
    assert result.stages["dwa"]["status"] == "trained"
    # the held-out metrics find the depth / width / angle fields by role, under their own names
    overall = result.metrics["metrics"]["overall"]
    assert all(overall[m] is not None for m in ("depth_rmse_m", "width_err_mm", "angle_err_deg", "n_x_err_deg"))
    pipe = load_pipeline(tmp_path)
    # the detector covers 'uv' and the normal source 'closing' by role; the head regresses the rest
    assert pipe.provided_by_role == {"keypoint": "uv", "closing_direction": "closing"}
    assert set(pipe.head.field_names) == {"z", "opening", "tilt"}
    rep = pipe.representation
    ds = GraspSceneDataset(tiny_root, representation=rep)
    batch = collate_grasp_scenes([ds[0]])
    pred = pipe.predict(batch)
    f = pred.fields[0]
    assert set(f) == {"uv", "closing", "z", "opening", "tilt"}
    n_valid = int(batch["keypoint_mask"][0].sum())
    kept = len(pred.grasps[0])
    assert kept + sum(pred.dropped[0].values()) == n_valid > 0
    # oracle keypoints: uv of every kept detection is a ground-truth keypoint
    gt_kp = batch["keypoints"][0][batch["keypoint_mask"][0]].double().numpy()
    dist = np.linalg.norm(f["uv"].numpy()[:, None] - gt_kp[None], axis=-1)
    assert kept > 0 and dist.min(axis=1).max() < 1e-3
    assert torch.all((f["opening"] > 0) & (f["opening"] < 0.08))
    assert torch.all((f["tilt"] >= 0) & (f["tilt"] <= np.pi))
    assert pred.grasps[0].frame == "base"
