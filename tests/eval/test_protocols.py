"""The evaluation protocols end to end on miniature settings: real renders (tiny, few samples per
pixel), real MuJoCo trials, the oracle and hand-made methods; the execution path (good, missing and
table-colliding grasps), clutter-round rules, what a method is handed, and the app."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.config import compose_config, validate_config
from graspkit.core.errors import ConfigError
from graspkit.core.grasps import GraspSet
from graspkit.data.format import PlacedObject
from graspkit.data.objects import ObjectModel
from graspkit.eval.methods import build_method
from graspkit.eval.protocols import (
    MISSING,
    EvaluateConfig,
    SceneSetup,
    cell_rng,
    evaluate_task,
    execute_grasps,
    grasp_order,
    observation_batch,
    observe,
    run_clutter_protocol,
    run_clutter_round,
    summarize,
)
from graspkit.sim import TrialOutcome

TINY = ["camera.width=64", "camera.height=48", "render.spp=2", "progress=false"]
OUTCOMES = {o.value for o in TrialOutcome} | {MISSING}


pytestmark = pytest.mark.usefixtures("methods_registered")  # tests/eval/conftest.py


def _conf(*overrides: str, method: str = "oracle") -> EvaluateConfig:
    return validate_config(EvaluateConfig, compose_config("evaluate", [f"method={method}", *TINY, *overrides]))


def _box(height=0.06, name="box_test") -> PlacedObject:
    """A 4 x 5 cm box of ``height`` standing at the origin (object frame: bottom at z = 0)."""
    mesh = trimesh.creation.box((0.04, 0.05, height))
    mesh.apply_translation((0.0, 0.0, height / 2))
    model = ObjectModel(name=name, family="box", material="normal", split="familiar", mesh=mesh, params={},
                        color=(0.6, 0.3, 0.2))  # fmt: skip
    return PlacedObject(model, np.eye(4))


def _top_down(z_centre: float, width: float = 0.04) -> GraspSet:
    """A top-down grasp closing along x whose contact centre is at height ``z_centre``."""
    pose = np.diag([1.0, -1.0, -1.0, 1.0])
    pose[2, 3] = z_centre + 0.1034
    return GraspSet(pose[None], np.array([width]), "base", scores=np.array([1.0]))


# ------------------------------------------------------------------------------------ config
def test_defaults_follow_the_paper_protocol():
    conf = _conf()
    assert conf.single.positions * conf.single.grasps_per_position == 15
    assert conf.clutter.sizes == [4, 5] and conf.clutter.trials == 2 and conf.clutter.select == "nearest"
    assert conf.clutter.min_challenging == 1 and conf.clutter.max_consecutive_failures == 2
    assert conf.protocol == "both" and conf.single.style_splits == ["seen", "unseen"]


@pytest.mark.parametrize(
    ("override", "message"),
    [("clutter.min_challenging=5", "min_challenging 5 exceeds"), ("single.families=[teapot]", "teapot"),
     ("single.positions=0", "single.positions"), ("protocol=all", "protocol"), ("+bogus=1", "bogus"),
     ("+models.cgn=/x", "models: \\['cgn'\\] are not registered")],
)  # fmt: skip
def test_bad_configs_name_the_key(override, message):
    with pytest.raises(ConfigError, match=message):
        validate_config(EvaluateConfig, compose_config("evaluate", ["method=oracle", override]))


def test_a_learned_method_without_a_model_stops_at_validation_with_the_command():
    with pytest.raises(ConfigError, match=r"models\.monograsp=<dir>.*graspkit train"):
        _conf(method="monograsp")
    conf = _conf("models.depth_mono=/some/dir", method="depth_mono")  # a path given: valid
    assert conf.models["depth_mono"] == "/some/dir"


def test_cell_rng_is_a_function_of_seed_and_keys():
    a, b = cell_rng(0, "single", "mug_0000", 1).random(3), cell_rng(0, "single", "mug_0000", 1).random(3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, cell_rng(0, "single", "mug_0000", 2).random(3))
    assert not np.array_equal(a, cell_rng(1, "single", "mug_0000", 1).random(3))


# ------------------------------------------------------------------------------------ execution path
@pytest.fixture(scope="module")
def setup() -> SceneSetup:
    return SceneSetup.from_config(_conf())


def test_a_hand_placed_good_grasp_succeeds_and_a_missing_one_fails(setup):
    box = _box()
    records, batch = execute_grasps(setup, [box], _top_down(0.03), 2, seeds=7)
    assert len(records) == 2  # never fewer trials than asked for
    good, missing = records
    assert good["success"] and good["outcome"] == "success" and good["target_name"] == "box_test"
    assert good["rank"] == 0 and good["seed"] == 7 and good["width"] == pytest.approx(0.04)
    assert good["analytic"]["force_closure"] and good["analytic"]["mu_min"] == pytest.approx(0.2)
    assert not good["analytic"]["collision"]
    assert missing["outcome"] == MISSING and not missing["success"] and missing["rank"] is None
    assert missing["seed"] == 8 and "returned 1 grasp" in missing["detail"]
    assert len(batch.results) == 1


def test_a_grasp_into_the_table_is_rejected_analytically_and_fails_in_physics(setup):
    # contact centre 5 mm above the table: the 1.76 cm pads reach ~4 mm below the table top
    [rec], _ = execute_grasps(setup, [_box()], _top_down(0.005), 1)
    assert rec["analytic"]["collision"] and rec["analytic"]["rejected"] and not rec["analytic"]["force_closure"]
    assert rec["analytic"]["mu_min"] is None and rec["analytic"]["quality"] == 0.0
    assert not rec["success"] and rec["outcome"] in ("collision at pre-grasp", "collision on approach")


def test_the_analytic_check_opens_the_jaws_as_the_trial_does(setup):
    """A width predicted 2 cm too narrow on the 4 cm box: the trial opens fully and closes, so the
    object is held; the analytic check at the trial's opening (default) agrees, while the
    labeller's opening (width + 1 cm = 3 cm, inside the box) calls it a collision."""
    narrow = _top_down(0.03, width=0.02)
    [rec], _ = execute_grasps(setup, [_box()], narrow, 1, seeds=3)
    assert setup.analytic.opening == "trial" and setup.trial.open_margin is None
    assert rec["success"]
    assert not rec["analytic"]["collision"] and rec["analytic"]["force_closure"]
    width_setup = SceneSetup.from_config(_conf("analytic.opening=width"))
    [old], _ = execute_grasps(width_setup, [_box()], narrow, 1, seeds=3)
    assert old["success"] and old["analytic"]["collision"] and not old["analytic"]["force_closure"]


