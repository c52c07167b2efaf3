"""Tests of graspkit.eval.metrics: every metric hand-worked, matching against a brute-force reference,
and evaluate_pipeline against a slow per-keypoint reference on a tiny generated dataset."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.config import ComponentConfig
from graspkit.core.errors import ConfigError, FieldError, NonFiniteError, ShapeError
from graspkit.data.dataset import GraspSceneDataset, collate_grasp_scenes
from graspkit.data.format import load_scene
from graspkit.data.objects import MATERIAL_CLASSES
from graspkit.eval.metrics import (
    CLASS_NAMES,
    METRIC_NAMES,
    KeypointCounts,
    angle_error_deg,
    depth_abs_rel,
    evaluate_pipeline,
    flatten_metrics,
    format_metrics_table,
    grouped_mean,
    keypoint_detection_counts,
    match_keypoints,
    summarize_keypoint_counts,
    vector_angle_deg,
    width_error_mm,
)
from graspkit.pipeline import GraspPipeline, PipelineConfig


@pytest.fixture(scope="module")
def tiny_root(tmp_path_factory):
    """2 clutter scenes x 2 views of 96x64 px (about 10 s). The folder is shared with tests/train's
    fixture: generation is resumable, so a session running both suites generates it once."""
    from graspkit.data.generate import GenerateConfig, generate_dataset

    root = tmp_path_factory.getbasetemp() / "graspkit_tiny_scenes"
    generate_dataset(
        GenerateConfig(
            output_dir=str(root), n_scenes=2, views=2, camera={"width": 96, "height": 64}, render={"spp": 2},
            grasps={"n_samples": 80}, layout="clutter", clutter_objects=(4, 4), progress=False,
        )
    )  # fmt: skip
    return root


@pytest.fixture(scope="session", autouse=True)
def _one_thread():
    """The CPU is shared: one torch thread in these tests."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


# ----------------------------------------------------------------------------------- matching
class TestMatchKeypoints:
    def test_hand_worked(self):
        pred = np.array([[0.0, 0.0], [10.0, 0.0], [3.0, 4.0]])
        gt = np.array([[0.0, 1.0], [4.0, 4.0], [30.0, 30.0]])
        pi, gi = match_keypoints(pred, gt, 2.0)
        assert pi.tolist() == [0, 2] and gi.tolist() == [0, 1]

    def test_beats_greedy_nearest(self):
        # greedy (A first, nearest GT) takes X and leaves B unmatched; the maximum matching has 2 pairs
        pred = np.array([[0.0, 0.0], [2.0, 0.0]])  # A, B
        gt = np.array([[1.0, 0.0], [-1.5, 0.0]])  # X (near both), Y (near A only)
        pi, gi = match_keypoints(pred, gt, 1.6)
        assert pi.tolist() == [0, 1] and gi.tolist() == [1, 0]

    def test_radius_is_inclusive_and_ties_take_the_nearest(self):
        pi, gi = match_keypoints(np.array([[0.0, 0.0]]), np.array([[3.0, 4.0]]), 5.0)
        assert pi.tolist() == [0] and gi.tolist() == [0]
        assert len(match_keypoints(np.array([[0.0, 0.0]]), np.array([[3.0, 4.0]]), 4.999)[0]) == 0
        pi, gi = match_keypoints(np.array([[0.0, 0.0]]), np.array([[1.0, 0.0], [0.5, 0.0]]), 2.0)
        assert gi.tolist() == [1]

    def test_empty_and_torch(self):
        for p, g in [(np.zeros((0, 2)), np.ones((3, 2))), (np.ones((3, 2)), np.zeros((0, 2)))]:
            pi, gi = match_keypoints(p, g, 1.0)
            assert pi.shape == gi.shape == (0,) and pi.dtype == np.int64
        pi, gi = match_keypoints(torch.tensor([[1.0, 1.0]]), torch.tensor([[1.5, 1.0]]), 1.0)
        assert pi.tolist() == [0] and gi.tolist() == [0]

    def test_bad_input(self):
        with pytest.raises(ShapeError, match="pred"):
            match_keypoints(np.zeros((2, 3)), np.zeros((1, 2)), 1.0)
        with pytest.raises(NonFiniteError, match="gt"):
            match_keypoints(np.zeros((1, 2)), np.full((1, 2), np.nan), 1.0)
        with pytest.raises(ConfigError, match="radius"):
            match_keypoints(np.zeros((1, 2)), np.zeros((1, 2)), -1.0)
        with pytest.raises(ConfigError, match="radius"):
            match_keypoints(np.zeros((1, 2)), np.zeros((1, 2)), float("nan"))

    @settings(max_examples=40, deadline=None)
    @given(
        st.integers(0, 4),
        st.integers(0, 4),
        st.integers(0, 2**31 - 1),
        st.floats(0.5, 6.0),
    )
    def test_cardinality_and_cost_match_brute_force(self, n_pred, n_gt, seed, radius):
        rng = np.random.default_rng(seed)
        pred = rng.integers(0, 8, size=(n_pred, 2)).astype(float)
        gt = rng.integers(0, 8, size=(n_gt, 2)).astype(float)
        pi, gi = match_keypoints(pred, gt, radius)
        d = np.linalg.norm(pred[:, None] - gt[None], axis=-1) if n_pred and n_gt else np.zeros((n_pred, n_gt))
        assert len(set(pi.tolist())) == len(pi) and len(set(gi.tolist())) == len(gi)
        assert np.all(d[pi, gi] <= radius)
        # brute force over every injective partial assignment: (max pairs, then min total distance)
        best = (0, 0.0)
        for k in range(min(n_pred, n_gt), 0, -1):
            costs = [
                sum(d[p, g] for p, g in zip(ps, gs))
                for ps in itertools.combinations(range(n_pred), k)
                for gs in itertools.permutations(range(n_gt), k)
                if all(d[p, g] <= radius for p, g in zip(ps, gs))
            ]
            if costs:
                best = (k, min(costs))
                break
        assert len(pi) == best[0]
        assert float(d[pi, gi].sum()) == pytest.approx(best[1], abs=1e-9)


