"""Grasp methods of the evaluation protocols (graspkit.eval.methods, graspkit.builtin.methods):
registration, declared inputs, best-first ordering, missing models, the MonoGraspNet checkpoint
adapter (an untrained pipeline saved and loaded back) and the oracle's reachability filter."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch
import trimesh

import graspkit.builtin.methods as builtin_methods
from graspkit.core.errors import ConfigError, FieldError, FrameError
from graspkit.core.grasps import GraspSet, grasp_pose_errors
from graspkit.core.gripper import ParallelJawGripper
from graspkit.eval.methods import (
    INPUTS,
    DepthBaselineMethod,
    GraspMethod,
    OracleMethod,
    OracleSettings,
    PipelineMethod,
    build_method,
    load_monograsp_method,
    sort_best_first,
)
from graspkit.registry import Registry

METHODS = ("depth_gt", "depth_mono", "depth_sensor", "monograsp", "monograsp_no_normals", "oracle")


pytestmark = pytest.mark.usefixtures("methods_registered")  # tests/eval/conftest.py


def test_plugin_registers_every_method_in_the_method_slot():
    reg = Registry(autoload=False)
    if "oracle" not in reg.names("method"):
        reg.register_plugin(builtin_methods, "graspkit.builtin.methods")
    assert tuple(reg.names("method")) == METHODS
    assert reg.get("method", "depth_sensor").plugin == "graspkit.builtin.methods"


@pytest.mark.parametrize(
    ("name", "consumes", "cls"),
    [("depth_sensor", ("sensor_depth",), DepthBaselineMethod), ("depth_gt", ("gt_depth",), DepthBaselineMethod),
     ("oracle", ("gt_objects",), OracleMethod)],
)  # fmt: skip
def test_methods_declare_what_they_consume(name, consumes, cls):
    m = build_method(name)
    assert isinstance(m, cls) and isinstance(m, GraspMethod)
    assert m.name == name and m.consumes == consumes
    assert set(m.consumes) <= set(INPUTS)
    assert m.describe()["consumes"] == list(consumes)


@pytest.mark.parametrize(
    ("name", "option", "command"),
    [("monograsp", "checkpoint", "graspkit train output_dir=models/monograsp"),
     ("monograsp_no_normals", "checkpoint", "graspkit train normal_source=none"),
     ("depth_mono", "model_dir", "train_mono_depth(")],
)  # fmt: skip
def test_missing_models_name_the_command_that_makes_them(name, option, command):
    with pytest.raises(ConfigError) as err:
        build_method(name)
    msg = str(err.value)
    assert f"{option} is null" in msg and command in msg and f"models.{name}=<dir>" in msg


def test_a_checkpoint_that_does_not_exist_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match=r"does not exist.*graspkit train"):
        build_method("monograsp", models={"monograsp": str(tmp_path / "nothing")})


def test_unknown_method_lists_the_registered_ones():
    with pytest.raises(ConfigError, match=r"registered methods: .*oracle"):
        build_method("cgn")


def _scored(scores, frame="base", n=None) -> GraspSet:
    n = len(scores) if n is None else n
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = np.arange(n)  # tells the grasps apart
    return GraspSet(poses, np.full(n, 0.04), frame, scores=None if scores is None else np.asarray(scores))


def test_sort_best_first_is_descending_and_stable():
    g = sort_best_first(_scored([0.2, 0.9, 0.5, 0.9]), "t")
    assert g.poses[:, 0, 3].tolist() == [1.0, 3.0, 2.0, 0.0]  # ties (0.9, 0.9) keep their order
    assert g.scores.tolist() == [0.9, 0.9, 0.5, 0.2]


def test_sort_best_first_refuses_other_frames_and_unscored_grasps():
    with pytest.raises(FrameError, match="base frame"):
        sort_best_first(_scored([0.1], frame="camera"), "t")
    with pytest.raises(FieldError, match="no scores"):
        sort_best_first(_scored(None, n=2), "t")


# ------------------------------------------------------------------------------------ monograsp
def _saved_pipeline(root, normal_source: str, normal_options: dict | None = None) -> str:
    """An untrained MonoGraspNet pipeline written as a model directory (the format of graspkit train)."""
    from graspkit.pipeline.pipeline import GraspPipeline, PipelineConfig
    from graspkit.train.checkpoint import config_document, save_model

    cfg = PipelineConfig(
        representation={"name": "monograsp"},
        detector={"name": "heatmap", "options": {"backbone": "test_resnet", "neck_channels": 8, "head_channels": 8}},
        normal_source={"name": normal_source, "options": dict(normal_options or {})},
        head={"name": "dwa", "options": {"hidden_dim": 8}},
        backbone={"name": "mobilenetv3_small"},
        crop={"radius": 8, "size": 32},
        top_k=6,
        score_threshold=0.0,
    )
    torch.manual_seed(0)
    pipe = GraspPipeline.from_config(cfg)
    save_model(root, pipe, config_document(cfg.model_dump(mode="json"), None))
    return str(root)


@pytest.fixture(scope="module")
def oracle_normals_checkpoint(tmp_path_factory) -> str:
    return _saved_pipeline(tmp_path_factory.mktemp("mono_oracle_normals"), "oracle")


def _batch(H=48, W=64):
    from graspkit.core.camera import CameraIntrinsics
    from graspkit.core.se3 import look_at

    K = CameraIntrinsics.from_fov(W, H, 50.0)
    T = look_at(np.array([0.0, -0.4, 0.4]), np.zeros(3))
    normals = np.zeros((1, 3, H, W), np.float32)
    normals[:, 2] = -1.0  # facing the camera
    return {"image": torch.rand(1, 3, H, W, generator=torch.Generator().manual_seed(0)),
            "K": torch.as_tensor(K.K[None]), "T_base_from_cam": torch.as_tensor(T[None]),
            "platform_normal": torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64),
            "normals": torch.as_tensor(normals), "normal_valid": torch.ones(1, 1, H, W, dtype=torch.bool)}  # fmt: skip


def test_monograsp_adapter_loads_the_checkpoint_and_ranks_base_frame_grasps(oracle_normals_checkpoint):
    m = build_method("monograsp", models={"monograsp": oracle_normals_checkpoint})
    assert isinstance(m, PipelineMethod)
    assert m.consumes == ("rgb", "gt_normals")  # the oracle normal source reads the GT normals
    assert m.describe()["trained_normal_source"] == "OracleNormalSource"
    [g] = m.predict_grasps(_batch())
    assert g.frame == "base" and len(g) <= 6
    assert np.all(np.diff(np.asarray(g.scores)) <= 0)


def test_the_no_normals_ablation_refuses_a_checkpoint_trained_with_normals(oracle_normals_checkpoint):
    with pytest.raises(ConfigError, match=r"trained with normals.*normal_source=none"):
        build_method("monograsp_no_normals", {"checkpoint": oracle_normals_checkpoint})


def test_overriding_the_normal_source_recomposes_and_checks_the_head(oracle_normals_checkpoint, tmp_path):
    # `none` gives 3-channel crops and needs a head that regresses n_x: this head does neither
    with pytest.raises(ConfigError, match=r"does not fit normal_source='none'.*graspkit train normal_source=none"):
        load_monograsp_method(oracle_normals_checkpoint, normal_source="none")
    # a weightless source with the same output (3 channels) fits and changes what is consumed
    m = load_monograsp_method(oracle_normals_checkpoint, normal_source="from_depth")
    assert m.consumes == ("rgb", "gt_depth")
    assert m.name == "monograsp[normal_source=from_depth]"  # its own column in a comparison
    with pytest.raises(ConfigError, match="trainable weights"):
        load_monograsp_method(oracle_normals_checkpoint, normal_source="learned",
                              normal_source_options={"backbone": "test_resnet"})  # fmt: skip


def test_a_no_normals_checkpoint_is_accepted_by_the_ablation(tmp_path):
    m = build_method("monograsp_no_normals", {"checkpoint": _saved_pipeline(tmp_path, "none")})
    assert m.consumes == ("rgb",)  # RGB only: no depth, no normals
    [g] = m.predict_grasps({k: v for k, v in _batch().items() if k not in ("normals", "normal_valid")})
    assert g.frame == "base"


def test_a_pipeline_that_reads_ground_truth_keypoints_is_refused():
    from graspkit.pipeline.pipeline import GraspPipeline, PipelineConfig

    cfg = PipelineConfig(representation={"name": "monograsp"}, detector={"name": "oracle"},
                         normal_source={"name": "oracle"}, head={"name": "dwa", "options": {"hidden_dim": 8}},
                         backbone={"name": "mobilenetv3_small"}, crop={"radius": 8, "size": 32})  # fmt: skip
    with pytest.raises(ConfigError, match=r"reads batch\['keypoints'\]"):
        PipelineMethod(GraspPipeline.from_config(cfg))


# ------------------------------------------------------------------------------------ oracle
@dataclass
class _Placed:
    mesh: trimesh.Trimesh
    T_world_from_obj: np.ndarray


def _box_scene(extents=(0.05, 0.05, 0.08)):
    from graspkit.data.generate import table_mesh

    box = trimesh.creation.box(extents)
    box.apply_translation((0.0, 0.0, extents[2] / 2))
    T = np.eye(4)
    T[:2, 3] = (0.05, -0.02)
    return [_Placed(box, T)], [(table_mesh((0.6, 0.6)), np.eye(4))]


def test_oracle_grasps_are_reachable_scored_and_sorted():
    from graspkit.data.labels import collision_free_mask

    objects, obstacles = _box_scene()
    m = OracleMethod(OracleSettings(n_samples=120, n_rotations=4, max_grasps=40, seed=3, verify=False))
    [g] = m.predict_grasps({"objects": [objects], "obstacles": [obstacles],
                            "platform_normal": np.array([[0.0, 0.0, 1.0]])})  # fmt: skip
    assert 0 < len(g) <= 40 and g.frame == "base"
    s = np.asarray(g.scores)
    assert np.all(np.diff(s) <= 0) and np.all((s >= 0) & (s <= 1))
    scene = [*obstacles, (objects[0].mesh, objects[0].T_world_from_obj)]
    gripper = ParallelJawGripper.panda()
    assert collision_free_mask(g, scene, gripper).all()  # fully open at the grasp pose
    back = np.eye(4)
    back[2, 3] = -0.05  # the pre-grasp pose
    pre = GraspSet(g.poses @ back, g.widths, "base")
    assert collision_free_mask(pre, scene, gripper).all()
    # the score formula, by hand, for the best grasp: top-down term + centre-of-mass term
    com = objects[0].T_world_from_obj[:3, 3] + (0.0, 0.0, 0.04)
    d = np.linalg.norm(g.centers()[0] - com)
    want = 0.5 * (1.0 - g.approach[0, 2]) / 2.0 + 0.5 * max(0.0, 1.0 - d / (np.linalg.norm((0.05, 0.05, 0.08)) / 2))
    assert s[0] == pytest.approx(want, abs=1e-9)


def test_oracle_depth_margin_keeps_the_grasps_with_room_behind_the_contacts():
    """depth_margin: the grasps kept are exactly those of depth_margin=0 whose open hand is also
    clear 2 cm (and 1 cm) deeper along the approach (checked here by moving the poses directly)."""
    from graspkit.data.labels import collision_free_mask

    objects, obstacles = _box_scene()
    batch = {"objects": [objects], "obstacles": [obstacles], "platform_normal": np.array([[0.0, 0.0, 1.0]])}
    kw = dict(n_samples=120, n_rotations=4, max_grasps=400, seed=3, verify=False)
    [plain] = OracleMethod(OracleSettings(**kw)).predict_grasps(batch)
    [roomy] = OracleMethod(OracleSettings(depth_margin=0.02, **kw)).predict_grasps(batch)
    scene = [*obstacles, (objects[0].mesh, objects[0].T_world_from_obj)]
    gripper = ParallelJawGripper.panda()
    ok = np.ones(len(plain), dtype=bool)
    for t in (0.01, 0.02):
        deeper = np.eye(4)
        deeper[2, 3] = t
        ok &= collision_free_mask(GraspSet(plain.poses @ deeper, plain.widths, "base"), scene, gripper)
    assert 0 < len(roomy) == ok.sum() < len(plain)
    np.testing.assert_allclose(roomy.poses, plain.poses[ok])
    with pytest.raises(ConfigError, match="depth_margin"):
        OracleMethod(OracleSettings(depth_margin=-0.01))


def test_oracle_is_deterministic_per_seed_and_needs_the_objects():
    objects, obstacles = _box_scene()
    batch = {"objects": [objects], "obstacles": [obstacles], "platform_normal": np.array([[0.0, 0.0, 1.0]])}
    a = OracleMethod(OracleSettings(n_samples=60, n_rotations=2, seed=1)).predict_grasps(batch)[0]
    b = OracleMethod(OracleSettings(n_samples=60, n_rotations=2, seed=1)).predict_grasps(batch)[0]
    np.testing.assert_array_equal(a.poses, b.poses)
    with pytest.raises(FieldError, match="gt_objects"):
        OracleMethod().predict_grasps({"platform_normal": batch["platform_normal"]})


def test_oracle_returns_only_grasps_that_held_in_physics():
    """verify=True (the default): the analytic ranking (verify=False) filtered to the grasps that held
    their object alone through the lift -- those that held through the shake too first (scores in
    [0.5, 1]), then those that slipped only while shaken ([0, 0.5)), best first within each;
    re-running them in MuJoCo gives the same outcomes."""
    from graspkit.sim import verify_grasps

    objects, obstacles = _box_scene(extents=(0.05, 0.05, 0.12))
    batch = {"objects": [objects], "obstacles": [obstacles], "platform_normal": np.array([[0.0, 0.0, 1.0]])}
    kw = dict(n_samples=80, n_rotations=4, seed=2, verify_budget=12, verify_until=4)
    [plain] = OracleMethod(OracleSettings(verify=False, **kw)).predict_grasps(batch)
    [held] = OracleMethod(OracleSettings(**kw)).predict_grasps(batch)
    assert 0 < len(held) <= 12 and len(held) < len(plain)
    rows = np.array([int(np.flatnonzero(np.all(np.isclose(plain.poses, p), axis=(1, 2)))[0]) for p in held.poses])
    assert max(rows) < 12  # only the budget was tried
    o = objects[0]
    codes = verify_grasps(o.mesh, o.T_world_from_obj, held.poses, held.widths, seeds=[2 + int(r) for r in rows])
    assert set(codes.tolist()) <= {0, 5} and (codes == 0).any()  # success, or slipped during shake only
    scores = np.asarray(held.scores)
    assert np.all(np.diff(scores) <= 0) and np.all((scores >= 0.5) == (codes == 0))
    for tier in (codes == 0, codes == 5):
        assert list(rows[tier]) == sorted(rows[tier])  # best first within a tier


# ------------------------------------------------------------------------------------ diagnosis ladder
def _ray_cast_depth(meshes, K, T_base_from_cam):
    """GT depth (camera z, m; 0 = no hit) of base-frame meshes by ray casting every pixel centre."""
    rays_cam = K.pixel_rays().reshape(-1, 3)
    R, c = T_base_from_cam[:3, :3], T_base_from_cam[:3, 3]
    scene = trimesh.util.concatenate(meshes)
    locs, idx, _ = scene.ray.intersects_location(np.broadcast_to(c, rays_cam.shape), rays_cam @ R.T,
                                                 multiple_hits=False)  # fmt: skip
    depth = np.zeros(len(rays_cam))
    depth[idx] = ((locs - c) @ R)[:, 2]
    return depth.reshape(K.height, K.width)


@pytest.fixture(scope="module")
def box_observation():
    """The box scene seen from above at 64 x 96 with its ray-cast GT depth, as a method batch."""
    from graspkit.core.camera import CameraIntrinsics
    from graspkit.core.se3 import look_at

    objects, obstacles = _box_scene()
    K = CameraIntrinsics.from_fov(96, 64, 50.0)
    T = look_at(np.array([0.05, -0.32, 0.42]), np.array([0.05, -0.02, 0.04]))
    meshes = [obstacles[0][0].copy(), objects[0].mesh.copy().apply_transform(objects[0].T_world_from_obj)]
    depth = _ray_cast_depth(meshes, K, T)
    return {"image": torch.rand(1, 3, 64, 96, generator=torch.Generator().manual_seed(2)),
            "K": torch.as_tensor(K.K[None]), "T_base_from_cam": torch.as_tensor(T[None]),
            "platform_normal": torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64),
            "depth": torch.as_tensor(depth[None, None], dtype=torch.float32),
            "normals": torch.tensor([0.0, 0.0, -1.0]).reshape(1, 3, 1, 1).expand(1, 3, 64, 96).contiguous(),
            "normal_valid": torch.ones(1, 1, 64, 96, dtype=torch.bool),  # facing the camera (fields: n_x oracle)
            "objects": [objects], "obstacles": [obstacles]}  # fmt: skip


def test_ground_truth_stages_decode_the_oracles_visible_grasps(oracle_normals_checkpoint, box_observation):
    """detector=oracle + every field from ground truth: the pipeline returns the oracle's grasps whose
    P1 is visible, best first, to float32 precision -- the top rung of the ladder is the oracle."""
    from graspkit.data.labels import visible_keypoints

    settings = OracleSettings(n_samples=120, n_rotations=4, max_grasps=40, seed=0)
    m = load_monograsp_method(oracle_normals_checkpoint, detector="oracle", oracle_fields=["n_x", "d", "w", "phi"],
                              top_k=40)  # fmt: skip
    m.labels.oracle = OracleMethod(settings)
    assert m.name == "monograsp[detector=oracle,oracle_fields=n_x+d+w+phi,top_k=40]"
    assert set(m.consumes) == {"rgb", "gt_objects", "gt_depth", "gt_normals"}
    [g] = m.predict_grasps(box_observation)
    [ref] = OracleMethod(settings).predict_grasps(box_observation)
    from graspkit.core import CameraIntrinsics, se3

    K = CameraIntrinsics.from_K(box_observation["K"][0].numpy(), 96, 64)
    T = box_observation["T_base_from_cam"][0].numpy()
    kp = visible_keypoints(ref.transformed(se3.pose_inverse(T), "camera"), box_observation["depth"][0, 0].numpy(), K)
    assert 0 < kp.n_valid < len(ref)  # the far side of the box is hidden
    want = kp.grasps.subset(np.flatnonzero(kp.valid)).transformed(T, "base")
    assert len(g) == len(want)
    dt, dR, dw = (np.asarray(e) for e in grasp_pose_errors(g, want, symmetric=False))
    assert dt.max() < 2e-5 and dR.max() < 1e-3 and dw.max() < 1e-6


def test_each_ladder_rung_learns_one_stage(oracle_normals_checkpoint, box_observation):
    from graspkit.eval.methods import ladder_overrides, ladder_stages

    pipe = load_monograsp_method(oracle_normals_checkpoint).pipeline
    assert ladder_stages(pipe) == ("detector", "normals", "d", "w", "phi")
    assert ladder_overrides(pipe, "ground_truth") == ("oracle", "oracle", ("d", "w", "phi"))
    assert ladder_overrides(pipe, "learned") == (None, None, ())
    assert ladder_overrides(pipe, "detector") == (None, "oracle", ("d", "w", "phi"))
    assert ladder_overrides(pipe, "normals") == ("oracle", None, ("d", "w", "phi"))
    assert ladder_overrides(pipe, "w") == ("oracle", "oracle", ("d", "phi"))
    names = {r: load_monograsp_method(oracle_normals_checkpoint, ladder=r).name
             for r in ("ground_truth", "detector", "d", "learned")}  # fmt: skip
    assert names == {"ground_truth": "monograsp[gt=all]", "detector": "monograsp[learned=detector]",
                     "d": "monograsp[learned=d]", "learned": "monograsp[learned=all]"}  # fmt: skip
    m = load_monograsp_method(oracle_normals_checkpoint, ladder="d")
    assert m.pipeline.oracle_fields == ("w", "phi") and m.describe()["ladder"]["ground_truth"] == [
        "detector", "normals", "w", "phi"]  # fmt: skip
    [g] = m.predict_grasps(box_observation)  # runs with the learned (untrained) depth
    assert g.frame == "base"
    with pytest.raises(ConfigError, match=r"'x' is not a rung.*'ground_truth', 'learned', 'detector'"):
        load_monograsp_method(oracle_normals_checkpoint, ladder="x")
    with pytest.raises(ConfigError, match="do not combine"):
        load_monograsp_method(oracle_normals_checkpoint, ladder="d", oracle_fields=["w"])
    with pytest.raises(ConfigError, match="trainable weights"):
        load_monograsp_method(oracle_normals_checkpoint, detector="heatmap")


def test_a_no_normals_ladder_has_n_x_as_a_head_stage(tmp_path):
    from graspkit.eval.methods import ladder_stages

    m = build_method("monograsp_no_normals", {"checkpoint": _saved_pipeline(tmp_path, "none"), "ladder": "n_x"})
    assert ladder_stages(m.pipeline) == ("detector", "n_x", "d", "w", "phi")
    assert m.name == "monograsp_no_normals[learned=n_x]" and m.pipeline.oracle_fields == ("d", "w", "phi")


def test_every_ladder_rung_composes_with_normals_only_as_head_inputs(tmp_path):
    """A checkpoint whose learned normals are only head inputs (closing_direction=false): its head
    regresses n_x, so n_x is a head stage, and every rung's oracle normals inherit the setting (the
    head and the oracle never both claim n_x)."""
    from graspkit.eval.methods import LADDER_ENDS, ladder_overrides, ladder_stages

    ckpt = _saved_pipeline(tmp_path, "learned", {"backbone": "test_resnet", "closing_direction": False})
    pipe = load_monograsp_method(ckpt).pipeline
    assert ladder_stages(pipe) == ("detector", "normals", "n_x", "d", "w", "phi")
    for rung in (*LADDER_ENDS, *ladder_stages(pipe)):
        m = load_monograsp_method(ckpt, ladder=rung)
        p = m.pipeline
        _, normals, fields = ladder_overrides(pipe, rung)
        assert p.head.field_names == pipe.head.field_names and "n_x" in p.head.field_names
        assert "closing_direction" not in p.provided_by_role and p.provided == {"p"}
        assert type(p.normal_source).__name__ == ("OracleNormalSource" if normals else "LearnedNormalSource")
        assert p.normal_source.closing_direction is False and p.oracle_fields == fields
    [g] = load_monograsp_method(ckpt, ladder="learned").predict_grasps(_batch())
    assert g.frame == "base"
    # an explicit normal source inherits it too; asking for the other setting is refused at composition
    swapped = load_monograsp_method(ckpt, normal_source="oracle").pipeline
    assert swapped.normal_source.provides == () and "n_x" in swapped.head.field_names
    with pytest.raises(ConfigError, match=r"\['n_x'\] are regressed by the head and provided"):
        load_monograsp_method(ckpt, normal_source="oracle", normal_source_options={"closing_direction": True})
    # and a checkpoint with the paper's default keeps it: its oracle normals provide n_x
    rung = load_monograsp_method(_saved_pipeline(tmp_path / "paper", "oracle"), ladder="ground_truth").pipeline
    assert rung.provided_by_role["closing_direction"] == "n_x" and "n_x" not in rung.head.field_names


class _FixedOracleNormals:
    """A third party's normal source without the closing_direction option (always provides n_x)."""

    from graspkit import hookimpl

    @hookimpl
    def graspkit_normal_sources(self):
        from graspkit.components.normals import OracleNormalSource

        class FixedOracle(OracleNormalSource):
            def __init__(self) -> None:
                super().__init__()

        return {"fixed_oracle": FixedOracle}


