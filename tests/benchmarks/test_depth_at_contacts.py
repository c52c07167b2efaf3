"""benchmarks/depth_at_contacts.py's geometry: the contact height of a labelled depth, pinned by a
projection round trip and a hand-worked camera."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.core import CameraIntrinsics
from graspkit.testing import tabletop_context

_spec = importlib.util.spec_from_file_location(
    "depth_at_contacts", Path(__file__).resolve().parents[2] / "benchmarks" / "depth_at_contacts.py"
)
dac = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(dac)


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.15, 0.15), st.floats(-0.15, 0.15), st.floats(0.0, 0.3), st.floats(0.3, 0.7))
def test_contact_heights_recover_the_base_z_of_a_projected_point(x, y, h, eye_z):
    ctx = tabletop_context(eye=(0.0, -0.45, eye_z))
    i = ctx.intrinsics
    K = np.array([[i.fx, 0, i.cx], [0, i.fy, i.cy], [0, 0, 1.0]])
    T = np.asarray(ctx.T_base_from_cam, dtype=np.float64)
    X = np.array([[x, y, h]])
    cam = (X - T[:3, 3]) @ T[:3, :3]  # base -> camera
    uv, d = (cam @ K.T)[:, :2] / cam[:, 2:], cam[:, 2]
    np.testing.assert_allclose(dac.contact_heights(uv, d, i, T), [h], atol=1e-9)


def test_contact_heights_hand_worked():
    """A camera 0.5 m above the table looking straight down (camera z = -base z): the principal
    point at depth 0.3 m is 0.2 m above the table, whatever the pixel's lateral offset; a NaN depth
    (a row without an estimate) gives NaN."""
    K = CameraIntrinsics.from_K(np.array([[100.0, 0, 50.0], [0, 100.0, 40.0], [0, 0, 1.0]]), 100, 80)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = 0.5
    got = dac.contact_heights(np.array([[50.0, 40.0], [90.0, 10.0], [0.0, 0.0]]), np.array([0.3, 0.45, np.nan]), K, T)
    np.testing.assert_allclose(got[:2], [0.2, 0.05], atol=1e-12)
    assert np.isnan(got[2])  # no depth, no height
