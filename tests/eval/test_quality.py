"""Tests of graspkit.eval.quality: collision, finger contacts, force closure, GraspNet scores and
ranked-set metrics.

Hand-worked geometry (Panda gripper: contact baseline 0.1034 m, pad from 0.0946 to 0.1122 m
along the approach, 2 cm broad):
    * a 4 x 6 x 6 cm box on the table, grasped top-down at mid height with width 4 cm: the jaws
      start 5 cm apart (width + the 1 cm opening margin), each travels 5 mm, contacts
      (-+0.02, 0, 0.04), outward normals -+x, width at contact 4 cm;
    * a trapezoid prism whose side faces lean in by ``alpha``: a vertical pad first touches it
      with its lowest (fingertip) row, the contact line is horizontal and makes the angle
      ``alpha`` with the inward normal, so the grasp is force closure exactly for
      ``mu >= tan(alpha)``;
    * a box yawed by ``theta`` about z: each pad first touches with its outer column, the
      contact line runs corner to corner, so its cone angle is ``acos(2a / |d|)``, not ``theta``.
A slow reference (Moeller-Trumbore per ray against every triangle, loops per grasp and jaw,
dex-net-style force-closure loop) checks the vectorised implementation on a cluttered scene.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.core import se3
from graspkit.core.errors import NonFiniteError, ParameterError, ShapeError, WidthError
from graspkit.core.grasps import GraspSet
from graspkit.core.gripper import ParallelJawGripper
from graspkit.data.labels import ANGLE_TOL, collision_free_mask
from graspkit.eval.quality import (
    CONTACT_TOL,
    GRASPNET_MUS,
    OPENING_MARGIN,
    FingerContacts,
    GraspQuality,
    average_precision,
    finger_contacts,
    force_closure,
    gripper_collision,
    pad_ray_grid,
    precision_at_k,
    precision_table,
    quality_from_mu,
    quality_score,
    rank_by_confidence,
)

GRIPPER = ParallelJawGripper.panda()
PAD_HALF_Z = GRIPPER.fingertip_depth - GRIPPER.contact_depth  # 0.0088 m
RIGID = 1e-5  # contact_tol of rigid pads: the ray geometry of the hand-worked cases below
TOP_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # columns x, y = z x x, z = -z_world


# ------------------------------------------------------------------------------------ fixtures
def translation(x, y, z) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def yaw(theta: float, t=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = translation(*t)
    T[:3, :3] = se3.rotmat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array(theta))
    return T


def table():
    return trimesh.creation.box(extents=(1.0, 1.0, 0.1)), translation(0.0, 0.0, -0.05)  # top face z = 0


def box_on_table(extents=(0.04, 0.06, 0.06), x=0.0, y=0.0):
    return trimesh.creation.box(extents=extents), translation(x, y, extents[2] / 2.0)


def trapezoid_prism(alpha: float, half_base=0.03, height=0.03) -> trimesh.Trimesh:
    """Prism along y (0.2 m long); x-z cross-section: bottom z = 0 of half width ``half_base``,
    top z = ``height``; the two side faces lean in by ``alpha`` (rad) from vertical."""
    top = half_base - height * math.tan(alpha)
    pts = [(sx * w, sy * 0.1, z) for z, w in ((0.0, half_base), (height, top)) for sx in (-1, 1) for sy in (-1, 1)]
    return trimesh.convex.convex_hull(np.array(pts))


def top_down_poses(centres, rotation=TOP_DOWN) -> np.ndarray:
    """Approach -z_world; ``centres (N, 3)`` are the contact-baseline midpoints."""
    c = np.atleast_2d(np.asarray(centres, dtype=np.float64))
    t = c - GRIPPER.contact_depth * rotation[:, 2]
    return se3.pose_from_rotmat_translation(np.broadcast_to(rotation, (len(c), 3, 3)), t)


def grasps_at(centres, widths, rotation=TOP_DOWN) -> GraspSet:
    poses = top_down_poses(centres, rotation)
    return GraspSet(poses=poses, widths=np.broadcast_to(widths, (len(poses),)).copy(), frame="base", gripper=GRIPPER)


# ------------------------------------------------------------------------------------ slow reference
def ray_triangles_naive(origin, direction, triangles):
    """Moeller-Trumbore, one ray against ``(T, 3, 3)`` triangles (the equations, evaluated for all
    triangles at once): ``[(s, triangle index)]`` of every hit with ``s >= -1e-6`` (trimesh's
    forward slack), ``s`` clamped at 0."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    e1, e2 = b - a, c - a
    p = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-15
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s_vec = origin - a
    u = np.einsum("ij,ij->i", s_vec, p) * inv
    q = np.cross(s_vec, e1)
    v = (q @ direction) * inv
    s = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9) & (s >= -1e-6)
    return [(max(float(s[k]), 0.0), int(k)) for k in np.flatnonzero(hit)]