def test_a_replacement_without_the_option_cannot_take_the_pipelines_setting():
    from graspkit.components.normals import OracleNormalSource
    from graspkit.eval.methods import replacement_normal_source
    from graspkit.registry import get_registry

    reg = get_registry()
    with reg.plugin(_FixedOracleNormals(), "graspkit-tests-fixed-oracle"):
        paper = replacement_normal_source(OracleNormalSource(), "fixed_oracle")
        assert paper.provides == ("closing_direction",)  # the settings agree: built as it is
        with pytest.raises(ConfigError, match=r"closing_direction=False, and 'fixed_oracle' cannot be built with it"):
            replacement_normal_source(OracleNormalSource(closing_direction=False), "fixed_oracle")


def test_selection_options_name_their_column(oracle_normals_checkpoint):
    m = load_monograsp_method(oracle_normals_checkpoint, ladder="d", collision_check="table", score_threshold=0.02)
    assert m.name == "monograsp[learned=d,collision_check=table,score_threshold=0.02]"
    assert m.pipeline.collision_check == "table" and m.pipeline.score_threshold == 0.02
    assert m.describe()["ladder"]["variant"] == "collision_check=table,score_threshold=0.02"
    plain = load_monograsp_method(oracle_normals_checkpoint, collision_check="table+cloud")
    assert plain.name == "monograsp[collision_check=table+cloud]" and plain.labels is None
    with pytest.raises(ConfigError, match="collision_check"):
        load_monograsp_method(oracle_normals_checkpoint, collision_check="walls")
    side = load_monograsp_method(oracle_normals_checkpoint, ladder="ground_truth", approach_side="camera")
    assert side.name == "monograsp[gt=all,approach_side=camera]" and side.pipeline.approach_side == "camera"
    assert side.describe()["approach_side"] == "camera"
    kept = load_monograsp_method(oracle_normals_checkpoint)
    assert kept.pipeline.approach_side == "predicted" and kept.name == "monograsp"
    with pytest.raises(ConfigError, match="approach_side"):
        load_monograsp_method(oracle_normals_checkpoint, approach_side="left")


