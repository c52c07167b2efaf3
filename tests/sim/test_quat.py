"""MuJoCo quaternion convention (w, x, y, z) and the converters."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.core.se3 import random_rotmat, rotmat_from_axis_angle
from graspkit.sim import SceneBuilder, quat_wxyz_from_rotmat, rotmat_from_quat_wxyz

from .conftest import make_box

S = np.sqrt(0.5)
HAND_WORKED = [
    # (rotation, quaternion (w, x, y, z))
    (np.eye(3), [1.0, 0.0, 0.0, 0.0]),
    (np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), [S, 0.0, 0.0, S]),  # +90° about z
    (np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]), [S, S, 0.0, 0.0]),  # +90° about x
    (np.diag([1.0, -1.0, -1.0]), [0.0, 1.0, 0.0, 0.0]),  # 180° about x
    (np.diag([-1.0, -1.0, 1.0]), [0.0, 0.0, 0.0, 1.0]),  # 180° about z
]


def _edge_rotations() -> np.ndarray:
    """Half turns and near-half turns about axes and diagonals (where naive formulas break)."""
    axes = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 1], [0, 1, -1]], dtype=np.float64)
    angles = np.array([np.pi, np.pi - 1e-7, 1e-9, 0.0, 2.0])
    ax = np.repeat(axes, len(angles), axis=0)
    an = np.tile(angles, len(axes))
    return rotmat_from_axis_angle(ax, an)


def _same_rotation_quat(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|<a, b>| == 1 iff a and b are the same rotation (q ~ -q)."""
    return np.abs(np.sum(a * b, axis=-1))


@pytest.mark.parametrize(("R", "q"), HAND_WORKED)
def test_hand_worked_examples(R, q):
    np.testing.assert_allclose(quat_wxyz_from_rotmat(R), q, atol=1e-15)
    np.testing.assert_allclose(rotmat_from_quat_wxyz(np.asarray(q)), R, atol=1e-15)


def test_matches_mujoco_own_converters():
    R = np.concatenate([random_rotmat(200, np.random.default_rng(0)), _edge_rotations()])
    q = quat_wxyz_from_rotmat(R)
    for Ri, qi in zip(R, q):
        q_mj = np.zeros(4)
        mujoco.mju_mat2Quat(q_mj, Ri.ravel())
        assert _same_rotation_quat(qi, q_mj) == pytest.approx(1.0, abs=1e-12)
        R_mj = np.zeros(9)
        mujoco.mju_quat2Mat(R_mj, qi)
        np.testing.assert_allclose(R_mj.reshape(3, 3), Ri, atol=1e-12)


def test_round_trip_and_sign_convention():
    R = np.concatenate([random_rotmat(500, np.random.default_rng(1)), _edge_rotations()])
    q = quat_wxyz_from_rotmat(R)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-14)
    assert np.all(q[:, 0] >= 0.0)
    np.testing.assert_allclose(rotmat_from_quat_wxyz(q), R, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 1e-3))
def test_quat_to_rotmat_to_quat(qv):
    q = np.asarray(qv) / np.linalg.norm(qv)
    R = rotmat_from_quat_wxyz(np.asarray(qv))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    assert _same_rotation_quat(quat_wxyz_from_rotmat(R), q) == pytest.approx(1.0, abs=1e-12)


def test_dtypes_and_torch():
    R = random_rotmat(10, np.random.default_rng(2))
    q32 = quat_wxyz_from_rotmat(R.astype(np.float32))
    assert q32.dtype == np.float32
    np.testing.assert_allclose(q32, quat_wxyz_from_rotmat(R), atol=1e-6)
    qt = quat_wxyz_from_rotmat(torch.as_tensor(R))
    assert isinstance(qt, torch.Tensor) and qt.dtype == torch.float64
    np.testing.assert_allclose(qt.numpy(), quat_wxyz_from_rotmat(R), atol=1e-15)
    np.testing.assert_allclose(rotmat_from_quat_wxyz(qt).numpy(), R, atol=1e-12)


def test_compiled_model_uses_wxyz():
    """A body placed with R: MuJoCo's xquat and the free joint's qpos[3:7] are our (w, x, y, z)."""
    R = rotmat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array(np.pi / 2))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [0.1, -0.2, 0.3]
    b = SceneBuilder()
    b.add_free_body("obj", [make_box()], T)
    model = b.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.xquat[1], [S, 0.0, 0.0, S], atol=1e-12)
    np.testing.assert_allclose(data.qpos[:7], [0.1, -0.2, 0.3, S, 0.0, 0.0, S], atol=1e-12)
    np.testing.assert_allclose(data.xmat[1].reshape(3, 3), R, atol=1e-12)


def test_docstring_examples():
    import doctest

    from graspkit.sim import mjcf

    assert doctest.testmod(mjcf).failed == 0