def finger_contacts_naive(grasps, meshes, gripper, opening, pad_rays=(3, 3), tol=CONTACT_TOL):
    """Per grasp, per jaw, per pad ray: nearest hit over every triangle of every mesh."""
    world = []
    for mesh, T in meshes:
        tris = np.asarray(mesh.triangles) @ T[:3, :3].T + T[:3, 3]
        world.append((tris, np.asarray(mesh.face_normals) @ T[:3, :3].T))
    ny, nz = pad_rays
    ys = np.linspace(-gripper.finger_breadth / 2, gripper.finger_breadth / 2, ny) if ny > 1 else [0.0]
    half = gripper.fingertip_depth - gripper.contact_depth
    zs = gripper.contact_depth + (np.linspace(-half, half, nz) if nz > 1 else np.zeros(1))
    result = []
    for pose, w in zip(np.asarray(grasps.poses, dtype=np.float64), opening):
        jaws = []
        for sign in (-1.0, 1.0):
            direction = -sign * pose[:3, 0]
            rays = []
            for y in ys:
                for z in zs:
                    origin = pose[:3, :3] @ np.array([sign * w / 2, y, z]) + pose[:3, 3]
                    best, inside = (np.inf, -1, None, None), False
                    for k, (tris, normals) in enumerate(world):
                        hits = [(s, tri) for s, tri in ray_triangles_naive(origin, direction, tris) if s <= w]
                        fronts = [(s, tri) for s, tri in hits if normals[tri] @ direction < 0]
                        backs = [s for s, tri in hits if normals[tri] @ direction >= 0]
                        first_front = min(fronts, default=(np.inf, -1))
                        # starts inside mesh k: a back face of k before any front face of k
                        inside |= min(backs, default=np.inf) < first_front[0] - 1e-9
                        if first_front[0] < best[0]:
                            s, tri = first_front
                            best = (s, k, origin + s * direction, normals[tri])
                    best = (*best, inside)
                    rays.append(best)
            front = [r for r in rays if r[1] >= 0]
            inside = any(r[4] for r in rays)
            if not front:
                jaws.append({"touched": False, "inside": inside, "obj": -1, "travel": np.inf})
                continue
            first = min(front, key=lambda r: r[0])
            patch = [r for r in front if r[1] == first[1] and r[0] <= first[0] + tol]
            n = np.sum([r[3] for r in patch], axis=0)
            jaws.append(
                {
                    "touched": True,
                    "inside": inside,
                    "obj": first[1],
                    "travel": first[0],
                    "point": np.mean([r[2] for r in patch], axis=0),
                    "normal": n / np.linalg.norm(n),
                    "patch": len(patch),
                }
            )
        result.append(jaws)
    return result


def force_closure_naive(p1, p2, n1, n2, mu) -> bool:
    """dex-net's loop, with oriented (outward) normals: each contact's inward normal against the
    line towards the other contact."""
    if np.array_equal(p1, p2):
        return False
    for inward, contact, other in ((-n1, p1, p2), (-n2, p2, p1)):
        diff = other - contact
        angle = math.atan2(np.linalg.norm(np.cross(inward, diff)), inward @ diff)
        if angle > math.atan(mu) + ANGLE_TOL:
            return False
    return True


def precision_naive(scores, k, fric) -> float:
    """graspnetAPI's loop: successes among the first k (or all, if fewer) over k."""
    head = scores[:k]
    return sum(1 for s in head if 0 < s <= fric) / k


