"""Support plane, base frame, square-pixel resampling, CLI argument translation: hand-worked cases."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.bop.app import positional_overrides
from graspkit.bop.importer import square_pixels
from graspkit.bop.plane import Plane, PlaneEstimateError, base_from_plane, plane_from_objects, ransac_plane
from graspkit.bop.reader import BopFormatError, project_to_rotation
from graspkit.core import se3
from graspkit.core.errors import ConfigError


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _plane_points(n: np.ndarray, d: float, count: int, rng: np.random.Generator) -> np.ndarray:
    """Points of ``n . p + d = 0`` around its point nearest the origin."""
    u = _unit(np.cross(n, [0.3, 0.5, 0.7]))
    v = np.cross(n, u)
    ab = rng.uniform(-0.3, 0.3, (count, 2))
    return -d * n + ab[:, :1] * u + ab[:, 1:] * v


@settings(max_examples=20, deadline=None)
@given(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(0.3, 1.0), st.integers(0, 2**16))
def test_ransac_recovers_a_plane_among_outliers(a, b, d, seed):
    rng = np.random.default_rng(seed)
    n = _unit([a, b, -1.0])  # a table seen from above: normal towards the camera (-z side)
    outliers = rng.uniform(-0.5, 0.5, (300, 3)) + np.array([0.0, 0.0, 0.6])
    outliers = outliers[np.abs(outliers @ n + d) > 0.01]  # off the plane (beyond the inlier band)
    pts = np.concatenate([_plane_points(n, d, 600, rng), outliers])
    plane = ransac_plane(pts, np.random.default_rng(seed), threshold=1e-3)
    assert plane.offset > 0  # oriented: the camera (origin) is above
    np.testing.assert_allclose(plane.normal, n, atol=1e-9)
    assert plane.offset == pytest.approx(d, abs=1e-9)
    assert plane.stats["n_inliers"] >= 600 and plane.stats["rms_m"] < 1e-9


def test_ransac_refuses_without_consensus_or_points():
    rng = np.random.default_rng(0)
    with pytest.raises(PlaneEstimateError, match=r"ransac: 10 valid depth points off the objects, need >= 50"):
        ransac_plane(rng.uniform(size=(10, 3)), rng)
    with pytest.raises(PlaneEstimateError, match=r"< min_inlier_fraction 30%"):
        ransac_plane(rng.uniform(-1, 1, size=(2000, 3)), rng, threshold=1e-3)


def test_plane_from_objects_on_a_tilted_table():
    # two boxes resting on the plane z' = 0 of a frame tilted 20 deg about x, 0.5 m in front of the camera
    T_cam_from_table = np.eye(4)
    c, s = np.cos(np.radians(160.0)), np.sin(np.radians(160.0))
    T_cam_from_table[:3, :3] = [[1, 0, 0], [0, c, -s], [0, s, c]]
    T_cam_from_table[:3, 3] = (0.0, 0.05, 0.5)
    boxes = []
    for xy, ext in (((-0.05, 0.0), (0.04, 0.05, 0.06)), ((0.06, 0.03), (0.03, 0.03, 0.1))):
        box = trimesh.creation.box(extents=ext)
        box.apply_translation((*xy, ext[2] / 2))
        boxes.append(se3.transform_points(T_cam_from_table, box.vertices))
    plane = plane_from_objects(np.concatenate(boxes))
    up = T_cam_from_table[:3, 2]
    assert up @ -T_cam_from_table[:3, 3] > 0  # the camera is above that table
    np.testing.assert_allclose(plane.normal, up, atol=1e-9)
    assert plane.offset == pytest.approx(-up @ T_cam_from_table[:3, 3], abs=1e-9)
    assert plane.stats["min_height_m"] == pytest.approx(0.0, abs=1e-9)


def test_base_frame_conventions():
    n = _unit([0.1, -0.8, -0.5])
    plane = Plane(n, 0.4, "ransac")
    objects = np.array([[0.02, 0.1, 0.6], [0.05, 0.12, 0.62], [-0.03, 0.08, 0.58]])
    T_base_from_cam = base_from_plane(plane, objects)
    T_cam_from_base = se3.pose_inverse(T_base_from_cam)
    R, origin = T_cam_from_base[:3, :3], T_cam_from_base[:3, 3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], n, atol=1e-12)  # z = the plane normal (up)
    assert plane.signed_distance(origin) == pytest.approx(0.0, abs=1e-12)  # origin on the plane ...
    np.testing.assert_allclose(origin - objects.mean(0), -plane.signed_distance(objects.mean(0)) * n, atol=1e-12)
    x_expected = _unit(np.array([1.0, 0, 0]) - n[0] * n)  # ... x = camera x projected onto the plane
    np.testing.assert_allclose(R[:, 0], x_expected, atol=1e-12)
    # heights above the plane are base z
    pts = np.random.default_rng(1).uniform(-1, 1, (20, 3))
    np.testing.assert_allclose(se3.transform_points(T_base_from_cam, pts)[:, 2], plane.signed_distance(pts), atol=1e-12)


def test_square_pixels_moves_rows_to_the_isotropic_projection():
    H, W = 40, 30
    fx, fy, cy = 100.0, 100.8, 19.5
    K = np.array([[fx, 0, 14.5], [0, fy, cy], [0, 0, 1.0]])
    # a point at camera y/z = 0.15 sits on row cy + fy 0.15 = 34.62 of the capture, 34.5 after resampling
    rgb = np.zeros((H, W, 3), np.uint8)
    depth = np.zeros((H, W), np.float32)
    v_src = cy + fy * 0.15
    rgb[int(np.floor(v_src)) : int(np.floor(v_src)) + 2] = 200
    depth[int(np.floor(v_src)) : int(np.floor(v_src)) + 2] = 0.7
    out_rgb, out_depth, K2, resampled = square_pixels(rgb, depth, K, 0.01, "x")
    assert resampled and K2[1, 1] == fx and K2[0, 0] == fx and K2[1, 2] == cy
    rows = np.flatnonzero(out_depth[:, 0] > 0)
    v_new = cy + fx * 0.15
    # the marked rows [34, 35] of the capture map to new rows with cy + (v - cy) fy / fx in [34, 36)
    src = cy + (rows - cy) * fy / fx
    assert np.all((np.rint(src) >= 34) & (np.rint(src) <= 35)) and abs(rows.mean() - v_new) <= 1.0
    assert out_rgb.dtype == np.uint8 and out_depth.dtype == np.float32
    same = square_pixels(rgb, depth, np.diag([fx, fx, 1.0]), 0.0, "x")
    assert same[3] is False and same[0] is rgb
    with pytest.raises(BopFormatError, match=r"x\.cam_K: fx 100\.0 and fy 100\.8 differ by 0\.80%"):
        square_pixels(rgb, depth, K, 0.005, "x")


def test_project_to_rotation():
    R = se3.pose_inverse(np.eye(4))[:3, :3] + 1e-4 * np.random.default_rng(0).normal(size=(3, 3))
    Q = project_to_rotation(R)
    np.testing.assert_allclose(Q.T @ Q, np.eye(3), atol=1e-12)
    assert np.linalg.det(Q) == pytest.approx(1.0)
    assert np.abs(Q - np.eye(3)).max() < 1e-3


def test_positional_overrides():
    assert positional_overrides("import-bop", ["/d/ycbv", "--split", "test", "output_dir=x"]) == [
        "root=/d/ycbv", "split=test", "output_dir=x"]  # fmt: skip
    assert positional_overrides("import-bop", ["--split=val", "root=/r", "-m"]) == ["split=val", "root=/r", "-m"]
    assert positional_overrides("export-bop", ["data/s", "output_dir=o"]) == ["scenes_root=data/s", "output_dir=o"]
    with pytest.raises(ConfigError, match="--split needs a value"):
        positional_overrides("import-bop", ["/r", "--split"])
    with pytest.raises(ConfigError, match="a second one 'b'"):
        positional_overrides("import-bop", ["a", "b"])
