"""Tests of graspkit.data.labels: antipodal sampling, collision masks, placement, visible keypoints.

Hand-checkable geometry throughout: a 4 cm box gives 4 cm grasps on its x faces; a trapezoid
prism separates mu = 0 from mu = 0.5; fingertips 8.8 mm below the contact baseline decide table
contact; a camera on the +x side sees the box's +x face, so P1 of an x-grasp must end up there.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import (
    FrameError,
    NonFiniteError,
    NotARotationError,
    ShapeError,
    WidthError,
)
from graspkit.core.grasps import GraspSet, grasp_pose_errors
from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.labels import (
    AntipodalStats,
    KeypointLabels,
    LabelError,
    _spread_by_rank,
    collision_free_mask,
    grasps_in_camera,
    hand_lowest_point,
    obb_overlaps_aabb,
    place_grasps,
    sample_antipodal_grasps,
    visible_keypoints,
)
from graspkit.testing import random_tabletop_grasps, tabletop_context

GRIPPER = ParallelJawGripper.panda()
TIP_BELOW_CONTACT = GRIPPER.fingertip_depth - GRIPPER.contact_depth  # 0.0088 m


# ------------------------------------------------------------------------------------ fixtures
def make_cup(radius=0.03, height=0.08, wall=0.005) -> trimesh.Trimesh:
    outer = trimesh.creation.cylinder(radius=radius, height=height, sections=32)
    inner = trimesh.creation.cylinder(radius=radius - wall, height=height, sections=32)
    inner.apply_translation([0.0, 0.0, wall])  # bottom `wall` thick, open at the top
    cup = trimesh.boolean.difference([outer, inner], engine="manifold")
    assert cup.is_watertight and not cup.is_convex
    return cup


def make_trapezoid_prism(tilt_deg=10.0) -> trimesh.Trimesh:
    """Prism along y (0.2 m long, too long to grasp); cross-section in x-z: bottom z=0 of half
    width 0.03, top z=0.03 narrower, side faces tilted ``tilt_deg`` from vertical."""
    h, b = 0.03, 0.03
    top = b - h * np.tan(np.deg2rad(tilt_deg))
    pts = [(sx * w, sy * 0.1, z) for z, w in ((0.0, b), (h, top)) for sx in (-1, 1) for sy in (-1, 1)]
    return trimesh.convex.convex_hull(np.array(pts))


def table() -> tuple[trimesh.Trimesh, np.ndarray]:
    T = np.eye(4)
    T[2, 3] = -0.05  # 10 cm thick: top face at z = 0
    return trimesh.creation.box(extents=(1.0, 1.0, 0.1)), T


def translation(x, y, z) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def top_down_grasp(centre, width=0.04) -> GraspSet:
    """Approach -z, closing +x, contact-baseline centre at ``centre`` (hand-worked pose)."""
    R = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # columns x, y = z x x, z
    t = np.asarray(centre, dtype=np.float64) + GRIPPER.contact_depth * np.array([0.0, 0.0, 1.0])
    return GraspSet(poses=se3.pose_from_rotmat_translation(R, t)[None], widths=[width], frame="base", gripper=GRIPPER)


def face_normals_at(mesh, points):
    _, _, tri = trimesh.proximity.closest_point(mesh, points)
    return mesh.face_normals[tri]


def reference_collides(grasps: GraspSet, openings, obstacles) -> np.ndarray:
    """Slow reference straight from the definition: per grasp, per collision box, trimesh's
    CollisionManager.in_collision_single, plus a centre-inside test for watertight non-convex
    obstacles."""
    manager = trimesh.collision.CollisionManager()
    for k, (mesh, T) in enumerate(obstacles):
        manager.add_object(f"obstacle_{k}", mesh, T)
    out = []
    for pose, opening in zip(np.asarray(grasps.poses), np.broadcast_to(openings, (len(grasps),))):
        hit = False
        for box in GRIPPER.collision_boxes(float(opening)):
            T_box = pose @ box.transform
            hit |= manager.in_collision_single(trimesh.creation.box(extents=box.extents), T_box)
            for mesh, T in obstacles:
                if not mesh.is_convex and mesh.is_watertight:
                    centre = np.linalg.inv(T) @ T_box[:, 3]
                    hit |= bool(mesh.contains(centre[None, :3])[0])
        out.append(hit)
    return np.array(out)


# ------------------------------------------------------------------------------------ sampling
class TestAntipodalBox:
    box = trimesh.creation.box(extents=(0.04, 0.10, 0.10))  # only the x faces are < max_width apart

    def test_contacts_on_x_faces_and_width_4cm(self):
        g = sample_antipodal_grasps(self.box, GRIPPER, n_samples=300, rng=0)
        assert g.frame == "object" and len(g) > 20
        c = np.asarray(g.contacts)
        np.testing.assert_allclose(np.asarray(g.widths), 0.04, atol=1e-9)
        np.testing.assert_allclose(np.abs(c[:, :, 0]), 0.02, atol=1e-9)  # on the x = +-2 cm faces
        np.testing.assert_allclose(c[:, 0, 0], -c[:, 1, 0], atol=1e-9)  # across the box
        assert np.all(np.abs(c[:, :, 1:]) <= 0.05 + 1e-12)  # inside the faces
        np.testing.assert_allclose(np.abs(g.closing[:, 0]), 1.0, atol=1e-9)  # closing along +-x
        assert np.all(np.asarray(g.widths) <= GRIPPER.max_width)

    def test_canonical_pose(self):
        g = sample_antipodal_grasps(self.box, GRIPPER, n_samples=100, rng=1)
        c = np.asarray(g.contacts)
        x = (c[:, 1] - c[:, 0]) / np.linalg.norm(c[:, 1] - c[:, 0], axis=1, keepdims=True)
        np.testing.assert_allclose(g.closing, x, atol=1e-12)  # x closes from P1 to P2
        np.testing.assert_allclose(np.sum(g.approach * g.closing, axis=1), 0.0, atol=1e-12)
        np.testing.assert_allclose(g.poses[:, :3, 1], np.cross(g.approach, g.closing), atol=1e-12)
        np.testing.assert_allclose(g.translations, c.mean(axis=1) - GRIPPER.contact_depth * g.approach, atol=1e-12)
        np.testing.assert_allclose(g.contact_points(), c, atol=1e-12)  # poses + widths give the contacts

    def test_too_big_for_gripper_gives_no_grasp(self):
        big = trimesh.creation.box(extents=(0.10, 0.10, 0.10))
        g, stats = sample_antipodal_grasps(big, GRIPPER, n_samples=300, rng=0, return_stats=True)
        assert len(g) == 0 and g.poses.shape == (0, 4, 4) and g.contacts.shape == (0, 2, 3)
        assert isinstance(stats, AntipodalStats)
        assert stats.n_ray_hits == 300 and stats.n_friction_ok == 300 and stats.n_pairs == 0

    def test_rotations_evenly_spaced_about_contact_axis(self):
        R = 6
        g = sample_antipodal_grasps(self.box, GRIPPER, n_samples=20, n_rotations=R, rng=3, check_collision=False)
        z = np.asarray(g.approach).reshape(-1, R, 3)
        x = np.asarray(g.closing).reshape(-1, R, 3)
        c = np.asarray(g.contacts).reshape(-1, R, 2, 3)
        np.testing.assert_allclose(c, np.broadcast_to(c[:, :1], c.shape), atol=0)  # one pair per group
        z_next = np.roll(z, -1, axis=1)
        np.testing.assert_allclose(np.sum(z * z_next, axis=-1), np.cos(2 * np.pi / R), atol=1e-12)
        # right-handed rotation by +2 pi / R about the closing axis
        np.testing.assert_allclose(np.sum(np.cross(z, z_next) * x, axis=-1), np.sin(2 * np.pi / R), atol=1e-12)
        # the offsets differ between pairs (random phase about the axis)
        first = z[:, 0]
        assert len(np.unique(np.round(first, 6), axis=0)) > len(first) // 2

    def test_stats_count_every_stage(self):
        g, s = sample_antipodal_grasps(self.box, GRIPPER, n_samples=200, rng=0, n_rotations=4, return_stats=True)
        assert s.n_samples == 200 >= s.n_ray_hits >= s.n_friction_ok >= s.n_pairs
        assert s.n_candidates == 4 * s.n_pairs and s.n_collision_free == len(g) <= s.n_candidates
        # pairs come only from the two 10x10 cm faces 4 cm apart: 0.02 / 0.036 = 0.556 of the area
        # (binomial sd 0.035 for 200 samples; +-4 sd)
        assert 0.41 < s.n_pairs / s.n_samples < 0.70


@pytest.mark.parametrize(
    ("name", "mu"), [("box", 0.5), ("cylinder", 0.5), ("cylinder", 0.2), ("cup", 0.5), ("prism", 0.5)]
)
def test_friction_cone_recomputed_from_mesh_normals(name, mu):
    mesh = {
        "box": trimesh.creation.box(extents=(0.04, 0.10, 0.10)),
        "cylinder": trimesh.creation.cylinder(radius=0.025, height=0.1, sections=32),
        "cup": make_cup(),
        "prism": make_trapezoid_prism(),
    }[name]
    g = sample_antipodal_grasps(mesh, GRIPPER, n_samples=150, mu=mu, rng=5, n_rotations=2, check_collision=False)
    assert len(g) > 0
    c = np.asarray(g.contacts)
    for k in range(2):  # the contacts lie on the surface
        _, dist, _ = trimesh.proximity.closest_point(mesh, c[:, k])
        assert np.all(dist < 1e-7)
    n1, n2 = face_normals_at(mesh, c[:, 0]), face_normals_at(mesh, c[:, 1])
    line = (c[:, 1] - c[:, 0]) / np.linalg.norm(c[:, 1] - c[:, 0], axis=1, keepdims=True)
    angle1 = np.arccos(np.clip(np.sum(line * -n1, axis=1), -1, 1))  # force at P1 along P1 -> P2
    angle2 = np.arccos(np.clip(np.sum(-line * -n2, axis=1), -1, 1))  # force at P2 along P2 -> P1
    assert np.all(angle1 <= np.arctan(mu) + 1e-5)
    assert np.all(angle2 <= np.arctan(mu) + 1e-5)
    w = np.asarray(g.widths)
    assert np.all(w <= GRIPPER.max_width) and np.all(w >= 1e-3)
    np.testing.assert_allclose(w, np.linalg.norm(c[:, 1] - c[:, 0], axis=1), atol=1e-12)


def test_mu_zero_keeps_only_exactly_opposed_faces():
    prism = make_trapezoid_prism(tilt_deg=10.0)  # tilted sides meet their opposite at 20 degrees
    kw = dict(n_samples=400, rng=7, n_rotations=1, check_collision=False)
    loose = sample_antipodal_grasps(prism, GRIPPER, mu=0.5, **kw)  # atan(0.5) = 26.6 deg > 20 deg
    tilted = np.abs(np.asarray(loose.closing)[:, 2]) < 0.99
    assert tilted.sum() > 5  # side-to-side grasps exist with mu = 0.5
    for mu in (0.0, 0.3):  # atan(0.3) = 16.7 deg < 20 deg
        strict = sample_antipodal_grasps(prism, GRIPPER, mu=mu, **kw)
        assert len(strict) > 5
        np.testing.assert_allclose(np.abs(np.asarray(strict.closing)[:, 2]), 1.0, atol=1e-9)  # top <-> bottom
        np.testing.assert_allclose(np.asarray(strict.widths), 0.03, atol=1e-9)
        c = np.asarray(strict.contacts)
        n1, n2 = face_normals_at(prism, c[:, 0]), face_normals_at(prism, c[:, 1])
        np.testing.assert_allclose(np.sum(n1 * n2, axis=1), -1.0, atol=1e-9)


@pytest.mark.parametrize("name", ["box", "cup"])
def test_self_collision_filter_matches_slow_reference(name):
    mesh = {"box": trimesh.creation.box(extents=(0.04, 0.10, 0.10)), "cup": make_cup()}[name]
    kw = dict(n_samples=40, rng=11, n_rotations=4)
    everything = sample_antipodal_grasps(mesh, GRIPPER, check_collision=False, **kw)
    kept = sample_antipodal_grasps(mesh, GRIPPER, check_collision=True, **kw)
    openings = np.minimum(np.asarray(everything.widths) + 0.01, GRIPPER.max_width)
    free = ~reference_collides(everything, openings, [(mesh, np.eye(4))])
    assert 0 < free.sum() < len(everything)
    np.testing.assert_array_equal(np.asarray(kept.poses), np.asarray(everything.poses)[free])


def test_cup_wall_grasps_put_a_finger_inside_the_cup():
    cup = make_cup()  # outer radius 3 cm, inner 2.5 cm, 5 mm wall and bottom
    g = sample_antipodal_grasps(cup, GRIPPER, n_samples=300, rng=2)
    w = np.asarray(g.widths)
    c = np.asarray(g.contacts)
    radius = np.linalg.norm(c[..., :2], axis=-1)
    # 5 mm between the 32-gon facets: (0.03 - 0.025) * cos(pi / 32) = 4.976 mm
    side_wall = np.isclose(w, 0.005 * np.cos(np.pi / 32), atol=1e-6) & (np.abs(c[:, :, 2]) < 0.035).all(axis=1)
    side_wall &= np.isclose(np.sort(radius, axis=1), [0.025, 0.03], atol=2e-3).all(axis=1)  # 32-gon
    assert side_wall.sum() > 3
    openings = np.minimum(w + 0.01, GRIPPER.max_width)
    fingers = [GRIPPER.collision_boxes(o)[1:] for o in openings[side_wall]]
    inner = []
    for pose, (f1, f2) in zip(np.asarray(g.poses)[side_wall], fingers):
        r = [np.linalg.norm((pose @ f.transform)[:2, 3]) for f in (f1, f2)]
        inner.append(min(r))
    assert np.all(np.array(inner) < 0.025)  # one finger in the cavity of every wall grasp


def test_determinism_per_seed():
    mesh = make_cup()
    a = sample_antipodal_grasps(mesh, GRIPPER, n_samples=60, rng=np.random.default_rng(42))
    b = sample_antipodal_grasps(mesh, GRIPPER, n_samples=60, rng=42)
    c = sample_antipodal_grasps(mesh, GRIPPER, n_samples=60, rng=43)
    np.testing.assert_array_equal(np.asarray(a.poses), np.asarray(b.poses))
    np.testing.assert_array_equal(np.asarray(a.contacts), np.asarray(b.contacts))
    assert len(a) != len(c) or not np.array_equal(np.asarray(a.poses), np.asarray(c.poses))


@pytest.mark.parametrize("max_up_deg", [0.0, 20.0])
@pytest.mark.parametrize("up", [(0.0, 0.0, 1.0), (0.3, -0.5, 0.8)])
def test_approaches_never_come_up_through_the_table(up, max_up_deg):
    """With ``up``: every approach satisfies ``z . up <= sin(max_up)``; each pair's ``n_rotations``
    approaches are evenly spaced about its contact axis over the allowed arc, which a naive
    reference computes by a fine sweep of the circle."""
    mesh, n_rot = make_cup(), 6
    max_up = np.radians(max_up_deg)
    g = sample_antipodal_grasps(mesh, GRIPPER, n_samples=80, rng=3, n_rotations=n_rot, up=up, max_approach_up=max_up,
                                check_collision=False)  # fmt: skip
    up_n = np.asarray(up) / np.linalg.norm(up)
    z = np.asarray(g.approach).reshape(-1, n_rot, 3)
    x = np.asarray(g.closing).reshape(-1, n_rot, 3)[:, 0]
    assert np.all(z @ up_n <= np.sin(max_up) + 1e-9)
    # spacing: consecutive approaches of a pair differ by arc / n_rot about x
    sweep = np.linspace(0.0, 2 * np.pi, 20001)[:-1]
    for xi, zi in zip(x[:25], z[:25], strict=True):
        u = np.cross(xi, np.cross(zi[0], xi))  # in the approach plane
        u /= np.linalg.norm(u)
        v = np.cross(xi, u)
        circle = np.cos(sweep)[:, None] * u + np.sin(sweep)[:, None] * v
        arc = 2 * np.pi * np.mean(circle @ up_n <= np.sin(max_up))  # allowed fraction of the circle
        steps = np.arctan2(np.einsum("ij,ij->i", np.cross(zi[:-1], zi[1:]), np.broadcast_to(xi, (n_rot - 1, 3))),
                           np.einsum("ij,ij->i", zi[:-1], zi[1:]))  # fmt: skip
        np.testing.assert_allclose(np.abs(steps), arc / n_rot, atol=2e-3)


def _lowest_by_corners(poses, openings, direction):
    """Slow reference of hand_lowest_point: every corner of every collision box."""
    n = np.asarray(direction, dtype=np.float64)
    out = []
    for T, w in zip(poses, openings, strict=True):
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        corners = np.concatenate(
            [np.asarray(b.center) + signs * np.asarray(b.extents) / 2 for b in GRIPPER.collision_boxes(float(w))]
        )
        out.append(float(np.min((corners @ T[:3, :3].T + T[:3, 3]) @ n)))
    return np.array(out)


def test_hand_lowest_point_against_the_box_corners():
    rng = np.random.default_rng(0)
    g = random_tabletop_grasps(40, rng, tabletop_context(), frame="base")
    openings = rng.uniform(0.0, GRIPPER.max_width, 40)
    for direction in ((0.0, 0.0, 1.0), np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])):
        got = hand_lowest_point(np.asarray(g.poses), openings, GRIPPER, direction)
        np.testing.assert_allclose(got, _lowest_by_corners(np.asarray(g.poses), openings, direction), atol=1e-12)
    # hand-worked: the identity pose, direction -z (the approach reversed): the fingertips, at
    # z = fingertip_depth in the gripper frame, are the hand's lowest point along -z
    low = hand_lowest_point(np.eye(4)[None], np.array([GRIPPER.max_width]), GRIPPER, (0.0, 0.0, -1.0))
    assert low[0] == pytest.approx(-GRIPPER.fingertip_depth, abs=1e-12)


def test_spread_by_rank_by_hand():
    mask = np.array([[1, 1, 1, 1, 1, 1, 1, 1], [0, 1, 0, 1, 0, 0, 1, 0], [0, 0, 0, 0, 0, 0, 0, 0]], dtype=bool)
    got = _spread_by_rank(mask, 4)
    # 8 clear: ranks floor((j + 1/2) * 8 / 4) = 1, 3, 5, 7; 3 clear (<= 4): all; none: none
    assert got[0].tolist() == [False, True, False, True, False, True, False, True]
    assert got[1].tolist() == mask[1].tolist()
    assert not got[2].any()
    assert not (got & ~mask).any()


@pytest.mark.parametrize("height", [-0.03, -0.01])
def test_table_height_samples_only_approaches_that_clear_the_table(height):
    """With ``table_height``: every grasp's open hand stays above the table plane (by the slow
    corner reference), at most ``n_rotations`` per contact pair; without it (same seed) some
    approaches of the allowed arc dip below, which the scene's table check would reject."""
    mesh, n_rot, up = make_cup(), 6, np.array([0.0, 0.0, 1.0])
    kw = dict(n_samples=80, rng=3, n_rotations=n_rot, up=up, check_collision=False, return_stats=True)
    g, stats = sample_antipodal_grasps(mesh, GRIPPER, table_height=height, **kw)
    plain, plain_stats = sample_antipodal_grasps(mesh, GRIPPER, **kw)
    openings = np.minimum(np.asarray(g.widths) + 0.01, GRIPPER.max_width)
    assert len(g) > 0
    assert (_lowest_by_corners(np.asarray(g.poses), openings, up) > height).all()
    p_open = np.minimum(np.asarray(plain.widths) + 0.01, GRIPPER.max_width)
    assert (_lowest_by_corners(np.asarray(plain.poses), p_open, up) <= height).any()
    assert stats.n_pairs == plain_stats.n_pairs and stats.n_candidates == len(g)
    _, counts = np.unique(np.asarray(g.contacts).reshape(len(g), -1), axis=0, return_counts=True)
    assert counts.max() <= n_rot


