"""Keypoint detectors: NMS/top-k decoding, network, oracle, registration.

The pixel <-> cell convention and the targets are graspkit.data.heatmaps' (tests/data/test_heatmaps.py);
here decoding is checked to be their inverse.
"""

from __future__ import annotations

import inspect
import json
import math

import pytest
import torch

import graspkit.builtin.detectors as builtin_detectors
from graspkit.components.detectors import (
    HEATMAP_PRIOR_BIAS,
    IMAGENET_MEAN,
    Detections,
    HeatmapDetector,
    OracleDetector,
    _upsample2_aligned,
    decode_heatmap,
)
from graspkit.core.errors import ConfigError, FieldError, NonFiniteError, ShapeError
from graspkit.data.heatmaps import heatmap_shape, render_heatmap_targets
from graspkit.registry import Registry
from graspkit.registry.manager import BUILTIN_MODULES


@pytest.fixture(scope="module")
def detector() -> HeatmapDetector:
    torch.manual_seed(0)
    return HeatmapDetector(backbone="resnet18", stride=4).eval()


# --------------------------------------------------------------------------- decoding
def decode_naive(probs: torch.Tensor, top_k: int, threshold: float, stride: int, k: int = 3) -> list[list[tuple]]:
    """Per-cell loops: a peak is >= all its k x k neighbours; sort by score, take top_k, threshold."""
    out = []
    _, _, h, w = probs.shape
    r = k // 2
    for b in range(probs.shape[0]):
        peaks = []
        for i in range(h):
            for j in range(w):
                v = float(probs[b, 0, i, j])
                nbrs = [
                    float(probs[b, 0, a, c])
                    for a in range(max(i - r, 0), min(i + r + 1, h))
                    for c in range(max(j - r, 0), min(j + r + 1, w))
                ]
                if v >= max(nbrs):
                    peaks.append((v, j * stride, i * stride))
        peaks.sort(key=lambda t: -t[0])
        out.append([p for p in peaks[:top_k] if p[0] >= threshold])
    return out


def test_nms_keeps_one_peak_per_blob_and_finds_two_peaks_at_their_pixels():
    kp = torch.tensor([[[20.0, 16.0], [68.0, 44.0]]])
    probs = render_heatmap_targets(kp, torch.ones(1, 2, dtype=torch.bool), (64, 96), 4, radius=3)
    probs[..., :9, :10] *= 0.9  # the blob at cell (4, 5) is the weaker one
    assert int((probs > 0.05).sum()) > 20  # both blobs cover many cells above the threshold...
    (det,) = decode_heatmap(probs, top_k=100, threshold=0.05, stride=4)
    assert det.keypoints.tolist() == [[68.0, 44.0], [20.0, 16.0]]  # ...but give one detection each
    assert det.scores.tolist() == pytest.approx([1.0, 0.9])
    (top1,) = decode_heatmap(probs, top_k=1, threshold=0.05, stride=4)
    assert top1.keypoints.tolist() == [[68.0, 44.0]]
    (high,) = decode_heatmap(probs, top_k=100, threshold=0.95, stride=4)
    assert high.keypoints.tolist() == [[68.0, 44.0]]


@pytest.mark.parametrize("seed", range(4))
def test_decode_matches_naive_reference_batched(seed):
    g = torch.Generator().manual_seed(seed)
    probs = torch.rand(3, 1, 9, 11, generator=g, dtype=torch.float64)
    probs[1] = probs[1] * 0.2  # fewer detections above the threshold in image 1
    dets = decode_heatmap(probs, top_k=7, threshold=0.5, stride=8)
    ref = decode_naive(probs, 7, 0.5, 8)
    assert len(dets) == 3
    for det, r in zip(dets, ref, strict=True):
        assert isinstance(det, Detections) and len(det) == len(r)
        assert det.scores.tolist() == [p[0] for p in r]
        assert det.keypoints.tolist() == [[p[1], p[2]] for p in r]
        assert det.keypoints.dtype == torch.float64
    assert len(dets[1]) == 0 and dets[1].keypoints.shape == (0, 2)