# ------------------------------------------------------------------------------------ hand-worked cases
class TestBoxGrasp:
    scene_objects = staticmethod(lambda: [box_on_table()])

    def test_contacts_at_hand_computed_points(self):
        g = grasps_at([0.0, 0.0, 0.04], 0.04)
        c = finger_contacts(g, self.scene_objects(), GRIPPER)
        assert isinstance(c, FingerContacts) and len(c) == 1
        np.testing.assert_allclose(c.points[0], [[-0.02, 0.0, 0.04], [0.02, 0.0, 0.04]], atol=1e-12)
        np.testing.assert_allclose(c.normals[0], [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]], atol=1e-12)
        np.testing.assert_allclose(c.travel[0], [0.005, 0.005], atol=1e-12)
        np.testing.assert_allclose(c.width, [0.04], atol=1e-12)
        np.testing.assert_allclose(c.opening, [0.04 + OPENING_MARGIN])
        assert c.object_index.tolist() == [[0, 0]]
        assert c.touched.all() and not c.penetrating.any()
        assert c.patch_size.tolist() == [[9, 9]]  # the whole pad lies on the face
        assert c.same_object.all() and c.width_ok.all() and c.valid.all()

    def test_force_closure_for_every_mu_and_top_quality(self):
        g = grasps_at([0.0, 0.0, 0.04], 0.04)
        q = quality_score(g, self.scene_objects(), GRIPPER, obstacles=[table()])
        assert isinstance(q, GraspQuality) and len(q) == 1
        assert q.force_closure.shape == (6, 1) and q.force_closure.all()
        assert force_closure(q.contacts, 0.0).all()  # exactly opposed faces need no friction
        assert q.mu_min.tolist() == [0.2]
        assert q.quality.tolist() == [1.0]  # the top value
        assert not q.collision.any() and not q.rejected.any()
        np.testing.assert_array_equal(q.mus, GRASPNET_MUS)

    def test_partial_pad_contact_centroid(self):
        # baseline 2 mm above the box top (z = 0.06): of the ray rows at z = 0.0532, 0.062, 0.0708
        # only the fingertip row reaches the face, so the patch is its 3 rays, centred at y = 0
        g = grasps_at([0.0, 0.0, 0.062], 0.04)
        c = finger_contacts(g, self.scene_objects(), GRIPPER)
        assert c.patch_size.tolist() == [[3, 3]]
        np.testing.assert_allclose(c.points[0], [[-0.02, 0.0, 0.062 - PAD_HALF_Z], [0.02, 0.0, 0.062 - PAD_HALF_Z]])

    def test_table_collision_rejects(self):
        # fingertips 8.8 mm below the baseline: a baseline at z = 5 mm puts them 3.8 mm into the
        # table, one at 9.5 mm keeps them 0.7 mm above it (the palm, 4.5 cm above the baseline,
        # clears the 4 cm box)
        g = grasps_at([[0.0, 0.0, 0.005], [0.0, 0.0, 0.0095]], 0.04)
        assert gripper_collision(g, [table()], GRIPPER).tolist() == [True, False]
        q = quality_score(g, [box_on_table((0.04, 0.06, 0.04))], GRIPPER, obstacles=[table()])
        assert q.collision.tolist() == [True, False]
        assert q.contacts.valid.all()  # the jaws do close on the box ...
        assert q.rejected.tolist() == [True, False]  # ... but the first grasp is rejected
        assert q.quality.tolist() == [0.0, 1.0] and q.mu_min.tolist() == [np.inf, 0.2]
        assert not q.force_closure[:, 0].any()

    def test_collision_uses_the_grasp_opening(self):
        # box 7 cm wide: width 7 cm opens to 8 cm and clears it; width 5.8 cm opens to 6.8 cm and
        # puts the fingers into it; at the bare width 7 cm the pads touch it (fcl: collision)
        objects = [box_on_table((0.07, 0.06, 0.06))]
        g = grasps_at([[0.0, 0.0, 0.04]] * 2, [0.07, 0.058])
        assert gripper_collision(g, objects, GRIPPER).tolist() == [False, True]
        expected = ~collision_free_mask(g, objects, GRIPPER, opening=np.asarray(g.widths) + OPENING_MARGIN)
        assert gripper_collision(g, objects, GRIPPER).tolist() == expected.tolist()
        assert gripper_collision(g, objects, GRIPPER, opening=0.08).tolist() == [False, False]
        assert gripper_collision(g, objects, GRIPPER, opening_margin=0.0).tolist() == [True, True]
        q = quality_score(g, objects, GRIPPER)
        assert q.rejected.tolist() == [False, True] and q.collision.tolist() == [False, True]

    def test_miss_gets_no_contacts_and_zero_quality(self):
        g = grasps_at([0.3, 0.3, 0.04], 0.07)
        q = quality_score(g, self.scene_objects(), GRIPPER, obstacles=[table()])
        c = q.contacts
        assert not c.touched.any() and c.object_index.tolist() == [[-1, -1]]
        assert np.isinf(c.travel).all() and c.width.tolist() == [0.0] and c.patch_size.tolist() == [[0, 0]]
        assert not c.same_object.any() and not c.width_ok.any() and not c.valid.any()
        np.testing.assert_array_equal(c.points, 0.0)
        assert not q.collision.any() and q.rejected.all()
        assert q.quality.tolist() == [0.0] and q.mu_min.tolist() == [np.inf]
        assert not force_closure(c, 100.0).any()

    def test_different_objects_rejected(self):
        # two boxes 1 cm apart; the jaws close across both
        objects = [box_on_table((0.02, 0.06, 0.06), x=-0.015), box_on_table((0.02, 0.06, 0.06), x=0.015)]
        g = grasps_at([0.0, 0.0, 0.04], 0.05)
        q = quality_score(g, objects, GRIPPER, obstacles=[table()])
        assert q.contacts.object_index.tolist() == [[0, 1]]
        assert q.contacts.width_ok.all() and not q.contacts.same_object.any()
        assert q.rejected.all() and q.quality.tolist() == [0.0]

    def test_obstacle_is_not_an_object(self):
        far = box_on_table(x=0.4)
        g = grasps_at([0.0, 0.0, 0.04], 0.04)
        q = quality_score(g, [far], GRIPPER, obstacles=[box_on_table()])
        assert q.contacts.object_index.tolist() == [[1, 1]] and q.contacts.valid.all()
        assert q.rejected.all() and q.quality.tolist() == [0.0]

    def test_yawed_box_uses_the_contact_line(self):
        # box yawed by theta: each pad first touches with its outer ray column (y = +-b/2), the
        # contact line d = ((2a + b sin)/cos, -b) makes acos(2a / |d|) with the inward normal
        theta, a, b = math.radians(20.0), 0.02, GRIPPER.finger_breadth
        box = trimesh.creation.box(extents=(2 * a, 0.1, 0.06))
        objects = [(box, yaw(theta, (0.0, 0.0, 0.03)))]
        g = grasps_at([0.0, 0.0, 0.04], 0.07)
        c = finger_contacts(g, objects, GRIPPER)
        # finger 0 (from x = -4 cm along +x) first reaches the face n.p = -a, n = (cos, sin, 0), where
        # x = (-a - y sin) / cos is smallest: at world y = +b/2; finger 1 symmetrically at y = -b/2
        x1 = (-a - (b / 2) * math.sin(theta)) / math.cos(theta)
        x2 = (a + (b / 2) * math.sin(theta)) / math.cos(theta)
        np.testing.assert_allclose(c.points[0], [[x1, b / 2, 0.04], [x2, -b / 2, 0.04]], atol=1e-12)
        assert c.patch_size.tolist() == [[3, 3]]
        d = np.hypot(x2 - x1, b)
        angle = math.acos(2 * a / d)
        mu_needed = math.tan(angle)  # 0.897: the closing axis alone would say tan(20 deg) = 0.36
        assert 0.8 < mu_needed < 1.0
        assert force_closure(c, mu_needed * (1 + 1e-4)).all() and not force_closure(c, mu_needed * (1 - 1e-4)).any()
        q = quality_score(g, objects, GRIPPER, obstacles=[table()])
        assert q.mu_min.tolist() == [1.0]
        np.testing.assert_allclose(q.quality, [(1.4 - 1.0) / 1.2])


