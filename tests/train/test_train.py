"""A tiny end-to-end training of every stage: outputs, checkpoints, TensorBoard, the loadable pipeline."""

from __future__ import annotations

import json
import math
import shutil

import pytest
import torch

from graspkit.core.errors import ConfigError
from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
from graspkit.eval.metrics import CLASS_NAMES, METRIC_NAMES
from graspkit.train.checkpoint import Checkpointer, CheckpointError, load_pipeline, load_weights, stamp_checkpoint
from graspkit.train.trainer import run_training


@pytest.fixture(scope="module")
def run(tmp_path_factory, tiny_config):
    out = tmp_path_factory.mktemp("e2e") / "run"
    conf = tiny_config(out, "train.keep_checkpoints=2")
    return out, conf, run_training(conf, out, overrides=["a=1"])


def test_outputs(run, tiny_root):
    out, conf, result = run
    assert result.completed and result.position.stage == 3
    for rel in ("config.json", "model/weights.safetensors", "model/config.json", "metrics.json", "metrics.md",
                "checkpoints/latest.json"):  # fmt: skip
        assert (out / rel).is_file(), rel
    assert list((out / "tensorboard").glob("events.out.tfevents.*"))
    assert len(list((out / "checkpoints").glob("step_*"))) == 2  # older ones pruned
    n_images = len(GraspSceneDataset(tiny_root))
    for name in ("detector", "normals"):
        s = result.stages[name]
        assert s["status"] == "trained" and s["steps"] == math.ceil(n_images / 2) and s["items"] == n_images
        assert s["unit"] == "images" and s["items_per_s"] > 0 and s["train_loss"] is not None
    dwa = result.stages["dwa"]
    n_kp = sum(int(GraspSceneDataset(tiny_root)[i]["keypoints"].shape[0]) for i in range(n_images))
    assert dwa["status"] == "trained" and dwa["unit"] == "crops" and dwa["items"] + dwa["skipped_items"] == n_kp
    assert result.position.global_step == sum(result.stages[s]["steps"] for s in ("detector", "normals", "dwa"))

    doc = json.loads((out / "metrics.json").read_text())
    assert doc["classes"] == list(CLASS_NAMES) and doc["n_images"] == n_images
    assert set(METRIC_NAMES) <= set(doc["metrics"]["overall"])
    assert doc["overrides"] == ["a=1"] and doc["objective"]["name"] == "depth_rmse_m"
    assert result.objective == doc["metrics"]["overall"]["depth_rmse_m"] and math.isfinite(result.objective)
    assert "| overall |" in (out / "metrics.md").read_text()
    saved = json.loads((out / "config.json").read_text())
    assert saved["train"]["seed"] == conf.seed and saved["pipeline"]["backbone"]["name"] == conf.backbone.name


def test_loaded_pipeline_predicts_base_frame_grasps(run, tiny_root):
    out, _, _ = run
    pipeline = load_pipeline(out)
    assert not pipeline.training
    ds = GraspSceneDataset(tiny_root)
    batch = collate_grasp_scenes([ds[0], ds[1]])
    pipeline.score_threshold = 0.0  # a 1-epoch detector: take its top-k peaks whatever their score
    pred = pipeline.predict(batch)
    assert len(pred.grasps) == 2
    width = pipeline.gripper.max_width
    for grasps, kps, dropped in zip(pred.grasps, pred.keypoints, pred.dropped):
        assert grasps.frame == "base" and len(grasps) == len(kps) > 0
        w = torch.as_tensor(grasps.widths)
        assert bool(((w >= 0) & (w <= width)).all())
        assert set(dropped) <= {"degenerate", "no_normal"}
        assert dropped.get("no_normal", 0) == 0  # learned normals are unit everywhere
    # the model directory, the run directory and the last checkpoint hold the same weights
    final = load_weights(out / "model" / "weights.safetensors")
    last = load_weights(Checkpointer(out / "checkpoints").latest() / "weights.safetensors")
    state = pipeline.state_dict()
    assert set(final) == set(state) and all(torch.equal(final[k], state[k]) for k in final)
    assert all(torch.equal(final[k], last[k]) for k in final)


def test_loading_is_strict(run, tmp_path):
    out, _, _ = run
    bad = tmp_path / "model"
    shutil.copytree(out / "model", bad)
    from safetensors.torch import save_file

    w = load_weights(bad / "weights.safetensors")
    w.pop(next(k for k in w if k.endswith(".weight")))  # (BatchNorm fills in a missing num_batches_tracked)
    save_file(w, str(bad / "weights.safetensors"))
    with pytest.raises(CheckpointError, match=r"weights\.safetensors: sha256 mismatch"):
        load_pipeline(bad)  # the digest catches the edit first
    stamp_checkpoint(bad)  # taken on trust: now the strict key check must catch it
    with pytest.raises(CheckpointError, match="Missing key"):
        load_pipeline(bad)
    (bad / "config.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(CheckpointError, match="not a graspkit-pipeline"):
        load_pipeline(bad)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(CheckpointError, match="no weights"):
        load_pipeline(empty)


def test_tensorboard_scalars(run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out, _, result = run
    acc = EventAccumulator(str(out / "tensorboard"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for stage in ("detector", "normals", "dwa"):
        assert {
            f"train/{stage}/loss",
            f"train/{stage}/lr",
            f"epoch/{stage}/train_loss",
            f"epoch/{stage}/val_loss",
        } <= tags
    assert {"train/dwa/loss_d", "train/dwa/loss_w", "train/dwa/loss_phi", "eval/overall/depth_rmse_m"} <= tags
    steps = [e.step for e in acc.Scalars("train/detector/loss")]
    assert steps == list(range(1, result.stages["detector"]["steps"] + 1))


def test_output_dir_with_checkpoints_needs_resume(run):
    out, conf, _ = run
    with pytest.raises(ConfigError, match="resume=true"):
        run_training(conf, out)


def test_resume_refuses_a_different_config(run):
    out, conf, _ = run
    changed = conf.model_copy(update={"resume": True, "seed": 1})
    with pytest.raises(ConfigError, match="seed"):
        run_training(changed, out)


def test_resuming_a_finished_run_only_evaluates(run, tmp_path):
    out, conf, result = run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    again = run_training(conf.model_copy(update={"resume": True}), copy)
    assert again.completed and again.position == result.position
    assert again.metrics == result.metrics and again.objective == result.objective


def test_oracle_detector_without_normals(tmp_path, tiny_config):
    """Nothing to train for the detector and the normal source: both stages are skipped; the head
    regresses n_x from 3-channel crops; detection is perfect with the oracle."""
    conf = tiny_config(tmp_path, "detector=oracle", "normal_source=none", "top_k=500", "score_threshold=0.0")
    result = run_training(conf, tmp_path)
    assert result.stages["detector"]["status"] == "skipped" and result.stages["normals"]["status"] == "skipped"
    assert result.stages["dwa"]["status"] == "trained"
    m = result.metrics["metrics"]["overall"]
    assert m["kp_precision"] == m["kp_recall"] == 1.0
    assert m["normal_err_deg"] is None and m["n_x_err_deg"] is not None
    assert load_pipeline(tmp_path).head.in_chans == 3


def test_crop_size_the_head_cannot_take(tmp_path, tiny_config):
    conf = tiny_config(tmp_path, "backbone=convnext_atto", "crop.size=8")
    with pytest.raises(ConfigError, match=r"crop\.size=8"):
        run_training(conf, tmp_path)