@pytest.mark.parametrize(("seed", "k"), [(0, 1), (1, 1), (2, 5), (3, 7)])
def test_decode_with_other_nms_windows_matches_the_naive_reference(seed, k):
    """k = 1 keeps every cell (the top_k best, adjacent ones included); wider windows suppress more."""
    g = torch.Generator().manual_seed(seed)
    probs = torch.rand(2, 1, 9, 11, generator=g, dtype=torch.float64)
    dets = decode_heatmap(probs, top_k=12, threshold=0.3, stride=8, nms_kernel=k)
    for det, r in zip(dets, decode_naive(probs, 12, 0.3, 8, k), strict=True):
        assert det.scores.tolist() == [p[0] for p in r]
        assert det.keypoints.tolist() == [[p[1], p[2]] for p in r]
    if k == 1:  # exactly the 12 best cells of each image above the threshold
        best = probs.reshape(2, -1).topk(12, dim=1).values
        for det, b in zip(dets, best, strict=True):
            assert det.scores.tolist() == [v for v in b.tolist() if v >= 0.3]
    blob = render_heatmap_targets(torch.tensor([[[20.0, 16.0]]]), torch.ones(1, 1, dtype=torch.bool), (64, 96), 4)
    assert len(decode_heatmap(blob, top_k=9, threshold=0.05, stride=4)[0]) == 1
    assert len(decode_heatmap(blob, top_k=9, threshold=0.05, stride=4, nms_kernel=1)[0]) == 9
    for bad in (0, 2, -3, 1.0, True):
        with pytest.raises(ConfigError, match="nms_kernel"):
            decode_heatmap(blob, nms_kernel=bad)
    det = HeatmapDetector(backbone="resnet18", stride=4, neck_channels=8, head_channels=8, nms_kernel=1)
    assert det.nms_kernel == 1 and len(det.detect(torch.rand(1, 3, 32, 32), top_k=20, threshold=0.0)[0]) == 20


def test_render_then_decode_round_trip_on_cell_centres():
    kp = torch.tensor([[[0.0, 0.0], [40.0, 24.0], [92.0, 60.0]], [[48.0, 8.0], [0.0, 0.0], [0.0, 0.0]]])
    mask = torch.tensor([[True, True, True], [True, False, False]])
    hm = render_heatmap_targets(kp, mask, (64, 96), 4)
    dets = decode_heatmap(hm, top_k=10, threshold=0.5, stride=4)
    assert sorted(dets[0].keypoints.tolist()) == sorted(kp[0].tolist())
    assert dets[1].keypoints.tolist() == [[48.0, 8.0]]


def test_decode_bad_input():
    with pytest.raises(ShapeError, match="heatmap_probs"):
        decode_heatmap(torch.rand(2, 2, 4, 4))
    with pytest.raises(ConfigError, match="top_k"):
        decode_heatmap(torch.rand(1, 1, 4, 4), top_k=0)
    with pytest.raises(ConfigError, match="threshold"):
        decode_heatmap(torch.rand(1, 1, 4, 4), threshold=math.nan)


# --------------------------------------------------------------------------- network
def test_aligned_upsampling_follows_cell_convention():
    # coarse value = coarse column j; fine column j' sits at coarse coordinate j' / 2
    coarse = torch.arange(4.0).reshape(1, 1, 1, 4).expand(1, 1, 3, 4)
    fine = _upsample2_aligned(coarse)
    assert fine.shape == (1, 1, 6, 8)
    assert fine[0, 0, 0].tolist() == [0, 0.5, 1, 1.5, 2, 2.5, 3, 3]  # last column replicated


@pytest.mark.parametrize(("size", "stride"), [((64, 96), 4), ((61, 83), 4), ((37, 50), 8), ((40, 33), 32)])
def test_forward_shapes_for_any_image_size(size, stride):
    torch.manual_seed(0)
    det = HeatmapDetector(backbone="resnet18", stride=stride, neck_channels=16, head_channels=16)
    out = det(torch.rand(2, 3, *size))
    assert set(out) == {"heatmap"}
    assert out["heatmap"].shape == (2, 1, *heatmap_shape(size, stride))


def test_padding_is_with_the_mean_colour_and_cropped_back(detector):
    torch.manual_seed(1)
    image = torch.rand(1, 3, 61, 83)
    padded = torch.tensor(IMAGENET_MEAN).reshape(1, 3, 1, 1).expand(1, 3, 64, 96).clone()
    padded[..., :61, :83] = image
    with torch.no_grad():
        small, big = detector(image)["heatmap"], detector(padded)["heatmap"]
    assert small.shape == (1, 1, 16, 21)
    torch.testing.assert_close(small, big[..., :16, :21], rtol=1e-5, atol=1e-5)


