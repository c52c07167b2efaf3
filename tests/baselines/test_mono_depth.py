"""Monocular depth baseline: SI-log loss, network, training, save/load, prediction."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from graspkit.baselines.mono_depth import (
    CONFIG_FILE,
    WEIGHTS_FILE,
    MonoDepthConfig,
    MonoDepthDataset,
    MonoDepthError,
    MonoDepthNet,
    load_mono_depth,
    mono_depth_loss,
    predict_depth,
    save_mono_depth,
    silog_loss,
    train_mono_depth,
)
from graspkit.core.errors import ConfigError, FieldError, NonFiniteError, ShapeError

LIGHT = MonoDepthConfig(backbone="mobilenetv3_small_050")
"""A light encoder so that training steps stay fast on CPU (the default is resnet18)."""


def silog_naive(pred_log, target, lam=0.85, scale=10.0):
    """Straight from the formula, pixel by pixel over the valid ones (numpy float64)."""
    g = [p - math.log(t) for p, t in zip(pred_log.ravel().tolist(), target.ravel().tolist()) if t > 0]
    n = len(g)
    mean_sq = sum(x * x for x in g) / n
    mean = sum(g) / n
    return scale * math.sqrt(mean_sq - lam * mean * mean)


# ------------------------------------------------------------------------------- loss
@pytest.mark.parametrize("lam", [0.0, 0.5, 0.85])
def test_silog_matches_the_formula(lam):
    rng = np.random.default_rng(0)
    target = rng.uniform(0.2, 2.0, size=(2, 1, 5, 7))
    target[rng.random(target.shape) < 0.3] = 0.0  # no ground truth there
    pred = rng.normal(0.0, 0.5, size=target.shape)
    loss = silog_loss(torch.from_numpy(pred), torch.from_numpy(target), lam=lam)
    assert loss.dtype == torch.float64
    np.testing.assert_allclose(float(loss), silog_naive(pred, target, lam), rtol=1e-12)


def test_silog_mask_and_scale_invariance():
    rng = np.random.default_rng(1)
    target = torch.from_numpy(rng.uniform(0.3, 1.0, size=(1, 1, 6, 6)))
    pred = torch.from_numpy(rng.normal(0.0, 0.3, size=(1, 1, 6, 6)))
    valid = torch.zeros_like(target, dtype=torch.bool)
    valid[..., :3] = True
    masked = silog_loss(pred, target, valid)
    np.testing.assert_allclose(float(masked), silog_naive(pred[..., :3].numpy(), target[..., :3].numpy()), rtol=1e-12)
    # lambda = 1: a global scale error (a constant in log space) costs nothing; lambda = 0.85 penalises it
    shift = math.log(1.7)
    invariant = silog_loss(pred + shift, target, lam=1.0)
    np.testing.assert_allclose(float(invariant), float(silog_loss(pred, target, lam=1.0)))
    assert float(silog_loss(torch.log(target) + shift, target)) == pytest.approx(10 * math.sqrt(0.15) * shift)


def test_silog_gradients():
    rng = np.random.default_rng(2)
    target = torch.from_numpy(rng.uniform(0.3, 1.0, size=(1, 1, 4, 4)))
    pred = torch.from_numpy(rng.normal(0.0, 0.3, size=(1, 1, 4, 4))).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p: silog_loss(p, target), (pred,))
    assert torch.autograd.gradcheck(lambda p: mono_depth_loss(p, target, l1_weight=0.5), (pred,))
    # a perfect prediction: the clamp keeps the gradient finite
    perfect = torch.log(target).clone().requires_grad_(True)
    loss = silog_loss(perfect, target)
    loss.backward()
    assert float(loss.detach()) == pytest.approx(10 * math.sqrt(1e-8)) and torch.isfinite(perfect.grad).all()


def test_l1_term_adds_the_mean_absolute_depth_error():
    target = torch.tensor([[[[0.5, 1.0], [0.0, 2.0]]]], dtype=torch.float64)
    pred = torch.log(torch.tensor([[[[0.6, 1.0], [9.0, 1.5]]]], dtype=torch.float64))
    diff = float(mono_depth_loss(pred, target, l1_weight=2.0) - silog_loss(pred, target))
    assert diff == pytest.approx(2.0 * (0.1 + 0.0 + 0.5) / 3)


def test_loss_bad_inputs():
    t = torch.ones(1, 1, 3, 3)
    with pytest.raises(ShapeError):
        silog_loss(torch.zeros(1, 1, 3, 4), t)
    with pytest.raises(FieldError, match="no valid pixel"):
        silog_loss(torch.zeros(1, 1, 3, 3), torch.zeros(1, 1, 3, 3))
    with pytest.raises(NonFiniteError):
        silog_loss(torch.zeros(1, 1, 3, 3), t * float("nan"))
    with pytest.raises(FieldError, match="negative"):
        silog_loss(torch.zeros(1, 1, 3, 3), -t)
    with pytest.raises(FieldError, match="bool"):
        silog_loss(torch.zeros(1, 1, 3, 3), t, torch.ones(1, 1, 3, 3))
    with pytest.raises(ConfigError):
        silog_loss(torch.zeros(1, 1, 3, 3), t, lam=1.5)
    with pytest.raises(ConfigError):
        mono_depth_loss(torch.zeros(1, 1, 3, 3), t, l1_weight=-1.0)


# ------------------------------------------------------------------------------- network
def test_default_network_is_resnet18_and_bounded():
    torch.manual_seed(0)
    net = MonoDepthNet().eval()
    assert net.config.backbone == "resnet18"
    with torch.no_grad():
        d = net(torch.rand(2, 3, 50, 70))  # odd sizes: the decoder upsamples to each skip's size
    assert d.shape == (2, 1, 50, 70)
    assert (d > net.config.min_depth).all() and (d < net.config.max_depth).all()


def test_network_bad_inputs():
    net = MonoDepthNet(LIGHT)
    with pytest.raises(ShapeError):
        net(torch.rand(3, 32, 32))
    with pytest.raises(ShapeError):
        net(torch.rand(1, 4, 32, 32))
    with pytest.raises(ConfigError):
        MonoDepthNet(min_depth=2.0, max_depth=1.0)
    with pytest.raises(ConfigError):
        MonoDepthNet(backbone="no_such_timm_model")
    with pytest.raises(ConfigError):
        MonoDepthNet(LIGHT, decoder_channels=(8,))


# ------------------------------------------------------------------------------- training
@pytest.fixture(scope="module")
def trained(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("mono") / "model"
    dataset = MonoDepthDataset(tiny_dataset)
    # every step sees the same batch (all items): an overfitting run
    result = train_mono_depth(
        dataset, out_dir=out, epochs=50, max_steps=15, lr=3e-3, batch_size=len(dataset), seed=0, config=LIGHT
    )
    return result, dataset


def test_dataset_items(tiny_dataset):
    ds = MonoDepthDataset(tiny_dataset)
    item = ds[0]
    assert len(ds) == 2 and item["image"].shape == (3, 96, 128) and item["depth"].shape == (1, 96, 128)
    assert item["image"].dtype == torch.float32 and 0 <= float(item["image"].min()) <= float(item["image"].max()) <= 1
    assert float(item["depth"].max()) > 0.2
    with pytest.raises(MonoDepthError):
        MonoDepthDataset(tiny_dataset, layout="clutter")


def test_training_on_one_batch_reduces_the_silog_loss(trained):
    result, _ = trained
    assert len(result.losses) == 15 and all(math.isfinite(x) for x in result.losses)
    assert result.losses[-1] < 0.5 * result.losses[0]
    assert not result.model.training


def test_save_load_round_trip_gives_identical_predictions(trained):
    result, dataset = trained
    assert (result.out_dir / WEIGHTS_FILE).is_file()
    meta = json.loads((result.out_dir / CONFIG_FILE).read_text())
    assert meta["config"]["backbone"] == "mobilenetv3_small_050" and meta["training"]["steps"] == 15
    assert meta["training"]["losses"] == result.losses
    loaded = load_mono_depth(result.out_dir)
    image = dataset[1]["image"]
    a, b = predict_depth(result.model, image), predict_depth(loaded, image)
    assert a.shape == (96, 128) and a.dtype == np.float32
    np.testing.assert_array_equal(a, b)


def test_predict_depth_input_layouts(trained):
    result, dataset = trained
    model = result.model
    image = dataset[0]["image"]
    one = predict_depth(model, image)
    batch = predict_depth(model, torch.stack([image, dataset[1]["image"]]))
    assert batch.shape == (2, 96, 128)
    np.testing.assert_allclose(batch[0], one, rtol=1e-5)
    as_uint8 = (image.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
    np.testing.assert_allclose(predict_depth(model, as_uint8), predict_depth(model, image.numpy()), rtol=1e-5)
    with pytest.raises(ShapeError):
        predict_depth(model, image[:2])
    with pytest.raises(ShapeError):
        predict_depth(model, as_uint8[..., :2])
    with pytest.raises(NonFiniteError):
        predict_depth(model, image * float("nan"))
    with pytest.raises(FieldError):
        predict_depth(torch.nn.Identity(), image)
    with pytest.raises(FieldError):
        predict_depth(model, [[0.0]])


def test_training_is_deterministic_per_seed(trained):
    result, dataset = trained
    again = train_mono_depth(
        dataset, out_dir=None, epochs=2, max_steps=2, lr=3e-3, batch_size=len(dataset), seed=0, config=LIGHT
    )
    assert again.losses == result.losses[:2] and again.out_dir is None


def test_load_errors(tmp_path, trained):
    result, _ = trained
    with pytest.raises(MonoDepthError, match="missing"):
        load_mono_depth(tmp_path / "nothing")
    foreign = tmp_path / "foreign"
    save_mono_depth(result.model, foreign)
    (foreign / CONFIG_FILE).write_text(json.dumps({"format": "other"}))
    with pytest.raises(MonoDepthError, match="not a graspkit-mono-depth"):
        load_mono_depth(foreign)
    mismatched = tmp_path / "mismatched"
    save_mono_depth(result.model, mismatched)
    meta = json.loads((mismatched / CONFIG_FILE).read_text())
    meta["config"]["backbone"] = "resnet18"
    (mismatched / CONFIG_FILE).write_text(json.dumps(meta))
    with pytest.raises(MonoDepthError, match="do not match"):
        load_mono_depth(mismatched)
    with pytest.raises(MonoDepthError):
        save_mono_depth(torch.nn.Identity(), tmp_path / "x")


def test_training_bad_arguments(trained):
    _, dataset = trained
    for kwargs in ({"epochs": 0}, {"batch_size": 0}, {"lr": -1.0}, {"seed": 1.5}, {"max_steps": 0}):
        with pytest.raises(ConfigError):
            train_mono_depth(dataset, out_dir=None, **kwargs)
