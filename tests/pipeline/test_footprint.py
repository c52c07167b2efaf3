"""graspkit.pipeline.footprint: the vectorised walk against a loop written from its definition, the
foreground of a depth map, and the combination rule."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from graspkit.pipeline.footprint import combine_depths, foot_pixels, foreground_from_depth


def _foot_reference(uv, down, masks, gap, max_steps=400):
    """One walk at a time: the mask samples ``s``; none within the first ``gap + 1`` -> NaN; else the
    last sample before the first jump of more than ``gap + 1`` between consecutive mask samples."""
    n = len(uv)
    H, W = masks.shape[-2:]
    out = np.full((n, 2), np.nan)
    for k in range(n):
        m = masks if masks.ndim == 2 else masks[k]
        s_on = []
        for s in range(max_steps):
            u, v = uv[k] + s * down[k]
            ui, vi = int(np.round(u)), int(np.round(v))
            if 0 <= ui < W and 0 <= vi < H and m[vi, ui]:
                s_on.append(s)
        if not s_on or s_on[0] > gap:
            continue
        last = s_on[-1]
        for a, b in itertools.pairwise(s_on):
            if b - a > gap + 1:
                last = a
                break
        out[k] = uv[k] + last * down[k]
    return out


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    gap=st.integers(0, 3),
    per_walk=st.booleans(),
    density=st.floats(0.2, 0.9),
)
def test_foot_pixels_matches_the_loop_reference(seed, gap, per_walk, density):
    rng = np.random.default_rng(seed)
    H, W, n = 12, 15, 6
    masks = rng.random((n, H, W) if per_walk else (H, W)) < density
    uv = rng.uniform([-1, -1], [W, H], size=(n, 2))
    ang = rng.uniform(0, 2 * np.pi, size=n)
    down = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    got = foot_pixels(uv, down, masks, gap, max_steps=30)
    want = _foot_reference(uv, down, masks, gap, max_steps=30)
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_foot_pixels_hand_worked():
    """Column 1 holds mask rows 3-5, 8 and 10-11. Walking down from row 3 with gap 2 bridges the
    2-px hole (rows 6-7) and the 1-px one (row 9) and stops at row 11, where the image ends; with
    gap 0 it stops at row 5; a walk that starts outside the mask (column 0) never enters it."""
    m = np.zeros((14, 3), dtype=bool)
    m[3:6, 1] = True
    m[8, 1] = True
    m[10:12, 1] = True
    uv, down = np.array([[1.0, 3.0]]), np.array([[0.0, 1.0]])
    np.testing.assert_allclose(foot_pixels(uv, down, m, gap=2), [[1.0, 11.0]])
    np.testing.assert_allclose(foot_pixels(uv, down, m, gap=0), [[1.0, 5.0]])
    assert np.isnan(foot_pixels(np.array([[0.0, 0.0]]), down, m, gap=1)).all()  # never enters


def test_foreground_from_depth_hand_worked():
    """A camera 1 m above the table looking straight down (camera z = base -z): the optical centre's
    pixel at depth 1 m is the table (height 0), at 0.9 m a point 10 cm up, 0 m no return; with
    ``min_height`` 5 mm only the middle one is foreground; a 4 mm-high point is not."""
    K = np.array([[100.0, 0, 1.0], [0, 100.0, 0.0], [0, 0, 1]])  # centre at (u, v) = (1, 0)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = 1.0
    depth = np.array([[1.0, 0.9, 0.0, 0.996]])
    up = np.array([0.0, 0.0, 1.0])
    # pixel (u=1, v=0) is the centre: depth 0.9 there; the others are off-centre but the height of a
    # point depends only on z for a camera looking straight down
    np.testing.assert_array_equal(foreground_from_depth(depth, K, T, up), [[False, True, False, False]])
    np.testing.assert_array_equal(foreground_from_depth(depth, K, T, up, height=-0.5, min_height=0.1),
                                  [[True, True, False, True]])  # fmt: skip


def test_combine_depths_takes_the_footprint_only_where_it_agrees():
    footprint = np.array([0.50, 0.55, np.nan, 0.485])
    head = np.array([0.51, 0.51, 0.60, 0.50])
    np.testing.assert_allclose(combine_depths(footprint, head, 0.02), [0.50, 0.51, 0.60, 0.485])