class TestDetectionCounts:
    def test_hand_worked_per_class(self):
        # GT: g0 normal, g1 and g2 transparent; detections: p0 -> g0, p1 -> g1, p2 on a reflective
        # surface (unmatched), p3 on the background (unmatched)
        gt = np.array([[10.0, 10.0], [50.0, 10.0], [90.0, 40.0]])
        pred = np.array([[11.0, 10.0], [50.0, 12.0], [70.0, 70.0], [0.0, 90.0]])
        c = keypoint_detection_counts(pred, gt, 3.0, gt_class=np.array([0, 2, 2]), pred_class=np.array([1, 0, 1, -1]))
        assert c.tp.tolist() == [1, 0, 1] and c.fp.tolist() == [0, 1, 0] and c.gt.tolist() == [1, 0, 2]
        assert c.n_det == 4
        s = summarize_keypoint_counts(c)
        assert s["overall"]["kp_precision"] == 0.5 and s["overall"]["kp_recall"] == pytest.approx(2 / 3)
        assert s["overall"]["kp_f1"] == pytest.approx(2 * 0.5 * (2 / 3) / (0.5 + 2 / 3))
        assert s["normal"]["kp_precision"] == 1.0 and s["normal"]["kp_recall"] == 1.0
        assert s["reflective"]["kp_precision"] == 0.0 and s["reflective"]["kp_recall"] is None
        assert s["reflective"]["kp_f1"] is None
        assert s["transparent"]["kp_precision"] == 1.0 and s["transparent"]["kp_recall"] == 0.5
        assert (s["transparent"]["n_gt"], s["transparent"]["n_det"], s["transparent"]["n_tp"]) == (2, 1, 1)

    def test_accumulation_and_empty(self):
        z = KeypointCounts.zeros()
        s = summarize_keypoint_counts(z)
        assert all(s[c]["kp_precision"] is None and s[c]["kp_recall"] is None for c in CLASS_NAMES)
        one = keypoint_detection_counts(np.zeros((1, 2)), np.zeros((1, 2)), 1.0, gt_class=[2], pred_class=[2])
        total = z + one + one
        assert total.tp.tolist() == [0, 0, 2] and total.n_det == 2
        # no detections at all: recall 0, precision undefined
        s = summarize_keypoint_counts(
            keypoint_detection_counts(np.zeros((0, 2)), np.zeros((2, 2)), 1.0, gt_class=[0, 0], pred_class=[])
        )
        assert s["overall"]["kp_recall"] == 0.0 and s["overall"]["kp_precision"] is None

    def test_bad_classes(self):
        with pytest.raises(FieldError, match="gt_class"):
            keypoint_detection_counts(np.zeros((1, 2)), np.zeros((1, 2)), 1.0, gt_class=[3], pred_class=[0])
        with pytest.raises(FieldError, match="gt_class"):
            keypoint_detection_counts(np.zeros((1, 2)), np.zeros((1, 2)), 1.0, gt_class=[-1], pred_class=[0])
        with pytest.raises(ShapeError, match="pred_class"):
            keypoint_detection_counts(np.zeros((2, 2)), np.zeros((1, 2)), 1.0, gt_class=[0], pred_class=[0])
        with pytest.raises(FieldError, match="integer"):
            keypoint_detection_counts(np.zeros((1, 2)), np.zeros((1, 2)), 1.0, gt_class=[0.5], pred_class=[0])


