"""The image-relative ranker inputs and the tree ranker (graspkit.pipeline.ranking): against slow
references written from their definitions, scikit-learn's own scores, a hand-worked tree, its files
and the pipeline hook."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.pipeline.ranking import (
    RANK_FEATURES,
    RANKER_DIR,
    RANKER_INPUTS,
    GraspRanker,
    RankerError,
    TreeRanker,
    fit_ranker,
    fit_tree_ranker,
    image_relative_features,
    load_ranker,
    ranker_inputs,
    save_ranker,
    top_k_success,
)

F = len(RANK_FEATURES)


def _relative_reference(x: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Group by group, column by column, from the definition: minus the median, average rank / (n - 1)."""
    out = np.zeros((len(x), 2 * x.shape[1]))
    for g in np.unique(group):
        m = np.flatnonzero(group == g)
        sub = x[m]
        out[m, : x.shape[1]] = sub - np.median(sub, axis=0)
        if len(m) == 1:
            out[m, x.shape[1] :] = 0.5
        else:
            out[m, x.shape[1] :] = (scipy.stats.rankdata(sub, axis=0, method="average") - 1) / (len(m) - 1)
    return out


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40), st.integers(1, 4), st.integers(1, 5), st.integers(0, 10_000))
def test_image_relative_features_match_the_definition(n, f, n_groups, seed):
    """Against the reference on random groups with many ties (values drawn from a few levels); the
    rows' order does not matter (a permutation permutes the result)."""
    rng = np.random.default_rng(seed)
    x = rng.integers(0, 4, size=(n, f)) * 0.25 + (rng.random((n, f)) < 0.3) * rng.normal(size=(n, f))
    group = rng.integers(0, n_groups, size=n) * 7
    got = image_relative_features(x, group)
    np.testing.assert_allclose(got, _relative_reference(x, group), atol=1e-12)
    perm = rng.permutation(n)
    np.testing.assert_allclose(image_relative_features(x[perm], group[perm]), got[perm], atol=1e-12)
    assert np.all((got[:, f:] >= 0) & (got[:, f:] <= 1))


def test_image_relative_features_hand_worked():
    """One image, values 3, 1, 1, 5: median (1 + 3) / 2 = 2 -> 1, -1, -1, 3; ranks 2, 0.5, 0.5, 3 over
    n - 1 = 3 -> 2/3, 1/6, 1/6, 1. A lone grasp: 0 and 0.5."""
    got = image_relative_features(np.array([[3.0], [1.0], [1.0], [5.0]]))
    np.testing.assert_allclose(got[:, 0], [1, -1, -1, 3])
    np.testing.assert_allclose(got[:, 1], [2 / 3, 1 / 6, 1 / 6, 1])
    np.testing.assert_allclose(image_relative_features(np.array([[4.0]])), [[0.0, 0.5]])
    assert image_relative_features(np.zeros((0, 3))).shape == (0, 6)
    with pytest.raises(RankerError, match="non-finite"):
        image_relative_features(np.array([[np.nan]]))
    with pytest.raises(RankerError, match="group"):
        image_relative_features(np.ones((3, 1)), np.zeros(2))


def test_ranker_inputs_names_and_order():
    """RANKER_INPUTS = features, their _rel twins, their _rank twins; ranker_inputs picks any of them
    by name, in the order asked."""
    assert len(RANKER_INPUTS) == 3 * F and RANKER_INPUTS[:F] == RANK_FEATURES
    assert RANKER_INPUTS[F] == f"{RANK_FEATURES[0]}_rel" and RANKER_INPUTS[2 * F] == f"{RANK_FEATURES[0]}_rank"
    rng = np.random.default_rng(0)
    x = rng.normal(size=(6, F))
    got = ranker_inputs(x, ["d_rank", "score", "d_rel"])
    rel = image_relative_features(x)
    j = RANK_FEATURES.index("d")
    np.testing.assert_allclose(got, np.stack([rel[:, F + j], x[:, 0], rel[:, j]], axis=1))
    np.testing.assert_array_equal(ranker_inputs(x, ["w", "d"]), x[:, [RANK_FEATURES.index("w"), j]])
    with pytest.raises(RankerError, match="rank features"):
        ranker_inputs(x[:, :3], ["d"])


def _hand_tree() -> TreeRanker:
    """One tree on inputs (d, w): node 0 splits d <= 0.5; left is a leaf (-1), right (node 2) splits
    w <= 0.04 into leaves +2 (node 3) and +0.5 (node 4). Baseline 0.25. Node 1 and the padding node 5
    point to themselves."""
    feature = np.array([[0, 0, 1, 0, 0, 0]])
    threshold = np.array([[0.5, 0, 0.04, 0, 0, 0]])
    left = np.array([[1, 1, 3, 3, 4, 5]])
    right = np.array([[2, 1, 4, 3, 4, 5]])
    value = np.array([[0.0, -1.0, 0.0, 2.0, 0.5, 0.0]])
    return TreeRanker(("d", "w"), feature, threshold, left, right, value, baseline=0.25)


