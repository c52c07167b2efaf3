"""Depth margin of grasp labels: mirror_grasps, depth_margin_mask and GraspSceneDataset(depth_margin=...)."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
import trimesh
from hypothesis import example, given, settings
from hypothesis import strategies as st

from graspkit import get_representation
from graspkit.bundled import bundled_scene_dir
from graspkit.core import GraspSet, ParallelJawGripper, se3
from graspkit.core.errors import ConfigError
from graspkit.data.dataset import GraspSceneDataset
from graspkit.data.format import load_scene
from graspkit.data.labels import LabelError, depth_margin_mask, mirror_grasps

PANDA = ParallelJawGripper.panda()
UP = np.array([0.0, 0.0, 1.0])


def _pose(x, z, centre, gripper=PANDA):
    x, z = np.asarray(x, float), np.asarray(z, float)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1)
    return se3.pose_from_rotmat_translation(R, np.asarray(centre, float) - gripper.contact_depth * z)


# ------------------------------------------------------------------------------------------ mirror
def test_mirror_hand_worked():
    """x along world x, approach tilted by a = 0.5 rad from straight down towards +y: the mirror
    tilts it towards -y, keeps x and the contact baseline's centre."""
    a = 0.5
    z = np.array([0.0, math.sin(a), -math.cos(a)])
    centre = np.array([0.1, -0.2, 0.05])
    g = GraspSet(_pose([1, 0, 0], z, centre)[None], np.array([0.03]), "base", gripper=PANDA)
    m = mirror_grasps(g, UP)
    P = np.asarray(m.poses)[0]
    np.testing.assert_allclose(P[:3, 0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(P[:3, 2], [0.0, -math.sin(a), -math.cos(a)], atol=1e-12)
    np.testing.assert_allclose(P[:3, 1], [0.0, -math.cos(a), math.sin(a)], atol=1e-12)
    np.testing.assert_allclose(P[:3, 3] + PANDA.contact_depth * P[:3, 2], centre, atol=1e-12)
    np.testing.assert_allclose(np.asarray(m.widths), [0.03])


def test_mirror_of_a_vertical_closing_axis_is_the_grasp():
    g = GraspSet(_pose([0, 0, 1], [1, 0, 0], [0, 0, 0.1])[None], np.array([0.02]), "base", gripper=PANDA)
    np.testing.assert_allclose(np.asarray(mirror_grasps(g, UP).poses), np.asarray(g.poses), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1),
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda n: np.linalg.norm(n) > 0.1),
)
@example(q=[0.875, 0.0, 0.0, 5.960464477539063e-08], n=[1.0, 0.0, 0.0])  # closing axis 1e-7 from vertical
def test_mirror_properties(q, n):
    """Twice is the identity; x, the centre and the width are kept; y . n changes sign (phi ->
    pi - phi); the result is a rotation."""
    q = np.asarray(q) / np.linalg.norm(q)
    R = trimesh.transformations.quaternion_matrix(q)[:3, :3]
    n = np.asarray(n) / np.linalg.norm(n)
    g = GraspSet(se3.pose_from_rotmat_translation(R, np.array([0.1, 0.2, 0.3]))[None], np.array([0.04]), "base",
                 gripper=PANDA)  # fmt: skip
    m = mirror_grasps(g, n)
    P, Q = np.asarray(g.poses)[0], np.asarray(m.poses)[0]
    np.testing.assert_allclose(Q[:3, :3].T @ Q[:3, :3], np.eye(3), atol=1e-9)
    assert np.linalg.det(Q[:3, :3]) == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(Q[:3, 0], P[:3, 0], atol=1e-12)
    np.testing.assert_allclose(Q[:3, 3] + PANDA.contact_depth * Q[:3, 2], P[:3, 3] + PANDA.contact_depth * P[:3, 2],
                               atol=1e-12)  # fmt: skip
    assert Q[:3, 1] @ n == pytest.approx(-(P[:3, 1] @ n), abs=1e-9)
    np.testing.assert_allclose(np.asarray(mirror_grasps(m, n).poses)[0], P, atol=1e-9)


def test_mirror_matches_the_codecs_camera_side():
    """Of each label and its mirror, the one whose approach is closer to the optical axis is what
    ``MonoGraspRepresentation.camera_side`` decodes to (the bundled scene's view)."""
    rep = get_representation("monograsp")
    scene = load_scene(bundled_scene_dir())
    view = scene.view(0)
    ctx = view.codec_context()
    g = view.keypoint_grasps()
    g = g.subset(np.flatnonzero(np.asarray(rep.representable_mask(g, ctx), dtype=bool)))
    assert len(g) > 10
    expected = np.asarray(rep.decode(rep.camera_side(rep.encode(g, ctx), ctx), ctx).poses)
    base = g.transformed(view.T_base_from_cam, "base")
    m = mirror_grasps(base, scene.manifest.platform_normal)
    axis = view.T_base_from_cam[:3, 2]
    use = np.asarray(m.approach) @ axis > np.asarray(base.approach) @ axis
    assert 0 < use.sum() < len(use)  # both cases occur
    chosen = np.where(use[:, None, None], np.asarray(m.poses), np.asarray(base.poses))
    np.testing.assert_allclose(chosen, expected, atol=1e-9)


# ------------------------------------------------------------------------------------ margin mask
CUBE = trimesh.creation.box(extents=(0.03, 0.03, 0.03))  # centred at the origin: top face z = 0.015