def test_head_bias_prior_metadata_and_paper_preset(detector):
    assert detector.head[-1].bias.item() == pytest.approx(HEATMAP_PRIOR_BIAS)
    assert 1 / (1 + math.exp(2.19)) == pytest.approx(0.1, abs=1e-3)
    assert HeatmapDetector.consumes == ("image",) and HeatmapDetector.provides == ("keypoint",)
    assert OracleDetector.consumes == ("keypoints",) and OracleDetector.provides == ("keypoint",)
    assert HeatmapDetector.PAPER_OPTIONS["backbone"] == "dla34"
    paper = HeatmapDetector(**{**HeatmapDetector.PAPER_OPTIONS, "head_channels": 8})
    assert paper(torch.rand(1, 3, 40, 50))["heatmap"].shape == (1, 1, 10, 13)


def test_bad_images_and_options_raise(detector):
    with pytest.raises(ShapeError, match="image"):
        detector(torch.rand(1, 4, 32, 32))
    with pytest.raises(FieldError, match="dtype"):
        detector(torch.zeros(1, 3, 32, 32, dtype=torch.uint8))
    with pytest.raises(FieldError, match=r"\[0, 1\]"):
        detector(torch.rand(1, 3, 32, 32) * 255)
    with pytest.raises(NonFiniteError, match="image"):
        detector(torch.full((1, 3, 32, 32), math.nan))
    with pytest.raises(ConfigError, match="stride"):
        HeatmapDetector(stride=3)
    with pytest.raises(ConfigError, match="backbone"):
        HeatmapDetector(backbone="no_such_model")
    with pytest.raises(FieldError, match="heatmap"):
        detector.loss({"heatmap": torch.zeros(1, 1, 8, 8)}, {})


def test_detect_restores_train_mode_and_returns_input_pixels(detector):
    detector.train()
    dets = detector.detect(torch.rand(2, 3, 61, 83), top_k=5, threshold=0.0)
    assert detector.training
    detector.eval()
    assert len(dets) == 2 and all(len(d) == 5 for d in dets)
    for d in dets:
        assert torch.all(d.keypoints % 4 == 0)
        assert torch.all(d.keypoints[:, 0] <= 82) and torch.all(d.keypoints[:, 1] <= 60)
        assert torch.all(d.scores[:-1] >= d.scores[1:])


def test_overfit_one_image_then_detect_its_keypoints():
    torch.manual_seed(0)
    H, W = 64, 96
    keypoints = torch.tensor([[[21.3, 14.8], [69.0, 45.5]]])
    mask = torch.ones(1, 2, dtype=torch.bool)
    yy, xx = torch.meshgrid(torch.arange(H), torch.arange(W), indexing="ij")
    image = torch.rand(1, 3, H, W) * 0.3
    for u, v in keypoints[0]:
        image[0, 0] += 0.6 * torch.exp(-((xx - u) ** 2 + (yy - v) ** 2) / 18.0)
    image = image.clamp(0, 1)
    det = HeatmapDetector(backbone="resnet18", stride=4, neck_channels=32, head_channels=32)
    batch = {"heatmap": render_heatmap_targets(keypoints, mask, (H, W), 4)}
    opt = torch.optim.Adam(det.parameters(), lr=2e-3)
    losses = []
    for _ in range(30):
        loss = det.loss(det(image), batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] / 50
    (found,) = det.detect(image, top_k=10, threshold=0.3)
    assert len(found) == 2
    dist = torch.cdist(found.keypoints, keypoints[0])  # (detected, true)
    assert torch.all(dist.min(dim=1).values <= 4) and torch.all(dist.min(dim=0).values <= 4)


def test_dataset_batch_is_what_the_loss_expects(tmp_path):
    """GraspSceneDataset's heatmap has the detector's output shape and is its target for the batch's
    keypoints; decoding the target gives back the keypoints' nearest cells in pixels (u = j s)."""
    from graspkit.data import format as fmt
    from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
    from graspkit.testing import synthetic_scene_data

    fmt.write_scene(tmp_path, 0, synthetic_scene_data(3, n_views=2, n_objects=2, layout="clutter", n_grasps=12))
    batch = collate_grasp_scenes([item for item in GraspSceneDataset(tmp_path)])
    H, W = batch["image"].shape[-2:]
    torch.manual_seed(0)
    det = HeatmapDetector(backbone="resnet18", stride=4, neck_channels=8, head_channels=8)
    out = det(batch["image"])
    assert out["heatmap"].shape == batch["heatmap"].shape == (2, 1, *heatmap_shape((H, W), det.stride))
    assert torch.equal(batch["heatmap"], render_heatmap_targets(batch["keypoints"], batch["keypoint_mask"], (H, W), 4))
    assert torch.isfinite(det.loss(out, batch))
    for b, found in enumerate(decode_heatmap(batch["heatmap"], top_k=100, threshold=1.0, stride=det.stride)):
        cells = batch["keypoint_cells"][b][batch["keypoint_mask"][b]]
        assert sorted(found.keypoints.tolist()) == sorted(torch.unique(cells * 4, dim=0).float().tolist())