def test_tree_ranker_hand_worked():
    """(d, w) = (0.4, 0.1) -> leaf -1; (0.5, 0) -> leaf -1 (<= goes left); (0.6, 0.03) -> +2;
    (0.6, 0.05) -> +0.5; plus the baseline 0.25; P = sigmoid."""
    r = _hand_tree()
    assert r.depth == 2
    x = np.array([[0.4, 0.1], [0.5, 0.0], [0.6, 0.03], [0.6, 0.05]])
    np.testing.assert_allclose(r.decision(x), [-0.75, -0.75, 2.25, 0.75])
    np.testing.assert_allclose(r.probability(x), 1 / (1 + np.exp(-np.array([-0.75, -0.75, 2.25, 0.75]))))
    np.testing.assert_allclose(r.decision(x, chunk=1), r.decision(x))
    feats = np.zeros((2, F))
    feats[:, RANK_FEATURES.index("d")] = [0.4, 0.6]
    feats[:, RANK_FEATURES.index("w")] = [0.0, 0.03]
    np.testing.assert_allclose(r.score_image(feats), r.probability(np.array([[0.4, 0.0], [0.6, 0.03]])))
    assert 0 < r.probability(np.array([[0.6, 0.03]]) * 1e300)[0] <= 1  # no overflow warning path


def _random_forest(rng: np.random.Generator, n_trees: int, n_features: int) -> TreeRanker:
    """Trees grown by random splits to random, different depths (0 to 7), in (T, M) node arrays
    padded with self-pointing nodes; children always come after their parent."""
    rows = []
    for _ in range(n_trees):
        nodes = [[0, 0.0, 0, 0, 0.0]]  # feature, threshold, left, right, value; node 0 the root
        frontier = [(0, 0)]
        limit = int(rng.integers(0, 8))
        while frontier:
            j, depth = frontier.pop(0)
            if depth >= limit or rng.random() < 0.25:
                nodes[j][1:] = [0.0, j, j, float(rng.normal())]  # a leaf is its own child
                continue
            a, b = len(nodes), len(nodes) + 1
            nodes[j][:4] = [int(rng.integers(n_features)), float(rng.normal()), a, b]
            nodes += [[0, 0.0, 0, 0, 0.0], [0, 0.0, 0, 0, 0.0]]
            frontier += [(a, depth + 1), (b, depth + 1)]
        rows.append(nodes)
    M = max(len(r) for r in rows) + 1
    arr = {
        k: np.zeros((n_trees, M), dtype)
        for k, dtype in (
            ("feature", np.int64),
            ("threshold", float),
            ("left", np.int64),
            ("right", np.int64),
            ("value", float),
        )
    }
    for t, nodes in enumerate(rows):
        arr["left"][t] = arr["right"][t] = np.arange(M)  # padding points to itself
        for j, (f, thr, left, right, value) in enumerate(nodes):
            arr["feature"][t, j], arr["threshold"][t, j] = f, thr
            arr["left"][t, j], arr["right"][t, j], arr["value"][t, j] = left, right, value
    return TreeRanker(RANK_FEATURES[:n_features], **arr, baseline=float(rng.normal()))


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 12), st.integers(1, 5), st.integers(0, 60), st.integers(0, 10_000))
def test_tree_ranker_matches_a_walk_of_each_sample_down_each_tree(n_trees, n_features, n, seed):
    """decision() steps only the trees still deeper than the current level (deepest first); against a
    plain walk of every sample down every tree from the root to its leaf (x <= threshold goes left),
    summed (to rounding: numpy sums pairwise); and in chunks, the same to the bit."""
    rng = np.random.default_rng(seed)
    r = _random_forest(rng, n_trees, n_features)
    x = np.round(rng.normal(size=(n, n_features)), 1)  # ties with the thresholds' grid happen
    want = np.full(n, r.baseline)
    for i in range(n):
        for t in range(n_trees):
            j = 0
            while not (r.left[t, j] == j and r.right[t, j] == j):
                j = r.left[t, j] if x[i, r.feature[t, j]] <= r.threshold[t, j] else r.right[t, j]
            want[i] += r.value[t, j]
    got = r.decision(x)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(r.decision(x, chunk=7), got)