def _top_down():
    """Top-down grasp across the cube: contacts at its side faces, baseline centre at the origin.
    The palm's front (gripper z = finger_base_depth) is at world z = contact_depth - 0.0584 =
    0.045, 3 cm above the cube's top; the fingertips (gripper z = 0.1122) at world z = -0.0088;
    the fully open fingers (inner faces at x = +-4 cm) clear the cube (x = +-1.5 cm)."""
    return GraspSet(_pose([1, 0, 0], [0, 0, -1], [0, 0, 0])[None], np.array([0.03]), "base", gripper=PANDA)


def test_depth_margin_hand_worked_palm():
    g, obstacles = _top_down(), [(CUBE, np.eye(4))]
    far_table = -1.0
    for margin, clear in ((0.01, True), (0.025, True), (0.029, True), (0.031, False), (0.05, False)):
        got = depth_margin_mask(g, obstacles, PANDA, margin, up=UP, table_height=far_table)
        assert got.tolist() == [clear], margin


def test_depth_margin_hand_worked_table():
    """Fingertips at -0.0088 m: a table top at -0.02 m is reached once the hand goes 11.2 mm deeper."""
    g = _top_down()
    assert depth_margin_mask(g, [], PANDA, 0.011, up=UP, table_height=-0.02).tolist() == [True]
    assert depth_margin_mask(g, [], PANDA, 0.0115, up=UP, table_height=-0.02).tolist() == [False]


def test_depth_margin_thin_plate_under_the_palm():
    """The palm box spans world z [0.045, 0.1034] at the grasp, so [0.035, 0.0934] 1 cm deeper and
    [0.025, 0.0834] 2 cm deeper: a plate at z [0.030, 0.032] is cleared by the first, hit by the second."""
    plate = trimesh.creation.box(extents=(0.02, 0.02, 0.002),
                                 transform=trimesh.transformations.translation_matrix([0, 0, 0.031]))  # fmt: skip
    g = _top_down()
    assert depth_margin_mask(g, [(plate, np.eye(4))], PANDA, 0.02, up=UP, table_height=-1.0).tolist() == [False]
    assert depth_margin_mask(g, [(plate, np.eye(4))], PANDA, 0.01, up=UP, table_height=-1.0).tolist() == [True]


def test_depth_margin_bad_margin():
    with pytest.raises(LabelError, match="margin"):
        depth_margin_mask(_top_down(), [], PANDA, 0.0, up=UP)
    with pytest.raises(LabelError, match="margin"):
        depth_margin_mask(_top_down(), [], PANDA, -0.01, up=UP)


# ------------------------------------------------------------------------------------------ dataset
@pytest.fixture(scope="module")
def sample_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("margin")
    shutil.copytree(bundled_scene_dir(), root / "scene_000000")
    return root


def _reference_roomy(scene, view, grasp_index, margin, member):
    """Straight from the definition, by other means: the executed grasp decoded by the codec
    (camera_side), moved deeper with a composed translation, checked with trimesh's collision
    manager and the table by the posed collision mesh's lowest vertex."""
    rep = get_representation("monograsp")
    ctx = view.codec_context()
    stored = scene.grasps().subset(grasp_index)
    cam = stored.transformed(se3.pose_inverse(view.T_base_from_cam), "camera")
    if member == "camera":
        fields = rep.encode(cam, ctx, validate=False)
        poses = np.asarray(rep.decode(rep.camera_side(fields, ctx), ctx).poses)
    else:
        poses = np.asarray(stored.poses)
    manager = trimesh.collision.CollisionManager()
    for k, o in enumerate(scene.objects):
        manager.add_object(f"o{k}", o.mesh, transform=o.T_world_from_obj)
    hand = PANDA.collision_mesh()
    out = []
    for P in poses:
        ok = True
        for t in (margin / 2, margin):
            T = P @ se3.pose_from_rotmat_translation(np.eye(3), np.array([0.0, 0.0, t]))
            lowest = trimesh.transform_points(hand.vertices, T)[:, 2].min()
            ok &= lowest > 0.0 and not manager.in_collision_single(hand, transform=T)
        out.append(ok)
    return np.array(out)


@pytest.mark.filterwarnings("ignore:.*physics-verified")
@pytest.mark.parametrize("member", ["camera", "label"])
def test_dataset_depth_margin_keeps_the_roomy_labels(sample_root, member):
    margin = 0.01
    base = GraspSceneDataset(sample_root, one_grasp_per_pixel=False)[0]
    item = GraspSceneDataset(sample_root, one_grasp_per_pixel=False, depth_margin=margin, margin_member=member)[0]
    kept = set(item["grasp_index"].tolist())
    all_ = base["grasp_index"].numpy()
    assert kept <= set(all_.tolist())
    assert item["n_shallow_margin"] == len(all_) - len(kept) > 0
    assert len(kept) > 0
    scene = load_scene(sample_root / "scene_000000")
    ref = _reference_roomy(scene, scene.view(0), all_, margin, member)
    # the fcl boxes and trimesh's mesh manager agree except within rounding of a touching contact
    agree = np.array([(g in kept) == r for g, r in zip(all_.tolist(), ref, strict=True)])
    assert agree.mean() >= 0.97, agree.mean()
    assert base["n_shallow_margin"] == 0


def test_dataset_depth_margin_bad_values(sample_root):
    for bad in (-0.01, float("nan"), True, "1cm"):
        with pytest.raises(ConfigError, match="depth_margin"):
            GraspSceneDataset(sample_root, depth_margin=bad)
    with pytest.raises(ConfigError, match="margin_member"):
        GraspSceneDataset(sample_root, depth_margin=0.01, margin_member="other")