# ----------------------------------------------------------------------------------- per-keypoint errors
@pytest.mark.parametrize("backend", ["numpy", "torch"])
@pytest.mark.parametrize("dtype", ["float32", "float64"])
class TestErrors:
    @staticmethod
    def arr(x, backend, dtype):
        a = np.asarray(x, dtype=dtype)
        return torch.from_numpy(a) if backend == "torch" else a

    def test_depth_abs_rel(self, backend, dtype):
        out = depth_abs_rel(self.arr([1.1, 0.45], backend, dtype), self.arr([1.0, 0.5], backend, dtype))
        assert np.allclose(np.asarray(out), [0.1, 0.1], rtol=1e-5)
        assert type(out) is type(self.arr([0.0], backend, dtype))
        with pytest.raises(FieldError, match="> 0"):
            depth_abs_rel(self.arr([1.0, 1.0], backend, dtype), self.arr([1.0, 0.0], backend, dtype))

    def test_width_and_angle(self, backend, dtype):
        w = width_error_mm(self.arr([0.05, 0.02], backend, dtype), self.arr([0.04, 0.025], backend, dtype))
        assert np.allclose(np.asarray(w), [10.0, 5.0], rtol=1e-4)
        a = angle_error_deg(self.arr([math.pi / 2, 0.1], backend, dtype), self.arr([math.pi / 4, 0.1], backend, dtype))
        assert np.allclose(np.asarray(a), [45.0, 0.0], atol=1e-4)

    def test_vector_angle(self, backend, dtype):
        a = self.arr([[1, 0, 0], [1, 0, 0], [1, 0, 0], [1, 1, 0], [0, 0, 3]], backend, dtype)
        b = self.arr([[0, 1, 0], [2, 0, 0], [-1, 0, 0], [1, 0, 0], [0, 0, 1]], backend, dtype)
        assert np.allclose(np.asarray(vector_angle_deg(a, b)), [90.0, 0.0, 180.0, 45.0, 0.0], atol=1e-4)
        with pytest.raises(FieldError, match="zero"):
            vector_angle_deg(self.arr([[0, 0, 0]], backend, dtype), self.arr([[1, 0, 0]], backend, dtype))


def test_vector_angle_is_accurate_for_tiny_angles():
    # acos(dot) would give 0 here in float64; atan2(|a x b|, a . b) keeps the 1e-9 rad angle
    out = vector_angle_deg(np.array([[1.0, 1e-9, 0.0]]), np.array([[1.0, 0.0, 0.0]]))
    assert out[0] == pytest.approx(math.degrees(1e-9), rel=1e-6)


def test_error_shapes_must_agree():
    with pytest.raises(ShapeError, match="differs"):
        width_error_mm(np.zeros(3), np.zeros(2))
    with pytest.raises(NonFiniteError):
        angle_error_deg(np.array([np.nan]), np.array([0.0]))


def test_grouped_mean_hand_worked():
    means, counts = grouped_mean(np.array([1.0, 2.0, 3.0, 4.0]), np.array([0, 0, 2, 2]), 3)
    assert means == [2.5, 1.5, None, 3.5] and counts.tolist() == [4, 2, 0, 2]
    means, counts = grouped_mean(np.zeros(0), np.zeros(0, dtype=np.int64), 3)
    assert means == [None] * 4 and counts.tolist() == [0] * 4
    with pytest.raises(FieldError, match="groups"):
        grouped_mean(np.ones(2), np.array([0, 3]), 3)


def _result(**overall):
    rows = {c: {k: None for k in ("n_gt", "n_det", *METRIC_NAMES)} for c in CLASS_NAMES}
    rows["overall"].update(overall)
    return {"radius_px": 4.0, "n_images": 1, "classes": list(CLASS_NAMES), "metrics": rows}


