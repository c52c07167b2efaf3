"""Grasp selection against the table plane and the predicted contacts (graspkit.pipeline.selection):
closed forms against brute-force references over box corners, hand-worked poses, and the pipeline
option dropping and counting what collides."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.core import GraspSet, ParallelJawGripper, se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import ConfigError, FrameError
from graspkit.pipeline.selection import (
    closing_region_counts,
    cloud_collision_counts,
    cloud_collision_mask,
    other_contact_counts,
    surface_points,
    table_collision_mask,
    table_plane_depth,
)
from graspkit.testing import random_tabletop_grasps, tabletop_context

G = ParallelJawGripper.panda()


def _corners(pose: np.ndarray, opening: float) -> np.ndarray:
    """Every corner of the open hand's boxes at ``pose`` (base frame), by enumeration."""
    out = []
    for box in G.collision_boxes(opening):
        for signs in itertools.product((-1.0, 1.0), repeat=3):
            local = np.asarray(box.center) + np.asarray(signs) * np.asarray(box.extents) / 2.0
            out.append(pose[:3, :3] @ local + pose[:3, 3])
    return np.asarray(out)


def test_table_plane_depth_by_hand_and_on_the_plane():
    K = CameraIntrinsics.from_fov(64, 48, 50.0)
    down = se3.look_at(np.array([0.0, 0.0, 0.5]), np.zeros(3), up=np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(table_plane_depth(K, down), 0.5, atol=1e-12)  # straight down from 0.5 m
    np.testing.assert_allclose(table_plane_depth(K, down, height=0.1), 0.4, atol=1e-12)
    ctx = tabletop_context(width=64, height=48)
    depth = table_plane_depth(K, ctx.T_base_from_cam)
    pts = se3.transform_points(ctx.T_base_from_cam, K.depth_to_points(depth))
    np.testing.assert_allclose(pts[..., 2], 0.0, atol=1e-12)  # every back-projected point is on the plane
    px = np.array([[3.0, 7.5], [40.2, 30.0]])
    np.testing.assert_allclose(table_plane_depth(K, ctx.T_base_from_cam, pixels=px),
                               _ray_plane(K, ctx.T_base_from_cam, px), rtol=1e-12)  # fmt: skip
    up = se3.look_at(np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.0, 1.0]), up=np.array([0.0, 1.0, 0.0]))
    assert (table_plane_depth(K, up) == 0).all()  # looking away from the table: no intersection


def _ray_plane(K, T, px):
    """Per pixel: solve c + t R r on z = 0 for t (the slow reference)."""
    out = []
    for u, v in px:
        r = np.array([(u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0])
        d = T[:3, :3] @ r
        out.append(-T[2, 3] / d[2])
    return out


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 0.08))
def test_table_collision_matches_the_box_corners(seed, offset):
    ctx = tabletop_context()
    g = random_tabletop_grasps(40, np.random.default_rng(seed), ctx)
    # lower some grasps into the table so both outcomes occur
    poses = np.array(g.poses)
    poses[::2, 2, 3] -= np.random.default_rng(seed + 1).uniform(0.0, 0.12, size=poses[::2].shape[0])
    g = GraspSet(poses, g.widths, "base")
    got = table_collision_mask(g, G, pregrasp_offset=offset)
    back = np.eye(4)
    back[2, 3] = -offset
    want = [min(_corners(p, G.max_width)[:, 2].min(), _corners(p @ back, G.max_width)[:, 2].min()) < 0 for p in poses]
    np.testing.assert_array_equal(got, want)


def test_table_collision_by_hand():
    # top-down grasp: the fingertips reach 0.1122 m below the hand base; base at 0.11 m -> tips at -2.2 mm
    R = np.diag([1.0, -1.0, -1.0])
    poses = np.stack([se3.pose_from_rotmat_translation(R, np.array([0.0, 0.0, z])) for z in (0.11, 0.113)])
    g = GraspSet(poses, np.array([0.04, 0.04]), "base")
    assert table_collision_mask(g, G).tolist() == [True, False]
    assert table_collision_mask(g, G, tolerance=0.003).tolist() == [False, False]
    with pytest.raises(FrameError):
        table_collision_mask(GraspSet(poses, np.array([0.04, 0.04]), "camera"), G)
    with pytest.raises(ConfigError, match="pregrasp_offset"):
        table_collision_mask(g, G, pregrasp_offset=-1.0)


def test_cloud_collision_by_hand():
    R = np.diag([1.0, -1.0, -1.0])  # top-down at 0.2 m: contacts at z = 0.2 - 0.1034, x = +-w/2
    g = GraspSet(se3.pose_from_rotmat_translation(R, np.array([0.0, 0.0, 0.2]))[None], np.array([0.04]), "base")
    zc = 0.2 - G.contact_depth
    between = [0.0, 0.0, zc]  # between the fingers: free
    finger = [G.max_width / 2 + G.finger_thickness / 2, 0.0, zc]  # inside the open finger 2
    palm = [0.0, 0.0, 0.2 - 0.01]  # inside the palm
    outside = [0.2, 0.0, zc]
    for p, hit in ((between, False), (finger, True), (palm, True), (outside, False)):
        assert cloud_collision_mask(g, np.array([p]), G).tolist() == [hit], p
    assert cloud_collision_mask(g, np.array([finger]), G, own=np.array([[True]])).tolist() == [False]


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_cloud_collision_matches_a_per_point_reference(seed):
    rng = np.random.default_rng(seed)
    ctx = tabletop_context()
    g = random_tabletop_grasps(12, rng, ctx)
    pts = rng.uniform([-0.15, -0.15, 0.0], [0.15, 0.15, 0.3], size=(300, 3))
    got = cloud_collision_mask(g, pts, G)
    counts = cloud_collision_counts(g, pts, G)
    want, want_counts = [], []
    for pose in np.asarray(g.poses):
        inv = se3.pose_inverse(pose)
        local = pts @ inv[:3, :3].T + inv[:3, 3]
        inside = np.zeros(len(pts), dtype=bool)
        for box in G.collision_boxes(G.max_width):
            inside |= (np.abs(local - np.asarray(box.center)) <= np.asarray(box.extents) / 2).all(axis=1)
        want.append(bool(inside.any()))
        want_counts.append(int(inside.sum()))  # a point in two boxes counts once
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(counts, want_counts)
    np.testing.assert_array_equal(got, counts > 0)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 0.08))