def test_without_up_the_sampler_is_unchanged():
    """``up=None`` (the default) is the version-1 labeller: the whole circle about the contact axis."""
    a = sample_antipodal_grasps(make_cup(), GRIPPER, n_samples=60, rng=5)
    assert (np.asarray(a.approach)[:, 2] > 0.1).any()  # some approaches come from below


class TestSamplingBadInput:
    box = trimesh.creation.box(extents=(0.04, 0.1, 0.1))

    @pytest.mark.parametrize(
        ("kwargs", "error"),
        [
            (dict(mu=-0.1), LabelError),
            (dict(mu=float("nan")), NonFiniteError),
            (dict(n_samples=0), LabelError),
            (dict(n_samples=2.5), LabelError),
            (dict(n_rotations=0), LabelError),
            (dict(rng="seed"), LabelError),
            (dict(min_width=0.2), WidthError),
            (dict(opening_margin=-0.01), LabelError),
            (dict(up=(0.0, 0.0, 0.0)), LabelError),
            (dict(up=(0.0, 1.0)), ShapeError),
            (dict(up=(0.0, 0.0, 1.0), max_approach_up=2.0), LabelError),
            (dict(up=(0.0, 0.0, 1.0), max_approach_up=-0.1), LabelError),
            (dict(table_height=0.0), LabelError),  # needs up
            (dict(up=(0.0, 0.0, 1.0), table_height=float("nan")), NonFiniteError),
        ],
    )
    def test_bad_parameters_raise(self, kwargs, error):
        args = dict(n_samples=10, rng=0) | kwargs
        with pytest.raises(error):
            sample_antipodal_grasps(self.box, GRIPPER, **args)

    def test_bad_mesh_and_gripper(self):
        with pytest.raises(LabelError, match="mesh"):
            sample_antipodal_grasps(np.zeros((3, 3)), GRIPPER, n_samples=10, rng=0)
        with pytest.raises(LabelError, match="no faces"):
            sample_antipodal_grasps(trimesh.Trimesh(), GRIPPER, n_samples=10, rng=0)
        with pytest.raises(LabelError, match="gripper"):
            sample_antipodal_grasps(self.box, "panda", n_samples=10, rng=0)


