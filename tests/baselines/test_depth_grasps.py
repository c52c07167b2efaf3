"""DepthAntipodalDetector and its stages, on analytic depth maps of boxes on a table."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from graspkit.baselines.depth_grasps import (
    BaselineError,
    DepthAntipodalDetector,
    DepthGraspConfig,
    depth_to_cloud,
    estimate_normals,
    fit_support_plane,
    gripper_collisions_with_points,
    render_box_scene_depth,
    voxel_downsample,
)
from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import ConfigError, NonFiniteError, NotARotationError, ShapeError, WidthError
from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.labels import collision_free_mask

from .conftest import SMALL_BOX

GRIPPER = ParallelJawGripper.panda()
# outward normals of the faces of render_box_scene_depth's surface ids 1 + 2 axis + high_side
FACE_NORMALS = {1 + 2 * a + s: (2 * s - 1) * np.eye(3)[a] for a in range(3) for s in range(2)}


def box_mesh(lo, hi) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo), np.asarray(hi)
    T = np.eye(4)
    T[:3, 3] = (lo + hi) / 2.0
    return trimesh.creation.box(extents=hi - lo, transform=T)


def table_mesh() -> trimesh.Trimesh:
    T = np.eye(4)
    T[2, 3] = -0.02
    return trimesh.creation.box(extents=(0.6, 0.6, 0.04), transform=T)


@pytest.fixture(scope="module")
def box_scene(box_camera):
    intr, T = box_camera
    depth, surface = render_box_scene_depth(intr, T, [SMALL_BOX])
    return intr, T, depth, surface


@pytest.fixture(scope="module")
def box_grasps(box_scene):
    intr, T, depth, _ = box_scene
    return DepthAntipodalDetector().detect(depth, intr, T, seed=0, return_stats=True)


# ------------------------------------------------------------------------------- the scene helper
def test_rendered_depth_lies_on_the_analytic_surfaces(box_scene):
    intr, T, depth, surface = box_scene
    pts = se3.transform_points(T, intr.depth_to_points(depth))
    table = surface == 0
    assert table.sum() > 1000 and (surface > 0).sum() > 300
    np.testing.assert_allclose(pts[table][:, 2], 0.0, atol=1e-12)
    lo, hi = np.array(SMALL_BOX[0]), np.array(SMALL_BOX[1])
    for sid, n in FACE_NORMALS.items():
        on = surface == sid
        if not on.any():
            continue
        axis = int(np.argmax(np.abs(n)))
        face = hi[axis] if n[axis] > 0 else lo[axis]
        np.testing.assert_allclose(pts[on][:, axis], face, atol=1e-9)
        assert (pts[on] >= lo - 1e-9).all() and (pts[on] <= hi + 1e-9).all()
    assert (depth[surface == -1] == 0).all()


# ------------------------------------------------------------------------------- cloud stages
def test_depth_to_cloud_hand_example():
    intr = CameraIntrinsics(fx=2.0, fy=4.0, cx=1.0, cy=0.5, width=3, height=2)
    depth = np.array([[1.0, 0.0, 2.0], [0.0, 0.5, 3.5]])
    pts = depth_to_cloud(depth, intr, max_depth=3.0)
    # (u, v, d): (0, 0, 1), (2, 0, 2), (1, 1, 0.5); (2, 1) is deeper than max_depth
    expected = [
        [(0 - 1) / 2 * 1, (0 - 0.5) / 4 * 1, 1.0],
        [(2 - 1) / 2 * 2, (0 - 0.5) / 4 * 2, 2.0],
        [(1 - 1) / 2 * 0.5, (1 - 0.5) / 4 * 0.5, 0.5],
    ]
    np.testing.assert_allclose(pts, expected, atol=1e-15)


def test_voxel_downsample_means_per_voxel():
    pts = np.array([[0.1, 0.1, 0.1], [0.3, 0.3, 0.3], [1.2, 0.1, 0.1], [1.4, 0.5, 0.9], [-0.5, 0.0, 0.0]])
    means, inverse = voxel_downsample(pts, 1.0)
    assert means.shape == (3, 3)
    for v in range(3):
        np.testing.assert_allclose(means[v], pts[inverse == v].mean(axis=0))
    assert inverse[0] == inverse[1] and inverse[2] == inverse[3] and len(set(inverse.tolist())) == 3
    with pytest.raises(BaselineError):
        voxel_downsample(pts, 0.0)


def test_normals_match_the_analytic_faces_and_face_the_camera(box_scene):
    intr, T, depth, surface = box_scene
    pts_cam = depth_to_cloud(depth, intr)
    sid = surface[depth > 0]
    normals, valid = estimate_normals(pts_cam, k=16, radius=0.012)
    assert valid.all()
    # points whose whole neighbourhood lies on one face: their PCA normal is exact
    _, idx = cKDTree(pts_cam).query(pts_cam, k=16)
    interior = (sid[idx] == sid[:, None]).all(axis=1)
    R_cam_from_base = T[:3, :3].T
    truth = np.array([[0.0, 0.0, 1.0] if s == 0 else FACE_NORMALS[s] for s in sid]) @ R_cam_from_base.T
    cos = np.sum(normals[interior] * truth[interior], axis=1)
    assert interior.sum() > 1000 and (sid[interior] > 0).sum() > 100
    assert cos.min() > np.cos(np.radians(0.5))  # same direction: oriented towards the camera
    assert (np.sum(normals * -pts_cam, axis=1) >= 0).all()


@settings(max_examples=25, deadline=None)
@given(
    st.floats(-0.8, 0.8),
    st.floats(-0.8, 0.8),
    st.floats(0.3, 1.5),
    st.integers(0, 2**31 - 1),
)
def test_normals_of_random_planes(a, b, offset, seed):
    """Plane z = a x + b y + offset (camera frame): normal +-(a, b, -1)/|.|, the sign towards the camera."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-0.05, 0.05, size=(400, 2))
    pts = np.column_stack([xy, a * xy[:, 0] + b * xy[:, 1] + offset])
    normals, valid = estimate_normals(pts, k=10, radius=0.05)
    n = np.array([a, b, -1.0]) / np.linalg.norm([a, b, -1.0])  # faces the origin: n . (0 - p) = offset / |.| > 0
    assert valid.all()
    np.testing.assert_allclose(normals, np.broadcast_to(n, normals.shape), atol=1e-7)