def test_no_grasps_at_all_gives_only_failures(setup):
    empty = GraspSet(np.zeros((0, 4, 4)), np.zeros(0), "base", scores=np.zeros(0))
    records, batch = execute_grasps(setup, [_box()], empty, 3)
    assert batch is None and [r["outcome"] for r in records] == [MISSING] * 3
    assert summarize([{"object": "b", "family": "box", "material": "normal", "object_split": "familiar",
                       "style_split": "seen", "successes": 0, "trials": records}], [])["single"]["groups"][
        "overall"] == {"successes": 0, "trials": 3, "rate": 0.0}  # fmt: skip


def test_nearest_selection_orders_by_distance_to_the_camera(setup):
    poses = np.tile(np.diag([1.0, -1.0, -1.0, 1.0]), (3, 1, 1))
    poses[:, 0, 3] = [0.3, 0.0, -0.2]
    g = GraspSet(poses, np.full(3, 0.04), "base", scores=np.array([0.9, 0.5, 0.1]))
    cam = np.eye(4)
    cam[:3, 3] = (-0.5, 0.0, 0.5)
    assert grasp_order(g, "nearest", cam, setup.gripper).tolist() == [2, 1, 0]
    assert grasp_order(g, "top", cam, setup.gripper).tolist() == [0, 1, 2]