class TestSlantedFace:
    @pytest.mark.parametrize("alpha_deg", [5.0, math.degrees(math.atan(0.6)), 30.0, 40.0])
    def test_force_closure_exactly_above_tan_alpha(self, alpha_deg):
        alpha = math.radians(alpha_deg)
        prism = trapezoid_prism(alpha)
        zc = 0.015
        g = grasps_at([0.0, 0.0, zc], 0.07)
        c = finger_contacts(g, [(prism, np.eye(4))], GRIPPER, contact_tol=RIGID)
        z_touch = zc - PAD_HALF_Z  # the fingertip row touches first
        half = 0.03 - z_touch * math.tan(alpha)
        np.testing.assert_allclose(c.points[0], [[-half, 0.0, z_touch], [half, 0.0, z_touch]], atol=1e-12)
        n = [[-math.cos(alpha), 0.0, math.sin(alpha)], [math.cos(alpha), 0.0, math.sin(alpha)]]
        np.testing.assert_allclose(c.normals[0], n, atol=1e-12)
        assert c.patch_size.tolist() == [[3, 3]]
        threshold = math.tan(alpha)
        assert force_closure(c, threshold).all()  # exactly at the threshold (ANGLE_TOL slack)
        assert force_closure(c, threshold * (1 + 1e-4)).all()
        assert not force_closure(c, threshold * (1 - 1e-4)).any()
        swept = force_closure(c, GRASPNET_MUS)
        assert swept[:, 0].tolist() == [m >= threshold - 1e-12 for m in GRASPNET_MUS]
        q = quality_score(g, [(prism, np.eye(4))], GRIPPER, obstacles=[table()], contact_tol=RIGID)
        expected_mu = min(m for m in GRASPNET_MUS if m >= threshold - 1e-12)
        assert q.mu_min.tolist() == [expected_mu]
        np.testing.assert_allclose(q.quality, (1.4 - expected_mu) / 1.2)

    @settings(max_examples=25, deadline=None)
    @given(
        alpha_deg=st.floats(1.0, 40.0),
        zc=st.floats(0.0095, 0.02),
        y=st.floats(-0.08, 0.08),
        rel=st.sampled_from([1 - 1e-3, 1 + 1e-3]),
    )
    def test_property_threshold(self, alpha_deg, zc, y, rel):
        alpha = math.radians(alpha_deg)
        g = grasps_at([0.0, y, zc], 0.07)
        c = finger_contacts(g, [(trapezoid_prism(alpha), np.eye(4))], GRIPPER, contact_tol=RIGID)
        assert c.valid.all()
        np.testing.assert_allclose(c.points[0, :, 2], zc - PAD_HALF_Z, atol=1e-12)
        np.testing.assert_allclose(c.points[0, :, 1], y, atol=1e-12)
        assert bool(force_closure(c, math.tan(alpha) * rel)[0]) == (rel > 1)


