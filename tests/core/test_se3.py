"""graspkit.core.se3: poses, point/direction transforms, Rodrigues, geodesic angle, look_at,
vector helpers and random rotations.

Axes (kornia style): smoke / hand-worked values, bad input, batch shapes, numpy+torch in
float32/float64, gradients (float64 gradcheck), hypothesis properties.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.core import se3
from graspkit.core.checks import rotation_error
from graspkit.core.errors import FrameError, GraspkitError, ShapeError

PROPS = settings(max_examples=30, deadline=None)
seeds = st.integers(0, 2**32 - 1)


def random_poses(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """``(*shape, 4, 4)`` float64 random rigid transforms (translations within 2 m)."""
    n = int(np.prod(shape, dtype=int))
    R = se3.random_rotmat(n, rng).reshape(*shape, 3, 3)
    t = rng.uniform(-2.0, 2.0, size=(*shape, 3))
    return se3.pose_from_rotmat_translation(R, t)


def rot_z(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def skew(k: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])


def double(*arrays: np.ndarray, grad: bool = True) -> tuple[torch.Tensor, ...]:
    return tuple(torch.tensor(a, dtype=torch.float64, requires_grad=grad) for a in arrays)


# ---------------------------------------------------------------------------------------- poses
class TestPoseFromRotmatTranslation:
    def test_layout(self):
        R = rot_z(0.3)
        t = np.array([1.0, -2.0, 3.0])
        T = se3.pose_from_rotmat_translation(R, t)
        np.testing.assert_array_equal(T[:3, :3], R)
        np.testing.assert_array_equal(T[:3, 3], t)
        np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
        np.testing.assert_array_equal(se3.pose_rotation(T), R)
        np.testing.assert_array_equal(se3.pose_translation(T), t)

    @pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
    def test_batch_shapes(self, backend, batch):
        rng = np.random.default_rng(0)
        R = se3.random_rotmat(max(1, int(np.prod(batch, dtype=int))), rng).reshape(*batch, 3, 3)
        t = rng.normal(size=(*batch, 3))
        T = se3.pose_from_rotmat_translation(backend(R), backend(t))
        backend.assert_native(T)
        assert tuple(T.shape) == (*batch, 4, 4)
        backend.assert_close(T[..., :3, :3], R)
        backend.assert_close(T[..., :3, 3], t)
        backend.assert_close(T[..., 3, :], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (*batch, 4)))

    def test_bad_shapes_raise(self):
        with pytest.raises(ShapeError, match=r"R: expected shape \(\.\.\., 3, 3\), got \(3, 4\)"):
            se3.pose_from_rotmat_translation(np.zeros((3, 4)), np.zeros(3))
        with pytest.raises(ShapeError, match=r"t: expected shape \(\.\.\., 3\), got \(2,\)"):
            se3.pose_from_rotmat_translation(np.eye(3), np.zeros(2))

    def test_mismatched_batch_raises_shape_error(self):
        with pytest.raises(ShapeError, match="t"):
            se3.pose_from_rotmat_translation(np.zeros((2, 3, 3)), np.zeros((3, 3)))

    def test_gradcheck(self):
        R, t = double(rot_z(0.4), np.array([0.1, 0.2, 0.3]))
        assert torch.autograd.gradcheck(se3.pose_from_rotmat_translation, (R, t))


class TestPoseInverse:
    def test_hand_example(self):
        # T_a_from_b: rotate 90 deg about z, then translate by (1, 2, 3).
        T = se3.pose_from_rotmat_translation(rot_z(math.pi / 2), np.array([1.0, 2.0, 3.0]))
        T_inv = se3.pose_inverse(T)
        # R^T = rot_z(-90 deg); -R^T t = -(2, -1, 3)
        np.testing.assert_allclose(T_inv[:3, :3], rot_z(-math.pi / 2), atol=1e-15)
        np.testing.assert_allclose(T_inv[:3, 3], [-2.0, 1.0, -3.0], atol=1e-15)
        np.testing.assert_allclose(se3.transform_points(T_inv, np.array([1.0, 2.0, 3.0])), [0.0, 0.0, 0.0], atol=1e-15)

    @PROPS
    @given(seed=seeds, n=st.integers(1, 6))
    def test_inverse_is_two_sided(self, seed, n):
        T = random_poses(np.random.default_rng(seed), (n,))
        T_inv = se3.pose_inverse(T)
        eye = np.broadcast_to(np.eye(4), (n, 4, 4))
        np.testing.assert_allclose(T @ T_inv, eye, atol=1e-12)
        np.testing.assert_allclose(T_inv @ T, eye, atol=1e-12)
        np.testing.assert_allclose(se3.pose_inverse(T_inv), T, atol=1e-12)
        np.testing.assert_allclose(T_inv, np.linalg.inv(T), atol=1e-12)

    @pytest.mark.parametrize("batch", [(), (4,), (2, 3)])
    def test_backends_and_batches(self, backend, batch):
        T = random_poses(np.random.default_rng(1), batch or (1,)).reshape(*batch, 4, 4)
        T_inv = se3.pose_inverse(backend(T))
        backend.assert_native(T_inv)
        assert tuple(T_inv.shape) == (*batch, 4, 4)
        backend.assert_close(T_inv, np.linalg.inv(T), scale=4)

    def test_bad_shape_raises(self):
        with pytest.raises(ShapeError, match=r"T: expected shape \(\.\.\., 4, 4\), got \(3, 3\)"):
            se3.pose_inverse(np.eye(3))

    def test_gradcheck(self):
        (T,) = double(random_poses(np.random.default_rng(2), (3,)))
        assert torch.autograd.gradcheck(se3.pose_inverse, (T,))


class TestPoseCompose:
    def test_composition_order(self):
        """``T_a_from_c = T_a_from_b @ T_b_from_c``: apply b<-c first, then a<-b."""
        rng = np.random.default_rng(3)
        T_ab, T_bc = random_poses(rng, (1,))[0], random_poses(rng, (1,))[0]
        p_c = rng.normal(size=(7, 3))
        T_ac = se3.pose_compose(T_ab, T_bc)
        np.testing.assert_allclose(
            se3.transform_points(T_ac, p_c),
            se3.transform_points(T_ab, se3.transform_points(T_bc, p_c)),
            atol=1e-12,
        )

    def test_inverse_of_composition(self):
        rng = np.random.default_rng(4)
        A, B = random_poses(rng, (5,)), random_poses(rng, (5,))
        np.testing.assert_allclose(
            se3.pose_inverse(se3.pose_compose(A, B)),
            se3.pose_compose(se3.pose_inverse(B), se3.pose_inverse(A)),
            atol=1e-12,
        )

    def test_broadcasting(self, backend):
        rng = np.random.default_rng(5)
        A = random_poses(rng, (3, 1))
        B = random_poses(rng, (4,))
        AB = se3.pose_compose(backend(A), backend(B))
        backend.assert_native(AB)
        assert tuple(AB.shape) == (3, 4, 4, 4)
        backend.assert_close(AB[2, 1], A[2, 0] @ B[1], scale=4)
        single = se3.pose_compose(backend(A[0, 0]), backend(B))
        assert tuple(single.shape) == (4, 4, 4)


# --------------------------------------------------------------------------- point transforms
class TestTransformPoints:
    @staticmethod
    def naive(T: np.ndarray, points: np.ndarray) -> np.ndarray:
        out = np.empty_like(points)
        for i in range(points.shape[0]):
            for r in range(3):
                out[i, r] = sum(T[i, r, c] * points[i, c] for c in range(3)) + T[i, r, 3]
        return out

    def test_vs_naive(self, backend):
        rng = np.random.default_rng(6)
        T = random_poses(rng, (8,))
        p = rng.normal(size=(8, 3))
        out = se3.transform_points(backend(T), backend(p))
        backend.assert_native(out)
        backend.assert_close(out, self.naive(T, p), scale=4)

    def test_hand_example(self):
        T = se3.pose_from_rotmat_translation(rot_z(math.pi / 2), np.array([1.0, 0.0, 0.0]))
        # x -> y, then + (1, 0, 0)
        np.testing.assert_allclose(se3.transform_points(T, np.array([1.0, 0.0, 0.0])), [1.0, 1.0, 0.0], atol=1e-15)

    def test_broadcast_shapes(self):
        rng = np.random.default_rng(7)
        T_one = random_poses(rng, (1,))[0]
        T_many = random_poses(rng, (5, 1))
        p = rng.normal(size=(6, 3))
        assert se3.transform_points(T_one, p).shape == (6, 3)
        out = se3.transform_points(T_many, p)
        assert out.shape == (5, 6, 3)
        np.testing.assert_allclose(out[3], se3.transform_points(T_many[3, 0], p), atol=1e-14)

    def test_bad_points_shape(self):
        with pytest.raises(ShapeError, match=r"points: expected shape \(\.\.\., 3\), got \(4, 2\)"):
            se3.transform_points(np.eye(4), np.zeros((4, 2)))

    def test_bad_pose_shape_raises_shape_error(self):
        with pytest.raises(ShapeError, match="T_target_from_source"):
            se3.transform_points(np.eye(3), np.zeros(3))

    def test_gradcheck(self):
        rng = np.random.default_rng(8)
        T, p = double(random_poses(rng, (3,)), rng.normal(size=(3, 3)))
        assert torch.autograd.gradcheck(se3.transform_points, (T, p))


class TestTransformDirections:
    def test_ignores_translation(self, backend):
        rng = np.random.default_rng(9)
        T = random_poses(rng, (6,))
        T_shifted = T.copy()
        T_shifted[:, :3, 3] += 10.0
        d = rng.normal(size=(6, 3))
        out = se3.transform_directions(backend(T), backend(d))
        backend.assert_native(out)
        backend.assert_close(out, se3.transform_directions(T_shifted, d), scale=4)
        backend.assert_close(out, np.einsum("nij,nj->ni", T[:, :3, :3], d), scale=4)
        # a direction is a difference of points
        diff = se3.transform_points(T, d) - se3.transform_points(T, np.zeros_like(d))
        backend.assert_close(out, diff, scale=40)

    def test_preserves_norm(self):
        rng = np.random.default_rng(10)
        T, d = random_poses(rng, (20,)), rng.normal(size=(20, 3))
        np.testing.assert_allclose(
            np.linalg.norm(se3.transform_directions(T, d), axis=-1), np.linalg.norm(d, axis=-1), rtol=1e-13
        )

    def test_bad_shape(self):
        with pytest.raises(ShapeError, match="directions"):
            se3.transform_directions(np.eye(4), np.zeros(2))

    def test_bad_pose_shape_raises_shape_error(self):
        with pytest.raises(ShapeError, match="T_target_from_source"):
            se3.transform_directions(np.eye(3), np.ones(3))

    def test_gradcheck(self):
        rng = np.random.default_rng(11)
        T, d = double(random_poses(rng, (2,)), rng.normal(size=(2, 3)))
        assert torch.autograd.gradcheck(se3.transform_directions, (T, d))


# --------------------------------------------------------------------------------- rotations
class TestRotmatFromAxisAngle:
    def test_quarter_turn_about_z(self):
        R = se3.rotmat_from_axis_angle(np.array([0.0, 0.0, 1.0]), math.pi / 2)
        np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)  # x -> y
        np.testing.assert_allclose(R @ [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], atol=1e-15)  # y -> -x
        np.testing.assert_allclose(R @ [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], atol=1e-15)  # axis fixed
        np.testing.assert_allclose(R, rot_z(math.pi / 2), atol=1e-15)

    def test_quarter_turn_about_x_right_hand_rule(self):
        R = se3.rotmat_from_axis_angle(np.array([1.0, 0.0, 0.0]), math.pi / 2)
        np.testing.assert_allclose(R @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], atol=1e-15)  # y -> z

    @PROPS
    @given(seed=seeds)
    def test_vs_matrix_exponential(self, seed):
        """Slow reference: ``R = expm(theta [k]_x)`` (the definition of a rotation about k)."""
        rng = np.random.default_rng(seed)
        axis = rng.normal(size=(4, 3))
        angle = rng.uniform(-2 * math.pi, 2 * math.pi, size=4)
        R = se3.rotmat_from_axis_angle(axis, angle)
        for i in range(4):
            k = axis[i] / np.linalg.norm(axis[i])
            np.testing.assert_allclose(R[i], scipy.linalg.expm(angle[i] * skew(k)), atol=1e-12)
        assert rotation_error(R).max() < 1e-12

    def test_axis_is_normalised(self):
        R_unit = se3.rotmat_from_axis_angle(np.array([0.0, 0.6, 0.8]), 0.7)
        R_long = se3.rotmat_from_axis_angle(np.array([0.0, 3.0, 4.0]), 0.7)
        np.testing.assert_allclose(R_long, R_unit, atol=1e-15)

    def test_angle_matches_geodesic_angle(self):
        angles = np.linspace(0.0, math.pi, 9)
        axis = np.broadcast_to(np.array([1.0, -2.0, 0.5]), (9, 3))
        R = se3.rotmat_from_axis_angle(axis, angles)
        np.testing.assert_allclose(se3.rotmat_geodesic_angle(np.eye(3), R), angles, atol=1e-12)

    @pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
    def test_backends_and_batches(self, backend, batch):
        rng = np.random.default_rng(12)
        axis = rng.normal(size=(*batch, 3))
        angle = rng.uniform(-3, 3, size=batch)
        R = se3.rotmat_from_axis_angle(backend(axis), backend(angle))
        backend.assert_native(R)
        assert tuple(R.shape) == (*batch, 3, 3)
        backend.assert_close(R, se3.rotmat_from_axis_angle(axis, angle), scale=4)

    def test_python_scalar_angle(self, backend):
        R = se3.rotmat_from_axis_angle(backend([0.0, 0.0, 1.0]), math.pi / 2)
        backend.assert_native(R)
        backend.assert_close(R, rot_z(math.pi / 2))

    @pytest.mark.filterwarnings("ignore::RuntimeWarning")
    def test_zero_axis_raises(self):
        with pytest.raises(GraspkitError, match="axis"):
            se3.rotmat_from_axis_angle(np.zeros(3), 0.5)

    def test_gradcheck(self):
        axis, angle = double(np.array([[0.3, -0.5, 0.8], [1.0, 0.2, 0.1]]), np.array([0.7, -2.0]))
        assert torch.autograd.gradcheck(se3.rotmat_from_axis_angle, (axis, angle))


class TestRotmatGeodesicAngle:
    @pytest.mark.parametrize("theta", [1e-7, 1e-4, 0.5, 2.0, math.pi - 1e-4, math.pi - 1e-7, math.pi])
    def test_accuracy_over_range(self, theta):
        rng = np.random.default_rng(13)
        R_a = se3.random_rotmat(3, rng)
        R_b = R_a @ se3.rotmat_from_axis_angle(rng.normal(size=(3, 3)), np.full(3, theta))
        got = se3.rotmat_geodesic_angle(R_a, R_b)
        # relative accuracy near 0 (acos((tr-1)/2) would give ~1e-8 absolute error at 1e-7),
        # absolute accuracy near pi
        np.testing.assert_allclose(got, theta, rtol=1e-6, atol=1e-12)

    def test_identity_is_zero(self):
        assert se3.rotmat_geodesic_angle(np.eye(3), np.eye(3)) == 0.0

    @PROPS
    @given(seed=seeds)
    def test_metric_properties(self, seed):
        rng = np.random.default_rng(seed)
        R_a, R_b, Q = (se3.random_rotmat(5, rng) for _ in range(3))
        d = se3.rotmat_geodesic_angle(R_a, R_b)
        assert np.all((d >= 0.0) & (d <= math.pi))
        np.testing.assert_allclose(se3.rotmat_geodesic_angle(R_b, R_a), d, atol=1e-12)
        # bi-invariant: left and right multiplication by a common rotation
        np.testing.assert_allclose(se3.rotmat_geodesic_angle(Q @ R_a, Q @ R_b), d, atol=1e-12)
        np.testing.assert_allclose(se3.rotmat_geodesic_angle(R_a @ Q, R_b @ Q), d, atol=1e-12)

    def test_backends_and_batches(self, backend):
        rng = np.random.default_rng(14)
        R_a = se3.random_rotmat(6, rng).reshape(2, 3, 3, 3)
        theta = rng.uniform(0.1, 3.0, size=(2, 3))
        R_b = R_a @ se3.rotmat_from_axis_angle(rng.normal(size=(2, 3, 3)), theta)
        d = se3.rotmat_geodesic_angle(backend(R_a), backend(R_b))
        backend.assert_native(d)
        assert tuple(d.shape) == (2, 3)
        backend.assert_close(d, theta, scale=20)

    def test_gradcheck_away_from_0_and_pi(self):
        rng = np.random.default_rng(15)
        R_a = se3.random_rotmat(3, rng)
        R_b = R_a @ se3.rotmat_from_axis_angle(rng.normal(size=(3, 3)), np.array([0.3, 1.5, 2.8]))
        A, B = double(R_a, R_b)
        assert torch.autograd.gradcheck(se3.rotmat_geodesic_angle, (A, B))


class TestRandomRotmat:
    def test_proper_rotations(self):
        R = se3.random_rotmat(500, np.random.default_rng(16))
        assert R.shape == (500, 3, 3) and R.dtype == np.float64
        np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-13)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-13)

    def test_reproducible_from_the_generator(self):
        a = se3.random_rotmat(4, np.random.default_rng(17))
        b = se3.random_rotmat(4, np.random.default_rng(17))
        c = se3.random_rotmat(4, np.random.default_rng(18))
        np.testing.assert_array_equal(a, b)
        assert not np.allclose(a, c)

    def test_uniform_moments(self):
        """Haar measure on SO(3): E[R] = 0 and E[cos theta] = -1/2 (angle density (1 - cos)/pi)."""
        R = se3.random_rotmat(20000, np.random.default_rng(19))
        assert np.abs(R.mean(axis=0)).max() < 0.02  # per-entry std 1/sqrt(3 n) ~ 0.004
        cos_theta = (np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0
        assert abs(cos_theta.mean() + 0.5) < 0.02  # std of cos is 0.5 -> 0.0035


# ------------------------------------------------------------------------------ quaternions
S = math.sqrt(0.5)
QUAT_HAND_WORKED = [
    # (rotation, WXYZ quaternion (w, x, y, z))
    (np.eye(3), [1.0, 0.0, 0.0, 0.0]),
    (np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), [S, 0.0, 0.0, S]),  # +90 deg about z
    (np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]), [S, S, 0.0, 0.0]),  # +90 deg about x
    (np.diag([1.0, -1.0, -1.0]), [0.0, 1.0, 0.0, 0.0]),  # 180 deg about x
    (np.diag([-1.0, -1.0, 1.0]), [0.0, 0.0, 0.0, 1.0]),  # 180 deg about z
]


def edge_rotations() -> np.ndarray:
    """Half turns and near-half turns about axes and diagonals (where naive formulas break)."""
    axes = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 1], [0, 1, -1]], dtype=np.float64)
    angles = np.array([np.pi, np.pi - 1e-7, 1e-9, 0.0, 2.0])
    return se3.rotmat_from_axis_angle(np.repeat(axes, len(angles), axis=0), np.tile(angles, len(axes)))


def same_rotation_quat(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|<a, b>| == 1 iff unit quaternions a and b are the same rotation (q ~ -q)."""
    return np.abs(np.sum(a * b, axis=-1))