def test_a_method_is_handed_only_what_it_consumes(setup):
    obs = observe(setup, [_box()], _camera_pose(), _a_style(), seed=3)
    assert obs.rgb.shape == (48, 64, 3) and obs.sensor_depth.shape == (48, 64)
    keys = {name: set(observation_batch([obs], build_method(name).consumes, setup))
            for name in ("depth_sensor", "depth_gt", "oracle")}  # fmt: skip
    common = {"K", "T_base_from_cam", "platform_normal"}
    assert keys["depth_sensor"] == common | {"sensor_depth"}
    assert keys["depth_gt"] == common | {"depth"}
    assert keys["oracle"] == common | {"objects", "object_parts", "obstacles"}
    rgb = observation_batch([obs], ("rgb",), setup)
    assert set(rgb) == common | {"image"} and rgb["image"].shape == (1, 3, 48, 64)


def _a_style() -> str:
    from graspkit.render import style_names

    return style_names("seen")[0]


def _camera_pose() -> np.ndarray:
    from graspkit.core.se3 import look_at

    return look_at(np.array([0.0, -0.35, 0.35]), np.array([0.0, 0.0, 0.03]))


# ------------------------------------------------------------------------------------ protocols
def test_single_object_protocol_with_the_oracle_end_to_end(tmp_path):
    """2 style splits x 1 position x 2 grasps of one can: real renders and trials, through the app."""
    cfg = compose_config("evaluate", ["method=oracle", *TINY, "protocol=single", "single.object_splits=[familiar]",
                                      "single.families=[can]", "single.positions=1", "single.grasps_per_position=2",
                                      "single.materials=null", f"output_dir={tmp_path}"])  # fmt: skip
    rate = evaluate_task(cfg)
    doc = json.loads((tmp_path / "results.json").read_text())
    for f in ("results.md", "results.csv", "results.png"):
        assert (tmp_path / f).stat().st_size > 0
    recs = doc["single"]
    assert [(r["object"], r["style_split"], r["position"]) for r in recs] == [
        ("can_0000", "seen", 0), ("can_0000", "unseen", 0)]  # fmt: skip
    trials = [t for r in recs for t in r["trials"]]
    assert len(trials) == 4 and all(t["outcome"] in OUTCOMES for t in trials)
    assert all(t["target_name"] == "can_0000" and t["analytic"] is not None for t in trials)
    # the oracle's reachable antipodal grasps on a can hold in physics and pass the analytic check
    assert all(t["success"] for t in trials) and rate == 1.0
    assert all(t["analytic"]["force_closure"] for t in trials)
    assert doc["metrics"]["single"]["groups"]["familiar/unseen"] == {"successes": 2, "trials": 2, "rate": 1.0}
    seen, unseen = recs  # paired design: same pose and camera, a style of each split
    assert seen["cell"]["T_world_from_obj"] == unseen["cell"]["T_world_from_obj"]
    assert seen["cell"]["T_base_from_cam"] == unseen["cell"]["T_base_from_cam"]
    from graspkit.render import style_names

    assert seen["cell"]["style"] in style_names("seen") and unseen["cell"]["style"] in style_names("unseen")
    assert doc["method"]["name"] == "oracle" and doc["config"]["single"]["families"] == ["can"]
    assert "| can_0000 | can |" in (tmp_path / "results.md").read_text()