def test_oracle_offsets_name_their_column(oracle_normals_checkpoint):
    """A perturbed ground-truth rung is its own column (offset signed, in metres) and records the
    offsets; an offset of a field that stays learned is a ConfigError."""
    m = load_monograsp_method(oracle_normals_checkpoint, ladder="ground_truth", oracle_offsets={"d": 0.005})
    assert m.name == "monograsp[gt=all,d+0.005]" and m.pipeline.oracle_offsets == {"d": 0.005}
    assert m.describe()["oracle_offsets"] == {"d": 0.005} and m.describe()["ladder"]["variant"] == "d+0.005"
    f = load_monograsp_method(oracle_normals_checkpoint, oracle_fields=["d"], oracle_offsets={"d": -0.01})
    assert f.name == "monograsp[oracle_fields=d,d-0.01]"
    with pytest.raises(ConfigError, match="oracle_offsets"):
        load_monograsp_method(oracle_normals_checkpoint, ladder="d", oracle_offsets={"d": 0.005})


def test_oracle_depth_margin_is_a_method_option(oracle_normals_checkpoint):
    """oracle_depth_margin sets the ground-truth labels' OracleSettings.depth_margin and names the
    column; without ground-truth labels it is a ConfigError."""
    m = load_monograsp_method(oracle_normals_checkpoint, ladder="ground_truth", oracle_depth_margin=0.01)
    assert m.name == "monograsp[gt=all,depth_margin=0.01]"
    assert m.labels.oracle.settings.depth_margin == 0.01
    assert m.describe()["labels"]["oracle"]["depth_margin"] == 0.01
    plain = load_monograsp_method(oracle_normals_checkpoint, ladder="ground_truth")
    assert plain.labels.oracle.settings.depth_margin == 0
    with pytest.raises(ConfigError, match="oracle_depth_margin"):
        load_monograsp_method(oracle_normals_checkpoint, oracle_depth_margin=0.01)