def test_normals_need_three_neighbours_and_a_surface():
    line = np.column_stack([np.linspace(0, 0.01, 6), np.zeros(6), np.ones(6)])
    lonely = np.array([[5.0, 5.0, 5.0]])
    normals, valid = estimate_normals(np.concatenate([line, lonely]), k=4, radius=0.02)
    assert not valid.any() and (normals == 0).all()
    with pytest.raises(BaselineError):
        estimate_normals(line, k=2)


def test_support_plane_fit_recovers_a_shifted_tilted_table(box_scene):
    intr, T, depth, surface = box_scene
    pts = se3.transform_points(T, intr.depth_to_points(depth))[depth > 0]
    # tilt the scene 3 degrees about x and lift it 4 mm: the table becomes n . p = 0.004
    R = np.asarray(se3.rotmat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.radians(3.0)))
    moved = pts @ R.T + np.array([0.0, 0.0, 0.004])
    plane = fit_support_plane(moved, np.array([0.0, 0.0, 1.0]), band=0.02, threshold=0.005)
    assert plane.fitted
    # (the box's side pixels less than 5 mm high take part in the fit: a bias of ~2e-6)
    np.testing.assert_allclose(plane.normal, R[:, 2], atol=1e-5)
    np.testing.assert_allclose(plane.offset, 0.004 * R[2, 2], atol=1e-5)
    table = surface[depth > 0] == 0
    h = plane.height(moved)
    np.testing.assert_allclose(h[table], 0.0, atol=2e-5)  # the table removed ...
    assert (h[~table & (pts[:, 2] > 0.0051)] > 0.005).all()  # ... and the box kept


def test_support_plane_falls_back_to_the_nominal_plane():
    up = np.array([0.0, 0.0, 1.0])
    plane = fit_support_plane(np.zeros((5, 3)), up, height=0.01)  # too few points
    assert not plane.fitted and plane.offset == 0.01 and (plane.normal == up).all()
    xs, ys = (g.ravel() for g in np.meshgrid(np.linspace(-0.1, 0.1, 20), np.linspace(-0.1, 0.1, 20)))

    def tilted(deg):
        return np.column_stack([xs, ys, np.tan(np.radians(deg)) * xs])

    assert fit_support_plane(tilted(5.0), up, band=0.05, max_tilt_deg=10.0).fitted
    plane = fit_support_plane(tilted(16.0), up, band=0.05, max_tilt_deg=10.0)
    assert not plane.fitted and plane.offset == 0.0