class TestQuaternions:
    @pytest.mark.parametrize(("R", "q"), QUAT_HAND_WORKED)
    def test_hand_worked_wxyz(self, R, q):
        np.testing.assert_allclose(se3.rotmat_to_quat_wxyz(R), q, atol=1e-15)
        np.testing.assert_allclose(se3.quat_wxyz_to_rotmat(np.asarray(q)), R, atol=1e-15)

    def test_matches_axis_angle_definition(self):
        """q = (cos(theta/2), sin(theta/2) k) is the rotation by theta about unit k."""
        rng = np.random.default_rng(30)
        k = rng.normal(size=(50, 3))
        k /= np.linalg.norm(k, axis=1, keepdims=True)
        theta = rng.uniform(0.0, np.pi, 50)
        q = np.concatenate([np.cos(theta / 2)[:, None], np.sin(theta / 2)[:, None] * k], axis=1)
        R = se3.rotmat_from_axis_angle(k, theta)
        np.testing.assert_allclose(se3.quat_wxyz_to_rotmat(q), R, atol=1e-14)
        np.testing.assert_allclose(se3.rotmat_to_quat_wxyz(R), q, atol=1e-12)  # w = cos(theta/2) >= 0

    def test_round_trip_and_sign_convention(self):
        R = np.concatenate([se3.random_rotmat(500, np.random.default_rng(31)), edge_rotations()])
        q = se3.rotmat_to_quat_wxyz(R)
        np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-14)
        assert np.all(q[:, 0] >= 0.0)
        np.testing.assert_allclose(se3.quat_wxyz_to_rotmat(q), R, atol=1e-12)

    @settings(max_examples=40, deadline=None)
    @given(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 1e-3))
    def test_quat_to_rotmat_to_quat(self, qv):
        q = np.asarray(qv) / np.linalg.norm(qv)
        R = se3.quat_wxyz_to_rotmat(np.asarray(qv))  # any non-zero scale
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        assert same_rotation_quat(se3.rotmat_to_quat_wxyz(R), q) == pytest.approx(1.0, abs=1e-12)

    def test_batch_dims_dtypes_and_torch(self, backend):
        R = se3.random_rotmat(6, np.random.default_rng(32)).reshape(2, 3, 3, 3)
        q = se3.rotmat_to_quat_wxyz(backend(R))
        backend.assert_native(q)
        assert tuple(q.shape) == (2, 3, 4)
        backend.assert_close(q, se3.rotmat_to_quat_wxyz(R))
        back = se3.quat_wxyz_to_rotmat(q)
        backend.assert_native(back)
        backend.assert_close(back, R, scale=2)

    def test_gradcheck_quat_to_rotmat(self):
        (q,) = double(np.random.default_rng(33).normal(size=(4, 4)))
        assert torch.autograd.gradcheck(se3.quat_wxyz_to_rotmat, (q,))

    def test_bad_shapes(self):
        with pytest.raises(ShapeError, match="q: expected shape"):
            se3.quat_wxyz_to_rotmat(np.zeros(3))
        with pytest.raises(ShapeError, match="R: expected shape"):
            se3.rotmat_to_quat_wxyz(np.eye(4))

    def test_random_rotmat_is_quat_to_rotmat_of_normal_draws(self):
        q = np.random.default_rng(34).normal(size=(7, 4))
        np.testing.assert_array_equal(se3.random_rotmat(7, np.random.default_rng(34)), se3.quat_wxyz_to_rotmat(q))

    def test_docstring_examples(self):
        import doctest

        assert doctest.testmod(se3).failed == 0