# ------------------------------------------------------------------------------------ collisions
class TestCollisionFreeMask:
    def test_table_hover_and_push(self):
        obstacles = [table()]
        # fingertips 8.8 mm below the contact baseline: 1 mm clearance vs 1 mm penetration
        hover = top_down_grasp((0.0, 0.0, TIP_BELOW_CONTACT + 0.001))
        pushed = top_down_grasp((0.0, 0.0, TIP_BELOW_CONTACT - 0.001))
        high = top_down_grasp((0.1, -0.2, 0.2))
        g = GraspSet.concatenate([hover, pushed, high])
        np.testing.assert_array_equal(collision_free_mask(g, obstacles, GRIPPER), [True, False, True])
        np.testing.assert_array_equal(collision_free_mask(g.numpy().torch(), obstacles, GRIPPER), [True, False, True])
        g32 = GraspSet(poses=np.asarray(g.poses, np.float32), widths=np.asarray(g.widths, np.float32), frame="base")
        np.testing.assert_array_equal(collision_free_mask(g32, obstacles, GRIPPER), [True, False, True])

    def test_finger_inside_another_object(self):
        obj = trimesh.creation.box(extents=(0.03, 0.03, 0.06))  # 3 cm wide, 6 cm tall, on the table
        obstacles = [table(), (obj, translation(0.2, 0.0, 0.03))]
        around = top_down_grasp((0.2, 0.0, 0.03))  # palm 4.5 cm above the baseline: 7.5 cm > 6 cm top
        # fingers' inner faces at x = +-opening / 2 about the box's x = 0.2: 2.5 cm clear, 1 cm inside
        np.testing.assert_array_equal(collision_free_mask(around, obstacles, GRIPPER, opening=0.05), [True])
        np.testing.assert_array_equal(collision_free_mask(around, obstacles, GRIPPER), [True])  # fully open
        np.testing.assert_array_equal(collision_free_mask(around, obstacles, GRIPPER, opening=0.02), [False])
        # shifted so finger_2 (at +x) lies in the box
        shifted = top_down_grasp((0.2 - 0.03, 0.0, 0.03))
        np.testing.assert_array_equal(collision_free_mask(shifted, obstacles, GRIPPER, opening=0.05), [False])

    def test_gripper_wholly_inside_non_convex_object(self):
        # an L-shaped solid (non-convex: fcl sees only its triangles) that swallows the whole hand
        a = trimesh.creation.box(extents=(0.4, 0.2, 0.3))
        b = trimesh.creation.box(extents=(0.1, 0.1, 0.1), transform=translation(0.25, 0.0, -0.1))
        block = trimesh.boolean.union([a, b], engine="manifold")
        assert block.is_watertight and not block.is_convex
        g = top_down_grasp((0.0, 0.0, -0.02))  # hand spans x +-0.102, y +-0.032, z in [-0.029, 0.083]
        corners = np.concatenate(
            [
                trimesh.creation.box(extents=box.extents, transform=np.asarray(g.poses[0]) @ box.transform).vertices
                for box in GRIPPER.collision_boxes()
            ]
        )
        assert block.contains(corners).all()  # wholly inside: no triangle is crossed
        assert not reference_surface_only(g, GRIPPER.max_width, block)  # what a surface test alone says
        np.testing.assert_array_equal(collision_free_mask(g, [(block, np.eye(4))], GRIPPER), [False])
        # the same hand lifted clear of the block is free
        lifted = top_down_grasp((0.0, 0.0, 0.16))
        np.testing.assert_array_equal(collision_free_mask(lifted, [(block, np.eye(4))], GRIPPER), [True])

    def test_random_grasps_match_slow_reference(self):
        ctx = tabletop_context()
        g = random_tabletop_grasps(60, np.random.default_rng(0), ctx)
        obstacles = [
            table(),
            (trimesh.creation.box(extents=(0.05, 0.08, 0.1)), translation(0.05, 0.0, 0.05)),
            (make_cup(), translation(-0.06, 0.03, 0.04)),
        ]
        opening = np.asarray(g.widths)
        mask = collision_free_mask(g, obstacles, GRIPPER, opening=opening)
        np.testing.assert_array_equal(mask, ~reference_collides(g, opening, obstacles))
        assert 0 < mask.sum() < len(g)

    def test_no_obstacles_and_empty(self):
        g = top_down_grasp((0, 0, 0))
        np.testing.assert_array_equal(collision_free_mask(g, [], GRIPPER), [True])
        assert collision_free_mask(g.subset(np.zeros(1, bool)), [table()], GRIPPER).shape == (0,)

    def test_bad_input(self):
        g = top_down_grasp((0, 0, 0.1))
        mesh, T = table()
        with pytest.raises(WidthError):
            collision_free_mask(g, [table()], GRIPPER, opening=0.09)
        with pytest.raises(ShapeError):
            collision_free_mask(g, [table()], GRIPPER, opening=np.array([0.01, 0.02]))
        with pytest.raises(ShapeError):
            collision_free_mask(g, [(mesh, T[:3])], GRIPPER)
        with pytest.raises(NotARotationError):
            collision_free_mask(g, [(mesh, np.diag([2.0, 1.0, 1.0, 1.0]))], GRIPPER)
        with pytest.raises(LabelError, match="pair"):
            collision_free_mask(g, (mesh, T), GRIPPER)
        with pytest.raises(LabelError, match="mesh"):
            collision_free_mask(g, [("table", T)], GRIPPER)


