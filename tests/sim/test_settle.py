"""settle_objects / settle_scene: resting poses, no interpenetration, cavity, determinism, errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import trimesh
from trimesh.collision import CollisionManager

from graspkit.core.errors import NonFiniteError, ShapeError
from graspkit.core.se3 import transform_points
from graspkit.sim import (
    MeshError,
    PlacementError,
    SceneBuilder,
    SettleError,
    SimParameterError,
    body_poses,
    convex_parts,
    settle_objects,
    settle_scene,
    simulate_until_rest,
)

from .conftest import CUP_FLOOR, CUP_HEIGHT, CUP_INNER_R, make_box, make_cylinder, make_sphere

CONTACT_TOL = 0.003  # m: soft contacts and convex-part approximation


def _lowest_z(mesh: trimesh.Trimesh, T: np.ndarray) -> float:
    return float(transform_points(T, np.asarray(mesh.vertices))[:, 2].min())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_dropped_box_lands_flat(seed):
    box = make_box()
    (T,) = settle_objects([box], seed, mode="drop")
    z = np.sort(transform_points(T, np.asarray(box.vertices))[:, 2])
    # Flat on a face: its four lowest corners all touch the table (within 2 mm).
    assert np.all(np.abs(z[:4]) < 0.002), z
    assert z[4] > 0.02  # the opposite face is a box height (>= 3 cm) up
    # One box axis is vertical.
    assert np.max(np.abs(T[2, :3])) > np.cos(np.radians(1.0))


def test_upright_cylinder_stays_upright():
    cyl = make_cylinder()
    poses = settle_objects([cyl, make_box(), make_cylinder(0.02, 0.15)], 7, mode="upright")
    for T in (poses[0], poses[2]):
        assert T[2, 2] > np.cos(np.radians(1.0))  # object z axis still world z
        assert abs(T[2, 3]) < 0.002  # bottom (frame origin) on the table
    # Upright placement differs from identity only by a yaw.
    np.testing.assert_allclose(poses[1][2, :3], [0.0, 0.0, 1.0], atol=1e-3)


CLUTTER_REGION = [[-0.1, -0.1], [0.1, 0.1]]  # small enough that objects land on each other


@pytest.fixture(scope="module")
def dropped_five(five_objects):
    meshes, parts = five_objects
    return meshes, [settle_scene(meshes, seed, region=CLUTTER_REGION, parts=parts) for seed in range(4)]


def test_drop_five_objects_no_interpenetration_and_on_table(dropped_five):
    meshes, results = dropped_five
    touching = 0
    for res in results:
        assert res.poses.shape == (5, 4, 4)
        for m, T in zip(meshes, res.poses):
            assert _lowest_z(m, T) >= -CONTACT_TOL
            assert np.all(np.abs(T[:2, 3]) < 0.3)  # over the 0.6 m table
            np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)
        cm = CollisionManager()
        for i, (m, T) in enumerate(zip(meshes, res.poses)):
            cm.add_object(str(i), m, transform=T)
        _, contacts = cm.in_collision_internal(return_data=True)
        assert max((c.depth for c in contacts), default=0.0) < CONTACT_TOL
        touching += cm.min_distance_internal() < 0.002
    assert touching >= 1  # the check above is not vacuous: some objects rest on each other


def test_drop_is_deterministic_per_seed(five_objects, dropped_five):
    meshes, parts = five_objects
    _, results = dropped_five
    again = settle_scene(meshes, 0, mode="drop", region=CLUTTER_REGION, parts=parts)
    np.testing.assert_array_equal(again.poses, results[0].poses)
    again = settle_objects(meshes, np.random.default_rng(1), mode="drop", region=CLUTTER_REGION, parts=parts)
    np.testing.assert_array_equal(np.stack(again), results[1].poses)
    assert not np.allclose(results[0].poses, results[1].poses)


def test_upright_is_deterministic_per_seed():
    meshes = [make_box(), make_cylinder()]
    a = settle_objects(meshes, 3, mode="upright")
    b = settle_objects(meshes, 3, mode="upright")
    c = settle_objects(meshes, 4, mode="upright")
    np.testing.assert_array_equal(np.stack(a), np.stack(b))
    assert not np.allclose(np.stack(a), np.stack(c))


@pytest.mark.parametrize(("decomposed", "inside"), [(True, True), (False, False)])
def test_ball_dropped_into_cup_ends_in_the_cavity(cup, cup_parts, decomposed, inside):
    """With convex parts the ball falls into the cup; with the cup's single hull (the control:
    what MuJoCo would do with the raw mesh) it rests on the rim plane."""
    r = 0.012
    ball = trimesh.creation.icosphere(subdivisions=2, radius=r)
    b = SceneBuilder()
    b.add_table()
    b.add_free_body("cup", cup_parts if decomposed else convex_parts(cup, method="hull"), mass=0.2)
    T_ball = np.eye(4)
    T_ball[:3, 3] = [0.005, -0.004, CUP_HEIGHT + 0.06]
    b.add_free_body("ball", [ball], T_ball, mass=0.02)
    model = b.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    report = simulate_until_rest(model, data, ["cup", "ball"], max_time=3.0)
    assert report.at_rest, report.reason
    T_cup, T_ball = body_poses(model, data, ["cup", "ball"])
    np.testing.assert_allclose(T_cup[:3, :3], np.eye(3), atol=1e-2)  # cup did not tip over
    x, y, z = T_ball[:3, 3] - T_cup[:3, 3]
    if inside:
        assert z + r < CUP_HEIGHT  # entirely below the rim
        assert z - r > CUP_FLOOR - CONTACT_TOL  # on the floor, not through it
        assert np.hypot(x, y) + r < CUP_INNER_R + CONTACT_TOL
    else:
        assert z - r > CUP_HEIGHT - CONTACT_TOL


@pytest.mark.parametrize("region", [[[-0.1, -0.1], [0.1, 0.1]], [[0.0, 0.0], [0.0, 0.0]]])
def test_drop_layout_spheres_do_not_overlap(five_objects, region):
    from graspkit.sim.settle import _drop_layout, _shape_of

    meshes, _ = five_objects
    shapes = [_shape_of(m) for m in meshes * 2]
    region = np.asarray(region, dtype=np.float64)
    T = _drop_layout(shapes, region, 0.05, np.random.default_rng(5))
    c = np.einsum("nij,nj->ni", T[:, :3, :3], np.stack([s.centre for s in shapes])) + T[:, :3, 3]
    r = np.array([s.radius for s in shapes])
    assert np.all(c[:, 2] - r >= 0.05 - 1e-12)
    assert np.all((c[:, :2] >= region[0] - 1e-12) & (c[:, :2] <= region[1] + 1e-12))
    d = np.linalg.norm(c[:, None] - c[None], axis=2) + np.eye(len(r)) * 10
    assert np.all(d >= r[:, None] + r[None] - 1e-9)
    for m, Ti in zip(meshes * 2, T):  # a point region forces a tower; meshes stay clear anyway
        assert _lowest_z(m, Ti) >= 0.05 - 1e-9


def test_failures_raise_settle_error_with_every_attempt():
    # Dropped on the edge of a tiny table, a ball rolls off every time.
    with pytest.raises(SettleError, match=r"attempt 1: fell off the table: obj0; attempt 2: fell off"):
        settle_objects(
            [make_sphere(0.02)], 0, table_size=(0.12, 0.12), region=[[0.06, 0.0], [0.06, 0.0]], max_attempts=2
        )
    with pytest.raises(SettleError, match=r"not at rest after 0.05 s \(moving: obj0\)"):
        settle_objects([make_box()], 0, max_time=0.05, max_attempts=1)


def test_upright_objects_that_do_not_fit_raise_placement_error():
    big = make_cylinder(radius=0.1, height=0.05)
    with pytest.raises(PlacementError, match="could not place 3 objects"):
        settle_objects([big, big, big], 0, mode="upright", region=[[-0.05, -0.05], [0.05, 0.05]])


def test_bad_inputs():
    box = [make_box()]
    cases = [
        (MeshError, "meshes", {"meshes": []}),
        (MeshError, r"meshes\[0\]", {"meshes": ["box"]}),
        (SimParameterError, "mode", {"mode": "sideways"}),
        (SimParameterError, "rng", {"rng": "seed"}),
        (ShapeError, "table_size", {"table_size": (0.6,)}),
        (SimParameterError, r"table_size\[0\]", {"table_size": (-0.6, 0.6)}),
        (ShapeError, "region", {"region": [0.0, 0.1]}),
        (NonFiniteError, "region", {"region": [[0.0, np.nan], [0.1, 0.1]]}),
        (SimParameterError, "minimum exceeds maximum", {"region": [[0.1, 0.0], [0.0, 0.1]]}),
        (SimParameterError, "beyond the table", {"region": [[0.0, 0.0], [0.5, 0.1]]}),
        (SimParameterError, "drop_height", {"drop_height": -0.1}),
        (SimParameterError, "max_time", {"max_time": 0.0}),
        (ShapeError, "masses", {"masses": [1.0, 2.0]}),
        (SimParameterError, r"masses\[0\]", {"masses": [-1.0]}),
        (SimParameterError, "density", {"density": np.inf}),
        (SimParameterError, "friction", {"friction": 0.0}),
        (SimParameterError, "max_attempts", {"max_attempts": 0}),
        (ShapeError, "parts", {"parts": []}),
    ]
    for err, match, kw in cases:
        args = {"meshes": box, "rng": 0, **kw}
        with pytest.raises(err, match=match):
            settle_objects(args.pop("meshes"), args.pop("rng"), **args)