# ---------------------------------------------------------------------------------- look_at
class TestLookAt:
    def test_opencv_axes_looking_horizontally(self):
        """Camera at the origin looking along +y with world z up: image right = +x_world,
        image down = -z_world, optical axis = +y_world."""
        T = se3.look_at((0.0, 0.0, 0.0), (0.0, 2.0, 0.0))
        np.testing.assert_allclose(T[:3, 0], [1.0, 0.0, 0.0], atol=1e-15)  # x_cam (right)
        np.testing.assert_allclose(T[:3, 1], [0.0, 0.0, -1.0], atol=1e-15)  # y_cam (down)
        np.testing.assert_allclose(T[:3, 2], [0.0, 1.0, 0.0], atol=1e-15)  # z_cam (forward)
        np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])

    @PROPS
    @given(seed=seeds)
    def test_target_on_optical_axis(self, seed):
        rng = np.random.default_rng(seed)
        eye = rng.uniform(-1, 1, size=3)
        target = rng.uniform(-1, 1, size=3)
        offset = target - eye
        if np.linalg.norm(np.cross(offset, [0.0, 0.0, 1.0])) < 1e-3 * np.linalg.norm(offset):
            return  # (nearly) vertical view: covered by test_parallel_to_up_raises
        T = se3.look_at(eye, target)
        assert T.shape == (4, 4) and T.dtype == np.float64
        assert rotation_error(T[:3, :3]) < 1e-12
        np.testing.assert_allclose(T[:3, 3], eye, atol=1e-15)
        # in the camera frame the target is straight ahead at its distance
        p_cam = se3.transform_points(se3.pose_inverse(T), target)
        np.testing.assert_allclose(p_cam, [0.0, 0.0, np.linalg.norm(offset)], atol=1e-12)
        # image "up" (-y_cam) never points down in the world; image x is horizontal
        assert -T[2, 1] >= -1e-12
        assert abs(T[2, 0]) < 1e-12

    def test_custom_up(self):
        T = se3.look_at((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))
        np.testing.assert_allclose(T[:3, 1], [0.0, -1.0, 0.0], atol=1e-15)  # image down = -up

    @pytest.mark.parametrize("target", [(0.0, 0.0, -1.0), (0.0, 0.0, 3.0)])
    def test_parallel_to_up_raises(self, target):
        with pytest.raises(FrameError, match="parallel to 'up'"):
            se3.look_at((0.0, 0.0, 1.0), np.add((0.0, 0.0, 1.0), target))

    @pytest.mark.filterwarnings("ignore::RuntimeWarning")
    def test_eye_equals_target_raises(self):
        with pytest.raises(FrameError):
            se3.look_at((0.0, 0.0, 1.0), (0.0, 0.0, 1.0))


