"""benchmarks/footprint_depth.py's geometry: the vertical's image direction and the depth from a foot point."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.testing import tabletop_context

_spec = importlib.util.spec_from_file_location(
    "footprint_depth", Path(__file__).resolve().parents[2] / "benchmarks" / "footprint_depth.py"
)
fp = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fp)


def _camera(eye):
    ctx = tabletop_context(eye=eye)
    K = np.array([[ctx.intrinsics.fx, 0, ctx.intrinsics.cx], [0, ctx.intrinsics.fy, ctx.intrinsics.cy], [0, 0, 1.0]])
    return K, np.asarray(ctx.T_base_from_cam, dtype=np.float64)


def _project(K, T, X):
    cam = (X - T[:3, 3]) @ T[:3, :3]  # base -> camera
    return (cam @ K.T)[:, :2] / cam[:, 2:], cam[:, 2]


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.15, 0.15), st.floats(-0.15, 0.15), st.floats(0.01, 0.2), st.floats(0.3, 0.7))
def test_the_depth_of_a_point_above_its_foot_is_recovered_exactly(x, y, h, eye_z):
    """A point P1 = F + h up above a table point F: from P1's pixel and F's pixel the estimate is
    P1's camera z, and the image direction from P1's pixel towards F's is the computed "down"."""
    K, T = _camera((0.0, -0.45, eye_z))
    up = np.array([0.0, 0.0, 1.0])
    F = np.array([[x, y, 0.0]])
    P1 = F + h * up
    uv, z = _project(K, T, P1)
    foot, _ = _project(K, T, F)
    np.testing.assert_allclose(fp.footprint_depth(uv, foot, K, T, up), z, rtol=1e-9)
    d = (foot - uv) / np.linalg.norm(foot - uv)
    np.testing.assert_allclose(fp.down_directions(uv, K, T, up), d, atol=1e-9)


def test_a_walk_stops_at_the_masks_last_pixel_and_refuses_a_start_outside():
    """A 20 x 10 mask column 3..12 below a keypoint at (5, 3), walking straight down: the foot is
    (5, 12.5), half a step beyond the last mask pixel; a keypoint 4 px off the mask gives NaN; a
    2 px gap in the mask is bridged with gap=2 and ends the walk with gap=1."""
    mask = np.zeros((1, 20, 10), dtype=bool)
    mask[0, 3:13, 5] = True
    down = np.array([[0.0, 1.0]])
    np.testing.assert_allclose(fp.foot_pixels(np.array([[5.0, 3.0]]), down, mask, gap=2), [[5, 12.5]])
    assert np.isnan(fp.foot_pixels(np.array([[5.0, -4.0]]), down, mask, gap=2)).all()
    gapped = mask.copy()
    gapped[0, 15:18, 5] = True  # rows 13, 14 empty: bridged with gap 2
    np.testing.assert_allclose(fp.foot_pixels(np.array([[5.0, 3.0]]), down, gapped, gap=2), [[5, 17.5]])
    np.testing.assert_allclose(fp.foot_pixels(np.array([[5.0, 3.0]]), down, gapped, gap=1), [[5, 12.5]])


def test_normal_mask_hand_worked():
    """Identity camera pose (the table's normal is the camera's +z): a normal along +z is table (0
    deg), one along +x an object's side (90 deg), a scaled one 40 deg off is in the mask at 30 deg
    and not at 45, a zero normal never; a camera rotated 90 deg about x sees the table's normal
    along its +y (R^T up), and its +z is then a side."""
    n = np.zeros((3, 1, 4))
    n[:, 0, 0] = [0, 0, 1]
    n[:, 0, 1] = [1, 0, 0]
    n[:, 0, 2] = 3 * np.array([0, np.sin(np.deg2rad(40)), np.cos(np.deg2rad(40))])
    up = np.array([0.0, 0.0, 1.0])
    assert fp.normal_mask(n, np.eye(4), up, 30.0).tolist() == [[False, True, True, False]]
    assert fp.normal_mask(n, np.eye(4), up, 45.0).tolist() == [[False, True, False, False]]
    T = np.eye(4)
    T[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # R = base_from_cam: camera y is base z
    m = np.zeros((3, 1, 2))
    m[:, 0, 0] = T[:3, :3].T @ up
    m[:, 0, 1] = [0, 0, 1]
    assert fp.normal_mask(m, T, up, 10.0).tolist() == [[False, True]]


def test_coarse_mask_hand_worked():
    """A 3 x 5 mask with one pixel at (row 1, col 2): at stride 2 its cell (rows 0-1, cols 2-3)
    becomes True, the border cells are clipped to the image; stride 1 is the mask itself."""
    m = np.zeros((3, 5), dtype=bool)
    m[1, 2] = True
    want = np.zeros((3, 5), dtype=bool)
    want[0:2, 2:4] = True
    np.testing.assert_array_equal(fp.coarse_mask(m, 2), want)
    np.testing.assert_array_equal(fp.coarse_mask(m, 1), m)
    m[2, 4] = True  # the clipped bottom-right cell (row 2, col 4) alone
    assert fp.coarse_mask(m, 2)[2, 4] and fp.coarse_mask(m, 2).sum() == 5
    assert fp.coarse_mask(m, 8).all()


def test_combine_depths_hand_worked():
    """The footprint where it agrees with the head within the tolerance (2 cm here), the head where
    it does not or where there is no footprint (NaN)."""
    footprint = np.array([0.50, 0.55, np.nan, 0.485])
    head = np.array([0.51, 0.51, 0.60, 0.50])
    np.testing.assert_allclose(fp.combine_depths(footprint, head, 0.02), [0.50, 0.51, 0.60, 0.485])