# --------------------------------------------------------------------------- oracle
def test_oracle_returns_masked_ground_truth():
    keypoints = torch.tensor([[[1.0, 2.0], [3.0, 4.0], [math.nan, 0.0]], [[5.0, 6.0], [7.0, 8.0], [9.0, 10.0]]])
    mask = torch.tensor([[True, True, False], [False, True, True]])
    oracle = OracleDetector()
    dets = oracle.detect(torch.rand(2, 3, 8, 8), batch={"keypoints": keypoints, "keypoint_mask": mask})
    assert [d.keypoints.tolist() for d in dets] == [[[1, 2], [3, 4]], [[7, 8], [9, 10]]]
    assert all(torch.equal(d.scores, torch.ones(2)) for d in dets)
    top1 = oracle.detect(batch={"keypoints": keypoints, "keypoint_mask": mask.int()}, top_k=1)
    assert [d.keypoints.tolist() for d in top1] == [[[1, 2]], [[7, 8]]]
    none = oracle.detect(batch={"keypoints": keypoints, "keypoint_mask": mask}, threshold=1.5)
    assert [len(d) for d in none] == [0, 0]
    with pytest.raises(FieldError, match="keypoint_mask"):
        oracle.detect(batch={"keypoints": keypoints})
    with pytest.raises(ShapeError, match="2 images"):
        oracle.detect(torch.rand(3, 3, 8, 8), batch={"keypoints": keypoints, "keypoint_mask": mask})
    with pytest.raises(NonFiniteError, match="keypoints"):
        oracle.detect(batch={"keypoints": keypoints, "keypoint_mask": torch.ones(2, 3, dtype=torch.bool)})


# --------------------------------------------------------------------------- registration
def test_plugin_registers_factories_with_json_able_keyword_defaults():
    registry = Registry(autoload=False)
    if "graspkit.builtin.detectors" not in BUILTIN_MODULES:
        registry.register_plugin(builtin_detectors, "builtin-detectors")
    assert {"heatmap", "oracle"} <= set(registry.names("detector"))
    # registered lazily (building the tables imports no torch); loading gives the classes
    assert registry.get("detector", "heatmap").factory.load() is HeatmapDetector
    assert registry.get("detector", "oracle").factory.load() is OracleDetector
    for cls in (HeatmapDetector, OracleDetector):
        params = list(inspect.signature(cls).parameters.values())
        assert all(p.default is not inspect.Parameter.empty for p in params)
        json.dumps({p.name: p.default for p in params})
    built = registry.create("detector", "heatmap", backbone="resnet18", stride=8, neck_channels=8, head_channels=8)
    assert isinstance(built, HeatmapDetector) and built.stride == 8


# --------------------------------------------------------------------------- objectness branch
def test_objectness_loss_is_focal_plus_weighted_bce_at_cell_centres():
    """The branch's term, computed by hand: BCE of its logits against instance > 0 read at pixel
    (j s, i s) of every cell (table 0 and nothing -1 are negatives), times the weight."""
    torch.manual_seed(0)
    det = HeatmapDetector(backbone="resnet18", stride=4, neck_channels=8, head_channels=8, objectness_weight=0.5)
    H, W = 32, 40
    instance = torch.zeros(1, H, W, dtype=torch.int64)
    instance[0, :, :3] = -1
    instance[0, 8:17, 12:21] = 2  # object 1 covers the cell centres rows 8..16, columns 12..20
    out = det(torch.rand(1, 3, H, W))
    assert out["objectness"].shape == out["heatmap"].shape == (1, 1, 8, 10)
    kp = torch.tensor([[[13.0, 9.0]]])
    batch = {"heatmap": render_heatmap_targets(kp, torch.ones(1, 1, dtype=torch.bool), (H, W), 4), "instance": instance}
    terms = det.loss_terms(out, batch)
    target = torch.zeros(1, 1, 8, 10)
    target[0, 0, 2:5, 3:6] = 1.0  # cells i = 2..4 (rows 8, 12, 16), j = 3..5 (columns 12, 16, 20)
    x = out["objectness"].detach()
    p = torch.sigmoid(x.double())
    bce = -(target * torch.log(p) + (1 - target) * torch.log1p(-p)).mean()
    assert float(terms["objectness"].detach()) == pytest.approx(0.5 * float(bce), rel=1e-5)
    focal = focal_loss_of(out["heatmap"], batch["heatmap"]).detach()
    assert float(terms["focal"].detach()) == pytest.approx(float(focal), rel=1e-6)
    total = det.loss(out, batch).detach()
    assert float(total) == pytest.approx(float((terms["focal"] + terms["objectness"]).detach()), rel=1e-6)
    # the default detector has no branch, no extra output and the plain focal loss
    plain = HeatmapDetector(backbone="resnet18", stride=4, neck_channels=8, head_channels=8)
    assert plain.objectness is None and set(plain(torch.rand(1, 3, H, W))) == {"heatmap"}
    assert not any(k.startswith("objectness") for k in plain.state_dict())
    with pytest.raises(FieldError, match="instance"):
        det.loss_terms(out, {"heatmap": batch["heatmap"]})