# ------------------------------------------------------------------------------------ vectorised vs reference
def cluttered_scene():
    """Three objects on the table and 48 grasps around them: top-down-ish (tilted up to 0.3 rad),
    closing about across the object, centres within 1.2 cm of each object's middle, widths 4.5..8 cm, plus 6 misses."""
    rng = np.random.default_rng(7)
    box = trimesh.creation.box(extents=(0.04, 0.07, 0.05))
    prism = trapezoid_prism(math.radians(15.0), half_base=0.025, height=0.04)
    cyl = trimesh.creation.cylinder(radius=0.025, height=0.08, sections=12)
    objects = [
        (box, yaw(0.3, (0.0, 0.0, 0.025))),
        (prism, yaw(-0.7, (0.25, 0.03, 0.0))),
        (cyl, yaw(0.0, (-0.2, 0.15, 0.04))),
    ]
    middles = np.array([[0.0, 0.0, 0.025], [0.25, 0.03, 0.02], [-0.2, 0.15, 0.04]])
    centres = np.repeat(middles, 14, axis=0) + rng.uniform(-0.012, 0.012, size=(42, 3))
    centres = np.concatenate([centres, rng.uniform([-0.3, -0.3, 0.02], [0.3, -0.2, 0.06], size=(6, 3))])
    n = len(centres)
    tilt = se3.rotmat_from_axis_angle(se3.normalize(rng.normal(size=(n, 3))), rng.uniform(0.0, 0.3, size=n))
    # closing roughly across each object's narrow x side: its yaw +- 0.5 rad, either way round
    yaws = np.concatenate([np.repeat([0.3, -0.7, 0.0], 14), np.zeros(6)])
    yaws += rng.uniform(-0.5, 0.5, size=n) + np.pi * rng.integers(0, 2, size=n)
    spin = se3.rotmat_from_axis_angle(np.array([0.0, 0.0, 1.0]), yaws)
    R = tilt @ spin @ TOP_DOWN
    poses = se3.pose_from_rotmat_translation(R, centres - GRIPPER.contact_depth * R[:, :, 2])
    widths = rng.uniform(0.045, GRIPPER.max_width, size=n)
    return GraspSet(poses=poses, widths=widths, frame="base", gripper=GRIPPER), objects


class TestAgainstReference:
    def test_contacts_and_scores_match_naive(self):
        grasps, objects = cluttered_scene()
        scene = [*objects, table()]
        q = quality_score(grasps, objects, GRIPPER, obstacles=[table()])
        c = q.contacts
        openings = np.minimum(np.asarray(grasps.widths) + OPENING_MARGIN, GRIPPER.max_width)
        np.testing.assert_array_equal(c.opening, openings)
        ref = finger_contacts_naive(grasps, scene, GRIPPER, openings)
        n_valid = 0
        for i, jaws in enumerate(ref):
            for f, jaw in enumerate(jaws):
                assert c.touched[i, f] == jaw["touched"], (i, f)
                assert c.penetrating[i, f] == jaw["inside"], (i, f)
                assert c.object_index[i, f] == jaw["obj"], (i, f)
                if jaw["touched"]:
                    np.testing.assert_allclose(c.travel[i, f], jaw["travel"], atol=1e-12)
                    np.testing.assert_allclose(c.points[i, f], jaw["point"], atol=1e-12)
                    np.testing.assert_allclose(c.normals[i, f], jaw["normal"], atol=1e-12)
                    assert c.patch_size[i, f] == jaw["patch"]
            both = jaws[0]["touched"] and jaws[1]["touched"]
            width = openings[i] - jaws[0]["travel"] - jaws[1]["travel"] if both else 0.0
            np.testing.assert_allclose(c.width[i], width, atol=1e-12)
            valid = (
                both
                and jaws[0]["obj"] == jaws[1]["obj"] < len(objects)
                and 0 <= width <= GRIPPER.max_width
                and not (jaws[0]["inside"] or jaws[1]["inside"])
            )
            rejected = q.collision[i] or not valid
            assert q.rejected[i] == rejected, i
            j0, j1 = jaws
            fc = [
                not rejected and force_closure_naive(j0["point"], j1["point"], j0["normal"], j1["normal"], m)
                for m in GRASPNET_MUS
            ]
            assert q.force_closure[:, i].tolist() == fc, i
            mu_min = min((m for m, ok in zip(GRASPNET_MUS, fc) if ok), default=np.inf)
            assert q.mu_min[i] == mu_min
            n_valid += valid
        # the scene exercises every branch
        assert 0 < q.collision.sum() < len(grasps) and n_valid > 5
        assert (q.quality > 0).sum() >= 3 and len(set(q.mu_min[np.isfinite(q.mu_min)].tolist())) >= 2
        assert c.penetrating.any() and (~c.touched).any()

    def test_scene_ap_matches_graspnet_loop(self):
        grasps, objects = cluttered_scene()
        q = quality_score(grasps, objects, GRIPPER, obstacles=[table()])
        confidence = np.random.default_rng(3).uniform(size=len(q))
        ranked = rank_by_confidence(q.mu_min, confidence)
        order = sorted(range(len(q)), key=lambda i: -confidence[i])
        naive = [[precision_naive([q.mu_min[i] for i in order], k, m) for m in GRASPNET_MUS] for k in range(1, 51)]
        np.testing.assert_allclose(average_precision(ranked), np.mean(naive), atol=1e-15)
        assert 0.0 < float(average_precision(ranked)) < 1.0

    def test_swap_fingers_symmetry(self):
        grasps, objects = cluttered_scene()
        a = quality_score(grasps, objects, GRIPPER, obstacles=[table()])
        b = quality_score(grasps.swap_fingers(), objects, GRIPPER, obstacles=[table()])
        np.testing.assert_array_equal(a.mu_min, b.mu_min)
        np.testing.assert_array_equal(a.collision, b.collision)
        ca, cb = a.contacts, b.contacts
        np.testing.assert_array_equal(ca.touched, cb.touched[:, ::-1])
        np.testing.assert_array_equal(ca.object_index, cb.object_index[:, ::-1])
        t = ca.touched
        np.testing.assert_allclose(ca.points[t], cb.points[:, ::-1][t], atol=1e-12)
        np.testing.assert_allclose(ca.normals[t], cb.normals[:, ::-1][t], atol=1e-12)

    def test_monotone_in_mu_and_quality_range(self):
        grasps, objects = cluttered_scene()
        q = quality_score(grasps, objects, GRIPPER, obstacles=[table()])
        fc = force_closure(q.contacts, np.linspace(0.0, 2.0, 41))
        assert (fc[1:] >= fc[:-1]).all()  # once force closure, stays so as mu grows
        assert ((q.quality >= 0) & (q.quality <= 1)).all()
        assert ((q.quality > 0) == np.isfinite(q.mu_min)).all()


