"""The learned grasp ranking (graspkit.pipeline.ranking): features, the ranker, its files, the pipeline hook."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
import torch

from graspkit import get_representation
from graspkit.core import GraspSet, ParallelJawGripper
from graspkit.core.errors import ConfigError
from graspkit.eval.protocols.app import rank_data_arrays
from graspkit.pipeline.ranking import (
    RANK_FEATURES,
    RANKER_DIR,
    GraspRanker,
    RankerError,
    fit_ranker,
    load_rank_data,
    load_ranker,
    rank_features,
    save_rank_data,
    save_ranker,
    top_k_success,
)
from graspkit.pipeline.selection import table_plane_depth
from graspkit.testing import random_tabletop_grasps, tabletop_context

REP = get_representation("monograsp")
PANDA = ParallelJawGripper.panda()
COL = {name: j for j, name in enumerate(RANK_FEATURES)}


def _decoded(n=12, seed=3):
    ctx = tabletop_context(width=96, height=64)
    fields = REP.encode(random_tabletop_grasps(n, np.random.default_rng(seed), ctx), ctx)
    return REP.decode(fields, ctx), {k: np.asarray(v) for k, v in fields.items()}, ctx


def test_rank_features_against_the_geometry():
    """Each geometric feature recomputed from its definition: P1's height from d and the pixel
    ray, the table plane's depth (selection.table_plane_depth), the ray's components in the hand
    frame (a unit vector's: their squares sum to 1), the approach's vertical component, the tilt."""
    g, f, ctx = _decoded()
    x = rank_features(g, f, np.linspace(0.9, 0.1, len(g)), ctx, PANDA)
    assert x.shape == (len(g), len(RANK_FEATURES))
    K, T = ctx.intrinsics, np.asarray(ctx.T_base_from_cam)
    r = np.stack([(f["p"][:, 0] - K.cx) / K.fx, (f["p"][:, 1] - K.cy) / K.fy, np.ones(len(g))], axis=-1)
    p1 = T[:3, 3] + (f["d"][:, None] * r) @ T[:3, :3].T
    np.testing.assert_allclose(x[:, COL["p1_height"]], p1[:, 2], atol=1e-9)
    np.testing.assert_allclose(np.asarray(g.contacts)[:, 0, 2], p1[:, 2], atol=1e-9)  # P1 is the decoded contact
    plane = table_plane_depth(K, T, pixels=f["p"])
    np.testing.assert_allclose(x[:, COL["plane_depth"]], plane, atol=1e-12)
    np.testing.assert_allclose(x[:, COL["depth_ratio"]], f["d"] / plane, atol=1e-12)
    rays = x[:, [COL["ray_x"], COL["ray_y"], COL["ray_z"]]]
    np.testing.assert_allclose(np.sum(rays**2, axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(x[:, COL["approach_up"]], np.asarray(g.approach)[:, 2], atol=1e-12)
    np.testing.assert_allclose(x[:, COL["tilt"]], np.abs(f["phi"] - math.pi / 2), atol=1e-12)
    np.testing.assert_allclose(x[:, COL["centre_height"]], np.asarray(g.centers(PANDA))[:, 2], atol=1e-9)
    assert np.all(x[:, COL["dense_spread"]] == 0) and np.all(x[:, COL["dense_minus_contact"]] == 0)


def test_rank_features_hand_worked_counts_and_dense_depth():
    """Three detections at (10, 10), (15, 10), (40, 40) px: the first two are 5 px apart (within
    8 px), so density = 1/2, 1/2, 0; rank fractions 0, 1/3, 2/3. Dense depth d + 0.01 at each
    keypoint and d + (0, 0.02, -0.02, 0, 0) around it: minus-contact 0.01, spread std of
    (0.01, 0.03, -0.01, 0.01, 0.01) = 0.012649."""
    g, f, ctx = _decoded(3, seed=4)
    f = {**f, "p": np.array([[10.0, 10.0], [15.0, 10.0], [40.0, 40.0]])}
    dd = f["d"][:, None] + np.array([0.01, 0.03, -0.01, 0.01, 0.01])[None, :]
    x = rank_features(g, f, np.array([0.9, 0.5, 0.2]), ctx, PANDA, dense_depth=dd)
    np.testing.assert_allclose(x[:, COL["density"]], [0.5, 0.5, 0.0])
    np.testing.assert_allclose(x[:, COL["rank_fraction"]], [0.0, 1 / 3, 2 / 3])
    np.testing.assert_allclose(x[:, COL["score"]], [0.9, 0.5, 0.2])
    np.testing.assert_allclose(x[:, COL["dense_minus_contact"]], 0.01, atol=1e-12)
    np.testing.assert_allclose(x[:, COL["dense_spread"]], np.std([0.01, 0.03, -0.01, 0.01, 0.01]), atol=1e-12)


def test_rank_features_bad_input():
    g, f, ctx = _decoded(4)
    with pytest.raises(ConfigError, match="fields"):
        rank_features(g, {k: v for k, v in f.items() if k != "phi"}, np.ones(4), ctx, PANDA)
    with pytest.raises(ConfigError, match="rows"):
        rank_features(g, f, np.ones(3), ctx, PANDA)
    with pytest.raises(ConfigError, match="dense_depth"):
        rank_features(g, f, np.ones(4), ctx, PANDA, dense_depth=np.ones((4, 2)))
    assert rank_features(g.subset(np.zeros(0, dtype=int)), {k: v[:0] for k, v in f.items()}, np.ones(0), ctx,
                         PANDA).shape == (0, len(RANK_FEATURES))  # fmt: skip


def _separable(n=400, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, len(RANK_FEATURES)))
    y = (x[:, 3] + 0.5 * x[:, 5] > 0.2).astype(np.int8)
    return x, y, np.repeat(np.arange(n // 20), 20)


def test_fit_ranker_learns_a_separable_rule_deterministically():
    x, y, g = _separable()
    m = fit_ranker(x, y, epochs=300, seed=1)
    p = m.probability(x)
    assert np.mean((p > 0.5) == (y == 1)) > 0.95
    assert top_k_success(p, y, g) > top_k_success(x[:, 0], y, g) + 0.2
    np.testing.assert_allclose(fit_ranker(x, y, epochs=300, seed=1).probability(x), p)
    with pytest.raises(RankerError, match="successes and failures"):
        fit_ranker(x, np.zeros(len(x)))
    with pytest.raises(RankerError, match="disagree"):
        fit_ranker(x[:, :3], y)


def test_top_k_success_hand_worked():
    """Group 0: probabilities pick outcomes 1, 1, 0 of its best 3 -> with k = 3, 2/3; group 1 has
    two grasps, one success: 1/3 (the missing third counts as a failure). Mean 1/2."""
    prob = np.array([0.9, 0.8, 0.7, 0.1, 0.5, 0.4])
    y = np.array([1, 1, 0, 1, 0, 1])
    group = np.array([0, 0, 0, 0, 1, 1])
    assert top_k_success(prob, y, group, k=3) == pytest.approx(0.5)


def test_ranker_files_round_trip_and_refuse_tampering(tmp_path):
    x, y, _ = _separable()
    m = fit_ranker(x, y, epochs=50)
    save_ranker(m, tmp_path / "r", {"note": "test"})
    back = load_ranker(tmp_path / "r")
    np.testing.assert_array_equal(back.probability(x), m.probability(x))
    assert json.loads((tmp_path / "r" / "ranker.json").read_text())["info"] == {"note": "test"}
    data = bytearray((tmp_path / "r" / "ranker.safetensors").read_bytes())
    data[-1] ^= 1
    (tmp_path / "r" / "ranker.safetensors").write_bytes(bytes(data))
    with pytest.raises(RankerError, match="sha256"):
        load_ranker(tmp_path / "r")
    sub = GraspRanker(("d", "score"), hidden=4)  # a subset, in its own column order
    save_ranker(sub, tmp_path / "o")
    assert load_ranker(tmp_path / "o").columns.tolist() == [RANK_FEATURES.index("d"), 0]
    doc = json.loads((tmp_path / "o" / "ranker.json").read_text())
    (tmp_path / "o" / "ranker.json").write_text(json.dumps({**doc, "features": ["a", "b"]}))
    with pytest.raises(RankerError, match="features"):
        load_ranker(tmp_path / "o")
    with pytest.raises(ConfigError, match="distinct names"):
        GraspRanker(("score", "score"))
    with pytest.raises(RankerError, match="no readable ranker"):
        load_ranker(tmp_path / "missing")


def test_rank_data_files_concatenate_with_distinct_groups(tmp_path):
    x, y, g = _separable(40)
    save_rank_data(tmp_path / "a.npz", x, y, g)
    save_rank_data(tmp_path / "b.npz", x, y, g)
    X, Y, G = load_rank_data([tmp_path / "a.npz", tmp_path / "b.npz"])
    assert X.shape == (80, len(RANK_FEATURES)) and Y.sum() == 2 * y.sum()
    assert len(np.unique(G)) == 2 * len(np.unique(g))
    with pytest.raises(RankerError):
        load_rank_data([tmp_path / "none.npz"])


def test_rank_data_arrays_pairs_trials_with_their_features():
    """Trial ``rank`` r of record i takes row r of image i's features; missing trials are left out."""
    feats = [np.arange(3 * len(RANK_FEATURES), dtype=float).reshape(3, -1), np.ones((1, len(RANK_FEATURES)))]
    records = [
        {"trials": [{"rank": 0, "success": True}, {"rank": 2, "success": False}]},
        {"trials": [{"rank": 0, "success": False}, {"rank": None, "success": False}]},
    ]
    x, y, g = rank_data_arrays(records, feats)
    np.testing.assert_array_equal(x, np.stack([feats[0][0], feats[0][2], feats[1][0]]))
    assert y.tolist() == [1, 0, 0] and g.tolist() == [0, 0, 1]
    with pytest.raises(ConfigError, match="rank_data"):
        rank_data_arrays(records, feats[:1])


@pytest.fixture(scope="module")
def ranked_model(tmp_path_factory):
    """The bundled no-normals model with a ranker fitted on random features (a copy)."""
    from graspkit.bundled import bundled_model_dir

    d = tmp_path_factory.mktemp("ranked") / "model"
    shutil.copytree(bundled_model_dir("model_no_normals"), d, ignore=shutil.ignore_patterns(RANKER_DIR))
    x, y, _ = _separable()
    save_ranker(fit_ranker(x, y, epochs=30), d / RANKER_DIR)
    return d


def test_the_pipeline_scores_its_grasps_with_the_ranker(ranked_model, tmp_path):
    """load_pipeline attaches ranker/; predict scores each grasp with the ranker's P(success) of its
    features; export_half keeps the ranker; without it the scores are the detector's."""
    from graspkit.bundled import bundled_scene_dir
    from graspkit.pipeline.checkpoint import export_half, load_pipeline
    from graspkit.pipeline.inputs import load_scene_input, make_batch

    pipe = load_pipeline(ranked_model)
    assert pipe.ranker is not None
    batch = make_batch([load_scene_input(bundled_scene_dir(), 0)])
    pred = pipe.predict(batch)
    feats = pred.rank_features[0]
    assert feats.shape == (len(pred.grasps[0]), len(RANK_FEATURES)) and len(feats) > 5
    scores = np.asarray(pred.grasps[0].scores)
    np.testing.assert_allclose(scores, pipe.ranker.probability(feats), atol=1e-12)
    assert np.all(np.diff(scores) <= 0)  # re-sorted best first
    # row i of keypoints, fields and features is grasp i: P1 projects onto its keypoint
    from graspkit.pipeline.pipeline import context_from_batch

    ctx = context_from_batch(batch, 0, pipe.gripper)
    p1 = ctx.grasps_in(pred.grasps[0], "camera", "test").contact_points()[:, 0]
    np.testing.assert_allclose(ctx.intrinsics.project(p1), pred.keypoints[0].numpy(), atol=1e-3)
    np.testing.assert_allclose(pred.fields[0]["p"].numpy(), pred.keypoints[0].numpy(), atol=1e-3)
    assert np.any(feats[:, COL["dense_spread"]] > 0)  # the dense head's maps are read
    pipe.ranker = None
    bare = pipe.predict(batch)
    assert bare.rank_features is None
    np.testing.assert_allclose(np.sort(np.asarray(bare.grasps[0].scores)), np.sort(feats[:, COL["score"]]), atol=1e-6)
    assert not np.all(np.diff(feats[:, COL["score"]]) <= 0)  # the ranker's order is not the detector's
    half = export_half(ranked_model, tmp_path / "half")
    assert load_ranker(half / RANKER_DIR).features == RANK_FEATURES
    assert torch.is_tensor(load_pipeline(half).ranker.mean)


def test_rank_threshold_and_use_ranker_are_method_options(ranked_model, tmp_path):
    """rank_threshold drops the grasps the ranker rates below it (counted as low_rank) and names the
    column; use_ranker=false scores by the detector again; both need a ranker; a rebuilt pipeline
    (approach_side given) keeps the model's ranker."""
    from graspkit.bundled import bundled_scene_dir
    from graspkit.eval.methods import load_monograsp_method
    from graspkit.pipeline.inputs import load_scene_input, make_batch

    batch = make_batch([load_scene_input(bundled_scene_dir(), 0)])
    full = load_monograsp_method(str(ranked_model), name="monograsp_no_normals", max_grasps=0)
    probs = np.asarray(full.pipeline.predict(batch).grasps[0].scores)
    t = float(np.median(probs))
    m = load_monograsp_method(str(ranked_model), name="monograsp_no_normals", rank_threshold=t, max_grasps=0)
    assert m.name == f"monograsp_no_normals[rank_threshold={t:g},max_grasps=0]" and m.pipeline.rank_threshold == t
    pred = m.pipeline.predict(batch)
    kept = np.asarray(pred.grasps[0].scores)
    assert np.all(kept >= t) and len(kept) == int((probs >= t).sum()) > 0
    assert pred.dropped[0]["low_rank"] == int((probs < t).sum()) > 0
    assert len(pred.rank_features[0]) == len(kept) == len(pred.keypoints[0])
    off = load_monograsp_method(str(ranked_model), name="monograsp_no_normals", use_ranker=False)
    assert off.name == "monograsp_no_normals[ranker=off]" and off.pipeline.ranker is None
    side = load_monograsp_method(str(ranked_model), name="monograsp_no_normals", approach_side="ray")
    assert side.pipeline.ranker is not None
    bare = tmp_path / "bare"
    shutil.copytree(ranked_model, bare, ignore=shutil.ignore_patterns(RANKER_DIR))
    with pytest.raises(ConfigError, match="ranker"):
        load_monograsp_method(str(bare), rank_threshold=0.3)
    with pytest.raises(ConfigError, match="rank_threshold"):
        load_monograsp_method(str(ranked_model), rank_threshold=1.5)


def test_the_ranker_stays_outside_the_module_tree(ranked_model):
    """Not in state_dict (its own files), not cast by .float(), only a GraspRanker or None."""
    from graspkit.pipeline.checkpoint import load_pipeline

    pipe = load_pipeline(ranked_model)
    assert isinstance(pipe.ranker, GraspRanker)
    assert not any("ranker" in k for k in pipe.state_dict()) and "ranker" not in dict(pipe.named_modules())
    pipe.float()
    assert pipe.ranker.mean.dtype == torch.float64
    with pytest.raises(ConfigError, match="ranker"):
        pipe.ranker = 3
    pipe.ranker = None
    assert pipe.ranker is None


def test_rank_features_hand_against_the_predicted_geometry():
    """Gripper-frame points (z along the approach, x the closing axis) posed by grasp A:
    between the fingers at the contact depth, inside the open finger 2, inside the palm, and 3 cm
    behind the palm (hit only on the way in from the pre-grasp pose 5 cm back). Grasp B is A
    shifted along A's closing axis by ``s = max_width / 2 + finger_thickness / 2 - w / 2``, so one
    contact of each lies in the other's open finger and the other between its fingers:
    ``contacts_swept = log 2`` for both."""
    g, _, ctx = _decoded(1, seed=5)
    pose = np.asarray(g.poses)[0]
    w = float(np.asarray(g.widths)[0])
    G = PANDA
    s = G.max_width / 2 + G.finger_thickness / 2 - w / 2
    pose_b = pose.copy()
    pose_b[:3, 3] += s * pose[:3, 0]
    two = GraspSet(np.stack([pose, pose_b]), np.array([w, w]), "base")
    fields = REP.encode(two, ctx)
    fields = {k: np.asarray(v) for k, v in fields.items()}
    two = REP.decode(fields, ctx)
    np.testing.assert_allclose(np.asarray(two.poses), np.stack([pose, pose_b]), atol=1e-9)
    cd = G.contact_depth
    local = np.array([[0.0, 0.0, cd], [G.max_width / 2 + G.finger_thickness / 2, 0.0, cd], [0.0, 0.0, 0.01],
                      [0.0, 0.0, -0.03]])  # fmt: skip
    surface = local @ pose[:3, :3].T + pose[:3, 3]
    x = rank_features(two.subset(np.array([0])), {k: v[:1] for k, v in fields.items()}, np.ones(1), ctx, G,
                      surface=surface, pregrasp_offset=0.05)  # fmt: skip
    assert x[0, COL["surface_swept"]] == pytest.approx(math.log(4))  # finger, palm, behind
    assert x[0, COL["surface_at_grasp"]] == pytest.approx(math.log(3))  # finger, palm
    assert x[0, COL["closing_support"]] == pytest.approx(math.log(2))  # between
    assert x[0, COL["contacts_swept"]] == 0.0  # alone in its image
    x = rank_features(two, fields, np.ones(2), ctx, G, surface=surface, pregrasp_offset=0.0)
    assert x[0, COL["surface_swept"]] == pytest.approx(math.log(3))  # no sweep: the grasp pose only
    np.testing.assert_allclose(x[:, COL["contacts_swept"]], math.log(2), atol=1e-12)
    none = rank_features(two, fields, np.ones(2), ctx, G)
    assert np.all(none[:, [COL["surface_swept"], COL["surface_at_grasp"], COL["closing_support"]]] == 0)


def test_max_grasps_returns_the_likeliest_grasps_and_counts_the_rest(ranked_model, tmp_path):
    """max_grasps=k returns the first k grasps of the full list (the same poses, scores, keypoints and
    rank features), by P(success) with a ranker and by the detector's score without one, counts the
    rest as beyond_max_grasps, names the column, and refuses a negative / non-integer k."""
    from graspkit.bundled import bundled_scene_dir
    from graspkit.eval.methods import DEFAULT_MAX_GRASPS, load_monograsp_method
    from graspkit.eval.protocols.config import SingleConfig
    from graspkit.pipeline.inputs import load_scene_input, make_batch

    batch = make_batch([load_scene_input(bundled_scene_dir(), 0)])
    bare = tmp_path / "bare"
    shutil.copytree(ranked_model, bare, ignore=shutil.ignore_patterns(RANKER_DIR))
    for model, ranked in ((ranked_model, True), (bare, False)):
        every = load_monograsp_method(str(model), name="monograsp_no_normals", max_grasps=0)
        assert every.name == "monograsp_no_normals[max_grasps=0]" and every.pipeline.max_grasps == 0
        full = every.pipeline.predict(batch)
        n = len(full.grasps[0])
        assert n > 3
        m = load_monograsp_method(str(model), name="monograsp_no_normals", max_grasps=3)
        assert m.name == "monograsp_no_normals[max_grasps=3]" and m.pipeline.max_grasps == 3
        pred = m.pipeline.predict(batch)
        assert len(pred.grasps[0]) == len(pred.keypoints[0]) == 3
        np.testing.assert_array_equal(np.asarray(pred.grasps[0].poses), np.asarray(full.grasps[0].poses)[:3])
        np.testing.assert_array_equal(np.asarray(pred.grasps[0].scores), np.asarray(full.grasps[0].scores)[:3])
        np.testing.assert_array_equal(pred.keypoints[0].numpy(), full.keypoints[0].numpy()[:3])
        scores = np.asarray(full.grasps[0].scores)
        assert np.all(np.diff(scores) <= 0)  # best first, so the head of the list is the k best
        if ranked:
            np.testing.assert_array_equal(pred.rank_features[0], full.rank_features[0][:3])
        assert pred.dropped[0]["beyond_max_grasps"] == n - 3
        wide = load_monograsp_method(str(model), name="monograsp_no_normals", max_grasps=n + 5).pipeline.predict(batch)
        assert len(wide.grasps[0]) == n and "beyond_max_grasps" not in wide.dropped[0]  # fewer than k: all
        default = load_monograsp_method(str(model), name="monograsp_no_normals")  # the method's default: 5
        assert default.name == "monograsp_no_normals" and default.pipeline.max_grasps == DEFAULT_MAX_GRASPS == 5
        np.testing.assert_array_equal(np.asarray(default.pipeline.predict(batch).grasps[0].poses),
                                      np.asarray(full.grasps[0].poses)[:5])  # fmt: skip
    assert SingleConfig().grasps_per_position == DEFAULT_MAX_GRASPS  # the single protocol: same trials
    full = load_monograsp_method(str(ranked_model), name="monograsp_no_normals", max_grasps=0).pipeline.predict(batch)
    t = float(np.median(np.asarray(full.grasps[0].scores)))
    both = load_monograsp_method(str(ranked_model), name="monograsp_no_normals", rank_threshold=t, max_grasps=2)
    kept = np.asarray(both.pipeline.predict(batch).grasps[0].scores)
    assert len(kept) == min(2, int((np.asarray(full.grasps[0].scores) >= t).sum())) and np.all(kept >= t)
    for bad in (-1, 2.5, True):
        with pytest.raises(ConfigError, match="max_grasps"):
            load_monograsp_method(str(ranked_model), max_grasps=bad)
