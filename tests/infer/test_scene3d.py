"""The 3D scene: GLB loads back with one gripper node per grasp at the grasp pose, the gripper
opened to the grasp width and coloured by score; table top on the platform plane; point clouds."""

from __future__ import annotations

import io

import numpy as np
import pytest
import trimesh

from graspkit.core import se3
from graspkit.core.camera import CameraIntrinsics
from graspkit.core.errors import FrameError, ShapeError
from graspkit.core.gripper import ParallelJawGripper
from graspkit.infer.overlay import score_colors
from graspkit.infer.scene3d import depth_to_base_points, grasp_node_name, grasp_scene, save_glb
from graspkit.testing import random_tabletop_grasps, tabletop_context

PANDA = ParallelJawGripper.panda()


def _load(path):
    return trimesh.load(io.BytesIO(path.read_bytes()), file_type="glb", force="scene")


def test_glb_has_one_gripper_node_per_grasp(tmp_path):
    g = random_tabletop_grasps(5, np.random.default_rng(1), tabletop_context(), frame="base")
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.1))
    box.apply_translation((0.0, 0.0, 0.05))
    points = np.random.default_rng(2).uniform(-0.1, 0.1, (30, 3))
    scene = grasp_scene(g, objects={"00_box": box}, points=points, point_colors=np.zeros((30, 3), np.uint8))
    path = save_glb(tmp_path / "scene.glb", scene)
    assert [p.name for p in tmp_path.iterdir()] == ["scene.glb"]
    loaded = _load(path)
    nodes = loaded.graph.nodes_geometry
    grasp_nodes = sorted(n for n in nodes if n.startswith("grasp_"))
    assert grasp_nodes == [grasp_node_name(i, 5) for i in range(5)]
    assert {"table", "object_00_box", "points"} <= set(nodes)
    colours = score_colors(g.scores)
    for i, name in enumerate(grasp_nodes):
        T, geom = loaded.graph[name]
        np.testing.assert_allclose(T, g.poses[i], atol=1e-6)  # glTF stores float32
        mesh = loaded.geometry[geom]
        x = mesh.vertices[:, 0]
        # the fingers' inner faces sit at x = -+w/2 in the gripper frame: the gripper is opened to w
        assert np.isclose(x, g.widths[i] / 2, atol=1e-6).any() and np.isclose(x, -g.widths[i] / 2, atol=1e-6).any()
        np.testing.assert_array_equal(mesh.visual.vertex_colors[:, :3], np.broadcast_to(colours[i], (len(x), 3)))


def test_table_top_lies_on_the_platform_plane():
    g = random_tabletop_grasps(1, np.random.default_rng(0), tabletop_context(), frame="base")
    scene = grasp_scene(g, table_size=(0.4, 0.3))
    table = scene.geometry["table"]
    np.testing.assert_allclose(table.bounds, [[-0.2, -0.15, -0.005], [0.2, 0.15, 0.0]], atol=1e-12)
    tilted = np.array([0.0, np.sin(0.2), np.cos(0.2)])
    top = grasp_scene(g, platform_normal=tilted).geometry["table"].vertices @ tilted
    assert np.isclose(top.max(), 0.0, atol=1e-12) and np.isclose(top.min(), -0.005, atol=1e-12)
    assert "table" not in grasp_scene(g, table_size=None).geometry


def test_empty_set_and_frames():
    g = random_tabletop_grasps(2, np.random.default_rng(0), tabletop_context(), frame="camera")
    with pytest.raises(FrameError):
        grasp_scene(g)
    empty = g.subset(np.zeros(0, dtype=int)).transformed(np.eye(4), "base")
    assert list(grasp_scene(empty).geometry) == ["table"]
    with pytest.raises(ShapeError):
        grasp_scene(empty, points=np.zeros((3, 2)))


def test_depth_back_projection_hand_worked():
    cam = CameraIntrinsics(fx=100.0, fy=120.0, cx=4.0, cy=3.0, width=8, height=6)
    depth = np.zeros((6, 8), np.float32)
    depth[3, 5] = 0.5  # row v = 3, column u = 5
    depth[1, 2] = 0.25
    rgb = np.zeros((6, 8, 3), np.uint8)
    rgb[3, 5] = (10, 20, 30)
    T = se3.pose_from_rotmat_translation(
        se3.rotmat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array(np.pi / 2)), np.array([1.0, 2.0, 3.0])
    )
    points, colors = depth_to_base_points(depth, cam, T, rgb=rgb)
    assert points.shape == (2, 3)
    p_cam = np.array([0.5 * (5 - 4.0) / 100.0, 0.5 * (3 - 3.0) / 120.0, 0.5])  # d K^-1 [u, v, 1]
    # rotation by +90 deg about z: (x, y, z) -> (-y, x, z), then + t; row-major order: (1,2) before (3,5)
    np.testing.assert_allclose(points[1], [1.0 - p_cam[1], 2.0 + p_cam[0], 3.0 + p_cam[2]], atol=1e-12)
    np.testing.assert_array_equal(colors[1], (10, 20, 30))
    sub, _ = depth_to_base_points(depth, cam, T, stride=2)
    assert len(sub) == 0  # neither pixel has even coordinates in both axes
    with pytest.raises(ShapeError):
        depth_to_base_points(depth[:-1], cam, T)
