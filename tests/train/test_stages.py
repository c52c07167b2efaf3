"""Training stages on one batch (overfitting), DWA chunking, epoch orders, seeds and RNG state."""

from __future__ import annotations

import itertools
import random

import numpy as np
import pytest
import torch

from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
from graspkit.pipeline import GraspPipeline
from graspkit.train import runtime as rt
from graspkit.train.stages import DWAStage, make_stage


@pytest.fixture(scope="module")
def batch(tiny_root):
    ds = GraspSceneDataset(tiny_root)
    return collate_grasp_scenes([ds[0], ds[1]])


def _pipeline(conf):
    torch.manual_seed(0)
    return GraspPipeline.from_config(conf.pipeline_config())


def _overfit(stage, batch, steps, lr):
    module = stage.module
    stage.pipeline.eval()
    module.train()
    opt = torch.optim.Adam(module.parameters(), lr=lr)
    logs = []
    for _ in range(steps):
        for loss, log, _n in stage.losses(batch, module, torch.Generator().manual_seed(0)):
            opt.zero_grad()
            loss.backward()
            opt.step()
            logs.append({k: float(v) for k, v in log.items()})
    return logs


def test_detector_overfits_one_batch(tiny_config, batch):
    conf = tiny_config(None)
    stage = make_stage("detector", _pipeline(conf), conf)
    logs = _overfit(stage, batch, 40, 3e-3)
    assert logs[-1]["loss"] < logs[0]["loss"] / 20


def test_normals_overfit_one_batch(tiny_config, batch):
    conf = tiny_config(None)
    stage = make_stage("normals", _pipeline(conf), conf)

    def mean_error_deg():
        with torch.no_grad():
            n = stage.module.predict({"image": batch["image"]})["normals"]
        valid = batch["normal_valid"][:, 0]
        cos = (n * batch["normals"]).sum(1)[valid].clamp(-1, 1)
        return float(torch.rad2deg(torch.acos(cos)).mean())

    before = mean_error_deg()
    logs = _overfit(stage, batch, 40, 3e-3)
    # the NLL can be negative: compare the angular error it is meant to reduce, and the loss drop
    assert mean_error_deg() < before / 5
    assert logs[-1]["loss"] < logs[0]["loss"] - 1.0


def _distinct_keypoints(batch):
    """Keep one keypoint per pixel: several grasps share a contact (approach rotations about the
    contact axis), i.e. the same crop with different angles, which no regressor can fit."""
    b = dict(batch)
    mask = batch["keypoint_mask"].clone()
    for i in range(mask.shape[0]):
        seen = set()
        for k in torch.nonzero(mask[i]).flatten().tolist():
            key = tuple(batch["keypoints"][i, k].tolist())
            mask[i, k] = key not in seen
            seen.add(key)
    b["keypoint_mask"] = mask
    return b


@pytest.mark.parametrize("normal_source", ["learned", "none"])
def test_dwa_overfits_distinct_keypoints(tiny_config, batch, normal_source):
    conf = tiny_config(None, f"normal_source={normal_source}", "train.dwa.batch_size=64")
    pipeline = _pipeline(conf)
    stage = make_stage("dwa", pipeline, conf)
    expected = {"d", "w", "phi"} | ({"n_x"} if normal_source == "none" else set())
    assert set(stage.module.field_names) == expected
    assert stage.crop_maps(batch).shape[1] == (6 if normal_source == "learned" else 3)
    b = _distinct_keypoints(batch)
    assert stage.n_steps(b) == 1 and int(b["keypoint_mask"].sum()) > 5
    logs = _overfit(stage, b, 50, 3e-3)
    assert logs[-1]["loss"] < logs[0]["loss"] / 50
    assert {f"loss_{n}" for n in expected} <= set(logs[0])


def test_dwa_source_normals_are_the_frozen_prediction(tiny_config, batch):
    conf = tiny_config(None, "train.dwa_normals=source")
    pipeline = _pipeline(conf)
    stage = make_stage("dwa", pipeline, conf)
    before = {k: v.clone() for k, v in pipeline.normal_source.state_dict().items()}
    maps = stage.crop_maps(batch)
    assert torch.equal(maps[:, 3:], pipeline.normal_source.predict(batch)["normals"])
    assert not torch.equal(maps[:, 3:], batch["normals"])
    _overfit(stage, batch, 2, 1e-3)
    after = pipeline.normal_source.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)  # not trained, BN stats untouched
    gt_stage = make_stage("dwa", pipeline, tiny_config(None))  # dwa_normals=gt: the GT map
    assert torch.equal(gt_stage.crop_maps(batch)[:, 3:], batch["normals"])


@pytest.mark.parametrize(
    ("k", "crops_per_step", "sizes"),
    [(0, 32, []), (1, 32, []), (2, 32, [2]), (32, 32, [32]), (33, 32, [17, 16]), (3, 2, [3]), (9, 4, [3, 3, 3])],
)
def test_dwa_chunks_hand_worked(k, crops_per_step, sizes):
    """ceil(K / batch) nearly equal chunks, fewer when a chunk would hold a single crop; K < 2 skips."""
    stage = DWAStage.__new__(DWAStage)
    stage.crops_per_step = crops_per_step
    mask = torch.zeros((2, 40), dtype=torch.bool)
    mask.view(-1)[:k] = True
    steps = stage.n_steps({"keypoint_mask": mask})
    assert steps == len(sizes)
    assert [len(c) for c in torch.tensor_split(torch.arange(k), steps)] == sizes if steps else True