def test_format_table_and_flatten():
    table = format_metrics_table(_result(n_gt=3, n_det=4, kp_precision=0.5, depth_rmse_m=0.01234))
    lines = table.splitlines()
    assert len(lines) == 2 + len(CLASS_NAMES)
    assert lines[0].startswith("| class | GT kps | dets | P@4px | R@4px | F1@4px | depth abs-rel | depth RMSE (m)")
    assert lines[2].startswith("| overall | 3 | 4 | 0.500 | - | - | - | 0.0123 |")
    assert lines[-1].startswith("| transparent | - | - |")
    flat = flatten_metrics(_result(kp_recall=0.25))
    assert flat["overall/kp_recall"] == 0.25 and flat["transparent/kp_recall"] is None
    with pytest.raises(ConfigError, match="unknown columns"):
        format_metrics_table(_result(), metrics=["nope"])


# ----------------------------------------------------------------------------------- evaluate_pipeline
def _oracle_pipeline(normal_source="oracle"):
    torch.manual_seed(0)
    cfg = PipelineConfig(
        representation=ComponentConfig(name="monograsp"),
        detector=ComponentConfig(name="oracle"),
        normal_source=ComponentConfig(name=normal_source),
        head=ComponentConfig(name="dwa", options={"hidden_dim": 16}),
        backbone=ComponentConfig(name="convnext_atto"),
        crop={"radius": 8, "size": 32},
        top_k=500,
        score_threshold=0.0,
    )
    return GraspPipeline.from_config(cfg)


def _slow_reference(pipeline, dataset):
    """Per keypoint, straight from the definitions (one image at a time, Python loops)."""
    errs = {k: {c: [] for c in CLASS_NAMES} for k in ("abs_rel", "sq", "w", "phi", "tilt", "n_x", "normal")}
    pipeline.eval()
    with torch.no_grad():
        for i in range(len(dataset)):
            batch = collate_grasp_scenes([dataset[i]])
            k = int(batch["num_keypoints"][0])
            if k == 0:
                continue
            kps = batch["keypoints"][0, :k]
            fields, _ = pipeline.keypoint_fields(batch, kps, torch.zeros(k, dtype=torch.long))
            for j in range(k):
                cls = MATERIAL_CLASSES[int(batch["material"][0, j])]
                gt = {n: batch["fields"][n][0, j].double() for n in batch["fields"]}
                d, dg = float(fields["d"][j]), float(gt["d"])
                for c in ("overall", cls):
                    errs["abs_rel"][c].append(abs(d - dg) / dg)
                    errs["sq"][c].append((d - dg) ** 2)
                    errs["w"][c].append(1000 * abs(float(fields["w"][j]) - float(gt["w"])))
                    errs["phi"][c].append(math.degrees(abs(float(fields["phi"][j]) - float(gt["phi"]))))
                    tilt, tilt_gt = (abs(float(x) - math.pi / 2) for x in (fields["phi"][j], gt["phi"]))
                    errs["tilt"][c].append(math.degrees(abs(tilt - tilt_gt)))
                    # the angle between the vectors (atan2 of |a x b| and a . b: acos of a float32
                    # unit vector's dot product is off by ~0.03 deg near 0 deg)
                    a, b = fields["n_x"][j].double(), gt["n_x"]
                    errs["n_x"][c].append(
                        math.degrees(math.atan2(float(torch.linalg.cross(a, b).norm()), float(a @ b)))
                    )
                u, v = round(float(kps[j, 0])), round(float(kps[j, 1]))
                if bool(batch["normal_valid"][0, 0, v, u]):
                    for c in ("overall", cls):
                        errs["normal"][c].append(0.0)  # the oracle source returns the GT map itself
    return errs


@pytest.fixture(scope="module")
def dataset(tiny_root):
    return GraspSceneDataset(tiny_root)