def test_the_nms_window_is_a_method_option(oracle_normals_checkpoint):
    """nms_kernel sets the learned detector's window and names the column; the oracle detector of a
    ground-truth rung has no window and keeps its labels; a bad window is a ConfigError."""
    m = load_monograsp_method(oracle_normals_checkpoint, nms_kernel=1)
    assert m.name == "monograsp[nms_kernel=1]" and m.pipeline.detector.nms_kernel == 1
    assert m.describe()["nms_kernel"] == 1
    assert load_monograsp_method(oracle_normals_checkpoint).pipeline.detector.nms_kernel == 3
    rung = load_monograsp_method(oracle_normals_checkpoint, ladder="ground_truth", nms_kernel=1)
    assert rung.name == "monograsp[gt=all,nms_kernel=1]" and not hasattr(rung.pipeline.detector, "nms_kernel")
    with pytest.raises(ConfigError, match="nms_kernel"):
        load_monograsp_method(oracle_normals_checkpoint, nms_kernel=2)


def test_a_depth_method_predicts_sorted_grasps_on_the_bundled_scene():
    """depth_gt on the bundled scene's ground-truth depth: grasps in the base frame, best first."""
    from graspkit.bundled import bundled_scene_dir
    from graspkit.data.format import load_scene
    from graspkit.pipeline.inputs import InferenceInput, make_batch

    view = load_scene(bundled_scene_dir()).view(0)
    inp = InferenceInput(rgb=view.rgb, intrinsics=view.intrinsics, T_base_from_cam=view.T_base_from_cam,
                         platform_normal=view.platform_normal, maps={"depth": view.depth}, name="bundled")  # fmt: skip
    m = build_method("depth_gt")
    [g] = m.predict_grasps(make_batch([inp], {"depth": "method"}))
    assert len(g) > 0 and g.frame == "base" and np.all(np.diff(np.asarray(g.scores)) <= 0)