def test_tree_ranker_refuses_malformed_trees():
    r = _hand_tree()
    a = r.arrays()
    base = {k: a[k] for k in TreeRanker.ARRAYS}

    def build(**change):
        return TreeRanker(("d", "w"), **{**base, **change}, baseline=0.25)

    cyc = base["left"].copy()
    cyc[0, 2] = 0  # node 2 sends x back to the root
    with pytest.raises(RankerError, match="acyclic"):
        build(left=cyc)
    out = base["right"].copy()
    out[0, 0] = 9
    with pytest.raises(RankerError, match="out of range"):
        build(right=out)
    col = base["feature"].copy()
    col[0, 2] = 2
    with pytest.raises(RankerError, match="column"):
        build(feature=col)
    with pytest.raises(RankerError, match="non-finite"):
        build(value=np.where(base["value"] == 2.0, np.inf, base["value"]))
    with pytest.raises(RankerError, match="shape"):
        build(threshold=base["threshold"][:, :4])
    with pytest.raises(RankerError, match="integers"):
        build(left=base["left"].astype(float))
    with pytest.raises(RankerError, match="names"):
        TreeRanker(("nope", "w"), **base, baseline=0.0)
    with pytest.raises(RankerError, match="non-finite"):
        r.decision(np.array([[np.nan, 0.0]]))