def reference_surface_only(grasps, opening, mesh) -> bool:
    """trimesh's CollisionManager alone (no containment test): misses a box wholly inside."""
    manager = trimesh.collision.CollisionManager()
    manager.add_object("m", mesh)
    return any(
        manager.in_collision_single(trimesh.creation.box(extents=b.extents), np.asarray(grasps.poses[0]) @ b.transform)
        for b in GRIPPER.collision_boxes(opening)
    )


def test_obb_aabb_separating_axis_matches_fcl():
    import fcl

    rng = np.random.default_rng(0)
    m = 400
    centres = rng.uniform(-0.15, 0.15, size=(m, 3))
    R = se3.random_rotmat(m, rng)
    half = rng.uniform(0.005, 0.06, size=(m, 3))
    lo, hi = np.array([-0.05, -0.03, -0.02]), np.array([0.05, 0.03, 0.08])
    got = obb_overlaps_aabb(centres, R, half, lo, hi)
    box = fcl.CollisionObject(fcl.Box(*(hi - lo)), fcl.Transform((hi + lo) / 2))
    want = np.array(
        [
            fcl.collide(fcl.CollisionObject(fcl.Box(*(2 * h)), fcl.Transform(r, c)), box) > 0
            for c, r, h in zip(centres, R, half)
        ]
    )
    np.testing.assert_array_equal(got, want)
    assert 0 < want.sum() < m