def test_rank_data_needs_a_pipeline_method():
    """rank_data=true with a method that has no ranking features is a ConfigError before any trial."""
    from graspkit.eval.protocols.app import run_evaluation
    from graspkit.eval.protocols.config import EvaluateConfig

    conf = EvaluateConfig(method={"name": "depth_gt"}, protocol="single", rank_data=True, progress=False)
    with pytest.raises(ConfigError, match="rank_data"):
        run_evaluation(conf, build_method("depth_gt"))


def test_rank_data_refuses_a_method_that_returns_only_its_best_grasps():
    """Rank data executes every grasp of an image: a method capped by max_grasps (the default 5) is
    a ConfigError that names the fix, before any trial."""
    from graspkit.bundled import bundled_model_dir
    from graspkit.eval.methods import load_monograsp_method
    from graspkit.eval.protocols.app import run_evaluation
    from graspkit.eval.protocols.config import EvaluateConfig

    model = str(bundled_model_dir("model_no_normals"))
    method = load_monograsp_method(model, name="monograsp_no_normals")
    conf = EvaluateConfig(method={"name": "monograsp_no_normals", "options": {"checkpoint": model}}, protocol="single",
                          rank_data=True, progress=False)  # fmt: skip
    with pytest.raises(ConfigError, match=r"max_grasps=0"):
        run_evaluation(conf, method)