def test_evaluate_oracle_pipeline_against_slow_reference(dataset):
    pipeline = _oracle_pipeline()
    result = evaluate_pipeline(pipeline, dataset, radius_px=2.0, batch_size=3)
    json.dumps(result)  # JSON-able
    m = result["metrics"]
    n_kp = sum(int(dataset[i]["keypoints"].shape[0]) for i in range(len(dataset)))
    assert result["n_images"] == len(dataset) and result["classes"] == list(CLASS_NAMES)
    # the oracle detector returns the GT keypoints: a perfect detection score
    assert m["overall"]["n_gt"] == m["overall"]["n_det"] == m["overall"]["n_tp"] == n_kp > 0
    assert m["overall"]["kp_precision"] == m["overall"]["kp_recall"] == m["overall"]["kp_f1"] == 1.0
    ref = _slow_reference(pipeline, dataset)
    keys = {"depth_abs_rel": "abs_rel", "width_err_mm": "w", "angle_err_deg": "phi", "tilt_err_deg": "tilt",
            "n_x_err_deg": "n_x",
            "normal_err_deg": "normal"}  # fmt: skip
    for cls in CLASS_NAMES:
        n = len(ref["abs_rel"][cls])
        assert m[cls]["n_gt"] == n
        for name, rk in keys.items():
            vals = ref[rk][cls]
            if not vals:
                assert m[cls][name] is None
            else:
                assert m[cls][name] == pytest.approx(float(np.mean(vals)), rel=1e-4, abs=1e-3)
        if n:
            assert m[cls]["depth_rmse_m"] == pytest.approx(math.sqrt(np.mean(ref["sq"][cls])), rel=1e-4)
        assert m[cls]["n_normal"] == len(ref["normal"][cls])
    assert m["overall"]["n_normal"] > 0 and m["overall"]["normal_err_deg"] == 0.0
    table = format_metrics_table(result)
    assert "| overall |" in table and "| transparent |" in table


def test_evaluate_without_normals_and_mode_restored(dataset):
    pipeline = _oracle_pipeline("none")
    pipeline.train()
    result = evaluate_pipeline(pipeline, dataset, batch_size=4)
    assert pipeline.training  # restored
    assert result["metrics"]["overall"]["normal_err_deg"] is None and result["metrics"]["overall"]["n_normal"] == 0
    assert result["metrics"]["overall"]["n_x_err_deg"] is not None  # the head regresses n_x


class _FixedDetector(torch.nn.Module):
    """Detections at given pixels per image (scores 1)."""

    consumes = ("image",)
    produces = ("p",)

    def __init__(self, pixels):
        super().__init__()
        self.pixels = pixels

    def detect(self, image, *, top_k=100, threshold=0.1):
        from graspkit.components.detectors import Detections

        out = []
        for _ in range(image.shape[0]):
            kp = self.pixels.pop(0)
            out.append(Detections(kp, torch.ones(len(kp))))
        return out


def test_false_positives_take_the_material_under_them(dataset):
    pipeline = _oracle_pipeline()
    expected_fp = np.zeros(len(MATERIAL_CLASSES), dtype=int)
    pixels, n_det = [], 0
    for i in range(len(dataset)):
        item = dataset[i]
        inst = item["instance"].numpy()
        gt = item["keypoints"].numpy()
        mats = [MATERIAL_CLASSES.index(o.material) for o in load_scene(dataset.locate(i)[0]).manifest.objects]
        chosen = []
        for k in (0, *range(1, len(mats) + 1)):  # one table pixel, one pixel of each visible object
            vs, us = np.nonzero(inst == k)
            far = [(u, v) for u, v in zip(us, vs) if len(gt) == 0 or np.min(np.hypot(gt[:, 0] - u, gt[:, 1] - v)) > 3]
            if far:
                chosen.append(far[len(far) // 2])
                if k > 0:
                    expected_fp[mats[k - 1]] += 1
        pixels.append(torch.tensor(chosen, dtype=torch.float32).reshape(-1, 2))
        n_det += len(chosen)
    pipeline.detector = _FixedDetector(pixels)
    result = evaluate_pipeline(pipeline, dataset, radius_px=1.0, batch_size=2)
    m = result["metrics"]
    assert m["overall"]["n_tp"] == 0 and m["overall"]["n_det"] == n_det and m["overall"]["kp_precision"] == 0.0
    for c, name in enumerate(MATERIAL_CLASSES):
        assert m[name]["n_det"] == expected_fp[c]
    assert expected_fp.sum() > 0 and expected_fp.sum() < n_det  # table detections count only overall


def test_evaluate_rejects_bad_arguments(dataset):
    pipeline = _oracle_pipeline()
    with pytest.raises(ConfigError, match="batch_size"):
        evaluate_pipeline(pipeline, dataset, batch_size=0)
    with pytest.raises(ConfigError, match="radius"):
        evaluate_pipeline(pipeline, dataset, radius_px=-1.0)
    with pytest.raises(ConfigError, match="GraspSceneDataset"):
        evaluate_pipeline(pipeline, [dataset[0]])