# ----------------------------------------------------------------------------- vector helpers
class TestVectorHelpers:
    def test_cross_hand_and_handedness(self, backend):
        x, y, z = (backend(v) for v in np.eye(3))
        backend.assert_close(se3.cross(x, y), np.eye(3)[2])
        backend.assert_close(se3.cross(y, z), np.eye(3)[0])
        backend.assert_close(se3.cross(z, x), np.eye(3)[1])
        backend.assert_native(se3.cross(x, y))

    def test_cross_broadcast_and_reference(self):
        rng = np.random.default_rng(20)
        a = rng.normal(size=3)
        b = rng.normal(size=(2, 4, 3))
        c = se3.cross(a, b)
        assert c.shape == (2, 4, 3)
        np.testing.assert_allclose(c, np.cross(a, b), atol=1e-14)
        np.testing.assert_allclose(se3.dot(c, b), 0.0, atol=1e-13)
        np.testing.assert_allclose(se3.cross(b, a), -c, atol=1e-15)

    def test_dot(self, backend):
        a = backend([[1.0, 2.0, 3.0], [0.0, -1.0, 0.5]])
        b = backend([[4.0, -5.0, 6.0], [2.0, 2.0, 2.0]])
        d = se3.dot(a, b)
        backend.assert_native(d)
        backend.assert_close(d, [12.0, -1.0])

    def test_normalize(self, backend):
        v = np.array([[3.0, 0.0, 4.0], [0.0, -2.0, 0.0], [1e-3, 1e-3, 1e-3]])
        n = se3.normalize(backend(v))
        backend.assert_native(n)
        backend.assert_close(se3.vector_norm(n), np.ones(3))
        backend.assert_close(n[0], [0.6, 0.0, 0.8])
        assert se3.vector_norm(backend(v), keepdims=True).shape == (3, 1)

    def test_normalize_zero_vector_needs_eps(self):
        """Documented: eps=0 keeps exact gradients, so a zero vector is the caller's job."""
        with np.errstate(invalid="ignore"):
            assert np.isnan(se3.normalize(np.zeros(3))).all()
        np.testing.assert_array_equal(se3.normalize(np.zeros(3), eps=1e-12), np.zeros(3))

    def test_rotmat_from_columns(self, backend):
        x, y, z = np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0]), np.array([7.0, 8.0, 9.0])
        M = se3.rotmat_from_columns(backend(x), backend(y), backend(z))
        backend.assert_native(M)
        backend.assert_close(M, np.stack([x, y, z], axis=1))

    def test_gradcheck(self):
        rng = np.random.default_rng(21)
        a, b = double(rng.normal(size=(4, 3)), rng.normal(size=(4, 3)))
        assert torch.autograd.gradcheck(se3.cross, (a, b))
        assert torch.autograd.gradcheck(se3.dot, (a, b))
        assert torch.autograd.gradcheck(se3.normalize, (a,))