def test_evaluate_scenes_ranks_every_grasp_unless_max_grasps_is_given():
    """precision@k over top_k is a ranked-list metric: evaluate-scenes lifts the learned method's
    default cap of 5 (the method then returns all its grasps), keeps a max_grasps the options give,
    and leaves a method without a pipeline alone."""
    from graspkit.bundled import bundled_model_dir, bundled_scene_dir
    from graspkit.eval.methods import DEFAULT_MAX_GRASPS, load_monograsp_method
    from graspkit.eval.stored import rank_every_grasp
    from graspkit.pipeline.inputs import load_scene_input, make_batch

    model = str(bundled_model_dir("model_no_normals"))
    batch = make_batch([load_scene_input(bundled_scene_dir(), 0)])
    m = load_monograsp_method(model, name="monograsp_no_normals")
    assert m.pipeline.max_grasps == DEFAULT_MAX_GRASPS and len(m.predict_grasps(batch)[0]) == DEFAULT_MAX_GRASPS
    assert rank_every_grasp(m, {"max_grasps": None}) is m and m.pipeline.max_grasps == 0
    assert len(m.predict_grasps(batch)[0]) > DEFAULT_MAX_GRASPS and m.info["max_grasps"] == 0
    kept = load_monograsp_method(model, name="monograsp_no_normals", max_grasps=3)
    assert rank_every_grasp(kept, {"max_grasps": 3}).pipeline.max_grasps == 3
    depth = build_method("depth_gt")
    assert rank_every_grasp(depth, {}) is depth