def test_detector_removes_the_table(box_scene):
    intr, T, depth, surface = box_scene
    _, stats = DepthAntipodalDetector(voxel_size=None).detect(depth, intr, T, return_stats=True)
    h = se3.transform_points(T, intr.depth_to_points(depth))[depth > 0][:, 2]
    assert stats.plane_fitted
    assert stats.n_points == (depth > 0).sum()
    sid = surface[depth > 0]
    # every table pixel removed, every box pixel 5 mm above the table kept (the fitted plane is
    # within microns of z = 0, hence the margin)
    assert (sid == 0).sum() + (h < 0.005 - 1e-5).sum() - ((sid == 0) & (h < 0.005 - 1e-5)).sum() <= stats.n_table
    assert int((h >= 0.005 + 1e-5).sum()) <= stats.n_object <= int((h >= 0.005 - 1e-5).sum())
    assert stats.n_table + stats.n_object == stats.n_points


# ------------------------------------------------------------------------------- collisions
def _points_in_boxes_naive(pose, opening, points, gripper, margin=0.0):
    """Per grasp, per box, from the Box definitions (reference)."""
    inv = np.linalg.inv(pose)
    local = points @ inv[:3, :3].T + inv[:3, 3]
    hit = np.zeros(len(points), dtype=bool)
    for box in gripper.collision_boxes(opening):
        hit |= np.all(np.abs(local - np.array(box.center)) <= np.array(box.extents) / 2.0 + margin, axis=1)
    between = (
        (np.abs(local[:, 0]) < opening / 2)
        & (np.abs(local[:, 1]) <= gripper.finger_breadth / 2)
        & (local[:, 2] >= gripper.finger_base_depth)
        & (local[:, 2] <= gripper.fingertip_depth)
    )
    return hit.any(), int(between.sum())


@pytest.mark.parametrize("margin", [0.0, 0.005])
def test_point_collisions_match_a_per_grasp_reference(margin):
    rng = np.random.default_rng(3)
    n = 40
    R = np.asarray(se3.random_rotmat(n, rng))
    poses = np.asarray(se3.pose_from_rotmat_translation(R, rng.uniform(-0.1, 0.1, size=(n, 3))))
    openings = rng.uniform(0.0, GRIPPER.max_width, size=n)
    points = rng.uniform(-0.3, 0.3, size=(150, 3))
    collides, support = gripper_collisions_with_points(
        poses, openings, points, GRIPPER, margin=margin, chunk_elements=2000
    )
    ref = [_points_in_boxes_naive(poses[i], openings[i], points, GRIPPER, margin) for i in range(n)]
    assert collides.tolist() == [r[0] for r in ref]
    assert support.tolist() == [r[1] for r in ref]
    assert collides.any() and not collides.all() and support.any()
    with pytest.raises(WidthError):
        gripper_collisions_with_points(poses, openings + 1.0, points, GRIPPER)
    with pytest.raises(ShapeError):
        gripper_collisions_with_points(poses, openings[:3], points, GRIPPER)
    with pytest.raises(BaselineError):
        gripper_collisions_with_points(poses, openings, points, GRIPPER, margin=-1.0)


# ------------------------------------------------------------------------------- detection
def test_box_grasps_contact_opposite_faces_from_above(box_grasps):
    grasps, stats = box_grasps
    assert len(grasps) >= 20 and grasps.frame == "base"
    c = grasps.contacts
    # the only graspable pair: the x = -0.02 and x = +0.02 faces (the box is 10 cm long)
    np.testing.assert_array_less(np.abs(np.abs(c[:, :, 0]) - 0.02), 0.004)
    assert (np.sign(c[:, 0, 0]) == -np.sign(c[:, 1, 0])).all()
    assert (np.abs(c[:, :, 1]) <= 0.05 + 0.002).all() and (c[:, :, 2] > 0).all() and (c[:, :, 2] <= 0.05).all()
    np.testing.assert_array_less(np.abs(grasps.widths - 0.04), 0.006)
    # canonical frame: contacts on the baseline contact_depth along +z, +x from P1 to P2
    np.testing.assert_allclose(grasps.contact_points(), c, atol=1e-12)
    # from above, within the 60 degree cone
    assert (grasps.approach[:, 2] <= -np.cos(np.radians(60.0)) + 1e-12).all()
    assert stats.n_returned == len(grasps) <= 300