def test_clutter_round_with_the_oracle_removes_objects_by_the_rules():
    # seed 3: a cocktail glass and a spoon
    conf = _conf("seed=3", "clutter.sizes=[2]", "clutter.scenes_per_size=1", "clutter.trials=1")
    [rnd] = run_clutter_protocol(conf, build_method("oracle"))
    assert rnd["size"] == 2 and rnd["initial"] == 2 and len(rnd["objects"]) == 2
    assert any(o["material"] in ("transparent", "reflective") for o in rnd["objects"])  # min_challenging
    assert rnd["completion"] == rnd["removed"] / 2
    assert rnd["end"] in ("cleared", "no grasp found", "2 consecutive failures")
    present = [o["name"] for o in rnd["objects"]]
    for a in rnd["attempts"]:
        assert a["objects"] == present  # what the camera saw is what was left
        if a["trial"] is not None and a["trial"]["success"]:
            present = [n for n in present if n != a["trial"]["target_name"] and n not in a["fell_off"]]
        elif a["trial"] is not None:
            present = [n for n in present if n not in a["fell_off"]]
    assert rnd["removed"] == sum(bool(a["trial"] and a["trial"]["success"]) for a in rnd["attempts"])
    assert rnd["removed"] >= 1  # the oracle lifts the glass
    if rnd["end"] == "cleared":
        assert present == [] and rnd["removed"] + len(rnd["fell_off"]) == 2


class _FixedMethod:
    """Always the same grasps (base frame), whatever the scene."""

    consumes = ("rgb",)

    def __init__(self, grasps: GraspSet) -> None:
        self.name, self.grasps = "fixed", grasps

    def predict_grasps(self, batch):
        assert "depth" not in batch and "objects" not in batch
        return [self.grasps]

    def describe(self):
        return {"name": self.name}


def test_clutter_round_ends_when_no_grasp_is_found(setup):
    conf = _conf()
    empty = GraspSet(np.zeros((0, 4, 4)), np.zeros(0), "base", scores=np.zeros(0))
    objs = [_box(name="a"), PlacedObject(_box(name="b").model, _shifted(0.12))]
    out = run_clutter_round(conf, _FixedMethod(empty), objs, _camera_pose(), _a_style(), seed=1, setup=setup)
    assert out["end"] == "no grasp found" and out["removed"] == 0 and out["completion"] == 0.0
    assert out["n_attempts"] == 0 and out["attempts"][0]["result"] == "no grasp found"


def test_clutter_round_ends_after_two_consecutive_failures(setup):
    conf = _conf()
    air = _top_down(0.5)  # half a metre above everything: closes on nothing
    objs = [_box(name="a"), PlacedObject(_box(name="b").model, _shifted(0.12))]
    out = run_clutter_round(conf, _FixedMethod(air), objs, _camera_pose(), _a_style(), seed=1, setup=setup)
    assert out["end"] == "2 consecutive failures" and out["n_attempts"] == 2 and out["removed"] == 0
    assert [a["trial"]["outcome"] for a in out["attempts"]] == ["no contact", "no contact"]


def test_clutter_round_removes_the_lifted_object_then_continues(setup):
    conf = _conf()
    objs = [_box(name="a"), PlacedObject(_box(name="b").model, _shifted(0.15))]
    out = run_clutter_round(conf, _FixedMethod(_top_down(0.03)), objs, _camera_pose(), _a_style(), seed=1,
                            setup=setup)  # fmt: skip
    first = out["attempts"][0]
    assert first["trial"]["success"] and first["trial"]["target_name"] == "a" and first["result"] == "removed a"
    # then the same grasp closes on the empty spot where `a` stood, twice: the round stops
    assert out["attempts"][1]["objects"] == ["b"] and out["removed"] == 1 and out["completion"] == 0.5
    assert out["end"] == "2 consecutive failures" and out["n_attempts"] == 3


def test_clutter_round_every_grasp_records_each_outcome_and_leaves_the_round_unchanged(setup):
    """Rank data in clutter: the lifting grasp and one half a metre up, each executed from the
    attempt's scene (True, False); the round itself is the one without ``every_grasp``."""
    conf = _conf()
    good, air = _top_down(0.03), _top_down(0.5)
    two = GraspSet(np.concatenate([np.asarray(good.poses), np.asarray(air.poses)]), np.array([0.04, 0.04]), "base",
                   scores=np.array([1.0, 0.5]))  # fmt: skip
    objs = [_box(name="a"), PlacedObject(_box(name="b").model, _shifted(0.15))]
    plain = run_clutter_round(conf, _FixedMethod(two), objs, _camera_pose(), _a_style(), seed=1, setup=setup)
    every = run_clutter_round(conf, _FixedMethod(two), objs, _camera_pose(), _a_style(), seed=1, setup=setup,
                              every_grasp=True)  # fmt: skip
    assert every["attempts"][0]["every_grasp"] == [True, False]
    assert all(len(a["every_grasp"]) == 2 for a in every["attempts"])
    for a in every["attempts"]:
        a.pop("every_grasp")
    assert every == plain


