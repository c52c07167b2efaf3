"""SceneBuilder: frames, masses, names, table geometry, state access, errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from graspkit.core.errors import GraspkitError, NotARotationError, ParameterError, ShapeError
from graspkit.core.se3 import random_rotmat, transform_points
from graspkit.sim import (
    MeshError,
    PlacementError,
    SceneBuilder,
    SettleError,
    SimParameterError,
    body_poses,
    set_free_body_poses,
)
from graspkit.sim.mjcf import free_body_velocities

from .conftest import make_box


def _pose(R, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def _offset_box():
    """A box whose centroid and principal axes are far from its frame (MuJoCo re-centres meshes)."""
    box = make_box((0.1, 0.04, 0.02))
    box.apply_translation([0.05, -0.02, 0.01])
    return box


def test_body_frame_is_the_parts_frame():
    box = _offset_box()
    T = _pose(random_rotmat(1, np.random.default_rng(3))[0], [0.1, 0.2, 0.3])
    b = SceneBuilder()
    b.add_free_body("box", [box], T)
    model = b.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(body_poses(model, data, ["box"])[0], T, atol=1e-12)
    # The compiled mesh, placed by MuJoCo's geom pose, covers exactly where T puts our vertices.
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "box/part0")
    m = model.geom_dataid[g]
    verts = model.mesh_vert[model.mesh_vertadr[m] : model.mesh_vertadr[m] + model.mesh_vertnum[m]]
    world_mj = verts @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
    world_ours = transform_points(T, np.asarray(box.vertices))
    d = np.linalg.norm(world_mj[:, None] - world_ours[None], axis=2)
    assert d.min(axis=1).max() < 1e-6 and d.min(axis=0).max() < 1e-6


def test_masses_density_and_names():
    box = _offset_box()
    b = SceneBuilder()
    assert b.add_table((0.5, 0.4), thickness=0.03) == "table"
    b.add_free_body("a", [box, make_box()], mass=0.3)
    b.add_free_body("b", [box], density=800.0)
    model = b.compile()
    ida, idb = (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in "ab")
    assert model.body_mass[ida] == pytest.approx(0.3, rel=1e-6)
    assert model.body_mass[idb] == pytest.approx(800.0 * box.volume, rel=1e-5)
    assert b.free_bodies == ["a", "b"]
    for name in ("a/part0", "a/part1", "b/part0", "table"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name) >= 0
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "a/free") >= 0
    # Table: top face at z = 0, centred, of the requested extent.
    t = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table")
    np.testing.assert_allclose(model.geom_size[t], [0.25, 0.2, 0.015])
    np.testing.assert_allclose(model.geom_pos[t], [0.0, 0.0, -0.015])


def test_set_and_read_poses_round_trip():
    b = SceneBuilder()
    names = [b.add_free_body(f"o{i}", [make_box()]) for i in range(4)]
    model = b.compile()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(4)
    T = np.stack([_pose(R, t) for R, t in zip(random_rotmat(4, rng), rng.uniform(-1, 1, (4, 3)))])
    data.qvel[:] = 1.0
    set_free_body_poses(model, data, names, T)
    np.testing.assert_allclose(body_poses(model, data, names), T, atol=1e-12)
    assert np.all(free_body_velocities(model, data, names) == 0.0)


def test_box_rests_on_table_top():
    b = SceneBuilder()
    b.add_table()
    b.add_free_body("box", [make_box()], _pose(np.eye(3), [0.0, 0.0, 0.01]))
    model = b.compile()
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=500)
    T = body_poses(model, data, ["box"])[0]
    assert abs(T[2, 3]) < 0.002  # box frame = bottom face centre
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-3)


def test_bad_inputs():
    b = SceneBuilder()
    b.add_free_body("x", [make_box()])
    with pytest.raises(SimParameterError, match="already used"):
        b.add_free_body("x", [make_box()])
    with pytest.raises(SimParameterError, match="name"):
        b.add_free_body("a/b", [make_box()])
    with pytest.raises(MeshError, match="at least one"):
        b.add_free_body("y", [])
    with pytest.raises(MeshError, match=r"parts\[0\]"):
        b.add_free_body("y", ["box"])
    with pytest.raises(NotARotationError, match="pose"):
        b.add_free_body("y", [make_box()], np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ShapeError, match="pose"):
        b.add_free_body("y", [make_box()], np.eye(3))
    with pytest.raises(SimParameterError, match="mass"):
        b.add_free_body("y", [make_box()], mass=-1.0)
    with pytest.raises(SimParameterError, match="density"):
        b.add_free_body("y", [make_box()], density=0.0)
    with pytest.raises(SimParameterError, match=r"friction\[0\]"):
        b.add_free_body("y", [make_box()], friction=-0.5)
    with pytest.raises(ShapeError, match="friction"):
        b.add_free_body("y", [make_box()], friction=(1.0, 0.1))
    with pytest.raises(SimParameterError, match="condim"):
        b.add_free_body("y", [make_box()], condim=5)
    with pytest.raises(ShapeError, match="size"):
        b.add_table((0.6,))
    with pytest.raises(SimParameterError, match="thickness"):
        b.add_table(thickness=0.0)
    with pytest.raises(SimParameterError, match="timestep"):
        SceneBuilder(timestep=-0.001)
    model = b.compile()
    with pytest.raises(SimParameterError, match="no body named"):
        body_poses(model, mujoco.MjData(model), ["nope"])
    bad = np.stack([np.eye(4), np.diag([1.0, 1.0, -1.0, 1.0])])
    with pytest.raises(NotARotationError, match=r"poses: .* at indices \[1\]"):  # core check_pose, batched
        set_free_body_poses(model, mujoco.MjData(model), ["x", "x"], bad)


def test_error_hierarchy():
    for cls in (MeshError, SimParameterError, PlacementError):
        assert issubclass(cls, ParameterError) and issubclass(cls, ValueError)
    assert issubclass(SettleError, GraspkitError) and issubclass(SettleError, RuntimeError)
    assert not issubclass(SettleError, ParameterError)