# ------------------------------------------------------------------------------------ pads, dtypes, options
class TestPadsAndBackends:
    def test_pad_grid(self):
        grid = pad_ray_grid(GRIPPER, (3, 3))
        assert grid.shape == (9, 2)
        np.testing.assert_allclose(np.unique(grid[:, 0]), [-0.01, 0.0, 0.01])
        np.testing.assert_allclose(np.unique(grid[:, 1]), [0.0946, 0.1034, 0.1122], atol=1e-15)
        np.testing.assert_allclose(pad_ray_grid(GRIPPER, (1, 1)), [[0.0, GRIPPER.contact_depth]])
        assert pad_ray_grid(GRIPPER, (2, 5)).shape == (10, 2)

    def test_single_ray_pads_give_nominal_contacts(self):
        g = grasps_at([0.0, 0.0, 0.04], 0.04)
        c = finger_contacts(g, [box_on_table()], GRIPPER, pad_rays=(1, 1))
        np.testing.assert_allclose(c.points[0], [[-0.02, 0.0, 0.04], [0.02, 0.0, 0.04]], atol=1e-12)
        assert c.patch_size.tolist() == [[1, 1]]

    def test_float32_and_torch_grasps(self):
        g64 = grasps_at([[0.0, 0.0, 0.04], [0.3, 0.0, 0.04]], 0.04)
        objects = [box_on_table()]
        ref = quality_score(g64, objects, GRIPPER, obstacles=[table()])
        for g in (
            GraspSet(poses=g64.poses.astype(np.float32), widths=g64.widths.astype(np.float32), frame="base"),
            g64.torch(dtype=torch.float32),
            g64.torch(dtype=torch.float64),
        ):
            q = quality_score(g, objects, GRIPPER, obstacles=[table()])
            assert q.mu_min.tolist() == ref.mu_min.tolist() and q.quality.dtype == np.float64
            np.testing.assert_allclose(q.contacts.points, ref.contacts.points, atol=1e-6)

    def test_explicit_opening(self):
        g = grasps_at([0.0, 0.0, 0.04], 0.04)
        c = finger_contacts(g, [box_on_table()], GRIPPER, opening_margin=0.0)  # the pads start on the faces
        np.testing.assert_allclose(c.travel, [[0.0, 0.0]], atol=1e-12)
        assert c.valid.all()
        c = finger_contacts(g, [box_on_table()], GRIPPER, opening_margin=0.5)  # clipped to max_width
        np.testing.assert_allclose(c.opening, [GRIPPER.max_width])
        c = finger_contacts(g, [box_on_table()], GRIPPER, opening=[0.08])
        np.testing.assert_allclose(c.travel, [[0.02, 0.02]], atol=1e-12)
        np.testing.assert_allclose(c.width, [0.04], atol=1e-12)

    def test_empty_grasp_set(self):
        g = GraspSet(poses=np.zeros((0, 4, 4)) + np.eye(4), widths=np.zeros(0), frame="base")
        q = quality_score(g, [box_on_table()], GRIPPER, obstacles=[table()])
        assert q.mu_min.shape == (0,) and q.force_closure.shape == (6, 0) and q.contacts.points.shape == (0, 2, 3)