def test_box_grasps_are_collision_free_by_an_independent_check(box_grasps):
    grasps, _ = box_grasps
    openings = np.minimum(grasps.widths + 0.01, GRIPPER.max_width)
    # the support plane: no vertex of the gripper's collision mesh below z = 0
    for i in range(0, len(grasps), 7):
        mesh = GRIPPER.collision_mesh(float(openings[i]))
        v = mesh.vertices @ grasps.poses[i, :3, :3].T + grasps.poses[i, :3, 3]
        assert v[:, 2].min() >= -1e-9
    # the box and the table, by python-fcl
    obstacles = [(box_mesh(*SMALL_BOX), np.eye(4)), (table_mesh(), np.eye(4))]
    assert collision_free_mask(grasps, obstacles, GRIPPER, opening=openings).all()


def test_grasps_avoid_a_neighbouring_object(box_camera):
    intr, T = box_camera
    # 12 x 10 x 7 cm (too wide for the gripper itself), 2 cm behind the small box: the palm
    # (6.3 cm across, 4.5 cm above the contacts) hits it for grasps near the small box's far end
    big = ((-0.06, 0.07, 0.0), (0.06, 0.17, 0.07))
    depth, _ = render_box_scene_depth(intr, T, [SMALL_BOX, big])
    grasps, stats = DepthAntipodalDetector().detect(depth, intr, T, seed=1, return_stats=True)
    assert len(grasps) > 0 and stats.n_collision_free < stats.n_table_free
    assert (np.abs(np.abs(grasps.contacts[:, :, 0]) - 0.02) < 0.004).all()  # all on the small box
    openings = np.minimum(grasps.widths + 0.01, GRIPPER.max_width)
    obstacles = [(box_mesh(*SMALL_BOX), np.eye(4)), (box_mesh(*big), np.eye(4)), (table_mesh(), np.eye(4))]
    assert collision_free_mask(grasps, obstacles, GRIPPER, opening=openings).all()


def test_a_tilted_base_frame_with_its_platform_normal(box_scene):
    """The same scene in a base frame rotated 30 degrees (support normal no longer +z): the grasps,
    mapped back, are still on the box's 4 cm faces and approach against the given normal."""
    intr, T, depth, _ = box_scene
    W = np.eye(4)
    W[:3, :3] = np.asarray(se3.rotmat_from_axis_angle(np.array([1.0, 0.5, 0.0]), np.radians(30.0)))
    normal = W[:3, 2]
    grasps = DepthAntipodalDetector().detect(depth, intr, W @ T, platform_normal=normal, seed=0)
    assert len(grasps) >= 20
    assert (grasps.approach @ normal <= -0.5 + 1e-12).all()
    back = grasps.transformed(np.linalg.inv(W), "base")
    np.testing.assert_array_less(np.abs(np.abs(back.contacts[:, :, 0]) - 0.02), 0.004)
    np.testing.assert_array_less(np.abs(back.widths - 0.04), 0.006)


def test_an_object_wider_than_the_gripper_gives_no_grasps(box_camera):
    intr, T = box_camera
    depth, _ = render_box_scene_depth(intr, T, [((-0.05, -0.05, 0.0), (0.05, 0.05, 0.04))])
    grasps, stats = DepthAntipodalDetector().detect(depth, intr, T, return_stats=True)
    assert len(grasps) == 0 and stats.n_object > 100


def test_no_grasps_on_a_see_through_transparent_object(box_camera):
    """The sensor sees the table through glass: only table depth (with noise and a specular hole)."""
    intr, T = box_camera
    depth, _ = render_box_scene_depth(intr, T, [])
    rng = np.random.default_rng(0)
    noisy = np.where(depth > 0, depth + rng.normal(0.0, 0.0015, size=depth.shape), 0.0)
    v, u = np.mgrid[: intr.height, : intr.width]
    noisy[(u - 120) ** 2 + (v - 90) ** 2 < 15**2] = 0.0  # the glass's specular dropout
    grasps, stats = DepthAntipodalDetector().detect(noisy, intr, T, return_stats=True)
    assert len(grasps) == 0
    assert stats.n_table > 0.99 * stats.n_points
    # the same scene with an opaque object where the glass was gives grasps
    opaque, _ = render_box_scene_depth(intr, T, [SMALL_BOX])
    assert len(DepthAntipodalDetector().detect(opaque, intr, T)) > 0


