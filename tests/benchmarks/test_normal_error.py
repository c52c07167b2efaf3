"""benchmarks/normal_error.py: per-pixel angles and the regions they are summarised over."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location(
    "normal_error", Path(__file__).resolve().parents[2] / "benchmarks" / "normal_error.py"
)
ne = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ne)


def test_pixel_angles_hand_worked():
    """A 1 x 4 image: equal (scaled) vectors 0 deg, perpendicular 90, opposite 180, and a pixel
    without a valid ground truth NaN; a zero prediction is NaN, not an error."""
    gt = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [1, 0, 1, 1]], dtype=float).reshape(3, 1, 4)
    pred = np.array([[0, 0, 0, 0], [0, 0, 0, 0], [5, 1, -2, 1]], dtype=float).reshape(3, 1, 4)
    valid = np.array([[True, True, True, False]])
    a = ne.pixel_angles(pred, gt, valid)
    np.testing.assert_allclose(a[0, :3], [0.0, 90.0, 180.0], atol=1e-9)
    assert np.isnan(a[0, 3])
    pred[:, 0, 0] = 0.0
    assert np.isnan(ne.pixel_angles(pred, gt, valid)[0, 0])


def test_region_masks_hand_worked():
    """A 7 x 7 image with a 5 x 5 object block (rows/cols 1..5): erosion 1 leaves its 3 x 3 centre
    as the interior; the table is the 24 border pixels; a keypoint (u=2.4, v=4.6) rounds to row 5,
    column 2; invalid pixels are in no region."""
    inst = np.zeros((7, 7), dtype=int)
    inst[1:6, 1:6] = 3
    valid = np.ones((7, 7), dtype=bool)
    valid[3, 3] = False
    m = ne.region_masks(inst, valid, np.array([[2.4, 4.6]]), erosion=1)
    assert set(m) == set(ne.REGIONS)
    assert m["objects"].sum() == 24 and not m["objects"][3, 3]
    expect = np.zeros((7, 7), dtype=bool)
    expect[2:5, 2:5] = True
    expect[3, 3] = False
    np.testing.assert_array_equal(m["object interior"], expect)
    assert m["table"].sum() == 49 - 25 and not (m["table"] & (inst > 0)).any()
    assert np.flatnonzero(m["labelled keypoints"].ravel()).tolist() == [5 * 7 + 2]


def test_summary_of_angles():
    assert ne.summary(np.array([10.0, 30.0, np.nan])) == "20.0 | 20.0 | 0.50 | 2"
    assert ne.summary(np.array([np.nan])) == "- | - | - | 0"


@pytest.mark.parametrize("erosion", [0, 2])
def test_interior_is_within_objects(erosion):
    rng = np.random.default_rng(erosion)
    inst = (rng.random((20, 30)) > 0.4).astype(int)
    valid = rng.random((20, 30)) > 0.1
    m = ne.region_masks(inst, valid, np.zeros((0, 2)), erosion=erosion)
    assert not (m["object interior"] & ~m["objects"]).any()
    assert not m["labelled keypoints"].any()
    if erosion == 0:
        np.testing.assert_array_equal(m["object interior"], m["objects"])