# ------------------------------------------------------------------------------------ placement
def test_place_and_camera_frames_compose():
    box = trimesh.creation.box(extents=(0.04, 0.10, 0.10))
    g_obj = sample_antipodal_grasps(box, GRIPPER, n_samples=30, rng=0)
    T_base_from_obj = se3.pose_from_rotmat_translation(
        se3.random_rotmat(1, np.random.default_rng(1))[0], np.array([0.1, 0.2, 0.05])
    )
    T_base_from_cam = se3.look_at((0.4, -0.3, 0.5), (0.0, 0.0, 0.0))
    T_cam_from_base = np.asarray(se3.pose_inverse(T_base_from_cam))
    g_base = place_grasps(g_obj, T_base_from_obj)
    g_cam = grasps_in_camera(g_base, T_cam_from_base)
    assert g_base.frame == "base" and g_cam.frame == "camera"
    assert place_grasps(g_obj, T_base_from_obj, frame="world").frame == "world"
    want = T_cam_from_base @ T_base_from_obj @ np.asarray(g_obj.poses)  # G_cam = T_cam<-base T_base<-obj G_obj
    np.testing.assert_allclose(np.asarray(g_cam.poses), want, atol=1e-12)
    np.testing.assert_allclose(g_cam.contact_points(), g_cam.contacts, atol=1e-12)
    np.testing.assert_array_equal(np.asarray(g_cam.widths), np.asarray(g_obj.widths))
    with pytest.raises(FrameError):
        place_grasps(g_base, T_base_from_obj)
    with pytest.raises(FrameError):
        grasps_in_camera(g_obj, T_cam_from_base)
    with pytest.raises(ShapeError):
        place_grasps(g_obj, np.eye(3))