# ------------------------------------------------------------------------------------ metrics
class TestMetrics:
    scores = np.array([0.2, np.inf, 0.6, 1.2, 0.4])  # ranked by confidence

    def test_precision_hand_example(self):
        # threshold 0.6: successes 1 0 1 0 1 -> 1, 1/2, 2/3, 2/4, 3/5, then 3/6 (fewer grasps than k)
        p = precision_at_k(self.scores, np.arange(1, 7), 0.6)
        np.testing.assert_allclose(p, [1.0, 0.5, 2 / 3, 0.5, 0.6, 0.5])
        assert float(precision_at_k(self.scores, 4, 1.2)) == 0.75  # inf fails at any threshold
        assert float(precision_at_k(self.scores, 2, 0.2)) == 0.5
        assert float(precision_at_k(self.scores, 1, 0.1)) == 0.0

    def test_graspnet_failure_codes(self):
        # GraspNet writes -1 (not force closure) and 0 (collision): both are failures, as inf is
        s = np.array([-1.0, 0.0, np.inf, 0.2])
        np.testing.assert_allclose(precision_at_k(s, [1, 2, 3, 4], 1.2), [0.0, 0.0, 0.0, 0.25])

    def test_average_precision_hand_example(self):
        s = np.array([0.2, 1.2])
        # k=1: 1 at every mu; k=2: (1 + [1.2 <= mu]) / 2 -> 1 at mu = 1.2, 1/2 otherwise; k=3: 2/3 and 1/3
        table = precision_table(s, top_k=3)
        expected = np.array([[1.0] * 6, [1.0] + [0.5] * 5, [2 / 3] + [1 / 3] * 5])
        np.testing.assert_allclose(table, expected)
        np.testing.assert_allclose(average_precision(s, top_k=3), expected.mean())
        np.testing.assert_allclose(average_precision(s, top_k=3, mus=(0.8,)), (1.0 + 0.5 + 1 / 3) / 3)

    def test_against_graspnet_loop(self):
        rng = np.random.default_rng(0)
        choices = np.array([*GRASPNET_MUS, np.inf, -1.0, 0.0])
        for n in (0, 3, 50, 80):
            s = rng.choice(choices, size=n)
            table = precision_table(s, top_k=50)
            for ki in range(50):
                for j, m in enumerate(GRASPNET_MUS):
                    assert table[ki, j] == pytest.approx(precision_naive(s, ki + 1, m), abs=1e-15)
            assert float(average_precision(s)) == pytest.approx(table.mean(), abs=1e-15)

    def test_batched_and_float32(self):
        rng = np.random.default_rng(1)
        s = rng.choice(np.array([*GRASPNET_MUS, np.inf]), size=(4, 3, 20))
        ap = average_precision(s, top_k=10)
        assert ap.shape == (4, 3)
        np.testing.assert_allclose(ap[2, 1], average_precision(s[2, 1], top_k=10))
        # float32 copies of the coefficients still meet the float64 thresholds
        np.testing.assert_array_equal(precision_table(s.astype(np.float32), 10), precision_table(s, 10))
        np.testing.assert_array_equal(precision_table(torch.as_tensor(s), 10), precision_table(s, 10))

    def test_rank_by_confidence(self):
        mu = np.array([0.2, 0.4, 0.6, np.inf])
        conf = np.array([0.1, 0.9, 0.5, 0.9])
        np.testing.assert_array_equal(rank_by_confidence(mu, conf), [0.4, np.inf, 0.6, 0.2])  # stable ties

    def test_quality_mapping(self):
        np.testing.assert_allclose(quality_from_mu(np.array(GRASPNET_MUS)), np.arange(1, 7) / 6)
        np.testing.assert_array_equal(quality_from_mu(np.array([np.inf, -1.0, 0.0, 1.3])), 0.0)
        label_sweep = np.round(np.arange(1.0, 0.05, -0.1), 1)
        np.testing.assert_allclose(quality_from_mu(label_sweep, label_sweep), 1.1 - label_sweep)  # GraspNet labels