def test_scores_sorted_in_unit_range_and_stats_consistent(box_grasps):
    grasps, s = box_grasps
    sc = grasps.scores
    assert (np.diff(sc) <= 0).all() and (sc >= 0).all() and (sc <= 1).all()
    assert s.n_samples >= s.n_exit >= s.n_antipodal >= s.n_width_ok
    assert s.n_candidates >= s.n_table_free >= s.n_collision_free >= s.n_returned
    assert s.n_object_used <= s.n_object and s.n_table + s.n_object == s.n_points


def test_score_weights_select_the_terms(box_scene):
    intr, T, depth, _ = box_scene
    g = DepthAntipodalDetector(score_weights=(0.0, 1.0, 0.0), max_grasps=None).detect(depth, intr, T)
    np.testing.assert_allclose(g.scores, -g.approach[:, 2], atol=1e-12)  # alignment with -n only


def test_deterministic_per_seed(box_scene):
    intr, T, depth, _ = box_scene
    det = DepthAntipodalDetector(n_samples=150)
    a, b = det.detect(depth, intr, T, seed=5), det.detect(depth, intr, T, seed=5)
    c = det.detect(depth, intr, T, seed=6)
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.scores, b.scores)
    assert len(a) != len(c) or not np.array_equal(a.poses, c.poses)


def test_float32_numpy_and_torch_depth_agree(box_scene):
    intr, T, depth, _ = box_scene
    d32 = depth.astype(np.float32)
    det = DepthAntipodalDetector(n_samples=100)
    a = det.detect(d32, intr, T)
    b = det.detect(d32.astype(np.float64), intr, T)
    c = det.detect(torch.from_numpy(d32), intr.K, torch.from_numpy(T))
    assert a.poses.dtype == np.float64 and len(a) > 0
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.poses, c.poses)


def test_approach_cone_parameter(box_scene):
    intr, T, depth, _ = box_scene
    g = DepthAntipodalDetector(max_approach_angle_deg=25.0, approach_angles_deg=(0.0, 15.0, -15.0, 30.0)).detect(
        depth, intr, T
    )
    assert len(g) > 0 and (g.approach[:, 2] <= -np.cos(np.radians(25.0)) + 1e-12).all()


def test_empty_depth_gives_an_empty_grasp_set(box_camera):
    intr, T = box_camera
    g, s = DepthAntipodalDetector().detect(np.zeros((intr.height, intr.width)), intr, T, return_stats=True)
    assert len(g) == 0 and g.poses.shape == (0, 4, 4) and g.contacts.shape == (0, 2, 3) and g.scores.shape == (0,)
    assert s.n_points == 0 and s.n_returned == 0


# ------------------------------------------------------------------------------- bad input
def test_bad_inputs_raise_typed_errors(box_scene):
    intr, T, depth, _ = box_scene
    det = DepthAntipodalDetector(n_samples=10)
    with pytest.raises(ShapeError):
        det.detect(depth[None], intr, T)
    with pytest.raises(ShapeError):
        det.detect(depth[:-1], intr, T)
    bad = depth.copy()
    bad[3, 4] = np.nan
    with pytest.raises(NonFiniteError):
        det.detect(bad, intr, T)
    with pytest.raises(BaselineError, match="negative"):
        det.detect(-depth, intr, T)
    with pytest.raises(BaselineError, match="float"):
        det.detect((depth * 1000).astype(np.uint16), intr, T)
    skew = T.copy()
    skew[:3, :3] *= 1.1
    with pytest.raises(NotARotationError):
        det.detect(depth, intr, skew)
    with pytest.raises(BaselineError, match="unit"):
        det.detect(depth, intr, T, platform_normal=(0.0, 0.0, 2.0))
    with pytest.raises(BaselineError, match="seed"):
        det.detect(depth, intr, T, seed=1.5)
    with pytest.raises(ConfigError):
        DepthAntipodalDetector(n_samples=0)
    with pytest.raises(ConfigError):
        DepthAntipodalDetector(score_weights=(0.0, 0.0, 0.0))
    with pytest.raises(ConfigError):
        DepthAntipodalDetector(no_such_option=1)
    with pytest.raises(WidthError):
        DepthAntipodalDetector(min_width=0.2)
    with pytest.raises(ConfigError):
        DepthAntipodalDetector(config={"n_samples": 3})
    assert isinstance(DepthAntipodalDetector(DepthGraspConfig(mu=0.3)).config.mu, float)
