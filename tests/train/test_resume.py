"""Interrupted runs resume exactly; runs are reproducible from their seed."""

from __future__ import annotations

import json

import pytest
import torch

from graspkit.train.checkpoint import Checkpointer, load_weights
from graspkit.train.trainer import run_training

EPOCHS = ("train.detector.epochs=2", "train.normals.epochs=1", "train.dwa.epochs=2")


def _weights(out):
    return load_weights(out / "model" / "weights.safetensors")


def _equal(a, b, prefix=""):
    keys = [k for k in a if k.startswith(prefix)]
    return bool(keys) and set(a) == set(b) and all(torch.equal(a[k], b[k]) for k in keys)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, tiny_config):
    out = tmp_path_factory.mktemp("resume") / "full"
    return out, run_training(tiny_config(out, *EPOCHS), out)


def test_interrupt_and_resume_equals_the_uninterrupted_run(tmp_path, tiny_config, uninterrupted):
    full_dir, full = uninterrupted
    assert full.completed
    out = tmp_path / "run"
    # 1) stop in the middle of the detector's second epoch (2 batches per epoch: steps 1-2, then 3)
    first = run_training(tiny_config(out, *EPOCHS, "train.max_steps=3"), out)
    assert not first.completed and first.metrics is None and first.objective == float("inf")
    assert first.position.as_dict() == {"stage": 0, "epoch": 1, "batch": 1, "global_step": 3}
    assert not (out / "model").exists() and not (out / "metrics.json").exists()
    ckpts = Checkpointer(out / "checkpoints")
    state = ckpts.load_state(ckpts.latest())
    assert state["stage_name"] == "detector" and state["position"]["global_step"] == 3
    assert {int(s["step"]) for s in state["optimizer"]["state"].values()} == {3}  # Adam's step counters
    # pretend the run died before writing its last checkpoint: resume from the epoch-1 one (step 2),
    # so step 3 is trained -- and logged -- a second time
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert (out / "checkpoints" / "step_000000002").is_dir()
    latest["name"] = "step_000000002"
    (out / "checkpoints" / "latest.json").write_text(json.dumps(latest))
    # 2) resume, stop again inside the DWA stage's first epoch
    dwa_start = full.stages["detector"]["steps"] + full.stages["normals"]["steps"]
    second = run_training(tiny_config(out, *EPOCHS, "resume=true", f"train.max_steps={dwa_start + 2}"), out)
    assert not second.completed and second.position.stage == 2 and second.position.global_step >= dwa_start + 2
    state = ckpts.load_state(ckpts.latest())
    assert state["stage_name"] == "dwa" and state["optimizer"] is not None
    # 3) resume to the end
    third = run_training(tiny_config(out, *EPOCHS, "resume=true"), out)
    assert third.completed and third.position == full.position
    assert _equal(_weights(out), _weights(full_dir))  # bit-identical weights
    assert third.metrics == full.metrics and third.objective == full.objective
    for name in ("detector", "normals", "dwa"):
        for key in ("steps", "items", "epochs", "train_loss", "val_loss"):
            assert third.stages[name][key] == full.stages[name][key], (name, key)
    # TensorBoard: the re-run step replaced the stale event (purge on resume), nothing is duplicated
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(out / "tensorboard"))
    acc.Reload()
    ref = EventAccumulator(str(full_dir / "tensorboard"))
    ref.Reload()
    for tag in ("train/detector/loss", "train/dwa/loss", "epoch/normals/train_loss"):
        got = [(e.step, e.value) for e in acc.Scalars(tag)]
        assert got == [(e.step, e.value) for e in ref.Scalars(tag)], tag


def test_seeds_and_stage_identity(tmp_path, tiny_config, uninterrupted):
    """Same seed, same detector weights (the random streams depend on the stage, not on which other
    stages run); another seed, other weights."""
    full_dir, _ = uninterrupted
    same = run_training(tiny_config(tmp_path / "same", *EPOCHS, "train.stages=[detector]"), tmp_path / "same")
    other = run_training(
        tiny_config(tmp_path / "other", *EPOCHS, "train.stages=[detector]", "seed=1"), tmp_path / "other"
    )
    assert same.completed and other.completed
    full_w = _weights(full_dir)
    assert _equal(_weights(tmp_path / "same"), full_w, "detector.")
    assert not _equal(_weights(tmp_path / "other"), full_w, "detector.")
    # components a run does not train are saved exactly as initialised from the seed
    from graspkit.pipeline import GraspPipeline

    torch.manual_seed(0)
    init = GraspPipeline.from_config(tiny_config(None).pipeline_config()).state_dict()
    assert _equal(_weights(tmp_path / "same"), init, "head.")
    assert _equal(_weights(tmp_path / "same"), init, "normal_source.")
    assert not _equal(full_w, init, "head.")  # (the full run trained it)