# ------------------------------------------------------------------------------------ bad input
class TestBadInput:
    def setup_method(self):
        self.g = grasps_at([0.0, 0.0, 0.04], 0.04)
        self.objects = [box_on_table()]

    def test_bad_mu(self):
        c = finger_contacts(self.g, self.objects, GRIPPER)
        with pytest.raises(ParameterError, match="mu"):
            force_closure(c, -0.1)
        with pytest.raises(NonFiniteError, match="mu"):
            force_closure(c, float("nan"))
        with pytest.raises(ShapeError, match="mu"):
            force_closure(c, np.ones((2, 2)))
        with pytest.raises(ParameterError, match="contacts"):
            force_closure("contacts", 0.5)

    def test_bad_sweep(self):
        for mus, err in (((), ShapeError), ((0.5, 0.5), ParameterError), ((0.0, 0.5), ParameterError)):
            with pytest.raises(err, match="mus"):
                quality_score(self.g, self.objects, GRIPPER, mus=mus)

    def test_bad_opening(self):
        with pytest.raises(WidthError, match="opening"):
            finger_contacts(self.g, self.objects, GRIPPER, opening=0.09)
        with pytest.raises(WidthError, match="opening"):
            gripper_collision(self.g, self.objects, GRIPPER, opening=-0.01)
        with pytest.raises(ShapeError, match="opening"):
            finger_contacts(self.g, self.objects, GRIPPER, opening=[0.05, 0.06])
        with pytest.raises(NonFiniteError, match="opening"):
            finger_contacts(self.g, self.objects, GRIPPER, opening=[float("nan")])
        with pytest.raises(ParameterError, match="opening_margin"):
            quality_score(self.g, self.objects, GRIPPER, opening_margin=-0.01)
        wide = GraspSet(poses=self.g.poses, widths=[0.09], frame="base")  # no gripper: not checked there
        with pytest.raises(WidthError, match=r"grasps\.widths"):
            quality_score(wide, self.objects, GRIPPER)

    def test_bad_meshes(self):
        with pytest.raises(ParameterError, match="single pair"):
            finger_contacts(self.g, box_on_table(), GRIPPER)
        with pytest.raises(ParameterError, match=r"meshes\[0\]"):
            finger_contacts(self.g, [("box", np.eye(4))], GRIPPER)
        with pytest.raises(ShapeError, match="T_world_from_mesh"):
            finger_contacts(self.g, [(trimesh.creation.box(), np.eye(3))], GRIPPER)
        with pytest.raises(ParameterError, match="objects"):
            quality_score(self.g, [], GRIPPER, obstacles=[table()])
        with pytest.raises(ParameterError, match="grasps"):
            finger_contacts(np.eye(4)[None], self.objects, GRIPPER)
        with pytest.raises(ParameterError, match="gripper"):
            finger_contacts(self.g, self.objects, "panda")

    def test_bad_pads(self):
        for pad in ((0, 3), (3,), (2.0, 3), (True, 3)):
            with pytest.raises(ParameterError, match="pad_rays"):
                finger_contacts(self.g, self.objects, GRIPPER, pad_rays=pad)
        with pytest.raises(ParameterError, match="contact_tol"):
            finger_contacts(self.g, self.objects, GRIPPER, contact_tol=-1.0)

    def test_bad_metric_input(self):
        with pytest.raises(ParameterError, match="k"):
            precision_at_k([0.2], 0, 0.4)
        with pytest.raises(ParameterError, match="k"):
            precision_at_k([0.2], 1.5, 0.4)
        with pytest.raises(ParameterError, match="threshold_mu"):
            precision_at_k([0.2], 1, 0.0)
        with pytest.raises(NonFiniteError, match="mu_ranked"):
            precision_at_k([0.2, float("nan")], 1, 0.4)
        with pytest.raises(ParameterError, match="top_k"):
            average_precision([0.2], top_k=0)
        with pytest.raises(ShapeError, match="mu_ranked"):
            average_precision(0.2)
        with pytest.raises(ShapeError, match="confidence"):
            rank_by_confidence([0.2, 0.4], [1.0])
        with pytest.raises(NonFiniteError, match="confidence"):
            rank_by_confidence([0.2, 0.4], [1.0, float("inf")])
        with pytest.raises(NonFiniteError, match="mu_min"):
            quality_from_mu([float("nan")])


class TestThinWall:
    """A grasp across the 2 mm wall of a cup (inner radius 33 mm), closing radially from above,
    its centre line 1 mm to the side of the cup's axis (y0): the inner pad meets a concave wall."""

    Y0 = 0.001

    def setup_method(self):
        self.cup = trimesh.creation.annulus(r_min=0.033, r_max=0.035, height=0.1, sections=512)
        self.objects = [(self.cup, translation(0.0, 0.0, 0.05))]  # stands on the table, rim at z = 0.1
        self.g = grasps_at([0.034, self.Y0, 0.1 - PAD_HALF_Z - 0.002], 0.002)  # pad top 2 mm below the rim

    def test_rigid_pads_touch_the_inner_wall_at_one_edge(self):
        b = GRIPPER.finger_breadth
        c = finger_contacts(self.g, self.objects, GRIPPER, contact_tol=RIGID)
        # finger 0 (inside) first meets the concave wall with its ray column farthest from the
        # axis, y = y0 + b/2 (at x = sqrt(r^2 - y^2)); the outer pad with its column nearest to it
        assert c.valid.all() and c.patch_size[0].tolist() == [3, 3]
        np.testing.assert_allclose(c.points[0, :, 1], [self.Y0 + b / 2, self.Y0], atol=1e-9)
        np.testing.assert_allclose(c.points[0, 0, 0], math.sqrt(0.033**2 - (self.Y0 + b / 2) ** 2), atol=2e-5)
        assert not force_closure(c, 1.2).any()  # the contact line runs 69 deg off the wall's normal

    def test_compliant_pads_reach_under_their_centre_and_close_force(self):
        b, r_in = GRIPPER.finger_breadth, 0.033
        late = math.sqrt(r_in**2 - self.Y0**2) - math.sqrt(r_in**2 - (self.Y0 + b / 2) ** 2)
        assert late < CONTACT_TOL  # the default compliance covers how much later the other columns touch
        c = finger_contacts(self.g, self.objects, GRIPPER)
        assert c.valid.all() and c.patch_size[0].tolist() == [9, 9]
        # whole pads in contact: both centroids on the pad's centre line, normals about radial
        np.testing.assert_allclose(c.points[0, :, 1], self.Y0, atol=1e-9)
        np.testing.assert_allclose(np.abs(c.normals[0, :, 0]), 1.0, atol=2e-3)
        assert force_closure(c, 0.2).all()
        q = quality_score(self.g, self.objects, GRIPPER, obstacles=[table()])
        assert q.mu_min.tolist() == [0.2]