def test_footprint_depth_cue_reads_true_depth_and_moves_depths_within_its_tolerance():
    """``depth_cue=footprint_oracle``: the method consumes ``gt_depth`` and is its own column; on the
    bundled scene some detections' depths move to their footprint, none by more than the 3 cm
    tolerance, the others keep the head's; an unknown cue, or the cue with a ground-truth depth
    (the ladder's top rung), is a ConfigError."""
    from graspkit.bundled import bundled_model_dir, bundled_scene_dir
    from graspkit.eval.methods import load_monograsp_method
    from graspkit.pipeline.inputs import load_scene_input, make_batch

    model = str(bundled_model_dir("model_no_normals"))
    kw = {"name": "monograsp_no_normals", "use_ranker": False, "max_grasps": 0}
    plain = load_monograsp_method(model, **kw)
    cue = load_monograsp_method(model, depth_cue="footprint_oracle", **kw)
    assert "gt_depth" in cue.consumes and "gt_depth" not in plain.consumes
    assert cue.name == "monograsp_no_normals[depth_cue=footprint_oracle,max_grasps=0,ranker=off]"
    assert cue.info["depth_cue"] == "footprint_oracle" and cue.info["footprint_tolerance"] == 0.03
    batch = make_batch([load_scene_input(bundled_scene_dir(), 0)], {"depth": "method"})
    a, b = plain.pipeline.predict(batch), cue.pipeline.predict(batch)
    torch.testing.assert_close(a.keypoints[0], b.keypoints[0])
    d_a, d_b = np.asarray(a.fields[0]["d"]).reshape(-1), np.asarray(b.fields[0]["d"]).reshape(-1)
    moved = np.abs(d_b - d_a) > 1e-9
    assert moved.any() and (~moved).any()
    assert np.all(np.abs(d_b - d_a) <= 0.03 + 1e-9)
    with pytest.raises(ConfigError, match="depth_cue"):
        load_monograsp_method(model, depth_cue="bogus", **kw)
    with pytest.raises(ConfigError, match="already taken from ground truth"):
        load_monograsp_method(model, depth_cue="footprint_oracle", ladder="ground_truth", **kw)