# ------------------------------------------------------------------------------------ keypoints
def render_depth(meshes_world, T_base_from_cam, intr: CameraIntrinsics):
    """Ground-truth depth (camera z) and instance ids (1-based mesh index, 0 = no hit) by ray casting."""
    v, u = np.mgrid[0 : intr.height, 0 : intr.width]
    pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=1)
    dirs = (pix @ intr.K_inv.T) @ T_base_from_cam[:3, :3].T
    origins = np.broadcast_to(T_base_from_cam[:3, 3], dirs.shape)
    scene = trimesh.util.concatenate(meshes_world)
    ends = np.cumsum([len(m.faces) for m in meshes_world])
    loc, ray, tri = scene.ray.intersects_location(
        origins, dirs / np.linalg.norm(dirs, axis=1, keepdims=True), multiple_hits=False
    )
    depth = np.zeros(u.size)
    inst = np.zeros(u.size, dtype=np.int64)
    depth[ray] = se3.transform_points(np.asarray(se3.pose_inverse(T_base_from_cam)), loc)[:, 2]
    inst[ray] = np.searchsorted(ends, tri, side="right") + 1
    return depth.reshape(intr.height, intr.width), inst.reshape(intr.height, intr.width)


class TestVisibleKeypoints:
    box = trimesh.creation.box(extents=(0.04, 0.06, 0.06))  # x faces 4 cm apart, y/z faces 6 cm
    T_base_from_obj = translation(0.0, 0.0, 0.03)  # standing on the table
    T_base_from_cam = se3.look_at((0.3, 0.0, 0.22), (0.0, 0.0, 0.03))  # on the +x side: sees +x and top
    intr = CameraIntrinsics.from_fov(128, 96, 45.0)
    OBJECT_ID = 2  # instance ids: 1 table, 2 box

    @pytest.fixture(scope="class")
    @classmethod
    def scene(cls):
        """Rendered depth/instances of a box on a table, and its table-free grasps (object, camera)."""
        table_mesh, T_table = table()
        depth, inst = render_depth(
            [table_mesh.copy().apply_transform(T_table), cls.box.copy().apply_transform(cls.T_base_from_obj)],
            cls.T_base_from_cam,
            cls.intr,
        )
        g_obj = sample_antipodal_grasps(cls.box, GRIPPER, n_samples=150, rng=0, n_rotations=4)
        g_base = place_grasps(g_obj, cls.T_base_from_obj)
        opening = np.minimum(np.asarray(g_base.widths) + 0.01, GRIPPER.max_width)
        free = collision_free_mask(g_base, [table()], GRIPPER, opening=opening)
        g_obj, g_base = g_obj.subset(free), g_base.subset(free)
        g_cam = grasps_in_camera(g_base, np.asarray(se3.pose_inverse(cls.T_base_from_cam)))
        return depth, inst, g_obj, g_cam

    def labels(self, scene, **kw) -> KeypointLabels:
        depth, inst, _, g_cam = scene
        kw.setdefault("max_distance", 0.006)
        return visible_keypoints(
            g_cam, depth, self.intr, instance=inst, object_ids=np.full(len(g_cam), self.OBJECT_ID), **kw
        )

    def test_x_grasps_put_p1_on_the_visible_face(self, scene):
        _, _, g_obj, g_cam = scene
        lab = self.labels(scene)
        assert len(lab) == len(g_cam) > 20
        np.testing.assert_array_equal(lab.grasp_index, np.arange(len(g_cam)))
        c_obj = np.asarray(g_obj.contacts)
        x_grasp = np.isclose(np.abs(np.asarray(g_obj.closing)[:, 0]), 1.0)
        assert x_grasp.sum() > 10
        # P1 originally on the hidden -x face <=> swapped; afterwards P1 is on the visible +x face
        np.testing.assert_array_equal(lab.swapped[x_grasp], np.isclose(c_obj[x_grasp, 0, 0], -0.02))
        T_obj_from_cam = np.asarray(se3.pose_inverse(self.T_base_from_obj)) @ self.T_base_from_cam
        p1_obj = se3.transform_points(T_obj_from_cam, np.asarray(lab.grasps.contacts)[:, 0])
        np.testing.assert_allclose(p1_obj[x_grasp, 0], 0.02, atol=1e-9)
        assert lab.valid[x_grasp].all()  # the +x face is in full view

    def test_matches_slow_reference(self, scene):
        depth, inst, _, g_cam = scene
        lab = self.labels(scene)
        ref = reference_keypoints(g_cam, depth, inst, self.OBJECT_ID, self.intr, 0.006)
        np.testing.assert_array_equal(lab.swapped, ref["swapped"])
        np.testing.assert_array_equal(lab.pixels, ref["pixels"])
        np.testing.assert_allclose(lab.distance, ref["distance"], atol=1e-12)
        np.testing.assert_array_equal(lab.valid, ref["valid"])

    def test_keypoints_reproject_onto_the_box(self, scene):
        depth, inst, _, _ = scene
        lab = self.labels(scene)
        v = lab.valid
        assert v.sum() > 20 and lab.n_valid + lab.n_invalid == len(lab)
        uv = lab.pixels[v].astype(int)
        np.testing.assert_array_equal(lab.pixels[v], uv)  # pixel centres
        assert np.all(inst[uv[:, 1], uv[:, 0]] == self.OBJECT_ID)
        np.testing.assert_allclose(self.intr.project(lab.points[v]), lab.pixels[v], atol=1e-6)
        np.testing.assert_allclose(depth[uv[:, 1], uv[:, 0]], lab.points[v, 2], atol=1e-12)
        assert np.all(lab.distance[v] <= 0.006)
        only = lab.valid_only()
        assert len(only) == lab.n_valid and only.valid.all() and len(only.grasps) == len(lab.grasps)

    def test_reoriented_grasps_equal_the_input_modulo_swap(self, scene):
        _, _, _, g_cam = scene
        lab = self.labels(scene)
        dt, dr, dw = grasp_pose_errors(lab.grasps, g_cam, symmetric=True)
        assert max(float(np.max(dt)), float(np.max(dr)), float(np.max(dw))) < 1e-9
        s = lab.swapped
        assert s.any() and (~s).any()
        np.testing.assert_array_equal(np.asarray(lab.grasps.contacts)[s], np.asarray(g_cam.contacts)[s][:, ::-1])
        np.testing.assert_array_equal(np.asarray(lab.grasps.poses)[~s], np.asarray(g_cam.poses)[~s])
        np.testing.assert_allclose(lab.grasps.contact_points(), lab.grasps.contacts, atol=1e-12)

    def test_invalid_are_masked_and_counted(self, scene):
        depth, inst, _, g_cam = scene
        lab = self.labels(scene, max_distance=1e-9)
        assert lab.n_too_far == lab.n_invalid == len(lab) and lab.n_valid == 0
        wrong = visible_keypoints(g_cam, depth, self.intr, instance=inst, object_ids=np.full(len(g_cam), 1))
        assert wrong.n_wrong_object > 20 and len(wrong) == len(g_cam)
        np.testing.assert_array_equal(wrong.valid, ~wrong.too_far & ~wrong.wrong_object)
        plain = visible_keypoints(g_cam, depth, self.intr)  # no instance map: distance only
        assert plain.n_wrong_object == 0

    def test_torch_and_float32_input(self, scene):
        depth, _, _, g_cam = scene
        ref = visible_keypoints(g_cam, depth, self.intr)
        lab = visible_keypoints(g_cam.torch(dtype=__import__("torch").float32), depth.astype(np.float32), self.intr)
        # where both contacts face the camera alike, the finger order is the tie-break "nearer to
        # the cloud", which float32 rounding may flip for near ties (2 of 140 on one machine)
        flipped = lab.swapped != ref.swapped
        assert flipped.mean() < 0.03
        closing = np.asarray(g_cam.closing)
        contacts = np.asarray(g_cam.contacts)
        faces = np.sum(closing[:, None, :] * contacts, axis=-1) * np.array([1.0, -1.0]) > 0
        assert (faces[flipped, 0] == faces[flipped, 1]).all()
        assert (lab.pixels != ref.pixels).any(axis=1).mean() < 0.05
        assert type(lab.grasps.poses).__module__.startswith("torch")

    def test_bad_input(self, scene):
        depth, inst, g_obj, g_cam = scene
        n = len(g_cam)
        with pytest.raises(FrameError):
            visible_keypoints(g_obj, depth, self.intr)
        with pytest.raises(ShapeError):
            visible_keypoints(g_cam, depth[:-1], self.intr)
        with pytest.raises(NonFiniteError):
            visible_keypoints(g_cam, np.where(depth > 0, depth, np.nan), self.intr)
        with pytest.raises(LabelError, match="no pixel"):
            visible_keypoints(g_cam, np.zeros_like(depth), self.intr)
        with pytest.raises(LabelError, match="both"):
            visible_keypoints(g_cam, depth, self.intr, instance=inst)
        with pytest.raises(ShapeError):
            visible_keypoints(g_cam, depth, self.intr, instance=inst, object_ids=np.zeros(n + 1, int))
        with pytest.raises(LabelError, match="integer"):
            visible_keypoints(g_cam, depth, self.intr, instance=inst.astype(float), object_ids=np.zeros(n, int))
        with pytest.raises(LabelError):
            visible_keypoints(g_cam, depth, self.intr, max_distance=0.0)