def test_clutter_rank_data_arrays_align_features_with_attempts():
    from graspkit.eval.protocols.app import clutter_rank_data_arrays
    from graspkit.pipeline.ranking import RANK_FEATURES

    F = len(RANK_FEATURES)
    rounds = [{"attempts": [{"every_grasp": [True, False]}, {"result": "no grasp found"}]},
              {"attempts": [{"every_grasp": [False]}]}]  # fmt: skip
    feats = [np.ones((2, F)), np.zeros((0, F)), 2 * np.ones((1, F))]
    x, y, g = clutter_rank_data_arrays(rounds, feats)
    assert x[:, 0].tolist() == [1.0, 1.0, 2.0] and y.tolist() == [1, 0, 0] and g.tolist() == [0, 0, 2]
    with pytest.raises(ConfigError, match="clutter attempts"):
        clutter_rank_data_arrays(rounds, feats[:2])
    with pytest.raises(ConfigError, match="feature rows"):
        clutter_rank_data_arrays(rounds, [np.ones((3, F)), *feats[1:]])


def _shifted(x: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x
    return T


def test_a_protocol_cell_is_deterministic_per_seed():
    from graspkit.eval.protocols import run_single_protocol

    conf = _conf("single.object_splits=[unfamiliar]", "single.families=[jar]", "single.positions=1",
                 "single.grasps_per_position=1", "single.style_splits=[unseen]", "analytic.enabled=false")  # fmt: skip
    method = build_method("oracle", {"n_samples": 80, "n_rotations": 4})
    a, b = (run_single_protocol(conf, method) for _ in range(2))
    for r in (*a, *b):
        r.pop("predict_seconds")
        assert r["trials"][0]["analytic"] is None  # the analytic check is off
    assert a == b
    other = run_single_protocol(conf.model_copy(update={"seed": 1}), method)
    assert other[0]["cell"]["T_world_from_obj"] != a[0]["cell"]["T_world_from_obj"]


def test_grasps_outside_the_base_frame_are_refused(setup):
    from graspkit.core.errors import FrameError

    cam = GraspSet(_top_down(0.03).poses, np.array([0.04]), "camera", scores=np.array([1.0]))
    with pytest.raises(FrameError, match="base frame"):
        execute_grasps(setup, [_box()], cam, 1)


def test_materials_option_evaluates_each_shape_in_each_material_its_family_takes():
    from graspkit.eval.protocols import run_single_protocol

    conf = _conf("single.object_splits=[familiar]", "single.families=[can]", "single.positions=1",
                 "single.grasps_per_position=1", "single.style_splits=[seen]",
                 "single.materials=[normal,reflective,transparent]")  # fmt: skip
    empty = GraspSet(np.zeros((0, 4, 4)), np.zeros(0), "base", scores=np.zeros(0))
    recs = run_single_protocol(conf, _FixedMethod(empty))
    # cans are reflective (0.7) or normal (0.3), never glass
    assert [(r["object"], r["material"]) for r in recs] == [
        ("can_0000 (normal)", "normal"), ("can_0000 (reflective)", "reflective")]  # fmt: skip
    assert recs[0]["cell"]["T_world_from_obj"] == recs[1]["cell"]["T_world_from_obj"]  # same shape, same pose
    assert recs[0]["cell"]["style"] == recs[1]["cell"]["style"]
    groups = summarize(recs, [])["single"]["groups"]
    assert "material/transparent" not in groups and groups["material/reflective"]["trials"] == 1


def test_the_default_protocol_has_every_material_class():
    """``graspkit evaluate``'s default single-object protocol puts every material class in each object
    split, so no "By material" row is empty (the same shapes in each class their family takes)."""
    from graspkit.data.objects import FAMILIES, families_in_split

    conf = _conf()
    assert conf.single.materials == ["normal", "reflective", "transparent"]
    for split in conf.single.object_splits:
        taken = {m for f in families_in_split(split) for m in FAMILIES[f].materials if m in conf.single.materials}
        assert taken == {"normal", "reflective", "transparent"}, split


def test_wilson_interval_by_hand():
    from graspkit.eval.report import wilson_interval

    lo, hi = wilson_interval(50, 100)  # p = 0.5: centre 0.5, half-width 1.96 sqrt(0.0025 + 3.84 / 40000) / 1.0384
    assert (lo, hi) == (pytest.approx(0.40383, abs=1e-5), pytest.approx(0.59617, abs=1e-5))
    lo, hi = wilson_interval(15, 15)  # all successes: [n / (n + z^2), 1]
    assert lo == pytest.approx(15 / (15 + 1.959963984540054**2), rel=1e-12) and hi == 1.0
    assert wilson_interval(0, 10)[0] == 0.0


def _slab(name="slab_test", at=(0.15, 0.0)) -> PlacedObject:
    """A 12 x 12 x 2.5 cm slab lying flat: wider than the 8 cm opening both ways, too thin to pinch
    from the side (the fingertips reach 8.8 mm below the contact line), so no reachable grasp."""
    mesh = trimesh.creation.box((0.12, 0.12, 0.025))
    mesh.apply_translation((0.0, 0.0, 0.0125))
    model = ObjectModel(name=name, family="box", material="normal", split="familiar", mesh=mesh, params={},
                        color=(0.6, 0.3, 0.2))  # fmt: skip
    T = np.eye(4)
    T[:2, 3] = at
    return PlacedObject(model, T)


def test_clutter_piles_are_dropped_again_until_every_object_is_graspable(setup, monkeypatch):
    from graspkit.data import generate
    from graspkit.eval.protocols.clutter import place_graspable

    piles = iter([[_box(name="a"), _slab()], [_box(name="a"), _slab()], [_box(name="a")]])
    calls = []

    def fake_settle(gen, models, rng):
        calls.append(1)
        return next(piles)

    monkeypatch.setattr(generate, "settle_scene_objects", fake_settle)
    cc = _conf().clutter
    placed, rejected = place_graspable(setup, None, [], np.random.default_rng(0), cc, np.random.default_rng(1))
    assert [o.name for o in placed] == ["a"] and rejected == [["slab_test"], ["slab_test"]] and len(calls) == 3
    # at most max_placements settlings: the last is kept with its ungraspable objects recorded
    piles = iter([[_slab()]] * 5)
    calls.clear()
    two = cc.model_copy(update={"max_placements": 2})
    placed, rejected = place_graspable(setup, None, [], np.random.default_rng(0), two, np.random.default_rng(1))
    assert len(calls) == 2 and rejected == [["slab_test"], ["slab_test"]] and placed[0].name == "slab_test"
    # off: the first settling, unchecked
    piles = iter([[_slab()]])
    calls.clear()
    off = cc.model_copy(update={"require_graspable": False})
    placed, rejected = place_graspable(setup, None, [], np.random.default_rng(0), off, np.random.default_rng(1))
    assert len(calls) == 1 and rejected == [] and placed[0].name == "slab_test"


# ------------------------------------------------------------------ the failed-grasp memory (avoid_failed)
def test_avoid_failed_order_moves_grasps_near_a_failure_last_hand_worked():
    from graspkit.eval.protocols import avoid_failed_order

    centres = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.05, 0, 0], [0.10, 0, 0]])
    failed = np.array([[0.0, 0, 0]])
    # 0 and 1 lie within 2 cm of the failure (1 at exactly 1 cm counts: inclusive), 2 and 3 do not
    order, n = avoid_failed_order(np.array([0, 1, 2, 3]), centres, failed, 0.02)
    assert order.tolist() == [2, 3, 0, 1] and n == 2
    order, n = avoid_failed_order(np.array([1, 3, 0, 2]), centres, failed, 0.01)
    assert order.tolist() == [3, 2, 1, 0] and n == 2
    # a second failure at 10 cm: everything is near one; the order is kept
    order, n = avoid_failed_order(np.array([3, 2, 1, 0]), centres, np.array([[0.0, 0, 0], [0.1, 0, 0]]), 0.05)
    assert order.tolist() == [3, 2, 1, 0] and n == 4
    for radius, fails in ((0.0, failed), (0.05, np.zeros((0, 3)))):  # off, or nothing failed yet
        order, n = avoid_failed_order(np.array([2, 0, 3, 1]), centres, fails, radius)
        assert order.tolist() == [2, 0, 3, 1] and n == 0
    with pytest.raises(ConfigError, match="avoid_failed"):
        avoid_failed_order(np.array([0]), centres, failed, -0.01)
    with pytest.raises(ConfigError, match="index"):
        avoid_failed_order(np.array([0, 4]), centres, failed, 0.01)
    with pytest.raises(Exception, match="avoid_failed"):
        _conf("clutter.avoid_failed=-0.01")


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 12), st.integers(0, 4), st.floats(0.0, 0.3), st.integers(0, 2**31 - 1))
def test_avoid_failed_order_is_a_stable_partition_property(n, f, radius, seed):
    from graspkit.eval.protocols import avoid_failed_order

    rng = np.random.default_rng(seed)
    centres, failed = rng.uniform(-0.2, 0.2, (n, 3)), rng.uniform(-0.2, 0.2, (f, 3))
    order = rng.permutation(n)
    got, n_near = avoid_failed_order(order, centres, failed, radius)
    # slow reference, straight from the definition
    near = [radius > 0 and any(np.linalg.norm(centres[i] - c) <= radius for c in failed) for i in order]
    ref = [i for i, m in zip(order, near, strict=True) if not m] + [i for i, m in zip(order, near, strict=True) if m]
    assert got.tolist() == ref and n_near == sum(near)


