"""graspkit.core.gripper: Panda defaults, contact points (local and posed), collision boxes and
mesh, validation of the geometry.

Canonical frame pinned here: origin at the hand base, +z approach, +x closing from P1 to P2,
contacts at (-+w/2, 0, contact_depth).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from graspkit.core import se3
from graspkit.core.errors import ShapeError, WidthError
from graspkit.core.gripper import Box, ParallelJawGripper

PROPS = settings(max_examples=30, deadline=None)
seeds = st.integers(0, 2**32 - 1)


@pytest.fixture
def panda() -> ParallelJawGripper:
    return ParallelJawGripper.panda()


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    return se3.pose_from_rotmat_translation(se3.random_rotmat(n, rng), rng.uniform(-1, 1, size=(n, 3)))


class TestPandaDefaults:
    def test_values(self, panda):
        assert (panda.name, panda.contact_depth, panda.max_width) == ("panda", 0.1034, 0.08)
        assert (panda.fingertip_depth, panda.finger_base_depth) == (0.1122, 0.0584)
        assert panda == ParallelJawGripper()

    def test_frozen_and_strict(self, panda):
        with pytest.raises(ValidationError):
            panda.max_width = 0.1
        with pytest.raises(ValidationError, match="gripper_colour"):
            ParallelJawGripper(gripper_colour="red")


class TestContactPoints:
    def test_local_hand_example(self, panda):
        np.testing.assert_allclose(panda.contact_points_local(0.04), [[-0.02, 0.0, 0.1034], [0.02, 0.0, 0.1034]])
        np.testing.assert_allclose(panda.contact_points_local(0.0), [[0.0, 0.0, 0.1034]] * 2)

    @pytest.mark.parametrize("batch", [(), (4,), (2, 3)])
    def test_local_backends_and_batches(self, backend, panda, batch):
        w = np.random.default_rng(0).uniform(0, 0.08, size=batch)
        c = panda.contact_points_local(backend(w))
        backend.assert_native(c)
        assert tuple(c.shape) == (*batch, 2, 3)
        backend.assert_close(c[..., 1, :] - c[..., 0, :], np.stack([w, 0 * w, 0 * w], axis=-1))  # P1 -> P2 is +x
        backend.assert_close(c[..., :, 2], np.full((*batch, 2), 0.1034))

    @PROPS
    @given(seed=seeds)
    def test_posed_equals_R_p_local_plus_t(self, seed):
        rng = np.random.default_rng(seed)
        g = ParallelJawGripper.panda()
        T = random_poses(rng, 6)
        w = rng.uniform(0, g.max_width, size=6)
        c = g.contact_points(T, w)
        local = g.contact_points_local(w)
        for i in range(6):
            for j in range(2):
                np.testing.assert_allclose(c[i, j], T[i, :3, :3] @ local[i, j] + T[i, :3, 3], atol=1e-14)
        np.testing.assert_allclose(np.linalg.norm(c[:, 1] - c[:, 0], axis=-1), w, atol=1e-14)

    def test_posed_backends_and_broadcast(self, backend, panda):
        rng = np.random.default_rng(1)
        T = random_poses(rng, 6).reshape(2, 3, 4, 4)
        w = rng.uniform(0, 0.08, size=(2, 3))
        c = panda.contact_points(backend(T), backend(w))
        backend.assert_native(c)
        assert tuple(c.shape) == (2, 3, 2, 3)
        backend.assert_close(c, se3.transform_points(T[..., None, :, :], panda.contact_points_local(w)), scale=4)
        # one width for every pose broadcasts; a python float is accepted
        c_scalar = panda.contact_points(backend(T), 0.05)
        backend.assert_close(c_scalar, panda.contact_points(T, np.full((2, 3), 0.05)), scale=4)

    def test_custom_contact_depth(self):
        g = ParallelJawGripper(name="short", contact_depth=0.09, fingertip_depth=0.095)
        c = g.contact_points(np.eye(4)[None], np.array([0.02]))
        np.testing.assert_allclose(c[0], [[-0.01, 0.0, 0.09], [0.01, 0.0, 0.09]])

    def test_bad_pose_shape(self, panda):
        with pytest.raises(ShapeError, match="poses"):
            panda.contact_points(np.eye(3), 0.04)

    def test_gradcheck(self, panda):
        rng = np.random.default_rng(2)
        T = torch.tensor(random_poses(rng, 3), requires_grad=True)
        w = torch.tensor([0.01, 0.04, 0.07], dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(panda.contact_points, (T, w))
        assert torch.autograd.gradcheck(panda.contact_points_local, (w,))


class TestCollisionBoxes:
    @pytest.mark.parametrize("width", [0.0, 0.03, 0.08])
    def test_finger_inner_faces(self, panda, width):
        palm, f1, f2 = panda.collision_boxes(width)
        assert (palm.name, f1.name, f2.name) == ("palm", "finger_1", "finger_2")
        assert f1.center[0] + f1.extents[0] / 2 == pytest.approx(-width / 2, abs=1e-15)  # P1 side, -x
        assert f2.center[0] - f2.extents[0] / 2 == pytest.approx(width / 2, abs=1e-15)  # P2 side, +x
        for f in (f1, f2):
            assert f.center[2] - f.extents[2] / 2 == pytest.approx(panda.finger_base_depth)
            assert f.center[2] + f.extents[2] / 2 == pytest.approx(panda.fingertip_depth)
            assert f.extents[:2] == (panda.finger_thickness, panda.finger_breadth)
        assert palm.center[2] - palm.extents[2] / 2 == pytest.approx(0.0)
        assert palm.center[2] + palm.extents[2] / 2 == pytest.approx(panda.finger_base_depth)

    def test_contacts_lie_on_the_inner_faces(self, panda):
        w = 0.05
        p1, p2 = panda.contact_points_local(w)
        _, f1, f2 = panda.collision_boxes(w)
        for p, f, sign in ((p1, f1, 1.0), (p2, f2, -1.0)):
            assert p[0] == pytest.approx(f.center[0] + sign * f.extents[0] / 2)
            assert abs(p[1] - f.center[1]) <= f.extents[1] / 2
            assert abs(p[2] - f.center[2]) <= f.extents[2] / 2

    def test_default_is_fully_open(self, panda):
        assert panda.collision_boxes() == panda.collision_boxes(panda.max_width)

    def test_box_transform(self):
        b = Box(name="b", extents=(1.0, 2.0, 3.0), center=(0.1, 0.2, 0.3))
        np.testing.assert_array_equal(b.transform, [[1, 0, 0, 0.1], [0, 1, 0, 0.2], [0, 0, 1, 0.3], [0, 0, 0, 1]])

    @pytest.mark.parametrize("width", [-1e-4, 0.0801, 1.0, math.nan])
    def test_width_outside_range_raises(self, panda, width):
        with pytest.raises(WidthError, match=r"width: .* outside \[0, 0.08\] for gripper 'panda'"):
            panda.collision_boxes(width)
        with pytest.raises(WidthError):
            panda.collision_mesh(width)


class TestCollisionMesh:
    @pytest.mark.parametrize("width", [None, 0.0, 0.035])
    def test_watertight_with_expected_bounds(self, panda, width):
        mesh = panda.collision_mesh(width)
        assert mesh.is_watertight
        np.testing.assert_allclose(
            mesh.bounds,
            [
                [-panda.palm_length / 2, -panda.palm_breadth / 2, 0.0],
                [panda.palm_length / 2, panda.palm_breadth / 2, 0.1122],
            ],
            atol=1e-12,
        )
        finger = panda.finger_thickness * panda.finger_breadth * (panda.fingertip_depth - panda.finger_base_depth)
        palm = panda.palm_length * panda.palm_breadth * panda.finger_base_depth
        assert mesh.volume == pytest.approx(palm + 2 * finger, rel=1e-9)

    def test_gap_between_fingers(self, panda):
        """Between the fingers (|x| < w/2) at the contact depth there is no material."""
        w = 0.04
        mesh = panda.collision_mesh(w)
        probe = np.array([[0.0, 0.0, 0.1034], [0.019, 0.0, 0.1034], [-0.019, 0.0, 0.1034], [0.021, 0.0, 0.1034]])
        np.testing.assert_array_equal(mesh.contains(probe), [False, False, False, True])


class TestValidation:
    @pytest.mark.parametrize(
        ("kwargs", "match"),
        [
            ({"contact_depth": 0.2}, "finger_base_depth < contact_depth <= fingertip_depth"),
            ({"finger_base_depth": 0.11}, "finger_base_depth < contact_depth <= fingertip_depth"),
            ({"fingertip_depth": 0.1}, "finger_base_depth < contact_depth <= fingertip_depth"),
            ({"palm_length": 0.1}, "palm_length must cover max_width plus both fingers"),
            ({"max_width": 0.2}, "palm_length must cover max_width plus both fingers"),
            ({"max_width": 0.0}, "max_width"),
            ({"contact_depth": -0.1}, "contact_depth"),
            ({"finger_thickness": 0.0}, "finger_thickness"),
            ({"finger_base_depth": -0.01}, "finger_base_depth"),
        ],
    )
    def test_inconsistent_geometry_raises(self, kwargs, match):
        with pytest.raises(ValidationError, match=match) as info:
            ParallelJawGripper(**kwargs)
        assert isinstance(info.value, ValueError)