def test_swept_cloud_collision_is_the_union_over_the_approach(seed, sweep):
    # the box swept back along -approach by `sweep` holds exactly the points some intermediate pose's
    # box holds: compare with a dense sampling of the path (points near the sweep's ends excluded)
    rng = np.random.default_rng(seed)
    g = random_tabletop_grasps(6, rng, tabletop_context())
    pts = rng.uniform([-0.2, -0.2, 0.0], [0.2, 0.2, 0.35], size=(400, 3))
    got = cloud_collision_mask(g, pts, G, sweep=sweep)
    want = np.zeros(len(g), dtype=bool)
    for t in np.linspace(0.0, sweep, 161):
        back = np.asarray(g.poses).copy()
        back[:, :3, 3] -= t * back[:, :3, 2]
        want |= cloud_collision_mask(GraspSet(back, g.widths, "base"), pts, G)
    # sampling can only miss hits (a point that lies inside only between two samples)
    assert not (want & ~got).any()
    assert (got & ~want).sum() <= 1
    assert (cloud_collision_mask(g, pts, G, sweep=sweep) >= cloud_collision_mask(g, pts, G)).all()
    with pytest.raises(ConfigError, match="sweep"):
        cloud_collision_mask(g, pts, G, sweep=-0.01)


def test_closing_region_and_sweep_by_hand():
    R = np.diag([1.0, -1.0, -1.0])  # top-down, hand base at z = 0.2: fingers span z in [0.0878, 0.1416]
    g = GraspSet(se3.pose_from_rotmat_translation(R, np.array([0.0, 0.0, 0.2]))[None], np.array([0.04]), "base")
    zc = 0.2 - G.contact_depth
    pts = np.array([
        [0.0, 0.0, zc],  # between the fingers
        [0.039, 0.0, zc],  # between, near finger 2's inner face (|x| < 0.04)
        [0.0, 0.011, zc],  # beside the fingers (|y| > 0.01)
        [0.0, 0.0, 0.2 - G.fingertip_depth - 0.001],  # just beyond the fingertips
    ])  # fmt: skip
    assert closing_region_counts(g, pts, G).tolist() == [2]
    assert closing_region_counts(g, pts[:1], G, opening=0.0).tolist() == [0]
    # a point 3 cm above the palm's top: free at the grasp pose, hit by the palm on the way down
    above = np.array([[0.0, 0.0, 0.2 + 0.03]])
    assert cloud_collision_mask(g, above, G).tolist() == [False]
    assert cloud_collision_mask(g, above, G, sweep=0.05).tolist() == [True]
    assert cloud_collision_mask(g, above, G, sweep=0.02).tolist() == [False]


def test_surface_points_by_hand():
    # a camera 1 m above the table looking straight down (OpenCV: x right, y down, z forward)
    cam = CameraIntrinsics(fx=100.0, fy=100.0, cx=50.0, cy=40.0, width=100, height=80)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.0, 0.0, 1.0]
    px = np.array([[50.0, 40.0], [60.0, 40.0], [50.0, 30.0], [0.0, 0.0], [10.0, 10.0]])
    depth = np.array([0.9, 0.8, 1.0, np.nan, 0.996])  # 10 cm, 20 cm, table, no depth, 4 mm up
    pts = surface_points(px, depth, cam, T, min_height=0.005)
    np.testing.assert_allclose(pts, [[0.0, 0.0, 0.1], [0.08, 0.0, 0.2]], atol=1e-12)
    assert len(surface_points(px, depth, cam, T, min_height=0.0)) == 3
    with pytest.raises(ConfigError, match="pixels"):
        surface_points(px, depth[:2], cam, T)


def test_other_contact_counts_by_hand():
    """Two top-down grasps of width 4 cm, the second shifted along x by
    ``s = max_width / 2 + finger_thickness / 2 - 0.02``: one contact of each lies in the other's
    open finger, the other between its fingers -> one each; a grasp alone -> 0."""
    R = np.diag([1.0, -1.0, -1.0])
    s = G.max_width / 2 + G.finger_thickness / 2 - 0.02
    poses = np.stack([se3.pose_from_rotmat_translation(R, np.array([x, 0.0, 0.2])) for x in (0.0, s)])
    two = GraspSet(poses, np.array([0.04, 0.04]), "base")
    assert other_contact_counts(two, G).tolist() == [1, 1]
    assert other_contact_counts(two.subset(np.array([0])), G).tolist() == [0]
    apart = poses.copy()
    apart[1, 0, 3] = 0.3  # 30 cm away: no contact of one is in the other's hand
    assert other_contact_counts(GraspSet(apart, np.array([0.04, 0.04]), "base"), G).tolist() == [0, 0]
