"""Grasp trials: hand model vs. gripper geometry, outcomes of hand-placed grasps, a friction limit
worked by hand, concave objects through convex parts, determinism, batches and bad input."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import trimesh

from graspkit.core.errors import NonFiniteError, ShapeError, WidthError
from graspkit.core.gripper import ParallelJawGripper
from graspkit.core.se3 import rotmat_to_quat_wxyz
from graspkit.sim import MeshError, SimParameterError, body_poses
from graspkit.sim.grasp_trial import (
    ROLLOUT_CONTROL_SPEC,
    GraspTrialSim,
    SceneObject,
    TrialConfig,
    TrialOutcome,
    run_grasp_trial,
    run_trials,
)

from .conftest import CUP_HEIGHT, CUP_INNER_R, CUP_OUTER_R, make_box, make_cylinder

PANDA = ParallelJawGripper.panda()
BOX = (0.05, 0.06, 0.04)  # x (closing in the top-down grasps below), y, z; metres


def grasp_pose(centre, closing, approach, gripper: ParallelJawGripper = PANDA) -> np.ndarray:
    """``T_world_from_grasp`` whose contact centre is ``centre`` (canonical frame: x closing, z approach)."""
    x = np.asarray(closing, float) / np.linalg.norm(closing)
    z = np.asarray(approach, float) / np.linalg.norm(approach)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = np.asarray(centre, float) - gripper.contact_depth * z
    return T


def top_down(x=0.0, y=0.0, z=0.02, closing=(1.0, 0.0, 0.0)) -> np.ndarray:
    return grasp_pose([x, y, z], closing, [0.0, 0.0, -1.0])


@pytest.fixture(scope="module")
def box_sim() -> GraspTrialSim:
    return GraspTrialSim([(make_box(BOX), np.eye(4), 0.3)])


# ----------------------------------------------------------------------------- hand model


def test_hand_model_is_the_gripper_geometry(box_sim):
    """Palm and finger geoms sit where ``collision_boxes`` puts them in the grasp frame; the
    hinges turn about the grasp centre; servo limits are the configured forces."""
    m = box_sim.model
    d = mujoco.MjData(m)
    T = grasp_pose([0.1, -0.05, 0.2], [0.0, 1.0, 0.0], [1.0, 0.0, -1.0])
    d.mocap_pos[0], d.mocap_quat[0] = T[:3, 3], rotmat_to_quat_wxyz(T[:3, :3])
    q = 0.011  # each finger closed 11 mm: opening max_width - 0.022
    for f in ("finger_1", "finger_2"):
        d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"hand/{f}")]] = q
    mujoco.mj_forward(m, d)
    for box in PANDA.collision_boxes(PANDA.max_width - 2 * q):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"hand/{box.name}")
        np.testing.assert_allclose(d.geom_xpos[g], T[:3, :3] @ box.center + T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(d.geom_xmat[g].reshape(3, 3), T[:3, :3], atol=1e-12)
        np.testing.assert_allclose(2 * m.geom_size[g], box.extents, atol=1e-12)
    centre = T[:3, 3] + PANDA.contact_depth * T[:3, 2]
    for j in ("hinge_x", "hinge_y", "hinge_z"):
        np.testing.assert_allclose(d.xanchor[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"hand/{j}")], centre)
    cfg = box_sim.config
    for name, limit in [("finger_1", cfg.grip_force), ("slide_z", cfg.arm_force), ("hinge_y", cfg.arm_torque)]:
        a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"hand/{name}")
        np.testing.assert_allclose(m.actuator_forcerange[a], [-limit, limit])


# ----------------------------------------------------------------------------- outcomes


def test_top_down_box_grasp_succeeds(box_sim):
    r = box_sim.run(top_down(), 0.05)
    assert r.outcome is TrialOutcome.SUCCESS and r.success, r.detail
    assert r.target == 0 and r.seed == 0
    assert abs(r.width_closed - BOX[0]) < 1e-3  # pads sink < 0.5 mm each
    assert abs(r.grip_force - box_sim.config.grip_force) < 0.05 * box_sim.config.grip_force
    assert abs(r.lift - box_sim.config.lift_height) < 0.01
    # The box ends lifted, centred between the pads (finger contact baseline).
    obj = r.object_poses[0]
    assert abs(obj[2, 3] - box_sim.config.lift_height) < 0.01
    np.testing.assert_allclose(obj[:2, 3], [0.0, 0.0], atol=3e-3)
    np.testing.assert_allclose(r.hand_pose[:3, :3], r.grasp_pose[:3, :3], atol=0.02)


def test_grasp_beside_the_object_fails_with_no_contact(box_sim):
    r = box_sim.run(top_down(x=0.12), 0.05)
    assert r.outcome is TrialOutcome.NO_CONTACT and not r.success
    assert "touch nothing" in r.detail
    assert r.width_closed < 1e-3 and r.lift is None
    np.testing.assert_allclose(r.object_poses[0], box_sim.initial_poses[0], atol=1e-4)  # untouched


def test_pregrasp_in_the_table_fails_immediately():
    """A side grasp 12 mm above the table: the palm (0.063 m tall here) already cuts into it."""
    low_box = make_box((0.05, 0.06, 0.03))
    r = run_grasp_trial([(low_box, np.eye(4), 0.3)], grasp_pose([0, 0, 0.012], [0, 1, 0], [1, 0, 0]), 0.06)
    assert r.outcome is TrialOutcome.COLLISION_PREGRASP
    assert "the table - palm" in r.detail
    assert r.sim_time == 0.0 and r.width_closed is None


def test_object_wider_than_the_opening_collides_on_approach():
    wide = make_box((0.10, 0.06, 0.04))  # 0.10 m > max_width 0.08 m along the closing axis
    r = run_grasp_trial([(wide, np.eye(4), 0.3)], top_down(), PANDA.max_width)
    assert r.outcome is TrialOutcome.COLLISION_APPROACH
    assert "object 0 - finger" in r.detail
    assert 0.0 < r.sim_time < 0.5


@pytest.mark.parametrize(
    ("centre", "closing", "approach"),
    [([0, 0, 0.10], [1, 0, 0], [0, 0, -1]), ([0, 0, 0.06], [0, 1, 0], [1, 0, 0])],
    ids=["top-down", "side"],
)
def test_cylinder_grasps_succeed_with_shaking(centre, closing, approach):
    cyl = make_cylinder(radius=0.03, height=0.12)
    r = run_grasp_trial([(cyl, np.eye(4), 0.3)], grasp_pose(centre, closing, approach), 0.06, shake=True)
    assert r.outcome is TrialOutcome.SUCCESS, r.detail
    assert abs(r.width_closed - 0.06) < 2e-3


def test_friction_limits_what_is_held():
    """Two pads pressing with F = 10 N at mu = 0.5 hold up to 2 mu F = 10 N, about 1 kg (less
    while the lift accelerates): 0.5 kg (4.9 N) is held, 1.5 kg (14.7 N) slides out."""
    box = make_box(BOX)
    held = run_grasp_trial([SceneObject(box, np.eye(4), mass=0.5, friction=0.5)], top_down(), 0.05, grip_force=10.0)
    slips = run_grasp_trial([SceneObject(box, np.eye(4), mass=1.5, friction=0.5)], top_down(), 0.05, grip_force=10.0)
    assert held.outcome is TrialOutcome.SUCCESS, held.detail
    assert slips.outcome is TrialOutcome.SLIPPED_LIFT, slips.detail
    assert abs(held.grip_force - 10.0) < 0.5
    # pad_friction overrides the object's coefficient on every pad contact: mu = 2 holds 1.5 kg.
    grippy = run_grasp_trial(
        [SceneObject(box, np.eye(4), mass=1.5, friction=0.5)], top_down(), 0.05, grip_force=10.0, pad_friction=2.0
    )
    assert grippy.outcome is TrialOutcome.SUCCESS, grippy.detail


def test_mug_grasped_across_its_wall(cup, cup_parts):
    """One finger inside the cup, one outside: possible only because the cavity exists in the
    convex decomposition; the cup as one convex hull (a closed lid) blocks the inner finger."""
    r_mid = (CUP_OUTER_R + CUP_INNER_R) / 2
    T = grasp_pose([r_mid, 0.0, CUP_HEIGHT - 0.02], [1, 0, 0], [0, 0, -1])
    wall = CUP_OUTER_R - CUP_INNER_R
    r = run_grasp_trial([SceneObject(cup, np.eye(4), mass=0.3, parts=cup_parts)], T, wall, shake=True)
    assert r.outcome is TrialOutcome.SUCCESS, r.detail
    assert abs(r.width_closed - wall) < 3e-3
    hull = run_grasp_trial([SceneObject(cup, np.eye(4), mass=0.3, parts=[cup.convex_hull])], T, wall)
    assert hull.outcome is TrialOutcome.COLLISION_APPROACH and "finger 1" in hull.detail


def test_open_margin_opens_to_the_grasp_width():
    """A neighbour 25 mm beside the box: the fully open finger (inner face at 40 mm, 18 mm thick)
    hits it; opened to width + 10 mm (inner face at 30 mm, outer at 48 mm) it passes."""
    neighbour = make_box((0.04, 0.06, 0.04))
    T_n = np.eye(4)
    T_n[0, 3] = 0.05 + 0.02  # spans x in [0.05, 0.09]
    scene = [(make_box(BOX), np.eye(4), 0.3), (neighbour, T_n, 0.3)]
    full = run_grasp_trial(scene, top_down(), 0.05)
    narrow = run_grasp_trial(scene, top_down(), 0.05, open_margin=0.01)
    assert full.outcome is TrialOutcome.COLLISION_APPROACH and "object 1 - finger 2" in full.detail
    assert narrow.outcome is TrialOutcome.SUCCESS, narrow.detail
    assert full.target == narrow.target == 0


def test_target_is_the_nearest_object_or_the_given_one():
    box, cyl = make_box(BOX), make_cylinder()
    T_cyl = np.eye(4)
    T_cyl[:2, 3] = [0.0, 0.15]
    sim = GraspTrialSim([(box, np.eye(4), 0.3), (cyl, T_cyl, 0.3)])
    np.testing.assert_array_equal(sim.nearest_objects(np.stack([top_down(), top_down(y=0.15, z=0.1)])), [0, 1])
    r = sim.run(top_down(), 0.05, target=1)  # holds the box, but the cylinder was asked for
    assert r.outcome is TrialOutcome.NO_CONTACT and "object 0" in r.detail


def test_overrides_set_motion_parameters(box_sim):
    r = run_grasp_trial(
        [(make_box(BOX), np.eye(4), 0.3)], top_down(), 0.05, pregrasp_offset=0.08, lift_height=0.15, dwell_time=0.05
    )
    assert r.outcome is TrialOutcome.SUCCESS
    assert abs(r.lift - 0.15) < 0.01
    # The schedule is longer than the default one by the extra 0.03 m approach and 0.05 m lift
    # and shorter by 3 x 0.05 s of dwell (after approach, close and lift).
    default = box_sim.run(top_down(), 0.05)
    cfg = box_sim.config
    extra = 0.03 / cfg.approach_speed + 0.05 / cfg.lift_speed - 3 * 0.05
    assert abs((r.sim_time - default.sim_time) - extra) < 2 * box_sim.model.opt.timestep * cfg.control_steps


# ----------------------------------------------------------------------------- determinism, batches


def test_same_seed_same_trial_and_batches_equal_single_runs():
    scene = [(make_box(BOX), np.eye(4), 0.3), (make_cylinder(), _shift(0.0, 0.15), 0.3)]
    cfg = TrialConfig(shake=True, pose_noise_translation=0.003, pose_noise_rotation=0.05)
    sim = GraspTrialSim(scene, config=cfg)
    poses = np.stack([top_down(), top_down(y=0.15, z=0.1), top_down(closing=(0.0, 1.0, 0.0))])
    widths = np.array([0.05, 0.06, 0.06])
    a = sim.run(poses[0], 0.05, seed=7)
    b = sim.run(poses[0], 0.05, seed=7)
    c = sim.run(poses[0], 0.05, seed=8)
    assert a.outcome is b.outcome and a.detail == b.detail and a.sim_time == b.sim_time
    np.testing.assert_array_equal(a.object_poses, b.object_poses)
    np.testing.assert_array_equal(a.hand_pose, b.hand_pose)
    assert not np.array_equal(a.grasp_pose, c.grasp_pose)  # the seed drives the pose noise
    assert not np.array_equal(a.object_poses, c.object_poses)

    batch = sim.run_batch(poses, widths, seeds=[7, 3, 4], workers=2)
    np.testing.assert_array_equal(batch.results[0].object_poses, a.object_poses)
    fresh = run_trials(scene, poses, widths, seeds=[7, 3, 4], config=cfg)  # new model, one worker
    for r1, r2, i in zip(batch.results, fresh.results, range(3)):
        single = sim.run(poses[i], widths[i], seed=[7, 3, 4][i])
        for r in (r2, single):
            assert r.outcome is r1.outcome and r.detail == r1.detail
            np.testing.assert_array_equal(r.object_poses, r1.object_poses)
    assert batch.counts()[TrialOutcome.SUCCESS] == int(batch.success.sum())
    assert sum(batch.counts().values()) == 3 and batch.success_rate == batch.success.mean()


def test_rollout_inputs_replay_the_trial_exactly(box_sim):
    """mujoco.rollout of the open-loop schedule reproduces a full-length trial bit for bit."""
    from mujoco import rollout

    m = box_sim.model
    x0, ctrl = box_sim.rollout_inputs(top_down()[None], [0.05], seeds=0)
    states, _ = rollout.rollout(
        m, mujoco.MjData(m), x0, ctrl, control_spec=ROLLOUT_CONTROL_SPEC, initial_warmstart=np.zeros((1, m.nv))
    )
    r = box_sim.run(top_down(), 0.05, seed=0)
    assert r.outcome is TrialOutcome.SUCCESS
    assert ctrl.shape[1] * m.opt.timestep == pytest.approx(r.sim_time)
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, states[0, -1], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    np.testing.assert_array_equal(d.qpos, box_sim.data.qpos)
    mujoco.mj_kinematics(m, d)
    np.testing.assert_array_equal(body_poses(m, d, box_sim.object_names), r.object_poses)


def _shift(x: float, y: float) -> np.ndarray:
    T = np.eye(4)
    T[:2, 3] = [x, y]
    return T


def test_no_noise_executes_the_given_pose(box_sim):
    T = top_down()
    assert np.array_equal(box_sim.run(T, 0.05).grasp_pose, T)


# ----------------------------------------------------------------------------- bad input


def test_bad_input_raises_typed_errors(box_sim):
    with pytest.raises(WidthError, match="widths"):
        box_sim.run(top_down(), 0.09)
    with pytest.raises(WidthError, match="widths"):
        box_sim.run(top_down(), -0.01)
    with pytest.raises(NonFiniteError, match="widths"):
        box_sim.run(top_down(), float("nan"))
    with pytest.raises(ShapeError, match="seeds"):
        box_sim.run_batch(np.stack([top_down()] * 2), np.array([0.05, 0.05]), seeds=[1])
    with pytest.raises(ShapeError, match="grasp_pose"):
        box_sim.run(np.eye(3), 0.05)
    with pytest.raises(ShapeError, match="widths"):
        box_sim.run_batch(np.stack([top_down()] * 2), np.array([0.05]))
    with pytest.raises(SimParameterError, match="targets"):
        box_sim.run(top_down(), 0.05, target=3)
    with pytest.raises(SimParameterError, match="seed"):
        box_sim.run(top_down(), 0.05, seed=-1)
    with pytest.raises(SimParameterError, match="workers"):
        box_sim.run_batch(top_down()[None], np.array([0.05]), workers=0)
    with pytest.raises(SimParameterError, match="lift_heigth"):
        GraspTrialSim([(make_box(BOX), np.eye(4))], lift_heigth=0.1)
    with pytest.raises(SimParameterError, match="grip_force"):
        GraspTrialSim([(make_box(BOX), np.eye(4))], grip_force=-1.0)
    with pytest.raises(MeshError, match="at least one"):
        GraspTrialSim([])
    with pytest.raises(MeshError, match="scene_objects"):
        GraspTrialSim([(trimesh.Trimesh(), np.eye(4))])
    with pytest.raises(SimParameterError, match="scene_objects\\[0\\]"):
        GraspTrialSim(["box"])


def test_trial_opening_by_hand():
    """The trial's opening rule (one home: the trial's plan and the evaluation's analytic check)."""
    from graspkit.sim.grasp_trial import TrialConfig, trial_opening

    w = np.array([0.0, 0.03, 0.075])
    np.testing.assert_array_equal(trial_opening(TrialConfig(), w, 0.08), [0.08, 0.08, 0.08])
    np.testing.assert_allclose(trial_opening(TrialConfig(open_margin=0.01), w, 0.08), [0.01, 0.04, 0.08])
    assert trial_opening(TrialConfig(open_margin=0.01), 0.02, 0.08).shape == ()