def test_skip_reasons(tiny_config):
    conf = tiny_config(None, "detector=oracle", "normal_source=from_depth")
    pipeline = _pipeline(conf)
    assert "no trainable parameters" in make_stage("detector", pipeline, conf).skip_reason()
    assert "not trainable" in make_stage("normals", pipeline, conf).skip_reason()
    assert make_stage("dwa", pipeline, conf).skip_reason() is None


def test_heatmap_stride_must_match_the_detector(tiny_config):
    from graspkit.core.errors import ConfigError

    conf = tiny_config(None, "data.heatmap_stride=8")
    with pytest.raises(ConfigError, match="heatmap_stride"):
        make_stage("detector", _pipeline(conf), conf)


# ----------------------------------------------------------------------------------- runtime
def test_epoch_batches_hand_worked_and_sharded():
    b = rt.epoch_batches(5, 2, seed=0, position=(0, 0))
    assert [len(x) for x in b] == [2, 2, 1] and sorted(itertools.chain(*b)) == [0, 1, 2, 3, 4]
    assert b == rt.epoch_batches(5, 2, seed=0, position=(0, 0))
    assert b != rt.epoch_batches(5, 2, seed=0, position=(0, 1))  # a new order every epoch
    shards = [rt.epoch_batches(5, 2, seed=0, position=(0, 0), rank=r, world_size=2) for r in range(2)]
    assert [len(s) for s in shards] == [2, 2]  # same number of batches on every rank
    items = list(itertools.chain(*shards[0], *shards[1]))
    assert len(items) == 6 and set(items) == set(range(5))  # padded by wrapping around (one repeat)


def test_derive_seed_is_a_function_of_the_position():
    assert rt.derive_seed(0, 1, 2) == rt.derive_seed(0, 1, 2)
    seeds = {rt.derive_seed(s, *p) for s in (0, 1) for p in [(0, 0), (0, 1), (1, 0), (0, 0, 0)]}
    assert len(seeds) == 8 and all(0 <= s < 2**63 for s in seeds)


def test_rng_state_round_trip():
    state = rt.capture_rng_state()
    a = (random.random(), np.random.rand(), torch.rand(1).item())
    rt.restore_rng_state(state)
    assert (random.random(), np.random.rand(), torch.rand(1).item()) == a
    import io

    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    rt.restore_rng_state(torch.load(buf, weights_only=True))  # loadable without pickled code
    assert (random.random(), np.random.rand(), torch.rand(1).item()) == a


def test_single_process_distributed_info(monkeypatch):
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    info = rt.init_distributed("cpu")
    assert (info.rank, info.world_size, info.enabled, info.is_main) == (0, 1, False, True)
    assert info.device.type == "cpu"
    assert rt.all_reduce_sum(info, [1.0, 2]) == [1.0, 2.0] and rt.broadcast_object(info, "x") == "x"


@pytest.mark.parametrize("normal_source", ["none", "learned"])
def test_dense_head_overfits_whole_images(tiny_config, batch, normal_source):
    conf = tiny_config(None, "head=dense", f"normal_source={normal_source}")
    pipeline = _pipeline(conf)
    stage = make_stage("dwa", pipeline, conf)
    assert stage.dense and stage.unit == "images" and stage.n_steps(batch) == 1
    expected = {"d", "w", "phi"} | ({"n_x"} if normal_source == "none" else set())
    assert set(stage.module.field_names) == expected
    logs = _overfit(stage, _distinct_keypoints(batch), 60, 3e-3)
    assert {"loss_dense_depth", *(f"loss_{n}" for n in expected)} <= set(logs[0])
    assert logs[-1]["loss"] < logs[0]["loss"] / 4
    # the pipeline reads the trained maps at the keypoints: predicted depth at the ground-truth
    # keypoints is closer to the truth than the initial 0.9-of-the-table guess
    mask = batch["keypoint_mask"]
    kps, bidx = batch["keypoints"][mask], torch.nonzero(mask, as_tuple=True)[0]
    fields, _ = pipeline.keypoint_fields(batch, kps, bidx)
    err = (torch.log(fields["d"]) - torch.log(batch["fields"]["d"][mask])).abs().mean()
    assert float(err) < 0.05


def test_a_crop_head_refuses_onecycle(tiny_config):
    from graspkit.core.errors import ConfigError

    conf = tiny_config(None, "train.dwa.scheduler=onecycle")
    with pytest.raises(ConfigError, match="onecycle"):
        make_stage("dwa", _pipeline(conf), conf)
    dense = tiny_config(None, "head=dense", "train.dwa.scheduler=onecycle")
    assert make_stage("dwa", _pipeline(dense), dense).dense