def focal_loss_of(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    from graspkit.components.losses import focal_loss

    return focal_loss(logits, target)


@pytest.mark.parametrize("power", [0.0, 1.0, 2.5])
def test_objectness_score_is_heatmap_times_objectness_to_the_power(power):
    det = HeatmapDetector(backbone="resnet18", stride=4, neck_channels=8, head_channels=8, objectness_weight=1.0,
                          objectness_power=power)  # fmt: skip
    heat = torch.tensor([[[[0.0, 2.0], [-1.0, 3.0]]]])
    obj = torch.tensor([[[[4.0, -3.0], [0.5, 0.0]]]])
    got = det.score_map({"heatmap": heat, "objectness": obj})
    want = torch.sigmoid(heat) * torch.sigmoid(obj) ** power
    assert torch.allclose(got, want, rtol=0, atol=1e-7)
    assert torch.allclose(det.score_map({"heatmap": heat, "objectness": obj}), want)


def test_objectness_demotes_a_heatmap_peak_on_the_table():
    """Two equal heatmap peaks, one on a cell the branch calls object and one it calls table: with
    the branch the object's peak ranks first and the table's falls below the threshold."""
    det = HeatmapDetector(backbone="resnet18", stride=4, neck_channels=8, head_channels=8, objectness_weight=1.0)
    heat = torch.full((1, 1, 6, 6), -6.0)
    heat[0, 0, 1, 1] = heat[0, 0, 4, 4] = 3.0
    obj = torch.full((1, 1, 6, 6), -5.0)
    obj[0, 0, 4, 4] = 5.0
    (found,) = decode_heatmap(det.score_map({"heatmap": heat, "objectness": obj}), top_k=5, threshold=0.1, stride=4)
    assert found.keypoints.tolist() == [[16.0, 16.0]]
    (both,) = decode_heatmap(torch.sigmoid(heat), top_k=5, threshold=0.1, stride=4)
    assert len(both) == 2


def test_objectness_branch_learns_the_object_mask_and_options_are_checked():
    torch.manual_seed(0)
    H, W = 48, 64
    instance = torch.zeros(2, H, W, dtype=torch.int64)
    instance[0, 8:30, 10:34] = 1
    instance[1, 20:44, 30:60] = 1
    image = torch.rand(2, 3, H, W) * 0.2
    image[:, 1] += 0.7 * (instance > 0)  # a green object on a dark table
    det = HeatmapDetector(backbone="resnet18", stride=4, neck_channels=16, head_channels=16, objectness_weight=1.0)
    empty = torch.zeros(2, 0, 2)
    batch = {
        "heatmap": render_heatmap_targets(empty, torch.zeros(2, 0, dtype=torch.bool), (H, W), 4),
        "instance": instance,
    }
    opt = torch.optim.Adam(det.parameters(), lr=3e-3)
    for _ in range(40):
        loss = det.loss(det(image), batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    det.eval()
    with torch.no_grad():
        prob = torch.sigmoid(det(image)["objectness"])[:, 0]
    target = instance[:, ::4, ::4] > 0
    assert ((prob > 0.5) == target).float().mean() > 0.95
    for bad in ({"objectness_weight": -1.0}, {"objectness_power": float("nan")}, {"objectness_weight": True}):
        with pytest.raises(ConfigError):
            HeatmapDetector(backbone="resnet18", stride=4, neck_channels=8, head_channels=8, **bad)