def test_clutter_round_with_avoid_failed_tries_another_grasp_after_a_failure(setup):
    """The method always returns a grasp half a metre up (best scored) and one that lifts box ``a``.
    Stateless (the default), the round repeats the first and ends after two failures; with the
    memory, the failure moves it back, the box is lifted, and the memory starts again after the
    removal."""
    good, air = _top_down(0.03), _top_down(0.5)
    two = GraspSet(np.concatenate([np.asarray(air.poses), np.asarray(good.poses)]), np.array([0.04, 0.04]), "base",
                   scores=np.array([1.0, 0.5]))  # fmt: skip
    objs = [_box(name="a"), PlacedObject(_box(name="b").model, _shifted(0.15))]
    plain = run_clutter_round(_conf("clutter.select=top"), _FixedMethod(two), objs, _camera_pose(), _a_style(),
                              seed=1, setup=setup)  # fmt: skip
    assert plain["end"] == "2 consecutive failures" and plain["removed"] == 0 and plain["n_attempts"] == 2
    assert all("avoided" not in a for a in plain["attempts"])
    out = run_clutter_round(_conf("clutter.select=top", "clutter.avoid_failed=0.03"), _FixedMethod(two), objs,
                            _camera_pose(), _a_style(), seed=1, setup=setup)  # fmt: skip
    results = [a["result"] for a in out["attempts"]]
    assert results == ["failed", "removed a", "failed", "failed"] and out["removed"] == 1
    assert [a["avoided"] for a in out["attempts"]] == [0, 1, 0, 1]
    # after the removal the memory is empty: the best-scored grasp first again, then the other one
    assert out["attempts"][2]["trial"]["rank"] == 0 and out["attempts"][3]["trial"]["rank"] == 1
    assert out["end"] == "2 consecutive failures"