def reference_keypoints(g_cam, depth, inst, object_id, intr, max_distance):
    """Per-grasp loop straight from the documented rule, with brute-force nearest points."""
    v, u = np.nonzero(depth > 0)
    cloud = intr.depth_to_points(depth)[v, u]
    contacts = np.asarray(g_cam.contacts)
    out = {"swapped": [], "pixels": [], "distance": [], "valid": []}
    for c, x in zip(contacts, np.asarray(g_cam.closing)):
        d = [np.linalg.norm(cloud - p, axis=1) for p in c]
        front = [x @ c[0] > 0, x @ c[1] < 0]
        swap = (front[1] and not front[0]) or (front[0] == front[1] and d[1].min() < d[0].min())
        k = int(np.argmin(d[1] if swap else d[0]))
        dist = float(d[1 if swap else 0][k])
        out["swapped"].append(swap)
        out["pixels"].append((u[k], v[k]))
        out["distance"].append(dist)
        out["valid"].append(dist <= max_distance and inst[v[k], u[k]] == object_id)
    return {key: np.array(val, dtype=float if key in ("pixels", "distance") else bool) for key, val in out.items()}


class TestVisibleFingerRule:
    """Hand-worked cases of the visible-finger rule on a flat synthetic depth image."""

    intr = CameraIntrinsics(fx=100.0, fy=100.0, cx=20.0, cy=15.0, width=41, height=31)

    def grasp(self, p1, p2, approach):
        p1, p2, z = (np.asarray(a, dtype=np.float64) for a in (p1, p2, approach))
        x = (p2 - p1) / np.linalg.norm(p2 - p1)
        R = np.stack([x, np.cross(z, x), z], axis=-1)
        t = (p1 + p2) / 2 - GRIPPER.contact_depth * z
        pose = se3.pose_from_rotmat_translation(R, t)[None]
        return GraspSet(poses=pose, widths=[np.linalg.norm(p2 - p1)], frame="camera", contacts=np.stack([p1, p2])[None])

    def test_front_facing_contact_becomes_p1(self):
        # a wall facing the camera at z = 0.5; grasp along the optical axis: P1 behind (0.55), P2 on it
        depth = np.full((31, 41), 0.5)
        g = self.grasp((0.0, 0.0, 0.55), (0.0, 0.0, 0.5), (1.0, 0.0, 0.0))
        lab = visible_keypoints(g, depth, self.intr)
        assert lab.swapped[0] and lab.valid[0]
        np.testing.assert_allclose(np.asarray(lab.grasps.contacts)[0, 0], (0.0, 0.0, 0.5))
        np.testing.assert_array_equal(lab.pixels[0], (20.0, 15.0))  # the principal point
        assert lab.distance[0] == 0.0
        np.testing.assert_allclose(lab.grasps.closing[0], (0.0, 0.0, 1.0))  # now closing away from the camera
        # already in order: nothing to do
        lab2 = visible_keypoints(self.grasp((0.0, 0.0, 0.5), (0.0, 0.0, 0.55), (1.0, 0.0, 0.0)), depth, self.intr)
        assert not lab2.swapped[0]

    def test_front_facing_wins_over_distance(self):
        # P2 faces the camera but the only depth returns are next to P1: P2 is still P1 afterwards
        depth = np.zeros((31, 41))
        depth[15, 20] = 0.55  # exactly at P1 (0, 0, 0.55)
        lab = visible_keypoints(self.grasp((0.0, 0.0, 0.55), (0.0, 0.0, 0.5), (1.0, 0.0, 0.0)), depth, self.intr)
        assert lab.swapped[0] and lab.too_far[0]  # masked, not dropped: P2's nearest return is 5 cm away
        np.testing.assert_allclose(lab.distance[0], 0.05)

    def test_neither_facing_falls_back_to_distance(self):
        # closing along x with the camera between the contact planes x = -0.02 and x = +0.02
        p1, p2 = (-0.02, 0.0, 0.5), (0.02, 0.0, 0.5)
        depth = np.zeros((31, 41))
        depth[15, 24] = 0.5  # the pixel of P2: u = 100 * 0.02 / 0.5 + 20 = 24
        lab = visible_keypoints(self.grasp(p1, p2, (0.0, 0.0, 1.0)), depth, self.intr)
        assert lab.swapped[0] and lab.valid[0] and np.allclose(lab.pixels[0], (24.0, 15.0))
        depth = np.zeros((31, 41))
        depth[15, 16] = 0.5  # the pixel of P1
        lab = visible_keypoints(self.grasp(p1, p2, (0.0, 0.0, 1.0)), depth, self.intr)
        assert not lab.swapped[0] and np.allclose(lab.pixels[0], (16.0, 15.0))

    def test_no_grasps_gives_empty_labels(self):
        g = GraspSet(poses=np.zeros((0, 4, 4)), widths=np.zeros(0), frame="camera")
        lab = visible_keypoints(g, np.full((31, 41), 0.5), self.intr)
        assert len(lab) == 0 and lab.pixels.shape == (0, 2) and lab.grasp_index.dtype == np.int64
