"""MuJoCo's quaternion convention is graspkit's WXYZ (graspkit.core.se3; the converters
themselves are tested in tests/core/test_se3.py)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from graspkit.core.se3 import quat_wxyz_to_rotmat, random_rotmat, rotmat_from_axis_angle, rotmat_to_quat_wxyz
from graspkit.sim import SceneBuilder

from .conftest import make_box

S = np.sqrt(0.5)


def _edge_rotations() -> np.ndarray:
    """Half turns and near-half turns about axes and diagonals (where naive formulas break)."""
    axes = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 1], [0, 1, -1]], dtype=np.float64)
    angles = np.array([np.pi, np.pi - 1e-7, 1e-9, 0.0, 2.0])
    ax = np.repeat(axes, len(angles), axis=0)
    an = np.tile(angles, len(axes))
    return rotmat_from_axis_angle(ax, an)


def test_matches_mujoco_own_converters():
    R = np.concatenate([random_rotmat(200, np.random.default_rng(0)), _edge_rotations()])
    q = rotmat_to_quat_wxyz(R)
    for Ri, qi in zip(R, q):
        q_mj = np.zeros(4)
        mujoco.mju_mat2Quat(q_mj, Ri.ravel())
        assert np.abs(np.dot(qi, q_mj)) == pytest.approx(1.0, abs=1e-12)  # q ~ -q
        R_mj = np.zeros(9)
        mujoco.mju_quat2Mat(R_mj, qi)
        np.testing.assert_allclose(R_mj.reshape(3, 3), Ri, atol=1e-12)
        np.testing.assert_allclose(quat_wxyz_to_rotmat(q_mj), Ri, atol=1e-12)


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