def _separable(n=600, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, F))
    y = (x[:, 3] + 0.5 * x[:, 5] > 0.2).astype(np.int8)
    return x, y, np.repeat(np.arange(n // 20), 20)


def test_fit_tree_ranker_matches_sklearn_and_learns_deterministically():
    """The converted trees give scikit-learn's own decision_function to rounding; the fit learns a
    separable rule, ranks better than the detector score, and repeats bit for bit for its seed."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    x, y, g = _separable()
    names = list(RANKER_INPUTS)
    xi = ranker_inputs(x, names, g)
    sk = HistGradientBoostingClassifier(max_iter=40, max_leaf_nodes=15, early_stopping=False, random_state=0)
    sk.fit(xi, y)
    conv = TreeRanker.from_sklearn(sk, names)
    np.testing.assert_allclose(conv.decision(xi), sk.decision_function(xi), atol=1e-10)
    np.testing.assert_allclose(conv.probability(xi), sk.predict_proba(xi)[:, 1], atol=1e-10)
    r = fit_tree_ranker(xi, y, features=names, seed=1, max_iter=60)
    p = r.probability(xi)
    assert np.mean((p > 0.5) == (y == 1)) > 0.95
    assert top_k_success(p, y, g) > top_k_success(x[:, 0], y, g) + 0.2
    np.testing.assert_array_equal(fit_tree_ranker(xi, y, features=names, seed=1, max_iter=60).probability(xi), p)
    with pytest.raises(RankerError, match="successes and failures"):
        fit_tree_ranker(xi, np.zeros(len(xi)), features=names)
    with pytest.raises(RankerError, match="disagree"):
        fit_tree_ranker(xi[:, :3], y, features=names)
    with pytest.raises(Exception, match="unknown settings"):
        fit_tree_ranker(xi, y, features=names, depth=3)


def test_tree_ranker_files_round_trip_and_refuse_tampering(tmp_path):
    x, y, g = _separable()
    names = [*RANK_FEATURES, "d_rel", "d_rank"]
    r = fit_tree_ranker(ranker_inputs(x, names, g), y, features=names, max_iter=20)
    save_ranker(r, tmp_path / "t", {"note": "trees"})
    doc = json.loads((tmp_path / "t" / "ranker.json").read_text())
    assert doc["kind"] == "trees" and doc["trees"] == 20 and doc["features"] == names
    back = load_ranker(tmp_path / "t")
    assert isinstance(back, TreeRanker) and back.features == tuple(names)
    np.testing.assert_array_equal(back.score_image(x[:20]), r.score_image(x[:20]))
    data = bytearray((tmp_path / "t" / "ranker.safetensors").read_bytes())
    data[-1] ^= 1
    (tmp_path / "t" / "ranker.safetensors").write_bytes(bytes(data))
    with pytest.raises(RankerError, match="sha256"):
        load_ranker(tmp_path / "t")
    save_ranker(r, tmp_path / "k")
    (tmp_path / "k" / "ranker.json").write_text(json.dumps({**doc, "weights_sha256": json.loads(
        (tmp_path / "k" / "ranker.json").read_text())["weights_sha256"], "kind": "forest"}))  # fmt: skip
    with pytest.raises(RankerError, match="unknown ranker kind"):
        load_ranker(tmp_path / "k")


def test_an_mlp_file_without_kind_loads_as_before(tmp_path):
    """Ranker files written before the trees have no "kind": they are MLPs."""
    x, y, _ = _separable()
    m = fit_ranker(x, y, epochs=20)
    save_ranker(m, tmp_path / "m")
    doc = json.loads((tmp_path / "m" / "ranker.json").read_text())
    assert doc.pop("kind") == "mlp"
    (tmp_path / "m" / "ranker.json").write_text(json.dumps(doc))
    back = load_ranker(tmp_path / "m")
    assert isinstance(back, GraspRanker)
    np.testing.assert_allclose(back.score_image(x), m.probability(x), atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 60), st.integers(1, 6), st.integers(1, 7), st.integers(0, 10_000))
def test_top_k_success_matches_a_loop(n, n_groups, k, seed):
    rng = np.random.default_rng(seed)
    prob = rng.integers(0, 3, size=n) / 2.0  # ties keep row order
    y = rng.integers(0, 2, size=n)
    group = rng.integers(0, n_groups, size=n)
    ref = []
    for g in np.unique(group):
        m = group == g
        ref.append(y[m][np.argsort(-prob[m], kind="stable")[:k]].sum() / k)
    assert top_k_success(prob, y, group, k) == pytest.approx(float(np.mean(ref)))


def test_the_pipeline_ranks_with_a_tree_ranker(tmp_path):
    """A model directory with a tree ranker on relative inputs: load_pipeline attaches it, predict
    scores the image's grasps with score_image of their features, best first; export_half keeps it."""
    from graspkit.bundled import bundled_model_dir, bundled_scene_dir
    from graspkit.pipeline.checkpoint import export_half, load_pipeline
    from graspkit.pipeline.inputs import load_scene_input, make_batch

    d = tmp_path / "model"
    shutil.copytree(bundled_model_dir("model_no_normals"), d, ignore=shutil.ignore_patterns(RANKER_DIR))
    x, y, g = _separable()
    names = list(RANKER_INPUTS)
    save_ranker(fit_tree_ranker(ranker_inputs(x, names, g), y, features=names, max_iter=30), d / RANKER_DIR)
    pipe = load_pipeline(d)
    assert isinstance(pipe.ranker, TreeRanker)
    pred = pipe.predict(make_batch([load_scene_input(bundled_scene_dir(), 0)]))
    feats = pred.rank_features[0]
    scores = np.asarray(pred.grasps[0].scores)
    assert len(scores) > 5 and np.all(np.diff(scores) <= 0)
    np.testing.assert_allclose(scores, pipe.ranker.score_image(feats), atol=1e-12)  # the sorted rows, same image
    half = export_half(d, tmp_path / "half")
    assert isinstance(load_pipeline(half).ranker, TreeRanker)


def test_tree_settings_parse_fit_set_overrides():
    from graspkit.core.errors import ConfigError
    from graspkit.pipeline.ranking import TREE_DEFAULTS, tree_settings

    got = tree_settings(["max_iter=600", "learning_rate=0.1", " max_leaf_nodes=63"])
    assert got == {"max_iter": 600, "learning_rate": 0.1, "max_leaf_nodes": 63}
    assert type(got["max_iter"]) is int and type(got["learning_rate"]) is float
    assert tree_settings([]) == {} and set(TREE_DEFAULTS) >= set(got)
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        tree_settings(["max_iter"])
    with pytest.raises(ConfigError, match="unknown setting 'depth'"):
        tree_settings(["depth=3"])
    with pytest.raises(ConfigError, match="max_iter takes a int"):
        tree_settings(["max_iter=1.5"])


def test_fit_cli_writes_a_ranker_with_its_settings(tmp_path, capsys):
    """``python -m graspkit.pipeline.ranking fit ... --set max_iter=7 --test ...``: the trees' count
    and the recorded settings follow the override; the test files' top-5 figures are printed."""
    from graspkit.core.errors import ConfigError
    from graspkit.pipeline.ranking import _main, save_rank_data

    x, y, g = _separable()
    save_rank_data(tmp_path / "a.npz", x, y, g)
    assert _main(["fit", str(tmp_path / "a.npz"), "--out", str(tmp_path / "m"), "--set", "max_iter=7",
                  "--set", "max_leaf_nodes=7", "--test", str(tmp_path / "a.npz")]) == 0  # fmt: skip
    doc = json.loads((tmp_path / "m" / RANKER_DIR / "ranker.json").read_text())
    info = doc["info"]["settings"]
    assert doc["trees"] == 7 and info["max_iter"] == 7 and info["max_leaf_nodes"] == 7
    assert info["learning_rate"] == 0.05  # the default kept
    assert "by the ranker" in capsys.readouterr().out
    with pytest.raises(ConfigError, match="not for --model mlp"):
        _main(["fit", str(tmp_path / "a.npz"), "--out", str(tmp_path / "x"), "--model", "mlp", "--set", "max_iter=3"])
